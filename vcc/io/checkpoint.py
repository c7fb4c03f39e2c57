"""Checkpoint and restart in HDF5: a restart continues bit for bit like the uninterrupted run, on any rank count.

    write_checkpoint(sim, path)                  collective; rank 0 writes one file, atomically
    read_checkpoint(path) -> Checkpoint          validated in full (or ValueError), never half read
    restart(path, contact, settings, ...)        -> Simulation continuing from the file
(periodic and signal-requested checkpoints: vcc.io.signals)

What is saved (one file, whatever the number of ranks that wrote it):
  /particles   every particle ordered by global id: the fields with the role "restart" in the one field
               schema (vcc.engine.state.SCHEMA): gid, x, v, w, radius, mass, inertia (after density
               scaling), mu_r, psi, zone, x0 (position at the last neighbour build, so the next build comes
               at the same step), rotation, f_int, t_int (the fixed-point contact force and torque of the last
               force evaluation: the first half kick after a restart uses them), wall_ht, wall_hr (wall
               contact history, (N, n_walls, 3)); each with its unit
  /contacts    the pair contact history: key = (gid_lo << 32) | gid_hi, ht, hr; one row per pair (a pair
               held by two ranks is kept once); pairs whose history is all +0.0 (candidates not touching)
               are left out, as a rebuild gives them +0.0 anyway
  /walls/<k>   class, name, velocity, normal_speed, friction, the kind's GEOMETRY (point, normal or axis,
               radius, span, ...: vcc.engine.walls, whose registry WALL_KINDS this module reads), the last
               reading (force, stiffness, contacts, normal force: a servo reads it at the next step) and, if
               the wall's controller has state()/set_state(), its state as JSON
  attributes   format name and version, step, time, rebuilds, contacts, ranks that wrote it, RunSettings and
               the contact model (JSON), the packed contact parameters (particles' and each wall's), the
               box, units, a SHA-256 of all datasets, and -- written last, after a flush -- complete = 1

Controller protocol: a wall controller (any callable (wall, reading, dt) -> normal speed) that keeps state
between steps (an integral term, a stage counter, ...) makes it survive a restart by defining
``state() -> dict`` (JSON-serialisable: numbers, strings, lists, dicts; floats round-trip exactly) and
``set_state(dict)``. A controller without them is assumed stateless. Controllers are code, not data: the
restart gets them from the walls (or the walls factory) it is given.

Exactness: a restart rebuilds the neighbour list from x0 (the positions at the last build, as the
uninterrupted run did), carries the saved history into it, then puts the current positions back without
wrapping them; forces are not re-evaluated (a force evaluation, even with dt = 0, re-projects the tangential
history into the tangent plane and moves its last bits), the saved fixed-point forces and wall readings are
restored instead.
"""
from __future__ import annotations

import dataclasses
import errno
import hashlib
import json
import math
import os
import warnings
from dataclasses import dataclass, field

import h5py
import numpy as np

from domain import Box, make_domain

from vcc import __version__
from domain.rotation import KEY_GID_MASK
from vcc.engine.neighbor import canonical_history, pair_keys
from vcc.engine.particles import Particles
from vcc.engine.simulation import RunSettings, Simulation
from vcc.engine.state import FIELDS as STATE_FIELDS
from vcc.engine.state import RESTART, fields_with
from vcc.engine.walls import RECORD_UNITS, WALL_KINDS, WallReading
from vcc.io.outputs import free_bytes, write_error

FORMAT = "vcc-checkpoint"
VERSION = 1

# per-particle datasets: the restart fields of the one schema (per-wall ones have (n_walls,) + shape)
PARTICLE_FIELDS = fields_with(RESTART)
# datasets added after version 1 files were first written: absent means zero
OPTIONAL_DATASETS = {"particles/rotation", "particles/turns"}
CONTACT_FIELDS = {"key": ((), np.int64, "1: (gid_lo << 32) | (copy difference << 29) | gid_hi"),
                  "ht": ((3,), np.float64, "m"), "hr": ((3,), np.float64, "N m")}


# ---------------------------------------------------------------------------------------------- writing
def _describe(obj):
    """JSON-able echo of a (nested) dataclass, with class names."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {"class": type(obj).__name__}
        for f in dataclasses.fields(obj):
            out[f.name] = _describe(getattr(obj, f.name))
        return out
    if isinstance(obj, (list, tuple)):
        return [_describe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    return repr(obj)


def _json(obj) -> str:
    return json.dumps(obj, default=lambda o: o.tolist() if hasattr(o, "tolist") else repr(o))


def _digest(datasets: dict) -> str:
    """SHA-256 of every dataset (name, dtype, shape, bytes), in name order. The datasets may be arrays or
    open HDF5 datasets: they are hashed in slices of CHUNK_ROWS rows, so a file's digest needs no more memory
    than one slice."""
    h = hashlib.sha256()
    for name in sorted(datasets):
        a = datasets[name]
        shape = tuple(a.shape)
        h.update(f"{name}:{np.dtype(a.dtype).str}:{shape};".encode())
        if not shape:
            h.update(np.ascontiguousarray(a[()]).tobytes())
            continue
        for lo in range(0, shape[0], CHUNK_ROWS):
            h.update(np.ascontiguousarray(a[lo:lo + CHUNK_ROWS]).tobytes())
    return h.hexdigest()


# attributes left out of the state digest: the digests themselves and the completeness marker (set after)
_UNHASHED_ATTRS = ("sha256", "sha256_state", "complete")


def _attr_bytes(v) -> bytes:
    if isinstance(v, bytes):
        return b"s:" + v
    if isinstance(v, str):
        return b"s:" + v.encode()
    a = np.asarray(v)
    return f"{a.dtype.str}:{a.shape}:".encode() + a.tobytes()


def state_digest(f) -> str:
    """SHA-256 of everything a restart reads besides the datasets: every attribute of the file (step, time,
    settings, contact and wall parameters, box, job, ...) and of each wall (position, normal, velocity, servo
    state, last reading), with the datasets' digest. Written and checked on the open HDF5 file, so both sides
    see the same types."""
    h = hashlib.sha256()
    for group in [f] + ([f["walls"][k] for k in sorted(f["walls"], key=int)] if "walls" in f else []):
        h.update(f"[{group.name}]".encode())
        for key in sorted(group.attrs):
            if group.name == "/" and key in _UNHASHED_ATTRS:
                continue
            h.update(key.encode() + b"=" + _attr_bytes(group.attrs[key]) + b";")
    h.update(_attr_bytes(f.attrs.get("sha256", "")))
    return h.hexdigest()


def _wall_record(wall) -> dict:
    """The wall's record() (its kind's serialisation), its last reading and its controller's state."""
    if type(wall).__name__ not in WALL_KINDS:
        raise TypeError(f"a checkpoint cannot save a wall of class {type(wall).__name__}: "
                        f"only {', '.join(WALL_KINDS)}")
    rec = wall.record()
    r = wall.reading
    if r is not None:
        rec["reading_force"] = np.asarray(r.force, float)
        rec["reading_stiffness"] = float(r.stiffness)
        rec["reading_contacts"] = int(r.contacts)
        rec["reading_normal_force"] = float(r.normal_force)
    c = wall.controller
    rec["has_controller"] = c is not None
    if c is not None:
        rec["controller_class"] = type(c).__name__
        if callable(getattr(c, "state", None)):
            rec["controller_state"] = _json(c.state())
    return rec


def _local_part(sim) -> dict:
    """This rank's owned particles ordered by gid and its pair history (pairs with any non-zero history bit)
    ordered by key: O(owned) memory."""
    s = sim.state
    n = s.n_local
    order = np.argsort(s.gid[:n], kind="stable")
    part = {name: np.ascontiguousarray(getattr(s, name)[:n][order]) for name in PARTICLE_FIELDS}
    m = sim.n_pairs
    copy = sim.copy_index()
    keys = pair_keys(sim.pair_p, sim.pair_q, m, s.gid, copy, sim.order)
    # stored in the lower-id partner's copy-0 frame (vcc.engine.neighbor): the same pair seen from another copy
    # (rotationally periodic runs) is then one row; without rotational periodicity these are ht and hr
    ht, hr = canonical_history(sim.pair_p, sim.pair_q, m, s.gid, copy, sim.order, sim.ht, sim.hr)
    # bitwise test: -0.0 is kept (a rebuild would give +0.0)
    live = (ht.view(np.int64) != 0).any(axis=1) | (hr.view(np.int64) != 0).any(axis=1)
    keys, ht, hr = keys[live], ht[live], hr[live]
    order = np.argsort(keys, kind="stable")
    part["key"], part["ht"], part["hr"] = keys[order], ht[order], hr[order]
    return part


def _gather(domain, obj):
    """Everything to rank 0 (a list over ranks there, None elsewhere); allgather where no comm is exposed."""
    comm = getattr(domain, "comm", None)
    if comm is not None and getattr(domain, "size", 1) > 1:
        return comm.gather(obj, root=0)
    out = domain.allgather(obj)
    return out if domain.rank == 0 else None


# Rows of particles per message to the writing rank (and per slice read or hashed): what bounds the memory of
# a checkpoint write beyond a rank's own particles. 2^16 rows of ~0.2-0.4 kB: ~25 MB.
CHUNK_ROWS = 1 << 16
# instruments (tests read them): the most particle rows rank 0 received at once in the last write, and the
# most particle rows this process held from a checkpoint file at once (a read of every array counts them all)
last_write_peak_rows = 0
read_peak_rows = 0


def _held(rows: int) -> None:
    global read_peak_rows
    read_peak_rows = max(read_peak_rows, int(rows))


def _chunks(domain, gid: np.ndarray):
    """The global gid ranges [lo, hi) of the write, each holding at most CHUNK_ROWS particles (bins of
    CHUNK_ROWS consecutive ids: ids are unique), with their particle counts; empty ranges are skipped.
    Collective; every rank gets the same list."""
    g_max = int(domain.max(float(gid[-1]) if len(gid) else -1.0))
    n_bins = g_max // CHUNK_ROWS + 1 if g_max >= 0 else 0
    counts = np.bincount(gid // CHUNK_ROWS, minlength=n_bins).astype(np.int64) if n_bins else np.zeros(0, np.int64)
    counts = domain.sum_int(counts)
    return [(b * CHUNK_ROWS, (b + 1) * CHUNK_ROWS, int(c)) for b, c in enumerate(counts) if c]


def write_checkpoint(sim, path: str, stage: dict | None = None) -> str:
    """Collective: write the whole run state to ``path`` (rank 0 writes) and return the path on every rank.

    ``stage``: optional JSON-serialisable record of the caller's progress (which stage of a job, its loop
    counters and series so far; rank 0's is written), stored as the dataset ``stage`` and covered by its own
    SHA-256; ``Checkpoint.stage`` gives it back (None when absent).

    Memory: no rank holds more than its own particles and one chunk: rank 0 receives the particles a range of
    CHUNK_ROWS global ids at a time from every rank (with the pairs whose lower id falls in it) and writes them
    into their rows of the file, which are ordered by gid whatever the number of ranks.

    Written to ``path + '.tmp'``, flushed, marked complete, fsynced, then renamed over ``path``: a write
    killed half way never leaves a half file under the real name. The free space is checked for the file's
    size before anything is written (the HDF5 library, meeting a full disk while it flushes its metadata, can
    crash the process: measured on a 600 kB tmpfs). A failure on rank 0 raises on every rank.
    A deforming periodic cell (Simulation.set_strain_rate) is refused: its rate, centre and image indices are
    not in the format yet, and a restart would go on with a still box.
    """
    global last_write_peak_rows
    if getattr(sim, "cell_rate", None) is not None:
        raise ValueError(f"write_checkpoint({path!r}): a deforming periodic cell (rate {list(sim.cell_rate)} 1/s) "
                         "cannot be checkpointed yet: the format does not record the cell's rate and centre")
    path = os.fspath(path)
    domain = sim.domain
    root = domain.rank == 0
    part = _local_part(sim)
    chunks = _chunks(domain, part["gid"])
    n_total = sum(c for _, _, c in chunks)
    n_pairs_bound = int(domain.sum_int(np.array([len(part["key"])], np.int64))[0])
    tmp = path + ".tmp"
    writer = None
    error = None
    if root:
        try:
            writer = _Writer(sim, tmp, n_total, n_pairs_bound)
        except Exception as exc:  # noqa: BLE001 - reported on every rank below
            error = exc
    peak = 0
    lo_gid = part["key"] >> 32
    off = 0
    for g0, g1, count in chunks:
        a, b = np.searchsorted(part["gid"], [g0, g1])
        c, d = np.searchsorted(lo_gid, [g0, g1])
        piece = {k: part[k][a:b] for k in PARTICLE_FIELDS}
        piece.update({k: part[k][c:d] for k in CONTACT_FIELDS})
        pieces = _gather(domain, piece)
        del piece
        if root and writer is not None and error is None:
            try:
                peak = max(peak, sum(len(p["gid"]) for p in pieces))
                writer.add(pieces, off, count)
            except Exception as exc:  # noqa: BLE001 - reported on every rank below
                error = exc
        pieces = None
        off += count
    if root:
        last_write_peak_rows = peak
        try:
            if error is None:
                if n_total != sim.n_global:
                    raise RuntimeError(f"{n_total} particle rows gathered for {sim.n_global} particles: a "
                                       "particle is missing or owned twice")
                writer.finish(stage)
                os.replace(tmp, path)
        except Exception as exc:  # noqa: BLE001 - reported on every rank below
            error = exc
        if error is not None:
            if writer is not None:
                writer.abandon()
            if os.path.exists(tmp):
                os.remove(tmp)
            error = f"checkpoint {write_error(path, error)} (the previous {os.path.basename(path)}, if any, is kept)"
    errors = [e for e in domain.allgather(error) if e]
    if errors:
        raise OSError(errors[0])
    return path


class _Writer:
    """Rank 0's side of a checkpoint write: the HDF5 file at ``tmp``, filled chunk by chunk."""

    def __init__(self, sim, tmp: str, n_particles: int, n_pairs_bound: int):
        self.sim = sim
        self.tmp = tmp
        n_walls = len(sim.walls)
        row = sum(np.dtype(STATE_FIELDS[k].dtype).itemsize * int(np.prod(STATE_FIELDS[k].trailing(n_walls)))
                  for k in PARTICLE_FIELDS)
        need = n_particles * row + n_pairs_bound * 56 + (1 << 20)   # data, pairs (at most), metadata
        free = free_bytes(tmp)
        if 0 <= free < need:
            raise OSError(errno.ENOSPC, f"No space left: the checkpoint needs about {need} B, {free} B free")
        self.f = f = h5py.File(tmp, "w")
        self.n_pairs = 0
        self.names = []
        for name in PARTICLE_FIELDS:
            fd = STATE_FIELDS[name]
            d = f.create_dataset(f"particles/{name}", shape=(n_particles,) + fd.trailing(n_walls), dtype=fd.dtype)
            d.attrs["unit"] = fd.unit
            self.names.append(d.name.lstrip("/"))
        for name, (shape, dtype, unit) in CONTACT_FIELDS.items():
            d = f.create_dataset(f"contacts/{name}", shape=(0,) + shape, maxshape=(None,) + shape, dtype=dtype,
                                 chunks=(4096,) + shape)
            d.attrs["unit"] = unit
            self.names.append(d.name.lstrip("/"))

    def add(self, pieces: list, off: int, count: int) -> None:
        """Write the particles of one gid range (rows off..off+count) and its pairs (one row per pair)."""
        f = self.f
        gid = np.concatenate([p["gid"] for p in pieces])
        order = np.argsort(gid, kind="stable")
        if len(order) != count or (count > 1 and not np.all(np.diff(gid[order]) > 0)):
            raise RuntimeError(f"{len(order)} particle rows gathered for {count} ids in a range: a particle is "
                               "missing or owned twice")
        for name in PARTICLE_FIELDS:
            f[f"particles/{name}"][off:off + count] = np.concatenate([p[name] for p in pieces])[order]
        keys = np.concatenate([p["key"] for p in pieces])
        keys, first = np.unique(keys, return_index=True)   # sorted, one row per pair (rank order: the first)
        m = len(keys)
        if m:
            k0 = self.n_pairs
            for name in CONTACT_FIELDS:
                d = f[f"contacts/{name}"]
                d.resize(k0 + m, axis=0)
                d[k0:k0 + m] = keys if name == "key" else np.concatenate([p[name] for p in pieces])[first]
            self.n_pairs = k0 + m

    def finish(self, stage) -> None:
        f = self.f
        _write_attrs(self.sim, f, len(f["particles/gid"]), self.n_pairs, stage)
        f.attrs["sha256"] = _digest({name: f[name] for name in self.names})
        f.attrs["sha256_state"] = state_digest(f)
        f.flush()
        f.attrs["complete"] = 1          # last: a file without it was never finished
        f.flush()
        f.close()
        with open(self.tmp, "rb+") as fh:
            os.fsync(fh.fileno())

    def abandon(self) -> None:
        try:
            self.f.close()
        except Exception:  # noqa: BLE001 - the file is removed anyway
            pass


def _write_attrs(sim, f, n_particles: int, n_pairs: int, stage: dict | None = None) -> None:
    walls = [_wall_record(w) for w in sim.walls]
    a = f.attrs
    a["format"] = FORMAT
    a["version"] = VERSION
    a["complete"] = 0
    a["step"] = int(sim.step_count)
    a["time"] = float(sim.time)
    a["time_unit"] = "s"
    a["rebuilds"] = int(sim.rebuilds)
    a["n_contacts"] = int(sim.n_contacts)
    a["n_particles"] = n_particles
    a["n_pairs"] = n_pairs
    a["n_walls"] = len(walls)
    a["ranks"] = int(sim.domain.size)
    a["settings"] = _json({k: _describe(getattr(sim.settings, k)) for k in sim.settings.__dataclass_fields__})
    a["settings_units"] = _json({"dt": "s", "gravity": "m/s^2", "skin": "m", "v_limit": "m/s"})
    a["contact"] = _json(_describe(sim.contact))
    a["contact_params"] = np.asarray(sim.params, float)
    a["wall_params"] = np.asarray(sim.wall_params, float)     # per wall, after wall_contact and friction
    if sim.box is not None:
        a["box_lo"] = np.asarray(sim.box.lo, float)
        a["box_hi"] = np.asarray(sim.box.hi, float)
        a["box_periodic"] = np.asarray(sim.box.periodic, np.int8)
        a["box_unit"] = "m"
    # the wedge of 2 pi / order the particles fill, periodic under its turns (domain.rotation); absent: 1
    a["rotational_order"] = int(sim.order)
    a["vcc_version"] = __version__
    g = f.create_group("walls")
    for k, rec in enumerate(walls):
        wg = g.create_group(str(k))
        for key, value in rec.items():
            wg.attrs[key] = value
        wg.attrs["units"] = _json(RECORD_UNITS)
    if stage is not None:
        text = _json(stage)
        f.create_dataset("stage", data=text)
        a["stage_sha256"] = hashlib.sha256(text.encode()).hexdigest()   # under the state digest below
    for key, value in (getattr(sim, "checkpoint_meta", None) or {}).items():
        a[f"meta_{key}"] = value            # e.g. the job as TOML: a restart compares it with its job


# ---------------------------------------------------------------------------------------------- reading
@dataclass
class Checkpoint:
    """The content of a checkpoint file, read and checked in full."""

    path: str
    version: int
    step: int
    time: float
    rebuilds: int
    n_contacts: int
    ranks: int
    particles: dict            # name -> array, ordered by gid (PARTICLE_FIELDS)
    contacts: dict             # key, ht, hr
    walls: list                # one dict per wall (see _wall_record)
    settings: dict             # RunSettings fields
    contact: dict              # the contact model's echo
    contact_params: np.ndarray
    wall_params: np.ndarray
    box: dict | None = None    # lo, hi, periodic
    attrs: dict = field(default_factory=dict)
    stage: dict | None = None  # the writer's progress record (write_checkpoint(..., stage=))
    n_particles: int = -1      # particles in the file (also when particles is None)

    def __len__(self):
        return self.n_particles if self.particles is None else len(self.particles["gid"])

    # a checkpoint read with data=False holds no per-particle array: these read what a rank needs from the
    # file, CHUNK_ROWS rows at a time (memory O(what is asked) + one chunk)
    def block(self, lo: int, hi: int) -> dict:
        """Particle rows lo..hi (in gid order) of every restart field."""
        if self.particles is not None:
            return {k: v[lo:hi] for k, v in self.particles.items()}
        _held(max(hi - lo, 0))
        with h5py.File(self.path, "r") as f:
            return {name: _dataset(f, f"particles/{name}", self)[lo:hi] for name in PARTICLE_FIELDS}

    def min_of(self, name: str) -> float:
        """The smallest saved value of the per-particle field ``name`` (e.g. the smallest radius [m])."""
        if self.particles is not None:
            return float(self.particles[name].min())
        with h5py.File(self.path, "r") as f:
            d = _dataset(f, f"particles/{name}", self)
            return min(float(d[lo:lo + CHUNK_ROWS].min()) for lo in range(0, len(d), CHUNK_ROWS))

    def rows(self, gids: np.ndarray, names=PARTICLE_FIELDS) -> dict:
        """The saved values of ``names`` for the particles ``gids`` (any order; each must be in the file)."""
        gids = np.asarray(gids, np.int64)
        if self.particles is not None:
            idx = _rows_of(self, gids)
            return {name: self.particles[name][idx] for name in names}
        order = np.argsort(gids, kind="stable")
        want = gids[order]
        _held(len(want) + min(CHUNK_ROWS, len(self)))
        out = {}
        found = np.zeros(len(want), bool)
        with h5py.File(self.path, "r") as f:
            data = {name: _dataset(f, f"particles/{name}", self) for name in names}
            for name, d in data.items():
                out[name] = np.empty((len(want),) + tuple(d.shape[1:]), d.dtype)
            g_all = f["particles/gid"]
            for lo in range(0, len(g_all), CHUNK_ROWS):
                g = g_all[lo:lo + CHUNK_ROWS]
                a, b = np.searchsorted(want, [g[0], g[-1] + 1])
                if a == b:
                    continue
                idx = np.minimum(np.searchsorted(g, want[a:b]), len(g) - 1)
                hit = g[idx] == want[a:b]
                found[a:b] |= hit
                for name, d in data.items():
                    out[name][a:b][hit] = d[lo:lo + CHUNK_ROWS][idx[hit]]
        if not found.all():
            raise ValueError(f"restart from {self.path}: the simulation holds particles the checkpoint does not")
        inverse = np.empty_like(order)
        inverse[order] = np.arange(len(order))
        return {name: v[inverse] for name, v in out.items()}

    def pairs_of(self, gids: np.ndarray):
        """The saved pair history (keys, ht, hr) of the pairs with a particle among ``gids``."""
        mine = np.unique(np.asarray(gids, np.int64))

        def member(g):
            i = np.minimum(np.searchsorted(mine, g), max(len(mine) - 1, 0))
            return (mine[i] == g) if len(mine) else np.zeros(len(g), bool)

        def select(keys, ht, hr):
            sel = member(keys >> 32) | member(keys & KEY_GID_MASK)
            return keys[sel], ht[sel], hr[sel]

        if self.contacts is not None:
            c = self.contacts
            return select(c["key"], c["ht"], c["hr"])
        parts = []
        with h5py.File(self.path, "r") as f:
            k_all, ht_all, hr_all = f["contacts/key"], f["contacts/ht"], f["contacts/hr"]
            for lo in range(0, len(k_all), CHUNK_ROWS):
                sl = slice(lo, lo + CHUNK_ROWS)
                parts.append(select(k_all[sl], ht_all[sl], hr_all[sl]))
                _held(min(CHUNK_ROWS, len(self)))
        if not parts:
            return np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3))
        return tuple(np.concatenate([p[i] for p in parts]) for i in range(3))

    def run_settings(self):
        kw = dict(self.settings)
        kw["gravity"] = tuple(kw.get("gravity", (0.0, 0.0, 0.0)))
        return RunSettings(**{k: v for k, v in kw.items() if k in RunSettings.__dataclass_fields__})

    @property
    def rotational_order(self) -> int:
        """The run's rotational periodicity (domain.rotation): 1 in files written before it existed."""
        return int(self.attrs.get("rotational_order", 1))

    def make_box(self):
        if self.box is None:
            return None
        return Box(tuple(self.box["lo"].tolist()), tuple(self.box["hi"].tolist()),
                   tuple(bool(p) for p in self.box["periodic"]))

    def make_particles(self, density_scale: float = 1.0, rows: dict | None = None):
        """vcc.Particles with the saved gid, x, v, w, radius, mu_r, psi, zone and a density giving (up to
        rounding) the saved mass; restart() overwrites mass and inertia with the saved bits. ``rows``: of
        these rows only (a block()), else of every particle."""
        p = self.particles if rows is None else rows
        r = p["radius"]
        rho = p["mass"] / (4.0 / 3.0 * math.pi * r**3) / density_scale
        return Particles(x=p["x"], radius=r, density=rho, v=p["v"], w=p["w"], mu_r=p["mu_r"], psi=p["psi"],
                         zone=p["zone"], gid=p["gid"])

    def make_walls(self, without_controllers: bool = False):
        """Walls of the saved classes and state. Controllers are code: a checkpoint of walls that had one
        is refused here (give restart() the walls, or a walls factory) unless ``without_controllers`` (the
        caller attaches them before the restart)."""
        out = []
        for rec in self.walls:
            if rec["has_controller"] and not without_controllers:
                raise ValueError(f"restart from {self.path}: wall {rec['name']!r} was driven by a controller "
                                 f"({rec.get('controller_class')}), which a checkpoint cannot hold: give restart() "
                                 "walls= or walls_factory= with that controller")
            out.append(WALL_KINDS[rec["class"]].from_record(rec))
        return out


def _refuse(path, what):
    return ValueError(f"checkpoint {path} is refused: {what}")


def read_checkpoint(path: str, data: bool = True) -> Checkpoint:
    """Read and check a checkpoint file; ValueError (naming the file and the problem) for a file that is not
    HDF5 or truncated, of another format, of a newer version, never completed, inconsistent, or corrupt.

    data=False: everything is checked (digest, order) in slices of CHUNK_ROWS rows, but no per-particle or
    per-pair array is kept (particles and contacts are None; Checkpoint.block/rows/pairs_of read them)."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"checkpoint {path} not found")
    try:
        f = h5py.File(path, "r")
    except Exception as exc:  # noqa: BLE001 - h5py raises OSError for most, anything is a refusal
        raise _refuse(path, f"not a readable HDF5 file (truncated or corrupt?): {exc}") from None
    try:
        with f:
            return _read_open(path, f, data)
    except ValueError:
        raise
    except Exception as exc:  # noqa: BLE001 - a damaged dataset, a missing key, ...
        raise _refuse(path, f"damaged or incomplete content: {type(exc).__name__}: {exc}") from None


def _attr_str(v):
    return v.decode() if isinstance(v, bytes) else str(v)


class _Zeros:
    """A dataset absent from an older file (OPTIONAL_DATASETS): zeros of its shape, sliced like an array."""

    def __init__(self, shape, dtype):
        self.shape, self.dtype = tuple(shape), np.dtype(dtype)

    def __len__(self):
        return self.shape[0]

    def __getitem__(self, sl):
        return np.zeros((len(range(*sl.indices(self.shape[0]))),) + self.shape[1:], self.dtype)


def _dataset(f, key, ck):
    """f[key], or zeros of its shape where an older file lacks an optional dataset."""
    if key in f:
        return f[key]
    leaf = key.split("/")[1]
    return _Zeros((len(ck),) + STATE_FIELDS[leaf].trailing(len(ck.walls)), STATE_FIELDS[leaf].dtype)


def _increasing(d) -> bool:
    """Whether a 1-d dataset is strictly increasing (read in slices)."""
    last = None
    for lo in range(0, len(d), CHUNK_ROWS):
        a = d[lo:lo + CHUNK_ROWS]
        if len(a) and ((last is not None and a[0] <= last) or not np.all(np.diff(a) > 0)):
            return False
        if len(a):
            last = a[-1]
    return True


def _read_open(path: str, f, data: bool = True) -> Checkpoint:
    a = f.attrs
    fmt = _attr_str(a["format"]) if "format" in a else None
    if fmt != FORMAT:
        raise _refuse(path, f"format is {fmt!r}, not {FORMAT!r} (not a vcc checkpoint)")
    version = int(a["version"]) if "version" in a else -1
    if version > VERSION:
        raise _refuse(path, f"format version {version} is newer than this vcc reads ({VERSION}): update vcc")
    if version < 1:
        raise _refuse(path, f"format version {version} is not valid")
    if int(a.get("complete", 0)) != 1:
        raise _refuse(path, "incomplete: no completeness marker (the write was interrupted)")
    n = int(a["n_particles"])
    n_pairs = int(a["n_pairs"])
    n_walls = int(a["n_walls"])
    datasets = {}
    tables = (("particles", {name: (STATE_FIELDS[name].trailing(n_walls), STATE_FIELDS[name].dtype)
                             for name in PARTICLE_FIELDS}, n),
              ("contacts", {name: (shape, dtype) for name, (shape, dtype, _) in CONTACT_FIELDS.items()}, n_pairs))
    for group, table, length in tables:
        for name, (shape, dtype) in table.items():
            key = f"{group}/{name}"
            if key not in f and key in OPTIONAL_DATASETS:
                datasets[key] = _Zeros((length,) + tuple(shape), dtype)
                continue
            if key not in f:
                raise _refuse(path, f"dataset {key} is missing")
            d = f[key]
            if d.shape != (length,) + tuple(shape):
                raise _refuse(path, f"dataset {key} has shape {d.shape}, expected {(length,) + tuple(shape)} "
                                    "(inconsistent lengths)")
            if d.dtype != dtype:
                raise _refuse(path, f"dataset {key} has type {d.dtype}, expected {np.dtype(dtype)}")
            datasets[key] = d
    digest = _digest(datasets)
    if "sha256" not in a or _attr_str(a["sha256"]) != digest:
        raise _refuse(path, "the data do not match the stored SHA-256 (corrupt)")
    if "sha256_state" in a and _attr_str(a["sha256_state"]) != state_digest(f):
        raise _refuse(path, "the walls, servo state or run attributes do not match the stored SHA-256 (corrupt)")
    if n and not _increasing(datasets["particles/gid"]):
        raise _refuse(path, "particles are not ordered by unique global id")
    if n_pairs and not _increasing(datasets["contacts/key"]):
        raise _refuse(path, "contact keys are not sorted and unique")
    if data:
        _held(n)
        datasets = {k: d[0:len(d)] if isinstance(d, _Zeros) else d[()] for k, d in datasets.items()}
    if "walls" not in f or len(f["walls"]) != n_walls:
        raise _refuse(path, f"walls group does not hold {n_walls} walls")
    walls = []
    for k in range(n_walls):
        rec = {}
        for key, value in f["walls"][str(k)].attrs.items():
            value = _attr_str(value) if isinstance(value, (bytes, str)) else value
            rec[key] = value
        rec["has_friction"] = bool(rec["has_friction"])
        rec["has_controller"] = bool(rec.get("has_controller", False))
        if rec["class"] not in WALL_KINDS:
            raise _refuse(path, f"wall {k} has unknown class {rec['class']!r}")
        walls.append(rec)
    stage = None
    if "stage" in f:
        text = _attr_str(f["stage"][()])
        if "stage_sha256" not in a or _attr_str(a["stage_sha256"]) != hashlib.sha256(text.encode()).hexdigest():
            raise _refuse(path, "the stage record does not match its stored SHA-256 (corrupt)")
        stage = json.loads(text)
    box = None
    if "box_lo" in a:
        box = {"lo": np.asarray(a["box_lo"], float), "hi": np.asarray(a["box_hi"], float),
               "periodic": np.asarray(a["box_periodic"]).astype(bool)}
    return Checkpoint(
        path=path, version=version, step=int(a["step"]), time=float(a["time"]), rebuilds=int(a["rebuilds"]),
        n_contacts=int(a["n_contacts"]), ranks=int(a["ranks"]),
        particles={k.split("/")[1]: v for k, v in datasets.items() if k.startswith("particles/")} if data else None,
        contacts={k.split("/")[1]: v for k, v in datasets.items() if k.startswith("contacts/")} if data else None,
        n_particles=n,
        walls=walls, settings=json.loads(_attr_str(a["settings"])), contact=json.loads(_attr_str(a["contact"])),
        contact_params=np.asarray(a["contact_params"], float), wall_params=np.asarray(a["wall_params"], float),
        box=box, stage=stage,
        attrs={k: (_attr_str(v) if isinstance(v, (bytes, str)) else v) for k, v in a.items()})


# ---------------------------------------------------------------------------------------------- restart
def differences(ck: Checkpoint, contact, settings) -> list:
    """What differs between the checkpoint's run and the given contact model and settings."""
    out = []
    if not np.array_equal(np.asarray(contact.pack(), float), ck.contact_params):
        out.append("contact model parameters")
    for k in settings.__dataclass_fields__:
        saved = ck.settings.get(k)
        now = _describe(getattr(settings, k))
        if json.loads(_json(now)) != saved:
            out.append(f"RunSettings.{k}: {saved!r} in the checkpoint, {now!r} now")
    return out


def restart(path, contact, settings=None, walls=None, box=None, domain=None, *, walls_factory=None,
            strict: bool = False, **kw):
    """A Simulation continuing from checkpoint ``path``, bit for bit, on any number of ranks.

    contact: the ContactModel (code, not stored; its packed parameters are compared with the file's).
    settings: RunSettings (None: the checkpoint's). walls: a list of walls (their state is overwritten with
    the saved one; controllers are kept), or a callable (checkpoint) -> walls, or None: plain walls rebuilt
    from the file (no controllers). walls_factory: the same as a callable ``walls``. box: None -> the saved
    box. domain: None -> domain.make_domain(box) (an MPIDomain under mpiexec). strict: a different contact
    model or RunSettings raises instead of warning. Other keywords go to Simulation (wall_contact, verbose,
    failure_path). Every rank reads the file, keeping only what it needs: its 1/P slice of the rows (in
    gid order) to decompose, then the saved state of the particles it owns: memory O(N/P) + CHUNK_ROWS rows.
    """
    ck = read_checkpoint(path, data=False)
    if settings is None:
        settings = ck.run_settings()

    def report(diff):
        if diff:
            msg = f"restart from {ck.path}: differs from the checkpointed run ({'; '.join(diff)}): not bit for bit"
            if strict:
                raise ValueError(msg)
            warnings.warn(msg, stacklevel=3)

    report(differences(ck, contact, settings))
    if walls_factory is not None:
        walls = walls_factory
    if callable(walls):
        walls = walls(ck)
    walls = list(ck.make_walls() if walls is None else walls)
    if len(walls) != len(ck.walls):
        raise ValueError(f"restart from {ck.path}: {len(walls)} walls given, the checkpoint has {len(ck.walls)}")
    report([f"wall {w.name!r}: controller {rec.get('controller_class') if rec['has_controller'] else None} in "
            f"the checkpoint, {type(w.controller).__name__ if w.controller is not None else None} now"
            for w, rec in zip(walls, ck.walls) if rec["has_controller"] != (w.controller is not None)])
    if box is None:
        box = ck.make_box()
    if domain is None:
        domain = make_domain(box)
    # the saved state may be compressed beyond the initial-overlap limit: it is not an initial state
    build = dataclasses.replace(settings, max_initial_overlap=math.inf)
    n, rank, size = len(ck), domain.rank, domain.size
    part = ck.make_particles(settings.density_scale, rows=ck.block(rank * n // size, (rank + 1) * n // size))
    order = kw.pop("rotational_order", ck.rotational_order)
    if order != ck.rotational_order:
        raise ValueError(f"restart from {ck.path}: rotational_order = {order!r} is not allowed: the checkpointed run "
                         f"has {ck.rotational_order} (a wedge cannot be continued as another)")
    sim = Simulation(part, contact, build, walls=walls, box=box, domain=domain, distributed=True,
                     rotational_order=order, **kw)
    del part
    sim.settings = settings
    if sim.wall_params.shape != ck.wall_params.shape or not np.array_equal(sim.wall_params, ck.wall_params):
        report(["wall contact parameters (wall_contact or a wall's friction)"])
    restore(sim, ck)
    return sim


def _all_pairs(ck: Checkpoint):
    """Every saved pair (one rank owns every particle)."""
    if ck.contacts is not None:
        return ck.contacts["key"], ck.contacts["ht"], ck.contacts["hr"]
    _held(len(ck))      # one rank: it owns every particle anyway
    with h5py.File(ck.path, "r") as f:
        return f["contacts/key"][()], f["contacts/ht"][()], f["contacts/hr"][()]


def _rows_of(ck: Checkpoint, gids: np.ndarray) -> np.ndarray:
    all_gid = ck.particles["gid"]
    idx = np.searchsorted(all_gid, gids)
    idx = np.minimum(idx, len(all_gid) - 1)
    if not np.array_equal(all_gid[idx], gids):
        raise ValueError(f"restart from {ck.path}: the simulation holds particles the checkpoint does not")
    return idx


def restore(sim, ck: Checkpoint) -> None:
    """Collective: put checkpoint ``ck`` into ``sim`` (built from ck's particles), ready for its next step.
    ``ck`` may hold its arrays or not (read_checkpoint(data=False)): each rank reads the rows it owns.

    Owned rows get every saved field by gid; walls get their saved state; the neighbour list is rebuilt at the
    last build's positions x0 with the saved history (rebuild_with_history); the saved fixed-point forces,
    wall readings and counters are put back. No force is re-evaluated.
    """
    s = sim.state
    n = s.n_local
    if s.wall_ht.shape[1] != len(ck.walls) or len(sim.walls) != len(ck.walls):
        raise ValueError(f"restart from {ck.path}: the simulation has {len(sim.walls)} walls, "
                         f"the checkpoint {len(ck.walls)}")
    total = int(sim.domain.sum_int(np.array([n], np.int64))[0])
    if total != len(ck):
        raise ValueError(f"restart from {ck.path}: the simulation has {total} particles, the checkpoint {len(ck)}")
    saved = ck.rows(s.gid[:n])
    for name in PARTICLE_FIELDS:
        getattr(s, name)[:n] = saved[name]
    del saved
    for wall, rec in zip(sim.walls, ck.walls):
        _restore_wall(wall, rec, ck.path)
    if sim.domain.size > 1:
        # this rank's share: pairs with a particle it owns (migration carries them on to the new owner)
        keys, ht, hr = ck.pairs_of(s.gid[:n])
    else:
        keys, ht, hr = _all_pairs(ck)
    rebuild_with_history(sim, keys, ht, hr, positions=ck)
    if hasattr(sim.domain, "_rebuilds"):
        sim.domain._rebuilds = ck.rebuilds + 1   # the rebalancing cadence of the uninterrupted run
    # the forces of the last evaluation (migration does not carry them): restored, not recomputed
    n = s.n_local
    saved = ck.rows(s.gid[:n], ("f_int", "t_int"))
    s.f_int[:n] = saved["f_int"]
    s.t_int[:n] = saved["t_int"]
    for wall, rec in zip(sim.walls, ck.walls):
        if "reading_force" in rec:
            wall.reading = WallReading(force=np.array(rec["reading_force"], float),
                                       stiffness=float(rec["reading_stiffness"]),
                                       contacts=int(rec["reading_contacts"]),
                                       normal_force=float(rec["reading_normal_force"]))
    sim.n_contacts = ck.n_contacts
    sim._force_failure = []
    sim.step_count = ck.step
    sim.time = ck.time
    sim.rebuilds = ck.rebuilds


def _restore_wall(wall, rec: dict, path: str) -> None:
    if type(wall).__name__ != rec["class"]:
        raise ValueError(f"restart from {path}: wall {wall.name!r} is a {type(wall).__name__}, "
                         f"the checkpoint's is a {rec['class']}")
    wall.restore(rec)
    if "controller_state" in rec:
        c = wall.controller
        if c is None or not callable(getattr(c, "set_state", None)):
            raise ValueError(f"restart from {path}: wall {wall.name!r} had a controller with state "
                             f"({rec.get('controller_class')}); give the walls with a controller that has "
                             "set_state()")
        c.set_state(json.loads(rec["controller_state"]))


def rebuild_with_history(sim, keys, ht, hr, positions=None) -> None:
    """Collective: rebuild halo and neighbour list at the positions of the last build (x0), with an explicit
    contact history (keys = (gid_lo << 32) | gid_hi, ht, hr), then put the current positions back.

    It runs Simulation._rebuild(first=True, wrap_positions=False, history=...) (so the pair table is whatever
    the step loop expects: ordering, owned-pair split, ...) with the checkpointed history. first=True: no
    rebalancing and no rebuild counted. The candidate pairs are
    found where the uninterrupted run found them (at x0): the next build is triggered by displacement from
    x0, so a list built at the current positions could miss a pair that closes before it. ``positions``: a
    Checkpoint whose x is put back by gid (else the current owned x is kept and put back).
    """
    s = sim.state
    n = s.n_local
    gid_sorted = x_sorted = None
    if positions is None:
        gid_now = s.gid[:n].copy()
        order = np.argsort(gid_now)
        gid_sorted, x_sorted = gid_now[order], s.x[:n][order].copy()
    history = (np.asarray(keys, np.int64), np.ascontiguousarray(ht, float), np.ascontiguousarray(hr, float))
    domain = sim.domain
    s.x[:n] = s.x0[:n]
    sim._rebuild(first=True, wrap_positions=False, history=history)
    # the current (unwrapped) positions back, owned rows by gid (migration and sorting moved rows), then
    # into the ghosts
    n = s.n_local
    if positions is None:
        idx = np.searchsorted(gid_sorted, s.gid[:n])
        s.x[:n] = x_sorted[idx]
    else:
        s.x[:n] = positions.rows(s.gid[:n], ("x",))["x"]
    domain.refresh_halo(s)
