"""A one-line progress bar for long runs: stage, fraction, depth and qc, elapsed time and ETA (rank 0 only)."""
from __future__ import annotations

import sys
import time


class ProgressBar:
    """Callable ``progress(stage, done, total, info=None)`` as the run stages call it.

    ``info`` may carry stresses (consolidation: ({wall: stress}, unbalanced ratio)) or a dict with
    ``depth`` [m] and ``qc`` [Pa] (penetration). The ETA is extrapolated from the stage's own rate.
    """

    def __init__(self, enabled: bool = True, stream=None, width: int = 24, min_interval: float = 0.5):
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stdout
        self.width = width
        self.min_interval = min_interval
        self.t0 = time.perf_counter()
        self.stage = None
        self.stage_t0 = self.t0
        self.last = 0.0
        self.lines = 0

    def __call__(self, stage, done, total, *info):
        if not self.enabled:
            return
        now = time.perf_counter()
        if stage != self.stage:
            if self.stage is not None:
                self.stream.write("\n")
            self.stage, self.stage_t0 = stage, now
        elif now - self.last < self.min_interval and done < total:
            return
        self.last = now
        frac = min(1.0, max(0.0, done / total)) if total else 0.0
        bar = "#" * int(round(frac * self.width))
        line = f"\r[{stage:11s}] |{bar:<{self.width}s}| {100 * frac:5.1f} %"
        if info:
            x = info[0]
            if isinstance(x, dict) and "depth" in x:
                line += f"  depth {x['depth'] * 100:6.2f} cm  qc {x.get('qc', float('nan')) / 1e6:7.3f} MPa"
            elif isinstance(x, dict):
                line += "  " + " ".join(f"{k} {v / 1e3:.1f}" for k, v in list(x.items())[:4]) + " kPa"
                if len(info) > 1:
                    line += f"  unbal {info[1]:.1e}"
        elapsed = now - self.stage_t0
        eta = elapsed * (1.0 - frac) / frac if frac > 1e-3 else float("nan")
        line += f"  {now - self.t0:6.0f} s" + (f"  ETA {eta:5.0f} s" if eta == eta else "")
        self.stream.write(line[:170].ljust(110))
        self.stream.flush()
        self.lines += 1

    def close(self):
        if self.enabled and self.stage is not None:
            self.stream.write("\n")
            self.stream.flush()
