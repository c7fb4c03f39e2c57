"""Porosity by depth and zone of the snapshots studies/uniformity/stages.py wrote (vcc.chamber.density).

    python studies/uniformity/profile.py JOB.toml SNAP_DIR [--csv OUT.csv]
"""
import argparse
import csv
import glob
import os

import numpy as np

from vcc.chamber.density import depth_profile_of_arrays, porosity_of_arrays
from vcc.chamber.job import load_job
from vcc.chamber.prepare import specimen_spec


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("job")
    ap.add_argument("snaps")
    ap.add_argument("--csv", default=None)
    a = ap.parse_args(argv)
    spec = specimen_spec(load_job(a.job))
    rows = []
    for path in sorted(glob.glob(os.path.join(a.snaps, "snap_*.npz"))):
        d = np.load(path)
        label = os.path.basename(path)[5:-4]
        args = (d["x"], d["radius"], spec.zones, float(d["r_wall"]), float(d["z0"]), float(d["z1"]), spec.sector)
        whole = porosity_of_arrays(*args)
        prof = depth_profile_of_arrays(*args)
        print(f"{label:28s} step {int(d['step']):8d}  n {whole.overall:.4f} zones "
              + " ".join(f"{v:.4f}" for v in whole.zones))
        for k in range(len(spec.zones.zones)):
            print(f"    zone {k} by depth: " + " ".join(f"{z[k]:.3f}" for z in prof.zones)
                  + f"   range {prof.range(k):.3f}")
        print("    all   by depth: " + " ".join(f"{v:.3f}" for v in prof.overall)
              + f"   grains/layer zone 0: {prof.grains[0][0]}")
        for i, dep in enumerate(prof.depth):
            rows.append([label, int(d["step"]), dep, prof.overall[i], *prof.zones[i]])
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["snapshot", "step", "depth_m", "porosity"] + [f"zone{k}" for k in range(len(spec.zones.zones))])
            w.writerows(rows)


if __name__ == "__main__":
    main()
