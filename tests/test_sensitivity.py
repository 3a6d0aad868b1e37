"""Claims about uqspline.uq.sensitivity on analytic models wrapped as forward functions."""

import math

import matplotlib
import numpy as np
import pandas as pd
import pytest

from uqspline.uq import sensitivity as sa
from uqspline.uq.inputs import InputSpace, UncertainParameter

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


def ishigami_space():
    return InputSpace(
        tuple(UncertainParameter(f"x{i}", "uniform", {"lower": -math.pi, "upper": math.pi}) for i in (1, 2, 3))
    )


def ishigami_model(samples):
    x1, x2, x3 = (samples[c].to_numpy() for c in ("x1", "x2", "x3"))
    y = np.sin(x1) + 7.0 * np.sin(x2) ** 2 + 0.1 * x3**4 * np.sin(x1)
    return pd.DataFrame({"y": y, "status": "ok", "message": ""})


# y = sum a_i x_i: S1_i = ST_i = a_i^2 Var_i / sum_j a_j^2 Var_j
LINEAR_A = np.array([1.0, -2.0, 0.5])
LINEAR_VAR = np.array([1.0 / 12.0, 0.5**2, 4.0**2 / 12.0])
LINEAR_S = LINEAR_A**2 * LINEAR_VAR / np.sum(LINEAR_A**2 * LINEAR_VAR)


def linear_space():
    return InputSpace(
        (
            UncertainParameter("a", "uniform", {"lower": 0.0, "upper": 1.0}),
            UncertainParameter("b", "normal", {"mean": 3.0, "sd": 0.5}),
            UncertainParameter("c", "uniform", {"lower": -1.0, "upper": 3.0}),
        )
    )


def linear_model(samples):
    y = samples[["a", "b", "c"]].to_numpy() @ LINEAR_A
    return pd.DataFrame({"y": y, "status": "ok", "message": ""})


def step_model_factory(record):
    """A threshold-like output: finite where x1 <= 0.5, censored ('stable_in_range') above,
    where it is reported as the top of the range (10.0). ``margin`` is the smooth quantity."""

    def model(samples):
        x1 = samples["x1"].to_numpy()
        stable = x1 > 0.5
        record.append(int(stable.sum()))
        return pd.DataFrame(
            {
                "threshold": np.where(stable, 10.0, 5.0 + x1),
                "margin": x1 - 0.5 + 0.1 * samples["x2"].to_numpy(),
                "status": np.where(stable, "stable_in_range", "ok"),
                "message": "",
            }
        )

    return model


def unit_space(d=2):
    return InputSpace(tuple(UncertainParameter(f"x{i}", "uniform", {"lower": 0.0, "upper": 1.0}) for i in range(1, d + 1)))


# -- accuracy ------------------------------------------------------------------------------------
def test_ishigami_sobol_indices_within_twice_their_confidence_half_width():
    result = sa.sobol_analysis(ishigami_model, ishigami_space(), "y", n_base=2**12, seed=1)
    t = result.indices["y"]
    assert result.design.n == 2**12 * 5
    assert np.all(np.abs(t["S1"] - ISHIGAMI_S1) <= 2 * t["S1_conf"])
    assert np.all(np.abs(t["ST"] - ISHIGAMI_ST) <= 2 * t["ST_conf"])
    # and the half-widths are small enough for the check to mean something; the bootstrap
    # assumes i.i.d. sampling and overstates the error of the Sobol' design, hence also:
    assert t["S1_conf"].max() < 0.05 and t["ST_conf"].max() < 0.05
    assert np.abs(t["S1"] - ISHIGAMI_S1).max() < 0.01
    assert np.abs(t["ST"] - ISHIGAMI_ST).max() < 0.01


def test_linear_model_sobol_indices_match_closed_form():
    result = sa.sobol_analysis(linear_model, linear_space(), "y", n_base=2**11, seed=2)
    t = result.indices["y"]
    assert np.all(np.abs(t["S1"] - LINEAR_S) <= 2 * t["S1_conf"])
    assert np.all(np.abs(t["ST"] - LINEAR_S) <= 2 * t["ST_conf"])
    assert t["ST"].to_numpy() == pytest.approx(LINEAR_S, abs=0.02)


def test_second_order_index_of_a_pure_interaction():
    # y = x1 * x2 on centred uniforms: all variance is the interaction (S12 = 1, S1 = S2 = 0)
    space = InputSpace(tuple(UncertainParameter(n, "uniform", {"lower": -1, "upper": 1}) for n in ("x1", "x2")))

    def product(s):
        return pd.DataFrame({"y": s["x1"] * s["x2"], "status": "ok", "message": ""})

    result = sa.sobol_analysis(product, space, "y", n_base=2**10, seed=3, calc_second_order=True)
    s2 = result.second_order["y"]
    assert s2.loc[0, "S2"] == pytest.approx(1.0, abs=2 * s2.loc[0, "S2_conf"] + 0.02)
    assert np.abs(result.indices["y"]["S1"]).max() < 0.05


def test_morris_mu_star_of_a_linear_model_is_slope_times_range():
    # x = lo + (hi - lo) u, so every elementary effect is a_i (hi - lo) exactly, sigma = 0
    space = InputSpace(
        (
            UncertainParameter("a", "uniform", {"lower": 0.0, "upper": 1.0}),
            UncertainParameter("c", "uniform", {"lower": -1.0, "upper": 3.0}),
        )
    )

    def model(s):
        return pd.DataFrame({"y": 1.0 * s["a"] + 0.5 * s["c"], "status": "ok", "message": ""})

    result = sa.morris_screening(model, space, "y", num_trajectories=10, num_levels=4, seed=4)
    t = result.indices["y"]
    assert t["mu_star"].to_numpy() == pytest.approx([1.0, 0.5 * 4.0], rel=1e-9)
    assert t["sigma"].to_numpy() == pytest.approx([0.0, 0.0], abs=1e-9)


def test_convergence_table_half_widths_shrink_and_plot_draws_each_output():
    table = sa.sobol_convergence(linear_model, linear_space(), "y", n_values=[64, 256, 1024], seed=5)
    assert set(table["n_base"]) == {64, 256, 1024}
    assert table["n_evaluations"].max() == 1024 * 5
    first = table[table["n_base"] == 64].set_index("parameter")
    last = table[table["n_base"] == 1024].set_index("parameter")
    assert np.all(last["ST_conf"] < first["ST_conf"])
    # the largest N of the table is the full analysis with the same seed
    full = sa.sobol_analysis(linear_model, linear_space(), "y", n_base=1024, seed=5).indices["y"]
    assert last["ST"].to_numpy() == pytest.approx(full["ST"].to_numpy())
    fig = sa.plot_convergence(table)
    assert len(fig.axes) == 2


# -- failed and censored outputs ----------------------------------------------------------------
def test_censored_output_is_refused_naming_output_and_count():
    record = []
    with pytest.raises(sa.CensoredOutputError) as info:
        sa.sobol_analysis(step_model_factory(record), unit_space(), "threshold", n_base=64, seed=1,
                          censored_outputs=["threshold"])
    n_censored = record[0]
    assert 0 < n_censored < 64 * 4
    assert f"output 'threshold' is censored in {n_censored} of {64 * 4} evaluations" in str(info.value)
    assert "stability margin" in str(info.value)


def test_censored_column_convention_is_honoured_by_morris():
    def model(s):
        out = step_model_factory([])(s)
        out["threshold_censored"] = out["status"] != "ok"
        out["status"] = "ok"  # the flag alone must be enough
        return out

    with pytest.raises(sa.CensoredOutputError, match="output 'threshold' is censored"):
        sa.morris_screening(model, unit_space(), "threshold", num_trajectories=10, seed=2)


def test_smooth_output_of_the_step_model_is_analysed():
    result = sa.sobol_analysis(step_model_factory([]), unit_space(), "margin", n_base=512, seed=1,
                               censored_outputs=["threshold"])
    # margin = x1 + 0.1 x2: S_x1 = 1 / 1.01
    assert result.indices["margin"]["ST"]["x1"] == pytest.approx(1 / 1.01, abs=0.02)


def test_nan_outputs_are_refused_with_their_count():
    def model(s):
        out = linear_model(s)
        bad = s["a"].to_numpy() > 0.97
        out.loc[bad, "y"] = np.nan
        model.n_bad = int(bad.sum())
        return out

    with pytest.raises(sa.ModelEvaluationError) as info:
        sa.sobol_analysis(model, linear_space(), "y", n_base=128, seed=3)
    assert f"{model.n_bad} of {128 * 5} evaluations failed" in str(info.value)
    assert "NaN/inf" in str(info.value)


def test_failed_status_is_refused_with_first_messages():
    def model(s):
        out = linear_model(s)
        bad = s["a"].to_numpy() < 0.01
        out.loc[bad, "status"] = "failed"
        out.loc[bad, "message"] = "eigensolver did not converge"
        return out

    with pytest.raises(sa.ModelEvaluationError, match=r"status 'failed'.*eigensolver did not converge"):
        sa.sobol_analysis(model, linear_space(), "y", n_base=256, seed=4)


def test_failed_drop_removes_whole_saltelli_groups_and_keeps_the_indices():
    rng_rows = {}

    def model(s):
        out = linear_model(s)
        bad = np.random.default_rng(0).random(len(s)) < 0.002
        out.loc[bad, ["y"]] = np.nan
        out.loc[bad, "status"] = "failed"
        rng_rows["groups"] = len(np.unique(np.flatnonzero(bad) // 5))
        return out

    result = sa.sobol_analysis(model, linear_space(), "y", n_base=2**11, seed=6, failed="drop")
    assert result.dropped["y"] == 5 * rng_rows["groups"] > 0
    t = result.indices["y"]
    assert np.all(np.abs(t["ST"] - LINEAR_S) <= 2 * t["ST_conf"])
    with pytest.raises(sa.ModelEvaluationError, match="more than max_failed_fraction=0.001"):
        sa.sobol_analysis(model, linear_space(), "y", n_base=2**11, seed=6, failed="drop",
                          max_failed_fraction=0.001)


def test_correlated_space_is_refused_for_sobol():
    space = InputSpace(unit_space().parameters, correlation={("x1", "x2"): 0.5})
    with pytest.raises(ValueError, match="assumes independent inputs"):
        sa.sobol_analysis(step_model_factory([]), space, "margin", n_base=8, seed=1)


def test_pawn_ranks_the_step_input_when_censored_values_are_allowed():
    model = step_model_factory([])
    with pytest.raises(sa.CensoredOutputError):
        sa.pawn_analysis(model, unit_space(), "threshold", n=1000, seed=1, censored_outputs=["threshold"])
    result = sa.pawn_analysis(model, unit_space(), "threshold", n=1000, seed=1,
                              censored_outputs=["threshold"], allow_censored=True)
    t = result.indices["threshold"]
    # each slice of x1 lies on one side of the step: KS = 1/2 against the whole sample
    assert t.loc["x1", "median"] == pytest.approx(0.5, abs=0.06)
    assert t.loc["x2", "median"] < 0.15


def test_model_contract_is_checked():
    def no_status(s):
        return pd.DataFrame({"y": np.zeros(len(s))})

    def short(s):
        return linear_model(s).iloc[:-1]

    def odd_status(s):
        out = linear_model(s)
        out["status"] = "unstable"
        return out

    for model, match in [(no_status, "no 'status' column"), (short, "rows for"), (odd_status, "unknown status")]:
        with pytest.raises(ValueError, match=match):
            sa.sobol_analysis(model, linear_space(), "y", n_base=8, seed=1)
    with pytest.raises(ValueError, match="output 'z' is not a column"):
        sa.sobol_analysis(linear_model, linear_space(), "z", n_base=8, seed=1)


def test_result_tables_are_tidy_and_serialisable():
    import json

    result = sa.sobol_analysis(linear_model, linear_space(), "y", n_base=64, seed=1)
    frame = result.to_frame()
    assert list(frame.columns) == ["output", "parameter", "S1", "S1_conf", "ST", "ST_conf"]
    assert json.loads(json.dumps(result.to_dict()))["options"]["seed"] == 1
