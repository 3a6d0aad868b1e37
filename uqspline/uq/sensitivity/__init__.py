"""Global sensitivity analysis, thin over SALib 1.6: Sobol' indices and their convergence
(:mod:`.sobol`), Morris screening (:mod:`.morris`), PAWN (:mod:`.pawn`).

A *model* is any callable ``model(samples: DataFrame) -> DataFrame`` returning one row per
sample with the quantities of interest, a ``status`` column (``ok``, ``stable_in_range``,
``locked``, ``failed``) and a ``message`` column (:mod:`uqspline.uq.screening`). SALib works on the unit hypercube of the
space's independent scores; samples reach the model through ``space.from_unit``.

Failed and censored evaluations (the policy, also in ``docs/uq_methods.md``)
-----------------------------------------------------------------------------
SALib's Sobol' estimator returns ``S1 = ST = 0`` without a word when an output holds NaN, so
no analysis here ever hands it one.

- *Failed*: status ``failed``, or a NaN/inf output in a row that is not censored for that
  output. Default ``failed="raise"``: :class:`ModelEvaluationError` naming how many failed and
  the first messages. ``failed="drop"`` removes the smallest unit that keeps the estimator
  valid: a whole Saltelli group (the base point and its ``D`` or ``2D`` cross-samples) for
  Sobol', a whole trajectory for Morris, the row for PAWN. The indices are then those of
  the model *restricted to where it evaluates*, biased if failures cluster in a region; the
  number dropped is reported, and more than ``max_failed_fraction`` of the groups (default
  5 %) is refused anyway.
- *Censored*: an output whose value in some rows is not the quantity but a bound or a flag,
  e.g. the threshold speed where the rotor is ``stable_in_range`` or ``locked``. Declared by
  ``censored_outputs`` (a list of names, censored where the status is ``stable_in_range`` or
  ``locked``; or a mapping ``name -> statuses``) or by a boolean column ``<name>_censored`` in
  the model output. Sobol' and Morris refuse a censored output that has censored rows
  (:class:`CensoredOutputError`, naming the output and the count) and point to the smooth
  quantity (e.g. the stability margin, the largest eigenvalue real part). PAWN accepts
  censored rows with ``allow_censored=True`` when their reported values are finite; its
  indices then describe the distribution of the *reported* value.

SALib's delta analysis is not wrapped: in SALib 1.6 it reseeds numpy's global RNG and changes
the global warnings filter on every call, which a library must not do to its caller.
"""

from uqspline.uq.screening import (
    CENSORING_STATUSES,
    FAILED_POLICIES,
    STATUSES,
    CensoredOutputError,
    Model,
    ModelEvaluationError,
    OutputScreen,
    censored_masks,
    evaluate_model,
    screen_output,
)
from uqspline.uq.sensitivity.base import MorrisResult, SensitivityResult, SobolResult
from uqspline.uq.sensitivity.morris import morris_screening
from uqspline.uq.sensitivity.pawn import pawn_analysis, pawn_noise_level
from uqspline.uq.sensitivity.sobol import (
    plot_convergence,
    sobol_analysis,
    sobol_convergence,
)

__all__ = [
    # the model contract and the screening of its outputs (uqspline.uq.screening)
    "CENSORING_STATUSES", "FAILED_POLICIES", "STATUSES", "CensoredOutputError", "Model", "ModelEvaluationError",
    "OutputScreen", "censored_masks", "evaluate_model", "screen_output",
    # the analyses
    "MorrisResult", "SensitivityResult", "SobolResult", "morris_screening", "pawn_analysis", "pawn_noise_level",
    "plot_convergence", "sobol_analysis", "sobol_convergence",
]
