"""Checkpoint and restart: a restart continues bit for bit like the uninterrupted run, on any rank count;
a signal writes a checkpoint; damaged or foreign files are refused.

The run is the sheared slab of tests/helpers/mpi_oracle.py (periodic ghosts, migration, wall and rolling history).
Anything MPI runs through mpiexec (the one beside this Python) in a subprocess with a timeout.
"""
import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from harness import ENV, HELPERS, PACK20K as PACKING, mpiexec  # noqa: E402

JOB = HELPERS / "checkpoint_job.py"
NEEDS_SHARED = [PACKING]
STEPS = 3000
HALF = 1500



# ------------------------------------------------------------------------------------------ helpers
def setup_parts():
    from mpi_oracle import build
    return build(PACKING)


def sim_kwargs(box):
    from domain import SerialDomain
    from vcc.tools.bench import bench_model
    return dict(box=box, domain=SerialDomain(box), verbose=False, wall_contact=bench_model(), failure_path=None)


def fresh():
    import vcc
    from vcc.tools.bench import bench_model
    parts, walls, box, settings = setup_parts()
    return vcc.Simulation(parts, bench_model(), settings, walls=walls, **sim_kwargs(box))


def resume(path, **overrides):
    from vcc.tools.bench import bench_model
    from vcc.io.checkpoint import restart
    parts, walls, box, settings = setup_parts()
    kw = dict(settings=settings, walls=walls, strict=True, **sim_kwargs(box))
    kw.update(overrides)
    return restart(path, bench_model(), **kw)


def summary(sim) -> dict:
    """Checksum, wall forces and positions, energies, counters -- as JSON would carry them."""
    from checkpoint_job import result_of
    out = json.loads(json.dumps(result_of(sim)))
    out.pop("ranks")
    return out


def job_cmd(ranks: int, *args):
    cmd = [sys.executable, str(JOB), *map(str, args)]
    if ranks > 1:
        cmd = [mpiexec(), "--oversubscribe", "-n", str(ranks)] + cmd
    return cmd


def job(ranks: int, *args, timeout: float = 300) -> subprocess.CompletedProcess:
    proc = subprocess.run(job_cmd(ranks, *args), capture_output=True, text=True, timeout=timeout, env=ENV)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


@pytest.fixture(scope="module")
def reference():
    """The uninterrupted run: 3000 steps on one rank."""
    sim = fresh()
    sim.run(STEPS)
    return summary(sim)


@pytest.fixture(scope="module")
def serial_checkpoints(tmp_path_factory):
    """Periodic checkpoints (every 500 steps) of a one-rank run stopped at step 1500."""
    from vcc.io.signals import CheckpointSchedule
    d = tmp_path_factory.mktemp("serial_ck")
    sim = fresh()
    schedule = CheckpointSchedule(500, str(d / "ck_{step}.h5"))
    sim.run(HALF, callback=schedule, every=1)
    return d, schedule.written, summary(sim)


# ------------------------------------------------------------------------------------------ (a) serial
def test_serial_restart_is_bit_for_bit(reference, serial_checkpoints):
    from vcc.io.checkpoint import read_checkpoint
    d, written, at_half = serial_checkpoints
    assert [Path(p).name for p in written] == ["ck_500.h5", "ck_1000.h5", "ck_1500.h5"]
    assert not list(d.glob("*.tmp"))
    ck = read_checkpoint(d / "ck_1500.h5")
    assert (ck.step, ck.rebuilds, len(ck), ck.ranks) == (HALF, at_half["rebuilds"], 4998, 1)
    assert len(ck.contacts["key"]) > 500           # real contact history is carried
    assert np.abs(ck.particles["wall_ht"]).max() > 0   # and wall history
    sim = resume(d / "ck_1500.h5")                 # a new Simulation from the file only
    assert sim.step_count == HALF and sim.time == at_half["time"] and sim.checksum() == at_half["checksum"]
    sim.run(STEPS - HALF)
    got = summary(sim)
    assert reference["rebuilds"] > at_half["rebuilds"] + 5, "the continuation must cross neighbour rebuilds"
    assert got["checksum"] == reference["checksum"]
    assert got["wall_forces"] == reference["wall_forces"]
    assert got == reference


def test_restart_from_the_file_alone(reference, serial_checkpoints):
    # settings, walls and box rebuilt from the checkpoint (no controller here), from an earlier checkpoint
    d, _, _ = serial_checkpoints
    sim = resume(d / "ck_1000.h5", settings=None, walls=None, box=None)
    assert [type(w).__name__ for w in sim.walls] == ["PlaneWall", "PlaneWall"]
    sim.run(STEPS - 1000)
    assert summary(sim) == reference


def test_restart_refuses_or_warns_on_a_different_model(serial_checkpoints):
    from vcc.tools.bench import bench_model
    from vcc.io.checkpoint import restart
    d, _, _ = serial_checkpoints
    parts, walls, box, settings = setup_parts()
    with pytest.raises(ValueError, match=r"ck_500.h5: differs from the checkpointed run \(contact model"):
        restart(d / "ck_500.h5", bench_model().with_friction(0.3), settings, walls=walls, strict=True,
                **sim_kwargs(box))
    with pytest.raises(ValueError, match=r"RunSettings.dt"):
        restart(d / "ck_500.h5", bench_model(), dataclasses.replace(settings, dt=2e-7), walls=walls, strict=True,
                **sim_kwargs(box))


# ------------------------------------------------------------------------------------------ (b) MPI
@pytest.mark.mpi
def test_checkpoint_of_two_ranks_restarts_on_one_and_three(reference, serial_checkpoints, tmp_path):
    from vcc.io.checkpoint import read_checkpoint
    d, _, _ = serial_checkpoints
    ck2 = tmp_path / "ck2.h5"
    job(2, "--steps", HALF, "--checkpoint", ck2, "--final-checkpoint")
    c2, c1 = read_checkpoint(ck2), read_checkpoint(d / "ck_1500.h5")
    assert c2.ranks == 2 and c2.step == HALF
    # one file whatever wrote it: the same data bit for bit as the one-rank checkpoint
    assert c2.attrs["sha256"] == c1.attrs["sha256"]
    sim = resume(ck2)                                   # 2 -> 1 rank
    sim.run(STEPS - HALF)
    assert summary(sim) == reference
    out = tmp_path / "r3.json"                          # 2 -> 3 ranks
    job(3, "--restart", ck2, "--steps", STEPS - HALF, "--out", out)
    got = json.loads(out.read_text())
    assert got.pop("ranks") == 3
    assert got["checksum"] == reference["checksum"]
    assert got == reference


@pytest.mark.mpi
def test_checkpoint_io_holds_a_share_and_a_chunk_on_two_and_four_ranks(reference, serial_checkpoints, tmp_path):
    # Issue #16: no rank holds all particles to write or read a checkpoint. With chunks of 256 rows (the
    # default is 2^16), a 2-rank write sends rank 0 at most 256 particle rows at once; a restart of it on 4
    # ranks holds at most its 1/4 share (4998 / 4 ~ 1250, plus what RCB adds) and one chunk from the file --
    # the former allgather writer held 4998 rows on rank 0, the former reader 4998 on every rank -- and
    # continues bit for bit; its final 4-rank write is chunked too and gives the one-rank run's data.
    from vcc.io.checkpoint import read_checkpoint
    d, _, _ = serial_checkpoints
    ck2, ck4 = tmp_path / "ck2.h5", tmp_path / "ck4.h5"
    o2, o4 = tmp_path / "w2.json", tmp_path / "r4.json"
    job(2, "--steps", HALF, "--checkpoint", ck2, "--final-checkpoint", "--chunk-rows", 256, "--out", o2)
    mem2 = json.loads(o2.read_text())["memory"]
    assert 0 < mem2[0]["write_peak_rows"] <= 256
    assert read_checkpoint(ck2).attrs["sha256"] == read_checkpoint(d / "ck_1500.h5").attrs["sha256"]
    job(4, "--restart", ck2, "--steps", STEPS - HALF, "--chunk-rows", 256, "--checkpoint", ck4,
        "--final-checkpoint", "--out", o4)
    got = json.loads(o4.read_text())
    mem4 = got.pop("memory")
    assert got.pop("ranks") == 4
    assert got == reference
    n = 4998
    assert sum(m["n_local"] for m in mem4) == n
    for m in mem4:
        assert 0 < m["read_peak_rows"] <= 1.5 * n / 4 + 256, mem4
    assert 0 < mem4[0]["write_peak_rows"] <= 256
    c4 = read_checkpoint(ck4)
    assert (c4.ranks, c4.step, len(c4)) == (4, STEPS, n)


def test_old_layout_and_a_file_without_rotation_restart(reference, serial_checkpoints, tmp_path):
    # The format is unchanged, but files written before the streaming writer hold every dataset contiguous
    # (built in memory at once), and the first version-1 files have no particles/rotation: both restart.
    import vcc.io.checkpoint as ckmod
    d, _, at_half = serial_checkpoints
    src = d / "ck_1500.h5"

    def relayout(dst, drop=()):
        with h5py.File(src, "r") as f, h5py.File(dst, "w") as g:
            for k, v in f.attrs.items():
                g.attrs[k] = v
            for group in ("particles", "contacts"):
                for name in f[group]:
                    key = f"{group}/{name}"
                    if key in drop:
                        continue
                    ds = g.create_dataset(key, data=f[key][()])        # contiguous, as the old writer's
                    ds.attrs["unit"] = f[key].attrs["unit"]
            f.copy("walls", g)
            if "stage" in f:
                f.copy("stage", g)
            if drop:
                # the reader digests an absent optional dataset as its zeros (as it did before chunking)
                data = {key: g[key][()] for group in ("particles", "contacts") for key in
                        [f"{group}/{name}" for name in g[group]]}
                data.update({key: np.zeros_like(f[key][()]) for key in drop})
                g.attrs["sha256"] = ckmod._digest(data)
                g.attrs["sha256_state"] = ckmod.state_digest(g)
        return dst

    old = relayout(tmp_path / "old.h5")
    assert h5py.File(old, "r")["contacts/ht"].chunks is None
    sim = resume(old)
    sim.run(STEPS - HALF)
    assert summary(sim) == reference
    bare = relayout(tmp_path / "bare.h5", drop=("particles/rotation",))
    ck = ckmod.read_checkpoint(bare, data=False)
    assert ck.particles is None and len(ck) == 4998
    full = ckmod.read_checkpoint(src).particles
    some = np.array([4000, 17, 2500])          # rows, in no particular order
    got = ck.rows(full["gid"][some], ("rotation", "x", "wall_ht"))
    assert got["rotation"].shape == full["rotation"][some].shape and not got["rotation"].any()
    np.testing.assert_array_equal(got["x"], full["x"][some])
    np.testing.assert_array_equal(got["wall_ht"], full["wall_ht"][some])
    with pytest.raises(ValueError, match="holds particles the checkpoint does not"):
        ck.rows(np.array([full["gid"].max() + 1]))
    assert resume(bare).step_count == HALF


# ------------------------------------------------------------------------------------------ (c) signals
def wait_for_pids(folder: Path, ranks: int, proc, timeout: float = 90.0) -> list:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        files = [folder / f"pid.{r}" for r in range(ranks)]
        if all(f.exists() for f in files):
            return [int(f.read_text()) for f in files]
        if proc.poll() is not None:
            raise AssertionError(f"job ended before stepping: {proc.communicate()[1][-3000:]}")
        time.sleep(0.05)
    proc.kill()
    raise AssertionError("job did not start stepping in time")


@pytest.mark.parametrize("ranks", [1, pytest.param(2, marks=pytest.mark.mpi)])
def test_sigterm_writes_a_checkpoint_that_continues_exactly(ranks, tmp_path):
    from vcc.io.checkpoint import read_checkpoint
    ck = tmp_path / "killed.h5"
    started = tmp_path / "started"
    proc = subprocess.Popen(job_cmd(ranks, "--steps", 100_000, "--checkpoint", ck, "--signal", "--check-every", 10,
                                    "--started", started),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        pids = wait_for_pids(started, ranks, proc)
        time.sleep(0.2)
        os.kill(pids[-1], signal.SIGTERM)     # under MPI: one rank only; all must agree and checkpoint
        _, err = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode != 0
    assert "SIGTERM at step" in err and f"checkpoint written to {ck}" in err, err[-3000:]
    assert err.count("checkpoint written to") == 1      # the message once, from rank 0
    c = read_checkpoint(ck)
    assert c.ranks == ranks and c.step % 10 == 0 and 0 < c.step < 100_000
    more = 300
    sim = resume(ck)
    sim.run(more)
    ref = fresh()
    ref.run(c.step + more)
    assert summary(sim) == summary(ref)


def test_signal_flag_and_schedule_in_process(tmp_path):
    from vcc.io.checkpoint import read_checkpoint
    from vcc.io.signals import CheckpointInterrupt, CheckpointSchedule, install_signal_checkpoint
    sim = fresh()
    before = signal.getsignal(signal.SIGINT)
    flag = install_signal_checkpoint(sim, str(tmp_path / "sig.h5"))
    try:
        schedule = CheckpointSchedule(0, str(tmp_path / "unused.h5"), check_every=5)
        sim.run(3, callback=schedule, every=1)
        os.kill(os.getpid(), signal.SIGINT)           # caught: a flag, no KeyboardInterrupt
        with pytest.raises(CheckpointInterrupt, match=r"SIGINT at step 5: checkpoint written to .*sig.h5") as exc:
            sim.run(100, callback=schedule, every=1)
        assert sim.step_count == 5 and exc.value.code != 0
        assert read_checkpoint(exc.value.path).step == 5
    finally:
        flag.restore()
    assert signal.getsignal(signal.SIGINT) is before


# ------------------------------------------------------------------------------------------ (d) refusals
@pytest.fixture()
def good(serial_checkpoints, tmp_path):
    d, _, _ = serial_checkpoints
    p = tmp_path / "good.h5"
    shutil.copy(d / "ck_500.h5", p)
    return p


def refused(path, pattern):
    from vcc.io.checkpoint import read_checkpoint
    with pytest.raises(ValueError, match=pattern) as exc:
        read_checkpoint(path)
    assert str(path) in str(exc.value)
    return str(exc.value)


def test_truncated_file_is_refused(good, tmp_path):
    data = good.read_bytes()
    bad = tmp_path / "truncated.h5"
    bad.write_bytes(data[: len(data) // 2])
    refused(bad, "not a readable HDF5 file")


def test_foreign_files_are_refused(tmp_path):
    text = tmp_path / "notes.h5"
    text.write_text("not hdf5 at all\n")
    refused(text, "not a readable HDF5 file")
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.create_dataset("x", data=np.arange(10))
    refused(other, r"format is None, not 'vcc-checkpoint'")
    # the state file of a failed run is HDF5 too, but not a checkpoint
    state = tmp_path / "state.h5"
    with h5py.File(state, "w") as f:
        f.attrs["format"] = "vcc-state"
    refused(state, r"format is 'vcc-state'")


def test_incomplete_newer_inconsistent_or_corrupt_files_are_refused(good, tmp_path):
    def variant(name, edit):
        p = tmp_path / name
        shutil.copy(good, p)
        with h5py.File(p, "r+") as f:
            edit(f)
        return p

    refused(variant("incomplete.h5", lambda f: f.attrs.__setitem__("complete", 0)), "incomplete: no completeness")
    refused(variant("nomarker.h5", lambda f: f.attrs.__delitem__("complete")), "incomplete: no completeness")
    refused(variant("newer.h5", lambda f: f.attrs.__setitem__("version", 99)), "version 99 is newer")

    def shorten(f):
        x = f["particles/x"][()]
        del f["particles/x"]
        f.create_dataset("particles/x", data=x[:-1])
    refused(variant("short.h5", shorten), r"particles/x has shape \(4997, 3\), expected \(4998, 3\)")

    def lose(f):
        del f["contacts/ht"]
    refused(variant("lost.h5", lose), r"contacts/ht is missing")

    def flip(f):
        f["particles/v"][7, 1] = f["particles/v"][7, 1] * (1 + 1e-15)
    refused(variant("corrupt.h5", flip), "SHA-256")


def test_a_failed_write_leaves_the_previous_checkpoint(good, monkeypatch):
    import vcc.io.checkpoint as ckmod
    sim = resume(good)
    sim.run(2)

    def broken(*a, **k):
        raise RuntimeError("disk full (simulated)")
    monkeypatch.setattr(ckmod, "_digest", broken)
    with pytest.raises(OSError, match=r"good.h5 could not be written: RuntimeError: disk full"):
        ckmod.write_checkpoint(sim, good)
    monkeypatch.undo()
    assert not Path(str(good) + ".tmp").exists()
    assert ckmod.read_checkpoint(good).step == 500


# ------------------------------------------------------------------------------------------ walls, servo state
class IntegralServo:
    """A servo with memory (an integral term and a step counter): its state must survive a restart."""

    def __init__(self, target: float, gain: float = 2e-3):
        self.target = target      # normal force [N]
        self.gain = gain          # [m/s per N s]
        self.integral = 0.0       # [N s]
        self.calls = 0

    def __call__(self, wall, reading, dt):
        self.integral += (reading.normal_force - self.target) * dt
        self.calls += 1
        return self.gain * self.integral / dt * 1e-3

    def state(self):
        return {"integral": self.integral, "calls": self.calls}

    def set_state(self, d):
        self.integral = float(d["integral"])
        self.calls = int(d["calls"])


def cylinder_case():
    import vcc
    from vcc.tools.bench import bench_model
    r = 1e-3
    g = np.arange(-4, 5) * 1.98 * r
    x = np.array([(a, b, 0.99 * r + k * 1.98 * r) for a in g for b in g for k in range(6)
                  if a * a + b * b < (4.2 * 1.98 * r) ** 2])
    rng = np.random.default_rng(3)
    parts = vcc.Particles(x=x, radius=r * (1 + 0.02 * rng.random(len(x))), density=2650.0,
                          v=0.05 * (rng.random((len(x), 3)) - 0.5), mu_r=0.1)
    rho_max = float(np.sqrt((x[:, :2] ** 2).sum(axis=1)).max())

    def walls():
        return [vcc.PlaneWall(name="floor", point=(0, 0, 0), normal=(0, 0, 1), friction=0.3),
                vcc.CylinderWall(name="ring", point=(0, 0, 0), axis=(0, 0, 1), radius=rho_max + 0.99 * r,
                                 span=(0.0, 0.05), controller=IntegralServo(0.05))]
    settings = vcc.RunSettings(dt=2e-7, gravity=(0, 0, -9.81), rotation="resisted", max_initial_overlap=0.2)
    return parts, walls, settings, bench_model()


def test_cylinder_wall_and_servo_state_survive_a_restart(tmp_path):
    import vcc
    from vcc.io.checkpoint import read_checkpoint, restart, write_checkpoint
    parts, walls, settings, model = cylinder_case()
    steps, half = 600, 250

    def snapshot(sim):
        ring = sim.walls[1]
        return (sim.checksum(), ring.radius, ring.normal_speed, ring.controller.integral, ring.controller.calls,
                ring.reading.force.tolist(), sim.walls[0].reading.force.tolist())

    ref = vcc.Simulation(parts, model, settings, walls=walls(), verbose=False, failure_path=None)
    ref.run(steps)
    assert ref.walls[1].reading.contacts > 0 and ref.walls[1].normal_speed != 0.0
    first = vcc.Simulation(parts, model, settings, walls=walls(), verbose=False, failure_path=None)
    first.run(half)
    path = write_checkpoint(first, tmp_path / "cyl.h5")
    rec = read_checkpoint(path).walls[1]
    assert rec["class"] == "CylinderWall" and json.loads(rec["controller_state"])["calls"] == half
    sim = restart(path, model, settings, walls_factory=lambda ck: walls(), strict=True, verbose=False,
                  failure_path=None)
    assert sim.walls[1].controller.calls == half
    sim.run(steps - half)
    assert snapshot(sim) == snapshot(ref)
    # controllers are code: without walls that carry one, the restart is refused
    with pytest.raises(ValueError, match="wall 'ring' was driven by a controller .IntegralServo."):
        restart(path, model, settings, walls=None, verbose=False, failure_path=None)
    plain = walls()
    plain[1].controller = None
    with pytest.raises(ValueError, match="wall 'ring': controller IntegralServo in the checkpoint, None now"):
        restart(path, model, settings, walls=plain, strict=True, verbose=False, failure_path=None)
    with pytest.warns(UserWarning, match="controller IntegralServo"), \
            pytest.raises(ValueError, match="had a controller with state"):
        restart(path, model, settings, walls=plain, verbose=False, failure_path=None)
