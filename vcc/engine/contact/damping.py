"""Damping: viscous contact dashpots and PFC local (non-viscous) damping.

Viscous (per contact, normal and tangential):
    c = eta * m_eff + 2 * beta * sqrt(m_eff * k)        [N s/m]
with ``beta`` a critical-damping ratio (beta = 1 is critical for the normal oscillator; Tsuji et al. 1992)
and ``eta`` a mass-proportional rate [1/s] (LAMMPS ``damping mass_velocity``). For a linear spring the
normal coefficient of restitution is e = exp(-pi beta / sqrt(1 - beta^2)).

Local damping (Cundall 1987; Itasca PFC): per degree of freedom of each particle
    F_d = -alpha * |F| * sign(v)
A free oscillator loses amplitude by sqrt((1 - alpha)/(1 + alpha)) every half cycle.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import layout as L
from ._validate import non_negative, require


@dataclass(frozen=True)
class ViscousDamping:
    """Contact dashpots as critical-damping ratios and/or mass-proportional rates."""

    normal_ratio: float = 0.0       # beta_n [-]
    shear_ratio: float = 0.0        # beta_t [-]
    normal_rate: float = 0.0        # eta_n [1/s]
    shear_rate: float = 0.0         # eta_t [1/s]

    def __post_init__(self):
        for f in ("normal_ratio", "shear_ratio", "normal_rate", "shear_rate"):
            non_negative("ViscousDamping", f, getattr(self, f))

    @staticmethod
    def from_restitution(e: float, shear_ratio: float | None = None) -> "ViscousDamping":
        """Normal ratio giving restitution ``e`` in (0, 1] for linear springs (with the F_n >= 0 clamp)."""
        require(isinstance(e, (int, float)) and 0.0 < e <= 1.0, "ViscousDamping", "restitution", e,
                "coefficient of restitution must lie in (0, 1]")
        lo, hi = 0.0, 1.0 - 1e-12
        for _ in range(200):   # restitution_linear falls monotonically with beta
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if restitution_linear(mid) > e else (lo, mid)
        beta = 0.5 * (lo + hi)
        return ViscousDamping(normal_ratio=beta, shear_ratio=beta if shear_ratio is None else shear_ratio)

    def pack_into(self, p: np.ndarray) -> None:
        p[L.ETA_N], p[L.ETA_T] = self.normal_rate, self.shear_rate
        p[L.BETA_N], p[L.BETA_T] = self.normal_ratio, self.shear_ratio


def restitution_linear(beta: float) -> float:
    """Normal restitution [-] of a linear spring-dashpot, critical-damping ratio beta < 1, F_n clamped >= 0.

    delta(t) = v0/wd exp(-beta w t) sin(wd t) until the total force k delta + c delta' first vanishes, at
    tan(wd t*) = -2 beta s / (1 - 2 beta^2) with s = sqrt(1 - beta^2); the grains then separate at the speed
    they have at t* (Schwager & Poeschel 2007). Without the clamp it would be exp(-pi beta / s).
    """
    s = math.sqrt(1.0 - beta * beta)
    th = math.pi - math.atan2(2.0 * beta * s, 1.0 - 2.0 * beta * beta)
    return math.exp(-beta * th / s) * abs(math.cos(th) - beta / s * math.sin(th))


@dataclass(frozen=True)
class LocalDamping:
    """PFC local damping coefficient alpha in [0, 1)."""

    alpha: float = 0.0  # [-]

    def __post_init__(self):
        require(isinstance(self.alpha, (int, float)) and 0.0 <= self.alpha < 1.0, "LocalDamping", "alpha",
                self.alpha, "must lie in [0, 1)")
