"""Specimen generation by radius expansion: porosity by construction, per zone and across the interface."""
import math

import numpy as np
import pytest

import scaling
import vcc
from vcc.chamber.specimen import SpecimenSpec, generate


@pytest.fixture(scope="module")
def specimen():
    # ~2,200 grains: x20 inside r = 4 cm, x25 out to the wall at 10 cm. A loose-ish target: a chamber only ~10
    # grains across is dominated by the loose layers along its walls and jams well below bulk densities.
    zones = scaling.MultiScaleZones((scaling.ScaleZone(0.04, 20.0), scaling.ScaleZone(0.10, 25.0)))
    spec = SpecimenSpec(0.10, 0.10, zones, scaling.ticino_ts4(), porosity=0.44, seed=3)
    model = vcc.ContactModel(vcc.LinearSpring(E_mod=4e8, k_ratio=2.0), friction=0.6)
    return spec, generate(spec, model, steps_per_stage=100, settle_steps=1000, verbose=False)


def test_total_porosity_is_the_target(specimen):
    # measured on the generated specimen: the solid of its grains inside the chamber its walls enclose now
    # (generation lays the grains out loosened, 6 % above the target, and compresses the walls back: without
    # that stage the enclosed volume, and n, would stay ~0.06 higher)
    spec, res = specimen
    r = res.sim.ordered("radius")
    solid = (4.0 / 3.0 * math.pi * r**3).sum()
    walls = {w.name: w for w in res.sim.walls}
    height = float(walls["top"].point[2] - walls["bottom"].point[2])
    n = 1.0 - solid / (math.pi * walls["ring0"].radius**2 * height)
    assert n == pytest.approx(spec.porosity, abs=0.005)     # 0.44 +- 0.005 (a factor-2 slip gives 0.72 or -0.12)
    # and from the particles' own volumes, zone by zone (exact sphere parts): the same porosity overall
    zone_n = np.asarray(res.porosity.porosity)
    assert np.all(np.abs(zone_n - spec.porosity) < 0.03)


def test_zone_and_interface_porosity(specimen):
    spec, res = specimen
    assert np.all(np.abs(res.porosity.porosity - spec.porosity) < 0.03)
    # no gap or pile-up at the interface: the shells on either side stay within 0.05 of the target
    prof = res.porosity.interfaces[0]
    assert np.all(np.abs(prof.porosity - spec.porosity) < 0.05), prof.porosity


def test_grains_in_contact_and_no_large_overlaps(specimen):
    spec, res = specimen
    sim = res.sim
    # a packing, not a gas (~0): a loose frictional packing (n = 0.44, mu restored to 0.6) at rest before any
    # confining stress holds 2.5-3.5 contacts per grain (walls excluded); 6 would be dense and frictionless
    assert res.coordination > 2.5
    s = sim.state
    p, q = sim.pair_p[: sim.n_pairs], sim.pair_q[: sim.n_pairs]
    d = np.linalg.norm((s.x[q] - s.x[p]) + (s.shift[q] - s.shift[p]), axis=1)
    overlap = (s.radius[p] + s.radius[q] - d) / np.minimum(s.radius[p], s.radius[q])
    assert overlap.max() < 0.06
    rc = np.hypot(s.x[: s.n_local, 0], s.x[: s.n_local, 1])
    assert np.all(rc + s.radius[: s.n_local] < spec.chamber_radius * 1.01)      # inside the lateral wall
    assert np.all(s.x[: s.n_local, 2] > 0) and np.all(s.x[: s.n_local, 2] < spec.height)


def test_bad_spec_names_the_field():
    zones = scaling.MultiScaleZones((scaling.ScaleZone(0.05, 25.0),))
    with pytest.raises(ValueError, match="SpecimenSpec.porosity"):
        SpecimenSpec(0.05, 0.1, zones, scaling.ticino_ts4(), porosity=0.9)
    with pytest.raises(ValueError, match="SpecimenSpec.sector"):
        SpecimenSpec(0.05, 0.1, zones, scaling.ticino_ts4(), porosity=0.4, sector=math.radians(45.0))


def _lattice_chamber(sector):
    """Grains of radius 2 mm on a simple cubic lattice of spacing 4 mm (solid fraction pi/6) filling a chamber of
    radius 0.1 m and height 0.1 m, or its 90 deg sector, as a stand-in simulation for zone_porosity."""
    from types import SimpleNamespace

    a = 4e-3
    g = np.arange(-0.1 + a / 2, 0.1, a)
    x = np.stack(np.meshgrid(g, g, np.arange(a / 2, 0.1, a), indexing="ij"), -1).reshape(-1, 3)
    keep = np.hypot(x[:, 0], x[:, 1]) < 0.1 - a / 2
    if sector < 2 * math.pi:
        keep &= (x[:, 0] > 0) & (x[:, 1] > 0)
    x = x[keep]
    arrays = {"x": x, "radius": np.full(len(x), a / 2)}
    walls = [vcc.PlaneWall(name="bottom", point=(0, 0, 0), normal=(0, 0, 1)),
             vcc.PlaneWall(name="top", point=(0, 0, 0.1), normal=(0, 0, -1)),
             vcc.CylinderWall(name="ring0", radius=0.1)]
    return SimpleNamespace(ordered=arrays.get, walls=walls)


def test_zone_porosity_of_a_sector_is_that_of_the_full_chamber():
    """The enclosed-volume porosity per zone counts a sector's share of each annulus (it read 0.85 for the
    90 deg sector of the full-size job, 4x the solid missing)."""
    from vcc.chamber.prepare import zone_porosity
    zones = scaling.MultiScaleZones((scaling.ScaleZone(0.05, 1.0), scaling.ScaleZone(0.1, 1.0)))
    out = {}
    for sector in (2 * math.pi, math.pi / 2):
        spec = SpecimenSpec(0.1, 0.1, zones, scaling.ticino_ts4(), porosity=0.4, sector=sector)
        out[sector] = zone_porosity(_lattice_chamber(sector), spec, 0.578, 0.924)["zone_porosity"]
    full, quarter = out[2 * math.pi], out[math.pi / 2]
    assert full[0] == pytest.approx(1 - math.pi / 6, abs=0.02)          # the lattice, away from the wall
    assert quarter == pytest.approx(full, abs=0.03)


def _layout_case():
    zones = scaling.MultiScaleZones((scaling.ScaleZone(0.035, 16.0), scaling.ScaleZone(0.08, 22.0)))
    spec = SpecimenSpec(0.08, 0.08, zones, scaling.ticino_ts4(), porosity=0.375, seed=5, sector=math.pi / 2)
    graded = spec.graded.zones
    flat = SpecimenSpec(0.08, 0.08, graded, spec.gsd, 0.375, sector=spec.sector, transition_ratio=None)
    sample = scaling.sample_specimen_radii(spec.gsd, graded, 0.08 / 4, 0.375, np.random.default_rng(1))
    return flat, sample


def test_stratified_cells_hold_the_same_solid():
    # every (sub-)zone cut into equal cells of ~8 grains; dealt largest first to the emptiest cell, each cell's
    # solid fraction is its zone's to within a few per cent (independent places: ~+-35 % for 8 grains)
    from vcc.chamber.specimen import stratified_cells
    flat, sample = _layout_case()
    cell, bounds = stratified_cells(flat, sample.radii, sample.zone)
    vol = 4.0 / 3.0 * math.pi * sample.radii**3
    solid = np.bincount(cell, weights=vol, minlength=len(bounds))
    size = 0.5 * (bounds[:, 1] - bounds[:, 0]) * (bounds[:, 3] - bounds[:, 2]) * (bounds[:, 5] - bounds[:, 4])
    graded = flat.zones
    for k in range(graded.n_zones):
        own = np.unique(cell[sample.zone == k])
        r_in, r_out = graded.inner_radii[k], graded.outer_radii[k]
        # the cells tile the zone exactly
        assert size[own].sum() == pytest.approx(0.25 * math.pi * (r_out**2 - r_in**2) * 0.08, rel=1e-12)
        frac = solid[own] / size[own]
        assert frac.max() / frac.min() < 1.08, (k, frac.min(), frac.max())
        assert np.bincount(cell[sample.zone == k]).max() <= 12


@pytest.mark.parametrize("layout", ["stratified", "random"])
def test_random_layout_fills_each_subzone_up_to_its_interface_without_overlap(layout):
    # the start of generation: grains shrunk as generate() shrinks them, at random places of their own
    # (sub-)zone of the graded zones (x16 | x18.8 | x22), none overlapping, a radius off every wall
    from vcc.chamber.specimen import random_positions, start_shrink
    zones = scaling.MultiScaleZones((scaling.ScaleZone(0.035, 16.0), scaling.ScaleZone(0.08, 22.0)))
    spec = SpecimenSpec(0.08, 0.08, zones, scaling.ticino_ts4(), porosity=0.375, seed=5, sector=math.pi / 2)
    graded = spec.graded.zones
    assert graded.factors == pytest.approx([16.0, 16.0 * 1.375 ** 0.5, 22.0])
    flat = SpecimenSpec(0.08, 0.08, graded, spec.gsd, 0.375, sector=spec.sector, transition_ratio=None)
    rng = np.random.default_rng(1)
    sample = scaling.sample_specimen_radii(spec.gsd, graded, 0.08 / 4, 0.375, rng)
    r = sample.radii * start_shrink(flat, sample.radii, sample.zone)
    x = random_positions(flat, r, sample.zone, rng, layout=layout)
    rho = np.hypot(x[:, 0], x[:, 1])
    inner, outer = graded.inner_radii[sample.zone], graded.outer_radii[sample.zone]
    assert np.all((rho >= inner) & (rho < outer)) and np.all(rho + r <= 0.08)
    assert np.all(x[:, :2] >= r[:, None]) and np.all((x[:, 2] >= r) & (x[:, 2] <= 0.08 - r))
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2) + np.eye(len(x))
    assert np.all(d >= r[:, None] + r[None, :])
    # uniform in each zone's area: the fraction of zone 0's grains inside half its area is ~1/2 (not ~0 or 1,
    # as a band kept empty along the interface or a lattice row would bias it)
    z0 = sample.zone == 0
    assert np.mean(rho[z0] < 0.035 / math.sqrt(2)) == pytest.approx(0.5, abs=0.08)


def _depth_trend(compression):
    """Top-half minus bottom-half porosity per zone of a 0.2 m x 0.3 m two-zone cylinder (~3,300 grains)
    generated with ``compression``, measured in four layers (vcc.chamber.density.depth_profile_of_arrays)."""
    from vcc.chamber.density import chamber_geometry, depth_profile_of_arrays

    zones = scaling.MultiScaleZones((scaling.ScaleZone(0.04, 20.0), scaling.ScaleZone(0.10, 25.0)))
    spec = SpecimenSpec(0.10, 0.30, zones, scaling.ticino_ts4(), porosity=0.40, seed=3)
    model = vcc.ContactModel(vcc.LinearSpring(E_mod=4e8, k_ratio=2.0), friction=0.6)
    res = generate(spec, model, settle_steps=1000, verbose=False, friction_during=0.0, dt_safety=0.5,
                   approach=0.01, compression=compression)
    r_wall, z0, z1 = chamber_geometry(res.sim.walls)
    p = depth_profile_of_arrays(res.sim.ordered("x"), res.sim.ordered("radius"), zones, r_wall, z0, z1, layers=4)
    z = np.asarray(p.zones)
    return z[:2].mean(axis=0) - z[2:].mean(axis=0)


@pytest.mark.slow
def test_affine_compression_leaves_no_gradient_in_depth():
    # Moving the walls alone compacts the loose packing from the top plate down (the bottom is fixed):
    # measured top-half minus bottom-half -0.019 (zone 0) and -0.015 (zone 1); moving every grain with the
    # walls' strain (Simulation.map_positions): +0.001 and +0.001 (noise of ~400 grains a layer ~0.005).
    walls, affine = _depth_trend("walls"), _depth_trend("affine")
    assert np.all(walls < -0.010), walls           # the old recipe's gradient: the test can fail
    assert np.all(np.abs(affine) < 0.008), affine
