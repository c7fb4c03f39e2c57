"""Particle state as plain struct-of-arrays, with fixed capacity that grows on demand.

Rows [0, n_local) are the particles this rank owns; rows [n_local, n_local + n_ghost) are ghost copies
(periodic images or halo particles of other ranks), refreshed by the domain every step. ``shift`` is the
lattice vector a ghost is displaced by (zero for owned particles) and is kept apart from ``x`` so that a
pair's separation (x_j - x_i) + (shift_j - shift_i) is bitwise the same on every decomposition.
"""
from __future__ import annotations

import math

import numpy as np

# per-particle arrays and their trailing shape; every one is permuted together on sort and migration
FIELDS = {
    "gid": ((), np.int64),          # global id [-]
    "x": ((3,), np.float64),        # position [m]
    "v": ((3,), np.float64),        # velocity [m/s]
    "w": ((3,), np.float64),        # angular velocity [rad/s]
    "radius": ((), np.float64),     # [m]
    "mass": ((), np.float64),       # [kg] (after density scaling)
    "inertia": ((), np.float64),    # moment of inertia [kg m^2] (after density scaling)
    "mu_r": ((), np.float64),       # rolling-friction coefficient [-]
    "psi": ((), np.float64),        # true sphericity [-]
    "zone": ((), np.int32),         # multi-scale zone tag [-]
    "shift": ((3,), np.float64),    # ghost image shift [m]
    "x0": ((3,), np.float64),       # position at the last neighbour build [m]
    "rotation": ((3,), np.float64), # accumulated rotation vector, the integral of w dt [rad]
    "f_int": ((3,), np.int64),      # contact force, fixed point [force quantum]
    "t_int": ((3,), np.int64),      # contact torque, fixed point [torque quantum]
}


class ParticleState:
    """Struct-of-arrays particle storage (owned rows first, then ghosts)."""

    def __init__(self, capacity: int = 16, n_walls: int = 0):
        self.capacity = 0
        self.n_local = 0
        self.n_ghost = 0
        self.n_walls = n_walls
        for name, (shape, dtype) in FIELDS.items():
            setattr(self, name, np.zeros((0,) + shape, dtype))
        # wall contact history travels with its particle: [tangential xi (m), rolling moment (N m)]
        self.wall_ht = np.zeros((0, n_walls, 3))
        self.wall_hr = np.zeros((0, n_walls, 3))
        self.reserve(capacity)

    @property
    def n_total(self) -> int:
        return self.n_local + self.n_ghost

    def reserve(self, capacity: int) -> None:
        """Grow every array to hold at least ``capacity`` rows (keeps contents)."""
        if capacity <= self.capacity:
            return
        capacity = max(capacity, int(self.capacity * 1.5) + 16)
        for name, (shape, dtype) in FIELDS.items():
            old = getattr(self, name)
            new = np.zeros((capacity,) + shape, dtype)
            new[: len(old)] = old
            setattr(self, name, new)
        for name in ("wall_ht", "wall_hr"):
            old = getattr(self, name)
            new = np.zeros((capacity, self.n_walls, 3))
            new[: len(old)] = old
            setattr(self, name, new)
        self.capacity = capacity

    def permute_local(self, order: np.ndarray) -> None:
        """Owned rows become rows ``order`` (a permutation or a subset: then n_local = len(order)).

        Used for spatial sorting and to drop particles that left; ghosts are dropped and must be rebuilt.
        """
        m = len(order)
        for name in FIELDS:
            a = getattr(self, name)
            a[:m] = a[order]
        self.wall_ht[:m] = self.wall_ht[order]
        self.wall_hr[:m] = self.wall_hr[order]
        self.n_local = m
        self.n_ghost = 0

    def local(self, name: str) -> np.ndarray:
        return getattr(self, name)[: self.n_local]


def sphere_mass_inertia(radius: np.ndarray, density: np.ndarray | float):
    """Mass [kg] and moment of inertia [kg m^2] of solid spheres of radius [m] and density [kg/m^3]."""
    mass = 4.0 / 3.0 * math.pi * np.asarray(radius) ** 3 * density
    return mass, 0.4 * mass * np.asarray(radius) ** 2
