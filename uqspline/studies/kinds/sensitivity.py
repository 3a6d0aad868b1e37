"""Sensitivity and surrogate studies of the forward model (``kind = "sensitivity"`` and
``kind = "surrogate"``; format and decisions in ``docs/sensitivity.md``).

A study is the parsed study TOML (``[study]``, ``[settings]``, ``[overrides]``,
``[inputs.NAME]``, ``[design]``, plus the kind's own ``[sensitivity]`` / ``[surrogate]``
tables). :func:`run_sensitivity_study` evaluates, through :func:`uqspline.studies.evaluate.evaluate`
and one :class:`~uqspline.studies.store.EvaluationStore` at ``<out_dir>/store.sqlite`` (so a killed or
repeated run reuses every stored evaluation):

* a Saltelli design of ``n_base`` base points: Sobol' first and total indices with bootstrap
  CIs (:func:`uqspline.uq.sensitivity.sobol_analysis`) and their convergence over the nested
  prefixes of the same design (:func:`~uqspline.uq.sensitivity.sobol_convergence`);
* Morris trajectories (:func:`~uqspline.uq.sensitivity.morris_screening`);
* the space-filling ``[design]``: PAWN indices (given data; accepts the censored threshold
  speed as reported), the training set of the polynomial chaos surrogates and of the status
  classifiers;
* a held-out validation design: R², RMSE / sd and worst error of every surrogate.

:func:`run_surrogate_study` does the last two only. What this module adds to the libraries is
plumbing and honesty: outputs that the forward function censors (the threshold speed) are
refused by Sobol'/Morris at validation time, and by the polynomial chaos when censored rows
occur; the stability margin is refused by the polynomial chaos where a coupling locks (its
friction terms vanish there: a jump); a failed evaluation is never handed to SALib or chaospy
(the ``failed`` policy of :mod:`uqspline.uq.sensitivity`), every failure is written to
``failures.csv``, and every refusal is recorded with its reason instead of a number. The
probability of instability or locking comes from Monte Carlo on the surrogate of the smooth
margin and from classifiers of the status, each beside the plain frequency in the model runs.
"""
from __future__ import annotations

import argparse
import functools
import hashlib
import json
import math
import os
import re
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import scipy.stats

from uqspline.util.atomic import atomic_write_dataframe, atomic_write_json, atomic_write_text
from uqspline.uq.designs import SPACE_METHODS, space_design
from uqspline.forward import ParameterMap, forward
from uqspline.uq.inputs import DEFAULT_PHYSICAL_BOUNDS, InputSpace
from uqspline.physics.lubrication import LUBRICATION_BOUNDS, LUBRICATION_INPUTS, friction_from_inputs
from uqspline.rig import Rig, RigError, load_rig
from uqspline.studies.store import FAILED, EvaluationStore, evaluation_keys

__all__ = [
    "CENSORED_OUTPUTS",
    "ConfigError",
    "OUTPUT_MEANINGS",
    "SMOOTH_OUTPUTS",
    "StudyConfig",
    "StudyResult",
    "SurrogateOutcome",
    "handle_study",
    "main",
    "parse_config",
    "pawn_noise_level",
    "plot_index_comparison",
    "plot_morris",
    "run_sensitivity_study",
    "run_surrogate_study",
    "study_kinds",
    "validate_study",
]

#: Forward outputs that are a value of the same quantity in every non-failed status.
SMOOTH_OUTPUTS = (
    "stability_margin", "first_critical_speed_rpm", "min_log_decrement",
    "growth_rate_at_operating_1_per_s", "friction_torque_ratio", "sfd_damping_N_s_per_m",
)
#: Forward outputs that are censored where the rotor is stable in the range or locked: the
#: threshold is then reported as the top of the range, the whirl ratio is that of another mode.
CENSORED_OUTPUTS = ("threshold_speed_rpm", "whirl_ratio")
CENSORING = ("stable_in_range", "locked")
#: Statuses in which an output leaves the smooth branch that a polynomial may follow (default
#: of ``[surrogate.censored_statuses]``). The margin and the growth rate jump where every
#: coupling locks: CL = CA = 0 there (uqspline.physics.spline.friction_coefficients).
DEFAULT_SURROGATE_CENSORING: Mapping[str, tuple[str, ...]] = {
    "threshold_speed_rpm": CENSORING,
    "whirl_ratio": CENSORING,
    "stability_margin": ("locked",),
    "growth_rate_at_operating_1_per_s": ("locked",),
    "min_log_decrement": ("locked",),
}
#: What each output means (written into summary.md).
OUTPUT_MEANINGS: Mapping[str, str] = {
    "stability_margin": "logarithmic decrement of the first forward whirl mode at the operating speed; "
    "< 0: unstable there. Smooth in the inputs while the couplings slip; it jumps up where a coupling "
    "locks (the friction terms vanish), so a polynomial is refused across locked samples.",
    "first_critical_speed_rpm": "speed (r/min) where the first forward whirl frequency equals the running "
    "speed; set by the structure alone (bearing and spline stiffness, masses), not by mu, T or the "
    "damping (paper §3.1).",
    "threshold_speed_rpm": "lowest speed of the analysed range with a positive real part (r/min); censored, "
    "i.e. reported as the top of the range, where the rotor is stable in the range or locked. Never "
    "given to Sobol'/Morris nor fitted by a polynomial; PAWN describes the reported value.",
    "min_log_decrement": "smallest logarithmic decrement of all modes at the operating speed.",
    "growth_rate_at_operating_1_per_s": "largest real part of the eigenvalues at the operating speed (1/s).",
    "friction_torque_ratio": "gamma = mu T / slip threshold (largest over the couplings); >= 1: locked.",
    "sfd_damping_N_s_per_m": "SFD damping the sample ran with (N s/m), Eqs. 73-74.",
    "whirl_ratio": "whirl frequency / running speed of the unstable mode at the threshold; censored like "
    "the threshold.",
}
from uqspline.studies.store import STATUSES  # the one definition of the status values  # noqa: E402
STATUS_MEANINGS = {
    "ok": "a threshold speed of instability lies in the analysed range",
    "stable_in_range": "stable over the whole analysed range while slipping",
    "locked": "stable because every coupling sticks (gamma >= 1) over the whole range",
    "failed": "the evaluation failed (message says why)",
}
#: Indices below this count as zero when SALib's and the polynomial chaos's are compared.
ZERO_INDEX = 1e-3
FIT_METHODS = ("lstsq", "lars", "omp")
GERMS = ("native", "uniform", "normal")
FAILED_POLICIES = ("raise", "drop")
STORE_FILE = "store.sqlite"

_STUDY_TABLES = ("study", "settings", "overrides", "inputs", "correlation", "design", "test_points",
                 "test_matrix", "execution")
_SENSITIVITY_KEYS = ("outputs", "n_base", "convergence_n", "num_resamples", "conf_level", "second_order",
                     "failed", "max_failed_fraction", "seed", "morris", "pawn")
_MORRIS_KEYS = ("trajectories", "levels", "outputs")
_PAWN_KEYS = ("outputs", "slides")
_SURROGATE_KEYS = ("outputs", "degree", "fit_method", "q", "cv", "germ", "validation_n", "validation_method",
                   "target_relative_rmse", "failed", "censored_statuses", "probability")
_PROBABILITY_KEYS = ("below", "events", "n", "classifier_degree", "conf_level")
_DESIGN_KEYS = ("method", "n", "seed", "optimization", "strength", "scramble", "common_samples")


class ConfigError(ValueError):
    """A study table is invalid; the message starts with the dotted key and names the value.

    ``key`` is that dotted key (``sensitivity.n_base``, ``inputs."bearings.b1.stiffness_N_per_m"``),
    for a runner that reports the line of the file.
    """

    @property
    def key(self) -> str:
        match = re.match(r'^\[?((?:[A-Za-z0-9_]+|"[^"]+")(?:\.(?:[A-Za-z0-9_]+|"[^"]+"))*)', str(self))
        return match.group(1) if match else ""


# ----------------------------------------------------------------------------------------------
# The configuration
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SobolSpec:
    """``[sensitivity]``: Saltelli base size ``n_base`` (N (D + 2) runs), convergence prefixes,
    bootstrap settings, second-order indices."""

    outputs: tuple[str, ...]
    n_base: int
    convergence_n: tuple[int, ...]
    num_resamples: int = 100
    conf_level: float = 0.95
    second_order: bool = False
    seed: int = 0


@dataclass(frozen=True)
class MorrisSpec:
    """``[sensitivity.morris]``: ``trajectories`` r ((D + 1) r runs) on ``levels`` grid levels."""

    outputs: tuple[str, ...]
    trajectories: int
    levels: int = 4
    seed: int = 0


@dataclass(frozen=True)
class PawnSpec:
    """``[sensitivity.pawn]``: PAWN on the ``[design]`` points with ``slides`` conditioning slices."""

    outputs: tuple[str, ...]
    slides: int = 10


@dataclass(frozen=True)
class ProbabilitySpec:
    """``[surrogate.probability]``: P(output < value) by Monte Carlo on the surrogate
    (``below``), P(status in event) by classifiers (``events``)."""

    below: Mapping[str, float]
    events: tuple[tuple[str, ...], ...]
    n: int = 2**14
    classifier_degree: int = 2
    conf_level: float = 0.95


@dataclass(frozen=True)
class SurrogateSpec:
    """``[surrogate]``: polynomial chaos per output, trained on ``[design]``, validated on a
    held-out design of ``validation_n`` points."""

    outputs: tuple[str, ...]
    degree: tuple[int, ...]
    fit_method: str
    q: float
    cv: str | int
    germ: str
    validation_n: int
    validation_method: str
    target_relative_rmse: float
    failed: str
    censored_statuses: Mapping[str, tuple[str, ...]]
    probability: ProbabilitySpec
    seed: int = 0


@dataclass(frozen=True)
class DesignSpec:
    """``[design]``: the space-filling design (PAWN, surrogate training, classifiers)."""

    method: str
    n: int | None
    seed: int
    options: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class StudyConfig:
    """A validated sensitivity or surrogate study (see :func:`parse_config`).

    ``rig`` is the rig after the study's ``[overrides]``; ``forward_options`` are the keyword
    arguments of :func:`uqspline.forward.forward` from ``[settings]``; ``lubrication`` holds the
    fixed lubrication inputs of ``[overrides]`` (turned into μ with the sampled ones).
    """

    name: str
    kind: str
    rig: Rig
    space: InputSpace
    settings: Any  # uqspline.studies.AnalysisSettings
    design: DesignSpec
    failed: str
    max_failed_fraction: float
    sobol: SobolSpec | None
    morris: MorrisSpec | None
    pawn: PawnSpec | None
    surrogate: SurrogateSpec | None
    lubrication: Mapping[str, float] = field(default_factory=dict)

    @property
    def forward_options(self) -> dict[str, Any]:
        s = self.settings
        return {"operating_speed_rpm": s.operating_speed_rpm, "speed_range_rpm": s.speed_range_rpm,
                "reduced": s.reduced}


def _where(*parts: str) -> str:
    return ".".join(f'"{p}"' if "." in p else p for p in parts)


def _table(config: Mapping, key: str, required: bool = False, why: str = "") -> dict:
    if key not in config:
        if required:
            raise ConfigError(f"[{key}] is missing{why}")
        return {}
    value = config[key]
    if not isinstance(value, Mapping):
        raise ConfigError(f"{key} must be a table, got {value!r}")
    return dict(value)


def _known(table: Mapping, path: str, allowed: Sequence[str]) -> None:
    for key in table:
        if key not in allowed:
            raise ConfigError(f"{path}.{key}: unknown key (known in [{path}]: {', '.join(allowed)})")


def _int(table: Mapping, key: str, path: str, default: Any = None, *, minimum: int = 1,
         power_of_two: bool = False, required: bool = False) -> Any:
    if key not in table:
        if required:
            raise ConfigError(f"{path}.{key} is missing")
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise ConfigError(f"{path}.{key} must be an integer >= {minimum}, got {v!r}")
    if power_of_two and v & (v - 1):
        raise ConfigError(f"{path}.{key} must be a power of 2 (the balance properties of Sobol' points "
                          f"need it), got {v!r}")
    return int(v)


def _number(table: Mapping, key: str, path: str, default: float, *, low: float, high: float,
            open_low: bool = True) -> float:
    if key not in table:
        return default
    v = table[key]
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if not ok or not ((low < v if open_low else low <= v) and v <= high):
        bracket = "(" if open_low else "["
        raise ConfigError(f"{path}.{key} must be a number in {bracket}{low:g}, {high:g}], got {v!r}")
    return float(v)


def _choice(table: Mapping, key: str, path: str, default: str, choices: Sequence[str]) -> str:
    v = table.get(key, default)
    if v not in choices:
        raise ConfigError(f"{path}.{key} must be one of {', '.join(map(repr, choices))}, got {v!r}")
    return v


def _bool(table: Mapping, key: str, path: str, default: bool) -> bool:
    v = table.get(key, default)
    if not isinstance(v, bool):
        raise ConfigError(f"{path}.{key} must be true or false, got {v!r}")
    return v


def _names(table: Mapping, key: str, path: str, default: Sequence[str] | None) -> tuple[str, ...]:
    if key not in table:
        if default is None:
            raise ConfigError(f"{path}.{key} is missing (a list of forward outputs, e.g. [\"stability_margin\"])")
        return tuple(default)
    v = table[key]
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v) or len(set(v)) != len(v):
        raise ConfigError(f"{path}.{key} must be a non-empty list of distinct output names, got {v!r}")
    for name in v:
        if name not in SMOOTH_OUTPUTS + CENSORED_OUTPUTS:
            raise ConfigError(f"{path}.{key}: {name!r} is not a numeric forward output "
                              f"({', '.join(SMOOTH_OUTPUTS + CENSORED_OUTPUTS)})")
    return tuple(v)


def _uncensored(outputs: Sequence[str], path: str, what: str) -> None:
    for name in outputs:
        if name in CENSORED_OUTPUTS:
            raise ConfigError(
                f"{path}: {name!r} is censored where the rotor is stable in the range or locked (the forward "
                f"function reports the top of the range there): {what} needs its value everywhere. Analyse "
                "stability_margin (smooth), or list it under [sensitivity.pawn] outputs (CDF-based)."
            )


def _derived_seed(seed: int, label: str) -> int:
    """A 32-bit seed of one stage, fixed by the study seed and the stage's name."""
    return int.from_bytes(hashlib.sha256(f"uqspline-sensitivity:{seed}:{label}".encode()).digest()[:4], "big")


def _flat_inputs(raw: Mapping, prefix: str = "") -> dict[str, Any]:
    """``[inputs.a.b]`` (nested) and ``[inputs."a.b"]`` (quoted) are the same input."""
    out: dict[str, Any] = {}
    for key, value in raw.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and "distribution" not in value:
            out.update(_flat_inputs(value, f"{name}."))
        else:
            out[name] = value
    return out


def _settings(config: Mapping, rig: Rig):
    from uqspline.studies import AnalysisSettings  # the runner's own type: the store context is the same

    table = _table(config, "settings")
    _known(table, "settings", ("speed_range_rpm", "operating_speed_rpm", "reduced"))
    op = rig.data["operating"]
    rng = table.get("speed_range_rpm", op["speed_range_rpm"])
    if not (isinstance(rng, (list, tuple)) and len(rng) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in rng)
            and 0 <= rng[0] < rng[1]):
        raise ConfigError(f"settings.speed_range_rpm must be [low, high] r/min with 0 <= low < high, got {rng!r}")
    rng = (float(rng[0]), float(rng[1]))
    default_speed = float(op.get("max_operating_speed_rpm", rng[1]))
    speed = table.get("operating_speed_rpm", default_speed)
    if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not rng[0] <= speed <= rng[1]:
        raise ConfigError(f"settings.operating_speed_rpm must lie in the speed range {list(rng)}, got {speed!r}")
    return AnalysisSettings(rng, float(speed), _bool(table, "reduced", "settings", True))


def _overrides(config: Mapping, rig: Rig) -> tuple[Rig, dict[str, float]]:
    table = _table(config, "overrides")
    flat = _flat_inputs(table)
    rig_values, lubrication = {}, {}
    for key, value in flat.items():
        # As the study runner does: numbers become floats (the rig hash then matches its rig).
        v = value if isinstance(value, (bool, str)) else float(value)
        (lubrication if key in LUBRICATION_INPUTS else rig_values)[key] = v
    try:
        return (rig.with_overrides(rig_values) if rig_values else rig), lubrication
    except (RigError, ValueError, TypeError, KeyError) as exc:
        raise ConfigError(f"overrides: {exc}") from None


def _space(config: Mapping, rig: Rig, lubrication: Mapping[str, float]) -> InputSpace:
    raw = _table(config, "inputs", required=True, why=": a sensitivity or surrogate study needs "
                 "[inputs.NAME] tables")
    specs = _flat_inputs(raw)
    try:
        space = InputSpace.from_dict(specs, config.get("correlation"),
                                     physical_bounds={**DEFAULT_PHYSICAL_BOUNDS, **LUBRICATION_BOUNDS})
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"inputs: {exc}") from None
    rig_names = [n for n in space.names if n not in LUBRICATION_INPUTS]
    lub = [n for n in space.names if n in LUBRICATION_INPUTS] + list(lubrication)
    if lub and "spline_oil_flow_L_per_min" not in lub:
        raise ConfigError(f"inputs.{lub[0]}: the lubrication inputs need spline_oil_flow_L_per_min")
    if lub and "mu" in space.names:
        raise ConfigError("inputs.mu: mu is computed from spline_oil_flow_L_per_min (uqspline.physics.lubrication); "
                          "give one of the two")
    for name in rig_names:
        try:
            ParameterMap.for_columns(rig, [name])
        except RigError as exc:
            raise ConfigError(f"{_where('inputs', name)}: {exc}") from None
        lo, hi = space[name].support
        for end in (lo, hi):
            if math.isfinite(end):
                try:
                    rig.with_overrides({name: float(end)})
                except (RigError, ValueError, TypeError) as exc:
                    raise ConfigError(f"{_where('inputs', name)}: its support [{lo}, {hi}] leaves the values "
                                      f"the rig accepts: {exc}") from None
    return space


def _design(config: Mapping, name: str, needed: bool) -> DesignSpec:
    from uqspline.studies import default_seed  # the runner's default: the same seed from the same name

    table = _table(config, "design")
    _known(table, "design", _DESIGN_KEYS)
    method = _choice(table, "method", "design", "lhs", SPACE_METHODS)
    n = _int(table, "n", "design", required=needed)
    seed = _int(table, "seed", "design", default_seed(name), minimum=0)
    options = {k: table[k] for k in ("optimization", "strength", "scramble") if k in table}
    allowed = {"optimization": ("lhs", ("random-cd", "lloyd")), "strength": ("lhs", (1, 2)),
               "scramble": (("sobol", "halton"), (True, False))}
    for key, value in options.items():
        methods, values = allowed[key]
        if method not in methods:
            raise ConfigError(f"design.{key} applies to method(s) {methods!r} only, got method {method!r}")
        if value not in values or isinstance(value, bool) != isinstance(values[0], bool):
            raise ConfigError(f"design.{key} must be one of {list(values)}, got {value!r}")
    return DesignSpec(method, n, seed, options)


def _sobol_spec(table: Mapping, seed: int, space: InputSpace) -> SobolSpec:
    path = "sensitivity"
    outputs = _names(table, "outputs", path, None)
    _uncensored(outputs, f"{path}.outputs", "Sobol' analysis")
    n_base = _int(table, "n_base", path, required=True, minimum=4, power_of_two=True)
    conv = table.get("convergence_n", [n for n in (32, 64, 128, 256, 512, 1024, 2048) if n < n_base])
    if not isinstance(conv, list) or not all(isinstance(n, int) and not isinstance(n, bool) for n in conv):
        raise ConfigError(f"{path}.convergence_n must be a list of integers, got {conv!r}")
    for n in conv:
        if n < 4 or n & (n - 1) or n > n_base:
            raise ConfigError(f"{path}.convergence_n: {n!r} must be a power of 2 in [4, n_base = {n_base}] (the "
                              "convergence table reuses the nested prefixes of the Saltelli design)")
    if not space.is_independent:
        raise ConfigError(f"[{path}]: Sobol' indices and Morris screening need independent inputs; the study has a "
                          "[correlation] (use a surrogate study, or drop the correlation)")
    return SobolSpec(
        outputs=outputs, n_base=n_base, convergence_n=tuple(sorted({*conv, n_base})),
        num_resamples=_int(table, "num_resamples", path, 100, minimum=10),
        conf_level=_number(table, "conf_level", path, 0.95, low=0.0, high=0.999),
        second_order=_bool(table, "second_order", path, False),
        seed=_int(table, "seed", path, _derived_seed(seed, "saltelli"), minimum=0),
    )


def _surrogate_spec(table: Mapping, seed: int, space: InputSpace) -> SurrogateSpec:
    path = "surrogate"
    outputs = _names(table, "outputs", path, ("stability_margin",))
    degree = table.get("degree", [1, 2, 3, 4, 5, 6])
    degrees = [degree] if isinstance(degree, int) and not isinstance(degree, bool) else degree
    if not (isinstance(degrees, list) and degrees
            and all(isinstance(p, int) and not isinstance(p, bool) and 0 <= p <= 20 for p in degrees)):
        raise ConfigError(f"{path}.degree must be an integer in [0, 20] or a list of them, got {degree!r}")
    cv = table.get("cv", "loo")
    if not (cv == "loo" or (isinstance(cv, int) and not isinstance(cv, bool) and cv >= 2)):
        raise ConfigError(f"{path}.cv must be \"loo\" or an integer >= 2 (K-fold), got {cv!r}")
    germ = _choice(table, "germ", path, "native", GERMS)
    if germ == "native" and not space.is_independent:
        raise ConfigError(f"{path}.germ: 'native' needs independent inputs; the study has a [correlation] "
                          "(use germ = \"normal\")")
    censored = dict(DEFAULT_SURROGATE_CENSORING)
    given = _table(table, "censored_statuses") if "censored_statuses" in table else {}
    for name, statuses in given.items():
        where = f"{path}.censored_statuses.{name}"
        if name not in outputs:
            raise ConfigError(f"{where}: {name!r} is not among {path}.outputs {list(outputs)}")
        if not (isinstance(statuses, list) and all(s in CENSORING + ("ok",) for s in statuses)):
            raise ConfigError(f"{where} must be a list of statuses among {CENSORING + ('ok',)}, got {statuses!r}")
        if name in CENSORED_OUTPUTS and not set(CENSORING) <= set(statuses):
            raise ConfigError(f"{where}: {name!r} is censored in {list(CENSORING)} by the forward function; "
                              "these statuses cannot be dropped")
        censored[name] = tuple(statuses)
    prob = _table(table, "probability") if "probability" in table else {}
    ppath = f"{path}.probability"
    _known(prob, ppath, _PROBABILITY_KEYS)
    below_raw = prob.get("below", {"stability_margin": 0.0} if "stability_margin" in outputs else {})
    if not isinstance(below_raw, Mapping):
        raise ConfigError(f"{ppath}.below must be a table output = value, got {below_raw!r}")
    below = {}
    for name, value in below_raw.items():
        if name not in outputs:
            raise ConfigError(f"{ppath}.below.{name}: P({name} < value) needs a surrogate of it; "
                              f"{name!r} is not among {path}.outputs {list(outputs)}")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(f"{ppath}.below.{name} must be a finite number, got {value!r}")
        below[name] = float(value)
    events_raw = prob.get("events", ["ok", "locked"])
    if not isinstance(events_raw, list):
        raise ConfigError(f"{ppath}.events must be a list of statuses (or lists of statuses), got {events_raw!r}")
    events = []
    for entry in events_raw:
        ev = (entry,) if isinstance(entry, str) else entry
        if not (isinstance(ev, (list, tuple)) and ev and all(s in STATUSES for s in ev)):
            raise ConfigError(f"{ppath}.events: {entry!r} is not a status among {STATUSES} (or a list of them)")
        events.append(tuple(ev))
    probability = ProbabilitySpec(
        below=below, events=tuple(events), n=_int(prob, "n", ppath, 2**14, minimum=64, power_of_two=True),
        classifier_degree=_int(prob, "classifier_degree", ppath, 2, minimum=1),
        conf_level=_number(prob, "conf_level", ppath, 0.95, low=0.0, high=0.999),
    )
    return SurrogateSpec(
        outputs=outputs, degree=tuple(sorted(set(degrees))),
        fit_method=_choice(table, "fit_method", path, "lstsq", FIT_METHODS),
        q=_number(table, "q", path, 1.0, low=0.0, high=1.0), cv=cv, germ=germ,
        validation_n=_int(table, "validation_n", path, 512, minimum=2),
        validation_method=_choice(table, "validation_method", path, "lhs", SPACE_METHODS),
        target_relative_rmse=_number(table, "target_relative_rmse", path, 0.05, low=0.0, high=1.0),
        failed=_choice(table, "failed", path, "raise", FAILED_POLICIES),
        censored_statuses=censored, probability=probability, seed=_derived_seed(seed, "validation"),
    )


def parse_config(config: Mapping[str, Any], rig: Rig | str | os.PathLike, kind: str | None = None) -> StudyConfig:
    """Validate a parsed study TOML for ``kind`` (default ``[study] kind``) against ``rig``.

    Nothing is evaluated or written. Raises :class:`ConfigError` naming the key and the value,
    e.g. ``sensitivity.n_base must be a power of 2 ..., got 500``.
    """
    if not isinstance(config, Mapping):
        raise ConfigError(f"config must be the parsed study TOML (a mapping), got {type(config).__name__}")
    rig = rig if isinstance(rig, Rig) else load_rig(rig)
    head = _table(config, "study")
    name = head.get("name", "study")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"study.name must be a non-empty string, got {name!r}")
    kind = kind or head.get("kind", "sensitivity")
    if kind not in ("sensitivity", "surrogate"):
        raise ConfigError(f"study.kind must be 'sensitivity' or 'surrogate' here, got {kind!r}")
    mine = ("sensitivity", "surrogate") if kind == "sensitivity" else ("surrogate",)
    for key in config:
        if key not in _STUDY_TABLES + mine:
            raise ConfigError(f"{key}: unknown table or key (known for kind {kind!r}: "
                              f"{', '.join(_STUDY_TABLES + mine)})")
    for key in ("test_points", "test_matrix"):
        if key in config:
            raise ConfigError(f"[{key}]: a {kind} study samples [inputs.NAME] only (fix other values in "
                              "[overrides]; one study per test point)")
    rig, lubrication = _overrides(config, rig)
    settings = _settings(config, rig)
    space = _space(config, rig, lubrication)
    sens = _table(config, "sensitivity", required=kind == "sensitivity",
                  why=": a sensitivity study needs n_base and outputs") if kind == "sensitivity" else {}
    surr = _table(config, "surrogate", required=kind == "surrogate",
                  why=": a surrogate study needs its outputs") if "surrogate" in mine else {}
    has_surrogate = kind == "surrogate" or "surrogate" in config
    pawn_table = _table(sens, "pawn") if "pawn" in sens else None
    design = _design(config, name, needed=has_surrogate or pawn_table is not None)
    sobol = morris = pawn = None
    failed, max_failed = "raise", 0.05
    if kind == "sensitivity":
        _known(sens, "sensitivity", _SENSITIVITY_KEYS)
        sobol = _sobol_spec(sens, design.seed, space)
        failed = _choice(sens, "failed", "sensitivity", "raise", FAILED_POLICIES)
        max_failed = _number(sens, "max_failed_fraction", "sensitivity", 0.05, low=0.0, high=0.5, open_low=False)
        if "morris" in sens:
            m = _table(sens, "morris")
            _known(m, "sensitivity.morris", _MORRIS_KEYS)
            outs = _names(m, "outputs", "sensitivity.morris", sobol.outputs)
            _uncensored(outs, "sensitivity.morris.outputs", "Morris screening")
            levels = _int(m, "levels", "sensitivity.morris", 4, minimum=2)
            if levels % 2:
                raise ConfigError(f"sensitivity.morris.levels must be even (SALib's Morris design), got {levels}")
            morris = MorrisSpec(outs, _int(m, "trajectories", "sensitivity.morris", required=True, minimum=2),
                                levels, _derived_seed(design.seed, "morris"))
        if pawn_table is not None:
            _known(pawn_table, "sensitivity.pawn", _PAWN_KEYS)
            pawn = PawnSpec(_names(pawn_table, "outputs", "sensitivity.pawn", ("threshold_speed_rpm",)),
                            _int(pawn_table, "slides", "sensitivity.pawn", 10, minimum=2))
    surrogate = None
    if has_surrogate:
        _known(surr, "surrogate", _SURROGATE_KEYS)
        surrogate = _surrogate_spec(surr, design.seed, space)
        if kind == "surrogate":
            failed = surrogate.failed
    return StudyConfig(name, kind, rig, space, settings, design, failed, max_failed, sobol, morris, pawn,
                       surrogate, lubrication)


# ----------------------------------------------------------------------------------------------
# Evaluation: store, context, executor, bookkeeping
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _ContextView:
    rig: Rig
    settings: Any


def evaluation_context(cfg: StudyConfig) -> str:
    """The store context: that of :func:`uqspline.studies.evaluation_context` for the same rig
    and settings, so the study runner and this module share stored rows."""
    from uqspline.studies import evaluation_context as study_context

    # studies.evaluation_context reads only .rig and .settings of its study.
    return study_context(_ContextView(cfg.rig, cfg.settings))


class _Evaluations:
    """Evaluates sample tables through the store; starts the executor only when a row is
    missing; remembers what it returned (identical tables are answered from memory, so several
    analyses of one design cost one evaluation) and logs each stage."""

    def __init__(self, cfg: StudyConfig, store: EvaluationStore, executor: Any, quiet: bool,
                 chunk_size: int | None, retry_failed: bool) -> None:
        self.cfg, self.store, self.quiet = cfg, store, quiet
        self.chunk_size, self.retry_failed = chunk_size, retry_failed
        self.context = evaluation_context(cfg)
        self.model = functools.partial(forward, cfg.rig, **cfg.forward_options)
        self._executor_arg = executor
        self._runner: Any = None
        self._owned = False
        self._memo: list[tuple[pd.DataFrame, pd.DataFrame]] = []
        self.log: list[dict[str, Any]] = []
        self.failures: list[pd.DataFrame] = []

    def model_samples(self, samples: pd.DataFrame) -> pd.DataFrame:
        """The forward function's columns: lubrication inputs replaced by the μ they give."""
        lub = [c for c in samples.columns if c in LUBRICATION_INPUTS]
        if not lub and not self.cfg.lubrication:
            return samples
        columns = {**self.cfg.lubrication, **{c: samples[c].to_numpy(dtype=float) for c in lub}}
        out = samples.drop(columns=lub)
        out["mu"] = friction_from_inputs(columns, len(samples))
        return out

    def _executor(self) -> Any:
        if self._runner is None:
            from uqspline.studies.executors import make_executor

            arg = self._executor_arg
            if arg is None or isinstance(arg, str):
                self._runner, self._owned = make_executor(arg or "processes"), True
            elif hasattr(arg, "map_chunks"):
                self._runner = arg
            elif callable(arg):
                self._runner, self._owned = arg(), True
            else:
                raise ValueError(f"executor must be None, a kind, an executor or a factory, got {arg!r}")
        return self._runner

    def close(self) -> None:
        if self._runner is not None and self._owned:
            self._runner.close()
        self._runner = None

    def __call__(self, samples: pd.DataFrame, stage: str) -> pd.DataFrame:
        from uqspline.studies.evaluate import evaluate

        for seen, results in self._memo:
            if seen.shape == samples.shape and seen.equals(samples):
                return results.set_axis(samples.index)
        started = time.perf_counter()
        model_samples = self.model_samples(samples)
        keys = evaluation_keys(self.context, model_samples)
        known = self.store.fetch(keys, include_failed=not self.retry_failed)
        runner = self._executor() if any(k not in known for k in keys) else None
        results, summary = evaluate(
            self.model, model_samples, context=self.context, store=self.store, executor=runner,
            chunk_size=self.chunk_size, progress=not self.quiet,
            description=f"{self.cfg.name}: {stage}", retry_failed=self.retry_failed,
        )
        counts = results["status"].value_counts()
        self.log.append({
            "stage": stage, "rows": summary.planned, "distinct": len(set(keys)),
            "reused": summary.reused, "evaluated": summary.evaluated, "failed": summary.failed,
            **{f"n_{s}": int(counts.get(s, 0)) for s in STATUSES},
            "evaluate_wall_s": time.perf_counter() - started, "runs_per_s": summary.runs_per_s,
        })
        bad = results["status"].to_numpy() == FAILED
        if bad.any():
            self.failures.append(pd.concat([pd.DataFrame({"stage": stage}, index=samples.index[bad]),
                                            samples[bad], results.loc[bad, ["message"]]], axis=1))
        self._memo.append((samples.copy(), results))
        return results

    def as_model(self, stage: str) -> Callable[[pd.DataFrame], pd.DataFrame]:
        return functools.partial(self.__call__, stage=stage)


# ----------------------------------------------------------------------------------------------
# Results
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SurrogateOutcome:
    """One output's polynomial chaos: the fit, its errors, its indices — or why it was refused.

    ``validation`` is a :class:`uqspline.uq.surrogate.ValidationResult` on the held-out design;
    ``meets_target`` compares its ``relative_rmse`` (RMSE / sd) with the study's target.
    """

    output: str
    pce: Any = None
    validation: Any = None
    sobol: pd.DataFrame | None = None
    n_train: int = 0
    n_validation: int = 0
    dropped: int = 0
    target_relative_rmse: float = 0.05
    refused: str | None = None
    fit_s: float = 0.0

    @property
    def meets_target(self) -> bool:
        return self.validation is not None and self.validation.relative_rmse < self.target_relative_rmse


@dataclass(frozen=True, eq=False)
class StudyResult:
    """What a sensitivity or surrogate study found and wrote.

    Attributes
    ----------
    sobol : dict output -> SobolResult; convergence : DataFrame (``sobol_convergence`` rows)
    morris, pawn : dict output -> SensitivityResult
    surrogates : dict output -> SurrogateOutcome
    comparison : DataFrame of SALib beside polynomial-chaos indices
    probabilities : DataFrame (quantity, method, probability, ci_low, ci_high, n, note)
    runs : DataFrame, one row per evaluation stage (counts by status, wall time)
    refused : list of dict (analysis, output, reason): analyses refused instead of computed
    files : list of str, written under ``out_dir``
    """

    config: StudyConfig
    out_dir: Path
    sobol: Mapping[str, Any]
    convergence: pd.DataFrame | None
    morris: Mapping[str, Any]
    pawn: Mapping[str, Any]
    surrogates: Mapping[str, SurrogateOutcome]
    comparison: pd.DataFrame | None
    probabilities: pd.DataFrame | None
    runs: pd.DataFrame
    refused: list[dict[str, str]]
    files: list[str]
    timings: Mapping[str, float]
    summary: str

    @property
    def ok(self) -> bool:
        """Nothing refused and every surrogate within its target."""
        return not self.refused and all(s.meets_target for s in self.surrogates.values())

    def manifest(self) -> dict[str, Any]:
        """The ``kind_details`` of the study runner's manifest (plain JSON types; ``summary``
        is the line it prints)."""
        return _json_safe({
            "files": self.files, "runs": self.runs.to_dict(orient="records"), "refused": self.refused,
            "seeds": _seeds(self.config), "targets_met": self.ok,
            "surrogates": {k: _surrogate_record(s) for k, s in self.surrogates.items()},
            "timings": dict(self.timings), "summary": self.summary,
        })


def _json_safe(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    return value if value is None or isinstance(value, str) else str(value)


def _seeds(cfg: StudyConfig) -> dict[str, int]:
    out = {"design": cfg.design.seed}
    if cfg.sobol:
        out["saltelli"] = cfg.sobol.seed
    if cfg.morris:
        out["morris"] = cfg.morris.seed
    if cfg.surrogate:
        out["validation"] = cfg.surrogate.seed
        out["probability"] = _derived_seed(cfg.design.seed, "probability")
    return out


def _surrogate_record(s: SurrogateOutcome) -> dict[str, Any]:
    if s.pce is None:
        return {"output": s.output, "refused": s.refused}
    v = s.validation
    return {
        "output": s.output, "degree": s.pce.degree_, "terms": int(len(s.pce.coefficients_)),
        "nonzero_terms": int(np.count_nonzero(s.pce.coefficients_)), "fit_method": s.pce.fit_method,
        "n_train": s.n_train, "dropped": s.dropped, "loo_error": s.pce.loo_error_,
        "n_validation": v.n, "r2": v.r2, "relative_rmse": v.relative_rmse, "max_abs_error": v.max_abs_error,
        "target_relative_rmse": s.target_relative_rmse, "meets_target": s.meets_target,
        "mean": s.pce.mean(), "sd": math.sqrt(max(s.pce.variance(), 0.0)), "fit_s": s.fit_s,
    }


# ----------------------------------------------------------------------------------------------
# The analyses
# ----------------------------------------------------------------------------------------------
def _refusal(analysis: str, output: str, exc: Exception) -> dict[str, str]:
    return {"analysis": analysis, "output": output, "reason": f"{type(exc).__name__}: {exc}"}


def _run_sobol(cfg: StudyConfig, ev: _Evaluations, refused: list) -> tuple[dict, pd.DataFrame | None]:
    from uqspline.uq.sensitivity import sobol_analysis, sobol_convergence

    spec = cfg.sobol
    kw = {"failed": cfg.failed, "max_failed_fraction": cfg.max_failed_fraction,
          "num_resamples": spec.num_resamples, "conf_level": spec.conf_level}
    results, tables = {}, []
    model = ev.as_model("saltelli")
    # One output at a time, so that one refused output (constant, failed) leaves the others;
    # the design is evaluated once (the evaluator answers repeated tables from memory).
    for name in spec.outputs:
        try:
            tables.append(sobol_convergence(model, cfg.space, [name], spec.convergence_n, spec.seed, **kw))
            if spec.second_order:
                results[name] = sobol_analysis(ev.as_model("saltelli_second_order"), cfg.space, [name],
                                               spec.n_base, spec.seed, calc_second_order=True, **kw)
            else:
                results[name] = sobol_analysis(model, cfg.space, [name], spec.n_base, spec.seed, **kw)
        except ValueError as exc:
            refused.append(_refusal("sobol", name, exc))
    return results, (pd.concat(tables, ignore_index=True) if tables else None)


def _run_morris(cfg: StudyConfig, ev: _Evaluations, refused: list) -> dict:
    from uqspline.uq.sensitivity import morris_screening

    spec, results = cfg.morris, {}
    for name in spec.outputs:
        try:
            results[name] = morris_screening(
                ev.as_model("morris"), cfg.space, [name], spec.trajectories, spec.levels, spec.seed,
                conf_level=cfg.sobol.conf_level, num_resamples=cfg.sobol.num_resamples, failed=cfg.failed,
                max_failed_fraction=cfg.max_failed_fraction)
        except ValueError as exc:
            refused.append(_refusal("morris", name, exc))
    return results


def _run_pawn(cfg: StudyConfig, ev: _Evaluations, refused: list) -> dict:
    from uqspline.uq.sensitivity import pawn_analysis

    results = {}
    # The [design] points when it has no options (pawn_analysis draws space_design without them).
    stage = "pawn" if cfg.design.options else "design"
    for name in cfg.pawn.outputs:
        try:
            results[name] = pawn_analysis(
                ev.as_model(stage), cfg.space, [name], cfg.design.n, cfg.design.seed, design=cfg.design.method,
                num_slides=cfg.pawn.slides, failed=cfg.failed, max_failed_fraction=cfg.max_failed_fraction,
                censored_outputs={k: CENSORING for k in CENSORED_OUTPUTS}, allow_censored=True)
        except ValueError as exc:
            refused.append(_refusal("pawn", name, exc))
    return results


def _usable(results: pd.DataFrame, policy: str, what: str) -> np.ndarray:
    """Rows to use: all, or the non-failed ones under ``failed = "drop"``."""
    from uqspline.uq.sensitivity import ModelEvaluationError

    bad = results["status"].to_numpy() == FAILED
    if bad.any() and policy == "raise":
        msgs = list(dict.fromkeys(results.loc[bad, "message"].astype(str)))[:3]
        raise ModelEvaluationError(
            f"{int(bad.sum())} of {len(results)} evaluations of the {what} failed (first messages: {msgs}); "
            "see failures.csv. A surrogate is never fitted to them: fix the model, or set "
            "[surrogate] failed = \"drop\" (the surrogate then describes the model where it evaluates)."
        )
    return ~bad


def _run_surrogates(cfg: StudyConfig, ev: _Evaluations, refused: list):
    from uqspline.uq.sensitivity import CensoredOutputError
    from uqspline.uq.surrogate import PolynomialChaos, validate

    spec = cfg.surrogate
    d = cfg.design
    train = space_design(cfg.space, d.n, d.method, d.seed, **d.options)
    val = space_design(cfg.space, spec.validation_n, spec.validation_method, spec.seed)
    y_train = ev(train.samples, "design")
    y_val = ev(val.samples, "validation")
    keep_t = _usable(y_train, spec.failed, "training design")
    keep_v = _usable(y_val, spec.failed, "validation design")
    outcomes: dict[str, SurrogateOutcome] = {}
    for name in spec.outputs:
        started = time.perf_counter()
        censoring = spec.censored_statuses.get(name, ())
        try:
            st = y_train.loc[keep_t, "status"]
            sv = y_val.loc[keep_v, "status"]
            pce = PolynomialChaos(cfg.space, degree=spec.degree, fit_method=spec.fit_method, q=spec.q, cv=spec.cv,
                                  germ=spec.germ, random_state=_derived_seed(d.seed, "pce"))
            off = st.isin(censoring).to_numpy()
            if off.any():
                counts = st[off].value_counts().to_dict()
                raise CensoredOutputError(
                    f"{int(off.sum())} of {len(st)} training samples of {name!r} are off its smooth branch "
                    f"(statuses {counts}; [surrogate.censored_statuses] {name} = {list(censoring)}). "
                    + ("The margin jumps where the couplings lock (the friction terms vanish): narrow the inputs "
                       "to the slipping regime (mu T below the slip threshold) for a surrogate; P(locked) is given "
                       "by the classifier and the run counts." if name != "threshold_speed_rpm" and
                       "locked" in counts else "The value there is a bound, not the quantity: no polynomial "
                       "is fitted through it; P(status) is given by the classifier and the run counts."))
            # check_smooth (inside fit) refuses failed rows and non-finite values.
            pce.fit(train.samples[keep_t], y_train.loc[keep_t, name].rename(name), status=st,
                    censored_statuses=censoring)
            held = sv.isin(censoring).to_numpy()
            if held.any():
                raise ValueError(f"{int(held.sum())} validation samples of {name!r} are in {list(censoring)}, "
                                 "off the smooth branch the surrogate was fitted to")
            stats = validate(pce, val.samples[keep_v], y_val.loc[keep_v, name].to_numpy(dtype=float))
            sobol = pce.sobol_indices() if cfg.space.is_independent else None
            outcomes[name] = SurrogateOutcome(
                name, pce, stats, sobol, int(keep_t.sum()), int(keep_v.sum()),
                int((~keep_t).sum() + (~keep_v).sum()), spec.target_relative_rmse, None,
                time.perf_counter() - started)
        except ValueError as exc:
            refused.append(_refusal("surrogate", name, exc))
            outcomes[name] = SurrogateOutcome(name, target_relative_rmse=spec.target_relative_rmse,
                                              refused=f"{type(exc).__name__}: {exc}")
    return outcomes, (train, y_train, keep_t), (val, y_val, keep_v)


def _exact_ci(k: int, n: int, conf: float) -> tuple[float, float]:
    ci = scipy.stats.binomtest(k, n).proportion_ci(confidence_level=conf, method="exact")
    return float(ci.low), float(ci.high)


def _probabilities(cfg: StudyConfig, outcomes: Mapping[str, SurrogateOutcome], train, val,
                   refused: list) -> pd.DataFrame:
    from uqspline.uq.surrogate import ProbabilityClassifier, probability_below

    spec = cfg.surrogate.probability
    conf = spec.conf_level
    seed = _derived_seed(cfg.design.seed, "probability")
    (t_design, y_t, keep_t), (v_design, y_v, keep_v) = train, val
    rows = []
    pooled_status = pd.concat([y_t.loc[keep_t, "status"], y_v.loc[keep_v, "status"]]).to_numpy()
    for name, value in spec.below.items():
        quantity = f"P({name} < {value:g})"
        runs = np.concatenate([y_t.loc[keep_t, name].to_numpy(dtype=float), y_v.loc[keep_v, name].to_numpy(dtype=float)])
        k = int(np.sum(runs < value))
        rows.append({"quantity": quantity, "method": "model runs (training + validation designs)",
                     "probability": k / len(runs), **dict(zip(("ci_low", "ci_high"), _exact_ci(k, len(runs), conf))),
                     "n": len(runs), "note": f"{k} of {len(runs)} runs; Clopper-Pearson"})
        s = outcomes.get(name)
        if s is None or s.pce is None:
            rows.append({"quantity": quantity, "method": "surrogate Monte Carlo", "probability": np.nan,
                         "ci_low": np.nan, "ci_high": np.nan, "n": 0, "note": f"no surrogate: {s.refused if s else ''}"})
            continue
        est = probability_below(s.pce, value, n=spec.n, seed=seed, conf_level=conf)
        rows.append({"quantity": quantity, "method": f"surrogate Monte Carlo ({est.method})",
                     "probability": est.probability, "ci_low": est.ci_low, "ci_high": est.ci_high, "n": est.n,
                     "note": "sampling CI only (Clopper-Pearson), surrogate error not included"})
        # If the surrogate were off by at most its worst held-out error everywhere, the model's
        # probability would lie between these two (same points, shifted threshold).
        e = s.validation.max_abs_error
        lo = probability_below(s.pce, value - e, n=spec.n, seed=seed, conf_level=conf).probability
        hi = probability_below(s.pce, value + e, n=spec.n, seed=seed, conf_level=conf).probability
        rows.append({"quantity": quantity, "method": "surrogate Monte Carlo, threshold shifted by the worst "
                     "held-out error", "probability": np.nan, "ci_low": lo, "ci_high": hi, "n": est.n,
                     "note": f"band for |surrogate error| <= {e:.3g} everywhere"})
    for event in spec.events:
        quantity = f"P(status in {{{', '.join(event)}}})"
        k = int(np.isin(pooled_status, event).sum())
        n = len(pooled_status)
        rows.append({"quantity": quantity, "method": "model runs (training + validation designs)",
                     "probability": k / n, **dict(zip(("ci_low", "ci_high"), _exact_ci(k, n, conf))), "n": n,
                     "note": f"{k} of {n} runs; Clopper-Pearson"})
        target = np.isin(y_t.loc[keep_t, "status"].to_numpy(), event)
        n_in, n_out = int(target.sum()), int((~target).sum())
        if min(n_in, n_out) < 5:
            note = (f"classifier not fitted: {n_in} of {n_in + n_out} training samples in the event "
                    "(needs >= 5 in and out for 5-fold CV); the run frequency above is the estimate")
            rows.append({"quantity": quantity, "method": "classifier", "probability": np.nan, "ci_low": np.nan,
                         "ci_high": np.nan, "n": 0, "note": note})
            continue
        try:
            clf = ProbabilityClassifier(cfg.space, event=event, degree=spec.classifier_degree,
                                        germ=cfg.surrogate.germ, failed=cfg.surrogate.failed,
                                        random_state=_derived_seed(cfg.design.seed, "classifier"))
            clf.fit(t_design.samples[keep_t], y_t.loc[keep_t, "status"])
            est = clf.marginal_probability(n=min(spec.n, 2**14), seed=seed, conf_level=conf)
            p_val = clf.predict_proba(v_design.samples[keep_v])
            hit = np.isin(y_v.loc[keep_v, "status"].to_numpy(), event)
            brier = float(np.mean((p_val - hit) ** 2))
            rows.append({"quantity": quantity, "method": f"classifier (logistic on degree-{spec.classifier_degree} "
                         "PCE basis), mean over the inputs", "probability": est.probability, "ci_low": est.ci_low,
                         "ci_high": est.ci_high, "n": est.n,
                         "note": f"held-out Brier score {brier:.4f} (frequency {hit.mean():.4f}); CI: sampling only"})
        except ValueError as exc:
            refused.append(_refusal("classifier", quantity, exc))
    return pd.DataFrame(rows, columns=["quantity", "method", "probability", "ci_low", "ci_high", "n", "note"])


def pawn_noise_level(n: int, slides: int, conf_level: float = 0.95) -> float:
    """Asymptotic two-sample KS critical value between one of ``slides`` equal slices of ``n``
    points and the whole sample: c(α) √(1/m + 1/n), m = n / slides, c(0.05) = 1.358 (the
    slice is part of the sample, so this is a rough, slightly conservative level)."""
    c = math.sqrt(-0.5 * math.log((1 - conf_level) / 2))
    return c * math.sqrt(slides / n + 1 / n)


def _comparison(sobol: Mapping[str, Any], outcomes: Mapping[str, SurrogateOutcome]) -> pd.DataFrame | None:
    rows = []
    for name, s in outcomes.items():
        if s.sobol is None:
            continue
        salib = sobol[name].indices[name] if name in sobol else None
        for param, pce_row in s.sobol.iterrows():
            row = {"output": name, "parameter": param, "S1_pce": pce_row["S1"], "ST_pce": pce_row["ST"]}
            if salib is not None:
                r = salib.loc[param]
                # An index below ZERO_INDEX is zero for this comparison: SALib gives exact zeros
                # (and zero-width CIs) for an input the output does not depend on, a regression
                # leaves ~1e-5 of noise on it.
                row.update(S1_salib=r["S1"], S1_conf=r["S1_conf"], ST_salib=r["ST"], ST_conf=r["ST_conf"],
                           S1_within_ci=bool(abs(pce_row["S1"] - r["S1"]) <= r["S1_conf"] + ZERO_INDEX),
                           ST_within_ci=bool(abs(pce_row["ST"] - r["ST"]) <= r["ST_conf"] + ZERO_INDEX))
            rows.append(row)
    return pd.DataFrame(rows) if rows else None


# ----------------------------------------------------------------------------------------------
# Figures (matplotlib Figure objects, no pyplot registry)
# ----------------------------------------------------------------------------------------------
_LABEL_UNITS = {"N_per_m": "N/m", "N_s_per_m": "N·s/m", "N_m_per_rad": "N·m/rad", "Nm": "N·m", "Pa": "Pa",
                "rpm": "r/min", "m": "m", "s": "s"}


def _label(name: str) -> str:
    """Tick label: ``bearings.b1.stiffness_N_per_m`` -> ``b1 stiffness (N/m)``."""
    parts = name.split(".")
    leaf, owner = parts[-1], (parts[-2] + " " if len(parts) > 2 else "")
    for suffix in sorted(_LABEL_UNITS, key=len, reverse=True):
        if leaf.endswith("_" + suffix):
            return f"{owner}{leaf[: -len(suffix) - 1].replace('_', ' ')} ({_LABEL_UNITS[suffix]})"
    return owner + leaf.replace("_", " ")


def plot_morris(result: Any, output: str):
    """μ* against σ of the elementary effects with μ* CI bars, one point per input."""
    from matplotlib.figure import Figure

    t = result.indices[output]
    fig = Figure(figsize=(6.0, 4.4), layout="constrained")
    ax = fig.add_subplot()
    ax.errorbar(t["mu_star"], t["sigma"], xerr=t["mu_star_conf"], fmt="o", capsize=3)
    for param, r in t.iterrows():
        ax.annotate(_label(param), (r["mu_star"], r["sigma"]), fontsize="x-small", xytext=(4, 3), textcoords="offset points")
    ax.set_xlabel(f"mu* of {output} (output units per unit of input CDF)")
    ax.set_ylabel("sigma of the elementary effects")
    ax.set_title(f"Morris screening: {output}", fontsize="medium")
    ax.grid(True, alpha=0.3)
    return fig


def plot_index_comparison(table: pd.DataFrame, output: str):
    """SALib's S1 and ST (bars, CI half-widths) beside the polynomial chaos's (markers)."""
    from matplotlib.figure import Figure

    t = table[table["output"] == output]
    x = np.arange(len(t))
    fig = Figure(figsize=(max(5.0, 0.8 * len(t) + 2.5), 4.4), layout="constrained")
    ax = fig.add_subplot()
    if "S1_salib" in t:
        ax.bar(x - 0.2, t["S1_salib"], 0.4, yerr=t["S1_conf"], capsize=3, color="tab:orange", alpha=0.6,
               label="S1 SALib (95 % CI)")
        ax.bar(x + 0.2, t["ST_salib"], 0.4, yerr=t["ST_conf"], capsize=3, color="tab:blue", alpha=0.6,
               label="ST SALib (95 % CI)")
    ax.plot(x - 0.2, t["S1_pce"], "kD", ms=5, label="S1 polynomial chaos")
    ax.plot(x + 0.2, t["ST_pce"], "k^", ms=6, label="ST polynomial chaos")
    ax.set_xticks(x, [_label(p) for p in t["parameter"]], rotation=30, ha="right", fontsize="small")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylabel("Sobol index")
    ax.set_title(f"{output}: SALib and polynomial chaos", fontsize="medium")
    ax.legend(fontsize="x-small")
    ax.grid(True, axis="y", alpha=0.3)
    return fig


# ----------------------------------------------------------------------------------------------
# Writing
# ----------------------------------------------------------------------------------------------
def _safe(name: str) -> str:
    return name.replace(".", "_")


def _save(fig, path: Path) -> None:
    from uqspline.report.figures import save_figure

    save_figure(fig, path)
    try:  # pyplot figures (sensitivity.plot_convergence, surrogate.parity_plot) must be released
        import matplotlib.pyplot as plt

        plt.close(fig)
    except Exception:  # noqa: BLE001 - a Figure outside pyplot needs nothing
        pass


def _save_nothing(fig) -> None:
    try:
        import matplotlib.pyplot as plt

        plt.close(fig)
    except Exception:  # noqa: BLE001
        pass


def _inputs_table(space: InputSpace) -> pd.DataFrame:
    rows = []
    for p in space.parameters:
        lo, hi = p.support
        rows.append({"parameter": p.name, "distribution": p.distribution,
                     "parameters": json.dumps(_json_safe(dict(p.params))), "support_low": lo, "support_high": hi,
                     "unit": p.unit, "description": p.description})
    return pd.DataFrame(rows)


def _fmt(v: Any) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return "–" if not math.isfinite(v) else f"{v:.3g}"
    return str(v).replace("|", "/")


def _md(df: pd.DataFrame) -> str:
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)


def _write(cfg: StudyConfig, out: Path, res: dict[str, Any], figures: bool = True) -> list[str]:
    from uqspline.report.figures import plot_sobol_total
    from uqspline.uq.sensitivity import plot_convergence
    from uqspline.uq.surrogate import parity_plot

    files: list[str] = []

    def table(df: pd.DataFrame, name: str) -> None:
        atomic_write_dataframe(df, out / name)
        files.append(name)

    def figure(fig, name: str) -> None:
        if figures:
            _save(fig, out / name)
            files.append(name)
        else:
            _save_nothing(fig)

    table(_inputs_table(cfg.space), "inputs.csv")
    sobol = res["sobol"]
    if sobol:
        frames = [r.to_frame().assign(n_base=cfg.sobol.n_base, n_evaluations=r.design.n) for r in sobol.values()]
        table(pd.concat(frames, ignore_index=True), "sobol_indices.csv")
        seconds = [r.second_order[k].assign(output=k) for k, r in sobol.items() if r.second_order]
        if seconds:
            table(pd.concat(seconds, ignore_index=True), "sobol_second_order.csv")
        for name, r in sobol.items():
            t = r.indices[name]
            figure(plot_sobol_total([_label(p) for p in t.index], t["ST"], t["ST_conf"], first=t["S1"], first_conf=t["S1_conf"],
                                    title=f"Sobol' indices of {name} (N = {cfg.sobol.n_base}, {r.design.n} runs)"),
                   f"sobol_{_safe(name)}.png")
    if res["convergence"] is not None:
        table(res["convergence"], "sobol_convergence.csv")
        figure(plot_convergence(res["convergence"]), "sobol_convergence.png")
    if res["morris"]:
        table(pd.concat([r.to_frame() for r in res["morris"].values()], ignore_index=True), "morris.csv")
        for name, r in res["morris"].items():
            figure(plot_morris(r, name), f"morris_{_safe(name)}.png")
    if res["pawn"]:
        table(pd.concat([r.to_frame() for r in res["pawn"].values()], ignore_index=True), "pawn.csv")
    outcomes = res["surrogates"]
    if outcomes:
        val_design, y_val, keep_v = res["validation"]
        records = [_surrogate_record(s) for s in outcomes.values()]
        fitted = [r for r in records if "refused" not in r]
        if fitted:
            table(pd.DataFrame(fitted), "surrogate_validation.csv")
        # A candidate with at least as many terms as samples is not fitted (no honest LOO).
        deg_rows = [{"output": k, "degree": p, "loo_error": e if math.isfinite(e) else np.nan,
                     "fitted": math.isfinite(e), "chosen": p == s.pce.degree_}
                    for k, s in outcomes.items() if s.pce is not None for p, e in s.pce.degree_errors_.items()]
        if deg_rows:
            table(pd.DataFrame(deg_rows), "surrogate_degree_errors.csv")
        for name, s in outcomes.items():
            if s.pce is None:
                continue
            path = out / f"surrogate_{_safe(name)}.json"
            tmp = path.with_name(path.name + ".tmp")
            s.pce.save(tmp, validation=s.validation)
            os.replace(tmp, path)  # written whole or not at all, like uqspline.util.atomic
            files.append(path.name)
            figure(parity_plot(s.pce, val_design.samples[keep_v], y_val.loc[keep_v, name].to_numpy(dtype=float),
                               label=name), f"parity_{_safe(name)}.png")
            if s.sobol is not None:
                table(s.sobol.reset_index().assign(output=name)[["output", "parameter", "S1", "ST"]],
                      f"surrogate_sobol_{_safe(name)}.csv")
    if res["comparison"] is not None:
        table(res["comparison"], "sobol_comparison.csv")
        for name in dict.fromkeys(res["comparison"]["output"]):
            figure(plot_index_comparison(res["comparison"], name), f"sobol_comparison_{_safe(name)}.png")
    if res["probabilities"] is not None:
        table(res["probabilities"], "probabilities.csv")
    table(res["runs"], "runs.csv")
    if res["failures"] is not None:
        table(res["failures"], "failures.csv")
    if res["refused"]:
        table(pd.DataFrame(res["refused"]), "refused.csv")
    return files


def _summary_md(cfg: StudyConfig, res: dict[str, Any]) -> str:
    s = cfg.settings
    out = [f"# {cfg.kind.capitalize()} study `{cfg.name}`", "",
           f"Rig `{cfg.rig.name}`; speed range {s.speed_range_rpm[0]:g}–{s.speed_range_rpm[1]:g} r/min, stability "
           f"margin at {s.operating_speed_rpm:g} r/min; {'reduced' if s.reduced else 'full'}-order model. "
           f"Seeds: {_seeds(cfg)}. Generated by `uqspline.studies.kinds.sensitivity` (docs/sensitivity.md).", "",
           "## Inputs", "", _md(_inputs_table(cfg.space)[["parameter", "distribution", "support_low", "support_high",
                                                           "description"]]), "",
           "## What the outputs mean", ""]
    names = set(cfg.sobol.outputs if cfg.sobol else ()) | set(cfg.surrogate.outputs if cfg.surrogate else ())
    names |= set(cfg.pawn.outputs if cfg.pawn else ())
    out += [f"- `{n}`: {OUTPUT_MEANINGS.get(n, '')}" for n in sorted(names)]
    out += [f"- status `{k}`: {v}" for k, v in STATUS_MEANINGS.items()] + [""]
    if res["refused"]:
        out += ["## Refused (no number is given for these)", "", _md(pd.DataFrame(res["refused"])), ""]
    if res["sobol"]:
        out += ["## Sobol' indices (SALib, Saltelli/Jansen estimators, bootstrap 95 % half-widths)", ""]
        for name, r in res["sobol"].items():
            t = r.indices[name].reset_index()
            out += [f"`{name}`, N = {cfg.sobol.n_base} ({r.design.n} model runs):", "", _md(t), ""]
        out += ["Convergence: `sobol_convergence.csv`, `sobol_convergence.png` (nested prefixes of one design).", ""]
    if res["morris"]:
        out += ["## Morris screening", ""]
        for name, r in res["morris"].items():
            out += [f"`{name}` ({r.design.n} model runs, {cfg.morris.trajectories} trajectories, "
                    f"{cfg.morris.levels} levels):", "", _md(r.indices[name].reset_index()), ""]
    if res["pawn"]:
        out += ["## PAWN (median KS statistic; censored values as reported)", ""]
        for name, r in res["pawn"].items():
            out += [f"`{name}` ({r.design.n} model runs):", "", _md(r.indices[name].reset_index()), ""]
        n, k = cfg.design.n, cfg.pawn.slides
        out += [f"Sampling-noise level: a KS statistic between a slice of about {n // k} points and all {n} is below "
                f"{pawn_noise_level(n, k):.3g} with 95 % probability for an input without influence; smaller "
                "indices do not distinguish an input from noise.", ""]
    if res["surrogates"]:
        out += ["## Polynomial chaos surrogates", ""]
        recs = [_surrogate_record(x) for x in res["surrogates"].values()]
        fitted = [r for r in recs if "refused" not in r]
        if fitted:
            cols = ["output", "degree", "terms", "n_train", "loo_error", "n_validation", "r2", "relative_rmse",
                    "max_abs_error", "target_relative_rmse", "meets_target"]
            out += [_md(pd.DataFrame(fitted)[cols]), ""]
        if res["comparison"] is not None:
            out += ["SALib beside the polynomial chaos (indices from the coefficients):", "",
                    _md(res["comparison"]), ""]
    if res["probabilities"] is not None:
        out += ["## Probabilities", "", _md(res["probabilities"]), ""]
    out += ["## Model runs", "", _md(res["runs"]), ""]
    t = res["timings"]
    out += [f"Wall time {t.get('total_s', 0):.1f} s (evaluation {t.get('evaluate_s', 0):.1f} s).", ""]
    return "\n".join(out)


# ----------------------------------------------------------------------------------------------
# Public entry points
# ----------------------------------------------------------------------------------------------
def _run(config: Mapping[str, Any], rig: Rig | str | os.PathLike, out_dir: str | os.PathLike, kind: str,
         quiet: bool, executor: Any, chunk_size: int | None, retry_failed: bool, figures: bool) -> StudyResult:
    started = time.perf_counter()
    cfg = parse_config(config, rig, kind)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    refused: list[dict[str, str]] = []
    res: dict[str, Any] = {"sobol": {}, "convergence": None, "morris": {}, "pawn": {}, "surrogates": {},
                           "comparison": None, "probabilities": None, "validation": None}
    timings: dict[str, float] = {}
    with EvaluationStore(out / STORE_FILE) as store:
        ev = _Evaluations(cfg, store, executor, quiet, chunk_size, retry_failed)
        try:
            for stage, fn in (("sobol", _run_sobol if cfg.sobol else None),
                              ("morris", _run_morris if cfg.morris else None),
                              ("pawn", _run_pawn if cfg.pawn else None)):
                if fn is None:
                    continue
                t0 = time.perf_counter()
                if stage == "sobol":
                    res["sobol"], res["convergence"] = fn(cfg, ev, refused)
                else:
                    res[stage] = fn(cfg, ev, refused)
                timings[f"{stage}_s"] = time.perf_counter() - t0
            if cfg.surrogate:
                t0 = time.perf_counter()
                try:
                    res["surrogates"], train, val = _run_surrogates(cfg, ev, refused)
                    res["validation"] = val
                    res["comparison"] = _comparison(res["sobol"], res["surrogates"])
                    res["probabilities"] = _probabilities(cfg, res["surrogates"], train, val, refused)
                except ValueError as exc:  # failed evaluations under failed = "raise"
                    refused.append(_refusal("surrogate", ", ".join(cfg.surrogate.outputs), exc))
                    res["surrogates"] = {}
                timings["surrogate_s"] = time.perf_counter() - t0
        finally:
            ev.close()
    res["refused"] = refused
    res["runs"] = pd.DataFrame(ev.log)
    res["failures"] = pd.concat(ev.failures, ignore_index=True) if ev.failures else None
    timings["evaluate_s"] = float(res["runs"]["evaluate_wall_s"].sum()) if len(res["runs"]) else 0.0
    t0 = time.perf_counter()
    files = _write(cfg, out, res, figures)
    timings["write_s"] = time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - started
    res["timings"] = timings
    runs = res["runs"]
    n_eval = int(runs["evaluated"].sum()) if len(runs) else 0
    n_rows = int(runs["distinct"].sum()) if len(runs) else 0
    errs = ", ".join(f"{k}: RMSE/sd {s.validation.relative_rmse:.3g}" for k, s in res["surrogates"].items()
                     if s.validation is not None)
    summary = (f"{cfg.name}: {cfg.kind}, {n_rows} distinct design points, {n_eval} model runs "
               f"({n_rows - n_eval} reused), {sum(int(r['failed']) for r in ev.log)} failed, "
               f"{len(refused)} refused{'; ' + errs if errs else ''}; {timings['total_s']:.1f} s -> {out}")
    atomic_write_text(out / "summary.md", _summary_md(cfg, res))
    files.append("summary.md")
    result = StudyResult(cfg, out, res["sobol"], res["convergence"], res["morris"], res["pawn"], res["surrogates"],
                         res["comparison"], res["probabilities"], res["runs"], refused, files + ["results.json"],
                         timings, summary)
    atomic_write_json(_json_safe({
        "study": cfg.name, "kind": cfg.kind, "rig": cfg.rig.name, "settings": cfg.settings.to_dict(),
        "seeds": _seeds(cfg), "inputs": cfg.space.to_dict(), "summary": summary, "targets_met": result.ok,
        "refused": refused, "surrogates": {k: _surrogate_record(s) for k, s in res["surrogates"].items()},
        "runs": runs.to_dict(orient="records"), "timings": timings, "files": result.files,
    }), out / "results.json")
    return result


def run_sensitivity_study(config: Mapping[str, Any], rig: Rig | str | os.PathLike, out_dir: str | os.PathLike,
                          quiet: bool = False, executor: Any = None, *, chunk_size: int | None = None,
                          retry_failed: bool = False, figures: bool = True) -> StudyResult:
    """``kind = "sensitivity"``: Sobol' indices with CIs and their convergence, Morris screening,
    PAWN, and (with a ``[surrogate]`` table) the polynomial chaos surrogates beside SALib.

    Parameters
    ----------
    config : mapping
        The parsed study TOML (see ``docs/sensitivity.md``); validated by :func:`parse_config`
        before anything runs.
    rig : Rig or path
        The rig; the study's ``[overrides]`` are applied to it (again, harmlessly, if the study
        runner applied them already).
    out_dir : path
        Where the tables, figures, ``results.json``, ``summary.md`` and ``store.sqlite`` go.
    quiet : bool
        No progress bars.
    executor : None, {"serial", "processes", "dask"}, an executor or a zero-argument factory
        Where missing evaluations run (default: processes on every core). An executor object is
        left open; one made here is closed at the end. Nothing is started when the store holds
        every row.
    chunk_size, retry_failed : see :func:`uqspline.studies.evaluate.evaluate`.
    figures : bool
        Write the PNG figures (False: tables and JSON only, for quick checks).

    Returns
    -------
    StudyResult
        Refused analyses (censored, failed or constant outputs) are listed in ``refused`` with
        their reason and written to ``refused.csv``; failed evaluations to ``failures.csv``.
    """
    return _run(config, rig, out_dir, "sensitivity", quiet, executor, chunk_size, retry_failed, figures)


def run_surrogate_study(config: Mapping[str, Any], rig: Rig | str | os.PathLike, out_dir: str | os.PathLike,
                        quiet: bool = False, executor: Any = None, *, chunk_size: int | None = None,
                        retry_failed: bool = False, figures: bool = True) -> StudyResult:
    """``kind = "surrogate"``: polynomial chaos of each ``[surrogate] outputs`` entry, trained on
    ``[design]``, validated on a held-out design (LOO error, R², RMSE / sd, worst error, parity
    plot), saved as JSON; its Sobol' indices from the coefficients; P(output < value) on the
    surrogate and P(status) by classifiers. Parameters as :func:`run_sensitivity_study`."""
    return _run(config, rig, out_dir, "surrogate", quiet, executor, chunk_size, retry_failed, figures)


# ----------------------------------------------------------------------------------------------
# The study runner's registry (uqspline.studies)
# ----------------------------------------------------------------------------------------------
def validate_study(study: Any) -> None:
    """``StudyKind.validate``: the kind's tables checked against the study's rig."""
    parse_config(study.data, study.rig, study.kind)


def handle_study(run: Any) -> dict[str, Any]:
    """``StudyKind.handler`` for both kinds: run the study of ``run.study`` into
    ``run.output_dir`` with the resolved ``[execution]``; returns the manifest details."""
    from uqspline.studies.executors import make_executor

    spec = run.execution
    factory = functools.partial(make_executor, spec.executor, spec.workers, spec.scheduler)
    fn = run_sensitivity_study if run.study.kind == "sensitivity" else run_surrogate_study
    result = fn(run.study.data, run.study.rig, run.output_dir, quiet=run.quiet, executor=factory,
                chunk_size=spec.chunk_size, retry_failed=spec.retry_failed)
    return result.manifest()


def study_kinds() -> dict[str, Any]:
    """``StudyKind`` entries for ``sensitivity`` and ``surrogate`` (what the runner registers)."""
    from uqspline.studies import StudyKind

    common = {"handler": handle_study, "module": "uqspline.studies.kinds.sensitivity", "needs_samples": True,
              "validate": validate_study}
    return {
        "sensitivity": StudyKind("sensitivity", tables=("sensitivity", "surrogate"),
                                 description="Sobol' (with convergence), Morris, PAWN, polynomial chaos", **common),
        "surrogate": StudyKind("surrogate", tables=("surrogate",),
                               description="validated polynomial chaos surrogates and status probabilities", **common),
    }


#: Entry points of the study registry.
run, validate = handle_study, validate_study


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m uqspline.studies.kinds.sensitivity STUDY.toml``: run a sensitivity or surrogate study
    through :func:`uqspline.studies.run_study` (validation, manifest, ``[execution]``).

    Exit status 0; 1 when an analysis was refused or a surrogate missed its target; 2 for an
    invalid study.
    """
    from uqspline.studies import KINDS, StudyError, run_study, with_kind

    parser = argparse.ArgumentParser(prog="python -m uqspline.studies.kinds.sensitivity", description=main.__doc__)
    parser.add_argument("study", help="study TOML file (kind sensitivity or surrogate)")
    parser.add_argument("--executor", choices=("serial", "processes", "dask"))
    parser.add_argument("--workers", type=int)
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    kinds = KINDS
    for kind in study_kinds().values():
        kinds = with_kind(kinds, kind)
    try:
        outcome = run_study(args.study, executor=args.executor, workers=args.workers, quiet=args.quiet, kinds=kinds)
    except (StudyError, ConfigError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    details = outcome.manifest.get("kind_details", {})
    for r in details.get("refused", []):
        print(f"refused: {r['analysis']} of {r['output']}: {r['reason']}", file=sys.stderr)
    for name, s in details.get("surrogates", {}).items():
        if s.get("meets_target") is False:
            print(f"target missed: {name} RMSE/sd {s['relative_rmse']:.3g} >= {s['target_relative_rmse']}",
                  file=sys.stderr)
    return 0 if details.get("targets_met", True) else 1


if __name__ == "__main__":
    sys.exit(main())
