"""A periodic cell under the strain-rate servo (vcc.element.periodic.CellServo) on however many ranks it is launched:
a jittered lattice of 216 overlapping grains (friction 0.5, free rotation, local damping 0.7) squeezed along z at
a fixed rate while x and y are servoed to 100 kPa, fast enough that grains cross the faces and the neighbour
list is rebuilt. Prints one JSON line on rank 0: the stress, the lengths and a digest of the grains by global id
(tests/element/test_periodic.py compares 1 and 2 ranks bit for bit). ``periodic_cell.py triaxial N``: the whole
periodic-cell triaxial test of N grains instead (its records' digest)."""
import hashlib
import json
import sys

import numpy as np

from domain import Box, make_domain, run_guarded
from vcc.element.periodic import CellServo, cell_stress
from vcc.engine.contact import ContactModel, LinearSpring
from vcc.engine.particles import Particles
from vcc.engine.simulation import RunSettings, Simulation


def main(steps: int):
    rng = np.random.default_rng(11)
    a, n_side = 1.0e-3, 6
    g = np.stack(np.meshgrid(*[np.arange(n_side)] * 3, indexing="ij"), -1).reshape(-1, 3)
    x = (g + 0.5) * a + rng.uniform(-0.01, 0.01, (len(g), 3)) * a
    r = rng.uniform(0.49, 0.51, len(g)) * a
    box = Box((0.0,) * 3, (n_side * a,) * 3, (True, True, True))
    dom = make_domain()
    dom.set_box(box)
    model = ContactModel(LinearSpring(E_mod=4e8, k_ratio=2.0), friction=0.5)
    sim = Simulation(Particles(x=x, radius=r, density=2500.0), model,
                     RunSettings(dt=1e-7, local_damping=0.7, skin=0.1e-3, max_initial_overlap=0.2), box=box,
                     domain=dom, verbose=False, failure_path=None)
    servo = CellServo(sim, {0: 1e5, 1: 1e5}, 0.3, 200.0, 2 * r.mean(), 0.5 * np.pi * 0.5e-3 * 4e8, trim=2e-3,
                      fixed=(0.0, 0.0, -150.0))
    for _ in range(steps):
        servo.update()
        sim.step()
    sig = cell_stress(sim)
    parts = [sim.ordered(k) for k in ("gid", "x", "v", "w")]
    if dom.rank == 0:
        h = hashlib.sha256()
        for p in parts:
            h.update(np.ascontiguousarray(p).tobytes())
        print(json.dumps({"sigma": sig.ravel().tolist(), "digest": h.hexdigest()[:16], "rebuilds": sim.rebuilds,
                          "length": sim.box.length.tolist(), "rate": servo.rate.tolist(), "ranks": dom.size}),
              flush=True)


def triaxial(n_particles: int):
    """The whole periodic-cell triaxial test (preparation, hold, shearing) of a small sample: its records' digest."""
    from vcc.element.spec import TriaxialSpec
    from vcc.element.triaxial import run_triaxial

    spec = TriaxialSpec(n_particles=n_particles, inertial_number=1e-3, axial_strain_max=0.005, n_records=5,
                        hold_steps=200, boundary="periodic")
    dom = make_domain()
    r = run_triaxial(spec, domain=dom)
    h = hashlib.sha256()
    for name in ("axial_strain", "volumetric_strain", "sigma1", "sigma3", "rotation_mean"):
        h.update(np.ascontiguousarray(getattr(r, name)).tobytes())
    h.update(np.ascontiguousarray(r.x_end).tobytes())
    if dom.rank == 0:
        print(json.dumps({"digest": h.hexdigest()[:16], "q_over_p": r.stress_ratio.tolist(),
                          "prep_steps": r.prep_steps, "ranks": dom.size}), flush=True)


if __name__ == "__main__":
    if sys.argv[1] == "triaxial":
        run_guarded(triaxial, int(sys.argv[2]))
    else:
        run_guarded(main, int(sys.argv[1]))
