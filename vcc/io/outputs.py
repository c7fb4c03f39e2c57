"""The output folder of a run, checked before any work: writable, enough free space, one run at a time.

    out = prepare_out_dir(path)                  created if missing; a probe file proves it is writable
    check_free_space(out, planned_bytes)         refuses when the planned outputs do not fit (names the free space)
    with RunLock(out, job_name): ...             <name>.lock holds pid and host; a second live run is refused
    guarded_write(path, write)                   a failed write (full disk, ...) becomes an OSError naming the
                                                 file and the free space left; the caller keeps going

Why: on a cluster a run that fails at its first write after hours of work loses all of it. Everything a run
can find out about its folder before the first step, it finds out then.
"""
from __future__ import annotations

import errno
import json
import os
import shutil
import socket
import time

LOCK_SUFFIX = ".lock"


def _mb(n: float) -> str:
    return f"{n / 1e6:.1f} MB"


def free_bytes(path: str) -> int:
    """Free bytes [B] for an unprivileged writer on the file system holding ``path`` (its folder)."""
    folder = path if os.path.isdir(path) else (os.path.dirname(os.path.abspath(path)) or ".")
    try:
        return int(shutil.disk_usage(folder).free)
    except OSError:
        return -1


def prepare_out_dir(path: str) -> str:
    """Create ``path`` if missing and prove it writable (a probe file written, fsynced and removed).

    Raises OSError with a message naming the folder and what is wrong (not a folder, not writable, full)."""
    path = os.fspath(path)
    if os.path.exists(path) and not os.path.isdir(path):
        raise OSError(f"output folder {path} exists and is not a folder")
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise OSError(f"output folder {path} cannot be created: {exc.strerror or exc}") from None
    probe = os.path.join(path, f".vcc_probe_{os.getpid()}")
    try:
        with open(probe, "wb") as fh:
            fh.write(b"\0" * 4096)
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as exc:
        raise OSError(f"output folder {path} is not writable: {exc.strerror or exc} "
                      f"({_mb(max(free_bytes(path), 0))} free)") from None
    finally:
        try:
            os.remove(probe)
        except OSError:
            pass
    return path


def check_free_space(path: str, planned_bytes: float, what: str = "the planned outputs") -> int:
    """Refuse (OSError) when ``planned_bytes`` [B] do not fit in the free space of ``path``; returns the free
    bytes. A checkpoint is written beside the previous one before replacing it, so callers count it twice."""
    free = free_bytes(path)
    if free >= 0 and planned_bytes > free:
        raise OSError(f"output folder {path}: {what} need about {_mb(planned_bytes)}, only {_mb(free)} free; "
                      "free some space or give another --out")
    return free


def write_error(path: str, exc: BaseException) -> OSError:
    """An OSError naming the file, the reason and the free space left where it was written."""
    reason = f"{type(exc).__name__}: {exc}"
    if isinstance(exc, OSError) and exc.errno == errno.ENOSPC or "No space left" in str(exc):
        reason = "no space left on the device"     # h5py reports ENOSPC inside a longer message
    err = OSError(f"{path} could not be written: {reason} ({_mb(max(free_bytes(path), 0))} free in "
                  f"{os.path.dirname(os.path.abspath(path))})")
    err.errno = getattr(exc, "errno", None)
    return err


def guarded_write(path: str, write, *args, **kwargs):
    """``write(*args, **kwargs)`` (which writes ``path``); an OSError (or h5py's RuntimeError on a failed
    flush) becomes write_error(path, ...), and a half-written ``path + '.tmp'`` is removed."""
    try:
        return write(*args, **kwargs)
    except (OSError, RuntimeError) as exc:
        tmp = os.fspath(path) + ".tmp"
        if os.path.exists(tmp):
            try:
                os.remove(tmp)
            except OSError:
                pass
        raise write_error(path, exc) from exc


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class RunLockError(OSError):
    """Another live run holds the lock of this job in this folder."""


class RunLock:
    """``<out>/<name>.lock``: one run of a job per output folder. The file holds the pid, the host and the start
    time; a lock left by a dead process on this host is taken over (its pid is gone); one held by a live
    process, or by another host (which this host cannot check), is refused naming both."""

    def __init__(self, out_dir: str, name: str):
        self.path = os.path.join(os.fspath(out_dir), f"{name}{LOCK_SUFFIX}")
        self.held = False

    def _holder(self) -> dict:
        try:
            with open(self.path) as fh:
                return json.load(fh)
        except (OSError, ValueError):
            return {}

    def acquire(self) -> "RunLock":
        me = {"pid": os.getpid(), "host": socket.gethostname(),
              "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                h = self._holder()
                stale = h.get("host") == me["host"] and isinstance(h.get("pid"), int) and not _pid_alive(h["pid"])
                if stale:
                    os.remove(self.path)
                    continue
                raise RunLockError(f"{self.path}: another run of this job writes to this folder (pid "
                                   f"{h.get('pid', '?')} on host {h.get('host', '?')}, started "
                                   f"{h.get('started', '?')}); wait for it, give another --out, or remove the "
                                   "lock file if that run is dead") from None
            with os.fdopen(fd, "w") as fh:
                json.dump(me, fh)
            self.held = True
            return self
        raise RunLockError(f"{self.path}: could not take the lock")

    def release(self) -> None:
        if self.held:
            self.held = False
            try:
                if self._holder().get("pid") == os.getpid():
                    os.remove(self.path)
            except OSError:
                pass

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
        return False
