"""Tables of ``kind = "calibration"`` studies: ``[calibration]`` and ``[priors.NAME]`` (docs/calibration.md).

Only what each key is, its type, default and bounds is declared here; the rules that need the
tests file or other keys (the file exists and loads, the speed limit above the highest tested
speed, the surrogate's three ascending speeds, a prior's fields and support) are the kind's
``validate`` (:mod:`uqspline.studies.kinds.calibration`). A default of None means "absent".
"""
from __future__ import annotations

from uqspline.studies.schema import REQUIRED, Field, Table
from uqspline.uq.calibration.priors import PRIOR_FIELDS
from uqspline.uq.calibration.surrogate import FRICTION_VARIABLES

#: The sampler runs a study can ask for (``calibration.samplers``).
SAMPLERS = ("nuts_surrogate", "smc_surrogate", "smc_model")
#: Model forms: the rig's ``model.amplitude_law``.
AMPLITUDE_LAWS = ("X0", "clearance")

NUTS = Table({
    "draws": Field("int", 1000, low=1, doc="draws per chain after tuning"),
    "tune": Field("int", 1000, low=0, doc="tuning steps per chain"),
    "chains": Field("int", 4, low=1, doc="chains"),
    "target_accept": Field("number", 0.95, low=0.0, high=1.0, open_low=True, open_high=True,
                           doc="target acceptance rate of the step size adaptation"),
}, doc="[calibration.nuts]: pm.sample settings of the NUTS runs")


def _smc_table(draws: int, what: str) -> Table:
    return Table({
        "draws": Field("int", draws, low=1, doc="particles per chain"),
        "chains": Field("int", 2, low=1, doc="independent SMC runs (their evidence estimates are compared)"),
        "threshold": Field("number", low=0.0, high=1.0, open_low=True, open_high=True,
                           doc="ESS fraction that sets the next tempering stage (default 0.5)"),
        "correlation_threshold": Field("number", low=0.0, high=1.0, open_low=True,
                                       doc="IMH kernel: mean correlation that ends a mutation step (default 0.01)"),
    }, doc=f"[calibration.{what}]: pm.sample_smc settings")


SURROGATE = Table({
    "n_train": Field("int", low=1, doc="Latin hypercube points; 3 forward runs each (default 400)"),
    "speeds_rpm": Field("numbers", low=0.0, open_low=True,
                        doc="the three ascending speeds of the decrement PCEs, r/min (default 3400, 4200, 6000)"),
    "friction_variable": Field("str", choices=FRICTION_VARIABLES,
                               doc="friction input: x0_factor = gamma / sqrt(1 - gamma^2), or gamma (default x0_factor)"),
    "friction_max": Field("number", low=0.0, open_low=True, doc="upper end of the friction variable (default 5)"),
    "sfd_damping_max_N_s_per_m": Field("number", low=0.0, open_low=True,
                                       doc="upper end of the SFD damping, N s/m (default 200)"),
    "clearance_scale_range": Field("range", low=0.0, open_low=True,
                                   doc="[lower, upper] of the clearance scale (default [0.4, 2.5])"),
    "speed_limit_rpm": Field("number", low=0.0, open_low=True,
                             doc="threshold search limit of the surrogate, r/min (default calibration.speed_limit_rpm)"),
    "degree": Field("any", doc="PCE total degree, or a list of candidates chosen by LOO (default 1-8)"),
    "reference_torque_Nm": Field("number", low=0.0, open_low=True, doc="torque of the training runs, N m (default 1)"),
    "seed": Field("int", low=0, doc="seed of the Latin hypercube (default calibration.seed)"),
}, doc="[calibration.surrogate]: fit_threshold_surrogate settings")

CALIBRATION = Table({
    "data": Field("str", doc="tests table, relative to the study file (default: the paper's experiments.csv)"),
    "series": Field("strings", ("table4_torque",), doc="rows of these series of the tests table"),
    "amplitude_law": Field("str", "X0", choices=AMPLITUDE_LAWS, doc="model form of the surrogate path"),
    "model_forms": Field("strings", AMPLITUDE_LAWS, choices=AMPLITUDE_LAWS,
                         doc="amplitude laws of the smc_model runs"),
    "samplers": Field("strings", ("nuts_surrogate", "smc_surrogate"), choices=SAMPLERS, doc="sampler runs"),
    "seed": Field("int", 2023, low=0, doc="seed of every random choice"),
    "speed_limit_rpm": Field("number", 9000.0, low=0.0, open_low=True,
                             doc="highest speed of the model's threshold search, r/min; 'no threshold' is reported as this"),
    "locking_sd_log": Field("number", 0.05, low=0.0, doc="log-scale scatter of the slip threshold (0: the sharp step)"),
    "hard_lock_check": Field("bool", True, doc="also SMC on the surrogate with the sharp step"),
    "smc_model_wide_prior": Field("bool", True, doc="also each smc_model run under the wider priors"),
    "wider_prior_factor": Field("number", 2.0, low=1.0, open_low=True, doc="spread factor of the wider priors"),
    "no_discrepancy": Field("bool", True, doc="also NUTS without the discrepancy term"),
    "validation_draws": Field("int", 150, low=1, doc="prior draws x tests where the surrogate is checked"),
    "posterior_check_draws": Field("int", 100, low=0, doc="posterior draws x tests of the same check (0: none)"),
    "compile_mode": Field("str", "auto", doc="PyTensor mode; 'auto': NUMBA when numba is installed"),
    "nuts": Field("table", table=NUTS, doc="pm.sample settings"),
    "smc": Field("table", table=_smc_table(2000, "smc"), doc="pm.sample_smc settings on the surrogate"),
    "smc_model": Field("table", table=_smc_table(300, "smc_model"), doc="pm.sample_smc settings on the full model"),
    "surrogate": Field("table", table=SURROGATE, doc="settings of the surrogate"),
    "simulation_check": Field("mapping", doc="settings of a simulation-based check, recorded in calibration.json "
                                            "(the study itself does not run the check)"),
}, doc="[calibration]: data, samplers and surrogate of a Bayesian calibration")

#: Every field any prior distribution takes (which ones a distribution takes: PRIOR_FIELDS).
_PRIOR_NUMBERS = tuple(dict.fromkeys(k for fields in PRIOR_FIELDS.values() for k in fields))

PRIOR = Table({
    "distribution": Field("str", REQUIRED, choices=tuple(PRIOR_FIELDS),
                          doc="lognormal (median, sigma_log), logitnormal (median, sigma_logit), halfnormal (sigma), "
                              "truncnormal (mean, sd, lower, upper), uniform (lower, upper)"),
    "description": Field("str", doc="why this prior (shown in the report)"),
    **{k: Field("number", doc="a field of the distribution, in the parameter's unit") for k in _PRIOR_NUMBERS},
}, doc="[priors.NAME]: the prior of one calibrated parameter")

TABLES = {
    "calibration": CALIBRATION,
    "priors": Table({}, extra=Field("table", table=PRIOR),
                    doc="[priors.NAME] for NAME in mu, clearance_scale, sfd_gas_fraction, discrepancy_sd_rpm "
                        "(checked by the kind's validate); a parameter not given keeps its default prior"),
}
