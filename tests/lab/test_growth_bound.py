"""vcc.lab.measure.growth_bound: how far the radius expansion of specimen generation may grow the grains in one
stage. Checked on hand-placed spheres against the closed form g = d / (r_i + r_j - m min(r_i, r_j)), and by
growing by the answer: the binding pair ends exactly at the allowed overlap ratio."""
import numpy as np
import pytest

import vcc
from vcc.lab.measure import GROWTH_STEP, growth_bound, max_overlap_ratio

R = 1.0e-3      # [m]


def spheres(x, radius, skin=None):
    model = vcc.ContactModel(vcc.LinearSpring(kn=1e4, ks=5e3), friction=0.0)
    parts = vcc.Particles(x=x, radius=radius, density=2650.0)
    settings = vcc.RunSettings(dt=1e-7, skin=skin if skin is not None else 0.5 * R)
    return vcc.Simulation(parts, model, settings, verbose=False, failure_path=None)


def test_the_closest_pair_sets_the_bound_and_growing_by_it_reaches_the_ratio():
    # pair A: radii R and 2R, 0.1 R apart; pair B (far from A): radii R, R, 0.05 R apart
    x = [[0, 0, 0], [3.1 * R, 0, 0], [0, 20 * R, 0], [2.05 * R, 20 * R, 0]]
    r = [R, 2 * R, R, R]
    sim = spheres(x, r)
    m = 0.005
    g_b = 2.05 / (2.0 - m)
    g = growth_bound(sim, m, max_growth=0.1)
    assert g == pytest.approx(g_b, rel=1e-12)
    sim.scale_radii(g)
    assert max_overlap_ratio(sim) == pytest.approx(m, rel=1e-9)
    # a factor-two error in the allowed ratio would give 2.05 / (2 - 2m): 0.25 % more
    assert abs(g - 2.05 / (2.0 - 2 * m)) > 1e-3


def test_an_overlap_above_the_ratio_asks_for_relaxation_first():
    sim = spheres([[0, 0, 0], [1.99 * R, 0, 0]], [R, R])       # 1 % overlap
    assert growth_bound(sim, 0.005) < 1.0
    assert growth_bound(sim, 0.005, hard_ratio=0.02, allowed=1) > 1.0   # one pair may stay above 0.5 %


def test_allowed_pairs_above_the_soft_ratio_and_none_above_the_hard_one():
    # three separate pairs of radius R at gaps 0.01 R, 0.03 R, 0.06 R
    gaps = (0.01, 0.03, 0.06)
    x, r = [], []
    for k, gap in enumerate(gaps):
        x += [[0, 10 * k * R, 0], [(2 + gap) * R, 10 * k * R, 0]]
        r += [R, R]
    sim = spheres(x, r)
    m, hard = 0.005, 0.03

    def g_pair(gap, ratio):
        return (2 + gap) / (2 - ratio)

    # none above m: the closest pair binds
    assert growth_bound(sim, m, max_growth=0.1) == pytest.approx(g_pair(0.01, m), rel=1e-12)
    # one pair may go above m: the second pair binds (on the GROWTH_STEP grid), unless the first one reaches
    # the hard ratio before
    g1 = growth_bound(sim, m, hard, allowed=1, max_growth=0.1)
    want = min(np.floor((g_pair(0.03, m) - 1.0) / GROWTH_STEP - 1e-9) * GROWTH_STEP + 1.0, g_pair(0.01, hard))
    assert g1 == pytest.approx(want, abs=1.01 * GROWTH_STEP)
    assert g1 > g_pair(0.01, m) + 0.005        # clearly more than with none allowed
    sim.scale_radii(g1)
    assert max_overlap_ratio(sim) <= hard * (1 + 1e-9)


def test_pairs_off_the_neighbour_list_are_guarded_by_the_skin():
    # two grains further apart than the skin: not listed; growth held to 1 + skin / (2 r_max)
    skin = 0.02 * R
    sim = spheres([[0, 0, 0], [2.5 * R, 0, 0]], [R, R], skin=skin)
    assert sim.n_pairs == 0
    assert growth_bound(sim, 0.005, max_growth=0.5) == pytest.approx(1.0 + skin / (2 * R), rel=1e-12)
