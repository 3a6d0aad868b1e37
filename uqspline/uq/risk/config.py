"""The settings of an instability-risk analysis and the source of its uncertain inputs.

:class:`RiskConfig` is the resolved ``[risk]`` table of a risk study (format and defaults:
``docs/risk_report.md``), :class:`MapSpec` one of its maps, :class:`InputSource` says whether the
uncertain inputs are the prior or the draws of a calibration posterior. Speeds in r/min;
probabilities as fractions; operating settings in SI units.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from uqspline.uq.inputs import InputSpace

__all__ = ["InputSource", "MapSpec", "RiskConfig"]


@dataclass(frozen=True)
class MapSpec:
    """One ``[risk.maps.NAME]`` table: P(unstable) over speed × one setting.

    Attributes
    ----------
    name : str
        Table name (labels the block and the report section).
    parameter : str
        The setting varied (a forward parameter or a lubrication input), SI units.
    levels : tuple of float
        Its levels, increasing.
    n : int
        Input samples per level (the first ``n`` of the study's design).
    fixed : mapping
        The other settings (default: their reference values, from ``[overrides]`` or the rig).
    action : {"none", "smallest", "largest"}
        Search for the smallest (a setting that lowers the risk as it grows, e.g. the SFD supply
        pressure or, through locking, the torque) or largest setting whose one-sided upper bound
        on P(unstable up to MCOS) is below the target.
    confirm_n : int
        Samples at a level whose first ``n`` show no instability (0: no second stage).
    """

    name: str
    parameter: str
    levels: tuple[float, ...]
    n: int
    fixed: Mapping[str, float]
    action: str = "none"
    confirm_n: int = 0


@dataclass(frozen=True)
class RiskConfig:
    """The ``[risk]`` table, resolved against its study (see docs/risk_report.md).

    Speeds in r/min; probabilities as fractions; settings in SI units. ``reference`` holds the
    reference value of every operating setting the analysis varies, ``envelope`` their ranges.
    """

    max_continuous_speed_rpm: float
    min_operating_speed_rpm: float
    target: float
    confidence: float
    speeds_rpm: tuple[float, ...]
    map_speeds_rpm: tuple[float, ...]
    reference: Mapping[str, float]
    envelope: Mapping[str, tuple[float, float]]
    envelope_n: int
    maps: tuple[MapSpec, ...]
    critical_space: InputSpace | None
    critical_n: int
    critical_modes_up_to_rpm: float
    log_decrement_minimum: float
    margin_percentile: float
    quantile_levels: tuple[float, ...]
    surrogate: bool
    surrogate_degree: int
    surrogate_n_per_cell: int
    sobol_n_base: int
    surrogate_max_training_runs: int
    surrogate_cv: int
    input_source: str
    posterior_file: str | None
    posterior_variables: Mapping[str, str]
    sensitivity_dir: str | None


@dataclass(frozen=True, eq=False)
class InputSource:
    """Where the uncertain inputs come from.

    ``kind`` is ``prior`` or ``posterior``; ``draws`` holds the posterior draws of the inputs it
    replaces (one row per draw, chain-major) and ``summary`` its ArviZ diagnostics; ``note`` is
    the sentence for the page.
    """

    kind: str
    note: str
    file: Path | None = None
    file_sha256: str | None = None
    draws: pd.DataFrame | None = None
    summary: pd.DataFrame | None = None
    divergences: int | None = None
    n_chains: int | None = None
