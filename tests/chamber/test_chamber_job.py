"""A job file through `vcc consolidate`: sector specimen, BC1 servo targets, report and checkpoint on disk."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

JOB = """
name = "mini_sector"
description = "a 90-degree sector of a small two-zone chamber, for the test suite"
[chamber]
diameter = "0.2 m"
height = "0.1 m"
sector = "90 deg"
[sand]
gsd = "ticino_ts4"
porosity = 0.44
[zones]
outer_radii = ["0.05 m", "0.1 m"]
factors = [18, 25]
[shape]
rotation = "resisted"
sphericity = "hostun"
[contact]
E_mod = "4e8 Pa"
k_ratio = 2.0
friction = 0.6
local_damping = 0.7
[boundary]
bc = "BC1"
sigma_v = "100 kPa"
sigma_h = "50 kPa"
rings = 2
[consolidation]
stress_tolerance = 0.01
unbalanced_force_ratio = 0.05
[cone]
diameter = "10 mm"
depth = "0.05 m"
[run]
seed = 2
"""


@pytest.fixture(scope="module")
def consolidated(tmp_path_factory):
    d = tmp_path_factory.mktemp("job")
    (d / "mini.toml").write_text(JOB)
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    proc = subprocess.run([sys.executable, "-m", "vcc.cli.main", "consolidate", str(d / "mini.toml"), "--out",
                           str(d / "out"), "--quiet"], capture_output=True, text=True, timeout=900, env=env)
    return d / "out", proc


def test_consolidate_job_reaches_targets_and_writes_outputs(consolidated):
    out, proc = consolidated
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    rep = json.loads((out / "mini_sector_consolidation.json").read_text())
    c = rep["consolidation"]
    assert c["converged"] and c["bc"] == "BC1"
    assert set(c["target_Pa"]) == {"bottom", "top", "ring0", "ring1"}
    for wall, target in c["target_Pa"].items():
        assert abs(c["wall_stress_Pa"][wall] / target - 1) < 0.01, wall
    value, unit = rep["job"]["chamber"]["sector"].split()          # the job is echoed with its units
    assert unit == "rad" and abs(float(value) - 3.141592653589793 / 2) < 1e-12
    assert 0.35 < c["porosity"] < 0.5
    assert (out / "mini_sector_consolidated.h5").exists()
    assert "consolidation BC1: converged" in proc.stdout


def test_sector_grains_stay_in_their_quadrant(consolidated):
    import vcc.io.checkpoint as ck
    out, proc = consolidated
    state = ck.read_checkpoint(str(out / "mini_sector_consolidated.h5"))
    x = state.particles["x"]
    # the default sector faces are rotationally periodic (domain.rotation): no symmetry-plane walls, and grains
    # that crossed a face came back through the other, turned (within half a skin of the last neighbour build)
    assert state.rotational_order == 4
    assert not any(w["name"].startswith("sym_") for w in state.walls)
    half_skin = 0.5 * float(state.settings["skin"] or 0.2 * state.particles["radius"].min())
    assert (x[:, 0] > -half_skin).all() and (x[:, 1] > -half_skin).all()
    assert (state.particles["turns"] != 0).any(), "some grain must have crossed a face during consolidation"
    mu_r = state.particles["mu_r"]
    assert mu_r.min() > 0.19 and mu_r.std() > 0.05        # per-grain rolling friction from Hostun sphericity
