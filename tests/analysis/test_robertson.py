"""Tests of vcc.analysis.robertson: CPT normalisation and Robertson chart classification (SI, Pa)."""

import csv
from pathlib import Path

import numpy as np
import pytest

from vcc.analysis import robertson as r
from vcc.cli import robertson as robertson_cli

KPA = 1e3
MPA = 1e6
from harness import FIELD_CPT  # noqa: E402

NEEDS_SHARED = [FIELD_CPT]


# ======================================================================= normalisation
def test_ic_reference_check_value():
    # REFERENCE §4: qt = 40 MPa, fs = 0.1 MPa, σv0 = 150 kPa, σ'v0 = 50 kPa -> Ic ≈ 1.005
    o = r.normalise(40 * MPA, 0.1 * MPA, 150 * KPA, 50 * KPA)
    assert float(o["Ic"]) == pytest.approx(1.005, abs=1e-3)
    n = float(o["n"])
    # converged n satisfies Robertson (2009) n = 0.381 Ic + 0.05 σ'/pa - 0.15
    assert n == pytest.approx(0.381 * float(o["Ic"]) + 0.05 * 0.5 - 0.15, abs=1e-3)
    assert 0.2 < n < 0.3
    assert float(o["Qtn"]) == pytest.approx(39.85e6 / 100e3 * 2.0**n, rel=1e-9)
    # no iteration (n = 1) would give a clearly different Ic
    assert float(o["Ic_Qt"]) == pytest.approx(0.841, abs=2e-3)
    assert bool(o["converged"])


def test_default_pa_is_100kpa():
    assert r.PA == 100e3
    a = r.normalise(40 * MPA, 0.1 * MPA, 150 * KPA, 50 * KPA)
    b = r.normalise(40 * MPA, 0.1 * MPA, 150 * KPA, 50 * KPA, pa=100e3)
    assert float(a["Ic"]) == float(b["Ic"])
    c = r.normalise(40 * MPA, 0.1 * MPA, 150 * KPA, 50 * KPA, pa=101.325e3)
    assert float(c["Ic"]) == pytest.approx(1.0086, abs=1e-3)


def test_normalise_hand_values():
    o = r.normalise(5 * MPA, 50 * KPA, 100 * KPA, 60 * KPA)
    assert float(o["Qt"]) == pytest.approx(4.9e6 / 60e3)
    assert float(o["Fr"]) == pytest.approx(100 * 50e3 / 4.9e6)
    assert float(o["Rf"]) == pytest.approx(1.0)
    assert float(o["Ic_Qt"]) == pytest.approx(
        np.hypot(3.47 - np.log10(4.9e6 / 60e3), np.log10(100 * 50e3 / 4.9e6) + 1.22)
    )


def test_stress_exponent_capped_at_one_for_clay():
    # soft clay: Ic > 3 so n would exceed 1 -> n = 1 and Qtn = Qt
    o = r.normalise(0.6 * MPA, 20 * KPA, 200 * KPA, 100 * KPA)
    assert float(o["Ic"]) > 3.0
    assert float(o["n"]) == 1.0
    assert float(o["Qtn"]) == pytest.approx(float(o["Qt"]))


def test_normalise_is_vectorised_and_flags_invalid():
    qt = np.array([40e6, 5e6, 0.6e6, 0.1e6, 3e6])
    fs = np.array([0.1e6, 50e3, 20e3, 1e3, 0.0])
    sv = np.array([150e3, 100e3, 200e3, 200e3, 100e3])
    se = np.array([50e3, 60e3, 100e3, 100e3, 60e3])
    o = r.normalise(qt, fs, sv, se)
    for i in range(3):
        s = r.normalise(qt[i], fs[i], sv[i], se[i])
        for k in ("Qt", "Fr", "Ic", "n", "Qtn"):
            assert o[k][i] == pytest.approx(float(s[k]), rel=1e-12)
    assert np.isnan(o["Ic"][3]) and np.isnan(o["Qtn"][3])  # qt < σv0
    assert np.isnan(o["Ic"][4])  # fs = 0
    assert o["converged"].tolist() == [True, True, True, False, False]


# ======================================================================= 1990 chart
@pytest.mark.parametrize(
    "ic, zone",
    [
        (0.5, 7), (1.31 - 1e-9, 7), (1.31, 6), (1.31 + 1e-9, 6),
        (2.05 - 1e-9, 6), (2.05, 5), (2.60 - 1e-9, 5), (2.60, 4),
        (2.95 - 1e-9, 4), (2.95, 3), (3.60 - 1e-9, 3), (3.60, 2), (4.5, 2),
    ],
)
def test_ic_band_edges(ic, zone):
    assert int(r.zone_from_ic(ic)) == zone


def test_ic_bands_vectorised_and_nan():
    z = r.zone_from_ic(np.array([1.0, 1.5, 2.3, 2.8, 3.2, 3.8, np.nan]))
    assert z.tolist() == [7, 6, 5, 4, 3, 2, 0]


def test_zone_boundary_formulas():
    assert float(r.qtn_zone1_boundary(1.0)) == pytest.approx(12 * np.exp(-1.4))
    assert float(r.qtn_zone89_boundary(2.0)) == pytest.approx(1 / (0.005 - 0.0003 - 0.002))  # 370.4
    assert float(r.qtn_zone89_boundary(4.5)) == pytest.approx(84.57, abs=0.01)
    assert np.isinf(r.qtn_zone89_boundary(1.0))  # no zone 8/9 at low Fr
    assert r.FR_ZONE8_9 == 4.5


@pytest.mark.parametrize(
    "qtn, fr, zone",
    [
        (3.0, 0.3, 1),      # sensitive fine grained, lower-left corner
        (500.0, 3.0, 8),    # above 8/9 line, Fr < 4.5
        (300.0, 6.0, 9),    # above 8/9 line, Fr > 4.5
        (140.0, 3.0, 5),    # just below the 8/9 line at Fr = 3 (line at 147): Ic band 5
        (500.0, 0.3, 7),
        (100.0, 0.5, 6),
        (30.0, 1.0, 5),
        (15.0, 2.0, 4),
        (6.0, 3.0, 3),
        (2.0, 6.0, 2),
    ],
)
def test_zone_normalised_regions(qtn, fr, zone):
    assert int(r.zone_normalised(qtn, fr)) == zone


def test_zone_normalised_uses_ic_bands_elsewhere():
    rng = np.random.default_rng(1)
    qtn = 10 ** rng.uniform(0, 3, 2000)
    fr = 10 ** rng.uniform(-1, 1, 2000)
    ic = r.ic_from(qtn, fr)
    z = r.zone_normalised(qtn, fr, ic)
    special = (qtn < r.qtn_zone1_boundary(fr)) | (qtn > r.qtn_zone89_boundary(fr))
    assert np.array_equal(z[~special], r.zone_from_ic(ic)[~special])
    assert set(np.unique(z[special])) <= {1, 8, 9}
    assert set(np.unique(z)) == set(range(1, 10))
    assert int(r.zone_normalised(np.nan, 1.0)) == 0


# ======================================================================= non-normalised charts
def test_isbt_hand_value():
    assert float(r.isbt(40 * MPA, 0.25)) == pytest.approx(
        np.hypot(3.47 - np.log10(400.0), np.log10(0.25) + 1.22)
    )
    assert float(r.isbt(100e3 * 10**3.47, 10**-1.22)) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    "rf, qt_mpa, zone",
    [
        (1.0, 0.3, 1), (6.5, 0.15, 2), (5.5, 1.2, 3), (3.8, 1.5, 4), (3.0, 2.2, 5),
        (2.3, 3.8, 6), (1.6, 6.5, 7), (1.2, 12.0, 8), (0.8, 22.0, 9), (0.3, 50.0, 10),
        (6.2, 30.0, 11), (3.4, 50.0, 12),
        (0.5, 10.0, 9),    # 10 MPa, Rf 0.5 %: "sand"
        (12.0, 30.0, 11),  # beyond Rf = 8 %: clipped onto the edge
    ],
)
def test_zone_1986_interior_points(rf, qt_mpa, zone):
    assert int(r.zone_1986(qt_mpa * MPA, rf)) == zone


def test_zone_1986_units_and_invalid():
    # qt must be in Pa: a value passed in MPa lies below the chart and is not classified
    assert int(r.zone_1986(10.0, 0.5)) == 0
    assert int(r.zone_1986(0.05 * MPA, 1.0)) == 0
    assert int(r.zone_1986(np.nan, 1.0)) == 0
    assert int(r.zone_1986(5 * MPA, -0.1)) == 0


def test_zone_1986_against_robertson2010_correspondence():
    # Robertson (2010): 1986 zones map onto the Isbt chart as 1->1, 2->2, 3->3, 4,5->4,
    # 6,7->5, 8->6, 9,10->7, 12->8, 11->9.  Over the fan zones the two must agree within
    # one zone everywhere and exactly for most of the chart.
    corr = {1: 1, 2: 2, 3: 3, 4: 4, 5: 4, 6: 5, 7: 5, 8: 6, 9: 7, 10: 7, 12: 8, 11: 9}
    rf, lq = np.meshgrid(np.linspace(0.05, 8.0, 80), np.linspace(-1.0, 2.0, 61))
    qt = MPA * 10**lq
    z86 = np.vectorize(corr.get)(r.zone_1986(qt, rf))
    z10 = r.zone_sbt2010(qt, rf)
    m = np.isin(z86, [3, 4, 5, 6, 7]) & (z10 >= 3)
    assert m.sum() > 1500
    assert np.all(np.abs(z86[m] - z10[m]) <= 1)
    assert np.mean(z86[m] == z10[m]) > 0.6
    assert abs(np.mean(z86[m] - z10[m])) < 0.2  # no systematic shift (a factor-2 qt error shows)


# ======================================================================= classify_arrays
def test_classify_arrays_stress_and_u2_correction():
    depth = np.array([1.0, 2.0, 3.0])
    qc = np.array([10.0, 10.0, 10.0]) * MPA
    fs = np.array([50.0, 50.0, 50.0]) * KPA
    u2 = np.array([0.5, 0.5, 0.5]) * MPA
    res = r.classify_arrays(depth, qc, fs, unit_weight=18e3, u2=u2, a_net=0.8, water_depth=1.0)
    np.testing.assert_allclose(res["qt"], 10.1 * MPA)  # qt = qc + u2 (1 - a)
    np.testing.assert_allclose(res["qc"], qc)
    np.testing.assert_allclose(res["sigma_v0"], [18e3, 36e3, 54e3])
    np.testing.assert_allclose(res["u0"], [0.0, 9.81e3, 19.62e3])
    np.testing.assert_allclose(res["sigma_v0_eff"], [18e3, 36e3 - 9.81e3, 54e3 - 19.62e3])
    for k in ("depth", "qt", "fs", "sigma_v0", "sigma_v0_eff", "Qt", "Fr", "Ic", "n", "Qtn",
              "zone_1990", "zone_1986"):
        assert res[k].shape == (3,)
    o = r.normalise(res["qt"], fs, res["sigma_v0"], res["sigma_v0_eff"])
    np.testing.assert_allclose(res["Ic"], o["Ic"])


def test_classify_arrays_given_stresses_and_errors():
    depth = np.array([1.0, 2.0])
    qt = np.array([5.0, 6.0]) * MPA
    fs = np.array([40.0, 50.0]) * KPA
    res = r.classify_arrays(depth, qt, fs, sigma_v0=[20e3, 40e3], sigma_v0_eff=[15e3, 30e3])
    np.testing.assert_allclose(res["Qt"], (qt - [20e3, 40e3]) / [15e3, 30e3])
    assert np.all(np.isnan(res["u2"]))
    with pytest.raises(ValueError):
        r.classify_arrays(depth, qt, fs)
    with pytest.raises(ValueError):
        r.classify_arrays(depth, qt, fs, unit_weight=18e3, sigma_v0=[1, 2], sigma_v0_eff=[1, 2])
    with pytest.raises(ValueError):
        r.classify_arrays(depth, qt, fs, sigma_v0=[1, 2])
    with pytest.raises(ValueError, match="increasing"):
        r.classify_arrays(np.array([2.0, 1.0]), qt, fs, unit_weight=18e3)


# ======================================================================= file reading
def test_read_field_csv():
    d = r.read_cpt_csv(FIELD_CPT)
    assert d["format"] == "field"
    assert len(d["depth"]) == 2765
    assert d["water_depth"] == pytest.approx(0.94)
    assert d["depth"][0] == 0.0 and d["depth"][-1] == pytest.approx(27.64)
    assert d["qc"][2] == pytest.approx(0.11 * MPA)  # MPa -> Pa
    assert d["fs"][0] == pytest.approx(10.0)  # 0.00001 MPa
    assert d["u2"][2] == pytest.approx(90.0)  # 0.00009 MPa
    assert d["qt"] is None and d["unit_weight"] is None


def test_read_simple_csv(tmp_path):
    p = tmp_path / "simple.csv"
    p.write_text(
        "# a virtual CPT\n"
        "depth_m,qt_MPa,fs_MPa,u2_MPa,unit_weight_kN_m3\n"
        "0.5,5.0,0.05,,18\n"
        "1.0,6.0,0.06,0.01,19\n"
    )
    d = r.read_cpt_csv(p)
    assert d["format"] == "simple"
    np.testing.assert_allclose(d["qt"], [5e6, 6e6])
    np.testing.assert_allclose(d["fs"], [5e4, 6e4])
    np.testing.assert_allclose(d["unit_weight"], [18e3, 19e3])
    assert np.isnan(d["u2"][0]) and d["u2"][1] == pytest.approx(1e4)
    res = r.classify_cpt(d)
    np.testing.assert_allclose(res["sigma_v0"], [9e3, 9e3 + 0.5 * 37e3 * 0.5])
    np.testing.assert_allclose(res["qt"], [5e6, 6e6])  # not re-corrected with u2


def test_read_simple_csv_default_unit_weight(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text("depth_m,qt_MPa,fs_MPa,u2_MPa,unit_weight_kN_m3\n1.0,5.0,0.05,,\n2.0,5.0,0.05,,\n")
    d = r.read_cpt_csv(p)
    assert d["unit_weight"] is None and d["u2"] is None
    res = r.classify_cpt(d, unit_weight=20e3, water_depth=0.0)
    np.testing.assert_allclose(res["sigma_v0"], [20e3, 40e3])
    np.testing.assert_allclose(res["sigma_v0_eff"], [20e3 - 9.81e3, 40e3 - 2 * 9.81e3])


@pytest.mark.parametrize(
    "text, line, col",
    [
        ("Depth (m),qc (MPa),fs (MPa),u2 (MPa)\n0.1,1.0,0.01,0\n0.2,abc,0.01,0\n", 3, 2),
        ("GWL:,1.0,m\nDepth (m),qc (MPa),fs (MPa),u2 (MPa)\n0.1,1.0,0.01,0\n0.2,1.0,0.01,x\n", 4, 4),
        ("Depth (m),qc (MPa),fs (MPa),u2 (MPa)\n0.1,1.0,0.01,0\n0.1,1.0,0.01,0\n", 3, 1),
        ("depth_m,qt_MPa,fs_MPa,u2_MPa,unit_weight_kN_m3\n1,5,0.05,,18\n2,5,0.05,,\n", 3, 5),
        ("depth_m,qt_MPa,fs_MPa,u2_MPa,unit_weight_kN_m3\n1,5,0.05,,18\n2,5,nan,,18\n", 3, 3),
    ],
)
def test_bad_files_name_line_and_column(tmp_path, text, line, col):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(ValueError) as e:
        r.read_cpt_csv(p)
    msg = str(e.value)
    assert f"line {line}" in msg and f"column {col}" in msg, msg


def test_bad_files_other(tmp_path):
    p = tmp_path / "nohdr.csv"
    p.write_text("1,2,3,4\n")
    with pytest.raises(ValueError, match="line 1"):
        r.read_cpt_csv(p)
    p.write_text("Depth (m),qc (MPa),fs (MPa),u2 (MPa)\n")
    with pytest.raises(ValueError, match="no data"):
        r.read_cpt_csv(p)
    p.write_text("Depth (m),qc (MPa),fs (MPa),u2 (MPa)\n0.1,1.0,0.01\n")
    with pytest.raises(ValueError, match="line 2"):
        r.read_cpt_csv(p)


# ======================================================================= end to end
@pytest.fixture(scope="module")
def field_result():
    return r.classify_cpt(r.read_cpt_csv(FIELD_CPT), unit_weight=18e3)


def test_field_cpt_is_physically_sensible(field_result):
    res = field_result
    print("\n" + r.summary(res))
    valid = (res["qt"] > res["sigma_v0"]) & (res["sigma_v0_eff"] > 0) & (res["fs"] > 0)
    assert valid.sum() == len(valid) - 1  # only the surface point (σ'v0 = 0) is invalid
    assert np.all(np.isfinite(res["Ic"][valid]))
    assert np.all((res["Ic"][valid] > 1.0) & (res["Ic"][valid] < 4.0))
    assert np.all((res["n"][valid] > 0.3) & (res["n"][valid] <= 1.0))
    z = res["zone_1990"]
    frac = {k: np.mean(z == k) for k in range(10)}
    for k in (3, 4, 5, 6):  # a layered clay / silt / sand profile
        assert frac[k] > 0.05, frac
    assert frac[1] + frac[8] + frac[9] < 0.05
    assert frac[7] < 0.01
    # zones 8/9 (very stiff) only in the dry crust above the water table (0.94 m)
    assert np.all(res["depth"][(z == 8) | (z == 9)] < 1.0)
    # the two charts agree on coarse vs fine
    z86 = res["zone_1986"]
    assert np.median(res["Ic"][valid & (z86 >= 8)]) < np.median(res["Ic"][valid & (z86 <= 4) & (z86 >= 3)])
    assert set(np.unique(z86[valid])) <= set(range(0, 13))
    assert np.all(res["qt"][valid & (z86 == 0)] < 0.1 * MPA)  # only below the 1986 chart


def test_plots_and_csv_written(field_result, tmp_path):
    png = r.plot_charts(field_result, tmp_path / "charts.png")
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    out = r.write_csv(field_result, tmp_path / "res.csv")
    with open(out, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:4] == ["depth_m", "qc_Pa", "u2_Pa", "qt_Pa"]
    assert "zone_1990" in rows[0] and "zone_1986" in rows[0]
    assert len(rows) == 2766
    i = rows[0].index("Ic")
    assert float(rows[100][i]) == pytest.approx(field_result["Ic"][99], rel=1e-5)


def test_cli(tmp_path, capsys):
    assert robertson_cli.main([str(FIELD_CPT), "--out", str(tmp_path)]) == 0
    png = tmp_path / "field_cpt_standard_1_robertson.png"
    csv_path = tmp_path / "field_cpt_standard_1_robertson.csv"
    assert png.stat().st_size > 20_000 and csv_path.stat().st_size > 100_000
    assert "zone_1990" in capsys.readouterr().out
    # "robertson" sub-command word is accepted and options parsed
    assert robertson_cli.main(["robertson", str(FIELD_CPT), "--out", str(tmp_path / "b"),
                   "--unit-weight", "19e3", "--water-depth", "2.0"]) == 0
    with open(tmp_path / "b" / "field_cpt_standard_1_robertson.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    k = rows[0].index("u0_Pa")
    assert float(rows[201][k]) == 0.0  # 2.00 m: at the water table


def test_cli_rejects_other_suffixes(tmp_path, capsys):
    h5 = tmp_path / "run.h5"
    h5.write_bytes(b"")
    assert robertson_cli.main([str(h5)]) == 2
    assert "HDF5" in capsys.readouterr().err
    txt = tmp_path / "run.txt"
    txt.write_text("x")
    assert robertson_cli.main([str(txt)]) == 2
    assert ".csv" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("Depth (m),qc (MPa),fs (MPa),u2 (MPa)\n0.1,x,0.01,0\n")
    assert robertson_cli.main([str(bad), "--out", str(tmp_path)]) == 2
    assert "line 2" in capsys.readouterr().err


# ======================================================================= field CPT headers (issue #17 item 12)
FIELD_ROWS = [(0.5, 5.0, 0.05, 0.01), (1.0, 6.0, 0.06, 0.02), (1.5, 7.0, 0.07, 0.03)]


def _field(tmp_path, header, rows, name="f.csv", gwl="GWL:,0.5,m\n"):
    p = tmp_path / name
    p.write_text(gwl + header + "\n" + "".join(",".join(f"{v:g}" for v in row) + "\n" for row in rows))
    return p


def test_field_columns_are_read_by_name_and_unit(tmp_path):
    ref = r.read_cpt_csv(_field(tmp_path, "Depth (m),qc (MPa),fs (MPa),u2 (MPa)", FIELD_ROWS, "a.csv"))
    # the same data with qc and fs swapped and in other units: the same numbers in SI
    rows = [(100 * z, 1e3 * fs, qc, 1e3 * u) for z, qc, fs, u in FIELD_ROWS]
    other = r.read_cpt_csv(_field(tmp_path, "Depth (cm),fs (kPa),qc (MPa),u2 (kPa)", rows, "b.csv"))
    for k in ("depth", "qc", "fs", "u2"):
        np.testing.assert_allclose(other[k], ref[k], rtol=1e-12)
    np.testing.assert_allclose(ref["qc"], [5e6, 6e6, 7e6])
    np.testing.assert_allclose(ref["fs"], [5e4, 6e4, 7e4])


@pytest.mark.parametrize("header, col, words", [
    ("Depth (ft),qc (MPa),fs (MPa),u2 (MPa)", 1, "ft"),
    ("Depth (m),qc (tsf),fs (MPa),u2 (MPa)", 2, "tsf"),
    ("Depth (m),qc (MPa),fs (m),u2 (MPa)", 3, "pressure"),
    ("Depth (m),foo (MPa),fs (MPa),u2 (MPa)", 2, "foo"),
    ("Depth (m),qc,fs (MPa),u2 (MPa)", 2, "unit"),
    ("Depth (m),qc (MPa),fs (MPa),qc (MPa)", 4, "twice"),
])
def test_field_headers_it_cannot_read_are_refused_naming_the_column(tmp_path, header, col, words):
    with pytest.raises(ValueError) as e:
        r.read_cpt_csv(_field(tmp_path, header, FIELD_ROWS))
    msg = str(e.value)
    assert f"line 2, column {col}" in msg and words in msg, msg


def test_a_field_file_without_qc_is_refused(tmp_path):
    with pytest.raises(ValueError, match="qc"):
        r.read_cpt_csv(_field(tmp_path, "Depth (m),fs (MPa),u2 (MPa)", [(0.5, 0.05, 0.0)]))


# ======================================================================= impossible data (issue #17 item 13)
@pytest.mark.parametrize("row, col, value", [
    ((1.0, 0.0, 0.06, 0.02), 2, "0"),          # qc = 0
    ((1.0, -6.0, 0.06, 0.02), 2, "-6"),        # qc < 0
    ((1.0, 2500.0, 0.06, 0.02), 2, "2500"),    # qc 2,500 MPa
    ((1.0, 6.0, -0.06, 0.02), 3, "-0.06"),     # fs < 0
    ((1.0, 6.0, 0.06, -50.0), 4, "-50"),       # u2 -50 MPa: water cavitates at -0.1 MPa
])
def test_physically_impossible_values_are_refused_naming_line_column_value(tmp_path, row, col, value):
    rows = [FIELD_ROWS[0], row, FIELD_ROWS[2]]
    with pytest.raises(ValueError) as e:
        r.read_cpt_csv(_field(tmp_path, "Depth (m),qc (MPa),fs (MPa),u2 (MPa)", rows))
    msg = str(e.value)
    assert f"line 4, column {col}" in msg and value in msg, msg


def test_negative_depth_and_water_table_above_ground_are_refused(tmp_path):
    rows = [(-0.5, 5.0, 0.05, 0.0)] + FIELD_ROWS[1:]
    with pytest.raises(ValueError, match=r"line 3, column 1.*-0\.5"):
        r.read_cpt_csv(_field(tmp_path, "Depth (m),qc (MPa),fs (MPa),u2 (MPa)", rows))
    with pytest.raises(ValueError, match=r"line 1.*-1.*above the ground"):
        r.read_cpt_csv(_field(tmp_path, "Depth (m),qc (MPa),fs (MPa),u2 (MPa)", FIELD_ROWS, gwl="GWL:,-1.0,m\n"))
    d = r.read_cpt_csv(_field(tmp_path, "Depth (m),qc (MPa),fs (MPa),u2 (MPa)", FIELD_ROWS))
    with pytest.raises(ValueError, match="water_depth"):
        r.classify_cpt(d, water_depth=-1.0)


@pytest.mark.parametrize("kw, words", [
    (dict(unit_weight=-5.0), "unit_weight"), (dict(unit_weight=0.0), "unit_weight"),
    (dict(unit_weight=18.0), r"in kN/m\^3"), (dict(a_net=7.0), "a_net"), (dict(a_net=0.0), "a_net"),
    (dict(cn_max=0.5), "cn_max"),
])
def test_impossible_parameters_are_refused(kw, words):
    d = r.read_cpt_csv(FIELD_CPT)
    with pytest.raises(ValueError, match=words):
        r.classify_cpt(d, **kw)


@pytest.mark.parametrize("args, flag", [(["--unit-weight", "-5"], "--unit-weight"),
                                        (["--unit-weight", "0"], "--unit-weight"),
                                        (["--a-net", "7"], "--a-net"), (["--water-depth", "-2"], "--water-depth"),
                                        (["--cn-max", "0.5"], "--cn-max")])
def test_cli_refuses_impossible_options(tmp_path, capsys, args, flag):
    assert robertson_cli.main([str(FIELD_CPT), "--out", str(tmp_path), *args]) == 2
    err = capsys.readouterr().err
    assert flag in err, err
    assert not list(tmp_path.iterdir())          # refused before any work


# ======================================================================= the CN cap (issue #17 item 17)
def _robertson_2009_by_hand(qt, fs, sv, se, cn_max, pa=100e3):
    """An independent scalar implementation of Robertson (2009) with CN = (pa/s'v0)^n <= cn_max (Robertson &
    Wride 1998): iterate n from 1 until it moves by < 1e-6."""
    import math
    qnet = qt - sv
    fr = 100.0 * fs / qnet
    n = 1.0
    for _ in range(500):
        cn = min((pa / se) ** n, cn_max)
        q = qnet / pa * cn
        ic = math.sqrt((3.47 - math.log10(q)) ** 2 + (math.log10(fr) + 1.22) ** 2)
        n_new = min(0.381 * ic + 0.05 * se / pa - 0.15, 1.0)
        if abs(n_new - n) < 1e-6:
            n = n_new
            break
        n = n_new
    cn = min((pa / se) ** n, cn_max)
    q = qnet / pa * cn
    return q, math.sqrt((3.47 - math.log10(q)) ** 2 + (math.log10(fr) + 1.22) ** 2), n, cn


@pytest.mark.parametrize("cn_max", [1.7, float("inf")])
def test_cn_cap_against_an_independent_computation(cn_max):
    d = r.read_cpt_csv(FIELD_CPT)
    res = r.classify_cpt(d, unit_weight=18e3, cn_max=cn_max)
    assert res["cn_max"] == cn_max
    ok = np.flatnonzero(np.isfinite(res["Ic"]))
    assert ok.size > 2000
    for i in ok[::7]:
        q, ic, n, cn = _robertson_2009_by_hand(res["qt"][i], res["fs"][i], res["sigma_v0"][i],
                                               res["sigma_v0_eff"][i], cn_max)
        assert res["Qtn"][i] == pytest.approx(q, rel=2e-3), i
        assert res["Ic"][i] == pytest.approx(ic, abs=2e-3), i
        assert res["CN"][i] == pytest.approx(cn, rel=2e-3), i
        assert res["n"][i] == pytest.approx(n, abs=2e-3), i


def test_the_cap_matters_on_the_shallow_field_cpt_and_is_reported():
    d = r.read_cpt_csv(FIELD_CPT)
    capped = r.classify_cpt(d, unit_weight=18e3)                       # the default: 1.7
    free = r.classify_cpt(d, unit_weight=18e3, cn_max=float("inf"))
    assert capped["cn_max"] == 1.7
    hit = np.isfinite(free["CN"]) & (free["CN"] > 1.7)
    assert 0.05 < hit.mean() < 0.5                       # the shallow rows (17 % of the shared CPT)
    assert np.all(capped["CN"][np.isfinite(capped["CN"])] <= 1.7 + 1e-12)
    assert np.nanmax(np.abs(capped["Ic"] - free["Ic"])) > 0.5
    same = ~hit & np.isfinite(free["Ic"])     # (the iteration may pass through the cap on its way: 1e-3 in n)
    np.testing.assert_allclose(capped["Ic"][same], free["Ic"][same], atol=1e-3)
    assert "CN capped at 1.7" in r.summary(capped) and "Robertson & Wride 1998" in r.summary(capped)
    assert "no cap" in r.summary(free)


def test_cli_reports_the_cap(tmp_path, capsys):
    assert robertson_cli.main([str(FIELD_CPT), "--out", str(tmp_path)]) == 0
    assert "CN capped at 1.7" in capsys.readouterr().out
    assert robertson_cli.main([str(FIELD_CPT), "--out", str(tmp_path / "b"), "--cn-max", "inf"]) == 0
    assert "no cap" in capsys.readouterr().out


# ======================================================================= messages, not tracebacks (issue #17 item 15)
def test_cli_out_pointing_at_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("x")
    assert robertson_cli.main([str(FIELD_CPT), "--out", str(f)]) == 2
    err = capsys.readouterr().err
    assert str(f) in err and "not a folder" in err


def test_cli_non_utf8_cpt_is_refused_naming_the_file(tmp_path, capsys):
    f = tmp_path / "latin1.csv"
    f.write_bytes("GWL:,0.5,m\nDepth (m),qc (MPa),fs (MPa),u2 (MPa)\n0.5,5,0.05,0 \xb0\n".encode("latin-1"))
    assert robertson_cli.main([str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(f) in err and "UTF-8" in err


def test_chart_points_one_marker_per_run(tmp_path):
    """The study's chart: each run's steady point where classify_arrays puts it, one labelled marker each."""
    import matplotlib.pyplot as plt

    pts = {k: r.classify_arrays(np.array([0.1]), np.array([q]), np.array([f]), sigma_v0=np.array([122e3]),
                                sigma_v0_eff=np.array([122e3])) for k, q, f in (("a", 20e6, 100e3), ("b", 30e6, 150e3))}
    closed = plt.close
    figs = []
    plt.close = lambda fig=None: figs.append(fig)      # keep the figure to read its points
    try:
        png = r.plot_chart_points(pts, tmp_path / "pts.png", title="t")
    finally:
        plt.close = closed
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    ax90, ax86 = figs[0].axes[:2]
    got = {c.get_label(): c.get_offsets()[0] for c in ax86.collections if c.get_label() in pts}
    assert got["b"][0] == pytest.approx(0.5) and got["b"][1] == pytest.approx(30.0)    # Rf [%], qt [MPa]
    got = {c.get_label(): c.get_offsets()[0] for c in ax90.collections if c.get_label() in pts}
    assert got["a"][1] == pytest.approx(pts["a"]["Qtn"][0]) and got["a"][0] == pytest.approx(pts["a"]["Fr"][0])
    closed(figs[0])
