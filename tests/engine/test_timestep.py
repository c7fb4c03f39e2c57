"""vcc.engine.timestep: the one critical time step, against the single-contact oscillator written out here."""
import math

import numpy as np
import pytest

from vcc.engine.contact import ContactModel, LinearSpring
from vcc.engine.timestep import critical_time_step, stable_time_step


def test_the_stiffest_contact_on_the_lightest_grain_governs():
    r = np.array([2e-3, 1e-3, 3e-3])            # the smallest is the second
    rho, scale = 2500.0, 10.0
    m = 4.0 / 3.0 * math.pi * 1e-3**3 * rho * scale
    i = 0.4 * m * 1e-3**2
    grain = ContactModel(LinearSpring(kn=1e5, ks=5e4), 0.5)
    cone = ContactModel(LinearSpring(kn=3e6, ks=3e6), 0.5)
    ts = stable_time_step(0.2, {"grain contact": grain, "grain-cone contact": cone}, r, rho, scale)
    # the cone: sqrt(m/kn) = 1.67e-5 s, rotation sqrt(I/(ks r^2)) = sqrt(0.4 m / ks) smaller by sqrt(0.4)
    expect = min(math.sqrt(m / 3e6), math.sqrt(i / (3e6 * 1e-3**2)))
    assert ts.critical == pytest.approx(expect, rel=1e-12) and ts.governed_by == "grain-cone contact"
    assert ts.dt == pytest.approx(0.2 * expect, rel=1e-15)
    assert ts.per_contact["grain contact"] == pytest.approx(min(math.sqrt(m / 1e5), math.sqrt(i / (5e4 * 1e-6))))
    # grains that do not rotate: only the normal spring
    fixed = stable_time_step(0.2, {"cone": cone}, r, rho, scale, rotates=False)
    assert fixed.critical == pytest.approx(math.sqrt(m / 3e6), rel=1e-12)
    # a 4x stiffer spring halves the step (a factor-2 error in the formula would show)
    stiff = ContactModel(LinearSpring(kn=12e6, ks=12e6), 0.5)
    assert critical_time_step({"s": stiff}, m, 1e-3, 3e-3, i, rho)[0] == pytest.approx(0.5 * expect, rel=1e-12)
    with pytest.raises(ValueError, match="dt_safety"):
        stable_time_step(1.5, {"g": grain}, r, rho)


def test_adding_a_wall_stiffer_than_the_step_allows_is_refused_naming_it():
    from vcc.engine.particles import Particles
    from vcc.engine.simulation import RunSettings, Simulation
    from vcc.engine.walls import PlaneWall

    grain = ContactModel(LinearSpring(kn=1e4, ks=5e3), 0.5)
    x = np.array([[0.0, 0.0, 0.01], [0.005, 0.0, 0.01]])
    r = np.full(2, 1e-3)
    crit = stable_time_step(1.0, {"g": grain}, r, 2500.0).critical
    sim = Simulation(Particles(x=x, radius=r, density=2500.0), grain, RunSettings(dt=0.5 * crit), verbose=False,
                     failure_path=None)
    assert sim.critical_time_step() == pytest.approx(crit, rel=1e-12)
    # 100x stiffer: critical step / 10, below the running dt
    wall = PlaneWall(name="stiff_floor", point=(0, 0, 0), normal=(0, 0, 1),
                     contact=ContactModel(LinearSpring(kn=1e6, ks=5e5), 0.5))
    assert sim.critical_time_step([wall]) == pytest.approx(0.1 * crit, rel=1e-12)
    with pytest.raises(ValueError, match="stiff_floor"):
        sim.add_walls([wall])
