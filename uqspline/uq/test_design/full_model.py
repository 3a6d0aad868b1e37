"""The full forward model at (parameter draw, test condition) pairs: samples, thresholds, structure.

The surrogate is the calibration's fast path; three things are asked of the full model instead:

* the **structural check** (:func:`structural_design`, :func:`structural_effects`): does a
  parameter enter the outcome of any candidate test at all? Each parameter is moved between
  the 5 % and 95 % points of the knowledge at a few base draws and every test condition; a
  parameter whose move changes no threshold by more than a tolerance and no P(locked) is not
  identifiable by any test of the space — a property of the model, not a small EIG (the
  clearance under the X0 law, ``docs/calibration.md``);
* the **other model form** (e.g. the clearance amplitude law, for which no surrogate is
  fitted): thresholds at its posterior draws (:func:`tabulated_predictions`);
* the **truths** of the simulated campaign.

The runs themselves go through the caller (a study's evaluation store): these functions build
the sample tables (:func:`slipping_samples`, one row per pair that can slip, γ < 1) and read the
thresholds back (:func:`thresholds_of`).
"""
from __future__ import annotations

from collections.abc import Sequence
import numpy as np
import pandas as pd

from uqspline.uq.calibration import RigConstants, forward_samples, locking_probability
from uqspline.uq.test_design.outcomes import Prediction
from uqspline.uq.test_design.surrogate_model import NUISANCE, noise_sd_rpm, run_friction

__all__ = ["CONDITION_COLUMNS", "conditions_of", "pairs", "slipping_samples", "structural_design",
           "structural_effects", "tabulated_predictions", "thresholds_of"]

#: The settings that decide a model run (the ceiling and the measurement sd do not).
CONDITION_COLUMNS = ("torque_Nm", "spline_oil_flow_L_per_min", "sfd_supply_pressure_Pa")


def conditions_of(tests: pd.DataFrame) -> tuple[pd.DataFrame, np.ndarray]:
    """The distinct test conditions and, for each test, the row of its condition."""
    keys = tests.loc[:, list(CONDITION_COLUMNS)].astype(float)
    conditions = keys.drop_duplicates().reset_index(drop=True)
    lookup = {tuple(r): i for i, r in enumerate(conditions.itertuples(index=False))}
    return conditions, np.array([lookup[tuple(r)] for r in keys.itertuples(index=False)], dtype=int)


def pairs(draws: pd.DataFrame, conditions: pd.DataFrame, draw_index=None, condition_index=None) -> pd.DataFrame:
    """One row per (draw, condition) pair: ``draw``, ``condition``, the draw's parameters and the
    condition's settings (all pairs when no indices are given)."""
    if draw_index is None:
        draw_index = np.repeat(np.arange(len(draws)), len(conditions))
        condition_index = np.tile(np.arange(len(conditions)), len(draws))
    frame = draws.iloc[np.asarray(draw_index)].reset_index(drop=True)
    frame = pd.concat([frame, conditions.iloc[np.asarray(condition_index)].reset_index(drop=True)], axis=1)
    return frame.assign(draw=np.asarray(draw_index), condition=np.asarray(condition_index))


def _friction(rows: pd.DataFrame, full_flow_L_per_min: float) -> np.ndarray:
    """μ of each pair's run at its oil flow."""
    mu = np.empty(len(rows))
    flows = rows["spline_oil_flow_L_per_min"].to_numpy(dtype=float)
    for q in np.unique(flows):
        at = flows == q
        theta = {k: rows[k].to_numpy(dtype=float)[at] for k in ("mu", *NUISANCE) if k in rows.columns}
        mu[at] = run_friction(theta, float(q), full_flow_L_per_min)
    return mu


def slipping_samples(rows: pd.DataFrame, constants: RigConstants, full_flow_L_per_min: float,
                     amplitude_law: str | None = None) -> tuple[np.ndarray, pd.DataFrame]:
    """The forward-model samples of the pairs that can slip (γ = μT / slip threshold < 1).

    Returns the mask of those rows and their sample table (:func:`uqspline.uq.calibration.
    forward_samples`, with ``model.amplitude_law`` when given)."""
    mu = _friction(rows, full_flow_L_per_min)
    torque = rows["torque_Nm"].to_numpy(dtype=float)
    keep = mu * torque / constants.slip_threshold_Nm < 1.0
    r = rows[keep]
    samples = forward_samples(constants, mu[keep], torque[keep], r["clearance_scale"].to_numpy(dtype=float),
                              r["sfd_supply_pressure_Pa"].to_numpy(dtype=float),
                              gas_fraction=r["sfd_gas_fraction"].to_numpy(dtype=float))
    if amplitude_law is not None:
        samples["model.amplitude_law"] = amplitude_law
    return keep, samples


def thresholds_of(keep: np.ndarray, outputs: pd.DataFrame, constants: RigConstants, limit_rpm: float) -> np.ndarray:
    """Threshold of every pair (r/min): the model's for the slipping ones (``limit_rpm`` when
    it has none in the range), wn for the locked ones (the calibration's slipping branch at γ ≥ 1).

    Raises ValueError when a run failed (a failure is never read as a threshold)."""
    failed = outputs["status"].to_numpy() == "failed"
    if failed.any():
        raise ValueError(f"{int(failed.sum())} forward runs failed: {outputs.loc[failed, 'message'].iloc[0]}")
    values = np.where(outputs["censored"].to_numpy(dtype=bool), limit_rpm, outputs["threshold_speed_rpm"].to_numpy())
    out = np.full(keep.shape, constants.first_critical_speed_rpm)
    out[keep] = values
    return out


def tabulated_predictions(draws: pd.DataFrame, thresholds: np.ndarray, tests: pd.DataFrame, test_condition: np.ndarray,
                          constants: RigConstants, locking_sd_log: float, full_flow_L_per_min: float) -> list[Prediction]:
    """The :class:`Prediction` of every test at ``draws`` from full-model thresholds
    (``thresholds[draw, condition]``, r/min): locking and noise as in the surrogate model, no
    surrogate error."""
    theta = {k: draws[k].to_numpy(dtype=float) for k in draws.columns}
    out = []
    for c, test in enumerate(tests.to_dict("records")):
        mu = run_friction(theta, float(test["spline_oil_flow_L_per_min"]), full_flow_L_per_min)
        p = locking_probability(mu, float(test["torque_Nm"]), constants, locking_sd_log)
        sd = noise_sd_rpm(theta, test["measurement_sd_rpm"], 0.0)
        out.append(Prediction(thresholds[:, test_condition[c]], sd, p))
    return out


def structural_design(draws: pd.DataFrame, conditions: pd.DataFrame, parameters: Sequence[str], *, n_base: int = 3,
                      seed: int = 0, quantiles: tuple[float, float] = (0.05, 0.95)) -> pd.DataFrame:
    """Pairs for the structural check: ``n_base`` base draws; each parameter set to the
    knowledge's two ``quantiles`` in turn (columns ``parameter``, ``level``, ``base``), at every
    condition."""
    base = np.random.default_rng(seed).choice(len(draws), min(n_base, len(draws)), replace=False)
    blocks = []
    for name in parameters:
        for level, q in enumerate(quantiles):
            rows = draws.iloc[base].reset_index(drop=True).copy()
            rows[name] = float(np.quantile(draws[name], q))
            block = pairs(rows, conditions)
            blocks.append(block.assign(parameter=name, level=level, base=base[block["draw"].to_numpy()]))
    return pd.concat(blocks, ignore_index=True)


def structural_effects(design: pd.DataFrame, thresholds: np.ndarray, constants: RigConstants, locking_sd_log: float,
                       full_flow_L_per_min: float, tolerance_rpm: float) -> pd.DataFrame:
    """Per parameter: the largest change of the threshold (between pairs that both slip) and of
    P(locked) when it moves between its two levels, where it happens, and the verdict
    ``not identifiable`` (no change above ``tolerance_rpm`` and none of P(locked) above 1e-6)
    or ``enters the outcome``."""
    frame = design.assign(threshold_rpm=thresholds,
                          p_locked=locking_probability(_friction(design, full_flow_L_per_min), design["torque_Nm"],
                                                       constants, locking_sd_log))
    rows = []
    for name, sub in frame.groupby("parameter", sort=False):
        wide = sub.pivot_table(index=["base", "condition"], columns="level", values=["threshold_rpm", "p_locked"])
        slip = (wide[("p_locked", 0)] < 0.5) & (wide[("p_locked", 1)] < 0.5)
        dthr = (wide[("threshold_rpm", 1)] - wide[("threshold_rpm", 0)]).abs().where(slip, 0.0)
        dlock = (wide[("p_locked", 1)] - wide[("p_locked", 0)]).abs()
        where = dthr.idxmax()[1] if len(dthr) else -1
        rows.append({"parameter": name, "max_threshold_change_rpm": float(dthr.max()),
                     "condition_of_max": int(where), "max_p_locked_change": float(dlock.max()),
                     "pairs": int(len(wide)),
                     "verdict": ("not identifiable" if dthr.max() <= tolerance_rpm and dlock.max() <= 1e-6
                                 else "enters the outcome")})
    return pd.DataFrame(rows)
