"""Maps of a probability over two factors (e.g. running speed × torque), one binomial estimate
per cell."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from uqspline.uq.risk.estimates import _as_indicator, _check_confidence, _clopper_pearson

__all__ = ["ProbabilityMap", "probability_map", "speed_setting_indicator"]


@dataclass(frozen=True, eq=False)
class ProbabilityMap:
    """P(event) per cell of a grid of two factors.

    Attributes
    ----------
    x, y : str
        Names of the two factor columns.
    table : pandas.DataFrame
        One row per non-empty cell: ``x, y, n, k, p, se, lower, upper, upper_one_sided``.
    confidence : float
        Level of the Clopper–Pearson bounds.
    x_edges, y_edges : numpy.ndarray or None
        Bin edges when the factors were binned, else None (the cells are the distinct levels).
    """

    x: str
    y: str
    table: pd.DataFrame
    confidence: float
    x_edges: np.ndarray | None = None
    y_edges: np.ndarray | None = None

    def pivot(self, value: str = "p") -> pd.DataFrame:
        """``value`` per cell, rows = levels of y, columns = levels of x (NaN = no sample)."""
        return self.table.pivot(index=self.y, columns=self.x, values=value)

    @property
    def p(self) -> pd.DataFrame:
        return self.pivot("p")

    @property
    def se(self) -> pd.DataFrame:
        return self.pivot("se")


def _bin_centres(values: pd.Series, edges, name: str) -> pd.Series:
    edges = np.asarray(edges, dtype=float)
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0):
        raise ValueError(f"{name} must be an increasing 1-D array of >= 2 edges, got {edges}")
    index = np.searchsorted(edges, values.to_numpy(dtype=float), side="right") - 1
    index[values.to_numpy(dtype=float) == edges[-1]] = edges.size - 2  # closed last bin
    outside = (index < 0) | (index > edges.size - 2)
    if outside.any():
        raise ValueError(
            f"{outside.sum()} values of {values.name!r} lie outside {name} "
            f"[{edges[0]}, {edges[-1]}]"
        )
    centres = 0.5 * (edges[:-1] + edges[1:])
    return pd.Series(centres[index], index=values.index, name=values.name)


def probability_map(
    df: pd.DataFrame,
    x: str,
    y: str,
    indicator_column: str,
    confidence: float = 0.95,
    x_edges=None,
    y_edges=None,
) -> ProbabilityMap:
    """P(indicator) per cell over a grid of two factors (e.g. speed x torque).

    Parameters
    ----------
    df : pandas.DataFrame
        One row per sample, with the factor columns and a boolean indicator column.
    x, y : str
        Factor columns. Without edges, each distinct value is a level (a gridded design).
    indicator_column : str
        Boolean column, True where the event occurred.
    confidence : float
        Level of the Clopper–Pearson bounds.
    x_edges, y_edges : array_like, optional
        Bin edges for a continuous factor (a scattered design); cells are labelled by their
        bin centre.
    """
    confidence = _check_confidence(confidence)
    for column in (x, y, indicator_column):
        if column not in df.columns:
            raise ValueError(f"column {column!r} not in df (columns: {list(df.columns)})")
    if x == y:
        raise ValueError(f"x and y must be different columns, got {x!r} twice")
    indicator = _as_indicator(df[indicator_column].to_numpy(), indicator_column)
    xs = df[x] if x_edges is None else _bin_centres(df[x], x_edges, "x_edges")
    ys = df[y] if y_edges is None else _bin_centres(df[y], y_edges, "y_edges")
    frame = pd.DataFrame({x: xs.to_numpy(), y: ys.to_numpy(), "event": indicator})
    cells = frame.groupby([x, y], sort=True)["event"].agg(n="size", k="sum").reset_index()
    n = cells["n"].to_numpy()
    k = cells["k"].to_numpy()
    p = k / n
    cells["p"] = p
    cells["se"] = np.sqrt(p * (1.0 - p) / n)
    for name, values in _clopper_pearson(k, n, confidence).items():
        if name != "lower_one_sided":
            cells[name] = values
    return ProbabilityMap(
        x=x,
        y=y,
        table=cells,
        confidence=confidence,
        x_edges=None if x_edges is None else np.asarray(x_edges, dtype=float),
        y_edges=None if y_edges is None else np.asarray(y_edges, dtype=float),
    )



def speed_setting_indicator(threshold_rpm, censored, setting, speeds_rpm) -> pd.DataFrame:
    """One row per (sample, speed): ``speed_rpm, setting, unstable``, the indicator a map over
    running speed × setting needs (:func:`probability_map`).

    A sample with threshold t is unstable at every speed >= t; a censored sample (no threshold in
    the analysed range) is stable at every speed, so ``speeds_rpm`` must not exceed the range.
    """
    th = np.asarray(threshold_rpm, dtype=float)
    cens = np.asarray(censored, dtype=bool)
    level = np.asarray(setting, dtype=float)
    frames = [pd.DataFrame({"speed_rpm": s, "setting": level, "unstable": ~cens & (th <= s)}) for s in speeds_rpm]
    return pd.concat(frames, ignore_index=True)
