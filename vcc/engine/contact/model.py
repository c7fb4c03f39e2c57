"""A contact model: one normal/shear law, friction, damping and optional rolling resistance, packed for numba."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import layout as L
from ._validate import non_negative, require
from .damping import ViscousDamping
from .hertz import HertzMindlin
from .linear import LinearSpring
from .rolling import RollingResistance


@dataclass(frozen=True)
class ContactModel:
    """Everything a contact needs besides geometry and the particles' own mu_r."""

    law: LinearSpring | HertzMindlin
    friction: float = 0.5                                        # sliding friction mu [-]
    damping: ViscousDamping = field(default_factory=ViscousDamping)
    rolling: RollingResistance | None = None                     # None: rotation unresisted

    def __post_init__(self):
        require(isinstance(self.law, (LinearSpring, HertzMindlin)), "ContactModel", "law", self.law,
                "a LinearSpring or HertzMindlin")
        non_negative("ContactModel", "friction", self.friction)
        require(isinstance(self.damping, ViscousDamping), "ContactModel", "damping", self.damping,
                "a ViscousDamping")
        require(self.rolling is None or isinstance(self.rolling, RollingResistance), "ContactModel", "rolling",
                self.rolling, "None or a RollingResistance")

    def pack(self) -> np.ndarray:
        p = np.zeros(L.SIZE)
        self.law.pack_into(p)
        p[L.MU] = self.friction
        self.damping.pack_into(p)
        if self.rolling is not None:
            self.rolling.pack_into(p)
        return p

    def with_friction(self, mu: float) -> "ContactModel":
        return ContactModel(self.law, mu, self.damping, self.rolling)

    def frictionless(self) -> "ContactModel":
        """The same law without sliding or rolling friction (the VCC's walls)."""
        return ContactModel(self.law, 0.0, self.damping, None)

    def critical_time_step(self, mass_min: float, radius_min: float, radius_max: float,
                           inertia_min: float | None = None, density: float | None = None) -> float:
        """Estimate of the critical time step [s] of the explicit integration.

        Linear springs: min over the stiffest contact of the lightest particle of sqrt(m/k_n) and, for
        rotation, sqrt(I/(k_s R^2)) (a single-contact oscillator is stable below 2 sqrt(m*/k), m* = m/2;
        several contacts stiffen a particle, hence no factor 2). Hertz: the Rayleigh time
        pi R sqrt(rho/G) / (0.1631 nu + 0.8766) of the smallest grain (Li et al. 2005).
        """
        if isinstance(self.law, HertzMindlin):
            require(density is not None, "ContactModel", "density", density, "needed for the Rayleigh time")
            g = self.law.E / (2.0 * (1.0 + self.law.nu))
            return math.pi * radius_min * math.sqrt(density / g) / (0.1631 * self.law.nu + 0.8766)
        kn = self.law.max_normal_stiffness(radius_min, radius_max)
        if self.law.deformability:
            kn_small = math.pi * radius_min * self.law.E_mod   # ball-wall contact of the smallest grain
            ks_small = kn_small / self.law.k_ratio
        else:
            kn_small, ks_small = kn, self.law.ks
        dt = math.sqrt(mass_min / kn_small)
        if inertia_min is not None:
            dt = min(dt, math.sqrt(inertia_min / (ks_small * radius_min**2)))
        return dt

    def force_scale(self, radius):
        """Normal force [N] of a grain of radius [m] (scalar or array) at 5 % overlap against a wall.

        Sets the fixed-point quantum of each particle's force sums (see vcc/forces.py).
        """
        r = np.asarray(radius, float)
        overlap = 0.05 * r
        if isinstance(self.law, HertzMindlin):
            out = 4.0 / 3.0 * self.law.E_star * np.sqrt(r) * overlap**1.5
        elif self.law.deformability:
            out = np.pi * r * self.law.E_mod * overlap
        else:
            out = self.law.kn * overlap
        return float(out) if out.ndim == 0 else out
