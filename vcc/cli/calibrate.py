"""``vcc calibrate MEASURED --job JOB``: fit mu (and a, b) to a measured triaxial curve (vcc.element.calibrate)."""
from __future__ import annotations

import argparse
import json

from vcc.cli.common import error, output_folder
from vcc.element.calibrate import calibrate, read_measured
from vcc.element.triaxial import load_job



def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="vcc calibrate", description="Fit the sliding friction (and optionally the "
                                 "rolling law a, b or one mu_r) of a triaxial job to a measured curve.")
    ap.add_argument("measured", metavar="MEASURED",
                    help="measured curve CSV (eps_a, q, p or sigma3, eps_v[, rotation])")
    ap.add_argument("--job", required=True, help="triaxial job file (TOML), e.g. jobs/triaxial_ticino.toml")
    ap.add_argument("--fit", default="friction", help="comma-separated parameters (default friction)")
    ap.add_argument("--max-runs", type=int, default=8, help="simulations at most (default 8)")
    ap.add_argument("--out", default="out", help="output folder (default out)")
    return ap


def main(argv=None) -> int:
    """``vcc calibrate MEASURED.csv --job JOB [--fit friction[,rolling_a,...]] [--max-runs N] [--out DIR]``."""
    args = build_parser().parse_args(argv)
    try:
        out = output_folder(args.out, create=False)
        measured = read_measured(args.measured)
        job = load_job(args.job)
        fit = tuple(f.strip() for f in args.fit.split(",") if f.strip())
        res = calibrate(measured, job.spec, fit=fit, max_runs=args.max_runs)
    except (OSError, ValueError) as exc:
        return error("calibrate", exc)
    output_folder(out)
    stem = out / f"{job.name}_calibrated"
    res.best.to_csv(f"{stem}.csv")
    res.best.plot(f"{stem}.png")
    with open(f"{stem}.json", "w", encoding="utf-8") as fh:
        json.dump(res.to_json(), fh, indent=2)
    print(res.summary())
    print(f"vcc calibrate: wrote {stem}.csv, .png, .json")
    return 0 if res.converged else 1
