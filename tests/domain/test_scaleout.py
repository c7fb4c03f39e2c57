"""``vcc check --ranks P``'s simulated decomposition (vcc.chamber.scaleout, domain.plan) against the real
MPIDomain, and its report."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from harness import HELPERS, REPO, mpiexec



def _real(ranks: int, tmp_path: Path) -> dict:
    import os
    out = tmp_path / f"ranks_{ranks}.json"
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    cmd = [mpiexec(), "--oversubscribe", "-n", str(ranks), sys.executable, str(HELPERS / "scaleout_ranks.py"),
           "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(out.read_text())


@pytest.mark.mpi
@pytest.mark.skipif(not Path(mpiexec()).exists() and mpiexec() == "mpiexec", reason="needs mpiexec")
@pytest.mark.parametrize("ranks", [2, 4])
def test_simulated_decomposition_matches_the_real_one(ranks, tmp_path):
    from domain.plan import plan_decomposition
    from vcc.chamber.job import embedded_small_job
    from vcc.chamber.scaleout import candidate_pairs, sample_specimen
    x, r, _ = sample_specimen(embedded_small_job())
    skin = 0.2 * float(r.min())
    # MPIDomain.setup bisects by count; before any rebalancing that is the tree the halo is built on
    plan = plan_decomposition(x, r, np.ones(len(r)), ranks, skin, pairs=candidate_pairs(x, r, skin))
    real = _real(ranks, tmp_path)
    assert real["owned"] == plan.owned.tolist()
    assert real["ghosts"] == plan.ghosts.tolist()
    assert real["sent"] == plan.sent.tolist()
    assert real["messages"] == plan.messages.tolist()
    assert real["halo_bytes"] == plan.halo_bytes.tolist()
    assert real["pairs"] == plan.pairs.tolist()
    assert min(real["ghosts"]) > 0 and sum(real["owned"]) == len(r)


def test_sampled_specimen_has_the_job_statistics():
    from vcc.chamber import estimate
    from vcc.chamber.job import embedded_small_job
    from vcc.chamber.scaleout import sample_specimen
    job = embedded_small_job()
    x, r, zone = sample_specimen(job)
    est = estimate.estimate(job)
    ms = job.multiscale_zones()
    graded = job.graded_zones()            # the tags are sub-zones: the zones and their graded transitions
    parent = graded.parent_of(zone)
    assert len(graded.zones.zones) > len(ms.zones)     # the small chamber's x2.15 step is graded
    gsd = job.sand.distribution
    factor = np.array([z.factor for z in graded.zones.zones])[zone]
    # every grain within its own sub-zone's scaled grading
    assert np.all(2 * r <= gsd.dmax * factor * (1 + 1e-9)) and np.all(2 * r >= gsd.dmin * factor * (1 - 1e-9))
    rc = np.hypot(x[:, 0], x[:, 1])
    for z in est.zones:
        rows = parent == z.zone
        # the count the estimate expects, to sampling noise; every grain inside its annulus and the height
        assert abs(rows.sum() - z.particles) < 0.05 * z.particles + 30
        assert rc[rows].min() >= ms.inner_radii[z.zone] and rc[rows].max() <= z.outer_radius
        assert 2 * r[rows].max() <= z.d_max * (1 + 1e-9)
    assert x[:, 2].min() >= 0 and x[:, 2].max() <= job.chamber.height
    # each zone's solid is its volume x (1 - porosity), as generation makes it
    for z in est.zones:
        rows = parent == z.zone
        solid = (4.0 / 3.0 * np.pi * r[rows] ** 3).sum()
        assert solid == pytest.approx(z.volume * (1 - job.sand.target_porosity), rel=0.02)


def test_scaleout_report_and_efficiency_model():
    from vcc.chamber import scaleout as S
    from vcc.chamber.job import embedded_small_job
    job = embedded_small_job()
    one = S.scaleout(job, 1)
    assert one.efficiency == pytest.approx(1.0)
    four = S.scaleout(job, 4)
    assert four.plan.owned.sum() == one.particles and four.plan.imbalance < 1.1
    # a halo costs: 4 ranks do less than 1/4 of the serial step each, but more than 1/4 in all
    assert 0.25 * one.step_time < four.step_time < one.step_time and 0.5 < four.efficiency < 1.0
    text = S.format_scaleout(four)
    for word in ("particles per rank", "ghosts", "candidate pairs", "imbalance", "halo per step", "memory per rank",
                 "parallel efficiency", "costs measured 2026-12-15"):
        assert word in text
    with pytest.raises(ValueError, match="ranks = 5000"):
        S.scaleout(job, 5000)


def test_scaleout_step_predicts_the_recorded_full_size_run():
    """The simulated 1-rank step of a campaign case that ran (its study record) against its measured
    penetration seconds per step per grain, within 25 %: uncalibrated, the CPU-second costs gave 1.29e-7 s
    against 2.33e-7 s measured (1.8x too fast)."""
    from vcc.chamber import scaleout as S
    from vcc.chamber.job import loads_job
    rec = json.loads((REPO / "studies/enel_ismes/planes_sharp_2026-12/bc3_122/bc3_122_record.json").read_text())
    summary = json.loads((REPO / "studies/enel_ismes/planes_sharp_2026-12/bc3_122/bc3_122_summary.json").read_text())
    rep = S.scaleout(loads_job(rec["job_toml"]), 1)
    measured = summary["timing"]["penetration_seconds"] / (summary["penetration"]["steps"] * summary["particles"])
    assert rep.step_time / rep.particles == pytest.approx(measured, rel=0.25)


def test_vcc_check_ranks_prints_the_simulated_decomposition(capsys):
    from vcc.cli.check import main
    assert main(["small_chamber", "--ranks", "4"]) == 0
    out = capsys.readouterr().out
    assert "simulated decomposition on 4 ranks" in out and "parallel efficiency" in out
    assert main(["small_chamber", "--ranks", "4", "--no-decomposition"]) == 0
    assert "simulated decomposition" not in capsys.readouterr().out


def test_single_scale_job_keeps_the_lab_rd_without_multiscaling():
    from vcc.chamber import estimate
    from vcc.chamber.job import LAB_RD, load_job
    job = load_job(REPO / "jobs" / "enel_ismes_bc1_122_single_scale.toml")
    multi = load_job(REPO / "jobs" / "enel_ismes_bc1_122.toml")
    est = estimate.estimate(job)
    assert job.zones.factors == (25,) and len(est.zones) == 1
    assert abs(est.rd - LAB_RD) < 0.01 * LAB_RD and est.tip_grains >= 10
    # the multi-scaled job's fine zone everywhere: ~14x its particles, the same smallest grain and time step
    assert 10 < est.particles / estimate.estimate(multi).particles < 20
    # the step is taken on the smallest grain actually drawn (vcc.engine.timestep): a draw 14x larger reaches a
    # slightly smaller one (measured: 1.71617e-6 vs 1.71636e-6 s), so equal to 1e-3, not bit for bit
    assert est.dt == pytest.approx(estimate.estimate(multi).dt, rel=1e-3)
