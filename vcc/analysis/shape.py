"""Particle shape as per-particle rolling friction (Rorato et al., Itasca Symposium 2020; REFERENCE.md §1).

Spheres carry the grain shape through a rolling friction coefficient ``mu_r`` chosen per particle from the
grain's 3-D true sphericity ``psi``:

    mu_r = a * psi**b,       a = 0.1963, b = -8.982      (a sphere, psi = 1, gets mu_r = a)

with ``psi`` the Wadell true sphericity ``pi**(1/3) * (6 V)**(2/3) / S`` (area of the volume-equivalent sphere
over the grain area). The contact takes ``mu_r = min(mu_r_i, mu_r_j)`` (``contact_mu_r``), and the rolling
moment is capped at ``M* = mu_r * Rbar * F_n`` (see ``vcc.engine.contact.rolling``).

Units: ``psi``, ``S_P`` and ``mu_r`` are dimensionless; particle sizes (``sizes``) are diameters in any one
consistent length unit (only their order is used); ``size_correlation`` is a rank correlation (dimensionless).

Sphericity sources (each has ``sample(n, rng, sizes=None, size_correlation=0.0)`` returning ``psi`` in (0, 1]):

* ``EmpiricalSphericity`` -- measured per-grain values, resampled with replacement (bootstrap).
  ``EmpiricalSphericity.from_csv(path)`` reads 3-D true sphericity, ``from_perimeter_csv(path)`` reads the 2-D
  perimeter sphericity ``S_P = p_n / p`` (grain on its most stable plane) and converts it by
  ``psi = 1.075 * S_P - 0.067``.
* ``MomentSphericity(mean, std, skew)`` -- a bounded distribution fitted to the three moments (see its doc).
* ``PRESETS`` / ``preset(name)`` -- the measured moments of Hostun sand, Caicos ooids and Ottawa sand, and
  moments for Ticino sand derived from its calibrated rolling friction (0.35-0.45, see PRESETS).

CSV format (comma separated, UTF-8): blank lines and lines starting with ``#`` are skipped; the first other line
is a header naming the columns (case and surrounding spaces ignored); one grain per row. ``from_csv`` reads the
column ``psi`` (3-D true sphericity, in (0, 1]), ``from_perimeter_csv`` the column ``sp`` (2-D perimeter
sphericity, in (0, 1]); other columns (e.g. ``id,volume_mm3``) are ignored. Example::

    # Hostun sand, grains from one labelled uCT image
    id,psi
    1,0.8123
    2,0.7741

Size correlation: ``sample(..., sizes=d, size_correlation=rho_s)`` reorders the sampled ``psi`` values among the
particles (Gaussian copula on ranks) so that the Spearman rank correlation between ``psi`` and the particle
volume ``d**3`` is ``rho_s`` on average; the set of sampled values, hence the marginal of ``psi``, is unchanged.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from vcc.engine.simulation import ROTATION_MODES
from vcc.analysis.sphericity import (  # noqa: F401 (the sources are part of this module's API)
    _err, _finite_float, _check_psi, _as_rng, _check_n, _source, PRESETS, preset, EmpiricalSphericity, MomentSphericity, from_perimeter_csv, rank_correlation, perimeter_to_true_sphericity, HOSTUN_SIZE_CORRELATION, SP_SLOPE, SP_INTERCEPT)

__all__ = [
    "RollingFrictionLaw",
    "EmpiricalSphericity",
    "MomentSphericity",
    "PRESETS",
    "preset",
    "from_perimeter_csv",
    "perimeter_to_true_sphericity",
    "rank_correlation",
    "assign_rolling_friction",
    "contact_mu_r",
    "RotationPreset",
    "ROTATION_PRESETS",
    "rotation_preset",
    "single_value_mu_r",
    "expected_mu_r",
    "histogram_table",
    "plot_histograms",
]

# 2-D perimeter sphericity -> 3-D true sphericity (linear regression, Hostun + Caicos, REFERENCE §1)


# ---------------------------------------------------------------------------------------------------------
# shape -> rolling friction
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RollingFrictionLaw:
    """``mu_r = a * psi**b`` [-] for true sphericity ``psi`` in (0, 1] [-].

    Defaults are the calibration of Rorato et al. (Hostun sand + Caicos ooids, triaxial + grain rotations):
    a = 0.1963, b = -8.982. ``a`` > 0 is the sphere's value; ``b`` must be finite (b <= 0: rounder grains roll
    more easily).
    """

    a: float = 0.1963
    b: float = -8.982

    def __post_init__(self):
        a = _finite_float("RollingFrictionLaw", "a", self.a)
        b = _finite_float("RollingFrictionLaw", "b", self.b)
        if a <= 0.0:
            raise _err("RollingFrictionLaw", "a", self.a, "must be > 0 (mu_r of a sphere)")
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)

    def mu_r(self, psi):
        """Rolling friction coefficient [-]; vectorised (a scalar gives a float, an array an array)."""
        arr = np.asarray(psi, dtype=float)
        _check_psi("RollingFrictionLaw.mu_r", "psi", arr)
        out = self.a * np.power(arr, self.b)
        return float(out) if out.ndim == 0 else out

    __call__ = mu_r

    def psi(self, mu_r):
        """Inverse law: the sphericity giving ``mu_r`` (needs b != 0); vectorised."""
        if self.b == 0.0:
            raise _err("RollingFrictionLaw", "b", self.b, "must be non-zero to invert the law")
        arr = np.asarray(mu_r, dtype=float)
        if np.any(~np.isfinite(arr) | (arr <= 0.0)):
            raise ValueError(f"RollingFrictionLaw.psi: mu_r = {mu_r!r}: must be finite and > 0")
        out = np.power(arr / self.a, 1.0 / self.b)
        return float(out) if out.ndim == 0 else out


# ---------------------------------------------------------------------------------------------------------
# per-particle and per-contact rolling friction
# ---------------------------------------------------------------------------------------------------------
def assign_rolling_friction(n, source, law: RollingFrictionLaw | None = None, rng=None, sizes=None,
                            size_correlation: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Per-particle ``(psi, mu_r)`` arrays of length ``n`` [-].

    ``source``: a sphericity source (``.sample``) or a preset name; ``law``: default ``RollingFrictionLaw()``;
    ``sizes`` / ``size_correlation``: see ``sample``.
    """
    src = _source(source, "assign_rolling_friction")
    if law is None:
        law = RollingFrictionLaw()
    if not isinstance(law, RollingFrictionLaw):
        raise _err("assign_rolling_friction", "law", law, "must be a RollingFrictionLaw")
    psi = np.asarray(src.sample(n, rng, sizes=sizes, size_correlation=size_correlation), dtype=float)
    return psi, np.asarray(law.mu_r(psi), dtype=float).reshape(psi.shape)


def contact_mu_r(mu_r_i, mu_r_j):
    """Contact rolling friction = min(mu_r_i, mu_r_j) [-], vectorised; values must be >= 0 (inf allowed)."""
    a = np.asarray(mu_r_i, dtype=float)
    b = np.asarray(mu_r_j, dtype=float)
    for nm, x in (("mu_r_i", a), ("mu_r_j", b)):
        if np.any(np.isnan(x) | (x < 0.0)):
            raise ValueError(f"contact_mu_r: {nm} = {x!r}: must be >= 0 (not NaN)")
    out = np.minimum(a, b)
    return float(out) if out.ndim == 0 else out


# ---------------------------------------------------------------------------------------------------------
# rotation series of the VCC shape study
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RotationPreset:
    """One rotation series of the VCC parametric study.

    ``rotation_mode``: 'free' (mu_r = 0), 'fixed' (rotation inhibited; mu_r = inf, the engine should zero the
    angular velocities rather than rely on the cap) or 'resisted' (rolling resistance).
    ``mu_r_constant``: one mu_r for every particle ('resisted' single-value series; 0.0 for 'free'; None for
    'fixed' and for the variable series). ``sphericity_source``: preset name whose psi distribution gives mu_r
    per particle through the law (variable series), else None.
    """

    name: str
    rotation_mode: str
    mu_r_constant: float | None = None
    sphericity_source: str | None = None

    def __post_init__(self):
        o = "RotationPreset"
        if not isinstance(self.name, str) or not self.name:
            raise _err(o, "name", self.name, "must be a non-empty string")
        if self.rotation_mode not in ROTATION_MODES:
            raise _err(o, "rotation_mode", self.rotation_mode, f"allowed {tuple(ROTATION_MODES)}")
        c = self.mu_r_constant
        if c is not None:
            c = _finite_float(o, "mu_r_constant", c)
            object.__setattr__(self, "mu_r_constant", c)
        src = self.sphericity_source
        if src is not None and src not in PRESETS:
            raise _err(o, "sphericity_source", src, f"allowed None or one of {sorted(PRESETS)}")
        if self.rotation_mode == "free":
            if c is None:
                object.__setattr__(self, "mu_r_constant", 0.0)
            elif c != 0.0:
                raise _err(o, "mu_r_constant", c, "must be 0.0 or None for rotation_mode 'free'")
            if src is not None:
                raise _err(o, "sphericity_source", src, "must be None for rotation_mode 'free'")
        elif self.rotation_mode == "fixed":
            if c is not None:
                raise _err(o, "mu_r_constant", c, "must be None for rotation_mode 'fixed'")
            if src is not None:
                raise _err(o, "sphericity_source", src, "must be None for rotation_mode 'fixed'")
        else:
            if (c is None) == (src is None):
                raise _err(o, "mu_r_constant", c, "rotation_mode 'resisted' needs exactly one of mu_r_constant "
                                                  f"and sphericity_source (got sphericity_source = {src!r})")
            if c is not None and c <= 0.0:
                raise _err(o, "mu_r_constant", c, "must be > 0 for rotation_mode 'resisted'")

    @property
    def variable(self) -> bool:
        return self.sphericity_source is not None

    def assign(self, n, rng=None, law: RollingFrictionLaw | None = None, sizes=None,
               size_correlation: float = 0.0) -> tuple[np.ndarray | None, np.ndarray]:
        """Per-particle ``(psi, mu_r)``: psi is None unless the series is variable; mu_r is 0 ('free'),
        inf ('fixed'), the constant, or law(psi)."""
        n = _check_n("RotationPreset.assign", n)
        if self.variable:
            return assign_rolling_friction(n, self.sphericity_source, law, rng, sizes, size_correlation)
        if self.rotation_mode == "fixed":
            return None, np.full(n, np.inf)
        return None, np.full(n, float(self.mu_r_constant))


def expected_mu_r(source, law: RollingFrictionLaw | None = None, n: int = 1_000_000, rng=12345) -> float:
    """Mean per-particle mu_r = E[a psi^b] [-] of a sphericity source (a preset name or a source object).

    Exact for a MomentSphericity with lower = 0 (all presets): E[(U X)^b] = U^b B(alpha + b, beta)/B(alpha, beta),
    infinite when alpha + b <= 0; exact over the stored values for an EmpiricalSphericity; otherwise Monte Carlo
    with ``n`` draws.
    """
    src = _source(source, "expected_mu_r")
    law = RollingFrictionLaw() if law is None else law
    if isinstance(src, EmpiricalSphericity):
        return float(np.mean(law.mu_r(src.psi)))
    if isinstance(src, MomentSphericity) and src.params["lower"] == 0.0:
        p = src.params
        al, be, b = p["alpha"], p["beta"], law.b
        if al + b <= 0.0:
            return math.inf
        lg = math.lgamma(al + b) + math.lgamma(al + be) - math.lgamma(al) - math.lgamma(al + be + b)
        return float(law.a * p["upper"] ** b * math.exp(lg))
    _, mu = assign_rolling_friction(n, src, law, rng)
    return float(mu.mean())


def single_value_mu_r(source, law: RollingFrictionLaw | None = None, stat: str = "mean",
                      n: int = 1_000_000, rng=12345) -> float:
    """One representative mu_r [-] of a sphericity source (a preset name or a source object).

    ``stat``: 'mean' (default) -- the mean per-particle mu_r (``expected_mu_r``); 'at_mean_psi' -- law(mean psi),
    which needs only the measured mean; 'median' -- law(median psi) = median mu_r (Monte Carlo, ``n`` draws).
    By Jensen (psi^-8.982 is convex) 'mean' > 'at_mean_psi'; the mean also depends on the fitted lower tail.
    """
    src = _source(source, "single_value_mu_r")
    law = RollingFrictionLaw() if law is None else law
    if stat == "mean":
        return expected_mu_r(src, law, n, rng)
    if stat == "at_mean_psi":
        if isinstance(src, MomentSphericity):
            m = src.mean
        elif isinstance(src, EmpiricalSphericity):
            m = src.moments()["mean"]
        else:
            m = float(np.mean(src.sample(n, rng)))
        return float(law.mu_r(m))
    if stat == "median":
        _, mu = assign_rolling_friction(n, src, law, rng)
        return float(np.median(mu))
    raise _err("single_value_mu_r", "stat", stat, "allowed 'mean', 'at_mean_psi', 'median'")


# Single-value constants: the mean per-particle mu_r of the matching variable series (expected_mu_r of the
# fitted preset with the default law, exact), rounded to 3 digits. 'low' = rounded Caicos ooids, 'high' =
# angular Hostun sand (the two calibration sands of the law). The seed names the series (RR low/high, single/
# variable) but gives no values. For comparison: law(mean psi) = 0.342 / 1.167, median mu_r = 0.303 / 1.07.
MU_R_SINGLE_LOW = 0.387    # caicos: E[mu_r] = 0.38698
MU_R_SINGLE_HIGH = 1.62    # hostun: E[mu_r] = 1.6229

ROTATION_PRESETS: dict[str, RotationPreset] = {
    p.name: p for p in (
        RotationPreset("free", "free", 0.0, None),
        RotationPreset("fixed", "fixed", None, None),
        RotationPreset("single_low", "resisted", MU_R_SINGLE_LOW, None),
        RotationPreset("single_high", "resisted", MU_R_SINGLE_HIGH, None),
        RotationPreset("variable_low", "resisted", None, "caicos"),
        RotationPreset("variable_high", "resisted", None, "hostun"),
    )
}


def rotation_preset(name: str) -> RotationPreset:
    """One of ROTATION_PRESETS: 'free', 'fixed', 'single_low', 'single_high', 'variable_low', 'variable_high'."""
    if name not in ROTATION_PRESETS:
        raise ValueError(f"rotation preset name = {name!r}: allowed {list(ROTATION_PRESETS)}")
    return ROTATION_PRESETS[name]


# ---------------------------------------------------------------------------------------------------------
# histograms
# ---------------------------------------------------------------------------------------------------------
def _hist_inputs(psi, mu_r):
    psi = np.asarray(psi, dtype=float).ravel()
    mu = np.asarray(mu_r, dtype=float).ravel()
    if psi.size == 0:
        raise ValueError("histogram: psi is empty: need at least one value")
    _check_psi("histogram", "psi", psi)
    if np.any(np.isnan(mu) | (mu < 0.0)):
        raise ValueError("histogram: mu_r must be >= 0 (not NaN)")
    return psi, mu


def _mu_edges(mu_f: np.ndarray, bins: int, log: bool) -> np.ndarray:
    lo, hi = float(mu_f.min()), float(mu_f.max())
    if log and lo > 0.0 and hi > lo:
        return np.geomspace(lo, hi, bins + 1)
    if hi <= lo:
        lo, hi = lo - 0.5, hi + 0.5
    return np.linspace(lo, hi, bins + 1)


def histogram_table(psi, mu_r, bins=20, log_mu_r: bool = True) -> dict:
    """Histogram counts of psi and mu_r.

    ``bins``: an int (both), a pair (psi bins, mu_r bins), each an int or an array of edges. Integer mu_r bins
    are log-spaced between the finite min and max when ``log_mu_r`` (mu_r spans decades). Returns a dict of
    arrays ``psi_edges``, ``psi_counts``, ``mu_r_edges``, ``mu_r_counts`` and the int ``mu_r_nonfinite`` (inf
    values, not in the counts).
    """
    psi, mu = _hist_inputs(psi, mu_r)
    bp, bm = bins if isinstance(bins, tuple) else (bins, bins)
    pc, pe = np.histogram(psi, bins=bp)
    mu_f = mu[np.isfinite(mu)]
    if mu_f.size:
        if isinstance(bm, (int, np.integer)):
            bm = _mu_edges(mu_f, int(bm), log_mu_r)
        mc, me = np.histogram(mu_f, bins=bm)
    else:
        mc, me = np.zeros(0, dtype=int), np.zeros(0)
    return {"psi_edges": pe, "psi_counts": pc, "mu_r_edges": me, "mu_r_counts": mc,
            "mu_r_nonfinite": int(mu.size - mu_f.size)}


def plot_histograms(psi, mu_r, path_png, bins=40, log_mu_r: bool = True, title: str | None = None):
    """Write a PNG with the histograms of psi (left) and mu_r (right, log axis when ``log_mu_r``).

    Uses matplotlib's Agg canvas without touching the global backend; returns the path.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t = histogram_table(psi, mu_r, bins=bins, log_mu_r=log_mu_r)
    fig = Figure(figsize=(9.0, 3.6), dpi=110)
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(1, 2)
    ax1.stairs(t["psi_counts"], t["psi_edges"], fill=True, alpha=0.7)
    ax1.set_xlabel(r"true sphericity $\psi$ [-]")
    ax1.set_ylabel("particles")
    if t["mu_r_counts"].size:
        ax2.stairs(t["mu_r_counts"], t["mu_r_edges"], fill=True, alpha=0.7, color="tab:orange")
        e = t["mu_r_edges"]
        if log_mu_r and e[0] > 0 and e[-1] > e[0] and np.allclose(np.diff(np.log(e)), np.log(e[1] / e[0])):
            ax2.set_xscale("log")
    ax2.set_xlabel(r"rolling friction $\mu_r$ [-]")
    if t["mu_r_nonfinite"]:
        ax2.set_title(f"{t['mu_r_nonfinite']} infinite values not shown", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path_png = os.fspath(path_png)
    fig.savefig(path_png)
    return path_png
