"""The probabilistic Campbell diagram and the torque × oil-flow map of a risk study.

:func:`campbell_table` takes the first samples of the reference point that ran (their μ, torque
and SFD damping, as the forward function used them), computes their eigenvalues against speed
through the batched evaluator (:func:`uqspline.physics.model.make_evaluator`) and keeps, per
sample and speed, the whirl frequency and log decrement of the first forward mode and the
smallest log decrement of all underdamped modes. :func:`envelope_map` bins the envelope samples
by torque and spline oil flow and gives P(unstable up to MCOS) per cell with its interval.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pandas as pd

from uqspline.physics.assembly import build_model
from uqspline.physics.model import OperatingPoints, first_forward_log_decrement, make_evaluator
from uqspline.physics.stability import log_decrement
from uqspline.studies.kinds.risk.plan import unstable
from uqspline.studies.store import FAILED
from uqspline.uq.risk import estimate_row
from uqspline.uq.risk.config import RiskConfig

__all__ = ["CAMPBELL_FILE", "CAMPBELL_SAMPLES", "CAMPBELL_SPEEDS", "campbell_table", "envelope_map"]

CAMPBELL_FILE = "campbell.csv"
#: Samples of the reference point drawn in the diagram, and its speeds (evenly over the range).
CAMPBELL_SAMPLES = 40
CAMPBELL_SPEEDS = 58

_RPM = 2.0 * np.pi / 60.0


def _forward_mode(lam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row of ``lam`` (..., 2n): whirl frequency (rad/s) and log decrement of the first
    forward mode (the lowest-frequency underdamped forward eigenvalue, as
    :func:`uqspline.physics.model.first_forward_log_decrement` picks it), and the smallest log
    decrement of the underdamped forward modes."""
    ok = np.isfinite(lam) & (lam.imag > 0) & (np.abs(lam.real) < lam.imag)
    some = ok.any(axis=-1)
    whirl = np.min(np.where(ok, lam.imag, np.inf), axis=-1)
    delta = np.where(ok, log_decrement(np.where(ok, lam, 1j)), np.inf)
    return (np.where(some, whirl, np.nan), first_forward_log_decrement(lam),
            np.where(some, delta.min(axis=-1), np.nan))


def campbell_table(study: Any, runs: pd.DataFrame, n: int = CAMPBELL_SAMPLES,
                   n_speeds: int = CAMPBELL_SPEEDS) -> pd.DataFrame | None:
    """Eigen-analysis against speed of the first ``n`` reference samples that ran: one row per
    sample and speed (``sample, speed_rpm, whirl_frequency_rpm, first_forward_log_decrement,
    min_log_decrement``); None when no reference sample ran."""
    ref = runs[(runs["block"] == "reference") & (runs["status"] != FAILED)].head(n)
    if ref.empty:
        return None
    model = build_model(study.rig)
    base = model.operating_point()
    points = [dataclasses.replace(base, mu=float(r.mu), torque_Nm=float(r.torque_Nm),
                                  sfd_damping_N_s_per_m=float(r.sfd_damping_N_s_per_m))
              for r in ref[["mu", "torque_Nm", "sfd_damping_N_s_per_m"]].itertuples()]
    lo, hi = study.settings.speed_range_rpm
    speeds = np.linspace(float(lo), float(hi), n_speeds) * _RPM
    evaluator = make_evaluator(model, OperatingPoints.of(points), reduced=True)
    lam = evaluator.eigenvalues(np.broadcast_to(speeds, (len(points), len(speeds))))
    whirl, first, smallest = _forward_mode(lam)
    return pd.DataFrame({"sample": np.repeat(ref["sample"].to_numpy(), len(speeds)),
                         "speed_rpm": np.tile(speeds / _RPM, len(points)),
                         "whirl_frequency_rpm": whirl.ravel() / _RPM,
                         "first_forward_log_decrement": first.ravel(), "min_log_decrement": smallest.ravel()})


def _edges(values: np.ndarray, bounds: tuple[float, float], k: int) -> np.ndarray:
    return np.linspace(float(bounds[0]), float(bounds[1]), k + 1) if bounds else np.quantile(values, np.linspace(0, 1, k + 1))


def envelope_map(cfg: RiskConfig, runs: pd.DataFrame, x: str = "torque_Nm", y: str = "spline_oil_flow_L_per_min",
                 bins: int = 4) -> pd.DataFrame | None:
    """P(unstable up to MCOS) of the envelope samples per cell of a ``bins`` × ``bins`` grid over
    ``x`` and ``y`` (two of the envelope's axes), with its Clopper–Pearson interval; None when the
    study has no envelope block or the envelope lacks either axis."""
    if x not in cfg.envelope or y not in cfg.envelope:
        return None
    env = runs[(runs["block"] == "envelope") & (runs["status"] != FAILED)]
    if env.empty:
        return None
    ex, ey = _edges(env[x].to_numpy(), cfg.envelope[x], bins), _edges(env[y].to_numpy(), cfg.envelope[y], bins)
    ix = np.clip(np.searchsorted(ex, env[x].to_numpy(), side="right") - 1, 0, bins - 1)
    iy = np.clip(np.searchsorted(ey, env[y].to_numpy(), side="right") - 1, 0, bins - 1)
    rows = []
    for i in range(bins):
        for j in range(bins):
            cell = env[(ix == i) & (iy == j)]
            if cell.empty:
                continue
            est = estimate_row(unstable(cell, cfg.max_continuous_speed_rpm), cfg.confidence)
            rows.append({f"{x}_low": ex[i], f"{x}_high": ex[i + 1], f"{y}_low": ey[j], f"{y}_high": ey[j + 1],
                         **{k: v for k, v in est.items() if k != "statement"}})
    return pd.DataFrame(rows)
