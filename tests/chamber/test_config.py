"""Job files (vcc.chamber.job), their cost estimate (vcc.chamber.estimate) and ``vcc check``: fast, no particle is made
(except one test that samples radii only, to check the particle count estimate)."""
from __future__ import annotations

import math
import os
import subprocess
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

import pytest

import scaling
from vcc.chamber import job as C
from vcc.chamber import estimate as E

from harness import REPO  # noqa: E402
JOBS = REPO / "jobs"
SHIPPED = sorted(p for p in JOBS.glob("*.toml") if not p.stem.startswith("triaxial_"))   # chamber jobs
ENEL = [f"enel_ismes_{bc}_{s}" for bc in ("bc1", "bc3") for s in (122, 212, 313)]
ENV = dict(os.environ, PYTHONPATH=str(REPO))

MINIMAL = """\
[chamber]
diameter = "1.2 m"
height = "1.0 m"
[sand]
porosity = 0.375
[boundary]
bc = "BC1"
sigma_v = "122 kPa"
sigma_h = "54 kPa"
[cone]
depth = "0.7 m"
"""


def load_text(text, tmp_path=None):
    return C.loads_job(text, base_dir=tmp_path)


def with_line(section: str, line: str, text: str = MINIMAL) -> str:
    """MINIMAL with ``line`` added to [section] (a new table at the end if absent)."""
    head = f"[{section}]\n"
    if head in text:
        return text.replace(head, head + line + "\n", 1)
    return text + head + line + "\n"


def raises_key(text_or_callable, *parts):
    with pytest.raises(ValueError) as e:
        if callable(text_or_callable):
            text_or_callable()
        else:
            load_text(text_or_callable)
    msg = str(e.value)
    for p in parts:
        assert p in msg, f"{p!r} not in {msg!r}"
    return e.value


# ----------------------------------------------------------------------------------------------- units
@pytest.mark.parametrize("text, kind, si", [
    ("35.6 mm", "length", 0.0356),
    ("1.2 m", "length", 1.2),
    ("100 cm", "length", 1.0),
    ("122 kPa", "pressure", 122e3),
    ("4e8 Pa", "pressure", 4e8),
    ("0.3 MPa", "pressure", 3e5),
    ("1.22 bar", "pressure", 1.22e5),
    ("60 deg", "angle", math.pi / 3),
    ("360 deg", "angle", 2 * math.pi),
    ("1.5 rad", "angle", 1.5),
    ("0.1 m/s", "velocity", 0.1),
    ("10 cm/s", "velocity", 0.1),
    ("2500 kg/m^3", "density", 2500.0),
    ("2.5 g/cm^3", "density", 2500.0),
    ("2500 kg m^-3", "density", 2500.0),
    ("2500 kg/m³", "density", 2500.0),
    ("3e6 N/m", "stiffness", 3e6),
    ("3 MN/m", "stiffness", 3e6),
    ("2 ms", "time", 2e-3),
    ("10 1/s", "rate", 10.0),
    ("10 s^-1", "rate", 10.0),
])
def test_parse_quantity(text, kind, si):
    assert C.parse_quantity(text, kind, "k") == pytest.approx(si, rel=1e-12)


def test_unit_exact_values_and_round_trip():
    assert C.parse_quantity("35.6 mm", "length") == 0.0356
    assert C.parse_quantity("122 kPa", "pressure") == 122e3
    assert C.parse_quantity("60 deg", "angle") == pytest.approx(math.pi / 3, rel=1e-15)
    for text, kind in (("35.6 mm", "length"), ("122 kPa", "pressure"), ("60 deg", "angle"),
                       ("2500 kg/m^3", "density"), ("0.1 m/s", "velocity"), ("3e6 N/m", "stiffness")):
        v = C.parse_quantity(text, kind)
        assert C.parse_quantity(C.format_quantity(v, kind), kind) == v


@pytest.mark.parametrize("value, kind, parts", [
    (1.2, "length", ["key 'k' = 1.2: missing unit", "expected a length such as '1.2 m'"]),
    ("1.2", "length", ["missing unit", "a length"]),
    ("1.2 kPa", "length", ["'kPa' is a pressure", "expected a length"]),
    ("122 kN/m^3", "density", ["unit weight", "expected a density such as '2500 kg/m^3'"]),
    ("60", "angle", ["missing unit", "an angle such as '60 deg'"]),
    ("1.2 furlong", "length", ["unknown unit 'furlong'"]),
    ("122 KPa", "pressure", ["unknown unit 'KPa'", "did you mean 'kPa'"]),
    ("m 1.2", "length", ["cannot read"]),
    (True, "length", ["expected a string"]),
    ("1e999 m", "length", ["finite"]),
])
def test_parse_quantity_errors_name_the_key(value, kind, parts):
    raises_key(lambda: C.parse_quantity(value, kind, "k"), *parts)


# ----------------------------------------------------------------------------------------------- shipped jobs
def test_shipped_jobs_are_there():
    names = {p.stem for p in SHIPPED}
    assert set(ENEL) | {"small_chamber"} <= names


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_job_loads_and_checks(path):
    job = C.load_job(path)
    assert job.name == path.stem
    est = E.estimate(job)
    assert est.particles > 1000
    assert 0 < est.dt < est.dt_critical
    assert est.seconds > 0 and est.memory_bytes > est.particles * 100
    # the echo reloads to the same job and is plain TOML data
    d = job.to_dict()
    assert C.job_from_dict(d) == job
    _assert_toml_data(d)


def _assert_toml_data(obj):
    if isinstance(obj, dict):
        for k, v in obj.items():
            assert isinstance(k, str)
            _assert_toml_data(v)
    elif isinstance(obj, list):
        for v in obj:
            _assert_toml_data(v)
    else:
        assert isinstance(obj, (str, int, float)) and not isinstance(obj, bool), obj


@pytest.mark.parametrize("name", ENEL)
def test_enel_ismes_cases_match_the_reference(name):
    job = C.load_job(JOBS / f"{name}.toml")
    bc, sv = name.split("_")[2:]
    sh = {"122": 54, "212": 88, "313": 133}[sv]
    assert job.boundary.bc == bc.upper()
    assert job.boundary.sigma_v == float(sv) * 1e3 and job.boundary.sigma_h == sh * 1e3
    assert (job.chamber.diameter, job.chamber.height) == (1.2, 1.0)
    assert job.cone.diameter == 0.0356 and job.cone.apex_angle == pytest.approx(math.pi / 3)
    assert job.cone.kn == job.cone.ks == 3e6 and job.cone.velocity == 0.1
    assert job.zones.factors == (25.0, 50.0, 90.0)
    assert (job.contact.E_mod, job.contact.k_ratio, job.contact.friction, job.contact.local_damping) == \
        (4e8, 2.0, 0.6, 0.7)
    assert job.sand.density == 2500.0 and job.sand.porosity == 0.375
    assert job.report.rd == pytest.approx(33.7, abs=0.05)
    assert job.report.warnings == ()


def test_small_chamber_file_equals_embedded_job():
    assert C.load_job(JOBS / "small_chamber.toml") == C.embedded_small_job()


def test_small_chamber_is_small_and_quick_on_two_cores():
    est = E.estimate(C.embedded_small_job(), ranks=2)
    assert 5_000 <= est.particles <= 12_000         # 11,183: 9,130 + the graded x13/x28 step's finer grains
    assert est.consolidation_seconds < 300          # "a few minutes" on this 2-core machine, by the estimate
    assert est.tip_grains >= 10


# ----------------------------------------------------------------------------------------------- the estimate
def test_full_size_bc1_particle_count():
    """53,338 particles in the sharp zones: 20,684 (x25, r < 0.1 m) + 20,684 (x50, 0.1-0.3 m) + 11,970 (x90,
    0.3-0.6 m). The x2 and x1.8 steps graded in x1.26 and x1.22 steps (zones.transition_ratio 1.26, sub-zones
    one D50 thick on the coarse side: x31.5 over 0.1-0.117 m, x39.7 to 0.138 m, x60.8 over 0.3-0.332 m, x74.0
    to 0.371 m) add 4,190 and 3,003: 60,530."""
    job = C.load_job(JOBS / "enel_ismes_bc1_122.toml")
    est = E.estimate(job)
    assert 1e4 <= est.particles <= 1e5
    assert est.particles == pytest.approx(60_530, rel=0.01)
    assert [round(z.particles) for z in est.zones] == pytest.approx([20_684, 24_874, 14_973], rel=0.01)
    # by hand: the zone's count is its volume x (1 - n) over the mean grain volume of each part's scaled GSD
    gsd, h, n = job.sand.distribution.normalised(), job.chamber.height, job.sand.target_porosity
    parts = [(0.1, 0.1 + 0.53e-3 * 50 / 2 ** (2 / 3), 50 / 2 ** (2 / 3)),
             (0.1 + 0.53e-3 * 50 / 2 ** (2 / 3), 0.1 + 0.53e-3 * (50 / 2 ** (2 / 3) + 50 / 2 ** (1 / 3)),
              50 / 2 ** (1 / 3)),
             (0.1 + 0.53e-3 * (50 / 2 ** (2 / 3) + 50 / 2 ** (1 / 3)), 0.3, 50.0)]
    zone1 = sum(math.pi * (b * b - a * a) * h * (1 - n) / gsd.scaled(f).mean_particle_volume() for a, b, f in parts)
    assert est.zones[1].particles == pytest.approx(zone1, rel=1e-3)
    # what the specimen sampler actually draws (radii only, no positions)
    sample = scaling.sample_specimen_radii(job.sand.distribution, job.graded_zones().zones, job.chamber.height,
                                           job.sand.target_porosity, rng=0)
    assert len(sample.radii) == pytest.approx(est.particles, rel=0.02)


def test_estimate_arithmetic():
    job = C.load_job(JOBS / "enel_ismes_bc1_122.toml")
    one = E.estimate(job)
    two = E.estimate(job, rate=E.DEFAULT_RATE / 2, ranks=4)
    assert two.seconds == pytest.approx(one.seconds / 2)
    assert one.penetration_steps == math.ceil(0.7 / 0.1 / one.dt)
    assert one.seconds == pytest.approx(one.steps * one.particles / E.DEFAULT_RATE)
    assert one.memory_bytes == pytest.approx(one.particles * 1e3 + E.BASE_BYTES_PER_RANK)
    assert one.wave_speed == pytest.approx(math.sqrt(1.5 * 4e8 / 2500))
    # dt is the smaller of the grain and grain-cone critical steps on the smallest grain, times dt_safety:
    # the smallest grain the specimen will have (drawn as generation draws it), at most 0.1 % above the
    # finest zone's smallest diameter 0.3 mm x 25
    from vcc.chamber.prepare import specimen_spec
    from vcc.chamber.specimen import specimen_radii
    r = float(specimen_radii(specimen_spec(job)).min())
    assert r == pytest.approx(0.5 * 0.3e-3 * 25, rel=1e-3) and r >= 0.5 * 0.3e-3 * 25
    m = 2500 * 4 / 3 * math.pi * r**3
    dt_cone = min(math.sqrt(m / 3e6), math.sqrt(0.4 * m / 3e6))
    dt_grain = job.contact_model().critical_time_step(m, r, 0.5 * 0.9e-3 * 90, 0.4 * m * r * r, 2500)
    assert one.dt_critical == pytest.approx(min(dt_cone, dt_grain))
    assert job.run.dt_safety == 0.5                     # the dt study's default (studies/dt_safety)
    assert one.dt == pytest.approx(0.5 * one.dt_critical)
    with pytest.raises(ValueError, match="rate"):
        E.estimate(job, rate=0)
    with pytest.raises(ValueError, match="ranks"):
        E.estimate(job, ranks=0)


def test_sector_scales_the_count():
    full = C.loads_job(MINIMAL)
    half = C.loads_job(with_line("chamber", 'sector = "180 deg"'))
    quarter = C.loads_job(with_line("chamber", 'sector = "90 deg"'))
    n = E.estimate(full).particles
    assert E.estimate(half).particles == pytest.approx(n / 2, abs=1)
    assert E.estimate(quarter).particles == pytest.approx(n / 4, abs=1)
    raises_key(with_line("chamber", 'sector = "45 deg"'), "chamber.sector", "'360 deg', '180 deg', '90 deg'")


# ----------------------------------------------------------------------------------------------- errors
def test_unknown_key_names_key_and_allowed():
    e = raises_key(with_line("chamber", 'diamter = "1.2 m"'), "unknown key 'chamber.diamter'",
                   "did you mean 'diameter'", "allowed keys in [chamber] are diameter, height, sector")
    assert e.key == "chamber.diamter"
    raises_key(MINIMAL + "[chambre]\n", "unknown key 'chambre'", "allowed top-level keys", "chamber")
    raises_key(with_line("cone", 'speed = "0.1 m/s"'), "cone.speed", "velocity")


@pytest.mark.parametrize("section, line, parts", [
    ("boundary", "rings = 2.5", ["key 'boundary.rings' = 2.5", "expected an integer"]),
    ("boundary", "rings = true", ["boundary.rings", "integer"]),
    ("contact", 'friction = "0.6"', ["key 'contact.friction' = '0.6'", "expected a number", "a string"]),
    ("contact", "friction = [0.6]", ["contact.friction", "expected a number"]),
    ("zones", "factors = 25", ["zones.factors", "expected a list"]),
    ("zones", 'factors = [25, "50", 90]', ["zones.factors[1]", "expected a number"]),
    ("shape", "rotation = 3", ["shape.rotation", "expected a string"]),
    ("shape", 'rotation = "spinning"', ["shape.rotation", "'free', 'fixed', 'resisted'"]),
    ("run", "seed = 1.0", ["run.seed", "integer"]),
])
def test_wrong_type_names_key_value_and_type(section, line, parts):
    raises_key(with_line(section, line), *parts)


def test_wrong_type_for_a_table():
    raises_key('sand = "ticino"\n' + MINIMAL.replace("[sand]\nporosity = 0.375\n", ""), "key 'sand'",
               "expected a table [sand]")


def test_missing_unit_names_key():
    e = raises_key(MINIMAL.replace('diameter = "1.2 m"', "diameter = 1.2"),
                   "key 'chamber.diameter' = 1.2: missing unit, expected a length such as '1.2 m'")
    assert e.key == "chamber.diameter"
    raises_key(MINIMAL.replace('"122 kPa"', "122000"), "boundary.sigma_v", "missing unit", "a pressure")
    raises_key(with_line("cone", "apex_angle = 60"), "cone.apex_angle", "missing unit", "'60 deg'")
    raises_key(with_line("zones", 'outer_radii = ["0.1 m", 0.3, "0.6 m"]'), "zones.outer_radii[1]",
               "missing unit")


def test_wrong_dimension_unit_names_key():
    raises_key(MINIMAL.replace('diameter = "1.2 m"', 'diameter = "1.2 kPa"'),
               "key 'chamber.diameter' = '1.2 kPa'", "is a pressure", "expected a length")
    raises_key(with_line("cone", 'velocity = "0.1 m"'), "cone.velocity", "is a length", "a velocity")
    raises_key(with_line("sand", 'density = "25 kN/m^3"'), "sand.density", "unit weight", "a density")
    raises_key(with_line("cone", 'kn = "3e6 N"'), "cone.kn", "is a force", "a stiffness")


def test_missing_required_key_and_table():
    raises_key(MINIMAL.replace('sigma_v = "122 kPa"\n', ""), "key 'boundary.sigma_v' is missing", "a pressure")
    raises_key(MINIMAL.replace('[cone]\ndepth = "0.7 m"\n', ""), "cone.depth", "no [cone] table")
    raises_key(MINIMAL.replace("[sand]\nporosity = 0.375\n", ""), "sand.porosity", "sand.relative_density")


def test_cone_wider_than_fine_zone_names_key():
    e = raises_key(with_line("cone", 'diameter = "25 cm"'), "key 'cone.diameter' = '25 cm'",
                   "wider than the fine zone", "zones.outer_radii[0] = 0.1 m")
    assert e.key == "cone.diameter"
    # the same from dataclasses
    raises_key(lambda: C.Job(chamber=C.Chamber(1.2, 1.0), boundary=C.Boundary("BC1", 122e3, 54e3),
                             cone=C.Cone(depth=0.5, diameter=0.2)), "cone.diameter", "fine zone")


def test_zone_thinner_than_its_particles_names_key():
    # zone 2 (x200, dmax 0.18 m) between 0.3 and 0.6 m holds 1.67 grains
    e = raises_key(with_line("zones", "factors = [25, 50, 200]"), "key 'zones.outer_radii[2]'",
                   "thinner than its particles", "zones.factors[2] = 200")
    assert e.key == "zones.outer_radii[2]"
    # zone 0 counts from the cone surface: 30 mm around a 35.6 mm cone with x25 grains (dmax 22.5 mm)
    raises_key(with_line("zones", 'outer_radii = ["0.048 m", "0.3 m", "0.6 m"]'), "zones.outer_radii[0]",
               "from the cone surface")
    # the requirement is a key too
    assert C.loads_job(with_line("zones", "factors = [25, 50, 200]\nmin_particles_across = 1.5"))


def test_other_cross_checks():
    raises_key(with_line("zones", 'outer_radii = ["0.1 m", "0.3 m", "0.5 m"]'), "zones.outer_radii[2]",
               "chamber radius")
    raises_key(with_line("zones", 'outer_radii = ["0.1 m", "0.6 m"]'), "zones.factors", "one factor per zone")
    raises_key(with_line("zones", 'outer_radii = ["0.3 m", "0.1 m", "0.6 m"]'), "zones.outer_radii[1]",
               "increase")
    raises_key(with_line("zones", "factors = [25, 50]"), "zones.outer_radii", "required with 2 factors")
    raises_key(MINIMAL.replace('depth = "0.7 m"', 'depth = "1.0 m"'), "cone.depth", "< chamber.height")
    raises_key(MINIMAL.replace('"54 kPa"', '"-54 kPa"'), "boundary.sigma_h", "> 0")
    raises_key(MINIMAL.replace('"54 kPa"', '"200 kPa"'), "boundary.sigma_h", "K = sigma_h / sigma_v = 1.64")
    raises_key(MINIMAL.replace('"54 kPa"', '"12 kPa"'), "boundary.sigma_h", "[0.2, 1.5]")
    raises_key(with_line("sand", "relative_density = 0.9"), "sand.porosity", "exactly one")
    raises_key(MINIMAL.replace("porosity = 0.375", "relative_density = 90"), "sand.relative_density",
               "write 0.9")
    raises_key(with_line("shape", 'rotation = "resisted"'), "shape.sphericity", "exactly one")
    raises_key(with_line("shape", 'sphericity = "hostun"'), "shape.sphericity", "only for")
    raises_key(with_line("shape", 'rotation = "resisted"\nsphericity = "nowhere.csv"'), "shape.sphericity",
               "not a preset")
    raises_key(with_line("sand", 'gsd = "nowhere.csv"'), "sand.gsd", "not 'ticino_ts4'")
    raises_key(with_line("run", "dt_safety = 1.5"), "run.dt_safety", "<= 1")
    raises_key(with_line("contact", "local_damping = 1.0"), "contact.local_damping", "< 1")
    raises_key(MINIMAL.replace('bc = "BC1"', 'bc = "BC5"'), "boundary.bc", "'BC1', 'BC2', 'BC3', 'BC4'")
    raises_key("chamber = [", "not valid TOML")


def test_warnings_for_legal_but_unlike_the_lab():
    job = C.loads_job(with_line("cone", 'diameter = "71.2 mm"'))
    assert any("Rd" in w and "16.9" in w for w in job.report.warnings)
    job = C.loads_job(with_line("zones", "factors = [40, 50, 90]"))
    assert any("grains touch the cone tip" in w for w in job.report.warnings)
    assert C.loads_job(MINIMAL).report.warnings == ()
    # a sector with symmetry planes: their rigid corner lies loose on the cone's path (studies/sector_check);
    # with periodic faces (the default) no warning, and the run is periodic under the sector's turns
    for deg, order in ((90, 4), (180, 2)):
        job = C.loads_job(with_line("chamber", f'sector = "{deg} deg"\nsector_boundary = "planes"'))
        assert any(f"chamber.sector = {deg} deg" in w and "biased low" in w for w in job.report.warnings)
        assert job.chamber.rotational_order == 1
        job = C.loads_job(with_line("chamber", f'sector = "{deg} deg"'))
        assert job.chamber.sector_boundary == "periodic" and job.chamber.rotational_order == order
        assert not any("biased low" in w for w in job.report.warnings)
    raises_key(lambda: C.loads_job(with_line("chamber", 'sector_boundary = "mirror"')),
               "chamber.sector_boundary", "periodic")


def test_dataclasses_check_their_fields():
    raises_key(lambda: C.Chamber(diameter=-1.2, height=1.0), "key 'chamber.diameter' = -1.2", "> 0")
    raises_key(lambda: C.Chamber(diameter="1.2 m", height=1.0), "chamber.diameter", "in SI [m] as a number")
    raises_key(lambda: C.Cone(depth=0.5, apex_angle=4.0), "cone.apex_angle", "< 3.14159")
    raises_key(lambda: C.Boundary("BC1", 122e3, 54e3, rings=0), "boundary.rings", ">= 1")
    raises_key(lambda: C.Zones(factors=(25, -50, 90)), "zones.factors[1]", "> 0")
    raises_key(lambda: C.Job(chamber=C.Chamber(1.2, 1.0), boundary=C.Boundary("BC1", 122e3, 54e3),
                             cone=C.Cone(depth=0.5), sand="ticino"), "key 'sand'", "Sand")


def test_dataclasses_equal_the_loaded_job():
    built = C.Job(chamber=C.Chamber(diameter=1.2, height=1.0),
                  boundary=C.Boundary(bc="BC1", sigma_v=122e3, sigma_h=54e3),
                  cone=C.Cone(depth=0.7), sand=C.Sand(porosity=0.375), name="minimal")
    loaded = C.loads_job('name = "minimal"\n' + MINIMAL)
    assert built == loaded
    assert built.zones.outer_radii == pytest.approx((0.1, 0.3, 0.6))   # defaults R/6, R/2, R filled in
    assert replace(built.cone, depth=0.6).depth == 0.6


def test_relative_density_and_csv_paths(tmp_path):
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "gsd.csv").write_text(scaling.TICINO_TS4_CSV.read_text())
    (tmp_path / "data" / "psi.csv").write_text("id,psi\n1,0.85\n2,0.9\n3,0.8\n")
    text = MINIMAL.replace("porosity = 0.375", 'gsd = "data/gsd.csv"\nrelative_density = 0.9\nemin = 0.578\n'
                           "emax = 0.924")
    text = with_line("shape", 'rotation = "resisted"\nsphericity = "data/psi.csv"', text)
    path = tmp_path / "my_job.toml"
    path.write_text(text)
    job = C.load_job(path)
    assert job.name == "my_job"
    assert Path(job.sand.gsd) == tmp_path / "data" / "gsd.csv"
    assert job.sand.target_porosity == pytest.approx(scaling.porosity_from_void_ratio(
        scaling.void_ratio_from_dr(0.9)))
    assert job.shape.source.psi.tolist() == [0.85, 0.9, 0.8]
    assert job.contact_model().rolling is not None
    assert job.run_settings(1e-6).rotation == "resisted"
    # a CSV GSD with relative_density needs emin/emax
    raises_key(lambda: C.loads_job(text.replace("emin = 0.578\n", ""), base_dir=tmp_path), "sand.emin")


def test_schema_lists_every_key():
    txt = C.schema_text()
    for sec, rows in C.SCHEMA.items():
        assert f"[{sec}]" in txt
        for k in rows:
            assert k in txt



def test_jobs_readme_schema_tables_are_generated_from_the_schema():
    from vcc.tools import docs

    written = docs.read_tables((JOBS / "README.md").read_text(encoding="utf-8"))
    for name, table in docs.tables().items():
        assert written[name] is not None, f"jobs/README.md has no schema:{name} markers"
        assert written[name] == table, (f"jobs/README.md's {name} schema table differs from the schema: run "
                                        "`python -m vcc.tools.docs`")


# keys that no code reads yet, each with the issue that makes it read (the test fails once one is read: then
# take it off this list)
KNOWN_UNREAD = {
}


def _code_reading(key_names):
    """{name: files} where vcc's code reads each name: an attribute ``.name`` or a string ``'name'`` (getattr
    loops), outside the line that declares it (``name: type = ...``) and outside comments."""
    import re

    src = {p: p.read_text(encoding="utf-8") for p in (REPO / "vcc").rglob("*.py")}
    found = {}
    for name in key_names:
        pat = re.compile(rf"\.{name}\b|[\"']{name}[\"']")
        decl = re.compile(rf"^\s*{name}\s*:")
        found[name] = sorted({str(p.relative_to(REPO)) for p, text in src.items() for line in text.splitlines()
                              if not decl.match(line) and pat.search(line.split("#", 1)[0])})
    return found


def test_every_schema_key_is_read_by_some_code():
    from vcc.schema import section_keys

    keys = {f"{sec}.{name}": name for sec, cls in C.SECTIONS.items() for name in section_keys(cls)}
    readers = _code_reading(set(keys.values()))
    unread = sorted(k for k, name in keys.items() if not readers[name])
    assert sorted(set(unread) - set(KNOWN_UNREAD)) == [], f"job keys that no code reads: {unread}"
    assert sorted(set(KNOWN_UNREAD) - set(unread)) == [], ("now read by code: take these off KNOWN_UNREAD: "
                                                           f"{sorted(set(KNOWN_UNREAD) - set(unread))}")



def test_every_triaxial_job_key_sets_a_spec_field_that_code_reads():
    from dataclasses import fields as dc_fields

    from vcc.element.job import JOB_KEYS
    from vcc.element.spec import TriaxialSpec

    spec_fields = {f.name for f in dc_fields(TriaxialSpec)}
    targets = {f"{sec}.{k}": f for sec, t in JOB_KEYS.items() for k, (f, _) in t.items() if f is not None}
    assert set(targets.values()) <= spec_fields
    readers = _code_reading(set(targets.values()))
    unread = sorted(k for k, f in targets.items() if not [p for p in readers[f] if p != "vcc/element/job.py"])
    assert unread == [], f"triaxial job keys whose spec field no code reads: {unread}"


# ----------------------------------------------------------------------------------------------- vcc check
def vcc(*args):
    return subprocess.run([sys.executable, "-m", "vcc.cli.main", *map(str, args)], env=ENV, capture_output=True,
                          text=True, timeout=120)


def test_vcc_check_prints_the_estimate():
    p = vcc("check", JOBS / "enel_ismes_bc1_122.toml", "--ranks", 2, "--rate", "4e6")
    assert p.returncode == 0, p.stderr
    out = p.stdout
    est = E.estimate(C.load_job(JOBS / "enel_ismes_bc1_122.toml"), ranks=2)
    assert f"particles: {est.particles}" in out
    for part in ("valid", "zone", "20684", "memory:", "dt:", "consolidation", "penetration", "2 rank(s)",
                 "Rd = D/d_c = 33.71"):
        assert part in out, part
    # by name, from jobs/
    p = vcc("check", "small_chamber")
    assert p.returncode == 0, p.stderr
    assert "warning: Rd" in p.stdout


def test_vcc_check_invalid_exits_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(MINIMAL.replace('diameter = "1.2 m"', "diameter = 1.2"))
    p = vcc("check", bad)
    assert p.returncode == 2
    assert "key 'chamber.diameter' = 1.2: missing unit" in p.stderr
    p = vcc("check", tmp_path / "absent.toml")
    assert p.returncode == 2 and "not found" in p.stderr


def test_a_triaxial_job_given_as_a_chamber_job_says_which_command_runs_it():
    with pytest.raises(C.JobError, match="vcc triaxial"):
        C.load_job(JOBS / "triaxial_ticino.toml")


# ----------------------------------------------------------------------------------- what vcc run refuses, vcc check
# refuses first (issue #17 item 11)
@pytest.mark.parametrize("porosity", [0.05, 0.95])
def test_a_porosity_no_sphere_packing_reaches_is_refused_by_the_job(porosity):
    e = raises_key(MINIMAL.replace("porosity = 0.375", f"porosity = {porosity}"), "sand.porosity", str(porosity))
    assert e.key == "sand.porosity"


def test_vcc_check_refuses_an_impossible_porosity(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(MINIMAL.replace("porosity = 0.375", "porosity = 0.95"))
    p = vcc("check", bad)
    assert p.returncode == 2 and "sand.porosity" in p.stderr


def test_no_time_step_leaves_the_cone_above_its_critical_step():
    """Before issue #12 the run set dt = run.dt_safety x the grains' critical step before the cone existed,
    and the cone's springs refused it after consolidation above the limit computed here by hand for MINIMAL
    (PFC springs: the ball-wall contact of the smallest grain kn = pi r E_mod, ks = kn / k_ratio, rotation
    governs: dt_grain = sqrt(I / (ks r^2)) = sqrt(0.4 m k_ratio / (pi r E_mod)); the cone: dt_cone =
    sqrt(0.4 m / ks_cone)), dt_safety = dt_cone / dt_grain = sqrt(pi r E_mod / (k_ratio ks_cone)); vcc check
    refused such a dt_safety. Now the cone's springs are in the run's step from the start (vcc.engine.timestep):
    above that limit too the step is dt_safety x the cone's critical step, which the cone always takes."""
    job = C.loads_job(MINIMAL)
    r_min = 0.5 * job.sand.distribution.dmin * job.zones.factors[0]
    limit = math.sqrt(math.pi * r_min * job.contact.E_mod / (job.contact.k_ratio * job.cone.ks))
    assert 0.5 < limit < 1.0                      # 0.886 for the ENEL-ISMES grains and cone
    for safety in (0.99 * limit, 1.01 * limit, 1.0):
        est = E.estimate(replace(job, run=replace(job.run, dt_safety=safety)))
        m = job.sand.density * 4.0 / 3.0 * math.pi * r_min**3
        dt_cone = math.sqrt(0.4 * m / job.cone.ks)          # by hand, on the finest zone's smallest diameter
        assert est.dt_governed_by == "grain-cone contact"
        assert est.dt_critical == pytest.approx(dt_cone, rel=2e-3)   # the drawn smallest grain: <= 0.1 % larger
        assert est.dt <= est.dt_critical


def test_vcc_check_accepts_a_time_step_the_cone_takes(tmp_path):
    ok = tmp_path / "ok.toml"
    ok.write_text(with_line("run", "dt_safety = 0.95"))
    p = vcc("check", ok)
    assert p.returncode == 0 and "grain-cone contact" in p.stdout


def test_rings_thinner_than_the_grains_are_refused():
    # ENEL-ISMES: H = 1.0 m, the outer zone's largest grain 90 x 0.9 mm = 81 mm: at most 12 rings
    job = C.loads_job(with_line("boundary", "rings = 12"))
    assert job.boundary.rings == 12
    e = raises_key(with_line("boundary", "rings = 1000"), "boundary.rings", "1000")
    assert e.key == "boundary.rings"
    raises_key(with_line("boundary", "rings = 13"), "boundary.rings")


def test_a_job_beyond_a_day_gets_a_warning():
    job = C.loads_job(MINIMAL)
    fast = E.estimate(job, ranks=2)                         # 7.8 h on 2 ranks
    assert fast.seconds < 86400 and not any("day" in w for w in fast.warnings)
    slow = E.estimate(job, ranks=2, rate=4e5)               # ten times slower: 3.3 days
    assert slow.seconds > 86400
    assert any("day" in w and "2 rank" in w for w in slow.warnings), slow.warnings
    assert "warning:" in E.format_estimate(slow, job)


def test_the_estimate_covers_generation_too():
    est = E.estimate(C.loads_job(MINIMAL))
    assert est.generation_steps > 0 and est.generation_seconds > 0
    assert est.seconds == pytest.approx(est.generation_seconds + est.consolidation_seconds + est.penetration_seconds)
    assert "generation" in E.format_estimate(est)


def test_the_generation_estimate_uses_the_generator_defaults():
    import inspect

    from vcc.chamber.specimen import generate

    params = inspect.signature(generate).parameters
    for k, v in E.GENERATION.items():
        assert params[k].default == v, k


def test_vcc_run_refuses_it_too_before_any_step(tmp_path):
    # (0.95 was refused here while the run's step left the cone out; it is a valid step now: issue #12)
    bad = tmp_path / "bad.toml"
    bad.write_text(with_line("run", "dt_safety = 1.5"))
    p = vcc("run", bad, "--out", tmp_path / "out", "--quiet")
    assert p.returncode == 2 and "run.dt_safety" in p.stderr, p.stderr
    assert not list((tmp_path / "out").glob("*.h5")) if (tmp_path / "out").exists() else True


def test_crushing_is_off_by_default_and_read_from_its_table():
    job = load_text(MINIMAL)
    assert not job.crushing.enabled and job.crushing_model() is None
    text = with_line("crushing", 'sigma_0 = "30 MPa"\nweibull_m = 4.0\nlimit_diameter = "0.1 mm"')
    job = load_text(text)
    m = job.crushing_model()
    gsd = job.sand.distribution
    assert (m.sigma_0, m.weibull_m, m.limit_diameter) == (30e6, 4.0, pytest.approx(1e-4))
    assert m.d_0 == pytest.approx(gsd.d50) and m.seed == job.run.seed and m.area == "linear"
    # sizes of the real grains: one factor per zone tag, the graded steps' sub-zones included
    assert m.zone_scale == tuple(float(f) for f in job.graded_zones().zones.factors)
    assert m.zone_scale[0] == job.zones.factors[0] and m.zone_scale[-1] == job.zones.factors[-1]
    assert C.job_from_dict(job.to_dict()) == job                              # round trip
    assert load_text(with_line("crushing", 'sigma_0 = "30 MPa"')).crushing_model().limit_diameter == \
        pytest.approx(0.5 * gsd.dmin)
    raises_key(with_line("crushing", 'd_0 = "1 mm"'), "crushing.d_0", "only with crushing.sigma_0")
    raises_key(with_line("crushing", 'sigma_0 = "30 MPa"\narea = "hertz"'), "crushing.contact_modulus")
    raises_key(with_line("crushing", 'sigma_0 = "30 MPa"\narea = "round"'), "crushing.area", "'linear'")
    raises_key(with_line("crushing", 'sigma_0 = 30e6'), "crushing.sigma_0", "unit")


def test_the_estimate_predicts_the_recorded_full_size_run():
    """vcc check's time for a campaign case that ran (its study record: the job TOML and the measured
    penetration seconds on the recorded ranks) within 20 %: the small chamber's ratio had put it 2x short."""
    import json
    rec = json.loads((REPO / "studies/enel_ismes/planes_sharp_2026-12/bc3_122/bc3_122_record.json").read_text())
    job = C.loads_job(rec["job_toml"])
    summary = json.loads((REPO / "studies/enel_ismes/planes_sharp_2026-12/bc3_122/bc3_122_summary.json").read_text())
    measured = summary["timing"]["penetration_seconds"]
    est = E.estimate(job, ranks=summary["ranks"])
    assert est.penetration_steps == pytest.approx(summary["penetration"]["steps"], rel=0.01)
    # the recorded specimen's grains (the graded zones of today's specimens hold ~12 % more)
    predicted = est.penetration_steps * summary["particles"] / (est.rate * est.ranks)
    assert predicted == pytest.approx(measured, rel=0.2), (predicted, measured)
