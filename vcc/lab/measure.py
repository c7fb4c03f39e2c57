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
