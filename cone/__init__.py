"""The penetrometer: geometry, motion and reaction measurements (no simulation objects; vcc builds the walls)."""

from .geometry import Penetrometer
from .measure import (FULL_CIRCLE, SteadyState, friction_ratio, inertial_number, moving_average, sector_factor,
                      shear_inertial_number, shear_rate_for, sleeve_friction, steady_state, tip_resistance)

__all__ = ["FULL_CIRCLE", "Penetrometer", "SteadyState", "friction_ratio", "inertial_number", "moving_average",
           "sector_factor", "shear_inertial_number", "shear_rate_for", "sleeve_friction", "steady_state",
           "tip_resistance"]
