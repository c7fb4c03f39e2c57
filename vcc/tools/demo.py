"""``vcc run``: a small job to watch - polydisperse spheres poured by gravity into a box and settled.

About 2,000 spheres of radius 0.8-1.2 mm (uniform), density 2650 kg/m^3, start on a loose jittered lattice
above the floor of a square box of plane walls (frictionless side walls, a frictional floor, open top), are
poured - free fall under gravity, contact dashpots only - and then settled with PFC local damping 0.7 until
the packing is at rest (kinetic energy and floor force checked every 0.01 s of simulated time). Springs are linear and soft
(k_n = 2e3 N/m, k_s = k_n/2) so the job takes seconds: the overlap under the packing's own weight stays
below 0.1 % of a radius. dt = 0.2 x the critical time step.

At rest the floor carries the whole weight (the side walls are frictionless), so floor force / weight -> 1
is the check printed at the end, with the coordination number and the run time. Writes the final state
(``out/demo_state.h5``, vcc.engine.failure.write_state) and a picture of the packing coloured by height
(``out/demo.png``).
"""
from __future__ import annotations

import math
import os
import time

import numpy as np

from domain import Box

from vcc.engine.contact import ContactModel, LinearSpring, ViscousDamping
from vcc.engine.failure import write_state
from vcc.engine.particles import Particles
from vcc.engine.simulation import RunSettings, Simulation
from vcc.engine.timestep import stable_time_step
from vcc.engine.walls import PlaneWall

R_MIN, R_MAX = 0.8e-3, 1.2e-3   # [m]
DENSITY = 2650.0                # [kg/m^3]
KN = 2.0e3                      # [N/m]
G = 9.81                        # [m/s^2]
SPACING = 2.6e-3                # lattice spacing of the initial cloud [m] (> 2 R_MAX)
SETTLE_KE = 5.0e-5              # at rest: kinetic energy / (weight x mean diameter) below this [-]
SETTLE_FLOOR = 0.01             # ... and |floor force / weight - 1| below this [-]
SETTLE_MAX_TIME = 0.4           # longest settling stage [s] (simulated)
PRINT_EVERY = 0.01              # progress line every this much simulated time [s]


def _domain_for(box: Box):
    """The MPI domain when started under mpiexec with several ranks, else None (serial)."""
    try:
        from mpi4py import MPI
        if MPI.COMM_WORLD.size == 1:
            return None
    except ImportError:
        return None
    try:
        from domain import make_domain
    except ImportError:
        return None
    return make_domain(box)


def initial_cloud(n: int, seed: int = 1):
    """n non-touching spheres on a jittered square lattice above z = 0; returns x [m], r [m], box width [m]."""
    rng = np.random.default_rng(seed)
    m = int(min(12, max(4, round(math.sqrt(n / 14.0)))))          # lattice columns per side
    layers = int(math.ceil(n / m**2))
    i, j, k = np.meshgrid(np.arange(m), np.arange(m), np.arange(layers), indexing="ij")
    cells = np.stack([i.ravel(), j.ravel(), k.ravel()], 1)
    cells = cells[np.lexsort((cells[:, 1], cells[:, 0], cells[:, 2]))][:n]   # fill bottom layers first
    jitter = 0.5 * (SPACING - 2 * R_MAX)
    x = (cells + 0.5) * SPACING + rng.uniform(-jitter, jitter, (n, 3))
    r = rng.uniform(R_MIN, R_MAX, n)
    return x, r, m * SPACING


def main(particles: int = 2000, out: str = "out", seed: int = 1, verbose: bool = True) -> dict:
    """Run the demo; returns its summary (floor force / weight, coordination, run time, paths)."""
    t_start = time.perf_counter()
    os.makedirs(out, exist_ok=True)
    x, r, width = initial_cloud(particles, seed)
    height = float(x[:, 2].max() + R_MAX)
    contact = ContactModel(LinearSpring(kn=KN, ks=0.5 * KN), friction=0.5,
                           damping=ViscousDamping.from_restitution(0.5))
    dt = stable_time_step(0.2, {"grain and floor contact": contact}, r, DENSITY, rotates=True).dt
    # pour: undamped free fall (contact dashpots only); settle: PFC local damping 0.7
    pour = RunSettings(dt=dt, gravity=(0.0, 0.0, -G), rotation="free", local_damping=0.0)
    settle = RunSettings(dt=dt, gravity=(0.0, 0.0, -G), rotation="free", local_damping=0.7)
    floor = PlaneWall(name="floor", point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0))
    sides = [PlaneWall(name=name, point=p, normal=nrm, friction=0.0) for name, p, nrm in (
        ("x-", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)), ("x+", (width, 0.0, 0.0), (-1.0, 0.0, 0.0)),
        ("y-", (0.0, 0.0, 0.0), (0.0, 1.0, 0.0)), ("y+", (0.0, width, 0.0), (0.0, -1.0, 0.0)))]
    box = Box((0.0, 0.0, 0.0), (width, width, 1.5 * height), (False, False, False))
    sim = Simulation(Particles(x=x, radius=r, density=DENSITY), contact, pour, walls=[floor] + sides,
                     box=box, domain=_domain_for(box), verbose=verbose,
                     failure_path=os.path.join(out, "demo_failure.h5"))
    talk = verbose and sim.domain.rank == 0
    weight = float((4.0 / 3.0 * math.pi * r**3 * DENSITY).sum()) * G      # [N]
    d_mean = 2.0 * float(r.mean())
    # pour until the top of the cloud has fallen to the floor (free fall, with a margin)
    pour_steps = int(math.ceil(1.4 * math.sqrt(2.0 * height / G) / sim.dt))
    settle_max = int(math.ceil(SETTLE_MAX_TIME / sim.dt))
    chunk = max(100, int(round(PRINT_EVERY / sim.dt)))
    done = 0
    t_run = time.perf_counter()

    def state_line(stage):
        ke = sim.kinetic_energy()
        ratio = -floor.reading.force[2] / weight if floor.reading is not None else 0.0
        elapsed = time.perf_counter() - t_run
        left = (pour_steps + settle_max - done) * elapsed / max(done, 1)
        if talk:
            print(f"[{stage:6s}] step {done:7d}  t = {sim.time:.3f} s  KE = {ke:.3e} J  "
                  f"floor/weight = {ratio:6.3f}  ETA <= {left:5.1f} s", flush=True)
        return ke, ratio

    if talk:
        print(f"demo: {particles} spheres, r = {R_MIN * 1e3:.1f}-{R_MAX * 1e3:.1f} mm, box {width * 1e3:.1f} mm "
              f"square, dt = {sim.dt:.3g} s; pour {pour_steps} steps, settle <= {settle_max} steps", flush=True)
    while done < pour_steps:
        n = min(chunk, pour_steps - done)
        sim.run(n)
        done += n
        state_line("pour")
    sim.settings = settle                                    # same dt and skin: only the damping changes
    settled = False
    settle_done = 0
    while settle_done < settle_max:
        n = min(chunk, settle_max - settle_done)
        sim.run(n)
        done += n
        settle_done += n
        ke, ratio = state_line("settle")
        if ke < SETTLE_KE * weight * d_mean and abs(ratio - 1.0) < SETTLE_FLOOR:
            settled = True
            break

    ratio = -floor.reading.force[2] / weight
    coord = sim.contacts_per_particle()
    state_path = write_state(os.path.join(out, "demo_state.h5"), sim, reason="demo: settled packing")
    xs, rs = sim.ordered("x"), sim.ordered("radius")
    png = None
    if sim.domain.rank == 0 and xs is not None:
        png = plot_packing(xs, rs, width, os.path.join(out, "demo.png"))
    seconds = time.perf_counter() - t_start
    summary = {"particles": particles, "steps": sim.step_count, "time_s": sim.time, "settled": settled,
               "floor_force_N": float(-floor.reading.force[2]), "weight_N": weight, "floor_over_weight": ratio,
               "coordination": coord, "run_seconds": seconds, "state": state_path, "picture": png}
    if talk:
        print(f"floor force {summary['floor_force_N']:.5g} N vs weight {weight:.5g} N: ratio {ratio:.4f}"
              f" ({'at rest' if settled else 'NOT yet at rest'})")
        print(f"coordination number {coord:.3f} (particle-particle contacts per particle)")
        print(f"run time {seconds:.1f} s for {sim.step_count} steps")
        if sim.domain.size > 1:
            print(f"wrote {os.path.join(out, 'demo_state.rank*.h5')} (one file per rank)")
        else:
            print(f"wrote {state_path}")
        if png:
            print(f"wrote {png}")
    return summary


def plot_packing(x: np.ndarray, r: np.ndarray, width: float, path: str) -> str:
    """3-D scatter of the packing and a side view, coloured by height [mm]."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    z = x[:, 2] * 1e3
    fig = plt.figure(figsize=(11, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    sc = ax.scatter(x[:, 0] * 1e3, x[:, 1] * 1e3, z, c=z, s=(r / r.max()) ** 2 * 30, cmap="viridis",
                    depthshade=True)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.set_box_aspect((1, 1, max(0.3, float(z.max()) / (width * 1e3))))
    ax.set_title(f"{len(r)} spheres settled in a box")
    ax2 = fig.add_subplot(1, 2, 2)
    order = np.argsort(x[:, 1])[::-1]   # far particles first, near ones on top
    ax2.scatter(x[order, 0] * 1e3, z[order], c=z[order], s=(r[order] / r.max()) ** 2 * 60, cmap="viridis",
                edgecolors="k", linewidths=0.2)
    ax2.set_aspect("equal")
    ax2.set_xlim(0, width * 1e3)
    ax2.set_ylim(0, float(z.max()) + 2)
    ax2.set_xlabel("x [mm]")
    ax2.set_ylabel("z [mm]")
    ax2.set_title("side view")
    fig.colorbar(sc, ax=[ax, ax2], label="height z [mm]", shrink=0.8)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
