"""What the risk report shows: the results of a risk analysis, computed before the page is built.

The risk study kind fills these from its runs; :mod:`uqspline.report.sections.risk` turns them
into the page, through a :class:`RiskPage` (the page being built with the results it shows).
Settings are in SI units unless a column says otherwise; table columns named ``setting`` are in
the unit the setting is shown in (:func:`~.risk_figures.setting_display`).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from uqspline.report.page import Report, readable_number
from uqspline.report.sections.risk_figures import format_setting
from uqspline.rig import Rig
from uqspline.uq.inputs import InputSpace
from uqspline.uq.risk import ComplianceCheck, ProbabilityMap, ThresholdDistribution
from uqspline.uq.risk.config import InputSource, MapSpec, RiskConfig

__all__ = ["ActionResult", "CriticalResult", "LONG_TEXT", "MapResult", "RiskPage", "RiskResults", "SensitivityResult",
           "long_text"]

#: Columns of sentences: the CSV files keep them, the page's tables leave them out (the action's
#: band is also stated in the paragraph above its table).
LONG_TEXT = ("statement", "band")


def long_text(frame: pd.DataFrame) -> tuple[str, ...]:
    """The columns of ``frame`` that hold sentences (for ``Report.add_table(csv_only=...)``)."""
    return tuple(c for c in LONG_TEXT if c in frame.columns)


def _zero_as(text: str):
    return lambda v: text if v == 0 else readable_number(v)


# A binomial estimate of 0 means no event in n samples, whose standard error is 0 too: the row's
# one-sided upper bound is the number to read (the CSV keeps the 0).
_ZERO_TEXT = {"p": _zero_as("0 (k = 0)"), "se": _zero_as("n/a"), "mc_p": _zero_as("0 (k = 0)"),
              "mc_se": _zero_as("n/a")}


@dataclass(frozen=True, eq=False)
class MapResult:
    """One map: ``pmap`` over running speed × setting (setting in its shown unit) and ``table``,
    per level: ``setting, level_SI``, the estimate row of P(unstable up to MCOS) (``n, k, p, se,
    lower, upper, upper_one_sided, statement``), ``stage2``, ``p_locked`` and, with a surrogate,
    ``surrogate_p, surrogate_lower, surrogate_upper, surrogate_n``."""

    spec: MapSpec
    pmap: ProbabilityMap
    table: pd.DataFrame


@dataclass(frozen=True, eq=False)
class CriticalResult:
    """The separation-margin check over the structural samples: the ``check`` (every critical
    speed of a sample), ``first`` (its details for the first critical speed), the SFD damping
    ``damping_grid`` at which the amplification factor was computed and ``af_grid`` there, and
    ``quantiles`` (5/50/95 % of the first critical speed, its margin, AF and the required margin)."""

    n: int
    check: ComplianceCheck
    first: pd.DataFrame
    damping_grid: np.ndarray
    af_grid: np.ndarray
    quantiles: pd.DataFrame
    violation: Mapping[str, Any]


@dataclass(frozen=True, eq=False)
class SensitivityResult:
    """The Sobol' indices of a sensitivity study's output folder: its file as shown (``file``),
    ``name``, ``sha256``, the study's ``inputs`` (text) and per output its rows ranked by ``ST``."""

    file: str
    name: str
    sha256: str
    inputs: str
    by_output: tuple[tuple[str, pd.DataFrame], ...]


@dataclass(frozen=True, eq=False)
class ActionResult:
    """The action search of one map: the chosen level (SI, None if none), the band of tested
    levels that all meet the target (SI), and the sentences the page states."""

    spec: MapSpec
    setting: float | None
    band: tuple[float, float] | None
    band_text: str
    explanation: str
    envelope_check: str


@dataclass(frozen=True, eq=False)
class RiskResults:
    """Everything the risk page shows.

    ``reference`` holds the successful runs of the reference block; ``curve`` (and
    ``envelope_curve``) P(unstable) against speed; ``estimate`` (and ``envelope_estimate``) the
    estimate row of P(unstable up to MCOS); ``quantiles`` the threshold quantiles with their
    ``margin_to_mcos``; ``log_decrement`` the log-decrement rule per block; ``sobol`` the
    surrogate's Sobol' indices of P(unstable up to MCOS); ``validation`` the surrogate against
    Monte Carlo per map cell; ``campbell`` the eigen-analysis against speed of some reference
    samples and ``envelope_map`` P(unstable up to MCOS) per torque × oil-flow cell of the envelope.
    """

    name: str
    rig: Rig
    rig_file: str  # as the page shows it
    speed_range_rpm: tuple[float, float]
    overrides: Mapping[str, Any]
    #: The resolved [risk] table, the uncertain inputs and where they come from.
    config: RiskConfig
    space: InputSpace
    source: InputSource
    n_runs: int
    failed: pd.DataFrame
    reference: pd.DataFrame
    curve: pd.DataFrame
    estimate: Mapping[str, Any]
    threshold: ThresholdDistribution
    quantiles: pd.DataFrame
    log_decrement: pd.DataFrame
    higher_critical_speeds_rpm: list[float]
    sensitivity_dir: str
    n_envelope: int = 0
    envelope_curve: pd.DataFrame | None = None
    envelope_estimate: Mapping[str, Any] | None = None
    surrogate_note: str = ""
    maps: tuple[MapResult, ...] = ()
    locked: tuple[MapSpec, pd.DataFrame] | None = None
    critical: CriticalResult | None = None
    sensitivity: SensitivityResult | None = None
    sobol: pd.DataFrame | None = None
    actions: tuple[ActionResult, ...] = ()
    validation: pd.DataFrame | None = None
    campbell: pd.DataFrame | None = None
    envelope_map: pd.DataFrame | None = None


@dataclass
class RiskPage:
    """The page being built, the results it shows and the key results collected on the way."""

    report: Report
    results: RiskResults
    key_results: dict[str, Any] = field(default_factory=dict)

    @property
    def level_txt(self) -> str:
        """The confidence level as the page writes it (``95 %``)."""
        return f"{100 * self.results.config.confidence:g} %"

    @property
    def mcos(self) -> float:
        return self.results.config.max_continuous_speed_rpm

    def add_table(self, frame: pd.DataFrame, caption: str, float_format: Mapping[str, Any] | None = None) -> None:
        """A table of the page: its sentence columns (:data:`LONG_TEXT`) in the CSV only, and a
        zero standard error or estimate (no or every sample unstable) never shown as a bare 0."""
        formats = {c: f for c, f in _ZERO_TEXT.items() if c in frame.columns}
        self.report.add_table(frame, caption, float_format={**formats, **(float_format or {})},
                              csv_only=long_text(frame))

    def fixed_text(self, fixed: Mapping[str, float]) -> str:
        """The other settings of a map as the page writes them."""
        return ", ".join(format_setting(k, v) for k, v in fixed.items())
