"""Hertz normal contact with Mindlin no-slip tangential stiffness (Mindlin 1949; Di Renzo & Di Maio 2004).

For two spheres of the same material (Young's modulus E, Poisson ratio nu):

    E* = E / (2 (1 - nu^2)),  G* = G / (2 (2 - nu)),  G = E / (2 (1 + nu)),  R* = R1 R2 / (R1 + R2)
    F_n = 4/3 E* sqrt(R*) delta^(3/2)         [N]
    k_n = dF_n/d delta = 2 E* sqrt(R* delta)  [N/m]
    k_t = 8 G* sqrt(R* delta)                 [N/m]

A wall is a sphere of the same material with infinite radius (R* = R1), so a wall contact is exactly the
limit of a huge particle.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import layout as L
from ._validate import positive, require


@dataclass(frozen=True)
class HertzMindlin:
    """Hertz-Mindlin (no slip) contact of identical elastic spheres."""

    E: float        # Young's modulus of the grains [Pa]
    nu: float       # Poisson ratio [-]

    def __post_init__(self):
        positive("HertzMindlin", "E", self.E)
        require(isinstance(self.nu, (int, float)) and -1.0 < self.nu < 0.5, "HertzMindlin", "nu", self.nu,
                "Poisson ratio must lie in (-1, 0.5)")

    @property
    def E_star(self) -> float:
        return self.E / (2.0 * (1.0 - self.nu**2))

    @property
    def G_star(self) -> float:
        return self.E / (2.0 * (1.0 + self.nu)) / (2.0 * (2.0 - self.nu))

    def pack_into(self, p: np.ndarray) -> None:
        p[L.LAW] = L.LAW_HERTZ
        p[L.K1], p[L.K2], p[L.STIFF_MODE] = self.E, self.nu, 0.0

    def max_normal_stiffness(self, r_min: float, r_max: float, overlap_ratio: float = 0.01) -> float:
        """Tangent k_n [N/m] of a wall contact of the largest grain at `overlap_ratio` * radius overlap."""
        return 2.0 * self.E_star * math.sqrt(r_max * overlap_ratio * r_max)


@njit(cache=True, error_model="numpy", inline="always")
def stiffness(p, r_i, r_j, overlap):
    """Elastic normal force [N], tangent normal stiffness [N/m], tangential stiffness [N/m]."""
    E = p[L.K1]
    nu = p[L.K2]
    e_star = E / (2.0 * (1.0 - nu * nu))
    g_star = E / (2.0 * (1.0 + nu)) / (2.0 * (2.0 - nu))
    r_star = r_i if math.isinf(r_j) else r_i * r_j / (r_i + r_j)
    a = math.sqrt(r_star * overlap)      # contact radius [m]
    kn = 2.0 * e_star * a
    return (2.0 / 3.0) * kn * overlap, kn, 8.0 * g_star * a
