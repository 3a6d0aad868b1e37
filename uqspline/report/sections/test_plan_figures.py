"""Figures of the test-plan report: EIG against each setting, the plan's gain, the campaign.

Each function receives computed tables (``ranking.csv``, ``plan.csv``, ``campaign.csv`` of a
test-plan study, SI columns) and returns a :class:`matplotlib.figure.Figure`; nothing is computed
here but maxima over the other settings. Pressures are shown in MPa, speeds in r/min.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from uqspline.report.figures import new_figure

__all__ = ["SETTING_LABELS", "plot_campaign", "plot_eig_by_setting", "plot_eig_map", "plot_plan"]

#: How each setting is shown: label and the factor from its SI column.
SETTING_LABELS = {
    "torque_Nm": ("torque T (N·m)", 1.0),
    "spline_oil_flow_L_per_min": ("spline oil flow (L/min)", 1.0),
    "sfd_supply_pressure_Pa": ("SFD supply pressure (MPa gauge)", 1e-6),
    "max_speed_rpm": ("speed ceiling (r/min)", 1.0),
}
_QUANTITIES = (("joint_eig", "joint (μ, clearance, β0, discrepancy)"), ("eig_mu", "μ"),
               ("eig_sfd_gas_fraction", "β0"), ("eig_clearance_scale", "clearance"),
               ("eig_discrepancy_sd_rpm", "discrepancy sd"))


def plot_eig_by_setting(ranking: pd.DataFrame) -> Figure:
    """One panel per setting: the largest EIG (over the other settings) at each of its levels,
    ± 2 Monte Carlo standard errors, for the joint EIG and each marginal one."""
    fig = Figure(figsize=(10.0, 7.0), layout="constrained")
    axes = fig.subplots(2, 2).ravel()
    for ax, (setting, (label, factor)) in zip(axes, SETTING_LABELS.items()):
        for column, name in _QUANTITIES:
            if column not in ranking:
                continue
            best = ranking.loc[ranking.groupby(setting)[column].idxmax()].sort_values(setting)
            ax.errorbar(best[setting] * factor, best[column], yerr=2 * best[f"{column}_se"], marker="o",
                        capsize=3, label=name)
        ax.set_xlabel(label)
        ax.set_ylabel("EIG (nats), best over the other settings")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small")
    return fig


def plot_eig_map(ranking: pd.DataFrame, column: str = "joint_eig") -> Figure:
    """EIG over torque × SFD supply pressure, the best over oil flow and ceiling."""
    best = ranking.groupby(["torque_Nm", "sfd_supply_pressure_Pa"])[column].max().unstack()
    fig = new_figure((6.4, 4.4))
    ax = fig.add_subplot()
    image = ax.imshow(best.to_numpy(), origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(best.shape[1]), [f"{p * 1e-6:.2g}" for p in best.columns])
    ax.set_yticks(range(best.shape[0]), [f"{t:.4g}" for t in best.index])
    ax.set_xlabel(SETTING_LABELS["sfd_supply_pressure_Pa"][0])
    ax.set_ylabel(SETTING_LABELS["torque_Nm"][0])
    fig.colorbar(image, ax=ax, label=f"{column.replace('_', ' ')} (nats)")
    return fig


def plot_plan(plan: pd.DataFrame, labels: Sequence[str]) -> Figure:
    """The batch EIG of the greedy plan after each step, ± 2 standard errors."""
    fig = new_figure()
    ax = fig.add_subplot()
    steps = plan["step"].to_numpy()
    ax.errorbar(steps, plan["batch_eig"], yerr=2 * plan["batch_eig_se"], marker="o", capsize=3)
    for s, e, text in zip(steps, plan["batch_eig"], labels):
        ax.annotate(text, (s, e), textcoords="offset points", xytext=(6, -12), fontsize="x-small")
    ax.set_xticks(steps)
    ax.set_xlabel("tests in the plan")
    ax.set_ylabel("expected information gain (nats)")
    ax.grid(True, alpha=0.3)
    return fig


def plot_campaign(campaign: pd.DataFrame) -> Figure:
    """Posterior sd ÷ sd before the campaign of log μ and logit β0, per replication and strategy."""
    fig = new_figure((8.0, 3.8))
    axes = fig.subplots(1, 2)
    strategies = list(dict.fromkeys(campaign["strategy"]))
    for ax, (column, name) in zip(axes, (("sd_ratio_mu", "log μ"), ("sd_ratio_sfd_gas_fraction", "logit β0"))):
        data = [campaign.loc[campaign.strategy == s, column].to_numpy() for s in strategies]
        ax.boxplot(data)
        ax.set_xticks(range(1, len(strategies) + 1), strategies)
        for k, values in enumerate(data, 1):
            ax.plot(np.full(values.size, k) + np.linspace(-0.08, 0.08, values.size), values, ".", color="0.3")
        ax.set_ylabel(f"posterior sd / sd before, {name}")
        ax.grid(True, alpha=0.3)
    return fig
