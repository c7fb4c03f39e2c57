"""Checkpoints of a chamber job on schedule (``[run] checkpoint_every`` steps), and the newest one to resume.

Every stage (generation, consolidation, penetration) calls ``JobCheckpoints.maybe(sim, stage)`` at its own
safe points (a stage's loop boundary, where its progress is a small record); a checkpoint is written when
the step count has crossed a multiple of ``checkpoint_every`` since the last one, to
``<out>/<name>_checkpoint_<step>.h5`` through vcc.io.checkpoint.write_checkpoint (temp file, fsync, rename:
a kill during a write leaves the previous file intact). The stage record (which stage, its loop state and
series so far) travels in the file. The two newest are kept. ``newest_checkpoint`` finds the newest file
that reads back valid (complete, SHA-256 intact); a damaged one is skipped with the reason.

A SIGKILL loses at most ``checkpoint_every`` steps (plus the few steps to the stage's next safe point: a
check interval of the consolidation, one step of the penetration, one stage of the radius expansion).
"""
from __future__ import annotations

import glob
import os
import re

from vcc.io.checkpoint import read_checkpoint, write_checkpoint

KEEP = 2


def checkpoint_path(out_dir: str, name: str, step: int) -> str:
    return os.path.join(out_dir, f"{name}_checkpoint_{int(step):012d}.h5")


def _listed(out_dir: str, name: str):
    pat = re.compile(re.escape(name) + r"_checkpoint_(\d{12})\.h5$")
    out = []
    for p in glob.glob(os.path.join(glob.escape(out_dir), f"{glob.escape(name)}_checkpoint_*.h5")):
        m = pat.search(os.path.basename(p))
        if m:
            out.append((int(m.group(1)), p))
    return sorted(out)


class JobCheckpoints:
    """The schedule of one run: ``every`` steps (0: never), files in ``out_dir`` named after the job."""

    def __init__(self, out_dir: str, name: str, every: int, start_step: int = 0):
        self.out_dir, self.name, self.every = out_dir, name, int(every)
        self.last = int(start_step)
        self.written = []

    def due(self, sim) -> bool:
        return self.every > 0 and sim.step_count // self.every > self.last // self.every

    def maybe(self, sim, stage) -> str | None:
        """Collective: write a checkpoint with ``stage`` (a dict, or a callable returning it: built only
        when due) if one is due; returns its path or None."""
        if not self.due(sim):
            return None
        return self.write(sim, stage)

    def write(self, sim, stage) -> str:
        if callable(stage):
            stage = stage()
        path = write_checkpoint(sim, checkpoint_path(self.out_dir, self.name, sim.step_count), stage=stage)
        self.last = sim.step_count
        self.written.append(path)
        if sim.domain.rank == 0:          # keep the newest KEEP (a resume needs one valid file)
            for _, old in _listed(self.out_dir, self.name)[:-KEEP]:
                try:
                    os.remove(old)
                except OSError:
                    pass
        return path


def newest_checkpoint(out_dir: str, name: str, verbose: bool = False):
    """(path, vcc.io.checkpoint.Checkpoint) of the newest valid checkpoint of job ``name`` in ``out_dir``
    carrying a stage record, or (None, None)."""
    for _, path in reversed(_listed(out_dir, name)):
        try:
            ck = read_checkpoint(path, data=False)    # checked in full, no per-particle array kept
        except (OSError, ValueError) as exc:
            if verbose:
                print(f"vcc: skipping {path}: {exc}")
            continue
        if ck.stage is not None:
            return path, ck
    return None, None
