"""Issue #18, first row of the size/boundary table: the same 600-grain sample in the rigid-wall servo box and in the
stress-controlled periodic cell, drained triaxial compression at p0 = 100 kPa, free / Hostun-variable / fixed
rotation. The sample and test are the README's rotation series (tests/element/test_triaxial.py SERIES_SPEC:
uniform d 0.8-1.2 mm, mu 0.5, E_mod 4e8 Pa, local damping 0.7, I = 1e-3), sheared further, to eps_a = 0.08.

    PYTHONPATH=. nice python studies/element_box/box_vs_cell.py [eps_a_max] [out.csv]

Writes one CSV row per case as it finishes (studies/element_box/box_vs_cell.csv by default):
peak q/p and the eps_a where it is reached; "end" q/p = mean over the last quarter of the strain (the critical-state
estimate: it is one only if q/p and eps_v have levelled off there, see the two slope columns); max dilation
(-min eps_v) and eps_v at the end; mean inertial number; porosity at the start of shearing; band fraction and
rotations in / out of the band [deg]; wall-clock seconds.
"""
from __future__ import annotations

import csv
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from vcc.element.triaxial import TriaxialSpec, prepare, run_triaxial

CASES = ("free", "variable_high", "fixed")
COLUMNS = ("boundary", "rotation", "n_particles", "p0_Pa", "friction", "eps_a_max", "initial_porosity",
           "peak_q_over_p", "eps_a_at_peak", "end_q_over_p", "end_q_over_p_slope_per_strain", "max_dilation",
           "end_eps_v", "end_eps_v_slope_per_strain", "mean_inertial_number", "band_fraction", "rotation_band_deg",
           "rotation_outside_deg", "prep_seconds", "seconds")


def row(boundary, name, spec, prep_s, r):
    ea, qp, ev = r.axial_strain, r.stress_ratio, r.volumetric_strain
    k = int(np.nanargmax(qp))
    tail = ea >= 0.75 * ea[-1]
    slope_qp = float(np.polyfit(ea[tail], qp[tail], 1)[0])
    slope_ev = float(np.polyfit(ea[tail], ev[tail], 1)[0])
    return {"boundary": boundary, "rotation": name, "n_particles": spec.n_particles, "p0_Pa": spec.confining_stress,
            "friction": spec.friction, "eps_a_max": spec.axial_strain_max,
            "initial_porosity": round(r.initial_porosity, 4), "peak_q_over_p": round(float(qp[k]), 4),
            "eps_a_at_peak": round(float(ea[k]), 4), "end_q_over_p": round(float(np.nanmean(qp[tail])), 4),
            "end_q_over_p_slope_per_strain": round(slope_qp, 3), "max_dilation": round(float(-ev.min()), 4),
            "end_eps_v": round(float(ev[-1]), 4), "end_eps_v_slope_per_strain": round(slope_ev, 3),
            "mean_inertial_number": f"{r.inertial_number:.3g}", "band_fraction": round(r.band_fraction, 3),
            "rotation_band_deg": round(math.degrees(r.mean_rotation_band), 2) if np.isfinite(r.mean_rotation_band)
            else "", "rotation_outside_deg": round(math.degrees(r.mean_rotation_outside), 2)
            if np.isfinite(r.mean_rotation_outside) else "", "prep_seconds": round(prep_s, 1),
            "seconds": round(r.seconds, 1)}


def main(argv):
    eps_max = float(argv[0]) if argv else 0.08
    out = Path(argv[1]) if len(argv) > 1 else Path(__file__).with_name("box_vs_cell.csv")
    base = TriaxialSpec(n_particles=600, inertial_number=1e-3, axial_strain_max=eps_max, n_records=80)
    with out.open("w", newline="") as fh:
        w = csv.DictWriter(fh, COLUMNS)
        w.writeheader()
        fh.flush()
        for boundary in ("periodic", "walls"):
            spec = replace(base, boundary=boundary)
            t = time.perf_counter()
            prep = prepare(spec)
            prep_s = time.perf_counter() - t
            print(f"{boundary}: prepared in {prep_s:.0f} s ({prep.steps} steps, porosity {prep.porosity:.4f})",
                  flush=True)
            for name in CASES:
                s = replace(spec, rotation_preset=name)
                r = run_triaxial(s, prepared=prep)
                rr = row(boundary, name, s, prep_s, r)
                w.writerow(rr)
                fh.flush()
                print(rr, flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
