"""The closed-form check of the estimators: a linear-Gaussian test model.

With θ ~ N(m, Σ) and a test y = J θ + e, e ~ N(0, R), the EIG is ½ log det(I + Σ Jᵀ R⁻¹ J) and
the marginal EIG about θ_k is ½ log(Σ_kk / Σ'_kk), Σ' = (Σ⁻¹ + Jᵀ R⁻¹ J)⁻¹ the covariance after
the test. :func:`linear_gaussian_check` runs the study's own estimators (the same pool size,
grid and proposals) on such a model — a correlated Gaussian knowledge, single tests and a greedy
pair — and lays the estimates beside the closed forms.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from uqspline.uq.test_design.estimators import build_pool
from uqspline.uq.test_design.knowledge import Knowledge
from uqspline.uq.test_design.outcomes import Prediction
from uqspline.uq.test_design.planner import greedy_plan, rank_tests

__all__ = ["LinearGaussianTests", "gaussian_log_density", "linear_gaussian_check", "linear_gaussian_eig",
           "marginal_linear_gaussian_eig"]


def linear_gaussian_eig(prior_cov: np.ndarray, jacobian: np.ndarray, noise_cov: np.ndarray) -> float:
    """EIG of y = J θ + e, θ ~ N(m, Σ), e ~ N(0, R): ½ log det(I + Σ Jᵀ R⁻¹ J) (nats)."""
    sigma, j, r = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (prior_cov, jacobian, noise_cov))
    sign, logdet = np.linalg.slogdet(np.eye(sigma.shape[0]) + sigma @ j.T @ np.linalg.solve(r, j))
    return 0.5 * float(logdet)


def marginal_linear_gaussian_eig(prior_cov: np.ndarray, jacobian: np.ndarray, noise_cov: np.ndarray,
                                 k: int) -> float:
    """Marginal EIG about θ_k of the same test: ½ log(Σ_kk / Σ'_kk) (nats)."""
    sigma, j, r = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (prior_cov, jacobian, noise_cov))
    after = np.linalg.inv(np.linalg.inv(sigma) + j.T @ np.linalg.solve(r, j))
    return 0.5 * math.log(sigma[k, k] / after[k, k])


@dataclass(frozen=True)
class LinearGaussianTests:
    """A test model for the closed-form check: test ``row`` of ``jacobian`` measures
    ``J[row] · θ`` (θ the parameters ``names``) with noise sd ``noise_sd[row]``, no censoring,
    no locking."""

    names: tuple[str, ...]
    jacobian: np.ndarray
    noise_sd: np.ndarray
    full_flow_L_per_min: float = math.inf

    @property
    def limit_rpm(self) -> float:
        return math.inf

    def uses_nuisance(self, test: Mapping[str, Any]) -> bool:
        return False

    def predict(self, theta: Mapping[str, Any], test: Mapping[str, Any]) -> Prediction:
        row = int(test["row"])
        mean = sum(self.jacobian[row, k] * np.asarray(theta[v], dtype=float) for k, v in enumerate(self.names))
        return Prediction(mean, np.full(np.shape(mean), self.noise_sd[row]), np.zeros(np.shape(mean)))


def gaussian_log_density(names: Sequence[str], mean: np.ndarray, cov: np.ndarray) -> Callable:
    """``theta → log N(theta | mean, cov)`` up to a constant."""
    precision = np.linalg.inv(cov)

    def density(theta: Mapping[str, np.ndarray]) -> np.ndarray:
        x = np.stack([np.asarray(theta[v], dtype=float) for v in names], axis=-1) - mean
        return -0.5 * np.einsum("...i,ij,...j->...", x, precision, x)

    return density


#: The check's knowledge (two correlated parameters) and tests: one measures a, one b, one a − b.
_COV = np.array([[1.0, 0.6], [0.6, 2.0]])
_JACOBIAN = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, -1.0]])
_NOISE_SD = np.array([0.5, 1.0, 0.3])


def linear_gaussian_check(n_draws: int, *, grid_points: int = 64, inner_draws: int = 256, seed: int = 0,
                          n_knowledge: int = 20000) -> pd.DataFrame:
    """The estimators against the closed forms: per single test the joint EIG and the marginal
    EIG of each parameter, and the batch EIG of the greedy pair. Columns ``case, quantity,
    exact, estimate, se, z`` (z = (estimate − exact) / se)."""
    names = ("a", "b")
    rng = np.random.default_rng(seed)
    draws = pd.DataFrame(rng.multivariate_normal(np.zeros(2), _COV, size=n_knowledge), columns=names)
    knowledge = Knowledge(draws, names, (), gaussian_log_density(names, np.zeros(2), _COV), "linear-Gaussian check")
    model = LinearGaussianTests(names, _JACOBIAN, _NOISE_SD)
    tests = [{"row": r, "max_speed_rpm": math.inf} for r in range(len(_JACOBIAN))]
    pool = build_pool(knowledge, model, tests, n_draws=n_draws, slots=2, seed=seed + 1)
    ranked = rank_tests(pool, marginal=names, grid_points=grid_points, inner_draws=inner_draws, seed=seed + 2)
    rows = []
    for c in range(len(tests)):
        j, r = _JACOBIAN[c:c + 1], np.diag(_NOISE_SD[c:c + 1] ** 2)
        label = ["measures a", "measures b", "measures a − b"][c]
        rows.append(("joint_eig", label, linear_gaussian_eig(_COV, j, r), ranked.at[c, "joint_eig"],
                     ranked.at[c, "joint_eig_se"]))
        for k, v in enumerate(names):
            rows.append((f"eig_{v}", label, marginal_linear_gaussian_eig(_COV, j, r, k), ranked.at[c, f"eig_{v}"],
                         ranked.at[c, f"eig_{v}_se"]))
    plan = greedy_plan(pool, 2)
    chosen = plan["test"].to_list()
    j = _JACOBIAN[chosen]
    rows.append(("batch_eig", "greedy pair " + " + ".join(str(c) for c in chosen),
                 linear_gaussian_eig(_COV, j, np.diag(_NOISE_SD[chosen] ** 2)), plan["batch_eig"].iloc[-1],
                 plan["batch_eig_se"].iloc[-1]))
    frame = pd.DataFrame(rows, columns=["quantity", "case", "exact", "estimate", "se"])
    return frame.assign(z=(frame["estimate"] - frame["exact"]) / frame["se"])
