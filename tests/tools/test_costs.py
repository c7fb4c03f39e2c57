"""vcc check's rate comes from the kernels' measured costs: the cost model reproduces a timed bench step."""
from __future__ import annotations

import time

import pytest

from vcc.chamber import estimate as E
from vcc.tools import bench, costs

from harness import PACK20K


def test_measured_rate_is_the_cost_model():
    c = dict(E.COSTS, particle_s=10e-9, pair_s=20e-9, pairs_per_particle=5.0, rebuild_particle_s=4e-6,
             steps_per_rebuild=1000.0, chamber_ratio=1.5)
    assert E.measured_rate(c) == pytest.approx(1.5 / (10e-9 + 100e-9 + 4e-9))
    assert E.DEFAULT_RATE == pytest.approx(E.measured_rate())


def test_costs_predict_the_bench_rate_of_the_same_kernels():
    """Measure the costs (vcc.tools.costs) and time the bench right after it on the same packing; the cost
    model (chamber_ratio 1) must give the timed rate within 35 % (both per CPU second: the machine is shared)."""
    measured = costs.measure_compute(str(PACK20K), steps=300, warmup=50)
    c = dict(E.COSTS, **{k: measured[k] for k in ("pair_s", "particle_s", "pairs_per_particle")}, chamber_ratio=1.0)
    if measured["rebuild_particle_s"] == measured["rebuild_particle_s"]:     # a rebuild happened in the 300 steps
        c.update(rebuild_particle_s=measured["rebuild_particle_s"], steps_per_rebuild=measured["steps_per_rebuild"])
    sim = bench.build(*bench.load_packing(str(PACK20K)))
    sim.run(50)
    cpu0 = time.process_time()
    sim.run(300)
    timed = sim.n_global * 300 / (time.process_time() - cpu0)
    assert E.measured_rate(c) == pytest.approx(timed, rel=0.35)
