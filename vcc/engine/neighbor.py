"""Neighbour search for polydisperse packings: one cell grid per size class (as LAMMPS ``neigh_modify multi``).

Particles are split into size classes whose radii differ by at most a factor ``class_ratio``. Class c has
its own grid with cell size h_c >= 2 r_max(c) + skin. Pairs within a class are found in the 27 cells of
the class's own grid; a pair of classes a < b is found once, by the smaller particle looking into the 27
cells of the coarser grid b (h_b >= r_max(a) + r_max(b) + skin). Each particle thus visits 27 cells per
class not finer than its own, and the cost stays linear in N however wide the radius span.

The list is a half list of candidate pairs within r_i + r_j + skin; it is rebuilt when any particle has
moved more than skin / 2 since the last build. Output buffers have a fixed capacity; when they overflow the
build only counts, and the caller grows them and builds again, so no pair is ever dropped.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from domain.rotation import COPY_SHIFT, quarters_of, turn_xy


@njit(cache=True, error_model="numpy")
def build_pairs(x, shift, radius, gid, cls, class_rmax, n_local, n_total, ghost_owner, skin, pair_p, pair_q):
    """Fill (pair_p, pair_q) with candidate pairs; return the number of pairs found (may exceed capacity).

    Each pair is stored with the smaller global id first. Kept: owned-owned pairs once; owned-ghost pairs once per owned partner, except a periodic image of a
    particle of this rank (ghost_owner >= 0), kept only when the owned particle has the smaller global id
    (its image pair is the same contact).
    """
    n_cls = class_rmax.shape[0]
    cap = pair_p.shape[0]
    pos = np.empty((n_total, 3))
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for i in range(n_total):
        for d in range(3):
            pos[i, d] = x[i, d] + shift[i, d]
            lo[d] = min(lo[d], pos[i, d])
            hi[d] = max(hi[d], pos[i, d])
    count_cls = np.zeros(n_cls, np.int64)
    for i in range(n_total):
        count_cls[cls[i]] += 1
    # per-class grid geometry
    h = np.empty(n_cls)
    dims = np.empty((n_cls, 3), np.int64)
    offset = np.zeros(n_cls + 1, np.int64)
    for c in range(n_cls):
        hc = 2.0 * class_rmax[c] + skin
        while True:
            nc = 1
            for d in range(3):
                dims[c, d] = int((hi[d] - lo[d]) / hc) + 1
                nc *= dims[c, d]
            if nc <= 4 * count_cls[c] + 64:
                break
            hc *= 1.26  # coarser cells are still correct, they only hold more particles
        h[c] = hc
        offset[c + 1] = offset[c] + nc
    # counting sort of the particles by cell, in int32 and without a second copy of the cell starts (the
    # build is the peak of memory at a rebuild): counts go to start[cell + 2]; after the prefix sum
    # start[cell + 1] is where cell begins and advances while it is filled, so that afterwards cell holds
    # items[start[cell]:start[cell + 1]], in increasing row order as before
    cell_of = np.empty(n_total, np.int32)
    cell_start = np.zeros(offset[n_cls] + 2, np.int32)
    for i in range(n_total):
        c = cls[i]
        ix = int((pos[i, 0] - lo[0]) / h[c])
        iy = int((pos[i, 1] - lo[1]) / h[c])
        iz = int((pos[i, 2] - lo[2]) / h[c])
        cell = offset[c] + (iz * dims[c, 1] + iy) * dims[c, 0] + ix
        cell_of[i] = cell
        cell_start[cell + 2] += 1
    for c in range(2, cell_start.shape[0]):
        cell_start[c] += cell_start[c - 1]
    items = np.empty(n_total, np.int32)
    for i in range(n_total):
        slot = cell_start[cell_of[i] + 1]
        items[slot] = i
        cell_start[cell_of[i] + 1] = slot + 1
    n_pairs = 0
    for i in range(n_total):
        a = cls[i]
        i_local = i < n_local
        ri = radius[i]
        b0 = a if i_local else a + 1
        for b in range(b0, n_cls):
            hb = h[b]
            cx = int((pos[i, 0] - lo[0]) / hb)
            cy = int((pos[i, 1] - lo[1]) / hb)
            cz = int((pos[i, 2] - lo[2]) / hb)
            for zz in range(max(cz - 1, 0), min(cz + 2, dims[b, 2])):
                for yy in range(max(cy - 1, 0), min(cy + 2, dims[b, 1])):
                    for xx in range(max(cx - 1, 0), min(cx + 2, dims[b, 0])):
                        cell = offset[b] + (zz * dims[b, 1] + yy) * dims[b, 0] + xx
                        for s in range(cell_start[cell], cell_start[cell + 1]):
                            j = items[s]
                            if b == a and j <= i:
                                continue
                            j_local = j < n_local
                            if i_local and not j_local:
                                if ghost_owner[j - n_local] >= 0 and gid[i] > gid[j]:
                                    continue
                            elif j_local and not i_local:
                                if ghost_owner[i - n_local] >= 0 and gid[j] > gid[i]:
                                    continue
                            elif not i_local:
                                continue
                            dx = pos[j, 0] - pos[i, 0]
                            dy = pos[j, 1] - pos[i, 1]
                            dz = pos[j, 2] - pos[i, 2]
                            cut = ri + radius[j] + skin
                            if dx * dx + dy * dy + dz * dz < cut * cut:
                                if n_pairs < cap:
                                    # canonical orientation: smaller global id first
                                    if gid[i] < gid[j]:
                                        pair_p[n_pairs] = i
                                        pair_q[n_pairs] = j
                                    else:
                                        pair_p[n_pairs] = j
                                        pair_q[n_pairs] = i
                                n_pairs += 1
    return n_pairs


@njit(cache=True, error_model="numpy")
def owned_first(pair_p, pair_q, n_pairs, n_local):
    """Reorder the list in place, stably, so the pairs among owned particles come first (they can be evaluated
    while the halo is in flight); return their number. Only the pairs with a ghost are copied aside."""
    n_ghostly = 0
    for k in range(n_pairs):
        if pair_p[k] >= n_local or pair_q[k] >= n_local:
            n_ghostly += 1
    gp = np.empty(n_ghostly, pair_p.dtype)
    gq = np.empty(n_ghostly, pair_q.dtype)
    m = 0
    g = 0
    for k in range(n_pairs):
        a = pair_p[k]
        b = pair_q[k]
        if a >= n_local or b >= n_local:
            gp[g] = a
            gq[g] = b
            g += 1
        else:
            pair_p[m] = a
            pair_q[m] = b
            m += 1
    for k in range(n_ghostly):
        pair_p[m + k] = gp[k]
        pair_q[m + k] = gq[k]
    return m


@njit(cache=True, error_model="numpy", inline="always")
def _has_bits(value):
    # any bit set, -0.0 included: a history of signed zero is carried as it is
    return value != 0.0 or math.copysign(1.0, value) < 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _key(pair_p, pair_q, k, gid, copy, order):
    """(key, copy of the lower-id row) of pair k: (gid_lo << 32) | (copy difference << COPY_SHIFT) | gid_hi.

    The copy difference (domain.rotation: 0 without rotational periodicity) tells apart the contacts of one
    grain with several copies of another (near the axis of a wedge); the history is stored turned back by the
    lower-id row's copy, so that the same contact seen from another copy (the other partner's rank, after a
    re-entry) finds it."""
    i = pair_p[k]
    j = pair_q[k]
    a = gid[i]
    b = gid[j]
    if a > b:
        a, b = b, a
        i, j = j, i
    c = 0
    dc = 0
    if order > 1:
        c = copy[i]
        dc = (copy[j] - c) % order
    return (a << 32) | (dc << COPY_SHIFT) | b, c


@njit(cache=True, error_model="numpy")
def contact_history(pair_p, pair_q, n_pairs, gid, copy, order, ht, hr):
    """(keys, ht, hr) of the pairs whose history is not all zero, sorted by key: the contacts a rebuild must
    carry over (the vectors in the frame of the lower-id partner's copy 0: _key).

    A pair without history would start from zero anyway; leaving it out (~30 % of the candidate pairs in a
    dense packing) shrinks what a rebuild holds twice and what migrates between ranks. Sorted here, while the
    new list does not exist yet, so that carry_history needs no sort of its own at the peak of memory.
    """
    m = 0
    for k in range(n_pairs):
        if (_has_bits(ht[k, 0]) or _has_bits(ht[k, 1]) or _has_bits(ht[k, 2]) or _has_bits(hr[k, 0])
                or _has_bits(hr[k, 1]) or _has_bits(hr[k, 2])):
            m += 1
    keys = np.empty(m, np.int64)
    rows = np.empty(m, np.int64)
    turn = np.zeros(m, np.int64)
    m = 0
    for k in range(n_pairs):
        if (_has_bits(ht[k, 0]) or _has_bits(ht[k, 1]) or _has_bits(ht[k, 2]) or _has_bits(hr[k, 0])
                or _has_bits(hr[k, 1]) or _has_bits(hr[k, 2])):
            keys[m], c = _key(pair_p, pair_q, k, gid, copy, order)
            turn[m] = (order - c) % order if order > 1 else 0
            rows[m] = k
            m += 1
    order_ = np.argsort(keys)
    out_k = np.empty(m, np.int64)
    out_t = np.empty((m, 3))
    out_r = np.empty((m, 3))
    for s in range(m):
        k = rows[order_[s]]
        out_k[s] = keys[order_[s]]
        for d in range(3):
            out_t[s, d] = ht[k, d]
            out_r[s, d] = hr[k, d]
        q = quarters_of(turn[order_[s]], order) if order > 1 else 0
        if q:
            out_t[s, 0], out_t[s, 1] = turn_xy(out_t[s, 0], out_t[s, 1], q)
            out_r[s, 0], out_r[s, 1] = turn_xy(out_r[s, 0], out_r[s, 1], q)
    return out_k, out_t, out_r


@njit(cache=True, error_model="numpy")
def carry_history(old_keys, old_ht, old_hr, pair_p, pair_q, n_pairs, gid, copy, order, new_ht, new_hr):
    """transfer_history onto the list (pair_p, pair_q), its keys made on the fly rather than stored; old keys
    already sorted (contact_history) are used as they are; the vectors turned into each pair's frame."""
    n_old = old_keys.shape[0]
    ordered = True
    for s in range(1, n_old):
        if old_keys[s] < old_keys[s - 1]:
            ordered = False
            break
    if not ordered:   # history that migrated between ranks or came from a checkpoint
        order_ = np.argsort(old_keys)
        old_keys = old_keys[order_]
        old_ht = old_ht[order_]
        old_hr = old_hr[order_]
    for k in range(n_pairs):
        key, c = _key(pair_p, pair_q, k, gid, copy, order)
        s = np.searchsorted(old_keys, key)
        if s < n_old and old_keys[s] == key:
            for d in range(3):
                new_ht[k, d] = old_ht[s, d]
                new_hr[k, d] = old_hr[s, d]
            q = quarters_of(c, order) if order > 1 else 0
            if q:
                new_ht[k, 0], new_ht[k, 1] = turn_xy(new_ht[k, 0], new_ht[k, 1], q)
                new_hr[k, 0], new_hr[k, 1] = turn_xy(new_hr[k, 0], new_hr[k, 1], q)
        else:
            for d in range(3):
                new_ht[k, d] = 0.0
                new_hr[k, d] = 0.0


@njit(cache=True, error_model="numpy")
def pair_keys(pair_p, pair_q, n_pairs, gid, copy, order):
    """Key of each pair (_key: the two global ids and, rotationally periodic, the copies' difference)."""
    keys = np.empty(n_pairs, np.int64)
    for k in range(n_pairs):
        keys[k], _ = _key(pair_p, pair_q, k, gid, copy, order)
    return keys


@njit(cache=True, error_model="numpy")
def canonical_history(pair_p, pair_q, n_pairs, gid, copy, order, ht, hr):
    """Copies of ht, hr [n_pairs] turned into the frame of each pair's lower-id partner's copy 0 (_key): the
    form a checkpoint stores."""
    out_t = ht[:n_pairs].copy()
    out_r = hr[:n_pairs].copy()
    if order > 1:
        for k in range(n_pairs):
            _, c = _key(pair_p, pair_q, k, gid, copy, order)
            q = quarters_of((order - c) % order, order)
            if q:
                out_t[k, 0], out_t[k, 1] = turn_xy(out_t[k, 0], out_t[k, 1], q)
                out_r[k, 0], out_r[k, 1] = turn_xy(out_r[k, 0], out_r[k, 1], q)
    return out_t, out_r


@njit(cache=True, error_model="numpy")
def transfer_history(old_keys, old_ht, old_hr, new_keys, new_ht, new_hr):
    """Carry contact history over a rebuild by matching pair keys; new pairs start from zero."""
    order = np.argsort(old_keys)
    sorted_keys = old_keys[order]
    n_old = sorted_keys.shape[0]
    for k in range(new_keys.shape[0]):
        s = np.searchsorted(sorted_keys, new_keys[k])
        if s < n_old and sorted_keys[s] == new_keys[k]:
            o = order[s]
            for d in range(3):
                new_ht[k, d] = old_ht[o, d]
                new_hr[k, d] = old_hr[o, d]
        else:
            for d in range(3):
                new_ht[k, d] = 0.0
                new_hr[k, d] = 0.0


@njit(cache=True, error_model="numpy")
def spatial_order(x, n, cell):
    """Permutation sorting the first n particles by cell (z, y, x) of size ``cell`` [m], for memory locality."""
    lo = np.full(3, np.inf)
    for i in range(n):
        for d in range(3):
            lo[d] = min(lo[d], x[i, d])
    key = np.empty(n, np.int64)
    for i in range(n):
        ix = int((x[i, 0] - lo[0]) / cell)
        iy = int((x[i, 1] - lo[1]) / cell)
        iz = int((x[i, 2] - lo[2]) / cell)
        key[i] = (iz * 1048576 + iy) * 1048576 + ix
    return np.argsort(key, kind="mergesort")
