"""The ``vcc`` command: thin argument parsing; the work is done in the modules it calls.

    vcc run [JOB]          a chamber job end to end (vcc.chamber.run): generate, consolidate, penetrate, results, pictures;
                           no JOB: the embedded small chamber; ``vcc run demo``: pour and settle ~2,000 spheres
    vcc check JOB          validate a job; particle count, memory, time estimate
    vcc consolidate JOB    generate and consolidate only
    vcc bench [...]        the standard benchmark (vcc.tools.bench), one JSON object on stdout; --lammps: side by side
    vcc robertson FILE     Robertson soil-behaviour-type classification of a CPT (vcc.analysis.robertson)
    vcc triaxial JOB       drained triaxial test and the rotation series (vcc.element.triaxial)
    vcc calibrate CSV      fit mu (and a, b) to a measured triaxial curve (vcc.element.calibrate)
    vcc diagnose DATA...   misfit, cause, extension and gain against measured data (vcc.diagnose.core)
"""
from __future__ import annotations

import argparse
import atexit
import json
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_PACKING = REPO_ROOT.parent / "shared" / "bench" / "pack20k.npz"
JOBS = ("demo",)
# sub-commands with their own argument parser: vcc.<name>.main(argv)
# subcommands whose module parses its own arguments: name -> module
DELEGATED = {"robertson": "vcc.cli.robertson", "triaxial": "vcc.element.triaxial",
             "calibrate": "vcc.element.calibrate", "diagnose": "vcc.diagnose.core"}


def _int_at_least(minimum: int, what: str):
    """argparse type: an integer >= minimum, with an error that says what is allowed."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"invalid integer {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be {what}, not {value}")
        return value
    return parse


_positive_int = _int_at_least(1, "a positive integer")
_non_negative_int = _int_at_least(0, "an integer >= 0")


def _comm():
    """MPI.COMM_WORLD, or None without mpi4py."""
    try:
        from mpi4py import MPI
    except ImportError:
        return None
    return MPI.COMM_WORLD


def _idle_barrier(comm) -> None:
    """Wait for every rank without spinning (a spinning rank would steal a core from a timed LAMMPS run)."""
    if comm is None or comm.size == 1:
        return
    req = comm.Ibarrier()
    while not req.Test():
        time.sleep(0.02)


def _domain_factory():
    """``domain.make_domain`` (serial or MPI domain for a box), or None when the domain package lacks it."""
    try:
        from domain import make_domain
    except ImportError:
        return None
    return make_domain


# ----------------------------------------------------------------------------------------------------- bench
def _cmd_bench(args, parser) -> int:
    from vcc.tools import bench

    packing = Path(args.packing) if args.packing else DEFAULT_PACKING
    if not packing.is_file():
        parser.error(f"argument --packing: packing file not found: {packing}")
    comm = _comm()
    rank = comm.rank if comm is not None else 0
    size = comm.size if comm is not None else 1
    factory = _domain_factory()
    if size > 1 and factory is None and rank == 0:
        print("vcc bench: warning: domain.make_domain is not available; every rank runs the whole packing "
              "on its own (serial domain)", file=sys.stderr)
    bench.warm_compile()
    try:
        out = bench.run_bench(str(packing), steps=args.steps, particles=args.particles, warmup=args.warmup,
                              domain_factory=factory)
    except (ValueError, OSError) as exc:
        if rank == 0:
            print(f"vcc bench: error: {exc}", file=sys.stderr)
        return 2
    want_lammps = args.lammps or args.lammps_ranks is not None
    if want_lammps:
        from vcc.tools import lammps

        ranks = args.lammps_ranks or size
        error = None
        if rank == 0:
            try:
                rep = 1
                if args.particles:
                    n0 = len(bench.load_packing(str(packing))[1])
                    rep = bench.replication_factor(n0, args.particles)
                ref = lammps.run_lammps_bench(str(packing), args.steps, warmup=args.warmup, ranks=ranks, rep=rep,
                                              lmp=args.lmp)
            except (lammps.LammpsError, OSError, ValueError) as exc:
                error = str(exc)
            else:
                out["lammps_particle_steps_per_s"] = ref["particle_steps_per_s"]
                out["ratio_vs_lammps"] = out["particle_steps_per_s"] / ref["particle_steps_per_s"]
                out["lammps"] = ref
        _idle_barrier(comm)
        if comm is not None and size > 1:
            error = comm.bcast(error, root=0)
        if error is not None:
            if rank == 0:
                print(f"vcc bench: error: --lammps: {error}", file=sys.stderr)
            return 1
    if rank == 0:
        print(json.dumps(out), flush=True)
    return 0


# ----------------------------------------------------------------------------------------------------- run
def _cmd_run(args, parser) -> int:
    if args.job in JOBS:
        from vcc.tools import demo

        demo.main(particles=args.particles, out=args.out)
        return 0
    from domain import make_domain

    from vcc.chamber.run import run_job
    from vcc.io.progress import ProgressBar
    job = _job_or_error(args.job, "run")
    if job is None:
        return 2
    domain = make_domain(None)
    lead = domain.rank == 0
    bar = ProgressBar(enabled=lead and not args.quiet)
    summary = run_job(job, args.out, domain=domain, progress=bar, verbose=lead, pictures=not args.no_pictures)
    bar.close()
    if lead:
        _print_run_summary(summary)
    return 0 if not summary.get("interrupted") and not summary.get("penetration", {}).get("interrupted") else 1


def _print_run_summary(s: dict) -> None:
    if s.get("interrupted"):
        print(f"vcc run: interrupted during {s['stage']}; checkpoint {s['checkpoint']}")
        return
    c = s["consolidation"]
    print(f"vcc run: {s['job']}: {s['particles']} grains on {s['ranks']} rank(s); consolidated "
          f"{'(converged)' if c['converged'] else '(NOT converged)'} to porosity {c['porosity']:.4f}, "
          f"Dr {100 * c['relative_density']:.1f} %")
    st, corr, p = s["steady"], s["correlation"], s["penetration"]
    if "qc" in st:
        print(f"vcc run: steady qc = {st['qc'] / 1e6:.3f} +- {st['qc_sem'] / 1e6:.3f} MPa, fs = {st['fs'] / 1e3:.1f} kPa, "
              f"Rf = {st['friction_ratio']:.2f} % over depth {st['depth_from']:.3f}-{st['depth_to']:.3f} m "
              f"({st['tip_contacts']:.1f} grains on the tip); inertial number {p['inertial_number']:.2g}")
    else:
        print(f"vcc run: no steady state: {st.get('error')}")
    print(f"vcc run: Ticino chamber correlation at this stress and density: qc = "
          f"{corr['qc_chamber_expected'] / 1e6:.2f} MPa ({corr['note']})")
    print(f"vcc run: {p['steps']} penetration steps; total {s['seconds']['total']:.0f} s; state checksum {s['checksum']}")
    for path in [s.get("results")] + list(s.get("pictures", [])):
        if path:
            print(f"wrote {path}")


# ----------------------------------------------------------------------------------------------------- check
def _load_job_arg(name):
    """A job from a path or a name in jobs/ (None: the embedded small chamber)."""
    from vcc.chamber import job as config

    if name is None:
        return config.embedded_small_job()
    path = Path(name)
    if not path.is_file():
        for cand in (REPO_ROOT / "jobs" / name, REPO_ROOT / "jobs" / f"{name}.toml"):
            if cand.is_file():
                path = cand
                break
        else:
            raise OSError(f"job file not found: {name} (nor {REPO_ROOT / 'jobs'}/{name}[.toml])")
    return config.load_job(path)


def _job_or_error(name, command: str):
    """The job of ``name`` (see _load_job_arg), or None after printing the error naming the key."""
    try:
        return _load_job_arg(name)
    except (ValueError, OSError) as exc:
        print(f"vcc {command}: error: {exc}", file=sys.stderr)
        return None


def _cmd_consolidate(args, parser) -> int:
    """Generate a job's specimen and consolidate it; print the consolidated state."""
    from domain import make_domain

    from vcc.chamber.prepare import run_consolidation
    from vcc.io.progress import ProgressBar
    job = _job_or_error(args.job, "consolidate")
    if job is None:
        return 2
    domain = make_domain(None)
    lead = domain.rank == 0
    bar = ProgressBar(enabled=lead and not args.quiet)
    sim, res, rep, report = run_consolidation(job, args.out, domain=domain, verbose=lead, progress=bar)
    bar.close()
    if lead:
        for line in res.log:
            print("vcc: " + line)
        print(rep.summary())
        print(f"vcc: {sim.n_global} grains on {sim.domain.size} rank(s), {report['seconds']:.1f} s; checkpoint "
              f"{report['checkpoint']}; state checksum {report['checksum']}")
    return 0 if rep.converged else 1


def _cmd_check(args, parser) -> int:
    """Validate a job file and print its particle count, memory and time estimate; exit 2 if invalid."""
    from vcc.chamber import job as config
    from vcc.chamber import estimate

    try:
        job = _load_job_arg(args.job)
        est = estimate.estimate(job, rate=args.rate, ranks=args.ranks)
    except (ValueError, OSError) as exc:
        print(f"vcc check: error: {exc}", file=sys.stderr)
        return 2
    print(estimate.format_estimate(est, job))
    return 0


# ----------------------------------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    from vcc import __version__

    p = argparse.ArgumentParser(prog="vcc", description="DEM of cone penetration tests in a virtual "
                                "calibration chamber of sand.")
    p.add_argument("--version", action="version", version=f"vcc {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    r = sub.add_parser("run", help="run a chamber job end to end (no JOB: the embedded small chamber)",
                       description="Run a chamber job: generate the specimen, consolidate it, push the cone, write "
                       "OUT/<name>_results.h5, checkpoints, PNG pictures and VTK files. Without JOB: the embedded "
                       "small chamber (~15 min on 2 cores). JOB 'demo': pour and settle ~2,000 spheres.")
    r.add_argument("job", nargs="?", metavar="JOB", help="job file or name in jobs/ (default: embedded small chamber)")
    r.add_argument("--particles", type=_positive_int, default=2000, help="demo only: number of spheres")
    r.add_argument("--out", default="out", help="output folder (default ./out)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--no-pictures", action="store_true", help="results file only (no PNG/VTK)")
    r.set_defaults(func=_cmd_run, parser=r)

    b = sub.add_parser("bench", help="time the standard benchmark; one JSON object on stdout",
                       description="Time the standard DEM benchmark (physics of ../shared/bench/in.bench.lmp) "
                       "on a periodic packing and print one JSON object. Under mpiexec the packing is split "
                       "over the ranks.")
    b.add_argument("--packing", default=None, metavar="PATH",
                   help=f"packing .npz (x, radius[, density, boxlo, boxhi]); default {DEFAULT_PACKING}")
    b.add_argument("--steps", type=_positive_int, default=5000, help="timed steps (default 5000)")
    b.add_argument("--warmup", type=_non_negative_int, default=200, help="untimed warm-up steps (default 200)")
    b.add_argument("--particles", type=_positive_int, default=None, metavar="N",
                   help="replicate the packing k x k x k times, the smallest k giving >= N particles")
    b.add_argument("--lammps", action="store_true",
                   help="also run LAMMPS (lmp) on the same packing and steps, after vcc, and report the ratio")
    b.add_argument("--lammps-ranks", type=_positive_int, default=None, metavar="P",
                   help="MPI ranks for LAMMPS (default: as many as vcc runs on); implies --lammps")
    b.add_argument("--lmp", default="lmp", help="LAMMPS executable (default lmp)")
    b.set_defaults(func=_cmd_bench, parser=b)

    c = sub.add_parser("check", help="validate a job file; print particles, memory, dt and time estimate",
                       description="Validate a job (TOML, see jobs/README.md) without running it and print the "
                       "particle count per zone, memory, time step and run-time estimate. Exit 0 if valid, 2 if "
                       "not. JOB: a path, or the name of a file in jobs/ (default: the embedded small chamber).")
    c.add_argument("job", nargs="?", metavar="JOB", help="job file or name in jobs/ (default: small chamber)")
    c.add_argument("--ranks", type=_positive_int, default=1, metavar="P", help="MPI ranks (default 1)")
    c.add_argument("--rate", type=float, default=4.0e6, metavar="R",
                   help="particle-steps per second per rank (default 4e6, measured with vcc bench)")
    c.set_defaults(func=_cmd_check, parser=c)

    k = sub.add_parser("consolidate", help="generate a job's specimen and consolidate it (BC1-BC4)",
                       description="Generate the specimen of a job (radius expansion, then isotropic compression "
                       "to the target porosity) and consolidate it to sigma_v / sigma_h under its boundary "
                       "condition. Writes OUT/<name>_consolidated.h5 (checkpoint) and OUT/<name>_consolidation.json.")
    k.add_argument("job", nargs="?", metavar="JOB", help="job file or name in jobs/ (default: small chamber)")
    k.add_argument("--out", default="out", help="output folder (default out)")
    k.add_argument("--quiet", action="store_true", help="no progress line")
    k.set_defaults(func=_cmd_consolidate, parser=k)

    sub.add_parser("robertson", help="Robertson soil-behaviour-type classification of a CPT (CSV or results .h5)",
                   add_help=False)
    sub.add_parser("triaxial", help="drained triaxial element test (TOML job; --series: the rotation presets)",
                   add_help=False)
    sub.add_parser("calibrate", help="fit the sliding friction (and the rolling law) to a measured triaxial curve",
                   add_help=False)
    sub.add_parser("diagnose", help="what the simulation gets wrong against measured data, why, and the gain",
                   add_help=False)
    return p


def _no_reset_code_at_exit() -> None:
    """numba initialises colorama when it compiles, and colorama writes ESC[0m to stdout at exit when stdout
    is a terminal - which it is under mpiexec (a pty), so the JSON of ``mpiexec ... vcc bench | ...`` would get
    a trailing escape code. Drop that exit hook."""
    mod = sys.modules.get("colorama.initialise")
    if mod is not None and hasattr(mod, "reset_all"):
        atexit.unregister(mod.reset_all)


def main(argv=None) -> int:
    from domain import run_guarded
    return run_guarded(_main, argv)


def _main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] in DELEGATED:
            import importlib
            return importlib.import_module(DELEGATED[argv[0]]).main(argv[1:])
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 2
        return args.func(args, args.parser)
    finally:
        _no_reset_code_at_exit()


if __name__ == "__main__":
    sys.exit(main())
