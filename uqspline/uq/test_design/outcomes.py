"""What a physical test measures, and the likelihood of it: the calibration's censored/locked model.

A test is a run-up at fixed settings (torque, spline oil flow, SFD supply pressure) to a speed
ceiling. At a parameter draw the model gives a :class:`Prediction`: the threshold speed of the
slipping rotor, the noise sd of a measured threshold (measurement, model–test discrepancy and
surrogate error in quadrature) and the probability that the couplings lock (§3.3; then the rotor
has no threshold below the speed limit). The outcome of the run (:class:`Outcomes`) is

* ``THRESHOLD``: the instability observed at a speed below the ceiling (its value, r/min);
* ``STABLE``: no instability up to the ceiling (right-censored);
* ``LOCKED``: only when the test also records whether the couplings slipped
  (``locking_observed``): no relative slip seen. Otherwise a locked run is a stable run, as in
  the calibration, whose tests table has no column for it.

:func:`log_likelihood` is the likelihood term of :func:`uqspline.uq.calibration.build_model`
with smoothed locking: ``P(locked)·Censored(Normal(limit, sd)) + (1 − P(locked))·Censored(Normal(
threshold, sd))`` at the ceiling (a test checks it against the PyMC model's log-likelihood).
:func:`simulate` draws outcomes from the same generative model with given uniform and normal
numbers, so that every candidate test sees the same random numbers (common random numbers).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import special

__all__ = ["LOCKED", "P_LOCKED_FLOOR", "STABLE", "THRESHOLD", "Outcomes", "Prediction", "log_likelihood",
           "log_likelihood_matrix", "log_likelihood_rows", "simulate"]

#: Outcome codes.
THRESHOLD, STABLE, LOCKED = 0, 1, 2
#: P(locked) is kept in [floor, 1 − floor], as in the calibration's mixture.
P_LOCKED_FLOOR = 1e-12
_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


@dataclass(frozen=True)
class Prediction:
    """The model's outcome distribution of one test at each parameter draw (arrays that broadcast
    together; a (1, m) array holds values shared by every row).

    Attributes
    ----------
    threshold_rpm : threshold speed of the slipping rotor, r/min (the speed limit when it has none).
    sd_rpm : sd of a measured threshold, r/min (> 0).
    p_locked : probability that the couplings lock in this run, in [0, 1].
    """

    threshold_rpm: np.ndarray
    sd_rpm: np.ndarray
    p_locked: np.ndarray

    def __post_init__(self) -> None:
        for k in ("threshold_rpm", "sd_rpm", "p_locked"):
            object.__setattr__(self, k, np.asarray(getattr(self, k), dtype=float))

    def take(self, index) -> "Prediction":
        """The prediction at some draws (``index`` into the first axis)."""
        return Prediction(self.threshold_rpm[index], self.sd_rpm[index], self.p_locked[index])


@dataclass(frozen=True)
class Outcomes:
    """Outcomes of one test, one per simulated run: ``kind`` (THRESHOLD, STABLE or LOCKED) and
    ``value_rpm`` (the observed threshold; the ceiling otherwise)."""

    kind: np.ndarray
    value_rpm: np.ndarray


def _log_weights(p_locked) -> tuple[np.ndarray, np.ndarray]:
    p = np.clip(np.asarray(p_locked, dtype=float), P_LOCKED_FLOOR, 1.0 - P_LOCKED_FLOOR)
    return np.log(p), np.log1p(-p)


def _log_normal_pdf(y, mean, sd):
    z = (y - mean) / sd
    return -0.5 * z * z - np.log(sd) - _LOG_SQRT_2PI


def _log_survival(ceiling, mean, sd):
    """log P(Y >= ceiling) for Y ~ N(mean, sd)."""
    return special.log_ndtr((mean - ceiling) / sd)


def log_likelihood(outcomes: Outcomes, prediction: Prediction, ceiling_rpm: float, limit_rpm: float,
                   locking_observed: bool = False) -> np.ndarray:
    """Log-likelihood of each outcome under the prediction (arrays broadcast against each other).

    THRESHOLD y: ``log[(1 − p) N(y | threshold, sd) + p N(y | limit, sd)]``; STABLE:
    ``log[(1 − p) P(threshold + e ≥ ceiling) + p P(limit + e ≥ ceiling)]`` (with
    ``locking_observed``: the slipping part only, and LOCKED: ``log p``).
    """
    kind = np.asarray(outcomes.kind)
    y = np.asarray(outcomes.value_rpm, dtype=float)
    s, sd = prediction.threshold_rpm, prediction.sd_rpm
    log_p, log_q = _log_weights(prediction.p_locked)
    with np.errstate(invalid="ignore", divide="ignore"):
        slipping_seen, slipping_stable = log_q + _log_normal_pdf(y, s, sd), log_q + _log_survival(ceiling_rpm, s, sd)
        if locking_observed:
            return np.where(kind == THRESHOLD, slipping_seen, np.where(kind == LOCKED, log_p, slipping_stable))
        if math.isfinite(limit_rpm):
            locked_seen = log_p + _log_normal_pdf(y, limit_rpm, sd)
            locked_stable = log_p + _log_survival(ceiling_rpm, limit_rpm, sd)
        else:   # no speed limit: a locked run is never seen unstable
            locked_seen, locked_stable = -np.inf, log_p
        observed = np.logaddexp(slipping_seen, locked_seen)
        stable = np.logaddexp(slipping_stable, locked_stable)
    return np.where(kind == THRESHOLD, observed, stable)


def _rows(prediction: Prediction, rows: np.ndarray) -> Prediction:
    """The prediction for some outcome rows: (n, m) arrays are sliced, (1, m) ones kept."""
    def part(a):
        return a if a.shape[0] == 1 else a[rows]

    return Prediction(part(prediction.threshold_rpm), part(prediction.sd_rpm), part(prediction.p_locked))


def _seen_fast(y: np.ndarray, pred: Prediction, limit_rpm: float, locking_observed: bool) -> np.ndarray:
    """log-likelihood of observed thresholds ``y`` (n, 1) under ``pred`` ((n, m) or (1, m)), the
    locked part of the mixture kept only where a draw more likely locks than slips."""
    log_p, log_q = _log_weights(pred.p_locked)
    z = (y - pred.threshold_rpm) / pred.sd_rpm
    out = -0.5 * z * z + (log_q - np.log(pred.sd_rpm) - _LOG_SQRT_2PI)
    out = np.array(np.broadcast_to(out, np.broadcast_shapes(y.shape, pred.threshold_rpm.shape)))
    if locking_observed or not math.isfinite(limit_rpm):
        return out
    mixed = np.broadcast_to(pred.p_locked > 0.5, out.shape)
    if mixed.any():
        b = np.broadcast_to(log_p + _log_normal_pdf(y, limit_rpm, pred.sd_rpm), out.shape)
        out[mixed] = np.logaddexp(out[mixed], b[mixed])
    return out


def log_likelihood_rows(outcomes: Outcomes, prediction: Prediction, ceiling_rpm: float, limit_rpm: float,
                        locking_observed: bool = False) -> np.ndarray:
    """``L[i, j]`` = log-likelihood of outcome ``i`` (outcomes (n,)) under column ``j`` of the
    prediction ((n, m): one row per outcome, or (1, m): the same draws for every outcome).

    The values of :func:`log_likelihood`, computed faster: each kind of outcome takes only its
    own branch; with a single prediction row a stable (or locked) row does not depend on ``i``;
    and for a draw that more likely slips than locks (p ≤ 1/2) the locked part of an observed
    threshold, a normal centred on the speed limit, is left out of the mixture. It is below e⁻³⁰
    of the slipping part whenever that part is within about seven sd of the observation, i.e.
    wherever the term can matter in a sum over draws.
    """
    kind, y = np.asarray(outcomes.kind), np.asarray(outcomes.value_rpm, dtype=float)
    arrays = (prediction.threshold_rpm, prediction.sd_rpm, prediction.p_locked)
    out = np.empty((kind.size, max(a.shape[-1] for a in arrays)))
    shared = all(a.shape[0] == 1 for a in arrays)
    for code in (THRESHOLD, STABLE, LOCKED):
        rows = np.flatnonzero(kind == code)
        if not rows.size:
            continue
        pred = _rows(prediction, rows)
        if code == THRESHOLD:
            out[rows] = _seen_fast(y[rows, None], pred, limit_rpm, locking_observed)
            continue
        first = rows[:1] if shared else rows
        part = log_likelihood(Outcomes(np.full((first.size, 1), code), np.full((first.size, 1), ceiling_rpm)), pred,
                              ceiling_rpm, limit_rpm, locking_observed)
        out[rows] = part
    return out


def log_likelihood_matrix(outcomes: Outcomes, prediction: Prediction, ceiling_rpm: float, limit_rpm: float,
                          locking_observed: bool = False) -> np.ndarray:
    """``L[i, j]`` = log-likelihood of outcome ``i`` (n,) under draw ``j`` of the prediction (m,):
    :func:`log_likelihood_rows` with one prediction row."""
    shared = Prediction(prediction.threshold_rpm[None, :], prediction.sd_rpm[None, :], prediction.p_locked[None, :])
    return log_likelihood_rows(outcomes, shared, ceiling_rpm, limit_rpm, locking_observed)


def simulate(prediction: Prediction, ceiling_rpm: float, limit_rpm: float, uniforms: np.ndarray,
             normals: np.ndarray, locking_observed: bool = False) -> Outcomes:
    """Outcomes from the likelihood's generative model with given random numbers.

    Run ``i`` locks when ``uniforms[i] < p_locked[i]``; its measured threshold is then
    ``limit + sd·normals[i]``, else ``threshold + sd·normals[i]``; it is observed when below the
    ceiling, else stable (LOCKED for a locked run when ``locking_observed``).
    """
    locked = np.asarray(uniforms) < prediction.p_locked
    y = np.where(locked, limit_rpm, prediction.threshold_rpm) + prediction.sd_rpm * np.asarray(normals)
    kind = np.where(y < ceiling_rpm, THRESHOLD, STABLE)
    if locking_observed:
        kind = np.where(locked, LOCKED, kind)
    return Outcomes(kind, np.where(kind == THRESHOLD, y, ceiling_rpm))
