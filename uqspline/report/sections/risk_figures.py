"""Figures and display units of the risk report (the generic figures are :mod:`uqspline.report.figures`).

An operating setting is shown in the unit of the paper's tables (the SFD supply pressure in MPa,
the spline oil flow in L/min); :func:`setting_display` gives its label, the factor from SI and the
unit, and :func:`setting_column` the column name of a table in that unit.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd
from matplotlib import patheffects
from matplotlib.figure import Figure
from matplotlib.ticker import FormatStrFormatter

from uqspline.physics.lubrication import OIL_FLOW
from uqspline.report.figures import axis_label, label_axes, new_figure, plot_probability_map

__all__ = [
    "MAP_FLOOR", "figure_histogram", "figure_locked_vs_torque", "figure_map_at_mcos", "figure_probability_map",
    "format_setting", "setting_axis", "setting_column", "setting_display",
]

# How a setting is shown on a page: label, factor from SI, unit. Others use figures.axis_label.
_DISPLAY = {
    "torque_Nm": ("torque T", 1.0, "N·m"),
    "sfd_supply_pressure_Pa": ("SFD supply pressure (gauge)", 1e-6, "MPa"),
    OIL_FLOW: ("spline oil flow", 1.0, "L/min"),
    "mu": ("friction coefficient μ", 1.0, ""),
    "sfd_damping_N_s_per_m": ("SFD damping", 1.0, "N·s/m"),
}


def setting_display(name: str) -> tuple[str, float, str]:
    """How the setting ``name`` is shown: (label, factor from SI, unit)."""
    if name in _DISPLAY:
        return _DISPLAY[name]
    return axis_label(name), 1.0, ""


def setting_axis(name: str) -> str:
    """Axis label of a setting, with its unit."""
    label, _, unit = setting_display(name)
    return f"{label} ({unit})" if unit else label


def setting_column(name: str) -> str:
    """The column name of a setting in the unit it is shown in (SFD pressure in MPa)."""
    return "sfd_supply_pressure_MPa" if name == "sfd_supply_pressure_Pa" else name


def format_setting(name: str, value: float) -> str:
    """A setting's SI value as shown: ``0.4 MPa``, ``1.5 L/min``."""
    _, scale, unit = setting_display(name)
    return f"{value * scale:g} {unit}".strip()


def figure_locked_vs_torque(table: pd.DataFrame, confidence: float) -> Figure:
    """P(locked) with its Clopper–Pearson band against torque, and γ's percentiles beside it."""
    fig = new_figure()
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
    fig = new_figure()
    ax = fig.add_subplot()
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if bins is None:
        bins = int(np.clip(1.5 * math.sqrt(max(v.size, 1)), 8, 40))
    ax.hist(v, bins=bins, color="tab:gray", alpha=0.7, label=f"{v.size} samples")
    for (x, label), style in zip(limits, ("--", ":", "-.", "-")):
        ax.axvline(x, color="tab:red", linestyle=style, label=label)
    return label_axes(fig, ax, xlabel, "Samples per bin", title)


#: Probabilities below this share the lowest colour of a map (a target lives around 1e-3).
MAP_FLOOR = 1e-4


def figure_probability_map(pmap, parameter: str, *, target: float | None = None,
                           mcos: float | None = None) -> Figure:
    """:func:`uqspline.report.figures.plot_probability_map` on a logarithmic colour scale from
    :data:`MAP_FLOOR` (values below it, zero included, take the lowest colour) to 1, the cells
    drawn to the true spacing of the speeds and levels, with the ``target`` contour and the MCOS
    as a vertical line."""
    fig = plot_probability_map(pmap, x_label="Running speed (r/min)", y_label=setting_axis(parameter),
                               colorbar_label=f"P(unstable) (log scale; below {MAP_FLOOR:g}: lowest colour)",
                               log_scale=True, floor=MAP_FLOOR, contour_level=target,
                               contour_label=f"target P = {target:g}" if target is not None else None)
    ax = fig.axes[0]
    speeds = np.sort(pmap.table[pmap.x].unique())
    levels = np.sort(pmap.table[pmap.y].unique())
    ax.set_xticks(speeds, [f"{v:g}" for v in speeds], rotation=45, ha="right")
    ax.set_yticks(levels, [f"{v:g}" for v in levels])
    if mcos is not None:
        # White with a black edge: visible on every colour of the map and in the legend.
        ax.axvline(mcos, color="white", linestyle="--", linewidth=1.5, label=f"MCOS {mcos:g} r/min",
                   path_effects=[patheffects.withStroke(linewidth=3, foreground="black")])
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), ncols=2, fontsize="x-small", frameon=False)
    return fig


def figure_map_at_mcos(table: pd.DataFrame, parameter: str, mcos: float, target: float) -> Figure:
    """P(unstable up to MCOS) against one setting: Monte Carlo with its band, the surrogate,
    and the target."""
    fig = new_figure()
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
    ax.set_xlabel(setting_axis(parameter))
    ax.set_ylabel(f"P(unstable at a speed ≤ MCOS {mcos:g} r/min)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return fig
