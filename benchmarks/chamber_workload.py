"""Issue #13 target 2: the chamber workload against the bench rate, in one process, on one rank.

    python benchmarks/chamber_workload.py [--checkpoint CONSOLIDATED.h5] [--steps 3000] [--rounds 3]

Alternates ``rounds`` times: (a) the ``vcc bench`` physics (pack20k, periodic, no walls) for ``steps`` steps,
(b) the small chamber's penetration (jobs/small_chamber.toml restarted from its consolidated checkpoint, the
penetrometer added, pushed at the job's speed and dt) for the same number of steps. Rates are particle-steps
per CPU second of this process (the machine is shared: CPU time is what the process got), and the chamber's
``phase_seconds`` are scaled by the same CPU share. Prints one JSON object: per round and the medians, the
chamber/bench ratio (target >= 0.9) and the chamber's phase breakdown (walls, cone, servos and Python between
steps: target < 10 % of a step). Without --checkpoint the small chamber is generated and consolidated first
(``vcc.chamber.prepare.run_consolidation``, minutes).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from vcc.chamber.job import load_job  # noqa: E402
from vcc.chamber.penetrate import penetrate, penetrometer_from_job  # noqa: E402
from vcc.chamber.prepare import job_time_step, restart_chamber, run_consolidation  # noqa: E402
from vcc.engine.simulation import warm_compile  # noqa: E402
from vcc.tools.bench import build, load_packing  # noqa: E402

PACK = HERE.parent.parent / "shared" / "bench" / "pack20k.npz"
FALLBACK_PACK = HERE.parent / "tests" / "data" / "pack20k.npz"


def _timed(sim, advance):
    for k in sim.phase_seconds:
        sim.phase_seconds[k] = 0.0
    s0 = sim.step_count
    w0, c0 = time.perf_counter(), time.process_time()
    advance()
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    steps = sim.step_count - s0
    share = cpu / wall
    phases = {k: v * share for k, v in sim.phase_seconds.items()}
    phases["between steps"] = max(cpu - sum(phases.values()), 0.0)
    return {"steps": steps, "particles": sim.n_global, "cpu_s": cpu, "cpu_share": share,
            "rate": sim.n_global * steps / cpu, "phase_fraction": {k: v / cpu for k, v in phases.items()}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--job", default=str(HERE.parent / "jobs" / "small_chamber.toml"))
    ap.add_argument("--checkpoint", default=None, help="the job's consolidated checkpoint (made when missing)")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    warm_compile()
    job = load_job(args.job)
    ck = args.checkpoint
    if ck is None:
        out = str(HERE / "out" / "chamber_workload")
        ck = os.path.join(out, f"{job.name}_consolidated.h5")
        if not os.path.exists(ck):
            run_consolidation(job, out, verbose=True)
    pack = str(PACK if PACK.exists() else FALLBACK_PACK)
    bench = build(*load_packing(pack))
    bench.run(200)
    bd = job.boundary
    pen = penetrometer_from_job(job)
    rounds = []
    for k in range(args.rounds):
        b = _timed(bench, lambda: bench.run(args.steps))
        # every round: the consolidated specimen, the penetrometer put in and pushed for `steps` steps
        chamber = restart_chamber(ck, job.contact_model(), bd.bc, bd.sigma_v, bd.sigma_h, job.chamber.sector,
                                  wall_contact=job.wall_contact_model(),
                                  tolerance=job.consolidation.stress_tolerance)
        chamber.set_time_step(job_time_step(job).dt)
        depth = args.steps * chamber.dt * pen.velocity        # [m] what `steps` steps push the cone
        c = _timed(chamber, lambda: penetrate(chamber, pen, depth, sector=job.chamber.sector,
                                              output_every=job.run.output_every))
        rounds.append({"bench": b, "chamber": c, "ratio": c["rate"] / b["rate"]})
        print(json.dumps({"round": k, "bench_rate": b["rate"], "chamber_rate": c["rate"],
                          "ratio": rounds[-1]["ratio"]}), flush=True)
    med = lambda key: statistics.median(r[key] for r in rounds)  # noqa: E731
    fractions = {p: statistics.median(r["chamber"]["phase_fraction"][p] for r in rounds)
                 for p in rounds[0]["chamber"]["phase_fraction"]}
    print(json.dumps({"job": job.name, "particles": chamber.n_global, "walls": [w.name for w in chamber.walls],
                      "bench_rate_median": statistics.median(r["bench"]["rate"] for r in rounds),
                      "chamber_rate_median": statistics.median(r["chamber"]["rate"] for r in rounds),
                      "ratio_median": med("ratio"), "chamber_phase_fraction_median": fractions,
                      "wall_candidates": chamber.n_wall_candidates, "rounds": rounds}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
