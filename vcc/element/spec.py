"""The specification of a drained triaxial test of a DEM element (:class:`TriaxialSpec`), checked on construction.

What each field does in the test is told in :mod:`vcc.element.run`."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vcc.analysis.shape import ROTATION_PRESETS, RollingFrictionLaw, rotation_preset

__all__ = ["TriaxialSpec", "SERIES", "GRADINGS", "BOUNDARIES"]

SERIES = ("free", "single_low", "single_high", "variable_low", "variable_high", "fixed")
GRADINGS = ("ticino_ts4",)
BOUNDARIES = ("walls", "periodic")


def _fail(field_name, value, allowed):
    raise ValueError(f"TriaxialSpec.{field_name} = {value!r} is not allowed: {allowed}")


def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(v)


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


@dataclass(frozen=True)
class TriaxialSpec:
    """A drained triaxial compression test of a DEM element. SI units; checked on construction."""

    n_particles: int = 2000            # number of grains [-]
    d_min: float = 0.8e-3              # smallest diameter of the uniform grading [m]
    d_max: float = 1.2e-3              # largest diameter of the uniform grading [m]
    gsd: str | None = None             # named grading instead of the uniform one: 'ticino_ts4'
    gsd_scale: float = 1.0             # the named grading's sizes times this [-]
    density: float = 2500.0            # grain density [kg/m^3]
    shape: str = "prism"               # sample shape: 'prism' (box of six plane walls)
    boundary: str = "walls"            # 'walls' (six rigid servo walls, the seeds' box) or 'periodic' (a
                                       # stress-controlled periodic cell, no walls: vcc.element.periodic)
    aspect_ratio: float = 1.0          # initial height / width of the box [-]
    prep_friction: float = 0.05        # sliding friction while the sample is made and compressed [-]
    confining_stress: float = 100e3    # p0 = sigma3 [Pa]
    friction: float = 0.5              # sliding friction of the shearing stage [-]
    wall_friction: float = 0.0         # [-] (REFERENCE.md sec. 2: frictionless walls)
    E_mod: float = 4.0e8               # PFC effective modulus [Pa]
    k_ratio: float = 2.0               # k_n / k_s [-]
    rotation_preset: str = "free"      # vcc.analysis.shape.rotation_preset name (SERIES)
    mu_r: float | None = None          # one rolling friction for every grain [-]: overrides the preset
    rolling_a: float = 0.1963          # mu_r = a psi^b of the variable series [-]
    rolling_b: float = -8.982          # [-]
    size_correlation: float = 0.0      # rank correlation of psi with grain volume (variable series) [-]
    kr_factor: float = 1.0             # rolling stiffness k_r = kr_factor k_s Rbar^2 [-]
    local_damping: float = 0.7         # PFC local damping, every stage [-]
    inertial_number: float = 5.0e-4    # target I at the start of shearing [-]
    strain_rate: float | None = None   # axial strain rate [1/s]: overrides inertial_number
    axial_strain_max: float = 0.12     # end of the test [-]
    n_records: int = 150               # records along the shearing [-]
    hold_steps: int = 2000             # steps at p0 after the model switch [-]
    strain_radius: float = 2.0         # neighbourhood radius of the local strain [d50]
    band_threshold: float = 0.10       # local deviatoric strain of the shear band [-]
    seed: int = 1
    density_scale: float = 1.0         # masses and inertias times this [-]
    dt_safety: float = 0.2             # time step / critical time step [-]
    servo_gain: float = 0.5            # PFC servo alpha [-]
    servo_trim: float = 2e-3           # integral action of the lateral servos while shearing [1/step]
                                       # (vcc.lab.servo.StressServo integral)
    stress_tolerance: float = 0.005    # isotropic state: every wall within this of p0 [-]
    unbalanced_limit: float = 5.0e-3   # isotropic state: unbalanced-force ratio below this [-]
    max_prep_steps: int = 400_000      # give up making the sample after this many steps [-]

    def __post_init__(self):
        if not (_is_int(self.n_particles) and 8 <= self.n_particles <= 2_000_000):
            _fail("n_particles", self.n_particles, "an integer in [8, 2e6]")
        for name in ("d_min", "d_max", "density", "confining_stress", "E_mod", "k_ratio", "gsd_scale",
                     "aspect_ratio", "density_scale", "kr_factor"):
            v = getattr(self, name)
            if not (_is_number(v) and v > 0):
                _fail(name, v, "must be a finite number > 0" + (" [m]" if name.startswith("d_") else ""))
        if not self.d_min <= self.d_max:
            _fail("d_max", self.d_max, f"must be >= d_min = {self.d_min!r} [m]")
        if self.gsd is not None and self.gsd not in GRADINGS:
            _fail("gsd", self.gsd, f"None (uniform d_min-d_max) or one of {GRADINGS}")
        if self.shape != "prism":
            _fail("shape", self.shape, "'prism' (a box of six servo walls; the cylinder is not implemented)")
        if self.boundary not in BOUNDARIES:
            _fail("boundary", self.boundary, f"one of {list(BOUNDARIES)} ('walls': six rigid servo walls, the seeds' "
                  "box; 'periodic': a stress-controlled periodic cell without walls)")
        if not 0.25 <= self.aspect_ratio <= 4.0:
            _fail("aspect_ratio", self.aspect_ratio, "height / width in [0.25, 4]")
        for name in ("prep_friction", "friction", "wall_friction"):
            v = getattr(self, name)
            if not (_is_number(v) and 0.0 <= v <= 10.0):
                _fail(name, v, "a sliding friction coefficient in [0, 10]")
        if self.rotation_preset not in ROTATION_PRESETS:
            _fail("rotation_preset", self.rotation_preset, f"one of {list(ROTATION_PRESETS)}")
        if self.mu_r is not None and not (_is_number(self.mu_r) and self.mu_r > 0):
            _fail("mu_r", self.mu_r, "None (use the preset) or a finite rolling friction > 0")
        if not (_is_number(self.rolling_a) and self.rolling_a > 0):
            _fail("rolling_a", self.rolling_a, "a finite number > 0 (mu_r = a psi^b: a is the sphere's mu_r)")
        if not _is_number(self.rolling_b):
            _fail("rolling_b", self.rolling_b, "a finite number (<= 0: rounder grains roll more easily)")
        if not (_is_number(self.size_correlation) and -1.0 <= self.size_correlation <= 1.0):
            _fail("size_correlation", self.size_correlation, "a rank correlation in [-1, 1]")
        if not (_is_number(self.local_damping) and 0.0 <= self.local_damping < 1.0):
            _fail("local_damping", self.local_damping, "must lie in [0, 1)")
        if not (_is_number(self.inertial_number) and 0.0 < self.inertial_number <= 0.1):
            _fail("inertial_number", self.inertial_number, "in (0, 0.1] (quasi-static: below 1e-3)")
        if self.strain_rate is not None and not (_is_number(self.strain_rate) and self.strain_rate > 0):
            _fail("strain_rate", self.strain_rate, "None (from inertial_number) or an axial strain rate > 0 [1/s]")
        if not (_is_number(self.axial_strain_max) and 0.0 < self.axial_strain_max <= 0.4):
            _fail("axial_strain_max", self.axial_strain_max, "in (0, 0.4]")
        for name, lo in (("n_records", 2), ("hold_steps", 0), ("max_prep_steps", 1000), ("seed", 0)):
            v = getattr(self, name)
            if not (_is_int(v) and v >= lo):
                _fail(name, v, f"an integer >= {lo}")
        if not (_is_number(self.strain_radius) and 1.0 <= self.strain_radius <= 10.0):
            _fail("strain_radius", self.strain_radius, "in [1, 10] d50 (enough neighbours for a 3-D fit)")
        if not (_is_number(self.band_threshold) and self.band_threshold > 0):
            _fail("band_threshold", self.band_threshold, "a deviatoric strain > 0")
        if not (_is_number(self.dt_safety) and 0.0 < self.dt_safety <= 0.5):
            _fail("dt_safety", self.dt_safety, "in (0, 0.5]")
        if not (_is_number(self.servo_gain) and 0.0 < self.servo_gain < 1.0):
            _fail("servo_gain", self.servo_gain, "PFC's alpha in (0, 1)")
        if not (_is_number(self.servo_trim) and 0.0 <= self.servo_trim < 0.05):
            _fail("servo_trim", self.servo_trim, "in [0, 0.05) per step (0: the plain PFC servo)")
        if not (_is_number(self.stress_tolerance) and 0.0 < self.stress_tolerance < 0.2):
            _fail("stress_tolerance", self.stress_tolerance, "a relative band in (0, 0.2)")
        if not (_is_number(self.unbalanced_limit) and 0.0 < self.unbalanced_limit < 1.0):
            _fail("unbalanced_limit", self.unbalanced_limit, "in (0, 1)")

    # ------------------------------------------------------------------ derived
    @property
    def law(self) -> RollingFrictionLaw:
        return RollingFrictionLaw(self.rolling_a, self.rolling_b)

    @property
    def rotation_mode(self) -> str:
        """'free', 'fixed' or 'resisted' of the shearing stage."""
        if self.mu_r is not None:
            return "resisted"
        return rotation_preset(self.rotation_preset).rotation_mode

    @property
    def label(self) -> str:
        """The rotation case: the preset name, or 'mu_r=<value>' when mu_r is given."""
        return f"mu_r={self.mu_r:g}" if self.mu_r is not None else self.rotation_preset

    def prep_key(self) -> tuple:
        """The fields the prepared isotropic sample depends on."""
        return tuple(getattr(self, f) for f in _PREP_FIELDS)


_PREP_FIELDS = ("n_particles", "d_min", "d_max", "gsd", "gsd_scale", "density", "shape", "boundary", "aspect_ratio",
                "prep_friction", "confining_stress", "wall_friction", "E_mod", "k_ratio", "local_damping", "seed",
                "density_scale", "dt_safety", "servo_gain", "stress_tolerance", "unbalanced_limit",
                "max_prep_steps")
