"""Porosity along the cone's path by depth: random points in r < R_IN (zone 0) tested against the spheres.

    python studies/sector_periodic/depth_profile.py CONSOLIDATED.h5 [--periodic] [--out CSV]

The same independent measure as studies/sector_check/plane_layer.py (a point is solid when it lies inside one
of its 24 nearest spheres); ``--periodic``: the 90 deg sector's grains are unfolded into their four turned
copies first. Depth is measured from the top grain. Prints and writes (depth, porosity, sem, points).
"""
import argparse
import csv
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "sector_check"))
import plane_layer as P  # noqa: E402

R_IN = 0.1   # [m] zone 0 of the full-size ENEL-ISMES jobs


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--periodic", action="store_true")
    ap.add_argument("--points", type=int, default=1_500_000)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    x, r, _ = P.load(a.checkpoint)
    sector = 0.5 * math.pi if a.periodic else 2 * math.pi
    if a.periodic:
        x, r = P.unfold(x, r)
    top = x[:, 2].max()
    p = P.sample(np.random.default_rng(5), a.points, R_IN, sector, 0.05, top - 0.05)
    occ = P.solid(p, x, r)
    rows = P.binned(top - p[:, 2], occ, np.arange(0.05, top - 0.05 + 1e-9, 0.1))
    for c, n, e, cnt in rows:
        print(f"depth {c:.2f} m: n {n:.4f} +- {e:.4f} ({cnt} points)")
    if a.out:
        with open(a.out, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["depth_m", "porosity", "sem", "points"])
            w.writerows(rows)


if __name__ == "__main__":
    main()
