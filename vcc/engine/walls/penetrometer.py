"""The penetrometer's rigid walls: the conical tip and the sleeve/shaft (outside of a cylinder).

Their numbers come from the one penetrometer geometry, cone.Penetrometer (:func:`cone_tip_of`,
:func:`shaft_of`); the contact kernel's cone branch (vcc.engine.forces.wall_geometry) reads them from the
packed row, and tests/cone/test_cone.py checks its distances against Penetrometer.surface_distance.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cone import Penetrometer

from vcc.engine.forces import W_ANGLE, W_NX, W_NZ, W_PX, W_PZ, W_RADIUS, W_VX, W_VZ, WALL_CONE, \
    WALL_SHAFT
from vcc.engine.walls.base import Wall, check_positive, register, unit_vector
from vcc.engine.walls.cylinder import TubeWall


@register
@dataclass
class ConeTipWall(Wall):
    """Outside of a rigid conical tip: apex at ``point`` [m], ``axis`` from the apex into the body, half-angle
    ``half_angle`` [rad] (30 deg for the standard 60 deg tip), base radius ``radius`` [m]. The base rim is part
    of the tip; above the base (height radius / tan(half_angle)) the sleeve takes over. Moves rigidly at
    ``velocity`` [m/s].
    """

    KIND = WALL_CONE
    GEOMETRY = {"point": "vector", "axis": "vector", "radius": "scalar", "half_angle": "scalar"}

    point: tuple = (0.0, 0.0, 0.0)
    axis: tuple = (0.0, 0.0, 1.0)
    half_angle: float = math.pi / 6.0
    radius: float = 0.0178

    def __post_init__(self):
        self.point = np.asarray(self.point, float)
        self.axis = unit_vector(self.axis, "ConeTipWall", "axis")
        self.velocity = np.asarray(self.velocity, float)
        check_positive("ConeTipWall", "radius", self.radius)
        if not (0.0 < self.half_angle < 0.5 * math.pi):
            raise ValueError(f"ConeTipWall.half_angle = {self.half_angle!r} is not allowed: in (0, pi/2) [rad]")

    @property
    def geometry(self) -> Penetrometer:
        """The tip as the one penetrometer geometry (its diameter and apex angle)."""
        return Penetrometer(diameter=2.0 * self.radius, apex_angle=2.0 * self.half_angle, sleeve_length=0.0,
                            shaft_length=1.0)

    @property
    def height(self) -> float:
        """Axial length of the tip [m]."""
        return self.geometry.tip_height

    def advance(self, dt: float) -> None:
        self.point = self.point + dt * self.velocity

    def pack(self) -> np.ndarray:
        r = self._row()
        r[W_PX:W_PZ + 1] = self.point
        r[W_NX:W_NZ + 1] = self.axis
        r[W_RADIUS] = self.radius
        r[W_ANGLE] = self.half_angle
        r[W_VX:W_VZ + 1] = self.velocity
        return r

    def mesh(self, extent: float = 1.0, n: int = 48):
        """The conical surface from the apex to the base rim (Penetrometer.surface_mesh, no shaft)."""
        return self.geometry.surface_mesh(self.point, self.axis, n, shaft_length=0.0)


@register
@dataclass
class ShaftWall(TubeWall):
    """Outside of a rigid cylinder of ``radius`` [m] about the axis through ``point`` [m] along ``axis``, over
    the axial span [span[0], span[1]) [m] from ``point`` (the penetrometer's friction sleeve and shaft)."""

    KIND = WALL_SHAFT

    radius: float = 0.0178
    span: tuple = (0.0, 1.0)


def penetrometer_walls(pen: Penetrometer, apex, velocity, tip_contact, sleeve_contact, shaft_contact,
                       axis=(0.0, 0.0, 1.0)) -> list:
    """[tip, sleeve (if pen.sleeve_length > 0), sleeve_upper (the frictional length beyond the standard sleeve,
    if any), shaft] walls of ``pen`` with its apex at ``apex`` [m], axis from the apex into the body, all moving
    at ``velocity`` (3-vector [m/s]), with their contact models (the upper sleeve: the sleeve's). Every number
    (radius, half angle, spans) is the Penetrometer's."""
    sp = pen.spans()
    vel = tuple(velocity)
    walls = [ConeTipWall(name="cone_tip", point=tuple(apex), axis=tuple(axis), half_angle=pen.half_angle,
                         radius=pen.radius, velocity=vel, contact=tip_contact)]
    if pen.sleeve_length > 0:
        walls.append(ShaftWall(name="cone_sleeve", point=tuple(apex), axis=tuple(axis), radius=pen.radius,
                               span=sp["sleeve"], velocity=vel, contact=sleeve_contact))
    if "sleeve_upper" in sp:
        walls.append(ShaftWall(name="cone_sleeve_upper", point=tuple(apex), axis=tuple(axis), radius=pen.radius,
                               span=sp["sleeve_upper"], velocity=vel, contact=sleeve_contact))
    walls.append(ShaftWall(name="cone_shaft", point=tuple(apex), axis=tuple(axis), radius=pen.radius,
                           span=sp["shaft"], velocity=vel, contact=shaft_contact))
    return walls
