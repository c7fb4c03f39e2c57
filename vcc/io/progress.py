"""Progress of a long run (rank 0 only): stage, fraction, depth and qc, elapsed time and an ETA.

On a terminal: one line redrawn in place. On anything else (a batch log, a pipe, mpiexec's forwarding, which
hands the ranks a pty but passes on only whole lines): one
plain line every ``every`` seconds (default 60), each ended and flushed, so a log reads line by line and
mpiexec forwards it at once (a carriage-return line without an end is held until the stage ends).

The ETA is the stage's remaining fraction over its recent rate (the last quarter of the stage's time, at least
10 s), or over the rate since the stage's first report when that is slower: a stage that slows down (radius
expansion takes smaller steps as the packing fills) is not promised an early end.
"""
from __future__ import annotations

import os
import sys
import time

DEFAULT_EVERY = 60.0      # [s] between plain lines on a non-terminal
# stages whose total is a step budget they usually stop short of (consolidation ends when it converges): their
# ETA is an upper bound and says so
UPPER_BOUND_STAGES = ("consolidate",)


def under_mpi_launcher() -> bool:
    """Whether mpiexec (or srun) started this process: Open MPI gives the ranks a pty, so stdout says it is a
    terminal, but mpiexec forwards only whole lines -- a redrawn line would appear when the stage ends."""
    return any(k in os.environ for k in ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK", "SLURM_STEP_ID"))


class ProgressBar:
    """Callable ``progress(stage, done, total, info=None)`` as the run stages call it.

    ``info`` may carry stresses (consolidation: ({wall: stress}, unbalanced ratio)) or a dict with
    ``depth`` [m] and ``qc`` [Pa] (penetration). ``plain``: None -> plain lines unless the stream is a terminal.
    ``every`` [s]: the interval of plain lines. ``beat``: optional callable(stage) on every call (a watchdog).
    """

    def __init__(self, enabled: bool = True, stream=None, width: int = 24, min_interval: float = 0.5,
                 every: float = DEFAULT_EVERY, plain: bool | None = None, beat=None, clock=time.perf_counter):
        if not every > 0:
            raise ValueError(f"progress interval = {every!r} is not allowed: must be > 0 [s]")
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stdout
        if plain is None:
            isatty = getattr(self.stream, "isatty", None)
            plain = not (callable(isatty) and isatty()) or under_mpi_launcher()
        self.plain = plain
        self.width = width
        self.min_interval = min_interval
        self.every = float(every)
        self.beat = beat
        self.clock = clock
        self.t0 = clock()
        self.stage = None
        self.stage_t0 = self.t0
        self.history = []          # (time, fraction) of this stage
        self.last = 0.0
        self.lines = 0

    def eta(self, now: float, frac: float) -> float:
        """Seconds left in the stage [s] (NaN before two reports with progress between them)."""
        if frac >= 1.0:
            return 0.0
        if len(self.history) < 2:
            return float("nan")
        t_first, f_first = self.history[0]
        window = max(10.0, 0.25 * (now - t_first))
        t_old, f_old = next(((t, f) for t, f in self.history if now - t <= window), self.history[0])
        if now - t_old <= 0 or frac <= f_old:
            t_old, f_old = self.history[0]
        rates = [(frac - f) / (now - t) for t, f in ((t_old, f_old), (t_first, f_first)) if now > t and frac > f]
        if not rates:
            return float("nan")
        return (1.0 - frac) / min(rates)

    def __call__(self, stage, done, total, *info):
        if self.beat is not None:
            self.beat(stage)
        if not self.enabled:
            return
        now = self.clock()
        frac = min(1.0, max(0.0, done / total)) if total else 0.0
        new_stage = stage != self.stage
        if new_stage:
            if self.stage is not None and not self.plain:
                self.stream.write("\n")
            self.stage, self.stage_t0, self.history = stage, now, []
        self.history.append((now, frac))
        if len(self.history) > 4096:          # keep it bounded: thin the old half
            self.history = self.history[:1] + self.history[1:2048:2] + self.history[2048:]
        gap = self.every if self.plain else self.min_interval
        if not new_stage and now - self.last < gap and done < total:
            return
        self.last = now
        bar = "#" * int(round(frac * self.width))
        head = f"[{stage:11s}]" if not self.plain else f"vcc: {stage:11s}"
        line = f"{head} |{bar:<{self.width}s}| {100 * frac:5.1f} %"
        if info:
            x = info[0]
            if isinstance(x, dict) and "depth" in x:
                line += f"  depth {x['depth'] * 100:6.2f} cm  qc {x.get('qc', float('nan')) / 1e6:7.3f} MPa"
            elif isinstance(x, dict):
                line += "  " + " ".join(f"{k} {v / 1e3:.1f}" for k, v in list(x.items())[:4]) + " kPa"
                if len(info) > 1:
                    line += f"  unbal {info[1]:.1e}"
        eta = self.eta(now, frac)
        bound = "<= " if stage in UPPER_BOUND_STAGES else ""
        line += f"  {now - self.t0:6.0f} s" + (f"  stage ETA {bound}{eta:5.0f} s" if eta == eta else "")
        if self.plain:
            self.stream.write(line[:170] + "\n")
        else:
            self.stream.write("\r" + line[:170].ljust(110))
        self.stream.flush()
        self.lines += 1

    def close(self):
        if self.enabled and self.stage is not None and not self.plain:
            self.stream.write("\n")
            self.stream.flush()
