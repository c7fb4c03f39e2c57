"""``vcc robertson FILE``: classify a field CPT (CSV) or a vcc results file (HDF5) on the Robertson charts."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vcc.analysis.robertson import CN_MAX, check_parameter, classify_cpt, plot_charts, read_cpt_csv, summary, \
    write_csv
from vcc.chamber.results import classify_results
from vcc.cli.common import error, output_folder


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="vcc robertson",
        description="Classify a CPT on the Robertson (1990, normalised) and Robertson et al. "
                    "(1986) charts; writes <stem>_robertson.png and <stem>_robertson.csv.",
    )
    p.add_argument("file", help="CPT file (.csv: field format or depth_m,qt_MPa,fs_MPa,u2_MPa,unit_weight_kN_m3)")
    p.add_argument("--out", default=".", help="output directory (default: current directory)")
    p.add_argument("--unit-weight", type=float, default=18.0e3,
                   help="total unit weight [N/m^3] where the file gives none (default 18e3)")
    p.add_argument("--water-depth", type=float, default=None,
                   help="ground-water depth [m]; default: from the file, else no water")
    p.add_argument("--a-net", type=float, default=0.8, help="cone net area ratio (default 0.8)")
    p.add_argument("--cn-max", type=float, default=CN_MAX,
                   help=f"cap of CN = (pa/s'v0)^n in Qtn (default {CN_MAX:g}, Robertson & Wride 1998; inf: no cap)")
    return p


def main(argv=None):
    """CLI: ``vcc robertson FILE.csv [--out DIR] [--unit-weight 18e3] [--water-depth m] [--cn-max 1.7]``.

    Returns 0 on success, 2 on a bad input file or option (message on stderr), before any output is written.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "robertson":
        argv = argv[1:]
    args = build_parser().parse_args(argv)
    for flag, name in (("--unit-weight", "unit_weight"), ("--water-depth", "water_depth"), ("--a-net", "a_net"),
                       ("--cn-max", "cn_max")):
        value = getattr(args, name)
        if value is not None:
            try:
                check_parameter(name, value)
            except ValueError as exc:
                return error("robertson", f"argument {flag}: {exc}")
    src = Path(args.file)
    suffix = src.suffix.lower()
    if suffix not in (".csv", ".h5", ".hdf5", ".hdf"):
        return error("robertson", f"{src}: unsupported file type {suffix or '(none)'!r}; expected .csv or .h5 "
                     "(vcc results)")
    try:
        out = output_folder(args.out, create=False)
        if suffix == ".csv":
            data = read_cpt_csv(src)
            res = classify_cpt(data, unit_weight=args.unit_weight, water_depth=args.water_depth,
                               a_net=args.a_net, cn_max=args.cn_max)
        else:
            res = classify_results(src)
        output_folder(out)
        png = plot_charts(res, out / f"{src.stem}_robertson.png", title=src.name)
        csv_path = write_csv(res, out / f"{src.stem}_robertson.csv")
    except (OSError, ValueError) as exc:
        return error("robertson", exc)
    print(summary(res))
    print(f"wrote {png}\nwrote {csv_path}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
