"""The penetrometer: contact geometry against an independent distance function, forces, the plate opening,
qc/fs definitions, the steady-state filter."""
import math

import numpy as np
import pytest

import vcc
from cone import Penetrometer, moving_average, sector_factor, sleeve_friction, steady_state, tip_resistance
from vcc.chamber.penetrate import penetrometer_walls
from vcc.engine.walls import PlaneWall

KN = 3.0e6


def _grain_model():
    return vcc.ContactModel(vcc.LinearSpring(kn=1e5, ks=1e5), friction=0.5)


def _sim(x, radius, walls):
    p = vcc.Particles(x=np.asarray(x, float), radius=radius, density=2500.0)
    st = vcc.RunSettings(dt=1e-7, max_initial_overlap=0.9)
    return vcc.Simulation(p, _grain_model(), st, walls=walls, verbose=False, failure_path=None)


def _points_near_surface(pen, n, r, rng):
    """Grain centres at a distance in (0.65 r, 0.95 r) from the penetrometer's surface, all around it."""
    top = pen.tip_height + pen.sleeve_length + pen.shaft_length
    pts = []
    while len(pts) < n:
        if len(pts) < n // 8:      # below the apex, where the apex itself is the nearest feature
            rho, h = rng.uniform(0.0, r), rng.uniform(-r, 0.0)
        else:
            rho = rng.uniform(0.0, pen.radius + r)
            h = rng.uniform(-r, min(top, pen.tip_height + pen.sleeve_length + 2 * r))
        d = float(pen.surface_distance(rho, h))
        if 0.65 * r < d < 0.95 * r:    # overlaps up to 35 %: inside the fixed-point range
            pts.append((rho, h, d))
    return np.array(pts)


def _normal(pen, rho, h, eps=1e-9):
    """Outward surface normal in the meridian plane: the gradient of the reference distance."""
    g_r = (pen.surface_distance(rho + eps, h) - pen.surface_distance(rho - eps, h)) / (2 * eps)
    g_h = (pen.surface_distance(rho, h + eps) - pen.surface_distance(rho, h - eps)) / (2 * eps)
    return g_r, g_h


def test_penetrometer_geometry_of_the_standard_cone():
    pen = Penetrometer()
    assert pen.base_area == pytest.approx(1.0e-3, rel=0.01)           # the 10 cm^2 cone
    assert pen.sleeve_area == pytest.approx(1.5e-2, rel=0.01)         # the 150 cm^2 sleeve
    assert pen.tip_height == pytest.approx(pen.radius * math.sqrt(3.0))
    sp = pen.spans()
    assert sp["tip"][1] == sp["sleeve"][0] and sp["sleeve"][1] == sp["shaft"][0]
    assert pen.opening_radius(-1.0) == 0.0
    assert pen.opening_radius(0.5 * pen.tip_height) == pytest.approx(0.5 * pen.radius)
    assert pen.opening_radius(10.0) == pen.radius
    # fs divides by the sleeve length in the sand: nothing until the tip is in, then depth - tip, then all of it
    assert pen.embedded_sleeve_length(0.5 * pen.tip_height) == 0.0
    assert pen.embedded_sleeve_length(pen.tip_height + 0.05) == pytest.approx(0.05)
    assert pen.embedded_sleeve_length(1.0) == pen.sleeve_length


@pytest.mark.parametrize("field,value", [("diameter", 0.0), ("apex_angle", math.pi), ("kn", -1.0),
                                         ("tip_friction", -0.1), ("velocity", float("nan"))])
def test_penetrometer_refuses_bad_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=f"Penetrometer.{field}"):
        Penetrometer(**{field: value})


@pytest.mark.parametrize("apex_deg", [60.0, 90.0])
def test_contact_with_tip_sleeve_and_shaft_matches_the_reference_distance(apex_deg):
    """Every grain near the penetrometer feels kn x (r - d) along the outward normal of an independent
    distance function (apex, generator, base rim, sleeve, shaft), on the part that owns that surface; for the
    standard 60 deg tip and a blunt 90 deg one (the kernel takes every number from the Penetrometer)."""
    pen = Penetrometer(diameter=0.02, apex_angle=math.radians(apex_deg), sleeve_length=0.03, shaft_length=0.05,
                       kn=KN, ks=KN)
    r = 0.002
    rng = np.random.default_rng(4)
    pts = _points_near_surface(pen, 400, r, rng)
    theta = rng.uniform(0, 2 * np.pi, len(pts))
    apex = np.array([0.0, 0.0, 0.0])
    # one penetrometer, grains at different azimuths and heights; keep those that do not touch each other
    x = np.column_stack([pts[:, 0] * np.cos(theta), pts[:, 0] * np.sin(theta), pts[:, 1]])
    keep = []
    for i in range(len(x)):
        if all(np.linalg.norm(x[i] - x[j]) > 2.05 * r for j in keep):
            keep.append(i)
    x, pts, theta = x[keep], pts[keep], theta[keep]
    assert len(x) > 60
    walls = penetrometer_walls(pen, apex, _grain_model())
    # the walls are the Penetrometer's numbers: the tip's (radius, half angle, height), the parts' spans
    tip_wall = walls[0]
    assert (tip_wall.radius, tip_wall.half_angle, tip_wall.height) == (pen.radius, pen.half_angle, pen.tip_height)
    assert [w.span for w in walls[1:]] == [pen.spans()["sleeve"], pen.spans()["shaft"]]
    for w in walls:
        w.velocity = np.zeros(3)        # static: the force is the spring alone
    sim = _sim(x, r, walls)
    assert np.array_equal(sim.state.gid[:len(x)], np.arange(1, len(x) + 1))   # rows in input order
    f = sim.forces()
    overlap = r - pts[:, 2]
    g_r, g_h = _normal(pen, pts[:, 0], pts[:, 1])
    expect = KN * overlap[:, None] * np.column_stack([g_r * np.cos(theta), g_r * np.sin(theta), g_h])
    np.testing.assert_allclose(f, expect, rtol=1e-5, atol=1e-9 * KN * r)
    # which part carries each grain: apex, generator and rim grains on the tip, others on sleeve/shaft
    on_tip = pts[:, 1] < pen.tip_height
    tip, sleeve, shaft = walls
    assert tip.reading.contacts == on_tip.sum()
    assert tip.reading.contacts + sleeve.reading.contacts + shaft.reading.contacts == len(x)
    # the walls feel the reaction
    np.testing.assert_allclose(tip.reading.force, -f[on_tip].sum(axis=0), rtol=1e-9, atol=1e-9)
    # grains were drawn near every feature
    t = pts[:, 0] * math.sin(pen.half_angle) + pts[:, 1] * math.cos(pen.half_angle)
    assert (t <= 0).sum() > 0 and (on_tip & (t >= pen.radius / math.sin(pen.half_angle))).sum() > 0


def test_grain_inside_the_tip_is_pushed_out_not_through():
    """A centre just inside the cone surface still gets the outward normal (overlap > r). A soft cone keeps
    that overlap inside the grains' fixed-point range."""
    pen = Penetrometer(diameter=0.02, kn=1e3, ks=1e3)
    r = 0.004
    h = 0.5 * pen.tip_height
    rho = 0.9 * h * math.tan(pen.half_angle)           # inside the tip
    d = float(pen.surface_distance(rho, h))
    assert d < 0
    walls = penetrometer_walls(pen, (0, 0, 0), _grain_model())
    for w in walls:
        w.velocity = np.zeros(3)
    sim = _sim([[rho, 0.0, h]], r, walls)
    f = sim.forces()[0]
    a = pen.half_angle
    np.testing.assert_allclose(f, 1e3 * (r - d) * np.array([math.cos(a), 0.0, -math.sin(a)]), rtol=1e-9)


def test_top_plate_opening_lets_the_cone_grains_through():
    plate = PlaneWall(name="top", point=(0, 0, 0.1), normal=(0, 0, -1), hole_radius=0.01)
    r = 0.002
    x = [[0.005, 0.0, 0.1 - 0.8 * r], [0.02, 0.0, 0.1 - 0.8 * r]]
    sim = _sim(x, r, [plate])
    f = sim.forces()
    assert np.all(f[0] == 0.0)                          # centred over the opening: free
    kn_wall = _grain_model().law.kn
    assert f[1][2] == pytest.approx(-kn_wall * 0.2 * r, rel=1e-9)
    assert plate.reading.contacts == 1


def test_qc_fs_and_sector_scaling():
    d = 0.0356
    area = math.pi * d * d / 4
    assert tip_resistance(1000.0, d) == pytest.approx(1000.0 / area)
    assert tip_resistance(250.0, d, math.radians(90.0)) == pytest.approx(1000.0 / area)   # a quarter of the cone
    assert sleeve_friction(10.0, d, 0.1337) == pytest.approx(10.0 / (math.pi * d * 0.1337))
    assert sector_factor(math.radians(180.0)) == 2.0
    with pytest.raises(ValueError, match="sector"):
        sector_factor(0.0)


def test_moving_average_and_steady_state_of_a_noisy_plateau():
    rng = np.random.default_rng(1)
    depth = np.linspace(0.0, 0.5, 2001)
    d_c = 0.0356
    plateau = 20e6
    signal = plateau * (1 - np.exp(-depth / (1.5 * d_c))) + rng.normal(0, 2e6, depth.size)
    smooth = moving_average(depth, signal, 2 * d_c)
    # the filter keeps the level and removes most of the noise
    assert abs(np.mean(smooth[depth > 0.3]) - plateau) < 0.02 * plateau
    assert np.std(smooth[depth > 0.3] - plateau) < 0.25 * 2e6
    s = steady_state(depth, signal, window=2 * d_c, start_depth=8 * d_c)
    assert abs(s.mean - plateau) < 3 * s.sem + 0.01 * plateau
    assert 0 < s.sem < 0.05 * plateau and abs(s.drift) < 0.05
    # a signal that never settles shows its drift
    ramp = steady_state(depth, 1e6 + 40e6 * depth, window=2 * d_c, start_depth=8 * d_c)
    assert 0.3 < ramp.drift < 0.6     # 40 MPa/m over 0.215 m, ends of the smoothed curve half a window in
    with pytest.raises(ValueError, match="fewer than 2 samples"):
        steady_state(depth, signal, window=0.1, start_depth=0.6)
