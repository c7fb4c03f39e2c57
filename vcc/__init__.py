"""vcc: DEM of cone penetration tests in a virtual calibration chamber.

The public API. ``vcc`` is the only package that imports ``domain``, ``cone`` and ``scaling``.
"""
from domain import Box

from vcc.engine.contact import ContactModel, HertzMindlin, LinearSpring, LocalDamping, RollingResistance, ViscousDamping
from vcc.engine.errors import SimulationError
from vcc.engine.particles import Particles
from vcc.engine.simulation import RunSettings, Simulation
from vcc.engine.walls import CylinderWall, PlaneWall, WallReading

__version__ = "0.1.0"
__all__ = ["Box", "ContactModel", "HertzMindlin", "LinearSpring", "LocalDamping", "RollingResistance",
           "ViscousDamping", "Particles", "RunSettings", "Simulation", "SimulationError", "CylinderWall",
           "PlaneWall", "WallReading"]
