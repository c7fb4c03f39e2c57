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
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import numpy as np

from vcc.engine.simulation import ROTATION_MODES
from vcc.io import csvmeta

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
SP_SLOPE = 1.075
SP_INTERCEPT = -0.067


# ---------------------------------------------------------------------------------------------------------
# validation helpers
# ---------------------------------------------------------------------------------------------------------
def _err(owner: str, name: str, value, allowed: str) -> ValueError:
    return ValueError(f"{owner}.{name} = {value!r}: {allowed}")


def _finite_float(owner: str, name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise _err(owner, name, value, "must be a real number") from None
    if not math.isfinite(v):
        raise _err(owner, name, value, "must be finite")
    return v


def _check_psi(owner: str, name: str, psi: np.ndarray) -> None:
    """psi must be finite and in (0, 1]."""
    bad = ~(np.isfinite(psi) & (psi > 0.0) & (psi <= 1.0))
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        v = psi.flat[i]
        raise ValueError(f"{owner}.{name}[{i}] = {v!r}: sphericity must be in (0, 1] "
                         f"({int(bad.sum())} value(s) out of range)")


def _as_rng(rng) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, (int, np.integer)):
        return np.random.default_rng(rng)
    raise ValueError(f"rng = {rng!r}: must be a numpy.random.Generator, an int seed or None")


def _check_n(owner: str, n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise _err(owner, "n", n, "must be an integer >= 0")
    return int(n)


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


def perimeter_to_true_sphericity(sp):
    """3-D true sphericity from 2-D perimeter sphericity: ``psi = 1.075 * S_P - 0.067`` (vectorised, [-]).

    No range check: S_P > 0.99256 gives psi > 1 and S_P < 0.0623 gives psi <= 0 (outside the regression).
    """
    out = SP_SLOPE * np.asarray(sp, dtype=float) + SP_INTERCEPT
    return float(out) if out.ndim == 0 else out


# ---------------------------------------------------------------------------------------------------------
# size correlation (Gaussian copula on ranks)
# ---------------------------------------------------------------------------------------------------------
def _ranks(x: np.ndarray) -> np.ndarray:
    """Average ranks (0-based; ties share the mean rank)."""
    x = np.asarray(x, dtype=float)
    order = np.argsort(x, kind="mergesort")
    xs = x[order]
    r = np.empty(x.size, dtype=float)
    # boundaries of tie groups
    starts = np.flatnonzero(np.r_[True, xs[1:] != xs[:-1]])
    ends = np.r_[starts[1:], x.size]
    avg = 0.5 * (starts + ends - 1)
    r[order] = np.repeat(avg, ends - starts)
    return r


def rank_correlation(x, y) -> float:
    """Spearman rank correlation (Pearson correlation of the average ranks) of two 1-D arrays."""
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if x.size != y.size or x.size < 2:
        raise ValueError(f"rank_correlation: sizes {x.size} and {y.size}: need two arrays of equal length >= 2")
    rx, ry = _ranks(x), _ranks(y)
    rx -= rx.mean()
    ry -= ry.mean()
    den = math.sqrt(float(rx @ rx) * float(ry @ ry))
    return float(rx @ ry) / den if den > 0.0 else 0.0


def _correlate_with_size(psi: np.ndarray, sizes, rho_s: float, rng: np.random.Generator,
                         owner: str) -> np.ndarray:
    """Permute ``psi`` so that its Spearman correlation with ``sizes**3`` is ``rho_s`` in expectation.

    Gaussian copula: z_v = normal scores of the volume ranks, w = rho z_v + sqrt(1 - rho^2) e with the latent
    Pearson rho = 2 sin(pi rho_s / 6) (Spearman of a bivariate normal is (6/pi) asin(rho/2)); the i-th particle
    gets the sampled psi whose rank equals the rank of w_i. Equal sizes are ordered at random.
    """
    n = psi.size
    d = np.asarray(sizes, dtype=float).ravel()
    if d.size != n:
        raise _err(owner, "sizes", f"<{d.size} values>", f"must hold one diameter per particle (n = {n})")
    if np.any(~np.isfinite(d) | (d <= 0.0)):
        raise _err(owner, "sizes", "<array>", "diameters must be finite and > 0")
    if rho_s == 0.0 or n < 2:
        return psi
    vol = d ** 3
    # rank of the volume, ties broken at random
    order_v = np.lexsort((rng.random(n), vol))
    z = np.sort(rng.standard_normal(n))          # normal scores without an inverse CDF
    z_v = np.empty(n)
    z_v[order_v] = z
    rho = 2.0 * math.sin(math.pi * rho_s / 6.0)
    w = rho * z_v + math.sqrt(max(0.0, 1.0 - rho * rho)) * rng.standard_normal(n)
    out = np.empty(n)
    out[np.argsort(w, kind="stable")] = np.sort(psi)
    return out


class _SamplerMixin:
    """``sample(n, rng, sizes=None, size_correlation=0.0)`` on top of ``_draw(n, rng)``."""

    def _draw(self, n: int, rng: np.random.Generator) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def sample(self, n, rng=None, sizes=None, size_correlation: float = 0.0) -> np.ndarray:
        """``n`` sphericities in (0, 1] [-], independent draws from this source's distribution.

        ``sizes``: particle diameters (length n, > 0, any unit). With ``size_correlation`` = rho_s in [-1, 1]
        the values are assigned so that the Spearman rank correlation between psi and the volume d**3 is
        rho_s (Hostun sand: -0.26); the marginal of psi is unchanged. Without ``sizes`` only rho_s = 0 is
        allowed.
        """
        owner = f"{type(self).__name__}.sample"
        n = _check_n(owner, n)
        rho_s = _finite_float(owner, "size_correlation", size_correlation)
        if not -1.0 <= rho_s <= 1.0:
            raise _err(owner, "size_correlation", size_correlation, "must be in [-1, 1]")
        if rho_s != 0.0 and sizes is None:
            raise _err(owner, "size_correlation", size_correlation, "needs sizes (particle diameters)")
        rng = _as_rng(rng)
        psi = self._draw(n, rng)
        if sizes is not None:
            psi = _correlate_with_size(psi, sizes, rho_s, rng, owner)
        return psi


# ---------------------------------------------------------------------------------------------------------
# empirical sphericity (measured grains)
# ---------------------------------------------------------------------------------------------------------
def _read_column(path, column: str, owner: str) -> tuple[np.ndarray, np.ndarray]:
    """Values of ``column`` and their 1-based file line numbers (the file read by vcc.io.csvmeta)."""
    path = os.fspath(path)
    try:
        t = csvmeta.read(path, strict_meta=False)
    except csvmeta.CSVMetaError as exc:
        if exc.line is None:    # no header line
            raise ValueError(f"{owner}: {path}: empty file (allowed: a header line with a {column!r} column, "
                             f"then one row per grain)") from None
        raise ValueError(f"{owner}: {exc}") from None
    col = t.index(column)
    if col is None:
        raise ValueError(f"{owner}: {path} line {t.header_line}: header {[c.text for c in t.header]!r} has no "
                         f"column {column!r} (allowed: a header line naming a {column!r} column)")
    values, lines = [], []
    for line, cells in t.rows:
        if all(c == "" for c in cells):
            continue
        if col >= len(cells) or cells[col] == "":
            raise ValueError(f"{owner}: {path} line {line}: column {column!r} is missing (row {cells!r})")
        try:
            values.append(csvmeta.number(cells[col], path, line, col + 1, column))
        except csvmeta.CSVMetaError as exc:
            raise ValueError(f"{owner}: {exc}") from None
        lines.append(line)
    if not values:
        raise ValueError(f"{owner}: {path}: no data rows after the header (need at least one grain)")
    return np.asarray(values, dtype=float), np.asarray(lines, dtype=int)


@dataclass(frozen=True, eq=False)
class EmpiricalSphericity(_SamplerMixin):
    """Measured per-grain 3-D true sphericities [-], resampled with replacement.

    ``psi``: 1-D array-like of values in (0, 1] (stored as a read-only float array). ``name``: label.
    """

    psi: np.ndarray
    name: str = "empirical"

    def __post_init__(self):
        try:
            if isinstance(self.psi, (str, bytes)):
                raise TypeError
            arr = np.array(self.psi, dtype=float).ravel()
        except (TypeError, ValueError):
            raise _err("EmpiricalSphericity", "psi", self.psi, "must be an array of numbers") from None
        if arr.size == 0:
            raise _err("EmpiricalSphericity", "psi", "[]", "must hold at least one value")
        _check_psi("EmpiricalSphericity", "psi", arr)
        arr.setflags(write=False)
        object.__setattr__(self, "psi", arr)
        if not isinstance(self.name, str):
            raise _err("EmpiricalSphericity", "name", self.name, "must be a string")

    @classmethod
    def from_csv(cls, path, column: str = "psi", name: str | None = None) -> "EmpiricalSphericity":
        """Read 3-D true sphericities from ``column`` (default ``psi``) of a CSV file (see module doc).

        Raises ValueError naming the line for a non-numeric value or psi outside (0, 1], and for an empty file.
        """
        owner = "EmpiricalSphericity.from_csv"
        vals, lines = _read_column(path, column, owner)
        bad = ~((vals > 0.0) & (vals <= 1.0))
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{owner}: {os.fspath(path)} line {lines[i]}: {column} = {vals[i]!r}: "
                             f"true sphericity must be in (0, 1]")
        return cls(vals, name=name if name is not None else os.path.basename(os.fspath(path)))

    @classmethod
    def from_perimeter_csv(cls, path, column: str = "sp", name: str | None = None,
                           clip_to_one: bool = False) -> "EmpiricalSphericity":
        """Read 2-D perimeter sphericities S_P from ``column`` (default ``sp``), convert by
        ``psi = 1.075 S_P - 0.067``.

        S_P must be in (0, 1] and the converted psi in (0, 1] (the regression gives psi > 1 for S_P > 0.99256);
        otherwise ValueError naming the line. ``clip_to_one=True`` instead sets such psi to 1.0.
        """
        owner = "EmpiricalSphericity.from_perimeter_csv"
        vals, lines = _read_column(path, column, owner)
        p = os.fspath(path)
        bad = ~((vals > 0.0) & (vals <= 1.0))
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{owner}: {p} line {lines[i]}: {column} = {vals[i]!r}: "
                             f"perimeter sphericity must be in (0, 1]")
        psi = perimeter_to_true_sphericity(vals)
        psi = np.atleast_1d(psi)
        if clip_to_one:
            psi = np.minimum(psi, 1.0)
        bad = ~((psi > 0.0) & (psi <= 1.0))
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{owner}: {p} line {lines[i]}: {column} = {vals[i]!r} gives "
                             f"psi = 1.075*S_P - 0.067 = {psi[i]!r}: psi must be in (0, 1] "
                             f"(S_P in (0.0623, 0.99256]; or pass clip_to_one=True)")
        return cls(psi, name=name if name is not None else os.path.basename(p))

    def moments(self) -> dict:
        """Mean, (population) standard deviation and skewness of the stored values."""
        return _moments(self.psi)

    def _draw(self, n, rng):
        return rng.choice(self.psi, size=n, replace=True).astype(float)


def from_perimeter_csv(path, column: str = "sp", name: str | None = None,
                       clip_to_one: bool = False) -> EmpiricalSphericity:
    """Same as ``EmpiricalSphericity.from_perimeter_csv``."""
    return EmpiricalSphericity.from_perimeter_csv(path, column=column, name=name, clip_to_one=clip_to_one)


def _moments(x) -> dict:
    x = np.asarray(x, dtype=float)
    m = float(x.mean())
    d = x - m
    v = float(np.mean(d * d))
    s = math.sqrt(v)
    g = float(np.mean(d ** 3)) / s ** 3 if s > 0.0 else 0.0
    return {"mean": m, "std": s, "skew": g}


# ---------------------------------------------------------------------------------------------------------
# moment-fitted sphericity distribution
# ---------------------------------------------------------------------------------------------------------
def _beta_from_alpha(alpha: float, r: float) -> float:
    """beta with (1 - mean)/std = r for a Beta(alpha, beta): root of beta^2 + beta(alpha+1) - r^2 alpha = 0."""
    q = alpha + 1.0
    return 2.0 * r * r * alpha / (q + math.sqrt(q * q + 4.0 * r * r * alpha))


def _beta_skew(a: float, b: float) -> float:
    return 2.0 * (b - a) * math.sqrt(a + b + 1.0) / ((a + b + 2.0) * math.sqrt(a * b))


def _fit_beta_at_upper(r: float, g: float):
    """Beta(alpha, beta) with (1 - mean)/std = r and skewness g, or None when g is outside
    (-2/r, (r^2 - 1)/r), the range such a beta covers (alpha -> inf and alpha -> 0)."""
    if not -2.0 / r < g < (r * r - 1.0) / r:
        return None
    # bisection in log(alpha): the skewness decreases monotonically in alpha
    lo, hi = math.log(1e-12), math.log(1e15)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        a = math.exp(mid)
        if _beta_skew(a, _beta_from_alpha(a, r)) > g:
            lo = mid
        else:
            hi = mid
    a = math.exp(0.5 * (lo + hi))
    return a, _beta_from_alpha(a, r)


def _beta_std(a: float, b: float) -> float:
    return math.sqrt(a * b / ((a + b) ** 2 * (a + b + 1.0)))


@dataclass(frozen=True)
class MomentSphericity(_SamplerMixin):
    """Bounded distribution of psi in (0, 1] with a given mean, standard deviation and skewness [-].

    A four-parameter beta (Pearson type I), ``psi = lower + (upper - lower) X``, ``X ~ Beta(alpha, beta)``,
    with one bound pinned so that the three moments fix the other three parameters:

    * ``upper = 1`` and ``lower >= 0`` when that fits (moderate skew): the grains reach the sphere;
    * otherwise ``lower = 0`` and ``upper < 1`` (strong left skew): a beta on [lower, 1] cannot be more
      left-skewed than -2 std/(1 - mean) (its gamma limit, reached only with lower -> -inf), and one with
      lower >= 0 even less. All three measured sands (Hostun, Caicos, Ottawa) are in this case.

    Together the two cases cover every skewness a distribution on [0, 1] with this mean and std can have,
    the open interval (-(q^2 - 1)/q, (r^2 - 1)/r) with q = mean/std, r = (1 - mean)/std (two-point limits);
    outside it: ValueError. ``family`` ('beta') and ``params`` (lower, upper, alpha, beta) are set by the fit.
    Draws of exactly 0 (possible in floating point only) are redrawn.
    """

    mean: float
    std: float
    skew: float
    name: str = "moments"
    family: str = field(init=False, default="")
    params: Mapping[str, float] = field(init=False, default=None, compare=False)

    def __post_init__(self):
        o = "MomentSphericity"
        m = _finite_float(o, "mean", self.mean)
        s = _finite_float(o, "std", self.std)
        g = _finite_float(o, "skew", self.skew)
        if not 0.0 < m < 1.0:
            raise _err(o, "mean", self.mean, "must be in (0, 1)")
        if not s > 0.0:
            raise _err(o, "std", self.std, "must be > 0")
        if s * s >= m * (1.0 - m):
            raise _err(o, "std", self.std, f"too large for a distribution on (0, 1] with mean {m} "
                                           f"(need std < sqrt(mean (1 - mean)) = {math.sqrt(m * (1 - m)):.4g})")
        if not isinstance(self.name, str):
            raise _err(o, "name", self.name, "must be a string")
        for k, v in (("mean", m), ("std", s), ("skew", g)):
            object.__setattr__(self, k, v)
        r, q = (1.0 - m) / s, m / s
        params = None
        fit = _fit_beta_at_upper(r, g)                      # upper bound at 1
        if fit is not None:
            a, b = fit
            lower = 1.0 - s / _beta_std(a, b)
            if lower >= 0.0:
                params = {"lower": lower, "upper": 1.0, "alpha": a, "beta": b}
        if params is None:
            fit = _fit_beta_at_upper(q, -g)                 # lower bound at 0: mirror 1 - psi/upper
            if fit is not None:
                b, a = fit
                upper = s / _beta_std(a, b)
                if upper <= 1.0 + 1e-12:
                    params = {"lower": 0.0, "upper": min(upper, 1.0), "alpha": a, "beta": b}
        if params is None:
            raise _err(o, "skew", self.skew,
                       f"cannot be reached by a distribution on [0, 1] with mean {m} and std {s} "
                       f"(allowed: {-(q * q - 1) / q:.4g} < skew < {(r * r - 1) / r:.4g})")
        object.__setattr__(self, "family", "beta")
        object.__setattr__(self, "params", MappingProxyType(params))

    def fitted_moments(self) -> dict:
        """Analytic mean, std and skewness of the fitted distribution."""
        p = self.params
        a, b, lo, hi = p["alpha"], p["beta"], p["lower"], p["upper"]
        w = hi - lo
        return {"mean": lo + w * a / (a + b), "std": w * _beta_std(a, b), "skew": _beta_skew(a, b)}

    def support(self) -> tuple[float, float]:
        """(lower, upper) bounds of psi."""
        return (self.params["lower"], self.params["upper"])

    def fit_report(self, n_samples: int | None = None, rng=None) -> dict:
        """Target vs achieved mean, std and skew.

        ``achieved``: analytic moments of the fitted distribution. With ``n_samples`` also ``sampled``: sample
        moments of that many draws (``rng``: Generator or seed). Also ``family`` and ``params``.
        """
        rep = {
            "name": self.name,
            "family": self.family,
            "params": dict(self.params),
            "target": {"mean": self.mean, "std": self.std, "skew": self.skew},
            "achieved": self.fitted_moments(),
        }
        if n_samples is not None:
            rep["sampled"] = _moments(self.sample(n_samples, rng))
        return rep

    def _draw(self, n, rng):
        p = self.params
        lo, w = p["lower"], p["upper"] - p["lower"]
        out = np.empty(n)
        filled = 0
        while filled < n:
            x = lo + w * rng.beta(p["alpha"], p["beta"], size=n - filled)
            x = x[x > 0.0]
            out[filled:filled + x.size] = x
            filled += x.size
        return np.minimum(out, p["upper"])


# measured 3-D true sphericity of grains (mean, std, skew), Rorato et al. (REFERENCE §1)
PRESETS: dict[str, tuple[float, float, float]] = {
    "hostun": (0.82, 0.06, -0.75),
    "caicos": (0.94, 0.04, -1.89),
    "ottawa": (0.88, 0.05, -1.55),
    # Ticino sand: no measured psi in the seeds; its DEM calibration (seed 000, the Ticino sample, 6,713
    # balls) gives rolling friction between 0.35 and 0.45. Inverting mu_r = 0.1963 psi^-8.982 over that range:
    # psi in [0.9118, 0.9377]. Moments: mean = the middle of it, 0.925; std = a quarter of its width, 0.0065
    # (about 95 % of the grains inside); skew 0 (nothing says which side is longer). DERIVED, not measured.
    "ticino": (0.925, 0.0065, 0.0),
}
# Hostun sand: psi vs grain volume correlation (REFERENCE §1); used here as a rank correlation
HOSTUN_SIZE_CORRELATION = -0.26


def preset(name: str) -> MomentSphericity:
    """MomentSphericity of a sand: 'hostun', 'caicos', 'ottawa' (measured) or 'ticino' (derived)."""
    key = str(name).strip().lower()
    if key not in PRESETS:
        raise ValueError(f"preset name = {name!r}: allowed {sorted(PRESETS)}")
    m, s, g = PRESETS[key]
    return MomentSphericity(m, s, g, name=key)


def _source(source, owner: str):
    if isinstance(source, str):
        return preset(source)
    if not hasattr(source, "sample"):
        raise _err(owner, "source", source, "must be a sphericity source (with .sample) or a preset name "
                                            f"{sorted(PRESETS)}")
    return source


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
