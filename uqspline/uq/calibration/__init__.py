"""Bayesian calibration of μ, spline clearance and SFD gas fraction against test outcomes.

The data are threshold speeds of instability at a few test conditions (Table 4 of Dai et al.
2023: two observed thresholds, three runs stable up to the highest tested speed), see
:mod:`uqspline.uq.calibration.data`. The calibrated parameters are

``mu``
    friction coefficient μ of the spline teeth (Eqs. 22, 26, 31; Fig. 16: ≈ 0.2 lubricated);
``clearance_scale``
    the radial clearance of every coupling divided by its design value in the rig file
    (Eq. 32; both couplings scale together, so a machining bias is one number);
``sfd_gas_fraction``
    β0 of Eq. 74, the gas fraction of the unsupplied SFD; its residual damping is
    (1 − β)·C_pureoil (Eq. 73);
``discrepancy_sd_rpm``
    the sd of a model–test discrepancy, added in quadrature to the measurement sd.

Likelihood (one term per test, :func:`build_model`): ``threshold ~ Normal(model threshold,
sqrt(sd_meas² + sd_discrepancy² + sd_surrogate²))``, right-censored at the highest tested speed
(``pm.Censored``). An observed threshold is a density term; a stable run is the probability that
the threshold lies above the highest tested speed. When μT reaches the slip threshold of §3.3
(``slip_criterion = "constant"``) the couplings are locked: the model has no threshold, which
explains a stable run. Locking is evaluated analytically (γ = μT/0.48 ≥ 1), never from a fit.

Two ways to evaluate the model threshold, two samplers:

* **NUTS on a surrogate** (:class:`ThresholdSurrogate`): polynomial chaos expansions of the
  first forward mode's log decrement at three speeds (smooth in the parameters, defined
  everywhere, unlike the threshold, which jumps where the rotor is stable), written in PyTensor;
  the threshold is the root of the quadratic interpolant of the decrement in ``wn/Ω``. Its
  validation error against the full model is added to the noise.
* **SMC on the full model** (``pm.sample_smc``) through a black-box PyTensor Op
  (:class:`ForwardThresholdOp`) calling :func:`uqspline.forward`. The kernel
  (:class:`BatchedIMH`) is PyMC's IMH kernel whose proposals are evaluated in one batched
  forward call per mutation step (PyMC evaluates particles one at a time; each forward call
  costs a model build of about 0.1 s); the algorithm is PyMC's.

The modules, one concept each: :mod:`~uqspline.uq.calibration.data` (the tests),
:mod:`~uqspline.uq.calibration.priors`, :mod:`~uqspline.uq.calibration.constants` (what the
likelihood needs from the rig), :mod:`~uqspline.uq.calibration.surrogate`,
:mod:`~uqspline.uq.calibration.forward_op` (the full model as a black box),
:mod:`~uqspline.uq.calibration.likelihood` (the PyMC model),
:mod:`~uqspline.uq.calibration.samplers`, :mod:`~uqspline.uq.calibration.posterior` (reading
posteriors, identification), :mod:`~uqspline.uq.calibration.predictive` (posterior predictive
and adequacy), :mod:`~uqspline.uq.calibration.evidence` (model comparison) and
:mod:`~uqspline.uq.calibration.simulation` (the simulation-based check). A study file runs them
through ``uqspline run studies/calibration.toml`` (:mod:`uqspline.studies.kinds.calibration`);
``docs/calibration.md`` documents priors, data format, outputs and what the Table 4 data do and
do not determine.
"""
from __future__ import annotations

from uqspline.uq.calibration.constants import RigConstants, forward_samples, rig_constants, sfd_damping
from uqspline.uq.calibration.data import CalibrationData, load_calibration_data
from uqspline.uq.calibration.evidence import (EVIDENCE_CHAIN_TOLERANCE, evidence_reliable, log_marginal_likelihood,
                                              model_comparison, prior_ratio, reweighted_log_marginal_likelihood)
from uqspline.uq.calibration.forward_op import ForwardThresholdOp, ForwardThresholds
from uqspline.uq.calibration.likelihood import CalibrationModel, build_model
from uqspline.uq.calibration.posterior import (divergences, identification, load_posterior, posterior_draws,
                                               posterior_summary, sampler_agreement, where_divergent,
                                               write_posterior)
from uqspline.uq.calibration.predictive import (best_fit_misfit, log_predictive_density, posterior_predictive,
                                                posterior_predictive_table)
from uqspline.uq.calibration.priors import (MODEL_PARAMETERS, PARAMETERS, PHYSICAL_RANGE, PRIOR_FIELDS, PriorError,
                                            PriorSpec, default_priors, prior_draws, priors_from_config)
from uqspline.uq.calibration.samplers import BatchedIMH, SamplerResult, run_nuts, run_smc
from uqspline.uq.calibration.simulation import locking_probability, simulate_outcomes, simulation_check
from uqspline.uq.calibration.surrogate import (FRICTION_VARIABLES, ThresholdSurrogate, check_surrogate_options,
                                               fit_threshold_surrogate, validate_surrogate)

__all__ = [
    "EVIDENCE_CHAIN_TOLERANCE",
    "FRICTION_VARIABLES",
    "MODEL_PARAMETERS",
    "PARAMETERS",
    "PHYSICAL_RANGE",
    "PRIOR_FIELDS",
    "BatchedIMH",
    "CalibrationData",
    "CalibrationModel",
    "ForwardThresholdOp",
    "ForwardThresholds",
    "PriorError",
    "PriorSpec",
    "RigConstants",
    "SamplerResult",
    "ThresholdSurrogate",
    "best_fit_misfit",
    "build_model",
    "check_surrogate_options",
    "default_priors",
    "divergences",
    "evidence_reliable",
    "fit_threshold_surrogate",
    "forward_samples",
    "identification",
    "load_calibration_data",
    "load_posterior",
    "locking_probability",
    "log_marginal_likelihood",
    "log_predictive_density",
    "model_comparison",
    "posterior_draws",
    "posterior_predictive",
    "posterior_predictive_table",
    "posterior_summary",
    "prior_draws",
    "prior_ratio",
    "priors_from_config",
    "reweighted_log_marginal_likelihood",
    "rig_constants",
    "run_nuts",
    "run_smc",
    "sampler_agreement",
    "sfd_damping",
    "simulate_outcomes",
    "simulation_check",
    "validate_surrogate",
    "where_divergent",
    "write_posterior",
]
