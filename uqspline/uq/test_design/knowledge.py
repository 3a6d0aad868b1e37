"""The state of knowledge before the next test: draws of the parameters and their log density.

:class:`Knowledge` holds equally weighted draws of the calibrated parameters (a calibration
posterior, or the priors when there are no data yet) with independent draws of the nuisance
parameters beside them (the friction curve below full lubrication, which the calibration's tests
do not inform), and the unnormalised log density of the calibrated parameters, ``log prior +
log-likelihood of the tests so far``, evaluated with the same test model as the candidates. The
marginal EIG estimators need that density for their importance weights
(:mod:`uqspline.uq.test_design.estimators`).

Each parameter has an unconstrained coordinate (:data:`COORDINATES`: log for μ, the clearance
scale and the discrepancy sd, logit for β0), in which the grids of the marginal estimators are laid.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from uqspline.uq.calibration import PARAMETERS, CalibrationData, PriorSpec, posterior_draws
from uqspline.uq.inputs import InputSpace
from uqspline.uq.test_design.outcomes import STABLE, THRESHOLD, Outcomes, log_likelihood

__all__ = ["COORDINATES", "Knowledge", "calibration_tests", "from_coordinate", "knowledge_from_draws",
           "prior_log_density", "to_coordinate"]

#: Unconstrained coordinate of each calibrated parameter (other names: the identity).
COORDINATES = {"mu": "log", "clearance_scale": "log", "sfd_gas_fraction": "logit", "discrepancy_sd_rpm": "log"}

LogDensity = Callable[[Mapping[str, np.ndarray]], np.ndarray]


def to_coordinate(name: str, x) -> np.ndarray:
    """``x`` in the unconstrained coordinate of ``name`` (the identity for other names)."""
    x = np.asarray(x, dtype=float)
    kind = COORDINATES.get(name, "identity")
    if kind == "logit":
        return np.log(x / (1.0 - x))
    return np.log(x) if kind == "log" else x


def from_coordinate(name: str, u) -> tuple[np.ndarray, np.ndarray]:
    """The parameter at coordinate ``u`` and log |dx/du| (the Jacobian of the density)."""
    u = np.asarray(u, dtype=float)
    kind = COORDINATES.get(name, "identity")
    if kind == "logit":
        x = 1.0 / (1.0 + np.exp(-u))
        return x, np.log(x) + np.log1p(-x)
    if kind == "log":
        return np.exp(u), u
    return u, np.zeros_like(u)


def _logpdf(spec: PriorSpec, x: np.ndarray) -> np.ndarray:
    """Log density of one prior (scipy.stats), the same families as :class:`PriorSpec`."""
    p, d = spec.params, spec.distribution
    if d == "lognormal":
        return stats.lognorm(s=p["sigma_log"], scale=p["median"]).logpdf(x)
    if d == "logitnormal":
        inside = (x > 0) & (x < 1)
        xc = np.clip(x, 1e-300, 1 - 1e-16)
        z = np.log(xc / (1 - xc))
        out = stats.norm(math.log(p["median"] / (1 - p["median"])), p["sigma_logit"]).logpdf(z) - np.log(xc * (1 - xc))
        return np.where(inside, out, -np.inf)
    if d == "halfnormal":
        return stats.halfnorm(scale=p["sigma"]).logpdf(x)
    if d == "truncnormal":
        a, b = (p["lower"] - p["mean"]) / p["sd"], (p["upper"] - p["mean"]) / p["sd"]
        return stats.truncnorm(a, b, loc=p["mean"], scale=p["sd"]).logpdf(x)
    return stats.uniform(p["lower"], p["upper"] - p["lower"]).logpdf(x)


def prior_log_density(priors: Mapping[str, PriorSpec]) -> LogDensity:
    """``theta → Σ log prior`` over the calibrated parameters (independent priors)."""
    def density(theta: Mapping[str, np.ndarray]) -> np.ndarray:
        return sum(_logpdf(priors[v], np.asarray(theta[v], dtype=float)) for v in PARAMETERS)

    return density


def calibration_tests(data: CalibrationData, full_flow_L_per_min: float) -> tuple[list[dict], list[Outcomes]]:
    """The tests of a calibration as candidate-test mappings and their outcomes.

    The calibration reads every test as run at the friction it calibrates, i.e. fully
    lubricated; the tests are given that oil flow here."""
    tests, outcomes = [], []
    for i in range(data.n):
        tests.append({"torque_Nm": float(data.torque_Nm[i]), "spline_oil_flow_L_per_min": full_flow_L_per_min,
                      "sfd_supply_pressure_Pa": float(data.sfd_supply_pressure_gauge_Pa[i]),
                      "max_speed_rpm": float(data.max_tested_speed_rpm[i]),
                      "measurement_sd_rpm": float(data.measurement_sd_rpm[i])})
        kind = THRESHOLD if data.observed[i] else STABLE
        outcomes.append(Outcomes(np.asarray(kind), np.asarray(float(data.value_rpm[i]))))
    return tests, outcomes


def data_log_density(priors: Mapping[str, PriorSpec], data: CalibrationData | None, model: Any) -> LogDensity:
    """``theta → log prior + log-likelihood of the calibration's tests`` under ``model`` (the
    posterior's unnormalised log density; the prior's without data)."""
    prior = prior_log_density(priors)
    if data is None:
        return prior
    tests, outcomes = calibration_tests(data, model.full_flow_L_per_min)

    def density(theta: Mapping[str, np.ndarray]) -> np.ndarray:
        total = prior(theta)
        for test, y in zip(tests, outcomes):
            pred = model.predict(theta, test)
            total = total + log_likelihood(y, pred, test["max_speed_rpm"], model.limit_rpm)
        return total

    return density


@dataclass(frozen=True, eq=False)
class Knowledge:
    """Equally weighted draws of what is known before the next test.

    Attributes
    ----------
    draws : one column per parameter: the calibrated ``targets`` and the ``nuisance``.
    targets : the calibrated parameters (the joint EIG is about them).
    nuisance : parameters drawn independently of the targets (the friction curve).
    log_density : unnormalised log density of the targets (prior × likelihood of past tests).
    source : where the draws come from (for the report).
    """

    draws: pd.DataFrame
    targets: tuple[str, ...]
    nuisance: tuple[str, ...]
    log_density: LogDensity
    source: str

    def __post_init__(self) -> None:
        missing = [v for v in self.targets + self.nuisance if v not in self.draws.columns]
        if missing:
            raise ValueError(f"knowledge draws lack {missing}")
        if len(self.draws) < 2:
            raise ValueError(f"knowledge needs at least 2 draws, got {len(self.draws)}")

    @property
    def n(self) -> int:
        return len(self.draws)

    def columns(self, index=None) -> dict[str, np.ndarray]:
        """The draws as arrays by name (all, or the rows ``index``)."""
        frame = self.draws if index is None else self.draws.iloc[index]
        return {k: frame[k].to_numpy(dtype=float) for k in self.draws.columns}

    def subsample(self, n: int, seed: int) -> "Knowledge":
        """``n`` draws without replacement (all when there are fewer)."""
        if n >= self.n:
            return self
        idx = np.sort(np.random.default_rng(seed).choice(self.n, n, replace=False))
        return Knowledge(self.draws.iloc[idx].reset_index(drop=True), self.targets, self.nuisance, self.log_density,
                         self.source)


def knowledge_from_draws(targets: pd.DataFrame | Any, log_density: LogDensity, source: str,
                         nuisance: InputSpace | None = None, seed: int = 0,
                         names: Sequence[str] = PARAMETERS) -> Knowledge:
    """:class:`Knowledge` from draws of the targets — a DataFrame, or an ArviZ posterior (its
    chains stacked) — with independent nuisance draws from ``nuisance`` beside them."""
    if not isinstance(targets, pd.DataFrame):
        targets = pd.DataFrame({v: posterior_draws(targets, v) for v in names})
    frame = targets.loc[:, list(names)].reset_index(drop=True).astype(float)
    extra: tuple[str, ...] = ()
    if nuisance is not None:
        nu = nuisance.sample(len(frame), "mc", seed=seed).reset_index(drop=True)
        frame = pd.concat([frame, nu], axis=1)
        extra = tuple(nu.columns)
    return Knowledge(frame, tuple(names), extra, log_density, source)
