"""Calibration of μ, clearance and SFD gas fraction: likelihood, surrogate, samplers, study file.

The default tests take about half a minute (one NUTS compile, a small surrogate); the ten-fold
simulation-based check, SMC through the full model and a whole study are ``slow``.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

import uqspline
from uqspline.uq import calibration as cal
from uqspline.uq.calibration.data import CalibrationData, load_calibration_data

RIG = "data/rigs/dai2023.toml"


@pytest.fixture(scope="module")
def rig():
    return uqspline.load_rig(RIG)


@pytest.fixture(scope="module")
def constants(rig):
    return cal.rig_constants(rig)


@pytest.fixture(scope="module")
def table4():
    return load_calibration_data(series=["table4_torque"])


@pytest.fixture(scope="module")
def surrogate(rig, constants, table4):
    """A small surrogate (3 x 150 forward runs), validated at prior draws."""
    sur = cal.fit_threshold_surrogate(rig, constants, n_train=150, degree=range(1, 6), friction_max=5.0,
                                      sfd_damping_max_N_s_per_m=200.0, seed=3)
    draws = cal.prior_draws(cal.default_priors(), 40, 5)
    metrics, _ = cal.validate_surrogate(sur, rig, constants, table4, draws)
    return replace(sur, validation=metrics)


class _FixedThresholds:
    """Stands in for ForwardThresholds: known slipping thresholds, whatever the parameters."""

    def __init__(self, values, speed_limit_rpm=9000.0):
        self.values = np.asarray(values, dtype=float)
        self.speed_limit_rpm = speed_limit_rpm

    def __call__(self, theta):
        return np.tile(self.values, (np.atleast_2d(theta).shape[0], 1))


# --- data ------------------------------------------------------------------------------------
def test_table4_gives_two_observed_thresholds_and_three_censored_runs(table4):
    frame = table4.to_frame()
    assert list(frame["likelihood_term"]) == ["normal", "normal", "right-censored", "right-censored", "right-censored"]
    assert list(table4.value_rpm[:2]) == [3681.0, 3519.0]          # Table 4
    assert np.all(table4.value_rpm[2:] == table4.max_tested_speed_rpm[2:])  # censoring point


def test_calibration_data_refuse_a_threshold_above_the_tested_speed():
    with pytest.raises(ValueError, match="max_tested_speed_rpm"):
        CalibrationData(("a",), np.array([1.0]), np.array([0.0]), np.array([True]), np.array([7000.0]),
                        np.array([6000.0]), np.array([75.0]))


def test_priors_name_the_bad_field():
    with pytest.raises(ValueError, match="priors.mu.sigma_log must be > 0"):
        cal.priors_from_config({"mu": {"distribution": "lognormal", "median": 0.2, "sigma_log": -1}})
    with pytest.raises(ValueError, match="priors.sfd_gas_fraction"):
        cal.priors_from_config({"sfd_gas_fraction": {"distribution": "uniform", "lower": 0.9, "upper": 1.2}})
    with pytest.raises(ValueError, match="unknown parameter"):
        cal.priors_from_config({"clearance_m": {"distribution": "lognormal", "median": 5e-5, "sigma_log": 0.3}})
    wide = cal.default_priors()["mu"].widened(2.0)
    assert wide.params["sigma_log"] == pytest.approx(0.5)


def test_default_mu_prior_has_its_median_at_the_lubricated_value_of_fig16():
    q = cal.default_priors()["mu"].quantiles((0.05, 0.5, 0.95), n=40000)
    assert q[1] == pytest.approx(0.2, rel=0.02)
    assert q[0] == pytest.approx(0.2 * math.exp(-1.645 * 0.25), rel=0.03)


# --- physics the likelihood relies on -------------------------------------------------------------
def test_sfd_damping_follows_eqs_73_74_as_the_forward_model_does(rig, constants):
    import pytensor.tensor as pt

    beta0 = np.array([0.9966, 0.99, 0.5, 0.999])
    supply = np.array([0.0, 1.5e5, 4.0e5, 2.5e5])
    out = uqspline.forward(rig, pd.DataFrame({"mu": 0.2, "sfd_gas_fraction": beta0, "sfd_supply_pressure_Pa": supply}))
    np.testing.assert_allclose(cal.sfd_damping(beta0, supply, constants), out["sfd_damping_N_s_per_m"], rtol=1e-12)
    # at zero supply P = P0 and beta = beta0: (1 - beta0) C_pureoil
    assert cal.sfd_damping(0.9966, 0.0, constants) == pytest.approx(0.0034 * constants.sfd_pure_oil_damping_N_s_per_m)
    sym = cal.sfd_damping(pt.as_tensor(beta0), pt.as_tensor(supply), constants, xp=pt).eval()
    np.testing.assert_allclose(sym, out["sfd_damping_N_s_per_m"], rtol=1e-12)


def test_locking_is_mu_T_at_the_slip_threshold_and_costs_no_model_run(rig, constants, table4):
    # T = 3 N m locks from mu = 0.48 / 3 = 0.16 on (Sec. 5: mu T = 0.6 N m > 0.48 at mu = 0.2)
    out = uqspline.forward(rig, pd.DataFrame({"mu": [0.159, 0.161], "torque_Nm": 3.0, "sfd_gas_fraction": 0.9966}))
    assert list(out["status"]) == ["ok", "locked"]
    ev = cal.ForwardThresholds(rig, constants, table4)
    pred = ev(np.array([[0.2, 1.0, 0.9966]]))[0]
    assert ev.model_runs == 2                      # only T = 0.4844 and 1 N m slip at mu = 0.2
    np.testing.assert_allclose(pred[2:], constants.first_critical_speed_rpm)  # slipping branch at the lock limit
    ev(np.array([[0.2, 1.0, 0.9966]]))
    assert ev.model_runs == 2 and ev.forward_calls == 1   # cached


def test_forward_calls_split_over_worker_processes_give_the_same_thresholds(rig, constants, table4):
    from uqspline.studies.executors import make_executor

    theta = np.array([[0.12, 1.0, 0.9966], [0.2, 0.7, 0.998], [0.3, 1.4, 0.995], [0.15, 1.1, 0.997]])
    here = cal.ForwardThresholds(rig, constants, table4)
    with make_executor("processes", 2) as ex:
        pooled = cal.ForwardThresholds(rig, constants, table4, executor=ex)
        np.testing.assert_array_equal(pooled(theta), here(theta))
    assert pooled.model_runs == here.model_runs > 4 and pooled.forward_calls == here.forward_calls == 1


def test_threshold_depends_on_torque_and_mu_only_through_their_product(rig):
    out = uqspline.forward(rig, pd.DataFrame({"mu": [0.1, 0.1 / 0.4844], "torque_Nm": [1.0, 0.4844],
                                              "sfd_gas_fraction": 0.9966}))
    assert out["threshold_speed_rpm"].iloc[0] == pytest.approx(out["threshold_speed_rpm"].iloc[1], abs=0.5)


def test_clearance_does_not_enter_the_x0_law_but_does_the_clearance_law(rig, constants):
    scale = np.array([0.5, 2.0])
    cols = {f"couplings.{n}.clearance_m": scale * c for n, c in constants.design_clearances_m.items()}
    x0 = uqspline.forward(rig, pd.DataFrame({"mu": 0.2, "torque_Nm": 0.4844, "sfd_damping_N_s_per_m": 4.3, **cols}))
    assert x0["threshold_speed_rpm"].iloc[0] == pytest.approx(x0["threshold_speed_rpm"].iloc[1], abs=0.1)
    # clearance law: CL ∝ μT/δ0 (Eq. 26), so halving δ0 doubles the damping the rotor needs; its
    # friction is so weak that the rig's small bearing damping alone stabilises it: the paper's
    # undamped bearings here
    law = rig.with_overrides({"model.amplitude_law": "clearance",
                              **{f"bearings.{b}.damping_N_s_per_m": 0.0 for b in ("b2", "b3", "b4")}})
    cl = uqspline.forward(law, pd.DataFrame({"mu": 0.2, "torque_Nm": 0.4844, "sfd_damping_N_s_per_m": 6e-4, **cols}))
    assert list(cl["status"]) == ["ok", "stable_in_range"]


def test_surrogate_reproduces_the_full_model_threshold(rig, constants, surrogate):
    mu = np.array([0.2, 0.2, 0.3, 0.15])
    torque = np.array([0.4844, 1.0, 1.0, 0.4844])
    beta0 = np.array([0.9966, 0.9966, 0.995, 0.998])
    scale = np.array([1.0, 0.7, 1.5, 1.0])
    cols = {f"couplings.{n}.clearance_m": scale * c for n, c in constants.design_clearances_m.items()}
    out = uqspline.forward(rig, pd.DataFrame({"mu": mu, "torque_Nm": torque, "sfd_gas_fraction": beta0, **cols}),
                           speed_range_rpm=(300, 9000))
    gamma = mu * torque / constants.slip_threshold_Nm
    sur = surrogate.threshold_rpm(gamma, cal.sfd_damping(beta0, 0.0, constants), scale)
    np.testing.assert_allclose(sur, out["threshold_speed_rpm"], atol=15.0)
    assert surrogate.validation["rmse_rpm"] < 25.0
    # the paper's Table 4 row 1 (3681 r/min) at mu = 0.2 needs beta0 near 0.9966 (about 4.3 N s/m)
    assert 3600 < sur[0] < 3760


# --- the likelihood ----------------------------------------------------------------------------
def _likelihood_terms(cm, point):
    f = cm.model.compile_logp(vars=cm.model.observed_RVs, sum=False)
    return np.asarray(f(point)[0])


def test_each_test_enters_the_likelihood_once_as_normal_or_censored(constants, table4):
    slipping = np.array([3650.0, 3450.0, 3300.0, 3300.0, 3300.0])
    cm = cal.build_model(table4, cal.default_priors(), constants, evaluator=_FixedThresholds(slipping),
                         locking_sd_log=0.0)
    assert len(cm.model.observed_RVs) == 1
    point = cm.model.initial_point()
    mu = float(np.exp(point["mu_log__"]))
    sd = np.sqrt(75.0**2 + float(np.exp(point["discrepancy_sd_rpm_log__"])) ** 2)
    pred = np.where(mu * table4.torque_Nm >= 0.48, 9000.0, slipping)
    expected = np.where(table4.observed, stats.norm.logpdf(table4.value_rpm, pred, sd),
                        stats.norm.logsf(table4.max_tested_speed_rpm, pred, sd))
    np.testing.assert_allclose(_likelihood_terms(cm, point), expected, rtol=1e-9, atol=1e-12)


def test_smoothed_locking_is_a_mixture_of_a_locked_and_a_slipping_run(constants, table4):
    slipping = np.array([3650.0, 3450.0, 3300.0, 3300.0, 3300.0])
    w = 0.05
    cm = cal.build_model(table4, cal.default_priors(), constants, evaluator=_FixedThresholds(slipping),
                         locking_sd_log=w)
    point = cm.model.initial_point()
    point["mu_log__"] = np.log(0.158)      # T = 3 N m just below the slip threshold: P(locked) about 0.4
    sd = np.sqrt(75.0**2 + float(np.exp(point["discrepancy_sd_rpm_log__"])) ** 2)
    p = np.clip(stats.norm.cdf(np.log(0.158 * table4.torque_Nm / 0.48) / w), 1e-12, 1 - 1e-12)

    def term(pred):
        return np.where(table4.observed, stats.norm.logpdf(table4.value_rpm, pred, sd),
                        stats.norm.logsf(table4.max_tested_speed_rpm, pred, sd))

    expected = np.logaddexp(np.log(p) + term(9000.0), np.log1p(-p) + term(slipping))
    np.testing.assert_allclose(_likelihood_terms(cm, point), expected, rtol=1e-9, atol=1e-12)
    assert 0.3 < p[2] < 0.5


def test_prefetching_fills_the_cache_the_op_reads(rig, constants, table4):
    import pytensor

    ev = cal.ForwardThresholds(rig, constants, table4)
    theta = np.array([[0.2, 1.0, 0.9966], [0.25, 1.1, 0.997], [0.15, 0.9, 0.996]])
    ev.prefetch(theta)
    assert ev.forward_calls == 1 and ev.model_runs == 2 + 2 + 3   # mu = 0.15 slips at 3 N m too
    x = pytensor.tensor.dvector("x")
    f = pytensor.function([x], cal.ForwardThresholdOp(ev)(x))
    np.testing.assert_allclose(f(theta[1]), ev(theta[1:2])[0])
    assert ev.forward_calls == 1


# --- the evidence of a model form, against quadrature ------------------------------------------------
class _FixedThresholdsForSMC(_FixedThresholds):
    """The fixed thresholds with the interface SMC's batched kernel uses."""

    def prefetch(self, theta):
        pass

    def counts(self):
        return {}


def _evidence_by_quadrature(table4, slipping, priors, w, limit=9000.0, n=160):
    """log p(data) when the slipping thresholds are fixed: only mu (locking) and the discrepancy
    sd move the likelihood, so the evidence is a 2-D integral over their prior quantiles."""
    u, wts = np.polynomial.legendre.leggauss(n)
    u, wts = (u + 1) / 2, wts / 2
    pm_mu, pm_sd = priors["mu"].params, priors["discrepancy_sd_rpm"].params
    mu = stats.lognorm(s=pm_mu["sigma_log"], scale=pm_mu["median"]).ppf(u)
    sd_d = stats.halfnorm(scale=pm_sd["sigma"]).ppf(u)
    M, S = np.meshgrid(mu, sd_d, indexing="ij")
    sd = np.sqrt(75.0**2 + S[..., None] ** 2)
    p = stats.norm.cdf(np.log(M[..., None] * table4.torque_Nm / 0.48) / w)

    def term(pred):
        return np.where(table4.observed, stats.norm.pdf(table4.value_rpm, pred, sd),
                        stats.norm.sf(table4.max_tested_speed_rpm, pred, sd))

    like = np.prod(p * term(limit) + (1 - p) * term(slipping), axis=-1)
    return float(np.log(np.einsum("i,j,ij->", wts, wts, like)))


def test_smc_log_marginal_likelihood_matches_quadrature_and_survives_reweighting(constants, table4):
    """SMC's evidence (what compares the amplitude laws) on a case with a known answer: fixed
    slipping thresholds, so the stable runs must be explained by locking (mu >= 0.16 at 3 N m)
    and the misfits by the discrepancy sd. Also the evidence under the priors re-weighted from a
    run under priors twice as wide (the check the model comparison reports)."""
    slipping = np.array([3650.0, 3450.0, 3300.0, 3300.0, 3300.0])
    pri = cal.default_priors()
    wide = {k: p.widened(2.0) for k, p in pri.items()}
    exact = _evidence_by_quadrature(table4, slipping, pri, 0.05)
    exact_wide = _evidence_by_quadrature(table4, slipping, wide, 0.05)
    assert exact - exact_wide > 0.3             # the two priors give different evidence: the check bites
    got = []
    for priors in (pri, wide):
        cm = cal.build_model(table4, priors, constants, evaluator=_FixedThresholdsForSMC(slipping), locking_sd_log=0.05)
        got.append(cal.run_smc(cm, draws=600, chains=2, seed=7))
    lml = cal.log_marginal_likelihood(got[0])
    assert lml.shape == (2,)
    assert abs(float(np.mean(lml)) - exact) < 0.25, (lml, exact)
    assert abs(float(np.mean(cal.log_marginal_likelihood(got[1]))) - exact_wide) < 0.25
    assert abs(cal.reweighted_log_marginal_likelihood(got[1], wide, pri) - exact) < 0.25


def test_smc_statistics_of_chains_with_unequal_stage_counts_stay_apart():
    """PyMC files a statistic of chains that ran different numbers of stages as one ArviZ
    'chain' of per-chain lists; each chain's log marginal likelihood must still be its own."""
    import arviz as az

    ragged = az.dict_to_dataset({"s": np.array([[-70.0, -63.3], [-80.0, -71.0, -60.5]], dtype=object)})["s"].values
    square = az.dict_to_dataset({"s": np.array([[-70.0, -14.1], [-80.0, -14.2]], dtype=object)})["s"].values
    np.testing.assert_array_equal(cal.samplers._stages_by_chain(ragged, 2), [[-70.0, -63.3, np.nan], [-80.0, -71.0, -60.5]])
    np.testing.assert_array_equal(cal.samplers._stages_by_chain(square, 2), [[-70.0, -14.1], [-80.0, -14.2]])


# --- bad study files ----------------------------------------------------------------------------------
_CAL_STUDY = """[study]
name = "bad_calibration"
kind = "calibration"
rig = "{rig}"
output = "out"

[calibration]
samplers = ["nuts_surrogate"]
{extra}
"""

BAD_CALIBRATION = {
    "negative prior median": ('[priors.mu]\ndistribution = "lognormal"\nmedian = -0.2\nsigma_log = 0.25',
                              ["priors.mu.median", "-0.2"]),
    "prior beyond the physical range": ('[priors.mu]\ndistribution = "uniform"\nlower = 0.1\nupper = 2.0',
                                        ["priors.mu", "physical range"]),
    "unknown parameter": ('[priors.friction]\ndistribution = "halfnormal"\nsigma = 1.0',
                          ["priors.friction", "unknown parameter"]),
    "unknown sampler": ('samplers = ["metropolis"]', ["calibration.samplers", "metropolis"]),
    "unknown nuts key": ("[calibration.nuts]\ndrawz = 10", ["calibration.nuts", "drawz"]),
    "missing data file": ('data = "no_such_tests.csv"', ["calibration.data", "no_such_tests.csv"]),
    "unknown series": ('series = ["table9"]', ["calibration.data", "table9"]),
    "speed limit below the tests": ("speed_limit_rpm = 6500.0", ["calibration.speed_limit_rpm", "6500"]),
}


@pytest.mark.parametrize("case", list(BAD_CALIBRATION), ids=list(BAD_CALIBRATION))
def test_a_bad_calibration_study_exits_2_naming_the_field_with_nothing_written(tmp_path, capsys, case):
    from uqspline import cli

    extra, parts = BAD_CALIBRATION[case]
    text = _CAL_STUDY.format(rig=Path(RIG).resolve(), extra=extra)
    if extra.startswith("samplers"):        # replaces the line, not a second key
        text = text.replace('samplers = ["nuts_surrogate"]\n', "")
    path = tmp_path / "study.toml"
    path.write_text(text)
    assert cli.main(["run", str(path)]) == 2
    err = capsys.readouterr().err
    for part in parts:
        assert part in err, err
    assert not (tmp_path / "out").exists()


# --- sampling: one simulated replication (the ten-fold check is slow) ---------------------------------
@pytest.fixture(scope="module")
def single_replication(rig, constants, table4, surrogate):
    truth = pd.DataFrame({"mu": [0.22], "clearance_scale": [1.2], "sfd_gas_fraction": [0.9968],
                          "discrepancy_sd_rpm": [40.0]})
    return cal.simulation_check(surrogate, rig, constants, table4, cal.default_priors(), truths=truth, seed=11,
                                nuts={"draws": 300, "tune": 300, "chains": 2, "compile_mode": None},
                                return_results=True)


def test_known_parameters_are_recovered_from_data_simulated_at_the_test_conditions(single_replication):
    rows = single_replication[0].set_index("parameter")
    assert rows["covered"].all(), rows
    # the observed thresholds teach the residual damping: posterior narrower than the prior
    assert rows.loc["sfd_gas_fraction", "posterior_sd"] < 0.3 * rows.loc["sfd_gas_fraction", "prior_sd"]
    assert rows["divergences"].iloc[0] < 0.02 * 600


def test_under_the_x0_law_the_clearance_posterior_is_its_prior(single_replication):
    row = single_replication[0].set_index("parameter").loc["clearance_scale"]
    assert 0.8 < row["posterior_sd"] / row["prior_sd"] < 1.25


def test_identification_says_the_x0_law_leaves_the_clearance_at_its_prior(single_replication):
    res = single_replication[1][0]
    table = cal.identification(cal.posterior_summary(res), cal.default_priors()).set_index("parameter")
    assert table.loc["clearance_scale", "verdict"] == "not informed", table
    assert table.loc["sfd_gas_fraction", "verdict"] == "identified", table


def test_posterior_netcdf_is_read_through_group_accessors(tmp_path, single_replication, table4):
    res = single_replication[1][0]
    back = cal.load_posterior(cal.write_posterior(res.idata, tmp_path / "posterior.nc"))
    np.testing.assert_allclose(back["posterior"]["mu"].values, res.idata["posterior"]["mu"].values)
    assert set(cal.PARAMETERS) <= set(back["posterior"].data_vars)
    assert int(back["sample_stats"]["diverging"].sum()) == cal.divergences(res)


# --- slow -----------------------------------------------------------------------------------
@pytest.mark.slow
def test_ninety_percent_intervals_cover_prior_drawn_truths_in_seven_of_ten_replications(rig, constants, table4):
    sur = cal.fit_threshold_surrogate(rig, constants, n_train=400, friction_max=5.0, sfd_damping_max_N_s_per_m=200.0)
    draws = cal.prior_draws(cal.default_priors(), 100, 5)
    metrics, _ = cal.validate_surrogate(sur, rig, constants, table4, draws)
    sur = replace(sur, validation=metrics)
    table = cal.simulation_check(sur, rig, constants, table4, cal.default_priors(), replications=10, seed=2024,
                                 nuts={"draws": 500, "tune": 500, "chains": 2})
    covered = table.groupby("parameter")["covered"].sum()
    assert (covered >= 7).all(), table


@pytest.mark.slow
def test_smc_through_the_full_model_agrees_with_nuts_on_the_surrogate(rig, constants, table4, surrogate):
    pri = cal.default_priors()
    nuts = cal.run_nuts(cal.build_model(table4, pri, constants, surrogate=surrogate), draws=500, tune=500, chains=2)
    ev = cal.ForwardThresholds(rig, constants, table4)
    smc = cal.run_smc(cal.build_model(table4, pri, constants, evaluator=ev), draws=150, chains=1)
    assert ev.forward_calls < ev.model_runs / 50      # batched: one call per mutation step
    assert np.isfinite(cal.log_marginal_likelihood(smc)).all()
    a = cal.posterior_summary(nuts).set_index("parameter")
    b = cal.posterior_summary(smc).set_index("parameter")
    for v in ("mu", "sfd_gas_fraction"):
        assert abs(a.loc[v, "mean"] - b.loc[v, "mean"]) < 0.5 * a.loc[v, "sd"]


@pytest.mark.slow
def test_calibration_study_writes_its_outputs(tmp_path, rig):
    from uqspline.studies.kinds.calibration import run_calibration_study

    config = {"calibration": {"samplers": ["nuts_surrogate", "smc_surrogate"], "nuts": {"draws": 200, "tune": 200, "chains": 2},
                              "smc": {"draws": 200, "chains": 2}, "surrogate": {"n_train": 150, "degree": [1, 2, 3, 4, 5]},
                              "validation_draws": 20, "posterior_check_draws": 10, "no_discrepancy": False}}
    result = run_calibration_study(config, rig, tmp_path, quiet=True)
    for name in ("posterior_summary.csv", "posterior_nuts_surrogate.nc", "posterior_predictive.csv",
                 "diagnostics.csv", "report/index.html", "figures/posteriors.png"):
        assert (tmp_path / name).exists(), name
    assert set(result["headline"]) >= {"mu", "clearance_scale", "sfd_gas_fraction"}


@pytest.mark.slow
def test_full_model_smc_gives_the_same_posterior_on_worker_processes(tmp_path, rig):
    from uqspline.studies.kinds.calibration import run_calibration_study
    from uqspline.studies.spec import ExecutionSpec

    config = {"calibration": {"samplers": ["smc_model"], "model_forms": ["X0"], "smc_model": {"draws": 60, "chains": 2},
                              "smc_model_wide_prior": False, "validation_draws": 10, "posterior_check_draws": 5,
                              "no_discrepancy": False}}
    out = {}
    for kind in ("serial", "processes"):
        run_calibration_study(config, rig, tmp_path / kind, quiet=True, execution=ExecutionSpec(kind, 2 if kind != "serial" else None))
        out[kind] = pd.read_csv(tmp_path / kind / "posterior_summary.csv")
    pd.testing.assert_frame_equal(out["serial"], out["processes"])

