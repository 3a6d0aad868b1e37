"""Expected information gain of a test by nested Monte Carlo on one pool of draws.

The knowledge is a pool of N equally weighted draws θ_i (:class:`~uqspline.uq.test_design.
knowledge.Knowledge`); each draw simulates one outcome y_i of the test (common random numbers:
the same uniforms and normals for every candidate test). With ``L[i, j] = log p(y_i | θ_j)``:

* **joint EIG** about the calibrated parameters θ,
  ``E[log p(y | θ) − log p(y)] ≈ mean_i [own_i − log mean_j exp L[i, j]]``: the
  prior-contrastive estimator, whose inner sum reuses the pool and includes the draw that made
  y_i (Foster et al. 2020, "sPCE"; a lower bound of the EIG in expectation, tight as N grows).
  ``own_i = L[i, i]``, or, when the outcome depends on the nuisance ν (the friction curve),
  ``log mean_k p(y_i | θ_i, ν_k)`` over ν_i and K other nuisance draws (ν is independent of θ).
* **marginal EIG** about one parameter ψ (the others φ are nuisance),
  ``E[log p(y | ψ) − log p(y)]`` with ``p(y_i | ψ_i)`` by self-normalised importance sampling:
  proposals φ_j from the pool (the knowledge's marginal of φ), weights ``p(ψ_i | φ_j)``, the
  conditional density of the knowledge, computed from its log density on a grid of ψ and
  normalised by quadrature (:class:`ConditionalGrid`). Predictions at (ψ_i, φ_j) are
  interpolated from the grid (linear in the coordinate; P(locked) linear in its probit, which is
  exact for the lognormal slip threshold).
* **batch EIG** of several tests: their log-likelihoods add (outcomes independent given θ), so the
  greedy plan keeps the running sums of L.
* **headline**: with the posterior weights ``w[i, j] ∝ exp L[i, j]`` after outcome y_i, the
  expected posterior variance of a quantity Q(θ), and how far its 5th percentile moves.
* **model forms**: ``E_y~A[log p(y | A) − log p(y | B)]``, each evidence a pool average.

Each estimate is the mean of one term per outer draw; its Monte Carlo standard error is their
sd / √N (:class:`Estimate`). :func:`~uqspline.uq.test_design.checks.linear_gaussian_eig` is the
closed form the estimators are checked against (:mod:`~uqspline.uq.test_design.checks`).
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import special

from uqspline.uq.test_design.knowledge import Knowledge, from_coordinate, to_coordinate
from uqspline.uq.test_design.outcomes import (Outcomes, Prediction, log_likelihood_matrix, log_likelihood_rows,
                                              simulate)

__all__ = ["ConditionalGrid", "Estimate", "Pool", "build_pool", "conditional_grid", "headline_terms", "joint_terms",
           "log_mean_exp", "log_sum_exp", "marginal_terms", "model_form_terms", "weighted_quantile"]


@dataclass(frozen=True)
class Estimate:
    """A Monte Carlo estimate: the mean of per-draw terms and its standard error."""

    value: float
    se: float

    @classmethod
    def of(cls, terms) -> "Estimate":
        t = np.asarray(terms, dtype=float)
        return cls(float(t.mean()), float(t.std(ddof=1) / math.sqrt(t.size)) if t.size > 1 else float("nan"))


def log_sum_exp(a: np.ndarray, axis: int = -1) -> np.ndarray:
    """log sum exp along ``axis`` (stable; −inf where every term is −inf)."""
    top = np.max(a, axis=axis, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    buffer = np.subtract(a, top)
    np.exp(buffer, out=buffer)
    with np.errstate(divide="ignore"):
        return np.log(np.sum(buffer, axis=axis)) + np.squeeze(top, axis=axis)


def log_mean_exp(a: np.ndarray, axis: int = -1) -> np.ndarray:
    """log mean exp along ``axis`` (stable)."""
    return log_sum_exp(a, axis=axis) - math.log(a.shape[axis])


@dataclass(frozen=True, eq=False)
class Pool:
    """The draws of the estimators and everything computed once from them.

    Attributes
    ----------
    knowledge : the N pool draws.
    model : the test model (``predict(theta, test)``, ``uses_nuisance(test)``, ``limit_rpm``).
    tests : the candidate tests (mappings of settings, ``max_speed_rpm`` the ceiling).
    predictions : the :class:`Prediction` of each test at the pool draws.
    uniforms, normals : (slots, N) random numbers; slot t is shared by every test (CRN).
    nuisance_index : the K pool draws whose nuisance values marginalise ν in ``own``.
    locking_observed : whether a test records locking as its own outcome.
    """

    knowledge: Knowledge
    model: Any
    tests: Sequence[Mapping[str, Any]]
    predictions: Sequence[Prediction]
    uniforms: np.ndarray
    normals: np.ndarray
    nuisance_index: np.ndarray
    locking_observed: bool = False

    @property
    def n(self) -> int:
        return self.knowledge.n

    def ceiling(self, c: int) -> float:
        return float(self.tests[c]["max_speed_rpm"])

    def outcomes(self, c: int, slot: int = 0) -> Outcomes:
        """Simulated outcome of test ``c`` at every pool draw, random numbers of ``slot``."""
        return simulate(self.predictions[c], self.ceiling(c), self.model.limit_rpm, self.uniforms[slot],
                        self.normals[slot], self.locking_observed)

    def matrix(self, c: int, y: Outcomes) -> np.ndarray:
        """``L[i, j] = log p(y_i | θ_j)`` for test ``c``."""
        return log_likelihood_matrix(y, self.predictions[c], self.ceiling(c), self.model.limit_rpm,
                                     self.locking_observed)

    def own(self, c: int, y: Outcomes, L: np.ndarray) -> np.ndarray:
        """(N, K + 1): ``log p(y_i | θ_i, ν)`` at ν_i (column 0) and the K nuisance draws; one
        column ``L[i, i]`` when the test does not depend on ν."""
        diag = np.diag(L)[:, None]
        if not self.knowledge.nuisance or not self.model.uses_nuisance(self.tests[c]):
            return diag
        cols = self.knowledge.columns()
        theta = {k: cols[k][:, None] for k in self.knowledge.targets}
        theta.update({k: cols[k][self.nuisance_index][None, :] for k in self.knowledge.nuisance})
        theta = {k: np.broadcast_to(v, (self.n, self.nuisance_index.size)) for k, v in theta.items()}
        pred = self.model.predict(theta, self.tests[c])
        ll = log_likelihood_rows(y, pred, self.ceiling(c), self.model.limit_rpm, self.locking_observed)
        return np.concatenate([diag, ll], axis=1)


def build_pool(knowledge: Knowledge, model: Any, tests: Sequence[Mapping[str, Any]], *, n_draws: int, slots: int,
               seed: int, n_nuisance: int = 16, locking_observed: bool = False) -> Pool:
    """The pool: ``n_draws`` of the knowledge, the predictions of every test at them, and the
    random numbers of ``slots`` outcome positions (one per test of a plan)."""
    rng = np.random.default_rng(seed)
    k = knowledge.subsample(n_draws, int(rng.integers(2**31)))
    cols = k.columns()
    predictions = [model.predict(cols, t) for t in tests]
    uniforms, normals = rng.random((slots, k.n)), rng.standard_normal((slots, k.n))
    nuisance_index = rng.choice(k.n, min(n_nuisance, k.n), replace=False)
    return Pool(k, model, list(tests), predictions, uniforms, normals, nuisance_index, locking_observed)


def joint_terms(L: np.ndarray, own: np.ndarray, evidence: np.ndarray | None = None) -> np.ndarray:
    """Per outer draw: ``log mean_k exp own[i, k] − log mean_j exp L[i, j]`` (module docstring);
    ``evidence`` is the second term when already computed."""
    return log_mean_exp(own, axis=1) - (log_mean_exp(L, axis=1) if evidence is None else evidence)


# ----------------------------------------------------------------------------------------------
# Marginal EIG about one parameter
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ConditionalGrid:
    """The knowledge's conditional density of one parameter ψ given the others, on a grid.

    ``u`` (G,) is the grid in ψ's coordinate, ``inner`` (M,) the pool draws whose other
    parameters are the importance proposals, ``log_density`` (G, N) the normalised log density
    of u given each pool draw's other parameters (∫ exp(...) du = 1 by the trapezoid rule).
    """

    name: str
    u: np.ndarray
    inner: np.ndarray
    log_density: np.ndarray

    def locate(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Cell index and fraction of parameter values ``x`` on the grid."""
        u = np.clip(to_coordinate(self.name, x), self.u[0], self.u[-1])
        k = np.clip(np.searchsorted(self.u, u) - 1, 0, self.u.size - 2)
        return k, (u - self.u[k]) / (self.u[k + 1] - self.u[k])

    def theta(self, pool: Pool, draws: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """(G, M) arrays: ψ at the grid nodes, the other parameters of the inner draws (or of
        ``draws``)."""
        draws = self.inner if draws is None else draws
        cols = pool.knowledge.columns(draws)
        shape = (self.u.size, draws.size)
        theta = {k: np.broadcast_to(v[None, :], shape) for k, v in cols.items()}
        theta[self.name] = np.broadcast_to(from_coordinate(self.name, self.u)[0][:, None], shape)
        return theta


def conditional_grid(pool: Pool, name: str, grid_points: int = 64, inner_draws: int = 256,
                     seed: int = 0) -> ConditionalGrid:
    """:class:`ConditionalGrid` of ``name`` over the range of the pool (5 % padding)."""
    u_pool = to_coordinate(name, pool.knowledge.draws[name].to_numpy(dtype=float))
    lo, hi = float(u_pool.min()), float(u_pool.max())
    pad = 0.05 * max(hi - lo, 1e-9)
    u = np.linspace(lo - pad, hi + pad, int(grid_points))
    inner = np.sort(np.random.default_rng(seed).choice(pool.n, min(inner_draws, pool.n), replace=False))
    grid = ConditionalGrid(name, u, inner, np.zeros((u.size, pool.n)))
    theta = grid.theta(pool, np.arange(pool.n))
    log_jac = from_coordinate(name, u)[1][:, None]
    ld = np.asarray(pool.knowledge.log_density(theta), dtype=float) + log_jac
    du = (u[1] - u[0]) * np.r_[0.5, np.ones(u.size - 2), 0.5]   # trapezoid weights
    norm = log_sum_exp(ld + np.log(du)[:, None], axis=0)
    if not np.all(np.isfinite(norm)):
        raise ValueError(f"the knowledge's density of {name} vanishes on its grid for some draws")
    return ConditionalGrid(name, u, inner, ld - norm[None, :])


def _interpolate(grid_values: np.ndarray, k: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(N, M): values (G, M) interpolated at the cells (k, t) of N outer draws."""
    return (1.0 - t)[:, None] * grid_values[k] + t[:, None] * grid_values[k + 1]


def _probit(p):
    return special.ndtri(np.clip(p, 1e-15, 1.0 - 1e-15))


def _interpolated(pred: Prediction, k: np.ndarray, t: np.ndarray) -> Prediction:
    """The grid prediction (G, M) at the outer draws' cells: (N, M), or (1, M) for an array that
    does not vary along the grid (the parameter does not enter it)."""
    def at(values, transform=None, back=None):
        if np.all(values == values[:1]):
            return values[:1]
        v = values if transform is None else transform(values)
        out = _interpolate(v, k, t)
        return out if back is None else back(out)

    return Prediction(at(pred.threshold_rpm), at(pred.sd_rpm), at(pred.p_locked, _probit, special.ndtr))


def marginal_terms(pool: Pool, grid: ConditionalGrid, c: int, y: Outcomes, L: np.ndarray,
                   evidence: np.ndarray | None = None) -> np.ndarray:
    """Per outer draw: ``log p(y_i | ψ_i) − log p(y_i)`` for test ``c`` (module docstring);
    ``evidence`` is ``log p(y_i)`` = ``log mean_j exp L[i, j]`` when already computed."""
    pred = pool.model.predict(grid.theta(pool), pool.tests[c])
    k, t = grid.locate(pool.knowledge.draws[grid.name].to_numpy(dtype=float))
    inter = _interpolated(pred, k, t)
    if inter.threshold_rpm.shape[0] == 1 and inter.sd_rpm.shape[0] == 1 and inter.p_locked.shape[0] == 1:
        ll = np.array(L[:, grid.inner])       # ψ does not enter the outcome: the pool's own terms
    else:
        ll = log_likelihood_rows(y, inter, pool.ceiling(c), pool.model.limit_rpm, pool.locking_observed)
    log_w = _interpolate(grid.log_density[:, grid.inner], k, t)
    # As the evidence's mean runs over the whole pool with the draw that made y_i in it, the
    # numerator is the importance sum over the whole pool too: the draw's own term (exact, with
    # its conditional weight) plus the other draws, of which the inner set is a subsample (each
    # standing for (N - 1) / M_i of them).
    rows = np.arange(pool.n)
    own_w = (1.0 - t) * grid.log_density[k, rows] + t * grid.log_density[k + 1, rows]
    inside = np.isin(rows, grid.inner)
    log_w[grid.inner, np.arange(grid.inner.size)] = -np.inf
    log_w += np.log((pool.n - 1) / (grid.inner.size - inside))[:, None]
    ll = np.concatenate([ll + log_w, (np.diag(L) + own_w)[:, None]], axis=1)
    log_w = np.concatenate([log_w, own_w[:, None]], axis=1)
    numerator = log_sum_exp(ll, axis=1) - log_sum_exp(log_w, axis=1)
    return numerator - (log_mean_exp(L, axis=1) if evidence is None else evidence)


# ----------------------------------------------------------------------------------------------
# Headline, model forms, closed form
# ----------------------------------------------------------------------------------------------
def _weights(L: np.ndarray, evidence: np.ndarray | None = None) -> np.ndarray:
    """Posterior weights of the pool draws after each outcome: exp L[i, :] normalised."""
    norm = log_sum_exp(L, axis=1) if evidence is None else evidence + math.log(L.shape[1])
    w = np.subtract(L, norm[:, None])
    return np.exp(w, out=w)


def weighted_quantile(values: np.ndarray, weights: np.ndarray, q: float) -> np.ndarray:
    """The ``q`` quantile of ``values`` (M,) under each row of ``weights`` (N, M)."""
    order = np.argsort(values)
    cum = np.cumsum(weights[:, order], axis=1)
    idx = np.argmax(cum >= q * cum[:, -1:], axis=1)
    return values[order][idx]


def headline_terms(L: np.ndarray, q_values: np.ndarray, quantile: float | None = None,
                   evidence: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per outer draw: the posterior mean and variance of Q after outcome y_i and, with
    ``quantile``, its posterior ``quantile`` (weights ∝ exp L[i, :]; ``evidence`` as in
    :func:`marginal_terms`)."""
    w = _weights(L, evidence)
    mean = w @ q_values
    out = {"mean": mean, "variance": np.maximum(w @ (q_values**2) - mean**2, 0.0)}
    if quantile is not None:
        out["quantile"] = weighted_quantile(q_values, w, quantile)
    return out


def model_form_terms(L_same: np.ndarray, L_other: np.ndarray) -> np.ndarray:
    """Per outer draw of form A: ``log p(y_i | A) − log p(y_i | B)``, each a pool average
    (``L_same`` (N, N) under A's draws, ``L_other`` (N, N_B) under B's)."""
    return log_mean_exp(L_same, axis=1) - log_mean_exp(L_other, axis=1)
