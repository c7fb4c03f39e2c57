"""A chamber specimen at the dense target after consolidation (issue #12): n0 = 0.375 (Ticino, Dr ~ 94 %).

The porosity is measured here INDEPENDENTLY of the code's own measure (vcc.chamber.density, exact sphere parts
by quadrature): the measured volume (the chamber less 1.5 coarsest-zone mean diameters along every wall, the
definition of vcc.chamber.density) is voxelised at 0.5 mm and a voxel is solid when its centre lies inside a
sphere. Tolerances: overall within 0.005 of n0, every zone within 0.01 (a factor-two slip in a volume or a
missed zone gives errors of 0.1 and more), every shell either side of the zone interface within 3 sigma of
the shells' own noise (0.02) and the two touching it within 0.01 on average.
The specimen is made as every chamber job makes it (vcc.chamber.specimen: the x16/x22 step graded, random
layout).
"""
import math

import numpy as np
import pytest

import scaling
import vcc
from porosity import voxel_porosity
from vcc.chamber.consolidate import Densification, consolidate
from vcc.chamber.density import specimen_porosity
from vcc.chamber.prepare import GENERATION_APPROACH, PREPARATION_FRICTIONS
from vcc.chamber.specimen import SpecimenSpec, generate

N0 = 0.375
SIGMA_V, SIGMA_H = 122e3, 54e3          # the small chamber's (and the seeds' first) stresses [Pa]


@pytest.fixture(scope="module")
def dense():
    # ~2,000 grains: x16 inside r = 3.5 cm, x22 out to the wall at 8 cm, 8 cm high
    zones = scaling.MultiScaleZones((scaling.ScaleZone(0.035, 16.0), scaling.ScaleZone(0.08, 22.0)))
    spec = SpecimenSpec(0.08, 0.08, zones, scaling.ticino_ts4(), porosity=N0, seed=5)
    mu = 0.6
    model = vcc.ContactModel(vcc.LinearSpring(E_mod=4e8, k_ratio=2.0), friction=mu)
    res = generate(spec, model, steps_per_stage=100, settle_steps=1000, verbose=False, density_scale=100.0,
                   approach=GENERATION_APPROACH)
    sim = res.sim
    densify = Densification(N0, lambda s: specimen_porosity(s, zones), mu,
                            (mu,) + tuple(f for f in PREPARATION_FRICTIONS if f < mu))
    rep = consolidate(sim, "BC1", SIGMA_V, SIGMA_H, scaling.TICINO_EMIN, scaling.TICINO_EMAX, tolerance=0.01,
                      unbalanced=0.05, densify=densify)
    return spec, sim, rep


def test_the_voxel_measure_is_exact_on_a_known_packing():
    # spheres of 3-5.5 mm radius (the grains' sizes here), one per 12 mm cell at a random place inside it
    # (none overlap), kept where they lie wholly inside one zone of the measured volume: the exact answer is
    # 1 - their volume / the volume, per zone and overall
    rng = np.random.default_rng(0)
    a = 0.012
    g = np.arange(-0.066, 0.0661, a)
    X, Y, Z = np.meshgrid(g, g, np.arange(0.006, 0.08, a), indexing="ij")
    c = np.stack([X.ravel(), Y.ravel(), Z.ravel()], 1)
    r = rng.uniform(0.003, 0.0055, len(c))
    x = c + rng.uniform(-1.0, 1.0, c.shape) * (0.5 * a - r)[:, None]
    margin, ri = 0.01, 0.03
    R, za, zb = 0.08 - margin, -0.02 + margin, 0.1 - margin
    rho = np.hypot(x[:, 0], x[:, 1])
    keep = ((rho + r <= ri) | ((rho - r >= ri) & (rho + r <= R))) & (x[:, 2] - r >= za) & (x[:, 2] + r <= zb)
    x, r, rho = x[keep], r[keep], rho[keep]
    zones = scaling.MultiScaleZones((scaling.ScaleZone(ri, 1.0), scaling.ScaleZone(0.08, 1.0)))
    got = voxel_porosity(x, r, 0.08, -0.02, 0.1, zones, margin=margin)
    v = 4.0 / 3.0 * math.pi * r**3
    h = zb - za
    exact_inner = 1.0 - v[rho < ri].sum() / (math.pi * ri**2 * h)
    exact_outer = 1.0 - v[rho > ri].sum() / (math.pi * (R**2 - ri**2) * h)
    exact = 1.0 - v.sum() / (math.pi * R**2 * h)
    assert 0.8 < exact < 0.95           # ~500 spheres kept, not an empty box
    assert got["overall"] == pytest.approx(exact, abs=0.002)
    assert got["zones"][0] == pytest.approx(exact_inner, abs=0.003)
    assert got["zones"][1] == pytest.approx(exact_outer, abs=0.003)


def test_consolidated_at_both_stresses(dense):
    spec, sim, rep = dense
    assert rep.converged, rep.summary()
    assert rep.densification["reached"], rep.summary()
    for name, t in rep.target.items():
        assert abs(rep.wall_stress[name] / t - 1.0) <= 0.01, rep.summary()
    assert rep.target["top"] == SIGMA_V and rep.target["ring0"] == SIGMA_H


def test_overall_porosity_is_the_dense_target(dense):
    spec, sim, rep = dense
    got = measured(dense)
    assert abs(got["overall"] - N0) <= 0.005, (got, rep.summary())
    # the code's own exact measure agrees with the voxels to the voxel error
    assert rep.measured["porosity"] == pytest.approx(got["overall"], abs=0.003)


def measured(dense):
    spec, sim, rep = dense
    walls = {w.name: w for w in sim.walls}
    return voxel_porosity(sim.ordered("x"), sim.ordered("radius"), walls["ring0"].radius,
                          float(walls["bottom"].point[2]), float(walls["top"].point[2]), spec.zones)


def test_every_zone_at_the_dense_target(dense):
    got = measured(dense)
    assert np.all(np.abs(np.asarray(got["zones"]) - N0) <= 0.01), (got, dense[2].summary())


def test_every_interface_at_the_dense_target(dense):
    # The sharp x1.375 step gave 0.349 in the shell just outside it at this seed (a stratified packing's
    # dense transition layer; x2: 0.336); graded into x1.17 steps (SpecimenSpec.transition_ratio) 0.377.
    # At this size the shells are near their noise: each holds ~180 grains' volume, and one-diameter shells
    # of a x22/x22 control (no step at all) scatter with radius by 0.0067 (std), up to 0.017 off. Seeds 1 and
    # 2 of this specimen, made as here, give worst shells 0.0074 and 0.0136 off (zones within 0.0055); made
    # as before (sharp step, lattice, one-diameter margin) seeds 5, 1, 2 gave 0.026, 0.012, 0.017.
    # So a bound of 0.01 per shell (1.5 sigma of that noise) was a draw of the seed, not a test: it failed when
    # the radius expansion changed (2026-12-25; shells 0.364 0.383 0.376 0.358, the outermost 0.017 off, as
    # in the control). The bound is 3 sigma of the control's noise, 0.02, which the defects it is for still
    # fail (the sharp x1.375 step's 0.349 is 0.026 off, x2's 0.336 0.039); and the two shells that touch the
    # interface, where a stratified layer forms, together within 0.01 (their mean's noise 0.0047).
    noise = 0.0067
    spec = dense[0]
    assert spec.graded.zones.n_zones == 3          # the step is graded (x16, x18.8, x22)
    got = measured(dense)
    for shells in got["interfaces"]:
        shells = np.asarray(shells)
        assert np.all(np.abs(shells - N0) <= 3 * noise), (got, dense[2].summary())
        touching = shells[len(shells) // 2 - 1: len(shells) // 2 + 1]
        assert abs(touching.mean() - N0) <= 0.01, (got, dense[2].summary())
