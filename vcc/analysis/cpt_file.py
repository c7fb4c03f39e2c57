"""CPT files: the field format (liquepy style, columns named with their units) and the simple format, read into
SI arrays; what a CPT can physically measure (``QC_MAX``, ``FS_MAX``, ``U2_MIN``, ``UNIT_WEIGHT_RANGE``), refused
outside naming line, column and value. The classification is vcc.analysis.robertson's.
"""
from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from vcc.io import csvmeta

__all__ = ["read_cpt_csv", "FIELD_COLUMNS", "SIMPLE_HEADER", "QC_MAX", "FS_MAX", "U2_MIN", "UNIT_WEIGHT_RANGE"]

# what a CPT can physically measure; data outside are refused naming line, column and value
QC_MAX = 200.0e6     # [Pa] beyond any cone's rated capacity (field cones: ~100-150 MPa)
FS_MAX = 20.0e6      # [Pa] sleeve friction: a tenth of QC_MAX, far above any soil's
U2_MIN = -101.325e3  # [Pa] below -1 atm (gauge) the pore water cavitates: no reading can go lower
UNIT_WEIGHT_RANGE = (1.0e3, 30.0e3)   # [N/m³] no soil is lighter or heavier (quartz grains weigh 26 kN/m³)


SIMPLE_HEADER = ("depth_m", "qt_MPa", "fs_MPa", "u2_MPa", "unit_weight_kN_m3")
FIELD_HEADER_PREFIX = "depth"


def _num(text, path, lineno, col, name):
    t = text.strip()
    try:
        v = float(t)
    except ValueError:
        raise ValueError(
            f"{path}: line {lineno}, column {col} ({name}): cannot read {text!r} as a number"
        ) from None
    if not math.isfinite(v):
        raise ValueError(f"{path}: line {lineno}, column {col} ({name}): value {text!r} is not finite")
    return v


# the columns of a field CPT file: name -> dimension of its unit
FIELD_COLUMNS = {"depth": "length", "qc": "pressure", "qt": "pressure", "fs": "pressure", "u2": "pressure"}


def _field_header(cells, path, lineno):
    """[(name, SI factor)] of a field CPT header ('Depth (m),qc (MPa),fs (kPa),u2 (MPa)', any order)."""
    while cells and cells[-1] == "":
        cells = cells[:-1]
    cols = []
    for j, cell in enumerate(cells):
        where = f"{path}: line {lineno}, column {j + 1} ({cell!r})"
        name, unit = csvmeta.split_header(cell)
        if name not in FIELD_COLUMNS:
            raise ValueError(f"{where}: cannot read this column: known columns are {', '.join(FIELD_COLUMNS)}, each "
                             "with its unit in brackets or parentheses, e.g. 'qc (MPa)'")
        if name in (c for c, _ in cols):
            raise ValueError(f"{where}: column {name!r} given twice")
        if unit is None:
            raise ValueError(f"{where}: no unit: write the column as e.g. '{name} "
                             f"({'m' if name == 'depth' else 'MPa'})'")
        try:
            factor = csvmeta.unit_factor(unit, FIELD_COLUMNS[name])
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        cols.append((name, factor))
    names = [c for c, _ in cols]
    missing = [c for c in ("depth", "fs") if c not in names]
    if "qc" not in names and "qt" not in names:
        missing.append("qc (or the corrected qt)")
    if missing:
        raise ValueError(f"{path}: line {lineno}: the header has no column {' and no '.join(missing)} "
                         f"(columns: {', '.join(cells)})")
    if "qc" in names and "qt" in names:
        raise ValueError(f"{path}: line {lineno}: give qc (measured, corrected here with u2) or qt, not both")
    return cols


def _check_range(values, raw, lines, col, path, name, what, lo=None, hi=None, lo_open=False):
    """ValueError at the first value outside [lo, hi] (or (lo, hi] with lo_open), naming line, column and the
    value as the file writes it."""
    v = np.asarray(values)
    bad = np.zeros(v.shape, bool)
    if lo is not None:
        bad |= (v <= lo) if lo_open else (v < lo)
    if hi is not None:
        bad |= v > hi
    bad &= ~np.isnan(v)
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{path}: line {lines[k]}, column {col} ({name}): {raw[k]:g} is not possible: {what}")


def read_cpt_csv(path):
    """Read a CPT from CSV.  Two formats are recognised by their header row:

    1. **Field format** (``../shared/data/field_cpt_standard_1.csv``, liquepy style):
       optional metadata rows above the header (``key:,value,...``; a key containing
       "GWL" gives the ground-water depth in m), then a header naming the columns with their units,
       ``Depth (m),qc (MPa),fs (MPa),u2 (MPa)`` -- any order, any unit of the right dimension
       (``cm``, ``kPa``, ``[MPa]``...; ``FIELD_COLUMNS``), ``qt`` instead of ``qc`` when corrected -- and numeric
       rows. qc is the *measured* cone resistance (to be corrected with u2).
    2. **Simple format**: lines starting with ``#`` are comments; header exactly
       ``depth_m,qt_MPa,fs_MPa,u2_MPa,unit_weight_kN_m3``; qt is already corrected; u2 may be
       left empty (NaN); unit_weight either filled on every row or empty on every row.

    Returns a dict with depth [m], qc [Pa] or None, qt [Pa] or None, fs [Pa], u2 [Pa] or
    None, unit_weight [N/m³] or None, water_depth [m] or None, metadata (dict of str),
    format ("field" | "simple").  Raises ValueError naming the line and column of bad data: a header it
    cannot read, a non-number, and what no CPT measures (depth < 0, qc <= 0 or > QC_MAX, fs < 0 or > FS_MAX,
    u2 < U2_MIN, a water table above the ground).
    """
    path = Path(path)
    rows = list(csv.reader(io.StringIO(csvmeta.read_text(path))))
    meta, meta_line = {}, {}
    header_at = None
    fmt = None
    for i, row in enumerate(rows):
        cells = [c.strip() for c in row]
        if not cells or all(c == "" for c in cells):
            continue
        if cells[0].startswith("#"):
            continue
        low = [c.lower() for c in cells]
        if tuple(low[: len(SIMPLE_HEADER)]) == tuple(h.lower() for h in SIMPLE_HEADER):
            header_at, fmt = i, "simple"
            break
        if low[0].startswith(FIELD_HEADER_PREFIX):
            header_at, fmt = i, "field"
            break
        if cells[0].endswith(":"):
            meta[cells[0][:-1].strip()] = ",".join(c for c in cells[1:] if c)
            meta_line[cells[0][:-1].strip()] = i + 1
            continue
        raise ValueError(
            f"{path}: line {i + 1}, column 1: expected metadata 'key:,value', a comment or a "
            f"header ('Depth (m),qc (MPa),fs (MPa),u2 (MPa)' or '{','.join(SIMPLE_HEADER)}'), "
            f"got {row!r}"
        )
    if header_at is None:
        raise ValueError(f"{path}: no header row found")

    water_depth = None
    for k, v in meta.items():
        if "gwl" in k.lower() or "water" in k.lower():
            first = v.split(",")[0]
            try:
                water_depth = float(first)
            except ValueError:
                raise ValueError(f"{path}: metadata {k!r}: cannot read {first!r} as a depth in m") from None
            if not (math.isfinite(water_depth) and water_depth >= 0.0):
                raise ValueError(f"{path}: line {meta_line[k]}, column 2: ground-water level {k!r} = {first} m is "
                                 "above the ground: a depth >= 0 below the ground level is needed")

    names = [c.strip() for c in rows[header_at]]
    if fmt == "simple":
        cols = [("depth", 1.0), ("qt", 1.0e6), ("fs", 1.0e6), ("u2", 1.0e6), ("unit_weight", 1.0e3)]
    else:
        cols = _field_header(names, path, header_at + 1)
    ncol = len(cols)
    raw = [[] for _ in range(ncol)]
    gamma_empty = []
    data_lines = []
    for i in range(header_at + 1, len(rows)):
        lineno = i + 1
        cells = [c.strip() for c in rows[i]]
        if not cells or all(c == "" for c in cells):
            continue
        if cells[0].startswith("#"):
            continue
        while len(cells) > ncol and cells[-1] == "":
            cells.pop()
        if len(cells) < ncol and fmt == "simple":
            cells += [""] * (ncol - len(cells))
        if len(cells) != ncol:
            raise ValueError(f"{path}: line {lineno}: expected {ncol} columns, got {len(cells)}")
        data_lines.append(lineno)
        for j in range(ncol):
            if fmt == "simple" and j == 3 and cells[j] == "":
                raw[j].append(np.nan)
                continue
            if fmt == "simple" and j == 4:
                gamma_empty.append(cells[j] == "")
                if cells[j] == "":
                    raw[j].append(np.nan)
                    continue
            raw[j].append(_num(cells[j], path, lineno, j + 1, names[j] if j < len(names) else f"col{j+1}"))
    if not data_lines:
        raise ValueError(f"{path}: no data rows after the header (line {header_at + 1})")
    col_of = {name: j for j, (name, _) in enumerate(cols)}
    arr = {name: np.array(raw[j], dtype=float) * f for j, (name, f) in enumerate(cols)}
    rawa = {name: np.array(raw[j], dtype=float) for j, (name, _) in enumerate(cols)}

    def check(name, what, lo=None, hi=None, lo_open=False):
        j = col_of[name]
        _check_range(arr[name], rawa[name], data_lines, j + 1, path, names[j], what, lo, hi, lo_open)

    depth = arr["depth"]
    d = np.diff(depth)
    if np.any(d <= 0):
        k = int(np.argmax(d <= 0)) + 1
        j = col_of["depth"]
        raise ValueError(f"{path}: line {data_lines[k]}, column {j + 1} ({names[j]}): depth {rawa['depth'][k]:g} "
                         f"is not greater than the previous {rawa['depth'][k - 1]:g}")
    check("depth", "a depth below the ground is >= 0", lo=0.0)
    q = "qc" if "qc" in arr else "qt"
    check(q, f"a cone resistance is > 0 and below {QC_MAX / 1e6:g} MPa (no cone measures more)", lo=0.0,
          hi=QC_MAX, lo_open=True)
    check("fs", f"a sleeve friction is >= 0 and below {FS_MAX / 1e6:g} MPa", lo=0.0, hi=FS_MAX)
    if "u2" in arr:
        check("u2", f"a pore pressure is >= {U2_MIN / 1e3:g} kPa (the water cavitates below) and below "
              f"{QC_MAX / 1e6:g} MPa", lo=U2_MIN, hi=QC_MAX)

    out = {"depth": depth, "fs": arr["fs"], "metadata": meta, "format": fmt,
           "water_depth": water_depth, "unit_weight": None, "qc": None, "qt": None, "u2": None}
    if fmt == "field":
        out[q] = arr[q]
        out["u2"] = arr.get("u2")
    else:
        out["qt"] = arr["qt"]
        out["u2"] = None if np.all(np.isnan(arr["u2"])) else arr["u2"]
        if any(gamma_empty) and not all(gamma_empty):
            k = gamma_empty.index(True) if not gamma_empty[0] else gamma_empty.index(False)
            raise ValueError(f"{path}: line {data_lines[k]}, column 5 (unit_weight_kN_m3): "
                             "unit weight must be given on every row or on none")
        if not all(gamma_empty):
            lo, hi = UNIT_WEIGHT_RANGE
            check("unit_weight", f"a soil's unit weight lies in [{lo / 1e3:g}, {hi / 1e3:g}] kN/m^3", lo=lo, hi=hi)
            out["unit_weight"] = arr["unit_weight"]
    return out
