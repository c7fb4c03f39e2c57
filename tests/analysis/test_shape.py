"""Particle shape -> rolling friction (vcc.analysis.shape): law, sphericity sources, size correlation, presets."""
import math

import numpy as np
import pytest

from vcc.analysis import shape as S
from vcc.analysis import sphericity as SPH
from vcc.analysis.shape import (
    PRESETS,
    ROTATION_PRESETS,
    EmpiricalSphericity,
    MomentSphericity,
    RollingFrictionLaw,
    RotationPreset,
    assign_rolling_friction,
    contact_mu_r,
    from_perimeter_csv,
    histogram_table,
    plot_histograms,
    preset,
    rank_correlation,
    rotation_preset,
    single_value_mu_r,
)


# --- law ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("psi, mu", [(0.85, 0.85), (0.90, 0.51), (0.95, 0.31), (1.0, 0.196)])
def test_law_sanity_values(psi, mu):
    assert RollingFrictionLaw().mu_r(psi) == pytest.approx(mu, rel=0.01)


def test_law_vectorised_and_defaults():
    law = RollingFrictionLaw()
    assert (law.a, law.b) == (0.1963, -8.982)
    x = np.array([[0.85, 0.9], [0.95, 1.0]])
    out = law.mu_r(x)
    assert out.shape == x.shape
    np.testing.assert_allclose(out, 0.1963 * x ** -8.982)
    assert isinstance(law.mu_r(0.9), float)
    assert law(1.0) == pytest.approx(0.1963)
    np.testing.assert_allclose(law.psi(law.mu_r(x)), x)


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.0001, np.nan, np.inf])
def test_law_rejects_psi_outside_unit_interval(bad):
    with pytest.raises(ValueError, match=r"psi.*\(0, 1\]"):
        RollingFrictionLaw().mu_r(np.array([0.9, bad]))


@pytest.mark.parametrize("kw, field", [({"a": 0.0}, "a"), ({"a": -1.0}, "a"), ({"b": np.nan}, "b"),
                                       ({"a": "x"}, "a")])
def test_law_validation_names_field(kw, field):
    with pytest.raises(ValueError, match=rf"RollingFrictionLaw\.{field} = "):
        RollingFrictionLaw(**kw)


def test_law_frozen():
    with pytest.raises(Exception):
        RollingFrictionLaw().a = 1.0


# --- moment-fitted presets ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(PRESETS))
def test_preset_moments_on_1e5_samples(name):
    src = preset(name)
    m, s, g = PRESETS[name]
    psi = src.sample(100_000, np.random.default_rng(2024))
    assert np.all((psi > 0.0) & (psi <= 1.0))
    x = psi - psi.mean()
    std = x.std()
    skew = np.mean(x ** 3) / std ** 3
    assert abs(psi.mean() - m) < 0.01
    assert abs(std - s) < 0.01
    assert abs(skew - g) < 0.1
    rep = src.fit_report()
    for k, t in zip(("mean", "std", "skew"), (m, s, g)):
        assert rep["target"][k] == t
        assert rep["achieved"][k] == pytest.approx(t, rel=1e-9, abs=1e-12)
    assert src.support()[1] <= 1.0


def test_preset_values_and_errors():
    assert {k: PRESETS[k] for k in ("hostun", "caicos", "ottawa")} == {
        "hostun": (0.82, 0.06, -0.75), "caicos": (0.94, 0.04, -1.89), "ottawa": (0.88, 0.05, -1.55)}
    assert set(PRESETS) == {"hostun", "caicos", "ottawa", "ticino"}
    assert preset("Hostun").name == "hostun"
    with pytest.raises(ValueError, match="ticino"):     # the error lists the allowed names
        preset("toyoura")


def test_ticino_preset_gives_the_calibrated_rolling_friction():
    """Seed 000 (Ticino, 6,713 balls): mu_r between 0.35 and 0.45. Through mu_r = 0.1963 psi^-8.982 the
    preset's psi (0.925 +- 0.0065) must put ~95 % of the grains there, the mean near 0.40 -- not Hostun's
    mean ~1.6 with grains up to ~100."""
    psi, mu = assign_rolling_friction(100_000, "ticino", None, np.random.default_rng(7))
    assert abs(psi.mean() - 0.925) < 0.001 and 0.91 < np.median(psi) < 0.94
    inside = np.mean((mu >= 0.35) & (mu <= 0.45))
    assert 0.92 < inside < 0.98, inside
    assert 0.38 < mu.mean() < 0.42 and mu.max() < 0.7
    # the inverted law at the range's ends: psi 0.9118 and 0.9377
    assert 0.1963 * 0.9118 ** -8.982 == pytest.approx(0.45, rel=2e-3)
    assert 0.1963 * 0.9377 ** -8.982 == pytest.approx(0.35, rel=2e-3)


@pytest.mark.parametrize("m, s, g", [(0.80, 0.05, 0.0), (0.70, 0.08, 0.5), (0.90, 0.03, -0.3),
                                     (0.50, 0.10, 0.0)])
def test_upper_one_case_fits_other_moments(m, s, g):
    src = MomentSphericity(m, s, g)
    assert src.family == "beta"
    assert src.params["upper"] == 1.0 and src.params["lower"] >= -1e-12
    ach = src.fitted_moments()
    assert ach["mean"] == pytest.approx(m, abs=1e-9)
    assert ach["std"] == pytest.approx(s, abs=1e-9)
    assert ach["skew"] == pytest.approx(g, abs=1e-7)
    rep = src.fit_report(n_samples=100_000, rng=5)
    assert abs(rep["sampled"]["mean"] - m) < 0.01 and abs(rep["sampled"]["std"] - s) < 0.01
    assert abs(rep["sampled"]["skew"] - g) < 0.1
    psi = src.sample(10_000, np.random.default_rng(1))
    assert np.all((psi > 0.0) & (psi <= 1.0))


def test_presets_pin_lower_bound_at_zero_and_stay_below_one():
    # all three measured sands are more left-skewed than a beta on [lower >= 0, 1] allows
    for name in ("hostun", "caicos", "ottawa"):
        p = preset(name).params
        assert p["lower"] == 0.0 and 0.9 < p["upper"] < 1.0
        assert p["alpha"] > 8.982            # so that E[psi^-8.982] (the mean mu_r) is finite


def test_two_cases_meet_continuously():
    m, s = 0.85, 0.05
    k = m * (1 - m) / (s * s) - 1            # the plain beta on [0, 1] with this mean and std
    a, b = m * k, (1 - m) * k
    g0 = SPH._beta_skew(a, b)
    lo = MomentSphericity(m, s, g0 - 1e-9).params
    hi = MomentSphericity(m, s, g0 + 1e-9).params
    assert lo["lower"] == 0.0 and hi["upper"] == 1.0
    for key in ("lower", "upper", "alpha", "beta"):
        assert lo[key] == pytest.approx(hi[key], rel=1e-5, abs=1e-6)
    assert MomentSphericity(m, s, 0.0).params["upper"] == 1.0
    with pytest.raises(TypeError):
        MomentSphericity(m, s, 0.0).params["upper"] = 2.0     # read-only


@pytest.mark.parametrize("kw, field", [
    ({"mean": 1.0, "std": 0.05, "skew": -1.0}, "mean"),
    ({"mean": 0.9, "std": 0.0, "skew": -1.0}, "std"),
    ({"mean": 0.9, "std": 0.5, "skew": -1.0}, "std"),
    ({"mean": 0.9, "std": 0.05, "skew": np.nan}, "skew"),
    ({"mean": 0.9, "std": 0.05, "skew": 5.0}, "skew"),      # too right-skewed for psi <= 1
    ({"mean": 0.9, "std": 0.05, "skew": -20.0}, "skew"),    # too left-skewed for psi >= 0
])
def test_moment_validation(kw, field):
    with pytest.raises(ValueError, match=rf"MomentSphericity\.{field} = "):
        MomentSphericity(**kw)


def test_cross_check_with_scipy_if_present():
    stats = pytest.importorskip("scipy.stats")
    src = preset("caicos")
    p = src.params
    dist = stats.beta(p["alpha"], p["beta"], loc=p["lower"], scale=p["upper"] - p["lower"])
    mean, var, skew = dist.stats(moments="mvs")
    assert (float(mean), math.sqrt(float(var)), float(skew)) == pytest.approx((0.94, 0.04, -1.89), abs=1e-9)
    law = RollingFrictionLaw()
    assert dist.expect(lambda x: law.a * x ** law.b) == pytest.approx(S.expected_mu_r(src), rel=1e-6)
    b = MomentSphericity(0.8, 0.05, 0.0)
    bp = b.params
    d2 = stats.beta(bp["alpha"], bp["beta"], loc=bp["lower"], scale=1 - bp["lower"])
    mean, var, skew = d2.stats(moments="mvs")
    assert (float(mean), math.sqrt(float(var)), float(skew)) == pytest.approx((0.8, 0.05, 0.0), abs=1e-7)
    psi = src.sample(20_000, 3)
    assert stats.kstest(psi, dist.cdf).pvalue > 1e-3


# --- CSV sources ----------------------------------------------------------------------------------------
def _write(tmp_path, text, name="g.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_empirical_from_csv_and_resampling(tmp_path):
    p = _write(tmp_path, "# Hostun grains\nid,PSI ,volume_mm3\n1,0.80,0.02\n\n2,0.90,0.03\n3,0.70,0.01\n")
    src = EmpiricalSphericity.from_csv(p)
    np.testing.assert_array_equal(src.psi, [0.8, 0.9, 0.7])
    assert src.name == "g.csv"
    out = src.sample(3000, np.random.default_rng(0))
    assert set(np.unique(out)) <= {0.7, 0.8, 0.9}
    assert len(np.unique(out)) == 3
    assert src.moments()["mean"] == pytest.approx(0.8)
    with pytest.raises(ValueError):
        src.psi[0] = 0.5   # read-only


def test_perimeter_conversion(tmp_path):
    assert S.perimeter_to_true_sphericity(0.8) == pytest.approx(1.075 * 0.8 - 0.067)
    p = _write(tmp_path, "sp\n0.80\n0.90\n0.95\n")
    src = from_perimeter_csv(p)
    np.testing.assert_allclose(src.psi, [0.793, 0.9005, 0.95425])
    assert EmpiricalSphericity.from_perimeter_csv(p).psi.tolist() == src.psi.tolist()
    p2 = _write(tmp_path, "sp\n0.80\n1.00\n", "p2.csv")
    with pytest.raises(ValueError, match=r"line 3.*psi must be in \(0, 1\]"):
        from_perimeter_csv(p2)
    assert from_perimeter_csv(p2, clip_to_one=True).psi.tolist() == pytest.approx([0.793, 1.0])


@pytest.mark.parametrize("text, line", [
    ("psi\n0.8\n1.2\n", 3),
    ("psi\n0.8\n0.9\n0\n", 4),
    ("psi\n0.8\n-0.5\n", 3),
    ("# c\npsi\n0.8\nabc\n", 4),
    ("id,psi\n1,0.8\n2,\n", 3),
    ("id,psi\n1,0.8\n2\n", 3),
    ("psi\nnan\n", 2),
    ("size\n0.8\n", 1),      # no psi column
])
def test_bad_csv_names_line(tmp_path, text, line):
    with pytest.raises(ValueError, match=rf"line {line}\b"):
        EmpiricalSphericity.from_csv(_write(tmp_path, text))


@pytest.mark.parametrize("text", ["", "# only a comment\n\n", "psi\n"])
def test_empty_csv(tmp_path, text):
    with pytest.raises(ValueError, match="empty|no data"):
        EmpiricalSphericity.from_csv(_write(tmp_path, text))


def test_bad_perimeter_csv_names_line(tmp_path):
    with pytest.raises(ValueError, match=r"line 3\b.*perimeter"):
        from_perimeter_csv(_write(tmp_path, "sp\n0.9\n1.5\n"))


def test_empirical_validation():
    with pytest.raises(ValueError, match=r"EmpiricalSphericity\.psi\[1\]"):
        EmpiricalSphericity([0.5, 1.5])
    with pytest.raises(ValueError, match=r"EmpiricalSphericity\.psi = "):
        EmpiricalSphericity([])
    with pytest.raises(ValueError, match=r"EmpiricalSphericity\.psi = "):
        EmpiricalSphericity(["a", "b"])


# --- size correlation ------------------------------------------------------------------------------------
def test_size_correlation_achieved_and_marginal_kept():
    rng = np.random.default_rng(11)
    n = 20_000
    d = rng.uniform(0.3e-3, 0.9e-3, n)   # diameters [m]
    src = preset("hostun")
    psi = src.sample(n, rng, sizes=d, size_correlation=-0.26)
    assert abs(rank_correlation(psi, d ** 3) - (-0.26)) < 0.05
    assert np.all((psi > 0) & (psi <= 1))
    m = SPH._moments(psi)
    assert abs(m["mean"] - 0.82) < 0.01 and abs(m["std"] - 0.06) < 0.01 and abs(m["skew"] + 0.75) < 0.1
    # same draws with and without correlation: the values are only reordered
    a = src.sample(n, np.random.default_rng(5), sizes=d, size_correlation=0.0)
    b = src.sample(n, np.random.default_rng(5), sizes=d, size_correlation=0.5)
    np.testing.assert_array_equal(np.sort(a), np.sort(b))
    assert abs(rank_correlation(b, d)) > 0.4
    assert abs(rank_correlation(a, d)) < 0.05


def test_size_correlation_empirical_and_scipy():
    rng = np.random.default_rng(3)
    n = 20_000
    d = rng.lognormal(0.0, 0.3, n)
    src = EmpiricalSphericity(rng.uniform(0.6, 1.0, 500))
    _, mu = assign_rolling_friction(n, src, RollingFrictionLaw(), rng, sizes=d, size_correlation=-0.26)
    psi = src.sample(n, rng, sizes=d, size_correlation=-0.26)
    assert abs(rank_correlation(psi, d) + 0.26) < 0.05
    assert rank_correlation(mu, d) > 0.2        # mu_r decreases with psi
    stats = pytest.importorskip("scipy.stats")
    assert rank_correlation(psi, d) == pytest.approx(stats.spearmanr(psi, d).statistic, abs=1e-12)


def test_size_correlation_validation():
    src = preset("ottawa")
    with pytest.raises(ValueError, match="size_correlation.*needs sizes"):
        src.sample(10, 0, size_correlation=-0.2)
    with pytest.raises(ValueError, match=r"size_correlation = 1\.5"):
        src.sample(10, 0, sizes=np.ones(10), size_correlation=1.5)
    with pytest.raises(ValueError, match="sizes"):
        src.sample(10, 0, sizes=np.ones(9), size_correlation=-0.2)
    with pytest.raises(ValueError, match="sizes"):
        src.sample(3, 0, sizes=[1.0, 0.0, 1.0], size_correlation=-0.2)
    with pytest.raises(ValueError, match=r"\.n = "):
        src.sample(-1, 0)
    assert src.sample(0, 0).shape == (0,)


# --- per particle / per contact -------------------------------------------------------------------------
def test_assign_rolling_friction():
    psi, mu = assign_rolling_friction(1000, "caicos", RollingFrictionLaw(), np.random.default_rng(0))
    assert psi.shape == mu.shape == (1000,)
    np.testing.assert_allclose(mu, 0.1963 * psi ** -8.982)
    assert np.all(mu >= 0.1963 * 0.9999)
    with pytest.raises(ValueError, match="source"):
        assign_rolling_friction(10, 3.0, RollingFrictionLaw(), 0)


def test_contact_mu_r_is_min():
    i = np.array([0.2, 1.5, np.inf, 0.0])
    j = np.array([0.3, 0.7, 2.0, np.inf])
    np.testing.assert_array_equal(contact_mu_r(i, j), [0.2, 0.7, 2.0, 0.0])
    assert contact_mu_r(0.4, 0.3) == 0.3
    np.testing.assert_array_equal(contact_mu_r(i, 1.0), np.minimum(i, 1.0))
    with pytest.raises(ValueError, match="mu_r_i"):
        contact_mu_r([-0.1], [0.2])
    with pytest.raises(ValueError, match="mu_r_j"):
        contact_mu_r([0.1], [np.nan])


# --- rotation presets -----------------------------------------------------------------------------------
def test_rotation_presets():
    assert list(ROTATION_PRESETS) == ["free", "fixed", "single_low", "single_high", "variable_low",
                                      "variable_high"]
    law = RollingFrictionLaw()
    free, fixed = rotation_preset("free"), rotation_preset("fixed")
    assert (free.rotation_mode, free.mu_r_constant, free.sphericity_source) == ("free", 0.0, None)
    assert (fixed.rotation_mode, fixed.mu_r_constant, fixed.sphericity_source) == ("fixed", None, None)
    lo, hi = rotation_preset("single_low"), rotation_preset("single_high")
    assert lo.mu_r_constant == pytest.approx(single_value_mu_r("caicos"), rel=2e-3)
    assert hi.mu_r_constant == pytest.approx(single_value_mu_r("hostun"), rel=2e-3)
    for name, c in (("caicos", lo.mu_r_constant), ("hostun", hi.mu_r_constant)):   # Monte Carlo agrees
        mc = law(preset(name).sample(200_000, 9)).mean()
        assert mc == pytest.approx(c, rel=0.02)
    assert rotation_preset("variable_low").sphericity_source == "caicos"
    assert rotation_preset("variable_high").sphericity_source == "hostun"
    rng = np.random.default_rng(0)
    assert np.all(free.assign(5, rng)[1] == 0.0)
    assert np.all(np.isinf(fixed.assign(5, rng)[1]))
    psi, mu = rotation_preset("variable_high").assign(2000, rng)
    np.testing.assert_allclose(mu, law(psi))
    assert rotation_preset("single_high").assign(3, rng)[0] is None
    # variable low/high bracket the single values in median
    assert np.median(rotation_preset("variable_low").assign(20000, rng)[1]) < hi.mu_r_constant
    with pytest.raises(ValueError, match="ticino"):
        rotation_preset("ticino")


def test_single_value_stats():
    law = RollingFrictionLaw()
    assert single_value_mu_r("hostun", stat="median", n=200_000) == pytest.approx(
        law(float(np.median(preset("hostun").sample(200_000, 12345)))), rel=1e-8)
    assert single_value_mu_r("caicos", stat="at_mean_psi") == pytest.approx(law(0.94))
    assert single_value_mu_r("hostun") > single_value_mu_r("hostun", stat="at_mean_psi")   # Jensen
    emp = EmpiricalSphericity([0.8, 0.9])
    assert S.expected_mu_r(emp) == pytest.approx(0.5 * (law(0.8) + law(0.9)))
    beta_l = MomentSphericity(0.8, 0.05, 0.0)                 # lower > 0: Monte Carlo
    assert S.expected_mu_r(beta_l, n=200_000) == pytest.approx(law(beta_l.sample(200_000, 4)).mean(), rel=0.01)
    with pytest.raises(ValueError, match="stat"):
        single_value_mu_r("hostun", stat="mode")


@pytest.mark.parametrize("kw, field", [
    ({"name": "x", "rotation_mode": "rolling"}, "rotation_mode"),
    ({"name": "", "rotation_mode": "free"}, "name"),
    ({"name": "x", "rotation_mode": "free", "mu_r_constant": 0.3}, "mu_r_constant"),
    ({"name": "x", "rotation_mode": "fixed", "mu_r_constant": 1.0}, "mu_r_constant"),
    ({"name": "x", "rotation_mode": "fixed", "sphericity_source": "hostun"}, "sphericity_source"),
    ({"name": "x", "rotation_mode": "resisted"}, "mu_r_constant"),
    ({"name": "x", "rotation_mode": "resisted", "mu_r_constant": 0.5, "sphericity_source": "hostun"},
     "mu_r_constant"),
    ({"name": "x", "rotation_mode": "resisted", "mu_r_constant": -0.5}, "mu_r_constant"),
    ({"name": "x", "rotation_mode": "resisted", "sphericity_source": "toyoura"}, "sphericity_source"),   # not a preset
    ({"name": "x", "rotation_mode": "resisted", "mu_r_constant": np.inf}, "mu_r_constant"),
])
def test_rotation_preset_validation(kw, field):
    with pytest.raises(ValueError, match=rf"RotationPreset\.{field} = "):
        RotationPreset(**kw)


# --- histograms ------------------------------------------------------------------------------------------
def test_histogram_table_and_plot(tmp_path):
    psi, mu = assign_rolling_friction(5000, "hostun", RollingFrictionLaw(), 1)
    t = histogram_table(psi, mu, bins=15)
    assert t["psi_counts"].sum() == 5000 and t["mu_r_counts"].sum() == 5000
    assert t["psi_counts"].size == 15 and t["mu_r_edges"].size == 16
    assert t["mu_r_edges"][0] == pytest.approx(mu.min()) and t["mu_r_nonfinite"] == 0
    t2 = histogram_table(psi, mu, bins=(np.linspace(0, 1, 11), 5), log_mu_r=False)
    assert t2["psi_counts"].size == 10
    np.testing.assert_allclose(np.diff(t2["mu_r_edges"]), np.diff(t2["mu_r_edges"])[0])
    t3 = histogram_table(psi[:4], np.full(4, np.inf), bins=4)
    assert t3["mu_r_nonfinite"] == 4 and t3["mu_r_counts"].size == 0
    pytest.importorskip("matplotlib")
    out = plot_histograms(psi, mu, tmp_path / "h.png", title="Hostun")
    data = (tmp_path / "h.png").read_bytes()
    assert out.endswith("h.png") and data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    with pytest.raises(ValueError, match="psi"):
        histogram_table([1.2], [0.2])
