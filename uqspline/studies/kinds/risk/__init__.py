"""Probabilistic instability-risk reports: the ``kind = "risk"`` study.

Given a rig and what is known about its uncertain inputs (the study's ``[inputs.*]`` prior, or
the posterior draws of a calibration), a risk study estimates how likely the spline-friction
instability is across an operating envelope, what drives it and which setting keeps it below a
target, and writes one self-contained report (``index.html``, ``summary.md``, the tables as CSV,
``runs.parquet`` with every evaluation) through :mod:`uqspline.report.sections.risk`. Format of
the ``[risk]`` table and the decisions behind the numbers: ``docs/risk_report.md``.

What is computed, and from which runs
-------------------------------------
The rotor at input sample x is unstable at running speed Ω when Ω is at or above its threshold
speed of instability (the lowest speed at which an eigenvalue of D, Eq. 58, has a positive real
part), so P(unstable at Ω) = P(threshold ≤ Ω): **one** forward run per input sample covers the
whole speed range, and a map over speed × setting costs (setting levels × samples) runs. A sample
with no threshold in the analysed range is censored at the range's top and counted stable up to
it (:mod:`uqspline.uq.risk`). The runs come in blocks, all through one
:class:`~uqspline.studies.store.EvaluationStore` (a rerun reuses every stored row):

* ``reference``: ``design.n`` samples of the inputs at the reference operating point (the
  study's ``[overrides]``, else the rig's values, of the settings ``[risk]`` varies) →
  P(unstable) against speed, the threshold distribution against the maximum continuous operating
  speed (MCOS = ``settings.operating_speed_rpm``), the log-decrement checks at MCOS;
* ``map``: for each ``[risk.maps.NAME]``, every level of one setting × the first ``n`` of the
  same samples (common random numbers: with a Sobol' design they are a prefix of the reference
  samples, so the reference level is not run twice) → maps over speed × setting, P(locked) from
  γ over torque, and the action searches. A level whose first ``n`` samples show no instability
  up to MCOS gets ``confirm_n`` samples (the sequence continued), enough to state "below the
  target with the confidence" (:func:`uqspline.uq.risk.samples_needed_for_zero_failures`);
* ``envelope``: samples with the operating settings drawn uniformly over ``risk.envelope`` →
  P(unstable) at a random operating condition, the training set of the surrogate and the check of
  an action over the rest of the envelope;
* ``critical``: samples of structural inputs (``[risk.critical_speeds.inputs]``, e.g. the
  support stiffness the reference rig was tuned with) → the first critical speed and the API
  separation margin as distributions.

Small probabilities: every Monte Carlo number carries its binomial standard error and exact
Clopper–Pearson bounds; no event in n samples is stated as "below <one-sided bound>". Beside the
Monte Carlo numbers, a :class:`uqspline.uq.surrogate.ProbabilityClassifier` trained on all runs
gives P(unstable up to MCOS) per map cell from ``risk.surrogate.n_per_cell`` (10⁵) input samples;
its interval is sampling error only, and its own error is shown by its disagreement with the
Monte Carlo cells. The same classifier gives the Sobol' total indices of the risk when there is
no sensitivity report (``reports/sensitivity``).

Modules: :mod:`.config` (the ``[risk]`` table's cross-field rules and :class:`RiskConfig`),
:mod:`.plan` (input source and design), :mod:`.run` (evaluation and writing), :mod:`.analyse`
with :mod:`.critical`, :mod:`.surrogate` and :mod:`.actions` (every number of the page).
"""
from uqspline.studies.kinds.risk.analyse import CURVE_FILE
from uqspline.studies.kinds.risk.config import risk_config, validate
from uqspline.studies.kinds.risk.plan import DRAW, LABELS, load_input_source, plan_risk_design, status_blocks
from uqspline.studies.kinds.risk.run import RUNS_FILE, STORE_FILE, run, run_risk_study
from uqspline.uq.risk.config import InputSource, MapSpec, RiskConfig

__all__ = [
    "CURVE_FILE", "DRAW", "InputSource", "LABELS", "MapSpec", "RUNS_FILE", "RiskConfig", "STORE_FILE",
    "load_input_source", "plan_risk_design", "risk_config", "run", "run_risk_study", "status_blocks", "validate",
]
