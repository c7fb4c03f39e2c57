"""Measure the per-pair, per-particle, per-ghost and per-message costs behind ``vcc check --ranks P``.

    python -m vcc.tools.costs                       # compute costs, one rank (the vcc bench physics on pack20k)
    mpiexec -n 2 python -m vcc.tools.costs --messages   # point-to-point latency, bandwidth, allreduce

Compute: the benchmark of ``vcc bench`` (vcc.tools.bench: 20,000 grains, periodic, 2,000 timed steps after
200 warm-up ones) with six plane walls outside the packing, so that the wall scan every step is timed too;
``Simulation.phase_seconds`` divided by what each phase loops over: the pair phase by candidate pair-steps,
integrate by particle-steps, walls by particle-wall-steps, neighbour builds by particle-rebuilds. Ghost
refresh: the pack and unpack kernels (domain.ghosts.pack_xvw / unpack_xvw) on 10^5 rows. The figures it
printed are stored in vcc.chamber.estimate.COSTS with the date and machine.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from domain import Box
from domain.ghosts import pack_xvw, unpack_xvw

from vcc.engine.particles import Particles
from vcc.engine.simulation import RunSettings, Simulation, warm_compile
from vcc.engine.walls import PlaneWall
from vcc.tools.bench import BENCH_DT, BENCH_SKIN, bench_model, load_packing

PACK = os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "bench", "pack20k.npz")


def measure_compute(packing: str = PACK, steps: int = 2000, warmup: int = 200) -> dict:
    warm_compile()
    x, r, rho, lo, hi = load_packing(packing)
    rng = np.random.default_rng(4321)
    v = 0.01 * (rng.random((len(r), 3)) - 0.5)
    parts = Particles(x=x, radius=r, density=rho, v=v, mu_r=0.1)
    settings = RunSettings(dt=BENCH_DT, rotation="resisted", skin=BENCH_SKIN, max_initial_overlap=0.2)
    box = Box(tuple(lo), tuple(hi), (True, True, True))
    far = 1.0   # [m] beyond the packing: scanned every step, never touched
    walls = [PlaneWall(name=f"w{k}", point=tuple(s * far * np.eye(3)[k % 3]), normal=tuple(-s * np.eye(3)[k % 3]))
             for k, s in zip(range(6), (1, 1, 1, -1, -1, -1))]
    sim = Simulation(parts, bench_model(), settings, box=box, walls=walls, verbose=False, failure_path=None)
    sim.run(warmup)
    for k in sim.phase_seconds:
        sim.phase_seconds[k] = 0.0
    r0 = sim.rebuilds
    pair_steps = 0
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        sim.step()
        pair_steps += sim.n_pairs
    # phase_seconds are wall times; on a shared machine the process runs only part of them: scale by the
    # CPU share of the timed loop (one thread, so CPU time is the time the core spent on it)
    share = (time.process_time() - cpu0) / (time.perf_counter() - wall0)
    n = sim.state.n_local
    ph = {k: v * share for k, v in sim.phase_seconds.items()}
    rebuilds = sim.rebuilds - r0
    rows = np.arange(100_000) % n
    buf = np.empty((len(rows), 9))
    s = sim.state
    pack_xvw(rows, s.x, s.v, s.w, buf)
    t = time.process_time()
    for _ in range(20):
        pack_xvw(rows, s.x, s.v, s.w, buf)
        unpack_xvw(0, buf[: n], s.x, s.v, s.w)
    ghost = (time.process_time() - t) / 20 / (len(rows) + min(n, len(rows)))
    return {"pair_s": ph["pairs"] / pair_steps, "particle_s": ph["integrate"] / (n * steps),
            "wall_scan_s": ph["walls"] / (n * steps * len(walls)),
            # no rebuild in the timed steps (a short run): no figure, rather than the build time of none
            "rebuild_particle_s": (ph["neighbor"] + ph["halo"]) / (n * rebuilds) if rebuilds else float("nan"),
            "ghost_refresh_s": ghost, "pairs_per_particle": pair_steps / steps / n,
            "steps_per_rebuild": steps / max(rebuilds, 1), "particles": n, "steps": steps, "cpu_share": share}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vcc.tools.costs", description=__doc__.split("\n\n")[0])
    ap.add_argument("--messages", action="store_true", help="message costs (under mpiexec -n 2)")
    args = ap.parse_args(argv)
    if args.messages:
        from domain.mpi import MPIDomain, measure_message_costs   # mpi4py only when asked for
        out = measure_message_costs()
        if MPIDomain(verbose=False).rank:
            return 0
    else:
        out = measure_compute()
    out.update(date=time.strftime("%Y-%m-%d"), machine=f"{platform.node()} {platform.processor() or platform.machine()}"
               f", {os.cpu_count()} cores")
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
