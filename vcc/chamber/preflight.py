"""Before any step of a chamber job: one job on every rank, an output folder that exists, is writable and has
room for the planned outputs, a safe job name, and the run's lock (vcc.io.outputs).

Why here and not at the first write: on a cluster the first write comes after hours of work.
"""
from __future__ import annotations

import hashlib
import json
import os
import tomllib

from domain import make_domain

from vcc.chamber.checkpoints import KEEP
from vcc.chamber.job import check_file_name, dumps_job, job_from_dict, with_legacy_values
from vcc.chamber.estimate import estimate
from vcc.io.outputs import RunLock, check_free_space, prepare_out_dir
from vcc.units import JobError


# measured on the tiny chamber (3,006 grains): a checkpoint 449 B per particle after consolidation, 558 B with
# the cone in; the results file 347 B per particle (three gzip'd snapshots); the VTK particles 107 B; the
# pictures 0.9 MB. Rounded up, so that the check refuses only what cannot fit.
CHECKPOINT_BYTES_PER_PARTICLE = 600
RESULTS_BYTES_PER_PARTICLE = 500          # results + VTK particles
PICTURE_BYTES = 2e6


def planned_output_bytes(job, n_particles: int | None = None) -> float:
    """Free space [B] a run of ``job`` needs in its folder: two checkpoints (consolidated, final), each written
    beside the old one before the rename; with ``run.checkpoint_every`` the scheduled ones too (the KEEP newest
    and the next one, written before the oldest is removed); the results with three particle snapshots, VTK
    and pictures."""
    if n_particles is None:
        n_particles = estimate(job).particles
    ck = CHECKPOINT_BYTES_PER_PARTICLE * n_particles
    n_ck = 3.0 + (KEEP + 1 if job.run.checkpoint_every else 0)
    return n_ck * ck + RESULTS_BYTES_PER_PARTICLE * n_particles + PICTURE_BYTES


def job_digest(job) -> str:
    """SHA-256 of the job as TOML: ranks compare it before any work."""
    return hashlib.sha256(dumps_job(job).encode()).hexdigest()


def same_job(job_toml: str, job) -> bool:
    """Whether a job recorded as TOML text (a results file's, a study record's) is ``job``: compared key by key
    once read with today's schema, so a key added since at a default that does what the old code did does not
    make an old record another job -- the digest of the text would. A key whose addition changed what a run does
    (vcc.chamber.job.LEGACY_VALUES: graded zones, periodic sector faces) takes the value the old code ran with
    where the text lacks it. A text today's schema refuses is another job."""
    try:
        data = tomllib.loads(job_toml)
        return job_from_dict(with_legacy_values(data)).to_dict() == job.to_dict()
    except (JobError, ValueError, tomllib.TOMLDecodeError):
        return False


def agree_job(job, domain) -> None:
    """Collective: every rank must hold the same job (a job file edited between the ranks' reads, or a rank
    given another file, would give mixed physics). Raises ValueError on every rank naming the ranks that differ."""
    digests = domain.allgather(job_digest(job))
    odd = [r for r, d in enumerate(digests) if d != digests[0]]
    if odd:
        raise ValueError(f"job {job.name!r}: rank(s) {', '.join(map(str, odd))} hold a different job than rank 0 "
                         f"(SHA-256 {digests[odd[0]][:12]} vs {digests[0][:12]}): every rank must read the same "
                         "job file; nothing was run")


def preflight(job, out_dir: str, domain, lock: bool = True):
    """Collective, before any step: the ranks hold one job; the output folder exists (created), is writable and
    has room for the planned outputs; no other live run holds this job's lock there. Raises the same error on
    every rank (OSError or ValueError); returns the RunLock (rank 0) or None."""
    check_file_name(job.name)
    agree_job(job, domain)
    held, error = None, None
    if domain.rank == 0:
        try:
            prepare_out_dir(out_dir)
            check_free_space(out_dir, planned_output_bytes(job), f"the outputs of job {job.name!r}")
            if lock:
                held = RunLock(out_dir, job.name).acquire()
        except (OSError, ValueError) as exc:
            error = f"{type(exc).__name__}:{exc}"
    errors = [e for e in domain.allgather(error) if e]
    if errors:
        if held is not None:
            held.release()
        kind, _, msg = errors[0].partition(":")
        raise (ValueError if kind == "ValueError" else OSError)(msg)
    return held


def domain_of(domain):
    if domain is None:
        domain = make_domain(None)
    return domain


def write_json(path: str, obj) -> None:
    """JSON written to a temporary file and renamed: never half a summary under the real name."""
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(obj, fh, indent=1, default=float)
    os.replace(tmp, path)
