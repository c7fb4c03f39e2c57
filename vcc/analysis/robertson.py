"""CPT soil-behaviour-type classification (Robertson charts) for field and virtual CPTs.

Units: every stress, pressure and cone resistance in this module's API is in **Pa**
(qt, fs, u2, σv0, σ'v0, pa); depths in m; unit weights in N/m³; friction ratios Fr, Rf in
percent.  The reference pressure defaults to **pa = 100 kPa** (100e3 Pa), the value
Robertson (2009) uses for "atmospheric pressure" and the one the REFERENCE check value
(Ic ≈ 1.005) is computed with; pass ``pa=101.325e3`` for the standard atmosphere.

Formulas (``../shared/REFERENCE.md`` §4):

* ``Qt = (qt − σv0)/σ'v0``, ``Fr = 100·fs/(qt − σv0)`` [%], ``Rf = 100·fs/qt`` [%].
* Robertson & Wride (1998): ``Ic = √((3.47 − log10 Q)² + (log10 Fr + 1.22)²)``.
* Robertson (2009): ``Qtn = ((qt − σv0)/pa)·CN``, ``CN = (pa/σ'v0)^n`` capped at ``cn_max`` (default
  ``CN_MAX`` = 1.7, Robertson & Wride 1998; ``inf``: no cap),
  ``n = 0.381·Ic + 0.05·(σ'v0/pa) − 0.15``, n ≤ 1, Ic from Qtn, iterated (start n = 1)
  until n changes by less than 1e-3.
* Robertson (2010): ``Isbt = √((3.47 − log10(qt/pa))² + (log10 Rf + 1.22)²)``.

Chart boundaries actually used — see :func:`zone_normalised` and :func:`zone_1986` for the
details and their sources.

Zone 0 everywhere means "not classifiable" (qt ≤ σv0, fs ≤ 0, σ'v0 ≤ 0, NaN input).

Reading CPT files, and what a CPT can measure, is :mod:`vcc.analysis.cpt_file` (``read_cpt_csv`` is re-exported
here). This module stays one piece (~740 lines) because it is one thing: the two charts -- the normalisation, the
zone boundaries, the classification and the drawing of those same boundaries, kept beside their definitions.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

# the CPT file reader and what a CPT can measure: re-exported, this module's public names since the start
from vcc.analysis.cpt_file import FS_MAX, QC_MAX, U2_MIN, UNIT_WEIGHT_RANGE, read_cpt_csv  # noqa: F401

__all__ = [
    "plot_chart_points",
    "PA",
    "GAMMA_W",
    "CN_MAX",
    "QC_MAX",
    "FS_MAX",
    "U2_MIN",
    "UNIT_WEIGHT_RANGE",
    "check_parameter",
    "IC_EDGES",
    "ZONES_1990",
    "ZONES_1986",
    "normalise",
    "ic_from",
    "zone_from_ic",
    "zone_normalised",
    "qtn_zone1_boundary",
    "qtn_zone89_boundary",
    "FR_ZONE8_9",
    "isbt",
    "zone_sbt2010",
    "zone_1986",
    "classify_arrays",
    "classify_cpt",
    "read_cpt_csv",
    "write_csv",
    "plot_charts",
    "summary",
]

PA = 100.0e3  # [Pa] reference ("atmospheric") pressure, Robertson (2009): 100 kPa
GAMMA_W = 9.81e3  # [N/m³] unit weight of water
# the usual cap of the stress normalisation CN = (pa/σ'v0)^n of Qtn (Robertson & Wride 1998): near the surface
# σ'v0 -> 0 and CN -> infinity
CN_MAX = 1.7

# Ic band edges of the normalised chart (REFERENCE §4): < 1.31 → 7, [1.31, 2.05) → 6,
# [2.05, 2.60) → 5, [2.60, 2.95) → 4, [2.95, 3.60) → 3, ≥ 3.60 → 2 (lower edge inclusive).
IC_EDGES = (1.31, 2.05, 2.60, 2.95, 3.60)

ZONES_1990 = {
    0: "not classified",
    1: "sensitive, fine grained",
    2: "organic soils - clay",
    3: "clays - silty clay to clay",
    4: "silt mixtures - clayey silt to silty clay",
    5: "sand mixtures - silty sand to sandy silt",
    6: "sands - clean sand to silty sand",
    7: "gravelly sand to dense sand",
    8: "very stiff sand to clayey sand (OC or cemented)",
    9: "very stiff, fine grained (OC or cemented)",
}

ZONES_1986 = {
    0: "not classified",
    1: "sensitive fine grained",
    2: "organic material",
    3: "clay",
    4: "silty clay to clay",
    5: "clayey silt to silty clay",
    6: "sandy silt to clayey silt",
    7: "silty sand to sandy silt",
    8: "sand to silty sand",
    9: "sand",
    10: "gravelly sand to sand",
    11: "very stiff fine grained (OC or cemented)",
    12: "sand to clayey sand (OC or cemented)",
}


def _arr(x):
    return np.asarray(x, dtype=float)


# =========================================================================== normalisation
def ic_from(q, fr):
    """Soil behaviour type index of Robertson & Wride (1998).

    Ic = √((3.47 − log10 q)² + (log10 Fr + 1.22)²); NaN where q ≤ 0 or Fr ≤ 0.

    q: np.ndarray   # [-] normalised cone resistance (Qt, Qtn) or qt/pa for Isbt
    fr: np.ndarray  # [%] friction ratio (Fr, or Rf for Isbt)
    """
    q, fr = _arr(q), _arr(fr)
    with np.errstate(divide="ignore", invalid="ignore"):
        lq = np.where(q > 0, np.log10(np.where(q > 0, q, 1.0)), np.nan)
        lf = np.where(fr > 0, np.log10(np.where(fr > 0, fr, 1.0)), np.nan)
    return np.sqrt((3.47 - lq) ** 2 + (lf + 1.22) ** 2)


def normalise(qt, fs, sigma_v0, sigma_v0_eff, pa=PA, tol=1e-3, max_iter=100, cn_max=CN_MAX):
    """Normalised CPT parameters, vectorised over arrays (broadcasting).

    qt: np.ndarray            # [Pa] corrected cone resistance
    fs: np.ndarray            # [Pa] sleeve friction
    sigma_v0: np.ndarray      # [Pa] total vertical stress σv0
    sigma_v0_eff: np.ndarray  # [Pa] effective vertical stress σ'v0
    pa: float                 # [Pa] reference pressure, default 100 kPa (Robertson 2009)
    tol: float                # [-] stop when the stress exponent n changes by less than this
    max_iter: int             # iteration cap (the iteration converges in < 10 steps normally)
    cn_max: float             # [-] cap of CN = (pa/σ'v0)^n (Robertson & Wride 1998: 1.7); inf: no cap

    Returns a dict of arrays (the broadcast shape):

    * ``Qt``   [-]  (qt − σv0)/σ'v0 (Qt1, stress exponent 1)
    * ``Fr``   [%]  100·fs/(qt − σv0)
    * ``Rf``   [%]  100·fs/qt
    * ``Ic_Qt`` [-] Robertson & Wride (1998) Ic evaluated with Qt (n = 1, no iteration)
    * ``n``    [-]  Robertson (2009) stress exponent, converged, n ≤ 1
    * ``CN``   [-]  min((pa/σ'v0)^n, cn_max), the stress normalisation of Qtn
    * ``Qtn``  [-]  ((qt − σv0)/pa)·CN
    * ``Ic``   [-]  Ic evaluated with Qtn and the converged n (the one used for zones)
    * ``converged`` bool: False where the iteration hit ``max_iter`` or the input is invalid

    Invalid points (qt ≤ σv0, fs ≤ 0, σ'v0 ≤ 0 or NaN input) give NaN.
    """
    qt, fs, sv, se = np.broadcast_arrays(_arr(qt), _arr(fs), _arr(sigma_v0), _arr(sigma_v0_eff))
    qnet = qt - sv
    valid = (qnet > 0) & (fs > 0) & (se > 0) & (qt > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        Qt = np.where(valid, qnet / se, np.nan)
        Fr = np.where(valid, 100.0 * fs / qnet, np.nan)
        Rf = np.where(qt > 0, 100.0 * fs / qt, np.nan)
        Rf = np.where(np.isfinite(fs), Rf, np.nan)
    Ic_Qt = ic_from(Qt, Fr)

    se_safe = np.where(valid, se, pa)
    qn_safe = np.where(valid, qnet, pa)
    n = np.ones_like(Qt)
    conv = ~valid
    Qtn = np.full_like(Qt, np.nan)
    Ic = np.full_like(Qt, np.nan)
    for _ in range(max_iter):
        Qtn_k = (qn_safe / pa) * np.minimum((pa / se_safe) ** n, cn_max)
        Ic_k = ic_from(Qtn_k, np.where(valid, Fr, 1.0))
        n_new = np.minimum(0.381 * Ic_k + 0.05 * (se_safe / pa) - 0.15, 1.0)
        done = np.abs(n_new - n) < tol
        active = ~conv
        Qtn = np.where(active, Qtn_k, Qtn)
        Ic = np.where(active, Ic_k, Ic)
        n = np.where(active, n_new, n)
        conv = conv | done
        if conv.all():
            break
    # final consistent evaluation with the converged n
    CN = np.where(valid, np.minimum((pa / se_safe) ** n, cn_max), np.nan)
    Qtn = np.where(valid, (qn_safe / pa) * CN, np.nan)
    Ic = np.where(valid, ic_from(Qtn, np.where(valid, Fr, 1.0)), np.nan)
    n = np.where(valid, n, np.nan)
    converged = conv & valid
    return {
        "Qt": Qt,
        "Fr": Fr,
        "Rf": Rf,
        "Ic_Qt": Ic_Qt,
        "n": n,
        "CN": CN,
        "Qtn": Qtn,
        "Ic": Ic,
        "converged": converged,
    }


# =========================================================================== Robertson 1990 chart
FR_ZONE8_9 = 4.5  # [%] vertical line separating zone 8 (left) from zone 9 (right)


def zone_from_ic(ic):
    """Zone 2–7 of the normalised chart from Ic bands (REFERENCE §4); 0 for NaN.

    Lower band edge inclusive: Ic < 1.31 → 7, 1.31 ≤ Ic < 2.05 → 6, 2.05 ≤ Ic < 2.60 → 5,
    2.60 ≤ Ic < 2.95 → 4, 2.95 ≤ Ic < 3.60 → 3, Ic ≥ 3.60 → 2.

    ic: np.ndarray  # [-]
    """
    ic = _arr(ic)
    z = 7 - np.digitize(np.where(np.isfinite(ic), ic, 0.0), IC_EDGES, right=False)
    return np.where(np.isfinite(ic), z, 0).astype(int)


def qtn_zone1_boundary(fr):
    """Upper boundary of zone 1 (sensitive fine grained): Qtn = 12·exp(−1.4·Fr).

    fr: np.ndarray  # [%]
    """
    return 12.0 * np.exp(-1.4 * _arr(fr))


def qtn_zone89_boundary(fr):
    """Lower boundary of zones 8 and 9: Qtn = 1/(0.005(Fr−1) − 0.0003(Fr−1)² − 0.002).

    Defined (positive denominator) for 1.408 % < Fr < 17.26 %; +inf outside, i.e. no
    zone 8/9 there.  Its minimum is Qtn ≈ 53 at Fr ≈ 9.3 %; Qtn = 1000 at Fr ≈ 1.62 %.

    fr: np.ndarray  # [%]
    """
    x = _arr(fr) - 1.0
    den = 0.005 * x - 0.0003 * x**2 - 0.002
    with np.errstate(divide="ignore"):
        return np.where(den > 0, 1.0 / np.where(den > 0, den, 1.0), np.inf)


def zone_normalised(Qtn, Fr, Ic=None):
    """Zone 1–9 on the Robertson (1990) normalised chart, with Qtn (Robertson 2009) on the
    vertical axis; 0 where not classifiable.

    Qtn: np.ndarray       # [-] normalised cone resistance (Qtn; Qt for the 1990 original)
    Fr: np.ndarray        # [%] normalised friction ratio
    Ic: np.ndarray | None # [-] Ic of the same point (computed from Qtn, Fr if None)

    Order of tests (the regions do not overlap):

    1. zone 1 if ``Qtn < 12·exp(−1.4·Fr)``;
    2. zones 8/9 if ``Qtn > 1/(0.005(Fr−1) − 0.0003(Fr−1)² − 0.002)`` (only for
       1.408 % < Fr < 17.26 %, where the denominator is positive): zone 8 for Fr ≤ 4.5 %,
       zone 9 for Fr > 4.5 %;
    3. otherwise zones 2–7 by the Ic bands of :func:`zone_from_ic`.

    Source of the zone 1 and 8/9 boundaries: the closed-form approximations of the
    Robertson (1990) chart boundaries that accompany Robertson (2009, CGJ 46:1337) based
    implementations; they are used identically in several independent public codes (e.g.
    GJMeijer/soilmech ``R/robertsons_chart.R``: ``QtnA = 12 exp(−1.4 Fr)``,
    ``QtnG = 1/(0.005(Fr−1) − 0.0003(Fr−1)² − 0.002)``, ``FrH = 4.5``).  They reproduce
    the published chart's regions: zone 1 in the lower-left corner below Qtn = 12 and
    Fr < 1.8 %; zones 8/9 in the top right for Fr > ~1.5 % (Qtn ≈ 370 at Fr = 2 %, ≈ 85 at
    Fr = 4.5 %).  Charts are drawn for 0.1 ≤ Fr ≤ 10 %, 1 ≤ Qtn ≤ 1000; points outside are
    classified by extending the same formulas (no clipping).
    """
    Qtn, Fr = np.broadcast_arrays(_arr(Qtn), _arr(Fr))
    ic = ic_from(Qtn, Fr) if Ic is None else np.broadcast_to(_arr(Ic), Qtn.shape)
    ok = np.isfinite(Qtn) & np.isfinite(Fr) & (Qtn > 0) & (Fr > 0) & np.isfinite(ic)
    z = zone_from_ic(np.where(ok, ic, np.nan))
    with np.errstate(invalid="ignore"):
        in89 = ok & (Qtn > qtn_zone89_boundary(Fr))
        z = np.where(in89 & (Fr <= FR_ZONE8_9), 8, z)
        z = np.where(in89 & (Fr > FR_ZONE8_9), 9, z)
        z = np.where(ok & (Qtn < qtn_zone1_boundary(Fr)), 1, z)
    return np.where(ok, z, 0).astype(int)


# =========================================================================== non-normalised charts
def isbt(qt, Rf, pa=PA):
    """Non-normalised soil behaviour type index of Robertson (2010).

    Isbt = √((3.47 − log10(qt/pa))² + (log10 Rf + 1.22)²); NaN where qt ≤ 0 or Rf ≤ 0.

    qt: np.ndarray  # [Pa] corrected cone resistance
    Rf: np.ndarray  # [%] friction ratio 100·fs/qt
    pa: float       # [Pa] reference pressure (100 kPa)
    """
    return ic_from(_arr(qt) / pa, Rf)


def zone_sbt2010(qt, Rf, pa=PA):
    """Zone 2–7 of the Robertson (2010) non-normalised SBT chart from the Isbt bands (the
    same edges as Ic).  Zones 1, 8, 9 of that chart are regions, not bands, and are not
    returned here.  0 where not classifiable.

    qt: np.ndarray  # [Pa]
    Rf: np.ndarray  # [%]
    """
    return zone_from_ic(isbt(qt, Rf, pa))


# Robertson et al. (1986) qt–Rf chart: Rf [%] linear 0–8 on x, log10(qt / 1 MPa) on y,
# qt from 0.1 to 100 MPa (1–1000 bar).  Each boundary is a polyline (piecewise linear in
# Rf vs log10 qt).  Node values were read off the published chart (Robertson, Campanella,
# Gillespie & Greig 1986, as reproduced in Lunne, Robertson & Powell 1997) via a public
# digitisation (yuda-lyu/w-geo, ``src/calcCptClassify.mjs``, ``dtRobRfqt``), resampled and
# rounded to 0.01; they are an approximation good to about ±0.05 in log10 qt (±12 % qt).
_B1986_ZONE1 = ((0.0, 0.01), (0.5, -0.04), (1.0, -0.11), (1.5, -0.21), (1.75, -0.31),
                (2.0, -0.44), (2.25, -0.61), (2.5, -0.80), (2.6, -0.91))  # upper edge of zone 1
_B1986_ZONE2 = ((0.0, -1.0), (2.6, -0.91), (4.04, -0.86), (5.0, -0.73), (6.0, -0.59),
                (7.0, -0.45), (8.0, -0.31))  # upper edge of zone 2
# fan boundaries k|k+1, k = 3..9, each starting on the zone-1 edge (or Rf = 0) and ending on
# the upper (OC) line or the top of the chart.
_B1986_FAN = (
    ((1.92, -0.39), (2.20, -0.335), (2.43, -0.29), (2.88, -0.18), (3.30, -0.08), (3.67, 0.04),
     (4.07, 0.175), (4.47, 0.33), (4.85, 0.51), (5.10, 0.67), (5.22, 0.75)),  # 3|4
    ((1.51, -0.22), (1.73, -0.19), (2.22, -0.08), (2.74, 0.04), (3.19, 0.17), (3.56, 0.29),
     (3.88, 0.42), (4.15, 0.56), (4.41, 0.72), (4.60, 0.84)),  # 4|5
    ((0.60, -0.05), (0.89, -0.01), (1.49, 0.11), (2.09, 0.26), (2.67, 0.42), (3.08, 0.59),
     (3.48, 0.79), (3.81, 0.99), (3.90, 1.06)),  # 5|6
    ((0.0, 0.17), (0.42, 0.23), (0.81, 0.32), (1.43, 0.48), (1.96, 0.67), (2.43, 0.85),
     (2.84, 1.06), (3.23, 1.28)),  # 6|7
    ((0.0, 0.49), (0.31, 0.54), (0.64, 0.64), (0.93, 0.73), (1.21, 0.82), (1.44, 0.92),
     (1.69, 1.05), (1.90, 1.16), (2.08, 1.28), (2.22, 1.39), (2.43, 1.53)),  # 7|8
    ((0.0, 0.86), (0.39, 0.92), (0.71, 1.00), (0.89, 1.08), (1.06, 1.15), (1.22, 1.25),
     (1.34, 1.34), (1.49, 1.45), (1.61, 1.57), (1.72, 1.72), (1.79, 1.86), (1.84, 2.0)),  # 8|9
    ((0.0, 1.25), (0.39, 1.35), (0.65, 1.45), (0.85, 1.55), (0.99, 1.69), (1.11, 1.82),
     (1.22, 2.0)),  # 9|10
)
# lower edge of zones 12 and 11 (the "OC" line): curved top part, then a straight line
# of slope −0.316 per % from (2.36, 1.55) to (4.89, 0.75), then nearly flat to Rf = 8
_B1986_OC = ((1.84, 2.0), (1.85, 1.88), (1.92, 1.79), (1.98, 1.71), (2.07, 1.65), (2.19, 1.61),
             (2.36, 1.55), (4.89, 0.75), (8.0, 0.74))
# boundary 12|11 as Rf(log10 qt)
_B1986_11_12 = ((1.06, 3.90), (1.14, 3.99), (1.26, 4.13), (1.38, 4.25), (1.51, 4.41),
                (1.65, 4.59), (2.0, 4.70))
RF_MAX_1986 = 8.0  # [%] right edge of the chart
LOGQT_RANGE_1986 = (-1.0, 2.0)  # log10(qt / MPa) range of the chart


def _polyline(nodes, x, left=np.nan, right=np.nan):
    xs = np.array([p[0] for p in nodes])
    ys = np.array([p[1] for p in nodes])
    return np.interp(x, xs, ys, left=left, right=right)


def zone_1986(qt, Rf):
    """Zone 1–12 on the Robertson et al. (1986) non-normalised qt–Rf chart; 0 where not
    classifiable (qt below the chart's 0.1 MPa, Rf < 0 or NaN).

    qt: np.ndarray  # [Pa] corrected cone resistance (the chart's axis is qt in MPa / bar)
    Rf: np.ndarray  # [%] friction ratio 100·fs/qt

    Implementation: the chart's boundaries as polylines in (Rf linear, log10 qt) space,
    node values read from the published chart through a public digitisation and rounded
    (see the module constants ``_B1986_*`` for the nodes and their source).  Decision order:
    above the OC line → 12 (left of the 11|12 line) or 11; below the zone-2 edge → 2; below
    the zone-1 edge → 1; otherwise 3 + the number of fan boundaries (3|4 … 9|10) that lie
    below the point → 3…10.  Points beyond the chart's right or top edge (Rf > 8 %,
    qt > 100 MPa) are clipped onto that edge; points below its bottom (qt < 0.1 MPa) get 0.
    Accuracy about ±0.05 in log10 qt near a boundary.

    Not used: the Isbt (Robertson 2010) shortcut, which cannot split 4/5, 6/7 and 9/10;
    :func:`zone_sbt2010` gives that non-normalised classification instead, and the
    correspondence of Robertson (2010) (1986 → 2010: 1→1, 2→2, 3→3, 4,5→4, 6,7→5, 8→6,
    9,10→7, 12→8, 11→9) is used as a cross-check in the tests.
    """
    qt, Rf = np.broadcast_arrays(_arr(qt), _arr(Rf))
    ok = np.isfinite(qt) & np.isfinite(Rf) & (qt >= 10.0 ** LOGQT_RANGE_1986[0] * 1e6) & (Rf >= 0)
    x = np.clip(np.where(ok, Rf, 0.0), 0.0, RF_MAX_1986)
    with np.errstate(divide="ignore"):
        y = np.log10(np.where(ok, qt, 1e6) / 1e6)
    y = np.clip(y, *LOGQT_RANGE_1986)

    z = np.full(x.shape, 3, dtype=int)
    for line in _B1986_FAN:
        yb = _polyline(line, x, left=-np.inf, right=np.inf)
        z += (y > yb).astype(int)
    y1 = _polyline(_B1986_ZONE1, x, left=np.nan, right=-np.inf)
    y2 = _polyline(_B1986_ZONE2, x)
    z = np.where(y < y1, 1, z)
    z = np.where(y < y2, 2, z)
    yoc = _polyline(_B1986_OC, x, left=np.inf, right=np.inf)
    above = y > yoc
    rf1112 = np.interp(y, [p[0] for p in _B1986_11_12], [p[1] for p in _B1986_11_12])
    z = np.where(above & (x < rf1112), 12, z)
    z = np.where(above & (x >= rf1112), 11, z)
    return np.where(ok, z, 0).astype(int)


# =========================================================================== full classification
def check_parameter(name: str, value):
    """``value`` if it is a possible ``unit_weight`` [N/m³] (a number or an array), ``a_net`` [-],
    ``water_depth`` [m] or ``cn_max`` [-]; ValueError naming the parameter, the value and what is allowed."""
    if name == "unit_weight":
        g = np.asarray(value, dtype=float)
        lo, hi = UNIT_WEIGHT_RANGE
        bad = ~np.isfinite(g) | (g <= 0) | (g > hi) | (g < lo)
        if np.any(bad):
            v = float(g.ravel()[np.flatnonzero(bad.ravel())[0]])
            hint = (f" (is it in kN/m^3? {v:g} kN/m^3 is {v * 1e3:g} N/m^3)" if 0 < v < lo else "")
            raise ValueError(f"unit_weight = {v:g} N/m^3 is not allowed: a soil's total unit weight lies in "
                             f"[{lo:g}, {hi:g}] N/m^3{hint}")
        return value
    v = value
    if not isinstance(v, (int, float, np.integer, np.floating)) or isinstance(v, bool) or math.isnan(v):
        raise ValueError(f"{name} = {v!r} is not allowed: expected a number")
    if name == "a_net":
        if not 0.0 < v <= 1.0:
            raise ValueError(f"a_net = {v:g} is not allowed: the cone's net area ratio is a fraction in (0, 1] "
                             "(0.55-0.9 for standard cones)")
    elif name == "water_depth":
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"water_depth = {v:g} m is not allowed: the ground-water level is a depth >= 0 below "
                             "the ground (a water table above the ground is not a CPT's case)")
    elif name == "cn_max":
        if not v >= 1.0:
            raise ValueError(f"cn_max = {v:g} is not allowed: the cap of CN = (pa/s'v0)^n is >= 1 (Robertson & "
                             "Wride 1998: 1.7; inf for no cap)")
    else:
        raise ValueError(f"check_parameter: unknown parameter {name!r}")
    return float(v)


def _vertical_stress(depth, unit_weight):
    """σv0 by integrating γ over depth from the ground surface (trapezoid rule, γ of the
    first point taken constant from the surface to the first depth)."""
    z = _arr(depth)
    g = np.broadcast_to(_arr(unit_weight), z.shape).astype(float)
    sv = np.empty_like(z)
    if z.size == 0:
        return sv
    sv[0] = g[0] * z[0]
    if z.size > 1:
        sv[1:] = sv[0] + np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(z))
    return sv


def classify_arrays(
    depth,
    qt,
    fs,
    unit_weight=None,
    sigma_v0=None,
    sigma_v0_eff=None,
    u2=None,
    a_net=0.8,
    water_depth=None,
    gamma_w=GAMMA_W,
    pa=PA,
    cn_max=CN_MAX,
):
    """Classify a CPT given as arrays.  Returns a dict of 1-D numpy arrays (Pa, %, -).

    depth: np.ndarray               # [m] below ground level, strictly increasing
    qt: np.ndarray                  # [Pa] cone resistance: the corrected qt when u2 is None;
                                    #      when u2 is given, the measured qc, corrected here to
                                    #      qt = qc + u2·(1 − a_net)
    fs: np.ndarray                  # [Pa] sleeve friction
    unit_weight: float | np.ndarray # [N/m³] total unit weight γ (e.g. 18e3); σv0 = ∫γ dz
    sigma_v0: np.ndarray | None     # [Pa] total vertical stress (instead of unit_weight)
    sigma_v0_eff: np.ndarray | None # [Pa] effective vertical stress (with sigma_v0)
    u2: np.ndarray | None           # [Pa] pore pressure behind the cone
    a_net: float                    # [-] net area ratio a of the cone
    water_depth: float | None       # [m] ground-water level below ground; None → no water
                                    #     (u0 = 0).  Hydrostatic u0 = γw·max(z − zw, 0).
    gamma_w: float                  # [N/m³] unit weight of water
    pa: float                       # [Pa] reference pressure (100 kPa)
    cn_max: float                   # [-] cap of CN = (pa/σ'v0)^n (1.7, Robertson & Wride 1998; inf: none)

    Give either ``unit_weight`` or both ``sigma_v0`` and ``sigma_v0_eff``.

    Keys: depth [m], qc [Pa] (NaN where u2 is None), u2 [Pa] (NaN where None), qt, fs,
    Rf [%], u0, sigma_v0, sigma_v0_eff [Pa], Qt, Fr [%], Ic_Qt, n, CN, Qtn, Ic, Isbt,
    zone_1990 (1–9), zone_1986 (1–12), zone_sbt2010 (2–7); 0 = not classified; cn_max (the cap used).
    """
    check_parameter("a_net", a_net)
    check_parameter("cn_max", cn_max)
    if water_depth is not None:
        check_parameter("water_depth", water_depth)
    if unit_weight is not None:
        check_parameter("unit_weight", unit_weight)
    z = _arr(depth).ravel()
    q = _arr(qt).ravel()
    f = _arr(fs).ravel()
    if not (z.shape == q.shape == f.shape):
        raise ValueError(f"depth, qt, fs must have the same length ({z.size}, {q.size}, {f.size})")
    if z.size > 1 and np.any(np.diff(z) <= 0):
        i = int(np.argmax(np.diff(z) <= 0)) + 1
        raise ValueError(f"depth must be strictly increasing (index {i}: {z[i - 1]} -> {z[i]})")

    if u2 is not None:
        u = np.broadcast_to(_arr(u2), z.shape).astype(float)
        qc = q.copy()
        q = qc + u * (1.0 - a_net)
    else:
        u = np.full(z.shape, np.nan)
        qc = np.full(z.shape, np.nan)

    if water_depth is None:
        u0 = np.zeros_like(z)
    else:
        u0 = gamma_w * np.maximum(z - float(water_depth), 0.0)

    if sigma_v0 is not None or sigma_v0_eff is not None:
        if sigma_v0 is None or sigma_v0_eff is None:
            raise ValueError("give both sigma_v0 and sigma_v0_eff, or unit_weight")
        if unit_weight is not None:
            raise ValueError("give either unit_weight or sigma_v0/sigma_v0_eff, not both")
        sv = np.broadcast_to(_arr(sigma_v0), z.shape).astype(float)
        se = np.broadcast_to(_arr(sigma_v0_eff), z.shape).astype(float)
        u0 = sv - se
    elif unit_weight is not None:
        sv = _vertical_stress(z, unit_weight)
        se = sv - u0
    else:
        raise ValueError("give unit_weight [N/m^3] or sigma_v0 and sigma_v0_eff [Pa]")

    nrm = normalise(q, f, sv, se, pa=pa, cn_max=cn_max)
    with np.errstate(divide="ignore", invalid="ignore"):
        rf = np.where(q > 0, 100.0 * f / q, np.nan)
    out = {
        "depth": z,
        "qc": qc,
        "u2": u,
        "qt": q,
        "fs": f,
        "Rf": rf,
        "u0": u0,
        "sigma_v0": sv,
        "sigma_v0_eff": se,
        "Qt": nrm["Qt"],
        "Fr": nrm["Fr"],
        "Ic_Qt": nrm["Ic_Qt"],
        "n": nrm["n"],
        "CN": nrm["CN"],
        "Qtn": nrm["Qtn"],
        "Ic": nrm["Ic"],
        "Isbt": isbt(q, rf, pa),
        "zone_1990": zone_normalised(nrm["Qtn"], nrm["Fr"], nrm["Ic"]),
        "zone_1986": zone_1986(q, rf),
        "zone_sbt2010": zone_sbt2010(q, rf, pa),
        "cn_max": float(cn_max),
    }
    return out


def classify_cpt(data, unit_weight=18.0e3, water_depth=None, a_net=0.8, pa=PA, cn_max=CN_MAX):
    """Classify the dict returned by :func:`read_cpt_csv`.

    data: dict                 # from read_cpt_csv
    unit_weight: float         # [N/m³] used where the file has no unit weights
    water_depth: float | None  # [m] overrides the file's ground-water level if given
    a_net: float               # [-] net area ratio, used when the file gives qc and u2
    cn_max: float              # [-] cap of CN (Robertson & Wride 1998: 1.7; inf: no cap)
    """
    zw = water_depth if water_depth is not None else data.get("water_depth")
    gam = data.get("unit_weight")
    if gam is None:
        gam = unit_weight
    if data.get("qt") is not None:  # simple format: qt already corrected
        return classify_arrays(data["depth"], data["qt"], data["fs"], unit_weight=gam,
                               water_depth=zw, pa=pa, a_net=a_net, cn_max=cn_max)
    return classify_arrays(data["depth"], data["qc"], data["fs"], unit_weight=gam,
                           u2=data.get("u2"), a_net=a_net, water_depth=zw, pa=pa, cn_max=cn_max)


# =========================================================================== result file
_CSV_COLUMNS = (
    ("depth", "depth_m", 1.0),
    ("qc", "qc_Pa", 1.0),
    ("u2", "u2_Pa", 1.0),
    ("qt", "qt_Pa", 1.0),
    ("fs", "fs_Pa", 1.0),
    ("Rf", "Rf_pct", 1.0),
    ("u0", "u0_Pa", 1.0),
    ("sigma_v0", "sigma_v0_Pa", 1.0),
    ("sigma_v0_eff", "sigma_v0_eff_Pa", 1.0),
    ("Qt", "Qt", 1.0),
    ("Fr", "Fr_pct", 1.0),
    ("Ic_Qt", "Ic_Qt", 1.0),
    ("n", "n", 1.0),
    ("CN", "CN", 1.0),
    ("Qtn", "Qtn", 1.0),
    ("Ic", "Ic", 1.0),
    ("Isbt", "Isbt", 1.0),
    ("zone_1990", "zone_1990", None),
    ("zone_1986", "zone_1986", None),
    ("zone_sbt2010", "zone_sbt2010", None),
)


def write_csv(result, path):
    """Write a classification result (dict from :func:`classify_arrays`) as CSV.

    Columns carry their unit in the name (``_Pa``, ``_pct``, ``_m``); stresses in Pa;
    NaN written as an empty cell; zones as integers (0 = not classified).

    result: dict  # from classify_arrays
    path: str | Path
    """
    cols = [(k, name, s) for k, name, s in _CSV_COLUMNS if k in result]
    n = len(result["depth"])
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([name for _, name, _ in cols])
        for i in range(n):
            row = []
            for k, _, s in cols:
                v = result[k][i]
                if s is None:
                    row.append(str(int(v)))
                elif not np.isfinite(v):
                    row.append("")
                else:
                    row.append(f"{float(v):.6g}")
            w.writerow(row)
    return Path(path)


# =========================================================================== plotting
def _ic_curve(ic, fr):
    """Qtn on the Ic = const circle for given Fr (NaN where the circle does not reach)."""
    a = np.log10(fr) + 1.22
    with np.errstate(invalid="ignore"):
        return 10.0 ** (3.47 - np.sqrt(ic**2 - a**2))


def _draw_chart_1990(ax):
    fr = np.logspace(-1, 1, 600)
    q1 = qtn_zone1_boundary(fr)
    q89 = qtn_zone89_boundary(fr)
    for ic in IC_EDGES:
        q = _ic_curve(ic, fr)
        q = np.where((q > q1) & (q < q89), q, np.nan)
        ax.plot(fr, q, "k-", lw=0.9)
    m1 = q1 >= 1.0
    ax.plot(fr[m1], q1[m1], "k-", lw=1.2)
    m89 = np.isfinite(q89) & (q89 <= 1000.0)
    ax.plot(fr[m89], q89[m89], "k-", lw=1.2)
    ax.plot([FR_ZONE8_9, FR_ZONE8_9], [float(qtn_zone89_boundary(FR_ZONE8_9)), 1000.0], "k-", lw=1.2)
    for z, (x, y) in {1: (0.3, 2.0), 2: (6.0, 1.5), 3: (3.5, 4.0), 4: (1.6, 11.0),
                      5: (0.6, 25.0), 6: (0.35, 90.0), 7: (0.2, 600.0), 8: (2.6, 600.0),
                      9: (7.0, 400.0)}.items():
        ax.text(x, y, str(z), fontsize=11, weight="bold", ha="center", va="center", color="0.2",
                zorder=5, bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.7))
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(0.1, 10.0)
    ax.set_ylim(1.0, 1000.0)
    ax.set_xlabel("Normalised friction ratio Fr [%]")
    ax.set_ylabel("Normalised cone resistance Qtn [-]")
    ax.set_title("Robertson (1990) chart, Qtn (Robertson 2009)")


def _draw_chart_1986(ax):
    def pl(nodes, flip=False, **kw):
        xs = np.array([p[0] for p in nodes])
        ys = np.array([p[1] for p in nodes])
        if flip:
            xs, ys = ys, xs
        ax.plot(xs, 10.0 ** ys, **kw)

    kw = dict(color="k", lw=1.0)
    pl(_B1986_ZONE1, **kw)
    pl(_B1986_ZONE2, **kw)
    for line in _B1986_FAN:
        pl(line, **kw)
    pl(_B1986_OC, **kw)
    pl(_B1986_11_12, flip=True, **kw)
    for z, (x, y) in {1: (0.9, 0.35), 2: (6.5, 0.15), 3: (5.5, 1.2), 4: (3.8, 1.5), 5: (3.0, 2.2),
                      6: (2.3, 3.8), 7: (1.6, 6.5), 8: (1.2, 12.0), 9: (0.8, 22.0),
                      10: (0.4, 60.0), 11: (6.2, 30.0), 12: (3.4, 50.0)}.items():
        ax.text(x, y, str(z), fontsize=11, weight="bold", ha="center", va="center", color="0.2",
                zorder=5, bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.7))
    ax.set_yscale("log")
    ax.set_xlim(0.0, RF_MAX_1986)
    ax.set_ylim(0.1, 100.0)
    ax.set_xlabel("Friction ratio Rf [%]")
    ax.set_ylabel("Corrected cone resistance qt [MPa]")
    ax.set_title("Robertson et al. (1986) chart")


def plot_charts(result, path_png, title=None):
    """Draw the Robertson (1990) normalised chart (Qtn–Fr) and the Robertson et al. (1986)
    qt–Rf chart with their zone boundaries, the CPT points coloured by depth; save a PNG.

    result: dict       # from classify_arrays (uses depth [m], Qtn, Fr [%], qt [Pa], Rf [%])
    path_png: str | Path
    title: str | None  # figure title
    """
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(13.0, 6.0), constrained_layout=True)
    _draw_chart_1990(axs[0])
    _draw_chart_1986(axs[1])
    depth = np.asarray(result["depth"], dtype=float)
    vmin, vmax = (float(np.nanmin(depth)), float(np.nanmax(depth))) if depth.size else (0.0, 1.0)
    sc = None
    m = np.isfinite(result["Qtn"]) & np.isfinite(result["Fr"])
    if m.any():
        sc = axs[0].scatter(result["Fr"][m], result["Qtn"][m], c=depth[m], s=6, cmap="viridis_r",
                            vmin=vmin, vmax=vmax, zorder=3)
    m = np.isfinite(result["qt"]) & np.isfinite(result["Rf"]) & (result["qt"] > 0)
    if m.any():
        sc = axs[1].scatter(result["Rf"][m], result["qt"][m] / 1e6, c=depth[m], s=6, cmap="viridis_r",
                            vmin=vmin, vmax=vmax, zorder=3)
    if sc is not None:
        fig.colorbar(sc, ax=axs, label="depth [m]", shrink=0.9)
    if title:
        fig.suptitle(title)
    fig.savefig(path_png, dpi=120)
    plt.close(fig)
    return Path(path_png)



def plot_chart_points(results: dict, path_png, title=None):
    """Both Robertson charts with one labelled marker per run: ``results`` {label: classify_arrays result}
    (each usually one steady point: depth [m], Qtn, Fr [%], qt [Pa], Rf [%]); save a PNG."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(13.0, 6.0), constrained_layout=True)
    _draw_chart_1990(axs[0])
    _draw_chart_1986(axs[1])
    markers = "os^vDP*Xhp<>"
    for k, (label, r) in enumerate(results.items()):
        kw = dict(marker=markers[k % len(markers)], s=40, zorder=4, label=label, edgecolors="k", linewidths=0.5)
        axs[0].scatter(np.asarray(r["Fr"], float), np.asarray(r["Qtn"], float), **kw)
        axs[1].scatter(np.asarray(r["Rf"], float), np.asarray(r["qt"], float) / 1e6, **kw)
    if results:
        axs[1].legend(fontsize=7, loc="lower right")
    if title:
        fig.suptitle(title)
    fig.savefig(path_png, dpi=120)
    plt.close(fig)
    return Path(path_png)

# =========================================================================== summary & CLI
def summary(result):
    """A short text summary: number of points, Ic range, zone mix of both charts."""
    ic = result["Ic"]
    fin = np.isfinite(ic)
    lines = [f"points: {len(ic)}, classified (finite Ic): {int(fin.sum())}"]
    if fin.any():
        lines.append(f"Ic: min {np.nanmin(ic):.3f}, median {np.nanmedian(ic):.3f}, max {np.nanmax(ic):.3f}")
    cap = result.get("cn_max")
    if cap is not None:
        if math.isfinite(cap):
            cn = result.get("CN")
            k = int(np.sum(np.isclose(cn, cap, rtol=1e-12, atol=0.0))) if cn is not None else 0
            lines.append(f"Qtn: CN capped at {cap:g} (Robertson & Wride 1998; CN = (pa/s'v0)^n) on {k} point(s)")
        else:
            lines.append("Qtn: CN = (pa/s'v0)^n, no cap (cn_max = inf)")
    for key, names in (("zone_1990", ZONES_1990), ("zone_1986", ZONES_1986)):
        z = result[key]
        lines.append(f"{key}:")
        for k in sorted(names):
            c = int(np.sum(z == k))
            if c:
                lines.append(f"  {k:2d} {names[k]:<48s} {c:6d} ({100.0 * c / len(z):5.1f} %)")
    return "\n".join(lines)
