"""Probabilistic instability-risk reports: the ``kind = "risk"`` study (issue 6).

Given a rig and what is known about its uncertain inputs (the study's ``[inputs.*]`` prior, or
the posterior draws of a calibration), :func:`run_risk_study` estimates how likely the
spline-friction instability is across an operating envelope, what drives it and which setting
keeps it below a target, and writes one self-contained report (``index.html``, ``summary.md``,
the tables as CSV, ``runs.parquet`` with every evaluation) through :mod:`uqspline.report.page`.
Format of the ``[risk]`` table and the decisions behind the numbers: ``docs/risk_report.md``.

What is computed, and from which runs
-------------------------------------
The rotor at input sample x is unstable at running speed Ω when Ω is at or above its threshold
speed of instability (the lowest speed at which an eigenvalue of D, Eq. 58, has a positive real
part), so P(unstable at Ω) = P(threshold ≤ Ω): **one** forward run per input sample covers the
whole speed range, and a map over speed × setting costs (setting levels × samples) runs. A sample
with no threshold in the analysed range is censored at the range's top and counted stable up to
it (:mod:`uqspline.uq.risk`). The runs come in blocks, all through one
:class:`~uqspline.studies.store.EvaluationStore` (a rerun reuses every stored row):

* ``reference``: ``design.n`` samples of the inputs at the reference operating point (the
  study's ``[overrides]``, else the rig's values, of the settings ``[risk]`` varies) → P(unstable) against speed, the threshold distribution against the
  maximum continuous operating speed (MCOS = ``settings.operating_speed_rpm``), the log-decrement
  checks at MCOS;
* ``map``: for each ``[risk.maps.NAME]``, every level of one setting × the first ``n`` of the
  same samples (common random numbers: with a Sobol' design they are a prefix of the reference
  samples, so the reference level is not run twice) → maps over speed × setting, P(locked) from
  γ over torque, and the action searches. A level whose first ``n`` samples show no instability
  up to MCOS gets ``confirm_n`` samples (the sequence continued), enough to state "below the
  target with the confidence" (:func:`uqspline.uq.risk.samples_needed_for_zero_failures`);
* ``envelope``: samples with the operating settings drawn uniformly over ``risk.envelope`` →
  P(unstable) at a random operating condition, the training set of the surrogate and the check of
  an action over the rest of the envelope;
* ``critical``: samples of structural inputs (``[risk.critical_speeds.inputs]``, e.g. the
  support stiffness the reference rig was tuned with) → the first critical speed and the API
  separation margin as distributions.

Small probabilities: every Monte Carlo number carries its binomial standard error and exact
Clopper–Pearson bounds; no event in n samples is stated as "below <one-sided bound>". Beside the
Monte Carlo numbers, a :class:`uqspline.uq.surrogate.ProbabilityClassifier` trained on all runs
gives P(unstable up to MCOS) per map cell from ``risk.surrogate.n_per_cell`` (10⁵) input samples;
its interval is sampling error only, and its own error is shown by its disagreement with the
Monte Carlo cells. The same classifier gives the Sobol' total indices of the risk when there is
no sensitivity report (``reports/sensitivity``).

Entry point until the registry wires ``kind = "risk"``::

    python -m uqspline.studies.kinds.risk studies/dai2023_risk.toml [--executor serial|processes|dask]
                                                           [--workers N] [--quiet]
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import hashlib
import math
import os
import platform
import sys
import time
import types
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from uqspline import __version__
from uqspline.util.atomic import atomic_write_dataframe
from uqspline.uq.designs import space_design, unit_hypercube
from uqspline.forward import ParameterMap, forward
from uqspline.uq.inputs import DEFAULT_PHYSICAL_BOUNDS, InputSpace, UncertainParameter, check_physical_bounds
from uqspline.physics.lubrication import LUBRICATION_BOUNDS, LUBRICATION_INPUTS, OIL_FLOW, friction_from_inputs
from uqspline.rig import Rig, RigError, load_rig
from uqspline.studies.store import FAILED, EvaluationStore, canonical_json, context_hash, evaluation_keys

__all__ = [
    "MapSpec",
    "RiskConfig",
    "RiskStudyInputs",
    "parse_risk_config",
    "plan_risk_design",
    "risk_kind",
    "run_risk_study",
    "validate_risk_study",
    "main",
]

#: Label columns of the risk design (not model parameters).
LABELS = ("block", "map", "level", "stage", "sample")
#: The column that indexes posterior draws (a design column, not a model parameter).
DRAW = "posterior_draw"
RUNS_FILE = "runs.parquet"
CURVE_FILE = "p_unstable_vs_speed.csv"
STORE_FILE = "store.sqlite"
ACTIONS = ("none", "smallest", "largest")
INPUT_SOURCES = ("auto", "prior", "posterior")

# How a setting is shown on a page: label, factor from SI, unit. Others use plotting.axis_label.
_DISPLAY = {
    "torque_Nm": ("torque T", 1.0, "N·m"),
    "sfd_supply_pressure_Pa": ("SFD supply pressure (gauge)", 1e-6, "MPa"),
    OIL_FLOW: ("spline oil flow", 1.0, "L/min"),
    "mu": ("friction coefficient μ", 1.0, ""),
    "sfd_damping_N_s_per_m": ("SFD damping", 1.0, "N·s/m"),
}


def _display(name: str) -> tuple[str, float, str]:
    if name in _DISPLAY:
        return _DISPLAY[name]
    from uqspline.report.figures import axis_label

    return axis_label(name), 1.0, ""


def _axis(name: str) -> str:
    label, _, unit = _display(name)
    return f"{label} ({unit})" if unit else label


def _column(name: str) -> str:
    """The column name of a setting in the unit it is shown in (SFD pressure in MPa)."""
    return "sfd_supply_pressure_MPa" if name == "sfd_supply_pressure_Pa" else name


def _fmt_setting(name: str, value: float) -> str:
    _, scale, unit = _display(name)
    return f"{value * scale:g} {unit}".strip()


# ----------------------------------------------------------------------------------------------
# The [risk] table
# ----------------------------------------------------------------------------------------------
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
    """The ``[risk]`` table, checked and resolved against the study (see docs/risk_report.md).

    Speeds in r/min; probabilities as fractions; settings in SI units.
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


_RISK_KEYS = ("min_operating_speed_rpm", "target", "confidence", "speed_step_rpm", "speeds_rpm", "map_speeds_rpm",
              "envelope", "envelope_n", "maps", "critical_speeds", "log_decrement_minimum",
              "margin_percentile", "quantile_levels", "surrogate", "input_source", "posterior_file",
              "posterior_variables", "sensitivity_dir")
_MAP_KEYS = ("parameter", "levels", "n", "fixed", "action", "confirm_n")
_CRITICAL_KEYS = ("n", "inputs", "modes_up_to_rpm")
_SURROGATE_KEYS = ("enabled", "degree", "n_per_cell", "sobol_n_base", "max_training_runs", "cv")


def _known(table: Any, where: str, keys: Sequence[str]) -> Mapping:
    if not isinstance(table, Mapping):
        raise ValueError(f"{where} must be a table, got {table!r}")
    unknown = [k for k in table if k not in keys]
    if unknown:
        raise ValueError(f"{where}.{unknown[0]}: unknown key (known: {', '.join(keys)})")
    return table


def _number(table: Mapping, key: str, where: str, default: Any = None, *, low: float | None = None,
            high: float | None = None, open_low: bool = False, open_high: bool = False) -> float:
    value = table.get(key, default)
    if value is None:
        raise ValueError(f"{where}.{key} is required")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{where}.{key} must be a finite number, got {value!r}")
    value = float(value)
    if low is not None and (value < low or (open_low and value == low)):
        raise ValueError(f"{where}.{key} must be {'>' if open_low else '>='} {low:g}, got {value!r}")
    if high is not None and (value > high or (open_high and value == high)):
        raise ValueError(f"{where}.{key} must be {'<' if open_high else '<='} {high:g}, got {value!r}")
    return value


def _integer(table: Mapping, key: str, where: str, default: int | None = None, *, low: int = 0) -> int:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{where}.{key} must be an integer >= {low}, got {value!r}")
    return int(value)


def _speeds(values: Any, where: str, lo: float, hi: float) -> tuple[float, ...]:
    if not isinstance(values, list) or not values:
        raise ValueError(f"{where} must be a non-empty list of speeds in r/min, got {values!r}")
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= v <= hi:
            raise ValueError(f"{where}: every speed must lie in the analysed range [{lo:g}, {hi:g}] r/min, got {v!r}")
        out.append(float(v))
    return tuple(sorted(set(out)))


def _settings_table(table: Any, where: str, allowed: Sequence[str]) -> dict[str, float]:
    table = _known(table, where, allowed) if allowed else table
    if not isinstance(table, Mapping):
        raise ValueError(f"{where} must be a table, got {table!r}")
    out = {}
    for key, value in table.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{where}.{key} must be a finite number, got {value!r}")
        out[str(key)] = float(value)
    return out


@dataclass(frozen=True)
class RiskStudyInputs:
    """What :func:`run_risk_study` needs from a study, whether it came as a
    :class:`uqspline.studies.Study` or as the parsed TOML (a mapping).

    ``space`` holds the uncertain inputs (the prior), ``overrides`` the fixed values (the rig
    ones are already in ``rig``; lubrication inputs are applied here), ``design_*`` the
    sampling plan of the reference block, ``risk_table`` the raw ``[risk]`` table.
    """

    name: str
    rig: Rig
    speed_range_rpm: tuple[float, float]
    operating_speed_rpm: float
    reduced: bool
    space: InputSpace
    overrides: Mapping[str, Any]
    design_method: str
    design_n: int
    design_seed: int
    design_options: Mapping[str, Any]
    executor: str
    workers: int | None
    chunk_size: int | None
    scheduler: str | None
    retry_failed: bool
    risk_table: Mapping[str, Any]
    study_file: Path | None = None
    study_sha256: str | None = None
    context: str | None = None
    data: Mapping[str, Any] = field(default_factory=dict, repr=False)

    @property
    def base_dir(self) -> Path:
        """Folder that relative paths of the ``[risk]`` table are read from (the study's)."""
        return self.study_file.parent if self.study_file is not None else Path.cwd()


def _repo_root(start: Path) -> Path:
    for folder in (start, *start.parents):
        if (folder / "pyproject.toml").is_file() or (folder / ".git").exists():
            return folder
    return start


def _inputs_from_study(study: Any, rig: Rig) -> RiskStudyInputs:
    from uqspline.studies import evaluation_context

    if study.inputs is None:
        raise ValueError("inputs: a risk study needs [inputs.NAME] tables (the prior of the uncertain inputs)")
    if study.test_points is not None:
        raise ValueError("test_points: a risk study takes its settings from [risk] (reference, maps, envelope), "
                         "not from a test matrix")
    s, d, e = study.settings, study.design, study.execution
    return RiskStudyInputs(
        name=study.name, rig=rig, speed_range_rpm=tuple(s.speed_range_rpm), operating_speed_rpm=s.operating_speed_rpm,
        reduced=s.reduced, space=study.inputs, overrides=dict(study.overrides), design_method=d.method,
        design_n=int(d.n), design_seed=int(d.seed), design_options=dict(d.options), executor=e.executor,
        workers=e.workers, chunk_size=e.chunk_size, scheduler=e.scheduler, retry_failed=e.retry_failed,
        risk_table=study.tables.get("risk", {}), study_file=study.path, study_sha256=study.file_sha256,
        context=evaluation_context(study), data=study.data)


def _inputs_from_mapping(config: Mapping[str, Any], rig: Rig, study_path: Path | None) -> RiskStudyInputs:
    """The same from a parsed study TOML (validated here only as far as the risk study needs)."""
    from uqspline.studies import default_seed

    head = config.get("study", {})
    name = str(head.get("name", "risk"))
    settings = config.get("settings", {})
    op = rig.data["operating"]
    rng = tuple(float(v) for v in settings.get("speed_range_rpm", op["speed_range_rpm"]))
    speed = float(settings.get("operating_speed_rpm", op.get("max_operating_speed_rpm", rng[1])))
    if not (len(rng) == 2 and 0 <= rng[0] < rng[1] and rng[0] <= speed <= rng[1]):
        raise ValueError(f"settings: need 0 <= low < high and the operating speed inside, got {rng} and {speed}")
    if "inputs" not in config:
        raise ValueError("inputs: a risk study needs [inputs.NAME] tables (the prior of the uncertain inputs)")
    bounds = {**DEFAULT_PHYSICAL_BOUNDS, **LUBRICATION_BOUNDS}
    params = []
    for pname, spec in config["inputs"].items():
        param = UncertainParameter.from_dict(pname, spec)
        check_physical_bounds(param, bounds)
        params.append(param)
    corr, ctype = None, "spearman"
    if "correlation" in config:
        ctype = config["correlation"].get("type", "spearman")
        corr = {(a, b): float(v) for a, b, v in config["correlation"].get("pairs", [])}
    space = InputSpace(tuple(params), correlation=corr, correlation_type=ctype, physical_bounds=bounds)
    design = config.get("design", {})
    execution = config.get("execution", {})
    options = {k: design[k] for k in ("optimization", "strength", "scramble") if k in design}
    data_sha = hashlib.sha256(canonical_json(config).encode()).hexdigest()
    return RiskStudyInputs(
        name=name, rig=rig, speed_range_rpm=rng, operating_speed_rpm=speed,
        reduced=bool(settings.get("reduced", True)), space=space, overrides=dict(config.get("overrides", {})),
        design_method=str(design.get("method", "sobol")), design_n=int(design["n"]),
        design_seed=int(design.get("seed", default_seed(name))), design_options=options,
        executor=str(execution.get("executor", "processes")), workers=execution.get("workers"),
        chunk_size=execution.get("chunk_size"), scheduler=execution.get("scheduler"),
        retry_failed=bool(execution.get("retry_failed", False)), risk_table=config.get("risk", {}),
        study_file=Path(study_path).resolve() if study_path is not None else None, study_sha256=data_sha,
        data=config)


def _is_parameter(rig: Rig, name: str) -> bool:
    if name in LUBRICATION_INPUTS:
        return True
    try:
        ParameterMap.for_columns(rig, [name])
    except RigError:
        return False
    return True


def _check_setting(inputs: RiskStudyInputs, name: str, value: float, where: str) -> None:
    """A value of an operating setting that the rig (or the oil-flow curve) refuses is an error
    now, not a failed row later."""
    if name in LUBRICATION_INPUTS:
        if not value >= 0:
            raise ValueError(f"{where}: {name} must be >= 0, got {value:g}")
        return
    try:
        inputs.rig.with_overrides({name: value})
    except (RigError, ValueError, TypeError) as exc:
        raise ValueError(f"{where}: the rig refuses {name} = {value:g}: {exc}") from None


def _reference_value(inputs: RiskStudyInputs, name: str, where: str) -> float:
    """The reference value of an operating setting: its [overrides] value, else the rig's."""
    from uqspline.rig import expand_name

    if name in inputs.overrides:
        value = inputs.overrides[name]
    elif name in LUBRICATION_INPUTS:
        raise ValueError(f"{where}: {name} has no value in the rig; give its reference value in [overrides]")
    else:
        value = inputs.rig.get(expand_name(inputs.rig.data, name)[0])
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{where}: {name} must be a number to vary it, got {value!r}")
    return float(value)


def parse_risk_config(table: Mapping[str, Any], inputs: RiskStudyInputs) -> RiskConfig:
    """Check the ``[risk]`` table against the study; raise ValueError naming ``risk.<key>``."""
    where = "risk"
    table = _known(table or {}, where, _RISK_KEYS)
    lo, hi = inputs.speed_range_rpm
    mcos = float(inputs.operating_speed_rpm)
    n_min = _number(table, "min_operating_speed_rpm", where, low=0.0, open_low=True)
    if n_min > mcos:
        raise ValueError(f"risk.min_operating_speed_rpm must be <= the maximum continuous operating speed "
                         f"(settings.operating_speed_rpm = {mcos:g} r/min), got {n_min:g}")
    target = _number(table, "target", where, 1e-3, low=0.0, high=1.0, open_low=True, open_high=True)
    confidence = _number(table, "confidence", where, 0.95, low=0.0, high=1.0, open_low=True, open_high=True)
    if "speeds_rpm" in table:
        speeds = _speeds(table["speeds_rpm"], "risk.speeds_rpm", lo, hi)
    else:
        step = _number(table, "speed_step_rpm", where, 100.0, low=0.0, open_low=True)
        speeds = tuple(np.unique(np.r_[np.arange(lo, hi + 1e-9, step), hi]).tolist())
    speeds = tuple(sorted(set(speeds) | {mcos, n_min} if n_min >= lo else set(speeds) | {mcos}))
    map_speeds = (_speeds(table["map_speeds_rpm"], "risk.map_speeds_rpm", lo, hi) if "map_speeds_rpm" in table
                  else tuple(np.linspace(lo, hi, 10).round(6).tolist()))
    map_speeds = tuple(sorted(set(map_speeds) | {mcos}))

    uncertain = set(inputs.space.names)
    envelope_raw = table.get("envelope", {})
    if not isinstance(envelope_raw, Mapping):
        raise ValueError(f"risk.envelope must be a table of [low, high] ranges, got {envelope_raw!r}")
    envelope: dict[str, tuple[float, float]] = {}
    for key, rng in envelope_raw.items():
        if not (isinstance(rng, list) and len(rng) == 2 and all(isinstance(v, (int, float))
                                                                  and not isinstance(v, bool) for v in rng)
                and rng[0] < rng[1]):
            raise ValueError(f"risk.envelope.{key} must be [low, high] with low < high, got {rng!r}")
        envelope[str(key)] = (float(rng[0]), float(rng[1]))
        for value in rng:
            _check_setting(inputs, str(key), float(value), f"risk.envelope.{key}")
    maps_raw = table.get("maps", {})
    if not isinstance(maps_raw, Mapping):
        raise ValueError(f"risk.maps must hold [risk.maps.NAME] tables, got {maps_raw!r}")
    for name, spec in maps_raw.items():
        _known(spec, f"risk.maps.{name}", _MAP_KEYS)
    # The operating settings [risk] varies, and where each is named first (for messages).
    named: dict[str, str] = {f"{k}": f"risk.envelope.{k}" for k in envelope}
    for name, spec in maps_raw.items():
        named.setdefault(str(spec.get("parameter", name)), f"risk.maps.{name}.parameter")
        fixed_raw = spec.get("fixed", {})
        if not isinstance(fixed_raw, Mapping):
            raise ValueError(f"risk.maps.{name}.fixed must be a table of setting values, got {fixed_raw!r}")
        for key in fixed_raw:
            named.setdefault(str(key), f"risk.maps.{name}.fixed.{key}")
    reference: dict[str, float] = {}
    for key, where_key in named.items():
        if not _is_parameter(inputs.rig, key):
            raise ValueError(f"{where_key}: unknown parameter name {key!r} (a forward parameter, a dotted rig path "
                             "or a lubrication input)")
        if key in uncertain:
            raise ValueError(f"{where_key}: {key!r} is an uncertain input of [inputs]; an operating setting that "
                             "[risk] varies takes its reference value from [overrides] (or the rig)")
        reference[key] = _reference_value(inputs, key, where_key)
        if envelope and key not in envelope:
            raise ValueError(f"risk.envelope.{key} is required: with an envelope, every setting [risk] varies needs "
                             "its range (the surrogate and the envelope samples vary it)")
        if key in envelope and not envelope[key][0] <= reference[key] <= envelope[key][1]:
            raise ValueError(f"risk.envelope.{key} = {list(envelope[key])} excludes the reference value "
                             f"{reference[key]:g} (from [overrides] or the rig)")
    envelope_n = _integer(table, "envelope_n", where, 1024 if envelope else 0)
    if envelope_n and not envelope:
        raise ValueError("risk.envelope_n > 0 needs risk.envelope ranges to sample")

    maps = []
    for name, spec in maps_raw.items():
        w = f"risk.maps.{name}"
        parameter = str(spec.get("parameter", name))
        levels = spec.get("levels")
        if not (isinstance(levels, list) and levels and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                            for v in levels)):
            raise ValueError(f"{w}.levels must be a non-empty list of numbers, got {levels!r}")
        levels = tuple(sorted({float(v) for v in levels}))
        for value in levels:
            _check_setting(inputs, parameter, value, f"{w}.levels")
        if parameter in envelope:
            a, b = envelope[parameter]
            bad = [v for v in levels if not a <= v <= b]
            if bad:
                raise ValueError(f"{w}.levels: {bad[0]:g} lies outside risk.envelope.{parameter} [{a:g}, {b:g}]")
        n = _integer(spec, "n", w, min(inputs.design_n, 512), low=1)
        fixed = {**reference, **_settings_table(spec.get("fixed", {}), f"{w}.fixed", ())}
        fixed.pop(parameter)
        for key, value in fixed.items():
            _check_setting(inputs, key, value, f"{w}.fixed.{key}")
            if key in envelope and not envelope[key][0] <= value <= envelope[key][1]:
                raise ValueError(f"{w}.fixed.{key} = {value:g} lies outside risk.envelope.{key} {list(envelope[key])}")
        action = spec.get("action", "none")
        if action not in ACTIONS:
            raise ValueError(f"{w}.action must be one of {', '.join(ACTIONS)}, got {action!r}")
        from uqspline.uq.risk import samples_needed_for_zero_failures

        default_confirm = samples_needed_for_zero_failures(target, confidence)
        if inputs.design_method in ("sobol", "halton"):
            default_confirm = 1 << (default_confirm - 1).bit_length()  # keep the Sobol' balance
        confirm_n = _integer(spec, "confirm_n", w, default_confirm if action != "none" else 0)
        if confirm_n and confirm_n <= n:
            raise ValueError(f"{w}.confirm_n must exceed {w}.n = {n} (or be 0), got {confirm_n}")
        maps.append(MapSpec(str(name), parameter, levels, n, types.MappingProxyType(fixed), action, confirm_n))

    critical = _known(table.get("critical_speeds", {}), "risk.critical_speeds", _CRITICAL_KEYS)
    critical_space = None
    if critical.get("inputs"):
        for key in critical["inputs"]:
            if key in uncertain or key in inputs.overrides or key in reference:
                raise ValueError(f"risk.critical_speeds.inputs.{key}: already set elsewhere in the study")
            if not _is_parameter(inputs.rig, key):
                raise ValueError(f"risk.critical_speeds.inputs.{key}: unknown parameter name")
        critical_space = InputSpace.from_dict(critical["inputs"])
    critical_n = _integer(critical, "n", "risk.critical_speeds", 128 if critical_space is not None else 0)
    if critical_n and critical_space is None:
        raise ValueError("risk.critical_speeds.n > 0 needs risk.critical_speeds.inputs (structural inputs)")
    modes_up_to = _number(critical, "modes_up_to_rpm", "risk.critical_speeds", 3.0 * mcos, low=mcos)

    sur = _known(table.get("surrogate", {}), "risk.surrogate", _SURROGATE_KEYS)
    enabled = sur.get("enabled", True)
    if not isinstance(enabled, bool):
        raise ValueError(f"risk.surrogate.enabled must be true or false, got {enabled!r}")
    source = table.get("input_source", "auto")
    if source not in INPUT_SOURCES:
        raise ValueError(f"risk.input_source must be one of {', '.join(INPUT_SOURCES)}, got {source!r}")
    posterior_file = table.get("posterior_file")
    if posterior_file is not None and not isinstance(posterior_file, str):
        raise ValueError(f"risk.posterior_file must be a path (string), got {posterior_file!r}")
    pvars = table.get("posterior_variables", {})
    if not isinstance(pvars, Mapping) or not all(isinstance(v, str) for v in pvars.values()):
        raise ValueError("risk.posterior_variables must map input names to posterior variable names")
    for key in pvars:
        if key not in uncertain:
            raise ValueError(f"risk.posterior_variables.{key}: not an [inputs] name")
    levels_q = table.get("quantile_levels", [0.01, 0.05, 0.5, 0.95, 0.99])
    if not (isinstance(levels_q, list) and levels_q and all(isinstance(q, (int, float)) and 0 < q < 1 for q in levels_q)):
        raise ValueError(f"risk.quantile_levels must be a list of levels in (0, 1), got {levels_q!r}")
    sens = table.get("sensitivity_dir")
    if sens is not None and not isinstance(sens, str):
        raise ValueError(f"risk.sensitivity_dir must be a path (string), got {sens!r}")
    return RiskConfig(
        max_continuous_speed_rpm=mcos, min_operating_speed_rpm=n_min, target=target, confidence=confidence,
        speeds_rpm=speeds, map_speeds_rpm=map_speeds, reference=types.MappingProxyType(reference),
        envelope=types.MappingProxyType(envelope), envelope_n=envelope_n, maps=tuple(maps),
        critical_space=critical_space, critical_n=critical_n, critical_modes_up_to_rpm=modes_up_to,
        log_decrement_minimum=_number(table, "log_decrement_minimum", where, 0.1),
        margin_percentile=_number(table, "margin_percentile", where, 5.0, low=0.0, high=100.0, open_low=True,
                                  open_high=True),
        quantile_levels=tuple(float(q) for q in levels_q), surrogate=enabled,
        surrogate_degree=_integer(sur, "degree", "risk.surrogate", 2, low=1),
        surrogate_max_training_runs=_integer(sur, "max_training_runs", "risk.surrogate", 4000, low=10),
        surrogate_cv=_integer(sur, "cv", "risk.surrogate", 3, low=2),
        surrogate_n_per_cell=_integer(sur, "n_per_cell", "risk.surrogate", 100_000, low=100),
        sobol_n_base=_integer(sur, "sobol_n_base", "risk.surrogate", 4096, low=16),
        input_source=source, posterior_file=posterior_file, posterior_variables=types.MappingProxyType(dict(pvars)),
        sensitivity_dir=sens)


def validate_risk_study(study: Any) -> None:
    """``StudyKind.validate`` hook: the ``[risk]`` table of a loaded study (ValueError if bad)."""
    parse_risk_config(study.tables.get("risk", {}), _inputs_from_study(study, study.rig))


# ----------------------------------------------------------------------------------------------
# Input source: the prior, or a calibration posterior
# ----------------------------------------------------------------------------------------------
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


def _posterior_candidates(cfg: RiskConfig, inputs: RiskStudyInputs) -> list[Path]:
    if cfg.posterior_file is not None:
        return [(inputs.base_dir / cfg.posterior_file).resolve()]
    folder = _repo_root(inputs.base_dir) / "reports" / "calibration"
    if not folder.is_dir():
        return []
    # uqspline.uq.calibration writes posterior_<run>.nc per sampler run: the main run first (NUTS on
    # the surrogate, then SMC on the full model), the sensitivity runs (wider prior, no
    # discrepancy term) last.
    order = ("posterior_nuts_surrogate.nc", "posterior_smc_model.nc", "posterior_smc_surrogate.nc")

    def rank(path: Path) -> tuple[int, str]:
        if path.name in order:
            return order.index(path.name), path.name
        return (len(order) + ("wide" in path.name or "no_discrepancy" in path.name)), path.name

    return sorted(folder.glob("**/*.nc"), key=rank)


def load_input_source(cfg: RiskConfig, inputs: RiskStudyInputs) -> InputSource:
    """The prior, or the posterior draws of a calibration NetCDF (ArviZ ``InferenceData``).

    ``input_source = "prior"`` always uses the prior. ``"posterior"`` requires a file
    (``risk.posterior_file``, else the first NetCDF under ``reports/calibration/`` whose
    ``posterior`` group holds a variable named like an input or mapped by
    ``risk.posterior_variables``). ``"auto"`` uses such a file when there is one, else the prior.
    """
    if cfg.input_source == "prior":
        return InputSource("prior", "The prior of the study's [inputs] tables is used (risk.input_source = "
                                    "\"prior\").")
    candidates = _posterior_candidates(cfg, inputs)
    wanted = {name: cfg.posterior_variables.get(name, name) for name in inputs.space.uncertain_names}
    problems = []
    for path in candidates:
        if not path.is_file():
            problems.append(f"{path} does not exist")
            continue
        import arviz as az

        try:
            idata = az.from_netcdf(str(path))
            posterior = idata["posterior"]
        except Exception as exc:  # noqa: BLE001 - any unreadable file: say why and go on
            problems.append(f"{path}: not readable as ArviZ InferenceData ({type(exc).__name__}: {exc})")
            continue
        found = {name: var for name, var in wanted.items() if var in posterior.data_vars}
        if not found:
            problems.append(f"{path}: its posterior holds none of {sorted(set(wanted.values()))}")
            continue
        columns = {}
        for name, var in found.items():
            values = posterior[var]
            extra = [d for d in values.dims if d not in ("chain", "draw")]
            if extra:
                problems.append(f"{path}: variable {var!r} has extra dimensions {extra}; not used")
                continue
            columns[name] = values.transpose("chain", "draw").to_numpy().ravel()
        if not columns:
            continue
        draws = pd.DataFrame(columns)
        outside = []
        for name in draws:
            lo, hi = inputs.space[name].support
            share = float(((draws[name] < lo) | (draws[name] > hi)).mean())
            if share > 0:
                outside.append(f"{100 * share:.1f} % of the draws of {name} lie outside the study's prior support "
                               f"[{lo:g}, {hi:g}]")
        summary = az.summary(idata, var_names=[found[n] for n in draws.columns])
        divergences = None
        try:
            divergences = int(np.asarray(idata["sample_stats"]["diverging"]).sum())
        except Exception:  # noqa: BLE001 - no sample_stats or no divergence record
            divergences = None
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        n_chains = int(posterior.sizes.get("chain", 1))
        mapped = ", ".join(f"{name} = posterior {var!r}" if var != name else name for name, var in found.items()
                           if name in draws.columns)
        unused = sorted(set(posterior.data_vars) - set(found.values()))
        note = (f"Input uncertainty from the calibration posterior {path.name} ({len(draws)} draws from {n_chains} "
                f"chains of {mapped}); the other inputs keep their prior. "
                + (f"Posterior variables not used here: {', '.join(unused)}. " if unused else "")
                + ("; ".join(outside) + "." if outside else ""))
        return InputSource("posterior", note, path, digest, draws, summary.reset_index(names="variable"),
                           divergences, n_chains)
    if cfg.input_source == "posterior":
        raise ValueError("risk.input_source = \"posterior\" but no usable posterior file: "
                         + ("; ".join(problems) or "none found under reports/calibration/"))
    where = "; ".join(problems) if problems else "no NetCDF under reports/calibration/"
    return InputSource("prior", f"No calibration posterior was found ({where}): the PRIOR of the study's [inputs] "
                                "tables is used.")


# ----------------------------------------------------------------------------------------------
# The design
# ----------------------------------------------------------------------------------------------
def _sampling_space(space: InputSpace, source: InputSource) -> InputSpace:
    """The space the design samples: the prior without the inputs the posterior replaces, plus
    one uniform column that picks a posterior draw."""
    if source.kind != "posterior":
        return space
    keep = [p for p in space.parameters if p.name not in source.draws.columns]
    draw = UncertainParameter.from_dict(DRAW, {"distribution": "uniform", "lower": 0.0, "upper": 1.0})
    return InputSpace(tuple(keep) + (draw,))


def _surrogate_space(space: InputSpace, source: InputSource, envelope: Mapping[str, tuple[float, float]]
                     ) -> InputSpace:
    """The classifier's space: the prior (posterior inputs as moment-matched truncated normals:
    a draw index is not a smooth feature), plus the envelope settings, uniform."""
    params = [p for p in space.parameters if source.kind != "posterior" or p.name not in source.draws.columns]
    if source.kind == "posterior":
        for name in source.draws.columns:
            x = source.draws[name].to_numpy(dtype=float)
            sd = float(x.std(ddof=1)) if x.size > 1 else 0.0
            spec = ({"distribution": "constant", "value": float(x.mean())} if not sd > 0 else
                    {"distribution": "truncnormal", "mean": float(x.mean()), "sd": sd, "lower": float(x.min()),
                     "upper": float(x.max())})
            params.append(UncertainParameter.from_dict(name, spec))
    for name, (a, b) in envelope.items():
        params.append(UncertainParameter.from_dict(name, {"distribution": "uniform", "lower": a, "upper": b}))
    return InputSpace(tuple(params))


def _expand_draws(samples: pd.DataFrame, source: InputSource) -> pd.DataFrame:
    if source.kind != "posterior":
        return samples
    draws = source.draws
    index = np.minimum((samples[DRAW].to_numpy() * len(draws)).astype(int), len(draws) - 1)
    out = samples.copy()
    for name in draws.columns:
        out[name] = draws[name].to_numpy()[index]
    return out


def _with_settings(samples: pd.DataFrame, settings: Mapping[str, float], overrides: Mapping[str, Any]) -> pd.DataFrame:
    out = samples.copy()
    for name, value in settings.items():
        out[name] = float(value)
    for name in LUBRICATION_INPUTS:
        if name in overrides and name not in out.columns:
            out[name] = float(overrides[name])
    return out


def _finish(frame: pd.DataFrame) -> pd.DataFrame:
    """μ from the lubrication inputs (uqspline.physics.lubrication), as a sweep does."""
    if OIL_FLOW in frame.columns:
        cols = {n: frame[n].to_numpy(dtype=float) for n in LUBRICATION_INPUTS if n in frame.columns}
        frame = frame.copy()
        frame["mu"] = friction_from_inputs(cols, len(frame))
    return frame


def _labelled(frame: pd.DataFrame, block: str, map_name: str = "", level: float = math.nan, stage: int = 1,
              first: int = 0) -> pd.DataFrame:
    labels = pd.DataFrame({"block": block, "map": map_name, "level": level, "stage": stage,
                           "sample": np.arange(first, first + len(frame))})
    return pd.concat([labels, frame.reset_index(drop=True)], axis=1)


@dataclass(frozen=True, eq=False)
class _Sampler:
    """Prefixes of the study's seeded design (a Sobol' design of n points starts with the design
    of m < n points: the store then answers the shorter blocks from the longer ones)."""

    space: InputSpace
    source: InputSource
    method: str
    seed: int
    options: Mapping[str, Any]

    def draw(self, n: int, start: int = 0) -> pd.DataFrame:
        import warnings

        with warnings.catch_warnings():
            # a confirmation stage of e.g. 3072 samples is not a power of 2: scipy warns that the
            # balance of the Sobol' points is lost; the prefix is still the same sequence.
            warnings.filterwarnings("ignore", message="The balance properties of Sobol")
            u = unit_hypercube(start + n, self.space.dim, self.method, self.seed, **self.options)[start:]
        return _expand_draws(self.space.from_unit(u), self.source)


def _derived_seed(seed: int, salt: str) -> int:
    return int.from_bytes(hashlib.sha256(f"{seed}:{salt}".encode()).digest()[:4], "big")


def plan_risk_design(cfg: RiskConfig, inputs: RiskStudyInputs, source: InputSource) -> pd.DataFrame:
    """The stage-1 design: label columns :data:`LABELS`, then the parameters (and ``mu``)."""
    sampler = _Sampler(_sampling_space(inputs.space, source), source, inputs.design_method, inputs.design_seed,
                       inputs.design_options)
    blocks = [_labelled(_finish(_with_settings(sampler.draw(inputs.design_n), cfg.reference, inputs.overrides)),
                        "reference")]
    for spec in cfg.maps:
        base = sampler.draw(spec.n)
        for level in spec.levels:
            frame = _with_settings(base, {**spec.fixed, spec.parameter: level}, inputs.overrides)
            blocks.append(_labelled(_finish(frame), "map", spec.name, level))
    if cfg.envelope_n:
        ext = InputSpace(tuple(sampler.space.parameters) + tuple(
            UncertainParameter.from_dict(k, {"distribution": "uniform", "lower": a, "upper": b})
            for k, (a, b) in cfg.envelope.items()))
        env = space_design(ext, cfg.envelope_n, method=inputs.design_method,
                           seed=_derived_seed(inputs.design_seed, "envelope"), **inputs.design_options).samples
        others = {k: v for k, v in cfg.reference.items() if k not in cfg.envelope}
        blocks.append(_labelled(_finish(_with_settings(_expand_draws(env, source), others, inputs.overrides)),
                                "envelope"))
    if cfg.critical_n:
        structure = space_design(cfg.critical_space, cfg.critical_n, method=inputs.design_method,
                                 seed=_derived_seed(inputs.design_seed, "critical"), **inputs.design_options).samples
        base = _with_settings(sampler.draw(cfg.critical_n), cfg.reference, inputs.overrides)
        blocks.append(_labelled(_finish(pd.concat([base.reset_index(drop=True), structure], axis=1)), "critical"))
    return pd.concat(blocks, ignore_index=True)


def _model_columns(frame: pd.DataFrame) -> list[str]:
    return [c for c in frame.columns if c not in LABELS and c not in LUBRICATION_INPUTS and c != DRAW
            and frame[c].notna().all()]


# ----------------------------------------------------------------------------------------------
# Evaluation (store, executor)
# ----------------------------------------------------------------------------------------------
def _context(inputs: RiskStudyInputs) -> str:
    if inputs.context is not None:
        return inputs.context
    from uqspline.studies import _model_source_sha256  # the sweep's own definition of "the model's source"

    return canonical_json({
        "model": "uqspline.forward.forward", "uqspline_version": __version__,
        "model_source_sha256": _model_source_sha256(), "rig": inputs.rig.name,
        "rig_sha256": inputs.rig.content_hash(),
        "settings": {"speed_range_rpm": list(inputs.speed_range_rpm),
                     "operating_speed_rpm": inputs.operating_speed_rpm, "reduced": inputs.reduced},
    })


class _Runner:
    """Evaluates design blocks through the store; starts an executor only when rows are missing."""

    def __init__(self, inputs: RiskStudyInputs, out_dir: Path, executor: Any, quiet: bool):
        self.inputs, self.quiet = inputs, quiet
        self.store_path = out_dir / STORE_FILE
        self.context = _context(inputs)
        self.model = _forward_model(inputs)
        self._given = executor
        self._runner = None
        self.summaries: list[Any] = []
        self.executor_info: dict[str, Any] = {"kind": None, "started": False}

    def _executor(self):
        from uqspline.studies.executors import make_executor

        if self._runner is None:
            given = self._given
            if given is not None and not isinstance(given, str) and hasattr(given, "map_chunks"):
                self._runner, self._owned = given, False
            else:
                # an ExecutionSpec (the study runner's, resolved with the command line), or a kind
                # name resolved as the runner does: the study's scheduler for dask only, its
                # workers for any local parallel executor
                kind = given.executor if hasattr(given, "executor") else (given or self.inputs.executor)
                scheduler = given.scheduler if hasattr(given, "scheduler") else (
                    self.inputs.scheduler if kind == "dask" else None)
                workers = given.workers if hasattr(given, "workers") else (
                    self.inputs.workers if scheduler is None else None)
                if kind == "serial":
                    workers = None
                self._runner, self._owned = make_executor(kind, workers, scheduler), True
            self.executor_info = {"kind": type(self._runner).__name__, "started": True,
                                  "n_workers": getattr(self._runner, "n_workers", 1), "repr": repr(self._runner)}
        return self._runner

    def close(self) -> None:
        if self._runner is not None and getattr(self, "_owned", False):
            self._runner.close()
        self._runner = None

    def __call__(self, plan: pd.DataFrame, description: str) -> pd.DataFrame:
        from uqspline.studies.evaluate import evaluate

        chunk = getattr(self._given, "chunk_size", None) or self.inputs.chunk_size
        retry = getattr(self._given, "retry_failed", None)
        retry = self.inputs.retry_failed if retry is None else retry
        signature = plan[[c for c in plan.columns if c not in LABELS]].notna().apply(tuple, axis=1)
        parts = []
        with EvaluationStore(self.store_path) as store:
            for _, rows in plan.groupby(signature, sort=False):
                samples = rows[_model_columns(rows)]
                keys = evaluation_keys(self.context, samples)
                known = store.fetch(keys, include_failed=not retry)
                runner = self._executor() if any(k not in known for k in keys) else None
                results, summary = evaluate(self.model, samples, context=self.context, store=store,
                                            executor=runner, chunk_size=chunk, progress=not self.quiet,
                                            description=description, retry_failed=retry)
                self.summaries.append(summary)
                results = results.rename(columns={c: f"{c}_out" for c in results.columns if c in rows.columns})
                parts.append(pd.concat([rows, results], axis=1))
        return pd.concat(parts).loc[plan.index]


def _forward_model(inputs: RiskStudyInputs):
    import functools

    return functools.partial(forward, inputs.rig, operating_speed_rpm=inputs.operating_speed_rpm,
                             speed_range_rpm=inputs.speed_range_rpm, reduced=inputs.reduced)


def _confirmation_plan(cfg: RiskConfig, inputs: RiskStudyInputs, source: InputSource, runs: pd.DataFrame
                       ) -> pd.DataFrame | None:
    """Stage 2: levels of an action map whose first ``n`` samples show no instability up to MCOS
    get ``confirm_n`` samples (the same sequence continued), so that a zero count can show
    P < target at the confidence (:func:`uqspline.uq.risk.samples_needed_for_zero_failures`)."""
    sampler = _Sampler(_sampling_space(inputs.space, source), source, inputs.design_method, inputs.design_seed,
                       inputs.design_options)
    blocks = []
    ok = runs[runs["status"] != FAILED]
    for spec in cfg.maps:
        if not spec.confirm_n:
            continue
        rows = ok[(ok["block"] == "map") & (ok["map"] == spec.name)]
        extra = None
        for level in spec.levels:
            at = rows[rows["level"] == level]
            if len(at) and not _unstable(at, cfg.max_continuous_speed_rpm).any():
                if extra is None:
                    extra = sampler.draw(spec.confirm_n - spec.n, start=spec.n)
                frame = _with_settings(extra, {**spec.fixed, spec.parameter: level}, inputs.overrides)
                blocks.append(_labelled(_finish(frame), "map", spec.name, level, stage=2, first=spec.n))
    return pd.concat(blocks, ignore_index=True) if blocks else None


def _unstable(rows: pd.DataFrame, speed_rpm: float) -> np.ndarray:
    """Unstable at ``speed_rpm``: a threshold found at or below it (censored rows are stable up
    to the top of the analysed range, which the speeds of this module never exceed)."""
    return (~rows["censored"].to_numpy(dtype=bool)) & (rows["threshold_speed_rpm"].to_numpy(dtype=float) <= speed_rpm)


# ----------------------------------------------------------------------------------------------
# Analyses
# ----------------------------------------------------------------------------------------------
def _count_estimate(k: int, n: int, confidence: float):
    """:class:`uqspline.uq.risk.ProbabilityEstimate` of k events in n samples."""
    from uqspline.uq.risk import probability_estimate

    return probability_estimate(np.r_[np.ones(k, dtype=bool), np.zeros(n - k, dtype=bool)], confidence)


def _estimate_row(indicator, confidence: float, event: str = "P(unstable)") -> dict[str, Any]:
    from uqspline.uq.risk import probability_estimate

    est = probability_estimate(np.asarray(indicator, dtype=bool), confidence)
    return {"n": est.n, "k": est.k, "p": est.p, "se": est.standard_error, "lower": est.lower, "upper": est.upper,
            "upper_one_sided": est.upper_one_sided, "statement": est.statement(event)}


def _map_long(rows: pd.DataFrame, parameter: str, speeds: Sequence[float]) -> pd.DataFrame:
    """One row per (sample, speed): the indicator P(unstable at speed) needs for a map."""
    _, scale, _ = _display(parameter)
    th = rows["threshold_speed_rpm"].to_numpy(dtype=float)
    cens = rows["censored"].to_numpy(dtype=bool)
    level = rows["level"].to_numpy(dtype=float) * scale
    frames = [pd.DataFrame({"speed_rpm": s, "setting": level, "unstable": ~cens & (th <= s)}) for s in speeds]
    return pd.concat(frames, ignore_index=True)


def critical_speeds_nominal(rig: Rig, up_to_rpm: float, n_speeds: int = 61) -> list[float]:
    """Forward critical speeds of the nominal structure up to ``up_to_rpm`` (r/min): where an
    undamped forward whirl frequency of the gyroscopic rotor equals the running speed (Campbell
    diagram, paper §3). Uses the reduced model when the rig has one, as ``analyses.campbell_table``
    does (its low modes are checked against the full model in the physics tests)."""
    from uqspline.physics.model import build_model, prepare, rad_s_to_rpm, rpm_to_rad_s
    from uqspline.physics.stability import undamped_gyroscopic_frequencies

    prepared = prepare(build_model(rig))
    matrices = prepared.reduced if prepared.reduced is not None else prepared.full
    speeds = np.linspace(1.0, rpm_to_rad_s(up_to_rpm), n_speeds)
    freq = np.asarray(undamped_gyroscopic_frequencies(matrices, speeds), dtype=float)
    forward_f = np.sort(np.where(freq > 0, freq, np.inf), axis=1)
    out = []
    for k in range(forward_f.shape[1]):
        g = forward_f[:, k] - speeds
        ok = np.isfinite(g)
        for i in np.flatnonzero(ok[:-1] & ok[1:] & (np.sign(g[:-1]) != np.sign(g[1:]))):
            s = speeds[i] - g[i] * (speeds[i + 1] - speeds[i]) / (g[i + 1] - g[i])
            out.append(float(rad_s_to_rpm(s)))
    return sorted(out)


def _peak_response(evaluator, speeds_rad_s: np.ndarray) -> np.ndarray:
    """Largest synchronous unbalance amplitude (m) over ``bode_table``'s default nodes."""
    from uqspline.physics.analyses import bode_table

    table = bode_table(evaluator, speeds_rad_s)
    return table.pivot_table(index="speed_rpm", columns="node", values="amplitude_m", sort=True).max(axis=1).to_numpy()


def amplification_factor(rig: Rig, sfd_damping_N_s_per_m: float, points: int = 801) -> tuple[float, float, float, float]:
    """API 684 amplification factor of the first critical speed at an SFD damping, from the
    half-power points of the synchronous unbalance response (``analyses.bode_table``, largest
    amplitude over its default nodes), AF = Nc / (N2 - N1).

    The friction terms do not enter a synchronous response (rotating damping acts on whirl
    relative to the shaft, which is zero in synchronous whirl), so AF depends on the SFD damping
    and the structure only. The speed window zooms on the peak until the half-power band spans
    at least 40 grid steps. Returns (AF, Nc, N1, N2), speeds in r/min.
    """
    from uqspline.physics.model import build_model, make_evaluator, rad_s_to_rpm
    from uqspline.uq.risk import amplification_factor_half_power

    model = build_model(rig)
    op = dataclasses.replace(model.operating_point(), sfd_damping_N_s_per_m=float(sfd_damping_N_s_per_m))
    ev = make_evaluator(model, op)
    wn = ev.first_critical_speed_rad_s
    lo, hi = 0.8 * wn, 1.2 * wn
    for _ in range(6):
        s = np.linspace(lo, hi, points)
        a = _peak_response(ev, s)
        peak = int(np.argmax(a))
        half = a[peak] / math.sqrt(2.0)
        above = np.flatnonzero(a >= half)
        i1, i2 = int(above[0]), int(above[-1])
        if i1 == 0 or i2 == points - 1:
            raise ValueError(f"the half-power band at SFD damping {sfd_damping_N_s_per_m:g} N·s/m leaves the window "
                             f"{rad_s_to_rpm(lo):.0f}-{rad_s_to_rpm(hi):.0f} r/min (heavily damped: AF is small)")
        if i2 - i1 >= 40:
            n1 = float(np.interp(half, [a[i1 - 1], a[i1]], [s[i1 - 1], s[i1]]))
            n2 = float(np.interp(half, [a[i2 + 1], a[i2]], [s[i2 + 1], s[i2]]))
            nc, n1, n2 = (float(rad_s_to_rpm(x)) for x in (s[peak], n1, n2))
            return float(amplification_factor_half_power(nc, n1, n2)), nc, n1, n2
        band = s[i2 + 1] - s[i1 - 1]
        lo, hi = max(lo, s[peak] - 5 * band), min(hi, s[peak] + 5 * band)
    raise ValueError(f"no resolved half-power band at SFD damping {sfd_damping_N_s_per_m:g} N·s/m")


def _classifier_rows(runs: pd.DataFrame, space: InputSpace, mcos: float, max_rows: int, seed: int
                     ) -> tuple[pd.DataFrame, np.ndarray]:
    """Training rows of the classifier: the stage-1 runs of the reference, map and envelope
    blocks (the confirmation samples only repeat 'stable' at a few levels), at most ``max_rows``
    of them drawn at random: the cross-validated logistic fit grows faster than linearly."""
    ok = runs[(runs["status"] != FAILED) & (runs["block"] != "critical") & (runs["stage"] == 1)]
    if len(ok) > max_rows:
        ok = ok.iloc[np.sort(np.random.default_rng(seed).choice(len(ok), max_rows, replace=False))]
    return ok[space.names].reset_index(drop=True), _unstable(ok, mcos)


class _ClassifierModel:
    """A model for :func:`uqspline.uq.sensitivity.sobol_analysis`: the classifier's P(unstable up
    to MCOS | inputs)."""

    def __init__(self, classifier):
        self.classifier = classifier

    def __call__(self, samples: pd.DataFrame) -> pd.DataFrame:
        p = self.classifier.predict_proba(samples)
        return pd.DataFrame({"p_unstable": p, "status": "ok", "message": ""}, index=samples.index)


def _surrogate_cell(classifier, space: InputSpace, fixed: Mapping[str, float], n: int, seed: int,
                    confidence: float, ranges: Mapping[str, tuple[float, float]] | None = None) -> dict[str, float]:
    """Mean of the classifier's P over ``n`` Sobol' samples of the space with ``fixed`` settings
    (or the settings drawn over ``ranges``), with a normal-approximation interval of that mean
    (sampling error only: the classifier's own error is not in it)."""
    import warnings

    from scipy import stats

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="The balance properties of Sobol")  # n = 10^5 is fine
        samples = space_design(space, n, method="sobol", seed=seed).samples
    for name, value in fixed.items():
        samples[name] = float(value)
    for name, (a, b) in (ranges or {}).items():
        samples[name] = a + (b - a) * (samples[name] - space[name].support[0]) / (
            space[name].support[1] - space[name].support[0])
    p = classifier.predict_proba(samples)
    half = stats.norm.ppf(0.5 + confidence / 2) * p.std(ddof=1) / math.sqrt(n)
    m = float(p.mean())
    return {"surrogate_p": m, "surrogate_lower": max(0.0, m - half), "surrogate_upper": min(1.0, m + half),
            "surrogate_n": n}


def _read_sensitivity(folder: Path) -> tuple[Path, pd.DataFrame] | None:
    """The Sobol' table of a sensitivity study (``uqspline.studies.kinds.sensitivity``):
    ``sobol_indices.csv`` with columns ``output, parameter, S1, S1_conf, ST, ST_conf``."""
    path = folder / "sobol_indices.csv"
    if not path.is_file():
        return None
    table = pd.read_csv(path)
    if not {"output", "parameter", "ST"} <= set(table.columns):
        return None
    return path, table


# ----------------------------------------------------------------------------------------------
# Figures specific to this report (the generic ones are uqspline.report.figures's)
# ----------------------------------------------------------------------------------------------
def _figure(size=(6.4, 4.2)) -> Figure:
    return Figure(figsize=size, layout="constrained")


def figure_locked_vs_torque(table: pd.DataFrame, confidence: float) -> Figure:
    """P(locked) with its Clopper–Pearson band against torque, and γ's percentiles beside it."""
    fig = _figure()
    ax = fig.add_subplot()
    t = table["torque_Nm"].to_numpy(dtype=float)
    ax.fill_between(t, table["lower"], table["upper"], color="tab:green", alpha=0.25, linewidth=0,
                    label=f"{100 * confidence:g} % CI (Clopper–Pearson)")
    ax.plot(t, table["p"], "o-", color="tab:green", label="P(locked)")
    ax.set_xlabel("Torque T (N·m)")
    ax.set_ylabel("P(locked): every coupling sticks (γ ≥ 1)")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(True, alpha=0.3)
    g = ax.twinx()
    g.plot(t, table["gamma_median"], "s--", color="tab:purple", markersize=3, label="γ median")
    g.fill_between(t, table["gamma_p05"], table["gamma_p95"], color="tab:purple", alpha=0.12, linewidth=0,
                   label="γ 5–95 %")
    g.axhline(1.0, color="tab:purple", linestyle=":", linewidth=1)
    g.set_yscale("log")
    from matplotlib.ticker import FormatStrFormatter

    g.yaxis.set_major_formatter(FormatStrFormatter("%g"))
    g.yaxis.set_minor_formatter(FormatStrFormatter("%g"))
    g.set_ylabel("friction torque ratio γ = μT / slip threshold")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = g.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="lower right", fontsize="small")
    return fig


def figure_histogram(values, *, xlabel: str, limits: Sequence[tuple[float, str]] = (), bins: int | None = None,
                     title: str | None = None) -> Figure:
    """A histogram with vertical limit lines (each ``(value, label)``); by default about 1.5 √n
    bins (8 to 40)."""
    fig = _figure()
    ax = fig.add_subplot()
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if bins is None:
        bins = int(np.clip(1.5 * math.sqrt(max(v.size, 1)), 8, 40))
    ax.hist(v, bins=bins, color="tab:gray", alpha=0.7, label=f"{v.size} samples")
    for (x, label), style in zip(limits, ("--", ":", "-.", "-")):
        ax.axvline(x, color="tab:red", linestyle=style, label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("Samples per bin")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    if title:
        ax.set_title(title)
    return fig


def figure_probability_map(pmap, parameter: str) -> Figure:
    """:func:`uqspline.report.figures.plot_probability_map` on equally spaced cells: the speeds and
    levels of a map are rarely evenly spaced, and cells drawn to scale hide the narrow ones."""
    from uqspline.report.figures import plot_probability_map
    from uqspline.uq.risk import ProbabilityMap

    table = pmap.table.copy()
    speeds = np.sort(table[pmap.x].unique())
    levels = np.sort(table[pmap.y].unique())
    table[pmap.x] = np.searchsorted(speeds, table[pmap.x]).astype(float)
    table[pmap.y] = np.searchsorted(levels, table[pmap.y]).astype(float)
    indexed = ProbabilityMap(pmap.x, pmap.y, table, pmap.confidence)
    fig = plot_probability_map(indexed, x_label="Running speed (r/min)", y_label=_axis(parameter),
                               colorbar_label="P(unstable)")
    ax = fig.axes[0]
    ax.set_xticks(np.arange(speeds.size), [f"{v:g}" for v in speeds], rotation=45, ha="right")
    ax.set_yticks(np.arange(levels.size), [f"{v:g}" for v in levels])
    return fig


def figure_map_at_mcos(table: pd.DataFrame, parameter: str, mcos: float, target: float) -> Figure:
    """P(unstable up to MCOS) against one setting: Monte Carlo with its band, the surrogate,
    and the target."""
    fig = _figure()
    ax = fig.add_subplot()
    x = table["setting"].to_numpy(dtype=float)
    floor = min(target / 10, 0.5 * float(np.nanmin(np.r_[table["upper_one_sided"], 1.0])))
    lower = np.maximum(table["lower"].to_numpy(dtype=float), floor)
    ax.fill_between(x, lower, table["upper"], color="tab:blue", alpha=0.2, linewidth=0, label="Monte Carlo 95 % CI")
    p = table["p"].to_numpy(dtype=float)
    ax.plot(x[p > 0], p[p > 0], "o-", color="tab:blue", label="Monte Carlo P")
    zero = p == 0
    if zero.any():
        ax.plot(x[zero], table["upper_one_sided"].to_numpy(dtype=float)[zero], "v", color="tab:blue",
                markerfacecolor="none", label="0 unstable: one-sided upper bound")
    if "surrogate_p" in table and table["surrogate_p"].notna().any():
        sp = np.maximum(table["surrogate_p"].to_numpy(dtype=float), 1e-12)
        ax.plot(x, sp, "x--", color="tab:orange", label="surrogate (10⁵ samples per level)")
    ax.axhline(target, color="tab:red", linestyle="--", label=f"target {target:g}")
    ax.set_yscale("log")
    ax.set_ylim(bottom=max(1e-7, min(floor, target / 10)), top=1.5)
    ax.set_xlabel(_axis(parameter))
    ax.set_ylabel(f"P(unstable at a speed ≤ MCOS {mcos:g} r/min)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return fig


# ----------------------------------------------------------------------------------------------
# The run
# ----------------------------------------------------------------------------------------------
def _as_inputs(config: Any, rig: Rig | str | os.PathLike | None, study_path: Any) -> RiskStudyInputs:
    if hasattr(config, "tables") and hasattr(config, "settings"):
        return _inputs_from_study(config, config.rig if rig is None else _as_rig(rig))
    if not isinstance(config, Mapping):
        raise ValueError(f"config must be a uqspline.studies.Study or the parsed study TOML, got {type(config).__name__}")
    if rig is None:
        raise ValueError("rig is required with a mapping config (the rig after the study's overrides)")
    # The rig should come with the study's overrides applied; applying them again changes nothing
    # then, and makes a rig passed without them right (lubrication inputs are no rig values).
    rig = _as_rig(rig)
    rig = rig.with_overrides({k: v for k, v in config.get("overrides", {}).items() if k not in LUBRICATION_INPUTS})
    return _inputs_from_mapping(config, rig, study_path)


def _as_rig(rig: Any) -> Rig:
    return rig if isinstance(rig, Rig) else load_rig(rig)


def _shown(path: Path, inputs: RiskStudyInputs) -> str:
    """A path as the page shows it: relative to the repository when it lies inside it."""
    root = _repo_root(inputs.base_dir)
    try:
        return str(Path(path).resolve().relative_to(root))
    except ValueError:
        return str(path)


def _sha_file(path: Path | None) -> str | None:
    return hashlib.sha256(path.read_bytes()).hexdigest() if path is not None and path.is_file() else None


def run_risk_study(config: Any, rig: Any, out_dir: str | os.PathLike, quiet: bool = False, executor: Any = None,
                   *, study_path: str | os.PathLike | None = None) -> dict[str, Any]:
    """Run a ``kind = "risk"`` study and write its report into ``out_dir``.

    Parameters
    ----------
    config : uqspline.studies.Study or mapping
        The loaded study, or its parsed TOML (then ``study_path`` resolves relative paths of the
        ``[risk]`` table; default the current folder).
    rig : Rig or path
        The rig after the study's ``[overrides]`` (a Study's own rig when None is passed with a
        Study).
    out_dir : path
        Output folder: ``index.html``, ``summary.md``, ``table-N.csv``, ``figure-N.png``,
        ``runs.parquet`` and the evaluation store ``store.sqlite`` (a rerun reuses it).
    quiet : bool
        No progress bars.
    executor : executor object, kind name, ExecutionSpec or None
        Where the forward runs go (default: the study's ``[execution]``). An executor object is
        left open.

    Returns
    -------
    dict
        For ``manifest.json``: ``summary`` (one line), ``headline`` numbers, ``counts``,
        ``seeds``, ``timings``, ``input_source``, ``outputs``; ``results`` holds every run (a
        DataFrame, popped by the study runner).
    """
    started = time.perf_counter()
    timings: dict[str, float] = {}
    inputs = _as_inputs(config, rig, study_path)
    cfg = parse_risk_config(inputs.risk_table, inputs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    source = load_input_source(cfg, inputs)
    runner = _Runner(inputs, out, executor, quiet)
    try:
        t = time.perf_counter()
        plan = plan_risk_design(cfg, inputs, source)
        runs = runner(plan, f"{inputs.name}: stage 1")
        timings["stage1_s"] = time.perf_counter() - t
        t = time.perf_counter()
        confirm = _confirmation_plan(cfg, inputs, source, runs)
        if confirm is not None:
            confirm.index = confirm.index + len(runs)
            runs = pd.concat([runs, runner(confirm, f"{inputs.name}: confirm")])
        timings["stage2_s"] = time.perf_counter() - t
    finally:
        runner.close()
    runs = runs.reset_index(drop=True)
    atomic_write_dataframe(runs, out / RUNS_FILE)
    t = time.perf_counter()
    report, headline, extra = _build_report(cfg, inputs, source, runs, runner, timings, started)
    timings["analysis_s"] = time.perf_counter() - t
    timings["total_s"] = time.perf_counter() - started
    _add_provenance(report, cfg, inputs, source, runs, runner, timings, extra)
    t = time.perf_counter()
    index = report.write(out)
    for name, frame in extra["files"].items():
        atomic_write_dataframe(frame, out / name)
    timings["write_s"] = time.perf_counter() - t
    counts = _counts(runs, runner)
    p = headline.get("p_unstable_mcos_reference")
    line = (f"{inputs.name}: {counts['rows']} rows, {counts['evaluated']} runs ({counts['reused']} reused), "
            f"{counts['failed']} failed, {timings['total_s']:.1f} s; P(unstable up to MCOS) at the reference "
            f"point {p['statement'] if p else 'n/a'} -> {index}")
    return {
        "summary": line, "headline": headline, "counts": counts, "timings": timings,
        "seeds": extra["seeds"], "input_source": {"kind": source.kind, "file": str(source.file) if source.file else None,
                                                  "sha256": source.file_sha256},
        "outputs": ["index.html", "summary.md", RUNS_FILE, CURVE_FILE, STORE_FILE], "executor": runner.executor_info,
        "results": runs,
    }


def _counts(runs: pd.DataFrame, runner: _Runner) -> dict[str, Any]:
    s = runner.summaries
    return {
        "rows": int(len(runs)), "evaluations_planned": int(sum(x.planned - x.duplicates for x in s)),
        "evaluated": int(sum(x.evaluated for x in s)), "reused": int(sum(x.reused for x in s)),
        "duplicates": int(sum(x.duplicates for x in s)), "failed": int((runs["status"] == FAILED).sum()),
        "by_block": {str(k): int(v) for k, v in runs["block"].value_counts().sort_index().items()},
        "by_status": {str(k): int(v) for k, v in runs["status"].value_counts().sort_index().items()},
    }


def _input_table(space: InputSpace, source: InputSource) -> pd.DataFrame:
    rows = []
    for p in space.parameters:
        spec = p.to_dict()
        replaced = source.kind == "posterior" and p.name in source.draws.columns
        rows.append({
            "input": p.name,
            "distribution": "posterior draws" if replaced else spec.get("distribution"),
            "parameters": ("replaced by the posterior (prior: " if replaced else "") + ", ".join(
                f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}" for k, v in spec.items()
                if k not in ("distribution", "description", "unit")) + (")" if replaced else ""),
            "support_low": float(p.support[0]), "support_high": float(p.support[1]),
            "description": spec.get("description", ""),
        })
    return pd.DataFrame(rows)


def _build_report(cfg: RiskConfig, inputs: RiskStudyInputs, source: InputSource, runs: pd.DataFrame,
                  runner: _Runner, timings: dict[str, float], started: float):
    from uqspline.report.figures import (plot_p_unstable_vs_speed, plot_sobol_total,
                           plot_threshold_distribution)
    from uqspline.report.page import Report
    from uqspline.uq.risk import (log_decrement_check, minimum_setting_for_target, p_unstable_vs_speed, probability_map,
                       samples_needed_for_zero_failures, separation_margin_check, threshold_distribution)

    mcos, conf, target = cfg.max_continuous_speed_rpm, cfg.confidence, cfg.target
    level_txt = f"{100 * conf:g} %"
    rig = inputs.rig
    ok = runs[runs["status"] != FAILED]
    failed = runs[runs["status"] == FAILED]
    headline: dict[str, Any] = {}
    seeds = {"design": inputs.design_seed, "envelope": _derived_seed(inputs.design_seed, "envelope"),
             "critical": _derived_seed(inputs.design_seed, "critical"),
             "surrogate": _derived_seed(inputs.design_seed, "surrogate")}
    report = Report(f"Instability risk: {inputs.name}")
    key_results: dict[str, Any] = {}
    report.add_paragraph(
        f"Probability of spline-friction instability of the rig '{rig.name}' across its operating envelope, "
        f"from {len(runs)} forward-model evaluations (uqspline {__version__}). Running speed Ω is unstable for a "
        "sample when Ω is at or above its threshold speed of instability, the lowest speed at which an "
        "eigenvalue of the state matrix D (Dai et al. 2023, Eq. 58) has a positive real part; hence "
        "P(unstable at Ω) = P(threshold ≤ Ω), and 'unstable up to MCOS' means unstable somewhere in the "
        "speed range up to the maximum continuous operating speed. Every probability is a Monte Carlo "
        f"estimate with its standard error and exact Clopper–Pearson bounds at {level_txt}; none is printed "
        "as a bare 0. Surrogate numbers are marked as such.")
    summary_at = len(report._blocks)  # the summary goes here once the numbers are known
    if len(failed):
        report.add_warning(f"{len(failed)} of {len(runs)} evaluations failed and are left out of every estimate "
                           f"(first message: {failed['message'].iloc[0]}).")

    # -- rig and assumptions ---------------------------------------------------------------------
    report.add_heading("The rig and its assumptions")
    head = rig.data.get("rig", {})
    model_form = rig.data.get("model", {})
    report.add_key_values({
        "rig": rig.name, "description": head.get("description", ""), "source": head.get("source", ""),
        "rig file": _shown(Path(rig.path), inputs) if rig.path else "", "rig content SHA-256 (after overrides)": rig.content_hash(),
        "model form": ", ".join(f"{k} = {v}" for k, v in model_form.items()),
        "analysed speed range (r/min)": f"{inputs.speed_range_rpm[0]:g} to {inputs.speed_range_rpm[1]:g}",
        "fixed overrides of the study": ", ".join(f"{k} = {v}" for k, v in inputs.overrides.items()) or "none",
    }, caption="Rig")
    assumptions = rig.data.get("assumptions", {})
    if assumptions:
        report.add_table(pd.DataFrame({"item": list(assumptions), "assumption and its reason":
                                       [str(v) for v in assumptions.values()]}),
                         caption="Every number of the rig file that the paper does not state, with its reason "
                                 "(the rig file's [assumptions] table)")
    else:
        report.add_warning("The rig file has no [assumptions] table: the page cannot say which numbers are assumed.")

    # -- envelope and inputs ---------------------------------------------------------------------
    report.add_heading("Operating envelope and input uncertainty")
    env_rows = [{"quantity": "maximum continuous operating speed MCOS", "low": mcos, "high": mcos, "unit": "r/min",
                 "reference": mcos},
                {"quantity": "operating speed range (separation-margin check)", "low": cfg.min_operating_speed_rpm,
                 "high": mcos, "unit": "r/min", "reference": math.nan}]
    for name, value in cfg.reference.items():
        label, scale, unit = _display(name)
        a, b = cfg.envelope.get(name, (value, value))
        env_rows.append({"quantity": label, "low": a * scale, "high": b * scale, "unit": unit,
                         "reference": value * scale})
    report.add_table(pd.DataFrame(env_rows), caption="Operating envelope: speeds, and the operating settings with "
                                                     "their ranges and the reference operating point")
    report.add_paragraph(source.note)
    if source.kind == "prior":
        headline["input_source"] = "prior"
    else:
        headline["input_source"] = f"posterior {source.file}"
    report.add_table(_input_table(inputs.space, source), caption="Uncertain inputs (SI units; lubrication inputs "
                     "are turned into μ by the oil-flow curve of uqspline.physics.lubrication)")
    if source.kind == "posterior":
        report.add_table(source.summary, caption=f"Calibration posterior diagnostics (ArviZ summary of "
                         f"{source.file.name}: R-hat, bulk and tail effective sample sizes)")
        bad = source.summary[source.summary["r_hat"] > 1.01] if "r_hat" in source.summary else source.summary[:0]
        report.add_paragraph(f"Divergent transitions: {source.divergences if source.divergences is not None else 'not recorded'}; "
                             f"chains: {source.n_chains}; file SHA-256 {source.file_sha256}.")
        if len(bad):
            report.add_warning(f"R-hat above 1.01 for {', '.join(map(str, bad['variable']))}: the posterior may not "
                               "have converged.")

    # -- P(unstable) against speed ----------------------------------------------------------------
    ref = ok[ok["block"] == "reference"]
    ref_txt = ", ".join(_fmt_setting(k, v) for k, v in cfg.reference.items()) or "the rig's own values"
    report.add_heading("P(unstable) against running speed")
    speeds = [s for s in cfg.speeds_rpm]
    curve = p_unstable_vs_speed(ref["threshold_speed_rpm"], ref["censored"], speeds, conf, beyond_range="flag")
    est = _estimate_row(_unstable(ref, mcos), conf, f"P(unstable up to MCOS = {mcos:g} r/min)")
    headline["p_unstable_mcos_reference"] = est
    key_results["P(unstable up to MCOS), reference point"] = est["statement"]
    key_results["P(unstable up to MCOS), reference point: p"] = est["p"]
    key_results["P(unstable up to MCOS), reference point: standard error"] = est["se"]
    key_results["P(unstable up to MCOS), reference point: upper one-sided bound"] = est["upper_one_sided"]
    report.add_paragraph(f"At the reference operating point ({ref_txt}), {len(ref)} input samples. {est['statement']}; "
                         f"Monte Carlo standard error {est['se']:.2g}.")
    report.add_figure(plot_p_unstable_vs_speed(curve, max_operating_speed_rpm=mcos),
                      caption=f"P(unstable) against running speed at the reference point ({ref_txt}); band: "
                              f"{level_txt} Clopper–Pearson interval of the Monte Carlo estimate (sampling error of "
                              f"{len(ref)} samples under the {source.kind}).")
    report.add_figure(plot_p_unstable_vs_speed(curve, max_operating_speed_rpm=mcos, log_scale=True),
                      caption="The same on a logarithmic scale; open triangles: speeds with no unstable sample, "
                              "drawn at their one-sided upper bound.")
    every = curve["speed_rpm"].isin(list(cfg.map_speeds_rpm) + [mcos, cfg.min_operating_speed_rpm]) | np.isclose(
        np.mod(curve["speed_rpm"], 500.0), 0.0)
    report.add_table(curve[every].drop(columns=["resolved"]).reset_index(drop=True),
                     caption=f"P(unstable) at running speeds of the maps, every 500 r/min and at MCOS, reference point "
                     f"(p = k/n, se = binomial standard error, lower/upper = {level_txt} Clopper–Pearson); the full "
                     f"curve of the figure, every {cfg.speeds_rpm[1] - cfg.speeds_rpm[0]:g} r/min, is in "
                     f"{CURVE_FILE}")
    extra_files = {CURVE_FILE: curve.drop(columns=["resolved"])}
    env = ok[ok["block"] == "envelope"]
    if len(env):
        env_curve = p_unstable_vs_speed(env["threshold_speed_rpm"], env["censored"], speeds, conf,
                                        beyond_range="flag")
        e_est = _estimate_row(_unstable(env, mcos), conf, "P(unstable up to MCOS), random operating condition")
        headline["p_unstable_mcos_envelope"] = e_est
        key_results["P(unstable up to MCOS), operating settings uniform over the envelope"] = e_est["statement"]
        report.add_figure(plot_p_unstable_vs_speed(env_curve, max_operating_speed_rpm=mcos),
                          caption="P(unstable) against running speed with the operating settings drawn uniformly "
                                  f"over the envelope ({', '.join(cfg.envelope)}), {len(env)} samples: the risk of a "
                                  "random operating condition rather than of the worst one.")

    # -- threshold distribution -------------------------------------------------------------------
    report.add_heading("Threshold speed of instability against MCOS")
    dist = threshold_distribution(ref["threshold_speed_rpm"], ref["censored"], mcos, cfg.quantile_levels,
                                  cfg.margin_percentile, conf)
    report.add_paragraph(dist.statement())
    report.add_figure(plot_threshold_distribution(ref["threshold_speed_rpm"], ref["censored"], mcos),
                      caption=f"Threshold speed at the reference point: histogram of the samples with a threshold in "
                              f"the analysed range and the empirical CDF (exact below the top of the range, "
                              f"{inputs.speed_range_rpm[1]:g} r/min, where censored samples sit).")
    q = dist.quantiles.copy()
    q["margin_to_mcos"] = (q["threshold_rpm"] - mcos) / mcos
    report.add_table(q, caption=f"Quantiles of the threshold speed (r/min) with distribution-free {level_txt} "
                     "order-statistic intervals, and the separation margin (threshold − MCOS)/MCOS; not identified "
                     "= in the censored part above the analysed range")
    headline["threshold_quantiles"] = q.to_dict(orient="list")
    headline["threshold_margin"] = {"percentile": cfg.margin_percentile, "margin": dist.margin_lower,
                                    "ci": list(dist.margin_lower_ci), "statement": dist.statement()}
    key_results[f"threshold speed median (r/min)"] = _quantile(q, 0.5)
    key_results[f"threshold speed 5th percentile (r/min)"] = _quantile(q, 0.05)
    margin_table = pd.DataFrame([{
        "percentile": cfg.margin_percentile, "margin": dist.margin_lower, "lower": dist.margin_lower_ci[0],
        "upper": dist.margin_lower_ci[1], "p_threshold_below_mcos": dist.p_below_mcos.p,
        "p_threshold_below_mcos_upper_one_sided": dist.p_below_mcos.upper_one_sided}])
    report.add_table(margin_table, caption=f"Separation margin of the threshold speed from MCOS: its "
                     f"{cfg.margin_percentile:g}th percentile ('{100 - cfg.margin_percentile:g} % of samples have at "
                     "least this margin', a fraction; negative = below MCOS) and P(threshold < MCOS)")

    # -- surrogate (needed by maps and the ranking) -----------------------------------------------
    classifier, sur_space, sur_note = None, None, ""
    if cfg.surrogate and cfg.envelope:
        t = time.perf_counter()
        try:
            from uqspline.uq.surrogate import ProbabilityClassifier

            sur_space = _surrogate_space(inputs.space, source, cfg.envelope)
            x, y = _classifier_rows(runs, sur_space, mcos, cfg.surrogate_max_training_runs, seeds["surrogate"])
            status = np.where(y, "ok", "stable_in_range")
            classifier = ProbabilityClassifier(sur_space, event="ok", degree=cfg.surrogate_degree, germ="uniform",
                                               cv=cfg.surrogate_cv,
                                               random_state=seeds["surrogate"] % (2 ** 31)).fit(x, status)
            sur_note = (f"Surrogate: uqspline.uq.surrogate.ProbabilityClassifier (logistic regression on a degree-"
                        f"{cfg.surrogate_degree} Legendre basis of the inputs' uniform scores, regularisation by "
                        f"{cfg.surrogate_cv}-fold cross-validated log-loss) trained on {len(x)} stage-1 runs "
                        f"(reference, maps and envelope) for the event 'unstable up to MCOS'; inputs "
                        f"{', '.join(sur_space.names)}.")
        except ValueError as exc:
            classifier, sur_note = None, f"No surrogate: {exc}"
        timings["surrogate_fit_s"] = time.perf_counter() - t
    elif cfg.surrogate:
        sur_note = "No surrogate: risk.envelope is empty (the classifier needs the settings' ranges)."
    validation = []

    # -- maps --------------------------------------------------------------------------------------
    map_tables: dict[str, pd.DataFrame] = {}
    for spec in cfg.maps:
        rows = ok[(ok["block"] == "map") & (ok["map"] == spec.name)]
        if rows.empty:
            continue
        label, scale, unit = _display(spec.parameter)
        fixed_txt = ", ".join(_fmt_setting(k, v) for k, v in spec.fixed.items()) or "nothing else fixed"
        report.add_heading(f"Map: P(unstable) over speed × {label}")
        long = _map_long(rows, spec.parameter, cfg.map_speeds_rpm)
        pmap = probability_map(long, "speed_rpm", "setting", "unstable", conf)
        report.add_figure(figure_probability_map(pmap, spec.parameter),
                          caption=f"P(unstable) over running speed × {label} ({fixed_txt}); {spec.n} input samples "
                                  "per level (common to all levels), more at confirmed levels; cells with no "
                                  "unstable sample read '<' and their one-sided upper bound. Cells are drawn "
                                  f"equally wide whatever the spacing of the levels; every cell is in map_{spec.name}.csv.")
        extra_files[f"map_{spec.name}.csv"] = pmap.table.rename(columns={"setting": _column(spec.parameter)})
        table = []
        for level in spec.levels:
            at = rows[rows["level"] == level]
            if at.empty:
                continue
            r = {"setting": level * scale, "level_SI": level,
                 **_estimate_row(_unstable(at, mcos), conf), "stage2": bool((at["stage"] == 2).any())}
            r["p_locked"] = float(at["locked"].mean())
            table.append(r)
        table = pd.DataFrame(table)
        if classifier is not None:
            cells = []
            for level in table["level_SI"]:
                cell = _surrogate_cell(classifier, sur_space, {**{k: v for k, v in spec.fixed.items()
                                                                  if k in sur_space.names}, spec.parameter: level},
                                       cfg.surrogate_n_per_cell, seeds["surrogate"], conf)
                cells.append(cell)
            table = pd.concat([table, pd.DataFrame(cells)], axis=1)
            for _, r in table.iterrows():
                validation.append({"cell": f"{spec.name} = {r['setting']:g} {unit}".strip(), "n": r["n"], "k": r["k"],
                                   "mc_p": r["p"], "mc_lower": r["lower"], "mc_upper": r["upper"],
                                   "surrogate_p": r["surrogate_p"]})
        map_tables[spec.name] = table
        report.add_figure(figure_map_at_mcos(table, spec.parameter, mcos, target),
                          caption=f"P(unstable at a speed up to MCOS = {mcos:g} r/min) against {label}: Monte Carlo "
                                  f"with its {level_txt} interval (open triangles: no unstable sample, drawn at the "
                                  "one-sided upper bound) and the surrogate's estimate from "
                                  f"{cfg.surrogate_n_per_cell} samples per level.")
        shown = table.drop(columns=["level_SI"]).rename(columns={"setting": _column(spec.parameter)})
        report.add_table(shown, caption=f"P(unstable up to MCOS) per level of {label} ({unit or 'SI'}), "
                         f"{fixed_txt}: Monte Carlo counts, estimate, standard error, {level_txt} Clopper–Pearson "
                         "interval and one-sided upper bound; stage2 = the level got the confirmation samples; "
                         "p_locked = fraction of samples with every coupling stuck; surrogate_* = classifier mean "
                         "over 10⁵ input samples (interval: sampling error only)")
        headline[f"map_{spec.name}"] = table.to_dict(orient="list")

    # -- P(locked) over torque ---------------------------------------------------------------------
    torque_map = next((m for m in cfg.maps if m.parameter == "torque_Nm"), None)
    if torque_map is not None:
        rows = ok[(ok["block"] == "map") & (ok["map"] == torque_map.name)]
        report.add_heading("P(locked) from the friction torque ratio γ over torque")
        lt = []
        for level in torque_map.levels:
            at = rows[rows["level"] == level]
            if at.empty:
                continue
            g = at["friction_torque_ratio"].to_numpy(dtype=float)
            e = _estimate_row(at["locked"].to_numpy(dtype=bool), conf, "P(locked)")
            lt.append({"torque_Nm": level, **e, "gamma_p05": float(np.quantile(g, 0.05)),
                       "gamma_median": float(np.median(g)), "gamma_p95": float(np.quantile(g, 0.95))})
        lt = pd.DataFrame(lt)
        fixed_txt = ", ".join(_fmt_setting(k, v) for k, v in torque_map.fixed.items())
        report.add_paragraph(
            "γ = μT / slip threshold (Eq. 72 evaluated as the rig's constant slip threshold, §3.3): a coupling with "
            "γ ≥ 1 sticks and acts as a joint without friction damping, so a rotor whose couplings all stick cannot "
            f"be destabilised by them. At {fixed_txt}:")
        report.add_figure(figure_locked_vs_torque(lt, conf), caption=f"P(locked) against torque ({fixed_txt}) with "
                          f"its {level_txt} interval, and the 5 %, 50 % and 95 % points of γ (right axis; dotted: γ = 1).")
        report.add_table(lt, caption="P(locked) per torque level with its Monte Carlo interval, and γ's percentiles")
        headline["p_locked"] = lt[["torque_Nm", "p", "lower", "upper", "statement"]].to_dict(orient="list")
        for _, r in lt.iterrows():
            key_results[f"P(locked) at {r['torque_Nm']:g} N·m"] = r["statement"]

    # -- design-review checks ---------------------------------------------------------------------
    report.add_heading("Design-review checks (API 617 / API 684 style)")
    crit = ok[ok["block"] == "critical"]
    higher = [c for c in critical_speeds_nominal(rig, cfg.critical_modes_up_to_rpm)
              if c > 1.5 * float(ok["first_critical_speed_rpm"].median())]
    if len(crit):
        nc1 = crit["first_critical_speed_rpm"].to_numpy(dtype=float)
        damping = crit["sfd_damping_N_s_per_m"].to_numpy(dtype=float)
        t = time.perf_counter()
        grid = np.unique(np.quantile(damping, [0.0, 0.5, 1.0]))
        af_grid = np.array([amplification_factor(rig, c)[0] for c in grid])
        timings["amplification_factor_s"] = time.perf_counter() - t
        # AF ∝ 1/damping for light damping: interpolate log AF in log damping
        af = (np.exp(np.interp(np.log(damping), np.log(grid), np.log(af_grid))) if grid.size > 1
              else np.full(damping.shape, af_grid[0]))
        speeds_all = np.column_stack([nc1] + [np.full(nc1.shape, c) for c in higher])
        af_all = np.column_stack([af] + [np.full(nc1.shape, np.inf) for _ in higher])
        check = separation_margin_check(speeds_all, af_all, cfg.min_operating_speed_rpm, mcos, conf)
        first = check.details[check.details["mode"] == 0]
        headline["separation_margin_violation"] = _estimate_row(~check.passes, conf, "P(rule violated)")
        key_results["API separation margin, P(rule violated)"] = check.statement()
        report.add_paragraph(
            f"Separation margin of the critical speeds from the operating range {cfg.min_operating_speed_rpm:g}–"
            f"{mcos:g} r/min. Rule: {check.rule}. The first critical speed comes from {len(crit)} samples of the "
            f"structural inputs ({', '.join(cfg.critical_space.names)}); its amplification factor AF from the "
            "half-power points of the unbalance response at the sample's SFD damping (computed at "
            + ", ".join(f"{c:.3g} N·s/m → AF {a:.3g}" for c, a in zip(grid, af_grid))
            + ", interpolated in log–log between). Higher critical speeds of the nominal structure: "
            + (", ".join(f"{c:.0f}" for c in higher) + " r/min (AF taken as ∞, the strictest requirement)"
               if higher else f"none below {cfg.critical_modes_up_to_rpm:g} r/min")
            + f". {check.statement()}.")
        report.add_figure(figure_histogram(first["actual_margin"] * 100,
                                           xlabel="Separation margin of the first critical speed below the range (%)",
                                           limits=[(float(np.median(first["required_margin"])) * 100,
                                                    "required margin (median over samples)")]),
                          caption="Distribution of the first critical speed's separation margin (N_min − Nc)/N_min "
                                  "against the API requirement.")
        crit_q = pd.DataFrame({
            "q": [0.05, 0.5, 0.95],
            "first_critical_speed_rpm": np.quantile(nc1, [0.05, 0.5, 0.95]),
            "separation_margin": np.quantile(first["actual_margin"], [0.05, 0.5, 0.95]),
            "amplification_factor": np.quantile(af, [0.05, 0.5, 0.95]),
            "required_margin": np.quantile(first["required_margin"], [0.05, 0.5, 0.95]),
        })
        report.add_table(crit_q, caption="First critical speed (r/min), its separation margin and the required "
                         "margin (fractions) and AF: 5 %, 50 % and 95 % points over the structural samples")
        report.add_table(pd.DataFrame([{"check": "separation margin", **_estimate_row(~check.passes, conf,
                                                                                     "P(rule violated)")}]),
                         caption="Separation-margin rule: P(violated) with its Monte Carlo interval")
    else:
        report.add_paragraph("No [risk.critical_speeds] samples: the separation margin is checked at the nominal "
                             "structure only.")
        nc1 = np.array([float(ok["first_critical_speed_rpm"].median())])
    log_rows = []
    for block_name, frame in (("reference", ref), ("envelope", env)):
        if frame.empty:
            continue
        for column, what in (("stability_margin", "first forward mode (stability_margin)"),
                             ("min_log_decrement", "least stable mode, all modes (min_log_decrement)")):
            c = log_decrement_check(frame[column].to_numpy(dtype=float), cfg.log_decrement_minimum, conf)
            e = _estimate_row(~c.passes, conf, "P(log dec below the limit)")
            log_rows.append({"samples": block_name, "log_decrement_of": what,
                             "median": float(frame[column].median()),
                             "p05": float(frame[column].quantile(0.05)), "p95": float(frame[column].quantile(0.95)),
                             **e})
    log_table = pd.DataFrame(log_rows)
    headline["log_decrement"] = log_table.to_dict(orient="list")
    report.add_paragraph(
        f"Log decrement at MCOS = {mcos:g} r/min against the API 617 acceptance level δ ≥ "
        f"{cfg.log_decrement_minimum:g}. The rotor of the paper runs in undamped ball bearings (§3), so some modes "
        "(bearing-dominated ones far from the SFD) have a log decrement of essentially 0 whatever the friction: "
        "the least-stable log decrement over all modes (min_log_decrement) fails the limit for every sample and "
        "says nothing about the spline. The quantity the spline friction drives is the log decrement of the first "
        "forward whirl mode (stability_margin), the mode the coupling destabilises; it is the one to read, and "
        "negative means unstable at MCOS.")
    report.add_figure(figure_histogram(ref["stability_margin"], xlabel="log decrement of the first forward mode at MCOS",
                                       limits=[(cfg.log_decrement_minimum, f"API limit δ = {cfg.log_decrement_minimum:g}"),
                                               (0.0, "δ = 0 (onset)")]),
                      caption=f"Distribution of the first-forward-mode log decrement (stability_margin) at MCOS, "
                              f"reference point ({len(ref)} samples).")
    report.add_figure(figure_histogram(ref["min_log_decrement"], xlabel="least log decrement over all modes at MCOS",
                                       limits=[(cfg.log_decrement_minimum, f"API limit δ = {cfg.log_decrement_minimum:g}"),
                                               (0.0, "δ = 0")]),
                      caption="Distribution of the least log decrement over all modes (min_log_decrement) at MCOS, "
                              "reference point: pinned near 0 by the undamped bearing modes.")
    report.add_table(log_table, caption=f"Log-decrement rule δ ≥ {cfg.log_decrement_minimum:g} at MCOS: the "
                     "distribution (median, 5 % and 95 % points) and P(below the limit) with its Monte Carlo interval")

    # -- ranking -------------------------------------------------------------------------------------
    report.add_heading("What drives the risk")
    sens_dir = ((inputs.base_dir / cfg.sensitivity_dir).resolve() if cfg.sensitivity_dir
                else _repo_root(inputs.base_dir) / "reports" / "sensitivity")
    found = _read_sensitivity(sens_dir)
    sources = []
    sensitivity_file = None
    if found is not None:
        path, table = found
        sources.append(f"sensitivity study {_shown(path, inputs)}")
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        inputs_csv = path.parent / "inputs.csv"
        their_inputs = (", ".join(pd.read_csv(inputs_csv).iloc[:, 0].astype(str)) if inputs_csv.is_file()
                        else "see its inputs.csv")
        sensitivity_file = {"file": _shown(path, inputs), "sha256": digest}
        report.add_paragraph(
            f"From the sensitivity study ({_shown(path, inputs)}, SHA-256 {digest[:16]}…): Sobol' indices (SALib, Saltelli) of the "
            "smooth quantities the risk rests on, over that study's own input space (inputs: "
            f"{their_inputs}). The stability margin is the log decrement of the first forward mode: what moves it "
            "moves the threshold and the risk while the couplings slip; locking, which the risk below also "
            "counts, is outside that study's ranges.")
        for output, rows in table.groupby("output", sort=False):
            rows = rows.sort_values("ST", ascending=False).reset_index(drop=True)
            shown = rows[[c for c in ("parameter", "ST", "ST_conf", "S1", "S1_conf", "n_base", "n_evaluations")
                          if c in rows.columns]]
            report.add_figure(plot_sobol_total(list(rows["parameter"].astype(str)), rows["ST"],
                                               rows["ST_conf"] if "ST_conf" in rows else None,
                                               first=rows["S1"] if "S1" in rows else None,
                                               first_conf=rows["S1_conf"] if "S1_conf" in rows else None),
                              caption=f"Sobol' indices of {output} from the sensitivity study ({path.name}); error "
                                      "bars: bootstrap confidence half-widths.")
            report.add_table(shown, caption=f"Sobol' indices of {output} from the sensitivity study, ranked by the "
                                            "total index")
            headline[f"sensitivity_sobol_total_{output}"] = dict(zip(rows["parameter"].astype(str), rows["ST"]))
    if classifier is not None and sur_space.is_independent:
        from uqspline.uq.sensitivity import sobol_analysis

        t = time.perf_counter()
        result = sobol_analysis(_ClassifierModel(classifier), sur_space, "p_unstable", cfg.sobol_n_base,
                                seed=seeds["surrogate"])
        timings["sobol_s"] = time.perf_counter() - t
        idx = (result.indices["p_unstable"].reset_index(names="input").sort_values("ST", ascending=False)
               .reset_index(drop=True))
        sources.append("surrogate")
        headline["sobol_total"] = dict(zip(idx["input"], idx["ST"]))
        report.add_paragraph(
            ("No sensitivity report under " + _shown(sens_dir, inputs) + ". " if found is None else "")
            + f"Over this report's envelope, from the surrogate: Sobol' indices (SALib, Saltelli sampling with N = "
            f"{cfg.sobol_n_base}, Jansen total index, bootstrap intervals) of the classifier's P(unstable up to "
            "MCOS | inputs), with the operating settings uniform over their ranges and the uncertain inputs from "
            f"the {source.kind}. They rank what moves the probability of instability, locking included; they "
            "inherit the surrogate's error (see its validation against Monte Carlo below).")
        report.add_figure(plot_sobol_total(list(idx["input"]), idx["ST"], idx["ST_conf"], first=idx["S1"],
                                           first_conf=idx["S1_conf"]),
                          caption="Sobol' total (and first-order) indices of P(unstable up to MCOS) over the envelope, "
                                  "from the surrogate; error bars: bootstrap confidence half-widths.")
        report.add_table(idx[["input", "ST", "ST_conf", "S1", "S1_conf"]],
                         caption="Sobol' indices of P(unstable up to MCOS) over the envelope from the surrogate, ranked "
                                 "by the total index")
        key_results["strongest driver (surrogate, total Sobol' index)"] = (
            f"{idx['input'].iloc[0]} (S_T = {idx['ST'].iloc[0]:.2f}), then {idx['input'].iloc[1]} "
            f"(S_T = {idx['ST'].iloc[1]:.2f})" if len(idx) > 1 else str(idx["input"].iloc[0]))
    elif found is None:
        report.add_paragraph(f"No ranking: no sensitivity report under {_shown(sens_dir, inputs)} and no surrogate "
                             f"({sur_note or 'disabled'}).")
    ranking_source = " and ".join(sources) or "none"
    headline["ranking_source"] = ranking_source

    # -- actions ---------------------------------------------------------------------------------
    report.add_heading(f"Actions: settings that keep P(unstable) below {target:g}")
    needed = samples_needed_for_zero_failures(target, conf)
    report.add_paragraph(
        f"Target: P(unstable at any speed up to MCOS = {mcos:g} r/min) < {target:g}, shown when the one-sided "
        f"{level_txt} Clopper–Pearson upper bound is below it (uqspline.uq.risk.minimum_setting_for_target); with no "
        f"unstable sample that needs n ≥ {needed} per level, which is why levels with no instability in their first "
        "samples got more (stage 2). Each level's bound holds at its own confidence; over m levels at once the "
        f"confidence is at least 1 − m·{100 * (1 - conf):g} % (Bonferroni). Between tested levels the statement "
        "relies on the risk changing monotonically, which the table lets you check.")
    action_rows = []
    for spec in cfg.maps:
        if spec.action == "none" or spec.name not in map_tables:
            continue
        rows = ok[(ok["block"] == "map") & (ok["map"] == spec.name)].copy()
        rows["unstable_mcos"] = _unstable(rows, mcos)
        search = minimum_setting_for_target(rows, "level", "unstable_mcos", target, conf, spec.action)
        t = search.table.sort_values("setting")
        qual = t["qualifies"].to_numpy()
        band = None
        if spec.action == "smallest" and qual[-1]:
            i = len(qual) - 1
            while i > 0 and qual[i - 1]:
                i -= 1
            band = (float(t["setting"].iloc[i]), float(t["setting"].iloc[-1]))
        elif spec.action == "largest" and qual[0]:
            i = 0
            while i < len(qual) - 1 and qual[i + 1]:
                i += 1
            band = (float(t["setting"].iloc[0]), float(t["setting"].iloc[i]))
        label, scale, unit = _display(spec.parameter)
        fixed_txt = ", ".join(_fmt_setting(k, v) for k, v in spec.fixed.items())
        band_txt = "no band of tested levels meets the target"
        envelope_check = ""
        explanation = search.explanation
        lower = np.array([_count_estimate(int(k), int(n), conf).lower_one_sided for k, n in zip(t["k"], t["n"])])
        if band is None and (lower > target).all():
            best = int(np.argmin(t["p"].to_numpy()))
            e = _count_estimate(int(t["k"].iloc[best]), int(t["n"].iloc[best]), conf)
            explanation = (f"No tested level meets the target, and none could with more samples: every level's "
                           f"P(unstable) is above {target:g} with {level_txt} confidence; the lowest is at {label} = "
                           f"{t['setting'].iloc[best] * scale:g} {unit}: {e.statement()} (one-sided lower bound "
                           f"{e.lower_one_sided:.2g}).")
        if band is not None:
            band_levels = t[(t["setting"] >= band[0]) & (t["setting"] <= band[1])]
            band_txt = (f"{label} in [{band[0] * scale:g}, {band[1] * scale:g}] {unit} (tested levels "
                        f"{', '.join(f'{v * scale:g}' for v in band_levels['setting'])}; largest upper bound "
                        f"{band_levels['upper_one_sided'].max():.2g}, {int(band_levels['k'].sum())} unstable in "
                        f"{int(band_levels['n'].sum())} samples)")
            outside = t[(t["setting"] < band[0])] if spec.action == "smallest" else t[(t["setting"] > band[1])]
            if len(outside):
                nxt = outside.iloc[-1] if spec.action == "smallest" else outside.iloc[0]
                e = _count_estimate(int(nxt["k"]), int(nxt["n"]), conf)
                band_txt += (f"; the next tested level, {nxt['setting'] * scale:g} {unit}, has "
                             f"{e.statement()}")
            if len(env) and spec.parameter in cfg.envelope:
                inside = env[(env[spec.parameter] >= band[0]) & (env[spec.parameter] <= band[1])]
                if len(inside):
                    ee = _estimate_row(_unstable(inside, mcos), conf)
                    envelope_check = (f"Over the rest of the envelope (other settings uniform over their ranges): "
                                      f"{ee['statement']} among envelope samples with {label} in the band")
                    if classifier is not None:
                        cell = _surrogate_cell(classifier, sur_space, {}, cfg.surrogate_n_per_cell, seeds["surrogate"],
                                               conf, ranges={spec.parameter: band})
                        envelope_check += (f"; surrogate {cell['surrogate_p']:.2g} ({level_txt} sampling interval "
                                           f"{cell['surrogate_lower']:.2g} to {cell['surrogate_upper']:.2g})")
                    envelope_check += "."
        if search.setting is not None:
            levels = map_tables[spec.name]
            chosen = levels[np.isclose(levels["level_SI"], search.setting)]
            p_locked = float(chosen["p_locked"].iloc[0]) if len(chosen) else 0.0
            if p_locked >= 0.99:
                # stable because every coupling sticks, not because of damping: say what that rests on
                explanation += (f" At this level the rotor is stable because the couplings lock (fraction of samples "
                                f"locked {p_locked:.3g}): the action rests on the model's slip criterion "
                                f"(model.slip_criterion = {model_form.get('slip_criterion', 'constant')!r}; a coupling sticks when μT "
                                "reaches its slip threshold), not on damping; confirm that criterion on the "
                                "machine before relying on it.")
        action_rows.append({"setting": label, "direction": spec.action, "other settings": fixed_txt,
                            "chosen_level": (search.setting * scale) if search.setting is not None else math.nan,
                            "unit": unit, "band": band_txt, "explanation": explanation,
                            "over the envelope": envelope_check})
        key_results[f"action: {label}"] = (f"{label} = {search.setting * scale:g} {unit}".strip()
                                           if search.setting is not None else "none meets the target")
        headline[f"action_{spec.name}"] = {"setting": search.setting, "band": band, "explanation": explanation,
                                           "envelope": envelope_check}
    if action_rows:
        actions = pd.DataFrame(action_rows)
        for _, r in actions.iterrows():
            report.add_paragraph(f"{r['setting']} ({r['direction']} qualifying level; {r['other settings']}): "
                                 f"{r['explanation']} Band: {r['band']}. {r['over the envelope']}")
        report.add_table(actions[["setting", "direction", "chosen_level", "unit", "band"]],
                         caption=f"Actions found for the target {target:g} at {level_txt} confidence")
    else:
        report.add_paragraph("No map has an action configured (risk.maps.NAME.action).")

    # -- method and small probabilities ------------------------------------------------------------
    report.add_heading("Method, resolution and the surrogate's error")
    report.add_paragraph(
        f"Monte Carlo resolution: with n samples and no unstable one, the {level_txt} one-sided bound is "
        f"1 − (1 − {conf:g})^(1/n) ≈ {-math.log(1 - conf):.1f}/n, e.g. {3.0 / max(len(ref), 1):.1e} for the "
        f"{len(ref)} reference samples; a probability of {target:g} with ±10 % relative error would need about "
        f"{int(round(0.9 / target / 0.01)):d} samples per cell. Below that resolution the page states bounds, "
        "not zeros, and shows the surrogate beside the Monte Carlo numbers.")
    if sur_note:
        report.add_paragraph(sur_note)
    if validation:
        v = pd.DataFrame(validation)
        v["surrogate_in_mc_ci"] = (v["surrogate_p"] >= v["mc_lower"]) & (v["surrogate_p"] <= v["mc_upper"])
        inside = int(v["surrogate_in_mc_ci"].sum())
        report.add_paragraph(f"Surrogate against Monte Carlo: the surrogate's estimate lies inside the {level_txt} "
                             f"Monte Carlo interval in {inside} of {len(v)} map cells; largest |difference| "
                             f"{float((v['surrogate_p'] - v['mc_p']).abs().max()):.2g}. Where they disagree, the "
                             "Monte Carlo number is the one to trust; the surrogate's own error is not in its interval.")
        report.add_table(v, caption="Surrogate (classifier) against Monte Carlo, per map cell at MCOS")
        headline["surrogate_validation"] = {"inside": inside, "cells": len(v)}
    _insert_summary(report, summary_at, key_results)
    extra = {"seeds": seeds, "ranking_source": ranking_source, "n_reference": len(ref), "files": extra_files,
             "sensitivity_file": sensitivity_file,
             "higher_critical_speeds_rpm": higher}
    return report, headline, extra


def _quantile(q: pd.DataFrame, level: float) -> float:
    row = q[np.isclose(q["q"], level)]
    return float(row["threshold_rpm"].iloc[0]) if len(row) else math.nan


def _insert_summary(report, position: int, items: Mapping[str, Any]) -> None:
    """The key results, at the top of the page (built last, when the numbers are known)."""
    from uqspline.report.page import Report

    block = Report("summary")
    block.add_heading("Summary")
    block.add_key_values(dict(items), caption="Key results (Monte Carlo unless marked)")
    heading, values = block._blocks
    values = dataclasses.replace(values, number=0)
    report._blocks[position:position] = [heading, values]


def _add_provenance(report, cfg: RiskConfig, inputs: RiskStudyInputs, source: InputSource, runs: pd.DataFrame,
                    runner: _Runner, timings: Mapping[str, float], extra: Mapping[str, Any]) -> None:
    from uqspline.studies import _model_source_sha256

    counts = _counts(runs, runner)
    report.add_heading("Provenance")
    report.add_key_values({
        "uqspline version": __version__,
        "model source SHA-256 (physics modules)": _model_source_sha256(),
        "rig": inputs.rig.name,
        "rig content SHA-256 (after overrides)": inputs.rig.content_hash(),
        "rig file SHA-256": _sha_file(Path(inputs.rig.path)) if inputs.rig.path else "n/a",
        "study file": _shown(inputs.study_file, inputs) if inputs.study_file else "n/a",
        "study SHA-256": inputs.study_sha256 or "n/a",
        "evaluation store context SHA-256": context_hash(runner.context),
        "input source": source.kind + (f" ({_shown(source.file, inputs)}, SHA-256 {source.file_sha256})"
                                       if source.file else ""),
        "sensitivity report used for the ranking": (
            f"{extra['sensitivity_file']['file']}, SHA-256 {extra['sensitivity_file']['sha256']}"
            if extra.get("sensitivity_file") else "none"),
        "design": f"{inputs.design_method}, n = {inputs.design_n}, seed = {inputs.design_seed}",
        "seeds (envelope, critical speeds, surrogate)": ", ".join(str(extra["seeds"][k]) for k in
                                                                  ("envelope", "critical", "surrogate")),
        "rows (design points incl. repeats)": counts["rows"],
        "forward runs made now": counts["evaluated"],
        "rows reused from the store": counts["reused"],
        "repeated design points (run once)": counts["duplicates"],
        "failed evaluations": counts["failed"],
        "rows per block": ", ".join(f"{k}: {v}" for k, v in counts["by_block"].items()),
        "statuses": ", ".join(f"{k}: {v}" for k, v in counts["by_status"].items()),
        "executor": runner.executor_info.get("repr", "none started (everything reused)"),
        "wall time, evaluations (s)": round(timings.get("stage1_s", 0.0) + timings.get("stage2_s", 0.0), 2),
        "wall time, analysis and figures (s)": round(timings.get("analysis_s", 0.0), 2),
        "wall time, total before writing (s)": round(timings.get("total_s", 0.0), 2),
        "python": platform.python_version(),
        "host": platform.node(),
        "generated (UTC)": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }, caption="Provenance")


# ----------------------------------------------------------------------------------------------
# Registry entry and command line
# ----------------------------------------------------------------------------------------------
def _handler(run) -> dict[str, Any]:
    return run_risk_study(run.study, run.study.rig, run.output_dir, run.quiet, executor=run.execution)


def risk_kind():
    """The :class:`uqspline.studies.StudyKind` of ``kind = "risk"`` (for ``studies.KINDS``)."""
    from uqspline.studies import StudyKind

    return StudyKind("risk", _handler, module="uqspline.studies.kinds.risk", tables=("risk",), needs_samples=True,
                     validate=validate_risk_study, reports=True,
                     description="probabilistic instability-risk report (issue 6)")


#: Entry points of the study registry.
run, validate = _handler, validate_risk_study


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m uqspline.studies.kinds.risk STUDY.toml``: run the study through the study runner with
    ``kind = "risk"`` registered, and print its one-line summary."""
    from uqspline.studies import KINDS, StudyError, run_study, with_kind

    parser = argparse.ArgumentParser(prog="python -m uqspline.studies.kinds.risk", description=__doc__.splitlines()[0])
    parser.add_argument("study")
    parser.add_argument("--executor", choices=("serial", "processes", "dask"))
    parser.add_argument("--workers", type=int)
    parser.add_argument("--scheduler")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    try:
        run_study(args.study, executor=args.executor, workers=args.workers, scheduler=args.scheduler,
                  quiet=args.quiet, report=True, kinds=with_kind(KINDS, risk_kind()))
    except (StudyError, ValueError, FileNotFoundError) as exc:
        print(f"uqspline: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
