"""Claims about uqspline.uq.inputs: distributions, validation, physical bounds, copula, files."""

import math
import tomllib

import numpy as np
import pandas as pd
import pytest
import scipy.stats
import tomli_w

from uqspline.uq.inputs import (
    InputSpace,
    UncertainParameter,
    check_physical_bounds,
    normal_scores_from_spearman,
)


def P(name, kind, **params):
    return UncertainParameter(name, kind, params)


# -- distributions against their closed-form moments ---------------------------------------------
CLOSED_FORM_MOMENTS = [
    # (parameter, mean, variance): written from textbook formulas, not from scipy
    (P("a", "uniform", lower=2.0, upper=5.0), 3.5, 9.0 / 12.0),
    (P("b", "normal", mean=-1.0, sd=0.3), -1.0, 0.09),
    (P("c", "lognormal", median=2.0, sigma_log=0.25),
     2.0 * math.exp(0.25**2 / 2), 4.0 * math.exp(0.25**2) * (math.exp(0.25**2) - 1)),
    (P("d", "beta", alpha=2.0, beta=3.0, lower=1.0, upper=3.0),
     1.0 + 2.0 * 2.0 / 5.0, 4.0 * (2 * 3) / (5**2 * 6)),
    (P("e", "triangular", lower=0.0, mode=1.0, upper=4.0),
     5.0 / 3.0, (0 + 1 + 16 - 0 - 0 - 4) / 18.0),
    (P("f", "discrete", levels=[1.0, 2.0, 4.0], probabilities=[0.5, 0.25, 0.25]),
     0.5 + 0.5 + 1.0, 0.5 * 1 + 0.25 * 4 + 0.25 * 16 - 2.0**2),
]


@pytest.mark.parametrize("param, mean, var", CLOSED_FORM_MOMENTS, ids=lambda v: getattr(v, "distribution", ""))
def test_sampled_moments_match_closed_forms(param, mean, var):
    x = InputSpace((param,)).sample(2**14, design="sobol", seed=11)[param.name].to_numpy()
    assert x.mean() == pytest.approx(mean, rel=2e-3, abs=2e-3)
    assert x.var() == pytest.approx(var, rel=2e-2)


def test_truncnormal_mean_matches_closed_form():
    m, s, lo, hi = 0.2, 0.1, 0.0, 0.25
    a, b = (lo - m) / s, (hi - m) / s
    phi = lambda t: math.exp(-t * t / 2) / math.sqrt(2 * math.pi)  # noqa: E731
    Phi = lambda t: 0.5 * (1 + math.erf(t / math.sqrt(2)))  # noqa: E731
    exact = m + s * (phi(a) - phi(b)) / (Phi(b) - Phi(a))
    x = InputSpace((P("mu", "truncnormal", mean=m, sd=s, lower=lo, upper=hi),)).sample(
        2**14, design="sobol", seed=3
    )["mu"]
    assert x.min() >= lo and x.max() <= hi
    assert x.mean() == pytest.approx(exact, abs=1e-4)


def test_discrete_levels_appear_with_their_probabilities():
    p = P("n_teeth", "discrete", levels=[24, 18, 30], probabilities=[0.2, 0.5, 0.3])
    x = InputSpace((p,)).sample(10_000, design="mc", seed=5)["n_teeth"]
    freq = x.value_counts(normalize=True)
    assert freq[18] == pytest.approx(0.5, abs=0.02)
    assert freq[24] == pytest.approx(0.2, abs=0.02)
    assert freq[30] == pytest.approx(0.3, abs=0.02)


def test_constant_fills_its_column_and_is_no_dimension():
    space = InputSpace((P("torque_N_m", "constant", value=0.4844), P("mu", "uniform", lower=0.1, upper=0.8)))
    assert space.dim == 1 and space.uncertain_names == ["mu"]
    df = space.from_unit(np.array([[0.0], [0.5], [1.0]]))
    assert list(df.columns) == ["torque_N_m", "mu"]
    assert np.all(df["torque_N_m"] == 0.4844)
    assert df["mu"].tolist() == pytest.approx([0.1, 0.45, 0.8], abs=1e-9)


# -- validation ---------------------------------------------------------------------------------
BAD_PARAMETERS = [
    ("normal", {"mean": 0.0, "sd": 0.0}, r"parameter 'x': sd must be > 0, got 0.0"),
    ("normal", {"mean": 0.0, "sd": -1.0}, r"sd must be > 0, got -1.0"),
    ("uniform", {"lower": 2.0, "upper": 1.0}, r"parameter 'x': lower must be < upper"),
    ("uniform", {"lower": 1.0, "upper": 1.0}, r"lower must be < upper"),
    ("triangular", {"lower": 0.0, "mode": 2.0, "upper": 1.0}, r"parameter 'x': mode must lie in \[lower, upper\]"),
    ("beta", {"alpha": 0.0, "beta": 1.0, "lower": 0, "upper": 1}, r"alpha must be > 0, got 0.0"),
    ("lognormal", {"median": -1.0, "sigma_log": 0.1}, r"median must be > 0, got -1.0"),
    ("lognormal", {"median": 1.0, "sigma_log": 0.0}, r"sigma_log must be > 0"),
    ("truncnormal", {"mean": 0.0, "sd": 1.0, "lower": 1.0, "upper": 0.5}, r"lower must be < upper"),
    ("truncnormal", {"mean": 0.0, "sd": 1.0, "lower": 50.0, "upper": 60.0}, r"holds no probability"),
    ("discrete", {"levels": [1, 2], "probabilities": [0.5, 0.6]}, r"parameter 'x': probabilities must sum to 1"),
    ("discrete", {"levels": [1, 2], "probabilities": [1.0]}, r"one entry per level"),
    ("discrete", {"levels": [1, 1]}, r"levels must be distinct"),
    ("normal", {"mean": 0.0, "std": 1.0}, r"unknown field\(s\) \['std'\]"),
    ("normal", {"mean": 0.0}, r"needs field\(s\) \['sd'\]"),
    ("gauss", {"mean": 0.0}, r"distribution must be one of"),
    ("normal", {"mean": "abc", "sd": 1.0}, r"mean must be a number, got 'abc'"),
    ("constant", {"value": float("nan")}, r"value must be a number, got nan"),
]


@pytest.mark.parametrize("kind, params, message", BAD_PARAMETERS)
def test_impossible_parameters_are_refused_naming_parameter_and_field(kind, params, message):
    with pytest.raises(ValueError, match=message):
        UncertainParameter("x", kind, params)


def test_normal_on_a_clearance_is_refused():
    with pytest.raises(ValueError, match=r"'radial_clearance_m'.*normal.*outside the physical bounds of 'clearance_m'"):
        InputSpace((P("radial_clearance_m", "normal", mean=5e-5, sd=1e-5),))


@pytest.mark.parametrize(
    "param",
    [
        P("radial_clearance_m", "truncnormal", mean=5e-5, sd=1e-5, lower=0.0),
        P("radial_clearance_m", "lognormal", median=5e-5, sigma_log=0.2),
        P("clearance_m", "uniform", lower=1e-5, upper=8e-5),
    ],
)
def test_clearance_with_nonnegative_support_is_accepted(param):
    InputSpace((param,))


def test_friction_coefficient_outside_zero_to_1p5_is_refused():
    with pytest.raises(ValueError, match=r"'turbine_mu'.*\[0.0, 1.5\]"):
        InputSpace((P("turbine_mu", "uniform", lower=0.1, upper=2.0),))
    InputSpace((P("turbine_mu", "uniform", lower=0.1, upper=0.8),))
    # a name that merely ends in the letters "mu" is not a friction coefficient
    check_physical_bounds(P("emu", "normal", mean=0.0, sd=1.0))


def test_custom_physical_bounds_and_per_parameter_bounds():
    with pytest.raises(ValueError, match=r"'torque_N_m'.*physical bounds of 'torque_N_m'"):
        InputSpace((P("torque_N_m", "normal", mean=1.0, sd=0.5),), physical_bounds={"torque_N_m": (0.0, math.inf)})
    with pytest.raises(ValueError, match=r"'speed'.*goes outside its bounds \[0.0, 10.0\]"):
        UncertainParameter("speed", "uniform", {"lower": 1.0, "upper": 11.0}, bounds=(0.0, 10.0))


# -- copula ---------------------------------------------------------------------------------------
def test_gaussian_copula_gives_the_requested_rank_correlation():
    space = InputSpace(
        (
            P("mu", "truncnormal", mean=0.3, sd=0.1, lower=0.0, upper=1.5),
            P("radial_clearance_m", "lognormal", median=5e-5, sigma_log=0.3),
            P("torque_N_m", "triangular", lower=0.4, mode=1.0, upper=8.0),
        ),
        correlation={("mu", "radial_clearance_m"): 0.6, ("mu", "torque_N_m"): -0.3},
    )
    df = space.sample(20_000, design="mc", seed=7)
    rho = scipy.stats.spearmanr(df.to_numpy()).statistic
    assert rho[0, 1] == pytest.approx(0.6, abs=0.02)
    assert rho[0, 2] == pytest.approx(-0.3, abs=0.02)
    assert rho[1, 2] == pytest.approx(0.0, abs=0.02)
    # marginals are untouched by the copula
    assert np.median(df["radial_clearance_m"]) == pytest.approx(5e-5, rel=0.02)


def test_normal_scores_correlation_is_the_pearson_correlation_of_normal_scores():
    space = InputSpace(
        (P("a", "uniform", lower=0, upper=1), P("b", "beta", alpha=2, beta=5, lower=0, upper=1)),
        correlation=[[1.0, 0.7], [0.7, 1.0]],
        correlation_type="normal_scores",
    )
    df = space.sample(20_000, design="mc", seed=2)
    z = scipy.stats.norm.ppf(np.column_stack([df["a"], scipy.stats.beta(2, 5).cdf(df["b"])]))
    assert np.corrcoef(z.T)[0, 1] == pytest.approx(0.7, abs=0.015)
    # and its Spearman correlation is 6/pi asin(R/2)
    assert scipy.stats.spearmanr(df["a"], df["b"]).statistic == pytest.approx(
        6 / math.pi * math.asin(0.35), abs=0.015
    )


def test_spearman_to_normal_scores_conversion_known_values():
    assert normal_scores_from_spearman(1.0) == pytest.approx(1.0)
    assert normal_scores_from_spearman(0.5) == pytest.approx(2 * math.sin(math.pi / 12))


def test_impossible_correlations_are_refused():
    a, b, c = (P(n, "uniform", lower=0, upper=1) for n in "abc")
    with pytest.raises(ValueError, match="not positive definite"):
        InputSpace((a, b, c), correlation={("a", "b"): 0.95, ("a", "c"): 0.95, ("b", "c"): -0.95})
    with pytest.raises(ValueError, match=r"'zz', which is not a non-constant parameter"):
        InputSpace((a, b), correlation={("a", "zz"): 0.5})
    with pytest.raises(ValueError, match=r"correlation of 'a' and 'b' must lie in \(-1, 1\)"):
        InputSpace((a, b), correlation=[[1.0, 1.0], [1.0, 1.0]])
    with pytest.raises(ValueError, match="symmetric"):
        InputSpace((a, b), correlation=[[1.0, 0.2], [0.3, 1.0]])


def test_correlated_joint_in_chaospy_is_nataf_with_the_same_dependence():
    space = InputSpace(
        (P("a", "uniform", lower=0, upper=1), P("b", "normal", mean=0, sd=1)),
        correlation={("a", "b"): 0.5},
    )
    joint = space.to_chaospy()
    x = joint.sample(20_000, seed=1)
    assert scipy.stats.spearmanr(x[0], x[1]).statistic == pytest.approx(0.5, abs=0.02)


def test_discrete_has_no_chaospy_counterpart():
    with pytest.raises(ValueError, match=r"'n'.*discrete distribution has no chaospy counterpart"):
        InputSpace((P("n", "discrete", levels=[1, 2]),)).to_chaospy()


# -- transforms --------------------------------------------------------------------------------
def test_to_unit_inverts_from_unit_through_the_copula():
    space = InputSpace(
        (
            P("a", "lognormal", median=1.0, sigma_log=0.5),
            P("k", "constant", value=3.0),
            P("b", "triangular", lower=-1, mode=0, upper=2),
            P("c", "truncnormal", mean=0, sd=1, lower=-1, upper=3),
        ),
        correlation={("a", "b"): 0.4, ("b", "c"): -0.2},
    )
    u = np.random.default_rng(0).uniform(0.01, 0.99, size=(50, 3))
    assert space.to_unit(space.from_unit(u)) == pytest.approx(u, abs=1e-9)


def test_from_unit_refuses_wrong_shapes_and_values():
    space = InputSpace((P("a", "uniform", lower=0, upper=1), P("b", "uniform", lower=0, upper=1)))
    with pytest.raises(ValueError, match=r"shape \(n, 2\)"):
        space.from_unit(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="unit hypercube"):
        space.from_unit(np.full((2, 2), 1.5))


def test_unit_endpoints_give_finite_values_for_unbounded_marginals():
    space = InputSpace((P("b", "normal", mean=0, sd=1),))
    x = space.from_unit(np.array([[0.0], [1.0]]))["b"]
    assert np.all(np.isfinite(x)) and x[0] < -6 and x[1] > 6


# -- files -----------------------------------------------------------------------------------------
STUDY_TOML = """
[inputs.mu]
distribution = "truncnormal"
mean = 0.2
sd = 0.05
lower = 0.0
upper = 1.5
unit = "1"
description = "spline friction coefficient"

[inputs.radial_clearance_m]
distribution = "lognormal"
median = 5e-5
sigma_log = 0.2

[inputs.torque_N_m]
distribution = "discrete"
levels = [0.4844, 1.0, 3.0]

[inputs.sfd_gas_fraction]
distribution = "beta"
alpha = 2.0
beta = 8.0
lower = 0.0
upper = 1.0

[correlation]
type = "spearman"
pairs = [["mu", "radial_clearance_m", -0.3]]
"""


def test_toml_study_inputs_round_trip():
    doc = tomllib.loads(STUDY_TOML)
    space = InputSpace.from_dict(doc["inputs"], doc["correlation"])
    assert space.names == ["mu", "radial_clearance_m", "torque_N_m", "sfd_gas_fraction"]
    assert space["mu"].params["mean"] == 0.2
    assert space.correlation_matrix[0, 1] == -0.3
    again = InputSpace.from_dict(**tomllib.loads(tomli_w.dumps(space.to_dict())))
    assert again == space
    assert again.to_dict() == space.to_dict()


def test_from_dict_reports_the_bad_table():
    with pytest.raises(ValueError, match=r"parameter 'mu': the field 'distribution' is missing"):
        InputSpace.from_dict({"mu": {"mean": 0.2}})
    with pytest.raises(ValueError, match=r"parameter 'mu': sd must be > 0"):
        InputSpace.from_dict({"mu": {"distribution": "truncnormal", "mean": 0.2, "sd": -0.1, "lower": 0.0}})


def test_scipy_marginals_match_the_parameters():
    space = InputSpace((P("a", "triangular", lower=0, mode=1, upper=4), P("b", "lognormal", median=3.0, sigma_log=0.2)))
    m = space.to_scipy()
    assert m["a"].mean() == pytest.approx(5 / 3)
    assert m["b"].median() == pytest.approx(3.0)
    assert isinstance(space.sample(8, seed=1), pd.DataFrame)
