"""Run a dense, sheared packing for N steps and print its state checksum (launched by tests/domain/test_mpi.py).

A slab of the benchmark packing, periodic in x and y, between two frictional plane walls that shear it
(+-x) and squeeze it slightly (z), with rolling resistance: every piece of the parallel machinery is used
(periodic ghosts, halo exchange, migration with contact and wall history, rebalancing, wall-force sums).

    mpiexec -n P python tests/helpers/mpi_oracle.py --steps 10000 --out result.json
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

import vcc
from domain import Box, make_domain, run_guarded
from vcc.tools.bench import bench_model, load_packing

from harness import PACK20K  # noqa: E402


def two_zone(x, r, rho, lo, hi, z0, z1, coarse_radius: float, coarse_from: float = 0.45):
    """Replace the grains beyond coarse_from x the box length in x by a lattice of coarse grains (radius
    coarse_radius +-10 % [m], 0.5 mm apart): a fine and a coarse zone side by side, contacts across both
    interfaces (the box is periodic in x)."""
    rng = np.random.default_rng(11)
    xc0 = lo[0] + coarse_from * (hi[0] - lo[0])
    a = 2.2 * coarse_radius + 5e-4
    gx = np.arange(xc0 + 0.5 * a, hi[0] - 0.5 * a + 1e-12, a)
    gy = np.arange(lo[1] + 0.5 * a, hi[1] - 0.5 * a + 1e-12, a)
    gz = np.arange(z0 + 0.5 * a, max(z1 - 0.5 * a, z0 + 0.5 * a) + 1e-12, a)
    xc = np.array([(i, j, k) for k in gz for j in gy for i in gx], float)
    rc = coarse_radius * (0.9 + 0.2 * rng.random(len(xc)))
    keep = x[:, 0] < xc0
    for c, rr in zip(xc, rc):
        keep &= np.linalg.norm(x - c, axis=1) > r + rr
    gid = np.concatenate([np.flatnonzero(keep) + 1, len(r) + 1 + np.arange(len(rc))])
    return (np.vstack([x[keep], xc]), np.concatenate([r[keep], rc]),
            np.concatenate([rho[keep], np.full(len(rc), rho[0])]), gid)


def build(packing: Path, slab: float = 0.25, wall_speed: float = 0.1, coarse_radius: float = 0.0):
    x, r, rho, lo, hi = load_packing(str(packing))
    z0 = lo[2] + 0.3 * (hi[2] - lo[2])
    z1 = z0 + slab * (hi[2] - lo[2])
    keep = (x[:, 2] > z0) & (x[:, 2] < z1)
    x, r, rho = x[keep], r[keep], rho[keep]
    gid = np.flatnonzero(keep) + 1
    if coarse_radius > 0:
        x, r, rho, gid = two_zone(x, r, rho, lo, hi, z0, z1, coarse_radius)
    bottom = float((x[:, 2] - r).min())
    top = float((x[:, 2] + r).max())
    rng = np.random.default_rng(7)
    v = 0.01 * (rng.random((len(r), 3)) - 0.5)
    # a linear shear profile to start from, so that particles cross rank boundaries from the first steps
    v[:, 0] += wall_speed * (2.0 * (x[:, 2] - bottom) / (top - bottom) - 1.0)
    parts = vcc.Particles(x=x, radius=r, density=rho, v=v, mu_r=0.1 + 0.2 * rng.random(len(r)),
                          gid=gid)
    walls = (vcc.PlaneWall(name="bottom", point=(0, 0, bottom), normal=(0, 0, 1), velocity=(-wall_speed, 0, 0.05)),
             vcc.PlaneWall(name="top", point=(0, 0, top), normal=(0, 0, -1), velocity=(wall_speed, 0, -0.05)))
    box = Box((lo[0], lo[1], bottom - 0.01), (hi[0], hi[1], top + 0.01), (True, True, False))
    settings = vcc.RunSettings(dt=2.5e-7, rotation="resisted", skin=1e-4, max_initial_overlap=0.2)
    return parts, walls, box, settings


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--packing", default=str(PACK20K))
    ap.add_argument("--slab", type=float, default=0.25)
    ap.add_argument("--out", default=None)
    ap.add_argument("--strict-halo", action="store_true", help="refuse subdomains thinner than their local halo")
    ap.add_argument("--coarse-radius", type=float, default=0.0, help="[m] > 0: a two-zone packing (two_zone)")
    ap.add_argument("--fail-on-rank", type=int, default=-1, help="raise on this rank after 20 steps (fault test)")
    args = ap.parse_args(argv)
    parts, walls, box, settings = build(Path(args.packing), args.slab, coarse_radius=args.coarse_radius)
    domain = make_domain(box, verbose=False, **({'strict_halo': True} if args.strict_halo else {}))
    sim = vcc.Simulation(parts, bench_model(), settings, walls=walls, box=box, domain=domain, verbose=False,
                         wall_contact=bench_model(), failure_path=None)
    forces = []
    for k in range(args.steps):
        sim.step()
        if k == 20 and sim.domain.rank == args.fail_on_rank:
            raise RuntimeError(f"deliberate failure on rank {sim.domain.rank}")
        if k % 1000 == 999:
            forces.append([w.reading.force.tolist() for w in sim.walls])
    result = {"ranks": sim.domain.size, "steps": sim.step_count, "particles": len(parts),
              "checksum": sim.checksum(), "rebuilds": sim.rebuilds, "wall_forces": forces,
              "kinetic_energy": sim.kinetic_energy(), "elastic_energy": sim.elastic_energy(),
              "contacts_per_particle": sim.contacts_per_particle(),
              "imbalance": getattr(sim.domain, "imbalance", 1.0),
              "thin_subdomains": getattr(sim.domain, "thin_subdomains", 0)}
    if sim.domain.rank == 0:
        text = json.dumps(result)
        if args.out:
            Path(args.out).write_text(text)
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(run_guarded(main))
