"""What a UQ method may be given: the model contract and the screening of its outputs.

A *model* is any callable ``model(samples: DataFrame) -> DataFrame`` returning one row per
sample with the quantities of interest, a ``status`` column (one of :data:`STATUSES`) and a
``message`` column. Before an estimator sees an output, its rows are split into usable,
*failed* (status ``failed``, or a NaN/inf value where the output is not censored) and
*censored* (the value is a bound or a flag, not the quantity: the threshold speed where the
rotor is ``stable_in_range`` or ``locked``). The policies built on this split are those of
:mod:`uqspline.uq.sensitivity` (whole Saltelli groups, Morris trajectories, PAWN rows) and of
:mod:`uqspline.uq.surrogate` (no fit across a failure or a censoring jump).
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from uqspline.forward import STATUSES

__all__ = [
    "CENSORING_STATUSES",
    "FAILED_POLICIES",
    "STATUSES",
    "output_problem",
    "CensoredOutputError",
    "Model",
    "ModelEvaluationError",
    "OutputScreen",
    "censored_masks",
    "censored_message",
    "check_failed_policy",
    "evaluate_model",
    "failed_message",
    "screen_output",
    "usable_groups",
    "usable_outputs",
]

#: Values of the ``status`` column of a model output, as the forward function returns them
#: (:func:`uqspline.forward.forward`); the evaluation store checks the same values.
#: Statuses that censor an output listed in ``censored_outputs`` without its own statuses.
CENSORING_STATUSES = ("stable_in_range", "locked")
FAILED_POLICIES = ("raise", "drop")

Model = Callable[[pd.DataFrame], pd.DataFrame]


class ModelEvaluationError(ValueError):
    """Some evaluations failed or returned NaN/inf, and the caller did not say what to do."""


class CensoredOutputError(ValueError):
    """An output is censored in some evaluations and the analysis needs its true value."""


# -- evaluation and screening ------------------------------------------------------------------
def output_problem(outputs: object, n_rows: int) -> str | None:
    """What breaks the output contract of a model given ``n_rows`` samples (a DataFrame, one row
    per sample, a ``status`` column), or None."""
    if not isinstance(outputs, pd.DataFrame):
        return f"model must return a pandas.DataFrame, got {type(outputs).__name__}"
    if len(outputs) != n_rows:
        return f"model returned {len(outputs)} rows for {n_rows} samples"
    if "status" not in outputs.columns:
        return (f"model output has no 'status' column ({', '.join(STATUSES)}; columns: "
                f"{list(outputs.columns)})")
    return None


def evaluate_model(model: Model, samples: pd.DataFrame) -> pd.DataFrame:
    """Call ``model(samples)`` and check the contract (rows, ``status``, ``message``).

    Returns the output table re-indexed like ``samples``; a missing ``message`` column is
    filled with empty strings.
    """
    out = model(samples)
    problem = output_problem(out, len(samples))
    if problem is not None:
        raise (TypeError if not isinstance(out, pd.DataFrame) else ValueError)(problem)
    out = out.copy()
    out.index = samples.index
    bad = sorted(set(out["status"].astype(str)) - set(STATUSES))
    if bad:
        raise ValueError(f"model output has unknown status value(s) {bad}; expected {STATUSES}")
    if "message" not in out.columns:
        out["message"] = ""
    return out


def censored_masks(
    evaluations: pd.DataFrame,
    outputs: Sequence[str],
    censored_outputs: Sequence[str] | Mapping[str, Collection[str]] | None = None,
) -> dict[str, np.ndarray]:
    """Boolean mask of the censored rows of each output.

    A row is censored for ``name`` if ``name`` is listed in ``censored_outputs`` and the row's
    status is among its censoring statuses (default :data:`CENSORING_STATUSES`), or if the
    model output has a boolean column ``<name>_censored`` that is True in that row.
    """
    if censored_outputs is None:
        declared: dict[str, tuple[str, ...]] = {}
    elif isinstance(censored_outputs, Mapping):
        declared = {k: tuple(v) for k, v in censored_outputs.items()}
    else:
        if isinstance(censored_outputs, str):
            censored_outputs = [censored_outputs]
        declared = {k: CENSORING_STATUSES for k in censored_outputs}
    for k, statuses in declared.items():
        bad = sorted((set(statuses) - set(STATUSES)) | ({"failed"} & set(statuses)))
        if bad:
            raise ValueError(
                f"censored_outputs[{k!r}]: censoring statuses must be among "
                f"{CENSORING_STATUSES + ('ok',)}, got {bad}"
            )
    status = evaluations["status"].astype(str).to_numpy()
    masks = {}
    for name in outputs:
        mask = np.zeros(len(evaluations), dtype=bool)
        if name in declared:
            mask |= np.isin(status, declared[name])
        flag = f"{name}_censored"
        if flag in evaluations.columns:
            mask |= evaluations[flag].fillna(False).astype(bool).to_numpy()
        masks[name] = mask
    return masks


def _first_messages(evaluations: pd.DataFrame, mask: np.ndarray, k: int = 3) -> list[str]:
    msgs = evaluations.loc[mask, "message"].astype(str)
    return list(dict.fromkeys(m for m in msgs if m))[:k]


@dataclass(frozen=True)
class OutputScreen:
    """What :func:`screen_output` found for one output."""

    name: str
    values: np.ndarray
    failed: np.ndarray  # rows failed or NaN/inf while not censored
    censored: np.ndarray  # rows censored for this output


def screen_output(
    evaluations: pd.DataFrame,
    name: str,
    censored: np.ndarray,
) -> OutputScreen:
    """Split the rows of one output into usable, failed and censored."""
    if name not in evaluations.columns:
        raise ValueError(
            f"output {name!r} is not a column of the model output "
            f"({[c for c in evaluations.columns if c not in ('status', 'message')]})"
        )
    try:
        values = evaluations[name].to_numpy(dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"output {name!r} is not numeric") from None
    is_failed_status = evaluations["status"].astype(str).to_numpy() == "failed"
    failed = is_failed_status | (~np.isfinite(values) & ~censored)
    return OutputScreen(name, values, failed, censored & ~is_failed_status)



def failed_message(evaluations: pd.DataFrame, screen: OutputScreen, what: str) -> str:
    n = len(evaluations)
    k = int(screen.failed.sum())
    status = evaluations["status"].astype(str).to_numpy()
    n_status = int((screen.failed & (status == "failed")).sum())
    n_nan = k - n_status
    parts = []
    if n_status:
        parts.append(f"{n_status} with status 'failed'")
    if n_nan:
        parts.append(f"{n_nan} with a NaN/inf value while not censored")
    msgs = _first_messages(evaluations, screen.failed)
    nan_rows = screen.failed & (status != "failed")
    if n_nan and np.all(np.isin(status[nan_rows], CENSORING_STATUSES)):
        parts.append(
            f"all in status {sorted(set(status[nan_rows]))}: if the output is censored there, "
            f"declare it with censored_outputs=[{screen.name!r}]"
        )
    return (
        f"output {screen.name!r}: {k} of {n} evaluations failed ({', '.join(parts)}); "
        f"first messages: {msgs}. {what} refuses them (SALib would silently return zero "
        "indices); fix the model, or pass failed='drop' to drop them (see the module "
        "docstring for the bias this implies)."
    )


def censored_message(evaluations: pd.DataFrame, screen: OutputScreen, what: str) -> str:
    n = len(evaluations)
    k = int(screen.censored.sum())
    counts = evaluations.loc[screen.censored, "status"].astype(str).value_counts().to_dict()
    return (
        f"output {screen.name!r} is censored in {k} of {n} evaluations (statuses {counts}): "
        f"{what} needs its true value everywhere. Analyse a smooth quantity instead (e.g. the "
        "stability margin, the largest real part of the eigenvalues), or use pawn_analysis "
        "with allow_censored=True on the reported values."
    )


def check_failed_policy(failed: str) -> None:
    """Refuse a ``failed`` policy other than ``raise`` or ``drop``."""
    if failed not in FAILED_POLICIES:
        raise ValueError(f"failed must be one of {FAILED_POLICIES}, got {failed!r}")


def usable_groups(
    evaluations: pd.DataFrame,
    screen: OutputScreen,
    group: np.ndarray,
    *,
    what: str,
    failed: str,
    max_failed_fraction: float,
    allow_censored: bool,
) -> np.ndarray:
    """Mask of rows to keep for one output: whole groups without a failure.

    Raises for failures under ``failed='raise'``, for censored rows unless ``allow_censored``,
    and for too many dropped groups.
    """
    if screen.failed.any():
        if failed == "raise":
            raise ModelEvaluationError(failed_message(evaluations, screen, what))
    if screen.censored.any():
        if not allow_censored:
            raise CensoredOutputError(censored_message(evaluations, screen, what))
        if not np.all(np.isfinite(screen.values[screen.censored])):
            raise CensoredOutputError(
                f"output {screen.name!r}: {int((~np.isfinite(screen.values) & screen.censored).sum())} "
                "censored evaluations have no finite reported value; report the bound "
                "(e.g. the top of the speed range) to use them"
            )
    bad_groups = np.unique(group[screen.failed])
    n_groups = len(np.unique(group))
    if len(bad_groups) > max_failed_fraction * n_groups:
        raise ModelEvaluationError(
            f"output {screen.name!r}: {len(bad_groups)} of {n_groups} groups contain failed "
            f"evaluations, more than max_failed_fraction={max_failed_fraction}; first messages: "
            f"{_first_messages(evaluations, screen.failed)}"
        )
    keep = ~np.isin(group, bad_groups)
    values = screen.values[keep]
    if len(values) == 0 or np.ptp(values) == 0:
        raise ValueError(f"output {screen.name!r} is constant over the design: indices undefined")
    return keep



def usable_outputs(
    evaluations: pd.DataFrame,
    outputs: Sequence[str],
    group: np.ndarray,
    *,
    what: str,
    failed: str,
    max_failed_fraction: float,
    censored_outputs: Sequence[str] | Mapping[str, Collection[str]] | None = None,
    allow_censored: bool = False,
) -> dict[str, tuple[OutputScreen, np.ndarray]]:
    """Each output's screen and the mask of its rows to keep (:func:`usable_groups`), in the
    order of ``outputs``; raises for the first output that cannot be analysed."""
    masks = censored_masks(evaluations, outputs, censored_outputs)
    kept = {}
    for name in outputs:
        screen = screen_output(evaluations, name, masks[name])
        kept[name] = screen, usable_groups(
            evaluations, screen, group, what=what, failed=failed,
            max_failed_fraction=max_failed_fraction, allow_censored=allow_censored,
        )
    return kept
