"""Figures of the sensitivity report: Morris μ* against σ, SALib's Sobol' indices beside the
polynomial chaos's, and the labels of the inputs (matplotlib Figure objects, no pyplot registry)."""
from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from uqspline.report.figures import plot_sobol_total

__all__ = ["label", "plot_index_comparison", "plot_morris", "plot_sobol"]

_LABEL_UNITS = {"N_per_m": "N/m", "N_s_per_m": "N·s/m", "N_m_per_rad": "N·m/rad", "Nm": "N·m", "Pa": "Pa",
                "rpm": "r/min", "m": "m", "s": "s"}


def label(name: str) -> str:
    """Tick label: ``bearings.b1.stiffness_N_per_m`` -> ``b1 stiffness (N/m)``."""
    parts = name.split(".")
    leaf, owner = parts[-1], (parts[-2] + " " if len(parts) > 2 else "")
    for suffix in sorted(_LABEL_UNITS, key=len, reverse=True):
        if leaf.endswith("_" + suffix):
            return f"{owner}{leaf[: -len(suffix) - 1].replace('_', ' ')} ({_LABEL_UNITS[suffix]})"
    return owner + leaf.replace("_", " ")


def plot_morris(result: Any, output: str) -> Figure:
    """μ* against σ of the elementary effects with μ* CI bars, one point per input."""
    t = result.indices[output]
    fig = Figure(figsize=(6.0, 4.4), layout="constrained")
    ax = fig.add_subplot()
    ax.errorbar(t["mu_star"], t["sigma"], xerr=t["mu_star_conf"], fmt="o", capsize=3)
    for param, r in t.iterrows():
        ax.annotate(label(param), (r["mu_star"], r["sigma"]), fontsize="x-small", xytext=(4, 3), textcoords="offset points")
    ax.set_xlabel(f"mu* of {output} (output units per unit of input CDF)")
    ax.set_ylabel("sigma of the elementary effects")
    ax.set_title(f"Morris screening: {output}", fontsize="medium")
    ax.grid(True, alpha=0.3)
    return fig


def plot_index_comparison(table: pd.DataFrame, output: str) -> Figure:
    """SALib's S1 and ST (bars, CI half-widths) beside the polynomial chaos's (markers)."""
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
    ax.set_xticks(x, [label(p) for p in t["parameter"]], rotation=30, ha="right", fontsize="small")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylabel("Sobol index")
    ax.set_title(f"{output}: SALib and polynomial chaos", fontsize="medium")
    ax.legend(fontsize="x-small")
    ax.grid(True, axis="y", alpha=0.3)
    return fig


def plot_sobol(result: Any, output: str, n_base: int) -> Figure:
    """SALib's total and first-order indices of ``output`` with their CI half-widths."""
    t = result.indices[output]
    return plot_sobol_total([label(p) for p in t.index], t["ST"], t["ST_conf"], first=t["S1"],
                            first_conf=t["S1_conf"],
                            title=f"Sobol' indices of {output} (N = {n_base}, {result.design.n} runs)")
