"""The ``[test_plan]`` table of a test-plan study: its cross-field rules and :class:`PlanConfig`.

The table's keys, types, defaults and bounds are declared in
:mod:`uqspline.studies.schema.test_plan` and read by the study loader; :func:`read_plan_config`
checks and resolves the rest — the knowledge's files (:mod:`.sources`), the candidate space (the
full factorial of the settings' levels, each test's cost), the tests the plan may use, the
headlines, the other model form, the campaign's reference tests and the friction curve — and
:func:`validate` is it, run by the loader before anything is written.
"""
from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uqspline.physics.lubrication import FULL_LUBRICATION_FLOW_L_PER_MIN
from uqspline.studies.kinds.test_plan.sources import Sources, read_alternative, read_sources
from uqspline.studies.schema import SchemaError, is_number, join
from uqspline.studies.schema.test_plan import SETTING_NAMES, TABLES
from uqspline.uq.inputs import InputSpace

__all__ = ["DEFAULT_FRICTION_CURVE", "PlanConfig", "read_plan_config", "validate"]

#: The friction curve below full lubrication (uqspline.physics.lubrication), when the study gives none:
#: Fig. 16's dry end (about 0.8) and the assumed decay flow q0 (lognormal about 0.5 L/min).
DEFAULT_FRICTION_CURVE = {
    "mu_dry": {"distribution": "triangular", "lower": 0.7, "mode": 0.8, "upper": 0.9},
    "oil_flow_decay_L_per_min": {"distribution": "lognormal", "median": 0.5, "sigma_log": 0.5},
}
_FIXED_LEVEL = {"spline_oil_flow_L_per_min": FULL_LUBRICATION_FLOW_L_PER_MIN, "sfd_supply_pressure_Pa": 0.0}


@dataclass(frozen=True, eq=False)
class PlanConfig:
    """A test-plan study, resolved.

    Attributes
    ----------
    table : ``[test_plan]`` as read by the schema.
    sources : the knowledge (:class:`~.sources.Sources`).
    tests : the candidate tests: the four settings, ``measurement_sd_rpm`` and ``cost``.
    eligible : the candidates the plan may use.
    reference : the campaign's reference tests (rows of ``tests``).
    headlines : name → headline table (with ``mcos_rpm`` resolved).
    alternative : (amplitude law, posterior path, posterior, rig note) or None.
    friction_curve : the friction-curve parameters (an :class:`InputSpace`).
    """

    table: Mapping[str, Any]
    sources: Sources
    tests: pd.DataFrame
    eligible: tuple[int, ...]
    reference: tuple[int, ...]
    headlines: Mapping[str, Mapping[str, Any]]
    alternative: tuple[str, Path, Any, str | None] | None
    friction_curve: InputSpace

    @property
    def steps(self) -> int:
        """Greedy steps needed: the budget, or the campaign's k if larger."""
        return max(int(self.table["budget"]), len(self.reference))


def _table(study: Any) -> Mapping[str, Any]:
    table = study.tables.get("test_plan")
    return TABLES["test_plan"].read({}, "test_plan") if table is None else table


def _levels(name: str, spec: Mapping[str, Any], default: float | None) -> tuple[list[float], list[float]]:
    """The levels and the cost of each, of one setting."""
    where = join("test_plan", "settings", name)
    if "levels" in spec and "range" in spec:
        raise SchemaError(where, "give levels or range, not both")
    if "points" in spec and "range" not in spec:
        raise SchemaError(join(where, "points"), "applies to a range only")
    if "levels" in spec:
        levels = [float(v) for v in spec["levels"]]
    elif "range" in spec:
        levels = list(np.linspace(*spec["range"], int(spec.get("points", 5))))
    elif default is not None:
        levels = [default]
    else:
        raise SchemaError(where, "give the levels (or a range) of the candidate tests")
    if len(set(levels)) != len(levels):
        raise SchemaError(join(where, "levels"), f"levels must be distinct, got {levels}")
    costs = [float(v) for v in spec.get("costs", [0.0] * len(levels))]
    if len(costs) != len(levels):
        raise SchemaError(join(where, "costs"), f"needs one cost per level ({len(levels)}), got {len(costs)}")
    return levels, costs


def _check_level(name: str, value: float, sources: Sources) -> None:
    where = join("test_plan", "settings", name)
    if name == "torque_Nm" and not value > 0:
        raise SchemaError(where, f"a torque must be > 0 N·m, got {value:g}")
    if name in ("spline_oil_flow_L_per_min", "sfd_supply_pressure_Pa") and value < 0:
        raise SchemaError(where, f"must be >= 0, got {value:g}")
    if name == "max_speed_rpm":
        wn, limit = sources.constants.first_critical_speed_rpm, sources.surrogate.speed_limit_rpm
        if not wn < value <= limit - 1000.0:
            raise SchemaError(where, f"a speed ceiling must lie above the first critical speed {wn:.0f} r/min and "
                                     f"1000 r/min or more below the model's speed limit {limit:g} r/min, got {value:g}")


def candidate_tests(table: Mapping[str, Any], sources: Sources) -> pd.DataFrame:
    """The candidate space: the full factorial of the settings' levels, with each test's
    ``measurement_sd_rpm`` and ``cost`` (``1 + the costs of its levels``)."""
    settings = table.get("settings") or {}
    ceiling = float(np.max(sources.data.max_tested_speed_rpm)) if sources.data is not None else 6000.0
    defaults = {**_FIXED_LEVEL, "max_speed_rpm": ceiling, "torque_Nm": None}
    columns = []
    for name in SETTING_NAMES:
        levels, costs = _levels(name, settings.get(name) or {}, defaults[name])
        for v in levels:
            _check_level(name, v, sources)
        columns.append(list(zip(levels, costs)))
    rows = []
    for combo in itertools.product(*columns):
        row = {name: level for name, (level, _) in zip(SETTING_NAMES, combo)}
        row.update(measurement_sd_rpm=float(table["measurement_sd_rpm"]), cost=1.0 + sum(c for _, c in combo))
        rows.append(row)
    return pd.DataFrame(rows)


def _eligible(tests: pd.DataFrame, table: Mapping[str, Any]) -> tuple[int, ...]:
    if not table["plan_within_calibration"]:
        return tuple(range(len(tests)))
    eligible = tuple(np.flatnonzero(tests["spline_oil_flow_L_per_min"].to_numpy() >= FULL_LUBRICATION_FLOW_L_PER_MIN))
    if not eligible:
        raise SchemaError("test_plan.settings.spline_oil_flow_L_per_min",
                          f"no candidate test is at full lubrication ({FULL_LUBRICATION_FLOW_L_PER_MIN:g} L/min), the "
                          "only tests the calibration can read back: the plan's candidate space is empty (add that "
                          "level or set plan_within_calibration = false)")
    return tuple(int(i) for i in eligible)


def _headlines(study: Any, table: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    out = {}
    for name, h in (table.get("headlines") or {}).items():
        where = join("test_plan", "headlines", name)
        h = dict(h)
        if h["quantity"] == "p_unstable":
            h.setdefault("mcos_rpm", float(study.settings.operating_speed_rpm))
            if "quantile" in h:
                raise SchemaError(join(where, "quantile"), 'applies to quantity = "threshold_rpm" only')
        elif "mcos_rpm" in h:
            raise SchemaError(join(where, "mcos_rpm"), 'applies to quantity = "p_unstable" only')
        out[str(name)] = h
    return out


def _reference(table: Mapping[str, Any], tests: pd.DataFrame) -> tuple[int, ...]:
    """The campaign's reference tests as rows of the candidate space."""
    campaign = table.get("campaign") or {}
    spec = campaign.get("reference") or {}
    if not spec or int(campaign.get("replications", 0)) == 0:
        return ()
    where = "test_plan.campaign.reference"
    lists = {}
    for name in SETTING_NAMES:
        value = spec.get(name)
        if value is None:
            raise SchemaError(join(where, name), "is missing (a number, or a list of levels)")
        values = value if isinstance(value, list) else [value]
        if not values or not all(is_number(v) for v in values):
            raise SchemaError(join(where, name), f"must be a number or a non-empty list of numbers, got {value!r}")
        lists[name] = [float(v) for v in values]
    index = {tuple(r): i for i, r in enumerate(tests.loc[:, list(SETTING_NAMES)].itertuples(index=False))}
    out = []
    for combo in itertools.product(*lists.values()):
        if combo not in index:
            shown = ", ".join(f"{n} = {v:g}" for n, v in zip(SETTING_NAMES, combo))
            raise SchemaError(where, f"the reference test ({shown}) is not in the candidate space: add its levels "
                                     "to [test_plan.settings]")
        out.append(index[combo])
    return tuple(out)


def _friction_curve(table: Mapping[str, Any]) -> InputSpace:
    given = dict(table.get("friction_curve") or {})
    unknown = sorted(set(given) - set(DEFAULT_FRICTION_CURVE))
    if unknown:
        raise SchemaError(join("test_plan", "friction_curve", unknown[0]),
                          f"unknown parameter (known: {', '.join(DEFAULT_FRICTION_CURVE)})")
    try:
        return InputSpace.from_dict({**DEFAULT_FRICTION_CURVE, **given})
    except ValueError as exc:
        raise SchemaError("test_plan.friction_curve", str(exc)) from None


def _check_campaign(table: Mapping[str, Any], reference: Sequence[int], eligible: Sequence[int]) -> None:
    campaign = table.get("campaign") or {}
    if int(campaign.get("replications", 0)) > 0 and not reference:
        raise SchemaError("test_plan.campaign.reference", "is missing: the campaign compares the plan with reference "
                                                          "tests (the paper's matrix)")
    if reference and len(reference) > len(eligible):
        raise SchemaError("test_plan.campaign.reference", f"{len(reference)} reference tests, but only "
                                                          f"{len(eligible)} candidates the plan may use")


def read_plan_config(study: Any) -> PlanConfig:
    """Check and resolve the ``[test_plan]`` table of ``study`` (module docstring)."""
    table = _table(study)
    sources = read_sources(study, table)
    tests = candidate_tests(table, sources)
    eligible = _eligible(tests, table)
    reference = _reference(table, tests)
    _check_campaign(table, reference, eligible)
    if int(table["budget"]) > len(eligible) and not table["allow_repeats"]:
        raise SchemaError("test_plan.budget", f"{table['budget']} tests without repeats, but only {len(eligible)} "
                                              "candidates the plan may use")
    return PlanConfig(table, sources, tests, eligible, reference, _headlines(study, table),
                          read_alternative(study, table, sources.constants), _friction_curve(table))


def validate(study: Any) -> None:
    """Everything :func:`read_plan_config` checks, before anything is written."""
    read_plan_config(study)
