"""What a surrogate may be fitted to and used on: finite values on one smooth branch of the
output (no failure, no censoring jump), and a fitted estimator."""

from __future__ import annotations

from collections.abc import Collection
from typing import Any

import numpy as np
import pandas as pd

from uqspline.uq.screening import (
    CENSORING_STATUSES,
    STATUSES,
    CensoredOutputError,
    ModelEvaluationError,
    censored_message,
    failed_message,
    screen_output,
)

__all__ = ["NotFittedError", "check_smooth", "check_statuses", "finite_values"]


class NotFittedError(ValueError, AttributeError):
    """The estimator is used before ``fit``."""



def check_statuses(status: Any) -> np.ndarray:
    """``status`` as a flat array of str, refused if a value is not among :data:`STATUSES`."""
    status = np.asarray(status).astype(str).ravel()
    unknown = sorted(set(status) - set(STATUSES))
    if unknown:
        raise ValueError(f"unknown status value(s) {unknown}; expected {STATUSES}")
    return status


def check_smooth(
    y: Any,
    status: Any,
    name: str = "y",
    censored_statuses: Collection[str] = CENSORING_STATUSES,
) -> np.ndarray:
    """Refuse to fit a surrogate across a failure or a censoring jump.

    Parameters
    ----------
    y : array (n,)
        The output values.
    status : array (n,) of str
        The model's status per row.
    censored_statuses : collection of str
        Statuses in which ``y`` is censored (for a threshold speed: ``stable_in_range`` and
        ``locked``). Pass ``()`` for an output that is valid in every non-failed status (e.g. a
        stability margin).

    Returns
    -------
    ndarray
        ``y`` as floats, when every row is usable.

    Raises
    ------
    ModelEvaluationError
        Rows with status ``failed`` or a non-finite ``y``.
    CensoredOutputError
        Rows in a censoring status, naming the output and the count.
    """
    values = np.asarray(y, dtype=float).ravel()
    status = np.asarray(status).astype(str).ravel()
    if values.shape != status.shape:
        raise ValueError(f"y has {values.size} values but status has {status.size}")
    check_statuses(status)
    ev = pd.DataFrame({name: values, "status": status, "message": ""})
    screen = screen_output(ev, name, np.isin(status, list(censored_statuses)))
    if screen.failed.any():
        raise ModelEvaluationError(failed_message(ev, screen, "a surrogate fit"))
    if screen.censored.any():
        raise CensoredOutputError(
            censored_message(ev, screen, "a polynomial chaos")
            + " For the probability of a status use ProbabilityClassifier."
        )
    return values


def finite_values(y: Any, n: int, name: str) -> np.ndarray:
    """``y`` as ``n`` floats, refused if one is NaN/inf."""
    values = np.asarray(y, dtype=float).ravel()
    if values.size != n:
        raise ValueError(f"{name} has {values.size} values for {n} samples")
    bad = ~np.isfinite(values)
    if bad.any():
        raise ModelEvaluationError(
            f"{name} has {int(bad.sum())} non-finite value(s) of {n}: a surrogate is never "
            "fitted to NaN/inf (drop the failed rows explicitly, or see check_smooth)"
        )
    return values
