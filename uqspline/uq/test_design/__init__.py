"""Design of the next physical test: expected information gain on the calibration's surrogate.

Which run on the rig — at which torque, spline oil flow, SFD supply pressure and speed ceiling —
teaches the most about μ, the clearance and the SFD gas fraction, moves a risk headline the most,
or best tells the amplitude laws apart? The state of knowledge is a set of draws
(:class:`Knowledge`: a calibration posterior, or the priors), a test's outcome follows the
calibration's own likelihood (threshold observed, stable up to the ceiling, locked:
:mod:`~uqspline.uq.test_design.outcomes`), and the model of a test is the calibration's surrogate
(:class:`SurrogateTestModel`) or, for the structural check, the other model form and the
campaign's truths, the full forward model (:mod:`~uqspline.uq.test_design.full_model`).

The estimators (:mod:`~uqspline.uq.test_design.estimators`) are nested Monte Carlo on one pool of
draws with common random numbers across candidates: the prior-contrastive joint EIG, marginal EIGs
with an importance-sampled inner loop whose weights are the knowledge's conditional density,
expected headline variance reduction and expected log Bayes factors, each with its Monte Carlo
standard error; :func:`linear_gaussian_eig` is the closed form they are checked against
(:func:`linear_gaussian_check`). On
them, :mod:`~uqspline.uq.test_design.planner` ranks candidates and builds a greedy plan, and
:mod:`~uqspline.uq.test_design.campaign` runs the simulated campaign (plan against random tests
and the paper's matrix). The study kind is ``kind = "test_plan"``
(:mod:`uqspline.studies.kinds.test_plan`; ``docs/test_planning.md``).
"""
from __future__ import annotations

from uqspline.uq.test_design.campaign import (STRATEGIES, campaign_design, campaign_outcomes, campaign_posteriors,
                                              campaign_summary)
from uqspline.uq.test_design.checks import (LinearGaussianTests, gaussian_log_density, linear_gaussian_check,
                                            linear_gaussian_eig, marginal_linear_gaussian_eig)
from uqspline.uq.test_design.estimators import (ConditionalGrid, Estimate, Pool, build_pool, conditional_grid,
                                                headline_terms, joint_terms, log_mean_exp, marginal_terms,
                                                model_form_terms, weighted_quantile)
from uqspline.uq.test_design.full_model import (CONDITION_COLUMNS, conditions_of, pairs, slipping_samples,
                                                structural_design, structural_effects, tabulated_predictions,
                                                thresholds_of)
from uqspline.uq.test_design.knowledge import (COORDINATES, Knowledge, calibration_tests, data_log_density,
                                               from_coordinate, knowledge_from_draws, prior_log_density,
                                               to_coordinate)
from uqspline.uq.test_design.outcomes import (LOCKED, STABLE, THRESHOLD, Outcomes, Prediction, log_likelihood,
                                              log_likelihood_matrix, simulate)
from uqspline.uq.test_design.planner import (AlternativeForm, Headline, greedy_plan, headline_table, headline_values,
                                             paired_difference, rank_tests)
from uqspline.uq.test_design.surrogate_model import (NUISANCE, FastThreshold, SurrogateTestModel, noise_sd_rpm,
                                                     run_friction)

__all__ = [
    "CONDITION_COLUMNS", "COORDINATES", "LOCKED", "NUISANCE", "STABLE", "STRATEGIES", "THRESHOLD",
    "AlternativeForm", "ConditionalGrid", "Estimate", "FastThreshold", "Headline", "Knowledge",
    "LinearGaussianTests", "Outcomes", "Pool", "Prediction", "SurrogateTestModel",
    "build_pool", "calibration_tests", "campaign_design", "campaign_outcomes", "campaign_posteriors",
    "campaign_summary", "conditional_grid", "conditions_of", "data_log_density", "from_coordinate",
    "gaussian_log_density", "greedy_plan", "headline_table", "headline_terms", "headline_values", "joint_terms",
    "knowledge_from_draws", "linear_gaussian_check", "linear_gaussian_eig", "log_likelihood", "log_likelihood_matrix", "log_mean_exp",
    "marginal_linear_gaussian_eig", "marginal_terms", "model_form_terms", "noise_sd_rpm", "pairs", "paired_difference", "prior_log_density",
    "rank_tests", "simulate", "slipping_samples", "structural_design", "structural_effects",
    "tabulated_predictions", "run_friction", "thresholds_of", "to_coordinate", "weighted_quantile",
]
