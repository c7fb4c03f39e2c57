"""The ``vcc`` command: dispatch only. Each subcommand is one module of vcc.cli with a ``main(argv)``:

    vcc run [JOB]          a chamber job end to end (vcc.chamber.run): generate, consolidate, penetrate, results, pictures;
                           no JOB: the embedded small chamber; ``vcc run demo``: pour and settle ~2,000 spheres
    vcc study STUDY.toml   a base job and a matrix of cases, run one after another (vcc.chamber.study); --slurm
    vcc check JOB          validate a job; particle count, memory, time estimate
    vcc consolidate JOB    generate and consolidate only
    vcc bench [...]        the standard benchmark (vcc.tools.bench), one JSON object on stdout; --lammps: side by side
    vcc robertson FILE     Robertson soil-behaviour-type classification of a CPT (vcc.analysis.robertson)
    vcc triaxial JOB       drained triaxial test and the rotation series (vcc.element.triaxial)
    vcc calibrate CSV      fit mu (and a, b) to a measured triaxial curve (vcc.element.calibrate)
    vcc diagnose DATA...   misfit, cause, extension and gain against measured data (vcc.diagnose)
"""
from __future__ import annotations

import argparse
import atexit
import importlib
import sys

from domain import run_guarded

from vcc import __version__
from vcc.cli.common import DEFAULT_PACKING  # noqa: F401  (where `vcc bench` looks by default; tests read it here)

# subcommand -> (module, one-line help). The module is imported only when its command runs: `vcc bench` must
# not pay for matplotlib, and `vcc --help` for numba.
COMMANDS = {
    "run": ("vcc.cli.run", "run a chamber job end to end (no JOB: the embedded small chamber)"),
    "study": ("vcc.cli.study", "run a study: a base job and a matrix or list of cases (--slurm: a job array)"),
    "check": ("vcc.cli.check", "validate a job file; print particles, memory, dt and time estimate"),
    "consolidate": ("vcc.cli.consolidate", "generate a job's specimen and consolidate it (BC1-BC4)"),
    "bench": ("vcc.cli.bench", "time the standard benchmark; one JSON object on stdout"),
    "robertson": ("vcc.cli.robertson", "Robertson soil-behaviour-type classification of a CPT (CSV or results .h5)"),
    "triaxial": ("vcc.cli.triaxial", "drained triaxial element test (TOML job; --series: the rotation presets)"),
    "calibrate": ("vcc.cli.calibrate", "fit the sliding friction (and the rolling law) to a measured triaxial curve"),
    "diagnose": ("vcc.cli.diagnose", "what the simulation gets wrong against measured data, why, and the gain"),
}


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser: --help, --version and the list of subcommands (each parses its own arguments)."""
    p = argparse.ArgumentParser(prog="vcc", description="DEM of cone penetration tests in a virtual "
                                "calibration chamber of sand.")
    p.add_argument("--version", action="version", version=f"vcc {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_) in COMMANDS.items():
        sub.add_parser(name, help=help_, add_help=False)
    return p


def _no_reset_code_at_exit() -> None:
    """numba initialises colorama when it compiles, and colorama writes ESC[0m to stdout at exit when stdout
    is a terminal - which it is under mpiexec (a pty), so the JSON of ``mpiexec ... vcc bench | ...`` would get
    a trailing escape code. Drop that exit hook."""
    mod = sys.modules.get("colorama.initialise")
    if mod is not None and hasattr(mod, "reset_all"):
        atexit.unregister(mod.reset_all)


def main(argv=None) -> int:
    return run_guarded(_main, argv)


def _main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] in COMMANDS:
            return importlib.import_module(COMMANDS[argv[0]][0]).main(argv[1:])
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
        return 2
    finally:
        _no_reset_code_at_exit()


if __name__ == "__main__":
    sys.exit(main())
