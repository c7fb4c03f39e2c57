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
import math
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from vcc.diagnose.candidates import CANDIDATES, Candidate, candidate
from vcc.diagnose.compare import Comparison, build_comparison
from vcc.diagnose.models import Observed, RunCache
from vcc.diagnose.settings import DiagnoseSettings
from vcc.diagnose.statistics import _phi
from vcc.diagnose.words import _features_tx, describe

__all__ = ["Ranked", "TestResult", "Diagnosis", "diagnose", "precompute"]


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
