"""``vcc study STUDY.toml``: run a study's cases one after another (vcc.chamber.study); ``--slurm``: write a
job-array script instead; ``--ranks-note``: print the plan (cases, status, estimated time on the launch's
ranks) and run nothing."""
from __future__ import annotations

import argparse
import sys

from domain import make_domain

from vcc.chamber import study as chamber_study
from vcc.cli.common import error, output_folder, positive_int, seconds_at_least
from vcc.io.progress import DEFAULT_EVERY, ProgressBar


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vcc study", description="Run a study: a base chamber job and cases that "
                                "override its keys ([matrix] or [[case]]), each in OUT/<case>/ on the ranks of the "
                                "launch (mpiexec -n P vcc study ...); finished cases are skipped, interrupted ones "
                                "resumed; after each case the summary CSV/HDF5 and figures are rewritten.")
    p.add_argument("study", metavar="STUDY.toml", help="the study file")
    p.add_argument("--out", default=None, help="folder of the cases' runs (default ./out/<study name>)")
    p.add_argument("--summary", default=None, metavar="DIR", help="folder of the summary files and figures "
                   "(default: the study file's folder)")
    p.add_argument("--slurm", action="store_true", help="write OUT/<case>/<case>.toml and a job-array script "
                   "OUT/<name>_slurm.sh (one case per task, mpirun vcc run CASE --resume); run nothing")
    p.add_argument("--slurm-ranks", type=positive_int, default=64, metavar="P", help="--slurm: MPI ranks per "
                   "case (default 64)")
    p.add_argument("--slurm-hours", type=seconds_at_least(1e-3, "> 0 [h]"), default=24.0, metavar="H",
                   help="--slurm: wall-time limit per task in hours (default 24)")
    p.add_argument("--ranks-note", action="store_true", help="print the cases, their status and vcc check's time "
                   "estimate on the launch's ranks; run nothing")
    p.add_argument("--no-pictures", action="store_true", help="no per-case PNG/VTK files (the study's figures are "
                   "still drawn)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--progress-every", type=seconds_at_least(1e-3, "> 0 [s]"), default=DEFAULT_EVERY, metavar="S",
                   help="seconds between progress lines when the output is not a terminal (default 60)")
    p.add_argument("--watchdog", type=seconds_at_least(0.0, ">= 0 [s] (0: off)"), default=1800.0, metavar="S",
                   help="abort every rank when one makes no progress for S seconds (default 1800; 0: off)")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    world = make_domain(None)
    lead = world.rank == 0
    try:      # every case resolved and checked before anything runs
        study = chamber_study.load_study(args.study, ranks=world.size)
    except (ValueError, OSError) as exc:
        return error("study", exc) if lead else 2
    out = args.out if args.out is not None else f"out/{study.name}"
    if args.ranks_note:
        if lead:
            chamber_study.print_plan(study, out, world.size)
        return 0
    if args.slurm:
        if lead:
            try:
                script = chamber_study.write_slurm(study, out, ranks=args.slurm_ranks, hours=args.slurm_hours)
            except OSError as exc:
                return error("study", exc)
            print(f"vcc study: wrote {script} and {len(study.cases)} case job file(s) under {out}/<case>/\n"
                  f"submit it with:  sbatch {script}\n"
                  f"then, when every task has ended:  vcc study {args.study} --out {out}  (summary and figures)")
        return 0
    try:
        output_folder(out)
    except OSError as exc:
        return error("study", exc) if lead else 2

    def progress():
        return ProgressBar(enabled=lead and not args.quiet, every=args.progress_every)

    try:
        res = chamber_study.run_study(study, out, args.summary, pictures=not args.no_pictures,
                                      progress_factory=progress, watchdog=args.watchdog or None, verbose=lead)
    except (OSError, ValueError) as exc:
        if lead:
            print(f"vcc study: error: {exc}", file=sys.stderr)
        return 2
    if lead:
        counts = {}
        for st in res["status"].values():
            counts[st] = counts.get(st, 0) + 1
        print("vcc study: " + ", ".join(f"{n} {st}" for st, n in counts.items()))
    return 1 if res["interrupted"] or any(st != "done" for st in res["status"].values()) else 0
