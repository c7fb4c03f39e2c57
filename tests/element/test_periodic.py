"""The periodic cell of the triaxial test (vcc.engine.cell, vcc.element.periodic) against analytic answers.

Units SI. (a) a simple cubic lattice of equal spheres (radius R, spacing a = 2R, just touching) with linear normal
springs k_n strained homogeneously by the cell: each contact along x overlaps by a eps_x and carries k_n a eps_x;
one x-contact per sphere, branch a (1 - eps_x), cell volume N a^3 (1 - eps_x)(1 - eps_y)(1 - eps_z), so

    sigma_xx = N k_n a eps_x a (1 - eps_x) / (N a^3 (1 - eps_x)(1 - eps_y)(1 - eps_z)) = k_n eps_x / (a (1 - eps_y)(1 - eps_z))

(k_n eps / (2R) at small strain), likewise sigma_yy; an axis not strained carries nothing. (b) the stress servo
holds sigma3 within 1 % of p0 while a sample is sheared. (c) 1 rank = 2 ranks bit for bit. (d) images: a grain
leaving one face re-enters the other with the velocity of the image, and a contact across a face evolves as
the same contact inside the cell.
"""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from domain import Box
from tests.helpers.harness import REPO, mpi_cmd
from vcc.analysis.fields import contact_sums
from vcc.element.job import TriaxialJobError, job_from_dict
from vcc.element.periodic import cell_stress
from vcc.element.spec import TriaxialSpec
from vcc.element.triaxial import prepare, run_triaxial
from vcc.engine.contact import ContactModel, LinearSpring, ViscousDamping
from vcc.engine.particles import Particles
from vcc.engine.simulation import RunSettings, Simulation
from vcc.engine.walls import PlaneWall
from vcc.io.checkpoint import write_checkpoint

R = 0.5e-3
A = 2.0 * R


def _lattice_sim(n=6, kn=1e5):
    g = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3) * A + 0.5 * A
    model = ContactModel(LinearSpring(kn=kn, ks=0.5 * kn), friction=0.0)
    return Simulation(Particles(x=g, radius=np.full(len(g), R), density=2500.0), model,
                      RunSettings(dt=2e-6, skin=0.2 * R), box=Box((0.0,) * 3, (n * A,) * 3, (True,) * 3),
                      verbose=False, failure_path=None)


def test_homogeneous_strain_of_an_elastic_lattice_gives_the_analytic_stress():
    kn = 1e5
    sim = _lattice_sim(kn=kn)
    l0 = sim.box.length.copy()
    rate = np.array([-10.0, -5.0, 0.0])                  # compress x twice as fast as y, hold z [1/s]
    sim.set_strain_rate(rate)
    sim.run(100)
    # the lengths follow dL/dt = D L step by step
    assert np.allclose(sim.box.length, l0 * np.exp(rate * sim.dt * 100), rtol=1e-10)
    sim.set_strain_rate(np.zeros(3))                     # stop: the grains come to rest with the cell
    sim.run(20)
    eps = 1.0 - sim.box.length / l0
    assert eps[0] == pytest.approx(2e-3, rel=2e-3) and eps[1] == pytest.approx(1e-3, rel=2e-3)
    sig = cell_stress(sim)
    expect_x = kn * eps[0] / (A * (1.0 - eps[1]) * (1.0 - eps[2]))      # 2.0e5 Pa
    expect_y = kn * eps[1] / (A * (1.0 - eps[0]) * (1.0 - eps[2]))      # 1.0e5 Pa
    assert sig[0, 0] == pytest.approx(expect_x, rel=1e-4)
    assert sig[1, 1] == pytest.approx(expect_y, rel=1e-4)
    assert abs(sig[2, 2]) < 1e-6 * expect_x
    off = sig - np.diag(np.diag(sig))
    assert np.abs(off).max() < 1e-6 * expect_x
    # the affine deformation left every grain at rest on its lattice site: no fluctuation
    assert np.abs(sim.state.v[: sim.state.n_local]).max() < 1e-3 * R * 10.0
    # the Love-Weber moments of the fields module give the same tensor (tension positive there)
    s_fields = -contact_sums(sim).moments.sum(axis=0) / sim.cell_volume
    assert np.allclose(s_fields, cell_stress(sim, kinetic=False), rtol=1e-12, atol=1e-9)


def test_a_grain_leaving_a_face_reenters_the_other_with_the_image_velocity():
    box = Box((0.0,) * 3, (8 * A,) * 3, (True,) * 3)
    x = np.array([[8 * A - 0.3 * R, 4 * A, 4 * A]])     # just inside the +x face
    sim = Simulation(Particles(x=x, radius=np.array([R]), density=2500.0, v=np.array([[0.5, 0.0, 0.0]])),
                     ContactModel(LinearSpring(kn=1e5, ks=5e4), friction=0.0), RunSettings(dt=2e-6, skin=0.2 * R),
                     box=box, verbose=False, failure_path=None)
    rate = np.array([-40.0, 10.0, 0.0])
    c = np.array(box.lo) + 0.5 * box.length
    sim.set_strain_rate(rate)
    s = sim.state
    fluct0 = s.v[0] - rate * (s.x[0] - c)
    assert fluct0 == pytest.approx([0.5, 0.0, 0.0], abs=1e-15)      # the rate change left the fluctuation alone
    jump = None
    for _ in range(400):
        x_before = s.x[0].copy()
        v_before = s.v[0].copy()
        sim.step()
        if s.x[0, 0] < x_before[0] - 0.5 * sim.box.length[0]:
            jump = (x_before, v_before, s.x[0].copy(), s.v[0].copy(), sim.box.length[0])
    assert jump is not None, "the grain never crossed the +x face"
    x_b, v_b, x_a, v_a, lx = jump
    # re-entered at -x with the image's velocity: shifted by -D_x L (a plain wrap would keep v_b; D_x L = -0.16 m/s)
    assert v_a[0] - v_b[0] == pytest.approx(-rate[0] * lx, rel=1e-6)   # (+ one step of the flow's acceleration)
    assert abs(rate[0] * lx) > 0.1 and v_a[2] == v_b[2]
    # the fluctuation is the same on both sides of the face, and the position is the continuous one less L
    assert v_a - rate * (x_a - c) == pytest.approx(v_b - rate * (x_a + np.array([lx, 0, 0]) - c), abs=1e-6)
    assert x_a[0] + lx == pytest.approx(x_b[0] + sim.dt * v_b[0], abs=1e-9)
    assert 0.0 <= x_a[0] < 0.5 * lx


def test_a_contact_across_a_face_evolves_as_the_same_contact_inside_the_cell():
    """Two pairs with the same separation d along x, one in the middle, one across the x faces; a dashpot makes
    the force depend on the relative velocity D d (the image's velocity offset): both must carry one force."""
    n = 10
    box = Box((0.0,) * 3, (n * A,) * 3, (True,) * 3)
    d = 2.0 * R * (1.0 - 1e-3)
    x = np.array([[4 * A, 3 * A, 3 * A], [4 * A + d, 3 * A, 3 * A],            # inside
                  [0.3 * d, 7 * A, 7 * A], [n * A - 0.7 * d, 7 * A, 7 * A]])   # across the x faces
    model = ContactModel(LinearSpring(kn=1e5, ks=5e4), friction=0.5,
                         damping=ViscousDamping(normal_rate=5.0, shear_rate=2.0))
    # heavy grains (1e6 x sand): the contacts load at the imposed rate without pushing the grains apart
    sim = Simulation(Particles(x=x, radius=np.full(4, R), density=2.5e9), model, RunSettings(dt=1e-6, skin=0.2 * R),
                     box=box, verbose=False, failure_path=None)
    sim.set_strain_rate((-200.0, 50.0, 0.0))
    sim.run(30)
    f = sim.forces()
    order = np.argsort(sim.state.gid[: sim.state.n_local])
    f = f[order]
    # the overlap grew by |D_x| d t = 200 x 1e-3 x 3e-5 = 6e-6 m on 1e-6 m: k_n 7e-6 m = 0.7 N, plus the dashpot
    # pushing on the closing speed D_x d = 0.2 m/s (an image at v + 0 would open at D_x (L - d) = 1.8 m/s)
    assert -2.0 < f[0, 0] < -0.7
    assert f[0] == pytest.approx(f[3], rel=2e-3, abs=1e-9)   # grain 0 ~ grain 3 (measured 5e-4 apart: the first step)
    assert f[1] == pytest.approx(f[2], rel=2e-3, abs=1e-9)
    # the stress moments' re-evaluation sees the same dashpots (the image offset added there too): it is half a
    # kick of velocity later, measured 5e-5 (inside) and 2e-4 (across) apart; without the offset the across
    # pair's dashpot would pull at 1.8 m/s instead of pushing at 0.2 m/s, a force off by more than 100 %
    cs = contact_sums(sim)
    assert np.allclose(cs.force[order], f, rtol=1e-3, atol=1e-5)


def test_stress_control_holds_sigma3_within_one_percent_while_shearing():
    spec = TriaxialSpec(n_particles=200, inertial_number=1e-3, axial_strain_max=0.01, n_records=10, hold_steps=500,
                        boundary="periodic")
    prep = prepare(spec)
    assert all(abs(v / spec.confining_stress - 1.0) <= spec.stress_tolerance for v in prep.stresses.values())
    r = run_triaxial(spec, prepared=prep)
    assert r.lateral_stress_error < 0.01                  # every step after the first record, both lateral axes
    assert np.all(np.abs(r.sigma3 / spec.confining_stress - 1.0) < 0.01)
    assert r.axial_strain[-1] == pytest.approx(0.01, rel=0.02)
    assert r.stress_ratio[-1] > 0.5                      # the sample carries a deviator (frictional grains)
    assert 0.3 < r.initial_porosity < 0.45


def test_one_rank_equals_two_ranks_bit_for_bit():
    script = REPO / "tests" / "helpers" / "periodic_cell.py"
    out = {}
    for ranks in (1, 2):
        res = subprocess.run(mpi_cmd(ranks, sys.executable, script, 1500), capture_output=True, text=True,
                             timeout=300, cwd=REPO)
        assert res.returncode == 0, res.stderr[-3000:]
        out[ranks] = json.loads([ln for ln in res.stdout.splitlines() if ln.startswith("{")][-1])
    assert out[1]["rebuilds"] >= 3                      # grains crossed the faces, the list was rebuilt
    for key in ("sigma", "digest", "length", "rate", "rebuilds"):
        assert out[1][key] == out[2][key], key
    sig = np.array(out[1]["sigma"]).reshape(3, 3)
    assert sig[0, 0] == pytest.approx(1e5, rel=0.1) and sig[1, 1] == pytest.approx(1e5, rel=0.1)


@pytest.mark.slow
def test_the_whole_periodic_triaxial_test_is_the_same_on_one_and_two_ranks():
    """Preparation (radius expansion, isotropic servo), hold and shearing with records and unwrapped positions."""
    script = REPO / "tests" / "helpers" / "periodic_cell.py"
    out = {}
    for ranks in (1, 2):
        res = subprocess.run(mpi_cmd(ranks, sys.executable, script, "triaxial", 120), capture_output=True, text=True,
                             timeout=600, cwd=REPO)
        assert res.returncode == 0, res.stderr[-3000:]
        out[ranks] = json.loads([ln for ln in res.stdout.splitlines() if ln.startswith("{")][-1])
    assert out[1]["digest"] == out[2]["digest"] and out[1]["q_over_p"] == out[2]["q_over_p"]
    assert out[1]["q_over_p"][-1] > 0.3


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match=r"TriaxialSpec\.boundary = 'cylinder' is not allowed"):
        TriaxialSpec(boundary="cylinder")
    with pytest.raises(TriaxialJobError, match="sample.boundary"):
        job_from_dict({"sample": {"boundary": "cylinder"}})
    assert job_from_dict({"sample": {"boundary": "periodic"}}).spec.boundary == "periodic"
    sim = _lattice_sim()
    with pytest.raises(ValueError, match="three finite numbers"):
        sim.set_strain_rate((1.0, np.nan, 0.0))
    sim.set_strain_rate((-1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="cannot be checkpointed yet"):
        write_checkpoint(sim, "never_written.h5")
    g = np.array([[1e-3, 1e-3, 1e-3]])
    m = ContactModel(LinearSpring(kn=1e5, ks=5e4), friction=0.0)
    part = Simulation(Particles(x=g, radius=np.array([R]), density=2500.0), m, RunSettings(dt=2e-6),
                      box=Box((0.0,) * 3, (8e-3,) * 3, (True, True, False)), verbose=False, failure_path=None)
    with pytest.raises(ValueError, match="not periodic on that axis"):
        part.set_strain_rate((0.0, 0.0, -1.0))
    walled = Simulation(Particles(x=g, radius=np.array([R]), density=2500.0), m, RunSettings(dt=2e-6),
                        walls=(PlaneWall(point=(0, 0, 0), normal=(0, 0, 1)),),
                        box=Box((0.0,) * 3, (8e-3,) * 3, (True, True, True)), verbose=False, failure_path=None)
    with pytest.raises(ValueError, match="not allowed with walls"):
        walled.set_strain_rate((-1.0, 0.0, 0.0))
