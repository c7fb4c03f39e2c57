"""vcc bench beside LAMMPS on the same packing, same machine, same invocation, interleaved.

    python benchmarks/side_by_side.py [--steps 2000] [--rounds 3] [--ranks 1 2]

Each round runs, one after the other: vcc on 1 rank, LAMMPS on 1 rank, vcc on 2 ranks, LAMMPS on 2 ranks
(the ranks listed). Prints every run and the medians: particle-steps/s, the vcc/LAMMPS ratio per rank count
and vcc's parallel efficiency (rate on P ranks / (P x rate on 1 rank)). Ratios, not absolute times: the
machines are shared and noisy.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_vcc(ranks, steps, packing):
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    cmd = [sys.executable, "-m", "vcc.cli.main", "bench", "--steps", str(steps), "--packing", packing]
    if ranks > 1:
        mpiexec = Path(sys.executable).parent / "mpiexec"
        cmd = [str(mpiexec), "--oversubscribe", "-n", str(ranks)] + cmd
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900, check=True).stdout
    return json.loads(out[out.index("{"):out.rindex("}") + 1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--packing", default=str(ROOT.parent / "shared" / "bench" / "pack20k.npz"))
    args = ap.parse_args()
    from vcc.tools.lammps import run_lammps_bench
    rates = {("vcc", p): [] for p in args.ranks} | {("lammps", p): [] for p in args.ranks}
    extra = {}
    for rnd in range(args.rounds):
        for p in args.ranks:
            v = run_vcc(p, args.steps, args.packing)
            rates[("vcc", p)].append(v["particle_steps_per_s"])
            extra[p] = {k: v.get(k) for k in ("comm_seconds", "halo_bytes_per_step", "phase_seconds",
                                               "contacts_per_particle", "state_checksum", "bytes_per_particle")}
            lmp = run_lammps_bench(args.packing, steps=args.steps, ranks=p)
            rates[("lammps", p)].append(lmp["particle_steps_per_s"])
            print(f"round {rnd}: {p} rank(s): vcc {v['particle_steps_per_s'] / 1e6:.2f} M/s, "
                  f"LAMMPS {lmp['particle_steps_per_s'] / 1e6:.2f} M/s, checksum {v['state_checksum']}", flush=True)
    med = {k: statistics.median(v) for k, v in rates.items()}
    summary = {"steps": args.steps, "rounds": args.rounds,
               "median_particle_steps_per_s": {f"{c}_{p}": med[(c, p)] for c, p in med},
               "ratio_vs_lammps": {p: med[("vcc", p)] / med[("lammps", p)] for p in args.ranks},
               "ratio_vs_lammps_per_round": {p: [a / b for a, b in zip(rates[("vcc", p)], rates[("lammps", p)])]
                                             for p in args.ranks},
               "vcc_parallel_efficiency": {p: med[("vcc", p)] / (p * med[("vcc", 1)]) for p in args.ranks
                                           if 1 in args.ranks},
               "vcc_details": extra}
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
