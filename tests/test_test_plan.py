"""Design of the next test: the EIG estimators against closed forms, the likelihood against the
calibration's, the structural check through the full model, the study kind and its bad input.

The default tests take about 45 s; the simulated campaign from the priors (twenty truths, about
30 s) is ``slow``.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import uqspline
from uqspline.uq import calibration as cal
from uqspline.uq import test_design as td
from uqspline.uq.calibration.data import CalibrationData

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "data" / "rigs" / "dai2023.toml"
CALIBRATION = ROOT / "reports" / "calibration"
POSTERIOR = CALIBRATION / "posterior_nuts_surrogate.nc"


@pytest.fixture(scope="module")
def reference():
    """The reference rig with the committed calibration's surrogate and tests (reports/calibration)."""
    rig = uqspline.load_rig(RIG)
    return {"rig": rig, "constants": cal.rig_constants(rig),
            "surrogate": cal.ThresholdSurrogate.load(CALIBRATION / "surrogate"),
            "table4": CalibrationData.from_experiments(pd.read_csv(CALIBRATION / "data.csv"))}


@pytest.fixture(scope="module")
def rig(reference):
    return reference["rig"]


@pytest.fixture(scope="module")
def constants(reference):
    return reference["constants"]


@pytest.fixture(scope="module")
def surrogate(reference):
    return reference["surrogate"]


def _gaussian_pool(cov, jacobian, noise_sd, n=2000, seed=0, slots=2):
    names = tuple("abcdefgh"[: len(cov)])
    rng = np.random.default_rng(seed)
    draws = pd.DataFrame(rng.multivariate_normal(np.zeros(len(cov)), cov, size=20000), columns=names)
    knowledge = td.Knowledge(draws, names, (), td.gaussian_log_density(names, np.zeros(len(cov)), np.asarray(cov)),
                             "test")
    model = td.LinearGaussianTests(names, np.asarray(jacobian, float), np.asarray(noise_sd, float))
    tests = [{"row": r, "max_speed_rpm": math.inf} for r in range(len(jacobian))]
    return td.build_pool(knowledge, model, tests, n_draws=n, slots=slots, seed=seed + 1)


# --- closed forms ------------------------------------------------------------------------------
def test_linear_gaussian_eig_formula_is_the_one_dimensional_closed_form():
    # y = theta + e, var(theta) = 4, var(e) = 1: I = 1/2 log(1 + 4)
    assert td.linear_gaussian_eig([[4.0]], [[1.0]], [[1.0]]) == pytest.approx(0.5 * math.log(5.0))
    assert td.marginal_linear_gaussian_eig([[4.0]], [[1.0]], [[1.0]], 0) == pytest.approx(0.5 * math.log(5.0))


def test_linear_gaussian_eig_is_recovered_within_its_monte_carlo_error():
    check = td.linear_gaussian_check(800, seed=11)
    assert len(check) == 10
    assert check["z"].abs().max() < 3.5, check
    # the estimates are not all on one side: no bias larger than the error
    assert abs(check["z"].mean()) < 1.5, check


def test_a_parameter_the_outcome_ignores_gains_nothing():
    pool = _gaussian_pool(np.eye(2), [[1.0, 0.0]], [0.5])
    ranked = td.rank_tests(pool, marginal=("a", "b"), seed=3)
    row = ranked.iloc[0]
    assert row["eig_a"] == pytest.approx(0.5 * math.log(1 + 1 / 0.25), abs=4 * row["eig_a_se"])
    assert abs(row["eig_b"]) < 4 * row["eig_b_se"] + 0.01


def test_headline_variance_after_a_test_is_the_gaussian_posterior_variance():
    cov = np.array([[1.0, 0.5], [0.5, 1.0]])
    pool = _gaussian_pool(cov, [[0.0, 1.0]], [0.4], seed=4)
    headline = td.Headline("a", "threshold_rpm", pool.knowledge.draws["a"].to_numpy())
    row = td.rank_tests(pool, headlines=[headline]).iloc[0]
    # the closed form for the Gaussian the pool holds (its own sample covariance)
    held = np.cov(pool.knowledge.draws[["a", "b"]].to_numpy().T, bias=True)
    j = np.array([[0.0, 1.0]])
    after = np.linalg.inv(np.linalg.inv(held) + j.T @ j / 0.16)
    assert row["a_expected_sd_after"] ** 2 == pytest.approx(after[0, 0], rel=0.02)
    assert row["a_variance_reduction"] == pytest.approx(held[0, 0] - after[0, 0], rel=0.05)


def test_expected_log_bayes_factor_is_the_kl_divergence_of_the_two_predictives():
    pool = _gaussian_pool([[1.0]], [[1.0]], [0.5], n=3000, seed=5)        # y ~ N(0, 1.25) under A
    rng = np.random.default_rng(6)
    other = td.Prediction(rng.normal(1.0, math.sqrt(0.25), 3000), np.full(3000, 0.5), np.zeros(3000))  # N(1, 0.5)
    row = td.rank_tests(pool, alternative=td.AlternativeForm.with_seed("b", [other], 7)).iloc[0]

    def kl(m1, v1, m2, v2):
        return 0.5 * (math.log(v2 / v1) + (v1 + (m1 - m2) ** 2) / v2 - 1)

    assert row["log_bf_if_main_true"] == pytest.approx(kl(0, 1.25, 1, 0.5), abs=4 * row["log_bf_if_main_true_se"] + 0.02)
    assert row["log_bf_if_b_true"] == pytest.approx(kl(1, 0.5, 0, 1.25), abs=4 * row["log_bf_if_b_true_se"] + 0.02)


def test_greedy_plan_adds_the_complementary_test_not_the_twin():
    # two tests of a (sd 0.30 and 0.31), one of b (sd 0.5): a second look at a teaches less than b
    pool = _gaussian_pool(np.eye(2), [[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]], [0.30, 0.31, 0.5], seed=8)
    plan = td.greedy_plan(pool, 2)
    assert plan["test"].tolist() == [0, 2]
    exact = td.linear_gaussian_eig(np.eye(2), [[1, 0], [0, 1]], np.diag([0.09, 0.25]))
    assert plan["batch_eig"].iloc[-1] == pytest.approx(exact, abs=4 * plan["batch_eig_se"].iloc[-1])
    with pytest.raises(ValueError, match="budget must be >= 1"):
        td.greedy_plan(pool, 0)


# --- the calibration's likelihood and surrogate ---------------------------------------------------
def test_fast_threshold_equals_the_calibration_surrogate(surrogate):
    fast = td.FastThreshold(surrogate)
    rng = np.random.default_rng(0)
    g, c, s = rng.uniform(0, 1.05, 5000), rng.uniform(0, 250, 5000), rng.uniform(0.3, 3, 5000)
    assert np.max(np.abs(fast.threshold_rpm(g, c, s) - surrogate.threshold_rpm(g, c, s))) < 1e-6
    assert np.max(np.abs(fast.threshold_rpm(g, c, 1.2) - surrogate.threshold_rpm(g, c, np.full(5000, 1.2)))) < 1e-6


def test_likelihood_of_the_tests_is_the_calibration_model_logp(surrogate, constants, reference):
    """The test model's likelihood of Table 4 and the priors' density equal the PyMC model's."""
    table4 = reference["table4"]
    priors = cal.default_priors()
    cm = cal.build_model(table4, priors, constants, surrogate=surrogate, locking_sd_log=0.05)
    logp = cm.model.compile_logp(jacobian=False, mode="FAST_COMPILE")   # priors + likelihood, one compile
    ours = td.SurrogateTestModel(surrogate, constants, 0.05)
    density = td.data_log_density(priors, table4, ours)
    points = [(0.2, 1.0, 0.9965, 60.0), (0.17, 0.7, 0.995, 20.0), (0.25, 1.4, 0.9975, 120.0), (0.15, 1.0, 0.999, 5.0)]
    for mu, scale, beta, disc in points:
        theta = {"mu": np.array(mu), "clearance_scale": np.array(scale), "sfd_gas_fraction": np.array(beta),
                 "discrepancy_sd_rpm": np.array(disc)}
        point = {"mu_log__": math.log(mu), "clearance_scale_log__": math.log(scale),
                 "sfd_gas_fraction_logodds__": math.log(beta / (1 - beta)), "discrepancy_sd_rpm_log__": math.log(disc)}
        assert float(density(theta)) == pytest.approx(logp(point), abs=1e-6)


def test_likelihood_matrix_equals_the_exact_likelihood():
    rng = np.random.default_rng(2)
    n = 300
    pred = td.Prediction(rng.uniform(3300, 7000, n), rng.uniform(75, 250, n), rng.choice([0.0, 0.3, 0.7, 1.0], n))
    y = td.simulate(pred, 6000.0, 9000.0, rng.random(n), rng.standard_normal(n))
    fast = td.log_likelihood_matrix(y, pred, 6000.0, 9000.0)
    exact = td.log_likelihood(td.Outcomes(y.kind[:, None], y.value_rpm[:, None]),
                              td.Prediction(pred.threshold_rpm[None], pred.sd_rpm[None], pred.p_locked[None]),
                              6000.0, 9000.0)
    relevant = exact > -60
    assert relevant.mean() > 0.2 and set(np.unique(y.kind)) == {td.THRESHOLD, td.STABLE}
    assert np.max(np.abs(fast - exact)[relevant]) < 1e-9


def test_simulated_outcomes_follow_the_calibration_generator(constants):
    n = 20000
    rng = np.random.default_rng(3)
    slipping, p_lock = np.array([3700.0, 5900.0, 3300.0]), np.array([0.0, 0.0, 0.6])
    data = CalibrationData(("a", "b", "c"), np.array([0.5, 0.5, 2.0]), np.zeros(3), np.zeros(3, bool),
                           np.full(3, 6000.0), np.full(3, 6000.0), np.full(3, 75.0))
    theirs = np.array([cal.simulate_outcomes(slipping, p_lock, data, 50.0, rng).observed for _ in range(n // 10)])
    pred = td.Prediction(np.repeat(slipping[None], n, 0), np.full((n, 3), math.hypot(75.0, 50.0)),
                         np.repeat(p_lock[None], n, 0))
    ours = td.simulate(pred, 6000.0, 9000.0, rng.random((n, 3)), rng.standard_normal((n, 3)))
    for k in range(3):
        p = np.mean(ours.kind[:, k] == td.THRESHOLD)
        q = theirs[:, k].mean()
        assert abs(p - q) < 4 * math.sqrt(q * (1 - q) / theirs.shape[0] + 1e-6) + 1e-3
    # an observed threshold is the slipping threshold plus the likelihood's noise
    seen = ours.value_rpm[ours.kind[:, 0] == td.THRESHOLD, 0]
    assert seen.mean() == pytest.approx(3700.0, abs=4 * seen.std() / math.sqrt(seen.size))


@pytest.mark.parametrize("spec", [("lognormal", {"median": 0.2, "sigma_log": 0.25}, [0.1, 0.2, 0.45]),
                                  ("logitnormal", {"median": 0.999, "sigma_logit": 2.0}, [0.99, 0.999, 0.99995]),
                                  ("halfnormal", {"sigma": 90.0}, [1.0, 60.0, 250.0]),
                                  ("truncnormal", {"mean": 0.2, "sd": 0.1, "lower": 0.05, "upper": 0.6},
                                   [0.06, 0.2, 0.55]),
                                  ("uniform", {"lower": 0.1, "upper": 0.5}, [0.11, 0.3, 0.49])])
def test_prior_density_is_the_pymc_priors(spec):
    distribution, fields, x = spec
    name = {"logitnormal": "sfd_gas_fraction", "halfnormal": "discrepancy_sd_rpm"}.get(distribution, "mu")
    prior = cal.PriorSpec(name, distribution, fields)
    ours = td.prior_log_density({**cal.default_priors(), name: prior})
    others = {"mu": 0.2, "clearance_scale": 1.0, "sfd_gas_fraction": 0.999, "discrepancy_sd_rpm": 50.0}
    theta = {**{k: np.full(len(x), v) for k, v in others.items()}, name: np.asarray(x)}
    # the other parameters are held: differences between the points are the prior's own
    assert np.allclose(np.diff(ours(theta)), np.diff(prior.logpdf(np.asarray(x))), atol=1e-8)


# --- the structural check ---------------------------------------------------------------------
def test_under_the_x0_law_no_test_identifies_the_clearance(rig, constants):
    draws = pd.DataFrame({"mu": [0.2, 0.15, 0.3], "clearance_scale": [1.0, 0.6, 1.6],
                          "sfd_gas_fraction": [0.9965, 0.995, 0.998], "discrepancy_sd_rpm": [50.0, 20.0, 80.0]})
    conditions = pd.DataFrame({"torque_Nm": [0.4844, 1.0], "spline_oil_flow_L_per_min": [1.5, 1.5],
                               "sfd_supply_pressure_Pa": [1.5e5, 0.0]})
    design = td.structural_design(draws, conditions, ("mu", "clearance_scale", "sfd_gas_fraction"), n_base=1)
    keep, samples = td.slipping_samples(design, constants, 1.5)
    out = uqspline.forward(rig, samples, speed_range_rpm=(300.0, 9000.0))
    effects = td.structural_effects(design, td.thresholds_of(keep, out, constants, 9000.0), constants, 0.05, 1.5,
                                    1.5).set_index("parameter")
    assert effects.at["clearance_scale", "verdict"] == "not identifiable"
    assert effects.at["clearance_scale", "max_threshold_change_rpm"] < 1.5
    assert effects.at["mu", "verdict"] == effects.at["sfd_gas_fraction", "verdict"] == "enters the outcome"
    assert effects.at["sfd_gas_fraction", "max_threshold_change_rpm"] > 100.0


def test_a_dry_spline_test_says_nothing_of_the_lubricated_friction(surrogate, constants):
    model = td.SurrogateTestModel(surrogate, constants, 0.05)
    theta = {"mu": np.array([0.15, 0.3]), "mu_dry": np.array([0.8, 0.8]),
             "oil_flow_decay_L_per_min": np.array([0.5, 0.5]), "clearance_scale": np.ones(2),
             "sfd_gas_fraction": np.full(2, 0.9965), "discrepancy_sd_rpm": np.full(2, 50.0)}
    dry = model.predict(theta, {"torque_Nm": 0.4844, "spline_oil_flow_L_per_min": 0.0, "sfd_supply_pressure_Pa": 0.0,
                                "measurement_sd_rpm": 75.0})
    wet = model.predict(theta, {"torque_Nm": 0.4844, "spline_oil_flow_L_per_min": 1.5, "sfd_supply_pressure_Pa": 0.0,
                                "measurement_sd_rpm": 75.0})
    assert dry.threshold_rpm[0] == dry.threshold_rpm[1]            # mu = mu_dry at 0 L/min
    assert abs(wet.threshold_rpm[0] - wet.threshold_rpm[1]) > 50   # mu itself at full lubrication


# --- the study ---------------------------------------------------------------------------------
_STUDY = """
[study]
name = "plan"
kind = "test_plan"
rig = "{rig}"
{overrides}
[settings]
speed_range_rpm = [300.0, 9000.0]
operating_speed_rpm = 5000.0

[execution]
executor = "serial"

[test_plan]
posterior = "{posterior}"
budget = {budget}
draws = 150
inner_draws = 48
grid_points = 24
structural_base_draws = 1

[test_plan.settings.torque_Nm]
levels = [0.4844, 3.0]
[test_plan.settings.sfd_supply_pressure_Pa]
levels = {pressures}
{extra}
[test_plan.headlines.sfd]
torque_Nm = 0.4844
sfd_supply_pressure_Pa = 1.5e5

[test_plan.campaign]
replications = 2
reference = {{ torque_Nm = [0.4844, 3.0], spline_oil_flow_L_per_min = 1.5, sfd_supply_pressure_Pa = 0.0, max_speed_rpm = 6000.0 }}
"""


def _study(tmp_path: Path, *, budget=2, pressures="[0.0, 1.5e5]", extra="", overrides="",
           posterior=POSTERIOR) -> Path:
    path = tmp_path / "plan.toml"
    path.write_text(_STUDY.format(rig=RIG, posterior=posterior, budget=budget, pressures=pressures, extra=extra,
                                  overrides=overrides))
    return path


@pytest.fixture(scope="module")
def small_study(tmp_path_factory):
    from uqspline.studies import run_study

    folder = tmp_path_factory.mktemp("plan")
    outcome = run_study(_study(folder), quiet=True, report=True)
    return outcome.output_dir


def test_the_study_writes_its_ranking_plan_checks_and_report(small_study):
    ranking = pd.read_csv(small_study / "ranking.csv")
    assert len(ranking) == 4 and ranking["joint_eig"].is_monotonic_decreasing
    plan = pd.read_csv(small_study / "plan.csv")
    assert plan["in_plan"].sum() == 2
    structure = pd.read_csv(small_study / "identifiability.csv").set_index("parameter")
    assert structure.at["clearance_scale", "verdict"] == "not identifiable"
    assert "eig_clearance_scale" not in ranking        # stated as not identifiable, not as a small EIG
    # a test at 3 N m locks under this posterior (mu >= 0.16): it teaches almost nothing
    locked = ranking[ranking.torque_Nm == 3.0]
    assert (locked["joint_eig"] < ranking["joint_eig"].max() / 5).all()
    page = (small_study / "index.html").read_text()
    assert "What no test in the space can identify" in page and "linear-Gaussian" in page
    assert (small_study / "campaign_summary.csv").is_file()


BAD = {
    "unknown setting": dict(extra="[test_plan.settings.speed_rpm]\nlevels = [5000.0]\n",
                            parts=["test_plan.settings.speed_rpm", "unknown key"]),
    "empty candidate space": dict(pressures="[]", parts=["test_plan.settings.sfd_supply_pressure_Pa.levels",
                                                         "non-empty"]),
    "no test the calibration reads": dict(extra="[test_plan.settings.spline_oil_flow_L_per_min]\nlevels = [0.0]\n",
                                          parts=["test_plan.settings.spline_oil_flow_L_per_min", "empty"]),
    "budget below one": dict(budget=0, parts=["test_plan.budget", "must be >= 1, got 0"]),
    "posterior of another rig": dict(overrides='[overrides]\n"bearings.b1.stiffness_N_per_m" = 6.0e5\n',
                                     parts=["test_plan.posterior", "another rig"]),
}


@pytest.mark.parametrize("case", list(BAD), ids=list(BAD))
def test_bad_input_exits_2_naming_the_field_with_nothing_written(tmp_path, capsys, case):
    from uqspline import cli

    spec = dict(BAD[case])
    parts = spec.pop("parts")
    path = _study(tmp_path, **spec)
    assert cli.main(["run", str(path)]) == 2
    err = capsys.readouterr().err
    for part in parts:
        assert part in err, err
    assert not (tmp_path / "reports").exists()


# --- the simulated campaign ---------------------------------------------------------------------
@pytest.mark.slow
def test_planned_tests_shrink_the_posterior_more_than_random_tests_or_the_paper_matrix(rig, constants, surrogate):
    """From the priors, twenty truths: five planned tests against five random ones and Table 4's series."""
    priors = cal.default_priors()
    model = td.SurrogateTestModel(surrogate, constants, 0.05, frozen={"clearance_scale": 1.0})
    from uqspline.studies.kinds.test_plan.config import _friction_curve

    knowledge = td.knowledge_from_draws(cal.prior_draws(priors, 20000, 1), td.prior_log_density(priors), "priors",
                                        _friction_curve({}), seed=2)
    torques, pressures = [0.4844, 1.0, 1.5, 2.0, 2.5, 3.0, 5.0, 8.0], [0.0, 1.5e5, 2.5e5, 3.5e5, 4.0e5]
    tests = pd.DataFrame([{"torque_Nm": t, "spline_oil_flow_L_per_min": 1.5, "sfd_supply_pressure_Pa": p,
                           "max_speed_rpm": 6000.0, "measurement_sd_rpm": 75.0} for t in torques for p in pressures])
    reference = [tests.index[(tests.torque_Nm == t) & (tests.sfd_supply_pressure_Pa == 0)][0] for t in
                 (0.4844, 1.0, 3.0, 5.0, 8.0)]
    pool = td.build_pool(knowledge, model, tests.to_dict("records"), n_draws=600, slots=5, seed=3)
    plan = td.greedy_plan(pool, 5)
    truths, design = td.campaign_design(knowledge, plan["test"].tolist(), reference, list(range(len(tests))), 20, 14)
    conditions, test_condition = td.conditions_of(tests)
    rows = td.pairs(truths, conditions, design["replication"].to_numpy(), test_condition[design["test"].to_numpy()])
    keep, samples = td.slipping_samples(rows, constants, 1.5)
    out = uqspline.forward(rig, samples, speed_range_rpm=(300.0, 9000.0))
    thresholds = td.thresholds_of(keep, out, constants, 9000.0)
    outcomes = td.campaign_outcomes(design, truths, thresholds, tests, constants, locking_sd_log=0.05,
                                    full_flow_L_per_min=1.5, limit_rpm=9000.0, seed=15)
    results = td.campaign_posteriors(design, outcomes, truths, knowledge, model, tests)
    summary = td.campaign_summary(results).set_index("comparison")
    with pd.option_context("display.width", 200, "display.max_columns", 10):
        print(summary)
    for other in ("plan / random", "plan / paper"):
        assert summary.at[other, "entropy_change"] < -0.5, summary         # nats
        assert summary.at[other, "sd_ratio_mu"] < 0.95, summary
        assert summary.at[other, "sd_ratio_sfd_gas_fraction"] < 0.8, summary
