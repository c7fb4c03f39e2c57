"""Calibration of the triaxial element (vcc.element.calibrate): measured-curve reader, misfit, search, and recovery of a
known friction from data the simulator made.

The search logic is first checked on an analytic stand-in of the simulator (a TEST DOUBLE: a hyperbolic
q/p - eps_a curve whose amplitude grows with mu), then the real thing: a 600-grain sample (the one of
tests/element/test_triaxial.py's series, prepared once per process) with rolling resistance from the Hostun
sphericity ('variable_high'), "measured" at mu = 0.55 (the seeds' Hostun value) plus noise, calibrated from
the bounds (0.35, 0.8) in at most 5 runs (~50-70 s on 2 shared cores, 6 runs of 32,000 steps).
"""
from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

import vcc.element.calibrate as cal
from vcc.cli import calibrate as calibrate_cli
from vcc.element.calibrate import MeasuredCurve, calibrate, misfit, read_measured
from vcc.element.result import TriaxialResult
from vcc.element.run import run_triaxial
from vcc.element.spec import TriaxialSpec

CAL_SPEC = TriaxialSpec(n_particles=600, inertial_number=1e-3, axial_strain_max=0.04, n_records=40,
                        rotation_preset="variable_high")
MU_TRUE = 0.55


def _result(spec, ea, qp, ev, rot=None, p=1e5):
    """A TriaxialResult made of given arrays (no simulation)."""
    n = len(ea)
    q = qp * p
    rot = np.zeros(n) if rot is None else rot
    return TriaxialResult(spec=spec, axial_strain=ea, volumetric_strain=ev, sigma1=p + 2 * q / 3,
                          sigma3=p - q / 3, q=q, p=np.full(n, p), stress_ratio=qp,
                          inertial_number_history=np.full(n, 1e-3), coordination=np.full(n, 5.0),
                          porosity=np.full(n, 0.4), time=np.linspace(0, 1e-2, n), rotation_band=rot,
                          rotation_outside=0.5 * rot, rotation_mean=0.8 * rot, inertial_number=1e-3,
                          strain_rate=6.0, d50=1e-3, dt=2e-7, initial_porosity=0.4, mean_rotation_band=rot[-1],
                          mean_rotation_outside=0.5 * rot[-1], band_fraction=0.3, label=spec.label)


# ======================================================================================================
# the measured-curve reader
# ======================================================================================================
def test_read_measured_units_and_sigma3(tmp_path):
    # q and sigma3 in kPa, rotation in deg: q/p with p = sigma3 + q/3 (sigma1 = sigma3 + q,
    # p = (sigma1 + 2 sigma3)/3); row 2: q = 150 kPa, sigma3 = 100 kPa -> p = 150 kPa, q/p = 1.0
    f = tmp_path / "m.csv"
    f.write_text("# sand = Hostun\n# p0 = 100 [kPa]\neps_a,q [kPa],sigma3 [kPa],eps_v,rotation [deg],note\n"
                 "0.0,0.0,100,0.0,0.0,a\n0.01,150,100,0.002,5.0,b\n0.02,180,100,-0.004,9.0,c\n")
    m = read_measured(f)
    assert np.allclose(m.eps_a, [0.0, 0.01, 0.02])
    assert np.allclose(m.q, [0.0, 1.5e5, 1.8e5]) and np.allclose(m.p, [1e5, 1.5e5, 1.6e5])
    assert np.allclose(m.stress_ratio, [0.0, 1.0, 1.8e5 / 1.6e5])
    assert np.allclose(m.rotation, np.radians([0.0, 5.0, 9.0]))
    assert m.meta == {"sand": "Hostun", "p0": "100 [kPa]"}


@pytest.mark.parametrize("body, where", [
    ("eps_a,q,p,eps_v\n0,0,1e5,0\n0.01,x,1e5,0\n0.02,1,1e5,0\n", "line 3, column 2 (q)"),
    ("eps_a,q,p,eps_v\n0,0,1e5,0\n0.01,1,1e5\n0.02,1,1e5,0\n", "line 3: 3 values"),
    ("eps_a,q,eps_v\n0,0,0\n", "lacks the column(s) ['p or sigma3']"),
    ("eps_a,q,p,eps_v\n0,0,1e5,0\n0.02,1,1e5,0\n0.01,1,1e5,0\n", "line 4, column 1 (eps_a)"),
    ("eps_a,q,p,eps_v\n0,0,-1e5,0\n0.01,1,1e5,0\n0.02,1,1e5,0\n", "line 2, column 3 (p)"),
    ("eps_a,q [psi],p,eps_v\n", "line 1, column 2: unit [psi]"),
    ("eps_a,q,p,eps_v\n0,0,1e5,0\n0.01,nan,1e5,0\n0.02,1,1e5,0\n", "line 3, column 2 (q)"),
    ("# only comments\n", "no header line"),
    ("eps_a,q,p,eps_v\n0,0,1e5,0\n", "1 data rows"),
])
def test_read_measured_errors_name_line_and_column(tmp_path, body, where):
    f = tmp_path / "bad.csv"
    f.write_text(body)
    with pytest.raises(ValueError) as exc:
        read_measured(f)
    assert where in str(exc.value) and str(f) in str(exc.value)


def test_a_result_csv_reads_as_a_measurement(tmp_path):
    ea = np.linspace(0.0, 0.05, 11)
    qp = 1.2 * ea / (ea + 0.005)
    ev = 0.002 - 0.3 * ea
    r = _result(TriaxialSpec(), ea, qp, ev, rot=2.0 * ea)
    m = read_measured(r.to_csv(tmp_path / "r.csv"))
    assert np.allclose(m.eps_a, ea, rtol=1e-15) and np.allclose(m.eps_v, ev, rtol=1e-15)
    assert np.allclose(m.stress_ratio, qp, rtol=1e-12) and np.allclose(m.rotation, 2.0 * ea, rtol=1e-15)


# ======================================================================================================
# misfit
# ======================================================================================================
def test_misfit_against_hand_values():
    # measured q/p = 1 and eps_v = -0.02 (constants); simulated 1.1 and -0.01: normalised rms 0.1 and 0.5,
    # misfit sqrt((0.1^2 + 0.5^2)/2) = 0.3606; signed +0.1 and +0.5
    ea = np.linspace(0.0, 0.05, 21)
    m = MeasuredCurve(ea, np.ones(21), np.full(21, -0.02))
    r = _result(TriaxialSpec(), ea, np.full(21, 1.1), np.full(21, -0.01))
    out = misfit(m, r)
    assert out["parts"] == pytest.approx({"stress_ratio": 0.1, "eps_v": 0.5}, rel=1e-9)
    assert out["signed"] == pytest.approx({"stress_ratio": 0.1, "eps_v": 0.5}, rel=1e-9)
    assert out["misfit"] == pytest.approx(math.sqrt((0.01 + 0.25) / 2), rel=1e-9)
    assert misfit(m, _result(TriaxialSpec(), ea, np.ones(21), np.full(21, -0.02)))["misfit"] == 0.0
    # the simulation shorter than the measurement: compared where both exist
    r2 = _result(TriaxialSpec(), ea[:11], np.full(11, 1.1), np.full(11, -0.02))
    assert misfit(m, r2)["parts"]["eps_v"] == 0.0


# ======================================================================================================
# the search, on an analytic stand-in of the simulator (test double)
# ======================================================================================================
def _stand_in(calls):
    """run_triaxial stand-in: q/p = A(mu) eps/(eps + 0.004), A = 0.9 + 2 mu; eps_v = 0.002 - mu eps."""
    def run(spec, domain=None, progress=None):
        calls.append(spec.friction)
        ea = np.linspace(0.0, spec.axial_strain_max, 41)
        return _result(spec, ea, (0.9 + 2.0 * spec.friction) * ea / (ea + 0.004), 0.002 - spec.friction * ea)
    return run


def test_search_recovers_the_root_of_a_monotone_response(monkeypatch):
    calls = []
    monkeypatch.setattr(cal, "run_triaxial", _stand_in(calls))
    spec = TriaxialSpec(axial_strain_max=0.04)
    measured = _stand_in([])(replace(spec, friction=0.537))
    res = calibrate(measured, spec, bounds={"friction": (0.2, 0.9)}, max_runs=8)
    assert res.fitted["friction"] == pytest.approx(0.537, abs=0.003)
    assert res.converged and res.n_runs == len(calls) <= 8
    assert calls[:2] == [0.2, 0.9]                       # the bracket first
    assert res.misfit < 0.01 and res.spec.friction == res.fitted["friction"]
    json.dumps(res.to_json())
    assert "friction = 0.53" in res.summary()


def test_search_without_a_sign_change_ends_at_the_better_bound(monkeypatch):
    calls = []
    monkeypatch.setattr(cal, "run_triaxial", _stand_in(calls))
    spec = TriaxialSpec(axial_strain_max=0.04)
    measured = _stand_in([])(replace(spec, friction=0.95))         # outside the bounds
    res = calibrate(measured, spec, bounds={"friction": (0.2, 0.7)}, max_runs=6)
    assert not res.converged and res.fitted["friction"] == 0.7 and res.n_runs == 2


def test_search_two_parameters_one_sweep(monkeypatch):
    # stand-in with a rolling-law effect: q/p amplitude 0.9 + 2 mu + a, band rotation (1 - a) eps_a; the
    # friction search drives q/p, the rolling_a search the rotation (the measurement has rotations)
    calls = []

    def run(spec, domain=None, progress=None):
        calls.append((spec.friction, spec.rolling_a))
        ea = np.linspace(0.0, spec.axial_strain_max, 41)
        a = spec.rolling_a
        return _result(spec, ea, (0.9 + 2.0 * spec.friction + a) * ea / (ea + 0.004), 0.002 - spec.friction * ea,
                       rot=(1.0 - a) * ea)
    monkeypatch.setattr(cal, "run_triaxial", run)
    spec = TriaxialSpec(axial_strain_max=0.04, rotation_preset="variable_high")
    measured = run(replace(spec, friction=0.5, rolling_a=0.3))
    calls.clear()
    res = calibrate(measured, spec, fit=("friction", "rolling_a"), max_runs=12)
    assert len(calls) <= 12
    assert res.fitted["rolling_a"] == pytest.approx(0.3, abs=0.01)
    # one sweep: friction was fitted at the initial a = 0.1963, so it absorbs the q/p of the a difference
    assert res.fitted["friction"] == pytest.approx(0.5 + (0.3 - 0.1963) / 2, abs=0.01)


@pytest.mark.parametrize("kw, text", [
    ({"fit": ("stiffness",)}, "fit"), ({"fit": ()}, "fit"), ({"max_runs": 1}, "max_runs"),
    ({"bounds": {"friction": (0.8, 0.2)}}, "bounds"), ({"bounds": {"rolling_a": (0.1, 0.2)}}, "bounds"),
    ({"fit": ("rolling_a",)}, "rolling-resistance preset"),
])
def test_calibrate_argument_errors(kw, text):
    m = MeasuredCurve(np.linspace(0, 0.05, 5), np.ones(5), np.zeros(5))
    with pytest.raises(ValueError, match=text):
        calibrate(m, TriaxialSpec(), **kw)


def test_cli_bad_measured_file(tmp_path, capsys):
    f = tmp_path / "bad.csv"
    f.write_text("eps_a,q,p,eps_v\n0,0,1e5,0\n0.01,oops,1e5,0\n0.02,1,1e5,0\n")
    assert calibrate_cli.main([str(f), "--job", "jobs/triaxial_ticino.toml"]) == 2
    assert "line 3, column 2" in capsys.readouterr().err


# ======================================================================================================
# the real simulator: recover a known friction
# ======================================================================================================
@pytest.mark.slow
def test_calibration_recovers_a_known_friction():
    # "Measured": the simulator at mu = 0.55 on the calibration sample, plus Gaussian noise (0.02 on q/p,
    # 5e-4 on eps_v), eps_a to 0.04. Calibrated from (0.35, 0.8) in at most 5 runs. Measured (this machine):
    # runs at 0.35 / 0.8 / 0.6292 / 0.5688 / 0.5351 -> mu = 0.5351, misfit 0.017 (0.17 and 0.24 at the bounds).
    true = run_triaxial(replace(CAL_SPEC, friction=MU_TRUE))
    rng = np.random.default_rng(5)
    n = len(true.axial_strain)
    measured = MeasuredCurve(true.axial_strain, true.stress_ratio + rng.normal(0.0, 0.02, n),
                             true.volumetric_strain + rng.normal(0.0, 5e-4, n))
    res = calibrate(measured, CAL_SPEC, bounds={"friction": (0.35, 0.8)}, max_runs=5)
    print("\n" + res.summary() + f"\n  true mu = {MU_TRUE}, I = {res.best.inertial_number:.2e}")
    assert abs(res.fitted["friction"] - MU_TRUE) <= 0.03
    assert res.n_runs <= 5
    assert res.misfit < 0.05
    assert res.misfit < 0.3 * min(r.misfit for r in res.runs[:2])     # far better than either bound
