"""Job files: TOML -> frozen dataclasses, validated before any particle is made.

A job file (``jobs/*.toml``) has a top-level ``name`` and ``description`` and one table per section::

    [chamber]        diameter, height, sector, sector_boundary
    [sand]           gsd, density, emin, emax, relative_density | porosity
    [zones]          outer_radii, factors, min_particles_across
    [shape]          rotation, sphericity, mu_r, law_a, law_b, size_correlation
    [contact]        E_mod, k_ratio, friction, local_damping, viscous_normal_ratio, viscous_shear_ratio,
                     wall_friction
    [boundary]       bc, sigma_v, sigma_h, rings
    [consolidation]  stress_tolerance, unbalanced_force_ratio, generation_friction, generation_layout,
                     generation_compression
    [cone]           diameter, apex_angle, kn, ks, tip_friction, sleeve_friction, sleeve_length, velocity, depth
    [run]            dt_safety, output_every, checkpoint_every, seed, energy_balance
    [crushing]       sigma_0, d_0, weibull_m, limit_diameter, area, contact_modulus, check_every (off unless sigma_0)

(the main keys; ``SCHEMA``, ``schema_text()`` and the table of jobs/README.md, generated from them, list every key
with its kind, default and meaning.)

Units. A dimensional value is a string: a number, a space (optional) and a unit, e.g. ``"1.2 m"``,
``"35.6 mm"``, ``"122 kPa"``, ``"0.1 m/s"``, ``"2500 kg/m^3"``, ``"3e6 N/m"``, ``"4e8 Pa"``, ``"60 deg"``.
``parse_quantity`` converts it to SI (m, kg, s, Pa, N/m, rad). A bare number for a dimensional key, or a unit
of the wrong dimension, is an error naming the key. Dimensionless values (factors, friction coefficients,
ratios, porosity, relative density as a fraction) are bare numbers; counts (rings, steps, seed) are integers.
Units: m g s N Pa bar rad deg (also °) min h, with prefixes G M k c m u/µ n (not on deg, min, h), combined
with ``*``, ``·``, a space or ``/`` (each ``/`` divides the factor right after it) and powers ``^n``, ``**n``,
``²``, ``³``.

The dataclasses hold SI floats and are what a test builds directly: ``Chamber(diameter=1.2, height=1.0)``.
Each one checks its own fields in ``__post_init__``; ``Job`` checks the sections against each other
(feasibility: the cone inside the fine zone, every zone at least ``zones.min_particles_across`` of its largest
grains thick via ``scaling.MultiScaleZones.check_feasible``, penetration depth below the chamber height, ...).
Every error is a ``JobError`` (a ValueError) whose message starts with the full key, e.g. ``key
'chamber.diameter' = 1.2: missing unit, expected a length such as '1.2 m'``; ``err.key`` holds the key.
What is legal but unlike the lab (chamber/cone ratio Rd other than 33.6, fewer than ~10 grains on the cone
tip, ...) goes to ``Job.report.warnings``.

The typed-TOML machinery (key metadata, coercion, reading, writing, the schema table) is vcc.schema's; what is left
here (~730 lines) is one thing, the chamber job: its nine sections with their own checks, the checks of the
sections against each other, and the embedded small chamber.
"""
from __future__ import annotations

import math
import re
import tomllib
from dataclasses import MISSING, dataclass, field, replace
from pathlib import Path
import scaling
from domain.rotation import order_of_sector

from vcc.analysis import shape as sh
from vcc.analysis.shape import PRESETS, RollingFrictionLaw
from vcc.engine.contact import ContactModel, LinearSpring, RollingResistance, ViscousDamping
from vcc.engine.crushing import AREA_MODES, CrushingModel
from vcc.engine.simulation import RunSettings

__all__ = [
    "JobError",
    "parse_quantity",
    "format_quantity",
    "DIMENSIONS",
    "Chamber",
    "Sand",
    "Zones",
    "Shape",
    "Contact",
    "Boundary",
    "Consolidation",
    "Cone",
    "Run",
    "Crushing",
    "Job",
    "Feasibility",
    "SECTIONS",
    "SCHEMA",
    "schema_text",
    "load_job",
    "loads_job",
    "job_from_dict",
    "embedded_small_job",
    "EMBEDDED_SMALL_JOB",
    "LAB_RD",
    "BOUNDARY_CONDITIONS",
]

# chamber diameter / cone diameter of the ENEL-ISMES chamber with the standard 35.6 mm cone (REFERENCE.md §3)
LAB_RD = 33.6
# BC: (top & bottom, lateral) -- REFERENCE.md §2
BOUNDARY_CONDITIONS = {
    "BC1": ("constant stress", "constant stress"),
    "BC2": ("zero strain", "zero strain"),
    "BC3": ("constant stress", "zero strain"),
    "BC4": ("zero strain", "constant stress"),
}
SECTORS_DEG = (360.0, 180.0, 90.0)
GSD_BUILTIN = "ticino_ts4"
# K = sigma_h / sigma_v allowed in [K_MIN, K_MAX]; see Boundary
K_MIN, K_MAX = 0.2, 1.5
# above this a stress is probably a unit slip, and Ticino grains would crush (not modelled): a warning
STRESS_WARN = 5.0e6
# target porosities a specimen of spheres can be generated at (vcc.chamber.specimen.SpecimenSpec refuses others):
# random packings of sand-like gradings lie between about 0.35 (dense) and 0.5 (loose)
POROSITY_RANGE = (0.2, 0.6)
MIN_TIP_GRAINS = 10.0   # design rule of the VCC: >= ~10 grain contacts on the cone tip (REFERENCE.md §2)


from cone.measure import inertial_number
from vcc.engine.simulation import ROTATION_MODES
from vcc.schema import Section as _Section, as_written, dumps_toml, missing_key, read_table, read_toml, \
    schema_rows, section_keys, unknown_key, setting as _f, toml_type  # noqa: F401 (_f, _Section: the short names the sections below use)
from vcc.units import DIMENSIONS, JobError, _bad, format_quantity, parse_quantity  # noqa: F401 (re-exported)


# =========================================================================================================
# sections
# =========================================================================================================
@dataclass(frozen=True)
class Chamber(_Section):
    """Cylindrical chamber; the cone goes down its axis. ``sector``: model the full cylinder (2 pi) or a
    half (pi) or quarter (pi/2) of it; ``sector_boundary``: the sector's faces are rotationally periodic
    (each the other's image: the sector is one of 2 pi / sector identical copies, domain.rotation) or rigid
    frictionless symmetry planes (which leave a loose corner on the axis, studies/sector_check)."""

    SECTION = "chamber"
    diameter: float = _f("length", doc="chamber diameter [m]", gt=0.0)
    height: float = _f("length", doc="specimen height [m]", gt=0.0)
    sector: float = _f("angle", 2.0 * math.pi, doc="modelled sector, 360, 180 or 90 deg [rad]")
    sector_boundary: str = _f("str", "periodic", doc="a sector's faces: 'periodic' (each the other's turned "
                              "image) or 'planes' (rigid frictionless symmetry planes)",
                              choices=("periodic", "planes"))

    def _check(self):
        deg = math.degrees(self.sector)
        if not any(abs(deg - s) < 1e-6 for s in SECTORS_DEG):
            raise _bad(self.key("sector"), f"{deg:g} deg", "allowed sectors are '360 deg', '180 deg', '90 deg'")
        if abs(deg - 360.0) < 1e-6:     # the full chamber has no faces: one job whatever the key says
            object.__setattr__(self, "sector_boundary", "periodic")

    @property
    def radius(self) -> float:
        return 0.5 * self.diameter

    @property
    def sector_fraction(self) -> float:
        """Modelled fraction of the full cylinder [-]."""
        return self.sector / (2.0 * math.pi)

    @property
    def rotational_order(self) -> int:
        """The run's rotational periodicity (domain.rotation): 2 pi / sector for a periodic sector, else 1."""
        if self.sector_boundary != "periodic":
            return 1
        return order_of_sector(self.sector)


@dataclass(frozen=True)
class Sand(_Section):
    """Grains: size distribution, density, target packing. Exactly one of relative_density / porosity."""

    SECTION = "sand"
    gsd: str = _f("str", GSD_BUILTIN, doc="'ticino_ts4' or a GSD CSV (diameter_mm,percent_passing); a relative "
                  "path is relative to the job file")
    density: float = _f("density", 2500.0, doc="grain (ball) density [kg/m^3]", gt=0.0)
    emin: float | None = _f("number", None, doc="minimum void ratio [-] (default: Ticino TS4 0.578)", gt=0.0)
    emax: float | None = _f("number", None, doc="maximum void ratio [-] (default: Ticino TS4 0.924)", gt=0.0)
    relative_density: float | None = _f("number", None, doc="target Dr as a fraction [-]", ge=0.0, le=1.0)
    porosity: float | None = _f("number", None, doc="target porosity n [-]", gt=0.0, lt=1.0)
    distribution: object = field(default=None, init=False, repr=False, compare=False)

    def _check_fields(self):
        rd = self.relative_density
        if isinstance(rd, (int, float)) and not isinstance(rd, bool) and 1.0 < rd <= 100.0:
            raise _bad(self.key("relative_density"), rd, f"must be a fraction in [0, 1] (for {rd:g} % write "
                       f"{rd / 100:g})")
        super()._check_fields()

    def _check(self):
        if self.gsd == GSD_BUILTIN:
            dist = scaling.ticino_ts4()
            if self.emin is None:
                object.__setattr__(self, "emin", scaling.TICINO_EMIN)
            if self.emax is None:
                object.__setattr__(self, "emax", scaling.TICINO_EMAX)
        else:
            try:
                dist = scaling.from_csv(self.gsd)
            except (OSError, ValueError) as exc:
                raise _bad(self.key("gsd"), self.gsd, f"not {GSD_BUILTIN!r} and not a readable GSD CSV "
                           f"(diameter_mm,percent_passing): {exc}") from None
        object.__setattr__(self, "distribution", dist)
        if self.emin is not None and self.emax is not None and not self.emin < self.emax:
            raise _bad(self.key("emax"), self.emax, f"must be > sand.emin = {self.emin!r}")
        if (self.relative_density is None) == (self.porosity is None):
            raise JobError(self.key("porosity"), "key 'sand.porosity' / 'sand.relative_density': give exactly "
                           f"one of them (got porosity = {self.porosity!r}, relative_density = "
                           f"{self.relative_density!r})")
        if self.relative_density is not None and (self.emin is None or self.emax is None):
            k = "emin" if self.emin is None else "emax"
            raise JobError(self.key(k), f"key 'sand.{k}' is missing: needed to turn sand.relative_density "
                           f"into a porosity for the GSD {self.gsd!r} (defaults exist only for {GSD_BUILTIN!r})")
        n, (lo, hi) = self.target_porosity, POROSITY_RANGE
        if not lo < n < hi:
            k = "porosity" if self.porosity is not None else "relative_density"
            shown = self.porosity if self.porosity is not None else self.relative_density
            raise _bad(self.key(k), shown, f"a target porosity of {n:.4g}: sphere packings lie between about 0.35 "
                       f"(dense) and 0.5 (loose), and the specimen generator takes ({lo:g}, {hi:g}) only")

    @property
    def target_porosity(self) -> float:
        """Porosity n [-] of the specimen (from relative_density through emin, emax if that was given)."""
        if self.porosity is not None:
            return self.porosity
        e = scaling.void_ratio_from_dr(self.relative_density, self.emin, self.emax)
        return scaling.porosity_from_void_ratio(e)

    @property
    def target_relative_density(self) -> float | None:
        """Dr [-] of the target porosity, when emin and emax are known."""
        if self.relative_density is not None:
            return self.relative_density
        if self.emin is None or self.emax is None:
            return None
        return float(scaling.relative_density(scaling.void_ratio_from_porosity(self.porosity), self.emin,
                                              self.emax))


@dataclass(frozen=True)
class Zones(_Section):
    """Multi-scale zones, inner -> outer: zone i reaches ``outer_radii[i]`` and scales the GSD by
    ``factors[i]``. Without ``outer_radii`` (3 factors only) the zones end at R/6, R/2, R
    (scaling.MultiScaleZones.default_vcc); the Job fills them in."""

    SECTION = "zones"
    outer_radii: tuple | None = _f("list:length", None, doc="zone outer radii, the last = chamber radius [m]",
                                   gt=0.0)
    factors: tuple = _f("list:number", (25.0, 50.0, 90.0), doc="GSD scale factor per zone [-]", gt=0.0)
    min_particles_across: float = _f("number", 2.0, doc="each zone at least this many of its largest grains "
                                     "thick [-]", gt=0.0)
    transition_ratio: float = _f("number", 1.26, doc="largest factor step between neighbouring grains: a larger "
                                 "step between zones is graded over sub-zones one D50 thick on its coarse side "
                                 "(scaling.graded_zones; a sharp x2 step packs ~0.04 denser next to it); a value "
                                 ">= every step keeps them sharp [-]", gt=1.0)

    def _check(self):
        object.__setattr__(self, "factors", tuple(float(x) for x in self.factors))
        r = self.outer_radii
        if r is None:
            return
        if len(r) != len(self.factors):
            raise _bad(self.key("factors"), list(self.factors), f"needs one factor per zone: "
                       f"{len(r)} outer radii but {len(self.factors)} factors")
        for i in range(1, len(r)):
            if not r[i] > r[i - 1]:
                raise _bad(f"zones.outer_radii[{i}]", f"{r[i]!r} m",
                           f"outer radii must increase (zones.outer_radii[{i - 1}] = {r[i - 1]!r} m)")


@dataclass(frozen=True)
class Shape(_Section):
    """Grain shape through rotation: 'free' (mu_r = 0), 'fixed' (no rotation) or 'resisted' (rolling
    resistance, mu_r per particle from ``sphericity`` through mu_r = law_a psi^law_b, or one ``mu_r``)."""

    SECTION = "shape"
    rotation: str = _f("str", "free", doc="'free', 'fixed' or 'resisted'", choices=tuple(ROTATION_MODES))
    sphericity: str | None = _f("str", None, doc="preset 'hostun', 'caicos', 'ottawa', 'ticino' or a CSV with a psi "
                                "column (relative to the job file); 'resisted' only")
    mu_r: float | None = _f("number", None, doc="one rolling friction for every grain [-]; 'resisted' only",
                            gt=0.0)
    law_a: float = _f("number", 0.1963, doc="mu_r = a psi^b: a [-]", gt=0.0)
    law_b: float = _f("number", -8.982, doc="mu_r = a psi^b: b [-]")
    size_correlation: float = _f("number", 0.0, doc="rank correlation of psi with grain volume [-] (Hostun "
                                 "-0.26)", ge=-1.0, le=1.0)
    source: object = field(default=None, init=False, repr=False, compare=False)

    def _check(self):
        if self.rotation != "resisted":
            for name in ("sphericity", "mu_r"):
                if getattr(self, name) is not None:
                    raise _bad(self.key(name), getattr(self, name), f"only for shape.rotation = 'resisted' "
                               f"(got {self.rotation!r})")
            return
        if (self.sphericity is None) == (self.mu_r is None):
            raise JobError(self.key("sphericity"), "key 'shape.sphericity' / 'shape.mu_r': rotation 'resisted' "
                           f"needs exactly one of them (got sphericity = {self.sphericity!r}, mu_r = "
                           f"{self.mu_r!r})")
        if self.sphericity is not None:
            if self.sphericity.strip().lower() in sh.PRESETS:
                src = sh.preset(self.sphericity)
            else:
                try:
                    src = sh.EmpiricalSphericity.from_csv(self.sphericity)
                except (OSError, ValueError) as exc:
                    raise _bad(self.key("sphericity"), self.sphericity, f"not a preset "
                               f"{sorted(sh.PRESETS)} and not a readable sphericity CSV: {exc}") from None
            object.__setattr__(self, "source", src)
        if self.size_correlation != 0.0 and self.sphericity is None:
            raise _bad(self.key("size_correlation"), self.size_correlation, "needs shape.sphericity")

    def law(self):
        return RollingFrictionLaw(self.law_a, self.law_b)


@dataclass(frozen=True)
class Contact(_Section):
    """Linear springs, PFC deformability convention (k_n = pi r_min^2 E_mod / (R1 + R2), k_s = k_n /
    k_ratio), Coulomb friction, local damping; optional viscous dashpots (critical-damping ratios)."""

    SECTION = "contact"
    E_mod: float = _f("pressure", 4.0e8, doc="effective modulus [Pa]", gt=0.0)
    k_ratio: float = _f("number", 2.0, doc="k_n / k_s [-]", gt=0.0)
    friction: float = _f("number", 0.60, doc="grain-grain sliding friction [-]", ge=0.0)
    local_damping: float = _f("number", 0.7, doc="PFC local damping alpha [-]", ge=0.0, lt=1.0)
    viscous_normal_ratio: float = _f("number", 0.0, doc="normal dashpot, fraction of critical [-]", ge=0.0)
    viscous_shear_ratio: float = _f("number", 0.0, doc="shear dashpot, fraction of critical [-]", ge=0.0)
    wall_friction: float = _f("number", 0.0, doc="grain-wall friction [-] (VCC walls are frictionless)",
                              ge=0.0)


@dataclass(frozen=True)
class Boundary(_Section):
    """Boundary condition during penetration (BC1..BC4) and the consolidation stresses (always applied
    first). K = sigma_h / sigma_v must lie in [0.2, 1.5]: below ~0.22 (Rankine active K_a of a sand with
    phi' ~ 40 deg, the dense Ticino) the specimen would fail in lateral extension before the cone arrives;
    chamber specimens are prepared at K0 ~ 0.4-0.5 (normally consolidated) up to ~1-1.5 (heavily
    overconsolidated), and more than 1.5 is almost surely sigma_v and sigma_h swapped or a unit slip."""

    SECTION = "boundary"
    bc: str = _f("str", doc="'BC1' (stress/stress), 'BC2' (strain/strain), 'BC3' (stress top-bottom, zero "
                 "lateral strain), 'BC4'", choices=tuple(BOUNDARY_CONDITIONS))
    sigma_v: float = _f("pressure", doc="vertical consolidation stress [Pa]", gt=0.0)
    sigma_h: float = _f("pressure", doc="horizontal consolidation stress [Pa]", gt=0.0)
    rings: int = _f("int", 1, doc="lateral wall split into this many independently servoed rings [-]", ge=1)
    top_during_penetration: str = _f("str", "fixed", doc="the top plate while the cone goes in: 'fixed' (the "
                                     "reaction of the cone's push, as the lab chamber's top; the base piston "
                                     "keeps sigma_v) or 'bc' (as the boundary condition says)",
                                     choices=("fixed", "bc"))

    def _check(self):
        k = self.sigma_h / self.sigma_v
        if not K_MIN <= k <= K_MAX:
            raise _bad(self.key("sigma_h"), f"{self.sigma_h / 1e3:g} kPa",
                       f"K = sigma_h / sigma_v = {k:.3g} (boundary.sigma_v = {self.sigma_v / 1e3:g} kPa) must lie in "
                       f"[{K_MIN:g}, {K_MAX:g}]: below, the sand fails in extension (active limit); above, "
                       "sigma_v and sigma_h are probably swapped")

    @property
    def K(self) -> float:
        return self.sigma_h / self.sigma_v

    @property
    def mean_stress(self) -> float:
        """(sigma_v + 2 sigma_h) / 3 [Pa]."""
        return (self.sigma_v + 2.0 * self.sigma_h) / 3.0


@dataclass(frozen=True)
class Consolidation(_Section):
    """When servo-controlled consolidation to (sigma_v, sigma_h) is done: every wall stress within
    ``stress_tolerance`` of its target and the mean unbalanced force / mean contact force below
    ``unbalanced_force_ratio``."""

    SECTION = "consolidation"
    stress_tolerance: float = _f("number", 0.01, doc="relative wall stress error [-]", gt=0.0, lt=1.0)
    unbalanced_force_ratio: float = _f("number", 0.05, doc="mean unbalanced force / mean wall-contact force [-] (vcc.chamber.consolidate)",
                                       gt=0.0, lt=1.0)
    generation_friction: float = _f("number", 0.0, doc="grain friction while the specimen is made (radius "
                                    "expansion and compression to the target porosity); restored after [-]",
                                    ge=0.0)
    generation_layout: str = _f("str", "stratified", doc="where the grains start, shrunk: 'stratified' (the "
                                "same solid in every cell of ~8 grains: uniform at the scale the cone sees) or "
                                "'random' (before 2026-12-25: independent places, whose ~5 % fluctuations the "
                                "expansion inflates)", choices=("stratified", "random"))
    generation_compression: str = _f("str", "affine", doc="how the generated packing is compressed to its "
                                     "porosity: 'affine' (every grain moves with the walls' strain: uniform in "
                                     "depth) or 'walls' (before 2026-12-25: the walls alone push, compacting "
                                     "it from the boundaries)", choices=("affine", "walls"))


@dataclass(frozen=True)
class Cone(_Section):
    """Rigid cone on the chamber axis, pushed at constant ``velocity`` from the specimen top to ``depth``
    (of the tip). Frictional sleeve of ``sleeve_length`` above the tip, frictionless shaft above it."""

    SECTION = "cone"
    depth: float = _f("length", doc="penetration depth of the tip [m]", gt=0.0)
    diameter: float = _f("length", 0.0356, doc="cone diameter [m]", gt=0.0)
    apex_angle: float = _f("angle", math.pi / 3.0, doc="tip apex angle [rad]", gt=0.0, lt=math.pi)
    kn: float = _f("stiffness", 3.0e6, doc="grain-cone normal stiffness [N/m]", gt=0.0)
    ks: float = _f("stiffness", 3.0e6, doc="grain-cone shear stiffness [N/m]", gt=0.0)
    tip_friction: float = _f("number", 0.60, doc="grain-tip friction [-]", ge=0.0)
    sleeve_friction: float = _f("number", 0.60, doc="grain-sleeve friction [-]", ge=0.0)
    sleeve_length: float = _f("length", 1.0, doc="frictional sleeve length above the tip [m]", ge=0.0)
    velocity: float = _f("velocity", 0.1, doc="penetration velocity [m/s]", gt=0.0)
    field_depths: tuple | None = _f("list:length", None, doc="tip depths at which stress fields and particle "
                                    "snapshots are taken, besides the end [m] (default: half the depth)", gt=0.0)

    @property
    def radius(self) -> float:
        return 0.5 * self.diameter

    @property
    def tip_area(self) -> float:
        """Lateral area of the conical tip [m^2]: pi r^2 / sin(apex / 2)."""
        return math.pi * self.radius**2 / math.sin(0.5 * self.apex_angle)

    @property
    def tip_length(self) -> float:
        """Height of the conical tip [m]."""
        return self.radius / math.tan(0.5 * self.apex_angle)


@dataclass(frozen=True)
class Run(_Section):
    """Integration and output. dt = dt_safety x the critical time step (vcc.chamber.estimate)."""

    SECTION = "run"
    # studies/dt_safety: the small chamber's steady qc at 0.2-0.7 lies within the noise of 0.1 (1.2 sem at most);
    # 0.5 keeps a margin below the largest tested, for grains pressed by several stiff contacts at once
    dt_safety: float = _f("number", 0.5, doc="time step / critical time step [-]", gt=0.0, le=1.0)
    output_every: int = _f("int", 1000, doc="write cone and wall forces every this many steps [-]", ge=1)
    checkpoint_every: int = _f("int", 100_000, doc="a checkpoint <name>_checkpoint_<step>.h5 every this many "
                               "steps, in every stage; vcc run --resume continues from the newest [-]", ge=1)
    seed: int = _f("int", 0, doc="random seed of the specimen [-]", ge=0)
    density_scale: float = _f("number", 1.0, doc="multiply grain masses and inertias by this (a larger stable "
                              "time step; raises the inertial number by its square root) [-]", gt=0.0)
    field_cell: float | None = _f("length", None, doc="(r, z) cell size of the stress fields [m] (default: 2 "
                                  "zone-0 D50)", gt=0.0)
    gravity: float = _f("acceleration", 0.0, doc="gravity along -z [m/s^2] on the true grain masses (divided by "
                        "density_scale, so the self-weight is the real one); 0: off, as the shipped jobs: the "
                        "chamber's stresses are imposed by its walls (~16 kPa of self-weight over 1 m)",
                        ge=0.0, le=100.0)
    energy_balance: str = _f("str", "off", doc="'on': the energy ledger over the penetration (the cone's and the "
                             "walls' work, dissipation by mechanism, stored energy, residual: series columns and "
                             "the summary's 'energy'; ~1.4-1.5x the stage's time), 'off'", choices=("on", "off"))


@dataclass(frozen=True)
class Crushing(_Section):
    """Grain crushing while the cone goes in (vcc.engine.crushing, after Ciantia et al. 2015/2016): off unless
    ``sigma_0`` is given. A grain breaks into 14 fragments inside its volume (mass kept) when its largest contact
    stress F/A reaches its strength sigma_0 (d / d_0)^(-3/m) xi, xi Weibull(m) per grain (from run.seed and its
    id); sizes are real-grain sizes (a zone's grains divided by its zones.factors). The penetration's time step
    is lowered to run.dt_safety x the critical step of the smallest fragment when that is shorter."""

    SECTION = "crushing"
    sigma_0: float | None = _f("pressure", None, doc="characteristic strength of a real grain of diameter d_0: "
                               "1 - 1/e of them break below it [Pa]; none: crushing off", gt=0.0)
    d_0: float | None = _f("length", None, doc="reference diameter of sigma_0 [m] (default: the sand's D50)",
                           gt=0.0)
    weibull_m: float = _f("number", 3.0, doc="Weibull modulus m of the strengths [-] (the size effect is "
                          "d^(-3/m))", gt=0.0)
    limit_diameter: float | None = _f("length", None, doc="real grains below this diameter never break [m] "
                                      "(default: half the sand's smallest diameter)", gt=0.0)
    area: str = _f("str", "linear", doc="contact area of the criterion: 'linear' (pi min(R1, R2)^2) or 'hertz' "
                   "(the Hertz contact radius from the force; needs contact_modulus)", choices=tuple(AREA_MODES))
    contact_modulus: float | None = _f("pressure", None, doc="E* of the Hertz contact area [Pa] ('hertz' only)",
                                       gt=0.0)
    check_every: int = _f("int", 100, doc="steps between crushing checks (and at every neighbour rebuild) [-]",
                          ge=1)

    def _check(self):
        if self.sigma_0 is None:
            for name in ("d_0", "limit_diameter", "contact_modulus"):
                if getattr(self, name) is not None:
                    raise _bad(self.key(name), getattr(self, name), "only with crushing.sigma_0 (crushing is off)")
        if self.area == "hertz" and self.contact_modulus is None:
            raise JobError(self.key("contact_modulus"), "key 'crushing.contact_modulus' is missing: "
                           "crushing.area = 'hertz' needs E* [Pa] (the job's grains have linear springs)")
        if self.area != "hertz" and self.contact_modulus is not None:
            raise _bad(self.key("contact_modulus"), self.contact_modulus, "only for crushing.area = 'hertz'")

    @property
    def enabled(self) -> bool:
        return self.sigma_0 is not None


SECTIONS: dict[str, type] = {
    "chamber": Chamber, "sand": Sand, "zones": Zones, "shape": Shape, "contact": Contact, "boundary": Boundary,
    "consolidation": Consolidation, "cone": Cone, "run": Run, "crushing": Crushing,
}
_TOP_LEVEL = ("name", "description") + tuple(SECTIONS)


SCHEMA: dict[str, dict[str, dict]] = schema_rows(SECTIONS)


def schema_text() -> str:
    """Every section and key with kind, default and meaning (plain text)."""
    lines = ["name         str    job name", "description  str    free text"]
    for sec, rows in SCHEMA.items():
        lines.append(f"[{sec}]")
        for k, r in rows.items():
            d = r["default"]
            lines.append(f"  {k:24s} {r['kind']:12s} {'(required)' if d == 'required' else '= ' + repr(d):28s} "
                         f"{r['doc']}")
    return "\n".join(lines)


# =========================================================================================================
# the job
# =========================================================================================================
@dataclass(frozen=True)
class Feasibility:
    """What Job found while checking the sections against each other (all lengths in m)."""

    zones: tuple[dict, ...]     # per zone: zone, inner/outer radius, factor, thickness, dmax, particles_across
    rd: float                   # chamber diameter / cone diameter [-]
    tip_grains: float           # ~ grains touching the cone tip: tip area / (zone-0 D50)^2 [-]
    inertial_number: float      # (v / d_c) d50_0 / sqrt(p' / rho) near the cone [-]
    bottom_clearance: float     # chamber height - depth [m]
    warnings: tuple[str, ...]


_SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,127}")


def check_file_name(name, key: str = "name") -> str:
    """A job name becomes file names (<out>/<name>_results.h5): letters, digits, '.', '_', '-', starting with a
    letter or digit, at most 128 characters -- no '/', no '..', nothing that writes outside --out."""
    if not (isinstance(name, str) and _SAFE_NAME.fullmatch(name) and ".." not in name):
        raise _bad(key, name, "a safe file name: letters, digits, '.', '_' and '-', starting with a letter or "
                   "digit, at most 128 characters, no '/' or '..' (it names the output files)")
    return name


@dataclass(frozen=True)
class Job:
    """A calibration-chamber CPT job. Built from sections (SI floats); checks them against each other."""

    chamber: Chamber
    boundary: Boundary
    cone: Cone
    sand: Sand = field(default_factory=lambda: Sand(porosity=0.375))   # TOML: [sand] needs a target
    zones: Zones = field(default_factory=Zones)
    shape: Shape = field(default_factory=Shape)
    contact: Contact = field(default_factory=Contact)
    consolidation: Consolidation = field(default_factory=Consolidation)
    run: Run = field(default_factory=Run)
    crushing: Crushing = field(default_factory=Crushing)
    name: str = "job"
    description: str = ""
    report: Feasibility = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        for sec, cls in SECTIONS.items():
            if not isinstance(getattr(self, sec), cls):
                raise _bad(sec, getattr(self, sec), f"expected a {cls.__name__} ([{sec}] table)")
        for k in ("name", "description"):
            if not isinstance(getattr(self, k), str):
                raise _bad(k, getattr(self, k), "expected a string")
        check_file_name(self.name)
        self._resolve_zones()
        object.__setattr__(self, "report", self._feasibility())

    # --------------------------------------------------------------------------------------- cross checks
    def _resolve_zones(self):
        z, R = self.zones, self.chamber.radius
        if z.outer_radii is None:
            if len(z.factors) != 3:
                raise _bad("zones.outer_radii", None, f"required with {len(z.factors)} factors (defaults R/6, "
                           "R/2, R exist for 3 zones only)")
            radii = tuple(float(r) for r in scaling.MultiScaleZones.default_vcc(R, factors=z.factors).outer_radii)
            object.__setattr__(self, "zones", replace(z, outer_radii=radii))
            return
        last = z.outer_radii[-1]
        if abs(last - R) > 1e-9 * max(1.0, R):
            i = len(z.outer_radii) - 1
            raise _bad(f"zones.outer_radii[{i}]", format_quantity(last, "length"),
                       f"the last zone must end at the chamber radius chamber.diameter / 2 = {R!r} m")

    def _feasibility(self) -> Feasibility:
        ms = self.multiscale_zones()
        gsd = self.sand.distribution
        rc = self.cone.radius
        r = ms.outer_radii
        warnings = []
        # the cone inside the fine zone
        if not rc < r[0]:
            raise _bad("cone.diameter", format_quantity(self.cone.diameter, "length"),
                       f"the cone is wider than the fine zone: its radius {rc:g} m must be < zones.outer_radii[0]"
                       f" = {r[0]:g} m (zone diameter {2 * r[0]:g} m)")
        # every zone thick enough for its grains (the same rule as scaling.check_feasible, with keys)
        rows = []
        need = self.zones.min_particles_across
        for i, zz in enumerate(ms.zones):
            inner = rc if i == 0 else r[i - 1]
            thick = zz.outer_radius - inner
            dmax = gsd.dmax * zz.factor
            across = thick / dmax
            rows.append({"zone": i, "inner_radius": float(ms.inner_radii[i]), "outer_radius": zz.outer_radius,
                         "factor": zz.factor, "thickness": float(thick), "dmax": dmax,
                         "particles_across": float(across)})
            if across < need:
                where = "from the cone surface " if i == 0 else ""
                raise _bad(f"zones.outer_radii[{i}]", format_quantity(zz.outer_radius, "length"),
                           f"zone {i} is thinner than its particles: {thick:.4g} m {where}holds {across:.3g} of "
                           f"its largest grains (dmax {dmax:.4g} m = {gsd.dmax:.3g} m x zones.factors[{i}] = "
                           f"{zz.factor:g}); need >= zones.min_particles_across = {need:g}")
        try:   # the scaling package has the last word
            ms.check_feasible(gsd, rc, min_particles_across=need, chamber_radius=self.chamber.radius)
        except ValueError as exc:
            raise JobError("zones", f"key 'zones': {exc}") from None
        # lateral rings: each at least as tall as the largest grain against it (thinner rings hold no grain
        # of their own, and every ring is one more wall in every step)
        dmax_out = gsd.dmax * ms.zones[-1].factor
        ring_height = self.chamber.height / self.boundary.rings
        if ring_height < dmax_out:
            raise _bad("boundary.rings", self.boundary.rings, f"rings {ring_height:.4g} m tall are thinner than the "
                       f"largest grain of the outer zone ({dmax_out:.4g} m): at most "
                       f"{int(self.chamber.height // dmax_out)} rings for chamber.height = {self.chamber.height:g} m")
        # sectors: the zones must hold at least a grain across the sector's narrowest annulus arc (always true
        # for 90 deg and more when the radial check passes). Rigid symmetry planes meet on the cone's axis and
        # leave a loose corner along the cone's path (studies/sector_check/full_size_plane_layer): said before
        # anyone compares such a sector's qc with a chamber's
        if self.chamber.sector < 2.0 * math.pi * (1.0 - 1e-9) and self.chamber.sector_boundary == "planes":
            warnings.append(f"chamber.sector = {math.degrees(self.chamber.sector):g} deg with sector_boundary = "
                            "'planes': the symmetry planes are rigid frictionless walls; where they meet on the "
                            "cone's axis the packing is loose (full-size 90 deg specimen: n 0.54 / 0.45 / 0.42 "
                            "within 10 / 20 / 30 mm of the axis against 0.37-0.39 in the 360 deg chamber), on the "
                            "cone's path: qc may be biased low (sector against 360 deg: small chamber -14 % at "
                            "1.4 sigma, full size -5 % at 0.6 sigma); use sector_boundary = 'periodic' or "
                            "'360 deg' for results compared with the lab")
        # penetration depth
        if not self.cone.depth < self.chamber.height:
            raise _bad("cone.depth", format_quantity(self.cone.depth, "length"),
                       f"must be < chamber.height = {self.chamber.height!r} m")
        clearance = self.chamber.height - self.cone.depth
        if clearance < 5.0 * self.cone.diameter:
            warnings.append(f"cone.depth: the tip stops {clearance / self.cone.diameter:.2g} cone diameters above "
                            "the chamber bottom (< 5: the bottom boundary will show in qc)")
        # chamber/cone ratio
        rd = self.chamber.diameter / self.cone.diameter
        if abs(rd / LAB_RD - 1.0) > 0.02:
            warnings.append(f"Rd = chamber.diameter / cone.diameter = {rd:.3g}, not the lab's {LAB_RD:g} "
                            "(ENEL-ISMES, 35.6 mm cone): qc will differ by the chamber-size effect")
        d50_0 = gsd.d50 * ms.zones[0].factor
        tip = self.cone.tip_area / d50_0**2
        if tip < MIN_TIP_GRAINS:
            warnings.append(f"~{tip:.3g} zone-0 grains touch the cone tip (tip area / D50^2), fewer than the "
                            f"~{MIN_TIP_GRAINS:g} the VCC aims for: refine zones.factors[0] or widen the cone")
        for k in ("sigma_v", "sigma_h"):
            if getattr(self.boundary, k) > STRESS_WARN and not self.crushing.enabled:
                warnings.append(f"boundary.{k} = {getattr(self.boundary, k):g} Pa: above {STRESS_WARN:g} Pa "
                                "Ticino grains crush, which this job leaves off ([crushing] sigma_0)")
        inertial = inertial_number(self.cone.velocity, self.cone.diameter, d50_0, self.boundary.mean_stress,
                                   self.sand.density * self.run.density_scale)
        if inertial > 1e-1:
            warnings.append(f"inertial number near the cone ~{inertial:.2g} > 0.1 (collisional): cone.velocity "
                            "is far too fast for a quasi-static test")
        return Feasibility(zones=tuple(rows), rd=rd, tip_grains=tip, inertial_number=inertial,
                           bottom_clearance=clearance, warnings=tuple(warnings))

    # --------------------------------------------------------------------------------------- builders
    def multiscale_zones(self):
        """scaling.MultiScaleZones of this job."""
        z = self.zones
        radii = z.outer_radii
        if radii is None:   # during __post_init__ only
            return scaling.MultiScaleZones.default_vcc(self.chamber.radius, factors=z.factors)
        return scaling.MultiScaleZones(tuple(scaling.ScaleZone(r, f) for r, f in zip(radii, z.factors)))

    def graded_zones(self):
        """scaling.GradedZones of this job: its zones with the transition sub-zones its specimen is made of
        (zones.transition_ratio); a grain's zone tag is its sub-zone's index."""
        return scaling.graded_zones(self.multiscale_zones(), float(self.sand.distribution.d50),
                                    self.zones.transition_ratio)

    def contact_model(self):
        """Grain-grain vcc.ContactModel (rolling resistance when shape.rotation is 'resisted')."""
        c = self.contact
        return ContactModel(LinearSpring(E_mod=c.E_mod, k_ratio=c.k_ratio), c.friction,
                            ViscousDamping(normal_ratio=c.viscous_normal_ratio, shear_ratio=c.viscous_shear_ratio),
                            RollingResistance() if self.shape.rotation == "resisted" else None)

    def crushing_model(self) -> CrushingModel | None:
        """vcc.engine.crushing.CrushingModel of [crushing] (None when off): sizes of real grains (zone factors),
        d_0 defaulting to the sand's D50, the limit to half its smallest diameter, the seed run.seed."""
        c = self.crushing
        if not c.enabled:
            return None
        gsd = self.sand.distribution
        return CrushingModel(sigma_0=c.sigma_0, d_0=c.d_0 if c.d_0 is not None else float(gsd.d50),
                             weibull_m=c.weibull_m,
                             limit_diameter=c.limit_diameter if c.limit_diameter is not None else 0.5 * float(gsd.dmin),
                             area=c.area, contact_modulus=c.contact_modulus, check_every=c.check_every,
                             seed=self.run.seed,
                             zone_scale=tuple(float(f) for f in self.graded_zones().zones.factors))

    def wall_contact_model(self):
        """Grain-wall ContactModel: the grain law with contact.wall_friction, no rolling resistance."""
        return self.contact_model().frictionless().with_friction(self.contact.wall_friction)

    def run_settings(self, dt: float):
        """vcc.RunSettings with this job's rotation mode and local damping."""
        return RunSettings(dt=dt, rotation=self.shape.rotation, local_damping=self.contact.local_damping,
                           density_scale=self.run.density_scale)

    # --------------------------------------------------------------------------------------- echo
    def to_dict(self) -> dict:
        """The job as a TOML-ready dict (SI values with units); job_from_dict(job.to_dict()) == job."""
        out = {"name": self.name, "description": self.description}
        for sec in SECTIONS:
            out[sec] = getattr(self, sec).to_dict()
        return out


# =========================================================================================================
# loading
# =========================================================================================================
def _resolve_path(p: str, base: Path | None) -> str:
    path = Path(p).expanduser()
    if not path.is_absolute() and base is not None:
        path = base / path
    return str(path)


def job_from_dict(data: dict, base_dir=None) -> Job:
    """Job from a parsed TOML document (a dict). ``base_dir``: where relative CSV paths are looked up."""
    if not isinstance(data, dict):
        raise JobError("", f"a job is a TOML table, got {type(data).__name__}")
    base = Path(base_dir) if base_dir is not None else None
    if "sample" in data and "chamber" not in data:
        raise JobError("sample", "this is a triaxial element-test job ([sample], no [chamber]): run it with "
                       "`vcc triaxial JOB` (vcc.element.triaxial.load_job), not as a chamber job")
    for k in data:
        if k not in _TOP_LEVEL:
            raise unknown_key(k, k, _TOP_LEVEL, "top-level keys")
    kwargs = {}
    for k in ("name", "description"):
        if k in data:
            if not isinstance(data[k], str):
                raise _bad(k, data[k], f"expected a string, got {toml_type(data[k])}")
            kwargs[k] = data[k]
    for sec, cls in SECTIONS.items():
        specs = section_keys(cls)
        values = read_table(sec, data.get(sec, {}), {k: f.metadata for k, f in specs.items()})
        for k, f in specs.items():
            if f.default is MISSING and k not in values:
                raise missing_key(sec, k, f.metadata, sec in data)
        if sec == "sand" and "gsd" in values and values["gsd"] != GSD_BUILTIN:
            values["gsd"] = _resolve_path(values["gsd"], base)
        if sec == "shape" and values.get("sphericity") is not None \
                and values["sphericity"].strip().lower() not in PRESETS:
            values["sphericity"] = _resolve_path(values["sphericity"], base)
        try:
            kwargs[sec] = cls(**values)
        except JobError as exc:
            raise as_written(exc, data) from None
    try:
        return Job(**kwargs)
    except JobError as exc:
        raise as_written(exc, data) from None


# Keys added after job files were first recorded (results files, study records) that changed what a run does:
# the value a recorded job without the key ran with. A record read to decide whether it is today's job
# (vcc.chamber.preflight.same_job) gets these where it lacks them, so that an old run is not mistaken for one
# with today's default.
LEGACY_VALUES = {
    ("zones", "transition_ratio"): 1000.0,      # before 2026-12-22: sharp zone steps (graded zones since)
    ("chamber", "sector_boundary"): "planes",   # before 2026-12-22: a sector between symmetry planes
    ("consolidation", "generation_compression"): "walls",   # before 2026-12-25: the walls alone compressed
    ("consolidation", "generation_layout"): "random",   # before 2026-12-25: a Poisson layout
}


def with_legacy_values(data: dict) -> dict:
    """A recorded job's TOML table with LEGACY_VALUES where it lacks them (a copy)."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for (section, key), value in LEGACY_VALUES.items():
        out.setdefault(section, {}).setdefault(key, value)
    return out


def loads_job(text: str, base_dir=None, source: str = "<string>") -> Job:
    """Job from TOML text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise JobError("", f"{source}: not valid TOML: {exc}") from None
    return job_from_dict(data, base_dir=base_dir)


def load_job(path) -> Job:
    """Job from a TOML file; relative CSV paths inside are relative to the file's folder.

    Raises JobError (a ValueError) for invalid content, OSError when the file cannot be read."""
    p = Path(path)
    data = read_toml(p)
    data.setdefault("name", p.stem)
    return job_from_dict(data, base_dir=p.resolve().parent)


# The small chamber of jobs/small_chamber.toml, for ``vcc run`` without a job file (tests check the two agree).
EMBEDDED_SMALL_JOB = """\
name = "small_chamber"
description = "Small chamber (D 0.3 m, H 0.25 m, half-size cone) for development runs on 2 cores"

[chamber]
diameter = "0.3 m"
height = "0.25 m"
sector = "360 deg"

[sand]
gsd = "ticino_ts4"
density = "2500 kg/m^3"
porosity = 0.375

[zones]
outer_radii = ["0.034 m", "0.085 m", "0.15 m"]
factors = [13, 28, 36]

[shape]
rotation = "resisted"
sphericity = "ticino"         # moments derived from Ticino's calibrated mu_r 0.35-0.45 (vcc.analysis.shape.PRESETS)

[contact]
E_mod = "4e8 Pa"
k_ratio = 2.0
friction = 0.60
local_damping = 0.7

[boundary]
bc = "BC1"
sigma_v = "122 kPa"
sigma_h = "54 kPa"

[consolidation]
stress_tolerance = 0.01
unbalanced_force_ratio = 0.05

[cone]
diameter = "17.8 mm"
apex_angle = "60 deg"
kn = "3e6 N/m"
ks = "3e6 N/m"
tip_friction = 0.60
sleeve_friction = 0.60
sleeve_length = "100 cm"
velocity = "0.1 m/s"
depth = "0.12 m"

[run]
dt_safety = 0.5            # the dt study (studies/dt_safety): qc within the noise of 0.1 up to 0.7
output_every = 200
checkpoint_every = 50000
seed = 1
# masses x100: a 10x longer stable time step, so that the whole job runs in ~15 min on 2 cores; the
# inertial number of the penetration rises 10x (reported in the results). Full-size jobs use 1.
density_scale = 100.0
"""


def dumps_job(job: Job) -> str:
    """The job as TOML text (SI values with units); loads_job(dumps_job(job)) == job."""
    return dumps_toml(job.to_dict())


def embedded_small_job() -> Job:
    """The small chamber job (same as jobs/small_chamber.toml), without any file."""
    return loads_job(EMBEDDED_SMALL_JOB, source="embedded small_chamber")
