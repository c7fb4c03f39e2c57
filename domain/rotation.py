"""Rotational periodicity about the z axis: kernels for a wedge whose two faces are each other's images.

A run of ``order`` n (2 or 4) models the wedge W_n of angle 2 pi / n about the z axis through the origin
(n = 2: y > 0, and y = 0 with x >= 0; n = 4: x > 0 and y >= 0, and the axis itself) as one of n identical
copies of the full cylinder: a grain that leaves W_n through one face comes back through the other, turned,
and a grain near a face sees the images of the grains near the other (turned by k steps of 2 pi / n,
k = 1 .. n - 1; near the axis every k). This removes the rigid symmetry planes of a sector, whose excluded
volume leaves a loose wedge along the axis (studies/sector_check/full_size_plane_layer).

Only half and quarter turns: (x, y) -> (-x, -y) and (x, y) -> (-y, x) are exact in floating point, so an
image is bit for bit its owner turned, a vector turned back and forth is the same bits, and a pair seen from
either side is the same pair turned.

Copy index: particle row r of turn count ``turns`` (the steps it was turned by when it re-entered W_n, summed
mod n) stands for copy ``turns`` of its grain in the full cylinder; an image turned by k more steps stands for
copy turns + k. Contact history is kept keyed by the two global ids and the copies' difference, and stored in
the frame of the lower-id partner's copy 0 (vcc.engine.neighbor), so a re-entry, a migration or a checkpoint
never invalidates it.

Known limit: the energy ledger's dissipation of a contact between a grain and its own image (a grain within
sqrt(2) radii of the axis of a 90 deg wedge) is not counted (both rows of such a pair carry the same id, and the
ledger counts a pair where its lower-id row is owned); its forces and stored energy are.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

ORDERS = (1, 2, 4)     # 360, 180, 90 deg
# contact-history keys: (gid_lo << 32) | (copy difference << COPY_SHIFT) | gid_hi; the ids below 2^COPY_SHIFT
COPY_SHIFT = 29
KEY_GID_MASK = (1 << COPY_SHIFT) - 1


def check_order(order) -> int:
    """The rotational order as an int; raises naming the value and what is allowed."""
    if not isinstance(order, (int, np.integer)) or int(order) not in ORDERS:
        raise ValueError(f"rotational order = {order!r} is not allowed: one of {ORDERS} (a wedge of 360, 180 or "
                         "90 deg about the z axis)")
    return int(order)


def order_of_sector(sector: float) -> int:
    """The rotational order of a sector of ``sector`` [rad] (2 pi, pi, pi/2)."""
    n = 2.0 * math.pi / float(sector)
    k = int(round(n))
    if abs(n - k) > 1e-9 or k not in ORDERS:
        raise ValueError(f"sector = {sector!r} rad is not allowed: 2 pi, pi or pi/2 (360, 180, 90 deg)")
    return k


@njit(cache=True, inline="always")
def turn_xy(a, b, quarters):
    """(a, b) turned by ``quarters`` quarter turns about z (exact)."""
    q = quarters & 3
    if q == 0:
        return a, b
    if q == 1:
        return -b, a
    if q == 2:
        return -a, -b
    return b, -a


@njit(cache=True, inline="always")
def quarters_of(steps, order):
    """Quarter turns of ``steps`` steps of 2 pi / order."""
    return (steps * (4 // order)) & 3


@njit(cache=True, inline="always")
def in_wedge(x, y, order):
    if order == 4:
        return (x > 0.0 and y >= 0.0) or (x == 0.0 and y == 0.0)
    if order == 2:
        return y > 0.0 or (y == 0.0 and x >= 0.0)
    return True


@njit(cache=True, inline="always")
def wedge_distance(x, y, order):
    """Distance [m] of the point (x, y) from W_order (0 inside)."""
    if order == 2:
        return max(0.0, -y)
    if order == 4:
        if x >= 0.0 and y >= 0.0:
            return 0.0
        rho = math.sqrt(x * x + y * y)
        d1 = abs(y) if x >= 0.0 else rho      # the half-plane y = 0, x >= 0
        d2 = abs(x) if y >= 0.0 else rho      # the half-plane x = 0, y >= 0
        return min(d1, d2)
    return 0.0


def turned_positions(x: np.ndarray, k: int, order: int) -> np.ndarray:
    """Copy of the points x [m] turned by k steps of 2 pi / order about z (exact)."""
    out = np.array(x, float, copy=True)
    q = (int(k) * (4 // order)) & 3
    if q == 1:
        out[:, 0], out[:, 1] = -x[:, 1], x[:, 0]
    elif q == 2:
        out[:, 0], out[:, 1] = -x[:, 0], -x[:, 1]
    elif q == 3:
        out[:, 0], out[:, 1] = x[:, 1], -x[:, 0]
    return out


@njit(cache=True, error_model="numpy")
def wrap_wedge(x, n, order, steps):
    """Turn each of the first n positions into W_order by whole steps; steps[i] = the steps of 2 pi / order it
    was turned by (0 .. order - 1). Returns the number of particles turned."""
    moved = 0
    q1 = 4 // order
    for i in range(n):
        s = 0
        a, b = x[i, 0], x[i, 1]
        while not in_wedge(a, b, order) and s < order:
            a, b = turn_xy(a, b, q1)
            s += 1
        steps[i] = s
        if s:
            x[i, 0], x[i, 1] = a, b
            moved += 1
    return moved


@njit(cache=True, error_model="numpy")
def turn_rows(a, steps, order):
    """Turn the 3-vectors a[i] (x, y components first) by steps[i] steps of 2 pi / order."""
    for i in range(steps.shape[0]):
        q = quarters_of(steps[i], order)
        if q:
            a[i, 0], a[i, 1] = turn_xy(a[i, 0], a[i, 1], q)


def turn_particles(state, steps: np.ndarray, order: int) -> None:
    """After wrap_wedge: turn every vector field a particle carries (state.turn_fields: velocities, spins,
    wall histories, ...) with its position, and add the steps to its turn count. Owned rows only; steps of
    length n_local."""
    moved = np.flatnonzero(steps)
    if not len(moved):
        return
    sub = np.ascontiguousarray(steps[moved])
    for name in state.turn_fields:
        a = getattr(state, name)
        block = np.ascontiguousarray(a[moved])
        per_row = block[0].size // 3
        flat = block.reshape(-1, 3)
        turn_rows(flat, np.repeat(sub, per_row), order)
        a[moved] = flat.reshape(block.shape)
    t = state.turns
    t[moved] = (t[moved] + sub) % order


@njit(cache=True, error_model="numpy")
def rotational_images(x, radius, n_rows, order, reach, src, step):
    """Images of rows 0 .. n_rows - 1 turned by k = 1 .. order - 1 steps that lie within radius + reach [m]
    of W_order: src (the row each copies) and step (its k). Returns the count, which may exceed the buffers'
    capacity (then they are only counted)."""
    cap = src.shape[0]
    n_img = 0
    q1 = 4 // order
    for i in range(n_rows):
        cut = radius[i] + reach
        for k in range(1, order):
            a, b = turn_xy(x[i, 0], x[i, 1], (k * q1) & 3)
            if wedge_distance(a, b, order) < cut:
                if n_img < cap:
                    src[n_img] = i
                    step[n_img] = k
                n_img += 1
    return n_img


@njit(cache=True, error_model="numpy")
def wedge_candidates(x, radius, order, k, reach, out):
    """Rows whose image turned by k steps lies within radius + reach [m] of W_order into out; returns count."""
    m = 0
    q = (k * (4 // order)) & 3
    for i in range(x.shape[0]):
        a, b = turn_xy(x[i, 0], x[i, 1], q)
        if wedge_distance(a, b, order) < radius[i] + reach:
            out[m] = i
            m += 1
    return m


@njit(cache=True, error_model="numpy")
def refresh_turned(first, src, step, count, order, x, v, w):
    """Rows first + g = rows src[g] (x, v, w) turned by step[g] steps of 2 pi / order, for g < count."""
    for g in range(count):
        s = src[g]
        t = first + g
        q = quarters_of(step[g], order)
        x[t, 0], x[t, 1] = turn_xy(x[s, 0], x[s, 1], q)
        v[t, 0], v[t, 1] = turn_xy(v[s, 0], v[s, 1], q)
        w[t, 0], w[t, 1] = turn_xy(w[s, 0], w[s, 1], q)
        x[t, 2] = x[s, 2]
        v[t, 2] = v[s, 2]
        w[t, 2] = w[s, 2]


@njit(cache=True, error_model="numpy")
def pack_xvw_turned(rows, step, order, x, v, w, buf):
    """buf[k] = (x, v, w) of row rows[k] turned by step[k] steps (9 floats): the per-step halo message."""
    for k in range(rows.shape[0]):
        r = rows[k]
        q = quarters_of(step[k], order)
        buf[k, 0], buf[k, 1] = turn_xy(x[r, 0], x[r, 1], q)
        buf[k, 3], buf[k, 4] = turn_xy(v[r, 0], v[r, 1], q)
        buf[k, 6], buf[k, 7] = turn_xy(w[r, 0], w[r, 1], q)
        buf[k, 2] = x[r, 2]
        buf[k, 5] = v[r, 2]
        buf[k, 8] = w[r, 2]
