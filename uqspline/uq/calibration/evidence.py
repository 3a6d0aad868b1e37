"""The evidence of a model form: SMC's log marginal likelihood, its re-weighting, the model comparison."""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from uqspline.uq.calibration.posterior import posterior_draws
from uqspline.uq.calibration.predictive import log_predictive_density
from uqspline.uq.calibration.priors import PARAMETERS, PriorSpec
from uqspline.uq.calibration.samplers import SamplerResult

__all__ = ["EVIDENCE_CHAIN_TOLERANCE", "evidence_reliable", "log_marginal_likelihood", "model_comparison",
           "prior_ratio", "reweighted_log_marginal_likelihood"]


def log_marginal_likelihood(result: SamplerResult) -> np.ndarray:
    """SMC's estimate of log p(data | model form), one value per chain (its last stage)."""
    if result.sampler != "smc":
        raise ValueError(f"{result.label}: the log marginal likelihood comes from SMC, not {result.sampler}")
    lml = np.asarray(result.idata["sample_stats"]["log_marginal_likelihood"].values, dtype=float)
    lml = lml.reshape(lml.shape[0], -1)
    out = []
    for chain in lml:
        finite = chain[np.isfinite(chain)]
        out.append(finite[-1] if finite.size else np.nan)
    return np.asarray(out)


def reweighted_log_marginal_likelihood(result: SamplerResult, sampled_priors: Mapping[str, PriorSpec],
                                       target_priors: Mapping[str, PriorSpec]) -> float:
    """log p(data) under ``target_priors`` from an SMC run under wider ``sampled_priors``:
    ``Z_target = Z_sampled · E_posterior[p_target(θ) / p_sampled(θ)]`` (same likelihood).

    A check on SMC's own estimate under the target priors: when the likelihood lives in a tail
    of the target prior, SMC started from that prior may never place particles there, while
    under the wider prior it does. Valid when the sampled prior covers the target (a widened
    prior does; the ratio is then bounded).
    """
    lml = float(np.mean(log_marginal_likelihood(result)))
    return lml + prior_ratio(result, sampled_priors, target_priors)[0]


def prior_ratio(result: SamplerResult, sampled_priors: Mapping[str, PriorSpec],
                 target_priors: Mapping[str, PriorSpec]) -> tuple[float, float]:
    """``log E_posterior[p_target(θ)/p_sampled(θ)]`` over the draws of ``result``, and the
    effective sample size of those importance weights, (Σw)²/Σw² (how many draws carry it)."""
    from scipy.special import logsumexp

    log_ratio = np.zeros(1)
    for v in PARAMETERS:
        if v not in result.idata["posterior"]:
            continue
        x = posterior_draws(result.idata, v)
        log_ratio = log_ratio + target_priors[v].logpdf(x) - sampled_priors[v].logpdf(x)
    ess = float(math.exp(2 * logsumexp(log_ratio) - logsumexp(2 * log_ratio)))
    return float(logsumexp(log_ratio) - math.log(np.size(log_ratio))), ess


def model_comparison(results: Sequence[SamplerResult], priors: Mapping[str, PriorSpec], wide: Mapping[str, PriorSpec],
                     fit_tables: Sequence[pd.DataFrame]) -> pd.DataFrame:
    """Per model form (SMC runs): log marginal likelihood under the priors (SMC's own estimate
    and the one reweighted from the wider-prior run), under the wider priors, the log
    predictive density and the best fit with measurement noise only.

    ``log_marginal_likelihood_preferred`` is SMC's own estimate when its chains agree
    (:func:`evidence_reliable`); otherwise — SMC started from the prior missed a likelihood
    region in the prior's tail — the estimate re-weighted from the wider-prior run, when that
    run's chains agree and its importance weights have an effective sample size of 50 or more.
    ``evidence_source`` says which; the Bayes factors use it."""
    by_label = {r.label: r for r in results}
    fits = {f["run"].iloc[0]: f for f in fit_tables if len(f)}
    rows = []
    for r in results:
        if r.sampler != "smc" or r.label.endswith("_wide_prior") or r.label.endswith("_hard_lock"):
            continue
        lml = log_marginal_likelihood(r)
        reliable = evidence_reliable(lml)
        row = {"run": r.label, "predictor": r.predictor, "amplitude_law": r.amplitude_law,
               "log_marginal_likelihood": float(np.mean(lml)),
               "log_marginal_likelihood_chain_spread": float(np.ptp(lml)) if np.isfinite(lml).all() else np.nan,
               "evidence_reliable": reliable,
               "log_marginal_likelihood_preferred": float(np.mean(lml)), "evidence_source": "direct",
               "log_predictive_density": float(log_predictive_density(r).sum())}
        w = by_label.get(f"{r.label}_wide_prior")
        if w is not None:
            lml_w = log_marginal_likelihood(w)
            log_ratio, ess = prior_ratio(w, wide, priors)
            row["log_marginal_likelihood_wide_prior"] = float(np.mean(lml_w))
            row["log_marginal_likelihood_reweighted_from_wide"] = float(np.mean(lml_w)) + log_ratio
            row["reweighting_ess"] = ess
            if not reliable and evidence_reliable(lml_w) and ess >= 50:
                row["log_marginal_likelihood_preferred"] = row["log_marginal_likelihood_reweighted_from_wide"]
                row["evidence_source"] = "reweighted_from_wide_prior"
        f = fits.get(r.label)
        if f is not None:
            obs = f[f.outcome == "threshold"]
            row["best_fit_max_abs_misfit_rpm"] = float(np.nanmax(np.abs(obs["misfit_rpm"]))) if len(obs) else np.nan
            row["best_fit_loglik_measurement_only"] = float(f["best_total_loglik"].iloc[0])
        rows.append(row)
    table = pd.DataFrame(rows)
    if len(table) > 1 and "log_marginal_likelihood_preferred" in table:
        best = table["log_marginal_likelihood_preferred"].max()
        table["log_bayes_factor_vs_best"] = table["log_marginal_likelihood_preferred"] - best
    return table


#: SMC chains whose evidence estimates differ by more than this (nats) did not find the same
#: posterior: the estimate is not trusted (:func:`model_comparison`).
EVIDENCE_CHAIN_TOLERANCE = 1.0


def evidence_reliable(lml: np.ndarray) -> bool:
    """Two or more independent SMC chains, all finite, agreeing within
    :data:`EVIDENCE_CHAIN_TOLERANCE` nats."""
    lml = np.asarray(lml, dtype=float)
    return bool(lml.size >= 2 and np.isfinite(lml).all() and np.ptp(lml) <= EVIDENCE_CHAIN_TOLERANCE)
