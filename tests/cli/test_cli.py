"""Tests of the ``vcc`` command line (run in subprocesses, as a user would)."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vcc.cli import main as cli

from harness import HAVE_LMP, N_SIDE, REPO, lattice_packing  # noqa: E402

ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", PYTHONPATH=str(REPO))
REQUIRED = ("particle_steps_per_s", "contacts_per_particle", "rebuilds", "bytes_per_particle", "phase_seconds",
            "state_checksum", "particles", "steps", "ranks")


def vcc(*args, cwd=None, timeout=300, launcher=()):
    return subprocess.run([*launcher, sys.executable, "-m", "vcc.cli.main", *map(str, args)], cwd=cwd, env=ENV,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return lattice_packing(tmp_path_factory.mktemp("pack") / "lattice.npz")


def one_json(stdout):
    out = json.loads(stdout)          # exactly one JSON object and nothing else
    assert isinstance(out, dict)
    return out


@pytest.mark.timeout(300)
def test_bench_json(tiny):
    p = vcc("bench", "--packing", tiny, "--steps", 50, "--warmup", 10)
    assert p.returncode == 0, p.stderr
    out = one_json(p.stdout)
    for key in REQUIRED:
        assert key in out, key
    assert out["particles"] == N_SIDE**3 and out["steps"] == 50 and out["ranks"] == 1
    assert out["particle_steps_per_s"] > 1e4
    assert out["contacts_per_particle"] == pytest.approx(6.0)
    assert out["rebuilds"] == 0
    assert 0 < out["bytes_per_particle"] < 1e6
    assert "lammps_particle_steps_per_s" not in out


@pytest.mark.timeout(300)
def test_bench_particles_replicates(tiny):
    p = vcc("bench", "--packing", tiny, "--steps", 5, "--warmup", 2, "--particles", 3000)
    assert p.returncode == 0, p.stderr
    out = one_json(p.stdout)
    assert out["particles"] == 8 * N_SIDE**3
    assert out["contacts_per_particle"] == pytest.approx(6.0)
    assert out["bytes_per_particle"] > 0


@pytest.mark.skipif(not HAVE_LMP, reason="LAMMPS (lmp) not installed")
@pytest.mark.timeout(300)
def test_bench_with_lammps(tiny):
    p = vcc("bench", "--packing", tiny, "--steps", 20, "--warmup", 5, "--lammps")
    assert p.returncode == 0, p.stderr
    out = one_json(p.stdout)
    assert out["lammps_particle_steps_per_s"] > 0
    assert out["ratio_vs_lammps"] == pytest.approx(out["particle_steps_per_s"] / out["lammps_particle_steps_per_s"])
    assert out["lammps"]["contacts_per_particle"] == pytest.approx(out["contacts_per_particle"])


def test_bench_missing_packing_names_the_path(tmp_path):
    missing = tmp_path / "no_such_packing.npz"
    p = vcc("bench", "--packing", missing, "--steps", 5)
    assert p.returncode == 2
    assert str(missing) in p.stderr and "--packing" in p.stderr
    assert p.stdout == ""


@pytest.mark.parametrize("args, flag", [(["bench", "--steps", "0"], "--steps"),
                                        (["bench", "--steps", "many"], "--steps"),
                                        (["bench", "--warmup", "-1"], "--warmup"),
                                        (["bench", "--particles", "0"], "--particles"),
                                        (["bench", "--bogus"], "--bogus"),
                                        (["run", "--particles", "x"], "--particles")])
def test_bad_arguments_name_the_flag(args, flag, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(args)
    assert exc.value.code == 2
    assert flag in capsys.readouterr().err


def test_unknown_job(capsys):
    assert cli.main(["run", "no-such-job"]) == 2
    assert "no-such-job" in capsys.readouterr().err


def test_default_packing_is_next_to_the_repo():
    assert cli.DEFAULT_PACKING == REPO.parent / "shared" / "bench" / "pack20k.npz"


def test_robertson_is_delegated(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["robertson", "--help"])
    assert exc.value.code == 0
    assert "robertson" in capsys.readouterr().out


@pytest.mark.timeout(300)
def test_run_demo_small(tmp_path):
    p = vcc("run", "demo", "--particles", 300, "--out", tmp_path / "out", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "[pour" in p.stdout and "[settle]" in p.stdout and "ETA" in p.stdout
    assert "floor force" in p.stdout and "coordination number" in p.stdout and "run time" in p.stdout
    ratio = float(p.stdout.split("ratio ")[1].split()[0])
    assert ratio == pytest.approx(1.0, abs=0.05)
    assert (tmp_path / "out" / "demo.png").stat().st_size > 1000
    import h5py
    with h5py.File(tmp_path / "out" / "demo_state.h5") as f:
        assert f["particles/x"].shape == (300, 3)
        assert np.all(f["particles/x"][:, 2] > 0)


def _mpiexec():
    exe = shutil.which("mpiexec")
    if exe is None:
        return None
    version = subprocess.run([exe, "--version"], capture_output=True, text=True, env=ENV).stdout
    return [exe, "-n", "2"] + (["--oversubscribe"] if "Open MPI" in version or "OpenRTE" in version else [])


@pytest.mark.mpi
@pytest.mark.skipif(_mpiexec() is None, reason="mpiexec not found")
@pytest.mark.timeout(300)
def test_bench_under_mpi_prints_once_and_matches_serial(tiny):
    serial = one_json(vcc("bench", "--packing", tiny, "--steps", 20, "--warmup", 5).stdout)
    p = vcc("bench", "--packing", tiny, "--steps", 20, "--warmup", 5, launcher=_mpiexec())
    assert p.returncode == 0, p.stderr
    out = one_json(p.stdout)
    assert out["particles"] == N_SIDE**3
    try:
        from domain import make_domain  # noqa: F401
    except ImportError:
        pytest.skip("domain.make_domain not available: no parallel domain to compare")
    assert out["ranks"] == 2
    assert out["state_checksum"] == serial["state_checksum"]


# ----------------------------------------------------------------------------- messages, not tracebacks (issue #17 item 15)
def test_a_folder_given_as_the_job_is_named(tmp_path, capsys):
    assert cli.main(["check", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert str(tmp_path) in err and "is a folder" in err


@pytest.mark.parametrize("command", ["check", "run"])
def test_a_non_utf8_job_file_is_named(tmp_path, capsys, command):
    job = tmp_path / "latin1.toml"
    job.write_bytes((REPO / "jobs" / "small_chamber.toml").read_text(encoding="utf-8")
                    .replace("Small chamber", "Small chamber at 20 \xb0C").encode("latin-1"))
    assert cli.main([command, str(job), "--out" if command == "run" else "--ranks", str(tmp_path / "o")
                     if command == "run" else "1"]) == 2
    err = capsys.readouterr().err
    assert str(job) in err and "UTF-8" in err


def test_a_non_utf8_triaxial_job_is_named(tmp_path, capsys):
    job = tmp_path / "latin1.toml"
    job.write_bytes('name = "t"\ndescription = "20 \xb0C"\n'.encode("latin-1"))
    assert cli.main(["triaxial", str(job), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(job) in err and "UTF-8" in err


@pytest.mark.parametrize("command", [["run"], ["consolidate"], ["triaxial", "jobs/triaxial_ticino.toml"],
                                     ["robertson", "vcc/data/ticino_chamber_reference.csv"]])
def test_an_impossible_out_is_a_message_before_any_work(tmp_path, capsys, command):
    afile = tmp_path / "afile"
    afile.write_text("x")
    for out in (afile, afile / "sub"):
        assert cli.main([*command, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert str(afile) in err and "not a folder" in err, err
