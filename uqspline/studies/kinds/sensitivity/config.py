"""What a sensitivity or surrogate study will do, built from the loaded study, and its
cross-field rules.

The study loader has read the common tables (rig after ``[overrides]``, ``[settings]``,
``[inputs.NAME]``, ``[design]``) and the kind's own tables by their schema
(:mod:`uqspline.studies.schema.sensitivity`, defaults filled in). :func:`study_config` turns
them into the specs of the analyses, checking what needs the forward outputs, other keys or
other tables; :func:`validate` is that check for the loader, before anything runs. Every
problem is a :class:`~uqspline.studies.schema.SchemaError` at its dotted key.
"""
from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from uqspline.physics.lubrication import LUBRICATION_INPUTS
from uqspline.studies.guards import check_design_size
from uqspline.studies.schema import SchemaError, is_number, join
from uqspline.studies.schema.sensitivity import MORRIS, PAWN
from uqspline.studies.spec import Study
from uqspline.uq.inputs import InputSpace
from uqspline.uq.screening import STATUSES

__all__ = ["CENSORED_OUTPUTS", "CENSORING", "DEFAULT_SURROGATE_CENSORING", "MorrisSpec", "PawnSpec",
           "ProbabilitySpec", "SMOOTH_OUTPUTS", "SobolSpec", "StudyConfig", "SurrogateSpec", "derived_seed",
           "study_config", "validate"]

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


def _from_study(attr: str, doc: str) -> property:
    return property(lambda self: getattr(self.study, attr), doc=doc)


@dataclass(frozen=True, eq=False)
class StudyConfig:
    """A sensitivity or surrogate study: the loaded :class:`~uqspline.studies.spec.Study` and the
    specs of its analyses (None: not asked for).

    ``failed`` and ``max_failed_fraction`` are the policy of the Sobol', Morris and PAWN
    analyses (a surrogate study's is its ``[surrogate] failed``).
    """

    study: Study
    failed: str
    max_failed_fraction: float
    sobol: SobolSpec | None
    morris: MorrisSpec | None
    pawn: PawnSpec | None
    surrogate: SurrogateSpec | None

    name = _from_study("name", "The study's name.")
    kind = _from_study("kind", "``sensitivity`` or ``surrogate``.")
    rig = _from_study("rig", "The rig after the study's ``[overrides]``.")
    space = _from_study("inputs", "The uncertain inputs (``[inputs.NAME]``, ``[correlation]``).")
    settings = _from_study("settings", "``[settings]``.")
    design = _from_study("design", "``[design]``: the space-filling design (PAWN, surrogate training, classifiers).")

    @property
    def lubrication(self) -> dict[str, float]:
        """The fixed lubrication inputs of ``[overrides]`` (turned into μ with the sampled ones)."""
        return {k: float(v) for k, v in self.study.overrides.items() if k in LUBRICATION_INPUTS}


def derived_seed(seed: int, label: str) -> int:
    """A 32-bit seed of one stage, fixed by the study seed and the stage's name."""
    return int.from_bytes(hashlib.sha256(f"uqspline-sensitivity:{seed}:{label}".encode()).digest()[:4], "big")


def _power_of_two(value: int) -> bool:
    return not value & (value - 1)


# ----------------------------------------------------------------------------------------------
# Outputs
# ----------------------------------------------------------------------------------------------
def _outputs(names: Sequence[str], where: str) -> tuple[str, ...]:
    """Distinct numeric forward outputs."""
    if not names or len(set(names)) != len(names):
        raise SchemaError(where, f"must be a non-empty list of distinct output names, got {list(names)!r}")
    for name in names:
        if name not in SMOOTH_OUTPUTS + CENSORED_OUTPUTS:
            raise SchemaError(where, f"{name!r} is not a numeric forward output "
                                     f"({', '.join(SMOOTH_OUTPUTS + CENSORED_OUTPUTS)})")
    return tuple(names)


def _uncensored(outputs: Sequence[str], where: str, what: str) -> None:
    for name in outputs:
        if name in CENSORED_OUTPUTS:
            raise SchemaError(
                where, f"{name!r} is censored where the rotor is stable in the range or locked (the forward "
                f"function reports the top of the range there): {what} needs its value everywhere. Analyse "
                "stability_margin (smooth), or list it under [sensitivity.pawn] outputs (CDF-based).")


# ----------------------------------------------------------------------------------------------
# [sensitivity]
# ----------------------------------------------------------------------------------------------
def _convergence_n(table: Mapping[str, Any], n_base: int) -> tuple[int, ...]:
    where = "sensitivity.convergence_n"
    conv = table.get("convergence_n")
    if conv is None:
        conv = [n for n in (32, 64, 128, 256, 512, 1024, 2048) if n < n_base]
    if not isinstance(conv, list) or not all(isinstance(n, int) and not isinstance(n, bool) for n in conv):
        raise SchemaError(where, f"must be a list of integers, got {conv!r}")
    for n in conv:
        if n < 4 or not _power_of_two(n) or n > n_base:
            raise SchemaError(where, f"{n!r} must be a power of 2 in [4, n_base = {n_base}] (the convergence "
                                     "table reuses the nested prefixes of the Saltelli design)")
    return tuple(sorted({*conv, n_base}))


def _sobol_spec(table: Mapping[str, Any], seed: int, space: InputSpace) -> SobolSpec:
    outputs = _outputs(table["outputs"], "sensitivity.outputs")
    _uncensored(outputs, "sensitivity.outputs", "Sobol' analysis")
    n_base = table["n_base"]
    if not _power_of_two(n_base):
        raise SchemaError("sensitivity.n_base", "must be a power of 2 (the balance properties of Sobol' points "
                                                f"need it), got {n_base!r}")
    d = len(space.names)
    rows = n_base * (2 * d + 2 if table["second_order"] else d + 2)
    try:
        check_design_size(rows, d + 20, "sensitivity.n_base")
    except ValueError as exc:
        raise SchemaError("sensitivity.n_base", str(exc).partition(": ")[2]) from None
    convergence = _convergence_n(table, n_base)
    if not space.is_independent:
        raise SchemaError("sensitivity", "Sobol' indices and Morris screening need independent inputs; the study "
                                         "has a [correlation] (use a surrogate study, or drop the correlation)")
    return SobolSpec(outputs=outputs, n_base=n_base, convergence_n=convergence,
                     num_resamples=table["num_resamples"], conf_level=table["conf_level"],
                     second_order=table["second_order"],
                     seed=table.get("seed", derived_seed(seed, "saltelli")))


def _morris_spec(raw: Mapping[str, Any], seed: int, default_outputs: tuple[str, ...]) -> MorrisSpec:
    where = "sensitivity.morris"
    table = MORRIS.read(raw, where)
    outputs = _outputs(table["outputs"], join(where, "outputs")) if "outputs" in table else default_outputs
    _uncensored(outputs, join(where, "outputs"), "Morris screening")
    if table["levels"] % 2:
        raise SchemaError(join(where, "levels"), f"must be even (SALib's Morris design), got {table['levels']}")
    return MorrisSpec(outputs, table["trajectories"], table["levels"], derived_seed(seed, "morris"))


def _pawn_spec(raw: Mapping[str, Any]) -> PawnSpec:
    table = PAWN.read(raw, "sensitivity.pawn")
    return PawnSpec(_outputs(table["outputs"], "sensitivity.pawn.outputs"), table["slides"])


# ----------------------------------------------------------------------------------------------
# [surrogate]
# ----------------------------------------------------------------------------------------------
def _degrees(degree: Any) -> tuple[int, ...]:
    degrees = [degree] if isinstance(degree, int) and not isinstance(degree, bool) else degree
    if not (isinstance(degrees, (list, tuple)) and degrees
            and all(isinstance(p, int) and not isinstance(p, bool) and 0 <= p <= 20 for p in degrees)):
        raise SchemaError("surrogate.degree", f"must be an integer in [0, 20] or a list of them, got {degree!r}")
    return tuple(sorted(set(degrees)))


def _cv(cv: Any) -> str | int:
    if not (cv == "loo" or (isinstance(cv, int) and not isinstance(cv, bool) and cv >= 2)):
        raise SchemaError("surrogate.cv", f"must be \"loo\" or an integer >= 2 (K-fold), got {cv!r}")
    return cv


def _censored_statuses(given: Mapping[str, Any], outputs: tuple[str, ...]) -> dict[str, tuple[str, ...]]:
    censored = dict(DEFAULT_SURROGATE_CENSORING)
    for name, statuses in given.items():
        where = join("surrogate.censored_statuses", name)
        if name not in outputs:
            raise SchemaError(where, f"{name!r} is not among surrogate.outputs {list(outputs)}")
        if not (isinstance(statuses, list) and all(s in CENSORING + ("ok",) for s in statuses)):
            raise SchemaError(where, f"must be a list of statuses among {CENSORING + ('ok',)}, got {statuses!r}")
        if name in CENSORED_OUTPUTS and not set(CENSORING) <= set(statuses):
            raise SchemaError(where, f"{name!r} is censored in {list(CENSORING)} by the forward function; these "
                                     "statuses cannot be dropped")
        censored[name] = tuple(statuses)
    return censored


def _below(given: Mapping[str, Any] | None, outputs: tuple[str, ...]) -> dict[str, float]:
    if given is None:
        given = {"stability_margin": 0.0} if "stability_margin" in outputs else {}
    below = {}
    for name, value in given.items():
        where = join("surrogate.probability.below", name)
        if name not in outputs:
            raise SchemaError(where, f"P({name} < value) needs a surrogate of it; {name!r} is not among "
                                     f"surrogate.outputs {list(outputs)}")
        if not is_number(value) or not math.isfinite(value):
            raise SchemaError(where, f"must be a finite number, got {value!r}")
        below[name] = float(value)
    return below


def _events(given: Any) -> tuple[tuple[str, ...], ...]:
    where = "surrogate.probability.events"
    if not isinstance(given, (list, tuple)):
        raise SchemaError(where, f"must be a list of statuses (or lists of statuses), got {given!r}")
    events = []
    for entry in given:
        ev = (entry,) if isinstance(entry, str) else entry
        if not (isinstance(ev, (list, tuple)) and ev and all(s in STATUSES for s in ev)):
            raise SchemaError(where, f"{entry!r} is not a status among {STATUSES} (or a list of them)")
        events.append(tuple(ev))
    return tuple(events)


def _probability_spec(table: Mapping[str, Any], outputs: tuple[str, ...]) -> ProbabilitySpec:
    below = _below(table.get("below"), outputs)
    events = _events(table["events"])
    if not _power_of_two(table["n"]):
        raise SchemaError("surrogate.probability.n", "must be a power of 2 (the balance properties of Sobol' "
                                                     f"points need it), got {table['n']!r}")
    return ProbabilitySpec(below=below, events=events, n=table["n"], classifier_degree=table["classifier_degree"],
                           conf_level=table["conf_level"])


def _surrogate_spec(table: Mapping[str, Any], seed: int, space: InputSpace) -> SurrogateSpec:
    outputs = _outputs(table["outputs"], "surrogate.outputs")
    degrees = _degrees(table["degree"])
    cv = _cv(table["cv"])
    if table["germ"] == "native" and not space.is_independent:
        raise SchemaError("surrogate.germ", "'native' needs independent inputs; the study has a [correlation] "
                                            "(use germ = \"normal\")")
    censored = _censored_statuses(table.get("censored_statuses", {}), outputs)
    return SurrogateSpec(
        outputs=outputs, degree=degrees, fit_method=table["fit_method"], q=table["q"], cv=cv, germ=table["germ"],
        validation_n=table["validation_n"], validation_method=table["validation_method"],
        target_relative_rmse=table["target_relative_rmse"], failed=table["failed"], censored_statuses=censored,
        probability=_probability_spec(table["probability"], outputs), seed=derived_seed(seed, "validation"),
    )


# ----------------------------------------------------------------------------------------------
# The study
# ----------------------------------------------------------------------------------------------
def _check_study(study: Study) -> None:
    """What the kind needs of the common tables and which of its own tables are there."""
    if study.test_points is not None:
        key = "test_matrix" if "test_matrix" in study.data else "test_points"
        raise SchemaError(key, f"a {study.kind} study samples [inputs.NAME] only (fix other values in [overrides]; "
                               "one study per test point)")
    if study.kind == "sensitivity" and "sensitivity" not in study.tables:
        raise SchemaError("sensitivity", "the [sensitivity] table is missing: a sensitivity study needs n_base and "
                                         "outputs")
    if study.kind == "surrogate" and "surrogate" not in study.tables:
        raise SchemaError("surrogate", "the [surrogate] table is missing: a surrogate study needs its outputs")


def study_config(study: Study) -> StudyConfig:
    """The analyses of a loaded sensitivity or surrogate study (nothing is evaluated or written).

    Raises :class:`~uqspline.studies.schema.SchemaError` naming the key and the value, e.g.
    ``sensitivity.n_base: must be a power of 2 ..., got 500``.
    """
    _check_study(study)
    seed, space = study.design.seed, study.inputs
    sens = study.tables.get("sensitivity") if study.kind == "sensitivity" else None
    has_surrogate = "surrogate" in study.tables
    sobol = morris = pawn = surrogate = None
    failed, max_failed = "raise", 0.05
    if sens is not None:
        sobol = _sobol_spec(sens, seed, space)
        failed, max_failed = sens["failed"], sens["max_failed_fraction"]
        if sens.get("morris") is not None:
            morris = _morris_spec(sens["morris"], seed, sobol.outputs)
        if sens.get("pawn") is not None:
            pawn = _pawn_spec(sens["pawn"])
    if has_surrogate:
        surrogate = _surrogate_spec(study.tables["surrogate"], seed, space)
        if study.kind == "surrogate":
            failed = surrogate.failed
    return StudyConfig(study, failed, max_failed, sobol, morris, pawn, surrogate)


def validate(study: Study) -> None:
    """The kind's cross-field rules, for the study loader (see :func:`study_config`)."""
    study_config(study)
