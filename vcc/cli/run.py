"""``vcc run [JOB]``: a chamber job end to end (vcc.chamber.run); ``vcc run demo``: pour and settle spheres."""
from __future__ import annotations

import argparse
import sys

from domain import make_domain

from vcc.chamber import estimate
from vcc.chamber.density import describe_depth
from vcc.chamber.prepare import check_specimen
from vcc.chamber.run import run_job
from vcc.cli.common import chamber_job_or_error, error, output_folder, seconds_at_least, positive_int
from vcc.io.progress import DEFAULT_EVERY, ProgressBar
from vcc.tools import demo

JOBS = ("demo",)     # built-in jobs that are not chamber job files


def build_parser() -> argparse.ArgumentParser:
    r = argparse.ArgumentParser(prog="vcc run", description="Run a chamber job: generate the specimen, consolidate "
                                "it, push the cone, write OUT/<name>_results.h5, checkpoints, PNG pictures and VTK "
                                "files. Without JOB: the embedded small chamber (~15 min on 2 cores). JOB 'demo': "
                                "pour and settle ~2,000 spheres.")
    r.add_argument("job", nargs="?", metavar="JOB", help="job file or name in jobs/ (default: embedded small chamber)")
    r.add_argument("--particles", type=positive_int, default=2000, help="demo only: number of spheres")
    r.add_argument("--out", default="out", help="output folder (default ./out)")
    r.add_argument("--progress-every", type=seconds_at_least(1e-3, "> 0 [s]"), default=DEFAULT_EVERY, metavar="S",
                   help="seconds between progress lines when the output is not a terminal (default 60)")
    r.add_argument("--watchdog", type=seconds_at_least(0.0, ">= 0 [s] (0: off)"), default=1800.0, metavar="S",
                   help="abort every rank when one makes no progress for S seconds, naming the rank and the "
                   "stage (default 1800; 0: off)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--no-pictures", action="store_true", help="results file only (no PNG/VTK)")
    r.add_argument("--resume", action="store_true", help="continue from the newest valid checkpoint in OUT "
                   "(OUT/<name>_checkpoint_<step>.h5, written every run.checkpoint_every steps; any rank count): "
                   "the same bits as the uninterrupted run")
    r.add_argument("--specimen", metavar="CONSOLIDATED.h5", default=None,
                   help="penetrate the consolidated specimen of a BC1 job that differs from JOB only in the BC (or "
                   "the top plate's penetration mode): <name>_consolidated.h5 with its _consolidation.json beside "
                   "it; every BC is consolidated under BC1, so this is the specimen JOB would make (bit for bit)")
    return r


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    job = None
    if args.job not in JOBS:
        job = chamber_job_or_error(args.job, "run")
        if job is None:
            return 2
    try:    # before any work: a run never loses its results to a bad --out
        output_folder(args.out)
    except OSError as exc:
        return error("run", exc)
    if job is None:
        demo.main(particles=args.particles, out=args.out)
        return 0
    domain = make_domain(None)
    lead = domain.rank == 0
    try:   # what the run would refuse on the way (vcc check's checks), refused before any step
        est = estimate.estimate(job, ranks=domain.size)
        if args.specimen is not None:
            check_specimen(args.specimen, job)
    except ValueError as exc:
        return error("run", exc) if lead else 2
    long = estimate.long_job_warning(est.seconds, est.ranks, est.rate)
    if lead and long:
        print(f"vcc run: warning: {long}", file=sys.stderr)
    bar = ProgressBar(enabled=lead and not args.quiet, every=args.progress_every)
    try:
        summary = run_job(job, args.out, domain=domain, progress=bar, verbose=lead, pictures=not args.no_pictures,
                          resume=args.resume, watchdog=args.watchdog or None, specimen=args.specimen)
    except (OSError, ValueError) as exc:     # preflight: the same error on every rank, before any step
        if lead:
            print(f"vcc run: error: {exc}", file=sys.stderr)
        return 2
    bar.close()
    if lead:
        print_summary(summary)
    return 0 if not summary.get("interrupted") and not summary.get("errors") else 1


def print_summary(s: dict) -> None:
    for e in s.get("errors", []):
        print(f"vcc run: error: {e}")
    if s.get("interrupted") and s.get("stage") != "penetration":
        print(f"vcc run: INTERRUPTED during {s['stage']}; checkpoint {s['checkpoint']}")
        return
    c = s["consolidation"]
    print(f"vcc run: {s['job']}: {s['particles']} grains on {s['ranks']} rank(s); consolidated "
          f"{'(converged)' if c['converged'] else '(NOT converged)'} to porosity {c['porosity']:.4f}, "
          f"Dr {100 * c['relative_density']:.1f} %")
    if c.get("depth_profile"):
        print(f"vcc run: {describe_depth(c['depth_profile'])}")
    st, corr, p = s["steady"], s["correlation"], s["penetration"]
    if s.get("interrupted"):
        print(f"vcc run: INTERRUPTED during penetration at depth {p['depth_reached']:.4f} of "
              f"{p['depth_target']:.4f} m: the numbers below are of the partial penetration; the results file is "
              f"marked interrupted; continue from the checkpoint {s['checkpoint']}")
    if "qc" in st:
        print(f"vcc run: steady qc = {st['qc'] / 1e6:.3f} +- {st['qc_sem'] / 1e6:.3f} MPa, fs = {st['fs'] / 1e3:.1f} kPa, "
              f"Rf = {st['friction_ratio']:.2f} % over depth {st['depth_from']:.3f}-{st['depth_to']:.3f} m "
              f"({st['tip_contacts']:.1f} grains on the tip); inertial number {p['inertial_number']:.2g}")
        if "fs_full_length" in st:
            print(f"vcc run: fs on the standard sleeve ({1e3 * st['sleeve_length_standard']:.1f} mm, 3.75 d_c) "
                  f"{st['fs'] / 1e3:.1f} kPa (fs, Rf and the Robertson charts use it); over the whole frictional "
                  f"length in the sand (up to {1e3 * st['sleeve_length_frictional']:.0f} mm, as the VCC studies "
                  f"plot it) {st['fs_full_length'] / 1e3:.1f} kPa")
    else:
        print(f"vcc run: no steady state: {st.get('error')}")
    print(f"vcc run: Ticino chamber correlation at this stress and density: qc = "
          f"{corr['qc_chamber_expected'] / 1e6:.2f} MPa ({corr['note']})")
    print(f"vcc run: {p['steps']} penetration steps; total {s['seconds']['total']:.0f} s; state checksum {s['checksum']}")
    for path in [s.get("results")] + list(s.get("pictures", [])):
        if path:
            print(f"wrote {path}")
