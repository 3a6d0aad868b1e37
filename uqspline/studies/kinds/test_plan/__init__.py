"""``kind = "test_plan"``: which physical test to run next, ranked by expected information gain.

A study starts from the state of knowledge — a calibration posterior (``[test_plan] posterior``,
with its calibration folder) or the priors — and a candidate test space (``[test_plan.settings]``:
torque, spline oil flow, SFD supply pressure, speed ceiling, as levels or ranges, each level with
an optional cost), and reports, each with its Monte Carlo error: the EIG of every candidate about
the calibrated parameters (jointly and for μ, clearance and β0), a greedy plan of the budget's
tests, the expected reduction of each risk headline's uncertainty, the expected log Bayes factor
against another amplitude law, what no test of the space can identify (a full-model structural
check), the linear-Gaussian check of the estimators and the simulated campaign (plan against
random tests and the paper's matrix). The mathematics is :mod:`uqspline.uq.test_design`; format
and the loop (run the test, append its row, rerun the calibration, rerun the plan):
``docs/test_planning.md``.

Modules: :mod:`.sources` (the posterior, its calibration folder and the rig check),
:mod:`.config` (the ``[test_plan]`` table resolved, :func:`validate`), :mod:`.run` (the stages),
:mod:`.write` (the files and the report).
"""
from uqspline.studies.kinds.test_plan.config import PlanConfig, read_plan_config, validate
from uqspline.studies.kinds.test_plan.run import Results, run

__all__ = ["PlanConfig", "Results", "read_plan_config", "run", "validate"]
