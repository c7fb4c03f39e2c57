"""Linear normal and shear springs with Coulomb sliding (Cundall & Strack 1979).

    F_n = k_n * delta                         [N]
    F_t = k_s * xi   (incremental, capped by mu * F_n, see core.py)

Stiffness either given directly (k_n, k_s) or by the PFC "deformability" convention of the VCC studies
(Itasca PFC 5 manual, linear model; Rorato et al. 2020):

    k_n = A * E_mod / L,  A = pi * min(R1, R2)^2,  L = R1 + R2  (ball-wall: L = R1),  k_s = k_n / k_ratio

With the deformability convention a wall is *not* the limit of a huge particle (L -> infinity would give
k_n -> 0); PFC defines the ball-wall contact with L = R1 and so does this module.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import layout as L
from ._validate import positive, require


@dataclass(frozen=True)
class LinearSpring:
    """Linear springs. Give either (kn, ks) or (E_mod, k_ratio)."""

    kn: float | None = None       # normal stiffness [N/m]
    ks: float | None = None       # shear stiffness [N/m]
    E_mod: float | None = None    # PFC effective modulus [Pa]
    k_ratio: float | None = None  # k_n / k_s [-]

    def __post_init__(self):
        direct = self.kn is not None or self.ks is not None
        deform = self.E_mod is not None or self.k_ratio is not None
        require(direct != deform, "LinearSpring", "kn/E_mod", (self.kn, self.E_mod),
                "give either kn and ks [N/m] or E_mod [Pa] and k_ratio, not both or neither")
        if direct:
            positive("LinearSpring", "kn", self.kn)
            positive("LinearSpring", "ks", self.ks)
        else:
            positive("LinearSpring", "E_mod", self.E_mod)
            positive("LinearSpring", "k_ratio", self.k_ratio)

    @property
    def deformability(self) -> bool:
        return self.E_mod is not None

    def pack_into(self, p: np.ndarray) -> None:
        p[L.LAW] = L.LAW_LINEAR
        if self.deformability:
            p[L.K1], p[L.K2], p[L.STIFF_MODE] = self.E_mod, self.k_ratio, 1.0
        else:
            p[L.K1], p[L.K2], p[L.STIFF_MODE] = self.kn, self.ks, 0.0

    def max_normal_stiffness(self, r_min: float, r_max: float) -> float:
        """Largest k_n [N/m] over pairs and walls of radii in [r_min, r_max] [m]."""
        if not self.deformability:
            return float(self.kn)
        # A E / L grows with the smaller radius; ball-wall (L = R) is the stiffest contact.
        return math.pi * r_max**2 * self.E_mod / r_max


@njit(cache=True, error_model="numpy", inline="always")
def stiffness(p, r_i, r_j, overlap):
    """Elastic normal force [N], tangent normal stiffness [N/m] and shear stiffness [N/m].

    r_j = inf marks a wall (PFC ball-wall convention L = R_i).
    """
    if p[L.STIFF_MODE] == 0.0:
        kn = p[L.K1]
        ks = p[L.K2]
    else:
        r_min = min(r_i, r_j)
        length = r_i if math.isinf(r_j) else r_i + r_j
        kn = math.pi * r_min * r_min * p[L.K1] / length
        ks = kn / p[L.K2]
    return kn * overlap, kn, ks
