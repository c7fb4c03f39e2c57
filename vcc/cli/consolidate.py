"""``vcc consolidate JOB``: generate a job's specimen and consolidate it (vcc.chamber.prepare)."""
from __future__ import annotations

import argparse
import sys

from domain import make_domain

from vcc.chamber.prepare import run_consolidation
from vcc.cli.common import chamber_job_or_error, error, output_folder, seconds_at_least
from vcc.io.progress import DEFAULT_EVERY, ProgressBar



def build_parser() -> argparse.ArgumentParser:
    k = argparse.ArgumentParser(prog="vcc consolidate", description="Generate the specimen of a job (radius "
                                "expansion, then isotropic compression to the target porosity) and consolidate it "
                                "to sigma_v / sigma_h under its boundary condition. Writes OUT/<name>_consolidated.h5 "
                                "(checkpoint) and OUT/<name>_consolidation.json.")
    k.add_argument("job", nargs="?", metavar="JOB", help="job file or name in jobs/ (default: small chamber)")
    k.add_argument("--out", default="out", help="output folder (default out)")
    k.add_argument("--progress-every", type=seconds_at_least(1e-3, "> 0 [s]"), default=DEFAULT_EVERY, metavar="S",
                   help="seconds between progress lines when the output is not a terminal (default 60)")
    k.add_argument("--quiet", action="store_true", help="no progress line")
    return k


def main(argv=None) -> int:
    """Generate a job's specimen and consolidate it; print the consolidated state."""
    args = build_parser().parse_args(argv)
    job = chamber_job_or_error(args.job, "consolidate")
    if job is None:
        return 2
    try:    # before any work
        output_folder(args.out)
    except OSError as exc:
        return error("consolidate", exc)
    domain = make_domain(None)
    lead = domain.rank == 0
    bar = ProgressBar(enabled=lead and not args.quiet, every=args.progress_every)
    try:
        sim, res, rep, report = run_consolidation(job, args.out, domain=domain, verbose=lead, progress=bar)
    except (OSError, ValueError) as exc:     # preflight: the same error on every rank, before any step
        if lead:
            print(f"vcc consolidate: error: {exc}", file=sys.stderr)
        return 2
    bar.close()
    if report["stage"] == "generation":
        if lead:
            print(f"vcc consolidate: INTERRUPTED: {report['note']}; checkpoint {report['checkpoint']}")
        return 1
    if lead:
        for line in res["log"]:
            print("vcc: " + line)
        print(f"vcc: consolidation {report['consolidation']['stage']}")
        print(rep.summary())
        z = report.get("after_consolidation") or {}
        if z:
            print("  per zone (from the particles): porosity " + " / ".join(f"{p:.4f}" for p in z["zone_porosity"])
                  + ", Dr " + " / ".join(f"{100 * d:.1f}" for d in z["zone_relative_density"]) + " %")
            for i in z["interfaces"]:
                print(f"  interface r = {i['radius']:.4g} m: porosity " + " ".join(f"{p:.4f}" for p in i["porosity"]))
        print(f"vcc: {sim.n_global} grains on {sim.domain.size} rank(s), {report['seconds']:.1f} s; checkpoint "
              f"{report['checkpoint']}; state checksum {report['checksum']}")
    return 0 if rep.converged else 1
