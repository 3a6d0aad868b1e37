"""Accuracy of a surrogate on held-out data: R², RMSE / sd, worst error, parity plot."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import pandas as pd

from uqspline.uq.surrogate.checks import finite_values

if TYPE_CHECKING:
    import matplotlib.figure

__all__ = ["Record", "Surrogate", "ValidationResult", "parity_plot", "validate"]


class Record:
    """A frozen dataclass of numbers whose manifest entry is its fields."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class Surrogate(Protocol):
    """A fitted surrogate: predicts the output at sample rows."""

    def predict(self, samples: pd.DataFrame) -> np.ndarray: ...


@dataclass(frozen=True)
class ValidationResult(Record):
    """Accuracy of a surrogate on held-out data.

    Attributes
    ----------
    r2 : float
        ``1 - SSE / SST``.
    relative_rmse : float
        RMSE divided by the standard deviation of ``y`` (``sqrt(1 - r2)`` up to the ddof).
    max_abs_error : float
        Worst absolute error, in the output's unit.
    n : int
        Number of validation points.
    """

    r2: float
    relative_rmse: float
    max_abs_error: float
    n: int


def validate(surrogate: Surrogate, samples: pd.DataFrame, y: Any) -> ValidationResult:
    """R², relative RMSE and worst absolute error of ``surrogate`` at ``samples``."""
    y = finite_values(y, len(samples), "y")
    pred = surrogate.predict(samples)
    err = pred - y
    sst = float(np.sum((y - y.mean()) ** 2))
    if sst == 0:
        raise ValueError("validation y is constant: R² undefined")
    return ValidationResult(
        r2=float(1.0 - np.sum(err**2) / sst),
        relative_rmse=float(np.sqrt(np.mean(err**2)) / np.std(y)),
        max_abs_error=float(np.max(np.abs(err))),
        n=int(len(y)),
    )


def parity_plot(
    surrogate: Surrogate, samples: pd.DataFrame, y: Any, label: str | None = None
) -> matplotlib.figure.Figure:
    """Predicted against true values with the identity line and the validation numbers."""
    import matplotlib.pyplot as plt

    y = finite_values(y, len(samples), "y")
    pred = surrogate.predict(samples)
    stats = validate(surrogate, samples, y)
    label = label or getattr(surrogate, "output_name_", "y")
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    ax.scatter(y, pred, s=6, alpha=0.6)
    lo, hi = float(min(y.min(), pred.min())), float(max(y.max(), pred.max()))
    ax.plot([lo, hi], [lo, hi], color="k", lw=1)
    ax.set_xlabel(f"{label} (model)")
    ax.set_ylabel(f"{label} (surrogate)")
    ax.set_title(
        f"R² = {stats.r2:.4f}, RMSE/sd = {stats.relative_rmse:.3g}, "
        f"max |err| = {stats.max_abs_error:.3g}", fontsize="small",
    )
    fig.tight_layout()
    return fig
