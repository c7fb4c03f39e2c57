"""A rotationally periodic wedge of grains and the full cylinder it stands for (tests/domain/test_rotation.py).

Grains thrown into a cylinder between two plates, with gravity and random velocities and spins, fill the
wedge of 2 pi / order about the z axis; the full cylinder holds the order copies of them turned by each step
(copy c of grain i has id i + c n). Run either (``--full``), serially or under mpiexec, and write every grain's
state by id (.npz): the wedge's grain i, turned k times on re-entering, stands for copy k of the full run.
Optionally checkpoint at a step and finish from the checkpoint (``--restart-at``).

    python wedge_oracle.py --order 4 --steps 20000 --out wedge.npz
"""
import argparse
import math
import sys

import numpy as np

from domain import make_domain, run_guarded
from domain.rotation import turned_positions
from vcc.engine.particles import Particles
from vcc.engine.simulation import RunSettings, Simulation
from vcc.engine.walls import CylinderWall, PlaneWall
from vcc.tools.bench import bench_model

RADIUS, HEIGHT, GRAIN = 0.012, 0.02, 0.0015      # [m]


def wedge_grains(n: int, order: int, seed: int = 3):
    """n grain centres [m] in the wedge, a grain radius off both faces (no grain touches an image at start)."""
    rng = np.random.default_rng(seed)
    pts = []
    r = GRAIN
    while len(pts) < n:
        rho = math.sqrt(rng.uniform(0, (RADIUS - r) ** 2))
        th = rng.uniform(0, 2 * math.pi / order)
        p = np.array([rho * math.cos(th), rho * math.sin(th), rng.uniform(r, HEIGHT - r)])
        if p[1] < r or (order == 4 and p[0] < r):
            continue
        if all(np.linalg.norm(p - q) > 2.05 * r for q in pts):
            pts.append(p)
    return np.array(pts)


def walls():
    return [PlaneWall(name="bottom", point=(0, 0, 0), normal=(0, 0, 1)),
            PlaneWall(name="top", point=(0, 0, HEIGHT), normal=(0, 0, -1)),
            CylinderWall(name="ring0", point=(0, 0, 0), axis=(0, 0, 1), radius=RADIUS, span=(-np.inf, np.inf))]


def particles(n: int, order: int, full: bool) -> Particles:
    x = wedge_grains(n, order)
    rng = np.random.default_rng(5)
    v = rng.normal(0, 0.5, (n, 3))
    w = rng.normal(0, 5, (n, 3))
    rad = GRAIN * rng.uniform(0.8, 1.0, n)
    gid = np.arange(1, n + 1)
    if not full:
        return Particles(x=x, radius=rad, density=2650.0, v=v, w=w, gid=gid, mu_r=0.1)
    cat = lambda a: np.concatenate([turned_positions(a, k, order) for k in range(order)])  # noqa: E731
    return Particles(x=cat(x), radius=np.tile(rad, order), density=2650.0, v=cat(v), w=cat(w),
                     gid=np.concatenate([gid + k * n for k in range(order)]), mu_r=0.1)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--order", type=int, default=4)
    ap.add_argument("--grains", type=int, default=35)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--full", action="store_true")
    ap.add_argument("--restart-at", type=int, default=0)
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    settings = RunSettings(dt=2e-6, gravity=(0.0, 0.0, -200.0), rotation="resisted")
    domain = make_domain(None)
    kw = dict(walls=walls(), domain=domain, verbose=False, failure_path=None,
              rotational_order=1 if a.full else a.order)
    parts = particles(a.grains, a.order, a.full)
    sim = Simulation(parts, bench_model(), settings, **kw)
    if a.restart_at:
        from vcc.io.checkpoint import restart, write_checkpoint
        sim.run(a.restart_at)
        ck = a.out + ".ck.h5"
        write_checkpoint(sim, ck)
        sim = restart(ck, bench_model(), walls=walls(), domain=domain, verbose=False, failure_path=None)
        sim.run(a.steps - a.restart_at)
    else:
        sim.run(a.steps)
    out = {name: sim.ordered(name) for name in ("gid", "x", "v", "w", "turns")}
    crossing = int(domain.sum_int(np.array([sim.n_contacts], np.int64))[0])
    if domain.rank == 0:
        start = parts.x[np.argsort(parts.gid)]
        moved = float(np.linalg.norm(out["x"] - start, axis=1).max()) if a.full else float(np.abs(
            np.hypot(out["x"][:, 0], out["x"][:, 1]) - np.hypot(start[:, 0], start[:, 1])).max())
        np.savez(a.out, contacts=crossing, moved=moved, rebuilds=sim.rebuilds, ghosts=sim.state.n_ghost, **out)


if __name__ == "__main__":
    run_guarded(main, sys.argv[1:])
