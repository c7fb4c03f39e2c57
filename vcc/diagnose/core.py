"""``vcc diagnose``: what the simulation gets wrong against measured data, why, and what an extension gains.

Pipeline (one call of :func:`diagnose`):

1. **Baseline.** For every measured test the model's parameters are set to the test's conditions
   (``Model.params_for``) and simulated (or read from the run cache). The comparison grid is the measured axial
   strain (triaxial) or depth (CPT) range, ``grid_points`` points.
2. **Noise.** Per observable and grid point, sigma^2 = sigma_sample^2 + sigma_rough^2 + sigma_given^2:
   ``sigma_sample`` from ``repeats`` baseline runs with other seeds (sample-to-sample variability: the
   difference of two samples is what measured minus baseline is made of when the model is right; a running RMS
   along the grid, floored at a quarter of its mean); ``sigma_rough`` from the roughness of the measured curve
   (MAD of second differences / sqrt 6: white measurement noise); ``sigma_given`` from the file's ``*_sd``
   columns (treated as systematic along the curve). Residuals along a curve are correlated: each curve counts as
   ``n_eff = N / tau`` independent values (tau the integrated autocorrelation of the seed difference), i.e. every
   point has weight n_eff / N; a scalar (mean rotation in the band) counts as one.
3. **Misfit.** z = (simulated - measured) / sigma; misfit = sqrt(sum w z^2 / sum w) (1 = at the noise level).
   The misfit is significant when S = misfit^2 exceeds what noise gives: under "the model is right" S follows
   F(nu1, nu2) (nu1 = sum n_eff, nu2 = degrees of freedom of the noise estimate, Satterthwaite), p-value by a
   fixed-seed Monte Carlo; significant if p < ``alpha``.
4. **Causes.** A registry of candidate extensions (:data:`CANDIDATES`: rolling resistance / grain shape,
   interparticle friction, contact stiffness, loading rate, and for CPTs the lateral boundary BC1/BC3 and the
   chamber size), each with its parameter, physical bounds and rationale. Each candidate's effect is
   *measured by simulation*: two runs with its parameter stepped (one each side, or both faster for the
   loading rate; same seed as the baseline, so the sample cancels) give the residual vector z(u) at three
   points of its fit coordinate u (the value, or its ln for scale-like parameters), interpolated per component
   by a quadratic. The misfit predicted along u is minimised within the bounds and 3x the span of the runs:
   ``predicted`` = the fraction of the misfit norm^2 that move removes (the noise-weighted projection of the
   misfit on the candidate's sensitivity, with its curvature). The contenders (within ``verify_margin`` of the
   best) are then fitted briefly (``verify_runs`` runs each) and ranked by the fraction they *reach*
   (``fitted``). Confidence = Phi(gap / sd(gap)) x (1 - p): the gap between best and second against its noise
   sd (d explained ~ 2 sqrt(f / (nu1 S))), times the significance. Verdict: 'no significant misfit' (p >=
   alpha), 'none explains it' (best < ``min_explained``), 'ambiguous' (confidence < ``min_confidence``) or
   'cause'.
5. **Extend and measure the gain.** The named candidate's parameter is fitted with ``max_fit_runs`` runs
   (a 1-D search on the misfit: Gauss-Newton secant steps on the misfit vector until the best run is
   bracketed by worse ones, then the vertex of the parabola through the bracket; bounds and refused values
   respected; the best run wins). If the best fit explains less than ``min_explained``, the next candidate is
   fitted (up to ``max_causes_fitted``). Gain = misfit before / after, on the fitted test and on held-out
   tests (fit on one, predict the others). The extended model is written as a job file (TOML).
6. **Report.** ``diagnosis.md`` with PNG figures, ``diagnosis.json`` (cause, confidence, ranking, fitted
   parameters, misfit before/after per test) and ``extended_job.toml`` in the output folder.

Models. :class:`TriaxialModel` wraps ``vcc.element.triaxial.run_triaxial`` (a frozen ``TriaxialSpec``, varied with
``dataclasses.replace``). :class:`CPTModel` wraps any :class:`CPTSimulator` -- a callable taking a
``vcc.chamber.job.Job`` and returning ``(depth [m], qc [Pa], fs [Pa])`` (or an object with those attributes) -- so
the cone code plugs in when it exists. All values are SI.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from vcc.analysis.measured import MeasuredCPT, MeasuredTriaxial

__all__ = [
    "Candidate",
    "CANDIDATES",
    "candidate",
    "DiagnoseSettings",
    "CPTSimulator",
    "TriaxialModel",
    "CPTModel",
    "RunCache",
    "Comparison",
    "Diagnosis",
    "diagnose",
    "precompute",
    "load_model",
    "write_job",
    "write_report",
    "toml_dumps",
]


# =============================================================================================== candidates
@dataclass(frozen=True)
class Candidate:
    """A candidate model extension: one parameter, its physical range and why it would matter.

    ``scale``: 'linear' (sensitivity steps: +- step), 'log' (x and / step; fitted in ln of the value),
    'ratio' (x step and x ``second``, fitted linearly in the value: for effects that grow like the value, as
    inertial stresses grow like the inertial number) or 'discrete' (``options``; one run per other option).
    ``on_value``: the first sensitivity value when the baseline has the extension off (value == ``off_value``);
    the second is then twice it."""

    name: str
    parameter: str
    unit: str
    rationale: str
    kinds: tuple            # 'triaxial' and/or 'cpt'
    scale: str              # 'linear' | 'log' | 'discrete'
    lower: float            # physical bounds of the value
    upper: float
    step: float = 0.0
    options: tuple = ()
    off_value: float | None = None
    on_value: float | None = None
    second: float | None = None   # second sensitivity run at value x second (default: the opposite step)

    def __post_init__(self):
        if self.scale not in ("linear", "log", "ratio", "discrete"):
            raise ValueError(f"Candidate.scale = {self.scale!r}: allowed 'linear', 'log', 'ratio', 'discrete'")
        if self.scale == "ratio" and not (self.lower > 0 and self.step > 1.0 and (self.second or 0) > 0):
            raise ValueError(f"Candidate {self.name}: a 'ratio' candidate needs lower > 0, step > 1, second > 0")
        if not self.lower < self.upper:
            raise ValueError(f"Candidate.upper = {self.upper!r}: must be > lower = {self.lower!r}")
        if self.scale == "log" and not (self.lower > 0 and self.step > 1.0):
            raise ValueError(f"Candidate {self.name}: a 'log' candidate needs lower > 0 and step > 1 (a factor)")
        if self.scale == "linear" and not self.step > 0:
            raise ValueError(f"Candidate.step = {self.step!r}: must be > 0 for a 'linear' candidate")
        if self.scale == "discrete" and len(self.options) < 2:
            raise ValueError(f"Candidate {self.name}: a 'discrete' candidate needs >= 2 options")
        for k in self.kinds:
            if k not in ("triaxial", "cpt"):
                raise ValueError(f"Candidate.kinds: {k!r} is not 'triaxial' or 'cpt'")

    def to_u(self, value: float) -> float:
        """Fit coordinate: the value ('linear', 'ratio'), its ln ('log') or its option index ('discrete')."""
        if self.scale == "log":
            return math.log(value)
        if self.scale == "discrete":
            return float(self.options.index(value))
        return float(value)

    def from_u(self, u: float):
        if self.scale == "log":
            return math.exp(u)
        if self.scale == "discrete":
            return self.options[int(round(min(max(u, 0), len(self.options) - 1)))]
        return float(u)

    def u_bounds(self) -> tuple[float, float]:
        if self.scale == "discrete":
            return 0.0, float(len(self.options) - 1)
        return self.to_u(self.lower), self.to_u(self.upper)

    def clip(self, value):
        if self.scale == "discrete":
            return value
        return float(min(max(value, self.lower), self.upper))

    def sensitivity_values(self, value) -> list:
        """Parameter values of the sensitivity runs from the baseline's value: two (one each side, or both up
        for 'ratio' and from 'off'), or every other option of a discrete candidate."""
        if self.scale == "discrete":
            return [o for o in self.options if o != value]
        if self.off_value is not None and value == self.off_value and self.on_value is not None:
            return [self.on_value, self.clip(2.0 * self.on_value)]
        if self.scale == "linear":
            up, down = value + self.step, value - self.step
        elif self.scale == "log":
            up, down = value * self.step, value / self.step
        else:
            up, down = value * self.step, value * self.second
        if up > self.upper:
            up = value - 2 * self.step if self.scale == "linear" else value / self.step ** 2
        if down < self.lower:
            down = value + 2 * self.step if self.scale == "linear" else value * self.step ** 2
        out = []
        for v in (up, down):
            v = self.clip(v)
            if v != value and v not in out:
                out.append(v)
        return out


CANDIDATES: dict[str, Candidate] = {c.name: c for c in (
    Candidate(
        "rolling_resistance", "mu_r", "-",
        "Particle shape: angular grains (low true sphericity psi) roll less; on spheres this is a rolling "
        "friction mu_r = a psi^b per grain (a = 0.1963, b = -8.982, Rorato et al. 2020) from the sand's "
        "sphericity distribution. Raises peak strength and dilation, cuts grain rotations in the shear band.",
        ("triaxial", "cpt"), "linear", 0.0, 3.0, step=0.15, off_value=0.0, on_value=0.15),
    Candidate(
        "friction", "mu", "-",
        "Interparticle sliding friction (mineralogy, surface roughness): raises peak and critical-state "
        "stress ratio and dilation; rotations change less than with rolling resistance.",
        ("triaxial", "cpt"), "linear", 0.02, 1.5, step=0.15),
    Candidate(
        "contact_stiffness", "E_mod", "Pa",
        "Contact deformability E_mod (PFC convention k_n = pi r^2 E_mod / (R1 + R2)): sets the small-strain "
        "stiffness and the strain to peak; the peak and critical-state stress ratio barely change.",
        ("triaxial", "cpt"), "log", 1.0e6, 1.0e11, step=4.0),
    Candidate(
        "loading_rate", "rate", "- (triaxial inertial number) or 1/s (strain rate) or m/s (cone)",
        "Loading/penetration rate: DEM runs are faster than the lab to save time; a high inertial number "
        "I = rate d / sqrt(p / rho) adds inertial (rate-dependent) stress, mu(I) = mu_s + (mu_2 - mu_s) / "
        "(1 + I_0 / I) ~ linear in I while I << I_0, and cuts dilation. Both sensitivity runs are faster "
        "than the baseline (x4, x16): slower runs cost more steps.",
        ("triaxial", "cpt"), "ratio", 1.0e-6, 1.0e4, step=4.0, second=16.0),
    Candidate(
        "lateral_boundary", "bc", "-",
        "Lateral boundary of the chamber: BC1 (constant lateral stress) lets the sand yield outwards and lowers "
        "qc; BC3 (zero lateral strain, rigid wall) raises it; the size effect has opposite signs.",
        ("cpt",), "discrete", 1.0, 3.0, options=(1, 3)),
    Candidate(
        "chamber_size", "chamber_diameter", "m",
        "Chamber size effect: a chamber of a few tens of cone diameters (Rd = D/d_c ~ 34) under BC1 gives qc "
        "below the free-field value (CF = qc,field / qc,chamber > 1, Jamiolkowski et al. 2001).",
        ("cpt",), "log", 0.05, 20.0, step=1.5),
)}


def candidate(name: str) -> Candidate:
    """One of CANDIDATES by name."""
    if name not in CANDIDATES:
        raise ValueError(f"candidate = {name!r}: allowed {list(CANDIDATES)}")
    return CANDIDATES[name]


# =============================================================================================== settings
@dataclass(frozen=True)
class DiagnoseSettings:
    """Numbers of the method (see the module doc)."""

    grid_points: int = 40            # [-] comparison points along strain / depth
    repeats: int = 2                 # [-] baseline repeats with other seeds (sample-to-sample noise); with one,
    #                                  the noise has ~1 degree of freedom per curve and the test is weak
    repeat_seed_offset: int = 1000   # [-] seed of repeat i = baseline seed + offset + i
    alpha: float = 0.01              # [-] significance level of the misfit
    min_explained: float = 0.5       # [-] a candidate must remove this fraction of the misfit norm^2
    min_confidence: float = 0.6      # [-] below: 'ambiguous' (the best is still named and fitted)
    max_fit_runs: int = 3            # [-] runs spent fitting the named parameter
    fit_tol: float = 0.02            # [-] stop when the fit coordinate moves less than this
    noise_floor: float = 0.005       # [-] sigma >= this x RMS of the measured observable (curves)
    scalar_noise_floor: float = 0.05  # [-] sigma >= this x |measured| for scalars (one repeat is a poor estimate)
    fit_anyway: bool = False         # fit the best candidate even when the misfit is not significant
    verify_margin: float = 0.3       # [-] candidates within this of the best linear score are fitted briefly
    verify_max: int = 3              # [-] at most this many contenders
    verify_runs: int = 1             # [-] runs of each contender's brief fit (part of max_fit_runs for the winner)
    max_causes_fitted: int = 2       # [-] if the best fails to explain the misfit, fit the next (up to this many)

    def __post_init__(self):
        checks = {"grid_points": self.grid_points >= 5, "repeats": self.repeats >= 0,
                  "alpha": 0.0 < self.alpha < 1.0, "min_explained": 0.0 <= self.min_explained <= 1.0,
                  "min_confidence": 0.0 <= self.min_confidence <= 1.0, "max_fit_runs": self.max_fit_runs >= 0,
                  "fit_tol": self.fit_tol > 0, "noise_floor": self.noise_floor >= 0,
                  "scalar_noise_floor": self.scalar_noise_floor >= 0}
        allowed = {"grid_points": ">= 5", "repeats": ">= 0", "alpha": "in (0, 1)", "min_explained": "in [0, 1]",
                   "min_confidence": "in [0, 1]", "max_fit_runs": ">= 0", "fit_tol": "> 0",
                   "noise_floor": ">= 0", "scalar_noise_floor": ">= 0"}
        for k, ok in checks.items():
            if not ok:
                raise ValueError(f"DiagnoseSettings.{k} = {getattr(self, k)!r}: must be {allowed[k]}")


# =============================================================================================== models
@runtime_checkable
class CPTSimulator(Protocol):
    """A virtual CPT: ``simulate(job) -> (depth [m], qc [Pa], fs [Pa])`` (or an object with attributes
    ``depth, qc, fs``) for a ``vcc.chamber.job.Job`` (chamber, boundary, cone, contact, shape, run.seed)."""

    def __call__(self, job): ...


@dataclass
class Observed:
    """A simulation reduced to observables: curves along ``x`` and scalars."""

    x: np.ndarray                       # [-] axial strain or [m] depth
    curves: dict                        # name -> values at x (SI)
    scalars: dict = field(default_factory=dict)   # name -> float
    raw: object = None                  # the simulator's result


# observable: (label, unit, scale for plots, kind)
OBSERVABLES = {
    "stress_ratio": ("q/p", "-", 1.0),
    "volumetric_strain": ("eps_v", "-", 1.0),
    "mean_rotation_band": ("mean rotation in the shear band", "rad", 1.0),
    "qc": ("qc", "MPa", 1e-6),
    "fs": ("fs", "kPa", 1e-3),
}


class TriaxialModel:
    """Drained triaxial compression by ``vcc.element.triaxial.run_triaxial`` (or ``run``: any callable spec -> result
    with ``axial_strain, q, p, volumetric_strain`` arrays and ``mean_rotation_band``).

    ``share_preparation`` (real simulator only): a run whose E_mod differs from the job's shears the sample
    prepared with the job's E_mod, switching the stiffness at the model switch (as friction and rolling
    resistance are switched, the seeds' protocol), with the time step scaled by sqrt(E_job / E_mod) so the
    safety factor is unchanged. It saves a sample preparation per stiffness and keeps the sample the same, so
    a sensitivity run measures the stiffness alone."""

    kind = "triaxial"
    x_name = "axial strain"
    x_unit = "-"

    def __init__(self, spec, run: Callable | None = None, name: str = "triaxial", share_preparation: bool = True):
        self._prepare = None
        if run is None:
            from vcc.element import triaxial
            run = triaxial.run_triaxial
            self._prepare = triaxial.prepare
        self.spec = spec
        self.run = run
        self.name = name
        self.share_preparation = bool(share_preparation)
        self.rate_field = "strain_rate" if getattr(spec, "strain_rate", None) is not None else "inertial_number"

    # ---------------------------------------------------------------------------------------- parameters
    def params_for(self, test: MeasuredTriaxial):
        """The spec at the test's confining stress. It is sheared as far as the job says, unless the test ends
        well before (then to the test's end, rounded up to 2 significant digits) or after (then to the test's
        end): tests that end near the job's strain share their runs."""
        e = float(test.axial_strain[-1])
        kw = {"confining_stress": float(test.conditions.confining_stress)}
        job_e = getattr(self.spec, "axial_strain_max", None)
        if job_e is not None and not 0.8 * job_e <= e <= 1.01 * job_e:
            k = 10.0 ** (math.floor(math.log10(e)) - 1)
            kw["axial_strain_max"] = math.ceil(e / k - 1e-9) * k
        return replace(self.spec, **{k: v for k, v in kw.items() if hasattr(self.spec, k)})

    def x_max(self, params) -> float:
        """The last axial strain every run of ``params`` reaches [-]."""
        return float(params.axial_strain_max)

    def seed_of(self, params) -> int:
        return int(getattr(params, "seed", 0))

    def with_seed(self, params, seed: int):
        return replace(params, seed=int(seed))

    def supports(self, cand: Candidate) -> bool:
        if self.kind not in cand.kinds:
            return False
        return cand.name in ("rolling_resistance", "friction", "contact_stiffness", "loading_rate")

    def get(self, params, name: str):
        if name == "friction":
            return float(params.friction)
        if name == "contact_stiffness":
            return float(params.E_mod)
        if name == "loading_rate":
            return float(getattr(params, self.rate_field))
        if name == "rolling_resistance":
            return self._mean_mu_r(params)
        raise ValueError(f"candidate {name!r} is not a triaxial parameter")

    @staticmethod
    def _preset(params):
        from vcc.analysis.shape import rotation_preset
        return rotation_preset(getattr(params, "rotation_preset", "free"))

    def _mean_mu_r(self, params) -> float:
        """The mean per-grain rolling friction [-] of a spec (0 for free rotation)."""
        if getattr(params, "mu_r", None) is not None:
            return float(params.mu_r)
        pr = self._preset(params)
        if pr.rotation_mode == "free":
            return 0.0
        if pr.rotation_mode == "fixed":
            return math.inf
        if pr.variable:
            from vcc.analysis.shape import RollingFrictionLaw, expected_mu_r
            return float(expected_mu_r(pr.sphericity_source, RollingFrictionLaw(params.rolling_a,
                                                                                params.rolling_b)))
        return float(pr.mu_r_constant)

    def bounds(self, name: str) -> tuple[float, float] | None:
        """Model-specific limits of a candidate's value (TriaxialSpec refuses I > 0.1)."""
        if name == "loading_rate" and self.rate_field == "inertial_number":
            return 1.0e-6, 0.1
        return None

    def set(self, params, name: str, value):
        if name == "friction":
            return replace(params, friction=float(value))
        if name == "contact_stiffness":
            return replace(params, E_mod=float(value))
        if name == "loading_rate":
            return replace(params, **{self.rate_field: float(value)})
        if name == "rolling_resistance":
            value = float(value)
            pr = self._preset(params)
            if value <= 0.0:
                return replace(params, rotation_preset="free", mu_r=None)
            if getattr(params, "mu_r", None) is None and pr.variable:
                # keep the sphericity distribution (the grains' shape), scale the law: mean mu_r = value
                m0 = self._mean_mu_r(params)
                return replace(params, rolling_a=float(params.rolling_a) * value / m0)
            return replace(params, mu_r=value)
        raise ValueError(f"candidate {name!r} is not a triaxial parameter")

    def parameter_note(self, name: str, value) -> str:
        if name == "rolling_resistance" and value > 0:
            from vcc.analysis.shape import RollingFrictionLaw
            law = RollingFrictionLaw()
            psi = (value / law.a) ** (1.0 / law.b)
            return (f"mu_r = {value:.3g}: by mu_r = {law.a:g} psi^{law.b:g} the rolling friction of grains of "
                    f"true sphericity psi = {psi:.3f}")
        if name == "loading_rate":
            return f"{self.rate_field} = {value:.3g}"
        return ""

    # ---------------------------------------------------------------------------------------- running
    def key(self, params) -> str:
        return repr(params)

    def simulate(self, params) -> Observed:
        e0 = getattr(self.spec, "E_mod", None)
        if (self._prepare is not None and self.share_preparation and e0 is not None
                and params.E_mod != e0):
            prep = self._prepare(replace(params, E_mod=e0))
            prep = replace(prep, dt=prep.dt * math.sqrt(e0 / params.E_mod))
            r = self.run(params, prepared=prep)
        else:
            r = self.run(params)
        e = np.asarray(r.axial_strain, dtype=float)
        q = np.asarray(r.q, dtype=float)
        p = np.asarray(r.p, dtype=float)
        sr = np.asarray(getattr(r, "stress_ratio", None) if getattr(r, "stress_ratio", None) is not None
                        else q / p, dtype=float)
        ev = np.asarray(r.volumetric_strain, dtype=float)
        scal = {}
        rb = getattr(r, "mean_rotation_band", None)
        if rb is not None and np.isfinite(rb):
            scal["mean_rotation_band"] = float(rb)
        return Observed(x=e, curves={"stress_ratio": sr, "volumetric_strain": ev, "q": q, "p": p},
                        scalars=scal, raw=r)

    def save(self, obs: Observed, path: Path) -> None:
        if hasattr(obs.raw, "to_csv"):
            obs.raw.to_csv(path.with_suffix(".csv"))
        np.savez(path.with_suffix(".npz"), x=obs.x, **{f"c_{k}": v for k, v in obs.curves.items()},
                 **{f"s_{k}": np.array(v) for k, v in obs.scalars.items()})

    def load(self, path: Path) -> Observed | None:
        return _load_npz(path)

    def measured_curves(self, test: MeasuredTriaxial):
        """(x, curves, sds, scalars, scalar_sds) of a measured test."""
        sd_sr = None
        if test.q_sd is not None:
            sd_sr = test.q_sd / test.p
        curves = {"stress_ratio": test.stress_ratio, "volumetric_strain": test.volumetric_strain}
        sds = {"stress_ratio": sd_sr, "volumetric_strain": test.eps_v_sd}
        scal, ssd = {}, {}
        if test.mean_rotation_band is not None:
            scal["mean_rotation_band"] = test.mean_rotation_band
            ssd["mean_rotation_band"] = test.mean_rotation_band_sd
        return test.axial_strain, curves, sds, scal, ssd

    # ---------------------------------------------------------------------------------------- job file
    def job_dict(self, params, name: str, description: str) -> dict:
        """A ``vcc triaxial`` job (vcc.element.triaxial.JOB_KEYS sections) with the values of ``params``."""
        from vcc.units import DIMENSIONS
        from vcc.element.triaxial import JOB_KEYS
        out = {"name": name, "description": description}
        for sec, keys in JOB_KEYS.items():
            tab = {}
            for key, (fname, kind) in keys.items():
                if fname is None or not hasattr(params, fname):
                    continue
                v = getattr(params, fname)
                if v is None:
                    continue
                if kind in DIMENSIONS:
                    tab[key] = f"{float(v)!r} {DIMENSIONS[kind][1]}"
                elif kind == "int":
                    tab[key] = int(v)
                elif kind.startswith("number"):
                    tab[key] = float(v)
                else:
                    tab[key] = v
            if tab:
                out[sec] = tab
        return out


class CPTModel:
    """A virtual CPT in the chamber: a ``vcc.chamber.job.Job`` run by a :class:`CPTSimulator`."""

    kind = "cpt"
    x_name = "depth"
    x_unit = "m"

    def __init__(self, job, simulator: CPTSimulator, name: str = "cpt"):
        if not callable(simulator):
            raise ValueError(f"CPTModel.simulator = {simulator!r}: must be a callable job -> (depth, qc, fs)")
        self.spec = job
        self.run = simulator
        self.name = name

    def params_for(self, test: MeasuredCPT):
        c = test.conditions
        b = replace(self.spec.boundary, sigma_v=float(c.sigma_v), sigma_h=float(c.sigma_h), bc=f"BC{c.bc}")
        return replace(self.spec, boundary=b)

    def seed_of(self, params) -> int:
        return int(params.run.seed)

    def with_seed(self, params, seed: int):
        return replace(params, run=replace(params.run, seed=int(seed)))

    def supports(self, cand: Candidate) -> bool:
        return self.kind in cand.kinds

    def bounds(self, name: str):
        return None

    def get(self, job, name: str):
        if name == "friction":
            return float(job.contact.friction)
        if name == "contact_stiffness":
            return float(job.contact.E_mod)
        if name == "loading_rate":
            return float(job.cone.velocity)
        if name == "rolling_resistance":
            s = job.shape
            if s.rotation == "free":
                return 0.0
            if s.mu_r is not None:
                return float(s.mu_r)
            from vcc.analysis.shape import expected_mu_r
            return float(expected_mu_r(s.source, s.law()))
        if name == "lateral_boundary":
            return int(job.boundary.bc[2:])
        if name == "chamber_size":
            return float(job.chamber.diameter)
        raise ValueError(f"candidate {name!r} is not a CPT parameter")

    def set(self, job, name: str, value):
        if name == "friction":
            return replace(job, contact=replace(job.contact, friction=float(value)))
        if name == "contact_stiffness":
            return replace(job, contact=replace(job.contact, E_mod=float(value)))
        if name == "loading_rate":
            return replace(job, cone=replace(job.cone, velocity=float(value)))
        if name == "rolling_resistance":
            if value <= 0:
                return replace(job, shape=replace(job.shape, rotation="free", sphericity=None, mu_r=None))
            s = job.shape
            if s.rotation == "resisted" and s.sphericity is not None:
                # keep the sphericity distribution, scale the law so the mean mu_r is ``value``
                from vcc.analysis.shape import expected_mu_r
                m0 = expected_mu_r(s.source, s.law())
                return replace(job, shape=replace(s, law_a=s.law_a * float(value) / m0))
            return replace(job, shape=replace(s, rotation="resisted", sphericity=None, mu_r=float(value)))
        if name == "lateral_boundary":
            return replace(job, boundary=replace(job.boundary, bc=f"BC{int(value)}"))
        if name == "chamber_size":
            f = float(value) / job.chamber.diameter
            zones = replace(job.zones, outer_radii=tuple(r * f for r in job.zones.outer_radii))
            return replace(job, chamber=replace(job.chamber, diameter=float(value)), zones=zones)
        raise ValueError(f"candidate {name!r} is not a CPT parameter")

    def parameter_note(self, name: str, value) -> str:
        if name == "chamber_size":
            return f"Rd = D / d_c = {value / self.spec.cone.diameter:.3g}"
        if name == "lateral_boundary":
            return f"BC{int(value)}"
        return TriaxialModel.parameter_note(self, name, value) if name == "rolling_resistance" else ""

    def x_max(self, job) -> float:
        """The deepest tip position of the job [m]."""
        return float(job.cone.depth)

    def key(self, job) -> str:
        return json.dumps(job.to_dict(), sort_keys=True, default=str)

    def simulate(self, job) -> Observed:
        out = self.run(job)
        if isinstance(out, tuple):
            depth, qc, fs = out
        else:
            depth, qc, fs = out.depth, out.qc, out.fs
        depth = np.asarray(depth, dtype=float)
        curves = {"qc": np.asarray(qc, dtype=float)}
        if fs is not None:
            curves["fs"] = np.asarray(fs, dtype=float)
        return Observed(x=depth, curves=curves, raw=out)

    def save(self, obs: Observed, path: Path) -> None:
        np.savez(path.with_suffix(".npz"), x=obs.x, **{f"c_{k}": v for k, v in obs.curves.items()})

    def load(self, path: Path) -> Observed | None:
        return _load_npz(path)

    def measured_curves(self, test: MeasuredCPT):
        curves = {"qc": test.qc}
        sds = {"qc": test.qc_sd}
        if test.fs is not None:
            curves["fs"] = test.fs
            sds["fs"] = test.fs_sd
        return test.depth, curves, sds, {}, {}

    def job_dict(self, job, name: str, description: str) -> dict:
        d = job.to_dict()
        d["name"], d["description"] = name, description
        return d


def _load_npz(path: Path) -> Observed | None:
    p = path.with_suffix(".npz")
    if not p.is_file():
        return None
    with np.load(p) as z:
        curves = {k[2:]: z[k] for k in z.files if k.startswith("c_")}
        scal = {k[2:]: float(z[k]) for k in z.files if k.startswith("s_")}
        return Observed(x=z["x"], curves=curves, scalars=scal)


# =============================================================================================== run cache
class RunCache:
    """Simulations by parameters: in memory, and on disk under ``folder`` (read back in later calls: 'runs or
    reads' the baseline). Counts the runs it made (``runs``) and their wall time (``seconds``)."""

    def __init__(self, folder=None):
        self.folder = Path(folder) if folder is not None else None
        self.memory: dict[str, Observed] = {}
        self.runs = 0
        self.seconds = 0.0
        self.log: list[tuple[str, float]] = []

    def get(self, model, params, label: str = "") -> Observed:
        key = f"{model.kind}:{model.key(params)}"
        if key in self.memory:
            return self.memory[key]
        path = None
        if self.folder is not None:
            h = hashlib.sha1(key.encode()).hexdigest()[:16]
            path = self.folder / f"{model.kind}_{h}"
            obs = model.load(path)
            if obs is not None:
                self.memory[key] = obs
                return obs
        t0 = time.perf_counter()
        obs = model.simulate(params)
        dt = time.perf_counter() - t0
        self.runs += 1
        self.seconds += dt
        self.log.append((label, dt))
        if path is not None:
            self.folder.mkdir(parents=True, exist_ok=True)
            model.save(obs, path)
            path.with_suffix(".key.txt").write_text(key + "\n", encoding="utf-8")
        self.memory[key] = obs
        return obs


# =============================================================================================== statistics
def roughness_sd(y) -> float:
    """White-noise sd of a sampled curve from its roughness: 1.4826 MAD(second differences) / sqrt(6)."""
    y = np.asarray(y, dtype=float)
    y = y[np.isfinite(y)]
    if y.size < 5:
        return 0.0
    d2 = y[:-2] - 2.0 * y[1:-1] + y[2:]
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


def _tau(d) -> float:
    """Integrated autocorrelation time (in samples) of a residual sequence, not centred (an offset is one
    degree of freedom), summed until the autocorrelation first drops below 0.05."""
    d = np.asarray(d, dtype=float)
    d = d[np.isfinite(d)]
    n = d.size
    if n < 3:
        return 1.0
    c0 = float(np.dot(d, d))
    if c0 <= 0:
        return 1.0
    tau = 1.0
    for k in range(1, n):
        rho = float(np.dot(d[:-k], d[k:])) / c0
        if rho < 0.05:
            break
        tau += 2.0 * rho * (1.0 - k / n) * n / (n - k)
    return float(min(max(tau, 1.0), n))


def _running_rms(d, width: int) -> np.ndarray:
    d2 = np.where(np.isfinite(d), d, 0.0) ** 2
    m = np.isfinite(d).astype(float)
    k = np.ones(max(1, width))
    num = np.convolve(d2, k, mode="same")
    den = np.convolve(m, k, mode="same")
    return np.sqrt(num / np.maximum(den, 1.0))


_F_CACHE: dict = {}


def f_survival(s: float, nu1: float, nu2: float) -> float:
    """P(F > s) for F ~ F(nu1, nu2) (nu2 = inf allowed): Monte Carlo with a fixed seed (2e5 draws), so the
    answer is reproducible; numpy only."""
    key = (round(nu1, 3), round(min(nu2, 1e6), 3))
    if key not in _F_CACHE:
        rng = np.random.default_rng(20240607)
        n = 200_000
        a = 2.0 * rng.gamma(nu1 / 2.0, size=n) / nu1
        b = 1.0 if not math.isfinite(nu2) or nu2 > 1e5 else 2.0 * rng.gamma(nu2 / 2.0, size=n) / nu2
        _F_CACHE[key] = np.sort(a / b)
    f = _F_CACHE[key]
    return float(1.0 - np.searchsorted(f, s, side="right") / f.size)


def _phi(x: float) -> float:
    return 0.5 * (1.0 + math.erf(x / math.sqrt(2.0)))


# =============================================================================================== comparison
@dataclass
class Channel:
    """One observable of one test on the comparison grid."""

    name: str
    x: np.ndarray            # grid [-] or [m] (a single NaN for a scalar)
    measured: np.ndarray     # [SI]
    sd: np.ndarray           # [SI] total noise sd per point
    n_eff: float             # [-] independent values this channel counts as
    nu_noise: float          # [-] degrees of freedom of the noise estimate
    scalar: bool = False
    parts: dict = field(default_factory=dict)   # sd components (pooled) for the report

    @property
    def weight(self) -> float:
        return self.n_eff / len(self.measured)


class Comparison:
    """Measured test vs simulations: channels on one grid, noise-weighted residual vectors and misfits."""

    def __init__(self, test, model, channels: list[Channel], grid: np.ndarray):
        self.test = test
        self.model = model
        self.channels = channels
        self.grid = grid

    def values(self, obs: Observed) -> list[np.ndarray]:
        out = []
        for ch in self.channels:
            if ch.scalar:
                v = obs.scalars.get(ch.name, math.nan)
                out.append(np.array([v], dtype=float))
            else:
                y = obs.curves.get(ch.name)
                if y is None:
                    out.append(np.full(ch.x.size, np.nan))
                    continue
                v = np.interp(ch.x, obs.x, y)
                v[(ch.x < obs.x[0] - 1e-12) | (ch.x > obs.x[-1] * (1 + 1e-9) + 1e-12)] = np.nan
                out.append(v)
        return out

    def residual(self, obs: Observed) -> tuple[np.ndarray, np.ndarray]:
        """(z, w): (simulated - measured) / sd per point, concatenated over channels, and point weights;
        points the simulation does not reach get z = 0, w = 0."""
        zs, ws = [], []
        for ch, v in zip(self.channels, self.values(obs)):
            z = (v - ch.measured) / ch.sd
            ok = np.isfinite(z)
            zs.append(np.where(ok, z, 0.0))
            ws.append(np.where(ok, ch.weight, 0.0))
        return np.concatenate(zs), np.concatenate(ws)

    def misfit(self, obs: Observed) -> float:
        """sqrt(weighted mean z^2): 1 = at the noise level."""
        z, w = self.residual(obs)
        return float(math.sqrt(np.sum(w * z * z) / max(np.sum(w), 1e-300)))

    def channel_misfits(self, obs: Observed) -> dict:
        out = {}
        for ch, v in zip(self.channels, self.values(obs)):
            z = (v - ch.measured) / ch.sd
            ok = np.isfinite(z)
            out[ch.name] = float(math.sqrt(np.mean(z[ok] ** 2))) if ok.any() else math.nan
        return out

    @property
    def nu1(self) -> float:
        return float(sum(ch.n_eff for ch in self.channels))

    @property
    def nu2(self) -> float:
        num = sum(ch.n_eff for ch in self.channels) ** 2
        den = sum(ch.n_eff ** 2 / ch.nu_noise for ch in self.channels if math.isfinite(ch.nu_noise))
        return float(num / den) if den > 0 else math.inf

    def significance(self, obs: Observed) -> tuple[float, float]:
        """(S, p): S = misfit^2, p = P(F(nu1, nu2) > S) -- the chance noise alone gives a misfit this large."""
        m = self.misfit(obs)
        s = m * m
        return s, f_survival(s, self.nu1, self.nu2)


def _grid(x_meas: np.ndarray, n: int, x_max: float | None = None) -> np.ndarray:
    lo, hi = float(x_meas[0]), float(x_meas[-1])
    if x_max is not None and lo < x_max < hi:    # only where every run of the model reaches
        hi = float(x_max)
    if x_meas[0] <= 0.0:   # strain from zero: skip the origin, where every curve agrees
        lo = hi / n
    return np.linspace(lo, hi, n)


def build_comparison(test, model, base: Observed, repeats: list[Observed], settings: DiagnoseSettings,
                     noise_from: Comparison | None = None) -> Comparison:
    """Channels of ``test`` with their noise (see the module doc). ``noise_from``: take the sample-to-sample
    part of the noise from another test's comparison (held-out tests have no repeat runs)."""
    x, curves, sds, scal, ssd = model.measured_curves(test)
    x_max = model.x_max(model.params_for(test)) if hasattr(model, "x_max") else None
    grid = _grid(x, min(settings.grid_points, max(5, x.size)), x_max)
    chans = []
    n = grid.size
    for name, y in curves.items():
        ok = np.isfinite(y)
        if ok.sum() < 3:
            continue
        ym = np.interp(grid, x[ok], y[ok])
        rough = roughness_sd(y[ok])
        given = sds.get(name)
        g = np.interp(grid, x[ok], np.nan_to_num(given[ok], nan=0.0)) if given is not None else np.zeros(n)
        floor = settings.noise_floor * float(np.sqrt(np.mean(ym ** 2)))
        sample = np.zeros(n)
        tau_s, nu_s = 1.0, math.inf
        if repeats:
            # base and repeats at the test's own conditions
            vb = np.interp(grid, base.x, base.curves[name]) if name in base.curves else None
            diffs = [np.interp(grid, r.x, r.curves[name]) - vb for r in repeats if vb is not None]
            if diffs:
                d = np.vstack(diffs)
                ms = np.mean(d ** 2, axis=0)
                pooled = float(np.sqrt(np.mean(ms)))
                sample = np.maximum(_running_rms(np.sqrt(ms), max(3, n // 5)), 0.25 * pooled)
                tau_s = float(np.mean([_tau(di) for di in d]))
                nu_s = (n / tau_s) * len(diffs)
        elif noise_from is not None:
            src = next((c for c in noise_from.channels if c.name == name), None)
            if src is not None:
                t = (grid - grid[0]) / max(grid[-1] - grid[0], 1e-300)
                ts = (src.x - src.x[0]) / max(src.x[-1] - src.x[0], 1e-300)
                s_src = src.parts.get("sample_curve")
                if s_src is not None:
                    sample = np.interp(t, ts, s_src)
                tau_s = src.parts.get("tau_sample", 1.0)
                nu_s = src.nu_noise
        var_s, var_r, var_g = float(np.mean(sample ** 2)), rough ** 2, float(np.mean(g ** 2))
        sd = np.sqrt(sample ** 2 + rough ** 2 + g ** 2 + floor ** 2)
        tot = var_s + var_r + var_g + floor ** 2
        # systematic parts (given sd, floor) are one offset each: tau = n
        tau = (var_s * tau_s + var_r * 1.0 + (var_g + floor ** 2) * n) / tot if tot > 0 else 1.0
        n_eff = float(min(max(n / tau, 1.0), n))
        nu_noise = (tot ** 2 / (var_s ** 2 / nu_s)) if (var_s > 0 and math.isfinite(nu_s)) else math.inf
        chans.append(Channel(name, grid, ym, sd, n_eff, nu_noise, parts={
            "sample": math.sqrt(var_s), "rough": rough, "given": math.sqrt(var_g), "floor": floor,
            "sample_curve": sample, "tau_sample": tau_s}))
    for name, v in scal.items():
        sd2 = (settings.scalar_noise_floor * abs(v)) ** 2
        nu = math.inf
        given = ssd.get(name)
        if given is not None:
            sd2 += given ** 2
        if repeats and name in base.scalars:
            d = [r.scalars[name] - base.scalars[name] for r in repeats if name in r.scalars]
            if d:
                sd2 += float(np.mean(np.square(d)))
                nu = float(len(d))
        elif noise_from is not None:
            src = next((c for c in noise_from.channels if c.name == name), None)
            if src is not None:
                sd2 += src.parts.get("sample", 0.0) ** 2
                nu = src.nu_noise
        sd = math.sqrt(sd2) if sd2 > 0 else max(abs(v), 1e-12) * 0.05
        samp = math.sqrt(max(sd2 - (settings.scalar_noise_floor * abs(v)) ** 2 - (given or 0.0) ** 2, 0.0))
        nu_eff = nu if samp > 0 and math.isfinite(nu) else math.inf
        if math.isfinite(nu_eff):
            nu_eff = (sd2 ** 2) / (samp ** 4 / nu)
        chans.append(Channel(name, np.array([math.nan]), np.array([float(v)]), np.array([sd]), 1.0, nu_eff,
                             scalar=True, parts={"sample": samp}))
    if not chans:
        raise ValueError(f"measured test {test.name!r}: no observable to compare")
    return Comparison(test, model, chans, grid)


# =============================================================================================== words
def _rel(a, b) -> float:
    return (a - b) / abs(b) if b != 0 else math.inf


def _pct(x: float) -> str:
    return f"{100 * abs(x):.0f} %"


def _features_tx(e, sr, ev, e_max=None):
    """Summary numbers of a triaxial curve from its records (up to ``e_max``): peak q/p (of a 3-point running
    mean, so one stick-slip spike does not make the peak), strain at peak, mean q/p over the second half,
    strain to half the peak and the secant slope of q/p there (initial stiffness), final eps_v and the dilatancy
    rate -d eps_v / d eps_a over the last 30 % of the strain."""
    e, sr, ev = (np.asarray(a, dtype=float) for a in (e, sr, ev))
    keep = np.isfinite(e) & np.isfinite(sr) & np.isfinite(ev)
    if e_max is not None:
        keep &= e <= e_max * (1 + 1e-9)
    e, sr, ev = e[keep], sr[keep], ev[keep]
    sm = np.convolve(sr, np.ones(3) / 3.0, mode="same") if sr.size >= 5 else sr
    if sr.size >= 5:
        sm[0], sm[-1] = sr[0], sr[-1]
    i = int(np.argmax(sm))
    half = 0.5 * sm[i]
    j = int(np.argmax(sr >= half))
    if j > 0:
        e50 = e[j - 1] + (half - sr[j - 1]) * (e[j] - e[j - 1]) / (sr[j] - sr[j - 1])
    else:
        e50 = e[0] if e[0] > 0 else math.nan
    late = e >= e[0] + 0.7 * (e[-1] - e[0])
    slope = np.polyfit(e[late], ev[late], 1)[0] if late.sum() >= 2 else math.nan
    second = e >= 0.5 * (e[0] + e[-1])
    return {"peak_stress_ratio": float(sm[i]), "strain_at_peak": float(e[i]),
            "residual_stress_ratio": float(np.mean(sr[second])), "strain_to_half_peak": float(e50),
            "secant_slope_half_peak": float(half / e50) if e50 > 0 else math.nan,
            "final_volumetric_strain": float(ev[-1]), "dilatancy_rate": float(-slope)}


def _thirds(x, r):
    n = len(r)
    k = max(1, n // 3)
    parts = [slice(0, k), slice(k, 2 * k), slice(2 * k, n)]
    return [float(np.nanmean(r[p])) for p in parts], [(float(x[p][0]), float(x[p][-1])) for p in parts]


def _along(x, rel, where_name: str, unit: str) -> str:
    """'at every depth' / 'mainly at small strain (< 0.02)' from the relative residual along the grid."""
    m, spans = _thirds(x, rel)
    if all(np.sign(v) == np.sign(m[0]) for v in m) and max(abs(v) for v in m) <= 2.0 * min(abs(v) for v in m) + 0.02:
        return f"at every {where_name}"
    k = int(np.argmax(np.abs(m)))
    lo, hi = spans[k]
    names = ({"strain": ("at small strain", "around mid strain", "at large strain"),
              "depth": ("near the top", "at mid depth", "in the deepest third")})[where_name]
    return f"mainly {names[k]} ({lo:.3g}-{hi:.3g}{' ' + unit if unit else ''})"


def _describe_relative(label: str, rel: float, thr: float, along: str) -> str:
    if abs(rel) <= thr:
        return f"{label} right ({100 * rel:+.0f} %)"
    return " ".join(x for x in (label, _pct(rel), "low" if rel < 0 else "high", along) if x)


def describe(comp: Comparison, obs: Observed, feature_noise: dict | None = None) -> tuple[list[str], dict]:
    """Words and numbers on what ``obs`` gets wrong against the measured test (simulated vs measured)."""
    feature_noise = feature_noise or {}
    vals = comp.values(obs)
    words, nums = [], {}
    by = {ch.name: (ch, v) for ch, v in zip(comp.channels, vals)}

    def thr_for(name, meas):
        sd = feature_noise.get(name, 0.0)
        return max(0.03, 2.0 * sd / abs(meas)) if meas else 0.03

    if comp.model.kind == "cpt":
        for name in ("qc", "fs"):
            if name not in by:
                continue
            ch, v = by[name]
            ok = np.isfinite(v)
            rel = (v[ok] - ch.measured[ok]) / np.abs(ch.measured[ok])
            mean_rel = float(np.mean(rel))
            noise_rel = float(np.mean(ch.sd[ok] / np.abs(ch.measured[ok])))
            nums[f"{name}_relative_error"] = mean_rel
            words.append(_describe_relative(name, mean_rel, max(0.03, 2 * noise_rel),
                                            _along(ch.x[ok], rel, "depth", "m")))
        if "fs" in by and "qc" in by:
            (cq, vq), (cf, vf) = by["qc"], by["fs"]
            ok = np.isfinite(vq) & np.isfinite(vf)
            rs, rm = vf[ok] / vq[ok], cf.measured[ok] / cq.measured[ok]
            rel = float(np.mean((rs - rm) / np.abs(rm)))
            nums["friction_ratio_relative_error"] = rel
            words.append(_describe_relative("fs/qc", rel, 0.05, ""))
        return [w.strip() for w in words], nums
    # triaxial
    t = comp.test
    e_grid = comp.grid
    chs, chv = by.get("stress_ratio"), by.get("volumetric_strain")
    if chs is not None and chv is not None:
        ok = np.isfinite(chs[1]) & np.isfinite(chv[1])
        e_max = min(float(t.axial_strain[-1]), float(obs.x[-1]))
        fm = _features_tx(t.axial_strain, t.stress_ratio, t.volumetric_strain, e_max)
        fs_ = _features_tx(obs.x, obs.curves["stress_ratio"], obs.curves["volumetric_strain"], e_max)
        nums["measured"] = fm
        nums["simulated"] = fs_
        rel_peak = _rel(fs_["peak_stress_ratio"], fm["peak_stress_ratio"])
        nums["peak_stress_ratio_relative_error"] = rel_peak
        words.append(_describe_relative("peak q/p", rel_peak, thr_for("peak_stress_ratio",
                                        fm["peak_stress_ratio"]), "") +
                     f" ({fs_['peak_stress_ratio']:.3f} vs {fm['peak_stress_ratio']:.3f})")
        rel_k = _rel(fs_["secant_slope_half_peak"], fm["secant_slope_half_peak"])
        nums["stiffness_relative_error"] = rel_k
        thr = thr_for("secant_slope_half_peak", fm["secant_slope_half_peak"])
        # the strain to half the peak is resolved to about one record spacing
        de = float(np.median(np.diff(t.axial_strain)))
        res = de / fm["strain_to_half_peak"] if fm["strain_to_half_peak"] > 0 else math.inf
        if res > 0.5:
            words.append(f"initial stiffness not resolved (half the peak q/p within "
                         f"{fm['strain_to_half_peak']:.2g} strain, records every {de:.2g})")
        elif abs(rel_k) <= max(thr, 0.1, res):
            words.append(f"initial stiffness right (secant of q/p to half its peak {100 * rel_k:+.0f} %)")
        else:
            ratio = (1.0 + rel_k) if rel_k > 0 else 1.0 / (1.0 + rel_k)
            words.append(f"initial stiffness {ratio:.1f}x too {'high' if rel_k > 0 else 'low'} (strain to half "
                         f"the peak q/p {fs_['strain_to_half_peak']:.2g} vs {fm['strain_to_half_peak']:.2g})")
        rel_r = _rel(fs_["residual_stress_ratio"], fm["residual_stress_ratio"])
        nums["residual_stress_ratio_relative_error"] = rel_r
        dm, ds = fm["dilatancy_rate"], fs_["dilatancy_rate"]
        nums["dilatancy_rate"] = {"measured": dm, "simulated": ds}
        thr = max(2.0 * feature_noise.get("dilatancy_rate", 0.0), 0.05 * abs(dm), 0.02)
        if abs(ds - dm) <= thr:
            words.append(f"dilation right (rate {ds:.3f} vs {dm:.3f})")
        else:
            words.append(f"dilation too {'large' if ds > dm else 'small'} (rate -d eps_v/d eps_a {ds:.3f} vs "
                         f"{dm:.3f})")
        rel_sr = (chs[1][ok] - chs[0].measured[ok]) / np.abs(chs[0].measured[ok])
        nums["stress_ratio_along"] = _along(e_grid[ok], rel_sr, "strain", "")
        if abs(rel_peak) > thr_for("peak_stress_ratio", fm["peak_stress_ratio"]):
            words[0] = words[0] + f", {nums['stress_ratio_along']}"
    if "mean_rotation_band" in by:
        ch, v = by["mean_rotation_band"]
        rs, rm = float(v[0]), float(ch.measured[0])
        nums["mean_rotation_band"] = {"measured": rm, "simulated": rs}
        ratio = rs / rm if rm > 0 else math.inf
        thr = max(2.0 * ch.sd[0] / rm, 0.1) if rm > 0 else 0.1
        if abs(ratio - 1.0) <= thr:
            words.append(f"rotations in the band right ({rs:.3g} vs {rm:.3g} rad)")
        elif ratio > 1:
            words.append(f"rotations in the band {ratio:.1f}x too large ({rs:.3g} vs {rm:.3g} rad)")
        else:
            words.append(f"rotations in the band {1 / ratio:.1f}x too small ({rs:.3g} vs {rm:.3g} rad)")
    return words, nums


# =============================================================================================== diagnosis
@dataclass
class Ranked:
    """One candidate in the ranking. ``predicted``: the fraction of the misfit norm^2 its best move removes by
    the model through the baseline and its sensitivity runs (quadratic in the fit coordinate with two runs,
    linear with one), the move limited to the bounds and to 3x the sensitivity span; ``fitted``: the fraction
    reached by actually fitting it (by simulation; contenders only)."""

    name: str
    parameter: str
    baseline_value: object
    step_values: list
    predicted: float          # [-]
    implied_value: object     # parameter value of the predicted best move
    step_effect: float        # [-] RMS size of the largest sensitivity step's effect, in noise units
    rationale: str
    fitted: float | None = None        # [-] explained by the fit (contenders only)
    fitted_value: object = None        # parameter value of that fit
    fit_runs: int = 0

    @property
    def score(self) -> float:
        """The explained fraction used for ranking: by fitting where it was fitted, else predicted."""
        return self.fitted if self.fitted is not None else self.predicted

    def to_dict(self):
        d = {k: (v if not isinstance(v, float) or math.isfinite(v) else None)
             for k, v in dataclasses.asdict(self).items()}
        d["score"] = self.score
        return _jsonable(d)


@dataclass
class TestResult:
    name: str
    role: str                 # 'fit' | 'held-out'
    misfit_before: float
    misfit_after: float | None
    p_value: float
    channel_misfit_before: dict
    channel_misfit_after: dict | None
    words_before: list
    words_after: list | None
    numbers_before: dict
    numbers_after: dict | None


@dataclass
class Diagnosis:
    """What :func:`diagnose` found. ``verdict``: 'cause' | 'ambiguous' | 'none explains it' |
    'no significant misfit'."""

    kind: str
    verdict: str
    cause: str | None
    confidence: float
    p_value: float
    misfit_stat: float
    nu: tuple
    ranking: list
    fitted: dict | None
    tests: list
    summary: str
    runs: int
    run_seconds: float
    comparisons: dict = field(default_factory=dict, repr=False)
    observed: dict = field(default_factory=dict, repr=False)
    extended_params: object = field(default=None, repr=False)
    fit_history: list = field(default_factory=list, repr=False)

    def to_dict(self) -> dict:
        return _jsonable({
            "kind": self.kind, "verdict": self.verdict, "cause": self.cause, "confidence": self.confidence,
            "p_value": self.p_value, "misfit_statistic_S": self.misfit_stat,
            "degrees_of_freedom": {"nu1": self.nu[0], "nu2": self.nu[1]},
            "ranking": [r.to_dict() for r in self.ranking], "fitted": self.fitted,
            "tests": [dataclasses.asdict(t) for t in self.tests], "summary": self.summary, "runs": self.runs,
            "run_seconds": self.run_seconds,
            "fit_history": self.fit_history,
        })


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    return x


def _wdot(a, b, w) -> float:
    return float(np.sum(w * a * b) / max(np.sum(w), 1e-300))


def _feature_noise(comp: Comparison, base: Observed, repeats: list[Observed]) -> dict:
    """sd of the summary numbers between samples (baseline vs repeats), for 'right' vs 'wrong' in the words."""
    if not repeats or comp.model.kind != "triaxial":
        return {}
    e_max = float(comp.test.axial_strain[-1])
    out = {}

    def feats(o):
        return _features_tx(o.x, o.curves["stress_ratio"], o.curves["volumetric_strain"], e_max)
    fb = feats(base)
    diffs = [feats(r) for r in repeats]
    for k in fb:
        out[k] = float(np.sqrt(np.mean([(d[k] - fb[k]) ** 2 for d in diffs])))
    return out


def _predict(u_pts, z_pts, w, lo, hi, u0, discrete=False):
    """Best move along one candidate from runs at u_pts (the first is the baseline): z(u) interpolated per
    component (quadratic through three runs, linear through two), |z|^2 minimised over [lo, hi] within 3x the
    span of the runs. Returns (u_best, J_best / J0)."""
    u = np.asarray(u_pts, dtype=float)
    Z = np.vstack(z_pts)
    J0 = _wdot(Z[0], Z[0], w)
    if J0 <= 0:
        return u0, 1.0
    if discrete:
        js = [_wdot(z, z, w) for z in Z]
        k = int(np.argmin(js))
        return float(u[k]), js[k] / J0
    deg = min(len(u) - 1, 2)
    span = float(np.max(np.abs(u - u0)))
    g = np.linspace(max(lo, u0 - 3 * span), min(hi, u0 + 3 * span), 241)
    d = u - u0
    V = np.vander(d, deg + 1, increasing=True)              # rows [1, du, du^2]
    coef = np.linalg.lstsq(V, Z, rcond=None)[0]              # (deg + 1, n_points)
    G = np.vander(g - u0, deg + 1, increasing=True) @ coef    # predicted z on the grid
    js = np.sum(w * G * G, axis=1) / max(np.sum(w), 1e-300)
    k = int(np.argmin(js))
    return float(g[k]), float(js[k] / J0)


def _rank(comp: Comparison, base: Observed, sens: dict, model, params, cands) -> list[Ranked]:
    z0, w = comp.residual(base)
    out = []
    for name, runs in sens.items():
        c = cands[name]
        v0 = model.get(params, name)
        u0 = c.to_u(v0)
        us = [u0] + [c.to_u(v) for v, _ in runs]
        zs = [z0] + [comp.residual(o)[0] for _, o in runs]
        lo, hi = c.u_bounds()
        u_best, jr = _predict(us, zs, w, lo, hi, u0, discrete=(c.scale == "discrete"))
        effect = max(math.sqrt(_wdot(z - z0, z - z0, w)) for z in zs[1:])
        out.append(Ranked(name, c.parameter, v0, [v for v, _ in runs], float(max(1.0 - jr, 0.0)),
                          c.from_u(u_best), float(effect), c.rationale))
    out.sort(key=lambda r: r.predicted, reverse=True)
    return out


def _fit(comp: Comparison, model, params, c: Candidate, base: Observed, sens_runs: list, cache: RunCache,
         max_runs: int, settings: DiagnoseSettings, tag: str):
    """Fit one parameter with at most ``max_runs`` runs, from the baseline and the sensitivity runs: while the
    best run is not bracketed by worse runs on both sides, a Gauss-Newton step on the misfit vector with the
    secant Jacobian of the best run and its nearest neighbour (within the bounds and 3x the span of the runs);
    once bracketed, the vertex of the parabola of misfit^2 through the best run and its two neighbours, kept
    inside the bracket. A value the model refuses counts as a bound (the step is halved). Deterministic, so a
    longer fit replays a shorter one from the cache. Returns (value, observed, history)."""
    v0 = model.get(params, c.name)
    pts = [(c.to_u(v0), v0, base)] + [(c.to_u(v), v, o) for v, o in sens_runs]
    hist = [{"value": v0, "misfit": comp.misfit(base), "run": "baseline"}]
    hist += [{"value": v, "misfit": comp.misfit(o), "run": "sensitivity"} for v, o in sens_runs]
    if c.scale == "discrete" or max_runs <= 0:
        best = min(pts, key=lambda q: comp.misfit(q[2]))
        return best[1], best[2], hist
    lo, hi = c.u_bounds()
    unit = max(abs(q[0] - pts[0][0]) for q in pts[1:]) if len(pts) > 1 else 1.0
    tol = settings.fit_tol * unit
    J = {}

    def jof(q):
        if id(q[2]) not in J:
            J[id(q[2])] = comp.misfit(q[2]) ** 2
        return J[id(q[2])]

    runs = 0
    while runs < max_runs:
        pts.sort(key=jof)
        ub, _, ob = pts[0]
        left = [q for q in pts if q[0] < ub]
        right = [q for q in pts if q[0] > ub]
        if left and right:
            a = max(left, key=lambda q: q[0])
            b = min(right, key=lambda q: q[0])
            ja, jb, j0 = jof(a), jof(b), jof(pts[0])
            # vertex of the parabola through (a, b, best)
            num = (ub - a[0]) ** 2 * (j0 - jb) - (ub - b[0]) ** 2 * (j0 - ja)
            den = (ub - a[0]) * (j0 - jb) - (ub - b[0]) * (j0 - ja)
            u_new = ub - 0.5 * num / den if den != 0 else 0.5 * (a[0] + b[0])
            width = b[0] - a[0]
            u_new = min(max(u_new, a[0] + 0.1 * width), b[0] - 0.1 * width)
        else:
            other = min(pts[1:], key=lambda q: abs(q[0] - ub))
            zb, w = comp.residual(ob)
            zo, _ = comp.residual(other[2])
            sv = (zb - zo) / (ub - other[0])
            ssv = _wdot(sv, sv, w)
            if ssv <= 0:
                break
            u_new = ub - _wdot(zb, sv, w) / ssv
            span = max(q[0] for q in pts) - min(q[0] for q in pts)
            u_new = min(max(u_new, ub - 3 * span), ub + 3 * span)
        u_new = min(max(u_new, lo), hi)
        if min(abs(u_new - q[0]) for q in pts) < tol:
            break
        p_new = None
        for _ in range(6):
            v_new = c.from_u(u_new)
            try:
                p_new = model.set(params, c.name, v_new)
                break
            except ValueError as exc:
                hist.append({"value": v_new, "misfit": None, "run": "refused", "reason": str(exc)})
                u_new = 0.5 * (u_new + ub)
        if p_new is None:
            break
        o = cache.get(model, p_new, f"{tag} fit {c.name}={v_new:.4g}")
        runs += 1
        pts.append((u_new, v_new, o))
        hist.append({"value": v_new, "misfit": comp.misfit(o), "run": "fit"})
    best = min(pts, key=jof)
    return best[1], best[2], hist


def _setup(tests, model, candidates, fit_on):
    tests = list(tests)
    if not tests:
        raise ValueError("diagnose: tests is empty; give at least one measured test")
    for t in tests:
        if getattr(t, "kind", None) != model.kind:
            raise ValueError(f"test {getattr(t, 'name', t)!r} is {getattr(t, 'kind', '?')!r} data but the model "
                             f"is {model.kind!r}")
    names = [t.name for t in tests]
    if len(set(names)) != len(names):
        raise ValueError(f"diagnose: test names must differ (got {names})")
    if isinstance(fit_on, str):
        if fit_on not in names:
            raise ValueError(f"fit_on = {fit_on!r}: not a test name; allowed {names}")
        fit_on = names.index(fit_on)
    if not 0 <= fit_on < len(tests):
        raise ValueError(f"fit_on = {fit_on!r}: must index one of {len(tests)} tests")
    cnames = list(candidates) if candidates is not None else [n for n, c in CANDIDATES.items()
                                                              if model.supports(c)]
    cands = {}
    for n in cnames:
        c = candidate(n)
        if not model.supports(c):
            raise ValueError(f"candidate {n!r} does not apply to {model.kind} tests (it is for {c.kinds})")
        b = model.bounds(n) if hasattr(model, "bounds") else None
        if b is not None:
            c = replace(c, lower=max(c.lower, b[0]), upper=min(c.upper, b[1]))
        cands[n] = c
    return tests, fit_on, cands


def _sensitivity_runs(model, p0, cands, cache) -> dict:
    """Runs with each candidate's parameter stepped (Candidate.sensitivity_values), same seed as the baseline
    so that the sample cancels; a value the model refuses is skipped (at least one must run)."""
    sens = {}
    for n, c in cands.items():
        v0 = model.get(p0, n)
        runs, refused = [], []
        for v in c.sensitivity_values(v0):
            try:
                p1 = model.set(p0, n, v)
            except ValueError as exc:
                refused.append(f"{v!r}: {exc}")
                continue
            runs.append((v, cache.get(model, p1, f"sensitivity {n}={v}")))
        if not runs:
            raise ValueError(f"candidate {n!r}: the model refuses every sensitivity step from {v0!r}: "
                             + "; ".join(refused))
        sens[n] = runs
    return sens


def precompute(tests, model, *, candidates=None, fit_on: int | str = 0, settings: DiagnoseSettings | None = None,
               cache: RunCache | None = None) -> RunCache:
    """Run the baselines, the repeats and the sensitivity runs into ``cache`` (what every diagnosis of tests at
    the same conditions shares); returns the cache."""
    settings = settings or DiagnoseSettings()
    cache = cache if cache is not None else RunCache()
    tests, fit_on, cands = _setup(tests, model, candidates, fit_on)
    for t in tests:
        cache.get(model, model.params_for(t), f"baseline {t.name}")
    p0 = model.params_for(tests[fit_on])
    seed0 = model.seed_of(p0)
    for i in range(settings.repeats):
        cache.get(model, model.with_seed(p0, seed0 + settings.repeat_seed_offset + i), f"repeat {i}")
    _sensitivity_runs(model, p0, cands, cache)
    return cache


def _explained(comp: Comparison, base: Observed, obs: Observed) -> float:
    m0 = comp.misfit(base)
    return float(1.0 - (comp.misfit(obs) / m0) ** 2) if m0 > 0 else 0.0


def diagnose(tests, model, *, candidates=None, fit_on: int | str = 0, settings: DiagnoseSettings | None = None,
             cache: RunCache | None = None, progress: Callable | None = None) -> Diagnosis:
    """Diagnose ``model`` (a TriaxialModel or CPTModel) against measured ``tests`` (list of MeasuredTriaxial or
    MeasuredCPT of the model's kind). ``candidates``: names from CANDIDATES (default: all the model supports).
    ``fit_on``: index or name of the test the ranking and fit use; the others are held out."""
    settings = settings or DiagnoseSettings()
    cache = cache if cache is not None else RunCache()
    say = progress or (lambda msg: None)
    runs0, secs0 = cache.runs, cache.seconds
    tests, fit_on, cands = _setup(tests, model, candidates, fit_on)
    primary = tests[fit_on]
    params = {t.name: model.params_for(t) for t in tests}
    p0 = params[primary.name]
    # 1-2. baseline, repeats, noise
    base = {t.name: cache.get(model, params[t.name], f"baseline {t.name}") for t in tests}
    say(f"baseline runs done ({cache.runs - runs0} run(s), {cache.seconds - secs0:.1f} s)")
    seed0 = model.seed_of(p0)
    repeats = [cache.get(model, model.with_seed(p0, seed0 + settings.repeat_seed_offset + i), f"repeat {i}")
               for i in range(settings.repeats)]
    comp_p = build_comparison(primary, model, base[primary.name], repeats, settings)
    comps = {primary.name: comp_p}
    for t in tests:
        if t.name != primary.name:
            comps[t.name] = build_comparison(t, model, base[t.name], [], settings, noise_from=comp_p)
    fnoise = _feature_noise(comp_p, base[primary.name], repeats)
    b0 = base[primary.name]
    S, p = comp_p.significance(b0)
    nu = (comp_p.nu1, comp_p.nu2)
    say(f"misfit {math.sqrt(S):.2f} x noise (p = {p:.3g})")
    significant = p < settings.alpha
    # 3. ranking: sensitivity runs per candidate (predicted), then the contenders fitted (by simulation)
    ranking: list[Ranked] = []
    sens, fits = {}, {}
    if significant or settings.fit_anyway:
        sens = _sensitivity_runs(model, p0, cands, cache)
        ranking = _rank(comp_p, b0, sens, model, p0, cands)
        say("ranking (predicted): " + ", ".join(f"{r.name} {r.predicted:.2f}" for r in ranking))
        top = ranking[0].predicted
        contenders = [r for r in ranking if r.predicted >= top - settings.verify_margin][:settings.verify_max]
        if len(contenders) > 1:
            for r in contenders:
                val, o, h = _fit(comp_p, model, p0, cands[r.name], b0, sens[r.name], cache, settings.verify_runs,
                                 settings, primary.name)
                r.fitted, r.fitted_value = _explained(comp_p, b0, o), val
                r.fit_runs = sum(1 for x in h if x["run"] == "fit")
                fits[r.name] = (val, o, h)
            ranking.sort(key=lambda r: r.score, reverse=True)
            say("ranking (fitted): " + ", ".join(f"{r.name} {r.score:.2f}" for r in ranking))
    # 4. fit the best in full; if its fit does not explain the misfit, the next contender gets a try
    verdict, cause, confidence = "no significant misfit", None, 0.0
    fitted, extended_obs, hist, ext_params = None, {}, [], None
    if ranking:
        tried, full = 0, set()
        for r in list(ranking):
            if tried >= settings.max_causes_fitted:
                break
            if r.score < settings.min_explained and tried > 0:
                break
            val, o, h = _fit(comp_p, model, p0, cands[r.name], b0, sens[r.name], cache, settings.max_fit_runs,
                             settings, primary.name)
            tried += 1
            full.add(r.name)
            r.fitted, r.fitted_value = _explained(comp_p, b0, o), val
            r.fit_runs = sum(1 for x in h if x["run"] == "fit")
            fits[r.name] = (val, o, h)
            ranking.sort(key=lambda x: x.score, reverse=True)
            if r.fitted >= settings.min_explained:
                break
        b = ranking[0]
        f1 = b.score
        f2 = ranking[1].score if len(ranking) > 1 else 0.0
        sd1 = 2.0 * math.sqrt(max(f1, 1e-12) / (nu[0] * max(S, 1e-12)))
        sd2 = 2.0 * math.sqrt(max(f2, 1e-12) / (nu[0] * max(S, 1e-12)))
        confidence = float(_phi((f1 - f2) / math.hypot(sd1, sd2)) * (1.0 - p))
        if not significant:
            verdict = "no significant misfit"
        elif f1 < settings.min_explained:
            verdict = "none explains it"
        elif confidence < settings.min_confidence:
            verdict = "ambiguous"
        else:
            verdict = "cause"
        if verdict in ("cause", "ambiguous") or settings.fit_anyway:
            cause = b.name
            if cause not in full:
                fits[cause] = _fit(comp_p, model, p0, cands[cause], b0, sens[cause], cache,
                                   settings.max_fit_runs, settings, primary.name)
            value, obs_fit, hist = fits[cause]
            c = cands[cause]
            extended_obs[primary.name] = obs_fit
            for t in tests:
                if t.name != primary.name:
                    extended_obs[t.name] = cache.get(model, model.set(params[t.name], cause, value),
                                                     f"held-out {t.name} {cause}={value}")
            ext_params = model.set(model.spec, cause, value)
            fitted = {"candidate": cause, "parameter": c.parameter, "unit": c.unit, "value": value,
                      "baseline_value": model.get(p0, cause), "note": model.parameter_note(cause, value),
                      "fit_runs": sum(1 for h in hist if h["run"] == "fit")}
            say(f"fitted {c.parameter} = {value:.4g} (baseline {fitted['baseline_value']:.4g})")
    # 5. per-test results
    results = []
    for t in tests:
        comp = comps[t.name]
        wb, nb = describe(comp, base[t.name], fnoise)
        after = extended_obs.get(t.name)
        wa, na = describe(comp, after, fnoise) if after is not None else (None, None)
        results.append(TestResult(
            name=t.name, role="fit" if t.name == primary.name else "held-out",
            misfit_before=comp.misfit(base[t.name]), misfit_after=comp.misfit(after) if after else None,
            p_value=comp.significance(base[t.name])[1],
            channel_misfit_before=comp.channel_misfits(base[t.name]),
            channel_misfit_after=comp.channel_misfits(after) if after else None,
            words_before=wb, words_after=wa, numbers_before=nb, numbers_after=na))
    summary = _summary(verdict, cause, confidence, p, S, ranking, fitted, results, model)
    observed = {"baseline": base, "repeats": repeats,
                "sensitivity": {k: [o for _, o in v] for k, v in sens.items()}, "extended": extended_obs}
    return Diagnosis(kind=model.kind, verdict=verdict, cause=cause, confidence=confidence, p_value=p,
                     misfit_stat=S, nu=nu, ranking=ranking, fitted=fitted, tests=results, summary=summary,
                     runs=cache.runs - runs0, run_seconds=cache.seconds - secs0, comparisons=comps,
                     observed=observed, extended_params=ext_params, fit_history=hist)


def _summary(verdict, cause, confidence, p, S, ranking, fitted, results, model) -> str:
    lines = []
    first = results[[r.role for r in results].index("fit")]
    lines.append(f"Baseline vs {first.name}: " + "; ".join(first.words_before) +
                 f" (misfit {first.misfit_before:.2f} x noise, p = {p:.2g}).")
    if verdict == "no significant misfit":
        lines.append("No significant misfit: the difference is within the sample-to-sample and measurement noise.")
    elif verdict == "none explains it":
        b = ranking[0]
        lines.append(f"The misfit is significant but no candidate explains it: the best, {b.name}, removes only "
                     f"{100 * b.score:.0f} % of it.")
    else:
        b = ranking[0]
        second = ranking[1] if len(ranking) > 1 else None
        lines.append(f"Cause{' (ambiguous)' if verdict == 'ambiguous' else ''}: {cause} ({b.parameter}), "
                     f"explains {100 * b.score:.0f} % of the misfit"
                     + (f" vs {100 * second.score:.0f} % for {second.name}" if second else "")
                     + f"; confidence {confidence:.2f}.")
    if fitted:
        note = f" ({fitted['note']})" if fitted.get("note") else ""
        lines.append(f"Fitted {fitted['parameter']} = {fitted['value']:.4g} (was {fitted['baseline_value']:.4g})"
                     f"{note}.")
        for r in results:
            lines.append(f"  {r.name} [{r.role}]: misfit {r.misfit_before:.2f} -> {r.misfit_after:.2f} "
                         f"({100 * (1 - r.misfit_after / r.misfit_before):.0f} % less)")
    return "\n".join(lines)


# =============================================================================================== job files
def toml_dumps(data: dict) -> str:
    """A small TOML writer: top-level scalars, then one [table] per dict (strings, numbers, booleans, lists)."""
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int):
            return str(v)
        if isinstance(v, float):
            if not math.isfinite(v):
                raise ValueError(f"toml_dumps: {v!r} is not finite")
            return repr(v)
        if isinstance(v, str):
            return json.dumps(v, ensure_ascii=False)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(val(x) for x in v) + "]"
        raise ValueError(f"toml_dumps: cannot write {type(v).__name__} {v!r}")
    out = []
    for k, v in data.items():
        if not isinstance(v, dict) and v is not None:
            out.append(f"{k} = {val(v)}")
    for k, v in data.items():
        if isinstance(v, dict):
            out.append(f"\n[{k}]")
            out += [f"{kk} = {val(vv)}" for kk, vv in v.items() if vv is not None]
    return "\n".join(out) + "\n"


def load_model(job_path, cpt_simulator: CPTSimulator | None = None, run: Callable | None = None):
    """TriaxialModel (a ``vcc triaxial`` job, vcc.element.triaxial.load_job) or CPTModel (a vcc.chamber.job chamber job with
    [chamber], [boundary], [cone] + ``cpt_simulator``)."""
    p = Path(job_path)
    data = tomllib.loads(p.read_text(encoding="utf-8"))
    if not any(k in data for k in ("chamber", "boundary", "cone")):
        from vcc.element import triaxial
        job = triaxial.job_from_dict(data, source=str(p))
        return TriaxialModel(job.spec, run=run, name=job.name)
    from vcc.chamber.job import load_job
    job = load_job(p)
    if cpt_simulator is None:
        raise ValueError(f"{p}: a chamber (CPT) job needs a CPT simulator: pass --cpt-simulator MODULE:FUNCTION "
                         "(a callable job -> (depth, qc, fs))")
    return CPTModel(job, cpt_simulator, name=job.name)


def write_job(diag: Diagnosis, model, path, name: str | None = None) -> Path | None:
    """The extended model (baseline job + the fitted parameter) as a TOML job file; None without a fit."""
    if diag.extended_params is None:
        return None
    f = diag.fitted
    nm = name or f"{model.name}_extended"
    desc = (f"{model.name} extended by vcc diagnose: {f['candidate']} {f['parameter']} = {f['value']:.6g} "
            f"(was {f['baseline_value']:.6g}); confidence {diag.confidence:.2f}")
    text = toml_dumps(model.job_dict(diag.extended_params, nm, desc))
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(f"# written by vcc diagnose; run it with the model it came from\n{text}", encoding="utf-8")
    return p


# =============================================================================================== report
def _plots(diag: Diagnosis, model, out: Path) -> list[Path]:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    paths = []
    for t in diag.tests:
        comp = diag.comparisons[t.name]
        curves = [c for c in comp.channels if not c.scalar]
        scal = [c for c in comp.channels if c.scalar]
        ncol = len(curves) + (1 if scal else 0)
        fig, axes = plt.subplots(2, ncol, figsize=(4.2 * ncol, 6.5), squeeze=False)
        base = diag.observed["baseline"][t.name]
        ext = diag.observed["extended"].get(t.name)
        for j, ch in enumerate(curves):
            lab, unit, f = OBSERVABLES.get(ch.name, (ch.name, "", 1.0))
            ax = axes[0, j]
            ax.fill_between(ch.x, (ch.measured - ch.sd) * f, (ch.measured + ch.sd) * f, color="0.85",
                            label="measured +- noise")
            ax.plot(ch.x, ch.measured * f, "k.", ms=3, label="measured")
            vb = comp.values(base)[comp.channels.index(ch)]
            ax.plot(ch.x, vb * f, "C0-", label="baseline")
            if ext is not None:
                ax.plot(ch.x, comp.values(ext)[comp.channels.index(ch)] * f, "C3-", label="extended")
            ax.set_xlabel(f"{model.x_name} [{model.x_unit}]")
            ax.set_ylabel(f"{lab} [{unit}]")
            ax.legend(fontsize=7)
            ax2 = axes[1, j]
            ax2.axhline(0, color="k", lw=0.5)
            ax2.plot(ch.x, (vb - ch.measured) / ch.sd, "C0-", label="baseline")
            if ext is not None:
                ax2.plot(ch.x, (comp.values(ext)[comp.channels.index(ch)] - ch.measured) / ch.sd, "C3-",
                         label="extended")
            ax2.set_xlabel(f"{model.x_name} [{model.x_unit}]")
            ax2.set_ylabel(f"(sim - meas) / noise, {lab}")
            ax2.legend(fontsize=7)
        if scal:
            ax = axes[0, -1]
            labels = [OBSERVABLES.get(c.name, (c.name,))[0] for c in scal]
            xm = np.arange(len(scal))
            ax.errorbar(xm - 0.15, [c.measured[0] for c in scal], yerr=[c.sd[0] for c in scal], fmt="ko",
                        label="measured")
            ax.plot(xm, [base.scalars.get(c.name, np.nan) for c in scal], "C0s", label="baseline")
            if ext is not None:
                ax.plot(xm + 0.15, [ext.scalars.get(c.name, np.nan) for c in scal], "C3^", label="extended")
            ax.set_xticks(xm, labels, fontsize=7)
            ax.legend(fontsize=7)
            axes[1, -1].axis("off")
        fig.suptitle(f"{t.name} ({t.role}): misfit {t.misfit_before:.2f}"
                     + (f" -> {t.misfit_after:.2f}" if t.misfit_after is not None else "") + " x noise")
        fig.tight_layout()
        p = out / f"fit_{_safe(t.name)}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    if diag.ranking:
        fig, ax = plt.subplots(figsize=(6, 3.2))
        names = [r.name for r in diag.ranking]
        ax.barh(np.arange(len(names)) + 0.2, [r.predicted for r in diag.ranking], height=0.4, color="C0",
                label="predicted (sensitivity runs)")
        ax.barh(np.arange(len(names)) - 0.2, [r.fitted if r.fitted is not None else 0 for r in diag.ranking],
                height=0.4, color="C2", label="fitted (by simulation)")
        ax.set_yticks(np.arange(len(names)), names)
        ax.invert_yaxis()
        ax.set_xlim(0, 1)
        ax.legend(fontsize=7)
        ax.set_xlabel("fraction of the misfit norm^2 explained")
        ax.set_title(f"causes, verdict: {diag.verdict}")
        fig.tight_layout()
        p = out / "ranking.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    if diag.fit_history:
        fig, ax = plt.subplots(figsize=(5, 3.2))
        h = diag.fit_history
        ax.plot([x["value"] for x in h], [x["misfit"] for x in h], "o")
        for i, x in enumerate(h):
            ax.annotate(str(i), (x["value"], x["misfit"]), fontsize=7)
        ax.set_xlabel(f"{diag.fitted['parameter']} [{diag.fitted['unit']}]")
        ax.set_ylabel("misfit [x noise]")
        if candidate(diag.fitted["candidate"]).scale == "log":
            ax.set_xscale("log")
        fig.tight_layout()
        p = out / "fit_history.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def _safe(s: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in s)


def write_report(diag: Diagnosis, model, out) -> dict:
    """diagnosis.md, diagnosis.json, PNGs and extended_job.toml in ``out``; returns their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pngs = _plots(diag, model, out)
    job = write_job(diag, model, out / "extended_job.toml")
    d = diag.to_dict()
    d["extended_job"] = str(job) if job else None
    (out / "diagnosis.json").write_text(json.dumps(d, indent=2) + "\n", encoding="utf-8")
    md = [f"# vcc diagnose: {model.name} ({diag.kind})", "", "## Verdict", "", f"**{diag.verdict}**" +
          (f": {diag.cause}, confidence {diag.confidence:.2f}" if diag.cause else ""), "",
          "```", diag.summary, "```", ""]
    md += ["## Misfit per test", "", "| test | role | misfit before | misfit after | p (baseline) |",
           "|---|---|---|---|---|"]
    for t in diag.tests:
        md.append(f"| {t.name} | {t.role} | {t.misfit_before:.2f} | "
                  f"{'' if t.misfit_after is None else f'{t.misfit_after:.2f}'} | {t.p_value:.2g} |")
    md.append("")
    for t in diag.tests:
        md += [f"### {t.name}", "", "Baseline: " + "; ".join(t.words_before) + "."]
        if t.words_after:
            md.append("Extended: " + "; ".join(t.words_after) + ".")
        md += ["", "| observable | misfit before | after |", "|---|---|---|"]
        for k, v in t.channel_misfit_before.items():
            a = (t.channel_misfit_after or {}).get(k)
            md.append(f"| {k} | {v:.2f} | {'' if a is None else f'{a:.2f}'} |")
        md += ["", f"![{t.name}](fit_{_safe(t.name)}.png)", ""]
    if diag.ranking:
        md += ["## Candidate causes (measured by sensitivity runs, the contenders by fitting)", "",
               "| candidate | parameter | baseline | sensitivity runs at | predicted | best value (predicted) | "
               "fitted | fitted value | step effect [x noise] |",
               "|---|---|---|---|---|---|---|---|---|"]
        for r in diag.ranking:
            fv = "" if r.fitted is None else f"{r.fitted:.2f}"
            fval = "" if r.fitted_value is None else f"{r.fitted_value:.4g}"
            md.append(f"| {r.name} | {r.parameter} | {r.baseline_value:.4g} | "
                      f"{', '.join(f'{v:.4g}' for v in r.step_values)} | {r.predicted:.2f} | "
                      f"{r.implied_value:.4g} | {fv} | {fval} | {r.step_effect:.2f} |")
        md += ["", "![ranking](ranking.png)", ""]
        for r in diag.ranking:
            md.append(f"- **{r.name}**: {r.rationale}")
        md.append("")
    if diag.fitted:
        f = diag.fitted
        unit = "" if f["unit"] == "-" else f" {f['unit']}"
        md += ["## Extension", "", f"{f['candidate']}: {f['parameter']} = {f['value']:.4g}{unit} "
               f"(baseline {f['baseline_value']:.4g}; {f['fit_runs']} fit runs). {f.get('note', '')}", "",
               f"Job file: `{job.name if job else ''}`", "", "![fit history](fit_history.png)", ""]
    md += ["## Method", "", f"{diag.runs} simulations ({diag.run_seconds:.1f} s). Noise: sample-to-sample "
           "(repeat baseline with another seed), measured-curve roughness and the file's uncertainties; "
           f"degrees of freedom nu1 = {diag.nu[0]:.1f}, nu2 = {diag.nu[1]:.1f}. See vcc/diagnose.py.", ""]
    (out / "diagnosis.md").write_text("\n".join(md), encoding="utf-8")
    return {"markdown": out / "diagnosis.md", "json": out / "diagnosis.json", "job": job, "png": pngs}
