"""Run the sheared slab of tests/helpers/mpi_oracle.py with checkpoints (launched by tests/io/test_checkpoint.py).

    [mpiexec -n P] python tests/helpers/checkpoint_job.py --steps 1500 --checkpoint ck.h5 --final-checkpoint
    [mpiexec -n P] python tests/helpers/checkpoint_job.py --restart ck.h5 --steps 1500 --out result.json
    python tests/helpers/checkpoint_job.py --steps 100000 --checkpoint ck.h5 --signal --started started   # then SIGTERM

--signal installs the SIGTERM/SIGINT checkpoint handler; --started DIR makes every rank write DIR/pid.<rank>
(its process id) once stepping has begun. A signal-stopped run exits with status 1 and the message naming
the checkpoint.
"""
import argparse
import json
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from mpi_oracle import PACK20K, build  # noqa: E402

from domain import make_domain, run_guarded  # noqa: E402
from vcc import Simulation  # noqa: E402
from vcc.tools.bench import bench_model  # noqa: E402
from vcc.io.checkpoint import restart, write_checkpoint  # noqa: E402
from vcc.io.signals import CheckpointSchedule, install_signal_checkpoint  # noqa: E402


def result_of(sim) -> dict:
    return {"ranks": sim.domain.size, "steps": sim.step_count, "time": sim.time, "checksum": sim.checksum(),
            "rebuilds": sim.rebuilds, "wall_forces": [w.reading.force.tolist() for w in sim.walls],
            "wall_points": [w.point.tolist() for w in sim.walls],
            "kinetic_energy": sim.kinetic_energy(), "elastic_energy": sim.elastic_energy()}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--packing", default=str(PACK20K))
    ap.add_argument("--steps", type=int, required=True, help="steps to run in this launch")
    ap.add_argument("--restart", default=None, help="continue from this checkpoint")
    ap.add_argument("--checkpoint", default="checkpoint.h5")
    ap.add_argument("--every", type=int, default=0, help="periodic checkpoints every this many steps")
    ap.add_argument("--final-checkpoint", action="store_true", help="write --checkpoint after the last step")
    ap.add_argument("--signal", action="store_true", help="checkpoint and stop on SIGTERM/SIGINT")
    ap.add_argument("--check-every", type=int, default=10)
    ap.add_argument("--started", default=None, help="folder: each rank writes pid.<rank> once stepping")
    ap.add_argument("--out", default=None)
    ap.add_argument("--chunk-rows", type=int, default=0,
                    help="checkpoint I/O in chunks of this many particles; adds the 'memory' record to the output")
    args = ap.parse_args(argv)
    import vcc.io.checkpoint as ckmod
    if args.chunk_rows:
        ckmod.CHUNK_ROWS = args.chunk_rows
    parts, walls, box, settings = build(Path(args.packing))
    domain = make_domain(box, verbose=False)
    common = dict(box=box, domain=domain, verbose=False, wall_contact=bench_model(), failure_path=None)
    if args.restart:
        sim = restart(args.restart, bench_model(), settings, walls=walls, strict=True, **common)
    else:
        sim = Simulation(parts, bench_model(), settings, walls=walls, **common)
    if args.signal:
        install_signal_checkpoint(sim, args.checkpoint)
    schedule = CheckpointSchedule(args.every, args.checkpoint, check_every=args.check_every)
    first = sim.step_count + 1

    def callback(s):
        if args.started and s.step_count == first:
            d = Path(args.started)
            d.mkdir(parents=True, exist_ok=True)
            tmp = d / f".pid.{s.domain.rank}"
            tmp.write_text(str(os.getpid()))
            tmp.rename(d / f"pid.{s.domain.rank}")
        schedule(s)

    sim.run(args.steps, callback=callback, every=1)
    if args.final_checkpoint:
        write_checkpoint(sim, args.checkpoint)
    result = result_of(sim)
    if args.chunk_rows:
        # per rank: particles owned now, the most rows held from a checkpoint file at once (restart), the most
        # rows rank 0 received at once (final write)
        result["memory"] = sim.domain.allgather({"n_local": int(sim.state.n_local),
                                                 "read_peak_rows": ckmod.read_peak_rows,
                                                 "write_peak_rows": ckmod.last_write_peak_rows})
    if sim.domain.rank == 0:
        text = json.dumps(result)
        if args.out:
            Path(args.out).write_text(text)
        print(text, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(run_guarded(main))
