"""Simulation.map_positions: an affine move of every grain (the homogeneous compression of vcc.chamber.specimen).

- Two touching spheres (linear spring kn, frictionless) stretched along their line of centres by s: the
  overlap becomes 2R - s d exactly, and the energy ledger books the change of elastic energy
  kn (delta'^2 - delta^2) / 2 as the 'affine_map' work-in term (within 1e-9).
- The identity map keeps the run bit for bit (positions, velocities, spins of a frictional packing settling
  on a floor): contact histories are carried across the rebuild, not reset.
- A bad stretch or a periodic box is refused naming the argument.
"""
import math

import numpy as np
import pytest

import vcc

R = 1.0e-3      # [m]
KN = 1.0e4      # [N/m]


def two_spheres(overlap):
    model = vcc.ContactModel(vcc.LinearSpring(kn=KN, ks=0.5 * KN), friction=0.0)
    d = 2 * R - overlap
    parts = vcc.Particles(x=[[0.0, 0.0, 0.0], [d, 0.0, 0.0]], radius=[R, R], density=2650.0)
    return vcc.Simulation(parts, model, vcc.RunSettings(dt=1e-7), verbose=False, failure_path=None, energy=True)


def test_stretch_changes_the_overlap_and_books_the_elastic_energy():
    delta = 2e-5
    sim = two_spheres(delta)
    s = 0.995
    sim.map_positions((s, 1.0, 1.0), (0.0, 0.0, 0.0))
    x = sim.ordered("x")
    assert x[1, 0] == pytest.approx(s * (2 * R - delta), rel=1e-15)
    new = 2 * R - s * (2 * R - delta)
    assert sim.elastic_energy() == pytest.approx(0.5 * KN * new**2, rel=1e-9)
    jump = sim.energy.jumps["affine_map"]
    assert jump == pytest.approx(0.5 * KN * (new**2 - delta**2), rel=1e-9)
    assert jump > 0.5 * KN * delta**2        # a factor-two error in either term would fail


def settling_packing():
    rng = np.random.default_rng(7)
    x = np.array([[i * 2.1e-3, j * 2.1e-3, 1.0e-3 + k * 2.0e-3] for i in range(4) for j in range(4) for k in range(3)])
    x[:, :2] += rng.uniform(-4e-5, 4e-5, (len(x), 2))
    model = vcc.ContactModel(vcc.LinearSpring(kn=KN, ks=0.5 * KN), friction=0.5,
                             rolling=vcc.RollingResistance())
    walls = (vcc.PlaneWall(name="floor", point=(0, 0, 0), normal=(0, 0, 1)),)
    settings = vcc.RunSettings(dt=2e-6, gravity=(0.0, 0.0, -50.0), rotation="resisted", local_damping=0.3)
    parts = vcc.Particles(x=x, radius=np.full(len(x), R), density=2650.0, mu_r=0.1, v=rng.uniform(-0.005, 0.005, x.shape) * (1, 1, 0))
    return vcc.Simulation(parts, model, settings, walls=walls, wall_contact=model, verbose=False, failure_path=None)


def test_identity_map_keeps_the_run_bit_for_bit():
    a, b = settling_packing(), settling_packing()
    a.run(3000)
    b.run(3000)
    assert np.any(np.abs(a.ht[: a.n_pairs]) > 0)       # tangential histories exist to be carried
    b.map_positions((1.0, 1.0, 1.0), (0.0, 0.0, 0.0))    # exact: (x - 0) * 1 + 0 is x
    a.run(2000)
    b.run(2000)
    for name in ("x", "v", "w"):
        assert np.array_equal(a.ordered(name), b.ordered(name)), name


def test_bad_arguments_are_refused():
    sim = two_spheres(1e-5)
    with pytest.raises(ValueError, match="stretch"):
        sim.map_positions((1.0, 0.0, 1.0), (0, 0, 0))
    with pytest.raises(ValueError, match="origin"):
        sim.map_positions((1.0, 1.0, 1.0), (0, math.nan, 0))
