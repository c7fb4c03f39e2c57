"""A watchdog for a stalled run: no progress for ``timeout`` seconds -> a message naming the rank and the stage,
an optional last-state dump, the Python stacks, and an abort of every rank.

Why: under MPI a rank that stops (a hung file system, a kernel that never returns, a node gone half dead) leaves
the others spinning in a collective at 100 % CPU forever. The ranks waiting in a collective still run their
watchdog thread (mpi4py releases the GIL while it waits), so the job ends even when the stalled rank itself
cannot.

    dog = Watchdog(timeout=1800.0).start()
    dog.beat("penetrate")          # from the progress callbacks of every rank
    dog.stop()
"""
from __future__ import annotations

import faulthandler
import os
import sys
import threading
import time

STALL_EXIT_STATUS = 3


def _rank_size():
    try:
        from mpi4py import MPI
    except ImportError:
        return 0, 1
    return MPI.COMM_WORLD.rank, MPI.COMM_WORLD.size


def _abort(status: int) -> None:
    rank, size = _rank_size()
    if size > 1:
        from mpi4py import MPI
        MPI.COMM_WORLD.Abort(status)
    os._exit(status)


class Watchdog:
    """A daemon thread that aborts the run when ``beat()`` has not been called for ``timeout`` seconds.

    timeout [s] > 0; poll [s]: how often it looks (default timeout/10, at most 10 s); on_stall(message): called
    first (e.g. a per-rank state dump; exceptions in it are reported, not raised); abort(status): default
    MPI Abort of every rank (os._exit on one rank); stream: where the message goes (stderr)."""

    def __init__(self, timeout: float, on_stall=None, abort=None, poll: float | None = None, stream=None):
        if not (isinstance(timeout, (int, float)) and timeout > 0):
            raise ValueError(f"watchdog timeout = {timeout!r} is not allowed: must be > 0 [s]")
        self.timeout = float(timeout)
        self.poll = float(poll) if poll is not None else min(10.0, self.timeout / 10.0)
        self.on_stall = on_stall
        self.abort = abort or _abort
        self.stream = stream
        self.rank, self.size = _rank_size()
        self.stage = "start"
        self.last = time.monotonic()
        self.fired = None
        self._stop = threading.Event()
        self._thread = None

    def beat(self, stage: str | None = None) -> None:
        """Progress was made (in ``stage``)."""
        self.last = time.monotonic()
        if stage is not None:
            self.stage = stage

    def start(self) -> "Watchdog":
        self._thread = threading.Thread(target=self._watch, name="vcc-watchdog", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)

    def message(self, idle: float) -> str:
        return (f"vcc: watchdog: rank {self.rank} of {self.size}: no progress for {idle:.0f} s in stage "
                f"{self.stage!r} (limit {self.timeout:.0f} s); a rank waiting in a collective means another rank "
                "stalled; aborting every rank")

    def _watch(self) -> None:
        while not self._stop.wait(self.poll):
            idle = time.monotonic() - self.last
            if idle > self.timeout:
                self._fire(idle)
                return

    def _fire(self, idle: float) -> None:
        msg = self.message(idle)
        self.fired = msg
        stream = self.stream or sys.stderr
        stream.write(msg + "\n")
        stream.flush()
        if self.on_stall is not None:
            try:
                self.on_stall(msg)
            except Exception as exc:  # noqa: BLE001 - the abort must come whatever the dump does
                stream.write(f"vcc: watchdog: rank {self.rank}: the state dump failed: {type(exc).__name__}: {exc}\n")
        try:
            faulthandler.dump_traceback(file=stream if hasattr(stream, "fileno") else sys.stderr, all_threads=True)
        except (ValueError, OSError, AttributeError):
            pass
        stream.flush()
        self.abort(STALL_EXIT_STATUS)
