"""Recursive coordinate bisection by work (no MPI here: the reduction is passed in)."""
from __future__ import annotations

import numpy as np

N_BINS = 4096


class RCBTree:
    """Binary tree of axis-aligned cuts; leaf k is the subdomain of rank k."""

    def __init__(self, n_ranks: int):
        self.axis = []      # per internal node
        self.cut = []       # [m]
        self.left = []      # child node id, or -(rank + 1) for a leaf
        self.right = []
        self.n_ranks = n_ranks
        self.lo = np.zeros((n_ranks, 3))
        self.hi = np.zeros((n_ranks, 3))

    def owner(self, x: np.ndarray) -> np.ndarray:
        """Rank owning each position (vectorised walk down the tree)."""
        if self.n_ranks == 1 or not self.axis:
            return np.zeros(len(x), np.int64)
        axis = np.asarray(self.axis)
        cut = np.asarray(self.cut)
        left = np.asarray(self.left)
        right = np.asarray(self.right)
        node = np.zeros(len(x), np.int64)
        active = np.ones(len(x), bool)
        while active.any():
            idx = np.flatnonzero(active)
            nd = node[idx]
            go_left = x[idx, axis[nd]] < cut[nd]
            node[idx] = np.where(go_left, left[nd], right[nd])
            active[idx] = node[idx] >= 0
        return -node - 1


def build_rcb(x: np.ndarray, weight: np.ndarray, lo, hi, n_ranks: int, allreduce_sum, allreduce_minmax):
    """Cut the region [lo, hi) (inf allowed on open axes) into n_ranks boxes of equal total weight.

    x, weight: this rank's particles and their work. allreduce_sum(array) and allreduce_minmax(lo3, hi3)
    combine over all ranks (identity when run on one). Every rank computes the same tree.
    """
    tree = RCBTree(n_ranks)

    def recurse(idx, blo, bhi, r0, r1):
        # idx: rows of x inside this node, in increasing order (the same values a boolean mask would pick,
        # without touching all of x at every node: P nodes cost O(N log P), not O(N P))
        if r1 - r0 == 1:
            tree.lo[r0], tree.hi[r0] = blo, bhi
            return -(r0 + 1)
        pts = x[idx]
        plo = pts.min(axis=0) if len(pts) else np.full(3, np.inf)
        phi = pts.max(axis=0) if len(pts) else np.full(3, -np.inf)
        plo, phi = allreduce_minmax(plo, phi)
        ext_lo = np.where(np.isfinite(blo), blo, plo)
        ext_hi = np.where(np.isfinite(bhi), bhi, phi)
        extent = np.where(np.isfinite(ext_hi - ext_lo), ext_hi - ext_lo, 0.0)
        axis = int(np.argmax(extent))
        a0, a1 = ext_lo[axis], ext_hi[axis]
        if not a1 > a0:
            a1 = a0 + 1.0
        mid = r0 + (r1 - r0) // 2
        frac = (mid - r0) / (r1 - r0)
        coord = pts[:, axis]
        hist = np.histogram(coord, bins=N_BINS, range=(a0, a1), weights=weight[idx])[0] if len(pts) else \
            np.zeros(N_BINS)
        hist = allreduce_sum(hist)
        cum = np.cumsum(hist)
        total = cum[-1]
        if total <= 0:
            cut = a0 + frac * (a1 - a0)
        else:
            target = frac * total
            b = int(np.searchsorted(cum, target))
            prev = cum[b - 1] if b > 0 else 0.0
            inside = (target - prev) / hist[b] if hist[b] > 0 else 0.5
            cut = a0 + (b + inside) * (a1 - a0) / N_BINS
        node = len(tree.axis)
        tree.axis.append(axis)
        tree.cut.append(float(cut))
        tree.left.append(0)
        tree.right.append(0)
        lhi = bhi.copy()
        lhi[axis] = cut
        rlo = blo.copy()
        rlo[axis] = cut
        go_left = coord < cut
        tree.left[node] = recurse(idx[go_left], blo.copy(), lhi, r0, mid)
        tree.right[node] = recurse(idx[~go_left], rlo, bhi.copy(), mid, r1)
        return node

    recurse(np.arange(len(x)), np.asarray(lo, float).copy(), np.asarray(hi, float).copy(), 0, n_ranks)
    return tree


def point_box_distance_sq(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Squared distance [m^2] of each point to an axis-aligned box (infinite bounds allowed)."""
    d = np.maximum(np.maximum(lo - x, 0.0), x - hi)
    d = np.where(np.isfinite(d), d, 0.0)
    return (d * d).sum(axis=1)


def box_box_distance_sq(lo1, hi1, lo2, hi2) -> float:
    with np.errstate(invalid="ignore"):
        d = np.maximum(np.maximum(lo2 - hi1, lo1 - hi2), 0.0)
    d = np.where(np.isfinite(d), d, 0.0)
    return float((d * d).sum())


def check_thickness(lo: np.ndarray, hi: np.ndarray, interaction_range, largest_feasible: int | None = None) -> None:
    """Raise if a subdomain (rows of lo, hi [m]) is thinner than its interaction range [m] on a finite axis.

    interaction_range: one value, or one per subdomain (``domain.plan.halo_requirement``: the local range).
    largest_feasible: the largest rank count that would be accepted, named in the message when given.
    """
    ext = np.asarray(hi) - np.asarray(lo)
    need = np.broadcast_to(np.asarray(interaction_range, float), (len(ext),))
    for r in range(len(ext)):
        for d in range(3):
            if np.isfinite(ext[r, d]) and ext[r, d] < need[r]:
                hint = (f"at most {largest_feasible} ranks fit" if largest_feasible is not None
                        else "use fewer ranks")
                raise ValueError(
                    f"{len(ext)} ranks cannot host this domain: subdomain of rank {r} is {ext[r, d]:.4g} m thick "
                    f"along {'xyz'[d]}, thinner than the interaction range {need[r]:.4g} m its halo needs "
                    f"(largest radius it owns + largest radius it can meet + 1.5 skin); {hint}")
