"""Tests of scaling.gsd and scaling.zones (fast; sized to catch factor-of-two slips)."""

import math

import numpy as np
import pytest

from scaling import (
    TICINO_EMAX,
    TICINO_EMIN,
    GrainSizeDistribution,
    MultiScaleZones,
    ScaleZone,
    from_csv,
    generated_curve,
    graded_zones,
    porosity_by_zone,
    porosity_from_void_ratio,
    relative_density,
    sample_specimen_radii,
    sphere_volume_in_cylinder,
    ticino_ts4,
    void_ratio_from_dr,
    void_ratio_from_porosity,
)

SC_POROSITY = 1.0 - math.pi / 6.0  # simple cubic packing of touching equal spheres


# --- GSD ----------------------------------------------------------------------------------
def test_ts4_fixed_points_in_metres():
    g = ticino_ts4()
    assert g.d(50) == pytest.approx(0.53e-3, rel=1e-9)
    assert g.d50 == pytest.approx(0.53e-3, rel=1e-9)
    assert g.dmin == pytest.approx(0.3e-3) and g.dmax == pytest.approx(0.9e-3)
    assert g.percent_passing[0] == 0.0 and g.percent_passing[-1] == 100.0
    assert 1.3 <= g.cu <= 1.6  # uniform sand
    assert g.d(0) == pytest.approx(0.3e-3) and g.d(100) == pytest.approx(0.9e-3)


def test_d_is_log_linear_between_points():
    g = GrainSizeDistribution((1e-3, 4e-3), (0.0, 100.0))
    assert g.d(50) == pytest.approx(2e-3)  # geometric mean, not 2.5 mm
    assert g.passing(2e-3) == pytest.approx(50.0)
    np.testing.assert_allclose(g.d([0, 50, 100]), [1e-3, 2e-3, 4e-3])


def test_scaled_multiplies_sizes():
    g = ticino_ts4()
    for f in (25, 50, 90):
        s = g.scaled(f)
        assert s.d50 == pytest.approx(f * 0.53e-3, rel=1e-9)
        assert s.d(10) == pytest.approx(f * g.d(10), rel=1e-9)
        assert s.percent_passing == g.percent_passing


def test_sample_follows_mass_curve_and_is_mass_weighted():
    g = ticino_ts4()
    d = g.sample_diameters(60_000, rng=np.random.default_rng(1))
    assert d.min() >= g.dmin and d.max() <= g.dmax
    rep = g.report(d)
    assert rep["max_abs_deviation"] < 2.0, rep["text"]
    assert np.all(np.abs(rep["generated_percent"] - g.percent_array) < 2.0)
    # Mass median on target; number median clearly below it (number CDF sampling would give
    # ~0.53 mm here, this curve gives ~0.45 mm).
    assert rep["d50_mass"] == pytest.approx(0.53e-3, rel=0.02)
    assert rep["d50_number"] < 0.9 * 0.53e-3
    assert "max |dev|" in rep["text"]


def test_generated_curve_is_by_mass():
    # one 2 mm grain and eight 1 mm grains: equal mass, so 50 % passes 1 mm
    d = np.array([2e-3] + [1e-3] * 8)
    np.testing.assert_allclose(generated_curve(d, [1e-3, 2e-3]), [50.0, 100.0])


def test_sample_to_volume_hits_target():
    g = ticino_ts4().scaled(50)
    rng = np.random.default_rng(2)
    target = 2e-3  # [m^3]
    d = g.sample_to_volume(target, rng)
    vol = np.sum(math.pi / 6.0 * d**3)
    vmax = math.pi / 6.0 * g.dmax**3
    assert abs(vol - target) <= 0.5 * vmax + 1e-15
    d2 = g.sample_diameters(total_volume=target, rng=3)
    assert np.sum(math.pi / 6.0 * d2**3) == pytest.approx(target, rel=0.01)
    assert g.sample_to_volume(0.0, rng).size == 0


def test_first_percent_above_zero_is_renormalised():
    g = GrainSizeDistribution((1e-3, 2e-3, 4e-3), (20.0, 60.0, 100.0))
    assert g.fines_percent == 20.0
    n = g.normalised()
    assert n.percent_passing == (0.0, 50.0, 100.0)
    d = g.sample_diameters(40_000, rng=4)
    assert d.min() >= 1e-3
    assert generated_curve(d, [2e-3])[0] == pytest.approx(50.0, abs=2.0)
    with pytest.raises(ValueError, match="percent"):
        g.d(10)


def test_csv_roundtrip_and_line_numbers(tmp_path):
    p = tmp_path / "g.csv"
    p.write_text("# comment\ndiameter_mm,percent_passing\n0.1,0\n0.2,100\n")
    g = from_csv(p)
    assert g.sizes == pytest.approx((1e-4, 2e-4))  # mm -> m
    bad = tmp_path / "bad.csv"
    bad.write_text("diameter_mm,percent_passing\n0.1,0\n0.2,abc\n")
    with pytest.raises(ValueError, match=r":3:"):
        from_csv(bad)
    bad.write_text("diameter_mm,percent_passing\n0.2,0\n0.1,100\n")
    with pytest.raises(ValueError, match=r":3:.*diameter_mm"):
        from_csv(bad)
    bad.write_text("size,pct\n0.1,0\n")
    with pytest.raises(ValueError, match=r":1:.*header"):
        from_csv(bad)


@pytest.mark.parametrize(
    "sizes, pp, field",
    [
        ((1e-3, 1e-3), (0, 100), "sizes"),
        ((2e-3, 1e-3), (0, 100), "sizes"),
        ((-1e-3, 1e-3), (0, 100), "sizes"),
        ((0.5, 2.0), (0, 100), "sizes"),  # millimetres passed as metres (> 1 m)
        ((1e-3, 2e-3), (0, 90), "percent_passing"),
        ((1e-3, 2e-3, 3e-3), (0, 60, 50), "percent_passing"),
        ((1e-3, 2e-3), (-5, 100), "percent_passing"),
        ((1e-3, 2e-3), (0, 50, 100), "percent_passing"),
    ],
)
def test_gsd_validation_names_field(sizes, pp, field):
    with pytest.raises(ValueError, match=field):
        GrainSizeDistribution(sizes, pp)


def test_sampling_argument_errors():
    g = ticino_ts4()
    with pytest.raises(ValueError, match="exactly one"):
        g.sample_diameters()
    with pytest.raises(ValueError, match="factor"):
        g.scaled(0)
    with pytest.raises(ValueError, match="total_solid_volume"):
        g.sample_to_volume(-1.0)
    with pytest.raises(ValueError, match="max_particles"):
        g.sample_to_volume(1.0)  # 1 m^3 of 0.5 mm grains: ~1.6e10 particles


def test_density_helpers():
    assert (TICINO_EMIN, TICINO_EMAX) == (0.578, 0.924)
    assert relative_density(TICINO_EMIN) == pytest.approx(1.0)
    assert relative_density(TICINO_EMAX) == pytest.approx(0.0)
    assert void_ratio_from_dr(0.9) == pytest.approx(0.924 - 0.9 * 0.346)
    e = np.array([0.6, 0.7, 0.8])
    np.testing.assert_allclose(void_ratio_from_dr(relative_density(e)), e)
    # n0 = 0.375 of the VCC <-> e = 0.6
    assert void_ratio_from_porosity(0.375) == pytest.approx(0.6)
    assert porosity_from_void_ratio(0.6) == pytest.approx(0.375)
    with pytest.raises(ValueError, match="dr"):
        void_ratio_from_dr(90.0)  # percent instead of fraction
    with pytest.raises(ValueError, match="emax"):
        relative_density(0.7, emin=0.9, emax=0.6)


# --- zones --------------------------------------------------------------------------------
def test_zone_of_known_radii():
    z = MultiScaleZones.default_vcc(0.6, interface_radii=(0.1, 0.3), centre=(1.0, 2.0))
    np.testing.assert_array_equal(z.factors, [25, 50, 90])
    r = np.array([0.0, 0.05, 0.0999, 0.1, 0.2, 0.3, 0.59])
    idx = z.zone_of(r)
    assert idx.dtype == np.int32
    np.testing.assert_array_equal(idx, [0, 0, 0, 1, 1, 2, 2])
    np.testing.assert_array_equal(z.factor_of(r), [25, 25, 25, 50, 50, 90, 90])
    assert z.zone_of(0.15) == 1
    with pytest.raises(ValueError, match="r_cyl"):
        z.zone_of([0.61])
    assert z.zone_of([0.61], clip=True)[0] == 2
    x = np.array([[1.0, 2.05, 0.3], [1.2, 2.0, 0.0]])
    np.testing.assert_allclose(z.radial_distance(x), [0.05, 0.2])


def test_any_number_of_zones():
    z = MultiScaleZones(tuple(ScaleZone(0.1 * (k + 1), 10.0 * (k + 1)) for k in range(5)))
    assert z.n_zones == 5
    np.testing.assert_array_equal(z.zone_of([0.05, 0.45]), [0, 4])


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: ScaleZone(-0.1, 25), "outer_radius"),
        (lambda: ScaleZone(0.1, 0), "factor"),
        (lambda: ScaleZone(0.1, float("nan")), "factor"),
        (lambda: MultiScaleZones((ScaleZone(0.3, 25), ScaleZone(0.2, 50))), "outer_radius"),
        (lambda: MultiScaleZones(()), "zones"),
        (lambda: MultiScaleZones((ScaleZone(0.3, 25),), centre=(0.0,)), "centre"),
        (lambda: MultiScaleZones.default_vcc(0.6, interface_radii=(0.1,)), "interface_radii"),
        (lambda: MultiScaleZones.default_vcc(0.6, interface_radii=(0.1, 0.7)), "interface_radii"),
    ],
)
def test_zone_validation_names_field(make, field):
    with pytest.raises(ValueError, match=field):
        make()


def test_check_feasible():
    g = ticino_ts4()
    cone_r = 0.0356 / 2
    rows = MultiScaleZones.default_vcc(0.6).check_feasible(g, cone_r, chamber_radius=0.6)
    assert [row["dmax"] for row in rows] == pytest.approx([25 * 0.9e-3, 50 * 0.9e-3, 90 * 0.9e-3])
    # outer zone 0.1 m thick but x90 grains are 81 mm: fewer than 2 across
    thin = MultiScaleZones.default_vcc(0.6, interface_radii=(0.1, 0.5))
    with pytest.raises(ValueError, match=r"zone 2"):
        thin.check_feasible(g, cone_r)
    narrow = MultiScaleZones.default_vcc(0.6, interface_radii=(0.015, 0.3))
    with pytest.raises(ValueError, match=r"zone 0.*cone"):
        narrow.check_feasible(g, cone_r)


def test_specimen_solid_volume_per_zone():
    g = ticino_ts4()
    z = MultiScaleZones.default_vcc(0.6)
    H, n = 0.25, 0.375
    s = sample_specimen_radii(g, z, H, n, rng=np.random.default_rng(5))
    radii, tag, summary = s  # unpacks
    assert tag.dtype == np.int32 and radii.shape == tag.shape
    for i in range(z.n_zones):
        ro, ri = z.outer_radii[i], z.inner_radii[i]
        target = math.pi * (ro**2 - ri**2) * H * (1.0 - n)
        vol = np.sum(4.0 / 3.0 * math.pi * radii[tag == i] ** 3)  # RADII, not diameters
        assert vol == pytest.approx(target, rel=0.01)
        assert summary[i].solid_volume == pytest.approx(vol)
        assert summary[i].count == np.count_nonzero(tag == i)
        # the zone really uses gsd x factor: its mass-median DIAMETER is factor x D50
        d = 2.0 * radii[tag == i]
        assert g.scaled(z.factors[i]).report(d)["d50_mass"] == pytest.approx(
            z.factors[i] * 0.53e-3, rel=0.03
        )
    with pytest.raises(ValueError, match="porosity"):
        sample_specimen_radii(g, z, H, 1.2)
    with pytest.raises(ValueError, match="chamber_height"):
        sample_specimen_radii(g, z, -1.0, n)


def test_graded_zones_split_large_steps_on_their_coarse_side():
    z = MultiScaleZones((ScaleZone(0.1, 25.0), ScaleZone(0.3, 50.0), ScaleZone(0.6, 90.0)))
    d50 = 0.53e-3
    g = graded_zones(z, d50, 1.26)
    f = g.zones.factors
    # x2 -> 3 steps of 2^(1/3); x1.8 -> 3 steps of 1.8^(1/3); every step <= 1.26, none smaller than needed
    assert f == pytest.approx([25.0, 25 * 2 ** (1 / 3), 25 * 2 ** (2 / 3), 50.0, 50 * 1.8 ** (1 / 3),
                               50 * 1.8 ** (2 / 3), 90.0])
    assert np.all(f[1:] / f[:-1] <= 1.26 + 1e-12)
    assert g.parent == (0, 1, 1, 1, 2, 2, 2)
    # the fine zone keeps its factor up to the interface; each sub-zone one of its own D50 thick
    r = g.zones.outer_radii
    assert r[0] == 0.1 and r[3] == 0.3 and r[6] == 0.6
    assert r[1] - 0.1 == pytest.approx(d50 * f[1]) and r[2] - r[1] == pytest.approx(d50 * f[2])
    assert r[4] - 0.3 == pytest.approx(d50 * f[4])
    assert list(g.parent_of(np.array([0, 2, 5]))) == [0, 1, 2]
    # a step within the ratio, or no ratio: the zones as they are
    for ratio in (None, 2.0):
        h = graded_zones(z, d50, ratio)
        assert h.zones == z and h.parent == (0, 1, 2)


def test_graded_zones_coarse_inside_and_narrow_zones():
    # coarser inside: the band lies in the inner zone, finest next to the interface
    g = graded_zones(MultiScaleZones((ScaleZone(0.1, 50.0), ScaleZone(0.3, 25.0))), 0.5e-3, 1.26)
    assert g.zones.factors == pytest.approx([50.0, 25 * 2 ** (2 / 3), 25 * 2 ** (1 / 3), 25.0])
    assert g.parent == (0, 0, 0, 1)
    r = g.zones.outer_radii
    assert r[2] == pytest.approx(0.1) and 0.1 - r[1] == pytest.approx(0.5e-3 * 25 * 2 ** (1 / 3))
    assert r[1] - r[0] == pytest.approx(0.5e-3 * 25 * 2 ** (2 / 3))
    # a band wider than half its zone is squeezed into that half
    g = graded_zones(MultiScaleZones((ScaleZone(0.1, 10.0), ScaleZone(0.12, 80.0))), 1e-3, 1.26)
    assert g.zones.outer_radii[-2] == pytest.approx(0.11)
    with pytest.raises(ValueError, match="max_ratio"):
        graded_zones(MultiScaleZones((ScaleZone(0.1, 10.0), ScaleZone(0.2, 20.0))), 1e-3, 1.0)


# --- porosity -----------------------------------------------------------------------------
def test_sphere_volume_in_cylinder_closed_form():
    a = 1.0
    for R in (0.2, 0.7, 1.0, 2.0):
        exact = 4.0 / 3.0 * math.pi * (a**3 - max(a * a - R * R, 0.0) ** 1.5)
        assert sphere_volume_in_cylinder(0.0, a, R, -5, 5) == pytest.approx(exact, rel=1e-9)
        # off-axis by a hair: the quadrature branch, same answer
        assert sphere_volume_in_cylinder(1e-6, a, R, -5, 5) == pytest.approx(exact, rel=1e-5)
    # hemisphere by z clipping, wholly inside
    assert sphere_volume_in_cylinder(0.0, a, 5.0, 0.0, 5.0) == pytest.approx(2 / 3 * math.pi)
    # inside + outside of any cylinder = the sphere
    vin = sphere_volume_in_cylinder(1.3, a, 1.0, -5, 5)
    assert 0 < vin < 4 / 3 * math.pi


def _sc_lattice(a, n_xy, n_z, offset=(0.0, 0.0)):
    g = np.arange(-n_xy, n_xy + 1) * 2 * a
    X, Y, Z = np.meshgrid(g + offset[0], g + offset[1], a + 2 * a * np.arange(n_z), indexing="ij")
    x = np.c_[X.ravel(), Y.ravel(), Z.ravel()]
    return x, np.full(len(x), a)


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.37, 0.81)])
def test_porosity_simple_cubic_lattice(offset):
    a = 0.01  # [m]
    L = 2 * a
    x, r = _sc_lattice(a, 36, 10, offset=(offset[0] * L, offset[1] * L))
    z = MultiScaleZones((ScaleZone(10 * L, 1), ScaleZone(20 * L, 2), ScaleZone(30 * L, 3)))
    # z window cuts through sphere centres of the end layers: a whole number of periods
    res = porosity_by_zone(x, r, z, (a, a + 9 * L), n_shells=2, shell_width=L)
    np.testing.assert_allclose(res.porosity, SC_POROSITY, rtol=0.01)
    assert len(res.interfaces) == 2
    for prof in res.interfaces:
        assert prof.porosity.shape == (4,)
        assert prof.edges[0] < prof.radius < prof.edges[-1]
        np.testing.assert_allclose(prof.porosity, SC_POROSITY, rtol=0.02)
    # the default shell width (mean diameter) is the lattice spacing here
    res2 = porosity_by_zone(x, r, z, (a, a + 9 * L))
    np.testing.assert_allclose(res2.interfaces[0].edges[1:] - res2.interfaces[0].edges[:-1], L)


def test_porosity_splits_straddling_sphere():
    # one sphere on the axis, interface inside it: parts go to each zone exactly
    a, R = 1.0, 0.6
    z = MultiScaleZones((ScaleZone(R, 1), ScaleZone(3.0, 2)))
    res = porosity_by_zone(np.zeros((1, 3)), np.array([a]), z, (-2.0, 2.0), n_shells=0)
    inner = 4 / 3 * math.pi * (a**3 - (a * a - R * R) ** 1.5)
    np.testing.assert_allclose(res.solid_volume, [inner, 4 / 3 * math.pi * a**3 - inner])
    with pytest.raises(ValueError, match="z_range"):
        porosity_by_zone(np.zeros((1, 3)), np.array([a]), z, (1.0, 0.0))
    with pytest.raises(ValueError, match="radius"):
        porosity_by_zone(np.zeros((1, 3)), np.array([a, a]), z, (-1.0, 1.0))
