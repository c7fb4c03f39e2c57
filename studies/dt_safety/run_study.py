"""The dt study of issue #12: how large may run.dt_safety be?

    nohup python studies/dt_safety/run_study.py [--job jobs/small_chamber.toml] [--safety 0.1 0.2 0.35 0.5 0.7] &

Consolidates the job once (at its own dt_safety, the state every case starts from: the same consolidated
specimen, so that only the penetration's step differs), then for each safety factor restarts from that
checkpoint with dt = safety x the critical step (vcc.engine.timestep, the cone's springs included) and pushes
the cone. One row per case is appended to studies/dt_safety/dt_safety.csv as soon as the case ends: steady qc,
its block-average error, fs, the steps, the wall time, the cone's work (integral of the axial force on tip,
sleeve and shaft times the speed), the change of the stored energy (elastic + kinetic) over the stage, and
whether the run stayed stable. With ``--energy`` (the engine's ledger, vcc.engine.energy, 1.4-1.5x the
step's cost) the balance is closed per case: the cone's and the chamber walls' work, the dissipation (sliding,
rolling, dashpots, local damping), the stored change and the residual, also over the cone's work; without it
the balance is its two measured parts (cone work, stored change), as in the 2026-12-15 table.
Other rows of an existing CSV keep their columns; a new column set starts a new CSV (``--csv``).
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))

from cone import steady_state  # noqa: E402

from vcc.chamber.job import load_job  # noqa: E402
from vcc.chamber.penetrate import penetrate, penetrometer_from_job  # noqa: E402
from vcc.chamber.prepare import job_time_step, restart_chamber, run_consolidation  # noqa: E402

COLUMNS = ("dt_safety", "dt_s", "dt_critical_s", "governed_by", "stable", "error", "steps", "wall_s", "qc_Pa",
           "qc_sem_Pa", "qc_std_Pa", "fs_Pa", "depth_from_m", "depth_to_m", "tip_contacts", "cone_work_J",
           "stored_energy_change_J", "elastic_energy_end_J", "kinetic_energy_end_J", "consolidated_porosity",
           "consolidated_checksum")
ENERGY = ("ledger_cone_work_J", "ledger_boundary_work_J", "ledger_dissipated_J", "ledger_stored_change_J",
          "ledger_residual_J", "ledger_residual_over_cone_work", "ledger_worst_row_residual_over_cone_work")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--job", default=str(HERE.parents[1] / "jobs" / "small_chamber.toml"))
    ap.add_argument("--safety", type=float, nargs="+", default=[0.1, 0.2, 0.35, 0.5, 0.7])
    ap.add_argument("--out", default=str(HERE / "out"))
    ap.add_argument("--csv", default=str(HERE / "dt_safety.csv"))
    ap.add_argument("--energy", action="store_true", help="close the energy balance per case (the ledger)")
    args = ap.parse_args(argv)
    job = load_job(args.job)
    os.makedirs(args.out, exist_ok=True)
    cons = os.path.join(args.out, f"{job.name}_consolidated.h5")
    if not os.path.exists(cons):
        sim, _, rep, report = run_consolidation(job, args.out, verbose=True)
        print(rep.summary(), flush=True)
        del sim
    import json
    report = json.load(open(os.path.join(args.out, f"{job.name}_consolidation.json")))
    porosity = report["consolidation"]["porosity"]
    pen = penetrometer_from_job(job)
    sector = job.chamber.sector            # [rad]
    new = not os.path.exists(args.csv)
    columns = COLUMNS + (ENERGY if args.energy else ())
    for safety in args.safety:
        ts = job_time_step(dataclasses.replace(job, run=dataclasses.replace(job.run, dt_safety=safety)))
        bd = job.boundary
        sim = restart_chamber(cons, job.contact_model(), bd.bc, bd.sigma_v, bd.sigma_h, sector,
                              wall_contact=job.wall_contact_model(), tolerance=job.consolidation.stress_tolerance)
        sim.set_time_step(ts.dt)
        row = {"dt_safety": safety, "dt_s": ts.dt, "dt_critical_s": ts.critical, "governed_by": ts.governed_by,
               "consolidated_porosity": porosity, "consolidated_checksum": report["checksum"]}
        stored0 = sim.elastic_energy() + sim.kinetic_energy()
        t0 = time.perf_counter()
        try:
            pr = penetrate(sim, pen, job.cone.depth, sector=sector,
                           output_every=max(1, int(round(job.run.output_every * 0.2 / safety))),
                           hold_top=bd.top_during_penetration == "fixed", energy=args.energy)
            s = pr.series
            start = min(5.0 * pen.diameter, 0.5 * job.cone.depth)
            q = steady_state(s["depth"], s["tip_resistance"], window=2.0 * pen.diameter, start_depth=start)
            f = steady_state(s["depth"], s["sleeve_friction"], window=2.0 * pen.diameter, start_depth=start)
            t = np.concatenate([[0.0], s["time"] - s["time"][0] + (s["time"][1] - s["time"][0])])
            force = s["tip_force"] + s["sleeve_force"] + s["shaft_force"]     # [N], whole chamber
            work = float(np.sum(np.abs(force) * pen.velocity * np.diff(t)))
            stored = sim.elastic_energy() + sim.kinetic_energy()
            row.update(stable=True, error="", steps=pr.steps, qc_Pa=q.mean, qc_sem_Pa=q.sem, qc_std_Pa=q.std,
                       fs_Pa=f.mean, depth_from_m=q.depth_from, depth_to_m=q.depth_to,
                       tip_contacts=float(np.mean(s["tip_contacts"][s["depth"] >= start])), cone_work_J=work,
                       stored_energy_change_J=stored - stored0, elastic_energy_end_J=sim.elastic_energy(),
                       kinetic_energy_end_J=sim.kinetic_energy())
            if args.energy:
                e = pr.energy
                rows = np.abs(s["energy_residual"]) / np.maximum(np.abs(s["cone_work"]), 1e-300)
                row.update(ledger_cone_work_J=e["cone_work"], ledger_boundary_work_J=e["boundary_work"],
                           ledger_dissipated_J=e["dissipated"], ledger_stored_change_J=e["stored_change"],
                           ledger_residual_J=e["residual"], ledger_residual_over_cone_work=e["residual_over_cone_work"],
                           ledger_worst_row_residual_over_cone_work=float(np.nanmax(rows[s["depth"] > 0.1 * job.cone.depth])))
        except Exception as exc:  # noqa: BLE001 - an unstable step is a result of the study
            row.update(stable=False, error=f"{type(exc).__name__}: {exc}"[:300])
        row["wall_s"] = time.perf_counter() - t0
        with open(args.csv, "a", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=columns)
            if new:
                w.writeheader()
                new = False
            w.writerow(row)
        print(row, flush=True)
        del sim
    return 0


if __name__ == "__main__":
    sys.exit(main())
