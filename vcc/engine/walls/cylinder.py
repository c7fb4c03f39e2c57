"""The inside of a cylinder, whole or a ring of an axial span: the chamber's lateral wall."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vcc.engine.forces import W_AMAX, W_AMIN, W_NX, W_NZ, W_PX, W_PZ, W_RADIUS, W_VR, W_VX, W_VZ, WALL_CYLINDER
from vcc.engine.walls.base import Wall, check_positive, check_span, register, tube_mesh, unit_vector


@dataclass
class TubeWall(Wall):
    """What the chamber's lateral rings and the penetrometer's sleeve and shaft share: a circular tube of
    ``radius`` [m] about the axis through ``point`` [m] along ``axis``, over the axial span [span[0], span[1])
    [m] from ``point`` (a particle belongs to it when its centre lies in the span). Not a wall kind by itself:
    :class:`CylinderWall` (particles inside, radius servo-driven) and ``ShaftWall`` (outside, rigid) are."""

    GEOMETRY = {"point": "vector", "axis": "vector", "radius": "scalar", "span": "span"}

    point: tuple = (0.0, 0.0, 0.0)
    axis: tuple = (0.0, 0.0, 1.0)
    radius: float = 1.0
    span: tuple = (-np.inf, np.inf)

    def __post_init__(self):
        owner = type(self).__name__
        self.point = np.asarray(self.point, float)
        self.axis = unit_vector(self.axis, owner, "axis")
        self.velocity = np.asarray(self.velocity, float)
        check_positive(owner, "radius", self.radius)
        check_span(owner, self.span)

    def advance(self, dt: float) -> None:
        self.point = self.point + dt * self.velocity

    def pack(self) -> np.ndarray:
        r = self._row()
        r[W_PX:W_PZ + 1] = self.point
        r[W_NX:W_NZ + 1] = self.axis
        r[W_RADIUS] = self.radius
        r[W_VX:W_VZ + 1] = self.velocity
        r[W_AMIN], r[W_AMAX] = self.span
        return r

    def mesh(self, extent: float = 1.0, n: int = 48):
        """The tube over its span, infinite ends cut at +-``extent`` [m] from ``point``."""
        a0, a1 = (float(np.clip(a, -extent, extent)) for a in self.span)
        return tube_mesh(self.point, self.axis, self.radius, a0, a1, n)


@register
@dataclass
class CylinderWall(TubeWall):
    """Inside of a cylinder: axis through ``point`` [m] along ``axis``, ``radius`` [m]; particles inside.

    ``span`` [m] limits it to a ring: it touches particles whose centre lies at an axial distance in
    [span[0], span[1]) from ``point`` (the lateral wall of a chamber is a stack of independently driven rings).
    Its normal speed [m/s] moves the radius (positive outwards).
    """

    KIND = WALL_CYLINDER

    def advance(self, dt: float) -> None:
        super().advance(dt)
        self.radius = self.radius + dt * self.normal_speed

    def pack(self) -> np.ndarray:
        r = super().pack()
        r[W_VR] = self.normal_speed
        return r
