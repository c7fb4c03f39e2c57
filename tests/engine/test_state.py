"""The one per-particle field schema (vcc.engine.state) and the walls registry (vcc.engine.walls): the state,
the domain, the checkpoint and the snapshots all follow them. A tiny simulation, no ../shared data."""
from __future__ import annotations

import dataclasses

import h5py
import numpy as np
import pytest

from vcc import ContactModel, LinearSpring, Particles, RunSettings, Simulation
from vcc.engine.state import GHOST, MIGRATE, RESTART, SCHEMA, SNAPSHOT, ParticleState, fields_with
from vcc.engine.walls import WALL_KINDS, ConeTipWall, CylinderWall, PlaneWall, ShaftWall
from vcc.io.checkpoint import read_checkpoint, write_checkpoint


def test_state_arrays_follow_the_schema():
    s = ParticleState(10, n_walls=2)
    for f in SCHEMA:
        a = getattr(s, f.name)
        assert a.dtype == np.dtype(f.dtype) and a.shape[1:] == f.trailing(2), f.name
    s.n_local = 3
    s.gid[:3] = [7, 8, 9]
    s.wall_ht[:3, 1, 0] = [1.0, 2.0, 3.0]
    s.reserve(100)                          # growing keeps the rows
    assert s.capacity >= 100 and s.gid[:3].tolist() == [7, 8, 9] and s.wall_ht[2, 1, 0] == 3.0
    s.add_walls(3)                          # a new wall: its history starts at zero, the old one is kept
    assert s.wall_ht.shape[1:] == (3, 3) and s.wall_ht[2, 1, 0] == 3.0 and not s.wall_ht[:, 2].any()
    s.permute_local(np.array([2, 0]))
    assert s.n_local == 2 and s.gid[:2].tolist() == [9, 7] and s.wall_ht[:2, 1, 0].tolist() == [3.0, 1.0]
    # the domain reads what to copy and move from the state
    assert ParticleState.ghost_fields == fields_with(GHOST)
    assert set(ParticleState.migrate_fields) == set(fields_with(MIGRATE))
    # what a restart needs travels with a migrating particle (only the last forces are restored, not moved)
    assert set(fields_with(RESTART)) - set(fields_with(MIGRATE)) == {"f_int", "t_int"}
    assert set(fields_with(SNAPSHOT)) <= set(fields_with(RESTART))


def _tiny_sim():
    rng = np.random.default_rng(3)
    x = np.array([[i * 2.2e-3, j * 2.2e-3, 1.0e-3 + k * 2.2e-3] for i in range(3) for j in range(3)
                  for k in range(2)]) + rng.uniform(-1e-4, 1e-4, (18, 3)) * [1, 1, 0]
    walls = [PlaneWall(name="bottom", point=(0, 0, 0), normal=(0, 0, 1), hole_radius=1e-3),
             CylinderWall(name="ring", point=(2.2e-3, 2.2e-3, 0), radius=4.5e-3, span=(-1.0, 0.02)),
             ConeTipWall(name="tip", point=(2.2e-3, 2.2e-3, 0.01), axis=(0, 0, 1), half_angle=0.4, radius=1e-3),
             ShaftWall(name="shaft", point=(2.2e-3, 2.2e-3, 0.01), radius=1e-3, span=(0.0024, 0.05))]
    model = ContactModel(LinearSpring(kn=1e4, ks=5e3), friction=0.5)
    sim = Simulation(Particles(x=x, radius=1e-3, density=2500.0, v=rng.uniform(-0.01, 0.01, (18, 3)) * [1, 1, 0], mu_r=0.1,
                               psi=0.9, zone=1), model,
                     RunSettings(dt=2e-6, gravity=(0, 0, -9.81), local_damping=0.7), walls=walls, verbose=False, failure_path=None)
    sim.run(1000)
    return sim


def test_checkpoint_holds_the_restart_fields_and_every_wall_kind(tmp_path):
    # The checkpoint's particle datasets are exactly the schema's restart fields, with their units and
    # dtypes; every registered wall kind is saved from its GEOMETRY and rebuilt by the registry with the
    # same packed row (what the kernel sees) and the same record.
    sim = _tiny_sim()
    path = write_checkpoint(sim, str(tmp_path / "ck.h5"))
    with h5py.File(path) as f:
        assert set(f["particles"]) == set(fields_with(RESTART))
        for fld in SCHEMA:
            if RESTART in fld.roles:
                d = f["particles"][fld.name]
                assert d.attrs["unit"] == fld.unit and d.dtype == np.dtype(fld.dtype)
                assert d.shape == (len(sim.state.gid[:sim.state.n_local]),) + fld.trailing(len(sim.walls))
    ck = read_checkpoint(path)
    assert set(WALL_KINDS) == {"PlaneWall", "CylinderWall", "ConeTipWall", "ShaftWall"}
    rebuilt = ck.make_walls()
    for old, new in zip(sim.walls, rebuilt):
        assert type(new) is type(old) and new.name == old.name
        np.testing.assert_array_equal(new.pack(), old.pack())
        a, b = old.record(), new.record()
        assert set(a) == set(b)
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"{old.name}.{k}")
    assert np.abs(ck.particles["wall_ht"]).max() > 0          # the grains rest on the plate: history saved


def test_a_wall_kind_outside_the_registry_is_refused(tmp_path):
    @dataclasses.dataclass
    class Sphere(PlaneWall):       # a kind the checkpoint does not know (not registered)
        pass

    sim = _tiny_sim()
    sim.walls[0].__class__ = Sphere
    with pytest.raises(OSError, match="cannot save a wall of class Sphere"):
        write_checkpoint(sim, str(tmp_path / "ck.h5"))
