"""A job's real decomposition on P ranks, simulated in one process: what ``vcc check JOB --ranks P`` prints.

1. The specimen is sampled with the statistics of generation, without any DEM: radii per zone from
   ``scaling.sample_specimen_radii`` (the job's GSD scaled per zone, each zone filled to annulus x (1 - n) of
   solid, exactly what ``vcc.chamber.specimen.generate`` draws), positions uniformly random in each zone's
   annulus (and sector) over the chamber height.
2. Candidate pairs: the engine's own neighbour build (``vcc.engine.neighbor.build_pairs``, the engine's
   default skin 0.2 x smallest radius). Random positions overlap where a packing would touch: a sampled
   grain has about as many candidates within r_i + r_j + skin as a dense packing has (8 x the solid
   fraction for equal spheres, ~5 at n = 0.375, against 6-8 contacts and near neighbours in a packing), so
   the pair counts are a slight underestimate.
3. ``domain.plan.plan_decomposition``: the same RCB (by work, 1 + candidate pairs per grain, as MPIDomain
   rebalances) and the same ghost selection MPIDomain runs, for every virtual rank. MPIDomain.setup's tree
   (by count) is checked against each subdomain's local halo range (``domain.plan.halo_requirement``): a
   thinner box is correct but imports ghosts from beyond its neighbours; ``strict_halo`` would refuse it.
4. Time per step on rank p, from the costs in ``COSTS`` (measured on this machine, see there):

       T_p = n_p (c_particle + n_walls c_wall) + pairs_p c_pair + (sent_p + ghosts_p) c_ghost
             + messages_p latency + bytes_p / bandwidth + (n_p + ghosts_p) c_rebuild / steps_per_rebuild
             + n_collectives ceil(log2 P) c_allreduce

   The step time is the largest T_p (every step ends in an allreduce); efficiency = T(1) / (P T(P)), T(1)
   the same sum for one rank holding everything (no halo, no collective). Times = the steps of
   ``vcc.chamber.estimate`` x step time.

Memory per rank: owned x ``BYTES_PER_PARTICLE`` (1 kB: state, neighbour list, contact history) + ghosts x
``GHOST_BYTES`` (one ParticleState row, 580 B with 7 walls) + ``BASE_BYTES_PER_RANK``. Until issue #16 item 1
is done every rank also holds the whole specimen while it is generated and set up: ``setup_bytes``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from domain.plan import (DecompositionPlan, halo_requirement, largest_feasible_ranks, plan_decomposition, rank_rmax,
                         thinnest)
from domain.rcb import build_rcb
from scaling import sample_specimen_radii

from vcc.chamber.estimate import BASE_BYTES_PER_RANK, BYTES_PER_PARTICLE, COSTS, estimate
from vcc.chamber.job import Job
from vcc.engine.neighbor import build_pairs
from vcc.engine.simulation import RunSettings, size_classes_of

__all__ = ["COSTS", "GHOST_BYTES", "MAX_RANKS", "ScaleoutReport", "sample_specimen", "candidate_pairs",
           "scaleout", "format_scaleout"]

MAX_RANKS = 4096
GHOST_BYTES = 580.0        # [B] one ParticleState row with 7 walls (sum of its arrays' nbytes per row)
COLLECTIVES_PER_STEP = 3   # the displacement/failure max and the two integer wall sums (vcc.engine.simulation)



def sample_specimen(job: Job, rng=None):
    """(x [m], radius [m], zone) of a specimen drawn with the job's generation statistics (module doc, 1)."""
    gen = np.random.default_rng(job.run.seed if rng is None else rng)
    ms = job.graded_zones().zones        # the zones and their transition sub-zones, as generate() draws them
    frac = job.chamber.sector_fraction
    h = job.chamber.height
    radii, zone, _ = sample_specimen_radii(job.sand.distribution, ms, h * frac, job.sand.target_porosity, gen)
    x = np.empty((len(radii), 3))
    inner = ms.inner_radii
    for i, z in enumerate(ms.zones):
        rows = np.flatnonzero(zone == i)
        r_in, r_out = float(inner[i]), float(z.outer_radius)
        rc = np.sqrt(r_in**2 + gen.random(len(rows)) * (r_out**2 - r_in**2))   # uniform in the annulus' area
        th = gen.random(len(rows)) * 2.0 * math.pi * frac    # 180: y >= 0, 90: x, y >= 0 (the sector walls)
        x[rows, 0] = ms.centre[0] + rc * np.cos(th)
        x[rows, 1] = ms.centre[1] + rc * np.sin(th)
        x[rows, 2] = gen.random(len(rows)) * h
    return x, radii, zone


def candidate_pairs(x: np.ndarray, radius: np.ndarray, skin: float, class_ratio: float | None = None):
    """(i, j) row arrays of every pair within r_i + r_j + skin, by the engine's neighbour build."""
    n = len(radius)
    ratio = RunSettings(dt=1.0).class_ratio if class_ratio is None else class_ratio
    r_min, r_max = float(radius.min()), float(radius.max())
    n_cls = int(math.floor(math.log(r_max / r_min) / math.log(ratio) + 1e-12)) + 1
    class_rmax = np.minimum(r_min * ratio ** np.arange(1, n_cls + 1), r_max)
    cls = size_classes_of(radius, r_min, ratio, n_cls)
    gid = np.arange(1, n + 1, dtype=np.int64)
    cap = 8 * n + 64
    while True:
        pp = np.empty(cap, np.int32)
        pq = np.empty(cap, np.int32)
        count = build_pairs(x, np.zeros((n, 3)), radius, gid, cls, class_rmax, n, n, np.zeros(0, np.int64), skin,
                            pp, pq)
        if count <= cap:
            return pp[:count].astype(np.int64), pq[:count].astype(np.int64)
        cap = int(count * 1.15) + 64


@dataclass(frozen=True)
class ScaleoutReport:
    job_name: str
    ranks: int
    particles: int
    skin: float                      # [m]
    plan: DecompositionPlan          # by work, what the run settles into
    thin_at_setup: int               # subdomains of MPIDomain.setup's count-weighted tree thinner than their
    thinnest_at_setup: float         # local halo range, and the smallest thickness / range ratio
    strict_largest: int | None       # when some are thin: the largest P with none (MPIDomain(strict_halo=True))
    memory_bytes: np.ndarray         # [B] per rank while running
    setup_bytes: float               # [B] per rank while the whole specimen is held (generation, setup)
    step_seconds: np.ndarray         # [s] per rank
    serial_step_seconds: float       # [s] T(1)
    steps: int
    consolidation_steps: int
    costs: dict

    @property
    def step_time(self) -> float:
        return float(self.step_seconds.max())

    @property
    def efficiency(self) -> float:
        return self.serial_step_seconds / (self.ranks * self.step_time)

    @property
    def seconds(self) -> float:
        return self.steps * self.step_time


def _step_seconds(owned, ghosts, sent, messages, pairs, halo_bytes, ranks, n_walls, c) -> np.ndarray:
    t = owned * (c["particle_s"] + n_walls * c["wall_scan_s"]) + pairs * c["pair_s"]
    t = t + (owned + ghosts) * c["rebuild_particle_s"] / c["steps_per_rebuild"]
    t = t * c.get("compute_scale", 1.0)      # calibrated on a measured full-size run (estimate.COSTS)
    if ranks > 1:
        t = t + (sent + ghosts) * c["ghost_refresh_s"] + messages * c["latency_s"] + halo_bytes * \
            c["seconds_per_byte"] + COLLECTIVES_PER_STEP * math.ceil(math.log2(ranks)) * c["allreduce_s"]
    return np.asarray(t, float)


def scaleout(job: Job, ranks: int, costs: dict | None = None, sample=None) -> ScaleoutReport:
    """Simulate the decomposition of ``job`` on ``ranks`` ranks (module doc). sample: (x, radius) to reuse."""
    if isinstance(ranks, bool) or not isinstance(ranks, int) or not 1 <= ranks <= MAX_RANKS:
        raise ValueError(f"ranks = {ranks!r}: must be an integer in [1, {MAX_RANKS}] for the simulated decomposition")
    c = dict(COSTS if costs is None else costs)
    x, radius = sample if sample is not None else sample_specimen(job)[:2]
    n = len(radius)
    if ranks > n:
        raise ValueError(f"ranks = {ranks}: more ranks than the {n} particles of job {job.name!r}")
    skin = 0.2 * float(radius.min())      # RunSettings.skin default (the chamber jobs use it)
    pi, pj = candidate_pairs(x, radius, skin)
    work = 1.0 + np.bincount(pi, minlength=n) + np.bincount(pj, minlength=n)
    plan = plan_decomposition(x, radius, work, ranks, skin, pairs=(pi, pj))
    ident = (lambda a: a, lambda a, b: (a, b))    # one process: the reductions are identities
    tree = build_rcb(x, np.ones(n), np.full(3, -np.inf), np.full(3, np.inf), ranks, *ident)
    ratio = thinnest(tree.lo, tree.hi) / halo_requirement(tree.lo, tree.hi, rank_rmax(tree.owner(x), radius, ranks),
                                                          skin)
    thin = int((ratio < 1.0).sum())
    best = largest_feasible_ranks(x, radius, np.ones(n), skin, ranks - 1) if thin else None
    planes = job.chamber.sector_boundary == "planes"
    n_walls = 2 + job.boundary.rings + (1 if planes and job.chamber.sector_fraction <= 0.5 else 0) + \
        (1 if planes and job.chamber.sector_fraction <= 0.25 else 0) + 3      # plates, rings, symmetry planes, cone
    t = _step_seconds(plan.owned, plan.ghosts, plan.sent, plan.messages, plan.pairs, plan.halo_bytes, ranks,
                      n_walls, c)
    t1 = float(_step_seconds(np.array([n]), 0, 0, 0, np.array([len(pi)]), 0, 1, n_walls, c)[0])
    est = estimate(job, ranks=ranks)
    mem = plan.owned * BYTES_PER_PARTICLE + plan.ghosts * GHOST_BYTES + BASE_BYTES_PER_RANK
    setup = n * BYTES_PER_PARTICLE + BASE_BYTES_PER_RANK
    return ScaleoutReport(job_name=job.name, ranks=ranks, particles=n, skin=skin, plan=plan,
                          thin_at_setup=thin, thinnest_at_setup=float(ratio.min()), strict_largest=best, memory_bytes=mem, setup_bytes=setup, step_seconds=t,
                          serial_step_seconds=t1, steps=est.steps, consolidation_steps=est.consolidation_steps,
                          costs=c)


def _mmm(a, fmt="{:.0f}") -> str:
    a = np.asarray(a, float)
    return "/".join(fmt.format(v) for v in (a.min(), a.mean(), a.max()))


def _hours(s: float) -> str:
    return f"{s / 3600:.3g} h" if s >= 3600 else f"{s / 60:.3g} min"


def format_scaleout(rep: ScaleoutReport) -> str:
    """Plain-text report (what ``vcc check --ranks P`` adds)."""
    p = rep.plan
    L = [f"  simulated decomposition on {rep.ranks} ranks (a sampled specimen of {rep.particles} grains, RCB by "
         f"work, MPIDomain's ghost selection; skin {rep.skin:.3g} m):",
         f"    particles per rank min/mean/max {_mmm(p.owned)}; ghosts {_mmm(p.ghosts)}; candidate pairs "
         f"{_mmm(p.pairs)}",
         f"    work imbalance (max/mean) {p.imbalance:.3f}; halo per step {_mmm(p.halo_bytes / 1e3, '{:.3g}')} kB "
         f"per rank ({p.halo_bytes.sum() / 1e6:.3g} MB in all) in up to {int(p.messages.max())} messages",
         f"    memory per rank {_mmm(rep.memory_bytes / 1e6, '{:.4g}')} MB running; {rep.setup_bytes / 1e9:.3g} GB "
         "per rank while the whole specimen is generated and set up (every rank holds it: issue #16 item 1)"]
    work_ratio = (p.thickness / p.required).min()
    if rep.thin_at_setup:
        L.append(f"    accepted (MPIDomain needs no minimum thickness); {rep.thin_at_setup} of {rep.ranks} subdomains are "
                 f"thinner than their local halo range at setup (thinnest {rep.thinnest_at_setup:.2f} x; after "
                 f"rebalancing by work {work_ratio:.2f} x): their ghosts come from beyond the adjacent boxes. "
                 f"MPIDomain(strict_halo=True) would refuse; it accepts {rep.strict_largest} (bisection)")
    else:
        L.append(f"    accepted; every subdomain at least {rep.thinnest_at_setup:.2f} x its local halo range thick "
                 f"(after rebalancing by work {work_ratio:.2f} x)")
    c = rep.costs
    L.append(f"    predicted step {rep.step_time * 1e3:.4g} ms (1 rank: {rep.serial_step_seconds * 1e3:.4g} ms), "
             f"parallel efficiency {rep.efficiency:.2f}; {rep.steps} steps: {_hours(rep.seconds)} "
             f"(consolidation {_hours(rep.consolidation_steps * rep.step_time)})")
    L.append(f"    costs measured {c.get('date', '?')} on {c.get('machine', '?')}: {c['pair_s'] * 1e9:.3g} ns per "
             f"pair-step, {c['latency_s'] * 1e6:.3g} us per message, {c['allreduce_s'] * 1e6:.3g} us per "
             "allreduce level (vcc.chamber.scaleout.COSTS)")
    return "\n".join(L)
