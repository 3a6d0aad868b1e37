"""Small matplotlib figures for risk reports, readable in print.

Figures are built with :class:`matplotlib.figure.Figure` directly, never through pyplot: there is
no global figure registry to leak into, nothing is shown, and PNGs are rendered by Agg. Every
function returns the Figure; :func:`save_figure` writes it as PNG atomically.
"""
from __future__ import annotations

import io
import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure

from uqspline.util.atomic import atomic_write_bytes
from uqspline.uq.risk import ProbabilityMap, threshold_distribution

__all__ = [
    "axis_label",
    "label_axes",
    "new_figure",
    "plot_p_unstable_vs_speed",
    "plot_probability_map",
    "plot_threshold_distribution",
    "plot_sobol_total",
    "figure_png_bytes",
    "save_figure",
]

_FIGSIZE_IN = (6.4, 4.2)
# Suffixes of the project's unit-bearing names and how an axis shows them.
_UNIT_SUFFIXES = {
    "rpm": "r/min",
    "rad_s": "rad/s",
    "MPa": "MPa",
    "Pa": "Pa",
    "Nm": "N·m",
    "N_m": "N·m",
    "N_s_m": "N·s/m",
    "m": "m",
    "mm": "mm",
    "Hz": "Hz",
}


def axis_label(name: str) -> str:
    """Readable axis label with its unit from a unit-bearing column name.

    Examples
    --------
    >>> axis_label("speed_rpm")
    'speed (r/min)'
    >>> axis_label("sfd_supply_pressure_MPa")
    'sfd supply pressure (MPa)'
    """
    for suffix in sorted(_UNIT_SUFFIXES, key=len, reverse=True):
        match = re.fullmatch(rf"(.+)_{suffix}", name)
        if match:
            return f"{match.group(1).replace('_', ' ')} ({_UNIT_SUFFIXES[suffix]})"
    return name.replace("_", " ")


def new_figure(figsize=_FIGSIZE_IN) -> Figure:
    """An empty Figure of the reports' size, laid out by matplotlib's constrained layout."""
    return Figure(figsize=figsize, layout="constrained")


def label_axes(fig: Figure, ax, xlabel: str, ylabel: str, title: str | None = None) -> Figure:
    """Axis labels, a light grid, the legend at its best place and the title if any; returns ``fig``."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    if title:
        ax.set_title(title)
    return fig


def _confidence_label(confidence) -> str:
    return f"{100 * confidence:g} % CI (Clopper–Pearson)" if confidence else "confidence band"


def plot_p_unstable_vs_speed(
    table: pd.DataFrame,
    *,
    max_operating_speed_rpm: float | None = None,
    log_scale: bool = False,
    title: str | None = None,
    target: float | None = None,
) -> Figure:
    """P(unstable) against running speed with its confidence band.

    Parameters
    ----------
    table : pandas.DataFrame
        Output of :func:`uqspline.uq.risk.p_unstable_vs_speed` (``speed_rpm, p, lower, upper``).
        Unresolved speeds (above the analysed range) show only their bracket, hatched.
    max_operating_speed_rpm : float, optional
        Draws the MCOS as a vertical line.
    target : float, optional
        Draws the target probability as a horizontal line.
    log_scale : bool
        Logarithmic probability axis; zero estimates are then drawn at their one-sided upper
        bound as open triangles ("below this") instead of vanishing.
    """
    fig = new_figure()
    ax = fig.add_subplot()
    speed = table["speed_rpm"].to_numpy(dtype=float)
    p = table["p"].to_numpy(dtype=float)
    lower = table["lower"].to_numpy(dtype=float)
    upper = table["upper"].to_numpy(dtype=float)
    resolved = table["resolved"].to_numpy(dtype=bool) if "resolved" in table else np.isfinite(p)
    band_label = _confidence_label(table.attrs.get("confidence"))
    if log_scale:
        # A lower bound of 0 has no place on a log axis: clip the band a decade below the data.
        positive = np.r_[lower[lower > 0], upper[upper > 0]]
        lower = np.maximum(lower, 0.1 * positive.min() if positive.size else 1e-6)
    ax.fill_between(speed, lower, upper, where=resolved, color="tab:blue", alpha=0.25,
                    linewidth=0, label=band_label)
    if (~resolved).any():
        # Start the hatch at the last resolved speed so that the two regions meet.
        beyond = ~resolved | np.r_[~resolved[1:], False]
        ax.fill_between(speed, lower, upper, where=beyond, facecolor="none", hatch="//",
                        edgecolor="tab:gray", linewidth=0,
                        label="beyond analysed range (bracket)")
    shown = np.where(log_scale & (p <= 0), np.nan, p)
    ax.plot(speed, shown, color="tab:blue", marker="o", markersize=3, label="P(unstable)")
    if log_scale:
        zero = resolved & (p == 0)
        if zero.any():
            ax.plot(speed[zero], table["upper_one_sided"].to_numpy(dtype=float)[zero], "v",
                    color="tab:blue", markerfacecolor="none", label="0 unstable: upper bound")
        ax.set_yscale("log")
    else:
        ax.set_ylim(0, min(1.0, 1.05 * np.nanmax(np.r_[upper, 0.01])))
    if max_operating_speed_rpm is not None:
        ax.axvline(max_operating_speed_rpm, color="tab:red", linestyle="--",
                   label=f"MCOS {max_operating_speed_rpm:g} r/min")
    if target is not None:
        ax.axhline(target, color="tab:red", linestyle=":", label=f"target {target:g}")
    return label_axes(fig, ax, "Running speed (r/min)", "P(unstable)", title)


def _edges_from_centres(centres: np.ndarray) -> np.ndarray:
    """Cell edges halfway between neighbouring grid levels (a single level gets a unit cell)."""
    centres = np.asarray(centres, dtype=float)
    if centres.size == 1:
        return np.array([centres[0] - 0.5, centres[0] + 0.5])
    mid = 0.5 * (centres[:-1] + centres[1:])
    return np.r_[2 * centres[0] - mid[0], mid, 2 * centres[-1] - mid[-1]]


def plot_probability_map(
    pmap: ProbabilityMap,
    *,
    value: str = "p",
    log_scale: bool = False,
    x_label: str | None = None,
    y_label: str | None = None,
    colorbar_label: str | None = None,
    annotate: bool | None = None,
    title: str | None = None,
    floor: float | None = None,
    contour_level: float | None = None,
    contour_label: str | None = None,
) -> Figure:
    """A 2-D map of P(event) per cell (pcolormesh with a colour bar).

    Cells span the real spacing of the levels: their edges lie halfway between neighbouring
    levels (or are the bins' own edges), so unevenly spaced speeds are drawn to scale.

    Parameters
    ----------
    pmap : ProbabilityMap
        From :func:`uqspline.uq.risk.probability_map`.
    value : str
        Column of ``pmap.table`` to map (``"p"``, ``"upper"``, ``"upper_one_sided"``, ``"se"``).
    log_scale : bool
        Logarithmic colour scale; cells with p = 0 are left blank (white) and, when annotated,
        read "<" and their one-sided upper bound.
    floor : float, optional
        With ``log_scale``: the colour scale runs from ``floor`` to 1 and every value below it,
        0 included, takes the lowest colour (instead of a blank cell).
    contour_level, contour_label : optional
        A contour at this value (e.g. a target probability), drawn along the cell edges that
        separate cells at or above it from cells below it, and its legend entry.
    x_label, y_label, colorbar_label : str, optional
        Default: the factor names with their units (see :func:`axis_label`).
    annotate : bool, optional
        Write each cell's value; default when the grid has at most 120 cells.
    """
    grid = pmap.pivot(value)
    xs = grid.columns.to_numpy(dtype=float)
    ys = grid.index.to_numpy(dtype=float)
    x_edges = pmap.x_edges if pmap.x_edges is not None else _edges_from_centres(xs)
    y_edges = pmap.y_edges if pmap.y_edges is not None else _edges_from_centres(ys)
    if pmap.x_edges is not None or pmap.y_edges is not None:
        # Binned factors: place the cells on the full bin grid (empty bins stay blank).
        full_x = 0.5 * (x_edges[:-1] + x_edges[1:])
        full_y = 0.5 * (y_edges[:-1] + y_edges[1:])
        grid = grid.reindex(index=full_y, columns=full_x)
    values = grid.to_numpy(dtype=float)
    masked, norm = _map_colours(values, log_scale, floor)
    fig = new_figure((6.4, 4.8))
    ax = fig.add_subplot()
    mesh = ax.pcolormesh(x_edges, y_edges, masked, norm=norm, cmap="viridis", shading="flat")
    bar = fig.colorbar(mesh, ax=ax)
    bar.set_label(colorbar_label or ("P(unstable)" if value == "p" else value))
    ax.set_xlabel(x_label or axis_label(pmap.x))
    ax.set_ylabel(y_label or axis_label(pmap.y))
    if contour_level is not None:
        _draw_contour(ax, bar, x_edges, y_edges, masked, contour_level, contour_label)
    if annotate is None:
        annotate = values.size <= 120
    if annotate:
        bound = pmap.pivot("upper_one_sided").reindex_like(grid).to_numpy(dtype=float)
        blank = np.ma.getmaskarray(masked)
        for i, yc in enumerate(0.5 * (y_edges[:-1] + y_edges[1:])):
            for j, xc in enumerate(0.5 * (x_edges[:-1] + x_edges[1:])):
                v = values[i, j]
                if np.isnan(v):
                    continue
                # A zero count is a bound, never a bare 0 (as in ProbabilityEstimate.statement).
                text = f"<{bound[i, j]:.1g}" if v == 0 and value == "p" else f"{v:.2g}"
                shown = max(v, floor) if floor is not None and log_scale else v
                dark_cell = not blank[i, j] and norm(shown) < 0.5  # viridis is dark at its low end
                ax.text(xc, yc, text, ha="center", va="center", fontsize="x-small",
                        color="white" if dark_cell else "black")
    if title:
        ax.set_title(title)
    return fig


def _map_colours(values: np.ndarray, log_scale: bool, floor: float | None):
    """The values as drawn (masked where blank) and their colour normalisation."""
    if log_scale and floor is not None:
        return np.ma.masked_invalid(np.maximum(values, floor)), LogNorm(vmin=floor, vmax=1.0)
    masked = np.ma.masked_invalid(np.where(log_scale & (values <= 0), np.nan, values))
    if log_scale:
        positive = values[values > 0]
        vmin = positive.min() if positive.size else 1e-6
        return masked, LogNorm(vmin=vmin, vmax=max(positive.max() if positive.size else 1.0, vmin * 10))
    return masked, Normalize(vmin=0.0, vmax=max(np.nanmax(values), 1e-12))


def _draw_contour(ax, bar, x_edges, y_edges, values, level: float, label: str | None) -> None:
    """The ``level`` contour as the cell edges between cells at or above it and cells below it
    (exact for a map of cells, where an interpolated line would invent values between levels),
    and its mark on the colour bar."""
    above = np.ma.filled(np.ma.asarray(values, dtype=float), np.nan) >= level
    known = np.isfinite(np.ma.filled(np.ma.asarray(values, dtype=float), np.nan))
    segments = []
    for i in range(above.shape[0]):
        for j in range(above.shape[1]):
            if j + 1 < above.shape[1] and known[i, j] and known[i, j + 1] and above[i, j] != above[i, j + 1]:
                segments.append(([x_edges[j + 1]] * 2, [y_edges[i], y_edges[i + 1]]))
            if i + 1 < above.shape[0] and known[i, j] and known[i + 1, j] and above[i, j] != above[i + 1, j]:
                segments.append(([x_edges[j], x_edges[j + 1]], [y_edges[i + 1]] * 2))
    for xs, ys in segments:
        ax.plot(xs, ys, color="red", linewidth=2.0, solid_capstyle="projecting")
    ax.plot([], [], color="red", linewidth=2.0, label=label or f"P = {level:g}")
    bar.ax.axhline(level, color="red", linewidth=1.5)


def plot_threshold_distribution(
    threshold_rpm,
    censored,
    max_operating_speed_rpm: float,
    *,
    bins="auto",
    title: str | None = None,
) -> Figure:
    """Histogram and empirical CDF of the threshold speed, with the MCOS as a vertical line.

    Censored samples (no threshold in the analysed range) are not binned; the legend counts
    them, and the CDF (over all samples) stops below the top of the analysed range.
    """
    dist = threshold_distribution(threshold_rpm, censored, max_operating_speed_rpm)
    t = np.asarray(threshold_rpm, dtype=float)
    c = np.asarray(censored, dtype=bool)
    fig = new_figure()
    ax = fig.add_subplot()
    if (~c).any():
        ax.hist(t[~c], bins=bins, color="tab:gray", alpha=0.6,
                label=f"threshold found ({(~c).sum()} samples)")
    ax.set_xlabel("Threshold speed of instability (r/min)")
    ax.set_ylabel("Samples per bin")
    cdf_ax = ax.twinx()
    ecdf = dist.ecdf
    cdf_ax.step(ecdf["threshold_rpm"], ecdf["cdf"], where="post", color="tab:blue",
                label="empirical CDF")
    cdf_ax.set_ylim(0, 1)
    cdf_ax.set_ylabel("P(threshold ≤ speed)")
    ax.axvline(max_operating_speed_rpm, color="tab:red", linestyle="--",
               label=f"MCOS {max_operating_speed_rpm:g} r/min")
    if dist.n_censored:
        ax.plot([], [], " ", label=f"{dist.n_censored} samples stable to "
                f"{dist.identified_up_to_rpm:g} r/min (censored)")
    handles, labels = ax.get_legend_handles_labels()
    more_handles, more_labels = cdf_ax.get_legend_handles_labels()
    ax.legend(handles + more_handles, labels + more_labels, loc="upper left", fontsize="small")
    ax.grid(True, alpha=0.3)
    if title:
        ax.set_title(title)
    return fig


def plot_sobol_total(
    names: Sequence[str],
    total,
    total_conf=None,
    *,
    first=None,
    first_conf=None,
    title: str | None = None,
) -> Figure:
    """Bar chart of total Sobol indices S_T with error bars (e.g. SALib's ``ST``, ``ST_conf``).

    ``first``/``first_conf`` (SALib's ``S1``, ``S1_conf``) add first-order bars beside them.
    Error bars are the half-widths of the confidence intervals as SALib reports them.
    """
    total = np.asarray(total, dtype=float)
    if len(names) != total.size:
        raise ValueError(f"names has {len(names)} entries but total has {total.size}")
    x = np.arange(total.size)
    width = 0.4 if first is not None else 0.6
    fig = new_figure((max(4.0, 0.7 * total.size + 2.0), 4.2))
    ax = fig.add_subplot()
    offset = width / 2 if first is not None else 0.0
    ax.bar(x - offset, total, width, yerr=total_conf, capsize=3, color="tab:blue",
           label="total $S_T$")
    if first is not None:
        ax.bar(x + offset, np.asarray(first, dtype=float), width, yerr=first_conf, capsize=3,
               color="tab:orange", label="first order $S_1$")
    ax.set_xticks(x, [axis_label(name) for name in names], rotation=30, ha="right")
    ax.set_ylabel("Sobol index (fraction of variance)")
    ax.set_ylim(bottom=min(0.0, float(np.nanmin(total)) - 0.05))
    ax.axhline(0.0, color="black", linewidth=0.8)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    if title:
        ax.set_title(title)
    return fig


def figure_png_bytes(fig: Figure, dpi: int = 150) -> bytes:
    """The figure rendered as PNG (Agg)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = 150) -> Path:
    """Write ``fig`` as a PNG at ``path`` atomically (rendered first, then temp + os.replace).

    The folder is created if needed; a failed rendering leaves an existing file untouched.
    """
    png = figure_png_bytes(fig, dpi=dpi)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_bytes(path, png)
