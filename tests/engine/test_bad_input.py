"""Bad input is refused before any work starts, and a run that blows up says where, when and who.

Every ValueError must name the offending field and the offending value.
"""
from __future__ import annotations

import math

import h5py
import numpy as np
import pytest

import vcc
from vcc import (ContactModel, HertzMindlin, LinearSpring, Particles, PlaneWall, RunSettings,
                 Simulation, ViscousDamping)

R = 1.0e-3
RHO = 2500.0


def _names(excinfo, *parts):
    msg = str(excinfo.value)
    for part in parts:
        assert part in msg, f"{part!r} not in message {msg!r}"
    return msg


def _two(x2=3e-3, **kw):
    return Particles(x=[[0.0, 0.0, 0.0], [x2, 0.0, 0.0]], radius=R, density=RHO, **kw)


def _linear():
    return ContactModel(LinearSpring(kn=1e3, ks=1e3))


# --- particles -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [0.0, -1e-3, math.inf, math.nan])
def test_radius_must_be_positive(bad):
    with pytest.raises(ValueError) as e:
        Particles(x=np.zeros((2, 3)), radius=[R, bad], density=RHO)
    _names(e, "radius[1]", repr(float(bad)) if math.isfinite(bad) else str(bad))


@pytest.mark.parametrize("bad", [0.0, -2500.0])
def test_density_must_be_positive(bad):
    with pytest.raises(ValueError) as e:
        Particles(x=np.zeros((1, 3)), radius=R, density=bad)
    _names(e, "density", repr(bad))


@pytest.mark.parametrize("bad", [0.0, -0.5, 1.2])
def test_psi_must_lie_in_unit_interval(bad):
    with pytest.raises(ValueError) as e:
        Particles(x=np.zeros((1, 3)), radius=R, density=RHO, psi=bad)
    _names(e, "psi", repr(bad), "(0, 1]")


def test_negative_rolling_friction():
    with pytest.raises(ValueError) as e:
        Particles(x=np.zeros((1, 3)), radius=R, density=RHO, mu_r=-0.1)
    _names(e, "mu_r", "-0.1")


def test_nan_position_rejected():
    with pytest.raises(ValueError) as e:
        Particles(x=[[0.0, 0.0, 0.0], [1.0, np.nan, 0.0]], radius=R, density=RHO)
    _names(e, "Particles.x[1]", "nan")


def test_duplicate_gid_rejected():
    with pytest.raises(ValueError) as e:
        _two(gid=[7, 7])
    _names(e, "gid", "7")


# --- contact laws ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("field, kw", [("kn", dict(kn=0.0, ks=1e3)), ("kn", dict(kn=-1e3, ks=1e3)),
                                       ("ks", dict(kn=1e3, ks=0.0))])
def test_linear_stiffness_must_be_positive(field, kw):
    with pytest.raises(ValueError) as e:
        LinearSpring(**kw)
    _names(e, f"LinearSpring.{field}", repr(kw[field]))


def test_linear_deformability_modulus_must_be_positive():
    with pytest.raises(ValueError) as e:
        LinearSpring(E_mod=-1e8, k_ratio=2.0)
    _names(e, "E_mod", "-100000000.0")


@pytest.mark.parametrize("field, kw, value", [("E", dict(E=0.0, nu=0.3), "0.0"), ("nu", dict(E=1e7, nu=0.5), "0.5")])
def test_hertz_parameters(field, kw, value):
    with pytest.raises(ValueError) as e:
        HertzMindlin(**kw)
    _names(e, f"HertzMindlin.{field}", value)


def test_friction_must_be_non_negative():
    with pytest.raises(ValueError) as e:
        ContactModel(LinearSpring(kn=1e3, ks=1e3), friction=-0.1)
    _names(e, "friction", "-0.1")


def test_negative_damping_ratio():
    with pytest.raises(ValueError) as e:
        ViscousDamping(normal_ratio=-0.2)
    _names(e, "normal_ratio", "-0.2")


# --- run settings ----------------------------------------------------------------------------------------
def test_unknown_rotation_mode():
    with pytest.raises(ValueError) as e:
        RunSettings(dt=1e-6, rotation="spinning")
    _names(e, "rotation", "'spinning'")


@pytest.mark.parametrize("bad", [1.0, -0.1])
def test_local_damping_range(bad):
    with pytest.raises(ValueError) as e:
        RunSettings(dt=1e-6, local_damping=bad)
    _names(e, "local_damping", repr(bad))


@pytest.mark.parametrize("bad", [0.0, -1e-6, math.nan])
def test_dt_must_be_positive(bad):
    with pytest.raises(ValueError) as e:
        RunSettings(dt=bad)
    _names(e, "dt", repr(bad))


def test_resisted_rotation_needs_rolling_model():
    with pytest.raises(ValueError) as e:
        Simulation(_two(), _linear(), RunSettings(dt=1e-6, rotation="resisted"), verbose=False, failure_path=None)
    _names(e, "rotation", "'resisted'")


def test_dt_above_critical():
    # critical step of this pair: min(sqrt(m/kn), sqrt(I/(ks R^2))) = 6.47e-5 s; ask for twice it
    m = 4.0 / 3.0 * math.pi * R**3 * RHO
    dt_crit = min(math.sqrt(m / 1e3), math.sqrt(0.4 * m / 1e3))
    dt = 2.0 * dt_crit
    with pytest.raises(ValueError) as e:
        Simulation(_two(), _linear(), RunSettings(dt=dt), verbose=False, failure_path=None)
    _names(e, "dt", f"{dt:.4g}", "critical")
    sim = Simulation(_two(), _linear(), RunSettings(dt=0.2 * dt_crit), verbose=False, failure_path=None)
    assert sim.dt_critical == pytest.approx(dt_crit, rel=1e-12)


def test_initial_overlap_above_limit():
    # overlap 0.1 R between two grains, limit 0.05
    with pytest.raises(ValueError) as e:
        Simulation(_two(x2=2 * R - 0.1 * R), _linear(), RunSettings(dt=1e-6, max_initial_overlap=0.05),
                   verbose=False, failure_path=None)
    _names(e, "max_initial_overlap", "0.05", "0.1")
    # the same overlap is fine under a looser limit
    Simulation(_two(x2=2 * R - 0.1 * R), _linear(), RunSettings(dt=1e-6, max_initial_overlap=0.2),
               verbose=False, failure_path=None)


# --- a run that blows up ---------------------------------------------------------------------------------
def test_runaway_raises_simulation_error_and_writes_state(tmp_path):
    # Grain gid 42 falls under g = 100 m/s^2 with v_limit = 0.5 m/s and dt = 1e-5 s: its speed after the
    # first half-kick of step k+1 is g dt (k + 1/2), above the limit from k = 500 on. The error names the
    # step and the global id, and the last state is in an HDF5 file with particles/x.
    path = tmp_path / "fail.h5"
    p = Particles(x=[[0.0, 0.0, 0.0], [5 * R, 0.0, 0.0]], radius=R, density=RHO, gid=[42, 7], v=[[0, 0, 0]] * 2)
    sim = Simulation(p, _linear(), RunSettings(dt=1e-5, gravity=(0.0, 0.0, -100.0), v_limit=0.5), verbose=False,
                     failure_path=str(path))
    with pytest.raises(vcc.SimulationError) as e:
        sim.run(2000)
    err = e.value
    msg = str(err)
    assert err.step in (500, 501), msg
    assert f"step {err.step}" in msg
    assert sorted(err.gids) == [7, 42]       # both grains fall alike
    assert "42" in msg and "7" in msg
    assert path.exists() and str(path) in msg and err.path == str(path)
    with h5py.File(path, "r") as f:
        assert "particles/x" in f
        x = f["particles/x"][()]
        assert x.shape == (2, 3) and np.all(np.isfinite(x))
        assert sorted(f["particles/gid"][()].tolist()) == [7, 42]


def test_single_runaway_particle_is_named(tmp_path):
    # Only grain gid 9 is thrown faster than the runaway speed (default v_limit = 0.5 R / dt = 50 m/s):
    # the very first step fails and names gid 9 alone.
    path = tmp_path / "fail.h5"
    p = Particles(x=[[0.0, 0.0, 0.0], [5 * R, 0.0, 0.0]], radius=R, density=RHO, gid=[3, 9],
                  v=[[0.0, 0.0, 0.0], [0.0, 80.0, 0.0]])
    sim = Simulation(p, _linear(), RunSettings(dt=1e-5), verbose=False, failure_path=str(path))
    assert sim.v_limit == pytest.approx(0.5 * R / 1e-5)
    with pytest.raises(vcc.SimulationError) as e:
        sim.step()
    assert e.value.gids == [9]
    assert "9" in str(e.value) and f"step {e.value.step}" in str(e.value)
    with h5py.File(path, "r") as f:
        assert f["particles/x"].shape == (2, 3)


def test_force_runaway_names_the_particle(tmp_path):
    # Grain gid 11 is shot through the floor at 1e4 m/s (below its v_limit = 1e5 m/s, so only the contact
    # force check can catch it): after two steps it is 200 R deep, its wall force 2e2 N is beyond the
    # fixed-point range (2^11 x the 5 %-overlap force 0.05 N). The error must name the step and gid 11
    # (not its untouched neighbour gid 5), and the last state is written.
    path = tmp_path / "fail.h5"
    p = Particles(x=[[0.0, 0.0, R], [5 * R, 0.0, R]], radius=R, density=RHO, gid=[5, 11],
                  v=[[0.0, 0.0, 0.0], [0.0, 0.0, -1e4]])
    sim = Simulation(p, _linear(), RunSettings(dt=1e-5, v_limit=1e5), walls=(PlaneWall(),), verbose=False,
                     failure_path=str(path))
    with pytest.raises(vcc.SimulationError) as e:
        sim.run(10)
    msg = str(e.value)
    assert e.value.step in (1, 2) and f"step {e.value.step}" in msg
    assert path.exists()
    with h5py.File(path, "r") as f:
        assert "particles/x" in f
    assert e.value.gids == [11], msg
