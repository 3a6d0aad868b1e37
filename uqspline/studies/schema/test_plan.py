"""Tables of ``kind = "test_plan"`` studies: ``[test_plan]`` and its sub-tables (format: docs/test_planning.md).

Only what each key is, its type, default and bounds is declared here; the rules that need the
files, the rig or the other keys (a posterior of this rig, its calibration folder, the candidate
space, the reference tests inside it, a headline the rig accepts, ...) are the kind's ``validate``
(:mod:`uqspline.studies.kinds.test_plan.config`). ``[priors.NAME]`` is the calibration's table
and applies with ``knowledge = "prior"`` only.
"""
from __future__ import annotations

from uqspline.studies.schema import REQUIRED, Field, Table
from uqspline.studies.schema.calibration import TABLES as CALIBRATION_TABLES

#: The settings a candidate test can take, with their unit.
SETTING_NAMES = ("torque_Nm", "spline_oil_flow_L_per_min", "sfd_supply_pressure_Pa", "max_speed_rpm")
#: What the study starts from.
KNOWLEDGE = ("posterior", "prior")
#: The risk headlines a test may move.
HEADLINE_QUANTITIES = ("p_unstable", "threshold_rpm")

SETTING = Table({
    "levels": Field("numbers", doc="the values a test can take, in the setting's unit (N·m, L/min, Pa gauge, r/min)"),
    "range": Field("range", doc="[low, high] in the setting's unit: `points` values evenly spaced (instead of levels)"),
    "points": Field("int", low=2, doc="values of a range (default 5)"),
    "costs": Field("numbers", low=0.0, doc="cost each level adds to a test (one per level; default 0)"),
}, doc="[test_plan.settings.NAME]: the levels (or range) of one setting of the candidate tests")

SETTINGS = Table({
    "torque_Nm": Field("table", table=SETTING, doc="transmitted torque T, N·m (required)"),
    "spline_oil_flow_L_per_min": Field("table", table=SETTING, doc="oil flow to the spline teeth, L/min "
                                                                   "(default: full lubrication, 1.5)"),
    "sfd_supply_pressure_Pa": Field("table", table=SETTING, doc="SFD oil supply pressure, Pa gauge (default 0)"),
    "max_speed_rpm": Field("table", table=SETTING, doc="highest speed of the run-up, r/min: the censoring point "
                                                       "(default: the highest tested speed of the calibration)"),
}, doc="[test_plan.settings]: the candidate test space, the full factorial of the levels", required=True)

HEADLINE = Table({
    "quantity": Field("str", "p_unstable", choices=HEADLINE_QUANTITIES,
                      doc="P(unstable up to MCOS) or the threshold speed (r/min) at the point"),
    "torque_Nm": Field("number", REQUIRED, low=0.0, open_low=True, doc="torque of the point, N·m"),
    "spline_oil_flow_L_per_min": Field("number", 1.5, low=0.0, doc="spline oil flow of the point, L/min"),
    "sfd_supply_pressure_Pa": Field("number", 0.0, low=0.0, doc="SFD supply pressure of the point, Pa gauge"),
    "mcos_rpm": Field("number", low=0.0, open_low=True, doc="maximum continuous operating speed, r/min "
                                                            "(p_unstable; default: the study's operating speed)"),
    "quantile": Field("number", low=0.0, high=1.0, open_low=True, open_high=True,
                      doc="also the expected shift of this quantile of the threshold (threshold_rpm, e.g. 0.05)"),
    "description": Field("str", "", doc="what the headline is (shown in the report)"),
}, doc="[test_plan.headlines.NAME]: a risk headline whose uncertainty a test may reduce")

ALTERNATIVE = Table({
    "amplitude_law": Field("str", doc="the other model form (model.amplitude_law; with posterior)"),
    "posterior": Field("str", doc="its calibration posterior (NetCDF), relative to the study file"),
    "draws": Field("int", 100, low=10, doc="posterior draws run through the full model at every test condition"),
}, doc="[test_plan.alternative]: the model form to tell apart from the main one (expected log Bayes factor)")

CAMPAIGN = Table({
    "replications": Field("int", 10, low=0, doc="synthetic truths (0: no campaign)"),
    "reference": Field("table", table=Table({name: Field("any", doc="a number, or a list of levels") for name in
                                             SETTING_NAMES}, doc="scalars are fixed, lists are levels (their full "
                                                                 "factorial)"),
                       doc="the reference tests (the paper's matrix); their number is the campaign's k"),
    "reference_name": Field("str", "the paper's test matrix", doc="what the reference tests are"),
    "importance_draws": Field("int", low=100, doc="knowledge draws re-weighted by the outcomes (default: all)"),
}, doc="[test_plan.campaign]: the simulated campaign, plan against random tests and the reference")

TEST_PLAN = Table({
    "knowledge": Field("str", "posterior", choices=KNOWLEDGE, doc="start from a calibration posterior or the priors"),
    "posterior": Field("str", doc="the calibration posterior (NetCDF) relative to the study file; its folder holds "
                                  "the calibration's manifest.json, calibration.json, data.csv and surrogate/"),
    "surrogate": Field("str", doc="the calibration's surrogate folder (default: surrogate/ beside the posterior; "
                                  "required with knowledge = prior)"),
    "locking_sd_log": Field("number", 0.05, low=0.0, doc="scatter of the slip threshold (knowledge = prior; a "
                                                          "posterior uses its calibration's)"),
    "prior_draws": Field("int", 20000, low=100, doc="draws of the priors (knowledge = prior)"),
    "budget": Field("int", REQUIRED, low=1, doc="tests of the plan"),
    "seed": Field("int", 2023, low=0, doc="every random choice"),
    "draws": Field("int", 800, low=20, doc="pool of the estimators: outer draws, and inner draws of the joint EIG"),
    "inner_draws": Field("int", 256, low=10, doc="importance proposals of a marginal EIG"),
    "grid_points": Field("int", 64, low=8, doc="grid of a marginal EIG's conditional density"),
    "nuisance_draws": Field("int", 16, low=1, doc="friction-curve draws of the joint EIG below full lubrication"),
    "measurement_sd_rpm": Field("number", 75.0, low=0.0, open_low=True, doc="one sd of a measured threshold, r/min"),
    "locking_observed": Field("bool", False, doc="a test also records whether the couplings slipped (the "
                                                 "calibration's tests table cannot hold it)"),
    "allow_repeats": Field("bool", False, doc="the plan may run a test twice"),
    "plan_within_calibration": Field("bool", True, doc="the plan uses only tests the calibration can read back "
                                                       "(full lubrication)"),
    "identifiability_tolerance_rpm": Field("number", 1.5, low=0.0, open_low=True,
                                           doc="a parameter that moves no threshold of any test by more "
                                               "than this (r/min) is not identifiable in the space"),
    "structural_base_draws": Field("int", 3, low=1, doc="base draws of the structural check"),
    "settings": Field("table", table=SETTINGS, doc="[test_plan.settings]"),
    "headlines": Field("tables", table=HEADLINE, doc="[test_plan.headlines.NAME]"),
    "alternative": Field("table", table=ALTERNATIVE, doc="[test_plan.alternative]"),
    "campaign": Field("table", table=CAMPAIGN, doc="[test_plan.campaign]"),
    "friction_curve": Field("mapping", doc="[inputs]-style tables of mu_dry and oil_flow_decay_L_per_min (the "
                                           "friction curve below full lubrication; default: docs/test_planning.md)"),
}, doc="[test_plan]: the knowledge, the candidate tests, the budget and the estimators", required=True)

TABLES = {"test_plan": TEST_PLAN, "priors": CALIBRATION_TABLES["priors"]}
