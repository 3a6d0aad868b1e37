"""Risk statistics against analytic answers: binomial coverage, censoring, API rules."""
import math
import re

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from uqspline.uq import risk

MEAN_RPM, SD_RPM = 4000.0, 200.0  # threshold ~ Normal(4000, 200) r/min
P_BELOW_3700 = stats.norm.cdf(-1.5)  # P(threshold < 3700 r/min), exact


def normal_thresholds(n, seed):
    return np.random.default_rng(seed).normal(MEAN_RPM, SD_RPM, n)


# ---------------------------------------------------------------- probability_estimate
def test_estimate_interval_covers_exact_normal_exceedance():
    est = risk.probability_estimate(normal_thresholds(20000, seed=1) < 3700.0)
    assert est.lower <= P_BELOW_3700 <= est.upper
    assert est.standard_error == pytest.approx(math.sqrt(est.p * (1 - est.p) / est.n))
    assert est.relative_error == pytest.approx(est.standard_error / est.p)
    assert abs(est.p - P_BELOW_3700) < 4 * est.standard_error


def test_clopper_pearson_bounds_match_scipy_binomtest():
    for k, n in [(0, 50), (3, 50), (50, 50), (17, 1000)]:
        est = risk.probability_estimate(np.arange(n) < k, confidence=0.9)
        ci = stats.binomtest(k, n).proportion_ci(confidence_level=0.9, method="exact")
        assert (est.lower, est.upper) == pytest.approx((ci.low, ci.high), rel=1e-10, abs=1e-15)
        one_sided = stats.binomtest(k, n, alternative="less").proportion_ci(0.9, method="exact")
        assert est.upper_one_sided == pytest.approx(one_sided.high, rel=1e-10)


def test_ci_coverage_over_repeated_seeds_is_nominal():
    """Over 1000 independent studies the 95 % interval covers Phi(-1.5) about 95 % of the time."""
    reps, n = 1000, 400
    rng = np.random.default_rng(2024)
    indicators = rng.normal(MEAN_RPM, SD_RPM, (reps, n)) < 3700.0
    covered = 0
    for row in indicators:
        est = risk.probability_estimate(row)
        covered += est.lower <= P_BELOW_3700 <= est.upper
    coverage = covered / reps
    # Clopper-Pearson is conservative (coverage >= 95 % for every p); allow 3 binomial SDs below.
    tolerance = 3 * math.sqrt(0.95 * 0.05 / reps)
    assert 0.95 - tolerance <= coverage <= 0.995, coverage


def test_zero_count_statement_is_a_bound_not_zero():
    est = risk.probability_estimate(np.zeros(10000, dtype=bool))
    assert est.p == 0 and est.k == 0 and est.n == 10000
    assert est.upper_one_sided == pytest.approx(1 - 0.05 ** (1 / 10000))  # rule of three
    text = est.statement()
    assert text == "P(unstable) is below 3.0e-04 with 95 % confidence (0 of 10000 samples)"
    assert not re.search(r"(=|is)\s*0(\.0*)?(\s|$|\()", text)
    assert est.relative_error == math.inf


def test_all_events_statement_is_a_lower_bound():
    est = risk.probability_estimate(np.ones(10000, dtype=bool), confidence=0.99)
    assert est.lower_one_sided == pytest.approx(0.01 ** (1 / 10000))
    assert est.statement("P(x)") == (
        "P(x) is above 1 - 4.6e-04 with 99 % confidence (10000 of 10000 samples)"
    )


def test_estimate_rejects_nan_and_empty():
    with pytest.raises(ValueError, match="NaN"):
        risk.probability_estimate(np.array([1.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="at least one sample"):
        risk.probability_estimate(np.array([], dtype=bool))
    with pytest.raises(ValueError, match="confidence must be in"):
        risk.probability_estimate([True], confidence=95)


# ---------------------------------------------------------------- P(unstable) vs speed
def test_p_unstable_vs_speed_covers_normal_cdf():
    speeds = np.array([3500.0, 3700.0, 4000.0, 4300.0])
    t = normal_thresholds(20000, seed=3)
    table = risk.p_unstable_vs_speed(t, np.zeros_like(t, dtype=bool), speeds)
    exact = stats.norm.cdf((speeds - MEAN_RPM) / SD_RPM)
    assert (table["lower"] <= exact).all() and (exact <= table["upper"]).all()
    assert table["resolved"].all()
    assert list(table.columns[:5]) == ["speed_rpm", "p", "se", "lower", "upper"]


def test_censored_sample_is_stable_up_to_its_censoring_value_and_unknown_beyond():
    # Two samples: threshold at 3000 r/min; no threshold up to 6000 r/min (censored).
    t = np.array([3000.0, 6000.0])
    c = np.array([False, True])
    table = risk.p_unstable_vs_speed(t, c, [2999.0, 3000.0, 6000.0])
    assert table["p"].tolist() == [0.0, 0.5, 0.5]  # threshold <= speed is unstable
    with pytest.raises(ValueError, match="6001 r/min lies above the analysed range"):
        risk.p_unstable_vs_speed(t, c, [6001.0])
    flagged = risk.p_unstable_vs_speed(t, c, [6001.0], beyond_range="flag").iloc[0]
    assert not flagged["resolved"] and math.isnan(flagged["p"])
    assert flagged["n_unresolved"] == 1
    # The bracket: the unknown sample stable (k = 1) ... unstable (k = 2).
    assert flagged["lower"] == pytest.approx(stats.beta.ppf(0.025, 1, 2))
    assert flagged["upper"] == 1.0


def test_flagged_bracket_contains_truth_beyond_range():
    t = np.random.default_rng(4).normal(5500.0, 400.0, 5000)
    c = t > 6000.0
    t[c] = 6000.0
    table = risk.p_unstable_vs_speed(t, c, [5800.0, 6500.0], beyond_range="flag")
    exact = stats.norm.cdf((np.array([5800.0, 6500.0]) - 5500.0) / 400.0)
    assert (table["lower"] <= exact).all() and (exact <= table["upper"]).all()
    assert table["resolved"].tolist() == [True, False]


def test_nan_threshold_is_refused():
    with pytest.raises(ValueError, match="NaN at positions \\[1\\]"):
        risk.p_unstable_vs_speed([3000.0, np.nan], [False, False], [3500.0])


# ---------------------------------------------------------------- 2-D maps
def test_probability_map_recovers_cell_probabilities():
    rng = np.random.default_rng(5)
    speeds = np.array([3000.0, 4000.0, 5000.0])
    pressures = np.array([0.0, 0.2, 0.4])
    truth = {(s, q): 0.3 * (s - 2500) / 2500 * (1 - q) for s in speeds for q in pressures}
    rows = [(s, q) for (s, q) in truth for _ in range(4000)]
    df = pd.DataFrame(rows, columns=["speed_rpm", "sfd_supply_pressure_MPa"])
    p_true = np.array([truth[r] for r in rows])
    df["unstable"] = rng.random(len(df)) < p_true
    pmap = risk.probability_map(df, "speed_rpm", "sfd_supply_pressure_MPa", "unstable")
    p = pmap.p
    assert p.shape == (3, 3) and list(p.columns) == speeds.tolist()
    for (s, q), value in truth.items():
        cell = pmap.table.query("speed_rpm == @s and sfd_supply_pressure_MPa == @q").iloc[0]
        assert cell["n"] == 4000
        assert cell["lower"] <= value <= cell["upper"]
        assert abs(p.loc[q, s] - value) <= 4 * math.sqrt(value * (1 - value) / 4000) + 1e-12
    assert pmap.se.loc[0.0, 5000.0] == pytest.approx(
        math.sqrt(p.loc[0.0, 5000.0] * (1 - p.loc[0.0, 5000.0]) / 4000)
    )


def test_probability_map_bins_scattered_samples():
    rng = np.random.default_rng(6)
    df = pd.DataFrame({"x": rng.uniform(0, 2, 2000), "y": rng.uniform(0, 1, 2000)})
    df["hit"] = df["x"] > 1.0  # P = 0 in the left bin, 1 in the right one
    pmap = risk.probability_map(df, "x", "y", "hit", x_edges=[0, 1, 2], y_edges=[0, 1])
    assert pmap.p.loc[0.5].tolist() == [0.0, 1.0]
    assert pmap.table["n"].sum() == 2000


# ---------------------------------------------------------------- threshold distribution
def test_threshold_distribution_of_normal_threshold():
    t = normal_thresholds(20000, seed=7)
    censored = t > 4400.0
    t[censored] = 4400.0  # analysed range ends at 4400 r/min
    mcos = 3500.0
    dist = risk.threshold_distribution(t, censored, mcos)
    exact_q05 = MEAN_RPM + SD_RPM * stats.norm.ppf(0.05)
    q = dist.quantiles.set_index("q")
    assert q.loc[0.05, "lower_rpm"] <= exact_q05 <= q.loc[0.05, "upper_rpm"]
    assert q.loc[0.5, "lower_rpm"] <= MEAN_RPM <= q.loc[0.5, "upper_rpm"]
    assert not q.loc[0.99, "identified"] and math.isnan(q.loc[0.99, "threshold_rpm"])
    exact_margin = (exact_q05 - mcos) / mcos
    lo, hi = dist.margin_lower_ci
    assert lo <= exact_margin <= hi
    assert dist.margin_lower == pytest.approx(exact_margin, abs=0.01)
    p_exact = stats.norm.cdf((mcos - MEAN_RPM) / SD_RPM)
    assert dist.p_below_mcos.lower <= p_exact <= dist.p_below_mcos.upper
    assert dist.identified_up_to_rpm == 4400.0 and dist.n_censored == censored.sum()
    assert "5th percentile of the separation margin" in dist.statement()


def test_top_censored_ecdf_equals_kaplan_meier():
    """The documented shortcut: with censoring at the top of the range, ECDF == Kaplan-Meier."""
    t = normal_thresholds(3000, seed=8)
    censored = t > 4200.0
    t[censored] = 4200.0
    dist = risk.threshold_distribution(t, censored, 3600.0)
    km = stats.ecdf(stats.CensoredData(uncensored=t[~censored], right=t[censored]))
    np.testing.assert_allclose(
        dist.ecdf["cdf"], km.cdf.evaluate(dist.ecdf["threshold_rpm"]), rtol=1e-12
    )
    assert dist.ecdf["threshold_rpm"].max() < 4200.0


def test_threshold_distribution_refuses_mcos_beyond_range():
    with pytest.raises(ValueError, match="above the analysed range"):
        risk.threshold_distribution([3000.0, 4000.0], [False, True], 4500.0)


def test_margin_percentile_in_censored_part_is_reported_as_a_floor():
    t = np.r_[np.full(90, 6000.0), np.linspace(4000, 5000, 10)]
    c = np.r_[np.ones(90, dtype=bool), np.zeros(10, dtype=bool)]
    dist = risk.threshold_distribution(t, c, 5000.0, margin_percentile=50)
    assert math.isnan(dist.margin_lower)
    assert "above 20.0 %" in dist.statement()


# ---------------------------------------------------------------- API 617 / 684 rules
def test_required_separation_margin_matches_api_formula():
    af = np.array([2.0, 2.5, 3.5, 10.0, 50.0])
    below = risk.api_required_separation_margin(af, "below")
    above = risk.api_required_separation_margin(af, "above")
    # AF < 2.5: none; AF = 3.5: 17 (1 - 1/2) = 8.5 %, 10 % more above; large AF: 16 % / 26 % caps.
    np.testing.assert_allclose(below, [0.0, 0.0, 0.085, 0.17 * (1 - 1 / 8.5), 0.16])
    np.testing.assert_allclose(above, [0.0, 0.10, 0.185, 0.10 + 0.17 * (1 - 1 / 8.5), 0.26])


def test_separation_margin_pass_fraction_matches_normal_critical_speed():
    """Critical ~ N(3268, 100) r/min below N_min = 4000 with AF = 50: pass iff Nc <= 3360."""
    nc = np.random.default_rng(9).normal(3268.0, 100.0, 20000)
    check = risk.separation_margin_check(nc, np.full_like(nc, 50.0), 4000.0, 6000.0)
    exact = stats.norm.cdf((4000.0 * (1 - 0.16) - 3268.0) / 100.0)
    assert check.estimate.lower <= exact <= check.estimate.upper
    assert check.failure.p == pytest.approx(1 - check.estimate.p)
    assert "16 %" in check.rule and "API 684" in check.rule


def test_separation_margin_inside_range_fails_unless_critically_damped():
    nc = np.array([[3000.0, 5000.0], [3000.0, 5000.0], [3000.0, 7600.0]])
    af = np.array([[5.0, 2.0], [5.0, 3.0], [5.0, 3.0]])
    # Operating range 4000-6000 r/min: sample 0 has its 2nd critical inside but AF < 2.5;
    # sample 1 the same with AF = 3; sample 2 is 26.7 % above MCS, needs 10 + 17(1 - 2/3) %.
    check = risk.separation_margin_check(nc, af, 4000.0, 6000.0)
    assert check.passes.tolist() == [True, False, True]
    assert check.details["actual_margin"].iloc[5] == pytest.approx((7600 - 6000) / 6000)


def test_log_decrement_of_damped_oscillator_matches_closed_form():
    zeta, omega = 0.03, 340.0
    lam = complex(-zeta * omega, omega * math.sqrt(1 - zeta**2))
    eig = np.array([[lam, lam.conjugate(), -5.0], [-lam.conjugate(), lam, -1.0]])
    delta = risk.log_decrement(eig)
    expected = 2 * math.pi * zeta / math.sqrt(1 - zeta**2)
    np.testing.assert_allclose(delta, [expected, -expected])  # 2nd sample: a growing mode


def test_log_decrement_pass_fraction_matches_normal():
    delta = np.random.default_rng(10).normal(0.15, 0.05, 20000)
    check = risk.log_decrement_check(delta)
    exact = stats.norm.cdf(1.0)  # P(delta >= 0.1)
    assert check.estimate.lower <= exact <= check.estimate.upper
    assert "0.1" in check.rule


# ---------------------------------------------------------------- settings for a target
def monotone_settings_problem(n_per_level, seed):
    """P(unstable | pressure) falls with the SFD supply pressure and is 0 from 0.3 MPa on."""
    levels = np.array([0.0, 0.15, 0.25, 0.35, 0.4])
    p_true = np.array([0.2, 0.02, 5e-3, 0.0, 0.0])
    rng = np.random.default_rng(seed)
    pressure = np.repeat(levels, n_per_level)
    unstable = rng.random(pressure.size) < np.repeat(p_true, n_per_level)
    return pd.DataFrame({"sfd_supply_pressure_MPa": pressure, "unstable": unstable})


def test_samples_needed_is_the_rule_of_three():
    n = risk.samples_needed_for_zero_failures(1e-3)
    assert 1 - 0.05 ** (1 / n) < 1e-3 <= 1 - 0.05 ** (1 / (n - 1))
    assert abs(n - 3 / 1e-3) / 3000 < 0.01


def test_minimum_setting_on_monotone_problem():
    df = monotone_settings_problem(5000, seed=11)
    result = risk.minimum_setting_for_target(df, "sfd_supply_pressure_MPa", "unstable")
    assert result.setting == 0.35
    assert result.estimate.k == 0 and result.estimate.upper_one_sided < 1e-3
    assert "95 % confidence" in result.explanation and "Warning" not in result.explanation
    # Torque-like use: the largest setting meeting the target, on the mirrored problem.
    mirrored = df.assign(sfd_supply_pressure_MPa=-df["sfd_supply_pressure_MPa"])
    largest = risk.minimum_setting_for_target(
        mirrored, "sfd_supply_pressure_MPa", "unstable", direction="largest"
    )
    assert largest.setting == -0.35


def test_minimum_setting_says_when_samples_cannot_resolve_target():
    df = monotone_settings_problem(1000, seed=12)
    result = risk.minimum_setting_for_target(df, "sfd_supply_pressure_MPa", "unstable")
    assert result.setting is None and result.estimate is None
    assert "n >= 2995" in result.explanation and "cannot resolve" in result.explanation
    assert not result.table["resolvable"].any()


def test_minimum_setting_flags_non_monotone_risk():
    df = monotone_settings_problem(5000, seed=13)
    bad = (df["sfd_supply_pressure_MPa"] == 0.4) & (np.arange(len(df)) % 50 == 0)
    df.loc[bad, "unstable"] = True
    result = risk.minimum_setting_for_target(df, "sfd_supply_pressure_MPa", "unstable")
    assert result.setting == 0.35
    assert "not monotone" in result.explanation and "0.4" in result.explanation
