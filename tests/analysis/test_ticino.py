"""Tests of vcc.analysis.ticino: Ticino-sand chamber correlations (REFERENCE §3), SI units (Pa)."""

import numpy as np
import pytest

from vcc.analysis import ticino as t

KPA = 1e3
MPA = 1e6


# ----------------------------------------------------------------- Baldi et al. (1986)
def test_baldi_first_form_reference_check_value():
    # REFERENCE §3: qc = 20 MPa, σ'v = 200 kPa -> Dr = 0.802 (first form)
    dr = t.baldi1986_dr_sigma_v(20 * MPA, 200 * KPA)
    assert dr == pytest.approx(0.802, abs=5e-4)


def test_baldi_second_form_reference_check_value():
    # REFERENCE §3: K0 = 1 -> σ'm = σ'v = 200 kPa -> Dr = 0.686 (second form)
    sm = t.mean_effective_stress_k0(200 * KPA, 1.0)
    assert sm == pytest.approx(200 * KPA)
    dr = t.baldi1986_dr_sigma_m(20 * MPA, sm)
    assert dr == pytest.approx(0.686, abs=5e-4)


def test_baldi_forward_is_in_pascal():
    # the forward formula must return Pa (20 MPa), not kPa (20 000) or MPa (20)
    assert t.baldi1986_qc_sigma_v(200 * KPA, 0.80214) == pytest.approx(20 * MPA, rel=1e-3)
    assert t.baldi1986_qc_sigma_m(200 * KPA, 0.68617) == pytest.approx(20 * MPA, rel=1e-3)


def test_mean_stress():
    assert t.mean_effective_stress(122 * KPA, 54 * KPA) == pytest.approx((122 + 108) / 3 * KPA)
    assert t.mean_effective_stress_k0(300 * KPA, 0.5) == pytest.approx(200 * KPA)


@pytest.mark.parametrize(
    "fwd, inv",
    [
        (t.baldi1986_qc_sigma_v, lambda q, s: t.baldi1986_dr_sigma_v(q, s)),
        (t.baldi1986_qc_sigma_m, lambda q, s: t.baldi1986_dr_sigma_m(q, s)),
        (lambda s, d: t.jamiolkowski2003_qc(d, s), lambda q, s: t.jamiolkowski2003_dr(q, s)),
    ],
)
def test_round_trip_dr_qc_dr(fwd, inv):
    dr = np.array([0.2, 0.45, 0.7, 0.9, 1.0])
    s = np.array([50.0, 122.0, 212.0, 313.0, 500.0]) * KPA
    qc = fwd(s, dr)
    assert np.all(qc > 0.5 * MPA) and np.all(qc < 200 * MPA)  # plausible cone resistances
    np.testing.assert_allclose(inv(qc, s), dr, rtol=0, atol=1e-12)


# ----------------------------------------------------------------- Jamiolkowski et al. (2003)
def test_jamiolkowski2003_hand_value():
    # Dr = 0.9, σ'm = pa = 100 kPa: qc = 100 kPa * 24.94 * exp(2.96*0.9) = 35.80 MPa
    qc = t.jamiolkowski2003_qc(0.9, 100 * KPA)
    assert qc == pytest.approx(100 * KPA * 24.94 * np.exp(2.664), rel=1e-12)
    assert qc == pytest.approx(35.80 * MPA, rel=1e-3)
    # stress exponent 0.46: doubling σ'm multiplies qc by 2**0.46
    assert t.jamiolkowski2003_qc(0.9, 200 * KPA) / qc == pytest.approx(2**0.46, rel=1e-12)
    assert t.jamiolkowski2003_dr(20 * MPA, 200 * KPA) == pytest.approx(0.5956, abs=5e-4)


def test_jamiolkowski2003_pa_is_100kpa():
    assert t.PA == 100e3


def test_invalid_inputs_raise():
    with pytest.raises(ValueError):
        t.baldi1986_dr_sigma_v(-1.0, 100 * KPA)
    with pytest.raises(ValueError):
        t.jamiolkowski2003_qc(0.5, 0.0)


# ----------------------------------------------------------------- chamber-size correction
@pytest.mark.parametrize("dr", [0.3, 0.6, 0.9])
def test_cf_mayne_kulhawy_is_one_at_and_beyond_71(dr):
    for rd in (71.0, 80.0, 100.0, 1000.0):
        assert t.cf_mayne_kulhawy1991(rd, dr) == pytest.approx(1.0, abs=1e-15)


def test_cf_mayne_kulhawy_values():
    # ((33.6 - 1)/70)^(-0.9/2) = 1.4104
    assert t.cf_mayne_kulhawy1991(33.6, 0.9) == pytest.approx(((32.6 / 70.0) ** -0.45), rel=1e-12)
    assert t.cf_mayne_kulhawy1991(33.6, 0.9) == pytest.approx(1.4104, abs=1e-4)
    rd = np.array([10.0, 22.1, 33.6, 47.2, 60.0, 70.0])
    cf = t.cf_mayne_kulhawy1991(rd, 0.9)
    assert np.all(cf > 1.0) and np.all(np.diff(cf) < 0)  # field > chamber, shrinking with Rd
    assert t.cf_mayne_kulhawy1991(33.6, 0.0) == pytest.approx(1.0)


@pytest.mark.parametrize("dr", [0.3, 0.6, 0.9])
def test_cf_jamiolkowski2001_is_one_at_100(dr):
    assert t.cf_jamiolkowski2001(100.0, dr) == pytest.approx(1.0, abs=1e-15)
    assert t.cf_jamiolkowski2001(150.0, dr) == pytest.approx(1.0, abs=1e-15)


def test_cf_jamiolkowski2001_table_and_interpolation():
    # tabulated points: CF = a * Dr(%)^b
    assert t.cf_jamiolkowski2001(33.6, 0.9) == pytest.approx(0.090 * 90**0.624, rel=1e-12)
    assert t.cf_jamiolkowski2001(33.6, 0.9) == pytest.approx(1.4917, abs=1e-4)
    assert t.cf_jamiolkowski2001(22.1, 0.9) == pytest.approx(0.054 * 90**0.827, rel=1e-12)
    assert t.cf_jamiolkowski2001(60.0, 0.9) == pytest.approx(0.412 * 90**0.221, rel=1e-12)
    # linear in Rd between the tabulated values
    mid = t.cf_jamiolkowski2001(0.5 * (33.6 + 47.2), 0.9)
    assert mid == pytest.approx(0.5 * (0.090 * 90**0.624 + 0.166 * 90**0.457), rel=1e-12)
    # monotone decrease with Rd for dense sand
    rd = np.array([22.1, 30.0, 33.6, 40.0, 47.2, 55.0, 60.0, 80.0, 100.0])
    cf = t.cf_jamiolkowski2001(rd, 0.9)
    assert np.all(np.diff(cf) < 0)
    # vectorised over Dr too
    np.testing.assert_allclose(
        t.cf_jamiolkowski2001(33.6, np.array([0.5, 0.9])),
        [0.090 * 50**0.624, 0.090 * 90**0.624],
    )
    with pytest.raises(ValueError):
        t.cf_jamiolkowski2001(20.0, 0.9)


def test_two_cf_forms_agree_for_the_enel_chamber():
    # ENEL-ISMES chamber, 35.6 mm cone: Rd = 1.2 / 0.0356 = 33.7; dense sand
    rd = 1.2 / 0.0356
    a = t.cf_jamiolkowski2001(rd, 0.9)
    b = t.cf_mayne_kulhawy1991(rd, 0.9)
    assert 1.3 < b < a < 1.6
    assert a / b == pytest.approx(1.0, abs=0.1)


# ----------------------------------------------------------------- expected chamber qc
def test_expected_chamber_qc_default_is_jamiolkowski_over_cf():
    sv, sh, dr, rd = 122 * KPA, 54 * KPA, 0.9, 33.6
    sm = (sv + 2 * sh) / 3
    qf = t.jamiolkowski2003_qc(dr, sm)
    q = t.expected_chamber_qc(sv, sh, dr, rd)
    assert q == pytest.approx(qf / t.cf_jamiolkowski2001(rd, dr), rel=1e-12)
    assert q == pytest.approx(21.24 * MPA, rel=2e-3)  # the VCC 122/54 kPa case
    assert q < qf  # BC1 chamber is softer than the field
    # with no size effect (Rd >= 100) the chamber value is the field value
    assert t.expected_chamber_qc(sv, sh, dr, 120.0) == pytest.approx(qf, rel=1e-12)


def test_expected_chamber_qc_options():
    sv, sh, dr, rd = 212 * KPA, 88 * KPA, 0.9, 33.6
    sm = (sv + 2 * sh) / 3
    q_bm = t.expected_chamber_qc(sv, sh, dr, rd, correlation="baldi1986_m", cf_method="mayne_kulhawy1991")
    assert q_bm == pytest.approx(t.baldi1986_qc_sigma_m(sm, dr) / t.cf_mayne_kulhawy1991(rd, dr))
    q_bv = t.expected_chamber_qc(sv, sh, dr, rd, correlation="baldi1986_v")
    assert q_bv == pytest.approx(t.baldi1986_qc_sigma_v(sv, dr) / t.cf_jamiolkowski2001(rd, dr))
    # stresses of the three VCC cases give increasing qc
    qs = [t.expected_chamber_qc(a * KPA, b * KPA, dr, rd) for a, b in ((122, 54), (212, 88), (313, 133))]
    assert qs[0] < qs[1] < qs[2]
    with pytest.raises(ValueError):
        t.expected_chamber_qc(sv, sh, dr, rd, correlation="nope")
    with pytest.raises(ValueError):
        t.expected_chamber_qc(sv, sh, dr, rd, cf_method="nope")


def test_expected_chamber_qc_bc3_needs_explicit_cf():
    sv, sh, dr, rd = 122 * KPA, 54 * KPA, 0.9, 33.6
    with pytest.raises(ValueError, match="opposite"):
        t.expected_chamber_qc(sv, sh, dr, rd, bc=3)
    qf = t.expected_chamber_qc(sv, sh, dr, rd, cf=1.0)
    q3 = t.expected_chamber_qc(sv, sh, dr, rd, bc=3, cf=0.9)  # CF < 1: chamber above field
    assert q3 == pytest.approx(qf / 0.9) and q3 > qf
    with pytest.raises(ValueError):
        t.expected_chamber_qc(sv, sh, dr, rd, bc=5)
