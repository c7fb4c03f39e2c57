"""Boundaries: infinite planes and the inside of a cylinder, fixed, moving, or driven by a controller.

A wall is the contact partner of infinite radius and mass: its contacts call the same kernel as particle
pairs. Each wall reports, every step, the total force particles exert on it [N] and the sum of its contacts'
normal stiffness [N/m] (what a stress servo needs), both summed in fixed point so the reading is the same on
any number of ranks.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from vcc.engine.forces import W_AMAX, W_AMIN, W_ANGLE, W_KIND, W_NX, W_NY, W_NZ, W_PX, W_PY, W_PZ, W_RADIUS, W_SIZE, \
    W_VR, W_VX, W_VY, W_VZ, WALL_CONE, WALL_CYLINDER, WALL_PLANE, WALL_SHAFT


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


def _unit(a, owner, name):
    a = np.asarray(a, float)
    n = np.linalg.norm(a)
    if a.shape != (3,) or not np.isfinite(n) or n == 0.0:
        raise ValueError(f"{owner}.{name} = {a!r} is not allowed: a non-zero 3-vector")
    return a / n


@dataclass
class Wall:
    """Common motion and reading of walls."""

    name: str = "wall"
    velocity: tuple = (0.0, 0.0, 0.0)        # prescribed translation velocity [m/s]
    controller: Optional[Controller] = None  # when set, drives the normal speed every step
    friction: Optional[float] = None         # sliding friction of its contacts [-]; None: the model's walls
    contact: Optional[object] = None         # its own ContactModel (the cone's stiffness); None: wall_contact
    reading: WallReading = field(default=None, repr=False)
    normal_speed: float = 0.0                # [m/s], set by the controller (or by hand)

    def row(self) -> np.ndarray:
        raise NotImplementedError


@dataclass
class PlaneWall(Wall):
    """Infinite plane through ``point`` [m] with unit ``normal`` pointing into the granular side.

    ``hole_radius`` [m] > 0 opens a circular hole centred on ``point`` (the top plate's opening for the
    penetrometer): particles whose centre lies over the hole do not touch the plane.
    """

    point: tuple = (0.0, 0.0, 0.0)
    normal: tuple = (0.0, 0.0, 1.0)
    hole_radius: float = 0.0
    opening: Optional[Callable[["PlaneWall"], float]] = None   # when set, gives hole_radius [m] every step

    def __post_init__(self):
        self.point = np.asarray(self.point, float)
        self.normal = _unit(self.normal, "PlaneWall", "normal")
        self.velocity = np.asarray(self.velocity, float)

    def advance(self, dt: float) -> None:
        self.point = self.point + dt * (self.velocity + self.normal_speed * self.normal)

    def row(self) -> np.ndarray:
        r = np.zeros(W_SIZE)
        r[W_KIND] = WALL_PLANE
        r[W_PX:W_PZ + 1] = self.point
        r[W_NX:W_NZ + 1] = self.normal
        r[W_VX:W_VZ + 1] = self.velocity + self.normal_speed * self.normal
        if self.opening is not None:
            self.hole_radius = float(self.opening(self))
        r[W_RADIUS] = self.hole_radius
        return r

    def outward_normal(self, x=None) -> np.ndarray:
        return -self.normal


@dataclass
class CylinderWall(Wall):
    """Inside of a cylinder: axis through ``point`` [m] along ``axis``, ``radius`` [m]; particles inside.

    ``span`` [m] limits it to a ring: it touches particles whose centre lies at an axial distance in
    [span[0], span[1]) from ``point`` (the lateral wall of a chamber is a stack of independently driven rings).
    """

    point: tuple = (0.0, 0.0, 0.0)
    axis: tuple = (0.0, 0.0, 1.0)
    radius: float = 1.0
    span: tuple = (-np.inf, np.inf)

    def __post_init__(self):
        self.point = np.asarray(self.point, float)
        self.axis = _unit(self.axis, "CylinderWall", "axis")
        self.velocity = np.asarray(self.velocity, float)
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"CylinderWall.radius = {self.radius!r} is not allowed: must be > 0 [m]")
        if len(tuple(self.span)) != 2 or not self.span[0] < self.span[1]:
            raise ValueError(f"CylinderWall.span = {self.span!r} is not allowed: (start, end) [m] with start < end")

    def advance(self, dt: float) -> None:
        self.point = self.point + dt * self.velocity
        self.radius = self.radius + dt * self.normal_speed

    def row(self) -> np.ndarray:
        r = np.zeros(W_SIZE)
        r[W_KIND] = WALL_CYLINDER
        r[W_PX:W_PZ + 1] = self.point
        r[W_NX:W_NZ + 1] = self.axis
        r[W_RADIUS] = self.radius
        r[W_VX:W_VZ + 1] = self.velocity
        r[W_VR] = self.normal_speed
        r[W_AMIN], r[W_AMAX] = self.span
        return r


@dataclass
class ConeTipWall(Wall):
    """Outside of a rigid conical tip: apex at ``point`` [m], ``axis`` from the apex into the body, half-angle
    ``half_angle`` [rad] (30 deg for the standard 60 deg tip), base radius ``radius`` [m]. The base rim is part
    of the tip; above the base (height radius / tan(half_angle)) the sleeve takes over. Moves rigidly at
    ``velocity`` [m/s].
    """

    point: tuple = (0.0, 0.0, 0.0)
    axis: tuple = (0.0, 0.0, 1.0)
    half_angle: float = math.pi / 6.0
    radius: float = 0.0178

    def __post_init__(self):
        self.point = np.asarray(self.point, float)
        self.axis = _unit(self.axis, "ConeTipWall", "axis")
        self.velocity = np.asarray(self.velocity, float)
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"ConeTipWall.radius = {self.radius!r} is not allowed: must be > 0 [m]")
        if not (0.0 < self.half_angle < 0.5 * math.pi):
            raise ValueError(f"ConeTipWall.half_angle = {self.half_angle!r} is not allowed: in (0, pi/2) [rad]")

    @property
    def height(self) -> float:
        """Axial length of the tip [m]."""
        return self.radius / math.tan(self.half_angle)

    def advance(self, dt: float) -> None:
        self.point = self.point + dt * self.velocity

    def row(self) -> np.ndarray:
        r = np.zeros(W_SIZE)
        r[W_KIND] = WALL_CONE
        r[W_PX:W_PZ + 1] = self.point
        r[W_NX:W_NZ + 1] = self.axis
        r[W_RADIUS] = self.radius
        r[W_ANGLE] = self.half_angle
        r[W_VX:W_VZ + 1] = self.velocity
        return r


@dataclass
class ShaftWall(Wall):
    """Outside of a rigid cylinder of ``radius`` [m] about the axis through ``point`` [m] along ``axis``, over
    the axial span [span[0], span[1]) [m] from ``point`` (the penetrometer's friction sleeve and shaft)."""

    point: tuple = (0.0, 0.0, 0.0)
    axis: tuple = (0.0, 0.0, 1.0)
    radius: float = 0.0178
    span: tuple = (0.0, 1.0)

    def __post_init__(self):
        self.point = np.asarray(self.point, float)
        self.axis = _unit(self.axis, "ShaftWall", "axis")
        self.velocity = np.asarray(self.velocity, float)
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"ShaftWall.radius = {self.radius!r} is not allowed: must be > 0 [m]")
        if len(tuple(self.span)) != 2 or not self.span[0] < self.span[1]:
            raise ValueError(f"ShaftWall.span = {self.span!r} is not allowed: (start, end) [m] with start < end")

    def advance(self, dt: float) -> None:
        self.point = self.point + dt * self.velocity

    def row(self) -> np.ndarray:
        r = np.zeros(W_SIZE)
        r[W_KIND] = WALL_SHAFT
        r[W_PX:W_PZ + 1] = self.point
        r[W_NX:W_NZ + 1] = self.axis
        r[W_RADIUS] = self.radius
        r[W_VX:W_VZ + 1] = self.velocity
        r[W_AMIN], r[W_AMAX] = self.span
        return r
