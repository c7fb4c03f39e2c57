"""``vcc check JOB``: validate a chamber job; particles per zone, memory, dt and run-time estimate."""
from __future__ import annotations

import argparse

from vcc.chamber import estimate
from vcc.cli.common import error, load_chamber_job, positive_int



def build_parser() -> argparse.ArgumentParser:
    c = argparse.ArgumentParser(prog="vcc check", description="Validate a job (TOML, see jobs/README.md) without "
                                "running it and print the particle count per zone, memory, time step and run-time "
                                "estimate. Exit 0 if valid, 2 if not. JOB: a path, or the name of a file in jobs/ "
                                "(default: the embedded small chamber).")
    c.add_argument("job", nargs="?", metavar="JOB", help="job file or name in jobs/ (default: small chamber)")
    c.add_argument("--ranks", type=positive_int, default=1, metavar="P", help="MPI ranks (default 1)")
    c.add_argument("--no-decomposition", action="store_true",
                   help="skip the simulated decomposition that --ranks P > 1 runs (sampled specimen, RCB, halo)")
    c.add_argument("--rate", type=float, default=estimate.DEFAULT_RATE, metavar="R",
                   help=f"particle-steps per second per rank (default {estimate.DEFAULT_RATE:.3g}: the chamber "
                        "workload from the kernels' measured costs, vcc.chamber.estimate.COSTS)")
    return c


def main(argv=None) -> int:
    """Validate a job file and print its particle count, memory and time estimate; exit 2 if invalid."""
    args = build_parser().parse_args(argv)
    try:
        job = load_chamber_job(args.job)
        est = estimate.estimate(job, rate=args.rate, ranks=args.ranks)
    except (ValueError, OSError) as exc:
        return error("check", exc)
    print(estimate.format_estimate(est, job))
    if args.ranks > 1 and not args.no_decomposition:
        from vcc.chamber import scaleout   # numba neighbour build: only when a decomposition is asked for
        if args.ranks > scaleout.MAX_RANKS:
            print(f"  simulated decomposition: skipped, --ranks {args.ranks} > {scaleout.MAX_RANKS}")
        else:
            try:
                print(scaleout.format_scaleout(scaleout.scaleout(job, args.ranks)))
            except ValueError as exc:
                return error("check", exc)
    return 0
