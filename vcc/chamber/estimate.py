"""What a job will cost, before any particle is made: particles per zone, memory, time step, run time.

Particles: zone i holds its annulus (times the modelled sector) x chamber height x (1 - n) of solid, in grains
of the GSD scaled by ``zones.factors[i]`` (and, in the transition sub-zones on the coarse side of a step larger
than ``zones.transition_ratio``, by their own factors: scaling.graded_zones); count = solid volume / mean
particle volume of that scaled GSD
(``scaling.GrainSizeDistribution.mean_particle_volume``, the same mass-weighted sampling that
``scaling.sample_specimen_radii`` draws from, so the estimate is what a specimen will have to within its
sampling noise). The cone volume is not subtracted: the cone starts above the specimen.

Memory: ``BYTES_PER_PARTICLE`` = 1 KB per particle, measured with ``vcc bench`` on this engine
(bytes_per_particle: 948 B at 160,000 particles, 1,044 B at 20,000; state, ghosts, neighbour list and contact
history at ~5.9 contacts per particle), plus ``BASE_BYTES_PER_RANK`` (~160 MB measured: the interpreter,
numpy and the compiled kernels) per rank.

Time step: the run's own (``job_time_step`` -> ``vcc.engine.timestep``): run.dt_safety x
the smallest critical step of every contact model of the run (grain-grain, grain-wall, the penetrometer's
kn, ks) on the smallest grain of the radii the specimen will have (drawn with the job's seed as generation
draws them), so the printed dt is the dt integrated with, bit for bit.

Steps:

* consolidation ~ ``CONSOLIDATION_CROSSINGS`` (100) times the steps a compression wave needs to cross the
  largest chamber dimension, max(D, H). With the PFC deformability springs (k_n = pi r E_mod / 2 for equal
  spheres, L = 2r) a chain of grains carries waves at c = d sqrt(k_n / m) = sqrt(3 E_mod / (2 rho)), whatever
  the grain size (~490 m/s for E_mod = 4e8 Pa, rho = 2500 kg/m^3). 100 crossings is an ESTIMATE, not a
  measurement: servo-controlled consolidation with local damping 0.7 typically settles within some tens to a
  few hundred wave crossings; replace it when a consolidation has been timed.
* penetration = cone.depth / cone.velocity / dt.
* generation (vcc.chamber.specimen.generate, with its defaults ``GENERATION``): radius expansion
  ``EXPANSION_STAGES`` x ``steps_per_stage`` (measured at full size; the stages depend on how the layout packs), then the
  isotropic compression from the loosened chamber (porosity + ``loosen``) at ``strain_per_step`` per step, then
  ``settle_steps``.

The run's time step is run.dt_safety x the grains' critical step, set before the cone exists; the cone's springs
are added after consolidation and refuse a step above their own critical one, so a job whose dt_safety x the
grains' step exceeds the grain-cone step is refused here (``vcc check``) rather than after consolidation. A job
beyond ``LONG_JOB_SECONDS`` (a day) on the given ranks gets a warning.

Time = steps x particles / (rate x ranks), ``rate`` = particle-steps per second per core: default
``DEFAULT_RATE`` = :func:`measured_rate`, from the kernels' measured costs in ``COSTS`` (the bench step: one
particle's integration + its candidate pairs' forces + its share of a neighbour rebuild) times the measured
ratio of a measured full-size chamber run's penetration rate (walls, cone, servos and output included) to the
model's bench rate (``COSTS["chamber_ratio"]``; tests/chamber/test_config.py holds the estimate to the recorded
campaign runs). Division
by ranks assumes ideal scaling (2 ranks measured at 0.92 of it with ``benchmarks/side_by_side.py``);
``vcc check --ranks P`` prints the simulated decomposition's own prediction (vcc.chamber.scaleout).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from vcc.chamber.job import BOUNDARY_CONDITIONS, LAB_RD, Job
from vcc.chamber.penetrate import penetrometer_contact, penetrometer_from_job
from vcc.chamber.specimen import SpecimenSpec, specimen_radii
from vcc.engine.timestep import stable_time_step
from vcc.units import JobError

__all__ = ["COSTS", "measured_rate", "DEFAULT_RATE", "BYTES_PER_PARTICLE", "BASE_BYTES_PER_RANK", "CONSOLIDATION_CROSSINGS",
           "GENERATION", "EXPANSION_STAGES", "LONG_JOB_SECONDS", "long_job_warning", "ZoneEstimate", "Estimate", "estimate", "format_estimate", "wave_speed"]

# Measured on the 2-core development VM (x86_64) on 2026-12-15 (session 2, after the wall candidate list) with
# ``python -m vcc.tools.costs`` (compute: the vcc bench physics on pack20k, 20,000 grains, 4.08 candidate pairs
# per grain, 2,000 timed steps, six untouched plane walls; wall-clock phases scaled by the process's CPU
# share, 0.56, on the shared machine), ``benchmarks/chamber_workload.py --steps 2000 --rounds 3`` (the small
# chamber, 9,225 grains, 7 walls, 1,320 wall candidates: 6.15e6 particle-steps per CPU second against the
# bench's 4.83e6 in the same process, ratio 1.27, rounds 1.15-1.43; its walls phase 18 % of a step by the
# phase timers, i.e. 4.1 ns per particle per wall) and, on 2026-12-15 (session 1), twice ``mpiexec -n 2 python
# -m vcc.tools.costs --messages`` (median of 2,000 ping-pongs per size, 72 B-288 kB, least squares: 2.5 us +
# 0.09 ns/B; median of 2,000 two-float allreduces: 1.2 and 1.9 us). Messages went through shared memory on
# two cores; between cluster nodes latency and allreduce are network figures: rerun both commands on the
# target machine and pass them as ``costs``.
COSTS = {
    "pair_s": 3.07e-08,             # [s] per candidate pair per step (pair force phase)
    "pairs_per_particle": 4.08,     # [-] candidate pairs per grain of the bench packing the costs were timed on
    "particle_s": 1.64e-08,         # [s] per owned particle per step (the two half-step kicks and the drift)
    "wall_scan_s": 4.1e-09,         # [s] per owned particle per wall per step (the candidate-list wall phase)
    "rebuild_particle_s": 4.3e-06,  # [s] per particle (owned + ghost) per neighbour rebuild (build + halo)
    "steps_per_rebuild": 1000.0,    # [-] the bench's (a packing at rest); a moving chamber rebuilds more often
    # [-] measured chamber rate / this model's bench rate (6.85e6 per second): the full-size BC3 122/54 sector
    # (studies/enel_ismes/planes_sharp_2026-12/bc3_122, 13,472 grains, 1 rank at 94-100 % of a core, 2026-12-22) pushed its cone at
    # 4.30e6 particle-steps per wall-clock second. The small chamber's 1.27 (per CPU second, 2026-12-15) put
    # vcc check's estimates 2x too short at full size: there the chamber / bench ratio per CPU second was
    # 0.92-1.07, and the costs above are CPU seconds of a shared machine, not seconds of a quiet core
    "chamber_ratio": 0.627,
    # [-] measured / modelled compute time per particle-step of vcc.chamber.scaleout's step model (its compute
    # terms: particles, walls, pairs, rebuilds): the same full-size run, 2.33e-7 s measured against the
    # model's 1.29e-7 s on 1 rank (the costs are CPU seconds of a shared machine); messages are not scaled
    "compute_scale": 1.80,
    "ghost_refresh_s": 7.3e-09,     # [s] per ghost row packed or unpacked per step
    "latency_s": 2.5e-06,           # [s] per message
    "seconds_per_byte": 9.2e-11,    # [s/B] (11 GB/s)
    "allreduce_s": 1.5e-06,         # [s] per small allreduce and tree level
    "date": "2026-12-15",
    "machine": "development VM, x86_64, 2 cores (shared)",
}


def measured_rate(costs: dict | None = None) -> float:
    """Chamber particle-steps per second per rank [1/s] from measured kernel costs (module doc)."""
    c = COSTS if costs is None else costs
    bench_step = c["particle_s"] + c["pairs_per_particle"] * c["pair_s"] + c["rebuild_particle_s"] / c["steps_per_rebuild"]
    return c["chamber_ratio"] / bench_step


DEFAULT_RATE = measured_rate()   # particle-steps / s / rank (~4.3e6)
BYTES_PER_PARTICLE = 1.0e3       # [B] (vcc bench bytes_per_particle)
BASE_BYTES_PER_RANK = 160e6      # [B] interpreter + numpy + compiled kernels (measured RSS)
CONSOLIDATION_CROSSINGS = 100.0  # wave crossings of max(D, H) to consolidate (an estimate)
# the defaults of vcc.chamber.specimen.generate that set its step count (tests/chamber/test_config.py keeps them equal)
GENERATION = {"steps_per_stage": 50, "settle_steps": 3000, "loosen": 0.06, "strain_per_step": 2e-6}
# radius-expansion stages, measured: 844 for the full-size 90 deg sector of enel_ismes (bc1_212, 15,175 grains,
# 2026-12-25 afternoon, with the growth bound of vcc.lab.measure.growth_bound and the time step growing with the
# grains; 752 for the small chamber's 90 deg sector of 2,757 grains); before that rule 2,300 (bc1_122, the same
# sector) and 1,719: the count grows slowly with size
EXPANSION_STAGES = 850
LONG_JOB_SECONDS = 86400.0       # a job longer than this on the given ranks gets a warning


@dataclass(frozen=True)
class ZoneEstimate:
    zone: int
    inner_radius: float     # [m]
    outer_radius: float     # [m]
    factor: float           # [-]
    volume: float           # [m^3] annulus x height x sector fraction
    particles: float        # expected count [-]
    d_min: float            # [m] smallest grain diameter
    d50: float              # [m]
    d_max: float            # [m]


@dataclass(frozen=True)
class Estimate:
    job_name: str
    zones: tuple[ZoneEstimate, ...]
    particles: int
    memory_bytes: float             # particles x BYTES_PER_PARTICLE + ranks x BASE_BYTES_PER_RANK [B]
    dt_critical: float              # [s]
    dt_governed_by: str             # 'grain contact' or 'grain-cone contact'
    dt: float                       # [s] = run.dt_safety x dt_critical
    wave_speed: float               # [m/s]
    generation_steps: int
    consolidation_steps: int
    penetration_steps: int
    rate: float                     # particle-steps / s / rank
    ranks: int
    generation_seconds: float
    consolidation_seconds: float
    penetration_seconds: float
    rd: float
    tip_grains: float
    inertial_number: float
    porosity: float
    relative_density: float | None
    warnings: tuple[str, ...]

    @property
    def seconds(self) -> float:
        return self.generation_seconds + self.consolidation_seconds + self.penetration_seconds

    @property
    def steps(self) -> int:
        return self.generation_steps + self.consolidation_steps + self.penetration_steps


def wave_speed(job: Job) -> float:
    """Compression wave speed of a chain of equal grains [m/s]: sqrt(3 E_mod / (2 rho))."""
    return math.sqrt(1.5 * job.contact.E_mod / (job.sand.density * job.run.density_scale))


def long_job_warning(seconds: float, ranks: int, rate: float) -> str | None:
    """The warning of a job longer than LONG_JOB_SECONDS (None when shorter)."""
    if seconds <= LONG_JOB_SECONDS:
        return None
    return (f"the job takes ~{seconds / 86400:.1f} days on {ranks} rank(s) at {rate:.3g} particle-steps/s per rank: "
            "give it more ranks (vcc check --ranks P shows the time) or coarser zones.factors")


def estimate(job: Job, rate: float = DEFAULT_RATE, ranks: int = 1) -> Estimate:
    """Particle count, memory, time step and run time of ``job`` on ``ranks`` cores at ``rate``
    particle-steps/s per core (see the module doc for what each figure assumes)."""
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate = {rate!r}: must be a number of particle-steps per second > 0")
    if isinstance(ranks, bool) or not isinstance(ranks, int) or ranks < 1:
        raise ValueError(f"ranks = {ranks!r}: must be an integer >= 1")
    gsd = job.sand.distribution.normalised()
    ms = job.multiscale_zones()
    n = job.sand.target_porosity
    h = job.chamber.height
    frac = job.chamber.sector_fraction
    graded = job.graded_zones()
    sub = graded.zones
    rows = []
    for i, z in enumerate(ms.zones):
        g = gsd.scaled(z.factor)
        vol = ms.annulus_volume(i, h) * frac
        # the zone's own grains and those of the transition sub-zones inside it (scaling.graded_zones)
        count = sum(sub.annulus_volume(j, h) * frac * (1.0 - n) / gsd.scaled(sz.factor).mean_particle_volume()
                    for j, sz in enumerate(sub.zones) if graded.parent[j] == i)
        rows.append(ZoneEstimate(zone=i, inner_radius=float(ms.inner_radii[i]), outer_radius=z.outer_radius,
                                 factor=z.factor, volume=vol, particles=count, d_min=g.dmin, d50=g.d50,
                                 d_max=g.dmax))
    total = int(round(sum(r.particles for r in rows)))

    # time step: the one the run uses (job_time_step on the radii the specimen will have)
    ts = job_time_step(job)
    dt_crit, governed, dt = ts.critical, ts.governed_by, ts.dt
    # (the cone's springs are in the step from the start: no dt_safety can leave the cone above it, as the old
    # step of the grains alone could, which vcc check then had to refuse)

    c = wave_speed(job)
    length = max(job.chamber.diameter, job.chamber.height)
    n_cons = int(math.ceil(CONSOLIDATION_CROSSINGS * length / (c * dt)))
    n_pen = int(math.ceil(job.cone.depth / job.cone.velocity / dt))
    g = GENERATION
    stretch = ((1.0 - n) / (1.0 - n - g["loosen"])) ** (1.0 / 3.0)
    n_gen = (EXPANSION_STAGES * g["steps_per_stage"] + int(math.ceil((1.0 - 1.0 / stretch) / g["strain_per_step"]))
             + g["settle_steps"])
    per_second = rate * ranks
    rep = job.report
    seconds = (n_gen + n_cons + n_pen) * total / per_second
    long = long_job_warning(seconds, ranks, rate)
    warnings = tuple(rep.warnings) + ((long,) if long else ())
    return Estimate(
        job_name=job.name, zones=tuple(rows), particles=total,
        memory_bytes=total * BYTES_PER_PARTICLE + ranks * BASE_BYTES_PER_RANK,
        dt_critical=dt_crit, dt_governed_by=governed, dt=dt, wave_speed=c,
        generation_steps=n_gen, consolidation_steps=n_cons, penetration_steps=n_pen, rate=float(rate), ranks=ranks,
        generation_seconds=n_gen * total / per_second, consolidation_seconds=n_cons * total / per_second,
        penetration_seconds=n_pen * total / per_second,
        rd=rep.rd, tip_grains=rep.tip_grains, inertial_number=rep.inertial_number,
        porosity=n, relative_density=job.sand.target_relative_density, warnings=warnings)


def _duration(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.1f} min"
    if s < 2 * 86400:
        return f"{s / 3600:.1f} h"
    return f"{s / 86400:.1f} days"


def _bytes(b: float) -> str:
    for unit, f in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if b >= f:
            return f"{b / f:.3g} {unit}"
    return f"{b:.0f} B"


def format_estimate(est: Estimate, job: Job | None = None) -> str:
    """Plain-text report of an estimate (what ``vcc check`` prints)."""
    L = []
    if job is not None:
        ch, bd, cn = job.chamber, job.boundary, job.cone
        L.append(f"job {est.job_name}: valid")
        faces = "" if ch.rotational_order == 1 and ch.sector_boundary == "periodic" else \
            f" ({'periodic faces' if ch.sector_boundary == 'periodic' else 'symmetry planes'})"
        L.append(f"  chamber D {ch.diameter:g} m x H {ch.height:g} m, sector {math.degrees(ch.sector):g} deg{faces}; "
                 f"{bd.bc} ({', '.join(_bc_words(bd.bc))}), sigma_v/sigma_h = {bd.sigma_v / 1e3:g}/"
                 f"{bd.sigma_h / 1e3:g} kPa (K = {bd.K:.3g})")
        L.append(f"  cone {cn.diameter * 1e3:g} mm, {math.degrees(cn.apex_angle):g} deg, {cn.velocity:g} m/s to "
                 f"{cn.depth:g} m; rotation {job.shape.rotation}")
    else:
        L.append(f"job {est.job_name}")
    dr = "" if est.relative_density is None else f" (Dr {100 * est.relative_density:.1f} %)"
    L.append(f"  porosity {est.porosity:.4g}{dr}")
    L.append("  zone  r_in [m]  r_out [m]  factor  d50 [mm]  dmax [mm]  particles")
    for z in est.zones:
        L.append(f"  {z.zone:4d}  {z.inner_radius:8.4g}  {z.outer_radius:9.4g}  {z.factor:6g}  {z.d50 * 1e3:8.3g}"
                 f"  {z.d_max * 1e3:9.3g}  {z.particles:9.0f}")
    L.append(f"  particles: {est.particles}")
    L.append(f"  memory: {_bytes(est.memory_bytes)} (~1 KB per particle measured with vcc bench, + "
             f"{_bytes(BASE_BYTES_PER_RANK)} per rank)")
    L.append(f"  dt: {est.dt:.4g} s = {est.dt / est.dt_critical:g} x critical {est.dt_critical:.4g} s "
             f"({est.dt_governed_by}, smallest grain)")
    if job is not None:
        L.append(f"  consolidation: {_stage_words(job.boundary.bc)}; penetration under {job.boundary.bc}")
    L.append(f"  steps: generation ~{est.generation_steps} (an estimate) + consolidation ~{est.consolidation_steps} "
             f"({CONSOLIDATION_CROSSINGS:g} wave crossings of the chamber at {est.wave_speed:.0f} m/s, an estimate) + "
             f"penetration {est.penetration_steps}")
    source = (f" (measured kernel costs, {COSTS['date']}, x {COSTS['chamber_ratio']:g}: a full-size chamber run's "
              "measured rate)"
              if est.rate == DEFAULT_RATE else " (given)")
    L.append(f"  time on {est.ranks} rank(s) at {est.rate:.3g} particle-steps/s per rank{source}: generation "
             f"{_duration(est.generation_seconds)}, consolidation {_duration(est.consolidation_seconds)}, "
             f"penetration {_duration(est.penetration_seconds)}, total {_duration(est.seconds)}")
    L.append(f"  Rd = D/d_c = {est.rd:.4g} (lab {LAB_RD:g}); ~{est.tip_grains:.3g} grains on the cone tip; "
             f"inertial number near the cone {est.inertial_number:.2g}")
    for w in est.warnings:
        L.append(f"  warning: {w}")
    return "\n".join(L)


def _stage_words(bc: str) -> str:
    """'BC1 to σv/σh, then BC3': every BC is consolidated under BC1 first (vcc.chamber.consolidate)."""
    return "BC1 to σv/σh" + ("" if bc == "BC1" else f", then {bc}")


def _bc_words(bc: str):
    tb, lat = BOUNDARY_CONDITIONS[bc]
    return (f"top/bottom {tb}", f"lateral {lat}")


def specimen_spec(job: Job) -> SpecimenSpec:
    return SpecimenSpec(chamber_radius=0.5 * job.chamber.diameter, height=job.chamber.height,
                        zones=job.multiscale_zones(), gsd=job.sand.distribution, porosity=job.sand.target_porosity,
                        density=job.sand.density, sector=job.chamber.sector, seed=job.run.seed,
                        transition_ratio=job.zones.transition_ratio, sector_boundary=job.chamber.sector_boundary)


def time_step_contacts(job: Job) -> dict:
    """Every contact model of the job's run, by label: grains, chamber walls, the penetrometer."""
    grain = job.contact_model()
    return {"grain contact": grain, "wall contact": job.wall_contact_model(),
            "grain-cone contact": penetrometer_contact(penetrometer_from_job(job), grain)}


def job_time_step(job: Job, radii=None):
    """The job's time step (vcc.engine.timestep.TimeStep): dt_safety x the critical step of its stiffest
    contact on its smallest grain, from the radii the specimen will have (drawn as generate() draws them).
    `vcc check` prints it and the run integrates with it."""
    if radii is None:
        radii = specimen_radii(specimen_spec(job))
    return stable_time_step(job.run.dt_safety, time_step_contacts(job), radii, job.sand.density,
                            job.run.density_scale, rotates=job.shape.rotation != "fixed")
