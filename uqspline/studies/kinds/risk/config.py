"""The ``[risk]`` table of a risk study: its cross-field rules and the :class:`RiskConfig` built from it.

The table's keys, types, defaults and bounds are declared in :mod:`uqspline.studies.schema.risk`
and read by the study loader; :func:`validate` checks what needs the rig, the ``[settings]``,
``[overrides]`` and ``[inputs]``, or other keys of the table, and :func:`risk_config` resolves the
table against the study (reference values, derived defaults). Format: ``docs/risk_report.md``.
"""
from __future__ import annotations

import types
from collections.abc import Mapping
from typing import Any

import numpy as np

from uqspline.forward import ParameterMap
from uqspline.physics.lubrication import LUBRICATION_INPUTS
from uqspline.rig import RigError, expand_name
from uqspline.studies.guards import check_design_size
from uqspline.studies.schema import SchemaError, join
from uqspline.studies.schema.risk import TABLES
from uqspline.uq.inputs import InputSpace
from uqspline.uq.risk import samples_needed_for_zero_failures
from uqspline.uq.risk.config import MapSpec, RiskConfig

__all__ = ["risk_config", "risk_table", "validate"]


def risk_table(study: Any) -> Mapping[str, Any]:
    """The study's ``[risk]`` table as read by its schema (defaults filled in)."""
    table = study.tables.get("risk")
    return TABLES["risk"].read({}, "risk") if table is None else table


def _maps(table: Mapping[str, Any]) -> Mapping[str, Mapping[str, Any]]:
    return table.get("maps") or {}


def _is_parameter(rig: Any, name: str) -> bool:
    if name in LUBRICATION_INPUTS:
        return True
    try:
        ParameterMap.for_columns(rig, [name])
    except RigError:
        return False
    return True


def _check_setting(study: Any, name: str, value: float, where: str) -> None:
    """A value of an operating setting that the rig (or the oil-flow curve) refuses is an error
    now, not a failed row later."""
    if name in LUBRICATION_INPUTS:
        if not value >= 0:
            raise SchemaError(where, f"{name} must be >= 0, got {value:g}")
        return
    try:
        study.rig.with_overrides({name: value})
    except (RigError, ValueError, TypeError) as exc:
        raise SchemaError(where, f"the rig refuses {name} = {value:g}: {exc}") from None


def _reference_value(study: Any, name: str, where: str) -> float:
    """The reference value of an operating setting: its [overrides] value, else the rig's."""
    if name in study.overrides:
        value = study.overrides[name]
    elif name in LUBRICATION_INPUTS:
        raise SchemaError(where, f"{name} has no value in the rig; give its reference value in [overrides]")
    else:
        value = study.rig.get(expand_name(study.rig.data, name)[0])
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SchemaError(where, f"{name} must be a number to vary it, got {value!r}")
    return float(value)


def _varied_settings(table: Mapping[str, Any]) -> dict[str, str]:
    """The operating settings [risk] varies, each with the key that names it first (for messages)."""
    named = {str(k): join("risk", "envelope", k) for k in table["envelope"]}
    for name, spec in _maps(table).items():
        named.setdefault(str(spec.get("parameter") or name), join("risk", "maps", name, "parameter"))
        for key in spec.get("fixed") or {}:
            named.setdefault(str(key), join("risk", "maps", name, "fixed", key))
    return named


def _reference(study: Any, table: Mapping[str, Any]) -> dict[str, float]:
    return {key: _reference_value(study, key, where) for key, where in _varied_settings(table).items()}


def _map_sizes(study: Any, table: Mapping[str, Any], spec: Mapping[str, Any]) -> tuple[int, int]:
    """Samples per level ``n`` and stage-2 samples ``confirm_n`` of a map (given or derived)."""
    n = spec.get("n")
    n = min(int(study.design.n), 512) if n is None else int(n)
    confirm_n = spec.get("confirm_n")
    if confirm_n is None:
        confirm_n = 0
        if spec.get("action", "none") != "none":
            confirm_n = samples_needed_for_zero_failures(table["target"], table["confidence"])
            if study.design.method in ("sobol", "halton"):
                confirm_n = 1 << (confirm_n - 1).bit_length()  # keep the Sobol' balance
    return n, int(confirm_n)


# ----------------------------------------------------------------------------------------------
# Cross-field rules
# ----------------------------------------------------------------------------------------------
def _check_study(study: Any) -> None:
    if study.inputs is None:
        raise SchemaError("inputs", "a risk study needs [inputs.NAME] tables (the prior of the uncertain inputs)")
    if study.test_points is not None:
        raise SchemaError("test_points", "a risk study takes its settings from [risk] (reference, maps, envelope), "
                                         "not from a test matrix")


def _check_speeds(study: Any, table: Mapping[str, Any]) -> None:
    mcos = float(study.settings.operating_speed_rpm)
    if table["min_operating_speed_rpm"] > mcos:
        raise SchemaError("risk.min_operating_speed_rpm", "must be <= the maximum continuous operating speed "
                          f"(settings.operating_speed_rpm = {mcos:g} r/min), got {table['min_operating_speed_rpm']:g}")
    lo, hi = study.settings.speed_range_rpm
    for key in ("speeds_rpm", "map_speeds_rpm"):
        for v in table.get(key) or ():
            if not lo <= v <= hi:
                raise SchemaError(join("risk", key), f"every speed must lie in the analysed range [{lo:g}, {hi:g}] "
                                                     f"r/min, got {v!r}")


def _check_envelope(study: Any, table: Mapping[str, Any]) -> None:
    envelope = table["envelope"]
    for key, rng in envelope.items():
        for value in rng:
            _check_setting(study, str(key), float(value), join("risk", "envelope", key))
    if table.get("envelope_n") and not envelope:
        raise SchemaError("risk.envelope_n", f"needs risk.envelope ranges to sample, got {table['envelope_n']}")


def _check_varied_settings(study: Any, table: Mapping[str, Any]) -> None:
    envelope = table["envelope"]
    uncertain = set(study.inputs.names)
    for key, where in _varied_settings(table).items():
        if not _is_parameter(study.rig, key):
            raise SchemaError(where, f"unknown parameter name {key!r} (a forward parameter, a dotted rig path or a "
                                     "lubrication input)")
        if key in uncertain:
            raise SchemaError(where, f"{key!r} is an uncertain input of [inputs]; an operating setting that [risk] "
                                     "varies takes its reference value from [overrides] (or the rig)")
        reference = _reference_value(study, key, where)
        if envelope and key not in envelope:
            raise SchemaError(join("risk", "envelope", key), "is required: with an envelope, every setting [risk] "
                              "varies needs its range (the surrogate and the envelope samples vary it)")
        if key in envelope and not envelope[key][0] <= reference <= envelope[key][1]:
            raise SchemaError(join("risk", "envelope", key), f"{list(envelope[key])} excludes the reference value "
                                                             f"{reference:g} (from [overrides] or the rig)")


def _check_map(study: Any, table: Mapping[str, Any], name: str, spec: Mapping[str, Any],
               reference: Mapping[str, float]) -> None:
    envelope = table["envelope"]
    w = join("risk", "maps", name)
    parameter = str(spec.get("parameter") or name)
    for value in sorted(set(spec["levels"])):
        _check_setting(study, parameter, value, f"{w}.levels")
    if parameter in envelope:
        a, b = envelope[parameter]
        bad = [v for v in sorted(set(spec["levels"])) if not a <= v <= b]
        if bad:
            raise SchemaError(f"{w}.levels", f"{bad[0]:g} lies outside risk.envelope.{parameter} [{a:g}, {b:g}]")
    fixed = {**reference, **(spec.get("fixed") or {})}
    fixed.pop(parameter)
    for key, value in fixed.items():
        _check_setting(study, key, value, f"{w}.fixed.{key}")
        if key in envelope and not envelope[key][0] <= value <= envelope[key][1]:
            raise SchemaError(f"{w}.fixed.{key}", f"{value:g} lies outside risk.envelope.{key} {list(envelope[key])}")
    n, confirm_n = _map_sizes(study, table, spec)
    if confirm_n and confirm_n <= n:
        raise SchemaError(f"{w}.confirm_n", f"must exceed {w}.n = {n} (or be 0), got {confirm_n}")


def _critical_space(table: Mapping[str, Any]) -> InputSpace | None:
    inputs = table["critical_speeds"].get("inputs")
    if not inputs:
        return None
    try:
        return InputSpace.from_dict(inputs)
    except ValueError as exc:
        raise SchemaError("risk.critical_speeds.inputs", str(exc)) from None


def _check_critical(study: Any, table: Mapping[str, Any], reference: Mapping[str, float]) -> None:
    critical = table["critical_speeds"]
    for key in critical.get("inputs") or {}:
        where = join("risk", "critical_speeds", "inputs", key)
        if key in study.inputs.names or key in study.overrides or key in reference:
            raise SchemaError(where, "already set elsewhere in the study")
        if not _is_parameter(study.rig, key):
            raise SchemaError(where, "unknown parameter name")
    space = _critical_space(table)
    if critical.get("n") and space is None:
        raise SchemaError("risk.critical_speeds.n", f"needs risk.critical_speeds.inputs (structural inputs), "
                                                    f"got {critical['n']}")
    mcos = float(study.settings.operating_speed_rpm)
    modes = critical.get("modes_up_to_rpm")
    if modes is not None and modes < mcos:
        raise SchemaError("risk.critical_speeds.modes_up_to_rpm", f"must be >= {mcos:g} (MCOS), got {modes!r}")


def _check_posterior_variables(study: Any, table: Mapping[str, Any]) -> None:
    for key in table["posterior_variables"]:
        if key not in study.inputs.names:
            raise SchemaError(join("risk", "posterior_variables", key), "not an [inputs] name")


def validate(study: Any) -> None:
    """The cross-field rules of the ``[risk]`` table (:class:`SchemaError` at the key concerned)."""
    _check_study(study)
    table = risk_table(study)
    _check_speeds(study, table)
    _check_envelope(study, table)
    _check_varied_settings(study, table)
    reference = _reference(study, table)
    for name, spec in _maps(table).items():
        _check_map(study, table, str(name), spec, reference)
    _check_critical(study, table, reference)
    _check_posterior_variables(study, table)
    _check_size(study)


def _check_size(study: Any) -> None:
    """Every block of the design (and the largest possible confirmation stage) fits in memory."""
    cfg = risk_config(study)
    rows = int(study.design.n) + cfg.envelope_n + cfg.critical_n
    rows += sum(len(m.levels) * (m.n + m.confirm_n) for m in cfg.maps)
    try:
        check_design_size(rows, len(study.inputs.names) + 20, "risk")
    except ValueError as exc:
        raise SchemaError("risk", str(exc).partition(": ")[2]) from None


# ----------------------------------------------------------------------------------------------
# The resolved table
# ----------------------------------------------------------------------------------------------
def _speeds(study: Any, table: Mapping[str, Any]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Speeds of P(unstable) against speed, and of the maps (MCOS and the minimum operating
    speed always included)."""
    lo, hi = study.settings.speed_range_rpm
    mcos = float(study.settings.operating_speed_rpm)
    n_min = table["min_operating_speed_rpm"]
    if table.get("speeds_rpm") is not None:
        speeds = tuple(sorted(set(table["speeds_rpm"])))
    else:
        speeds = tuple(np.unique(np.r_[np.arange(lo, hi + 1e-9, table["speed_step_rpm"]), hi]).tolist())
    speeds = tuple(sorted(set(speeds) | {mcos, n_min} if n_min >= lo else set(speeds) | {mcos}))
    map_speeds = (tuple(sorted(set(table["map_speeds_rpm"]))) if table.get("map_speeds_rpm") is not None
                  else tuple(np.linspace(lo, hi, 10).round(6).tolist()))
    return speeds, tuple(sorted(set(map_speeds) | {mcos}))


def _map_spec(study: Any, table: Mapping[str, Any], name: str, spec: Mapping[str, Any],
              reference: Mapping[str, float]) -> MapSpec:
    parameter = str(spec.get("parameter") or name)
    fixed = {**reference, **(spec.get("fixed") or {})}
    fixed.pop(parameter)
    n, confirm_n = _map_sizes(study, table, spec)
    return MapSpec(str(name), parameter, tuple(sorted(set(spec["levels"]))), n, types.MappingProxyType(fixed),
                   spec.get("action", "none"), confirm_n)


def risk_config(study: Any) -> RiskConfig:
    """The study's ``[risk]`` table resolved against the study (checked by :func:`validate`)."""
    table = risk_table(study)
    mcos = float(study.settings.operating_speed_rpm)
    speeds, map_speeds = _speeds(study, table)
    envelope = {str(k): (float(a), float(b)) for k, (a, b) in table["envelope"].items()}
    reference = _reference(study, table)
    critical, surrogate = table["critical_speeds"], table["surrogate"]
    critical_space = _critical_space(table)
    envelope_n, critical_n = table.get("envelope_n"), critical.get("n")
    return RiskConfig(
        max_continuous_speed_rpm=mcos, min_operating_speed_rpm=table["min_operating_speed_rpm"],
        target=table["target"], confidence=table["confidence"], speeds_rpm=speeds, map_speeds_rpm=map_speeds,
        reference=types.MappingProxyType(reference), envelope=types.MappingProxyType(envelope),
        envelope_n=(1024 if envelope else 0) if envelope_n is None else int(envelope_n),
        maps=tuple(_map_spec(study, table, str(name), spec, reference) for name, spec in _maps(table).items()),
        critical_space=critical_space,
        critical_n=(128 if critical_space is not None else 0) if critical_n is None else int(critical_n),
        critical_modes_up_to_rpm=(3.0 * mcos if critical.get("modes_up_to_rpm") is None
                                  else float(critical["modes_up_to_rpm"])),
        log_decrement_minimum=table["log_decrement_minimum"], margin_percentile=table["margin_percentile"],
        quantile_levels=tuple(float(q) for q in table["quantile_levels"]), surrogate=surrogate["enabled"],
        surrogate_degree=surrogate["degree"], surrogate_n_per_cell=surrogate["n_per_cell"],
        sobol_n_base=surrogate["sobol_n_base"], surrogate_max_training_runs=surrogate["max_training_runs"],
        surrogate_cv=surrogate["cv"], input_source=table["input_source"], posterior_file=table.get("posterior_file"),
        posterior_variables=types.MappingProxyType(dict(table["posterior_variables"])),
        sensitivity_dir=table.get("sensitivity_dir"))
