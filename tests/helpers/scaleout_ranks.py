"""The real MPIDomain's ghosts, halo bytes and candidate pairs on a sampled small chamber (launched by
tests/domain/test_scaleout.py under mpiexec -n P; one setup and one halo build, no step).

    mpiexec -n P python tests/helpers/scaleout_ranks.py --out result.json
"""
import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from domain import run_guarded
from domain.mpi import MPIDomain
from vcc.chamber.job import embedded_small_job
from vcc.chamber.scaleout import sample_specimen
from vcc.engine.neighbor import build_pairs
from vcc.engine.simulation import RunSettings, size_classes_of
from vcc.engine.state import ParticleState


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    x, radius, zone = sample_specimen(embedded_small_job())
    n = len(radius)
    skin = 0.2 * float(radius.min())
    r_min, r_max = float(radius.min()), float(radius.max())
    s = ParticleState(n + 16)
    s.n_local = n
    s.x[:n] = x
    s.radius[:n] = radius
    s.gid[:n] = np.arange(1, n + 1)
    s.zone[:n] = zone
    s.mass[:n] = 1.0
    s.inertia[:n] = 1.0
    dom = MPIDomain(None, verbose=False)
    dom.setup(s, 2.0 * r_max + skin)
    dom.rebuild_halo(s, r_max, skin)
    ratio = RunSettings(dt=1.0).class_ratio
    n_cls = int(math.floor(math.log(r_max / r_min) / math.log(ratio) + 1e-12)) + 1
    class_rmax = np.minimum(r_min * ratio ** np.arange(1, n_cls + 1), r_max)
    cls = size_classes_of(s.radius[: s.n_total], r_min, ratio, n_cls)
    cap = 16 * s.n_total + 64
    pp, pq = np.empty(cap, np.int32), np.empty(cap, np.int32)
    pairs = build_pairs(s.x, s.shift, s.radius, s.gid, cls, class_rmax, s.n_local, s.n_total, dom.ghost_owner, skin,
                        pp, pq)
    assert pairs <= cap
    mine = {"owned": s.n_local, "ghosts": s.n_ghost, "sent": int(sum(len(r) for r in dom._send.values())),
            "messages": len(dom._send), "pairs": int(pairs),
            "halo_bytes": int(sum(len(r) for r in dom._send.values()) * 9 * 8)}
    everyone = dom.allgather(mine)
    if dom.rank == 0:
        Path(args.out).write_text(json.dumps({k: [e[k] for e in everyone] for k in mine}))
    return 0


if __name__ == "__main__":
    sys.exit(run_guarded(main))
