"""Claims about uqspline.uq.designs: reproducible seeds, stratification, factorials, test matrices."""

import json

import numpy as np
import pandas as pd
import pytest

from uqspline.uq import designs
from uqspline.uq.inputs import InputSpace, UncertainParameter


@pytest.fixture
def space():
    return InputSpace(
        (
            UncertainParameter("mu", "uniform", {"lower": 0.1, "upper": 0.8}),
            UncertainParameter("radial_clearance_m", "lognormal", {"median": 5e-5, "sigma_log": 0.3}),
            UncertainParameter("torque_N_m", "constant", {"value": 0.4844}),
            UncertainParameter("sfd_damping_N_s_m", "triangular", {"lower": 10.0, "mode": 30.0, "upper": 100.0}),
        )
    )


@pytest.mark.parametrize(
    "make",
    [
        lambda s, seed: designs.latin_hypercube(s, 64, seed),
        lambda s, seed: designs.latin_hypercube(s, 64, seed, optimization="random-cd"),
        lambda s, seed: designs.sobol(s, 64, seed),
        lambda s, seed: designs.halton(s, 64, seed),
        lambda s, seed: designs.monte_carlo(s, 64, seed),
    ],
    ids=["lhs", "lhs-random-cd", "sobol", "halton", "mc"],
)
def test_same_seed_same_design_other_seed_other_design(space, make):
    a, b, c = make(space, 123), make(space, 123), make(space, 124)
    pd.testing.assert_frame_equal(a.samples, b.samples)
    assert not np.allclose(a.samples["mu"], c.samples["mu"])
    assert a.seed == 123 and a.n == 64 and list(a.samples.columns) == space.names


def test_unseeded_design_records_a_seed_that_regenerates_it(space):
    first = designs.space_design(space, 32, "lhs")
    again = designs.space_design(space, 32, "lhs", seed=first.seed)
    pd.testing.assert_frame_equal(first.samples, again.samples)


@pytest.mark.parametrize("optimization", [None, "random-cd"])
def test_lhs_puts_one_point_in_each_probability_stratum_of_every_marginal(space, optimization):
    n = 50
    d = designs.latin_hypercube(space, n, seed=9, optimization=optimization)
    for name in space.uncertain_names:
        u = space[name].to_scipy().cdf(d.samples[name].to_numpy())
        strata = np.floor(u * n).astype(int)
        assert sorted(strata) == list(range(n)), name


def test_monte_carlo_is_numpy_generator_stream(space):
    d = designs.monte_carlo(space, 10, seed=5)
    u = np.random.default_rng(5).random((10, space.dim))
    pd.testing.assert_frame_equal(d.samples, space.from_unit(u))


def test_sobol_design_is_balanced_in_each_dimension(space):
    # 2^m scrambled Sobol' points put exactly 2^(m-k) points in each of the 2^k dyadic
    # intervals of every coordinate
    u = designs.sobol(space, 256, seed=1).unit
    for j in range(u.shape[1]):
        counts = np.bincount(np.floor(u[:, j] * 16).astype(int), minlength=16)
        assert np.all(counts == 16)


def test_full_factorial_holds_every_combination_once():
    d = designs.full_factorial({"torque_N_m": [0.4844, 1, 3, 5, 8], "oil_flow_L_min": [0, 0.5, 1, 1.5]})
    assert d.n == 20 and d.method == "full_factorial" and d.seed is None
    pairs = set(map(tuple, d.samples.to_numpy()))
    assert len(pairs) == 20
    assert (8, 1.5) in pairs and (0.4844, 0) in pairs


def test_full_factorial_refuses_empty_or_repeated_levels():
    with pytest.raises(ValueError, match="levels of 'a' must be a non-empty list"):
        designs.full_factorial({"a": []})
    with pytest.raises(ValueError, match="levels of 'a' must be distinct"):
        designs.full_factorial({"a": [1, 1]})


def test_test_matrix_from_records_and_its_checks():
    d = designs.test_matrix([{"torque_N_m": 0.4844, "mu": 0.2}, {"torque_N_m": 1.0, "mu": 0.2}])
    assert d.n == 2 and list(d.samples.columns) == ["torque_N_m", "mu"]
    with pytest.raises(ValueError, match="row 1 has columns"):
        designs.test_matrix([{"a": 1}, {"b": 2}])
    with pytest.raises(ValueError, match=r"missing values in column\(s\) \['a'\]"):
        designs.test_matrix(pd.DataFrame({"a": [1.0, np.nan]}))


def test_cross_with_uncertain_repeats_each_test_point_with_common_samples(space):
    tests = designs.full_factorial({"speed_rad_s": [300.0, 400.0], "oil_flow_L_min": [0.0, 1.5]})
    d = designs.cross_with_uncertain(tests, space, 16, seed=4)
    assert d.n == 4 * 16
    assert d.samples["test_point"].tolist() == sorted(list(range(4)) * 16)
    for i, point in tests.samples.iterrows():
        block = d.samples[d.samples["test_point"] == i]
        assert np.all(block["speed_rad_s"] == point["speed_rad_s"])
        # common random numbers: the uncertain inputs are the same at every test point
        np.testing.assert_array_equal(block["mu"].to_numpy(), d.samples["mu"].to_numpy()[:16])
    independent = designs.cross_with_uncertain(tests, space, 16, seed=4, common_samples=False)
    mu = independent.samples["mu"].to_numpy().reshape(4, 16)
    assert not np.allclose(mu[0], mu[1])


def test_cross_with_uncertain_refuses_a_factor_that_is_also_uncertain(space):
    with pytest.raises(ValueError, match=r"\['mu'\] are both test-matrix factors and inputs"):
        designs.cross_with_uncertain([{"mu": 0.2}], space, 4, seed=1)


def test_design_manifest_is_json(space):
    d = designs.cross_with_uncertain([{"speed_rad_s": 300.0}], space, 8, seed=2, optimization="random-cd")
    doc = json.loads(json.dumps(d.to_dict()))
    assert doc["seed"] == 2 and doc["n"] == 8 and doc["metadata"]["optimization"] == "random-cd"
    assert "samples" in json.loads(json.dumps(d.to_dict(include_samples=True)))


def test_bad_sizes_and_seeds_are_refused(space):
    with pytest.raises(ValueError, match="n must be a positive integer, got 0"):
        designs.latin_hypercube(space, 0, seed=1)
    with pytest.raises(ValueError, match="seed must be a non-negative integer"):
        designs.latin_hypercube(space, 4, seed=-3)
    with pytest.raises(ValueError, match="method must be one of"):
        designs.space_design(space, 4, "grid", seed=1)
