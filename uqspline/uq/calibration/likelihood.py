"""The PyMC model of the calibration: priors, the model threshold per test, one censored-normal term per test.

``threshold ~ Normal(model threshold, sqrt(sd_meas² + sd_discrepancy² + sd_surrogate²))``,
right-censored at the highest tested speed (``pm.Censored``); with analytic locking (§3.3) a run
is locked when γ = μT / slip threshold ≥ 1, either as a step or, with ``locking_sd_log`` > 0, as
a mixture of the locked and the slipping run.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from uqspline.uq.calibration.constants import RigConstants, sfd_damping
from uqspline.uq.calibration.data import CalibrationData
from uqspline.uq.calibration.forward_op import ForwardThresholdOp, ForwardThresholds
from uqspline.uq.calibration.priors import PriorSpec
from uqspline.uq.calibration.surrogate import ThresholdSurrogate

__all__ = ["CalibrationModel", "build_model"]


@dataclass(frozen=True, eq=False)
class CalibrationModel:
    """A built PyMC model and what the samplers need to know about it.

    Attributes
    ----------
    model : the ``pm.Model``.
    data : the observations.
    predictor : ``"surrogate"`` or ``"forward"``.
    op_inputs : the tensor fed to the black-box Op (forward predictor), for batched prefetching.
    evaluator : the :class:`ForwardThresholds` (forward predictor) or None.
    surrogate_sd_rpm : the surrogate error added to the noise.
    """

    model: Any
    data: CalibrationData
    predictor: str
    constants: RigConstants
    speed_limit_rpm: float
    op_inputs: Any = None
    evaluator: ForwardThresholds | None = None
    surrogate_sd_rpm: float = 0.0
    discrepancy: bool = True
    locking_sd_log: float = 0.0


def build_model(data: CalibrationData, priors: Mapping[str, PriorSpec], constants: RigConstants, *,
                surrogate: ThresholdSurrogate | None = None, evaluator: ForwardThresholds | None = None,
                surrogate_sd_rpm: float | None = None, discrepancy: bool = True,
                locking_sd_log: float = 0.05) -> CalibrationModel:
    """The calibration model: priors, the model threshold per test, one censored-normal term per test.

    Give exactly one of ``surrogate`` (differentiable: NUTS or SMC) or ``evaluator`` (the full
    model through a black-box Op: SMC only).

    Variables: the parameters of :data:`PARAMETERS`; ``threshold_model_rpm`` (dims ``test``),
    the model threshold (``speed_limit_rpm`` where the rotor has none below it, e.g. locked);
    ``sfd_damping_unsupplied_N_s_per_m``, the residual damping (1 − β0)·C_pureoil; the likelihood
    ``threshold_rpm`` = ``Censored(Normal(threshold_model_rpm, sd), upper=max_tested_speed_rpm)``
    observed at the threshold (or at the censoring point for a stable run), with
    ``sd² = measurement_sd² + discrepancy_sd² + surrogate_sd²``.

    Parameters
    ----------
    surrogate_sd_rpm : default ``surrogate.validation["rmse_rpm"]`` (0 for the full model).
    discrepancy : False fixes the discrepancy sd at 0 (the adequacy check: measurement noise only).
    locking_sd_log : 0: a run is locked exactly when μT reaches the slip threshold (a step in the
        likelihood: NUTS then needs tiny steps); > 0: the slip threshold is lognormal with this
        sd per run and the likelihood a mixture of the locked and the slipping run (smooth).
    """
    import pymc as pm

    surrogate_sd_rpm, limit = _noise_and_limit(data, constants, surrogate, evaluator, surrogate_sd_rpm)
    with pm.Model(coords={"test": list(data.test_id)}) as model:
        mu, scale, beta0 = (priors[v].rv() for v in ("mu", "clearance_scale", "sfd_gas_fraction"))
        sd_d = priors["discrepancy_sd_rpm"].rv() if discrepancy else None
        gamma, c_sfd = _test_conditions(data, constants, mu, beta0)
        slipping, op_inputs = _slipping_threshold(constants, gamma, c_sfd, mu, scale, beta0, surrogate, evaluator)
        upper, observed, sd = _censoring_and_noise(data, surrogate_sd_rpm, sd_d)
        if not constants.analytic_locking:
            _no_locking(slipping, upper, observed, sd)
        elif locking_sd_log == 0:
            _sharp_locking(gamma, slipping, upper, observed, sd, limit)
        else:
            _smoothed_locking(gamma, slipping, upper, observed, sd, limit, locking_sd_log)
    return CalibrationModel(model, data, "surrogate" if surrogate is not None else "forward", constants, limit,
                            op_inputs, evaluator, float(surrogate_sd_rpm), discrepancy, float(locking_sd_log))


def _noise_and_limit(data: CalibrationData, constants: RigConstants, surrogate: ThresholdSurrogate | None,
                     evaluator: ForwardThresholds | None, surrogate_sd_rpm: float | None) -> tuple[float, float]:
    """The surrogate sd added to the noise and the model's speed limit, checked."""
    if (surrogate is None) == (evaluator is None):
        raise ValueError("give exactly one of surrogate= or evaluator=")
    if surrogate is not None:
        if surrogate_sd_rpm is None:
            surrogate_sd_rpm = float(surrogate.validation.get("rmse_rpm", 0.0))
        limit = surrogate.speed_limit_rpm
        if surrogate.amplitude_law != constants.amplitude_law:
            raise ValueError(f"the surrogate was fitted to amplitude_law {surrogate.amplitude_law!r}, "
                             f"the rig uses {constants.amplitude_law!r}")
    else:
        surrogate_sd_rpm = 0.0 if surrogate_sd_rpm is None else surrogate_sd_rpm
        limit = evaluator.speed_limit_rpm
    if not math.isfinite(surrogate_sd_rpm) or surrogate_sd_rpm < 0:
        raise ValueError(f"surrogate_sd_rpm must be finite and >= 0, got {surrogate_sd_rpm}")
    if limit < np.max(data.max_tested_speed_rpm) + 1000:
        raise ValueError(f"the model's speed limit {limit} r/min must exceed the highest tested speed "
                         f"{np.max(data.max_tested_speed_rpm)} r/min by 1000 r/min or more")
    return surrogate_sd_rpm, limit


def _test_conditions(data: CalibrationData, constants: RigConstants, mu, beta0):
    """γ = μT / slip threshold and the SFD damping (Eqs. 73–74) of each test; records the
    residual damping (1 − β0)·C_pureoil of the unsupplied damper."""
    import pymc as pm
    import pytensor.tensor as pt

    torque = pt.as_tensor(np.asarray(data.torque_Nm))
    supply = pt.as_tensor(np.asarray(data.sfd_supply_pressure_gauge_Pa))
    gamma = mu * torque / constants.slip_threshold_Nm
    c_sfd = sfd_damping(beta0, supply, constants, xp=pt)
    pm.Deterministic("sfd_damping_unsupplied_N_s_per_m", sfd_damping(beta0, 0.0, constants, xp=pt))
    return gamma, c_sfd


def _slipping_threshold(constants: RigConstants, gamma, c_sfd, mu, scale, beta0,
                        surrogate: ThresholdSurrogate | None, evaluator: ForwardThresholds | None):
    """The threshold of the slipping rotor per test (``threshold_slipping_rpm``), from the
    surrogate or the black-box Op; also the Op's input tensor (None for the surrogate)."""
    import pymc as pm
    import pytensor.tensor as pt

    op_inputs = None
    if surrogate is not None:
        slipping = surrogate.threshold_rpm(gamma, c_sfd, pt.ones_like(gamma) * scale, xp=pt)
        if constants.analytic_locking:
            # the slipping branch at and beyond the lock limit: X0 -> 0, CL unbounded, the
            # threshold tends to wn (used only by the smoothed locking below).
            slipping = pt.switch(gamma >= 1.0, constants.first_critical_speed_rpm, slipping)
    else:
        op_inputs = pt.stack([mu, scale, beta0])
        slipping = ForwardThresholdOp(evaluator)(op_inputs)
    return pm.Deterministic("threshold_slipping_rpm", slipping, dims="test"), op_inputs


def _censoring_and_noise(data: CalibrationData, surrogate_sd_rpm: float, sd_d):
    """The censoring points, the observations and the noise sd of each test."""
    import pymc as pm
    import pytensor.tensor as pt

    # data containers, not constants: PyTensor's constant folding of the censoring test
    # (value == upper) trips a rewrite bug
    upper = pm.Data("max_tested_speed_rpm", np.asarray(data.max_tested_speed_rpm, dtype=float), dims="test")
    observed = pm.Data("observed_threshold_rpm", np.asarray(data.value_rpm, dtype=float), dims="test")
    # noise variance: measurement + surrogate error (a data container: a constant vector
    # here trips a PyTensor rewrite of the normal logp, harmlessly but loudly) + discrepancy
    var = pm.Data("noise_variance_without_discrepancy_rpm2",
                  np.asarray(data.measurement_sd_rpm, dtype=float) ** 2 + surrogate_sd_rpm**2, dims="test")
    sd = pt.sqrt(var + sd_d**2) if sd_d is not None else pt.sqrt(var)
    return upper, observed, sd


def _censored_term(pred, upper, observed, sd) -> None:
    """The likelihood ``threshold_rpm``: one normal term per test, right-censored at ``upper``."""
    import pymc as pm

    pm.Censored("threshold_rpm", pm.Normal.dist(mu=pred, sigma=sd), lower=None, upper=upper,
                observed=observed, dims="test")


def _no_locking(slipping, upper, observed, sd) -> None:
    """Locking decided by the forward model: the slipping threshold is the model's."""
    import pymc as pm
    import pytensor.tensor as pt

    pm.Deterministic("threshold_model_rpm", slipping, dims="test")
    pm.Deterministic("p_locked", pt.zeros_like(slipping), dims="test")
    _censored_term(slipping, upper, observed, sd)


def _sharp_locking(gamma, slipping, upper, observed, sd, limit: float) -> None:
    """Locked exactly when γ ≥ 1: then no threshold below the speed limit."""
    import pymc as pm
    import pytensor.tensor as pt

    pred = pm.Deterministic("threshold_model_rpm", pt.switch(gamma >= 1.0, limit, slipping), dims="test")
    pm.Deterministic("p_locked", pt.cast(gamma >= 1.0, "float64"), dims="test")
    _censored_term(pred, upper, observed, sd)


def _smoothed_locking(gamma, slipping, upper, observed, sd, limit: float, locking_sd_log: float) -> None:
    """Locked with probability P(tau <= mu T), ln tau ~ N(ln slip threshold, locking_sd_log) per run.

    The slip threshold of Eq. 72 read as known to a few per cent. A mixture of the locked run
    (no threshold below the limit) and the slipping one, each censored at the highest tested
    speed: still one likelihood term per test.
    """
    import pymc as pm
    import pytensor.tensor as pt

    z = pt.log(gamma) / locking_sd_log
    p_lock = pm.Deterministic("p_locked", 0.5 * pt.erfc(-z / math.sqrt(2.0)), dims="test")
    # kept off 0 and 1 so that the mixture's log weights and their gradients stay finite
    p_lock = pt.clip(p_lock, 1e-12, 1.0 - 1e-12)
    pm.Deterministic("threshold_model_rpm", pt.switch(gamma >= 1.0, limit, slipping), dims="test")
    comps = [pm.Censored.dist(pm.Normal.dist(mu=pt.ones_like(slipping) * limit, sigma=sd), lower=None, upper=upper),
             pm.Censored.dist(pm.Normal.dist(mu=slipping, sigma=sd), lower=None, upper=upper)]
    weights = pt.stack([p_lock, 1.0 - p_lock], axis=-1)
    pm.Mixture("threshold_rpm", w=weights, comp_dists=comps, observed=observed, dims="test")
