"""A chamber job from its job file: specimen generation and consolidation (the cone stage comes later).

    vcc consolidate [JOB.toml] [--out DIR]

writes DIR/<name>_consolidated.h5 (a restartable checkpoint: the next stage starts from it) and
DIR/<name>_consolidation.json (the report), and prints the consolidated state. Ctrl-C or SIGTERM writes a
checkpoint before stopping.
"""
from __future__ import annotations

import json
import os
import time

from vcc.analysis.shape import assign_rolling_friction
from vcc.chamber.consolidate import consolidate
from vcc.chamber.job import Job
from vcc.chamber.specimen import SpecimenSpec, generate
from vcc.chamber.walls import FULL_CIRCLE, attach_to_walls
from vcc.io.checkpoint import read_checkpoint, restart, write_checkpoint
from vcc.io.signals import install_signal_checkpoint


def specimen_spec(job: Job) -> SpecimenSpec:
    return SpecimenSpec(chamber_radius=0.5 * job.chamber.diameter, height=job.chamber.height,
                        zones=job.multiscale_zones(), gsd=job.sand.distribution, porosity=job.sand.target_porosity,
                        density=job.sand.density, sector=job.chamber.sector, seed=job.run.seed)


def shape_assigner(job: Job):
    """Per-grain (psi, mu_r) from the job's [shape] (None when rotation is not resisted)."""
    sh = job.shape
    if sh.rotation != "resisted":
        return None
    if sh.mu_r is not None:
        return lambda d, rng: (1.0, float(sh.mu_r))
    return lambda d, rng: assign_rolling_friction(len(d), sh.source, sh.law(), rng, sizes=d,
                                                  size_correlation=sh.size_correlation)


def run_consolidation(job: Job, out_dir: str = "out", domain=None, verbose: bool = True, progress=None):
    """Generate the job's specimen and consolidate it; returns (sim, specimen result, report)."""
    os.makedirs(out_dir, exist_ok=True)
    t0 = time.perf_counter()
    spec = specimen_spec(job)
    res = generate(spec, job.contact_model(), dt_safety=job.run.dt_safety, n_rings=job.boundary.rings,
                   local_damping=job.contact.local_damping, domain=domain, verbose=verbose, progress=progress,
                   shape=shape_assigner(job), wall_contact=job.wall_contact_model(), rotation=job.shape.rotation,
                   friction_during=job.consolidation.generation_friction, density_scale=job.run.density_scale)
    sim = res.sim
    path = os.path.join(out_dir, f"{job.name}_consolidated.h5")
    flag = install_signal_checkpoint(sim, path)
    try:
        rep = consolidate(sim, job.boundary.bc, job.boundary.sigma_v, job.boundary.sigma_h, job.sand.emin,
                          job.sand.emax, sector=spec.sector, tolerance=job.consolidation.stress_tolerance,
                          unbalanced=job.consolidation.unbalanced_force_ratio, progress=progress,
                          stop=lambda: sim.domain.any(flag.signum is not None))
    finally:
        flag.restore()
    write_checkpoint(sim, path)
    report = {"job": job.to_dict(), "particles": sim.n_global, "ranks": sim.domain.size,
              "checksum": sim.checksum(), "specimen_log": res.log,
              "zone_porosity_after_generation": [float(p) for p in res.porosity.porosity],
              "interfaces_after_generation": [{"radius": float(i.radius), "porosity": [float(p) for p in i.porosity]}
                                              for i in res.porosity.interfaces],
              "consolidation": {"bc": rep.bc, "converged": rep.converged, "steps": rep.steps,
                                "wall_stress_Pa": rep.wall_stress, "target_Pa": rep.target,
                                "porosity": rep.porosity, "void_ratio": rep.void_ratio,
                                "relative_density": rep.relative_density, "coordination": rep.coordination,
                                "unbalanced_ratio": rep.unbalanced_ratio},
              "seconds": time.perf_counter() - t0, "checkpoint": path, "interrupted": flag.signum is not None}
    if sim.domain.rank == 0:
        with open(os.path.join(out_dir, f"{job.name}_consolidation.json"), "w") as f:
            json.dump(report, f, indent=1, default=float)
    return sim, res, rep, report


def restart_chamber(path: str, contact, bc: str, sigma_v, sigma_h, sector: float = FULL_CIRCLE, wall_contact=None,
                    cone_contacts=None, domain=None, tolerance: float = 0.01, verbose: bool = False):
    """A chamber simulation continuing bit for bit from checkpoint ``path`` (any rank count): the walls are
    rebuilt from the file, the BC servos re-attached (their state restored from the file). A checkpoint
    taken during penetration also holds the penetrometer's walls: ``cone_contacts`` {wall name: ContactModel}
    gives their contact models (code, not stored)."""
    ck = read_checkpoint(path)
    walls = ck.make_walls(without_controllers=True)
    r_min = float(ck.particles["radius"].min())
    attach_to_walls(walls, bc, sigma_v, sigma_h, sector, 1e-4 * r_min / float(ck.settings["dt"]),
                    tolerance=tolerance)
    for w in walls:
        if cone_contacts and w.name in cone_contacts:
            w.contact = cone_contacts[w.name]
    return restart(path, contact, walls=walls, wall_contact=wall_contact, domain=domain, verbose=verbose,
                   strict=True)
