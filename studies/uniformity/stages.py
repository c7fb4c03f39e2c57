"""Where a chamber specimen's porosity gradient comes from: snapshots at every stage of its preparation.

    mpiexec -n 2 python studies/uniformity/stages.py JOB.toml OUT_DIR

Runs the job's generation and consolidation (vcc.chamber.prepare.run_consolidation, unchanged) and writes
OUT_DIR/snap_<k>_<label>.npz (gid-ordered centres x [m], radii [m], the lateral wall radius and the plates'
heights [m]) at each change of stage: radius expansion -> compression -> settling -> each densify friction
stage -> the consolidation proper, and at the end. studies/uniformity/profile.py measures them.
"""
import os
import sys

import numpy as np

from vcc.chamber.density import chamber_geometry
from vcc.chamber.job import load_job
from vcc.chamber.prepare import run_consolidation


class Snapshots:
    """A stand-in for vcc.chamber.checkpoints.JobCheckpoints: asked at every safe point, it writes a snapshot
    when the stage label changes (and no checkpoint at all)."""

    def __init__(self, out):
        self.out, self.last, self.written, self.label, self.k = out, 0, [], None, 0

    def snap(self, sim, label):
        x, r = sim.ordered("x"), sim.ordered("radius")
        if sim.domain.rank == 0:
            rw, z0, z1 = chamber_geometry(sim.walls)
            np.savez(os.path.join(self.out, f"snap_{self.k:02d}_{label}.npz"), x=x, radius=r, r_wall=rw, z0=z0,
                     z1=z1, step=sim.step_count)
            print(f"snapshot {self.k} {label} at step {sim.step_count}", flush=True)
        self.k += 1

    def maybe(self, sim, stage):
        rec = stage() if callable(stage) else stage
        if rec["stage"] == "generate":
            label = "gen_" + rec["state"]["phase"]
        else:
            st = rec["state"]
            label = st["phase"] if st["phase"] != "densify" else f"densify{st['densification']['stage']}"
        if label != self.label:
            self.snap(sim, f"before_{label}")
            self.label = label
        return None

    def write(self, sim, stage):
        return None


def main():
    job = load_job(sys.argv[1])
    out = sys.argv[2]
    os.makedirs(out, exist_ok=True)
    snaps = Snapshots(out)
    sim, _, _, report = run_consolidation(job, out, checkpoints=snaps)
    snaps.snap(sim, "consolidated")


if __name__ == "__main__":
    main()
