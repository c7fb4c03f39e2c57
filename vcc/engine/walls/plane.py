"""Infinite plane (with an optional circular opening): chamber plates and symmetry planes."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from vcc.engine.forces import W_NX, W_NZ, W_PX, W_PZ, W_RADIUS, W_VX, W_VZ, WALL_PLANE
from vcc.engine.walls.base import Wall, frame, register, unit_vector


@register
@dataclass
class PlaneWall(Wall):
    """Infinite plane through ``point`` [m] with unit ``normal`` pointing into the granular side.

    ``hole_radius`` [m] > 0 opens a circular hole centred on ``point`` (the top plate's opening for the
    penetrometer): particles whose centre lies over the hole do not touch the plane.
    """

    KIND = WALL_PLANE
    GEOMETRY = {"point": "vector", "normal": "vector", "hole_radius": "scalar"}

    point: tuple = (0.0, 0.0, 0.0)
    normal: tuple = (0.0, 0.0, 1.0)
    hole_radius: float = 0.0
    opening: Optional[Callable[["PlaneWall"], float]] = None   # when set, gives hole_radius [m] every step

    def __post_init__(self):
        self.point = np.asarray(self.point, float)
        self.normal = unit_vector(self.normal, "PlaneWall", "normal")
        self.velocity = np.asarray(self.velocity, float)

    def advance(self, dt: float) -> None:
        self.point = self.point + dt * (self.velocity + self.normal_speed * self.normal)

    def pack(self) -> np.ndarray:
        r = self._row()
        r[W_PX:W_PZ + 1] = self.point
        r[W_NX:W_NZ + 1] = self.normal
        r[W_VX:W_VZ + 1] = self.velocity + self.normal_speed * self.normal
        if self.opening is not None:
            self.hole_radius = float(self.opening(self))
        r[W_RADIUS] = self.hole_radius
        return r

    def outward_normal(self, x=None) -> np.ndarray:
        return -self.normal

    def mesh(self, extent: float = 1.0, n: int = 48):
        """An annulus of the plane from hole_radius out to ``extent`` [m] around ``point``, n facets."""
        u, v = frame(self.normal)
        phi = 2.0 * np.pi * np.arange(n) / n
        ring = np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v
        points = np.vstack([self.point + self.hole_radius * ring, self.point + float(extent) * ring])
        faces = []
        for k in range(n):
            k1 = (k + 1) % n
            faces += [4, k, k1, n + k1, n + k]
        return points, np.array(faces, np.int64)
