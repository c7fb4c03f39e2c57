"""``vcc triaxial JOB``: the drained triaxial element test and the rotation series (vcc.element.triaxial)."""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace

from vcc.analysis.shape import ROTATION_PRESETS
from vcc.cli.common import error, output_folder
from vcc.element.triaxial import load_job, plot_series, run_series, run_triaxial, series_table



def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="vcc triaxial", description="Drained triaxial compression of a DEM element "
                                 "(six servo walls, or a periodic cell: [sample] boundary) with grain rotations and "
                                 "the shear band; writes CSV, HDF5 and PNG per case.")
    ap.add_argument("job", metavar="JOB", help="triaxial job file (TOML), e.g. jobs/triaxial_ticino.toml")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--preset", choices=list(ROTATION_PRESETS), help="rotation preset (default: the job's)")
    g.add_argument("--series", action="store_true", help="run the job's series of rotation presets")
    ap.add_argument("--out", default="out", help="output folder (default out)")
    ap.add_argument("--quiet", action="store_true", help="no progress line")
    return ap


def main(argv=None) -> int:
    """``vcc triaxial JOB.toml [--preset NAME | --series] [--out DIR]``."""
    args = build_parser().parse_args(argv)
    try:
        job = load_job(args.job)
        out = output_folder(args.out)
    except (OSError, ValueError) as exc:
        return error("triaxial", exc)
    t0 = time.perf_counter()

    def progress(stage, done, total):
        if not args.quiet:
            sys.stdout.write(f"\r[{stage:8s}] {100 * min(1.0, done / max(total, 1)):5.1f} %  "
                             f"{time.perf_counter() - t0:7.1f} s")
            sys.stdout.flush()

    spec = job.spec if args.preset is None else replace(job.spec, rotation_preset=args.preset, mu_r=None)
    results = run_series(spec, job.series, progress=progress) if args.series else {spec.label: run_triaxial(
        spec, progress=progress)}
    if not args.quiet:
        print()
    for name, r in results.items():
        stem = out / f"{job.name}_{name}".replace("=", "")
        r.to_csv(f"{stem}.csv")
        r.to_hdf5(f"{stem}.h5")
        r.plot(f"{stem}.png")
        print("vcc triaxial: " + r.summary())
    if len(results) > 1:
        plot_series(results, out / f"{job.name}_series.png")
        print(series_table(results))
    print(f"vcc triaxial: wrote {out}/{job.name}_* ({time.perf_counter() - t0:.1f} s)")
    return 0
