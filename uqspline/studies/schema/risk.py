"""Tables of ``kind = "risk"`` studies: ``[risk]`` and its sub-tables (format: docs/risk_report.md).

Only what each key is, its type, default and bounds is declared here; the rules that need the
rig, the ``[settings]`` or the other keys (speeds inside the analysed range, settings the rig
accepts, levels inside the envelope, reference values, ...) are the kind's ``validate``
(:mod:`uqspline.studies.kinds.risk.config`). A default of None means "derived from the study".
"""
from __future__ import annotations

from uqspline.studies.schema import REQUIRED, Field, Table

#: Directions of an action search (:func:`uqspline.uq.risk.minimum_setting_for_target`).
ACTIONS = ("none", "smallest", "largest")
#: Where the uncertain inputs come from (``risk.input_source``).
INPUT_SOURCES = ("auto", "prior", "posterior")

MAP = Table({
    "parameter": Field("str", doc="the setting the map varies (default: the map's name), SI units"),
    "levels": Field("numbers", REQUIRED, doc="its levels (SI units), checked against the rig and the envelope"),
    "n": Field("int", low=1, doc="input samples per level, the first n of the design (default min(design.n, 512))"),
    "fixed": Field("table", table=Table({}, extra=Field("number"), doc="NAME = value, SI units"),
                   doc="the other settings of the map (default: their reference values)"),
    "action": Field("str", "none", choices=ACTIONS,
                    doc="search the smallest/largest level whose one-sided upper bound is below the target"),
    "confirm_n": Field("int", low=0, doc="stage-2 samples at a level with no instability (default: enough to "
                                         "show the target with no event, rounded up to a power of 2, with an "
                                         "action; else 0)"),
}, doc="[risk.maps.NAME]: P(unstable) over running speed × one operating setting")

CRITICAL_SPEEDS = Table({
    "n": Field("int", low=0, doc="samples of the structural inputs (default 128 with inputs, else 0)"),
    "inputs": Field("mapping", doc="[inputs]-style tables of structural inputs (dotted rig paths)"),
    "modes_up_to_rpm": Field("number", doc="higher critical speeds of the nominal structure searched up to here, "
                                           "r/min (default 3 × MCOS; at least MCOS)"),
}, doc="[risk.critical_speeds]: the first critical speed and the API separation margin as distributions")

SURROGATE = Table({
    "enabled": Field("bool", True, doc="train the classifier of 'unstable up to MCOS'"),
    "degree": Field("int", 2, low=1, doc="degree of its Legendre basis"),
    "n_per_cell": Field("int", 100_000, low=100, doc="input samples of its estimate per map level"),
    "sobol_n_base": Field("int", 4096, low=16, doc="base sample size of its Sobol' indices"),
    "max_training_runs": Field("int", 4000, low=10, doc="stage-1 runs it is trained on at most"),
    "cv": Field("int", 3, low=2, doc="folds of the cross-validated regularisation"),
}, doc="[risk.surrogate]: the probability classifier beside the Monte Carlo numbers")

RISK = Table({
    "min_operating_speed_rpm": Field("number", REQUIRED, low=0.0, open_low=True,
                                     doc="bottom of the operating range (separation-margin check), r/min, <= MCOS"),
    "target": Field("number", 1e-3, low=0.0, high=1.0, open_low=True, open_high=True,
                    doc="P(unstable up to MCOS) to stay below"),
    "confidence": Field("number", 0.95, low=0.0, high=1.0, open_low=True, open_high=True,
                        doc="level of every bound"),
    "speed_step_rpm": Field("number", 100.0, low=0.0, open_low=True,
                            doc="step of the speeds of P(unstable) against speed, r/min (unless speeds_rpm)"),
    "speeds_rpm": Field("numbers", doc="speeds of P(unstable) against speed, r/min, inside the analysed range"),
    "map_speeds_rpm": Field("numbers", doc="speeds of the maps, r/min (default: 10 over the analysed range)"),
    "envelope": Field("table", table=Table({}, extra=Field("range"), doc="NAME = [low, high], SI units"),
                      doc="the range of every operating setting the study varies"),
    "envelope_n": Field("int", low=0, doc="samples of the envelope block (default 1024 with an envelope, else 0)"),
    "maps": Field("tables", table=MAP, doc="[risk.maps.NAME] tables"),
    "critical_speeds": Field("table", table=CRITICAL_SPEEDS, doc="[risk.critical_speeds]"),
    "log_decrement_minimum": Field("number", 0.1, doc="API 617 acceptance level of the log decrement"),
    "margin_percentile": Field("number", 5.0, low=0.0, high=100.0, open_low=True, open_high=True,
                               doc="percentile of the threshold's separation margin from MCOS"),
    "quantile_levels": Field("numbers", (0.01, 0.05, 0.5, 0.95, 0.99), low=0.0, high=1.0, open_low=True,
                             open_high=True, doc="levels of the threshold quantiles reported"),
    "surrogate": Field("table", table=SURROGATE, doc="[risk.surrogate]"),
    "input_source": Field("str", "auto", choices=INPUT_SOURCES,
                          doc="prior, posterior (an error without a usable file) or auto"),
    "posterior_file": Field("str", doc="a posterior NetCDF, relative to the study file "
                                       "(default: search reports/calibration/)"),
    "posterior_variables": Field("table", table=Table({}, extra=Field("str"), doc="input name = variable name"),
                                 doc="input name → posterior variable name (default: the same names)"),
    "sensitivity_dir": Field("str", doc="a sensitivity study's output folder, relative to the study file "
                                        "(default reports/sensitivity)"),
}, doc="[risk]: the operating envelope, maps, targets and checks of a risk study", required=True)

TABLES = {"risk": RISK}
