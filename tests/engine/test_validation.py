"""Analytic validation of the DEM engine: single-contact dynamics, friction, rolling, damping, energy.

Every test compares the engine with a closed-form answer and states, next to the assertion, the expected
value and a tolerance tight enough to catch a wrong factor of two (usually far tighter).

Units: SI throughout. The reference grain is a 1 mm radius quartz-like sphere (rho = 2500 kg/m^3,
m = 1.047e-5 kg) with soft linear springs kn = 1e3 N/m, so sqrt(m/kn) ~ 1.0e-4 s and a few thousand steps
resolve every process here.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from vcc import (Box, ContactModel, HertzMindlin, LinearSpring, Particles, PlaneWall, RollingResistance,
                 RunSettings, Simulation, ViscousDamping)

R = 1.0e-3                                  # grain radius [m]
RHO = 2500.0                                # grain density [kg/m^3]
M = 4.0 / 3.0 * math.pi * R**3 * RHO       # grain mass [kg]
G = 9.81                                    # gravity [m/s^2]
KN = 1.0e3                                  # normal stiffness [N/m]


def _sim(particles, contact, walls=(), box=None, **settings):
    return Simulation(particles, contact, RunSettings(**settings), walls=walls, box=box, verbose=False,
                      failure_path=None)


def sphere_on_floor(v0=(0.0, 0.0, 0.0), w0=(0.0, 0.0, 0.0), *, mu=0.5, mu_r=0.0, rotation="free",
                    rolling=None, damping=None, alpha=0.0, dt=5e-6, extra_overlap=0.0):
    """One grain resting on the plane z = 0 at its static overlap m g / kn (so there is no bounce)."""
    d0 = M * G / KN
    p = Particles(x=[[0.0, 0.0, R - d0 - extra_overlap]], radius=R, density=RHO, v=[v0], w=[w0], mu_r=mu_r)
    cm = ContactModel(LinearSpring(kn=KN, ks=KN), friction=mu, damping=damping or ViscousDamping(),
                      rolling=rolling)
    floor = PlaneWall(name="floor", point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0))
    return _sim(p, cm, walls=(floor,), dt=dt, gravity=(0.0, 0.0, -G), rotation=rotation, local_damping=alpha)


# ======================================================================================================
# 1. two-sphere normal impact
# ======================================================================================================
def _impact(law, v=0.1, beta=0.0, dt=1e-6, gap=2e-6, damping=None, density_scale=1.0):
    """Head-on impact of two equal grains approaching at +-v; returns (contact duration, e, sim)."""
    x = np.array([[0.0, 0.0, 0.0], [2 * R + gap, 0.0, 0.0]])
    p = Particles(x=x, radius=R, density=RHO, v=[[v, 0, 0], [-v, 0, 0]])
    damping = damping if damping is not None else ViscousDamping(normal_ratio=beta)
    sim = _sim(p, ContactModel(law, friction=0.5, damping=damping), dt=dt, density_scale=density_scale)
    in_contact, started = 0, False
    for _ in range(100_000):
        sim.step()
        if sim.n_contacts:
            in_contact += 1
            started = True
        elif started:
            break
    assert started and not sim.n_contacts
    e = (sim.state.v[1, 0] - sim.state.v[0, 0]) / (2 * v)
    return in_contact * dt, e, sim


def test_linear_impact_duration_and_elastic_rebound():
    # m* = m/2; duration pi sqrt(m*/kn) = 2.273e-4 s (227 steps of 1e-6 s), within 2 %;
    # rebound relative speed = impact relative speed (e = 1) within 0.5 %.
    t, e, _ = _impact(LinearSpring(kn=KN, ks=KN))
    t_exact = math.pi * math.sqrt(0.5 * M / KN)
    assert t == pytest.approx(t_exact, rel=0.02)
    assert e == pytest.approx(1.0, rel=0.005)


def test_density_scaling_slows_contact():
    # density_scale = 4 multiplies masses by 4: duration pi sqrt(4 m*/kn) = 4.546e-4 s (2x), within 2 %;
    # the critical time step doubles as well (1e-12).
    t, e, sim = _impact(LinearSpring(kn=KN, ks=KN), density_scale=4.0)
    assert t == pytest.approx(2 * math.pi * math.sqrt(0.5 * M / KN), rel=0.02)
    assert e == pytest.approx(1.0, rel=0.005)
    _, _, sim1 = _impact(LinearSpring(kn=KN, ks=KN), gap=1e-3)
    assert sim.dt_critical == pytest.approx(2 * sim1.dt_critical, rel=1e-12)


@pytest.mark.parametrize("beta", [0.05, 0.1])
def test_linear_impact_restitution_textbook(beta):
    # e = exp(-pi beta / sqrt(1 - beta^2)) (0.8545 for beta 0.05, 0.7292 for 0.1), within 3 %. The engine
    # clamps F_n >= 0 (no cohesion), which raises e above this formula as beta grows (+0.6 % at 0.05,
    # +2.2 % at 0.1); see the exact clamped solution below for larger beta.
    _, e, _ = _impact(LinearSpring(kn=KN, ks=KN), beta=beta)
    assert e == pytest.approx(math.exp(-math.pi * beta / math.sqrt(1 - beta**2)), rel=0.03)


def _restitution_clamped(beta):
    """Exact restitution of a linear spring-dashpot whose force is clamped at F_n >= 0.

    delta(t) = v0/wd exp(-beta w t) sin(wd t); the force k delta + c delta' vanishes first (before
    delta = 0) at tan(wd t*) = -2 beta s / (1 - 2 beta^2), s = sqrt(1 - beta^2); from then on the grains
    fly apart freely at the speed they have at t*.
    """
    s = math.sqrt(1 - beta * beta)
    th = math.pi - math.atan2(2 * beta * s, 1 - 2 * beta * beta)
    return math.exp(-beta * th / s) * abs(math.cos(th) - beta / s * math.sin(th))


@pytest.mark.parametrize("beta", [0.1, 0.2, 0.3])
def test_linear_impact_restitution_with_force_clamp(beta):
    # e from the clamped solution: 0.7441 (beta 0.1), 0.5717 (0.2), 0.4510 (0.3), within 1 %
    # (the unclamped formula would give 0.7292, 0.5266, 0.3723).
    _, e, _ = _impact(LinearSpring(kn=KN, ks=KN), beta=beta)
    assert e == pytest.approx(_restitution_clamped(beta), rel=0.01)


@pytest.mark.parametrize("e_target", [0.9, 0.5, 0.3])
def test_from_restitution_gives_that_restitution(e_target):
    # ViscousDamping.from_restitution(e) promises "normal ratio giving restitution e for linear springs":
    # a head-on impact with it must rebound at e (0.9, 0.5, 0.3) within 3 % (it must invert the clamped
    # solution: the unclamped formula would give 0.902, 0.550, 0.397).
    damping = ViscousDamping.from_restitution(e_target)
    _, e, _ = _impact(LinearSpring(kn=KN, ks=KN), damping=damping)
    assert e == pytest.approx(e_target, rel=0.03)


def test_linear_impact_restitution_mass_proportional_rate():
    # normal_rate eta [1/s]: c_n = eta m_eff, i.e. a critical-damping ratio beta = eta sqrt(m_eff/kn) / 2.
    # eta chosen for beta = 0.2 (m_eff = m/2): e = clamped solution 0.5717, within 1 %.
    m_eff = 0.5 * M
    eta = 2 * 0.2 / math.sqrt(m_eff / KN)
    _, e, _ = _impact(LinearSpring(kn=KN, ks=KN), damping=ViscousDamping(normal_rate=eta))
    assert e == pytest.approx(_restitution_clamped(0.2), rel=0.01)


@pytest.mark.parametrize("v", [0.05, 0.5])
def test_hertz_impact_duration(v):
    # Hertz F = 4/3 E* sqrt(R*) delta^1.5, E* = E / (2 (1 - nu^2)), R* = R/2, m* = m/2, impact (relative)
    # speed 2v: duration 2.87 (m*^2 / (R* E*^2 v_rel))^(1/5) (3.23e-4 s at v = 0.05, 2.04e-4 s at 0.5),
    # within 3 %; elastic rebound e = 1 within 0.5 %.
    law = HertzMindlin(E=1e7, nu=0.3)
    t, e, _ = _impact(law, v=v, dt=5e-7)
    t_exact = 2.87 * ((0.5 * M) ** 2 / (0.5 * R * law.E_star**2 * 2 * v)) ** 0.2
    assert t == pytest.approx(t_exact, rel=0.03)
    assert e == pytest.approx(1.0, rel=0.005)


# ======================================================================================================
# 2./3. sliding and rolling on a plane
# ======================================================================================================
def test_pure_sliding_decelerates_at_mu_g():
    # rotation 'fixed': dv/dt = -mu g = -4.905 m/s^2 while sliding, within 2 %; it stops at v0/(mu g).
    mu, v0 = 0.5, 0.2
    sim = sphere_on_floor((v0, 0, 0), mu=mu, rotation="fixed")
    t_stop = v0 / (mu * G)
    t, v = [], []
    for _ in range(int(1.2 * t_stop / sim.dt)):
        sim.step()
        t.append(sim.time)
        v.append(sim.state.v[0, 0])
    t, v = np.array(t), np.array(v)
    sel = (v > 0.1 * v0) & (v < 0.9 * v0)
    slope = np.polyfit(t[sel], v[sel], 1)[0]
    assert slope == pytest.approx(-mu * G, rel=0.02)
    assert np.all(sim.state.w[0] == 0.0)
    # stopped: what is left is the elastic stick oscillation, amplitude mu g sqrt(m/ks) = 5e-4 m/s
    assert abs(v[-1]) < 2 * mu * G * math.sqrt(M / KN)


def test_slip_then_roll_at_five_sevenths():
    # free rotation, thrown with v0 and no spin: while slipping dv/dt = -mu g and dw/dt = 5 mu g / (2R)
    # (2 %); slip ends at t_s = 2 v0 / (7 mu g) = 5.82e-3 s (5 %); then it rolls at v = 5/7 v0 (1 %).
    mu, v0 = 0.5, 0.2
    sim = sphere_on_floor((v0, 0, 0), mu=mu, rotation="free", damping=ViscousDamping(shear_ratio=0.3))
    t_s = 2 * v0 / (7 * mu * G)
    t, v, w, slip = [], [], [], []
    for _ in range(int(2.0 * t_s / sim.dt)):
        sim.step()
        s = sim.state
        t.append(sim.time)
        v.append(s.v[0, 0])
        w.append(s.w[0, 1])
        slip.append(s.v[0, 0] - R * s.w[0, 1])     # speed of the contact point [m/s]
    t, v, w, slip = map(np.array, (t, v, w, slip))
    sel = t < 0.8 * t_s
    assert np.polyfit(t[sel], v[sel], 1)[0] == pytest.approx(-mu * G, rel=0.02)
    assert np.polyfit(t[sel], w[sel], 1)[0] == pytest.approx(2.5 * mu * G / R, rel=0.02)
    k_end = int(np.argmax(slip < 1e-3 * v0))
    assert slip[k_end] < 1e-3 * v0
    assert t[k_end] == pytest.approx(t_s, rel=0.05)
    rolling = t > 1.2 * t_s
    assert np.all(np.abs(v[rolling] / (5.0 / 7.0 * v0) - 1) < 0.01)
    assert np.all(np.abs(slip[rolling]) < 0.01 * v0)


# ======================================================================================================
# 4. rolling resistance
# ======================================================================================================
def test_rolling_resistance_stops_a_rolling_sphere():
    # Rolling at v0 with w0 = v0/R, rotation 'resisted', mu_r = 0.1. With the moment M = mu_r R m g
    # saturated and opposing the spin, friction F on the grain and rolling a = R alpha:
    #   m a = F,  I alpha = -R F - mu_r R m g  =>  a = -mu_r g / (1 + I/(m R^2)) = -(5/7) mu_r g
    # (0.7007 m/s^2). Stopping time v0/a = 1.427e-2 s and distance v0^2/(2a) = 7.14e-5 m within 5 %,
    # the deceleration within 2 %.
    mu_r, v0 = 0.1, 0.01
    a = 5.0 / 7.0 * mu_r * G
    sim = sphere_on_floor((v0, 0, 0), (0, v0 / R, 0), mu=0.5, mu_r=mu_r, rotation="resisted",
                          rolling=RollingResistance(), damping=ViscousDamping(shear_ratio=0.3))
    x0 = sim.state.x[0, 0]
    t, v = [], []
    for _ in range(int(1.5 * v0 / a / sim.dt)):
        sim.step()
        t.append(sim.time)
        v.append(sim.state.v[0, 0])
        if v[-1] <= 0.0:
            break
    assert v[-1] <= 0.0, "the grain never stopped"
    t, v = np.array(t), np.array(v)
    assert t[-1] == pytest.approx(v0 / a, rel=0.05)
    assert sim.state.x[0, 0] - x0 == pytest.approx(v0**2 / (2 * a), rel=0.05)
    sel = (t > 0.1 * t[-1]) & (t < 0.9 * t[-1])
    assert np.polyfit(t[sel], v[sel], 1)[0] == pytest.approx(-a, rel=0.02)


def test_rolling_without_resistance_keeps_rolling():
    # mu_r = 0 (rotation 'resisted', so the same code path): over 1.3x the stopping time of the test above
    # the speed loses < 1 % (exact: none).
    v0 = 0.01
    t_stop = v0 / (5.0 / 7.0 * 0.1 * G)
    sim = sphere_on_floor((v0, 0, 0), (0, v0 / R, 0), mu=0.5, mu_r=0.0, rotation="resisted",
                          rolling=RollingResistance(), damping=ViscousDamping(shear_ratio=0.3))
    v_min = v0
    for _ in range(int(1.3 * t_stop / sim.dt)):
        sim.step()
        v_min = min(v_min, sim.state.v[0, 0])
    assert v_min > 0.99 * v0
    assert sim.state.v[0, 0] == pytest.approx(v0, rel=0.01)


# ======================================================================================================
# 5. energy conservation of an elastic gas in a periodic box
# ======================================================================================================
def _min_image_contacts(sim, length):
    """Brute-force (minimum image) count of touching pairs and the largest overlap / smaller radius."""
    s = sim.state
    n = s.n_local
    x, r = s.x[:n], s.radius[:n]
    d = x[:, None, :] - x[None, :, :]
    d -= length * np.round(d / length)
    dist = np.sqrt((d * d).sum(axis=-1))
    ov = (r[:, None] + r[None, :] - dist) / np.minimum(r[:, None], r[None, :])
    np.fill_diagonal(ov, -np.inf)
    return int((ov > 0).sum()) // 2, float(ov.max())


def _gas(poly, seed=1, nside=7, kn=1e4):
    """nside^3 frictionless grains in a periodic cube, random velocities (0.3 m/s per component),
    dt = 0.02 sqrt(m_min/kn) (>= 111 steps per binary contact). Monodisperse: volume fraction 0.155;
    poly: radii uniform in [0.5, 2] R (two neighbour size classes), volume fraction ~ 0.07."""
    a = 3.0 * R * (1.6 if poly else 1.0)
    rng = np.random.default_rng(seed)
    g = (np.arange(nside) + 0.5) * a
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    r = rng.uniform(0.5 * R, 2.0 * R, len(x)) if poly else np.full(len(x), R)
    x += rng.uniform(-0.1 * R, 0.1 * R, x.shape)
    v = rng.normal(0.0, 0.3, x.shape)
    v -= v.mean(axis=0)
    p = Particles(x=x, radius=r, density=RHO, v=v)
    box = Box(lo=(0.0, 0.0, 0.0), hi=(nside * a,) * 3, periodic=(True, True, True))
    cm = ContactModel(LinearSpring(kn=kn, ks=kn), friction=0.0)
    m_min = 4.0 / 3.0 * math.pi * r.min() ** 3 * RHO
    dt = 0.02 * math.sqrt(m_min / kn)
    return _sim(p, cm, box=box, dt=dt), nside * a


def _run_gas(steps, poly=False, check_every=100):
    sim, length = _gas(poly)
    n = sim.state.n_local
    e0 = sim.kinetic_energy() + sim.elastic_energy()
    p0 = (sim.state.mass[:n, None] * sim.state.v[:n]).sum(axis=0)
    p_scale = (sim.state.mass[:n, None] * np.abs(sim.state.v[:n])).sum()
    drift, contact_steps, max_overlap, mismatches = 0.0, 0, 0.0, 0
    for k in range(steps // 100):
        sim.run(100)
        contact_steps += sim.n_contacts * 100
        drift = max(drift, abs((sim.kinetic_energy() + sim.elastic_energy()) / e0 - 1.0))
        if k % (check_every // 100) == 0:
            n_touch, ov = _min_image_contacts(sim, length)
            mismatches += n_touch != sim.n_contacts
            max_overlap = max(max_overlap, ov)
    p1 = (sim.state.mass[:n, None] * sim.state.v[:n]).sum(axis=0)
    return dict(drift=drift, dp=np.abs(p1 - p0).max() / p_scale, contact_steps=contact_steps,
                max_overlap=max_overlap, mismatches=mismatches, sim=sim)


@pytest.mark.parametrize("poly", [False, True], ids=["mono", "poly"])
def test_elastic_gas_energy_conserved_short(poly):
    # 343 grains, 1e4 steps with neighbour rebuilds and periodic wraps: |E/E0 - 1| < 1e-4 at every sample
    # (measured 3.5e-6 mono, 6e-8 poly); total momentum conserved to 1e-12 of sum |m v|. Energy
    # conservation alone cannot see a missed contact (grains would just pass through each other), so
    # every 100 steps the engine's contact count must equal a brute-force minimum-image count, and no
    # overlap may exceed 5 % of the smaller radius (the fastest head-on pair reaches ~ 3 %).
    out = _run_gas(10_000, poly)
    assert out["contact_steps"] > 1000            # there were collisions to conserve energy through
    assert out["sim"].rebuilds > 5
    assert out["mismatches"] == 0
    assert out["max_overlap"] < 0.05
    assert out["drift"] < 1e-4
    assert out["dp"] < 1e-12


def test_elastic_gas_energy_conserved_long():
    # 1e5 steps (~ 5000 binary collisions, hundreds of neighbour rebuilds and periodic wraps):
    # |E/E0 - 1| < 1e-4 (measured 2.6e-5), momentum to 1e-12, contacts checked every 1000 steps.
    # Takes ~ 4 s, so it is not marked slow (the brief's threshold is 30 s).
    out = _run_gas(100_000, check_every=1000)
    assert out["contact_steps"] * out["sim"].dt / (math.pi * math.sqrt(0.5 * M / 1e4)) > 500
    assert out["mismatches"] == 0
    assert out["max_overlap"] < 0.05
    assert out["drift"] < 1e-4
    assert out["dp"] < 1e-12


@pytest.mark.parametrize("direction", [(1, 0, 0), (1, 1, 1)], ids=["face", "corner"])
def test_periodic_impact_equals_interior_impact(direction):
    # Two grains colliding head-on across a face (resp. across the corner, through images of images) of a
    # periodic cube of side 20 R: the same contact duration pi sqrt(m*/kn) (2 %) and elastic rebound (0.5 %)
    # as in open space.
    e = np.asarray(direction, float) / np.linalg.norm(direction)
    side = 20 * R
    half_gap = R + 1e-6
    c = np.zeros(3)                                     # the corner / face point the grains meet at
    x = np.array([c + half_gap * e, c - half_gap * e]) % side
    p = Particles(x=x, radius=R, density=RHO, v=[-0.1 * e, 0.1 * e])
    box = Box(lo=(0.0, 0.0, 0.0), hi=(side,) * 3, periodic=(True, True, True))
    sim = _sim(p, ContactModel(LinearSpring(kn=KN, ks=KN), friction=0.5), box=box, dt=1e-6)
    in_contact, started = 0, False
    for _ in range(5000):
        sim.step()
        if sim.n_contacts:
            in_contact += 1
            started = True
        elif started:
            break
    assert started
    assert in_contact * sim.dt == pytest.approx(math.pi * math.sqrt(0.5 * M / KN), rel=0.02)
    order = np.argsort(sim.state.gid[:2])
    v = sim.state.v[:2][order]
    assert v[0] @ e == pytest.approx(0.1, rel=0.005)
    assert v[1] @ e == pytest.approx(-0.1, rel=0.005)


# ======================================================================================================
# 6. a settled column weighs its weight on the floor
# ======================================================================================================
@pytest.mark.parametrize("alpha, damping, steps", [
    (0.7, ViscousDamping(), 10_000),
    (0.0, ViscousDamping(normal_ratio=0.9, shear_ratio=0.9), 30_000),
])
def test_column_weight_on_floor(alpha, damping, steps):
    # 10 stacked grains on a floor under gravity: after settling, the force ON the floor is (0, 0, -W),
    # W = 10 m g = 1.027e-3 N, within 0.5 %; the sum of normal forces equals W; one contact.
    n = 10
    x = np.zeros((n, 3))
    x[:, 2] = R + 2 * R * np.arange(n)
    p = Particles(x=x, radius=R, density=RHO)
    floor = PlaneWall(name="floor")
    cm = ContactModel(LinearSpring(kn=KN, ks=KN), friction=0.5, damping=damping)
    sim = _sim(p, cm, walls=(floor,), dt=5e-6, gravity=(0, 0, -G), local_damping=alpha)
    sim.run(steps)
    w = n * M * G
    f = floor.reading.force
    assert f[2] == pytest.approx(-w, rel=0.005)
    assert abs(f[0]) < 1e-6 * w and abs(f[1]) < 1e-6 * w
    assert floor.reading.normal_force == pytest.approx(w, rel=0.005)
    assert floor.reading.contacts == 1
    assert sim.n_contacts == n - 1


# ======================================================================================================
# 8. PFC local damping of an oscillator
# ======================================================================================================
@pytest.mark.parametrize("alpha", [0.0, 0.1, 0.3])
def test_local_damping_envelope(alpha):
    # A grain on the floor, released from rest at amplitude A = delta0/2 below its static position (it
    # stays in contact). Local damping acts on the total unbalanced force (contact + gravity), so about
    # equilibrium F = -kn u and each half cycle multiplies the amplitude by r = sqrt((1-alpha)/(1+alpha))
    # (1, 0.9045, 0.7338). Check the amplitude after 5 half cycles against A r^5 within 5 % (and every
    # intermediate one); alpha = 0 keeps the amplitude within 0.5 %.
    d0 = M * G / KN
    amp = 0.5 * d0
    sim = sphere_on_floor(alpha=alpha, dt=2e-6, extra_overlap=amp)
    z_eq = R - d0
    r = math.sqrt((1 - alpha) / (1 + alpha))
    extremes = [amp]                      # released from rest: the first extreme is the start
    vz_prev = 0.0
    for _ in range(int(3 * 2 * math.pi * math.sqrt(M / KN) / sim.dt)):   # three periods, six half cycles
        sim.step()
        vz = sim.state.v[0, 2]
        if vz_prev != 0.0 and (vz > 0.0) != (vz_prev > 0.0):   # velocity reversal: an extreme
            extremes.append(abs(sim.state.x[0, 2] - z_eq))
        vz_prev = vz
        if len(extremes) >= 6:
            break
    assert len(extremes) >= 6, extremes
    expected = [amp * r**k for k in range(6)]
    tol = 0.005 if alpha == 0.0 else 0.05
    np.testing.assert_allclose(extremes[:6], expected, rtol=tol)
    # a wrong damping force (e.g. alpha |F_contact| instead of alpha |F_contact + m g|) would give a
    # completely different envelope: the contact force is ~ m g, three times the oscillating part.
