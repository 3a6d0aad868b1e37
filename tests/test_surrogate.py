"""Claims about uqspline.uq.surrogate on analytic functions with known moments and indices."""

import json
import math

import matplotlib
import numpy as np
import pandas as pd
import pytest

from uqspline.uq import designs
from uqspline.uq import surrogate as sg
from uqspline.uq.inputs import InputSpace, UncertainParameter
from uqspline.uq.sensitivity import CensoredOutputError, ModelEvaluationError

matplotlib.use("Agg")

# Ishigami, a = 7, b = 0.1 (Ishigami & Homma 1990; Sobol' & Levitan 1999), closed forms:
# V = a^2/8 + b pi^4/5 + b^2 pi^8/18 + 1/2, V1 = (1 + b pi^4/5)^2 / 2, V2 = a^2/8,
# V13 = b^2 pi^8 (1/18 - 1/50); S1 = [0.3139, 0.4424, 0], ST = [0.5576, 0.4424, 0.2437]
_A, _B = 7.0, 0.1
ISHIGAMI_VAR = _A**2 / 8 + _B * math.pi**4 / 5 + _B**2 * math.pi**8 / 18 + 0.5
_V1, _V2 = 0.5 * (1 + _B * math.pi**4 / 5) ** 2, _A**2 / 8
_V13 = _B**2 * math.pi**8 * (1 / 18 - 1 / 50)
ISHIGAMI_S1 = np.array([_V1, _V2, 0.0]) / ISHIGAMI_VAR
ISHIGAMI_ST = np.array([_V1 + _V13, _V2, _V13]) / ISHIGAMI_VAR
ISHIGAMI_MEAN = _A / 2


def U(name, lo, hi):
    return UncertainParameter(name, "uniform", {"lower": lo, "upper": hi})


def ishigami(samples):
    x1, x2, x3 = (samples[c].to_numpy() for c in ("x1", "x2", "x3"))
    return np.sin(x1) + 7.0 * np.sin(x2) ** 2 + 0.1 * x3**4 * np.sin(x1)


@pytest.fixture(scope="module")
def ishigami_space():
    return InputSpace(tuple(U(f"x{i}", -math.pi, math.pi) for i in (1, 2, 3)))


@pytest.fixture(scope="module")
def ishigami_pce(ishigami_space):
    train = designs.latin_hypercube(ishigami_space, 800, seed=4).samples
    return sg.PolynomialChaos(ishigami_space, degree=(6, 8, 10)).fit(train, ishigami(train))


def test_ishigami_pce_sobol_indices_within_0p01_of_exact(ishigami_pce):
    si = ishigami_pce.sobol_indices()
    assert ishigami_pce.degree_ == 10  # LOO prefers the richest candidate on a smooth function
    assert np.abs(si["S1"].to_numpy() - ISHIGAMI_S1).max() < 0.01
    assert np.abs(si["ST"].to_numpy() - ISHIGAMI_ST).max() < 0.01
    assert ishigami_pce.mean() == pytest.approx(ISHIGAMI_MEAN, abs=0.01)
    assert ishigami_pce.variance() == pytest.approx(ISHIGAMI_VAR, rel=0.005)
    assert ishigami_pce.loo_error_ < 1e-3


def test_ishigami_pce_validates_on_fresh_points(ishigami_pce, ishigami_space):
    test = designs.sobol(ishigami_space, 1024, seed=9).samples
    v = sg.validate(ishigami_pce, test, ishigami(test))
    assert v.r2 > 0.9999 and v.relative_rmse < 0.01 and v.n == 1024
    fig = sg.parity_plot(ishigami_pce, test, ishigami(test))
    assert fig.axes[0].get_xlabel() == "y (model)"


def test_basis_is_chaospy_orthonormal_expansion(ishigami_pce, ishigami_space):
    x = designs.monte_carlo(ishigami_space, 50, seed=1).samples
    chaospy_basis = ishigami_pce.expansion_(*np.array(x.to_numpy().T)).T
    np.testing.assert_allclose(ishigami_pce.basis(x), chaospy_basis, atol=1e-9)
    assert np.all(ishigami_pce.exponents_[0] == 0)


def test_linear_model_indices_exact_with_uniform_and_normal_inputs():
    a = np.array([2.0, -1.0, 0.5])
    space = InputSpace(
        (U("p", 0.0, 3.0), UncertainParameter("q", "normal", {"mean": 1.0, "sd": 2.0}), U("r", -1.0, 1.0))
    )
    var = np.array([9 / 12, 4.0, 4 / 12])
    exact = a**2 * var / np.sum(a**2 * var)
    x = designs.latin_hypercube(space, 40, seed=2).samples
    pce = sg.PolynomialChaos(space, degree=(1, 2)).fit(x, x.to_numpy() @ a)
    si = pce.sobol_indices()
    np.testing.assert_allclose(si["S1"], exact, atol=1e-10)
    np.testing.assert_allclose(si["ST"], exact, atol=1e-10)
    assert pce.mean() == pytest.approx(a @ [1.5, 1.0, 0.0])
    assert pce.variance() == pytest.approx(np.sum(a**2 * var))


def test_lognormal_input_on_a_normal_germ_has_the_exact_moments():
    m, s = 2.0, 0.4
    space = InputSpace((UncertainParameter("k", "lognormal", {"median": m, "sigma_log": s}),))
    x = designs.latin_hypercube(space, 60, seed=3).samples
    pce = sg.PolynomialChaos(space, degree=8, germ="normal").fit(x, x["k"])
    assert pce.mean() == pytest.approx(m * math.exp(s**2 / 2), rel=1e-6)
    assert pce.variance() == pytest.approx(m**2 * math.exp(s**2) * (math.exp(s**2) - 1), rel=1e-5)


def test_correlated_space_gives_exact_variance_but_refuses_sobol_indices():
    # x = L z is linear in the normal scores: Var(x1 + x2) = 2 + 2 rho
    space = InputSpace(
        tuple(UncertainParameter(n, "normal", {"mean": 0.0, "sd": 1.0}) for n in ("x1", "x2")),
        correlation=[[1.0, 0.5], [0.5, 1.0]],
        correlation_type="normal_scores",
    )
    with pytest.raises(ValueError, match="germ='native' needs independent inputs"):
        sg.PolynomialChaos(space, degree=1).fit(space.sample(20, seed=1), np.arange(20.0))
    x = space.sample(30, seed=1)
    pce = sg.PolynomialChaos(space, degree=(1, 2), germ="normal").fit(x, x["x1"] + x["x2"])
    assert pce.variance() == pytest.approx(3.0, rel=1e-9)
    with pytest.raises(ValueError, match="need independent inputs"):
        pce.sobol_indices()


# an exact sparse fit ends OMP's path early, which scikit-learn reports as a warning
@pytest.mark.filterwarnings("ignore:Orthogonal matching pursuit ended prematurely")
def test_sparse_regression_recovers_a_sparse_function_with_fewer_samples_than_terms():
    space = InputSpace(tuple(U(f"x{i}", -1.0, 1.0) for i in range(6)))
    x = designs.latin_hypercube(space, 60, seed=5).samples

    def f(s):
        return s["x0"] + s["x1"] * s["x2"]

    with pytest.raises(ValueError, match="no candidate degree"):
        sg.PolynomialChaos(space, degree=3).fit(x, f(x))  # 84 terms > 60 samples
    for method in ("lars", "omp"):
        pce = sg.PolynomialChaos(space, degree=3, fit_method=method, random_state=0).fit(x, f(x))
        si = pce.sobol_indices()
        # Var(x0) = 1/3, Var(x1 x2) = 1/9: S1_x0 = 0.75, ST_x1 = ST_x2 = 0.25, the rest 0
        np.testing.assert_allclose(si["ST"], [0.75, 0.25, 0.25, 0, 0, 0], atol=1e-6)
        np.testing.assert_allclose(si["S1"], [0.75, 0, 0, 0, 0, 0], atol=1e-6)


def test_kfold_cv_selects_the_true_degree_of_a_polynomial():
    space = InputSpace((U("a", 0.0, 1.0), U("b", 0.0, 1.0)))
    x = designs.latin_hypercube(space, 80, seed=6).samples
    y = x["a"] ** 2 * x["b"] + 0.05 * np.random.default_rng(0).normal(size=80)
    pce = sg.PolynomialChaos(space, degree=(1, 2, 3, 6), cv=5, random_state=1).fit(x, y)
    assert pce.degree_ == 3


# -- refusals ------------------------------------------------------------------------------------
def test_check_smooth_refuses_censored_rows_naming_output_and_count():
    y = np.array([3500.0, 3600.0, 6000.0, 6000.0, 3700.0])
    status = ["ok", "ok", "stable_in_range", "locked", "ok"]
    with pytest.raises(CensoredOutputError, match=r"output 'threshold_speed_rpm' is censored in 2 of 5"):
        sg.check_smooth(y, status, "threshold_speed_rpm")
    # a smooth quantity is valid in every non-failed status
    assert sg.check_smooth(y, status, "margin", censored_statuses=()).shape == (5,)


def test_fit_with_status_refuses_a_step_output():
    space = InputSpace((U("x1", 0, 1), U("x2", 0, 1)))
    x = designs.latin_hypercube(space, 50, seed=1).samples
    stable = x["x1"].to_numpy() > 0.5
    y = pd.Series(np.where(stable, 10.0, 5.0 + x["x1"]), name="threshold")
    with pytest.raises(CensoredOutputError, match=rf"output 'threshold' is censored in {stable.sum()} of 50"):
        sg.PolynomialChaos(space, degree=2).fit(x, y, status=np.where(stable, "stable_in_range", "ok"))


def test_failed_and_nan_outputs_are_refused():
    space = InputSpace((U("x1", 0, 1),))
    x = designs.latin_hypercube(space, 10, seed=1).samples
    y = x["x1"].to_numpy().copy()
    y[3] = np.nan
    with pytest.raises(ModelEvaluationError, match=r"1 non-finite value\(s\) of 10"):
        sg.PolynomialChaos(space, degree=1).fit(x, y)
    with pytest.raises(ModelEvaluationError, match=r"1 of 10 evaluations failed"):
        sg.check_smooth(y, ["ok"] * 3 + ["failed"] + ["ok"] * 6)


def test_predict_refuses_points_outside_the_support_and_a_changed_constant():
    space = InputSpace((U("x1", 0, 1), UncertainParameter("t", "constant", {"value": 2.0})))
    x = designs.latin_hypercube(space, 10, seed=1).samples
    pce = sg.PolynomialChaos(space, degree=1).fit(x, 3 * x["x1"])
    with pytest.raises(ValueError, match=r"'x1' must be finite and inside its support"):
        pce.predict(pd.DataFrame({"x1": [1.5], "t": [2.0]}))
    with pytest.raises(ValueError, match=r"built with 't' fixed at 2.0"):
        pce.predict(pd.DataFrame({"x1": [0.5], "t": [3.0]}))
    with pytest.raises(ValueError, match="not fitted"):
        sg.PolynomialChaos(space).predict(x)


# -- files and export ----------------------------------------------------------------------------
def test_save_load_round_trip_predicts_identically(tmp_path, ishigami_pce, ishigami_space):
    test = designs.sobol(ishigami_space, 256, seed=2).samples
    stats = sg.validate(ishigami_pce, test, ishigami(test))
    path = tmp_path / "ishigami_pce.json"
    ishigami_pce.save(path, validation=stats)

    def no_constants(name):
        raise AssertionError(f"non-standard JSON constant {name}")

    doc = json.loads(path.read_text(), parse_constant=no_constants)
    assert doc["degree"] == ishigami_pce.degree_ and doc["validation"]["n"] == 256
    loaded = sg.load(path)
    np.testing.assert_array_equal(loaded.predict(test), ishigami_pce.predict(test))
    assert loaded.validation_ == stats
    pd.testing.assert_frame_equal(loaded.sobol_indices(), ishigami_pce.sobol_indices())


def test_save_load_keeps_infinite_bounds_and_germ(tmp_path):
    space = InputSpace(
        (
            UncertainParameter("radial_clearance_m", "lognormal", {"median": 5e-5, "sigma_log": 0.2},
                               bounds=(0.0, math.inf)),
            UncertainParameter("mu", "truncnormal", {"mean": 0.3, "sd": 0.1, "lower": 0.0, "upper": 1.5}),
            UncertainParameter("speed_rad_s", "truncnormal", {"mean": 300.0, "sd": 30.0, "lower": 0.0}),
        )
    )
    x = designs.latin_hypercube(space, 40, seed=3).samples
    pce = sg.PolynomialChaos(space, degree=(2, 3), germ="normal").fit(
        x, x["mu"] * x["radial_clearance_m"] * x["speed_rad_s"]
    )
    pce.save(tmp_path / "p.json")
    loaded = sg.load(tmp_path / "p.json")
    assert loaded.space == space and loaded.germ == "normal"
    np.testing.assert_array_equal(loaded.predict(x), pce.predict(x))


def test_numpy_terms_reproduce_predict(ishigami_pce, ishigami_space):
    terms = sg.pce_to_numpy_terms(ishigami_pce)
    x = designs.monte_carlo(ishigami_space, 20, seed=8).samples
    np.testing.assert_allclose(terms.evaluate(x.to_numpy()), ishigami_pce.predict(x), rtol=0, atol=1e-12)
    assert terms.exponents.shape == (len(terms.coefficients), 3)


def test_numpy_terms_build_the_same_surrogate_in_pytensor():
    pytensor = pytest.importorskip("pytensor")
    import pytensor.tensor as pt

    space = InputSpace((U("a", 0.0, 2.0), UncertainParameter("b", "normal", {"mean": 1.0, "sd": 0.5})))
    x = designs.latin_hypercube(space, 100, seed=1).samples
    pce = sg.PolynomialChaos(space, degree=4).fit(x, np.exp(0.3 * x["a"]) * x["b"] ** 2)
    terms = sg.pce_to_numpy_terms(pce)
    g = pt.matrix("g")
    f = pytensor.function([g], terms.evaluate(g, xp=pt), mode="FAST_COMPILE")
    np.testing.assert_allclose(f(x[["a", "b"]].to_numpy()), pce.predict(x), atol=1e-12)


# -- probabilities -----------------------------------------------------------------------------
def test_validate_against_a_known_offset():
    space = InputSpace((U("a", 0, 1), U("b", 0, 1)))
    x = designs.latin_hypercube(space, 30, seed=1).samples
    y = 2 * x["a"] - x["b"]
    pce = sg.PolynomialChaos(space, degree=1).fit(x, y)
    c = 0.1
    v = sg.validate(pce, x, y + c)
    assert v.max_abs_error == pytest.approx(c)
    assert v.relative_rmse == pytest.approx(c / np.std(y))
    assert v.r2 == pytest.approx(1 - len(y) * c**2 / np.sum((y - y.mean()) ** 2))


def test_probability_below_matches_the_area_under_a_linear_margin():
    # margin = x1 + x2 - 1.2 on the unit square: P(margin < 0) = 1 - 0.8^2 / 2 = 0.68
    space = InputSpace((U("x1", 0, 1), U("x2", 0, 1)))
    x = designs.latin_hypercube(space, 20, seed=1).samples
    pce = sg.PolynomialChaos(space, degree=1).fit(x, x["x1"] + x["x2"] - 1.2)
    p = sg.probability_below(pce, 0.0, n=2**14, seed=2)
    assert p.ci_low <= 0.68 <= p.ci_high
    assert p.ci_high - p.ci_low < 0.02


def test_probability_classifier_learns_a_status_boundary():
    # stable_in_range where x1 + x2 > 1: P = 1/2 under uniform inputs
    space = InputSpace((U("x1", 0, 1), U("x2", 0, 1)))
    x = designs.latin_hypercube(space, 400, seed=3).samples
    status = np.where(x["x1"] + x["x2"] > 1.0, "stable_in_range", "ok")
    clf = sg.ProbabilityClassifier(space, event="stable_in_range", degree=2, random_state=0).fit(x, status)
    corners = clf.predict_proba(pd.DataFrame({"x1": [0.9, 0.1], "x2": [0.9, 0.1]}))
    assert corners[0] > 0.95 and corners[1] < 0.05
    fresh = designs.sobol(space, 1024, seed=4).samples
    accuracy = np.mean((clf.predict_proba(fresh) > 0.5) == (fresh["x1"] + fresh["x2"] > 1.0))
    assert accuracy > 0.97
    assert clf.marginal_probability(n=2**12, seed=5).probability == pytest.approx(0.5, abs=0.02)


def test_probability_classifier_refuses_failed_rows_unless_told():
    space = InputSpace((U("x1", 0, 1),))
    x = designs.latin_hypercube(space, 40, seed=3).samples
    status = np.where(x["x1"] > 0.5, "stable_in_range", "ok")
    status[0] = "failed"
    with pytest.raises(ModelEvaluationError, match="1 of 40 evaluations failed"):
        sg.ProbabilityClassifier(space).fit(x, status)
    clf = sg.ProbabilityClassifier(space, failed="drop", degree=1, random_state=0).fit(x, status)
    assert clf.n_samples_ == 39
