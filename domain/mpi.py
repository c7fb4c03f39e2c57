"""The parallel domain: one subdomain per MPI rank by recursive coordinate bisection of the work.

Every MPI call of the project is in this package. Operations (the same as SerialDomain's):
  setup           keep this rank's share of an initial particle set (every rank passes the same set)
  rebuild_halo    at neighbour-build steps: wrap, rebalance when the work imbalance passes a threshold,
                  migrate leaving particles with all their state and contact history, rebuild the ghosts
  refresh_halo    every step: ghost positions, velocities and angular velocities
  max / sum_int / sum_exact / any / allgather / gather_by_gid   reductions

Ghosts: a particle i is sent to rank q (with periodic image shift s) when x_i + s is within
r_i + r_max(q) + skin of q's box, r_max(q) being the largest radius q owns: a fine subdomain next to a
coarse one receives only a fine-sized shell.
"""
from __future__ import annotations

import math
import time

import numpy as np

from .box import Box
from .ghosts import copy_rows, pack_xvw, refresh_ghosts, unpack_xvw, wrap
from .plan import (ghost_sends, halo_requirement, largest_feasible_ranks, periodic_shifts, rank_rmax,
                   thickness_violations)
from .rcb import build_rcb, check_thickness
from .rotation import KEY_GID_MASK, check_order, pack_xvw_turned, refresh_turned, turn_particles, wrap_wedge

# Which arrays travel with a migrating particle and which are copied into ghosts is the state's to say
# (state.migrate_fields, state.ghost_fields: the field schema of vcc.engine.state, which this package cannot
# import); x, v, w are refreshed every step by the halo kernels.


def _mpi():
    from mpi4py import MPI  # on first use: an optional dependency (the [mpi] extra), and MPI_Init is costly
    return MPI


class MPIDomain:
    """Spatial decomposition over MPI ranks."""

    def __init__(self, box: Box | None = None, comm=None, rebalance_threshold: float = 1.15,
                 balance_every: int = 10, verbose: bool = True, strict_halo: bool = False):
        MPI = _mpi()
        self.MPI = MPI
        self.comm = comm if comm is not None else MPI.COMM_WORLD
        self.rank = self.comm.rank
        self.size = self.comm.size
        self.box = box
        self.rebalance_threshold = rebalance_threshold
        self.balance_every = balance_every
        self.verbose = verbose
        self.strict_halo = strict_halo
        self.thin_subdomains = 0     # subdomains thinner than their local halo range at setup (domain.plan)
        self.tree = None
        self.ghost_owner = np.zeros(0, np.int64)
        self.comm_seconds = 0.0
        self.halo_bytes = 0
        self.imbalance = 1.0
        self._rebuilds = 0
        self._send = {}          # dest rank -> local rows sent as ghosts (order = receiver's order)
        self._recv = {}          # source rank -> (first ghost row offset, count)
        self._self_src = np.zeros(0, np.int64)
        self._self_turn = np.zeros(0, np.int64)
        self._send_turn = {}     # dest rank -> steps of 2 pi / order each sent row is turned by
        self.order = 1           # rotational periodicity about z (domain.rotation)
        self.ghost_turn = np.zeros(0, np.int64)
        self._send_buf = None
        self._recv_buf = None
        self._reqs = []
        self.log = []

    def set_rotation(self, order: int) -> None:
        """Periodic under turns of 2 pi / order about the z axis (1: not); the next rebuild applies it."""
        self.order = check_order(order)

    def _wrap_wedge(self, state) -> None:
        if self.order > 1:
            n = state.n_local
            steps = np.zeros(n, np.int64)
            wrap_wedge(state.x, n, self.order, steps)
            turn_particles(state, steps, self.order)

    # ------------------------------------------------------------------ reductions
    def max(self, value: float) -> float:
        t = time.perf_counter()
        out = self.comm.allreduce(float(value), op=self.MPI.MAX)
        self.comm_seconds += time.perf_counter() - t
        return out

    def max_array(self, values: np.ndarray) -> np.ndarray:
        """Element-wise maximum over ranks of a small float64 array (one collective)."""
        t = time.perf_counter()
        a = np.ascontiguousarray(values, dtype=np.float64)
        out = np.empty_like(a)
        self.comm.Allreduce(a, out, op=self.MPI.MAX)
        self.comm_seconds += time.perf_counter() - t
        return out

    def sum_int(self, values: np.ndarray) -> np.ndarray:
        """Exact (integer) sum over ranks: the same bits whatever the decomposition."""
        t = time.perf_counter()
        a = np.ascontiguousarray(values, dtype=np.int64)
        out = np.empty_like(a)
        self.comm.Allreduce(a, out, op=self.MPI.SUM)
        self.comm_seconds += time.perf_counter() - t
        return out

    def sum(self, value: float) -> float:
        """Float sum over ranks (order follows the ranks; use sum_exact where bits matter)."""
        return math.fsum(self.comm.allgather(float(value)))

    def sum_exact(self, values: np.ndarray) -> float:
        """Correctly rounded sum of all ranks' values: independent of how they are split and ordered."""
        parts = self.comm.allgather(np.asarray(values, float))
        return math.fsum(np.concatenate(parts).tolist())

    def any(self, flag: bool) -> bool:
        t = time.perf_counter()
        out = bool(self.comm.allreduce(bool(flag), op=self.MPI.LOR))
        self.comm_seconds += time.perf_counter() - t
        return out

    def allgather(self, obj):
        return self.comm.allgather(obj)

    def gather_by_gid(self, state, name: str):
        """Owned values of a field ordered by global id, on every rank."""
        n = state.n_local
        gids = self.comm.allgather(state.gid[:n].copy())
        vals = self.comm.allgather(getattr(state, name)[:n].copy())
        g = np.concatenate(gids)
        v = np.concatenate(vals)
        return v[np.argsort(g, kind="stable")]

    def barrier(self):
        self.comm.Barrier()

    # ------------------------------------------------------------------ decomposition
    def _region(self):
        if self.box is None:
            return np.full(3, -np.inf), np.full(3, np.inf)
        lo = np.asarray(self.box.lo, float).copy()
        hi = np.asarray(self.box.hi, float).copy()
        for d in range(3):
            if not self.box.periodic[d]:
                lo[d], hi[d] = -np.inf, np.inf
        return lo, hi

    def _decompose(self, x: np.ndarray, weight: np.ndarray) -> None:
        lo, hi = self._region()

        def allreduce_sum(a):
            out = np.empty_like(a)
            self.comm.Allreduce(np.ascontiguousarray(a), out, op=self.MPI.SUM)
            return out

        def allreduce_minmax(a, b):
            lo_ = np.empty(3)
            hi_ = np.empty(3)
            self.comm.Allreduce(np.ascontiguousarray(a, float), lo_, op=self.MPI.MIN)
            self.comm.Allreduce(np.ascontiguousarray(b, float), hi_, op=self.MPI.MAX)
            return lo_, hi_

        self.tree = build_rcb(x, weight, lo, hi, self.size, allreduce_sum, allreduce_minmax)

    def set_box(self, box: Box) -> None:
        """A deforming periodic cell's new box: the subdomains follow it affinely along its periodic axes (cuts and
        bounds mapped from the old box to the new, the outer bounds onto the new faces exactly), so that at the
        next rebuild every grain, wrapped into the new box, lies in the subdomain that owns it and the ghost
        reach is measured from boxes that tile the cell. Every rank maps the same numbers: the same tree."""
        old = self.box
        self.box = box
        tree = self.tree
        if tree is None or old is None:
            return
        o_lo, o_hi = np.asarray(old.lo, float), np.asarray(old.hi, float)
        n_lo, n_hi = np.asarray(box.lo, float), np.asarray(box.hi, float)
        scale = (n_hi - n_lo) / (o_hi - o_lo)

        def remap(a, d):
            if a == o_lo[d]:
                return n_lo[d]
            if a == o_hi[d]:
                return n_hi[d]
            return n_lo[d] + (a - o_lo[d]) * scale[d] if np.isfinite(a) else a

        for d in range(3):
            if not box.periodic[d]:
                continue
            for k in range(len(tree.axis)):
                if tree.axis[k] == d:
                    tree.cut[k] = float(remap(tree.cut[k], d))
            for r in range(tree.n_ranks):
                tree.lo[r, d] = remap(tree.lo[r, d], d)
                tree.hi[r, d] = remap(tree.hi[r, d], d)

    def check_thickness(self, interaction_range) -> None:
        """Refuse a rank count whose subdomains are thinner than their interaction range [m] (one value, or
        one per rank)."""
        check_thickness(self.tree.lo, self.tree.hi, interaction_range)

    def setup(self, state, interaction_range: float, distributed: bool = False) -> None:
        """Decompose the (identical on every rank) initial particles by count and keep this rank's share.

        distributed: each rank holds a disjoint part of the particles instead (a restart reading its slice of
        a checkpoint): the same bisection of the same points, then every particle goes to its owner, and each
        rank's rows are put in global-id order -- the order the identical-set path keeps when its set is
        ordered by id, as a checkpoint's is. Memory O(N/P).

        interaction_range = 2 r_max + skin [m] (the global one). No subdomain thickness is required: ghosts go
        straight to every rank within reach and migration is all-to-all (domain.plan's module doc;
        tests/domain/test_mpi.py runs boxes thinner than their grains bit for bit). Subdomains thinner than their
        local halo range (domain.plan.halo_requirement) are counted in ``thin_subdomains`` and reported;
        with ``strict_halo`` they are refused, naming the largest rank count that has none.
        """
        n = state.n_local
        if distributed:
            self._decompose(state.x[:n], np.ones(n))
        else:
            # every rank holds all particles: bisect a disjoint 1/P slice each, so the sums count each once
            mine = np.arange(self.rank, n, self.size)
            self._decompose(state.x[mine], np.ones(len(mine)))
        if self.box is not None:
            lo, hi = np.asarray(self.box.lo, float), np.asarray(self.box.hi, float)
            wrap(state.x, n, lo, hi, np.asarray(self.box.periodic, np.bool_))
        if not distributed:     # a restart's rows are as checkpointed (its rebuild does not wrap either)
            self._wrap_wedge(state)
        owner = self.tree.owner(state.x[:n])
        radius = state.radius[:n]
        r_max = float(radius.max(initial=0.0))
        rmax_of = rank_rmax(owner, radius, self.size)
        if distributed:
            r_max = self.max(r_max)
            rmax_of = self.max_array(rmax_of)
        skin = float(interaction_range) - 2.0 * r_max
        need = halo_requirement(self.tree.lo, self.tree.hi, rmax_of, skin)
        thin = thickness_violations(self.tree.lo, self.tree.hi, need)
        self.thin_subdomains = len({r for r, *_ in thin})
        if thin and self.strict_halo and distributed:
            check_thickness(self.tree.lo, self.tree.hi, need)   # no rank holds the set to search a feasible P
        if thin and self.strict_halo:
            # every rank holds every particle here, so each finds the same answer without communicating
            periodic = (False,) * 3 if self.box is None else tuple(self.box.periodic)
            lo_b = None if self.box is None else self.box.lo
            hi_b = None if self.box is None else self.box.hi
            best = largest_feasible_ranks(state.x[:n], radius, np.ones(n), skin, self.size - 1, lo_b, hi_b,
                                          periodic)
            check_thickness(self.tree.lo, self.tree.hi, need, largest_feasible=best)
        if thin:
            r, d, t, req = min(thin, key=lambda v: v[2] / v[3])
            msg = (f"{self.thin_subdomains} of {self.size} subdomains are thinner than their local halo range "
                   f"(rank {r}: {t:.4g} m along {'xyz'[d]}, range {req:.4g} m): their ghosts come from beyond the "
                   "adjacent boxes, which is correct but sends more halo")
            self.log.append(msg)
            if self.verbose and self.rank == 0:
                print("vcc: " + msg, flush=True)
        if distributed:
            self._send_to_owners(state, owner)
            order = np.argsort(state.gid[:state.n_local], kind="stable")
            state.permute_local(order)
            return
        keep = np.flatnonzero(owner == self.rank)
        state.permute_local(keep)   # keeps the first len(keep) rows in this order
        state.n_local = len(keep)

    def _send_to_owners(self, state, owner) -> None:
        """Every owned row to the rank ``owner`` names (all migrating fields), the kept ones first."""
        send = [None] * self.size
        for q in range(self.size):
            if q != self.rank:
                rows = np.flatnonzero(owner == q)
                if len(rows):
                    send[q] = {name: getattr(state, name)[rows].copy() for name in state.migrate_fields}
        recv = self.comm.alltoall(send)
        del send
        stay = np.flatnonzero(owner == self.rank)
        state.permute_local(stay)
        state.n_local = len(stay)
        _append_rows(state, [p for p in recv if p is not None])

    # ------------------------------------------------------------------ migration
    def _migrate(self, state, history):
        n = state.n_local
        owner = self.tree.owner(state.x[:n])
        leaving = owner != self.rank
        keys, ht, hr = history
        send = [None] * self.size
        if leaving.any():
            lo_gid = keys >> 32
            hi_gid = keys & KEY_GID_MASK
        for q in range(self.size):
            if q == self.rank:
                continue
            rows = np.flatnonzero(owner == q)
            if len(rows) == 0:
                continue
            pack = {name: getattr(state, name)[rows].copy() for name in state.migrate_fields}
            g = pack["gid"]
            sel = np.isin(lo_gid, g) | np.isin(hi_gid, g)
            pack["keys"], pack["ht"], pack["hr"] = keys[sel], ht[sel], hr[sel]
            send[q] = pack
        recv = self.comm.alltoall(send)
        stay = np.flatnonzero(~leaving)
        state.permute_local(stay)
        state.n_local = len(stay)
        arrivals = [p for p in recv if p is not None]
        if arrivals:
            _append_rows(state, arrivals)
            keys = np.concatenate([keys] + [p["keys"] for p in arrivals])
            ht = np.concatenate([ht] + [p["ht"] for p in arrivals])
            hr = np.concatenate([hr] + [p["hr"] for p in arrivals])
        state.shift[: state.n_local] = 0.0
        return keys, ht, hr

    # ------------------------------------------------------------------ halo
    def rebuild_halo(self, state, r_max: float, skin: float, history=None, work=None, wrap_positions=True):
        """Wrap, rebalance if needed, migrate, rebuild ghosts; return the contact history to carry over."""
        t0 = time.perf_counter()
        n = state.n_local
        periodic = np.zeros(3, np.bool_) if self.box is None else np.asarray(self.box.periodic, np.bool_)
        if self.box is not None and wrap_positions:
            wrap(state.x, n, np.asarray(self.box.lo, float), np.asarray(self.box.hi, float), periodic)
        if wrap_positions:
            self._wrap_wedge(state)
        if history is None:
            history = (np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)))
        self._rebuilds += 1
        if work is not None and self.balance_every and self._rebuilds % self.balance_every == 0:
            w = np.asarray(work(), float)
            loads = np.asarray(self.comm.allgather(float(w.sum())))
            self.imbalance = float(loads.max() / max(loads.mean(), 1e-300))
            if self.imbalance > self.rebalance_threshold:
                self._decompose(state.x[:n], w)
                after = self.sum_int(np.bincount(self.tree.owner(state.x[:n]), weights=w,
                                                 minlength=self.size).round().astype(np.int64)).astype(float)
                new_imbalance = float(after.max() / max(after.mean(), 1e-300))
                msg = (f"rebalance at rebuild {self._rebuilds}: work imbalance {self.imbalance:.3f} -> "
                       f"{new_imbalance:.3f} (threshold {self.rebalance_threshold})")
                self.imbalance = new_imbalance
                self.log.append(msg)
                if self.verbose and self.rank == 0:
                    print("vcc: " + msg, flush=True)
        history = self._migrate(state, history)
        n = state.n_local
        self._build_ghosts(state, r_max, skin, periodic)
        self.comm_seconds += time.perf_counter() - t0
        return history

    def _build_ghosts(self, state, r_max_global: float, skin: float, periodic) -> None:
        n = state.n_local
        x = state.x[:n]
        r = state.radius[:n]
        my_rmax = float(r.max()) if n else 0.0
        rmax_of = np.asarray(self.comm.allgather(my_rmax))
        shifts = [np.zeros(3)] if self.box is None else periodic_shifts(self.box.lo, self.box.hi, periodic)
        sends = ghost_sends(x, r, self.rank, self.tree.lo, self.tree.hi, rmax_of, skin, r_max_global, shifts,
                            self.order)
        # self images first, then ghosts from other ranks in rank order
        self_rows = sends.pop(self.rank, [])
        send_rows = {}
        send_shift = {}
        send_turn = {}
        for q, lst in sends.items():
            send_rows[q] = np.concatenate([rows for rows, _, _ in lst])
            send_shift[q] = np.concatenate([np.repeat(s[None, :], len(rows), 0) for rows, s, _ in lst])
            send_turn[q] = np.concatenate([np.full(len(rows), k, np.int64) for rows, _, k in lst])
        counts_out = np.zeros(self.size, np.int64)
        for q, rows in send_rows.items():
            counts_out[q] = len(rows)
        counts_in = np.empty(self.size, np.int64)
        self.comm.Alltoall(counts_out, counts_in)
        n_self = sum(len(rows) for rows, _, _ in self_rows)
        n_ghost = n_self + int(counts_in.sum())
        state.reserve(n + n_ghost)
        state.n_ghost = n_ghost
        owner = np.full(n_ghost, -1, np.int64)
        turn = np.zeros(n_ghost, np.int64)
        k = n
        self_src = []
        self_turn = []
        for rows, s, step in self_rows:
            c = len(rows)
            state.shift[k:k + c] = s
            self_src.append(rows)
            self_turn.append(np.full(c, step, np.int64))
            k += c
        self._self_src = np.concatenate(self_src) if self_src else np.zeros(0, np.int64)
        self._self_turn = np.concatenate(self_turn) if self_turn else np.zeros(0, np.int64)
        # a periodic self-image keeps its sums on its owner's row; a turned one is evaluated from both sides
        # (domain.serial._rebuild_wedge), as another rank's ghost is
        owner[:n_self] = np.where(self._self_turn == 0, self._self_src, -1)
        turn[:n_self] = self._self_turn
        for name in tuple(state.ghost_fields) + ("x", "v", "w"):
            copy_rows(n, self._self_src, n_self, getattr(state, name))
        if self.order > 1:
            refresh_turned(n, self._self_src, self._self_turn, n_self, self.order, state.x, state.v, state.w)
        self._send_turn = send_turn
        # exchange static ghost data once, then only x, v, w each step
        self._send = send_rows
        self._recv = {}
        off = n + n_self
        for q in range(self.size):
            if counts_in[q]:
                self._recv[q] = (off, int(counts_in[q]))
                off += int(counts_in[q])
        # static ghost data, once per build: every ghost field as float64 columns (exact: ids and zones are
        # far below 2^53), then the shift
        names = tuple(state.ghost_fields)
        widths = [int(np.prod(getattr(state, name).shape[1:], dtype=np.int64)) for name in names]
        static = {}
        for q, rows in send_rows.items():
            cols = [getattr(state, name)[rows].astype(float).reshape(len(rows), -1) for name in names]
            static[q] = np.ascontiguousarray(np.hstack(cols + [send_shift[q], send_turn[q][:, None].astype(float)]))
        got = self._exchange(static, sum(widths) + 4)
        for q, (o, c) in self._recv.items():
            a = got[q]
            col = 0
            for name, width in zip(names, widths):
                dst = getattr(state, name)
                dst[o:o + c] = a[:, col:col + width].reshape((c,) + dst.shape[1:]).astype(dst.dtype)
                col += width
            state.shift[o:o + c] = a[:, col:col + 3]
            turn[o - n:o - n + c] = a[:, col + 3].astype(np.int64)
        self.ghost_owner = owner
        self.ghost_turn = turn
        self._send_buf = None
        self.refresh_halo(state, count=False)

    def _exchange(self, outgoing: dict, width: int) -> dict:
        """Point-to-point exchange of float64 row blocks with the ranks in the send/recv lists."""
        MPI = self.MPI
        reqs = []
        incoming = {}
        for q, (o, c) in self._recv.items():
            buf = np.empty((c, width))
            incoming[q] = buf
            reqs.append(self.comm.Irecv(buf, source=q, tag=7))
        for q, buf in outgoing.items():
            reqs.append(self.comm.Isend(buf, dest=q, tag=7))
        MPI.Request.Waitall(reqs)
        return incoming

    def start_refresh(self, state) -> None:
        """Post this step's ghost messages (x, v, w) and refresh periodic self-images; see finish_refresh."""
        t = time.perf_counter()
        n = state.n_local
        m = len(self._self_src)
        if m and self.order > 1:
            refresh_turned(n, self._self_src, self._self_turn, m, self.order, state.x, state.v, state.w)
        elif m:
            refresh_ghosts(n, self._self_src, m, state.x, state.v, state.w)
        if self._send_buf is None:
            self._send_buf = {q: np.empty((len(rows), 9)) for q, rows in self._send.items()}
            self._recv_buf = {q: np.empty((c, 9)) for q, (o, c) in self._recv.items()}
        reqs = [self.comm.Irecv(self._recv_buf[q], source=q, tag=9) for q in self._recv]
        for q, rows in self._send.items():
            buf = self._send_buf[q]
            if self.order > 1:
                pack_xvw_turned(rows, self._send_turn[q], self.order, state.x, state.v, state.w, buf)
            else:
                pack_xvw(rows, state.x, state.v, state.w, buf)
            reqs.append(self.comm.Isend(buf, dest=q, tag=9))
        self._reqs = reqs
        self.comm_seconds += time.perf_counter() - t

    def finish_refresh(self, state, count: bool = True) -> None:
        """Wait for the ghost messages posted by start_refresh and unpack them."""
        t = time.perf_counter()
        self.MPI.Request.Waitall(self._reqs)
        self._reqs = []
        for q, (o, c) in self._recv.items():
            unpack_xvw(o, self._recv_buf[q], state.x, state.v, state.w)
        if count:
            self.halo_bytes += sum(b.nbytes for b in self._send_buf.values())
            self._halo_steps = getattr(self, "_halo_steps", 0) + 1
        self.comm_seconds += time.perf_counter() - t

    def refresh_halo(self, state, count: bool = True) -> None:
        """Refresh ghost x, v, w from their owners: one message per neighbour rank."""
        self.start_refresh(state)
        self.finish_refresh(state, count)

    def halo_bytes_per_step(self) -> float:
        steps = getattr(self, "_halo_steps", 0)
        return self.halo_bytes / steps if steps else 0.0


def measure_message_costs(comm=None, sizes=(9, 900, 9000, 36000), repeats: int = 2000) -> dict:
    """Point-to-point latency [s] and time per byte [s/B] (ping-pong between ranks 0 and 1, half the round
    trip, least squares over message sizes of float64 rows), and the time of one small allreduce [s] (the
    2-float max of every step). Collective over comm (>= 2 ranks); every rank gets the same dict."""
    MPI = _mpi()
    comm = comm if comm is not None else MPI.COMM_WORLD
    if comm.size < 2:
        raise ValueError("measure_message_costs needs at least 2 ranks (run it under mpiexec -n 2)")
    rows = []
    for n in (sizes[0],) + tuple(sizes):    # the first round only warms up the transport
        buf = np.zeros(n)
        times = np.empty(repeats)
        comm.Barrier()
        for k in range(repeats):
            t = time.perf_counter()
            if comm.rank == 0:
                comm.Send(buf, dest=1, tag=3)
                comm.Recv(buf, source=1, tag=3)
            elif comm.rank == 1:
                comm.Recv(buf, source=0, tag=3)
                comm.Send(buf, dest=0, tag=3)
            times[k] = time.perf_counter() - t
        # the median call: on a shared machine other processes delay some calls by a scheduler slice
        rows.append((buf.nbytes, float(np.median(times)) / 2.0))
    rows = rows[1:]
    a = np.array(rows)
    beta, alpha = np.polyfit(a[:, 0], a[:, 1], 1)
    small = np.zeros(2)
    out_ = np.empty(2)
    times = np.empty(repeats)
    comm.Barrier()
    for k in range(repeats):
        t = time.perf_counter()
        comm.Allreduce(small, out_, op=MPI.MAX)
        times[k] = time.perf_counter() - t
    allreduce = float(np.median(times))
    res = {"latency_s": float(max(alpha, 0.0)), "seconds_per_byte": float(beta), "allreduce_s": float(allreduce),
           "ranks": comm.size, "pingpong": [(int(b), float(s)) for b, s in rows]}
    return comm.bcast(res, root=0)


def _append_rows(state, arrivals) -> None:
    """Append the particles other ranks sent (dicts of the migrating fields) after the owned rows."""
    m = sum(len(p["gid"]) for p in arrivals)
    state.reserve(state.n_local + m)
    k = state.n_local
    for p in arrivals:
        c = len(p["gid"])
        for name in state.migrate_fields:
            getattr(state, name)[k:k + c] = p[name]
        k += c
    state.n_local = k
