"""What a decomposition needs and costs, without MPI: the halo's thickness requirement, ghost selection, and
the whole decomposition of P virtual ranks in one process.

``MPIDomain`` uses ``ghost_sends`` and ``halo_requirement`` for its own ranks; ``plan_decomposition`` runs the
same RCB (``build_rcb`` with identity reductions) and the same ghost selection for every virtual rank, so the
ghost counts and halo bytes it reports are the ones ``MPIDomain`` would build for the same particles
(``tests/domain/test_scaleout.py`` checks them against ``MPIDomain`` on 2 and 4 ranks).

The local halo range. Rank q imports as ghosts every particle j (of any rank) within r_j + r_max(q) + skin
of its box, r_max(q) its largest owned radius, and keeps them until the next neighbour rebuild, which the
engine triggers as soon as any particle has moved skin/2. Correctness needs no minimum box thickness: each
ghost is sent straight from its owner to every rank within that reach (no relay through face neighbours),
the owner's particle is inside its own box at the rebuild so it is nearer its own boundary than any other
box, migration is all-to-all, and the pair list is fixed until the next rebuild. (tests/domain/test_mpi.py runs a
box thinner than one of its grains bit for bit.) What thickness buys is a bounded halo: a box at least

    t(q) = r_max(q) + R_meet(q) + skin + skin / 2

thick on every cut axis, R_meet(q) being the largest radius among q and the ranks whose boxes come within
r_max(q) + r_max(p) + skin of q's (what its boundary particles can meet), gets its ghosts only from boxes
within one local range, even after a skin/2 drift. It is the *local* range: a fine subdomain far from the
coarse zone only needs fine-grain thickness. ``halo_requirement`` computes it, ``MPIDomain`` reports the
boxes thinner than it (and refuses them with ``strict_halo``), ``largest_feasible_ranks`` finds the largest
rank count without any.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import numpy as np

from .rcb import build_rcb, point_box_distance_sq
from .rotation import turned_positions, wedge_candidates

HALO_FLOATS_PER_GHOST = 9          # x, v, w refreshed every step (domain.mpi.pack_xvw)
BYTES_PER_FLOAT = 8


def _identity(a):
    return a


def _minmax_identity(a, b):
    return a, b


def boxes_distance_sq(lo, hi, lo_all, hi_all) -> np.ndarray:
    """Squared distance [m^2] from the box (lo, hi) to each box (rows of lo_all, hi_all); inf bounds allowed."""
    with np.errstate(invalid="ignore"):
        d = np.maximum(np.maximum(lo_all - hi[None, :], lo[None, :] - hi_all), 0.0)
    d = np.where(np.isfinite(d), d, 0.0)
    return (d * d).sum(axis=1)


def rank_rmax(owner: np.ndarray, radius: np.ndarray, n_ranks: int) -> np.ndarray:
    """Largest radius [m] owned by each rank (0 for an empty one)."""
    out = np.zeros(n_ranks)
    np.maximum.at(out, owner, radius)
    return out


def halo_requirement(lo: np.ndarray, hi: np.ndarray, rmax_of: np.ndarray, skin: float) -> np.ndarray:
    """Thickness [m] each subdomain needs (see the module doc): r_max(q) + R_meet(q) + 1.5 skin."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    need = np.zeros(len(lo))
    for q in range(len(lo)):
        d2 = boxes_distance_sq(lo[q], hi[q], lo, hi)
        reach = rmax_of[q] + rmax_of + skin
        meet = float(rmax_of[d2 < reach * reach].max(initial=0.0))
        need[q] = rmax_of[q] + max(meet, rmax_of[q]) + 1.5 * skin
    return need


def thinnest(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Smallest finite extent [m] of each subdomain (inf where every axis is open)."""
    ext = np.asarray(hi, float) - np.asarray(lo, float)
    return np.where(np.isfinite(ext), ext, np.inf).min(axis=1)


def thickness_violations(lo, hi, required) -> list[tuple[int, int, float, float]]:
    """(rank, axis, thickness [m], required [m]) of every finite axis thinner than its rank's requirement."""
    ext = np.asarray(hi, float) - np.asarray(lo, float)
    req = np.broadcast_to(np.asarray(required, float), (len(ext),))
    bad = []
    for r in range(len(ext)):
        for d in range(3):
            if np.isfinite(ext[r, d]) and ext[r, d] < req[r]:
                bad.append((r, d, float(ext[r, d]), float(req[r])))
    return bad


def periodic_shifts(box_lo, box_hi, periodic) -> list[np.ndarray]:
    """Lattice vectors [m] of the periodic images to consider (the zero shift included)."""
    length = np.asarray(box_hi, float) - np.asarray(box_lo, float)
    return [np.array(s, float) * length for s in product(*[(-1, 0, 1) if periodic[d] else (0,) for d in range(3)])]


def ghost_sends(x: np.ndarray, r: np.ndarray, rank: int, lo_all: np.ndarray, hi_all: np.ndarray,
                rmax_of: np.ndarray, skin: float, r_max_global: float, shifts, order: int = 1) -> dict:
    """Rows of this rank's particles (x, r) to send to each rank q as ghosts: {q: [(rows, shift, step), ...]}.

    Particle i goes to q with image shift s when x_i + s is within r_i + r_max(q) + skin of q's box; q = rank
    only with a non-zero s (a periodic self-image). Rotationally periodic (``order`` > 1, domain.rotation; then
    ``shifts`` is the zero shift only) also its images turned by step = 1 .. order - 1 steps of 2 pi / order
    that lie within r_i + max r_max + skin of the wedge, to every rank (this one included) within
    r_i + r_max(q) + skin of them. Ranks in increasing order, shifts and steps in the given order.
    """
    n = len(x)
    lo_me, hi_me = lo_all[rank], hi_all[rank]
    reach = 2.0 * r_max_global + skin
    # particles deep inside their own box are nobody's ghost
    inner = np.minimum(x - lo_me, hi_me - x).min(axis=1) if n else np.zeros(0)
    cand = np.flatnonzero(inner < r + rmax_of.max() + skin)
    xc, rc = x[cand], r[cand]
    near_boxes = [boxes_distance_sq(lo_me + s, hi_me + s, lo_all, hi_all) < reach * reach for s in shifts]
    sends = {}
    if len(cand):
        for q in np.flatnonzero(np.any(near_boxes, axis=0)):
            q = int(q)
            for s, ok in zip(shifts, near_boxes):
                if not ok[q] or (q == rank and not s.any()):
                    continue
                cut = rc + rmax_of[q] + skin
                near = point_box_distance_sq(xc + s, lo_all[q], hi_all[q]) < cut * cut
                if near.any():
                    sends.setdefault(q, []).append((cand[near], s, 0))
    if order > 1 and n:
        zero = np.zeros(3)
        buf = np.empty(n, np.int64)
        for k in range(1, order):
            m = wedge_candidates(x, r, order, k, float(rmax_of.max()) + skin, buf)
            if not m:
                continue
            rows = buf[:m].copy()
            xk = turned_positions(x[rows], k, order)
            for q in range(len(lo_all)):
                cut = r[rows] + rmax_of[q] + skin
                near = point_box_distance_sq(xk, lo_all[q], hi_all[q]) < cut * cut
                if near.any():
                    sends.setdefault(q, []).append((rows[near], zero, k))
        sends = {q: sends[q] for q in sorted(sends)}
    return sends


@dataclass(frozen=True)
class DecompositionPlan:
    """Per-rank figures of a decomposition (arrays of length P)."""

    ranks: int
    owned: np.ndarray            # particles owned
    ghosts: np.ndarray           # ghosts held (received, periodic self-images included)
    sent: np.ndarray             # ghost rows sent to other ranks per step
    messages: np.ndarray         # halo messages sent per step (one per destination rank)
    pairs: np.ndarray            # candidate pairs evaluated (owned-owned once, owned-ghost per owned side)
    work: np.ndarray             # sum of the balancing weight
    thickness: np.ndarray        # [m] smallest finite extent of the box
    required: np.ndarray         # [m] halo_requirement
    lo: np.ndarray
    hi: np.ndarray

    @property
    def halo_bytes(self) -> np.ndarray:
        """Bytes of ghost x, v, w each rank sends per step."""
        return self.sent * HALO_FLOATS_PER_GHOST * BYTES_PER_FLOAT

    @property
    def imbalance(self) -> float:
        """max / mean of the work per rank."""
        return float(self.work.max() / max(self.work.mean(), 1e-300))

    @property
    def feasible(self) -> bool:
        return bool(np.all(self.thickness >= self.required))


def plan_decomposition(x: np.ndarray, radius: np.ndarray, weight: np.ndarray, n_ranks: int, skin: float,
                       lo=None, hi=None, periodic=(False, False, False), pairs=None) -> DecompositionPlan:
    """Decompose (x [m], radius [m]) over n_ranks virtual ranks by RCB of ``weight`` and build every rank's halo
    as MPIDomain does. lo, hi: the box [m] (needed on periodic axes; open elsewhere). pairs: optional (i, j)
    index arrays of the candidate pairs, counted on each owning rank."""
    x = np.asarray(x, float)
    radius = np.asarray(radius, float)
    region_lo = np.full(3, -np.inf)
    region_hi = np.full(3, np.inf)
    for d in range(3):
        if periodic[d]:
            region_lo[d], region_hi[d] = lo[d], hi[d]
    tree = build_rcb(x, np.asarray(weight, float), region_lo, region_hi, n_ranks, _identity, _minmax_identity)
    owner = tree.owner(x)
    rmax_of = rank_rmax(owner, radius, n_ranks)
    r_max_global = float(radius.max())
    shifts = periodic_shifts(lo, hi, periodic) if any(periodic) else [np.zeros(3)]
    order = np.argsort(owner, kind="stable")
    starts = np.searchsorted(owner[order], np.arange(n_ranks + 1))
    ghosts = np.zeros(n_ranks, np.int64)
    sent = np.zeros(n_ranks, np.int64)
    messages = np.zeros(n_ranks, np.int64)
    for p in range(n_ranks):
        rows = order[starts[p]:starts[p + 1]]
        for q, lst in ghost_sends(x[rows], radius[rows], p, tree.lo, tree.hi, rmax_of, skin, r_max_global,
                                  shifts).items():
            c = sum(len(item[0]) for item in lst)
            ghosts[q] += c
            if q != p:
                sent[p] += c
                messages[p] += 1
    owned = np.diff(starts)
    work = np.bincount(owner, weights=weight, minlength=n_ranks)
    n_pairs = np.zeros(n_ranks, np.int64)
    if pairs is not None:
        oi, oj = owner[pairs[0]], owner[pairs[1]]
        n_pairs = np.bincount(oi, minlength=n_ranks) + np.bincount(oj[oi != oj], minlength=n_ranks)
    return DecompositionPlan(ranks=n_ranks, owned=owned, ghosts=ghosts, sent=sent, messages=messages,
                             pairs=n_pairs, work=work, thickness=thinnest(tree.lo, tree.hi),
                             required=halo_requirement(tree.lo, tree.hi, rmax_of, skin), lo=tree.lo, hi=tree.hi)


def largest_feasible_ranks(x: np.ndarray, radius: np.ndarray, weight: np.ndarray, skin: float, p_max: int,
                           lo=None, hi=None, periodic=(False, False, False)) -> int:
    """Largest P <= p_max whose RCB of ``weight`` meets every subdomain's halo requirement (1 if none does).

    Bisection on P: feasibility falls with P (thinner boxes) though not strictly, so the answer is checked."""
    x = np.asarray(x, float)
    region_lo = np.full(3, -np.inf)
    region_hi = np.full(3, np.inf)
    for d in range(3):
        if periodic[d]:
            region_lo[d], region_hi[d] = lo[d], hi[d]

    def ok(p):
        if p == 1:
            return True
        tree = build_rcb(x, np.asarray(weight, float), region_lo, region_hi, p, _identity, _minmax_identity)
        rmax_of = rank_rmax(tree.owner(x), radius, p)
        return bool(np.all(thinnest(tree.lo, tree.hi) >= halo_requirement(tree.lo, tree.hi, rmax_of, skin)))

    if ok(p_max):
        return p_max
    good, bad = 1, p_max
    while bad - good > 1:
        mid = (good + bad) // 2
        if ok(mid):
            good = mid
        else:
            bad = mid
    return good
