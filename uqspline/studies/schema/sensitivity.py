"""Tables of ``kind = "sensitivity"`` and ``kind = "surrogate"`` studies (``docs/sensitivity.md``).

``[sensitivity]`` (kind ``sensitivity`` only) and ``[surrogate]`` (kind ``surrogate``, or beside
``[sensitivity]``). The optional sub-tables ``[sensitivity.morris]`` and ``[sensitivity.pawn]``
switch an analysis on by being there, so they are read by :data:`MORRIS` and :data:`PAWN` when
given (:mod:`uqspline.studies.kinds.sensitivity.config`). What needs other keys, other tables or
the list of forward outputs (``n_base`` a power of 2, known and uncensored outputs, convergence
sizes, statuses, the probability targets) is checked by the kind's ``validate``.
"""
from __future__ import annotations

from uqspline.studies.schema import REQUIRED, Field, Table
from uqspline.uq.hypercube import SPACE_METHODS
from uqspline.uq.screening import FAILED_POLICIES
from uqspline.uq.surrogate import FIT_METHODS, GERMS

__all__ = ["MORRIS", "PAWN", "PROBABILITY", "SENSITIVITY", "SURROGATE", "TABLES"]

#: ``[sensitivity.morris]``: Morris screening, (D + 1) runs per trajectory.
MORRIS = Table({
    "trajectories": Field("int", REQUIRED, low=2, doc="Morris trajectories r: (D + 1) r runs"),
    "levels": Field("int", 4, low=2, doc="grid levels (even, SALib's Morris design)"),
    "outputs": Field("strings", doc="outputs screened (default: those of [sensitivity])"),
}, doc="[sensitivity.morris]: Morris elementary effects")

#: ``[sensitivity.pawn]``: PAWN on the ``[design]`` points.
PAWN = Table({
    "outputs": Field("strings", ("threshold_speed_rpm",), doc="outputs (censored ones allowed: their reported "
                                                              "values)"),
    "slides": Field("int", 10, low=2, doc="conditioning slices of each input"),
}, doc="[sensitivity.pawn]: PAWN (given data: the [design] points)")

SENSITIVITY = Table({
    "outputs": Field("strings", REQUIRED, doc="smooth forward outputs (the censored threshold speed and whirl ratio "
                                              "are refused)"),
    "n_base": Field("int", REQUIRED, low=4, doc="Saltelli base size N, a power of 2: N (D + 2) runs"),
    "convergence_n": Field("any", doc="list of powers of 2 <= n_base: nested prefixes of the one design "
                                      "(default: the powers of 2 from 32 below n_base)"),
    "num_resamples": Field("int", 100, low=10, doc="bootstrap resamples of SALib's confidence intervals"),
    "conf_level": Field("number", 0.95, low=0.0, open_low=True, high=0.999, doc="confidence level of the intervals"),
    "second_order": Field("bool", False, doc="second-order indices (another design, N (2D + 2) runs)"),
    "failed": Field("str", "raise", choices=FAILED_POLICIES, doc="refuse failed runs, or drop whole groups"),
    "max_failed_fraction": Field("number", 0.05, low=0.0, high=0.5, doc="most groups that may be dropped"),
    "seed": Field("int", low=0, doc="Saltelli seed (default: derived from the [design] seed)"),
    "morris": Field("mapping", doc="[sensitivity.morris] (read by MORRIS)"),
    "pawn": Field("mapping", doc="[sensitivity.pawn] (read by PAWN)"),
}, doc="[sensitivity]: Sobol' indices and their convergence, Morris, PAWN", required=True)

#: ``[surrogate.probability]``: probabilities on the surrogates and by classifiers.
PROBABILITY = Table({
    "below": Field("mapping", doc="output = value: P(output < value) on its surrogate (default: "
                                  "stability_margin = 0.0 when it is an output)"),
    "events": Field("any", ("ok", "locked"), doc="statuses, or lists of statuses: P(status in event) by classifiers"),
    "n": Field("int", 2**14, low=64, doc="Monte Carlo size (a power of 2: Sobol' points)"),
    "classifier_degree": Field("int", 2, low=1, doc="degree of the classifiers' orthonormal basis"),
    "conf_level": Field("number", 0.95, low=0.0, open_low=True, high=0.999, doc="confidence level of the intervals"),
}, doc="[surrogate.probability]: P(output < value) and P(status)")

SURROGATE = Table({
    "outputs": Field("strings", ("stability_margin",), doc="one polynomial chaos per output"),
    "degree": Field("any", (1, 2, 3, 4, 5, 6), doc="total degree in [0, 20], or candidates chosen by cv"),
    "fit_method": Field("str", "lstsq", choices=FIT_METHODS, doc="least squares, LARS or OMP"),
    "q": Field("number", 1.0, low=0.0, open_low=True, high=1.0, doc="hyperbolic truncation"),
    "cv": Field("any", "loo", doc='"loo" or an integer K >= 2 (K-fold)'),
    "germ": Field("str", "native", choices=GERMS, doc="variables of the expansion"),
    "validation_n": Field("int", 512, low=2, doc="size of the held-out validation design"),
    "validation_method": Field("str", "lhs", choices=SPACE_METHODS, doc="its sampling plan"),
    "target_relative_rmse": Field("number", 0.05, low=0.0, open_low=True, high=1.0,
                                  doc="RMSE / sd on the held-out design that counts as met"),
    "failed": Field("str", "raise", choices=FAILED_POLICIES, doc="refuse failed runs, or fit on the others"),
    "censored_statuses": Field("mapping", doc="output = [statuses] off its smooth branch"),
    "probability": Field("table", table=PROBABILITY, doc="[surrogate.probability]"),
}, doc="[surrogate]: validated polynomial chaos surrogates and status probabilities")

TABLES = {"sensitivity": SENSITIVITY, "surrogate": SURROGATE}
