"""Figures of one rig analysis (matplotlib, Agg): Campbell, stability, Bode, mode shape.

Each function takes the table from :mod:`uqspline.physics.analyses` and returns a Figure; speeds are in
r/min on the axes.
"""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402


def campbell_figure(campbell: pd.DataFrame, first_critical_rpm: float | None = None, threshold_rpm: float | None = None):
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for (direction, mode), g in campbell.groupby(["direction", "mode"]):
        style = "-" if direction == "forward" else "--"
        ax.plot(g["speed_rpm"], g["undamped_frequency_rpm"], style, lw=1.2,
                color=f"C{mode}", label=f"{direction} {mode + 1}" if mode < 3 else None)
    s = campbell["speed_rpm"].to_numpy()
    ax.plot([s.min(), s.max()], [s.min(), s.max()], "k:", lw=1, label="1× running speed")
    if first_critical_rpm:
        ax.axvline(first_critical_rpm, color="0.4", lw=0.8)
        ax.annotate(f"first critical {first_critical_rpm:.0f} r/min", (first_critical_rpm, 0), xytext=(4, 8),
                    textcoords="offset points", fontsize=8)
    if threshold_rpm:
        ax.axvline(threshold_rpm, color="C3", lw=1)
        ax.annotate(f"threshold {threshold_rpm:.0f} r/min", (threshold_rpm, s.max() * 0.9), xytext=(4, 0),
                    textcoords="offset points", fontsize=8, color="C3")
    ax.set_xlabel("running speed (r/min)")
    ax.set_ylabel("whirl frequency (r/min)")
    ax.set_ylim(0, max(s.max() * 1.6, 1))
    ax.set_title("Campbell diagram (solid: forward, dashed: backward whirl)")
    ax.legend(fontsize=7, ncol=2, loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def stability_figure(stability: pd.DataFrame, threshold_rpm: float | None = None):
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    a1.plot(stability["speed_rpm"], stability["max_real_part_1_per_s"], "C0")
    a1.axhline(0, color="k", lw=0.8)
    a1.set_ylabel("largest real part (1/s)")
    a1.set_yscale("symlog", linthresh=1e-2)
    a2.plot(stability["speed_rpm"], stability["min_log_decrement"], "C1")
    a2.axhline(0, color="k", lw=0.8)
    a2.axhline(0.1, color="0.5", lw=0.8, ls="--")
    a2.annotate("API 617 log dec 0.1", (stability["speed_rpm"].iloc[0], 0.1), fontsize=7, xytext=(2, 2),
                textcoords="offset points")
    a2.set_yscale("symlog", linthresh=1e-3)
    a2.set_ylabel("smallest log decrement")
    a2.set_xlabel("running speed (r/min)")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        if threshold_rpm:
            a.axvline(threshold_rpm, color="C3", lw=1)
    a1.set_title("Stability against running speed" + (f" (threshold {threshold_rpm:.0f} r/min)" if threshold_rpm else ""))
    fig.tight_layout()
    return fig


def bode_figure(bode: pd.DataFrame):
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    for label, g in bode.groupby("node_label", sort=False):
        a1.semilogy(g["speed_rpm"], g["amplitude_m"] * 1e6, label=label)
        a2.plot(g["speed_rpm"], g["phase_deg"], label=label)
    a1.set_ylabel("amplitude (µm)")
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel("running speed (r/min)")
    a1.legend(fontsize=7)
    a1.set_title("Unbalance response (Bode)")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def mode_shape_figure(shape: pd.DataFrame):
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for shaft, g in shape.groupby("shaft", sort=False):
        ax.plot(g["position_m"], g["real"], "o-", ms=3, label=f"{shaft} (real part)")
        ax.plot(g["position_m"], g["amplitude"], ":", lw=1, color=ax.lines[-1].get_color())
    ax.axhline(0, color="k", lw=0.6)
    s, w = shape["speed_rpm"].iloc[0], shape["whirl_frequency_rpm"].iloc[0]
    ax.set_title(f"Least stable mode at {s:.0f} r/min (whirl {w:.0f} r/min, ratio {w / s:.2f})")
    ax.set_xlabel("axial position (m)")
    ax.set_ylabel("lateral displacement (normalised)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


__all__ = ["campbell_figure", "stability_figure", "bode_figure", "mode_shape_figure"]
