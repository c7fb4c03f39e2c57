"""Issue #18 item 2: where the high strength comes from. One suspect at a time on the stress-controlled periodic
cell, each against the same baseline: 600 grains (uniform d 0.8-1.2 mm, mu 0.5, E_mod 4e8 Pa, k_ratio 2, local
damping 0.7), p0 = 100 kPa, Hostun-variable rolling resistance (mu_r = 0.1963 psi^-8.982, per contact the smaller
of the two, |M| <= mu_r Rbar F_n with 1/Rbar = 1/R1 + 1/R2 as PFC rrlinear), target I 1e-3, to eps_a = 0.06
(box_vs_cell.py's periodic row: peak q/p 2.05).

    PYTHONPATH=. nice python studies/element_box/strength_causes.py [out.csv] [case ...]

Cases (the one change against the baseline):
  baseline      the baseline again (the reference of every row, same machine and day)
  kr_0.1        rolling stiffness k_r = 0.1 k_s Rbar^2 (instead of 1)
  kr_10         rolling stiffness k_r = 10 k_s Rbar^2
  rate_slow     target I 3e-4 instead of 1e-3, to eps_a 0.03 (compared with baseline_003)
  baseline_003  the baseline to eps_a 0.03
  loose         a looser sample: prep friction 0.3 instead of 0.05 (a new preparation)
  loose_fixed   the loose sample with fixed rotation
  loose_free    the loose sample with free rotation
  n300          300 grains (a new preparation)
  n2000         2,000 grains (a new preparation)
  damping_0.1   local damping 0.1 instead of 0.7 in every stage (a new preparation)
  walls         the rigid-wall servo box instead of the cell (a new preparation)
  walls_n2000_long  the rigid-wall box, 2,000 grains, to eps_a 0.12 (does a band form?)
  caicos        Caicos-variable rolling resistance (psi 0.94) instead of Hostun's
  mu_0.3        sliding friction 0.3 instead of 0.5 while shearing (the calibration's lever)
  mu_0.575      sliding friction 0.575 (the seeds' Hostun / Caicos value)
  servo_soft    lateral servo gain 0.25 / trim 5e-4 instead of 0.5 / 2e-3 (preparation gain unchanged)
Writes one CSV row per case as it finishes: peak q/p, eps_a at peak, q/p at eps_a 0.01 / 0.02 / 0.03, max
dilation, porosity at p0, mean I, the shear band (vcc.element.band: found, inclination [deg], thickness [d50],
contrast, rotations in / out [deg]; empty when none formed), seconds.
"""
from __future__ import annotations

import csv
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from vcc.element.triaxial import TriaxialSpec, prepare, run_triaxial

BASE = TriaxialSpec(n_particles=600, boundary="periodic", inertial_number=1e-3, axial_strain_max=0.06, n_records=80,
                    rotation_preset="variable_high")
CHANGES = {
    "baseline": {},
    "kr_0.1": {"kr_factor": 0.1},
    "kr_10": {"kr_factor": 10.0},
    "baseline_003": {"axial_strain_max": 0.03, "n_records": 40},
    "rate_slow": {"inertial_number": 3e-4, "axial_strain_max": 0.03, "n_records": 40},
    "loose": {"prep_friction": 0.3},
    "loose_fixed": {"prep_friction": 0.3, "rotation_preset": "fixed"},
    "loose_free": {"prep_friction": 0.3, "rotation_preset": "free"},
    "n300": {"n_particles": 300},
    "n2000": {"n_particles": 2000},
    "damping_0.1": {"local_damping": 0.1},
    "walls": {"boundary": "walls"},
    "walls_n2000_long": {"boundary": "walls", "n_particles": 2000, "axial_strain_max": 0.12, "n_records": 120},
    "caicos": {"rotation_preset": "variable_low"},
    "mu_0.3": {"friction": 0.3},
    "mu_0.575": {"friction": 0.575},
    "servo_soft": {"servo_trim": 5e-4},
}
COLUMNS = ("case", "change", "n_particles", "rotation", "initial_porosity", "peak_q_over_p", "eps_a_at_peak",
           "q_over_p_at_0.01", "q_over_p_at_0.02", "q_over_p_at_0.03", "max_dilation", "mean_inertial_number",
           "band_found", "band_inclination_deg", "band_thickness_d50", "band_contrast", "rotation_band_deg",
           "rotation_outside_deg", "prep_seconds", "seconds")


def at(ea, qp, e):
    return round(float(np.interp(e, ea, qp)), 4) if ea[-1] >= e - 1e-9 else ""


def main(argv):
    out = Path(argv[0]) if argv else Path(__file__).with_name("strength_causes.csv")
    cases = argv[1:] or list(CHANGES)
    preps = {}
    new = not out.exists()
    with out.open("a", newline="") as fh:
        w = csv.DictWriter(fh, COLUMNS, restval="")
        if new:
            w.writeheader()
        for name in cases:
            spec = replace(BASE, **CHANGES[name])
            key = spec.prep_key()
            prep_s = 0.0
            if key not in preps:
                t = time.perf_counter()
                preps[key] = prepare(spec)
                prep_s = time.perf_counter() - t
                print(f"{name}: prepared in {prep_s:.0f} s, porosity {preps[key].porosity:.4f}", flush=True)
            r = run_triaxial(spec, prepared=preps[key])
            ea, qp, ev = r.axial_strain, r.stress_ratio, r.volumetric_strain
            k = int(np.nanargmax(qp))
            row = {"case": name, "change": " ".join(f"{a}={b}" for a, b in CHANGES[name].items()) or "-",
                   "n_particles": spec.n_particles, "rotation": spec.label, "initial_porosity": round(r.initial_porosity, 4),
                   "peak_q_over_p": round(float(qp[k]), 4), "eps_a_at_peak": round(float(ea[k]), 4),
                   "q_over_p_at_0.01": at(ea, qp, 0.01), "q_over_p_at_0.02": at(ea, qp, 0.02),
                   "q_over_p_at_0.03": at(ea, qp, 0.03), "max_dilation": round(float(-ev.min()), 4),
                   "mean_inertial_number": f"{r.inertial_number:.3g}", "band_found": r.band_found,
                   "band_inclination_deg": round(r.band_inclination_deg, 1) if r.band_found else "",
                   "band_thickness_d50": round(r.band_thickness_d50, 2) if r.band_found else "",
                   "band_contrast": round(r.band_contrast, 2) if r.band_found else "",
                   "rotation_band_deg": round(float(np.degrees(r.band_rotation_in)), 2) if r.band_found else "",
                   "rotation_outside_deg": round(float(np.degrees(r.band_rotation_out)), 2) if r.band_found else "",
                   "prep_seconds": round(prep_s, 1),
                   "seconds": round(r.seconds, 1)}
            w.writerow(row)
            fh.flush()
            print(row, flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
