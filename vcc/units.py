"""Quantities with units: the one unit parser of every input (job files, measured data, element tests).

A dimensional value is a string: a number, a space (optional) and a unit, e.g. ``"1.2 m"``, ``"35.6 mm"``,
``"122 kPa"``, ``"0.1 m/s"``, ``"2500 kg/m^3"``, ``"3e6 N/m"``, ``"60 deg"``. ``parse_quantity`` converts it
to SI (m, kg, s, Pa, N/m, rad). Units: m g s N Pa bar rad deg (also °) min h, with prefixes G M k c m u/µ n
(not on deg, min, h), combined with ``*``, ``·``, a space or ``/`` (each ``/`` divides the factor right after
it) and powers ``^n``, ``**n``, ``²``, ``³``. Errors are ``JobError`` (a ValueError) naming the key.
"""
from __future__ import annotations

import difflib
import math
import re

__all__ = ["JobError", "parse_quantity", "format_quantity", "DIMENSIONS", "FIELD_UNITS"]

# SI units of the named fields on the (r, z) grid (vcc.analysis.fields) and in their VTK/plot output
FIELD_UNITS = {"sigma_rr": "Pa", "sigma_tt": "Pa", "sigma_zz": "Pa", "sigma_rz": "Pa", "sigma_zr": "Pa",
               "sigma_mean": "Pa", "porosity": "-", "coordination": "-", "coordination_walls": "-", "particles": "-",
               "rotation": "rad", "cell_volume": "m^3"}


class JobError(ValueError):
    """Invalid job input. ``key`` is the full dotted key ('chamber.diameter', 'zones.outer_radii[1]')."""

    def __init__(self, key: str, message: str):
        super().__init__(message)
        self.key = key


def _bad(key: str, value, reason: str) -> JobError:
    return JobError(key, f"key '{key}' = {value!r}: {reason}")


# =========================================================================================================
# units
# =========================================================================================================
# exponents of (length, mass, time, angle)
DIMENSIONS: dict[str, tuple[tuple[int, int, int, int], str, str]] = {
    # name: (exponents, SI unit written by format_quantity, example for messages)
    "length": ((1, 0, 0, 0), "m", "1.2 m"),
    "pressure": ((-1, 1, -2, 0), "Pa", "122 kPa"),
    "velocity": ((1, 0, -1, 0), "m/s", "0.1 m/s"),
    "density": ((-3, 1, 0, 0), "kg/m^3", "2500 kg/m^3"),
    "stiffness": ((0, 1, -2, 0), "N/m", "3e6 N/m"),
    "angle": ((0, 0, 0, 1), "rad", "60 deg"),
    "time": ((0, 0, 1, 0), "s", "0.001 s"),
    "rate": ((0, 0, -1, 0), "1/s", "10 1/s"),
    "acceleration": ((1, 0, -2, 0), "m/s^2", "9.81 m/s^2"),
}
# names for units of other dimensions, to say what a wrong unit is
_OTHER_DIMENSIONS = {
    (0, 0, 0, 0): "dimensionless",
    (0, 1, 0, 0): "mass",
    (1, 1, -2, 0): "force",
    (-2, 1, -2, 0): "unit weight",
    (2, 0, 0, 0): "area",
    (3, 0, 0, 0): "volume",
}

# symbol: (numerator, denominator, exponents, prefix allowed). value_SI = value * num / den, so that
# '35.6 mm' -> 35.6 / 1000 == 0.0356 exactly as Python writes it.
_BASE_UNITS = {
    "m": (1.0, 1.0, (1, 0, 0, 0), True),
    "g": (1.0, 1000.0, (0, 1, 0, 0), True),
    "s": (1.0, 1.0, (0, 0, 1, 0), True),
    "N": (1.0, 1.0, (1, 1, -2, 0), True),
    "Pa": (1.0, 1.0, (-1, 1, -2, 0), True),
    "bar": (1.0e5, 1.0, (-1, 1, -2, 0), True),
    "rad": (1.0, 1.0, (0, 0, 0, 1), True),
    "deg": (math.pi, 180.0, (0, 0, 0, 1), False),
    "°": (math.pi, 180.0, (0, 0, 0, 1), False),
    "min": (60.0, 1.0, (0, 0, 1, 0), False),
    "h": (3600.0, 1.0, (0, 0, 1, 0), False),
    "1": (1.0, 1.0, (0, 0, 0, 0), False),
}
_PREFIXES = {"G": (1e9, 1.0), "M": (1e6, 1.0), "k": (1e3, 1.0), "c": (1.0, 1e2), "m": (1.0, 1e3),
             "u": (1.0, 1e6), "µ": (1.0, 1e6), "μ": (1.0, 1e6), "n": (1.0, 1e9)}
_NUMBER = re.compile(r"\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*(.*?)\s*$")
_FACTOR = re.compile(r"\s*([*/·⋅]?)\s*(1|[A-Za-zµμ°]+)(?:\s*(?:\^|\*\*)\s*([+-]?\d+)|([²³]))?\s*")


def _unit(expr: str):
    """(numerator, denominator, exponents) of a unit expression; ValueError with the reason."""
    num, den, dims = 1.0, 1.0, [0, 0, 0, 0]
    pos, first = 0, True
    while pos < len(expr):
        m = _FACTOR.match(expr, pos)
        if not m or m.end() == pos:
            raise ValueError(f"cannot read unit {expr!r} at {expr[pos:]!r}")
        sep, sym, power, sup = m.groups()
        if first and sep in ("*", "·", "⋅"):
            raise ValueError(f"cannot read unit {expr!r}")
        first = False
        p = int(power) if power is not None else ({"²": 2, "³": 3}[sup] if sup else 1)
        if sep == "/":
            p = -p
        if sym in _BASE_UNITS:
            n, d, e, _ = _BASE_UNITS[sym]
        elif len(sym) > 1 and sym[0] in _PREFIXES and sym[1:] in _BASE_UNITS and _BASE_UNITS[sym[1:]][3]:
            pn, pd = _PREFIXES[sym[0]]
            n0, d0, e, _ = _BASE_UNITS[sym[1:]]
            n, d = pn * n0, pd * d0
        else:
            known = sorted(set(_BASE_UNITS) | {p + b for p in "GMkcmu" for b, v in _BASE_UNITS.items() if v[3]})
            close = [k for k in known if k.lower() == sym.lower()] or difflib.get_close_matches(sym, known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"unknown unit {sym!r}{hint}")
        if p > 0:
            num, den = num * n**p, den * d**p
        else:
            num, den = num * d**-p, den * n**-p
        for i in range(4):
            dims[i] += p * e[i]
        pos = m.end()
    return num, den, tuple(dims)


def _dimension_name(exps) -> str:
    for name, (e, _, _) in DIMENSIONS.items():
        if e == exps:
            return name
    if exps in _OTHER_DIMENSIONS:
        return _OTHER_DIMENSIONS[exps]
    return "unit of " + " ".join(f"{s}^{p}" for s, p in zip(("m", "kg", "s", "rad"), exps) if p)


def _a(name: str) -> str:
    return ("an " if name[0] in "aeiou" else "a ") + name


def parse_quantity(value, kind: str, key: str = "value") -> float:
    """SI value [m, kg, s, Pa, N/m, rad, ...] of ``value`` (a string like '35.6 mm') of dimension ``kind``.

    kind: one of DIMENSIONS ('length', 'pressure', 'velocity', 'density', 'stiffness', 'angle', 'time',
    'rate'). Raises JobError naming ``key`` for a bare number (missing unit), a unit of another dimension,
    an unknown unit, a non-string or a non-finite number.
    """
    exps, _, example = DIMENSIONS[kind]
    want = f"expected {_a(kind)} such as '{example}'"
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise _bad(key, value, f"expected a string with a unit, {want}")
    if isinstance(value, (int, float)):
        raise _bad(key, value, f"missing unit, {want}")
    m = _NUMBER.fullmatch(value)
    if not m:
        raise _bad(key, value, f"cannot read a number and a unit, {want}")
    number, unit = m.groups()
    if not unit:
        raise _bad(key, value, f"missing unit, {want}")
    try:
        num, den, dims = _unit(unit)
    except ValueError as exc:
        raise _bad(key, value, f"{exc}, {want}") from None
    if dims != exps:
        raise _bad(key, value, f"unit {unit!r} is {_a(_dimension_name(dims))}, {want}")
    x = float(number) * num / den
    if not math.isfinite(x):
        raise _bad(key, value, f"must be finite, {want}")
    return x


def format_quantity(value: float, kind: str) -> str:
    """'<repr of the SI value> <SI unit>': parse_quantity gives ``value`` back exactly."""
    return f"{float(value)!r} {DIMENSIONS[kind][1]}"
