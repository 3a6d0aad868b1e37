"""Probabilities under the input uncertainty: P(quantity < threshold) on the surrogate of a
smooth quantity, and P(status in event) by a classifier on the same orthonormal basis."""

from __future__ import annotations

import inspect
import math
from collections.abc import Collection
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import scipy.stats

from uqspline.uq.designs import space_design
from uqspline.uq.hypercube import resolve_seed
from uqspline.uq.inputs import InputSpace
from uqspline.uq.screening import STATUSES, ModelEvaluationError
from uqspline.uq.surrogate.basis import (
    check_space_for_pce,
    germ_values,
    multi_indices,
    orthonormal_basis,
    recurrence,
)
from uqspline.uq.surrogate.checks import NotFittedError, check_statuses
from uqspline.uq.surrogate.pce import PolynomialChaos
from uqspline.uq.surrogate.validation import Record

__all__ = ["ProbabilityClassifier", "ProbabilityEstimate", "probability_below"]


@dataclass(frozen=True)
class ProbabilityEstimate(Record):
    """A probability under the input uncertainty, with a sampling confidence interval.

    The interval covers the sampling error of the estimate only, not the surrogate's or the
    classifier's own error.
    """

    probability: float
    ci_low: float
    ci_high: float
    conf_level: float
    n: int
    method: str
    seed: int


def probability_below(
    surrogate: PolynomialChaos,
    threshold: float = 0.0,
    n: int = 2**16,
    seed: int | None = None,
    design: str = "sobol",
    conf_level: float = 0.95,
) -> ProbabilityEstimate:
    """P(quantity < threshold) by sampling the surrogate of a smooth quantity.

    E.g. with a surrogate of the stability margin (largest eigenvalue real part, sign flipped so
    that < 0 is unstable), ``probability_below(pce, 0.0)`` is P(unstable) under the input
    distribution. The interval is Clopper-Pearson (``scipy.stats.binomtest``), conservative for
    a QMC ``design``.
    """
    seed = resolve_seed(seed)
    samples = space_design(surrogate.space, n, method=design, seed=seed).samples
    k = int(np.sum(surrogate.predict(samples) < threshold))
    ci = scipy.stats.binomtest(k, n).proportion_ci(confidence_level=conf_level, method="exact")
    return ProbabilityEstimate(k / n, float(ci.low), float(ci.high), conf_level, n,
                               f"surrogate < {threshold} ({design})", seed)


class ProbabilityClassifier:
    """P(status in ``event`` | inputs) by logistic regression on an orthonormal PCE basis.

    Logistic regression (``LogisticRegressionCV``, L2, regularisation chosen by log-loss CV)
    on the non-constant terms of the same orthonormal basis as :class:`PolynomialChaos`: the
    features are uncorrelated with unit variance under the input distribution, so no scaling
    is needed, and the log-odds are a smooth polynomial of the inputs. Chosen over tree
    ensembles because the status boundary of a linear stability model is smooth, and the
    probabilities then vary smoothly too.

    Parameters
    ----------
    space : InputSpace
    event : str or collection of str, default "stable_in_range"
        Statuses counted as the event (``failed`` may be one: P(solver failure)).
    degree : int, default 3
    q, germ : see :class:`PolynomialChaos`
    failed : {"raise", "drop"}
        Rows with status ``failed`` when it is not part of the event.
    cv : int, default 5
    random_state : int, optional

    Notes
    -----
    ``predict_proba(x)`` is the conditional probability of the event at ``x``;
    :meth:`marginal_probability` averages it over the input distribution (the probability of
    the event under the input uncertainty). Both exclude the classifier's own error.
    """

    def __init__(
        self,
        space: InputSpace,
        event: str | Collection[str] = "stable_in_range",
        degree: int = 3,
        q: float = 1.0,
        germ: str = "native",
        failed: str = "raise",
        cv: int = 5,
        random_state: int | None = None,
    ):
        self.space, self.event, self.degree, self.q = space, event, degree, q
        self.germ, self.failed, self.cv, self.random_state = germ, failed, cv, random_state

    def _events(self) -> tuple[str, ...]:
        events = (self.event,) if isinstance(self.event, str) else tuple(self.event)
        bad = sorted(set(events) - set(STATUSES))
        if not events or bad:
            raise ValueError(f"event must be statuses among {STATUSES}, got {self.event!r}")
        return events

    def fit(self, samples: pd.DataFrame, status: Any) -> ProbabilityClassifier:
        """Fit to the statuses of a model at ``samples``."""
        from sklearn.linear_model import LogisticRegressionCV
        from sklearn.model_selection import StratifiedKFold

        check_space_for_pce(self.space, self.germ)
        events = self._events()
        if self.failed not in ("raise", "drop"):
            raise ValueError(f"failed must be 'raise' or 'drop', got {self.failed!r}")
        status = np.asarray(status).astype(str).ravel()
        if status.size != len(samples):
            raise ValueError(f"status has {status.size} values for {len(samples)} samples")
        check_statuses(status)
        keep = np.ones(status.size, dtype=bool)
        if "failed" not in events and np.any(status == "failed"):
            if self.failed == "raise":
                raise ModelEvaluationError(
                    f"{int(np.sum(status == 'failed'))} of {status.size} evaluations failed; a "
                    "classifier of the other statuses would silently treat them as 'not the "
                    "event'. Pass failed='drop', or include 'failed' in the event."
                )
            keep = status != "failed"
        target = np.isin(status[keep], events)
        if target.all() or not target.any():
            raise ValueError(
                f"every sample is {'in' if target.all() else 'outside'} the event {events}: "
                "no classifier can be fitted (use more samples or a wider space)"
            )
        g = germ_values(self.space, self.germ, samples.iloc[np.flatnonzero(keep)])
        exps = multi_indices(int(self.degree), self.space.dim, float(self.q))
        rec = recurrence(self.space, self.germ, int(self.degree))
        psi = orthonormal_basis(g, exps, rec[0], rec[1])[:, 1:]
        kwargs: dict[str, Any] = {
            "Cs": 10, "scoring": "neg_log_loss", "max_iter": 5000,
            "cv": StratifiedKFold(self.cv, shuffle=True, random_state=self.random_state),
        }
        # scikit-learn >= 1.8 warns unless these are explicit; older versions lack them.
        params = inspect.signature(LogisticRegressionCV).parameters
        if "l1_ratios" in params:
            kwargs["l1_ratios"] = (0.0,)
        if "use_legacy_attributes" in params:
            kwargs["use_legacy_attributes"] = False
        self.model_ = LogisticRegressionCV(**kwargs).fit(psi, target)
        self.exponents_ = exps
        self.recurrence_ = rec
        self.events_ = events
        self.n_samples_ = int(keep.sum())
        return self

    def predict_proba(self, samples: pd.DataFrame) -> np.ndarray:
        """P(status in event) at each row of ``samples``."""
        if not hasattr(self, "model_"):
            raise NotFittedError("this ProbabilityClassifier is not fitted yet: call fit() first")
        g = germ_values(self.space, self.germ, samples)
        psi = orthonormal_basis(g, self.exponents_, self.recurrence_[0], self.recurrence_[1])[:, 1:]
        return self.model_.predict_proba(psi)[:, list(self.model_.classes_).index(True)]

    def marginal_probability(
        self, n: int = 2**14, seed: int | None = None, design: str = "sobol", conf_level: float = 0.95
    ) -> ProbabilityEstimate:
        """Mean of :meth:`predict_proba` over ``n`` samples of the space (normal-approximation
        interval of that mean)."""
        seed = resolve_seed(seed)
        p = self.predict_proba(space_design(self.space, n, method=design, seed=seed).samples)
        half = scipy.stats.norm.ppf(0.5 + conf_level / 2) * p.std(ddof=1) / math.sqrt(n)
        m = float(p.mean())
        return ProbabilityEstimate(m, max(0.0, m - half), min(1.0, m + half), conf_level, n,
                                   f"classifier mean ({design})", seed)
