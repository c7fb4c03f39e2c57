"""Sphericity distributions of sand grains: measured per-grain values (bootstrap), a distribution fitted to
the measured moments (mean, std, skew), the presets of the measured sands, and a rank correlation with size.
Sphericity psi is the Wadell 3-D true sphericity in (0, 1] (dimensionless); see vcc.analysis.shape for what
the chamber and the element test make of it (rolling friction per grain)."""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import numpy as np

from vcc.io import csvmeta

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


def perimeter_to_true_sphericity(sp):
    """3-D true sphericity from 2-D perimeter sphericity: ``psi = 1.075 * S_P - 0.067`` (vectorised, [-]).

    No range check: S_P > 0.99256 gives psi > 1 and S_P < 0.0623 gives psi <= 0 (outside the regression).
    """
    out = SP_SLOPE * np.asarray(sp, dtype=float) + SP_INTERCEPT
    return float(out) if out.ndim == 0 else out
