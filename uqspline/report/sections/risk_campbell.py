"""Two figures of the risk page and their blocks: the probabilistic Campbell diagram (bands of the
first forward mode's whirl frequency and of the smallest log decrement against speed, the
threshold distribution and the 1× line) and the map of P(unstable up to MCOS) over torque ×
spline oil flow of the envelope samples, on a logarithmic colour scale with the target marked.

The tables come computed (:mod:`uqspline.studies.kinds.risk.campbell`); nothing is solved here.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from uqspline.report.sections.risk_figures import setting_axis

if TYPE_CHECKING:
    from uqspline.report.sections.risk_results import RiskPage

__all__ = ["BANDS", "ENVELOPE_FLOOR", "add_campbell_section", "add_envelope_map_section", "campbell_bands",
           "plot_campbell", "plot_envelope_map"]

#: The percentiles of the bands (5 %, 50 %, 95 %).
BANDS = (0.05, 0.5, 0.95)
#: Lowest colour of the envelope map: a cell with no unstable sample is drawn at this value.
ENVELOPE_FLOOR = 1e-3


def campbell_bands(table: pd.DataFrame, column: str) -> pd.DataFrame:
    """Per speed, the 5 %, 50 % and 95 % points of ``column`` over the samples (NaN ignored)."""
    grouped = table.groupby("speed_rpm")[column]
    return pd.DataFrame({f"q{int(100 * q):02d}": grouped.quantile(q) for q in BANDS}).reset_index()


def plot_campbell(table: pd.DataFrame, threshold_rpm: np.ndarray, censored: np.ndarray, mcos_rpm: float) -> Figure:
    """Whirl frequency of the first forward mode (top) and smallest log decrement (bottom)
    against speed, as 5–95 % bands with the median; the threshold speeds' 5–95 % band and median
    (grey), MCOS (dashed) and the 1× line (top)."""
    fig = Figure(figsize=(7.0, 6.4), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    for ax, column, label in ((top, "whirl_frequency_rpm", "whirl frequency of the first forward mode (r/min)"),
                              (bottom, "min_log_decrement", "smallest log decrement")):
        b = campbell_bands(table, column)
        ax.fill_between(b["speed_rpm"], b["q05"], b["q95"], color="C0", alpha=0.3, label="5–95 % of the samples")
        ax.plot(b["speed_rpm"], b["q50"], color="C0", lw=1.6, label="median")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    speeds = table["speed_rpm"].to_numpy(dtype=float)
    top.plot([speeds.min(), speeds.max()], [speeds.min(), speeds.max()], "k-", lw=0.8, label="1× (running speed)")
    bottom.axhline(0.0, color="k", lw=0.8)
    found = np.asarray(threshold_rpm, dtype=float)[~np.asarray(censored, dtype=bool)]
    for ax in (top, bottom):
        if found.size:
            lo, med, hi = np.quantile(found, BANDS)
            ax.axvspan(lo, hi, color="0.6", alpha=0.25, label="threshold speed, 5–95 %")
            ax.axvline(med, color="0.35", lw=1.2, label="threshold speed, median")
        ax.axvline(mcos_rpm, color="k", ls="--", lw=1.0, label="MCOS")
    bottom.set_xlabel("running speed (r/min)")
    top.legend(fontsize="x-small", loc="upper left")
    return fig


def plot_envelope_map(table: pd.DataFrame, x: str, y: str, target: float, x_label: str, y_label: str) -> Figure:
    """P(unstable up to MCOS) per cell of ``x`` × ``y`` on a log colour scale from
    :data:`ENVELOPE_FLOOR` to 1; a cell with no unstable sample is hatched grey and annotated with
    its one-sided upper bound; cells at or above ``target`` are outlined in red."""
    fig = Figure(figsize=(6.4, 4.8), layout="constrained")
    ax = fig.subplots()
    norm = LogNorm(vmin=ENVELOPE_FLOOR, vmax=1.0)
    cmap = "viridis"
    mesh = None
    for r in table.to_dict(orient="records"):
        x0, x1, y0, y1 = r[f"{x}_low"], r[f"{x}_high"], r[f"{y}_low"], r[f"{y}_high"]
        value = max(float(r["p"]), ENVELOPE_FLOOR)
        if r["k"]:
            mesh = ax.pcolormesh([x0, x1], [y0, y1], [[value]], norm=norm, cmap=cmap)
        else:  # no unstable sample: only an upper bound, which a colour would overstate as known
            ax.add_patch(_cell(x0, x1, y0, y1, facecolor="0.92", edgecolor="0.6", hatch="//", lw=0.5))
        text = f"{r['p']:.2g}\n({r['k']}/{r['n']})" if r["k"] else f"< {r['upper_one_sided']:.2g}\n(0/{r['n']})"
        ax.text((x0 + x1) / 2, (y0 + y1) / 2, text, ha="center", va="center", fontsize="x-small",
                color="white" if r["k"] and value < 0.1 else "black", backgroundcolor="none")
        if r["p"] >= target:
            ax.add_patch(_cell(x0, x1, y0, y1, fill=False, edgecolor="red", lw=1.5))
    from matplotlib.cm import ScalarMappable

    bar = fig.colorbar(mesh or ScalarMappable(norm=norm, cmap=cmap), ax=ax, label="P(unstable up to MCOS)")
    bar.ax.axhline(target, color="red", lw=2)
    ax.set_xlim(table[f"{x}_low"].min(), table[f"{x}_high"].max())
    ax.set_ylim(table[f"{y}_low"].min(), table[f"{y}_high"].max())
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    return fig


def _cell(x0: float, x1: float, y0: float, y1: float, **style):
    from matplotlib.patches import Rectangle

    return Rectangle((x0, y0), x1 - x0, y1 - y0, **style)


def add_campbell_section(page: "RiskPage") -> None:
    """The probabilistic Campbell diagram, when the study computed one."""
    r = page.results
    if r.campbell is None or r.campbell.empty:
        return
    n = r.campbell["sample"].nunique()
    page.report.add_heading("Probabilistic Campbell diagram", level=3)
    page.report.add_figure(
        plot_campbell(r.campbell, r.reference["threshold_speed_rpm"], r.reference["censored"], page.mcos),
        caption=f"Campbell diagram of the first {n} input samples at the reference point: 5–95 % band and median of "
                "the first forward mode's whirl frequency (top; black: the 1× line) and of the smallest log decrement "
                "of the forward modes (bottom; below 0: unstable) against running speed; grey: the 5–95 % band and "
                f"median of the threshold speed over all {len(r.reference)} samples; dashed: MCOS. "
                "Data: campbell.csv.")


def add_envelope_map_section(page: "RiskPage") -> None:
    """The torque × oil-flow map of the envelope samples, when the envelope has both axes."""
    r = page.results
    if r.envelope_map is None or r.envelope_map.empty:
        return
    x, y = "torque_Nm", "spline_oil_flow_L_per_min"
    target = r.config.target
    page.report.add_heading("Map: P(unstable up to MCOS) over torque × spline oil flow (envelope)")
    page.report.add_figure(
        plot_envelope_map(r.envelope_map, x, y, target, setting_axis(x), setting_axis(y)),
        caption=f"P(unstable up to MCOS) of the {r.n_envelope} envelope samples (settings uniform over the envelope, "
                "the other envelope axes averaged over), binned by torque and spline oil flow, on a logarithmic "
                f"colour scale from {ENVELOPE_FLOOR:g} to 1; hatched grey: no unstable sample in the cell, which shows "
                f"its one-sided {page.level_txt} upper bound; red: cells at or above the target {target:g} (also its "
                "mark on the colour bar).")
    page.add_table(r.envelope_map, caption="P(unstable up to MCOS) per torque × oil-flow cell of the envelope")
