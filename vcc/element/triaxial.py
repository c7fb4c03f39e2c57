"""The drained triaxial test of a DEM element (the seeds' calibration test): its public names in one place, its job
files (its command line: vcc.cli.triaxial).

The test lives in these modules (each says what it does): :mod:`vcc.element.spec` (TriaxialSpec),
:mod:`vcc.element.sample` (lattice, box walls, isotropic preparation), :mod:`vcc.element.run` (the model switch and
the drained compression; the test's conventions in its docstring), :mod:`vcc.element.kinematics` (grain rotations,
local strain, the shear band), :mod:`vcc.element.result` (TriaxialResult, CSV/HDF5/PNG), :mod:`vcc.element.series`
(the rotation series).
"""
from __future__ import annotations

import difflib
from dataclasses import dataclass
from pathlib import Path

from vcc.analysis.shape import ROTATION_PRESETS
from vcc.element.kinematics import (accumulate_rotation, compose_rotation, homogeneous_gradient,
                                    local_deviatoric_strain, rotation_angle)
from vcc.element.result import TriaxialResult
from vcc.element.run import build_simulation, run_triaxial
from vcc.element.sample import (Prepared, box_strains, mass_median_diameter, prepare,
                                principal_stresses, wall_stresses)
from vcc.element.series import plot_series, run_series, series_table
from vcc.element.spec import SERIES, TriaxialSpec, _is_int, _is_number
from vcc.units import JobError, parse_quantity

__all__ = ["TriaxialSpec", "TriaxialResult", "Prepared", "prepare", "build_simulation", "run_triaxial", "run_series",
           "series_table", "plot_series", "TriaxialJob", "TriaxialJobError", "load_job", "job_from_dict",
           "box_strains", "wall_stresses", "principal_stresses",
           "mass_median_diameter", "local_deviatoric_strain", "homogeneous_gradient", "accumulate_rotation",
           "compose_rotation", "rotation_angle", "SERIES"]


# =========================================================================================================
# job files
# =========================================================================================================
# section -> {key: (TriaxialSpec field, kind)}; kind: a vcc.chamber.job dimension, or 'number', 'int', 'str',
# 'number?' (a number or absent)
JOB_KEYS = {
    "sample": {"n_particles": ("n_particles", "int"), "d_min": ("d_min", "length"), "d_max": ("d_max", "length"),
               "gsd": ("gsd", "str"), "gsd_scale": ("gsd_scale", "number"), "density": ("density", "density"),
               "shape": ("shape", "str"), "aspect_ratio": ("aspect_ratio", "number"),
               "prep_friction": ("prep_friction", "number"), "seed": ("seed", "int")},
    "contact": {"E_mod": ("E_mod", "pressure"), "k_ratio": ("k_ratio", "number"), "friction": ("friction", "number"),
                "wall_friction": ("wall_friction", "number"), "local_damping": ("local_damping", "number")},
    "rotation": {"preset": ("rotation_preset", "str"), "mu_r": ("mu_r", "number"), "law_a": ("rolling_a", "number"),
                 "law_b": ("rolling_b", "number"), "size_correlation": ("size_correlation", "number"),
                 "kr_factor": ("kr_factor", "number")},
    "test": {"confining_stress": ("confining_stress", "pressure"), "inertial_number": ("inertial_number", "number"),
             "strain_rate": ("strain_rate", "rate"), "axial_strain_max": ("axial_strain_max", "number"),
             "n_records": ("n_records", "int"), "hold_steps": ("hold_steps", "int")},
    "band": {"strain_radius": ("strain_radius", "number"), "threshold": ("band_threshold", "number")},
    "run": {"dt_safety": ("dt_safety", "number"), "density_scale": ("density_scale", "number"),
            "servo_gain": ("servo_gain", "number"), "servo_trim": ("servo_trim", "number"),
            "stress_tolerance": ("stress_tolerance", "number"), "unbalanced_limit": ("unbalanced_limit", "number"),
            "max_prep_steps": ("max_prep_steps", "int")},
    "series": {"presets": (None, "list:str")},
}


class TriaxialJobError(ValueError):
    """A bad triaxial job file; ``key`` is the dotted key ('contact.friction')."""

    def __init__(self, key: str, message: str):
        super().__init__(message)
        self.key = key


@dataclass(frozen=True)
class TriaxialJob:
    """A triaxial job file: its name, the test, and the presets of ``vcc triaxial --series``."""

    name: str
    description: str
    spec: TriaxialSpec
    series: tuple = SERIES


def _job_value(key: str, value, kind: str):
    if kind == "int":
        if not _is_int(value):
            raise TriaxialJobError(key, f"key '{key}' = {value!r}: expected an integer")
        return int(value)
    if kind == "number":
        if not _is_number(value):
            raise TriaxialJobError(key, f"key '{key}' = {value!r}: expected a bare number (dimensionless)")
        return float(value)
    if kind == "str":
        if not isinstance(value, str):
            raise TriaxialJobError(key, f"key '{key}' = {value!r}: expected a string")
        return value
    if kind == "list:str":
        if not (isinstance(value, list) and value and all(isinstance(v, str) for v in value)):
            raise TriaxialJobError(key, f"key '{key}' = {value!r}: expected a non-empty list of strings")
        return tuple(value)
    try:
        return parse_quantity(value, kind, key)
    except JobError as exc:
        raise TriaxialJobError(key, str(exc)) from None


def job_from_dict(data: dict, source: str = "<dict>") -> TriaxialJob:
    """A TriaxialJob from parsed TOML; every error names its key."""
    kw, series = {}, SERIES
    name, description = data.get("name", Path(source).stem), data.get("description", "")
    for key in data:
        if key in ("name", "description"):
            if not isinstance(data[key], str):
                raise TriaxialJobError(key, f"key '{key}' = {data[key]!r}: expected a string")
            continue
        if key not in JOB_KEYS:
            close = difflib.get_close_matches(key, list(JOB_KEYS) + ["name", "description"], n=1)
            raise TriaxialJobError(key, f"key '{key}' is not allowed: sections are {sorted(JOB_KEYS)}"
                                   + (f" (did you mean '{close[0]}'?)" if close else ""))
        table = data[key]
        if not isinstance(table, dict):
            raise TriaxialJobError(key, f"key '{key}' = {table!r}: expected a table [{key}]")
        for sub, value in table.items():
            full = f"{key}.{sub}"
            if sub not in JOB_KEYS[key]:
                close = difflib.get_close_matches(sub, list(JOB_KEYS[key]), n=1)
                raise TriaxialJobError(full, f"key '{full}' is not allowed: [{key}] takes "
                                       f"{sorted(JOB_KEYS[key])}" + (f" (did you mean '{close[0]}'?)" if close else ""))
            target, kind = JOB_KEYS[key][sub]
            v = _job_value(full, value, kind)
            if target is None:
                bad = [p for p in v if p not in ROTATION_PRESETS]
                if bad:
                    raise TriaxialJobError(full, f"key '{full}' = {list(v)!r}: {bad} not among "
                                           f"{list(ROTATION_PRESETS)}")
                series = v
            else:
                kw[target] = v
    try:
        spec = TriaxialSpec(**kw)
    except ValueError as exc:
        msg = str(exc)
        field_name = msg.split(" ", 1)[0].split(".", 1)[-1]
        key = next((f"{sec}.{k}" for sec, t in JOB_KEYS.items() for k, (f, _) in t.items() if f == field_name),
                   field_name)
        raise TriaxialJobError(key, f"key '{key}': {msg}") from None
    return TriaxialJob(name=name, description=description, spec=spec, series=series)


def load_job(path) -> TriaxialJob:
    """Read a triaxial job file (TOML; see jobs/triaxial_ticino.toml)."""
    from vcc.schema import read_toml   # (this job loader moves to vcc.element.job, issue #11)
    from vcc.units import JobError
    path = Path(path)
    try:
        data = read_toml(path)
    except JobError as exc:
        raise TriaxialJobError("<file>", str(exc)) from None
    return job_from_dict(data, source=str(path))
