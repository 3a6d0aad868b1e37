"""Binomial estimates of a probability: p = k/n, its standard error and Clopper–Pearson bounds.

``lower``/``upper`` are the two-sided interval at ``confidence``; ``upper_one_sided`` /
``lower_one_sided`` the one-sided bounds at the same level, which is what "below X with 95 %
confidence" means. A zero count is stated as an upper bound, never as 0.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

__all__ = ["ProbabilityEstimate", "count_estimate", "estimate_row", "format_probability", "probability_estimate"]


def _check_confidence(confidence: float) -> float:
    confidence = float(confidence)
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    return confidence


def _clopper_pearson(k, n, confidence: float) -> dict[str, np.ndarray]:
    """Exact (Clopper–Pearson) bounds for k successes in n trials, vectorised over k and n.

    Returns the two-sided bounds at ``confidence`` and the one-sided ones at the same level.
    """
    k = np.asarray(k, dtype=float)
    n = np.asarray(n, dtype=float)
    alpha = 1.0 - confidence
    # beta.ppf returns NaN for a zero shape parameter; np.where takes the closed-form end instead.
    has_k = k > 0
    below_n = k < n
    return {
        "lower": np.where(has_k, stats.beta.ppf(alpha / 2, k, n - k + 1), 0.0),
        "upper": np.where(below_n, stats.beta.ppf(1 - alpha / 2, k + 1, n - k), 1.0),
        "lower_one_sided": np.where(has_k, stats.beta.ppf(alpha, k, n - k + 1), 0.0),
        "upper_one_sided": np.where(below_n, stats.beta.ppf(confidence, k + 1, n - k), 1.0),
    }


def format_probability(x: float) -> str:
    """A probability for a sentence: never a bare 0 for a tiny number, never '1' for 0.9997."""
    if x == 0.0 or x == 1.0:
        return f"{x:g}"
    if x < 0.01:
        return f"{x:.1e}"
    if x > 0.99:
        return f"1 - {1.0 - x:.1e}"
    return f"{x:.3g}"


def _format_confidence(confidence: float) -> str:
    return f"{100.0 * confidence:g} %"


@dataclass(frozen=True)
class ProbabilityEstimate:
    """Monte Carlo estimate of a probability from ``k`` events in ``n`` samples.

    Attributes
    ----------
    p : float
        Point estimate k / n.
    standard_error : float
        Binomial Monte Carlo standard error sqrt(p (1 - p) / n) (0 when k = 0 or k = n, which is
        why the statement then quotes a one-sided bound instead).
    n, k : int
        Number of samples and of events.
    confidence : float
        Confidence level of the bounds, e.g. 0.95.
    lower, upper : float
        Two-sided Clopper–Pearson interval at ``confidence``.
    lower_one_sided, upper_one_sided : float
        One-sided Clopper–Pearson bounds at ``confidence`` (P >= lower_one_sided, resp.
        P <= upper_one_sided, each with probability >= confidence).
    """

    p: float
    standard_error: float
    n: int
    k: int
    confidence: float
    lower: float
    upper: float
    lower_one_sided: float
    upper_one_sided: float

    @property
    def relative_error(self) -> float:
        """Coefficient of variation of the estimate, standard_error / p (inf when k = 0)."""
        return self.standard_error / self.p if self.p > 0 else math.inf

    def statement(self, event: str = "P(unstable)") -> str:
        """One sentence for a report; a zero count is stated as an upper bound, never as 0.

        Examples
        --------
        >>> probability_estimate(np.zeros(10000, dtype=bool)).statement()
        'P(unstable) is below 3.0e-04 with 95 % confidence (0 of 10000 samples)'
        """
        level = _format_confidence(self.confidence)
        counts = f"{self.k} of {self.n} samples"
        if self.k == 0:
            bound = format_probability(self.upper_one_sided)
            return f"{event} is below {bound} with {level} confidence ({counts})"
        if self.k == self.n:
            bound = format_probability(self.lower_one_sided)
            return f"{event} is above {bound} with {level} confidence ({counts})"
        return (
            f"{event} = {format_probability(self.p)} ({level} CI {format_probability(self.lower)}"
            f" to {format_probability(self.upper)}; {counts})"
        )


def _as_indicator(indicator, name: str = "indicator") -> np.ndarray:
    a = np.asarray(indicator)
    if a.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {a.shape}")
    if a.size == 0:
        raise ValueError(f"{name} must hold at least one sample, got 0")
    if a.dtype == bool:
        return a
    if a.dtype.kind in "iuf":
        bad = ~np.isin(a, (0, 1))
        if bad.any():
            first = np.flatnonzero(bad)[:5].tolist()
            raise ValueError(
                f"{name} must be boolean (0/1); got {a[first[0]]!r} at positions {first}: "
                "drop failed evaluations (NaN) before estimating a probability"
            )
        return a.astype(bool)
    raise ValueError(f"{name} must be a boolean array, got dtype {a.dtype}")


def _estimate_from_counts(k: int, n: int, confidence: float) -> ProbabilityEstimate:
    bounds = _clopper_pearson(k, n, confidence)
    p = k / n
    return ProbabilityEstimate(
        p=p,
        standard_error=math.sqrt(p * (1.0 - p) / n),
        n=int(n),
        k=int(k),
        confidence=confidence,
        **{name: float(value) for name, value in bounds.items()},
    )


def probability_estimate(indicator, confidence: float = 0.95) -> ProbabilityEstimate:
    """Probability of an event from a boolean per-sample indicator.

    Parameters
    ----------
    indicator : array_like of bool, shape (n,)
        True where the event (e.g. instability) occurred. 0/1 numbers are accepted; NaN raises.
    confidence : float
        Level of the Clopper–Pearson bounds.

    Examples
    --------
    >>> est = probability_estimate([True, False, False, False])
    >>> est.p, est.k, est.n
    (0.25, 1, 4)
    """
    confidence = _check_confidence(confidence)
    a = _as_indicator(indicator)
    return _estimate_from_counts(int(a.sum()), a.size, confidence)



def count_estimate(k: int, n: int, confidence: float = 0.95) -> ProbabilityEstimate:
    """:class:`ProbabilityEstimate` of ``k`` events in ``n`` samples."""
    return _estimate_from_counts(int(k), int(n), _check_confidence(confidence))


def estimate_row(indicator, confidence: float = 0.95, event: str = "P(unstable)") -> dict[str, Any]:
    """The estimate of a per-sample indicator as one table row: ``n, k, p, se, lower, upper,
    lower_one_sided, upper_one_sided`` and its ``statement`` for ``event``."""
    est = probability_estimate(np.asarray(indicator, dtype=bool), confidence)
    return {"n": est.n, "k": est.k, "p": est.p, "se": est.standard_error, "lower": est.lower, "upper": est.upper,
            "lower_one_sided": est.lower_one_sided, "upper_one_sided": est.upper_one_sided,
            "statement": est.statement(event)}
