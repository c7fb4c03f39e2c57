"""Steady qc +- its block-average error against run.dt_safety, from studies/dt_safety/dt_safety.csv.

    python studies/dt_safety/plot.py [--csv studies/dt_safety/dt_safety.csv] [--out studies/dt_safety/dt_safety.png]
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--csv", default=str(HERE / "dt_safety.csv"))
    ap.add_argument("--out", default=str(HERE / "dt_safety.png"))
    args = ap.parse_args(argv)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = sorted((r for r in csv.DictReader(open(args.csv)) if r["stable"] == "True"),
                  key=lambda r: float(r["dt_safety"]))
    s = [float(r["dt_safety"]) for r in rows]
    q = [float(r["qc_Pa"]) / 1e6 for r in rows]
    e = [float(r["qc_sem_Pa"]) / 1e6 for r in rows]
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.errorbar(s, q, yerr=e, fmt="o-", capsize=3)
    ref = rows[0]
    lo, hi = (float(ref["qc_Pa"]) - 2 * float(ref["qc_sem_Pa"])) / 1e6, (float(ref["qc_Pa"]) + 2 * float(ref["qc_sem_Pa"])) / 1e6
    ax.axhspan(lo, hi, color="0.85", label=f"dt_safety {ref['dt_safety']}: qc +- 2 sem")
    ax.set_xlabel("run.dt_safety = dt / sqrt(m_min / k_n,cone) [-]")
    ax.set_ylabel("steady qc [MPa]")
    ax.set_title("small chamber, BC1 122/54 kPa", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
