"""API 617 / API 684 design-review rules applied to each sample: the separation margin of the
critical speeds from the operating range and the log-decrement acceptance level, as
distributions with the probability that the rule is violated."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd

from uqspline.uq.risk.estimates import (ProbabilityEstimate, _check_confidence, _estimate_from_counts,
                                        probability_estimate)

__all__ = [
    "API_LOG_DECREMENT_RULE", "API_SEPARATION_MARGIN_RULE", "ComplianceCheck", "amplification_factor_half_power",
    "api_required_separation_margin", "log_decrement", "log_decrement_check", "separation_margin_check",
]

API_SEPARATION_MARGIN_RULE = (
    "API 684 (2nd ed.) / API 617 (7th ed. 2.6.2.10, 8th ed. 6.8.2.5) separation margin: "
    "no margin required when AF < 2.5; otherwise SM >= min(16 %, 17 % (1 - 1/(AF - 1.5))) of the "
    "minimum operating speed for a critical speed below it, and SM >= min(26 %, 10 % + "
    "17 % (1 - 1/(AF - 1.5))) of the maximum continuous speed for a critical speed above it; "
    "a critical speed with AF >= 2.5 inside the operating range fails"
)
API_LOG_DECREMENT_RULE = (
    "API 617 / API 684 stability acceptance: log decrement of the least stable mode >= {minimum:g} "
    "(level I: at the anticipated cross-coupling; level II: final, all destabilising sources)"
)


def api_required_separation_margin(
    amplification_factor, position: Literal["below", "above"]
) -> np.ndarray:
    """Required separation margin (fraction) for a critical speed with amplification factor AF.

    API 684 / API 617: AF < 2.5 (critically damped) needs no margin; otherwise
    ``below``: SM = min(0.16, 0.17 (1 - 1/(AF - 1.5))), as a fraction of the minimum operating
    speed; ``above``: SM = min(0.26, 0.10 + 0.17 (1 - 1/(AF - 1.5))), as a fraction of the
    maximum continuous speed.

    Examples
    --------
    >>> api_required_separation_margin([2.0, 3.5], "below").round(4).tolist()
    [0.0, 0.085]
    """
    af = np.asarray(amplification_factor, dtype=float)
    if np.isnan(af).any() or (af < 0).any():
        raise ValueError(f"amplification_factor must be >= 0 and not NaN, got {af}")
    if position not in ("below", "above"):
        raise ValueError(f"position must be 'below' or 'above', got {position!r}")
    with np.errstate(divide="ignore", invalid="ignore"):
        shape = 0.17 * (1.0 - 1.0 / (af - 1.5))
    required = np.minimum(0.16, shape) if position == "below" else np.minimum(0.26, 0.10 + shape)
    return np.where(af < 2.5, 0.0, required)


def amplification_factor_half_power(critical_speed_rpm, n1_rpm, n2_rpm) -> np.ndarray:
    """Amplification factor AF = Nc / (N2 - N1) by the half-power-point method (API 684).

    N1 < Nc < N2 are the speeds where the unbalance response falls to 0.707 of its peak.
    """
    nc, n1, n2 = (np.asarray(a, dtype=float) for a in (critical_speed_rpm, n1_rpm, n2_rpm))
    if not np.all((n1 < nc) & (nc < n2)):
        raise ValueError("half-power speeds must bracket the critical speed: n1_rpm < Nc < n2_rpm")
    return nc / (n2 - n1)


def log_decrement(eigenvalues) -> np.ndarray:
    """Logarithmic decrement of the least stable mode per sample, delta = -2 pi Re(l) / |Im(l)|.

    Parameters
    ----------
    eigenvalues : array_like of complex, shape (n_samples, n_modes) or (n_modes,)
        Eigenvalues of the state matrix D (Eq. 58), in rad/s.

    Returns
    -------
    numpy.ndarray, shape (n_samples,) (or a scalar array for 1-D input)
        Minimum over the modes. A non-oscillating mode (Im = 0) has delta = +inf when it decays
        and -inf when it grows, so it counts as stable resp. unstable.
    """
    lam = np.asarray(eigenvalues, dtype=complex)
    if np.isnan(lam).any():
        raise ValueError("eigenvalues contain NaN: drop failed evaluations first")
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = -2.0 * np.pi * lam.real / np.abs(lam.imag)
    # Re = 0 and Im = 0 gives 0/0: a neutral rigid-body mode, neither decaying nor growing.
    delta = np.where(np.isnan(delta), 0.0, delta)
    return delta.min(axis=-1)


@dataclass(frozen=True, eq=False)
class ComplianceCheck:
    """Result of a design rule applied to each sample.

    Attributes
    ----------
    rule : str
        The rule and its source, for the report.
    passes : numpy.ndarray of bool, shape (n,)
        Per sample.
    estimate : ProbabilityEstimate
        Pass fraction with its bounds.
    details : pandas.DataFrame
        Per-sample quantities the rule compared.
    """

    rule: str
    passes: np.ndarray
    estimate: ProbabilityEstimate
    details: pd.DataFrame

    @property
    def failure(self) -> ProbabilityEstimate:
        """P(the rule is violated), with its bounds (the number a design review acts on)."""
        return _estimate_from_counts(
            self.estimate.n - self.estimate.k, self.estimate.n, self.estimate.confidence
        )

    def statement(self) -> str:
        return self.failure.statement("P(rule violated)")


def separation_margin_check(
    critical_speed_rpm,
    amplification_factor,
    min_operating_speed_rpm: float,
    max_continuous_speed_rpm: float,
    confidence: float = 0.95,
) -> ComplianceCheck:
    """API 684 / API 617 separation-margin rule applied to each sample.

    Parameters
    ----------
    critical_speed_rpm, amplification_factor : array_like, shape (n,) or (n, n_modes)
        Critical speeds (r/min) and their amplification factors; a sample passes when all its
        critical speeds do. ``inf`` marks a critical speed far above any speed of interest.
    min_operating_speed_rpm, max_continuous_speed_rpm : float
        The operating speed range (r/min). Where the purchaser's specification refers the upper
        margin to the trip speed instead of MCS, pass the trip speed.
    confidence : float
        Level of the bounds on the pass fraction.

    Notes
    -----
    Actual margins: (N_min - Nc) / N_min below the range, (Nc - N_mcs) / N_mcs above it
    (API 617, 7th ed. 2.6.2.10); inside the range the margin is negative, and the rule fails
    unless AF < 2.5.
    """
    confidence = _check_confidence(confidence)
    nc = np.asarray(critical_speed_rpm, dtype=float)
    af = np.asarray(amplification_factor, dtype=float)
    if nc.shape != af.shape or nc.ndim not in (1, 2) or nc.size == 0:
        raise ValueError(
            "critical_speed_rpm and amplification_factor must share a non-empty shape (n,) or "
            f"(n, n_modes), got {nc.shape} and {af.shape}"
        )
    if np.isnan(nc).any() or (nc <= 0).any():
        raise ValueError("critical_speed_rpm must be > 0 and not NaN (drop failed evaluations)")
    n_min, n_max = float(min_operating_speed_rpm), float(max_continuous_speed_rpm)
    if not 0 < n_min <= n_max:
        raise ValueError(
            "need 0 < min_operating_speed_rpm <= max_continuous_speed_rpm, got "
            f"{n_min} and {n_max}"
        )
    below = nc < n_min
    above = nc > n_max
    inside = ~below & ~above
    # Inside the range the (negative) margin is the distance to the nearer end.
    inside_margin = -np.minimum((nc - n_min) / n_min, (n_max - nc) / n_max)
    with np.errstate(invalid="ignore"):
        actual = np.where(
            below, (n_min - nc) / n_min, np.where(above, (nc - n_max) / n_max, inside_margin)
        )
    required = np.where(
        below,
        api_required_separation_margin(af, "below"),
        np.where(above, api_required_separation_margin(af, "above"), np.nan),
    )
    with np.errstate(invalid="ignore"):
        mode_passes = (af < 2.5) | (~inside & (actual >= required))
    passes = mode_passes if mode_passes.ndim == 1 else mode_passes.all(axis=1)
    details = pd.DataFrame(
        {
            "critical_speed_rpm": nc.ravel(),
            "amplification_factor": af.ravel(),
            "actual_margin": actual.ravel(),
            "required_margin": required.ravel(),
            "passes": mode_passes.ravel(),
        }
    )
    if nc.ndim == 2:
        details.insert(0, "mode", np.tile(np.arange(nc.shape[1]), nc.shape[0]))
        details.insert(0, "sample", np.repeat(np.arange(nc.shape[0]), nc.shape[1]))
    return ComplianceCheck(
        rule=API_SEPARATION_MARGIN_RULE,
        passes=passes,
        estimate=probability_estimate(passes, confidence),
        details=details,
    )


def log_decrement_check(
    log_decrement_values, minimum: float = 0.1, confidence: float = 0.95
) -> ComplianceCheck:
    """API 617 / API 684 stability rule: log decrement of the least stable mode >= ``minimum``.

    Parameters
    ----------
    log_decrement_values : array_like, shape (n,)
        Log decrement of the least stable mode per sample (see :func:`log_decrement`).
    minimum : float
        Acceptance level; 0.1 in API 617 (level I at the anticipated cross-coupling, level II
        final value).
    confidence : float
        Level of the bounds on the pass fraction.
    """
    delta = np.asarray(log_decrement_values, dtype=float)
    if delta.ndim != 1 or delta.size == 0 or np.isnan(delta).any():
        raise ValueError("log_decrement_values must be a non-empty 1-D array without NaN")
    passes = delta >= minimum
    return ComplianceCheck(
        rule=API_LOG_DECREMENT_RULE.format(minimum=minimum),
        passes=passes,
        estimate=probability_estimate(passes, confidence),
        details=pd.DataFrame({"log_decrement": delta, "passes": passes}),
    )

