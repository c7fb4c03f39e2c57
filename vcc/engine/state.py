"""Particle state as plain struct-of-arrays, with fixed capacity that grows on demand; the ONE per-particle
field schema.

Rows [0, n_local) are the particles this rank owns; rows [n_local, n_local + n_ghost) are ghost copies
(periodic images or halo particles of other ranks), refreshed by the domain every step. ``shift`` is the
lattice vector a ghost is displaced by (zero for owned particles) and is kept apart from ``x`` so that a
pair's separation (x_j - x_i) + (shift_j - shift_i) is bitwise the same on every decomposition.

SCHEMA lists every per-particle array once: its name, dtype, trailing shape, unit and roles. Everything that
handles particles by field reads it (never a list of its own):

    ghost     copied into the ghost rows when the halo is rebuilt (domain/: static ghost data; x, v, w are
              refreshed every step by the domain's own kernels)
    migrate   travels with a particle that changes rank (domain/mpi.py)
    restart   saved in a checkpoint and put back on restart (vcc.io.checkpoint): what makes it bit for bit
    snapshot  written into the results file's particle snapshots (vcc.chamber.results)

``domain/`` does not import vcc: it reads the names from the state it is handed (ParticleState.ghost_fields,
.migrate_fields).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GHOST, MIGRATE, RESTART, SNAPSHOT = "ghost", "migrate", "restart", "snapshot"
ROLES = (GHOST, MIGRATE, RESTART, SNAPSHOT)


@dataclass(frozen=True)
class Field:
    """One per-particle array: rows of trailing shape ``shape`` (``per_wall``: (n_walls,) + shape)."""

    name: str
    dtype: type
    shape: tuple
    unit: str              # SI unit ("1": dimensionless)
    roles: frozenset
    doc: str
    per_wall: bool = False  # one row of ``shape`` per wall (wall contact history)
    vector: bool = False    # a vector in the lab frame: turned with the particle when a wedge re-entry turns it

    def trailing(self, n_walls: int = 0) -> tuple:
        """Trailing shape of the array for ``n_walls`` walls."""
        return ((n_walls,) if self.per_wall else ()) + tuple(self.shape)


def _f(name, dtype, shape, unit, roles, doc, per_wall=False, vector=False):
    bad = set(roles) - set(ROLES)
    if bad:
        raise ValueError(f"field {name!r}: roles {sorted(bad)} are not allowed: {ROLES}")
    return Field(name, dtype, shape, unit, frozenset(roles), doc, per_wall, vector)


_ALL = (GHOST, MIGRATE, RESTART, SNAPSHOT)
SCHEMA = (
    _f("gid", np.int64, (), "1", _ALL, "global id"),
    _f("x", np.float64, (3,), "m", (MIGRATE, RESTART, SNAPSHOT), "position"),
    _f("v", np.float64, (3,), "m/s", (MIGRATE, RESTART, SNAPSHOT), "velocity", vector=True),
    _f("w", np.float64, (3,), "rad/s", (MIGRATE, RESTART), "angular velocity", vector=True),
    _f("radius", np.float64, (), "m", _ALL, "radius"),
    _f("mass", np.float64, (), "kg", (GHOST, MIGRATE, RESTART), "mass (after density scaling)"),
    _f("inertia", np.float64, (), "kg m^2", (GHOST, MIGRATE, RESTART), "moment of inertia (after density scaling)"),
    _f("mu_r", np.float64, (), "1", _ALL, "rolling-friction coefficient"),
    _f("psi", np.float64, (), "1", _ALL, "true sphericity"),
    _f("zone", np.int32, (), "1", _ALL, "multi-scale zone tag"),
    _f("shift", np.float64, (3,), "m", (), "ghost image shift (zero for owned rows)"),
    _f("x0", np.float64, (3,), "m", (MIGRATE, RESTART),
       "position at the last neighbour build (the next build comes at the same step after a restart)", vector=True),
    _f("rotation", np.float64, (3,), "rad", (MIGRATE, RESTART, SNAPSHOT),
       "accumulated rotation vector, the integral of w dt", vector=True),
    _f("f_int", np.int64, (3,), "force quantum of the particle (see vcc/forces.py)", (RESTART,),
       "contact force of the last evaluation, fixed point (the first half kick after a restart uses it)",
       vector=True),
    _f("t_int", np.int64, (3,), "torque quantum of the particle (force quantum x radius)", (RESTART,),
       "contact torque of the last evaluation, fixed point", vector=True),
    _f("wall_ht", np.float64, (3,), "m", (MIGRATE, RESTART), "wall contact history: tangential spring",
       per_wall=True, vector=True),
    _f("wall_hr", np.float64, (3,), "N m", (MIGRATE, RESTART), "wall contact history: rolling moment",
       per_wall=True, vector=True),
    _f("turns", np.int32, (), "1", (GHOST, MIGRATE, RESTART),
       "steps of 2 pi / order a rotationally periodic run turned the particle by on re-entering its wedge, mod "
       "order: the copy of the grain this row stands for (domain.rotation; 0 without rotational periodicity)"),
)
FIELDS = {f.name: f for f in SCHEMA}


def fields_with(role: str) -> tuple:
    """Names of the fields that have ``role``, in schema order."""
    if role not in ROLES:
        raise ValueError(f"role = {role!r} is not allowed: one of {ROLES}")
    return tuple(f.name for f in SCHEMA if role in f.roles)


def units(role: str | None = None) -> dict:
    """{name: unit} of every field (or of those with ``role``)."""
    return {f.name: f.unit for f in SCHEMA if role is None or role in f.roles}


class ParticleState:
    """Struct-of-arrays particle storage (owned rows first, then ghosts), one array per SCHEMA field."""

    # what the domain copies and moves (read by domain/, which cannot import this module)
    ghost_fields = fields_with(GHOST)
    migrate_fields = fields_with(MIGRATE)
    # the lab-frame vectors a wedge re-entry turns with the particle (domain.rotation.turn_particles)
    turn_fields = tuple(f.name for f in SCHEMA if f.vector)

    def __init__(self, capacity: int = 16, n_walls: int = 0):
        self.capacity = 0
        self.n_local = 0
        self.n_ghost = 0
        self.n_walls = n_walls
        for f in SCHEMA:
            setattr(self, f.name, np.zeros((0,) + f.trailing(n_walls), f.dtype))
        self.reserve(capacity)

    @property
    def n_total(self) -> int:
        return self.n_local + self.n_ghost

    def reserve(self, capacity: int) -> None:
        """Grow every array to hold at least ``capacity`` rows (keeps contents)."""
        if capacity <= self.capacity:
            return
        capacity = max(capacity, int(self.capacity * 1.5) + 16)
        for f in SCHEMA:
            old = getattr(self, f.name)
            new = np.zeros((capacity,) + f.trailing(self.n_walls), f.dtype)
            new[: len(old)] = old
            setattr(self, f.name, new)
        self.capacity = capacity

    def add_walls(self, n_walls: int) -> None:
        """Widen the per-wall arrays to ``n_walls`` walls (the new walls' history zero)."""
        n_old = self.n_walls
        for f in SCHEMA:
            if f.per_wall:
                old = getattr(self, f.name)
                new = np.zeros((old.shape[0],) + f.trailing(n_walls), f.dtype)
                new[:, :n_old] = old[:, :n_old]
                setattr(self, f.name, new)
        self.n_walls = n_walls

    def permute_local(self, order: np.ndarray) -> None:
        """Owned rows become rows ``order`` (a permutation or a subset: then n_local = len(order)).

        Used for spatial sorting and to drop particles that left; ghosts are dropped and must be rebuilt.
        """
        m = len(order)
        for f in SCHEMA:
            a = getattr(self, f.name)
            a[:m] = a[order]
        self.n_local = m
        self.n_ghost = 0

    def local(self, name: str) -> np.ndarray:
        return getattr(self, name)[: self.n_local]


def sphere_mass_inertia(radius: np.ndarray, density: np.ndarray | float):
    """Mass [kg] and moment of inertia [kg m^2] of solid spheres of radius [m] and density [kg/m^3]."""
    mass = 4.0 / 3.0 * math.pi * np.asarray(radius) ** 3 * density
    return mass, 0.4 * mass * np.asarray(radius) ** 2
