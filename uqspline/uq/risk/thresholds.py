"""Threshold speeds of instability with censoring: P(unstable) against speed and the
distribution of the threshold against the maximum continuous operating speed (MCOS).

The rotor at a sample is unstable at every running speed at or above its threshold speed (the
lowest speed at which an eigenvalue of the state matrix D, Eq. 58, has a positive real part), so
P(unstable at Ω) = P(threshold ≤ Ω). A *censored* sample found no threshold in the analysed speed
range: it is stable up to and including its censoring value (the range's top) and unknown beyond.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd
from scipy import stats

from uqspline.uq.risk.estimates import (ProbabilityEstimate, _as_indicator, _check_confidence, _clopper_pearson,
                                        _format_confidence, probability_estimate)

__all__ = ["ThresholdDistribution", "p_unstable_vs_speed", "threshold_distribution"]


def _threshold_samples(threshold_rpm, censored) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(threshold_rpm, dtype=float)
    c = np.asarray(censored)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"threshold_rpm must be a non-empty 1-D array, got shape {t.shape}")
    if c.shape != t.shape:
        raise ValueError(f"censored must have the shape of threshold_rpm {t.shape}, got {c.shape}")
    c = _as_indicator(c, "censored")
    if np.isnan(t).any():
        first = np.flatnonzero(np.isnan(t))[:5].tolist()
        raise ValueError(
            f"threshold_rpm is NaN at positions {first}: drop failed evaluations first; a sample "
            "stable over the analysed range is censored=True with threshold_rpm = the range's top"
        )
    if (~c & ~np.isfinite(t)).any():
        raise ValueError("threshold_rpm must be finite where censored is False")
    if (t < 0).any():
        raise ValueError(f"threshold_rpm must be >= 0, got {t.min()}")
    return t, c


def p_unstable_vs_speed(
    threshold_rpm,
    censored,
    speeds_rpm,
    confidence: float = 0.95,
    beyond_range: Literal["raise", "flag"] = "raise",
) -> pd.DataFrame:
    """Probability that the rotor is unstable at each running speed, P(threshold <= speed).

    A sample with threshold t is unstable at every speed >= t (the lowest speed at which an
    eigenvalue's real part becomes positive, paper §3, Eq. 58). A censored sample (no threshold
    found up to its censoring value c, stored in ``threshold_rpm``) counts as stable at speeds
    <= c and as *unknown* above c: it is never silently counted as stable outside the range
    that was analysed.

    Parameters
    ----------
    threshold_rpm : array_like, shape (n,)
        Threshold speed of instability per sample (r/min); for censored samples the censoring
        value, i.e. the top of the analysed range (``inf`` asserts stability at every speed).
    censored : array_like of bool, shape (n,)
        True where no threshold was found in the analysed range.
    speeds_rpm : array_like
        Running speeds (r/min) at which to evaluate.
    confidence : float
        Level of the Clopper–Pearson bounds.
    beyond_range : {"raise", "flag"}
        At a speed above some censoring value: ``"raise"`` a ValueError; or ``"flag"`` the row
        (``resolved`` False, ``p`` and ``se`` NaN) and bracket P by treating the unknown samples
        first as stable (``lower``) and then as unstable (``upper``).

    Returns
    -------
    pandas.DataFrame
        One row per speed: ``speed_rpm, p, se, lower, upper, upper_one_sided, n, k,
        n_unresolved, resolved``. ``attrs["confidence"]`` holds the level.
    """
    confidence = _check_confidence(confidence)
    if beyond_range not in ("raise", "flag"):
        raise ValueError(f"beyond_range must be 'raise' or 'flag', got {beyond_range!r}")
    t, c = _threshold_samples(threshold_rpm, censored)
    speeds = np.asarray(speeds_rpm, dtype=float).ravel()
    if speeds.size == 0 or not np.isfinite(speeds).all():
        raise ValueError(f"speeds_rpm must be a non-empty array of finite speeds, got {speeds}")
    n = t.size
    thresholds = np.sort(t[~c])
    censoring = np.sort(t[c])
    k = np.searchsorted(thresholds, speeds, side="right")  # threshold <= speed: unstable
    unresolved = np.searchsorted(censoring, speeds, side="left")  # censoring value < speed
    if beyond_range == "raise" and unresolved.any():
        worst = int(np.argmax(unresolved))
        raise ValueError(
            f"speeds_rpm = {speeds[worst]:g} r/min lies above the analysed range of "
            f"{unresolved[worst]} censored samples (lowest censoring value "
            f"{censoring[0]:g} r/min): "
            "P(unstable) is not identified there; extend the analysed range or pass "
            "beyond_range='flag' for bounds"
        )
    resolved = unresolved == 0
    p = np.where(resolved, k / n, np.nan)
    se = np.sqrt(p * (1.0 - p) / n)
    bounds_low = _clopper_pearson(k, n, confidence)  # unknown samples counted stable
    bounds_high = _clopper_pearson(k + unresolved, n, confidence)  # ... counted unstable
    table = pd.DataFrame(
        {
            "speed_rpm": speeds,
            "p": p,
            "se": se,
            "lower": bounds_low["lower"],
            "upper": bounds_high["upper"],
            "upper_one_sided": bounds_high["upper_one_sided"],
            "n": n,
            "k": k,
            "n_unresolved": unresolved,
            "resolved": resolved,
        }
    )
    table.attrs["confidence"] = confidence
    return table



@dataclass(frozen=True, eq=False)
class ThresholdDistribution:
    """Distribution of the threshold speed of instability against the top operating speed.

    Attributes
    ----------
    max_operating_speed_rpm : float
        The maximum continuous operating speed MCOS (r/min).
    n, n_censored : int
        Samples, and samples with no threshold in the analysed range.
    identified_up_to_rpm : float
        Lowest censoring value (inf when nothing is censored): the CDF is known below it only.
    ecdf : pandas.DataFrame
        ``threshold_rpm, cdf``: the empirical CDF F(t) = #(threshold <= t) / n at each observed
        threshold below ``identified_up_to_rpm`` (censored samples count in n).
    quantiles : pandas.DataFrame
        ``q, threshold_rpm, lower_rpm, upper_rpm, identified``: quantiles (inverse ECDF) with
        distribution-free order-statistic confidence intervals (scipy.stats.quantile_test). A
        quantile at or above ``identified_up_to_rpm`` is not identified: NaN, identified False.
    margin_percentile : float
        Percentile (e.g. 5) of the separation margin reported below.
    margin_lower, margin_lower_ci : float, tuple of float
        That percentile of the separation margin (threshold - MCOS) / MCOS (a fraction) and its
        confidence interval; NaN when the percentile lies in the censored part.
    p_below_mcos : ProbabilityEstimate
        P(threshold < MCOS).
    """

    max_operating_speed_rpm: float
    n: int
    n_censored: int
    identified_up_to_rpm: float
    ecdf: pd.DataFrame
    quantiles: pd.DataFrame
    margin_percentile: float
    margin_lower: float
    margin_lower_ci: tuple[float, float]
    p_below_mcos: ProbabilityEstimate

    def statement(self) -> str:
        """Two sentences for a report: the low-percentile margin and P(threshold < MCOS)."""
        level = _format_confidence(self.p_below_mcos.confidence)
        mcos = f"{self.max_operating_speed_rpm:g} r/min"
        if np.isfinite(self.margin_lower):
            lo, hi = self.margin_lower_ci
            ci = f"{100 * lo:.1f} % to {100 * hi:.1f} %" if np.isfinite([lo, hi]).all() else "n/a"
            margin = (
                f"The {self.margin_percentile:g}th percentile of the separation margin "
                f"(threshold - MCOS)/MCOS is {100 * self.margin_lower:.1f} % ({level} CI {ci})."
            )
        else:
            floor = (self.identified_up_to_rpm - self.max_operating_speed_rpm) / (
                self.max_operating_speed_rpm
            )
            margin = (
                f"The {self.margin_percentile:g}th percentile of the separation margin is above "
                f"{100 * floor:.1f} % (the top of the analysed range); more than "
                f"{100 - self.margin_percentile:g} % of samples have no threshold in the range."
            )
        return f"{margin} {self.p_below_mcos.statement(f'P(threshold < MCOS = {mcos})')}."


def _check_distribution_arguments(t: np.ndarray, c: np.ndarray, mcos: float, quantile_levels,
                                   margin_percentile: float) -> tuple[np.ndarray, float]:
    """The quantile levels as an array and the lowest censoring value (inf when nothing is
    censored), after checking MCOS, the margin percentile and the levels."""
    if not (np.isfinite(mcos) and mcos > 0):
        raise ValueError(f"max_operating_speed_rpm must be a positive speed, got {mcos}")
    if not 0.0 < margin_percentile < 100.0:
        raise ValueError(f"margin_percentile must be in (0, 100), got {margin_percentile}")
    levels = np.asarray(quantile_levels, dtype=float)
    if ((levels <= 0) | (levels >= 1)).any():
        raise ValueError(f"quantile_levels must lie in (0, 1), got {levels}")
    identified_up_to = float(t[c].min()) if c.any() else math.inf
    if mcos > identified_up_to:
        raise ValueError(
            f"max_operating_speed_rpm = {mcos:g} r/min lies above the analysed range (lowest "
            f"censoring value {identified_up_to:g} r/min): P(threshold < MCOS) is not identified"
        )
    return levels, identified_up_to


def _ecdf(t: np.ndarray, c: np.ndarray, identified_up_to: float) -> pd.DataFrame:
    """Empirical CDF at each observed threshold below ``identified_up_to`` (censored samples
    count in n)."""
    observed = np.sort(t[~c])
    observed = observed[observed < identified_up_to]
    values, counts = np.unique(observed, return_counts=True)
    return pd.DataFrame({"threshold_rpm": values, "cdf": np.cumsum(counts) / t.size})


def _quantile_with_ci(t: np.ndarray, q: float, identified_up_to: float, confidence: float
                      ) -> tuple[float, float, float, bool]:
    """Quantile ``q`` of ``t`` with its order-statistic interval, and whether it is identified.

    Censored samples sit at or above ``identified_up_to``, so every order statistic below it is
    that of the true sample: quantiles and their order-statistic CIs are exact there.
    """
    point = float(np.quantile(t, q, method="inverted_cdf"))
    if point >= identified_up_to:
        return math.nan, math.nan, math.nan, False
    ci = stats.quantile_test(t, q=point, p=q).confidence_interval(confidence)
    lo, hi = float(ci.low), float(ci.high)
    if hi >= identified_up_to:
        hi = math.nan
    return point, lo, hi, True


def threshold_distribution(
    threshold_rpm,
    censored,
    max_operating_speed_rpm: float,
    quantile_levels=(0.01, 0.05, 0.5, 0.95, 0.99),
    margin_percentile: float = 5.0,
    confidence: float = 0.95,
) -> ThresholdDistribution:
    """Empirical distribution of the threshold speed and its separation margin from MCOS.

    Censoring here is at the top of the analysed speed range (a sample with no threshold up to
    the range's end), so below the lowest censoring value c the empirical CDF with the censored
    samples counted in n is exact and equals the Kaplan–Meier estimate; above c neither
    identifies anything without a model. Kaplan–Meier would only matter for censoring inside
    the range, which the forward model does not produce; if censoring values differ, everything
    above the lowest one is reported as not identified.

    Parameters
    ----------
    threshold_rpm, censored : array_like, shape (n,)
        As in :func:`p_unstable_vs_speed`.
    max_operating_speed_rpm : float
        Maximum continuous operating speed MCOS (r/min); must lie within the analysed range.
    quantile_levels : sequence of float
        Probability levels of the reported quantiles.
    margin_percentile : float
        Percentile (0-100) of the separation margin to report, e.g. 5 for "95 % of designs have
        at least this margin".
    confidence : float
        Level of the confidence intervals.
    """
    confidence = _check_confidence(confidence)
    t, c = _threshold_samples(threshold_rpm, censored)
    mcos = float(max_operating_speed_rpm)
    levels, identified_up_to = _check_distribution_arguments(t, c, mcos, quantile_levels, margin_percentile)
    rows = [(q, *_quantile_with_ci(t, q, identified_up_to, confidence)) for q in levels]
    quantiles = pd.DataFrame(
        rows, columns=["q", "threshold_rpm", "lower_rpm", "upper_rpm", "identified"]
    )
    t_q, t_lo, t_hi, _ = _quantile_with_ci(t, margin_percentile / 100.0, identified_up_to, confidence)

    def margin(speed: float) -> float:
        return (speed - mcos) / mcos

    return ThresholdDistribution(
        max_operating_speed_rpm=mcos,
        n=t.size,
        n_censored=int(c.sum()),
        identified_up_to_rpm=identified_up_to,
        ecdf=_ecdf(t, c, identified_up_to),
        quantiles=quantiles,
        margin_percentile=float(margin_percentile),
        margin_lower=margin(t_q),
        margin_lower_ci=(margin(t_lo), margin(t_hi)),
        p_below_mcos=probability_estimate(~c & (t < mcos), confidence),
    )
