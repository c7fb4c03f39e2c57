"""Typed TOML -> frozen dataclasses: the machinery every job file uses (the chamber job, the triaxial job).

A *key* is described by its metadata (``key_meta``): a kind -- a dimension of ``vcc.units.DIMENSIONS``
('length', 'pressure', ...; written in a job file as a string with a unit, held in SI), 'number' (a bare
dimensionless number), 'int', 'str', or 'list:<kind>' -- its bounds (gt, ge, lt, le), its allowed values
(choices) and what it means (doc, with its SI unit in brackets). A dataclass field carries it through
``setting(kind, default, ...)``; :class:`Section` checks every such field on construction, so the objects a
test builds in Python are checked exactly as the ones read from a file.

Reading (``read_table``) turns one TOML table into SI values: an unknown key is an error with the allowed keys
and a "did you mean"; a wrong type, a missing unit, a unit of the wrong dimension or a value out of bounds is a
``JobError`` whose message starts with the full key (``key 'chamber.diameter' = 1.2: missing unit, expected a
length such as '1.2 m'``). Writing (``dumps_toml``) is the one TOML writer of vcc; ``to_toml`` turns an SI
value back into what a job file writes, so a job round-trips exactly. ``schema_markdown`` renders the schema
table of jobs/README.md from the same metadata (a test keeps the file equal to it).
"""
from __future__ import annotations

import difflib
import json
import math
import re
import tomllib
from dataclasses import MISSING, field, fields
from pathlib import Path

from vcc.units import DIMENSIONS, JobError, _a, _bad, format_quantity, parse_quantity

__all__ = ["read_toml", "key_meta", "setting", "Section", "section_keys", "check_number", "coerce_si", "from_toml", "to_toml",
           "toml_type", "unknown_key", "read_table", "missing_key", "as_written", "dumps_toml", "pretty_default",
           "schema_rows", "schema_markdown"]


# =========================================================================================================
# key metadata
# =========================================================================================================
def key_meta(kind: str, *, doc: str = "", gt=None, ge=None, lt=None, le=None, choices=None) -> dict:
    """The metadata of one key: kind, bounds (in SI), allowed values, meaning."""
    if not (kind in DIMENSIONS or kind in ("number", "int", "str")
            or (kind.startswith("list:") and (kind[5:] in DIMENSIONS or kind[5:] in ("number", "int", "str")))):
        raise ValueError(f"key_meta: unknown kind {kind!r}")
    return {"kind": kind, "doc": doc, "gt": gt, "ge": ge, "lt": lt, "le": le, "choices": choices}


def setting(kind: str, default=MISSING, *, doc: str = "", gt=None, ge=None, lt=None, le=None, choices=None):
    """A dataclass field that is a job-file key (see key_meta); a list default is stored as a tuple."""
    if isinstance(default, list):
        default = tuple(default)
    return field(default=default, metadata=key_meta(kind, doc=doc, gt=gt, ge=ge, lt=lt, le=le, choices=choices))


def section_keys(cls) -> dict:
    """{name: dataclasses.Field} of the fields of ``cls`` that are job-file keys."""
    return {f.name: f for f in fields(cls) if "kind" in f.metadata}


def _unit_hint(kind: str) -> str:
    return f" [{DIMENSIONS[kind][1]}]" if kind in DIMENSIONS else ""


def check_number(key: str, value, md, kind: str, shown=None) -> float:
    """Bounds check of an SI float (``shown``: what to print as the value)."""
    v = value
    s = shown if shown is not None else value
    u = _unit_hint(kind)
    if not math.isfinite(v):
        raise _bad(key, s, "must be finite")
    if md["gt"] is not None and not v > md["gt"]:
        raise _bad(key, s, f"must be > {md['gt']:g}{u}")
    if md["ge"] is not None and not v >= md["ge"]:
        raise _bad(key, s, f"must be >= {md['ge']:g}{u}")
    if md["lt"] is not None and not v < md["lt"]:
        raise _bad(key, s, f"must be < {md['lt']:g}{u}")
    if md["le"] is not None and not v <= md["le"]:
        raise _bad(key, s, f"must be <= {md['le']:g}{u}")
    return float(v)


def coerce_si(key: str, value, md):
    """Check a value already in SI (what a dataclass holds) against its key's metadata; return it normalised."""
    kind = md["kind"]
    if value is None:
        return None
    if kind.startswith("list:"):
        sub = kind[5:]
        if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
            raise _bad(key, value, f"expected a list of {'numbers' if sub == 'number' else sub + 's'}")
        out = tuple(coerce_si(f"{key}[{i}]", v, dict(md, kind=sub)) for i, v in enumerate(value))
        if not out:
            raise _bad(key, list(value), "must not be empty")
        return out
    if kind == "str":
        if not isinstance(value, str):
            raise _bad(key, value, f"expected a string, got {type(value).__name__}")
        if md["choices"] is not None and value not in md["choices"]:
            raise _bad(key, value, f"allowed values are {', '.join(map(repr, md['choices']))}")
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise _bad(key, value, f"expected an integer, got {type(value).__name__}")
        check_number(key, value, md, kind)
        return int(value)
    # 'number' or a dimension: an SI float
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        what = "a number" if kind == "number" else f"{_a(kind)} in SI{_unit_hint(kind)} as a number"
        raise _bad(key, value, f"expected {what}, got {type(value).__name__}")
    return check_number(key, float(value), md, kind)


def toml_type(value) -> str:
    return {bool: "a boolean", int: "an integer", float: "a float", str: "a string", list: "a list",
            dict: "a table"}.get(type(value), type(value).__name__)


def from_toml(key: str, value, md):
    """A TOML value -> the SI value the dataclass holds (units parsed); JobError naming ``key``."""
    kind = md["kind"]
    if kind.startswith("list:"):
        sub = kind[5:]
        if not isinstance(value, list):
            ex = {"number": "[25, 50, 90]", "int": "[1, 2]", "str": "['a', 'b']"}.get(sub) \
                or f"['{DIMENSIONS[sub][2]}', ...]"
            raise _bad(key, value, f"expected a list such as {ex}")
        if not value:
            raise _bad(key, value, "must not be empty")
        return tuple(from_toml(f"{key}[{i}]", v, dict(md, kind=sub)) for i, v in enumerate(value))
    if kind in DIMENSIONS:
        x = parse_quantity(value, kind, key)
        return check_number(key, x, md, kind, shown=value)
    if kind == "number":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            extra = " (dimensionless: a bare number, no unit, no quotes)" if isinstance(value, str) else ""
            raise _bad(key, value, f"expected a number, got {toml_type(value)}{extra}")
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise _bad(key, value, f"expected an integer, got {toml_type(value)}")
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise _bad(key, value, f"expected a string, got {toml_type(value)}")
        return value
    raise AssertionError(kind)


def to_toml(value, md):
    """An SI value -> what a job file writes (dimensional values as exact SI strings with their unit)."""
    kind = md["kind"]
    if value is None:
        return None
    if kind.startswith("list:"):
        return [to_toml(v, dict(md, kind=kind[5:])) for v in value]
    if kind in DIMENSIONS:
        return format_quantity(value, kind)
    return value


class Section:
    """A job-file table as a frozen dataclass: every key field checked against its metadata on construction,
    errors naming the key 'SECTION.field'. Subclasses set ``SECTION`` and add cross-checks in ``_check``."""

    SECTION = ""

    def _check_fields(self) -> None:
        for name, f in section_keys(type(self)).items():
            object.__setattr__(self, name, coerce_si(self.key(name), getattr(self, name), f.metadata))

    def __post_init__(self):
        self._check_fields()
        self._check()

    def _check(self) -> None:
        pass

    def key(self, name: str) -> str:
        return f"{self.SECTION}.{name}"

    def to_dict(self) -> dict:
        """TOML-ready dict: dimensional values as SI strings with units, None values left out."""
        out = {}
        for name, f in section_keys(type(self)).items():
            v = to_toml(getattr(self, name), f.metadata)
            if v is not None:
                out[name] = v
        return out


# =========================================================================================================
# reading
# =========================================================================================================
def unknown_key(key: str, name: str, choices, where: str) -> JobError:
    """'unknown key ... (did you mean ...?); allowed keys in WHERE are ...'."""
    close = difflib.get_close_matches(name, list(choices), n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    return JobError(key, f"unknown key '{key}'{hint}; allowed {where} are " + ", ".join(choices))


def read_table(section: str, table, metas: dict) -> dict:
    """The SI values of one TOML table ``[section]``; ``metas``: {key: key_meta}. Unknown keys, wrong types
    and units are JobErrors naming 'section.key'. Keys not in the table are not in the result."""
    if not isinstance(table, dict):
        raise _bad(section, table, f"expected a table [{section}], got {toml_type(table)}")
    values = {}
    for k, v in table.items():
        key = f"{section}.{k}"
        if k not in metas:
            raise unknown_key(key, k, list(metas), f"keys in [{section}]")
        values[k] = from_toml(key, v, metas[k])
    return values


def missing_key(section: str, name: str, md, table_present: bool) -> JobError:
    """The error of a required key that the job file does not give."""
    where = "" if table_present else f" (there is no [{section}] table)"
    kind = md["kind"]
    ex = f" such as '{DIMENSIONS[kind][2]}'" if kind in DIMENSIONS else ""
    return JobError(f"{section}.{name}", f"key '{section}.{name}' is missing{where}: {md['doc']}; give "
                    f"{_a(kind) if kind in DIMENSIONS else 'a ' + kind}{ex}")


_INDEXED = re.compile(r"^(\w+)\.(\w+)(?:\[(\d+)\])?$")


def as_written(exc: JobError, data: dict) -> JobError:
    """The same error, showing the value as the job file wrote it ('25 cm', not the SI '0.25 m')."""
    m = _INDEXED.match(exc.key or "")
    msg = str(exc)
    head = f"key '{exc.key}' = "
    if not m or not msg.startswith(head) or ": " not in msg[len(head):]:
        return exc
    sec, name, idx = m.groups()
    try:
        raw = data[sec][name]
        if idx is not None:
            raw = raw[int(idx)]
    except (KeyError, IndexError, TypeError):
        return exc
    rest = msg[len(head):]
    # the shown value ends at the first ': ' after it (values never contain ': ')
    reason = rest[rest.index(": ") + 2:]
    return type(exc)(exc.key, f"{head}{raw!r}: {reason}")


def read_toml(path) -> dict:
    """The parsed TOML of a job file. A folder, a file that is not UTF-8 or not TOML is an error naming the
    file (JobError with key ''; OSError when it cannot be read at all)."""
    p = Path(path)
    if p.is_dir():
        raise IsADirectoryError(f"{p}: is a folder, not a job file (give the .toml file in it)")
    raw = p.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise JobError("", f"{p}: not UTF-8 text (byte {raw[exc.start]:#04x} on line {line}): save the job file as "
                       "UTF-8") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise JobError("", f"{p}: not valid TOML: {exc}") from None


# =========================================================================================================
# writing
# =========================================================================================================
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"dumps_toml: {v!r} is not finite")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)     # JSON string escapes are TOML basic-string escapes
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if hasattr(v, "item") and not hasattr(v, "__len__"):     # a numpy scalar
        return _toml_value(v.item())
    raise ValueError(f"dumps_toml: cannot write {type(v).__name__} {v!r}")


def dumps_toml(data: dict, header: str = "") -> str:
    """TOML text of ``data``: its scalars and lists first, then one [table] per dict value (one level);
    None values are left out. ``header``: comment lines put first. tomllib.loads(dumps_toml(d)) == d."""
    out = [f"# {line}" if line else "#" for line in header.splitlines()]
    out += [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict) and v is not None]
    for k, v in data.items():
        if isinstance(v, dict):
            nested = [kk for kk, vv in v.items() if isinstance(vv, dict)]
            if nested:
                raise ValueError(f"dumps_toml: [{k}] holds tables {nested}: only one level is written")
            out += ["", f"[{k}]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items() if vv is not None]
    return "\n".join(out) + "\n"


# =========================================================================================================
# the schema as a table
# =========================================================================================================
def pretty_default(value, kind: str):
    """A default as a person would write it: '360 deg', '4e+08 Pa', [25.0, 50.0, 90.0]."""
    if value is None or kind not in DIMENSIONS:
        return list(value) if isinstance(value, tuple) else value
    if kind == "angle":
        return f"{math.degrees(value):.6g} deg"
    return f"{value:g} {DIMENSIONS[kind][1]}"


def schema_rows(sections: dict) -> dict:
    """{section: {key: {kind, default, doc}}} of dataclass sections ({name: Section subclass})."""
    out = {}
    for sec, cls in sections.items():
        rows = {}
        for name, f in section_keys(cls).items():
            default = "required" if f.default is MISSING else pretty_default(f.default, f.metadata["kind"])
            rows[name] = {"kind": f.metadata["kind"], "default": default, "doc": f.metadata["doc"]}
        out[sec] = rows
    return out


def _md_default(d) -> str:
    if d == "required":
        return "required"
    if d is None:
        return "—"
    if isinstance(d, str):
        return f'"{d}"'
    if isinstance(d, bool):
        return "true" if d else "false"
    if isinstance(d, list):
        return "[" + ", ".join(_md_default(x) for x in d) + "]"
    return f"{d:g}" if isinstance(d, float) else str(d)


def _md_kind(kind: str) -> str:
    if kind.startswith("list:"):
        sub = kind[5:]
        return "list of " + {"number": "numbers", "int": "integers", "str": "strings"}.get(sub, sub + "s")
    return {"str": "string", "int": "integer"}.get(kind, kind)


def schema_markdown(rows: dict, top_level=(("name", "string", "file name", "job name"),
                                            ("description", "string", '""', "free text"))) -> str:
    """The markdown table | key | kind | default | meaning | of ``schema_rows`` output, one row per key,
    the section in bold at its first key."""
    lines = ["| key | kind | default | meaning |", "|---|---|---|---|"]
    for name, kind, default, doc in top_level:
        lines.append(f"| `{name}` | {kind} | {default} | {doc} |")
    for sec, keys in rows.items():
        for i, (k, r) in enumerate(keys.items()):
            head = f"**[{sec}]** " if i == 0 else ""
            doc = r["doc"].replace("|", "\\|")
            lines.append(f"| {head}`{k}` | {_md_kind(r['kind'])} | {_md_default(r['default'])} | {doc} |")
    return "\n".join(lines) + "\n"
