"""Specimen generation: a multi-scaled cylinder (or sector) of grains at a target porosity by radius expansion.

1. Radii per zone are drawn from the zone's scaled grain size distribution until the zone's solid volume is
   its annulus volume x (1 - n) (scaling.sample_specimen_radii). A factor step between zones larger than
   ``transition_ratio`` is graded first (scaling.graded_zones: sub-zones one D50 thick on its coarse side,
   steps of at most that ratio); a grain's zone tag is its sub-zone's index.
2. Grains are put, shrunk, at uniformly random places of their own (sub-)zone, none overlapping (random
   sequential addition): no lattice, whose rows and empty bands along each interface the expansion kept.
3. The radii grow back to full size in stages with reduced sliding friction and local damping inside a
   chamber enlarged so that the packing is still loose (porosity ``porosity + loosen``): radius expansion
   as in PFC, which cannot by itself reach a dense target in a small chamber, where the walls' loose layers
   take a large share of the volume. Each stage grows the grains by what the neighbour list allows
   (vcc.lab.measure.growth_bound: a few pairs past ``max_overlap``, none past ``hard_overlap``), and the time
   step grows with them.
4. The chamber then shrinks isotropically (top plate down, lateral wall in, at one strain rate; every grain
   moved with the walls' strain, ``compression``) with the reduced friction until the porosity MEASURED inside the
   walls' loose layer (vcc.chamber.density) is the target plus ``approach``; friction is restored and the
   specimen settles. Porosity is reported per zone
   and across each interface. Consolidation takes the specimen to the target under its stresses
   (vcc.chamber.consolidate, ``densify``).
"""
from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass, field

import numpy as np

from domain.rotation import order_of_sector
from scaling import GradedZones, MultiScaleZones, graded_zones, porosity_by_zone, sample_specimen_radii

from vcc.chamber.density import specimen_porosity
from vcc.chamber.job import POROSITY_RANGE
from vcc.chamber.walls import FULL_CIRCLE, SECTORS, chamber_walls
from vcc.engine.contact import ContactModel
from vcc.engine.particles import Particles
from vcc.engine.simulation import RunSettings, Simulation
from vcc.engine.timestep import stable_time_step
from vcc.engine.walls import CylinderWall
from vcc.lab.measure import growth_bound, max_overlap_ratio


# the largest factor step between neighbouring grains (scaling.graded_zones): a x1.29 step measured no denser
# than its zones (small chamber, 0.372), a x2 step 0.04 denser, x2 graded in x1.26 steps within 0.01
TRANSITION_RATIO = 1.26
# how generate() compresses the packing to its porosity (its docstring)
COMPRESSIONS = ("affine", "walls")


@dataclass(frozen=True)
class SpecimenSpec:
    """What to make. SI units."""

    chamber_radius: float          # [m]
    height: float                  # [m]
    zones: MultiScaleZones
    gsd: object                    # scaling.GrainSizeDistribution (unscaled)
    porosity: float                # target porosity n [-]
    density: float = 2500.0        # grain density [kg/m^3]
    sector: float = FULL_CIRCLE    # 2 pi, pi or pi/2 [rad]
    seed: int = 1
    transition_ratio: float | None = TRANSITION_RATIO   # largest factor step between grains [-] (None: sharp)
    sector_boundary: str = "periodic"   # a sector's faces: 'periodic' (domain.rotation) or 'planes' (walls)

    def __post_init__(self):
        for name in ("chamber_radius", "height", "density"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0):
                raise ValueError(f"SpecimenSpec.{name} = {v!r} is not allowed: must be > 0")
        lo, hi = POROSITY_RANGE
        if not lo < self.porosity < hi:
            raise ValueError(f"SpecimenSpec.porosity = {self.porosity!r} is not allowed: sphere packings lie "
                             f"between about 0.35 (dense) and 0.5 (loose); use a value in ({lo:g}, {hi:g})")
        tr = self.transition_ratio
        if tr is not None and not (isinstance(tr, (int, float)) and math.isfinite(tr) and tr > 1.0):
            raise ValueError(f"SpecimenSpec.transition_ratio = {tr!r} is not allowed: a factor ratio > 1, or None "
                             "(sharp steps between zones)")
        if self.sector_boundary not in ("periodic", "planes"):
            raise ValueError(f"SpecimenSpec.sector_boundary = {self.sector_boundary!r} is not allowed: 'periodic' "
                             "or 'planes'")
        if not any(isinstance(self.sector, (int, float)) and abs(self.sector - s) <= 1e-12 * s for s in SECTORS):
            raise ValueError(f"SpecimenSpec.sector = {self.sector!r} is not allowed: one of 2 pi, pi, pi/2 [rad] "
                             "(360, 180, 90 deg)")

    @property
    def rotational_order(self) -> int:
        """2 pi / sector for a periodic sector (domain.rotation), else 1."""
        return order_of_sector(self.sector) if self.sector_boundary == "periodic" else 1

    @property
    def graded(self) -> GradedZones:
        """The (sub-)zones the specimen is made of (scaling.graded_zones of ``zones``)."""
        return graded_zones(self.zones, float(self.gsd.d50), self.transition_ratio)

    @property
    def _sector_deg(self) -> float:
        # the generation's arithmetic is written in degrees (x sector / 360) so that a specimen stays bit for
        # bit what it was: math.degrees is exact for the three sectors allowed
        return round(math.degrees(self.sector))


def specimen_radii(spec: SpecimenSpec) -> np.ndarray:
    """The radii [m] generate() will give the specimen (the same draw: its first use of the seed's stream)."""
    rng = np.random.default_rng(spec.seed)
    return sample_specimen_radii(spec.gsd, spec.graded.zones, spec.height * spec._sector_deg / 360.0,
                                 spec.porosity, rng).radii


def specimen_walls(spec: SpecimenSpec, n_rings: int = 1):
    """The chamber's walls (vcc.chamber.walls.chamber_walls) around ``spec``: plates at 0 and its height."""
    return chamber_walls(spec.chamber_radius, 0.0, spec.height, n_rings, spec.sector,
                         planes=spec.sector_boundary == "planes")


def _in_sector(x, sector, margin=0.0):
    """Points at least ``margin`` [m] inside the symmetry planes of a pi (y >= 0) or pi/2 (x, y >= 0) sector
    [rad]."""
    if sector > math.pi * (1 + 1e-12):
        return np.ones(len(x), bool)
    ok = x[:, 1] >= margin
    if sector <= 0.5 * math.pi * (1 + 1e-12):
        ok &= x[:, 0] >= margin
    return ok


# the grains start shrunk to this fraction of their zone's spacing (volume per grain)^(1/3) (radius of the
# zone's largest grain / spacing)
START_SIZE = 0.3


def start_shrink(spec: SpecimenSpec, radii: np.ndarray, zone: np.ndarray) -> float:
    """The one factor [-] the radii start shrunk by (they all grow by one factor): START_SIZE x 0.97^4 x the
    smallest zone's spacing-to-largest-radius ratio, the spacing 0.97 (zone volume / its grains)^(1/3)
    (``zone``: tags of ``spec.zones``). The shrunk grains fill ~1 % of the volume."""
    z = spec.zones
    frac = spec._sector_deg / 360.0
    ratios = []
    for k in range(z.n_zones):
        idx = np.flatnonzero(zone == k)
        if len(idx):
            r_in, r_out = z.inner_radii[k], min(z.outer_radii[k], spec.chamber_radius)
            a = 0.97 * (math.pi * (r_out**2 - r_in**2) * spec.height * frac / len(idx)) ** (1.0 / 3.0)
            ratios.append(a / radii[idx].max())
    return min(START_SIZE * 0.97 ** 4 * min(ratios), 0.999)


# a stratified layout's cells hold about this many grains each (stratified_cells)
GRAINS_PER_CELL = 8
LAYOUTS = ("stratified", "random")


def stratified_cells(spec: SpecimenSpec, radii: np.ndarray, zone: np.ndarray,
                     per_cell: int = GRAINS_PER_CELL) -> tuple:
    """Each grain's cell of a stratified layout: every (sub-)zone's annulus cut into near-cubic cells of equal
    volume (equal steps of r^2, of angle and of height) holding ~``per_cell`` grains, and the grains dealt to
    them largest first, each to the cell with the least solid so far (so that every cell ends with the same
    solid volume to within one of the smallest grains). Returns (cell index per grain, cell bounds: an array
    of rows (r^2 lo, r^2 hi, angle lo, angle hi, z lo, z hi) [m^2, rad, m]).

    Why: grains put independently at random (a Poisson layout) leave ~5 % more or less solid in a cell of 500
    grains; the radius expansion inflates the grains where they lie, so that a 0.1 m layer of the full-size
    chamber's zone 0 came out between n 0.38 and 0.48 before any compression (studies/uniformity), and the
    packing never evens it out."""
    z = spec.zones
    h = spec.height
    cell_of = np.empty(len(radii), np.int64)
    bounds = []
    vol = 4.0 / 3.0 * math.pi * radii**3
    for k in range(z.n_zones):
        idx = np.flatnonzero(zone == k)
        if not len(idx):
            continue
        r_in, r_out = float(z.inner_radii[k]), min(float(z.outer_radii[k]), spec.chamber_radius)
        volume = 0.5 * (r_out**2 - r_in**2) * spec.sector * h
        edge = (volume * per_cell / len(idx)) ** (1.0 / 3.0)
        n_r = max(1, round((r_out - r_in) / edge))
        n_a = max(1, round(spec.sector * 0.5 * (r_in + r_out) / edge))
        n_z = max(1, round(h / edge))
        u = np.linspace(r_in**2, r_out**2, n_r + 1)
        a = np.linspace(0.0, spec.sector, n_a + 1)
        zz = np.linspace(0.0, h, n_z + 1)
        first = len(bounds)
        bounds += [(u[i], u[i + 1], a[j], a[j + 1], zz[m], zz[m + 1])
                   for i in range(n_r) for j in range(n_a) for m in range(n_z)]
        heap = [(0.0, c) for c in range(first, len(bounds))]
        for g in idx[np.argsort(-vol[idx], kind="stable")]:
            filled, c = heapq.heappop(heap)
            cell_of[g] = c
            heapq.heappush(heap, (filled + float(vol[g]), c))
    return cell_of, np.asarray(bounds, float)


def random_positions(spec: SpecimenSpec, radii: np.ndarray, zone: np.ndarray, rng,
                     layout: str = "stratified") -> np.ndarray:
    """Centres [m] of grains of radii ``radii`` [m] (shrunk: the radii they start with) at uniformly random
    places of their own zone (tag ``zone`` of ``spec.zones``: rho in [inner, outer) of it), a radius off the
    lateral wall, the plates and the symmetry planes, none overlapping another: random sequential addition,
    largest first, on a grid of cells one largest diameter wide. Uniform right up to each interface (a lattice
    per zone leaves rows and an empty band there, which the expansion kept). ``layout`` 'stratified'
    (default): each grain at a random place of its own cell of :func:`stratified_cells` (the same solid in
    every cell); 'random' (before 2026-12-25): anywhere in its zone, independently (a Poisson layout)."""
    if layout not in LAYOUTS:
        raise ValueError(f"random_positions: layout = {layout!r} is not allowed: one of {LAYOUTS}")
    cells = stratified_cells(spec, radii, zone) if layout == "stratified" else None
    z = spec.zones
    r_wall, h = spec.chamber_radius, spec.height
    cell = 2.0 * float(radii.max())
    grid: dict = {}
    x = np.zeros((len(radii), 3))
    quarter = spec.sector <= 0.5 * math.pi * (1 + 1e-12)
    half = spec.sector <= math.pi * (1 + 1e-12)
    inner, outer = z.inner_radii, z.outer_radii
    for i in np.argsort(-radii, kind="stable"):
        k, a = int(zone[i]), float(radii[i])
        r_in = float(inner[k])
        r_out = min(float(outer[k]), r_wall - a)
        if cells is None:
            u0, u1, a0, a1, z0, z1 = r_in * r_in, r_out * r_out, 0.0, spec.sector, a, h - a
        else:
            u0, u1, a0, a1, z0, z1 = cells[1][cells[0][i]]
            u1 = min(u1, r_out * r_out)
            z0, z1 = max(z0, a), min(z1, h - a)
        for _ in range(100_000):
            rc = math.sqrt(rng.uniform(u0, u1))
            th = rng.uniform(a0, a1)
            p = (rc * math.cos(th), rc * math.sin(th), rng.uniform(z0, z1))
            if (half and p[1] < a) or (quarter and p[0] < a):
                continue
            c = (int((p[0] + r_wall) // cell), int((p[1] + r_wall) // cell), int(p[2] // cell))
            if not any((x[j, 0] - p[0]) ** 2 + (x[j, 1] - p[1]) ** 2 + (x[j, 2] - p[2]) ** 2 < (radii[j] + a) ** 2
                       for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)
                       for j in grid.get((c[0] + dx, c[1] + dy, c[2] + dz), ())):
                break
        else:
            raise RuntimeError(f"random layout: no room for grain {i} (radius {a:.4g} m) of zone {k} after "
                               f"100,000 tries ({layout} layout)")
        x[i] = p
        grid.setdefault(c, []).append(i)
    return x


@dataclass
class SpecimenResult:
    sim: Simulation
    porosity: object               # scaling.ZonePorosity
    coordination: float
    seconds: float
    log: list = field(default_factory=list)


def generation_contact(contact: ContactModel, friction_during: float, phase: str) -> ContactModel:
    """The grains' contact model in a phase of generate(): reduced friction while expanding and compressing,
    the job's own while settling."""
    if phase in ("expand", "compress"):
        return ContactModel(contact.law, friction_during, contact.damping, contact.rolling)
    return contact


class GenerationInterrupted(Exception):
    """generate() stopped on request (a signal): ``sim`` holds the partial specimen, ``message`` where it
    was, ``record`` the phase and counters at that safe point (what ``resume`` takes)."""

    def __init__(self, sim, message: str, record: dict):
        super().__init__(f"specimen generation interrupted during {message}")
        self.sim = sim
        self.message = str(self)
        self.record = record


def chamber_volume(spec: SpecimenSpec, walls) -> float:
    """Volume [m^3] enclosed by the plates and the lateral wall (sector fraction included)."""
    height = walls[1].point[2] - walls[0].point[2]
    return math.pi * walls[2].radius**2 * height * spec._sector_deg / 360.0


def measured_porosity(sim, spec: SpecimenSpec):
    """The specimen's porosity as measured (vcc.chamber.density.specimen_porosity: inside the walls' loose
    layer), the same on every rank."""
    return specimen_porosity(sim, spec.zones, spec.sector)


def aim_volume(sim, spec: SpecimenSpec, walls, goal: float) -> float:
    """The chamber volume [m^3] at which the measured porosity would be ``goal`` if the packing shrank with
    the walls (its solid fraction inside the measured volume scaling with the chamber's), never below the
    volume whose enclosed porosity is ``goal`` itself (the densest it could ask for)."""
    n_now = measured_porosity(sim, spec).overall
    v_now = chamber_volume(spec, walls)
    s = sim.state
    solid = sim.domain.sum_exact(4.0 / 3.0 * math.pi * s.radius[: s.n_local] ** 3)
    return max(v_now * (1.0 - n_now) / (1.0 - goal), solid / (1.0 - goal))


def generate(spec: SpecimenSpec, contact: ContactModel, friction_during: float = 0.1, max_stages: int = 20000,
             steps_per_stage: int = 50, settle_steps: int = 3000, dt_safety: float = 0.2, n_rings: int = 1,
             local_damping: float = 0.7, max_overlap: float = 0.005, hard_overlap: float = 0.02,
             overlap_allowance: float = 1e-3, max_growth: float = 0.03,
             min_growth: float = 1e-3, max_stall: int = 20, loosen: float = 0.06, strain_per_step: float = 2e-6, domain=None,
             verbose: bool = True, progress=None, shape=None, wall_contact: ContactModel | None = None,
             rotation: str | None = None, density_scale: float = 1.0, time_step_contacts: dict | None = None,
             checkpoint=None, resume=None, settle_chunk: int = 500, gravity: float = 0.0,
             stop=None, approach: float | None = None, compression: str = "affine",
             layout: str = "stratified") -> SpecimenResult:
    """Make the specimen by radius expansion; returns the simulation (ready to consolidate) and porosity.

    shape: optional callable(diameters [m], rng) -> (psi, mu_r) per grain (see vcc.analysis.shape); rotation: the
    run's rotation mode (default 'resisted' with rolling resistance, else 'free'). time_step_contacts:
    {label: ContactModel} of every contact the run will meet after generation (grain, walls, the
    penetrometer): the time step set after the expansion is vcc.engine.timestep.stable_time_step of them on
    the final radii, the figure `vcc check` prints (default: the grain and wall contacts only).
    checkpoint: optional callable(sim, record) called at every safe point (a stage of the expansion, a chunk
    of the compression, ``settle_chunk`` steps of the settling); ``record()`` gives the phase and its
    counters (what ``resume`` takes), for a checkpoint on schedule (vcc.chamber.prepare). resume: (sim,
    record) with sim restarted from such a checkpoint with ``generation_contact(contact, friction_during,
    record["phase"])``: generation goes on from there, bit for bit. gravity: [m/s^2] along -z on the true
    masses (0: none), from the start, so that the specimen is made under its own weight.
    stop: optional collective callable(sim) -> bool, asked at the same safe points after ``checkpoint``
    (e.g. a signal flag agreed by all ranks); True raises GenerationInterrupted carrying the simulation and
    the record there, so that the caller can write a checkpoint that ``resume`` goes on from.
    compression: how the chamber shrinks to the target porosity: 'affine' (default) moves every grain with
    the walls' strain, chunk by chunk (Simulation.map_positions), so that the packing compacts everywhere
    alike; 'walls' (before 2026-12-25) moves the walls alone, and their push compacts the loose packing from
    its boundaries inwards. Measured (studies/uniformity): on a 0.2 m x 0.3 m test cylinder zone 0's
    porosity by depth 0.401 / 0.407 / 0.421 / 0.425 with the walls, 0.416 / 0.403 / 0.409 / 0.408 affine.
    layout: where the shrunk grains start (random_positions): 'stratified' (default: the same solid in every
    cell of ~8 grains, stratified_cells) or 'random' (before 2026-12-25: a Poisson layout, whose fluctuations
    the expansion inflates into layers 0.1 looser or denser than others).
    approach: None (default): the compression stops where the chamber's ENCLOSED volume gives the target
    porosity exactly (a specimen used as it is made: the bulk is then denser than the target by the walls'
    loose layer, and a dense target is reached only far above any consolidation stress). A number [-]: it
    stops where the MEASURED porosity (vcc.chamber.density: the chamber less the loose layer along its
    walls) is ``porosity + approach``, and consolidation (vcc.chamber.consolidate, ``densify``) takes it to
    the target under the target stresses: what a chamber job does (vcc.chamber.prepare). (The chamber's enclosed volume is not
    the target: with up-scaled grains the walls' loose layer is a few per cent of it, and a chamber shrunk
    to it packs the bulk far denser than the target: measured on the small chamber, 0.345 inside, 1.7 MPa,
    overlaps of 0.19 radii, all of it released again by consolidation.)
    """
    if layout not in LAYOUTS:
        raise ValueError(f"generate: layout = {layout!r} is not allowed: one of {LAYOUTS}")
    if compression not in COMPRESSIONS:
        raise ValueError(f"generate: compression = {compression!r} is not allowed: one of {COMPRESSIONS}")
    t0 = time.perf_counter()
    rng = np.random.default_rng(spec.seed)
    frac = spec._sector_deg / 360.0
    graded = spec.graded.zones          # the zones and their transition sub-zones; a grain's tag is its sub-zone
    sample = sample_specimen_radii(spec.gsd, graded, spec.height * frac, spec.porosity, rng)
    radii, zone = sample.radii, sample.zone
    if rotation is None:
        rotation = "resisted" if contact.rolling is not None else "free"
    wc = contact.with_friction(friction_during).frictionless() if wall_contact is None else wall_contact

    def save(sim, state):
        def record():
            return {"phase": state[0], "counters": state[1], "total": total, "log": log}

        if checkpoint is not None:
            checkpoint(sim, record)
        if stop is not None and stop(sim):
            where = {"expand": lambda: f"radius expansion stage {state[1]['k']}, "
                                       f"{state[1]['grown'] / total:.3f} of the final radii",
                     "compress": lambda: "isotropic compression, at porosity "
                                         f"{1.0 - solid / chamber_volume(spec, walls):.4f} (target {spec.porosity})",
                     "settle": lambda: f"settling, {state[1]['done']} of {settle_steps} steps"}[state[0]]()
            raise GenerationInterrupted(sim, where, record())

    if resume is None:
        # lay the grains out in a chamber stretched so that the target's solid volume gives porosity + loosen
        stretch = ((1.0 - spec.porosity) / (1.0 - spec.porosity - loosen)) ** (1.0 / 3.0)
        loose = SpecimenSpec(spec.chamber_radius * stretch, spec.height * stretch,
                             MultiScaleZones(tuple(type(z)(z.outer_radius * stretch, z.factor) for z in graded.zones),
                                             graded.centre), spec.gsd, spec.porosity, spec.density, spec.sector,
                             spec.seed, transition_ratio=None, sector_boundary=spec.sector_boundary)
        shrink = start_shrink(loose, radii, zone)
        x = random_positions(loose, radii * shrink, zone, rng, layout=layout)
        walls = specimen_walls(loose, n_rings)
        probe = generation_contact(contact, friction_during, "expand")
        # the expansion's own step: the same function on the shrunk grains (lighter: a shorter step)
        dt = stable_time_step(dt_safety, {"grain contact": probe, "wall": wc}, radii * shrink, spec.density,
                              density_scale, rotates=rotation != "fixed").dt
        # gravity acts on the scaled masses: divided by the scale, the weight is the true one
        settings = RunSettings(dt=dt, rotation=rotation, local_damping=local_damping,
                               skin=0.2 * float(radii.min()), density_scale=density_scale,
                               gravity=(0.0, 0.0, -gravity / density_scale))
        v = np.zeros_like(x)
        psi, mu_r = (1.0, 0.0) if shape is None else shape(2.0 * radii, rng)
        parts = Particles(x=x, radius=radii * shrink, density=spec.density, zone=zone, v=v, psi=psi, mu_r=mu_r)
        sim = Simulation(parts, probe, settings, walls=walls, wall_contact=wc, domain=domain, verbose=verbose,
                         rotational_order=spec.rotational_order)
        log = []
        total = 1.0 / shrink
        phase, counters = "expand", {"grown": 1.0, "k": 0, "stalled": 0}
    else:
        # a simulation restarted from a generation checkpoint (generation_contact gives its contact model)
        sim, st = resume
        walls = sim.walls
        log, total = list(st["log"]), float(st["total"])
        phase, counters = st["phase"], dict(st["counters"])
    top, rings = walls[1], [w for w in walls if isinstance(w, CylinderWall)]
    s = sim.state
    if phase == "expand":
        # each stage grows the grains by as much as keeps all but overlap_allowance x N pairs below max_overlap
        # and every pair below hard_overlap (growth_bound: a stage's growth becomes overlap at once, energy
        # injected without time to relax), at most max_growth, at least min_growth; where that fails already
        # the packing relaxes a stage first (at most max_stall stages in a row). A few pairs are let above the
        # soft limit because one worst pair held the whole packing back. The time step follows the grains' size
        # (it is proportional to it), so that a stage's steps relax the packing as much at the end as at the
        # start. Small chamber's 90 deg sector: 1,719 stages before, 917 with the time step alone, 752 with both.
        grown, k, stalled = float(counters["grown"]), int(counters["k"]), int(counters["stalled"])
        allowed = int(overlap_allowance * sim.n_global)
        dt_contacts = {"grain contact": generation_contact(contact, friction_during, "expand"), "wall": wc}
        while grown < total * (1.0 - 1e-12) and k < max_stages:
            bound = growth_bound(sim, max_overlap, hard_overlap, allowed, max_growth)
            if bound <= 1.0 and stalled < max_stall:
                stalled += 1
                sim.run(steps_per_stage)
                k += 1
                save(sim, ("expand", {"grown": grown, "k": k, "stalled": stalled}))
                continue
            stalled = 0
            g = min(max(bound, 1.0 + min_growth), 1.0 + max_growth, total / grown)
            sim.scale_radii(g)
            grown *= g
            sim.set_time_step(stable_time_step(dt_safety, dt_contacts, radii * (grown / total), spec.density,
                                               density_scale, rotates=rotation != "fixed").dt)
            sim.run(steps_per_stage)
            k += 1
            if progress:
                progress("generate", grown / total, 1.0)
            save(sim, ("expand", {"grown": grown, "k": k, "stalled": stalled}))
        if grown < total * (1.0 - 1e-12):
            raise RuntimeError(f"radius expansion stopped after {k} stages at {grown / total:.3f} of the final radii: "
                               "the packing jams before its target; loosen the target porosity or give more stages")
        log.append(f"radius expansion: {k} stages, final max overlap {max_overlap_ratio(sim):.4f} x radius")
        # exact final radii (no accumulated rounding of the growth factor)
        n = s.n_local
        target = radii[s.gid[:n] - 1]
        sim.scale_radii(target / s.radius[:n])
        # the grains are at their final (larger, heavier) size: the stable time step is longer; every contact of
        # the run (the penetrometer's too) from here on, so that the dt of vcc check is the dt run
        contacts = time_step_contacts or {"grain contact": contact, "wall": wc}
        ts = stable_time_step(dt_safety, contacts, radii, spec.density, density_scale, rotates=rotation != "fixed")
        sim.set_time_step(ts.dt)
        log.append(f"time step {sim.dt:.4g} s after expansion ({dt_safety} x critical {ts.critical:.4g} s, "
                   f"{ts.governed_by})")
        phase = "compress"
    # isotropic compression to the target porosity, measured inside the walls' loose layer: the chamber
    # shrinks to the volume that would give it if the packing shrank with the walls, the porosity is measured
    # there and the next volume aimed from it, until it is within 1e-3 of porosity + approach
    solid = sim.domain.sum_exact(4.0 / 3.0 * math.pi * s.radius[: s.n_local] ** 3)
    goal = None if approach is None else spec.porosity + approach
    if phase == "compress":
        v_target = counters.get("v_target")
        if v_target is None:
            v_target = solid / (1.0 - spec.porosity) if goal is None else aim_volume(sim, spec, walls, goal)
        rate = strain_per_step / sim.dt                              # [1/s]
        chunk = 100
        for _ in range(100_000):
            if chamber_volume(spec, walls) <= v_target * (1.0 + 1e-9):   # the last chunk ends on it to round-off
                if goal is None:
                    break
                top.normal_speed = 0.0
                for ring in rings:
                    ring.normal_speed = 0.0
                # let the packing follow the walls before measuring
                sim.run(chunk)
                n_now = measured_porosity(sim, spec).overall
                if n_now <= goal + 1e-3:
                    break
                v_next = aim_volume(sim, spec, walls, goal)
                if v_next >= v_target * (1.0 - 1e-9):
                    break       # at the densest volume it may ask for (the enclosed porosity at the goal)
                v_target = v_next
                save(sim, ("compress", {"v_target": v_target}))
                continue
            height = top.point[2] - walls[0].point[2]
            # remaining volumetric strain over 3 axes -> steps at this rate (at least one chunk)
            remaining = 1.0 - (v_target / chamber_volume(spec, walls)) ** (1.0 / 3.0)
            steps = int(max(1, min(chunk, math.ceil(remaining / strain_per_step))))
            if compression == "affine":
                # the chunk's strain at once, to every grain with the walls (Simulation.map_positions), then
                # the chunk's steps to relax: the packing compacts everywhere alike
                f = 1.0 - min(steps * strain_per_step, remaining)
                z_b = float(walls[0].point[2])
                top.point = np.array([top.point[0], top.point[1], z_b + f * (top.point[2] - z_b)])
                for ring in rings:
                    ring.radius = ring.radius * f
                sim.map_positions((f, f, f), (float(rings[0].point[0]), float(rings[0].point[1]), z_b))
            else:
                top.normal_speed = rate * height * min(1.0, remaining / (steps * strain_per_step))
                for ring in rings:
                    ring.normal_speed = -rate * ring.radius * min(1.0, remaining / (steps * strain_per_step))
            sim.run(steps)
            if progress:
                progress("compress", v_target / chamber_volume(spec, walls), 1.0)
            # each chunk's speeds come from the walls' positions and the aimed volume alone: a restart here goes
            # on exactly
            save(sim, ("compress", {"v_target": v_target}))
        top.normal_speed = 0.0
        for ring in rings:
            ring.normal_speed = 0.0
        aim = (f"target {spec.porosity} in the enclosed volume" if goal is None else
               f"aimed at {goal:.4f} = target {spec.porosity} + approach {approach}")
        log.append(f"compressed to porosity {1.0 - solid / chamber_volume(spec, walls):.4f} in the enclosed "
                   f"volume, {measured_porosity(sim, spec).overall:.4f} measured ({aim}), chamber radius "
                   f"{rings[0].radius:.5f} m, height {top.point[2] - walls[0].point[2]:.5f} m")
        sim.set_friction(contact.friction)
        phase, counters = "settle", {"done": 0}
    done = int(counters.get("done", 0))
    while done < settle_steps:
        n_run = min(settle_chunk, settle_steps - done)
        sim.run(n_run)
        done += n_run
        save(sim, ("settle", {"done": done}))
    height = top.point[2] - walls[0].point[2]
    por = porosity_by_zone(sim.ordered("x"), sim.ordered("radius"), spec.zones, (0.0, height))
    result = SpecimenResult(sim, por, sim.contacts_per_particle(), time.perf_counter() - t0, log)
    return result
