"""A periodic cell under the strain-rate servo (vcc.element.periodic.CellServo) on however many ranks it is launched:
a jittered lattice of 216 overlapping grains (friction 0.5, free rotation, local damping 0.7) squeezed along z at
a fixed rate while x and y are servoed to 100 kPa, fast enough that grains cross the faces and the neighbour
list is rebuilt. Prints one JSON line on rank 0: the stress, the lengths and a digest of the grains by global id
(tests/element/test_periodic.py compares 1 and 2 ranks bit for bit)."""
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


if __name__ == "__main__":
    run_guarded(main, int(sys.argv[1]))
