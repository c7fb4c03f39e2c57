"""CSV with a metadata header: the one reader of vcc's data files (measured CPTs and triaxial curves, result
curves read back as measurements, per-grain sphericity tables, the header of field CPT files).

Format (UTF-8, comma separated)::

    # any comment                         <- '#' lines without '=' are comments
    # key = value [unit]                  <- metadata above the header (the unit in brackets is optional)
    depth [m],qc [MPa],fs [kPa]           <- the header: column names, each with an optional unit
    0.10,21.24,                           <- one row per record; an empty cell is for the caller to judge

A unit is written ``name [unit]`` or ``name (unit)``; it is any unit ``vcc.units.parse_quantity`` reads
(``kPa``, ``MPa``, ``cm``, ``deg``, ``kN/m^3``...), or for a dimensionless quantity ``-``, ``1``, ``%`` or none.
:func:`parse` splits a text into metadata, header and rows, keeping every line and column (1-based) so that
each error -- a :class:`CSVMetaError` -- names the file, the line, the column and what was expected. What a
column means, which are required and which units they take is the caller's schema; :func:`unit_factor` and
:func:`number` are the conversions every caller shares.
"""
from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass
from pathlib import Path

from vcc.units import JobError, parse_quantity

__all__ = ["CSVMetaError", "MetaEntry", "Column", "Table", "parse", "read", "read_text", "split_header",
           "unit_factor", "number", "DIMENSIONLESS_UNITS"]

# units of a dimensionless quantity and their factor
DIMENSIONLESS_UNITS = {"": 1.0, "-": 1.0, "1": 1.0, "%": 0.01, "fraction": 1.0}

_META_LINE = re.compile(r"^#\s*([A-Za-z_][A-Za-z0-9_.]*)\s*=\s*(.*?)\s*$")   # dotted keys: 'spec.friction' 
_VALUE_UNIT = re.compile(r"^(.*?)\s*\[([^\]]*)\]\s*$")
_HEADER_CELL = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(?:\[([^\]]*)\]|\(([^)]*)\))?\s*$")


class CSVMetaError(ValueError):
    """A data file that cannot be read; ``path``, ``line`` and ``column`` (1-based) say where, ``name`` is the
    column's name when one is known: ``f.csv: line 3, column 2 (qc): ...``."""

    def __init__(self, path, line: int | None, column: int | None, message: str, name: str | None = None):
        where = f"{path}"
        if line is not None:
            where += f": line {line}"
        if column is not None:
            where += f", column {column}"
        if name is not None:
            where += f" ({name})"
        super().__init__(f"{where}: {message}")
        self.path = str(path)
        self.line = line
        self.column = column
        self.name = name


@dataclass(frozen=True)
class MetaEntry:
    """One ``# key = value [unit]`` line: the text after '=', where it is, and its value and unit split."""

    text: str
    line: int
    column: int          # of the value's first character
    key_column: int = 0  # of the key's first character

    @property
    def value_unit(self) -> tuple[str, str | None]:
        m = _VALUE_UNIT.match(self.text)
        return (m.group(1).strip(), m.group(2).strip()) if m else (self.text.strip(), None)


@dataclass(frozen=True)
class Column:
    """One header cell: the name as written and lower-cased, its unit (None: none given), 1-based column."""

    text: str
    name: str | None     # lower-cased; None when the cell is not 'name [unit]'
    unit: str | None
    column: int


@dataclass(frozen=True)
class Table:
    """A parsed file: metadata {key as written: MetaEntry}, the header, the data rows [(line, cells)]."""

    path: str
    meta: dict
    header: tuple
    header_line: int
    rows: tuple

    def index(self, name: str) -> int | None:
        """0-based index of the column called ``name`` (case-insensitive), or None."""
        for j, c in enumerate(self.header):
            if c.name == name.lower():
                return j
        return None


def split_header(cell: str) -> tuple[str | None, str | None]:
    """('depth', 'm') of 'Depth [m]' or 'Depth (m)'; (None, None) when the cell is not 'name [unit]'."""
    m = _HEADER_CELL.match(cell)
    if not m:
        return None, None
    unit = m.group(2) if m.group(2) is not None else m.group(3)
    return m.group(1).lower(), (unit.strip() if unit is not None else None)


def unit_factor(unit: str | None, kind: str) -> float:
    """SI factor of ``unit`` for a quantity of ``kind`` ('number' or a vcc.units dimension); ValueError saying
    what is allowed."""
    u = (unit or "").strip()
    if kind == "number":
        if u in DIMENSIONLESS_UNITS:
            return DIMENSIONLESS_UNITS[u]
        raise ValueError(f"unit [{u}] for a dimensionless quantity: allowed [-], [1], [%] or none")
    if not u:
        raise ValueError(f"missing unit for {'an' if kind[0] in 'aeiou' else 'a'} {kind}, e.g. [kPa]")
    try:
        return parse_quantity(f"1 {u}", kind, "unit")
    except JobError as exc:
        msg = str(exc)
        msg = msg.split(": ", 1)[1] if ": " in msg else msg
        raise ValueError(f"unit [{u}]: {msg}") from None


def number(text: str, path, line: int, column: int, name: str | None = None, allow_nan: bool = False) -> float:
    """The finite float of a cell (``allow_nan``: or NaN, 'not defined'); CSVMetaError naming line, column and
    name otherwise."""
    t = text.strip()
    try:
        v = float(t)
    except ValueError:
        raise CSVMetaError(path, line, column, f"cannot read {t!r} as a number", name) from None
    if allow_nan and math.isnan(v):
        return v
    if not math.isfinite(v):
        raise CSVMetaError(path, line, column, f"value {t!r} is not finite (a number is needed)", name)
    return v


def parse(text: str, path="<string>", *, strict_meta: bool = True, strict_header: bool = False) -> Table:
    """Split ``text`` into metadata, header and rows. Metadata lines come before the header; '#' lines after
    it are comments. ``strict_meta``: a '#' line with '=' that is not '# key = value' is an error (else a
    comment). ``strict_header``: a header cell that is not 'name [unit]' is an error (else its name is None).
    A key given twice is an error."""
    meta: dict = {}
    header = None
    header_line = 0
    rows = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            if header is not None or "=" not in line:
                continue
            m = _META_LINE.match(line)
            if not m:
                if not strict_meta:
                    continue
                raise CSVMetaError(path, lineno, raw.index("#") + 1, f"cannot read metadata {line!r}: expected "
                                   "'# key = value [unit]' with a key made of letters, digits, '_' and '.'")
            key = m.group(1)
            if key.lower() in (k.lower() for k in meta):
                first = next(e for k, e in meta.items() if k.lower() == key.lower())
                raise CSVMetaError(path, lineno, raw.index(key) + 1,
                                   f"metadata {key.lower()!r} given twice (first on line {first.line})")
            meta[key] = MetaEntry(m.group(2), lineno, raw.index(m.group(2)) + 1 if m.group(2) else len(raw) + 1,
                                  raw.index(key) + 1)
            continue
        cells = next(csv.reader(io.StringIO(raw)))
        if header is None:
            cols = []
            for j, cell in enumerate(cells):
                name, unit = split_header(cell)
                if name is None and strict_header:
                    raise CSVMetaError(path, lineno, j + 1, f"cannot read column name {cell!r}: expected "
                                       "'name [unit]'")
                cols.append(Column(cell.strip(), name, unit, j + 1))
            header, header_line = tuple(cols), lineno
        else:
            rows.append((lineno, [c.strip() for c in cells]))
    if header is None:
        raise CSVMetaError(path, None, None, "no header line (column names such as 'depth [m],qc [MPa]')")
    return Table(str(path), meta, header, header_line, tuple(rows))


def read_text(path) -> str:
    """The text of a UTF-8 file (a byte-order mark is dropped); CSVMetaError naming the file when it is not
    UTF-8, OSError when it cannot be read (a folder: IsADirectoryError)."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        line = p.read_bytes()[:exc.start].count(b"\n") + 1
        raise CSVMetaError(p, line, None, f"not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset "
                           f"{exc.start}); save the file as UTF-8") from None


def read(path, **kw) -> Table:
    """:func:`parse` of the file at ``path``."""
    return parse(read_text(path), Path(path), **kw)
