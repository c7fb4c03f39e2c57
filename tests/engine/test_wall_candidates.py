"""The particle-wall candidate list: no touching pair is ever off it, and it changes no bit of a run."""
from __future__ import annotations

import math

import numpy as np

from cone import Penetrometer
from vcc import ContactModel, CylinderWall, LinearSpring, Particles, PlaneWall, RunSettings, Simulation
from vcc.engine.forces import wall_candidates, wall_geometry, wall_motion
from vcc.engine.walls.penetrometer import penetrometer_walls

R = 0.5e-3          # grain radius [m]
SKIN = 0.2 * R      # [m]


def _walls(apex_height=5e-3, speed=0.2):
    """A floor, two lateral rings, a penetrometer (tip, sleeve, shaft) down the axis: every kernel branch."""
    pen = Penetrometer(diameter=4e-3, sleeve_length=3e-3, shaft_length=0.02)
    model = ContactModel(LinearSpring(kn=1e3, ks=1e3), friction=0.5)
    return ([PlaneWall(name="floor", point=(0, 0, 0), normal=(0, 0, 1)),
             CylinderWall(name="ring0", radius=8e-3, span=(-1.0, 4e-3)),
             CylinderWall(name="ring1", radius=8e-3, span=(4e-3, 1.0))]
            + penetrometer_walls(pen, (0.0, 0.0, apex_height), (0.0, 0.0, -speed), model, model, model, axis=(0, 0, 1)))


def _table(walls):
    return np.array([w.pack() for w in walls])


def test_no_pair_that_can_touch_is_off_the_list():
    """Build the list, move every grain by up to one skin and every wall by up to half a skin (the bounds
    Simulation keeps between builds), and check every touching pair against the list, brute force."""
    rng = np.random.default_rng(7)
    n = 12_000
    rho = 9e-3 * np.sqrt(rng.random(n))
    phi = 2 * math.pi * rng.random(n)
    x = np.stack([rho * np.cos(phi), rho * np.sin(phi), 12e-3 * rng.random(n) - 1e-3], axis=1)
    radius = R * (0.8 + 0.4 * rng.random(n))
    walls = _walls()
    table = _table(walls)
    cand_i = np.empty(n * len(walls), np.int32)
    cand_w = np.empty(n * len(walls), np.int32)
    count = wall_candidates(n, x, radius, table, 1.5 * SKIN, cand_i, cand_w)
    listed = set(zip(cand_i[:count].tolist(), cand_w[:count].tolist()))
    assert 0 < count < 0.1 * n * len(walls)          # the list is short: what makes it worth having
    touching_ever = 0
    for trial in range(4):
        step = rng.normal(size=(n, 3))
        step *= (SKIN * rng.random(n) / np.linalg.norm(step, axis=1))[:, None]
        moved = table.copy()
        shift = rng.normal(size=(len(walls), 3))
        shift *= (0.25 * SKIN / np.linalg.norm(shift, axis=1))[:, None]
        moved[:, 1:4] += shift
        moved[1:3, 7] += 0.25 * SKIN * rng.choice((-1.0, 1.0), size=2)   # the rings' radii
        assert wall_motion(moved, table) <= 0.5 * SKIN + 1e-15
        y = x + step
        for i in range(n):
            for wi in range(len(walls)):
                if wall_geometry(moved, wi, y, i, radius[i])[0] > 0.0:
                    touching_ever += 1
                    assert (i, wi) in listed, f"grain {i} touches wall {walls[wi].name} but is not a candidate"
    assert touching_ever > 100      # the trial does bring grains into contact with the walls


def test_wall_motion_bounds_and_refuses_turns():
    walls = _walls()
    t0 = _table(walls)
    t1 = t0.copy()
    t1[1, 1:4] += (3e-6, 4e-6, 0.0)         # a ring translated by 5 um
    t1[2, 7] += 2e-6                        # a ring 2 um wider
    assert math.isclose(wall_motion(t1, t0), 5e-6, rel_tol=1e-12)
    t1[0, 7] = 1.0                          # a plane's opening is not a motion (the candidates ignore it)
    assert math.isclose(wall_motion(t1, t0), 5e-6, rel_tol=1e-12)
    t1[0, 4:7] = (0.0, 0.6, 0.8)            # a turned plane: the list must be rebuilt
    assert wall_motion(t1, t0) == math.inf


def _column(reach):
    """Grains poured in a two-ring cylinder under gravity while a cone comes down the axis and ring0 shrinks."""
    rng = np.random.default_rng(3)
    g = np.stack(np.meshgrid(np.arange(-7, 8), np.arange(-7, 8), np.arange(0, 9), indexing="ij"), -1).reshape(-1, 3)
    x = (g * 1.08e-3 + np.array([0.0, 0.0, 0.6e-3])).astype(float)
    x = x[np.hypot(x[:, 0], x[:, 1]) < 7.2e-3]
    x += 0.02e-3 * (rng.random(x.shape) - 0.5)
    p = Particles(x=x, radius=R * (1.0 - 0.04 * rng.random(len(x))), density=2500.0, mu_r=0.1)
    model = ContactModel(LinearSpring(kn=2e3, ks=1e3), friction=0.5)
    walls = _walls(apex_height=10.2e-3, speed=0.8)   # the tip reaches the top layer after ~1 mm
    walls[1].normal_speed = -0.02            # [m/s] the lower ring closes in
    sim = Simulation(p, model, RunSettings(dt=2e-6, gravity=(0, 0, -9.81 * 200), rotation="free",
                                           local_damping=0.3), walls=walls, wall_contact=model, verbose=False,
                     failure_path=None)
    sim.wall_reach = reach
    sim._wall_table0 = None
    sim.most_contacts = {w.name: 0 for w in walls}

    def record(s):
        for w in s.walls:
            s.most_contacts[w.name] = max(s.most_contacts[w.name], w.reading.contacts)

    sim.run(2000, record, every=10)
    return sim


def test_candidate_list_changes_no_bit():
    """The same run with the list and with every grain x every wall as candidates (the kernel before it)."""
    listed, every = _column(1.5), _column(math.inf)
    assert listed.checksum() == every.checksum()
    contacts = listed.most_contacts
    assert contacts["floor"] > 50 and contacts["ring0"] + contacts["ring1"] > 20 and contacts["cone_tip"] > 0, contacts
    assert listed.wall_list_builds > 3                       # the moving cone and ring rebuilt it on the way
    assert listed.n_wall_candidates < 0.5 * every.n_wall_candidates
