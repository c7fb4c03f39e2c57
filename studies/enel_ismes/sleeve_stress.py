"""Why is fs high? The normal stress on the friction sleeve, from the grains that touch it.

    python studies/enel_ismes/sleeve_stress.py RESULTS.h5 [--kn 3e6] [--sector-deg 90] [--diameter 0.0356]

For each particle snapshot in the results file (``particles/<label>``) the grains whose sphere reaches into
the standard sleeve (133.5 mm of a 35.6 mm cone, scaled with its diameter; directly above the 60 deg tip) are
found from their centres and radii: overlap delta = R_cone + r - rho (rho: the centre's distance from the
axis), normal force kn delta (the job's linear cone contact, [cone] kn), sigma_n = sum / the sleeve area of
the modelled sector. Against the recorded fs at that depth (mean of +-20 output rows): fs / sigma_n is the
mobilised friction (the sleeve's friction coefficient is its upper bound). An independent reading of the
state, not the engine's wall-force sums.
"""
from __future__ import annotations

import argparse
import math

import h5py
import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results")
    ap.add_argument("--kn", type=float, default=3.0e6, help="cone contact normal stiffness [N/m]")
    ap.add_argument("--sector-deg", type=float, default=90.0)
    ap.add_argument("--diameter", type=float, default=0.0356, help="cone diameter [m]")
    ap.add_argument("--sigma-h", type=float, default=54e3, help="consolidation sigma_h [Pa] (for the ratio)")
    a = ap.parse_args(argv)
    R = 0.5 * a.diameter
    tip_h = R / math.tan(math.radians(30.0))
    L = 0.1335 * a.diameter / 0.0356
    frac = a.sector_deg / 360.0
    with h5py.File(a.results) as f:
        s = f["penetration/series"]
        depth, apex, fs = s["depth"][()], s["apex_z"][()], s["sleeve_friction"][()]
        labels = [k for k in f["particles"] if k != "consolidated"]
        print("snapshot        depth [m]  grains  max overlap [mm]  sigma_n [kPa]  sigma_n/sigma_h  fs [kPa]  "
              "fs/sigma_n")
        for lab in labels:
            x, r = f[f"particles/{lab}/x"][()], f[f"particles/{lab}/radius"][()]
            i = len(depth) - 1 if lab == "end" else int(np.argmin(np.abs(depth - float(lab.split("_")[1][:-1]))))
            z0 = apex[i] + tip_h
            rho = np.hypot(x[:, 0], x[:, 1])
            delta = R + r - rho
            on = (delta > 0) & (x[:, 2] > z0) & (x[:, 2] < z0 + L)
            sigma_n = a.kn * float(delta[on].sum()) / (2 * math.pi * R * L * frac)
            fsi = float(np.nanmean(fs[max(0, i - 20):i + 21]))
            print(f"{lab:15s} {depth[i]:9.3f}  {int(on.sum()):6d}  {1e3 * float(delta[on].max(initial=0)):16.2f}  "
                  f"{sigma_n / 1e3:13.0f}  {sigma_n / a.sigma_h:15.1f}  {fsi / 1e3:8.0f}  {fsi / sigma_n:10.3f}")


if __name__ == "__main__":
    main()
