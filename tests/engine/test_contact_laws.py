"""Contact laws against closed forms: stiffness conventions, walls, Coulomb friction, the rolling cap.

Each assertion states the expected value and its tolerance. SI units; reference grain R = 1 mm,
rho = 2500 kg/m^3 (m = 1.047e-5 kg).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from vcc import (ContactModel, CylinderWall, HertzMindlin, LinearSpring, Particles, PlaneWall, RollingResistance,
                 RunSettings, Simulation, ViscousDamping)

R = 1.0e-3
RHO = 2500.0
M = 4.0 / 3.0 * math.pi * R**3 * RHO
G = 9.81


def _sim(particles, contact, walls=(), **settings):
    settings.setdefault("dt", 1e-6)
    return Simulation(particles, contact, RunSettings(**settings), walls=walls, verbose=False, failure_path=None)


# ======================================================================================================
# stiffness conventions (static overlap: the forces of the construction-time evaluation)
# ======================================================================================================
def test_pfc_deformability_wall_stiffness():
    # PFC ball-wall contact: A = pi R^2, L = R, so kn = pi R E_mod = 3.1416e5 N/m for E_mod = 1e8 Pa,
    # F = kn delta (delta = 1e-5 m: 3.1416 N), within 1e-9; reading.stiffness = kn (fixed-point quantum
    # ~ 1e-13 relative). A "huge particle" limit (L -> inf) would give 0, the pair formula with L = 2R
    # half of it: both are wrong here.
    e_mod, delta = 1e8, 1e-5
    p = Particles(x=[[0.0, 0.0, R - delta]], radius=R, density=RHO)
    floor = PlaneWall()
    sim = _sim(p, ContactModel(LinearSpring(E_mod=e_mod, k_ratio=2.0)), walls=(floor,))
    kn = math.pi * R**2 * e_mod / R
    assert sim.forces()[0, 2] == pytest.approx(kn * delta, rel=1e-9)
    assert floor.reading.normal_force == pytest.approx(kn * delta, rel=1e-9)
    assert floor.reading.stiffness == pytest.approx(kn, rel=1e-9)
    assert floor.reading.force[2] == pytest.approx(-kn * delta, rel=1e-9)


@pytest.mark.parametrize("r1, r2", [(1e-3, 1e-3), (1e-3, 2e-3), (2e-3, 1e-3)])
def test_pfc_deformability_pair_stiffness(r1, r2):
    # PFC ball-ball: kn = pi min(R1, R2)^2 E_mod / (R1 + R2); F = kn delta on each grain, equal and
    # opposite, within 1e-9 (1.571 N for two 1 mm grains at delta = 1e-5 m, 1.047 N for 1 mm + 2 mm).
    e_mod, delta = 1e8, 1e-5
    p = Particles(x=[[0.0, 0.0, 0.0], [r1 + r2 - delta, 0.0, 0.0]], radius=[r1, r2], density=RHO)
    sim = _sim(p, ContactModel(LinearSpring(E_mod=e_mod, k_ratio=2.0)))
    kn = math.pi * min(r1, r2) ** 2 * e_mod / (r1 + r2)
    f = sim.forces()
    assert f[1, 0] == pytest.approx(kn * delta, rel=1e-9)
    assert f[0, 0] == pytest.approx(-kn * delta, rel=1e-9)
    assert sim.elastic_energy() == pytest.approx(0.5 * kn * delta**2, rel=1e-9)


def test_hertz_static_wall_and_pair():
    # Hertz: F = 4/3 E* sqrt(R*) delta^1.5 with E* = E / (2 (1 - nu^2)) (same material on both sides) and
    # R* = R for a wall, R1 R2 / (R1 + R2) for a pair; tangent stiffness 2 E* sqrt(R* delta); elastic
    # energy 2/5 F delta. All within 1e-9.
    law = HertzMindlin(E=1e8, nu=0.25)
    e_star = 1e8 / (2 * (1 - 0.25**2))
    delta = 1e-5
    floor = PlaneWall()
    sim = _sim(Particles(x=[[0.0, 0.0, R - delta]], radius=R, density=RHO), ContactModel(law), walls=(floor,))
    f_wall = 4.0 / 3.0 * e_star * math.sqrt(R) * delta**1.5
    assert sim.forces()[0, 2] == pytest.approx(f_wall, rel=1e-9)
    assert floor.reading.stiffness == pytest.approx(2 * e_star * math.sqrt(R * delta), rel=1e-9)
    r2 = 3e-3
    p = Particles(x=[[0.0, 0.0, 0.0], [0.0, R + r2 - delta, 0.0]], radius=[R, r2], density=RHO)
    sim = _sim(p, ContactModel(law))
    r_star = R * r2 / (R + r2)
    f_pair = 4.0 / 3.0 * e_star * math.sqrt(r_star) * delta**1.5
    assert sim.forces()[1, 1] == pytest.approx(f_pair, rel=1e-9)
    assert sim.elastic_energy() == pytest.approx(0.4 * f_pair * delta, rel=1e-9)


# ======================================================================================================
# 9. a wall is the limit of a huge, heavy particle (linear direct stiffness and Hertz-Mindlin)
# ======================================================================================================
def _oblique(law, big, rotation="free", rolling=None, steps=600, ratio=1e4):
    """A grain pressed obliquely onto the plane z = 0, or onto a grain of radius ratio*R below it."""
    delta = 0.01 * R
    x0 = [0.0, 0.0, R - delta]
    v0 = [0.1, 0.05, -0.002]
    w0 = [5.0, -3.0, 2.0]
    cm = ContactModel(law, friction=0.3, damping=ViscousDamping(normal_ratio=0.2, shear_ratio=0.2),
                      rolling=rolling)
    if big:
        rb = ratio * R
        p = Particles(x=[x0, [0.0, 0.0, -rb]], radius=[R, rb], density=[RHO, 1e3 * RHO], v=[v0, [0, 0, 0]],
                      w=[w0, [0, 0, 0]], mu_r=0.1)
        walls = ()
    else:
        p = Particles(x=[x0], radius=R, density=RHO, v=[v0], w=[w0], mu_r=0.1)
        walls = (PlaneWall(),)
    sim = _sim(p, cm, walls=walls, dt=2e-7, rotation=rotation)
    f, t = [], []
    for _ in range(steps):
        sim.step()
        f.append(sim.forces()[0].copy())
        t.append(sim.torques()[0].copy())
    return np.array(f), np.array(t)


@pytest.mark.parametrize("law", [LinearSpring(kn=1e3, ks=8e2), HertzMindlin(E=1e7, nu=0.3)],
                         ids=["linear", "hertz"])
@pytest.mark.parametrize("rotation", ["free", "resisted"])
def test_wall_equals_huge_particle(law, rotation):
    # 600 steps of an oblique contact that first sticks and then slides (|Ft| reaches mu Fn), with spin and
    # dashpots: the force and torque histories on the grain agree with those against a grain of radius
    # 1e4 R and 1e3 x density (R* differs by 1e-4, m_eff by 1e-10), within 1e-3 of their largest
    # magnitude.
    rolling = RollingResistance() if rotation == "resisted" else None
    fw, tw = _oblique(law, False, rotation, rolling)
    fb, tb = _oblique(law, True, rotation, rolling)
    ft = np.hypot(fw[:, 0], fw[:, 1])
    assert ft.max() == pytest.approx(0.3 * fw[ft.argmax(), 2], rel=1e-6), "the contact never slid"
    f_err = np.abs(fb - fw).max() / np.abs(fw).max()
    t_err = np.abs(tb - tw).max() / np.abs(tw).max()
    assert f_err < 1e-3, f"force histories differ by {f_err:.3g} of their magnitude"
    assert t_err < 1e-3, f"torque histories differ by {t_err:.3g} of their magnitude"


# ======================================================================================================
# 10. cylinder wall
# ======================================================================================================
def test_cylinder_wall_radial_contact():
    # Cylinder of radius 10 R, oblique axis (1, 1, 0)/sqrt2 through (0.1, -0.2, 0.3); a grain at axial
    # offset 3R and radial direction e_r overlapping delta = 1e-5 m: force on the wall +kn delta e_r
    # (outward, 10 mN), reading.normal_force = kn delta, stiffness kn, 1 contact; the grain feels
    # -kn delta e_r; within 1e-9.
    kn, delta, rc = 1e3, 1e-5, 10 * R
    point = np.array([0.1, -0.2, 0.3])
    axis = np.array([1.0, 1.0, 0.0]) / math.sqrt(2)
    e_r = np.array([1.0, -1.0, 2.0]) / math.sqrt(6)       # perpendicular to the axis
    assert abs(e_r @ axis) < 1e-15
    x = point + 3 * R * axis + (rc - R + delta) * e_r
    cyl = CylinderWall(point=point, axis=axis, radius=rc)
    sim = _sim(Particles(x=[x], radius=R, density=RHO), ContactModel(LinearSpring(kn=kn, ks=kn)), walls=(cyl,))
    rd = cyl.reading
    assert rd.contacts == 1
    assert rd.normal_force == pytest.approx(kn * delta, rel=1e-9)
    assert rd.stiffness == pytest.approx(kn, rel=1e-9)
    np.testing.assert_allclose(rd.force, kn * delta * e_r, rtol=0, atol=1e-9 * kn * delta)
    np.testing.assert_allclose(sim.forces()[0], -kn * delta * e_r, rtol=0, atol=1e-9 * kn * delta)


def test_cylinder_wall_particle_on_axis_feels_nothing():
    # A grain on the axis of a cylinder of radius 10 R: no contact, zero force and reading (exactly).
    cyl = CylinderWall(point=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0), radius=10 * R)
    sim = _sim(Particles(x=[[0.0, 0.0, 0.5]], radius=R, density=RHO), ContactModel(LinearSpring(kn=1e3, ks=1e3)),
               walls=(cyl,))
    assert cyl.reading.contacts == 0
    assert cyl.reading.normal_force == 0.0
    assert np.all(cyl.reading.force == 0.0)
    assert np.all(sim.forces() == 0.0)
    sim.run(10)
    assert cyl.reading.contacts == 0 and np.all(sim.forces() == 0.0)


# ======================================================================================================
# 11. tangential Coulomb friction: stick (ks xi) then slide (mu Fn)
# ======================================================================================================
def _dragged(v_floor, kn=1e3, ks=5e2, mu=0.4, dt=5e-6):
    """A grain resting on a floor that moves along +x at v_floor, held back by a frictionless wall at
    x = R (normal -x); rotation fixed, so the floor contact's tangential spring is loaded at rate ~ks v."""
    d0 = M * G / kn
    p = Particles(x=[[0.0, 0.0, R - d0]], radius=R, density=RHO)
    floor = PlaneWall(name="floor", velocity=(v_floor, 0.0, 0.0), friction=mu)
    side = PlaneWall(name="side", point=(R, 0.0, 0.0), normal=(-1.0, 0.0, 0.0), friction=0.0)
    cm = ContactModel(LinearSpring(kn=kn, ks=ks), friction=mu, damping=ViscousDamping(normal_ratio=0.5))
    sim = _sim(p, cm, walls=(floor, side), dt=dt, gravity=(0.0, 0.0, -G), rotation="fixed")
    return sim, floor, side


def test_coulomb_stick_then_slide():
    # Tangential displacement xi = v_floor t - (x - x0) (floor motion minus the grain's). Sticking:
    # Ft = ks xi within 1 %; the force is |Ft| <= mu Fn always (1e-9); sliding starts when
    # ks xi = mu Fn, i.e. (grain in series with the side wall) at t* = mu m g (1/ks + 1/kn) / v_floor
    # = 6.16e-3 s, within 2 %; after that |Ft| = mu Fn = 4.11e-5 N within 1 %; Fn = m g within 1e-6.
    kn, ks, mu, v_floor = 1e3, 5e2, 0.4, 2e-5
    sim, floor, side = _dragged(v_floor, kn, ks, mu)
    x0 = sim.state.x[0, 0]
    t_star = mu * M * G * (1 / ks + 1 / kn) / v_floor
    rows = []
    for _ in range(int(1.6 * t_star / sim.dt)):
        sim.step()
        rows.append((sim.time, -floor.reading.force[0], floor.reading.normal_force,
                     v_floor * sim.time - (sim.state.x[0, 0] - x0)))
    t, ft, fn, xi = np.array(rows).T
    np.testing.assert_allclose(fn, M * G, rtol=1e-6)
    assert np.all(np.abs(ft) <= mu * fn * (1 + 1e-9))
    k_slip = int(np.argmax(ft >= mu * fn * (1 - 1e-9)))
    assert ft[k_slip] >= mu * fn[k_slip] * (1 - 1e-9), "the grain never slipped"
    assert t[k_slip] == pytest.approx(t_star, rel=0.02)
    stick = (t < t[k_slip]) & (ft > 0.2 * mu * fn)
    assert stick.sum() > 500
    np.testing.assert_allclose(ft[stick], ks * xi[stick], rtol=0.01)
    np.testing.assert_allclose(ft[k_slip:], mu * fn[k_slip:], rtol=0.01)


def test_tangential_spring_starts_from_zero():
    # The shear spring of a contact is xi(t) = integral of the tangential contact velocity since the contact
    # began. With velocity Verlet, xi_n = sum_k v_t(k - 1/2) dt = v_floor t_n - (x_n - x_0) exactly, so
    # after n = 10 steps of sticking Ft = ks xi_n within 1e-6 (an extra increment v_floor dt, i.e. a
    # history started one step early, would be a +10 % error here).
    ks, v_floor = 5e2, 2e-5
    sim, floor, _ = _dragged(v_floor, ks=ks)
    x0 = sim.state.x[0, 0]
    sim.run(10)
    xi = v_floor * sim.time - (sim.state.x[0, 0] - x0)
    assert -floor.reading.force[0] == pytest.approx(ks * xi, rel=1e-6)


@pytest.mark.parametrize("law, ks_of", [
    (LinearSpring(kn=1e3, ks=4e2), lambda delta: 4e2),
    # Mindlin no-slip: ks = 8 G* sqrt(R delta), G* = G / (2 (2 - nu)), G = E / (2 (1 + nu)), wall R* = R
    (HertzMindlin(E=1e8, nu=0.25), lambda delta: 8 * 1e8 / (2 * 1.25) / (2 * 1.75) * math.sqrt(R * delta)),
], ids=["linear", "hertz"])
def test_tangential_stiffness_increment(law, ks_of):
    # A heavy grain (1e6 x density, so it does not move) held at overlap delta = 1e-5 m (position and
    # velocity reset every step, rotation fixed, no gravity) on a floor sliding at v = 1e-4 m/s: while
    # sticking, the shear force grows by exactly ks v dt per step (ks = 400 N/m, resp.
    # 8 G* sqrt(R delta) = 9.143e3 N/m), within 1e-6.
    delta, v, dt = 1e-5, 1e-4, 1e-6
    x = np.array([[0.0, 0.0, R - delta]])
    floor = PlaneWall(velocity=(v, 0.0, 0.0))
    sim = _sim(Particles(x=x, radius=R, density=1e6 * RHO), ContactModel(law, friction=0.5), walls=(floor,),
               dt=dt, rotation="fixed")
    ft = []
    for _ in range(20):
        sim.state.x[0] = x[0]
        sim.state.v[0] = 0.0
        sim.step()
        ft.append(sim.forces()[0, 0])
    np.testing.assert_allclose(np.diff(ft), ks_of(delta) * v * dt, rtol=1e-6)


# ======================================================================================================
# 7. the rolling moment never exceeds mu_r Rbar Fn and reaches it
# ======================================================================================================
def test_rolling_moment_cap_pair():
    # Grains of R1 = 1 mm (mu_r 0.3) and R2 = 2 mm (mu_r 0.1) pressed together (delta = 1e-5 m, held each
    # step), frictionless (so the torque is the rolling moment alone), grain 1 spun at 20 rad/s across the
    # normal. The moment grows by kr w dt per step, kr = ks Rbar^2, Rbar = R1 R2/(R1 + R2) = 0.667 mm,
    # and saturates at mu_r Rbar Fn with mu_r = min(0.3, 0.1) = 0.1: 6.667e-7 N m. |M| <= cap (1e-9),
    # reaches it within 1 %, the first increment equals kr w dt within 1 %, M on grain 2 = -M on grain 1.
    r1, r2, kn, delta, w0, dt = 1e-3, 2e-3, 1e3, 1e-5, 20.0, 2e-6
    x = np.array([[0.0, 0.0, 0.0], [r1 + r2 - delta, 0.0, 0.0]])
    p = Particles(x=x, radius=[r1, r2], density=RHO, mu_r=[0.3, 0.1])
    cm = ContactModel(LinearSpring(kn=kn, ks=kn), friction=0.0, rolling=RollingResistance(kr_factor=1.0))
    sim = _sim(p, cm, dt=dt, rotation="resisted")
    r_bar = r1 * r2 / (r1 + r2)
    moments, caps = [], []
    for _ in range(200):
        s = sim.state
        s.x[:2] = x
        s.v[:2] = 0.0
        s.w[0] = (0.0, 0.0, w0)
        s.w[1] = 0.0
        sim.step()
        t, f = sim.torques(), sim.forces()
        # each grain sums its torque in its own fixed-point quantum (~1e-13 of its scale): equal within 1e-9
        np.testing.assert_allclose(t[1], -t[0], rtol=0, atol=1e-9 * abs(t[0]).max() + 1e-30)
        moments.append(t[0].copy())
        caps.append(0.1 * r_bar * abs(f[0, 0]))
    m_norm = np.linalg.norm(moments, axis=1)
    caps = np.array(caps)
    assert np.all(m_norm <= caps * (1 + 1e-9))
    assert m_norm[-1] == pytest.approx(0.1 * r_bar * kn * delta, rel=0.01)
    assert moments[-1][2] < 0.0                         # opposes the spin
    assert m_norm[0] == pytest.approx(kn * r_bar**2 * w0 * dt, rel=0.01)


def test_rolling_moment_cap_wall():
    # A grain resting on a frictionless floor (Fn = m g), spun at 50 rad/s about x (held each step): the
    # moment saturates at mu_r R Fn (wall: Rbar = R) = 0.2 * 1e-3 * 1.027e-4 = 2.054e-8 N m, within 1 %,
    # and never exceeds it (1e-9).
    kn, w0, mu_r = 1e3, 50.0, 0.2
    d0 = M * G / kn
    p = Particles(x=[[0.0, 0.0, R - d0]], radius=R, density=RHO, mu_r=mu_r)
    floor = PlaneWall()
    cm = ContactModel(LinearSpring(kn=kn, ks=kn), friction=0.0, rolling=RollingResistance())
    sim = _sim(p, cm, walls=(floor,), dt=2e-6, gravity=(0.0, 0.0, -G), rotation="resisted")
    ratios = []
    for _ in range(300):
        sim.state.w[0] = (w0, 0.0, 0.0)
        sim.step()
        ratios.append(np.linalg.norm(sim.torques()[0]) / (mu_r * R * floor.reading.normal_force))
    assert max(ratios) <= 1 + 1e-9
    assert ratios[-1] == pytest.approx(1.0, rel=0.01)
    assert floor.reading.normal_force == pytest.approx(M * G, rel=1e-3)
    assert sim.torques()[0, 0] < 0.0
