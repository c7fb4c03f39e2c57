"""Measures of a sample's mechanical state that preparation, consolidation and the element test watch."""
from __future__ import annotations

import math

import numpy as np


def max_overlap_ratio(sim) -> float:
    """Largest pair overlap over the smaller radius [-] (all ranks)."""
    s = sim.state
    p, q = sim.pair_p[: sim.n_pairs], sim.pair_q[: sim.n_pairs]
    if len(p) == 0:
        return sim.domain.max(0.0)
    d = np.sqrt((((s.x[q] - s.x[p]) + (s.shift[q] - s.shift[p])) ** 2).sum(axis=1))
    ov = (s.radius[p] + s.radius[q] - d) / np.minimum(s.radius[p], s.radius[q])
    return sim.domain.max(float(max(ov.max(), 0.0)))


# growth_bound's resolution: thresholds 1 + GROWTH_STEP x j [-] for the counted (soft) limit
GROWTH_STEP = 1e-4


def growth_bound(sim, max_ratio: float, hard_ratio: float | None = None, allowed: int = 0,
                 max_growth: float = 0.03) -> float:
    """The largest factor g [-] (at most 1 + max_growth) by which every radius may grow at once so that at most
    ``allowed`` pairs (counted once, over all ranks) end with an overlap above ``max_ratio`` x their smaller
    radius and none above ``hard_ratio`` x it (default: max_ratio, i.e. none above max_ratio); < 1 where that
    already fails. Pair (i, j) at distance d keeps below ratio m while g <= d / (r_i + r_j - m min(r_i, r_j)).
    The counted limit is found on thresholds GROWTH_STEP apart (rounded down), from integer counts summed over
    the ranks: the same answer on any number of ranks. Pairs off the neighbour list were at least a skin apart
    at its build and have since closed by at most twice the largest displacement, so g - 1 is also held to
    (skin - 2 displacement) / (2 r_max): no pair off the list can touch after the growth."""
    s = sim.state
    n = s.n_local
    disp = float(np.sqrt(((s.x[:n] - s.x0[:n]) ** 2).sum(axis=1).max(initial=0.0)))
    r_max = float(sim.r_max)         # every rank's largest radius (a ghost's partner may be the largest)
    hard = max_ratio if hard_ratio is None else hard_ratio
    g_hard = 1.0 + max_growth
    if r_max > 0:
        g_hard = min(g_hard, 1.0 + max(sim.skin - 2.0 * disp, 0.0) / (2.0 * r_max))
    p, q = sim.pair_p[: sim.n_pairs], sim.pair_q[: sim.n_pairs]
    soft = None
    if len(p):
        d = np.sqrt((((s.x[q] - s.x[p]) + (s.shift[q] - s.shift[p])) ** 2).sum(axis=1))
        rs, rm = s.radius[p] + s.radius[q], np.minimum(s.radius[p], s.radius[q])
        g_hard = min(g_hard, float((d / (rs - hard * rm)).min()))
        if allowed > 0 and hard > max_ratio:
            gp, gq = s.gid[p], s.gid[q]
            # each pair once over the ranks: on the rank owning its member of the smaller global id
            mine = np.where(gp <= gq, p < n, q < n)
            soft = d[mine] / (rs[mine] - max_ratio * rm[mine])
    g_hard = -sim.domain.max(-g_hard)
    if allowed <= 0 or hard <= max_ratio:
        return g_hard
    # counts[j]: pairs that a growth to 1 + GROWTH_STEP j would take above max_ratio (g_pair < threshold)
    n_thr = int(math.ceil(max_growth / GROWTH_STEP)) + 1
    thresholds = 1.0 + GROWTH_STEP * np.arange(n_thr)
    local = np.zeros(n_thr, np.int64) if soft is None else \
        np.searchsorted(np.sort(soft), thresholds, side="left").astype(np.int64)
    counts = sim.domain.sum_int(local)
    ok = np.flatnonzero(counts <= allowed)
    # counts grow with the threshold: the last one allowed (none: a stage to relax)
    g_soft = float(thresholds[ok[-1]]) if len(ok) and ok[0] == 0 else 0.0
    return min(g_soft, g_hard)


def unbalanced_ratio(sim) -> float:
    """Mean |net force| on a grain over the mean normal force of a wall contact [-] (PFC's ratio, with the
    walls' mean contact force as the force scale)."""
    s = sim.state
    n = s.n_local
    f = sim.forces() + s.mass[:n, None] * sim.gravity[None, :]
    net = sim.domain.sum_exact(np.sqrt((f * f).sum(axis=1)))
    count = float(sim.domain.sum_int(np.array([n], np.int64))[0])
    wall_f = sum(w.reading.normal_force for w in sim.walls if w.reading is not None)
    wall_n = sum(w.reading.contacts for w in sim.walls if w.reading is not None)
    if wall_n == 0:
        return math.inf
    return (net / count) / (wall_f / wall_n)
