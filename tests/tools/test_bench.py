"""Tests of vcc.tools.bench (the standard benchmark) and vcc.tools.lammps (the LAMMPS side of the comparison)."""

import shutil
from pathlib import Path

import numpy as np
import pytest

from vcc.tools import bench
from vcc.tools import lammps

from harness import HAVE_LMP, N_SIDE, PACK20K, SPACING, lattice_packing  # noqa: F401


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return lattice_packing(tmp_path_factory.mktemp("pack") / "lattice.npz")


# ----------------------------------------------------------------------------------------------- replicate
@pytest.mark.parametrize("n_target, k", [(1, 1), (1728, 1), (1729, 2), (8 * 1728, 2), (8 * 1728 + 1, 3)])
def test_replicate_multiplies_by_k_cubed(tiny, n_target, k):
    x, r, rho, lo, hi = bench.load_packing(tiny)
    assert bench.replication_factor(len(r), n_target) == k
    xs, rs, rhos, lo2, hi2 = bench.replicate(x, r, rho, lo, hi, n_target)
    assert len(xs) == len(rs) == len(rhos) == k**3 * len(r)
    np.testing.assert_allclose(hi2 - lo2, k * (hi - lo))
    assert np.all(xs >= lo2) and np.all(xs <= hi2)
    # every copy is a shifted original: same radii in the same order, no duplicate positions
    np.testing.assert_array_equal(rs.reshape(k**3, -1), np.tile(r, (k**3, 1)))
    assert len(np.unique(np.round(xs / 1e-6).astype(np.int64), axis=0)) == len(xs)


def test_load_packing_missing_file_names_path(tmp_path):
    p = tmp_path / "nope.npz"
    with pytest.raises(FileNotFoundError, match="nope.npz"):
        bench.load_packing(str(p))


def test_load_packing_missing_arrays(tmp_path):
    p = tmp_path / "bad.npz"
    np.savez(p, x=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="radius"):
        bench.load_packing(str(p))


# ----------------------------------------------------------------------------------------------- run_bench
@pytest.mark.timeout(300)
def test_run_bench_lattice(tiny):
    bench.warm_compile()
    out = bench.run_bench(tiny, steps=30, warmup=5)
    for key in ("particle_steps_per_s", "contacts_per_particle", "rebuilds", "bytes_per_particle",
                "phase_seconds", "state_checksum", "particles", "steps", "ranks", "seconds"):
        assert key in out, key
    assert out["particles"] == N_SIDE**3 and out["steps"] == 30 and out["ranks"] == 1
    assert out["particle_steps_per_s"] > 0 and out["seconds"] > 0
    assert out["contacts_per_particle"] == pytest.approx(6.0)
    assert out["rebuilds"] == 0                                   # 30 steps at mm/s: no rebuild
    assert 0 < out["bytes_per_particle"] < 1e6
    assert set(out["phase_seconds"]) >= {"integrate", "halo", "neighbor", "pairs", "walls"}
    assert len(out["state_checksum"]) == 16
    again = bench.run_bench(tiny, steps=30, warmup=5)
    assert again["state_checksum"] == out["state_checksum"]      # deterministic


# ----------------------------------------------------------------------------------------------- LAMMPS
LAMMPS_TEXT = """LAMMPS (29 Sep 2021 - Update 2)
Step Atoms KinEng Press v_phinow c_zavg
       0    20000 3.6e-07    518170.05         0.62       5.8937
Loop time of 0.2 on 2 procs for 50 steps with 20000 atoms
BENCH_BEGIN model=granular scen=static rep=1 nsteps=100
Step Atoms KinEng Press v_phinow c_zavg
      50    20000 8.09e-05    511554.51         0.62       5.8821
     150    20000 1.65e-05    512512.74         0.62       5.8816
Loop time of 0.4 on 2 procs for 100 steps with 20000 atoms
BENCH_END
"""


def test_parse_output_takes_the_timed_loop():
    out = lammps.parse_output(LAMMPS_TEXT)
    assert out["seconds"] == 0.4 and out["steps"] == 100 and out["ranks"] == 2 and out["particles"] == 20000
    assert out["particle_steps_per_s"] == pytest.approx(20000 * 100 / 0.4)
    assert out["contacts_per_particle"] == pytest.approx(5.8816)
    assert out["version"].startswith("29 Sep 2021")


def test_parse_output_without_bench_marker():
    with pytest.raises(lammps.LammpsError, match="BENCH_BEGIN"):
        lammps.parse_output("LAMMPS (x)\nLoop time of 1 on 1 procs for 1 steps with 1 atoms\n")


def test_missing_lmp_is_a_clear_error(tiny):
    with pytest.raises(lammps.LammpsError, match="not found"):
        lammps.run_lammps_bench(tiny, 10, lmp="no-such-lmp-binary")


def test_write_data(tiny, tmp_path):
    path = tmp_path / "lattice.data"
    assert lammps.write_data(tiny, str(path)) == N_SIDE**3
    text = path.read_text()
    assert f"{N_SIDE**3} atoms" in text and "Atoms # sphere" in text and "xlo xhi" in text
    rows = [line.split() for line in text.split("Atoms # sphere")[1].strip().splitlines()]
    assert len(rows) == N_SIDE**3 and all(len(row) == 7 for row in rows)


@pytest.mark.skipif(not HAVE_LMP, reason="LAMMPS (lmp) not installed")
@pytest.mark.timeout(300)
def test_lammps_pack20k_rate():
    out = lammps.run_lammps_bench(str(PACK20K), 50, warmup=10)
    assert out["particle_steps_per_s"] > 0
    assert out["particles"] == 20000 and out["steps"] == 50 and out["ranks"] == 1
    assert 5.0 < out["contacts_per_particle"] < 7.0


@pytest.mark.skipif(not HAVE_LMP, reason="LAMMPS (lmp) not installed")
@pytest.mark.timeout(300)
def test_lammps_on_written_data_sees_the_same_contacts(tiny):
    out = lammps.run_lammps_bench(tiny, 20, warmup=5)
    assert out["particles"] == N_SIDE**3
    assert out["contacts_per_particle"] == pytest.approx(6.0)
