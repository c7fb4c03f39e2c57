"""The triaxial job file (``vcc triaxial JOB``): TOML -> :class:`TriaxialJob` (a TriaxialSpec and the series).

The same machinery as the chamber job (vcc.chamber.job): the keys' metadata, unit parsing and errors of
vcc.schema and vcc.units. A job file has ``name``, ``description`` and the tables of ``JOB_KEYS``; each key sets
one field of :class:`vcc.element.spec.TriaxialSpec` (``[series] presets``: the cases of ``vcc triaxial
--series``). Defaults and bounds live in TriaxialSpec, which checks itself on construction: an error of the spec
is reported under the job key that set the field (``key 'contact.friction': TriaxialSpec.friction = -0.2 is
not allowed: ...``). Every error is a :class:`TriaxialJobError` (a vcc.units.JobError) with the key.
``job_dict``/``dumps_job`` write a job back (the one TOML writer, vcc.schema.dumps_toml):
``loads_job(dumps_job(job)) == job``.
"""
from __future__ import annotations

import tomllib
from dataclasses import MISSING, dataclass, fields
from pathlib import Path

from vcc.analysis.shape import ROTATION_PRESETS
from vcc.element.spec import SERIES, TriaxialSpec
from vcc.schema import dumps_toml, key_meta, pretty_default, read_table, read_toml, to_toml, toml_type, unknown_key
from vcc.units import JobError

__all__ = ["JOB_KEYS", "TriaxialJob", "TriaxialJobError", "job_from_dict", "loads_job", "load_job", "job_dict",
           "dumps_job", "SCHEMA"]


def _k(field_name, kind, doc):
    return field_name, key_meta(kind, doc=doc)


# section -> {key: (TriaxialSpec field, key metadata)}; the field None: [series] presets (not in the spec)
JOB_KEYS = {
    "sample": {
        "n_particles": _k("n_particles", "int", "number of grains [-]"),
        "d_min": _k("d_min", "length", "smallest diameter of the uniform grading [m]"),
        "d_max": _k("d_max", "length", "largest diameter of the uniform grading [m]"),
        "gsd": _k("gsd", "str", "a named grading instead of the uniform one: 'ticino_ts4'"),
        "gsd_scale": _k("gsd_scale", "number", "the named grading's sizes times this [-]"),
        "density": _k("density", "density", "grain density [kg/m^3]"),
        "shape": _k("shape", "str", "sample shape: 'prism' (a box of six servo walls)"),
        "boundary": _k("boundary", "str", "'walls' (six rigid servo walls, the seeds' box) or 'periodic' (a "
                       "stress-controlled periodic cell, no walls)"),
        "aspect_ratio": _k("aspect_ratio", "number", "initial height / width of the box [-]"),
        "prep_friction": _k("prep_friction", "number", "sliding friction while the sample is made [-]"),
        "seed": _k("seed", "int", "random seed of the sample [-]"),
    },
    "contact": {
        "E_mod": _k("E_mod", "pressure", "PFC effective modulus [Pa]"),
        "k_ratio": _k("k_ratio", "number", "k_n / k_s [-]"),
        "friction": _k("friction", "number", "sliding friction of the shearing stage [-]"),
        "wall_friction": _k("wall_friction", "number", "grain-wall friction [-] (frictionless walls)"),
        "local_damping": _k("local_damping", "number", "PFC local damping, every stage [-]"),
    },
    "rotation": {
        "preset": _k("rotation_preset", "str", "rotation case: free, fixed, single_low, single_high, "
                     "variable_low, variable_high"),
        "mu_r": _k("mu_r", "number", "one rolling friction for every grain [-]: overrides the preset"),
        "law_a": _k("rolling_a", "number", "mu_r = a psi^b: a [-]"),
        "law_b": _k("rolling_b", "number", "mu_r = a psi^b: b [-]"),
        "size_correlation": _k("size_correlation", "number", "rank correlation of psi with grain volume [-]"),
        "kr_factor": _k("kr_factor", "number", "rolling stiffness k_r = kr_factor k_s Rbar^2 [-]"),
    },
    "test": {
        "confining_stress": _k("confining_stress", "pressure", "p0 = sigma3 [Pa]"),
        "inertial_number": _k("inertial_number", "number", "target inertial number at the start of shearing [-]"),
        "strain_rate": _k("strain_rate", "rate", "axial strain rate [1/s]: overrides inertial_number"),
        "axial_strain_max": _k("axial_strain_max", "number", "end of the test [-]"),
        "n_records": _k("n_records", "int", "records along the shearing [-]"),
        "hold_steps": _k("hold_steps", "int", "steps at p0 after the model switch [-]"),
    },
    "band": {
        "strain_radius": _k("strain_radius", "number", "neighbourhood radius of the local strain [d50]"),
        "threshold": _k("band_threshold", "number", "local deviatoric strain of the shear band [-]"),
    },
    "run": {
        "dt_safety": _k("dt_safety", "number", "time step / critical time step [-]"),
        "density_scale": _k("density_scale", "number", "masses and inertias times this [-]"),
        "servo_gain": _k("servo_gain", "number", "PFC servo alpha [-]"),
        "servo_trim": _k("servo_trim", "number", "integral action of the lateral servos while shearing [1/step]"),
        "stress_tolerance": _k("stress_tolerance", "number", "isotropic state: every wall within this of p0 [-]"),
        "unbalanced_limit": _k("unbalanced_limit", "number", "isotropic state: unbalanced-force ratio below this [-]"),
        "max_prep_steps": _k("max_prep_steps", "int", "give up making the sample after this many steps [-]"),
    },
    "series": {
        "presets": _k(None, "list:str", "the rotation cases of vcc triaxial --series"),
    },
}
_TOP_LEVEL = ("name", "description") + tuple(JOB_KEYS)
_KEY_OF_FIELD = {f: f"{sec}.{k}" for sec, t in JOB_KEYS.items() for k, (f, _) in t.items() if f is not None}


def _schema() -> dict:
    """{section: {key: {kind, default, doc}}} (the defaults are TriaxialSpec's), as vcc.schema.schema_rows."""
    defaults = {f.name: f.default for f in fields(TriaxialSpec) if f.default is not MISSING}
    out = {}
    for sec, keys in JOB_KEYS.items():
        out[sec] = {}
        for k, (f, md) in keys.items():
            d = defaults.get(f) if f is not None else SERIES
            out[sec][k] = {"kind": md["kind"], "default": pretty_default(d, md["kind"]), "doc": md["doc"]}
    return out


SCHEMA: dict[str, dict[str, dict]] = _schema()


class TriaxialJobError(JobError):
    """A bad triaxial job file; ``key`` is the dotted key ('contact.friction')."""


@dataclass(frozen=True)
class TriaxialJob:
    """A triaxial job file: its name, the test, and the presets of ``vcc triaxial --series``."""

    name: str
    description: str
    spec: TriaxialSpec
    series: tuple = SERIES


def _from_dict(data: dict, source: str) -> TriaxialJob:
    if not isinstance(data, dict):
        raise TriaxialJobError("", f"a job is a TOML table, got {toml_type(data)}")
    if "chamber" in data and "sample" not in data:
        raise TriaxialJobError("chamber", "this is a chamber job ([chamber], no [sample]): run it with `vcc run "
                               "JOB` (vcc.chamber.job.load_job), not as a triaxial job")
    kw, series = {}, SERIES
    name, description = data.get("name", Path(source).stem), data.get("description", "")
    for key in ("name", "description"):
        if key in data and not isinstance(data[key], str):
            raise TriaxialJobError(key, f"key '{key}' = {data[key]!r}: expected a string, got {toml_type(data[key])}")
    for sec in data:
        if sec in ("name", "description"):
            continue
        if sec not in JOB_KEYS:
            raise unknown_key(sec, sec, _TOP_LEVEL, "top-level keys")
        values = read_table(sec, data[sec], {k: md for k, (_, md) in JOB_KEYS[sec].items()})
        for k, v in values.items():
            target, md = JOB_KEYS[sec][k]
            if target is None:
                bad = [p for p in v if p not in ROTATION_PRESETS]
                if bad:
                    raise TriaxialJobError(f"{sec}.{k}", f"key '{sec}.{k}' = {list(v)!r}: {bad} not among "
                                           f"{list(ROTATION_PRESETS)}")
                series = v
            else:
                kw[target] = float(v) if md["kind"] == "number" else v
    try:
        spec = TriaxialSpec(**kw)
    except ValueError as exc:          # the spec's own check: reported under the job key that set the field
        msg = str(exc)
        field_name = msg.split(" ", 1)[0].split(".", 1)[-1]
        key = _KEY_OF_FIELD.get(field_name, field_name)
        raise TriaxialJobError(key, f"key '{key}': {msg}") from None
    return TriaxialJob(name=name, description=description, spec=spec, series=series)


def job_from_dict(data: dict, source: str = "<dict>") -> TriaxialJob:
    """A TriaxialJob from parsed TOML; every error is a TriaxialJobError naming its key."""
    try:
        return _from_dict(data, source)
    except TriaxialJobError:
        raise
    except JobError as exc:
        raise TriaxialJobError(exc.key, str(exc)) from None


def loads_job(text: str, source: str = "<string>") -> TriaxialJob:
    """A TriaxialJob from TOML text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TriaxialJobError("", f"{source}: not valid TOML: {exc}") from None
    return job_from_dict(data, source=source)


def load_job(path) -> TriaxialJob:
    """Read a triaxial job file (TOML; see jobs/triaxial_ticino.toml). A folder, a non-UTF-8 or non-TOML file is
    an error naming the file."""
    path = Path(path)
    try:
        data = read_toml(path)
    except JobError as exc:
        raise TriaxialJobError(exc.key, str(exc)) from None
    return job_from_dict(data, source=str(path))


def job_dict(spec, name: str, description: str = "", series=None) -> dict:
    """A ``vcc triaxial`` job as a TOML-ready dict with the values of ``spec`` (a TriaxialSpec, or any object
    with some of its fields: the others are left out); dimensional values as exact SI strings with units."""
    out = {"name": name, "description": description}
    for sec, keys in JOB_KEYS.items():
        tab = {}
        for key, (fname, md) in keys.items():
            if fname is None:
                v = series
            elif hasattr(spec, fname):
                v = getattr(spec, fname)
            else:
                continue
            if v is None:
                continue
            if md["kind"] == "number":
                v = float(v)
            elif md["kind"] == "int":
                v = int(v)
            elif md["kind"].startswith("list:"):
                v = list(v)
            tab[key] = to_toml(v, md)
        if tab:
            out[sec] = tab
    return out


def dumps_job(job: TriaxialJob) -> str:
    """The job as TOML text; loads_job(dumps_job(job)) == job."""
    return dumps_toml(job_dict(job.spec, job.name, job.description, job.series))
