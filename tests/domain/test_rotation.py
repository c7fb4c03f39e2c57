"""Rotational periodicity (domain.rotation): a wedge of 2 pi / n about the z axis is the full cylinder.

The oracle (tests/helpers/wedge_oracle.py) throws grains into a wedge, with gravity, random velocities and
spins, and runs it rotationally periodic; the full cylinder holds the n turned copies of the same grains.
Quarter and half turns are exact in floating point and the force sums are in fixed point, so the wedge's
grain i, turned k times on re-entering, must be bit for bit copy k of the full run -- through re-entries,
contacts across the faces, grains touching their own images near the axis, restarts and any rank count.
"""
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from harness import HELPERS, mpiexec

from domain.rotation import (check_order, in_wedge, order_of_sector, turn_xy, turned_positions, wedge_distance,
                             wrap_wedge)

ORACLE = HELPERS / "wedge_oracle.py"


def _run(tmp_path, name, *args, ranks=1, timeout=600):
    out = tmp_path / f"{name}.npz"
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    cmd = [sys.executable, str(ORACLE), "--out", str(out), *args]
    if ranks > 1:
        cmd = [mpiexec(), "--oversubscribe", "-n", str(ranks)] + cmd
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return dict(np.load(out))


def _same(a, b):
    for k in ("x", "v", "w"):
        assert np.array_equal(a[k], b[k]), k


@pytest.fixture(scope="module")
def wedge4(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("wedge4"), "wedge4", "--order", "4")


@pytest.mark.parametrize("order, grains", [(4, 35), (2, 60)])
def test_wedge_is_the_full_cylinder_bit_for_bit(order, grains, wedge4, tmp_path):
    args = ("--order", str(order), "--grains", str(grains))
    wedge = wedge4 if order == 4 else _run(tmp_path, "wedge", *args)
    full = _run(tmp_path, "full", *args, "--full")
    n = len(wedge["gid"])
    assert (wedge["turns"] != 0).sum() >= 3, "grains must re-enter the wedge through its faces"
    assert wedge["rebuilds"] > 100
    rho = np.hypot(wedge["x"][:, 0], wedge["x"][:, 1])
    assert wedge["ghosts"] > 10 and rho.min() < 1.5 * 0.0015 * math.sqrt(2.0)   # near the axis, near images
    copy = (wedge["gid"] - 1) + wedge["turns"] * n        # full ordered by id: copy k of grain i is i + k n
    assert np.array_equal(full["gid"][copy], wedge["gid"] + wedge["turns"] * n)
    _same(wedge, {k: full[k][copy] for k in ("x", "v", "w")})
    # and the grains moved (radially: a grain's angle is not comparable across a re-entry) by grain sizes
    assert wedge["moved"] > 2 * 0.0015


def test_wedge_restart_is_bit_for_bit(wedge4, tmp_path):
    _same(wedge4, _run(tmp_path, "restarted", "--order", "4", "--restart-at", "7000"))


@pytest.mark.mpi
@pytest.mark.parametrize("ranks", [2, 4])
def test_wedge_on_ranks_is_bit_for_bit(wedge4, ranks, tmp_path):
    par = _run(tmp_path, f"ranks{ranks}", "--order", "4", ranks=ranks)
    _same(wedge4, par)
    assert np.array_equal(par["turns"], wedge4["turns"])


def test_turns_are_exact_and_wrap_into_the_wedge():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(500, 3))
    for order in (2, 4):
        for k in range(order):
            back = turned_positions(turned_positions(x, k, order), order - k, order)
            assert np.array_equal(back, x)
        a = x.copy()
        steps = np.zeros(len(a), np.int64)
        wrap_wedge(a, len(a), order, steps)
        assert all(in_wedge(p[0], p[1], order) for p in a)
        assert np.array_equal(np.hypot(a[:, 0], a[:, 1]), np.hypot(x[:, 0], x[:, 1]))
        assert np.array_equal(a[:, 2], x[:, 2])
        # each point is its original turned by its steps
        for i in range(0, len(a), 37):
            assert np.array_equal(turned_positions(x[i:i + 1], steps[i], order)[0], a[i])
    assert turn_xy(1.0, 2.0, 1) == (-2.0, 1.0)
    # distance from the quarter wedge: to a face, or to the axis behind both
    assert wedge_distance(-0.3, 2.0, 4) == pytest.approx(0.3)
    assert wedge_distance(-3.0, -4.0, 4) == pytest.approx(5.0)
    assert wedge_distance(1.0, -0.5, 2) == pytest.approx(0.5)


def test_bad_orders_are_refused():
    assert order_of_sector(math.pi / 2) == 4 and order_of_sector(2 * math.pi) == 1
    with pytest.raises(ValueError, match=r"rotational order = 3 is not allowed: one of \(1, 2, 4\)"):
        check_order(3)
    with pytest.raises(ValueError, match="sector = 1.0 rad is not allowed"):
        order_of_sector(1.0)
    from domain import Box
    from vcc.engine.particles import Particles
    from vcc.engine.simulation import RunSettings, Simulation
    from vcc.tools.bench import bench_model
    parts = Particles(x=np.array([[0.01, 0.01, 0.01]]), radius=np.array([1e-3]), density=2650.0)
    with pytest.raises(ValueError, match="rotational_order = 4 is not allowed with a periodic box"):
        Simulation(parts, bench_model(), RunSettings(dt=1e-7, rotation="resisted"),
                   box=Box((0, 0, 0), (0.02,) * 3, (True, True, True)), rotational_order=4, verbose=False)
    big = Particles(x=np.array([[0.01, 0.01, 0.01]]), radius=np.array([1e-3]), density=2650.0,
                    gid=np.array([2**29]))
    with pytest.raises(ValueError, match=r"global ids must stay below 2\^29"):
        Simulation(big, bench_model(), RunSettings(dt=1e-7, rotation="resisted"), rotational_order=4,
                   verbose=False)
