"""Calibration of the triaxial DEM element against a measured curve: sliding friction (and the rolling law).

As in the seeds (Rorato et al. 2020, REFERENCE.md sec. 1): the sample and the shape-to-rolling-friction law
are given, the sliding friction mu is fitted "by trial and error" to the measured stress-strain and volumetric
curves; with rotation data (mean rotation in the shear band) the rolling law's a, b can be fitted too.

Misfit. Simulation and measurement are compared on a common axial-strain grid (``n_grid`` points over the
part of the measured range the simulation covers): for each observable X in (q/p, eps_v[, rotation]) the
normalised RMS difference r_X = rms(X_sim - X_meas) / scale_X, scale_X = max |X_meas| on the grid (a misfit of
0.1 is a 10 % error of the curve's size); misfit = sqrt(mean over X of r_X^2) [-].

Search. One parameter: its signed residual (mean of (q/p_sim - q/p_meas) / scale; for rolling_a / rolling_b /
mu_r the band rotation's when the measurement has one) is monotone in it; the two bounds bracket the root,
Illinois regula falsi (a secant kept inside the bracket) narrows it, stopping at ``max_runs`` runs, when the
bracket is narrower than ``xtol``, or when the residual is below ``rtol``. A bracket that does not change
sign ends at the better bound (reported: ``converged = False``). Several parameters: one sweep of the same
search per parameter in the order given, each with its share of the runs (coordinate descent).

Measured curve CSV (``read_measured``): UTF-8, comma separated; lines starting with ``#`` are comments or
``# key = value [unit]`` metadata (kept in ``MeasuredCurve.meta``); the first other line is the header, one
row per record (vcc.io.csvmeta reads the format). Columns (case-insensitive; an optional unit in brackets, e.g.
``q [kPa]``; strains in [-] or [%]):

    eps_a      axial strain [-], compression positive           (alias axial_strain)
    q          deviator stress [Pa] (any pressure unit: Pa, kPa, MPa, ...)
    p          mean stress [Pa]       -- or --  sigma3  lateral stress [Pa]   (p = sigma3 + q/3)
    eps_v      volumetric strain [-], compression positive (dilation < 0)   (alias volumetric_strain)
    rotation   optional: mean rotation of the grains in the shear band [rad] (any angle unit: rad, deg)
               (alias rotation_band)

so a ``TriaxialResult.to_csv`` file reads as a measurement. Every bad value is an error naming its line and
column.
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field, replace

import numpy as np

from vcc.element.result import TriaxialResult
from vcc.element.run import run_triaxial
from vcc.element.spec import TriaxialSpec
from vcc.io import csvmeta
from vcc.io.csvmeta import CSVMetaError

__all__ = ["MeasuredCurve", "read_measured", "misfit", "calibrate", "CalibrationResult", "CalibrationRun",
           "DEFAULT_BOUNDS"]

# parameter -> (default bounds, default xtol); all dimensionless
DEFAULT_BOUNDS = {
    "friction": ((0.2, 0.9), 0.005),
    "rolling_a": ((0.05, 0.6), 0.005),
    "rolling_b": ((-15.0, -3.0), 0.1),
    "mu_r": ((0.02, 2.0), 0.005),
}
# column -> kind of its unit (vcc.io.csvmeta.unit_factor): strains dimensionless ([-] or [%]), stresses in any
# pressure unit, the band rotation in any angle unit
_KINDS = {"q": "pressure", "p": "pressure", "sigma3": "pressure", "rotation": "angle", "eps_a": "number",
          "eps_v": "number"}
_ALIASES = {"axial_strain": "eps_a", "volumetric_strain": "eps_v", "rotation_band": "rotation"}


# =========================================================================================================
# measured curves
# =========================================================================================================
@dataclass(frozen=True, eq=False)
class MeasuredCurve:
    """A measured drained triaxial curve (compression positive)."""

    eps_a: np.ndarray                  # axial strain [-]
    stress_ratio: np.ndarray           # q/p [-]
    eps_v: np.ndarray                  # volumetric strain [-] (dilation < 0)
    q: np.ndarray | None = None        # [Pa]
    p: np.ndarray | None = None        # [Pa]
    rotation: np.ndarray | None = None  # mean rotation in the shear band [rad]
    meta: dict = field(default_factory=dict)
    source: str = "<arrays>"

    def __post_init__(self):
        n = len(self.eps_a)
        for name in ("eps_a", "stress_ratio", "eps_v", "q", "p", "rotation"):
            v = getattr(self, name)
            if v is None:
                continue
            a = np.asarray(v, float)
            if a.shape != (n,):
                raise ValueError(f"MeasuredCurve.{name} has shape {a.shape}, which is not allowed: ({n},) like eps_a")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"MeasuredCurve.{name} = {a!r} is not allowed: finite values only")
            object.__setattr__(self, name, a)
        if n < 3:
            raise ValueError(f"MeasuredCurve.eps_a has {n} points, which is not allowed: at least 3 records")
        if np.any(np.diff(self.eps_a) < 0):
            raise ValueError("MeasuredCurve.eps_a is not allowed to decrease: one monotonic loading branch, "
                             "compression positive")
        if self.eps_a[-1] <= 0:
            raise ValueError(f"MeasuredCurve.eps_a ends at {self.eps_a[-1]!r}, which is not allowed: axial "
                             "compression is positive (geomechanics convention)")

    @classmethod
    def from_result(cls, r: TriaxialResult, rotation: bool = True) -> "MeasuredCurve":
        """A simulated test as a measurement (for synthetic calibration checks)."""
        rot = r.rotation_band if rotation and np.all(np.isfinite(r.rotation_band)) else None
        return cls(r.axial_strain, r.stress_ratio, r.volumetric_strain, r.q, r.p, rot,
                   {"source": "vcc.element.triaxial", "label": r.label}, f"<TriaxialResult {r.label}>")


def read_measured(path) -> MeasuredCurve:
    """Read a measured triaxial curve (CSV, see the module docstring; vcc.io.csvmeta reads the format); errors
    name line and column. Columns other than eps_a, q, p / sigma3, eps_v, rotation are ignored."""
    path = os.fspath(path)
    t = csvmeta.read(path, strict_meta=False)
    meta = {k: e.text for k, e in t.meta.items()}
    cols = {}
    for c in t.header:
        name = _ALIASES.get(c.name, c.name)
        if name not in _KINDS:
            continue                       # other columns are ignored
        if name in cols:
            raise CSVMetaError(path, t.header_line, c.column, f"{c.text!r} repeats column {name!r}")
        try:
            scale = csvmeta.unit_factor(c.unit, _KINDS[name]) if c.unit is not None else 1.0
        except ValueError as exc:
            raise CSVMetaError(path, t.header_line, c.column, f"{exc} (column {name!r})") from None
        cols[name] = (c.column - 1, scale)
    header = [c.text for c in t.header]
    missing = [c for c in ("eps_a", "q", "eps_v") if c not in cols]
    if "p" not in cols and "sigma3" not in cols:
        missing.append("p or sigma3")
    if missing:
        raise CSVMetaError(path, t.header_line, None, f"header {header} lacks the column(s) {missing} (needed: "
                           "eps_a, q, p or sigma3, eps_v; optional rotation)")
    rows = []
    for lineno, cells in t.rows:
        if len(cells) != len(header):
            raise CSVMetaError(path, lineno, None, f"{len(cells)} values, the header (line of {header[0]!r}...) "
                               f"has {len(header)} columns")
        row = {name: csvmeta.number(cells[j], path, lineno, j + 1, header[j]) * scale
               for name, (j, scale) in cols.items()}
        if "p" in row and row["p"] <= 0:
            j = cols["p"][0]
            raise CSVMetaError(path, lineno, j + 1, f"p = {cells[j]} must be > 0", header[j])
        if "p" not in row:
            row["p"] = row["sigma3"] + row["q"] / 3.0
            if row["p"] <= 0:
                j = cols["sigma3"][0]
                raise CSVMetaError(path, lineno, j + 1, f"sigma3 + q/3 = {row['p']!r} must be > 0 (compression "
                                   "positive)", header[j])
        if rows and row["eps_a"] < rows[-1][1]["eps_a"]:
            j = cols["eps_a"][0]
            raise CSVMetaError(path, lineno, j + 1, f"eps_a = {cells[j]} is below the previous "
                               f"{rows[-1][1]['eps_a']!r}: one loading branch, compression positive", header[j])
        rows.append((lineno, row))
    if len(rows) < 3:
        raise CSVMetaError(path, None, None, f"{len(rows)} data rows; at least 3 are needed")

    def col(name):
        return np.array([r[name] for _, r in rows])
    q, p = col("q"), col("p")
    rot = col("rotation") if "rotation" in cols else None
    try:
        return MeasuredCurve(col("eps_a"), q / p, col("eps_v"), q, p, rot, meta, path)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


# =========================================================================================================
# misfit
# =========================================================================================================
def _grid(measured: MeasuredCurve, result: TriaxialResult, n_grid: int) -> np.ndarray:
    hi = min(float(measured.eps_a[-1]), float(result.axial_strain[-1]))
    lo = max(float(measured.eps_a[0]), float(result.axial_strain[0]))
    if not hi > lo:
        raise ValueError(f"the simulation (eps_a to {result.axial_strain[-1]:.4g}) and the measurement "
                         f"({measured.eps_a[0]:.4g}-{measured.eps_a[-1]:.4g}) share no axial-strain range")
    return np.linspace(lo, hi, n_grid)


def misfit(measured: MeasuredCurve, result: TriaxialResult, n_grid: int = 60, use_rotation: bool = True) -> dict:
    """{'misfit', 'parts': {observable: normalised rms}, 'signed': {observable: normalised mean difference}}."""
    g = _grid(measured, result, n_grid)
    pairs = {"stress_ratio": (result.stress_ratio, measured.stress_ratio),
             "eps_v": (result.volumetric_strain, measured.eps_v)}
    if use_rotation and measured.rotation is not None and np.all(np.isfinite(result.rotation_band)):
        pairs["rotation"] = (result.rotation_band, measured.rotation)
    parts, signed = {}, {}
    for name, (sim, meas) in pairs.items():
        s = np.interp(g, result.axial_strain, sim)
        m = np.interp(g, measured.eps_a, meas)
        scale = max(float(np.max(np.abs(m))), 1e-12)
        parts[name] = float(np.sqrt(np.mean((s - m) ** 2)) / scale)
        signed[name] = float(np.mean(s - m) / scale)
    return {"misfit": float(math.sqrt(np.mean([v * v for v in parts.values()]))), "parts": parts, "signed": signed}


# =========================================================================================================
# calibration
# =========================================================================================================
@dataclass(frozen=True)
class CalibrationRun:
    """One simulation of the search."""

    params: dict          # the fitted parameters' values of this run [-]
    misfit: float         # [-]
    parts: dict           # normalised rms per observable [-]
    residual: float       # the signed residual the search drives to zero [-]
    peak_stress_ratio: float
    seconds: float


@dataclass(eq=False)
class CalibrationResult:
    """What :func:`calibrate` found."""

    fitted: dict                  # parameter -> value [-]
    misfit: float                 # of the best run [-]
    parts: dict                   # its normalised rms per observable [-]
    runs: list                    # CalibrationRun, in the order made
    converged: bool               # every parameter's search bracketed a root and met xtol or rtol
    best: TriaxialResult          # the best run's result
    spec: TriaxialSpec            # the spec with the fitted values
    seconds: float = 0.0

    @property
    def n_runs(self) -> int:
        return len(self.runs)

    def summary(self) -> str:
        fit = ", ".join(f"{k} = {v:.4g}" for k, v in self.fitted.items())
        parts = ", ".join(f"{k} {v:.3f}" for k, v in self.parts.items())
        lines = [f"calibration: {fit}; misfit {self.misfit:.4f} ({parts}); {self.n_runs} runs, "
                 f"{'converged' if self.converged else 'NOT converged'}, {self.seconds:.1f} s"]
        for k, r in enumerate(self.runs):
            lines.append(f"  run {k + 1}: " + ", ".join(f"{a} = {b:.4g}" for a, b in r.params.items())
                         + f"  misfit {r.misfit:.4f}  residual {r.residual:+.4f}  peak q/p {r.peak_stress_ratio:.3f}")
        return "\n".join(lines)

    def to_json(self) -> dict:
        return {"fitted": self.fitted, "misfit": self.misfit, "parts": self.parts, "converged": self.converged,
                "n_runs": self.n_runs, "seconds": self.seconds,
                "runs": [{"params": r.params, "misfit": r.misfit, "parts": r.parts, "residual": r.residual,
                          "peak_stress_ratio": r.peak_stress_ratio, "seconds": r.seconds} for r in self.runs]}


def _fail(name, value, allowed):
    raise ValueError(f"calibrate {name} = {value!r} is not allowed: {allowed}")


def calibrate(measured, spec: TriaxialSpec, fit=("friction",), bounds=None, max_runs: int = 8, xtol=None,
              rtol: float = 2e-3, n_grid: int = 60, domain=None, progress=None) -> CalibrationResult:
    """Fit ``fit`` (of 'friction', 'rolling_a', 'rolling_b', 'mu_r') of ``spec`` to ``measured`` (a
    MeasuredCurve, a TriaxialResult or a CSV path) with at most ``max_runs`` simulations; see the module doc.

    bounds: {name: (lo, hi)} (default DEFAULT_BOUNDS); xtol: {name: tolerance} or None.
    The simulated axial strain is extended to the measured range (up to 0.4) if the spec's is shorter.
    """
    t0 = time.perf_counter()
    if isinstance(measured, (str, os.PathLike)):
        measured = read_measured(measured)
    elif isinstance(measured, TriaxialResult):
        measured = MeasuredCurve.from_result(measured)
    if not isinstance(measured, MeasuredCurve):
        _fail("measured", measured, "a MeasuredCurve, a TriaxialResult or a CSV path")
    fit = tuple(fit)
    if not fit or any(f not in DEFAULT_BOUNDS for f in fit) or len(set(fit)) != len(fit):
        _fail("fit", fit, f"a non-empty tuple of distinct names from {sorted(DEFAULT_BOUNDS)}")
    if "mu_r" in fit and ("rolling_a" in fit or "rolling_b" in fit):
        _fail("fit", fit, "mu_r (one value for every grain) or the law (rolling_a, rolling_b), not both")
    if ("rolling_a" in fit or "rolling_b" in fit) and spec.mu_r is None and \
            spec.rotation_preset not in ("variable_low", "variable_high", "single_low", "single_high"):
        _fail("fit", fit, f"the rolling law needs a rolling-resistance preset, not {spec.rotation_preset!r}")
    b = {k: DEFAULT_BOUNDS[k][0] for k in fit}
    b.update(dict(bounds or {}))
    for k, (lo, hi) in b.items():
        if k not in fit:
            _fail("bounds", bounds, f"keys among the fitted parameters {fit}")
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            _fail(f"bounds[{k!r}]", (lo, hi), "finite (lo, hi) with lo < hi")
    tol = {k: DEFAULT_BOUNDS[k][1] for k in fit}
    tol.update(dict(xtol or {}))
    if not (isinstance(max_runs, int) and max_runs >= 2 * len(fit)):
        _fail("max_runs", max_runs, f"an integer >= {2 * len(fit)} (two bracketing runs per parameter)")
    eps_end = min(0.4, float(measured.eps_a[-1]))
    if spec.axial_strain_max < eps_end:
        spec = replace(spec, axial_strain_max=eps_end)
    if spec.mu_r is None and "mu_r" in fit:
        spec = replace(spec, mu_r=float(np.mean(b["mu_r"])))

    runs: list[CalibrationRun] = []
    results: list[TriaxialResult] = []
    current = {k: getattr(spec, k) for k in fit}
    converged_all = True

    def evaluate(params: dict, driver: str) -> tuple[float, float]:
        s = replace(spec, **params)
        t = time.perf_counter()
        r = run_triaxial(s, domain=domain, progress=progress)
        m = misfit(measured, r, n_grid)
        key = "rotation" if (driver in ("rolling_a", "rolling_b", "mu_r") and "rotation" in m["signed"]) \
            else "stress_ratio"
        res = m["signed"][key]
        runs.append(CalibrationRun(dict(params), m["misfit"], m["parts"], res, r.peak_stress_ratio,
                                   time.perf_counter() - t))
        results.append(r)
        return res, m["misfit"]

    budget = max_runs
    for idx, name in enumerate(fit):
        share = budget // (len(fit) - idx)
        budget -= share
        lo, hi = b[name]
        r_lo, _ = evaluate({**current, name: lo}, name)
        r_hi, _ = evaluate({**current, name: hi}, name)
        used = 2
        ok = False
        if r_lo * r_hi > 0:                 # no sign change: the better bound
            converged_all = False
            current[name] = lo if abs(r_lo) < abs(r_hi) else hi
            budget += share - used
            continue
        a, fa, c, fc = lo, r_lo, hi, r_hi
        tried = [(abs(r_lo), lo), (abs(r_hi), hi)]        # true |residual| of each value tried
        side = 0
        while used < share:
            x = (a * fc - c * fa) / (fc - fa)            # regula falsi: stays inside [a, c]
            fx, _ = evaluate({**current, name: x}, name)
            used += 1
            tried.append((abs(fx), x))
            if abs(fx) <= rtol:
                ok = True
                break
            if fx * fc > 0:                              # x replaces the end on its side
                c, fc = x, fx
                if side == -1:
                    fa *= 0.5                            # Illinois: the stalled end's weight halves
                side = -1
            else:
                a, fa = x, fx
                if side == 1:
                    fc *= 0.5
                side = 1
            if abs(c - a) <= tol[name]:
                ok = True
                break
        best_x = min(tried)[1]
        current[name] = best_x
        converged_all &= ok
        budget += share - used
    # the answer: the run of smallest misfit
    k_best = int(np.argmin([r.misfit for r in runs]))
    final = dict(runs[k_best].params)
    return CalibrationResult(fitted=final, misfit=runs[k_best].misfit, parts=runs[k_best].parts, runs=runs,
                             converged=converged_all, best=results[k_best], spec=replace(spec, **final),
                             seconds=time.perf_counter() - t0)
