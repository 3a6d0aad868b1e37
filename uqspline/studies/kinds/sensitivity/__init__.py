"""Sensitivity and surrogate studies of the forward model (``kind = "sensitivity"`` and
``kind = "surrogate"``; format and decisions in ``docs/sensitivity.md``).

A study is the loaded study file (:class:`~uqspline.studies.spec.Study`: rig after
``[overrides]``, ``[settings]``, ``[inputs.NAME]``, ``[design]``, and the kind's own
``[sensitivity]`` / ``[surrogate]`` tables read by :mod:`uqspline.studies.schema.sensitivity`).
:func:`run_sensitivity_study` evaluates, through :func:`uqspline.studies.evaluate.evaluate` and
one :class:`~uqspline.studies.store.EvaluationStore` at ``<out_dir>/store.sqlite`` (so a killed
or repeated run reuses every stored evaluation):

* a Saltelli design of ``n_base`` base points: Sobol' first and total indices with bootstrap
  CIs (:func:`uqspline.uq.sensitivity.sobol_analysis`) and their convergence over the nested
  prefixes of the same design (:func:`~uqspline.uq.sensitivity.sobol_convergence`);
* Morris trajectories (:func:`~uqspline.uq.sensitivity.morris_screening`);
* the space-filling ``[design]``: PAWN indices (given data; accepts the censored threshold
  speed as reported), the training set of the polynomial chaos surrogates and of the status
  classifiers;
* a held-out validation design: R², RMSE / sd and worst error of every surrogate.

A surrogate study does the last two only. What this package adds to the libraries is plumbing
and honesty: outputs that the forward function censors (the threshold speed) are refused by
Sobol'/Morris when the study is loaded, and by the polynomial chaos when censored rows occur;
the stability margin is refused by the polynomial chaos where a coupling locks (its friction
terms vanish there: a jump); a failed evaluation is never handed to SALib or chaospy (the
``failed`` policy of :mod:`uqspline.uq.sensitivity`), every failure is written to
``failures.csv``, and every refusal is recorded with its reason instead of a number. The
probability of instability or locking comes from Monte Carlo on the surrogate of the smooth
margin and from classifiers of the status, each beside the plain frequency in the model runs.

Modules: :mod:`.config` (the analyses a study asks for, ``validate``), :mod:`.evaluations`,
:mod:`.analyses`, :mod:`.probabilities`, :mod:`.results`, :mod:`.write` (the page itself is
:mod:`uqspline.report.sections.sensitivity`), :mod:`.run`, :mod:`.status` (the blocks
``uqspline status`` counts).
"""
from uqspline.report.sections.sensitivity import OUTPUT_MEANINGS, STATUS_MEANINGS
from uqspline.report.sections.sensitivity_figures import (
    plot_index_comparison,
    plot_morris,
)
from uqspline.studies.kinds.sensitivity.config import (
    CENSORED_OUTPUTS,
    SMOOTH_OUTPUTS,
    StudyConfig,
    study_config,
    validate,
)
from uqspline.studies.kinds.sensitivity.results import StudyResult, SurrogateOutcome
from uqspline.studies.kinds.sensitivity.run import run, run_sensitivity_study
from uqspline.studies.kinds.sensitivity.status import status_blocks
from uqspline.uq.sensitivity import pawn_noise_level

__all__ = [
    "CENSORED_OUTPUTS",
    "OUTPUT_MEANINGS",
    "SMOOTH_OUTPUTS",
    "STATUS_MEANINGS",
    "StudyConfig",
    "StudyResult",
    "SurrogateOutcome",
    "pawn_noise_level",
    "plot_index_comparison",
    "plot_morris",
    "run",
    "run_sensitivity_study",
    "status_blocks",
    "study_config",
    "validate",
]
