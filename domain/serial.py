"""The one-rank stand-in for the parallel domain: periodic images as ghosts, reductions as identities.

Physics code calls the same operations on this and on the MPI domain and never knows how many ranks run.
"""
from __future__ import annotations

import math

import numpy as np

from .box import Box
from .ghosts import copy_rows, periodic_images, refresh_ghosts, wrap
from .rotation import check_order, refresh_turned, rotational_images, turn_particles, wrap_wedge


def _grown(cap: int, make, fill):
    """(count, buffers): fill(*make(cap)) with capacity grown until the count fits (a kernel that overflows its
    buffers only counts)."""
    while True:
        bufs = make(cap)
        count = fill(*bufs)
        if count <= cap:
            return count, bufs
        cap = int(count * 1.2) + 16


class SerialDomain:
    """Owns every particle; ghosts are periodic images of its own particles."""

    rank = 0
    size = 1

    def __init__(self, box: Box | None = None):
        self.box = box
        self.src = np.zeros(0, np.int64)
        self.ghost_owner = np.zeros(0, np.int64)   # owned row a ghost images (>= 0), or -1 (another rank's)
        self.order = 1                             # rotational periodicity about z (domain.rotation)
        self.ghost_turn = np.zeros(0, np.int64)    # steps of 2 pi / order each ghost is turned by

    def set_rotation(self, order: int) -> None:
        """Periodic under turns of 2 pi / order about the z axis (1: not); the next rebuild applies it."""
        self.order = check_order(order)

    # --- halo -------------------------------------------------------------------------------------
    comm_seconds = 0.0
    imbalance = 1.0

    def setup(self, state, interaction_range: float, distributed: bool = False) -> None:
        """One rank keeps every particle."""

    def set_box(self, box: Box) -> None:
        """A deforming periodic cell's new box (the next rebuild wraps and images with it)."""
        self.box = box

    def rebuild_halo(self, state, r_max: float, skin: float, history=None, work=None, wrap_positions=True):
        """Wrap owned particles into the box and recreate the ghosts (at neighbour-build steps only).

        Returns the contact history to carry over (unchanged: nothing migrates on one rank).
        """
        state.n_ghost = 0
        box = self.box
        if self.order > 1:
            return self._rebuild_wedge(state, r_max, skin, history, wrap_positions)
        self.ghost_turn = np.zeros(0, np.int64)
        if box is None or not any(box.periodic):
            self.src = np.zeros(0, np.int64)
            self.ghost_owner = self.src
            return history
        lo, hi = np.asarray(box.lo, float), np.asarray(box.hi, float)
        periodic = np.asarray(box.periodic, np.bool_)
        n = state.n_local
        if wrap_positions:   # a restart rebuilds without wrapping, so the bits follow the uninterrupted run
            wrap(state.x, n, lo, hi, periodic)
        count, (src, shift) = _grown(max(16, len(self.src), n // 2),
                                     lambda cap: (np.empty(cap, np.int64), np.zeros((cap, 3))),
                                     lambda src, shift: periodic_images(state.x, state.radius, n, lo, hi, periodic,
                                                                        r_max, skin, src, shift))
        state.reserve(n + count)
        state.n_ghost = count
        self.src = src[:count].copy()
        self.ghost_owner = self.src
        state.shift[n:n + count] = shift[:count]
        state.shift[:n] = 0.0
        for name in state.ghost_fields:   # the state names its static ghost data (vcc.engine.state)
            copy_rows(n, self.src, count, getattr(state, name))
        refresh_ghosts(n, self.src, count, state.x, state.v, state.w)
        return history

    def _rebuild_wedge(self, state, r_max, skin, history, wrap_positions):
        """Rotational periodicity: owned particles turned back into the wedge (with every vector they carry),
        then their images turned by 1 .. order - 1 steps within reach of the wedge. An image is not its owner's
        row for the sums (ghost_owner -1): each partner of a pair across a face evaluates it in its own frame,
        as a pair across ranks is (the turned geometry is bit for bit the same)."""
        n = state.n_local
        if wrap_positions:
            steps = np.zeros(n, np.int64)
            wrap_wedge(state.x, n, self.order, steps)
            turn_particles(state, steps, self.order)
        count, (src, step) = _grown(max(16, len(self.src), n // 4),
                                    lambda cap: (np.empty(cap, np.int64), np.empty(cap, np.int64)),
                                    lambda src, step: rotational_images(state.x, state.radius, n, self.order,
                                                                        r_max + skin, src, step))
        state.reserve(n + count)
        state.n_ghost = count
        self.src = src[:count].copy()
        self.ghost_turn = step[:count].copy()
        self.ghost_owner = np.full(count, -1, np.int64)
        state.shift[:n + count] = 0.0
        for name in state.ghost_fields:
            copy_rows(n, self.src, count, getattr(state, name))
        refresh_turned(n, self.src, self.ghost_turn, count, self.order, state.x, state.v, state.w)
        return history

    def start_refresh(self, state) -> None:
        self.refresh_halo(state)

    def finish_refresh(self, state) -> None:
        """Nothing in flight on one rank."""

    def refresh_halo(self, state) -> None:
        """Copy positions and velocities into the ghosts (every step)."""
        if state.n_ghost and self.order > 1:
            refresh_turned(state.n_local, self.src, self.ghost_turn, state.n_ghost, self.order, state.x, state.v,
                           state.w)
        elif state.n_ghost:
            refresh_ghosts(state.n_local, self.src, state.n_ghost, state.x, state.v, state.w)

    # --- reductions ---------------------------------------------------------------------------------
    def max(self, value: float) -> float:
        return value

    def max_array(self, values: np.ndarray) -> np.ndarray:
        return values

    def sum_int(self, values: np.ndarray) -> np.ndarray:
        return values

    def sum(self, value: float) -> float:
        return value

    def sum_exact(self, values: np.ndarray) -> float:
        """Correctly rounded sum: independent of the order of the values."""
        return math.fsum(np.asarray(values, float).ravel().tolist())

    def any(self, flag: bool) -> bool:
        return bool(flag)

    def allgather(self, obj):
        return [obj]

    def barrier(self) -> None:
        pass

    def halo_bytes_per_step(self) -> float:
        return 0.0

    def gather_by_gid(self, state, name: str) -> np.ndarray:
        """Owned values of a field ordered by global id (rank 0 holds the result)."""
        order = np.argsort(state.local("gid"), kind="stable")
        return state.local(name)[order]
