"""Where is a 90 deg sector looser than the 360 deg chamber? Porosity maps of consolidated specimens.

    python -m pip install -e ".[studies]"      # scipy, for its kd-tree (not a dependency of vcc itself)
    python studies/sector_check/plane_layer.py SECTOR_CONSOLIDATED.h5 FULL_CONSOLIDATED.h5 --out DIR

An independent measure (not vcc.chamber.density's exact slicing): uniformly random points in a window
away from the plates (z in [0.15 H, 0.85 H]) are tested for lying inside any sphere (a point is solid when
|p - x_i| < r_i for one of its 24 nearest centres, scipy's cKDTree; the zones' radii differ by < 4x, so 24
neighbours always include the containing sphere). Porosity = empty points / points, binned

- by radius r from the axis (both specimens), and
- in the sector, by the distance s to the nearer symmetry plane (x = 0 or y = 0), per zone (``--periodic``:
  the sector's faces are periodic, and its turned images are tested too),

with the binomial standard error of each bin. Writes DIR/plane_layer.csv and DIR/plane_layer.png.
"""
from __future__ import annotations

import argparse
import csv
import math
import os

import h5py
import numpy as np
from scipy.spatial import cKDTree

from domain.rotation import turned_positions


def load(path):
    with h5py.File(path) as f:
        return f["particles/x"][()], f["particles/radius"][()], f["particles/zone"][()]


def unfold(x, r, order=4):
    """A periodic wedge's grains (x [m], r [m]) with their turned copies: the full cylinder they stand for."""
    return np.concatenate([turned_positions(x, k, order) for k in range(order)]), np.tile(r, order)


def solid(points, x, r, k=24):
    tree = cKDTree(x)
    d, j = tree.query(points, k=k)
    return np.any(d < r[j], axis=1)


def sample(rng, n, r_max, sector, z0, z1):
    """n uniform points in r < r_max, z0 < z < z1, angle in [0, sector)."""
    rc = r_max * np.sqrt(rng.uniform(0, 1, n))
    th = rng.uniform(0, sector, n)
    return np.column_stack([rc * np.cos(th), rc * np.sin(th), rng.uniform(z0, z1, n)])


def binned(values, occupied, edges):
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        m = (values >= a) & (values < b)
        n = int(m.sum())
        if n == 0:
            out.append((0.5 * (a + b), float("nan"), float("nan"), 0))
            continue
        p = 1.0 - float(occupied[m].mean())
        out.append((0.5 * (a + b), p, math.sqrt(p * (1 - p) / n), n))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sector")
    ap.add_argument("full")
    ap.add_argument("--out", default=".")
    ap.add_argument("--points", type=int, default=3_000_000)
    ap.add_argument("--r-max", type=float, default=0.3, help="radius of the window [m] (default 0.3)")
    ap.add_argument("--zones", type=float, nargs="+", default=[0.1, 0.3], help="zone outer radii [m]")
    ap.add_argument("--periodic", action="store_true", help="the sector's faces are rotationally periodic "
                    "(chamber.sector_boundary = 'periodic'): its grains are unfolded into the four turned "
                    "copies first, so that a point near a face or the axis is tested against the images too")
    a = ap.parse_args(argv)
    rng = np.random.default_rng(7)
    rows = []
    curves = {}
    for label, path, sector in (("sector", a.sector, 0.5 * math.pi), ("full", a.full, 2 * math.pi)):
        x, r, _ = load(path)
        if label == "sector" and a.periodic:
            x, r = unfold(x, r)
        h0, h1 = x[:, 2].min(), x[:, 2].max()
        z0, z1 = h0 + 0.15 * (h1 - h0), h0 + 0.85 * (h1 - h0)
        p = sample(rng, a.points, a.r_max, sector, z0, z1)
        occ = solid(p, x, r)
        rc = np.hypot(p[:, 0], p[:, 1])
        edges = np.linspace(0.0, a.r_max, 31)
        curves[(label, "r")] = binned(rc, occ, edges)
        for c, n, e, cnt in curves[(label, "r")]:
            rows.append({"specimen": label, "by": "r", "zone": "", "bin_centre_m": c, "porosity": n, "sem": e,
                         "points": cnt})
        inner = [0.0] + list(a.zones[:-1])
        for k, (ri, ro) in enumerate(zip(inner, a.zones)):
            m = (rc >= ri) & (rc < ro)
            whole = 1.0 - float(occ[m].mean())
            rows.append({"specimen": label, "by": "zone", "zone": k, "bin_centre_m": 0.5 * (ri + ro),
                         "porosity": whole, "sem": math.sqrt(whole * (1 - whole) / m.sum()), "points": int(m.sum())})
            if label == "sector":
                s = np.minimum(p[:, 0], p[:, 1])
                se = np.linspace(0.0, 0.08, 17)
                curves[(label, f"s{k}")] = binned(s[m], occ[m], se)
                for c, n, e, cnt in curves[(label, f"s{k}")]:
                    rows.append({"specimen": label, "by": "plane_distance", "zone": k, "bin_centre_m": c,
                                 "porosity": n, "sem": e, "points": cnt})
                for cut in (0.01, 0.02, 0.03, 0.04):
                    mm = m & (s >= cut)
                    v = 1.0 - float(occ[mm].mean())
                    rows.append({"specimen": label, "by": f"zone_beyond_{cut:g}m_of_planes", "zone": k,
                                 "bin_centre_m": 0.5 * (ri + ro), "porosity": v,
                                 "sem": math.sqrt(v * (1 - v) / mm.sum()), "points": int(mm.sum())})
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, "plane_layer.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    for label in ("full", "sector"):
        c = np.array(curves[(label, "r")])
        ax[0].errorbar(c[:, 0] * 1e3, c[:, 1], c[:, 2], label=f"{label} ({'360' if label == 'full' else '90'} deg)",
                       marker="o", ms=3)
    for z in a.zones[:-1]:
        ax[0].axvline(z * 1e3, color="0.6", ls=":")
    ax[0].axhline(0.375, color="k", lw=0.8, ls="--", label="target 0.375")
    ax[0].set(xlabel="distance from the cone axis r [mm]", ylabel="porosity", title="by radius")
    ax[0].legend()
    for key in [k for k in curves if k[0] == "sector" and k[1].startswith("s")]:
        c = np.array(curves[key])
        ax[1].errorbar(c[:, 0] * 1e3, c[:, 1], c[:, 2], marker="o", ms=3, label=f"zone {key[1][1:]}")
    ax[1].axhline(0.375, color="k", lw=0.8, ls="--")
    ax[1].set(xlabel="distance from the nearer symmetry plane [mm]", ylabel="porosity",
              title="90 deg sector, by distance from the planes")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "plane_layer.png"), dpi=120)
    for r_ in rows:
        if r_["by"] != "r" and r_["by"] != "plane_distance":
            print(r_["specimen"], r_["by"], r_["zone"], f"{r_['porosity']:.4f} +- {r_['sem']:.4f}")


if __name__ == "__main__":
    main()
