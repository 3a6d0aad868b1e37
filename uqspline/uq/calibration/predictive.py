"""Posterior predictive checks and model adequacy: replicated tests, predictive density, best fit."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd

from uqspline.uq.calibration.data import CalibrationData
from uqspline.uq.calibration.posterior import posterior_draws
from uqspline.uq.calibration.samplers import SamplerResult

__all__ = ["best_fit_misfit", "log_predictive_density", "posterior_predictive", "posterior_predictive_table"]


def posterior_predictive(result: SamplerResult, seed: int = 0):
    """Replicated test outcomes (``pm.sample_posterior_predictive``): (draws, tests) array in
    r/min, a replicate equal to the highest tested speed being a stable run."""
    import pymc as pm

    cm = result.calibration_model
    with cm.model, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pp = pm.sample_posterior_predictive(result.idata, var_names=["threshold_rpm"], random_seed=seed,
                                            progressbar=False, return_inferencedata=True)
    arr = np.asarray(pp["posterior_predictive"]["threshold_rpm"].values)
    return arr.reshape(-1, arr.shape[-1])


def posterior_predictive_table(result: SamplerResult, replicates: np.ndarray) -> pd.DataFrame:
    """Posterior predictive check per test: what the calibrated model says about each test.

    Columns: the outcome; ``p_stable_replicate`` (a replicated run stays stable to the highest
    tested speed); the replicated threshold's 5/50/95 % quantiles (stable replicates counted at
    the censoring point); for an observed threshold the predictive tail probability
    ``p_replicate_below_observed``; the noise-free model threshold's quantiles (nominal
    locking), the probability that the run is locked, and that the slipping rotor has no
    threshold below the highest tested speed.
    """
    d = result.calibration_model.data
    pred = posterior_draws(result.idata, "threshold_model_rpm")
    slip = posterior_draws(result.idata, "threshold_slipping_rpm")
    p_locked = posterior_draws(result.idata, "p_locked")
    rows = []
    for i in range(d.n):
        rep = replicates[:, i]
        stable = rep >= d.max_tested_speed_rpm[i] - 1e-9
        row = {"run": result.label, "test_id": d.test_id[i], "torque_Nm": d.torque_Nm[i],
               "outcome": "threshold" if d.observed[i] else "stable",
               "observed_rpm": d.value_rpm[i] if d.observed[i] else np.nan,
               "p_stable_replicate": float(stable.mean()),
               "replicate_q05_rpm": float(np.quantile(rep, 0.05)), "replicate_median_rpm": float(np.median(rep)),
               "replicate_q95_rpm": float(np.quantile(rep, 0.95)),
               "p_replicate_below_observed": float(np.mean(rep <= d.value_rpm[i])) if d.observed[i] else np.nan,
               "model_threshold_q05_rpm": float(np.quantile(pred[:, i], 0.05)),
               "model_threshold_median_rpm": float(np.median(pred[:, i])),
               "model_threshold_q95_rpm": float(np.quantile(pred[:, i], 0.95)),
               "p_model_locked": float(np.mean(p_locked[:, i])),
               "p_slipping_model_stable_in_test_range": float(np.mean(slip[:, i] > d.max_tested_speed_rpm[i]))}
        rows.append(row)
    return pd.DataFrame(rows)


def _loglik_measurement_only(pred: np.ndarray, data: CalibrationData) -> np.ndarray:
    """Per-draw, per-test log-likelihood with the measurement sd only (no discrepancy)."""
    from scipy import stats

    sd = data.measurement_sd_rpm
    obs = np.where(data.observed, stats.norm.logpdf(data.value_rpm, pred, sd),
                   stats.norm.logsf(data.max_tested_speed_rpm, pred, sd))
    return obs


def best_fit_misfit(pred_draws: np.ndarray, data: CalibrationData, label: str = "") -> pd.DataFrame:
    """Model adequacy: the parameter draw that fits the tests best with measurement noise only,
    and its misfit per test (the model threshold minus the observation, in r/min and in
    measurement sd; for a stable run the probability that the model's run stays stable).

    A model form reproduces the tests when every observed misfit is within about 2 sd and every
    stable run has a probability near 1.
    """
    ll = _loglik_measurement_only(pred_draws, data)
    best = int(np.argmax(ll.sum(axis=1)))
    p = pred_draws[best]
    rows = []
    for i in range(data.n):
        rows.append({"run": label, "test_id": data.test_id[i], "outcome": "threshold" if data.observed[i] else "stable",
                     "observed_rpm": data.value_rpm[i] if data.observed[i] else np.nan,
                     "best_model_threshold_rpm": p[i],
                     "misfit_rpm": p[i] - data.value_rpm[i] if data.observed[i] else np.nan,
                     "misfit_sd": (p[i] - data.value_rpm[i]) / data.measurement_sd_rpm[i] if data.observed[i] else np.nan,
                     "p_stable_measurement_noise": float(np.exp(ll[best, i])) if not data.observed[i] else np.nan,
                     "best_total_loglik": float(ll[best].sum())})
    return pd.DataFrame(rows)


def log_predictive_density(result: SamplerResult) -> np.ndarray:
    """Per test: log of the posterior mean of its likelihood term (the model's own noise and
    locking): the log pointwise predictive density."""
    import pymc as pm
    from scipy.special import logsumexp

    cm = result.calibration_model
    with cm.model, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ll = pm.compute_log_likelihood(result.idata, var_names=["threshold_rpm"], extend_inferencedata=False,
                                       progressbar=False)
    arr = np.asarray(ll["threshold_rpm"].values)
    arr = arr.reshape(-1, arr.shape[-1])
    return logsumexp(arr, axis=0) - math.log(arr.shape[0])
