"""Peak memory per rank of writing and reading (restarting from) a checkpoint of a ~10^6-grain packing.

    mpiexec --oversubscribe -n P python benchmarks/checkpoint_memory.py [--particles 1000000] [--out f.json]

The packing is vcc bench's (shared/bench/pack20k.npz, replicated k^3 times: vcc.tools.bench.replicate). For
each phase the peak resident set (VmHWM of /proc/self/status) is reset first (vcc.tools.bench._reset_peak_rss,
after the kernels are compiled and free heap is handed back), so a figure is the rise of one rank's peak over
its resident set just before the phase [MB]:
  write     write_checkpoint of the built simulation (the simulation itself is in the base)
  restart   restart() from that file after the simulation is deleted: reading, building the Simulation,
            restoring its state (the new simulation's own state is in it: it is what a restart costs)
Rank 0 prints one JSON line: ranks, particles, and per phase the per-rank rises [MB] and seconds. Run it with
PYTHONPATH pointing at another checkout to measure that code (the before/after table of issue #16).
"""
import argparse
import gc
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from domain import Box, make_domain, run_guarded
from vcc.io.checkpoint import restart, write_checkpoint
from vcc.tools.bench import (BENCH_DT, BENCH_SKIN, _reset_peak_rss, _rss_bytes, bench_model, build, load_packing,
                             replicate, warm_compile)
from vcc.engine.simulation import RunSettings

PACKING = Path(__file__).resolve().parent.parent.parent / "shared" / "bench" / "pack20k.npz"
MB = 1024.0 * 1024.0


def phase(domain, fn):
    """Run fn(); return (its result, this rank's peak rise [MB], seconds), every rank's rises on rank 0."""
    gc.collect()
    domain.barrier()
    _reset_peak_rss()
    rss0 = _rss_bytes()
    t = time.perf_counter()
    out = fn()
    seconds = time.perf_counter() - t
    rise = (_rss_bytes("VmHWM") - rss0) / MB
    return out, domain.allgather(round(rise, 1)), domain.max(seconds)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--packing", default=str(PACKING))
    ap.add_argument("--particles", type=int, default=1_000_000)
    ap.add_argument("--dir", default=None, help="folder for the checkpoint file (default: a temporary one)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    warm_compile()
    x, r, rho, lo, hi = load_packing(args.packing)
    x, r, rho, lo, hi = replicate(x, r, rho, lo, hi, args.particles)
    box = Box(tuple(lo), tuple(hi), (True, True, True))
    domain = make_domain(box, verbose=False)
    t = time.perf_counter()
    sim = build(x, r, rho, lo, hi, domain=domain)
    setup_s = domain.max(time.perf_counter() - t)
    n = len(r)
    del x, r, rho
    sim.run(2)
    folder = args.dir or (tempfile.mkdtemp(prefix="vcc_ckmem_") if domain.rank == 0 else None)
    folder = domain.allgather(folder)[0]
    path = os.path.join(folder, "ck.h5")
    checksum = sim.checksum()
    _, write_mb, write_s = phase(domain, lambda: write_checkpoint(sim, path))
    size_mb = os.path.getsize(path) / MB
    del sim
    gc.collect()
    settings = RunSettings(dt=BENCH_DT, rotation="resisted", skin=BENCH_SKIN, max_initial_overlap=0.2)
    sim2, restart_mb, restart_s = phase(domain, lambda: restart(path, bench_model(), settings, box=box,
                                                               domain=make_domain(box, verbose=False),
                                                               verbose=False, failure_path=None, strict=True))
    same = sim2.checksum() == checksum
    result = {"ranks": domain.size, "particles": n, "file_mb": round(size_mb, 1), "setup_s": round(setup_s, 1),
              "write_rise_mb": write_mb, "write_s": round(write_s, 2),
              "restart_rise_mb": restart_mb, "restart_s": round(restart_s, 2), "restart_same_checksum": same,
              "vcc": os.path.dirname(sys.modules["vcc"].__file__)}
    if domain.rank == 0:
        text = json.dumps(result)
        print(text, flush=True)
        if args.out:
            Path(args.out).write_text(text + "\n")
        if not args.dir:
            os.remove(path)
            os.rmdir(folder)
    return 0


if __name__ == "__main__":
    sys.exit(run_guarded(main))
