"""What every wall kind shares: motion, the reading, the kind registry and the generic serialisation.

A wall kind is a dataclass subclass of :class:`Wall` registered with :func:`register`. It declares

    KIND       its code in the packed wall table (vcc.engine.forces WALL_*: the kernel's branch)
    GEOMETRY   {attribute: "vector" | "scalar" | "span"}: the state that defines it, saved in a checkpoint
               and put back on restart (point, normal/axis, radius, ...)
    pack()     its row of the kernel's wall table (pure: reads the wall, writes nothing but the row)
    mesh()     its surface for output, (points (N, 3) [m], faces: VTK's flat [n, i0, ..., n, ...] list)

record() / restore() / from_record() serialise any registered kind from GEOMETRY alone, so the checkpoint
knows no kind by name (vcc.io.checkpoint reads WALL_KINDS).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from vcc.engine.forces import W_SIZE


@dataclass
class WallReading:
    """What a wall felt at the last force evaluation."""

    force: np.ndarray        # force exerted by the particles on the wall [N]
    stiffness: float         # sum of the normal stiffness of its contacts [N/m]
    contacts: int            # number of particles touching it [-]
    normal_force: float      # sum of its contacts' normal forces, pressing into the wall [N]


# A controller maps (wall, reading, dt [s]) to the wall's normal speed [m/s] (plane: along its normal,
# positive into the granular side; cylinder: radial, positive outwards).
Controller = Callable[["Wall", WallReading, float], float]

# class name -> wall class; filled by @register (the checkpoint's table of kinds)
WALL_KINDS: dict = {}
# units of the saved geometry and motion (checkpoint attribute "units")
RECORD_UNITS = {"point": "m", "velocity": "m/s", "normal_speed": "m/s", "radius": "m", "span": "m",
                "hole_radius": "m", "half_angle": "rad", "reading_force": "N", "reading_stiffness": "N/m",
                "reading_normal_force": "N"}


def register(cls):
    """Class decorator: a wall kind the checkpoint can save and rebuild."""
    for name, how in cls.GEOMETRY.items():
        if how not in ("vector", "scalar", "span"):
            raise TypeError(f"{cls.__name__}.GEOMETRY[{name!r}] = {how!r}: 'vector', 'scalar' or 'span'")
    WALL_KINDS[cls.__name__] = cls
    return cls


def unit_vector(a, owner, name):
    a = np.asarray(a, float)
    n = np.linalg.norm(a)
    if a.shape != (3,) or not np.isfinite(n) or n == 0.0:
        raise ValueError(f"{owner}.{name} = {a!r} is not allowed: a non-zero 3-vector")
    return a / n


def check_positive(owner, name, value):
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{owner}.{name} = {value!r} is not allowed: must be > 0 [m]")


def check_span(owner, span):
    if len(tuple(span)) != 2 or not span[0] < span[1]:
        raise ValueError(f"{owner}.span = {span!r} is not allowed: (start, end) [m] with start < end")


def _saved(value, how):
    if how == "vector":
        return np.asarray(value, float)
    if how == "span":
        return np.asarray(value, float)
    return float(value)


def _restored(value, how):
    if how == "vector":
        return np.array(value, float)
    if how == "span":
        return tuple(float(v) for v in value)
    return float(value)


@dataclass
class Wall:
    """Common motion and reading of walls."""

    KIND = None        # class attributes (not dataclass fields), set by each kind
    GEOMETRY = None

    name: str = "wall"
    velocity: tuple = (0.0, 0.0, 0.0)        # prescribed translation velocity [m/s]
    controller: Optional[Controller] = None  # when set, drives the normal speed every step
    friction: Optional[float] = None         # sliding friction of its contacts [-]; None: the model's walls
    contact: Optional[object] = None         # its own ContactModel (the cone's stiffness); None: wall_contact
    reading: WallReading = field(default=None, repr=False)
    normal_speed: float = 0.0                # [m/s], set by the controller (or by hand)

    def _row(self) -> np.ndarray:
        r = np.zeros(W_SIZE)
        r[0] = self.KIND
        return r

    def pack(self) -> np.ndarray:
        raise NotImplementedError

    def mesh(self, extent: float = 1.0, n: int = 48):
        """Surface for output: (points (N, 3) [m], VTK faces); infinite walls are cut to ``extent`` [m]."""
        raise NotImplementedError

    # ------------------------------------------------------------------ serialisation (checkpoint)
    def record(self) -> dict:
        """The wall's class, name, motion and GEOMETRY as a flat dict of numbers and arrays."""
        rec = {"class": type(self).__name__, "name": self.name,
               "velocity": np.asarray(self.velocity, float), "normal_speed": float(self.normal_speed),
               "friction": np.nan if self.friction is None else float(self.friction),
               "has_friction": self.friction is not None}
        for name, how in self.GEOMETRY.items():
            rec[name] = _saved(getattr(self, name), how)
        return rec

    def restore(self, rec: dict) -> None:
        """Put the saved motion and geometry of ``rec`` (a record() of the same kind) back."""
        self.velocity = np.array(rec["velocity"], float)
        self.normal_speed = float(rec["normal_speed"])
        self.friction = float(rec["friction"]) if rec["has_friction"] else None
        for name, how in self.GEOMETRY.items():
            if name in rec:          # a geometry field added later keeps its default
                setattr(self, name, _restored(rec[name], how))

    @classmethod
    def from_record(cls, rec: dict) -> "Wall":
        """A wall of this kind with the saved state of ``rec`` (no controller, no own contact model)."""
        kw = {name: _restored(rec[name], how) for name, how in cls.GEOMETRY.items() if name in rec}
        return cls(name=rec["name"], velocity=tuple(rec["velocity"]),
                   friction=float(rec["friction"]) if rec["has_friction"] else None, **kw)


def frame(axis):
    """Two unit vectors u, v with (u, v, axis) right-handed and orthonormal."""
    e = np.asarray(axis, float)
    u = np.cross(e, [1.0, 0.0, 0.0] if abs(e[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    return u, np.cross(e, u)


def tube_mesh(point, axis, radius, a0, a1, n):
    """Open tube of ``radius`` about the axis through ``point`` over the axial span [a0, a1] [m], n facets."""
    point = np.asarray(point, float)
    e = np.asarray(axis, float)
    u, v = frame(e)
    phi = 2.0 * np.pi * np.arange(n) / n
    ring = radius * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
    points = np.vstack([point + a0 * e + ring, point + a1 * e + ring])
    faces = []
    for k in range(n):
        k1 = (k + 1) % n
        faces += [4, k, k1, n + k1, n + k]
    return points, np.array(faces, np.int64)
