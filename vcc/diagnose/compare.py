"""A measured test against simulations: channels on one grid with their noise, noise-weighted residuals, the misfit
and its significance (steps 2-3 of :mod:`vcc.diagnose.diagnosis`)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vcc.diagnose.models import Observed
from vcc.diagnose.settings import DiagnoseSettings
from vcc.diagnose.statistics import _running_rms, _tau, f_survival, roughness_sd

__all__ = ["Channel", "Comparison", "build_comparison"]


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
