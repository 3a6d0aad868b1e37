"""The spline oil-flow → friction curve (uqspline.physics.lubrication) against Fig. 16's ends and its
closed form."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uqspline.physics.lubrication import (
    DRY_FRICTION,
    LUBRICATED_FRICTION,
    friction_from_inputs,
    friction_from_oil_flow,
)
from uqspline.paper_data import load_statements


def _stated(quantity):
    table = load_statements()
    return float(table.loc[table["quantity"] == quantity, "value"].iloc[0])


def _tested_flows():
    table = load_statements()
    return sorted(table.loc[table["quantity"] == "spline_oil_flow_tested", "value"].astype(float))


def test_defaults_are_the_fig16_ends_stated_in_the_paper():
    assert DRY_FRICTION == _stated("friction_coefficient_dry")
    assert LUBRICATED_FRICTION == _stated("friction_coefficient_lubricated")


@pytest.mark.parametrize("decay", [0.05, 0.3, 0.5, 2.0, 50.0, math.inf])
def test_dry_and_fully_lubricated_ends_are_reproduced_for_every_decay_flow(decay):
    """By construction of the rescaled law: whatever the decay flow, no oil gives exactly the dry
    μ = 0.8 and the full flow (1.5 L/min) exactly the lubricated μ = 0.2 of Fig. 16."""
    flows = _tested_flows()  # 0, 0.5, 1, 1.5 L/min (§5)
    mu = friction_from_oil_flow([flows[0], flows[-1]], decay)
    assert (mu[0], mu[1]) == (0.8, 0.2)  # exactly


def test_interior_flows_follow_the_rescaled_exponential():
    q, q0, qf = np.array([0.25, 0.5, 1.0, 1.25]), 0.5, 1.5
    expected = 0.2 + 0.6 * (np.exp(-q / q0) - np.exp(-qf / q0)) / (1 - np.exp(-qf / q0))
    np.testing.assert_allclose(friction_from_oil_flow(q, q0), expected, rtol=1e-13)


def test_beyond_full_lubrication_the_friction_stays_at_the_lubricated_value():
    np.testing.assert_array_equal(friction_from_oil_flow([1.5, 2.0, 10.0], 0.4, 0.9, 0.15), [0.15] * 3)


def test_an_infinite_decay_flow_is_the_straight_line_between_the_ends():
    q = np.linspace(0, 1.5, 7)
    np.testing.assert_allclose(friction_from_oil_flow(q, math.inf), 0.8 - 0.4 * q, rtol=0, atol=1e-15)
    # and a very large finite q0 tends to it (no loss of digits in the expm1 form)
    np.testing.assert_allclose(friction_from_oil_flow(q, 1e9), 0.8 - 0.4 * q, rtol=0, atol=1e-9)


def test_a_tiny_decay_flow_drops_to_the_lubricated_value_with_the_first_oil():
    mu = friction_from_oil_flow([0.0, 0.05, 0.5], 0.005)
    assert mu[0] == 0.8
    assert mu[1] == pytest.approx(0.2 + 0.6 * math.exp(-10), rel=1e-9)
    assert mu[2] == pytest.approx(0.2, abs=1e-12)


@settings(max_examples=200, deadline=None)
@given(
    flows=st.lists(st.floats(0, 5, allow_nan=False), min_size=2, max_size=20),
    decay=st.floats(1e-3, 1e3),
    dry=st.floats(0.0, 1.5),
    fraction=st.floats(0.0, 1.0),
)
def test_friction_never_rises_with_oil_flow_and_stays_between_its_ends(flows, decay, dry, fraction):
    wet = dry * fraction
    q = np.sort(np.asarray(flows))
    mu = friction_from_oil_flow(q, decay, dry, wet)
    assert np.all(np.diff(mu) <= 0)
    assert np.all((mu >= wet) & (mu <= dry))


def test_it_broadcasts_over_samples_of_the_decay_flow_and_the_ends():
    mu = friction_from_oil_flow(0.5, decay_L_per_min=np.array([0.2, 0.5, 1.0]), mu_dry=np.array([0.7, 0.8, 0.9]))
    assert mu.shape == (3,)
    assert mu[1] == pytest.approx(friction_from_oil_flow(0.5, 0.5, 0.8))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"flow_L_per_min": -0.1}, "spline_oil_flow_L_per_min must be >= 0"),
        ({"flow_L_per_min": math.nan}, "spline_oil_flow_L_per_min"),
        ({"flow_L_per_min": 1.0, "decay_L_per_min": 0.0}, "oil_flow_decay_L_per_min must be > 0"),
        ({"flow_L_per_min": 1.0, "decay_L_per_min": -1.0}, "oil_flow_decay_L_per_min must be > 0"),
        ({"flow_L_per_min": 1.0, "mu_dry": 1.6}, "mu_dry must be in [0.0, 1.5]"),
        ({"flow_L_per_min": 1.0, "mu_lubricated": -0.1}, "mu_lubricated must be in [0.0, 1.5]"),
        ({"flow_L_per_min": 1.0, "mu_dry": 0.1, "mu_lubricated": 0.2}, "mu_dry must be >= mu_lubricated"),
        ({"flow_L_per_min": [0.5, -2.0]}, "got -2.0 (element 1)"),
    ],
)
def test_bad_values_are_refused_naming_the_input(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("(", r"\(").replace(")", r"\)")):
        friction_from_oil_flow(**kwargs)


def test_study_columns_map_to_mu_and_need_the_flow():
    columns = {"spline_oil_flow_L_per_min": np.array([0.0, 1.5]), "mu_dry": np.array([0.75, 0.85])}
    np.testing.assert_allclose(friction_from_inputs(columns), [0.75, 0.2])
    np.testing.assert_allclose(friction_from_inputs({"spline_oil_flow_L_per_min": 0.0}, n=3), [0.8] * 3)
    with pytest.raises(ValueError, match="oil_flow_decay_L_per_min need.*spline_oil_flow_L_per_min"):
        friction_from_inputs({"oil_flow_decay_L_per_min": np.array([0.5])})
