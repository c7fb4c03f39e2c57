"""Periodic and signal-requested checkpoints (the file format, writing and restart: vcc.io.checkpoint).

    install_signal_checkpoint(sim, path)         SIGTERM/SIGINT/SIGUSR1 request a checkpoint (a flag only)
    CheckpointSchedule(every_steps, path)        sim.run(n, callback=schedule, every=1): periodic checkpoints,
                                                 and on a signal a checkpoint on every rank, then a stop

Signals: SIGTERM, SIGINT and SIGUSR1 only set a flag; CheckpointSchedule agrees on it across ranks every
``check_every`` steps, writes the checkpoint and raises CheckpointInterrupt (a SystemExit, status 1). Under
Open MPI send SIGUSR1 to mpiexec (it forwards it to every rank; a SIGTERM to mpiexec kills the ranks at
once), or SIGTERM to the ranks themselves (a batch system's srun does): one rank is enough.
"""
from __future__ import annotations

import os
import signal

from vcc.io.checkpoint import write_checkpoint


class CheckpointInterrupt(SystemExit):
    """Raised on every rank after a signal-requested checkpoint was written: exit status 1, the message
    (naming the file) printed by rank 0 only (``quiet`` on the others)."""

    def __init__(self, message: str, path: str, signum: int, quiet: bool = False):
        super().__init__(1 if quiet else message)
        self.message = message
        self.path = path
        self.signum = signum

    def __str__(self):
        return self.message


# SIGUSR1 too: Open MPI's mpiexec forwards it to every rank, while a SIGTERM to mpiexec kills the ranks
DEFAULT_SIGNALS = tuple(s for s in (signal.SIGTERM, signal.SIGINT, getattr(signal, "SIGUSR1", None)) if s)


class SignalFlag:
    """Set by SIGTERM/SIGINT: a checkpoint is wanted. A second signal of the same run stops at once."""

    def __init__(self, path: str | None):
        self.path = path
        self.signum = None
        self._previous = {}

    def __call__(self, signum, frame):
        if self.signum is not None:
            raise KeyboardInterrupt(f"second signal {signal.Signals(signum).name}: stopping without checkpoint")
        self.signum = signum

    @property
    def requested(self) -> bool:
        return self.signum is not None

    def restore(self) -> None:
        """Put the previous signal handlers back."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous = {}


def install_signal_checkpoint(sim, path: str | None = None, signals=None) -> SignalFlag:
    """On SIGTERM/SIGINT set a flag (sim.checkpoint_signal) that a CheckpointSchedule turns into a checkpoint
    at ``path`` (None: the schedule's path) on every rank, followed by CheckpointInterrupt. Main thread only.
    ``sim`` None: the flag only (a stage that makes its simulation later, e.g. specimen generation, polls it)."""
    if signals is None:
        signals = DEFAULT_SIGNALS
    flag = SignalFlag(None if path is None else os.fspath(path))
    for sig in signals:
        flag._previous[sig] = signal.signal(sig, flag)
    if sim is not None:
        sim.checkpoint_signal = flag
    return flag


class CheckpointSchedule:
    """A run callback (``sim.run(n, callback=schedule, every=1)``): a checkpoint every ``every_steps`` steps,
    and when a signal was caught (install_signal_checkpoint) a checkpoint on every rank, then
    CheckpointInterrupt. The signal flag is agreed by all ranks with one sim.domain.any() every
    ``check_every`` steps (the latency of a stop, in steps). ``path`` may contain ``{step}``."""

    def __init__(self, every_steps: int, path: str, check_every: int = 10):
        if every_steps < 0 or check_every < 1:
            raise ValueError("CheckpointSchedule: every_steps must be >= 0 (0: none) and check_every >= 1")
        self.every_steps = int(every_steps)
        self.path = os.fspath(path)
        self.check_every = int(check_every)
        self.written = []

    def path_at(self, step: int, path: str | None = None) -> str:
        return (path or self.path).format(step=step)

    def __call__(self, sim) -> None:
        step = sim.step_count
        if self.every_steps and step % self.every_steps == 0:
            self.written.append(write_checkpoint(sim, self.path_at(step)))
        flag = getattr(sim, "checkpoint_signal", None)
        if flag is not None and step % self.check_every == 0 and sim.domain.any(flag.requested):
            signums = [s for s in sim.domain.allgather(flag.signum) if s is not None]
            signum = signums[0] if signums else signal.SIGTERM
            path = self.path_at(step, flag.path)
            if not (self.written and self.written[-1] == path and self.every_steps and step % self.every_steps == 0):
                self.written.append(write_checkpoint(sim, path))
            flag.signum = None
            raise CheckpointInterrupt(f"vcc: {signal.Signals(signum).name} at step {step}: checkpoint written to "
                                      f"{path}; continue with vcc.io.checkpoint.restart({path!r}, ...)", path, signum,
                                      quiet=sim.domain.rank != 0)
