"""Model-agnostic risk statistics: probabilities of instability with honest confidence bounds.

Everything here works on arrays of per-sample outcomes (one entry per forward-model evaluation)
and knows nothing of rotors. Failed evaluations must be removed before they reach this package:
a NaN outcome raises instead of being counted as stable or unstable.

* :mod:`.estimates` — p = k/n with its binomial standard error and Clopper–Pearson bounds;
* :mod:`.thresholds` — P(unstable) against speed, P(threshold ≤ Ω), with censoring, and the
  distribution of the threshold speed against the maximum continuous operating speed;
* :mod:`.maps` — P(event) per cell of a grid of two factors;
* :mod:`.api` — the API 617 / API 684 separation-margin and log-decrement rules per sample;
* :mod:`.actions` — the setting that keeps P(event) below a target, with its band;
* :mod:`.config` — the settings of a risk analysis and the source of its uncertain inputs.

Conventions
-----------
* Probabilities are Monte Carlo estimates ``p = k / n`` with the binomial standard error
  ``sqrt(p (1 - p) / n)`` and exact Clopper–Pearson bounds (beta quantiles). ``lower``/``upper``
  are the two-sided interval at ``confidence``; ``upper_one_sided``/``lower_one_sided`` are the
  one-sided bounds at the same level, which is what "below X with 95 % confidence" means.
* Speeds are in r/min (the unit of the paper's tables and of every design review); a field in
  r/min says so in its name (``threshold_rpm``). Margins are fractions (0.16 = 16 %).
* A *censored* threshold sample found no threshold of instability in the analysed speed range:
  it is known to be stable up to and including its censoring value and unknown beyond it.

See docs/risk.md for the statistical decisions and the API 617 / API 684 rules used.
"""
from uqspline.uq.risk.actions import (SettingSearch, minimum_setting_for_target, qualifying_band,
                                      samples_needed_for_zero_failures)
from uqspline.uq.risk.api import (API_LOG_DECREMENT_RULE, API_SEPARATION_MARGIN_RULE, ComplianceCheck,
                                  amplification_factor_half_power, api_required_separation_margin, log_decrement,
                                  log_decrement_check, separation_margin_check)
from uqspline.uq.risk.estimates import ProbabilityEstimate, count_estimate, estimate_row, probability_estimate
from uqspline.uq.risk.maps import ProbabilityMap, probability_map, speed_setting_indicator
from uqspline.uq.risk.thresholds import ThresholdDistribution, p_unstable_vs_speed, threshold_distribution

__all__ = [
    "ProbabilityEstimate",
    "probability_estimate",
    "count_estimate",
    "estimate_row",
    "p_unstable_vs_speed",
    "ProbabilityMap",
    "probability_map",
    "speed_setting_indicator",
    "ThresholdDistribution",
    "threshold_distribution",
    "API_LOG_DECREMENT_RULE",
    "API_SEPARATION_MARGIN_RULE",
    "api_required_separation_margin",
    "amplification_factor_half_power",
    "log_decrement",
    "ComplianceCheck",
    "separation_margin_check",
    "log_decrement_check",
    "SettingSearch",
    "samples_needed_for_zero_failures",
    "minimum_setting_for_target",
    "qualifying_band",
]
