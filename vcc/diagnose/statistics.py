"""Noise and significance: white-noise sd from a curve's roughness, the integrated autocorrelation time, a running
RMS, the F distribution's survival function (fixed-seed Monte Carlo) and the normal CDF."""
from __future__ import annotations

import math

import numpy as np

__all__ = ["roughness_sd", "f_survival"]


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
