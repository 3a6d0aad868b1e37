"""The simulation-based check: recover known parameters from outcomes simulated at the tests' conditions."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from uqspline.rig import Rig
from uqspline.uq.calibration.constants import RigConstants
from uqspline.uq.calibration.data import CalibrationData
from uqspline.uq.calibration.forward_op import ForwardThresholds
from uqspline.uq.calibration.likelihood import build_model
from uqspline.uq.calibration.posterior import divergences, posterior_draws
from uqspline.uq.calibration.priors import PARAMETERS, PriorSpec, prior_draws
from uqspline.uq.calibration.samplers import run_nuts
from uqspline.uq.calibration.surrogate import ThresholdSurrogate

__all__ = ["locking_probability", "simulate_outcomes", "simulation_check"]


def simulate_outcomes(slipping_thresholds: np.ndarray, p_locked: np.ndarray, data: CalibrationData,
                      discrepancy_sd_rpm: float, rng: np.random.Generator) -> CalibrationData:
    """Test outcomes simulated with the likelihood's own generative model: each run locked
    with probability ``p_locked`` (then stable), else threshold = slipping threshold +
    N(0, sqrt(measurement_sd² + discrepancy_sd²)), stable when above the highest tested speed."""
    sd = np.sqrt(data.measurement_sd_rpm**2 + discrepancy_sd_rpm**2)
    locked = rng.random(data.n) < np.asarray(p_locked, dtype=float)
    y = np.asarray(slipping_thresholds, dtype=float) + rng.normal(0.0, 1.0, data.n) * sd
    observed = (y < data.max_tested_speed_rpm) & ~locked
    return data.with_outcomes(observed, np.where(observed, y, data.max_tested_speed_rpm))


def locking_probability(mu, torque_Nm, constants: RigConstants, locking_sd_log: float) -> np.ndarray:
    """P(locked) of each run (§3.3): the step γ = μT/slip threshold ≥ 1, or with
    ``locking_sd_log`` > 0 the probability that a lognormal slip threshold lies below μT."""
    from scipy import stats

    gamma = np.asarray(mu, dtype=float) * np.asarray(torque_Nm, dtype=float) / constants.slip_threshold_Nm
    if not constants.analytic_locking:
        return np.zeros_like(gamma)
    if locking_sd_log == 0:
        return (gamma >= 1).astype(float)
    return stats.norm.cdf(np.log(gamma) / locking_sd_log)


def simulation_check(surrogate: ThresholdSurrogate, rig: Rig, constants: RigConstants, data: CalibrationData,
                     priors: Mapping[str, PriorSpec], *, replications: int = 10, seed: int = 0,
                     interval: float = 0.9, nuts: Mapping[str, Any] | None = None,
                     truths: pd.DataFrame | None = None, locking_sd_log: float = 0.05,
                     return_results: bool = False):
    """Recover known parameters from data simulated at the tests' conditions.

    Per replication: parameters drawn from the priors (or the rows of ``truths``), thresholds
    from the **full** forward model at the test conditions, outcomes by
    :func:`simulate_outcomes`, then NUTS on the surrogate. With parameters drawn from the prior,
    a correct procedure covers each true value by its ``interval`` posterior interval with
    probability ``interval``.

    Returns one row per (replication, parameter): truth, interval, covered, and the posterior
    and prior sd (how much the simulated data taught); with ``return_results`` also the list of
    :class:`SamplerResult` of the replications.
    """
    nuts = dict(nuts or {})
    rng = np.random.default_rng(seed)
    if truths is None:
        truths = prior_draws(priors, replications, int(rng.integers(2**31)))
    evaluator = ForwardThresholds(rig, constants, data, surrogate.speed_limit_rpm)
    lo_q, hi_q = (1 - interval) / 2, 1 - (1 - interval) / 2
    prior_sd = {v: float(np.std(priors[v].draw(4000, seed))) for v in PARAMETERS}
    rows, results = [], []
    for r, truth in enumerate(truths.itertuples(index=False)):
        t = truth._asdict()
        thresholds = evaluator(np.array([[t["mu"], t["clearance_scale"], t["sfd_gas_fraction"]]]))[0]
        p_lock = locking_probability(t["mu"], data.torque_Nm, constants, locking_sd_log)
        sim = simulate_outcomes(thresholds, p_lock, data, t["discrepancy_sd_rpm"], rng)
        cm = build_model(sim, priors, constants, surrogate=surrogate, locking_sd_log=locking_sd_log)
        res = run_nuts(cm, seed=int(rng.integers(2**31)), label=f"replication_{r}",
                       **{"var_names": PARAMETERS, **nuts})
        results.append(res)
        ndiv = divergences(res)
        for v in PARAMETERS:
            x = posterior_draws(res.idata, v)
            lo, hi = np.quantile(x, [lo_q, hi_q])
            rows.append({"replication": r, "parameter": v, "truth": t[v], "lower": lo, "upper": hi,
                         "covered": bool(lo <= t[v] <= hi), "posterior_sd": float(x.std()),
                         "prior_sd": prior_sd[v], "divergences": ndiv,
                         "observed_tests": int(sim.observed.sum())})
    table = pd.DataFrame(rows)
    return (table, results) if return_results else table
