"""A chamber job from its job file: specimen generation and consolidation (the cone stage comes later).

    vcc consolidate [JOB.toml] [--out DIR]

writes DIR/<name>_consolidated.h5 (a restartable checkpoint: the next stage starts from it) and
DIR/<name>_consolidation.json (the report), and prints the consolidated state. Ctrl-C or SIGTERM writes a
checkpoint before stopping.
"""
from __future__ import annotations

import json
import math
import os
import time
import warnings

import numpy as np

from vcc.io.outputs import guarded_write
from vcc.chamber.job import Job, dumps_job, loads_job
from vcc.chamber.consolidate import consolidate
from vcc.chamber.preflight import domain_of, preflight, write_json
from vcc.chamber.specimen import GenerationInterrupted, SpecimenSpec, generate


def specimen_spec(job: Job) -> SpecimenSpec:
    return SpecimenSpec(chamber_radius=0.5 * job.chamber.diameter, height=job.chamber.height,
                        zones=job.multiscale_zones(), gsd=job.sand.distribution, porosity=job.sand.target_porosity,
                        density=job.sand.density, sector=round(math.degrees(job.chamber.sector)), seed=job.run.seed)


def shape_assigner(job: Job):
    """Per-grain (psi, mu_r) from the job's [shape] (None when rotation is not resisted)."""
    sh = job.shape
    if sh.rotation != "resisted":
        return None
    if sh.mu_r is not None:
        return lambda d, rng: (1.0, float(sh.mu_r))
    from vcc.analysis.shape import assign_rolling_friction

    return lambda d, rng: assign_rolling_friction(len(d), sh.source, sh.law(), rng, sizes=d,
                                                  size_correlation=sh.size_correlation)


def run_consolidation(job: Job, out_dir: str = "out", domain=None, verbose: bool = True, progress=None,
                      checked: bool = False):
    """Generate the job's specimen and consolidate it; returns (sim, specimen result, consolidation report,
    report dict). ``checked``: the caller ran vcc.chamber.preflight.preflight already and holds the lock
    (else both happen here, the lock held until this returns).

    A signal (SIGTERM, SIGINT, SIGUSR1) during generation writes <name>_generation.h5 (the partial specimen,
    for inspection: generation starts again from the seed) and one during consolidation
    <name>_consolidated.h5 (restartable); the report says ``interrupted`` and where the checkpoint is. A
    failed checkpoint write is reported in report['errors'] and the run goes on (its state is in memory)."""
    if checked:
        return _run_consolidation(job, out_dir, domain, verbose, progress)
    domain = domain_of(domain)
    held = preflight(job, out_dir, domain, lock=True)
    try:
        return _run_consolidation(job, out_dir, domain, verbose, progress)
    finally:
        if held is not None:
            held.release()


def _run_consolidation(job: Job, out_dir: str, domain, verbose: bool, progress):
    from vcc.io.checkpoint import install_signal_checkpoint, write_checkpoint

    t0 = time.perf_counter()
    spec = specimen_spec(job)
    meta = {"job_toml": dumps_job(job), "job_name": job.name}
    gen_path = os.path.join(out_dir, f"{job.name}_generation.h5")
    gen_flag = install_signal_checkpoint(None, gen_path)
    stop_gen = (lambda sim: sim.domain.any(gen_flag.signum is not None))
    try:
        res = generate(spec, job.contact_model(), dt_safety=job.run.dt_safety, n_rings=job.boundary.rings,
                       local_damping=job.contact.local_damping, domain=domain, verbose=verbose, progress=progress,
                       shape=shape_assigner(job), wall_contact=job.wall_contact_model(), rotation=job.shape.rotation,
                       friction_during=job.consolidation.generation_friction, density_scale=job.run.density_scale,
                       stop=stop_gen)
    except GenerationInterrupted as exc:
        sim = exc.sim
        sim.checkpoint_meta = dict(meta, stage="generation")
        errors = []
        try:
            write_checkpoint(sim, gen_path)
        except OSError as err:
            errors.append(str(err))
        report = {"job": job.to_dict(), "particles": sim.n_global, "ranks": sim.domain.size, "interrupted": True,
                  "stage": "generation", "checkpoint": gen_path, "errors": errors,
                  "seconds": time.perf_counter() - t0, "note": exc.message}
        return sim, None, None, report
    finally:
        gen_flag.restore()
    sim = res.sim
    sim.checkpoint_meta = dict(meta, stage="consolidation")
    path = os.path.join(out_dir, f"{job.name}_consolidated.h5")
    flag = install_signal_checkpoint(sim, path)
    try:
        rep = consolidate(sim, job.boundary.bc, job.boundary.sigma_v, job.boundary.sigma_h, job.sand.emin,
                          job.sand.emax, sector=spec.sector, tolerance=job.consolidation.stress_tolerance,
                          unbalanced=job.consolidation.unbalanced_force_ratio, progress=progress,
                          stop=lambda: sim.domain.any(flag.signum is not None))
    finally:
        flag.restore()
    errors = []
    try:
        write_checkpoint(sim, path)
    except OSError as err:
        errors.append(str(err))
        if sim.domain.rank == 0:
            print(f"vcc: warning: {err}; the run goes on from memory")
    sim.checkpoint_meta = dict(meta, stage="penetration")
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
              "seconds": time.perf_counter() - t0, "checkpoint": path, "interrupted": flag.signum is not None,
              "stage": "consolidation", "errors": errors}
    if sim.domain.rank == 0:
        jpath = os.path.join(out_dir, f"{job.name}_consolidation.json")
        try:
            guarded_write(jpath, write_json, jpath, report)
        except OSError as err:
            errors.append(str(err))
    return sim, res, rep, report


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def job_differences(ck_or_path, job: Job) -> list:
    """Keys (``section.key: file value -> job value``) where ``job`` differs from the job a checkpoint was
    written by (its meta_job_toml); ['(the checkpoint records no job)'] for a file without one."""
    from vcc.io.checkpoint import read_checkpoint

    ck = read_checkpoint(ck_or_path) if isinstance(ck_or_path, (str, os.PathLike)) else ck_or_path
    text = ck.attrs.get("meta_job_toml")
    if text is None:
        return ["(the checkpoint records no job)"]
    saved, now = _flat(loads_job(text).to_dict()), _flat(job.to_dict())
    return [f"{k}: {saved.get(k)!r} in {ck.path}, {now.get(k)!r} in the job" for k in sorted(set(saved) | set(now))
            if saved.get(k) != now.get(k)]


def restart_chamber(path: str, contact, bc: str, sigma_v, sigma_h, sector: float = 360.0, wall_contact=None,
                    cone_contacts=None, domain=None, tolerance: float = 0.01, verbose: bool = False, job=None,
                    allow_job_differences: bool = False):
    """A chamber simulation continuing bit for bit from checkpoint ``path`` (any rank count): the walls are
    rebuilt from the file, the BC servos re-attached (their state restored from the file). A checkpoint
    taken during penetration also holds the penetrometer's walls: ``cone_contacts`` {wall name: ContactModel}
    gives their contact models (code, not stored).

    ``job``: the job this restart belongs to, compared key by key with the one recorded in the file; a
    difference raises ValueError listing the keys unless ``allow_job_differences``. ``sigma_v``, ``sigma_h``
    [Pa] are honoured: where they differ from the servo targets in the file, the servos take the given ones
    (with a warning: the continuation is then not the uninterrupted run)."""
    from vcc.io.checkpoint import read_checkpoint, restart
    from vcc.chamber.consolidate import attach_to_walls

    ck = read_checkpoint(path)
    if job is not None:
        diff = job_differences(ck, job)
        if diff and not allow_job_differences:
            raise ValueError(f"restart from {path}: the job differs from the checkpoint's ({'; '.join(diff)}); "
                             "refused (allow_job_differences=True to continue anyway)")
    walls = ck.make_walls(without_controllers=True)
    r_min = float(ck.particles["radius"].min())
    attach_to_walls(walls, bc, sigma_v, sigma_h, sector, 1e-4 * r_min / float(ck.settings["dt"]),
                    tolerance=tolerance)
    asked = {w.name: w.controller.target_stress for w in walls
             if w.controller is not None and hasattr(w.controller, "target_stress")}
    for w in walls:
        if cone_contacts and w.name in cone_contacts:
            w.contact = cone_contacts[w.name]
    sim = restart(path, contact, walls=walls, wall_contact=wall_contact, domain=domain, verbose=verbose,
                  strict=True)
    changed = []
    for w in sim.walls:
        if w.name in asked and w.controller.target_stress != asked[w.name]:
            changed.append(f"{w.name} {w.controller.target_stress / 1e3:.6g} -> {asked[w.name] / 1e3:.6g} kPa")
            w.controller.target_stress = asked[w.name]
    if changed:
        warnings.warn(f"restart from {path}: servo targets changed as asked ({', '.join(changed)}): not the "
                      "uninterrupted run", stacklevel=2)
    return sim
