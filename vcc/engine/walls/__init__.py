"""Boundaries: a registry of wall kinds, fixed, moving, or driven by a controller.

A wall is the contact partner of infinite radius and mass: its contacts call the same kernel as particle
pairs. Each wall reports, every step, the total force particles exert on it [N] and the sum of its contacts'
normal stiffness [N/m] (what a stress servo needs), both summed in fixed point so the reading is the same on
any number of ranks.

Kinds (one module each; every one with its pack() into the kernel's wall table, its serialisation from its
GEOMETRY, and its mesh for output; see base.py):

    PlaneWall      plane.py          infinite plane, optional opening (plates, symmetry planes)
    CylinderWall   cylinder.py       inside of a cylinder or of a ring of it (the lateral wall)
    ConeTipWall    penetrometer.py   outside of the conical tip
    ShaftWall      penetrometer.py   outside of a cylinder over a span (sleeve, shaft)
"""
from vcc.engine.walls.base import RECORD_UNITS, WALL_KINDS, Controller, Wall, WallReading, register
from vcc.engine.walls.cylinder import CylinderWall
from vcc.engine.walls.penetrometer import ConeTipWall, ShaftWall, penetrometer_walls
from vcc.engine.walls.plane import PlaneWall

__all__ = ["Controller", "ConeTipWall", "CylinderWall", "PlaneWall", "RECORD_UNITS", "ShaftWall", "WALL_KINDS",
           "Wall", "WallReading", "penetrometer_walls", "register"]
