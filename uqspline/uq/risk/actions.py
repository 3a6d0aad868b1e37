"""Design settings that meet a risk target: the smallest (or largest) tested setting whose
one-sided upper bound on P(event) is below the target, and the band of tested settings that
all meet it."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd

from uqspline.uq.risk.estimates import (ProbabilityEstimate, _as_indicator, _check_confidence, _clopper_pearson,
                                        _estimate_from_counts, _format_confidence, format_probability)

__all__ = ["SettingSearch", "minimum_setting_for_target", "qualifying_band", "samples_needed_for_zero_failures"]


def samples_needed_for_zero_failures(target: float, confidence: float = 0.95) -> int:
    """Smallest n whose one-sided upper bound with zero events is below ``target``.

    With k = 0 the Clopper–Pearson bound is 1 - (1 - confidence)^(1/n), below the target iff
    n > ln(1 - confidence) / ln(1 - target), about 3 / target at 95 % (the "rule of three").

    Examples
    --------
    >>> samples_needed_for_zero_failures(1e-3)
    2995
    """
    confidence = _check_confidence(confidence)
    if not 0.0 < target < 1.0:
        raise ValueError(f"target must be in (0, 1), got {target}")
    return math.floor(math.log(1.0 - confidence) / math.log1p(-target)) + 1


@dataclass(frozen=True, eq=False)
class SettingSearch:
    """Outcome of :func:`minimum_setting_for_target`.

    Attributes
    ----------
    setting : float or None
        The chosen setting, or None when none qualifies (see ``explanation``).
    estimate : ProbabilityEstimate or None
        P(event) at the chosen setting.
    explanation : str
        The statement of confidence, or why no setting qualifies.
    table : pandas.DataFrame
        Per setting: ``setting, n, k, p, upper_one_sided, resolvable, qualifies``.
    target, confidence : float
    samples_needed : int
        Samples per setting needed to show the target with zero events.
    """

    setting: float | None
    estimate: ProbabilityEstimate | None
    explanation: str
    table: pd.DataFrame
    target: float
    confidence: float
    samples_needed: int


def _setting_table(df: pd.DataFrame, setting_column: str, indicator_column: str, target: float,
                   confidence: float, direction: str, needed: int) -> pd.DataFrame:
    """Per setting, in search order: ``setting, n, k, p, upper_one_sided, resolvable, qualifies``."""
    indicator = _as_indicator(df[indicator_column].to_numpy(), indicator_column)
    frame = pd.DataFrame({"setting": df[setting_column].to_numpy(), "event": indicator})
    table = frame.groupby("setting", sort=True)["event"].agg(n="size", k="sum").reset_index()
    if direction == "largest":
        table = table.iloc[::-1].reset_index(drop=True)
    n = table["n"].to_numpy()
    k = table["k"].to_numpy()
    table["p"] = k / n
    table["upper_one_sided"] = _clopper_pearson(k, n, confidence)["upper_one_sided"]
    table["resolvable"] = n >= needed
    table["qualifies"] = table["upper_one_sided"] < target
    return table


def minimum_setting_for_target(
    df: pd.DataFrame,
    setting_column: str,
    indicator_column: str,
    target: float = 1e-3,
    confidence: float = 0.95,
    direction: Literal["smallest", "largest"] = "smallest",
) -> SettingSearch:
    """The smallest (or largest) setting whose upper confidence bound on P(event) is below target.

    A setting qualifies when the one-sided Clopper–Pearson upper bound at ``confidence`` on
    P(event | setting) is strictly below ``target``. Use ``"smallest"`` for a setting that
    lowers the risk as it grows (SFD supply pressure), ``"largest"`` for one that raises it
    (torque).

    Returns
    -------
    SettingSearch
        ``setting`` is None, with the reason in ``explanation``, when no setting qualifies,
        including when the samples cannot resolve the target at all (fewer than
        :func:`samples_needed_for_zero_failures` per setting).
    """
    confidence = _check_confidence(confidence)
    if direction not in ("smallest", "largest"):
        raise ValueError(f"direction must be 'smallest' or 'largest', got {direction!r}")
    needed = samples_needed_for_zero_failures(target, confidence)
    for column in (setting_column, indicator_column):
        if column not in df.columns:
            raise ValueError(f"column {column!r} not in df (columns: {list(df.columns)})")
    if not pd.api.types.is_numeric_dtype(df[setting_column]) or df[setting_column].isna().any():
        raise ValueError(f"{setting_column} must be numeric without missing values")
    table = _setting_table(df, setting_column, indicator_column, target, confidence, direction, needed)
    n = table["n"].to_numpy()
    k = table["k"].to_numpy()
    level = _format_confidence(confidence)

    def result(setting, estimate, explanation) -> SettingSearch:
        return SettingSearch(setting, estimate, explanation, table, target, confidence, needed)

    if not table["qualifies"].any():
        if not table["resolvable"].any():
            return result(
                None,
                None,
                f"The samples cannot resolve P < {target:g} at {level} confidence: even with zero "
                f"unstable samples the upper bound needs n >= {needed} per setting (about "
                f"{-math.log(1 - confidence):.1f}/target), but the largest group has {n.max()}.",
            )
        best = int(table["upper_one_sided"].idxmin())
        return result(
            None,
            None,
            f"No {setting_column} meets P < {target:g} at {level} confidence; the lowest upper "
            f"bound is {format_probability(table['upper_one_sided'][best])} at "
            f"{setting_column} = {table['setting'][best]:g}.",
        )
    chosen = int(np.flatnonzero(table["qualifies"].to_numpy())[0])
    estimate = _estimate_from_counts(int(k[chosen]), int(n[chosen]), confidence)
    setting = table["setting"][chosen].item()
    explanation = (
        f"{setting_column} = {setting:g} is the {direction} setting that meets the target: "
        f"{estimate.statement()}; one-sided upper bound {estimate.upper_one_sided:.3g} "
        f"< {target:g}."
    )
    failing_beyond = table["setting"][chosen + 1 :][~table["qualifies"][chosen + 1 :]]
    if len(failing_beyond):
        explanation += (
            f" Warning: {setting_column} = {', '.join(f'{s:g}' for s in failing_beyond)} beyond it "
            "does not meet the target: the risk is not monotone in this setting (or those groups "
            "are too small); review before relying on it."
        )
    return result(setting, estimate, explanation)


def qualifying_band(settings, qualifies, direction: Literal["smallest", "largest"]) -> tuple[float, float] | None:
    """The band of tested settings, sorted increasingly, that all qualify and reach the end the
    direction moves to: from the smallest qualifying setting up to the largest tested one
    (``"smallest"``), or from the smallest tested one up to the largest qualifying setting
    (``"largest"``); None when the end setting itself does not qualify."""
    settings = np.asarray(settings, dtype=float)
    qual = np.asarray(qualifies, dtype=bool)
    if direction == "smallest" and qual[-1]:
        i = len(qual) - 1
        while i > 0 and qual[i - 1]:
            i -= 1
        return float(settings[i]), float(settings[-1])
    if direction == "largest" and qual[0]:
        i = 0
        while i < len(qual) - 1 and qual[i + 1]:
            i += 1
        return float(settings[0]), float(settings[i])
    return None
