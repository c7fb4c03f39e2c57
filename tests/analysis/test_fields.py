"""Love-Weber stress moments and the (r, z) fields (vcc.analysis.fields) against hand-built contacts, wall readings,
closed-form volumes and the engine's own forces.

Grains: radius 0.8-1.0 mm, rho = 2500 kg/m^3, linear springs kn = 1e5 N/m, ks = kn/2, no gravity unless
said, frictionless walls. Stresses compression positive. Every tolerance would catch a factor of two.

Also runnable as an MPI job (``mpiexec -n 2 python tests/analysis/test_fields.py OUT.npz``): see
test_one_and_two_ranks_give_identical_fields.
"""
from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vcc import Box, ContactModel, CylinderWall, LinearSpring, Particles, PlaneWall, RollingResistance, \
    RunSettings, Simulation
from vcc.analysis.fields import (axisymmetric_fields, cell_volumes, contact_sums, fields_from_particles, gather_particles,
                        particle_stress_moments, sphere_cell_volumes, volume_average_stress, _GL_W, _GL_X)
from vcc.chamber.walls import FULL_CIRCLE, attach_to_walls, chamber_walls
from vcc.lab.servo import FixedWall, StressServo
from vcc.engine.walls import ConeTipWall, ShaftWall

RHO = 2500.0      # [kg/m^3]
KN = 1e5          # [N/m]
SPACING = 2.05e-3  # lattice spacing of the loose starting packings [m]


def _chamber(bc, radius, z0, z1, n_rings, sigma_v, sigma_h, friction=None, **servo):
    """(bottom, top, rings) of the one chamber builder (vcc.chamber.walls), P-law servos for ``bc``."""
    walls = chamber_walls(radius, z0, z1, n_rings, friction=friction)
    attach_to_walls(walls, bc, sigma_v, sigma_h, FULL_CIRCLE, **{"integral": 0.0, **servo})
    return walls[0], walls[1], walls[2:]


def _model(mu=0.5, rolling=None):
    return ContactModel(LinearSpring(kn=KN, ks=KN / 2), friction=mu, rolling=rolling)


def _sim(particles, walls, dt=1.3e-6, mu=0.5, alpha=0.7, box=None, rolling=None, gravity=(0.0, 0.0, 0.0),
         domain=None):
    settings = RunSettings(dt=dt, local_damping=alpha, gravity=gravity,
                           rotation="resisted" if rolling is not None else "free")
    return Simulation(particles, _model(mu, rolling), settings, walls=walls, box=box, verbose=False,
                      failure_path=None, domain=domain)


def _jittered(centres, rng, r_lo=0.8e-3, r_hi=1.0e-3):
    """Random radii and a random shift inside each grain's own lattice cube: no overlap at the start."""
    n = len(centres)
    r = rng.uniform(r_lo, r_hi, n)
    x = centres + (0.5 * SPACING - r)[:, None] * 0.9 * rng.uniform(-1.0, 1.0, (n, 3))
    return x, r


def _cylinder_centres(rc, nz):
    n = int(rc / SPACING) + 2
    s = SPACING
    return np.array([(ix * s, iy * s, (iz + 0.5) * s) for iz in range(nz) for ix in range(-n, n + 1)
                     for iy in range(-n, n + 1) if math.hypot(ix * s, iy * s) + 0.5 * s * math.sqrt(2) <= rc])


def _settle(sim, servos, window, max_steps, tol=0.01):
    ok = 0
    for _ in range(max_steps):
        sim.step()
        ok = ok + 1 if all(abs(s.error()) <= tol for s in servos) else 0
        if ok >= window:
            return
    raise AssertionError(f"servos not settled in {max_steps} steps: {[round(s.error(), 4) for s in servos]}")


def _freeze(walls):
    for w in walls:
        w.controller = None
        w.normal_speed = 0.0


def _dense(sim, walls, servos, targets, relax=4000):
    """Consolidate without friction at 10 kPa (a dense packing), restore mu = 0.5, servo to ``targets`` (one
    per servo) [Pa], then fix every wall and let the packing come to rest (static equilibrium)."""
    _settle(sim, servos, 1, 80000)
    sim.run(2000)
    sim.set_friction(0.5)
    for s, t in zip(servos, targets):
        s.target_stress = t
    _settle(sim, servos, 1, 60000)
    _settle(sim, servos, 300, 60000)
    _freeze(walls)
    sim.run(relax)


# ======================================================================================================
# per particle: hand-built contacts, periodic images, the engine's forces
# ======================================================================================================
def test_hand_built_contacts_give_branch_times_force():
    # Grain 1 (R1 = 1 mm) on a floor with overlap dw = 1 um; grain 2 (R2 = 0.8 mm) on top of it with
    # overlap d = 2 um; the pair's tangential spring set by hand to xi = 1 um along x (ks xi = 0.05 N < mu fn
    # = 0.1 N: no slip). n = +z from 1 to 2, f on 1 = ks xi e_x - kn d e_z; contact points in the middle of
    # the overlaps. Expected (exact to fixed point, 1e-12):
    #   s_1 = (R1 - d/2) e_z (x) f  +  (R1 - dw/2) (-e_z) (x) (kn dw e_z),   s_2 = (R2 - d/2) e_z (x) f.
    # The skew part of s_1 is the contact torque with the branch (R1 - d/2) (the engine's torque uses R1:
    # their ratio is 1 - d/(2 R1) to 1e-9). The stored history is read, not written.
    r1, r2, d, dw, xi = 1e-3, 0.8e-3, 2e-6, 1e-6, 1e-6
    z1 = r1 - dw
    p = Particles(x=[[0, 0, z1], [0, 0, z1 + r1 + r2 - d]], radius=[r1, r2], density=RHO)
    sim = _sim(p, (PlaneWall(name="floor", friction=0.0),), dt=1e-7, alpha=0.0)
    k = next(k for k in range(sim.n_pairs))
    sim.ht[k] = (xi, 0.0, 0.0)
    ht0 = sim.ht.copy()
    s = particle_stress_moments(sim)
    assert np.array_equal(sim.ht, ht0)
    fn, ft, fw = KN * d, 0.5 * KN * xi, KN * dw
    f = np.array([ft, 0.0, -fn])
    ez = np.array([0.0, 0.0, 1.0])
    s1 = (r1 - d / 2) * np.outer(ez, f) + (r1 - dw / 2) * np.outer(-ez, fw * ez)
    s2 = (r2 - d / 2) * np.outer(ez, f)
    rows = np.argsort(sim.state.gid[:2])
    np.testing.assert_allclose(s[rows[0]], s1, rtol=0, atol=1e-12 * np.abs(s1).max())
    np.testing.assert_allclose(s[rows[1]], s2, rtol=0, atol=1e-12 * np.abs(s2).max())
    assert s1[2, 2] == pytest.approx(-(r1 - d / 2) * fn - (r1 - dw / 2) * fw)
    # skew part vs the engine's torque of the same contacts (re-evaluated at dt = 0)
    sim._compute_forces(dt=0.0)
    t = sim.torques()[rows[0]]
    skew = np.array([s[rows[0]][1, 2] - s[rows[0]][2, 1], s[rows[0]][2, 0] - s[rows[0]][0, 2],
                     s[rows[0]][0, 1] - s[rows[0]][1, 0]])
    np.testing.assert_allclose(skew, t * (r1 - d / 2) / r1, rtol=1e-9, atol=1e-12 * abs(t).max())
    cs = contact_sums(sim)
    assert cs.contacts[rows].tolist() == [1, 1] and cs.wall_contacts[rows].tolist() == [1, 0]


def test_pair_across_a_periodic_boundary_equals_the_plain_pair():
    # The same pair (centres 1.998 mm apart along x, tilted in z) once across the periodic x boundary of a
    # 12 mm box (a ghost image: both owned sides take their share) and once in open space: moments equal to
    # 1e-12, and non-zero (s_xx = -(R - d/2) kn d cos^2 = -1.998e-7 N m order).
    r, gap = 1e-3, 1.998e-3
    c, sn = math.cos(0.3), math.sin(0.3)
    a = np.array([0.4e-3, 6e-3, 6e-3])
    b = a + gap * np.array([-c, 0.0, sn])            # crosses x = 0 ...
    b_wrapped = b + np.array([12e-3, 0.0, 0.0])      # ... and is stored at x ~ 10.5 mm
    box = Box((0, 0, 0), (12e-3, 12e-3, 12e-3), (True, True, True))
    per = _sim(Particles(x=[a, b_wrapped], radius=r, density=RHO), (), box=box)
    plain = _sim(Particles(x=[a, b], radius=r, density=RHO), ())
    s_per = particle_stress_moments(per)[np.argsort(per.state.gid[:2])]
    s_plain = particle_stress_moments(plain)[np.argsort(plain.state.gid[:2])]
    scale = (r - (2 * r - gap) / 2) * KN * (2 * r - gap)
    assert abs(s_plain[0][0, 0]) == pytest.approx(scale * c * c, rel=1e-9)
    np.testing.assert_allclose(s_per, s_plain, rtol=0, atol=1e-12 * scale)


def test_recomputed_forces_are_the_engines_forces():
    # Grains (r = 0.5 mm) placed 1 % of r into every wall kind of forces.py: a floor, a top plate with a
    # hole (r = 2 mm; one grain under the hole touches nothing), the inside of a cylinder (r = 6 mm), a cone
    # tip (r = 1 mm, 30 deg half-angle: one grain on its flank, one under its apex) and its shaft, plus a pair
    # on the floor; random velocities and spins, the walls moving, friction 0.5 on grains and walls,
    # rolling resistance, gravity. After 8 steps (a contact lasts ~20) the contact forces re-evaluated at
    # dt = 0 from the stored history sum, for every grain, to sim.forces() within 4 force quanta (2^-50 of
    # a grain's 5 %-overlap force); the counts equal sim.coordination() and each wall's reading.contacts;
    # no history is written.
    r, d = 0.5e-3, 0.01 * 0.5e-3
    za, rc, half = 3e-3, 1e-3, math.pi / 6
    tip_h = rc / math.tan(half)
    sa, ca = math.sin(half), math.cos(half)
    x = np.array([
        [1e-3 * sa + (r - d) * ca, 0.0, za + 1e-3 * ca - (r - d) * sa],              # cone flank
        [0.0, rc + r - d, za + tip_h + 0.6e-3],                                       # shaft
        [0.0, 0.0, za - (r - d)],                                                     # under the apex
        [-(6e-3 - r + d), 0.0, 1.5e-3],                                               # lateral wall
        [3e-3, 3e-3, r - d], [3e-3 + 2 * r - d, 3e-3, r - d],                         # floor + a pair
        [0.0, -3.5e-3, 6e-3 - r + d],                                                 # top plate
        [1.8e-3 / math.sqrt(2), -1.8e-3 / math.sqrt(2), 6e-3 - r + d]])               # under the hole
    rng = np.random.default_rng(5)
    n = len(x)
    lateral = CylinderWall(name="lateral", radius=6e-3, friction=0.5)
    lateral.normal_speed = -0.02
    walls = (PlaneWall(name="floor", friction=0.5),
             PlaneWall(name="top", point=(0, 0, 6e-3), normal=(0, 0, -1), hole_radius=2e-3,
                       velocity=(0, 0, -0.02), friction=0.5),
             lateral,
             ConeTipWall(name="tip", point=(0, 0, za), axis=(0, 0, 1), half_angle=half, radius=rc,
                         velocity=(0, 0, -0.1), friction=0.5),
             ShaftWall(name="shaft", point=(0, 0, za), axis=(0, 0, 1), radius=rc, span=(tip_h, tip_h + 0.01),
                       velocity=(0, 0, -0.1), friction=0.5))
    p = Particles(x=x, radius=r, density=RHO, mu_r=0.3, v=rng.uniform(-0.02, 0.02, (n, 3)),
                  w=rng.uniform(-20, 20, (n, 3)))
    sim = _sim(p, walls, dt=5e-7, rolling=RollingResistance(), gravity=(0, 0, -9.81))
    sim.run(8)
    hist = [a.copy() for a in (sim.ht, sim.hr, sim.state.wall_ht, sim.state.wall_hr)]
    cs = contact_sums(sim)
    for a, b in zip(hist, (sim.ht, sim.hr, sim.state.wall_ht, sim.state.wall_hr)):
        assert np.array_equal(a, b)
    counts = {w.name: w.reading.contacts for w in walls}
    print(f"\nwall contacts {counts}; max |F| {np.abs(sim.forces()).max():.3g} N; |xi| max "
          f"{np.abs(sim.state.wall_ht).max():.2e} m")
    assert counts == {"floor": 2, "top": 1, "lateral": 1, "tip": 2, "shaft": 1}
    assert np.abs(sim.state.wall_ht).max() > 0          # tangential springs are loaded
    quanta = np.abs(cs.force - sim.forces()) * sim.inv_q[:, None]
    assert quanta.max() <= 4
    assert np.abs(sim.forces()).max() > 0.1 * KN * d
    assert np.array_equal(cs.contacts, sim.coordination()) and cs.contacts.sum() == 2
    assert cs.wall_contacts.sum() == sum(counts.values())


# ======================================================================================================
# volume averages against the wall readings (static packings)
# ======================================================================================================
@pytest.fixture(scope="module")
def box_packing():
    """343 grains in a box of 6 frictionless planes (floor fixed, 5 servos): dense (consolidated without
    friction at 10 kPa), then mu = 0.5 at sigma_x, sigma_y, sigma_z = 20, 25, 30 kPa, walls fixed, at rest."""
    n = (7, 7, 7)
    g = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), -1).reshape(-1, 3)
    x, r = _jittered((g + 0.5) * SPACING, np.random.default_rng(1))
    hi = np.array(n) * SPACING
    w = {}

    def length(ax):
        return w[("+", ax)].point[ax] - w[("-", ax)].point[ax]

    def area_fn(ax):
        a, b = [k for k in range(3) if k != ax]
        return lambda wall: length(a) * length(b)

    for ax in range(3):
        e = np.eye(3)[ax]
        lo_ctl = FixedWall(area_fn=area_fn(ax)) if ax == 2 else StressServo(1e4, area_fn=area_fn(ax),
                                                                            max_speed=0.1, approach_speed=0.1)
        w[("-", ax)] = PlaneWall(name=f"{'xyz'[ax]}-", point=np.zeros(3), normal=e, friction=0.0, controller=lo_ctl)
        w[("+", ax)] = PlaneWall(name=f"{'xyz'[ax]}+", point=hi * e, normal=-e, friction=0.0,
                                 controller=StressServo(1e4, area_fn=area_fn(ax), max_speed=0.1, approach_speed=0.1))
    walls = list(w.values())
    sim = _sim(Particles(x=x, radius=r, density=RHO), walls, mu=0.0)
    servos = [wall.controller for wall in walls if isinstance(wall.controller, StressServo)]
    targets = {"x-": 2e4, "x+": 2e4, "y-": 2.5e4, "y+": 2.5e4, "z+": 3e4}
    _dense(sim, walls, servos, [targets[wall.name] for wall in walls if wall.name in targets])
    return sim, walls, np.array([length(a) for a in range(3)])


def test_box_volume_average_equals_wall_stress(box_packing):
    # Static packing in a box (no gravity, frictionless walls): the diagonal of -(1/V) sum_i s_i equals the
    # boundary stress (1/V) sum_walls (wall position along its normal) n (x) F_wall within 0.5 % (a wrong
    # branch or sign fails by 100 %, a wall left out by 50 %), and it is the servos' stresses 20/25/30 kPa
    # (held before the walls were fixed) within 3 %. The tensor is symmetric to 0.1 % of the mean stress
    # (every grain at rest: no net torque). (The off-diagonal terms are not 0: sum_c y_c F_z over the top
    # plate is the moment of an eccentric load; measured up to 2 % of the mean.)
    sim, walls, length = box_packing
    vol = float(np.prod(length))
    sig = volume_average_stress(sim, vol)
    bnd = sum(np.outer(w.normal * float(w.point @ w.normal), w.reading.force) for w in walls) / vol
    mean = np.trace(sig) / 3
    print(f"\nbox: Love-Weber diag {np.diag(sig).round(1)} Pa, walls {np.diag(bnd).round(1)} Pa; max off-diagonal "
          f"{np.abs(sig - np.diag(np.diag(sig))).max():.1f} Pa, max skew {np.abs(sig - sig.T).max():.2f} Pa; "
          f"KE {sim.kinetic_energy():.2e} J")
    np.testing.assert_allclose(np.diag(sig), np.diag(bnd), rtol=5e-3)
    np.testing.assert_allclose(np.diag(sig), [2e4, 2.5e4, 3e4], rtol=0.03)
    assert np.abs(sig - sig.T).max() < 1e-3 * mean


@pytest.fixture(scope="module")
def chamber():
    """450 grains in a cylinder (plates + one lateral ring, frictionless): dense (no friction, 10 kPa), then
    mu = 0.5 at sigma_v = sigma_h = 20 kPa (BC1, isotropic), walls fixed, at rest (static equilibrium)."""
    x, r = _jittered(_cylinder_centres(9.5e-3, 10), np.random.default_rng(2))
    bottom, top, rings = _chamber("BC1", 9.5e-3, 0.0, 10 * SPACING, 1, 1e4, 1e4, max_speed=0.3,
                                  approach_speed=0.3, friction=0.0)
    walls = (bottom, top, *rings)
    sim = _sim(Particles(x=x, radius=r, density=RHO), walls, mu=0.0)
    servos = [w.controller for w in walls]
    _dense(sim, walls, servos, [2e4] * 3)
    return sim, bottom, top, rings[0]


def test_chamber_fields_integrate_to_the_wall_forces(chamber):
    # One cell = the whole chamber (radius R, height H between the plates): sigma_zz V = F_top H and
    # (sigma_rr + sigma_tt) V = R N_ring (the ring's total normal force) within 0.5 %; the stricter version:
    # a layer of cells under the top plate, 3 and 4 grain diameters thick, 3 radial cells:
    # sum_r sigma_zz(r) A_r = F_top within 3 % (only the layer's lower cut through the grains blurs it:
    # measured 1.0 %, 0.5 %). Porosity of the one cell = 1 - sum V_grain / V; coordination = the engine's
    # contacts per particle (exact).
    sim, bottom, top, ring = chamber
    z0, z1, rad = float(bottom.point[2]), float(top.point[2]), ring.radius
    f = axisymmetric_fields(sim, [0.0, rad], [z0, z1])
    vol = math.pi * rad**2 * (z1 - z0)
    assert f["cell_volume"][0, 0] == pytest.approx(vol, rel=1e-12)
    f_top = top.reading.force[2]
    assert f["sigma_zz"][0, 0] * vol == pytest.approx(f_top * (z1 - z0), rel=5e-3)
    assert -bottom.reading.force[2] == pytest.approx(f_top, rel=5e-3)
    assert (f["sigma_rr"][0, 0] + f["sigma_tt"][0, 0]) * vol == pytest.approx(rad * ring.reading.normal_force,
                                                                              rel=5e-3)
    rr = sim.ordered("radius")
    assert f["porosity"][0, 0] == pytest.approx(1 - (4 / 3 * math.pi * rr**3).sum() / vol, abs=2e-4)
    assert f["coordination"][0, 0] == pytest.approx(sim.contacts_per_particle(), rel=1e-12)
    assert f["particles"][0, 0] == len(rr)
    r_edges = np.linspace(0.0, rad, 4)
    area = math.pi * np.diff(r_edges**2)
    for layers in (3, 4):
        layer = axisymmetric_fields(sim, r_edges, [z1 - layers * 2e-3, z1])
        total = float((layer["sigma_zz"][:, 0] * area).sum())
        print(f"\nlayer of {layers} diameters under the top plate: sum sigma_zz A = {total:.4f} N, "
              f"F_top = {f_top:.4f} N")
        assert total == pytest.approx(f_top, rel=0.03)


def test_chamber_isotropic_and_symmetric(chamber):
    # BC1 with sigma_v = sigma_h = 20 kPa at rest: over the whole chamber sigma_rr, sigma_tt, sigma_zz all
    # lie within 12 % of 20 kPa (measured 18.5 / 21.1 / 20.0 kPa: in a chamber 7 grains across, the grains
    # along the wall carry some hoop stress, sigma_tt > sigma_rr; their sum is fixed by the ring, see the
    # test above); in each of 2 x 2 cells sigma_rz = sigma_zr within 0.1 % of the cell's mean stress
    # (measured 2e-6: rotational equilibrium of every grain; frictional contacts give a moving grain a
    # torque, and a skew moment, until it rests).
    sim, bottom, top, ring = chamber
    z0, z1, rad = float(bottom.point[2]), float(top.point[2]), ring.radius
    f = axisymmetric_fields(sim, [0.0, rad], [z0, z1])
    comps = np.array([f["sigma_rr"][0, 0], f["sigma_tt"][0, 0], f["sigma_zz"][0, 0]])
    print(f"\nchamber sigma_rr, sigma_tt, sigma_zz = {comps.round(0)} Pa")
    np.testing.assert_allclose(comps, 2e4, rtol=0.12)
    g = axisymmetric_fields(sim, np.linspace(0, rad, 3), np.linspace(z0, z1, 3))
    assert np.all(np.abs(g["sigma_rz"] - g["sigma_zr"]) < 1e-3 * g["sigma_mean"])
    # 4 cells: their particles and volume-weighted stress add up to the one cell's
    assert g["particles"].sum() == f["particles"][0, 0]
    assert (g["sigma_zz"] * g["cell_volume"]).sum() == pytest.approx(f["sigma_zz"][0, 0] * f["cell_volume"][0, 0],
                                                                     rel=1e-9)


# ======================================================================================================
# the grid itself: frames, volumes, porosity (no simulation)
# ======================================================================================================
def test_cylindrical_frame_of_known_tensors():
    # 400 points scattered in one annular cell (r 2-5 mm, z 0-3 mm, 90 deg sector), each carrying the moment
    # -(V/N) sigma_i of a chosen local stress: (1) radial sigma0 e_r (x) e_r -> sigma_rr = sigma0, sigma_tt =
    # sigma_zz = 0; (2) tau e_r (x) e_z (not symmetric) -> sigma_rz = tau, sigma_zr = 0 (index order: face
    # normal first); (3) isotropic p I -> sigma_rr = sigma_tt = sigma_zz = p. Exact to 1e-12.
    rng = np.random.default_rng(3)
    n, sector = 400, math.radians(90.0)
    rho = np.sqrt(rng.uniform(2e-3**2, 5e-3**2, n))
    th = rng.uniform(0, math.pi / 2, n)
    x = np.stack([1e-3 + rho * np.cos(th), -2e-3 + rho * np.sin(th), rng.uniform(0, 3e-3, n)], 1)
    er = np.stack([np.cos(th), np.sin(th), np.zeros(n)], 1)
    ez = np.tile([0.0, 0.0, 1.0], (n, 1))
    vol = cell_volumes([2e-3, 5e-3], [0, 3e-3], sector)[0, 0]
    assert vol == pytest.approx(math.pi * (25e-6 - 4e-6) * 3e-3 / 4, rel=1e-12)
    for local, expect in ((np.einsum("ni,nj->nij", er, er) * 3e4, dict(sigma_rr=3e4, sigma_tt=0, sigma_zz=0)),
                          (np.einsum("ni,nj->nij", er, ez) * 1e4, dict(sigma_rz=1e4, sigma_zr=0, sigma_rr=0)),
                          (np.tile(np.eye(3) * 2e4, (n, 1, 1)), dict(sigma_rr=2e4, sigma_tt=2e4, sigma_zz=2e4))):
        f = fields_from_particles(x, np.full(n, 1e-4), -local * vol / n, [2e-3, 5e-3], [0, 3e-3],
                                  axis_point=(1e-3, -2e-3, 7.0), sector=sector)
        for name, value in expect.items():
            assert f[name][0, 0] == pytest.approx(value, abs=1e-12 * 3e4), name


def test_sphere_cell_volumes_cap_and_cylinder_cut():
    # A sphere (a = 1 mm) cut by the plane z = zc + h: the cell above holds the cap pi (a-h)^2 (2a+h)/3, to
    # 1e-9 (h = 0.3 mm: 0.4307 mm^3). The same sphere centred at r = 5 mm cut by the edge circle r = 5.4 mm:
    # the part inside matches a 2e6-point Monte Carlo estimate within 4 standard errors (~0.1 %), and all
    # cells together hold 4/3 pi a^3 to 1e-9.
    a, h = 1e-3, 0.3e-3
    out = np.zeros((1, 2))
    sphere_cell_volumes(np.array([5e-3]), np.array([1e-3]), np.array([a]), np.array([0.0, 0.02]),
                        np.array([-0.01, 1e-3 + h, 0.01]), _GL_X, _GL_W, out)
    cap = math.pi * (a - h) ** 2 * (2 * a + h) / 3
    assert out[0, 1] == pytest.approx(cap, rel=1e-9)
    assert out.sum() == pytest.approx(4 / 3 * math.pi * a**3, rel=1e-9)
    out = np.zeros((3, 1))
    sphere_cell_volumes(np.array([5e-3]), np.array([0.0]), np.array([a]), np.array([0.0, 4.5e-3, 5.4e-3, 0.02]),
                        np.array([-0.01, 0.01]), _GL_X, _GL_W, out)
    rng = np.random.default_rng(0)
    m = 2_000_000
    p = rng.uniform(-a, a, (m, 3))
    p = p[(p**2).sum(1) <= a * a]
    rr = np.hypot(5e-3 + p[:, 0], p[:, 1])
    frac = ((rr >= 4.5e-3) & (rr < 5.4e-3)).mean()
    se = math.sqrt(frac * (1 - frac) / len(p))
    vs = 4 / 3 * math.pi * a**3
    assert abs(out[1, 0] / vs - frac) < 4 * se
    assert out.sum() == pytest.approx(vs, rel=1e-9)


def test_porosity_of_a_simple_cubic_lattice():
    # Touching spheres (a = 0.5 mm) on a simple cubic lattice of spacing 1 mm about the axis, 8 layers:
    # porosity 1 - pi/6 = 0.4764 in cells from 3 to 9 lattice spacings wide whose z edges lie between the
    # layers, within 0.01 with the exact sphere-cell volumes; the grid over the whole lattice holds all the
    # solid, N 4/3 pi a^3, to 1e-9.
    s = 1e-3
    g = np.arange(-12, 13) * s
    xx, yy, zz = np.meshgrid(g, g, (np.arange(8) + 0.5) * s, indexing="ij")
    x = np.stack([xx.ravel(), yy.ravel(), zz.ravel()], 1)
    x = x[np.hypot(x[:, 0], x[:, 1]) < 11.5 * s]
    n = len(x)
    f = fields_from_particles(x, np.full(n, 0.5 * s), np.zeros((n, 3, 3)), [0, 3 * s, 6 * s, 9 * s],
                              [0, 4 * s, 8 * s])
    print(f"\nsimple cubic porosity by cell {f['porosity'].round(4).tolist()} (1 - pi/6 = {1 - math.pi / 6:.4f})")
    np.testing.assert_allclose(f["porosity"], 1 - math.pi / 6, atol=0.01)
    whole = fields_from_particles(x, np.full(n, 0.5 * s), np.zeros((n, 3, 3)), np.linspace(0, 13 * s, 7),
                                  [-s, 3.3 * s, 9 * s])
    solid = ((1 - whole["porosity"]) * whole["cell_volume"]).sum()
    assert solid == pytest.approx(n * 4 / 3 * math.pi * (0.5 * s) ** 3, rel=1e-9)
    # the centre count puts whole grains in the cell of their centre: the same total
    centre = fields_from_particles(x, np.full(n, 0.5 * s), np.zeros((n, 3, 3)), np.linspace(0, 13 * s, 7),
                                   [-s, 3.3 * s, 9 * s], porosity="centre")
    assert ((1 - centre["porosity"]) * centre["cell_volume"]).sum() == pytest.approx(solid, rel=1e-12)


def test_rotation_and_coordination_fields():
    # Means per cell of given per-particle values: two cells, particles with rotation 0.1 / 0.3 rad and
    # 4 / 6 contacts (+1 wall contact each in the outer cell).
    x = np.array([[1e-3, 0, 1e-3], [0, 1.5e-3, 1e-3], [4e-3, 0, 1e-3], [0, -4.5e-3, 1e-3]])
    f = fields_from_particles(x, np.full(4, 1e-4), np.zeros((4, 3, 3)), [0, 3e-3, 6e-3], [0, 2e-3],
                              contacts=[4, 4, 6, 6], wall_contacts=[0, 0, 1, 1], rotation=[0.1, 0.1, 0.3, 0.3])
    np.testing.assert_allclose(f["rotation"][:, 0], [0.1, 0.3])
    np.testing.assert_allclose(f["coordination"][:, 0], [4, 6])
    np.testing.assert_allclose(f["coordination_walls"][:, 0], [4, 7])
    np.testing.assert_array_equal(f["particles"][:, 0], [2, 2])


def test_bad_grid_input_names_the_field():
    x = np.zeros((1, 3))
    with pytest.raises(ValueError, match="r_edges"):
        fields_from_particles(x, [1e-3], np.zeros((1, 3, 3)), [0.0], [0, 1])
    with pytest.raises(ValueError, match="z_edges"):
        fields_from_particles(x, [1e-3], np.zeros((1, 3, 3)), [0, 1], [1, 0])
    with pytest.raises(ValueError, match=r"r_edges\[0\]"):
        fields_from_particles(x, [1e-3], np.zeros((1, 3, 3)), [-1, 1], [0, 1])
    with pytest.raises(ValueError, match="sector"):
        cell_volumes([0, 1], [0, 1], sector=math.radians(400.0))
    with pytest.raises(ValueError, match="porosity"):
        fields_from_particles(x, [1e-3], np.zeros((1, 3, 3)), [0, 1], [0, 1], porosity="mc")
    with pytest.raises(ValueError, match="rotation"):
        fields_from_particles(x, [1e-3], np.zeros((1, 3, 3)), [0, 1], [0, 1], rotation=[0.0, 1.0])


# ======================================================================================================
# MPI: the same numbers on 1 and 2 ranks
# ======================================================================================================
def _mpi_case(out_path):
    """~450 grains in a BC1 chamber with mu = 0.5 compressed by servos for 800 steps (moving, not at rest),
    then the 3 x 3 fields and every grain's moment, written by rank 0 to ``out_path`` (.npz)."""
    from domain import make_domain
    x, r = _jittered(_cylinder_centres(9.5e-3, 10), np.random.default_rng(4))
    bottom, top, rings = _chamber("BC1", 9.5e-3, 0.0, 10 * SPACING, 2, 2e4, 2e4, max_speed=0.3,
                                  approach_speed=0.3, friction=0.0)
    sim = _sim(Particles(x=x, radius=r, density=RHO), (bottom, top, *rings), domain=make_domain(None, verbose=False))
    sim.run(800)
    f = axisymmetric_fields(sim, np.linspace(0, 8e-3, 4), np.linspace(0, 0.02, 4),
                            rotation=None if sim.domain.rank else np.zeros(len(r)))
    g = gather_particles(sim)
    checksum = sim.checksum()
    owned = sim.domain.allgather(sim.state.n_local)
    if sim.domain.rank == 0:
        np.savez(out_path, checksum=checksum, moments=g["moments"], gid=g["gid"], owned=owned, **f)


def _mpiexec():
    local = Path(sys.executable).parent / "mpiexec"
    return str(local) if local.exists() else shutil.which("mpiexec")


@pytest.mark.mpi
@pytest.mark.skipif(_mpiexec() is None, reason="needs mpiexec")
def test_one_and_two_ranks_give_identical_fields(tmp_path):
    # The moving chamber of _mpi_case on 1 rank (here) and on 2 ranks (mpiexec): the same state checksum,
    # every grain's stress moment and every field bit for bit (fixed-point sums in each grain's own quantum,
    # the grid built on rank 0 from arrays ordered by global id).
    serial = tmp_path / "serial.npz"
    _mpi_case(serial)
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    par = tmp_path / "par.npz"
    proc = subprocess.run([_mpiexec(), "--oversubscribe", "-n", "2", sys.executable, __file__, str(par)],
                          capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    a, b = np.load(serial), np.load(par)
    assert len(b["owned"]) == 2 and b["owned"].min() > 100      # both ranks own grains
    assert str(a["checksum"]) == str(b["checksum"])
    assert set(a.files) == set(b.files)
    assert np.abs(a["moments"]).max() > 0
    for key in set(a.files) - {"owned"}:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


if __name__ == "__main__":
    from domain import run_guarded
    run_guarded(_mpi_case, sys.argv[1])
