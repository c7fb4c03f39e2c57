"""Calibration-chamber correlations for Ticino sand (the "measured" reference of the VCC).

All stresses and cone resistances are in **Pa** (SI) in and out of every function; the
published formulas are written in kPa and are converted inside.  Relative density ``dr``
is a **fraction** (0.9, not 90 %); where a formula needs Dr in percent it converts inside.

Correlations (see ``../shared/REFERENCE.md`` §3):

* Baldi et al. (1986), normally consolidated Ticino sand, qc and σ' in kPa:
  ``qc = 157·σ'v0^0.55·exp(2.41·Dr)`` and, with the mean effective stress
  ``σ'm = σ'v0·(1 + 2·K0)/3``, ``qc = 181·σ'm^0.55·exp(2.61·Dr)``.
  Check values: qc = 20 MPa, σ'v = 200 kPa → Dr = 0.802 (first form); K0 = 1 → Dr = 0.686
  (second form).
* Jamiolkowski et al. (2003), Ticino + Toyoura + Hokksund sands, pa = 100 kPa:
  ``Dr = (1/2.96)·ln[(qc/pa) / (24.94·(σ'm/pa)^0.46)]``.  Written for field-equivalent qc
  (chamber results already corrected for chamber size).
* Chamber-size correction for BC1, ``CF = qc,field / qc,chamber``:
  Mayne & Kulhawy (1991) ``CF = ((Rd − 1)/70)^(−Dr/2)``, CF = 1 for Rd ≥ 71;
  Jamiolkowski et al. (2001) ``CF = a·Dr(%)^b`` tabulated at Rd = 22.1 / 33.6 / 47.2 / 60 / 100.
  ``Rd = D_chamber / d_cone``; the ENEL-ISMES chamber (D = 1.2 m) with the 35.6 mm cone has
  Rd ≈ 33.6.

BC3 (constant vertical stress, zero lateral strain) has a chamber-size effect of the
*opposite* sense (the rigid lateral wall makes the chamber qc too high, CF < 1) [lit, not
confirmed in REFERENCE]; no formula for it is implemented here.  :func:`expected_chamber_qc`
therefore corrects BC1 only and requires an explicit ``cf`` for any other boundary condition.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "PA",
    "KPA",
    "mean_effective_stress",
    "mean_effective_stress_k0",
    "baldi1986_qc_sigma_v",
    "baldi1986_dr_sigma_v",
    "baldi1986_qc_sigma_m",
    "baldi1986_dr_sigma_m",
    "jamiolkowski2003_dr",
    "jamiolkowski2003_qc",
    "cf_mayne_kulhawy1991",
    "cf_jamiolkowski2001",
    "JAMIOLKOWSKI2001_TABLE",
    "expected_chamber_qc",
]

KPA = 1.0e3  # [Pa] one kilopascal
PA = 100.0e3  # [Pa] reference (atmospheric) pressure of Jamiolkowski et al. (2003): 100 kPa

# Jamiolkowski et al. (2001): CF = a * Dr(%)**b at these chamber-to-cone diameter ratios.
JAMIOLKOWSKI2001_TABLE = {
    "rd": np.array([22.1, 33.6, 47.2, 60.0, 100.0]),
    "a": np.array([0.054, 0.090, 0.166, 0.412, 1.0]),
    "b": np.array([0.827, 0.624, 0.457, 0.221, 0.0]),
}


def _arr(x):
    return np.asarray(x, dtype=float)


def _ret(x):
    """Return a Python float for 0-d results, else the array."""
    x = np.asarray(x, dtype=float)
    return float(x) if x.ndim == 0 else x


# --------------------------------------------------------------------------- stresses
def mean_effective_stress(sigma_v, sigma_h):
    """Mean effective stress σ'm = (σ'v + 2·σ'h)/3.

    sigma_v: float | np.ndarray  # [Pa] vertical effective stress σ'v
    sigma_h: float | np.ndarray  # [Pa] horizontal (radial) effective stress σ'h
    returns: σ'm [Pa]
    """
    return _ret((_arr(sigma_v) + 2.0 * _arr(sigma_h)) / 3.0)


def mean_effective_stress_k0(sigma_v, k0):
    """Mean effective stress σ'm = σ'v·(1 + 2·K0)/3.

    sigma_v: float | np.ndarray  # [Pa] vertical effective stress σ'v0
    k0: float | np.ndarray       # [-] lateral stress ratio σ'h/σ'v
    returns: σ'm [Pa]
    """
    return _ret(_arr(sigma_v) * (1.0 + 2.0 * _arr(k0)) / 3.0)


# --------------------------------------------------------------------------- Baldi et al. (1986)
_B1_C0, _B1_C1, _B1_C2 = 157.0, 0.55, 2.41  # qc = C0 * σ'v^C1 * exp(C2 Dr), kPa
_B2_C0, _B2_C1, _B2_C2 = 181.0, 0.55, 2.61  # qc = C0 * σ'm^C1 * exp(C2 Dr), kPa


def _check_positive(name, x):
    if np.any(~(np.asarray(x) > 0)):
        raise ValueError(f"{name} must be > 0 (got {x!r})")


def baldi1986_qc_sigma_v(sigma_v_eff, dr):
    """Cone resistance from Baldi et al. (1986), first form (vertical stress), NC Ticino sand.

    qc[kPa] = 157·σ'v0[kPa]^0.55·exp(2.41·Dr).

    sigma_v_eff: float | np.ndarray  # [Pa] vertical effective stress σ'v0
    dr: float | np.ndarray           # [-] relative density as a fraction
    returns: qc [Pa]
    """
    s = _arr(sigma_v_eff)
    _check_positive("sigma_v_eff", s)
    return _ret(KPA * _B1_C0 * (s / KPA) ** _B1_C1 * np.exp(_B1_C2 * _arr(dr)))


def baldi1986_dr_sigma_v(qc, sigma_v_eff):
    """Relative density from Baldi et al. (1986), first form (inverse of
    :func:`baldi1986_qc_sigma_v`): Dr = ln[qc / (157·σ'v0^0.55)] / 2.41 (kPa inside).

    qc: float | np.ndarray           # [Pa] cone resistance
    sigma_v_eff: float | np.ndarray  # [Pa] vertical effective stress σ'v0
    returns: Dr [-] as a fraction (not clipped to [0, 1])
    """
    q, s = _arr(qc), _arr(sigma_v_eff)
    _check_positive("qc", q)
    _check_positive("sigma_v_eff", s)
    return _ret(np.log((q / KPA) / (_B1_C0 * (s / KPA) ** _B1_C1)) / _B1_C2)


def baldi1986_qc_sigma_m(sigma_m_eff, dr):
    """Cone resistance from Baldi et al. (1986), second form (mean stress).

    qc[kPa] = 181·σ'm[kPa]^0.55·exp(2.61·Dr), σ'm = σ'v0(1 + 2K0)/3.

    sigma_m_eff: float | np.ndarray  # [Pa] mean effective stress σ'm
    dr: float | np.ndarray           # [-] relative density as a fraction
    returns: qc [Pa]
    """
    s = _arr(sigma_m_eff)
    _check_positive("sigma_m_eff", s)
    return _ret(KPA * _B2_C0 * (s / KPA) ** _B2_C1 * np.exp(_B2_C2 * _arr(dr)))


def baldi1986_dr_sigma_m(qc, sigma_m_eff):
    """Relative density from Baldi et al. (1986), second form (inverse of
    :func:`baldi1986_qc_sigma_m`): Dr = ln[qc / (181·σ'm^0.55)] / 2.61 (kPa inside).

    qc: float | np.ndarray           # [Pa] cone resistance
    sigma_m_eff: float | np.ndarray  # [Pa] mean effective stress σ'm
    returns: Dr [-] as a fraction (not clipped to [0, 1])
    """
    q, s = _arr(qc), _arr(sigma_m_eff)
    _check_positive("qc", q)
    _check_positive("sigma_m_eff", s)
    return _ret(np.log((q / KPA) / (_B2_C0 * (s / KPA) ** _B2_C1)) / _B2_C2)


# --------------------------------------------------------------------------- Jamiolkowski et al. (2003)
_J_C0, _J_C1, _J_C2 = 24.94, 0.46, 2.96


def jamiolkowski2003_dr(qc, sigma_m_eff, pa=PA):
    """Relative density from Jamiolkowski et al. (2003), Ticino + Toyoura + Hokksund sands.

    Dr = (1/2.96)·ln[(qc/pa) / (24.94·(σ'm/pa)^0.46)].

    qc: float | np.ndarray           # [Pa] cone resistance (field-equivalent)
    sigma_m_eff: float | np.ndarray  # [Pa] mean effective stress σ'm
    pa: float                        # [Pa] reference pressure, 100 kPa as in the paper
    returns: Dr [-] as a fraction (not clipped to [0, 1])
    """
    q, s = _arr(qc), _arr(sigma_m_eff)
    _check_positive("qc", q)
    _check_positive("sigma_m_eff", s)
    return _ret(np.log((q / pa) / (_J_C0 * (s / pa) ** _J_C1)) / _J_C2)


def jamiolkowski2003_qc(dr, sigma_m_eff, pa=PA):
    """Cone resistance from Jamiolkowski et al. (2003) (inverse of :func:`jamiolkowski2003_dr`).

    qc = pa·24.94·(σ'm/pa)^0.46·exp(2.96·Dr).

    dr: float | np.ndarray           # [-] relative density as a fraction
    sigma_m_eff: float | np.ndarray  # [Pa] mean effective stress σ'm
    pa: float                        # [Pa] reference pressure, 100 kPa as in the paper
    returns: qc [Pa] (field-equivalent)
    """
    s = _arr(sigma_m_eff)
    _check_positive("sigma_m_eff", s)
    return _ret(pa * _J_C0 * (s / pa) ** _J_C1 * np.exp(_J_C2 * _arr(dr)))


# --------------------------------------------------------------------------- chamber-size correction
def cf_mayne_kulhawy1991(rd, dr):
    """Chamber-size correction for BC1 after Mayne & Kulhawy (1991).

    CF = qc,field/qc,chamber = ((Rd − 1)/70)^(−Dr/2) for Rd < 71; CF = 1 for Rd ≥ 71.

    rd: float | np.ndarray  # [-] chamber-to-cone diameter ratio D_chamber/d_cone (> 1)
    dr: float | np.ndarray  # [-] relative density as a fraction
    returns: CF [-] (≥ 1 for Dr ≥ 0)
    """
    r, d = np.broadcast_arrays(_arr(rd), _arr(dr))
    if np.any(~(r > 1.0)):
        raise ValueError(f"rd must be > 1 (got {rd!r})")
    base = np.minimum((r - 1.0) / 70.0, 1.0)
    return _ret(base ** (-d / 2.0))


def cf_jamiolkowski2001(rd, dr):
    """Chamber-size correction for BC1 after Jamiolkowski et al. (2001).

    CF = a·Dr(%)^b with (a, b) tabulated at Rd = 22.1 / 33.6 / 47.2 / 60 / 100:
    a = 0.054 / 0.090 / 0.166 / 0.412 / 1, b = 0.827 / 0.624 / 0.457 / 0.221 / 0
    (:data:`JAMIOLKOWSKI2001_TABLE`).  Between tabulated Rd the *CF values* (evaluated at the
    given Dr at the two neighbouring Rd) are interpolated linearly in Rd; CF = 1 for
    Rd ≥ 100; Rd < 22.1 is outside the table and raises ValueError.

    Note: the fit gives CF slightly below 1 for loose sand at Rd = 47–60 (e.g. Dr = 0.5,
    Rd = 47.2 → 0.99); it is returned as published, not clipped.

    rd: float | np.ndarray  # [-] chamber-to-cone diameter ratio D_chamber/d_cone
    dr: float | np.ndarray  # [-] relative density as a fraction (Dr % = 100·dr inside)
    returns: CF [-]
    """
    r, d = np.broadcast_arrays(_arr(rd), _arr(dr))
    tab = JAMIOLKOWSKI2001_TABLE
    if np.any(~(r >= tab["rd"][0])):
        raise ValueError(
            f"rd = {rd!r} is below the Jamiolkowski et al. (2001) table (Rd >= 22.1)"
        )
    if np.any(~(d > 0)):
        raise ValueError(f"dr must be > 0 for CF = a*Dr(%)**b (got {dr!r})")
    dr_pct = 100.0 * d
    # CF at every tabulated Rd, shape (..., 5)
    cf_tab = tab["a"] * dr_pct[..., None] ** tab["b"]
    rr = np.minimum(r, tab["rd"][-1])
    idx = np.clip(np.searchsorted(tab["rd"], rr, side="right") - 1, 0, len(tab["rd"]) - 2)
    r0, r1 = tab["rd"][idx], tab["rd"][idx + 1]
    c0 = np.take_along_axis(cf_tab, idx[..., None], axis=-1)[..., 0]
    c1 = np.take_along_axis(cf_tab, (idx + 1)[..., None], axis=-1)[..., 0]
    w = (rr - r0) / (r1 - r0)
    return _ret(c0 + w * (c1 - c0))


# --------------------------------------------------------------------------- combination
_CORRELATIONS = ("jamiolkowski2003", "baldi1986_m", "baldi1986_v")
_CF_METHODS = ("jamiolkowski2001", "mayne_kulhawy1991")


def expected_chamber_qc(
    sigma_v,
    sigma_h,
    dr,
    rd,
    bc=1,
    correlation="jamiolkowski2003",
    cf_method="jamiolkowski2001",
    cf=None,
):
    """Expected cone resistance in a calibration chamber of Ticino sand.

    Steps: (1) field-equivalent qc from the chosen correlation; (2) chamber-size factor
    CF = qc,field/qc,chamber; (3) ``qc_chamber = qc_field / CF``.

    Default correlation: **Jamiolkowski et al. (2003)** with σ'm = (σ'v + 2σ'h)/3 — it is
    written for field-equivalent qc (size-corrected chamber data), which is what dividing
    by CF assumes.  ``correlation="baldi1986_m"`` (σ'm form) or ``"baldi1986_v"`` (σ'v form)
    use Baldi et al. (1986) instead; note those fits come from chamber tests themselves, so
    treating their output as "field" qc and dividing by CF may double-count the size effect
    (a caveat, not settled here).  Default CF: Jamiolkowski et al. (2001) table
    (``cf_method="mayne_kulhawy1991"`` for the closed form).

    Boundary conditions: only **BC1** (constant stress on all sides) is corrected here.
    For BC3 the published size effect has the opposite sense (CF < 1, the rigid lateral
    wall raises qc) and no formula is implemented; for BC2/BC3/BC4 pass ``cf`` explicitly.

    sigma_v: float | np.ndarray  # [Pa] vertical effective stress in the chamber
    sigma_h: float | np.ndarray  # [Pa] horizontal (radial) effective stress in the chamber
    dr: float | np.ndarray       # [-] relative density as a fraction
    rd: float                    # [-] D_chamber/d_cone (ENEL-ISMES + 35.6 mm cone: 33.6)
    bc: int                      # boundary condition 1..4 (see REFERENCE §2)
    correlation: str             # "jamiolkowski2003" | "baldi1986_m" | "baldi1986_v"
    cf_method: str               # "jamiolkowski2001" | "mayne_kulhawy1991"
    cf: float | None             # [-] explicit CF overriding cf_method (required for bc != 1)
    returns: qc_chamber [Pa]
    """
    if bc not in (1, 2, 3, 4):
        raise ValueError(f"bc must be 1, 2, 3 or 4 (got {bc!r})")
    if correlation == "jamiolkowski2003":
        qf = jamiolkowski2003_qc(dr, mean_effective_stress(sigma_v, sigma_h))
    elif correlation == "baldi1986_m":
        qf = baldi1986_qc_sigma_m(mean_effective_stress(sigma_v, sigma_h), dr)
    elif correlation == "baldi1986_v":
        qf = baldi1986_qc_sigma_v(sigma_v, dr)
    else:
        raise ValueError(f"correlation must be one of {_CORRELATIONS} (got {correlation!r})")

    if cf is None:
        if bc != 1:
            raise ValueError(
                f"no chamber-size correction is implemented for BC{bc}: the published "
                "corrections are for BC1 (for BC3 the effect has the opposite sense, CF < 1); "
                "pass cf explicitly"
            )
        if cf_method == "jamiolkowski2001":
            cf = cf_jamiolkowski2001(rd, dr)
        elif cf_method == "mayne_kulhawy1991":
            cf = cf_mayne_kulhawy1991(rd, dr)
        else:
            raise ValueError(f"cf_method must be one of {_CF_METHODS} (got {cf_method!r})")
    return _ret(_arr(qf) / _arr(cf))
