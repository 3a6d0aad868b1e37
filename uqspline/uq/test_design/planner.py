"""Ranking candidate tests and a greedy plan of a budget of tests, from a :class:`Pool`.

:func:`rank_tests` gives, for every candidate, the joint EIG about the calibrated parameters,
the marginal EIG about each named parameter, the predictive outcome probabilities, the expected
change of each risk headline (:class:`Headline`) and the expected log Bayes factor against an
alternative model form (:class:`AlternativeForm`), each with its Monte Carlo standard error.
:func:`greedy_plan` adds, one test at a time, the candidate whose batch EIG gain (per unit cost)
is largest: the plan of the budget, not adaptive (the loop of ``docs/test_planning.md``
re-plans after each test is run and calibrated).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from uqspline.uq.test_design.estimators import (Estimate, Pool, conditional_grid, headline_terms, joint_terms,
                                                log_mean_exp, marginal_terms, model_form_terms)
from uqspline.uq.test_design.outcomes import LOCKED, STABLE, THRESHOLD, Prediction, log_likelihood_matrix, simulate

__all__ = ["AlternativeForm", "Headline", "greedy_plan", "headline_table", "headline_values", "paired_difference",
           "rank_tests"]


@dataclass(frozen=True)
class Headline:
    """A risk headline Q(θ) whose uncertainty a test may reduce.

    ``values`` (N,) are Q at the pool draws: P(unstable up to MCOS | θ) (``p_unstable``) or the
    model threshold at the headline point (``threshold_rpm``, r/min); ``quantile`` (e.g. 0.05)
    also tracks that posterior quantile of Q.
    """

    name: str
    quantity: str
    values: np.ndarray
    quantile: float | None = None


def headline_values(prediction: Prediction, quantity: str, mcos_rpm: float, limit_rpm: float) -> np.ndarray:
    """Q at each draw from the model's prediction at the headline point: P(unstable up to MCOS)
    = P(slipping)·[threshold ≤ MCOS] (the risk report's reading, locked runs stable), or the
    model threshold (the speed limit when the couplings more likely lock than slip)."""
    if quantity == "p_unstable":
        return (1.0 - prediction.p_locked) * (prediction.threshold_rpm <= mcos_rpm)
    if quantity == "threshold_rpm":
        return np.where(prediction.p_locked >= 0.5, limit_rpm, prediction.threshold_rpm)
    raise ValueError(f"headline quantity must be 'p_unstable' or 'threshold_rpm', got {quantity!r}")


@dataclass(frozen=True, eq=False)
class AlternativeForm:
    """Another model form (e.g. the clearance amplitude law): its predictions of every candidate
    at its own draws (full-model thresholds) and the random numbers of its outcomes."""

    name: str
    predictions: Sequence[Prediction]
    uniforms: np.ndarray
    normals: np.ndarray

    @classmethod
    def with_seed(cls, name: str, predictions: Sequence[Prediction], seed: int) -> "AlternativeForm":
        n = len(predictions[0].threshold_rpm)
        rng = np.random.default_rng(seed)
        return cls(name, list(predictions), rng.random(n), rng.standard_normal(n))


def _put(row: dict, name: str, est: Estimate) -> None:
    row[name], row[f"{name}_se"] = est.value, est.se


def _outcome_probabilities(y) -> dict[str, float]:
    return {"p_outcome_threshold": float(np.mean(y.kind == THRESHOLD)),
            "p_outcome_stable": float(np.mean(y.kind == STABLE)),
            "p_outcome_locked": float(np.mean(y.kind == LOCKED))}


def _headline_columns(row: dict, L: np.ndarray, h: Headline, evidence: np.ndarray) -> None:
    """Expected posterior sd of Q, its expected variance reduction and (with a quantile) the
    expected shift of that quantile."""
    terms = headline_terms(L, h.values, h.quantile, evidence)
    now = float(np.var(h.values))
    row[f"{h.name}_sd_now"] = math.sqrt(now)
    row[f"{h.name}_expected_sd_after"] = math.sqrt(float(np.mean(terms["variance"])))
    _put(row, f"{h.name}_variance_reduction", Estimate.of(now - terms["variance"]))
    if h.quantile is not None:
        q_now = float(np.quantile(h.values, h.quantile))
        _put(row, f"{h.name}_quantile_shift", Estimate.of(np.abs(terms["quantile"] - q_now)))


def _model_form_columns(row: dict, pool: Pool, c: int, L: np.ndarray, y, alt: AlternativeForm) -> None:
    """Expected log Bayes factor of the pool's form against ``alt``, when each is true."""
    ceiling, limit = pool.ceiling(c), pool.model.limit_rpm
    other = alt.predictions[c]
    L_other = log_likelihood_matrix(y, other, ceiling, limit, pool.locking_observed)
    _put(row, "log_bf_if_main_true", Estimate.of(model_form_terms(L, L_other)))
    y_alt = simulate(other, ceiling, limit, alt.uniforms, alt.normals, pool.locking_observed)
    L_alt = log_likelihood_matrix(y_alt, other, ceiling, limit, pool.locking_observed)
    L_cross = log_likelihood_matrix(y_alt, pool.predictions[c], ceiling, limit, pool.locking_observed)
    _put(row, f"log_bf_if_{alt.name}_true", Estimate.of(model_form_terms(L_alt, L_cross)))


def rank_tests(pool: Pool, *, marginal: Sequence[str] = (), grid_points: int = 64, inner_draws: int = 256,
               headlines: Sequence[Headline] = (), alternative: AlternativeForm | None = None,
               seed: int = 0) -> pd.DataFrame:
    """One row per candidate test (in the pool's order): ``joint_eig`` (nats) about the
    calibrated parameters, ``eig_<name>`` about each ``marginal`` parameter, the predictive
    outcome probabilities, the headline columns and the model-form columns, each estimate with
    its ``_se``. All candidates share the random numbers of slot 0."""
    grids = [conditional_grid(pool, name, grid_points, inner_draws, seed + k) for k, name in enumerate(marginal)]
    rows = []
    for c in range(len(pool.tests)):
        y = pool.outcomes(c, 0)
        L = pool.matrix(c, y)
        evidence = log_mean_exp(L, axis=1)
        row = {"test": c, **_outcome_probabilities(y)}
        _put(row, "joint_eig", Estimate.of(joint_terms(L, pool.own(c, y, L), evidence)))
        for grid in grids:
            _put(row, f"eig_{grid.name}", Estimate.of(marginal_terms(pool, grid, c, y, L, evidence)))
        for h in headlines:
            _headline_columns(row, L, h, evidence)
        if alternative is not None:
            _model_form_columns(row, pool, c, L, y, alternative)
        rows.append(row)
    return pd.DataFrame(rows)


@dataclass
class _Batch:
    """Running sums of the log-likelihoods of the tests chosen so far."""

    L: np.ndarray
    own: np.ndarray
    chosen: list = field(default_factory=list)

    def terms_with(self, L: np.ndarray, own: np.ndarray) -> np.ndarray:
        return joint_terms(self.L + L, self.own + own)


def greedy_plan(pool: Pool, budget: int, eligible: Sequence[int] | None = None, costs: Sequence[float] | None = None,
                allow_repeats: bool = False) -> pd.DataFrame:
    """The greedy plan of ``budget`` tests: at step t every eligible candidate is scored by the
    EIG of the batch (chosen tests + it), its outcomes drawn with the random numbers of slot t,
    and the one with the largest gain per cost is added.

    Returns one row per step: ``test``, ``batch_eig`` (nats) and its ``_se``, ``gain``,
    ``cost`` and ``cumulative_cost``.
    """
    if budget < 1:
        raise ValueError(f"budget must be >= 1, got {budget}")
    if budget > pool.uniforms.shape[0]:
        raise ValueError(f"the pool has random numbers for {pool.uniforms.shape[0]} tests, the budget is {budget}")
    eligible = list(range(len(pool.tests))) if eligible is None else list(eligible)
    costs = np.ones(len(pool.tests)) if costs is None else np.asarray(costs, dtype=float)
    n = pool.n
    batch = _Batch(np.zeros((n, n)), np.zeros((n, 1)))
    rows, previous, total_cost = [], 0.0, 0.0
    for step in range(budget):
        best = None
        for c in eligible:
            if c in batch.chosen and not allow_repeats:
                continue
            y = pool.outcomes(c, step)
            L = pool.matrix(c, y)
            own = pool.own(c, y, L)
            est = Estimate.of(batch.terms_with(L, own))
            score = (est.value - previous) / costs[c]
            if best is None or score > best[0]:
                best = (score, c, est, L, own)
        if best is None:
            break
        _, c, est, L, own = best
        batch = _Batch(batch.L + L, batch.own + own, batch.chosen + [c])
        total_cost += costs[c]
        rows.append({"step": step + 1, "test": c, "batch_eig": est.value, "batch_eig_se": est.se,
                     "gain": est.value - previous, "cost": float(costs[c]), "cumulative_cost": total_cost})
        previous = est.value
    return pd.DataFrame(rows)


def headline_table(headlines: Sequence[Headline]) -> pd.DataFrame:
    """The headlines now: mean, sd and (where asked) the quantile of Q over the pool."""
    rows = []
    for h in headlines:
        rows.append({"headline": h.name, "quantity": h.quantity, "mean": float(np.mean(h.values)),
                     "sd": float(np.std(h.values)), "quantile": h.quantile,
                     "quantile_value": float(np.quantile(h.values, h.quantile)) if h.quantile is not None else np.nan})
    return pd.DataFrame(rows)


def paired_difference(pool: Pool, first: int, second: int) -> Estimate:
    """Joint EIG of test ``first`` minus that of ``second`` from the same random numbers: the
    paired difference has a smaller error than the two errors combined (common random numbers)."""
    terms = []
    for c in (first, second):
        y = pool.outcomes(c, 0)
        L = pool.matrix(c, y)
        terms.append(joint_terms(L, pool.own(c, y, L)))
    return Estimate.of(terms[0] - terms[1])
