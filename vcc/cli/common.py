"""What the subcommands share: argument types, the job-file lookup, MPI helpers and error printing."""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
JOBS_DIR = REPO_ROOT / "jobs"
DEFAULT_PACKING = REPO_ROOT.parent / "shared" / "bench" / "pack20k.npz"


def int_at_least(minimum: int, what: str):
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


def seconds_at_least(minimum: float, what: str):
    """argparse type: a number of seconds >= minimum (finite), with an error that says what is allowed."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"invalid number of seconds {text!r}") from None
        if not (value >= minimum and value < float("inf")) or (minimum == 0 and value < 0):
            raise argparse.ArgumentTypeError(f"must be {what}, not {text}")
        return value
    return parse


positive_int = int_at_least(1, "a positive integer")
non_negative_int = int_at_least(0, "an integer >= 0")


def error(command: str, message) -> int:
    """Print ``vcc COMMAND: error: MESSAGE`` on stderr; return the bad-input exit code 2."""
    print(f"vcc {command}: error: {message}", file=sys.stderr)
    return 2


def comm():
    """MPI.COMM_WORLD, or None without mpi4py (an optional dependency)."""
    try:
        from mpi4py import MPI
    except ImportError:
        return None
    return MPI.COMM_WORLD


def idle_barrier(world) -> None:
    """Wait for every rank without spinning (a spinning rank would steal a core from a timed LAMMPS run)."""
    if world is None or world.size == 1:
        return
    req = world.Ibarrier()
    while not req.Test():
        time.sleep(0.02)


def resolve_job_path(name) -> Path:
    """A job file from a path or a name in jobs/ ('small_chamber' or 'small_chamber.toml')."""
    path = Path(name)
    if path.is_file():
        return path
    if path.is_dir():
        raise OSError(f"{path}: is a folder, not a job file (give the .toml file in it)")
    for cand in (JOBS_DIR / name, JOBS_DIR / f"{name}.toml"):
        if cand.is_file():
            return cand
    raise OSError(f"job file not found: {name} (nor {JOBS_DIR}/{name}[.toml])")


def load_chamber_job(name):
    """A chamber job from a path or a name in jobs/ (None: the embedded small chamber)."""
    from vcc.chamber import job as chamber_job   # the chamber stack, only for the commands that use it

    if name is None:
        return chamber_job.embedded_small_job()
    return chamber_job.load_job(resolve_job_path(name))


def chamber_job_or_error(name, command: str):
    """The job of ``name`` (see load_chamber_job), or None after printing the error naming the key."""
    try:
        return load_chamber_job(name)
    except (ValueError, OSError) as exc:
        error(command, exc)
        return None


def output_folder(path, create: bool = True) -> Path:
    """The output folder ``path``, created (with its parents) when ``create``; OSError with a message naming
    it when it is a file, cannot be made or is not writable -- checked before any work, so that a run never
    loses its results to a bad --out."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OSError(f"--out {p}: is a file, not a folder")
    probe = p
    while not probe.exists():          # the first existing ancestor decides whether the folder can be made
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise OSError(f"--out {p}: cannot be made: {probe} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OSError(f"--out {p}: cannot write in {probe} (permission denied)")
    if create:
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OSError(f"--out {p}: cannot make the folder: {exc.strerror or exc}") from None
    return p
