"""The sensitivity and surrogate studies, end to end on the reference rig with tiny designs.

The analytic checks of the estimators themselves (Ishigami, linear models, steps) are in
test_sensitivity.py and test_surrogate.py; here the claims are about the study: what it writes
is what it returns, it resumes from its store, it reproduces what the physics says exactly (the
first critical speed depends on the structure only; γ = μT / 0.48 N·m is a product of two
inputs; the couplings lock exactly where μT >= 0.48 N·m), and it refuses rather than computes
where the estimators would be wrong.
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.integrate
import scipy.stats
import tomli_w

from uqspline import cli
from uqspline.studies import StudyError, load_study
from uqspline.studies.kinds import sensitivity as ss
from uqspline.studies.kinds.sensitivity.results import RUN_RECORD_FIELDS, committed
from uqspline.uq.surrogate import PolynomialChaos

RIG_PATH = Path(__file__).resolve().parents[1] / "data" / "rigs" / "dai2023.toml"
SLIP_THRESHOLD_NM = 0.48  # both couplings of the reference rig (§3.3)


def uniform(lo, hi):
    return {"distribution": "uniform", "lower": lo, "upper": hi}


def tiny_config(**changes):
    config = {
        "study": {"name": "tiny", "kind": "sensitivity", "rig": str(RIG_PATH)},
        "inputs": {
            "mu": uniform(0.1, 0.4),
            "torque_Nm": uniform(0.3, 1.0),
            "sfd_gas_fraction": uniform(0.996, 0.9995),
            "bearings.b1.stiffness_N_per_m": uniform(3.72e5, 5.58e5),
        },
        "design": {"method": "lhs", "n": 40, "seed": 7},
        "sensitivity": {
            "outputs": ["stability_margin", "first_critical_speed_rpm"],
            "n_base": 8, "convergence_n": [4], "num_resamples": 20,
            "morris": {"trajectories": 4},
            "pawn": {"outputs": ["threshold_speed_rpm"], "slides": 4},
        },
        "surrogate": {
            "outputs": ["stability_margin", "first_critical_speed_rpm"], "degree": [1, 2, 3],
            "validation_n": 24, "probability": {"n": 1024},
        },
    }
    for key, value in changes.items():
        config[key] = value
    return config


def study_file(config, folder):
    """``config`` written as a study file on the reference rig in ``folder``."""
    config = {**config, "study": {"rig": str(RIG_PATH), **config["study"]}}
    path = Path(folder) / f"{config['study']['name']}.toml"
    path.write_text(tomli_w.dumps(config))
    return path


def load(config, folder):
    return load_study(study_file(config, folder))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny_study")
    study = load(tiny_config(), tmp_path_factory.mktemp("tiny_file"))
    return ss.run_sensitivity_study(study, out, quiet=True, executor="serial")


# -- what is written is what is returned ------------------------------------------------------------
def test_written_tables_agree_with_returned_results(tiny):
    out = tiny.out_dir
    for name in tiny.files:
        assert (out / name).is_dir() if name.endswith("/") else (out / name).is_file(), name
    table = pd.read_csv(out / "sobol_indices.csv")
    for name, result in tiny.sobol.items():
        got = table[table.output == name].set_index("parameter")[["S1", "S1_conf", "ST", "ST_conf"]]
        pd.testing.assert_frame_equal(got, result.indices[name], check_names=False, check_dtype=False)
    morris = pd.read_csv(out / "morris.csv")
    for name, result in tiny.morris.items():
        got = morris[morris.output == name].set_index("parameter")[["mu", "mu_star", "sigma", "mu_star_conf"]]
        pd.testing.assert_frame_equal(got, result.indices[name], check_names=False, check_dtype=False)
    validation = pd.read_csv(out / "surrogate_validation.csv").set_index("output")
    for name, s in tiny.surrogates.items():
        row = validation.loc[name]
        assert row["r2"] == s.validation.r2
        assert row["relative_rmse"] == s.validation.relative_rmse
        assert row["max_abs_error"] == s.validation.max_abs_error
        assert row["loo_error"] == s.pce.loo_error_
        assert row["degree"] == s.pce.degree_
        saved = PolynomialChaos.load(out / f"surrogate_{name}.json")
        probe = tiny.config.space.sample(16, seed=3)
        np.testing.assert_array_equal(saved.predict(probe), s.pce.predict(probe))
    pd.testing.assert_frame_equal(pd.read_csv(out / "probabilities.csv"), tiny.probabilities, check_dtype=False)
    # runs.csv leaves out what depends on this run (reused counts, wall times: run.json)
    written = pd.read_csv(out / "runs.csv")
    assert set(tiny.runs.columns) - set(written.columns) <= set(RUN_RECORD_FIELDS)
    pd.testing.assert_frame_equal(written, committed(tiny.runs), check_dtype=False)
    doc = json.loads((out / "results.json").read_text())
    assert doc["targets_met"] == tiny.ok
    assert doc["surrogates"]["stability_margin"]["relative_rmse"] == tiny.surrogates["stability_margin"].validation.relative_rmse


def test_convergence_at_n_base_is_the_final_analysis(tiny):
    conv = tiny.convergence
    for name, result in tiny.sobol.items():
        last = conv[(conv.output == name) & (conv.n_base == 8)].set_index("parameter")
        pd.testing.assert_frame_equal(last[["S1", "S1_conf", "ST", "ST_conf"]], result.indices[name],
                                      check_names=False)
        assert set(conv[conv.output == name].n_base) == {4, 8}


def test_run_counts_add_up_to_the_designs(tiny):
    runs = tiny.runs.set_index("stage")
    d = 4
    assert runs.loc["saltelli", "rows"] == 8 * (d + 2)
    assert runs.loc["morris", "rows"] == 4 * (d + 1)
    assert runs.loc["design", "rows"] == 40 and runs.loc["validation", "rows"] == 24
    assert (runs["rows"] == runs["n_ok"] + runs["n_stable_in_range"] + runs["n_locked"] + runs["n_failed"]).all()
    # PAWN and the surrogate share the [design] points: evaluated once.
    assert list(runs.index) == ["saltelli", "morris", "design", "validation"]


def test_rerun_reuses_every_stored_evaluation(tiny, tmp_path):
    again = ss.run_sensitivity_study(load(tiny_config(), tmp_path), tiny.out_dir, quiet=True, executor="serial",
                                     figures=False)
    assert again.runs["evaluated"].sum() == 0
    for name in tiny.sobol:
        pd.testing.assert_frame_equal(again.sobol[name].indices[name], tiny.sobol[name].indices[name])
    np.testing.assert_array_equal(again.surrogates["stability_margin"].pce.coefficients_,
                                  tiny.surrogates["stability_margin"].pce.coefficients_)


# -- physics the study must reproduce exactly --------------------------------------------------------
def test_first_critical_speed_depends_on_the_structure_only(tiny):
    # Paper §3.1: the first critical speed does not depend on μ, T or the external damping.
    salib = tiny.sobol["first_critical_speed_rpm"].indices["first_critical_speed_rpm"]
    for name in ("mu", "torque_Nm", "sfd_gas_fraction"):
        assert salib.loc[name, "S1"] == 0.0 and salib.loc[name, "ST"] == 0.0
        assert tiny.morris["first_critical_speed_rpm"].indices["first_critical_speed_rpm"].loc[name, "mu_star"] == 0.0
    pce = tiny.surrogates["first_critical_speed_rpm"].sobol
    assert pce.loc["bearings.b1.stiffness_N_per_m", "ST"] > 1 - 1e-6
    assert pce.drop("bearings.b1.stiffness_N_per_m")["ST"].max() < 1e-6


def test_product_of_inputs_recovers_exact_sobol_indices_and_locking_probability(tmp_path):
    # γ = μT / 0.48 N·m for the constant slip criterion: a product of independent uniforms, whose
    # Sobol' indices are closed-form; the couplings lock (status "locked") where μT >= 0.48 N·m,
    # so P(locked) is a one-dimensional integral; and the margin jumps there, so its polynomial
    # chaos must be refused.
    mu_lo, mu_hi, t_lo, t_hi = 0.3, 0.8, 0.4, 1.2
    config = {
        "study": {"name": "locking", "kind": "surrogate"},
        "inputs": {"mu": uniform(mu_lo, mu_hi), "torque_Nm": uniform(t_lo, t_hi)},
        "design": {"method": "sobol", "n": 64, "seed": 11},
        "surrogate": {"outputs": ["stability_margin", "friction_torque_ratio"], "degree": [2],
                      "validation_n": 32, "probability": {"events": ["locked"], "n": 4096}},
    }
    res = ss.run_sensitivity_study(load(config, tmp_path), tmp_path, quiet=True, executor="serial", figures=False)

    def moments(lo, hi):
        return (lo + hi) / 2, (hi**3 - lo**3) / (3 * (hi - lo))

    m1, q1 = moments(mu_lo, mu_hi)
    m2, q2 = moments(t_lo, t_hi)
    var = q1 * q2 - (m1 * m2) ** 2
    exact_s1 = {"mu": (q1 - m1**2) * m2**2 / var, "torque_Nm": (q2 - m2**2) * m1**2 / var}
    exact_st = {"mu": (q1 - m1**2) * q2 / var, "torque_Nm": (q2 - m2**2) * q1 / var}
    gamma = res.surrogates["friction_torque_ratio"]
    assert gamma.validation.relative_rmse < 1e-10
    for name in exact_s1:
        assert gamma.sobol.loc[name, "S1"] == pytest.approx(exact_s1[name], abs=1e-10)
        assert gamma.sobol.loc[name, "ST"] == pytest.approx(exact_st[name], abs=1e-10)

    margin = res.surrogates["stability_margin"]
    assert margin.pce is None and "'locked'" in margin.refused and "slipping regime" in margin.refused
    assert any(r["analysis"] == "surrogate" and r["output"] == "stability_margin" for r in res.refused)
    assert (tmp_path / "refused.csv").is_file() and not (tmp_path / "surrogate_stability_margin.json").exists()

    def p_not_locked_given_mu(m):  # P(T < 0.48 / μ) for T ~ U(t_lo, t_hi)
        return min(max((SLIP_THRESHOLD_NM / m - t_lo) / (t_hi - t_lo), 0.0), 1.0)

    exact = 1 - scipy.integrate.quad(p_not_locked_given_mu, mu_lo, mu_hi, points=[0.4, 1.2])[0] / (mu_hi - mu_lo)
    p = res.probabilities[res.probabilities.quantity == "P(status in {locked})"].set_index("method")
    runs = p.loc["model runs (training + validation designs)"]
    assert runs["ci_low"] <= exact <= runs["ci_high"]
    clf = p[p.index.str.startswith("classifier")].iloc[0]
    assert abs(clf["probability"] - exact) < 0.03


# -- refusals instead of wrong numbers ---------------------------------------------------------------
@pytest.mark.parametrize("failed, refused", [("raise", True), ("drop", False)])
def test_failed_evaluations_never_reach_salib(tmp_path, failed, refused):
    # A normal torque has an unbounded support: the rows with T < 0 fail in the forward function.
    config = {
        "study": {"name": "failing", "kind": "sensitivity"},
        "inputs": {"mu": uniform(0.1, 0.3), "torque_Nm": {"distribution": "normal", "mean": 0.3, "sd": 0.15}},
        "design": {"n": 8},  # the loader needs it; Sobol' does not use it
        "sensitivity": {"outputs": ["stability_margin"], "n_base": 32, "convergence_n": [], "num_resamples": 20,
                        "failed": failed, "max_failed_fraction": 0.3},
    }
    res = ss.run_sensitivity_study(load(config, tmp_path), tmp_path, quiet=True, executor="serial", figures=False)
    failures = pd.read_csv(tmp_path / "failures.csv")
    assert (failures["torque_Nm"] < 0).all()
    assert failures["message"].str.contains("torque_Nm must be >= 0").all()
    assert len(failures) == int(res.runs.loc[0, "failed"]) > 0
    if refused:
        assert res.sobol == {} and "ModelEvaluationError" in res.refused[0]["reason"]
    else:
        result = res.sobol["stability_margin"]
        torque = result.design.samples["torque_Nm"].to_numpy().reshape(-1, 4)
        assert result.dropped["stability_margin"] == 4 * int((torque < 0).any(axis=1).sum())
        assert np.isfinite(result.indices["stability_margin"].to_numpy()).all()


BAD_CONFIGS = [
    ({"sensitivity": {"outputs": ["stability_margin"], "n_base": 500}}, "sensitivity.n_base: must be a power of 2"),
    ({"sensitivity": {"outputs": ["threshold_speed_rpm"], "n_base": 64}}, "'threshold_speed_rpm' is censored"),
    ({"sensitivity": {"outputs": ["stability"], "n_base": 64}}, "'stability' is not a numeric forward output"),
    ({"sensitivity": {"outputs": ["stability_margin"], "n_base": 64, "convergence_n": [128]}},
     "sensitivity.convergence_n: 128 must be a power of 2 in [4, n_base = 64]"),
    ({"sensitivity": {"outputs": ["stability_margin"], "n_base": 64, "nbase": 3}}, "sensitivity.nbase: unknown key"),
    ({"sensitivity": {"outputs": ["stability_margin"], "n_base": 64, "morris": {"levels": 4}}},
     "sensitivity.morris.trajectories: is missing"),
    ({"sensitivity": {"outputs": ["stability_margin"], "n_base": 64, "failed": "ignore"}},
     "sensitivity.failed: must be one of 'raise', 'drop'"),
    ({"surrogate": {"target_relative_rmse": 0.0}}, "surrogate.target_relative_rmse: must be > 0, got 0.0"),
    ({"surrogate": {"probability": {"events": ["unstable"]}}}, "surrogate.probability.events: 'unstable' is not a status"),
    ({"surrogate": {"probability": {"below": {"first_critical_speed_rpm": 3000.0}}}},
     "surrogate.probability.below.first_critical_speed_rpm: P(first_critical_speed_rpm < value) needs a surrogate"),
    ({"surrogate": {"outputs": ["threshold_speed_rpm"], "censored_statuses": {"threshold_speed_rpm": []}}},
     "these statuses cannot be dropped"),
    ({"inputs": {"mu": uniform(0.1, 0.4), "bearings.b9.stiffness_N_per_m": uniform(1e5, 2e5)}},
     "inputs.\"bearings.b9.stiffness_N_per_m\": unknown parameter"),
    ({"inputs": {"torque_Nm": uniform(-1.0, 1.0)}}, "inputs.torque_Nm: its support [-1.0, 1.0] leaves the values"),
    ({"design": {"method": "lhs", "n": 64, "scramble": True}}, "design.scramble: applies to methods"),
    ({"correlation": {"pairs": [["mu", "torque_Nm", 0.3]]}}, "need independent inputs"),
    ({"test_points": [{"bearings.b2.stiffness_N_per_m": 1.0e6}]},
     "test_points: a sensitivity study samples [inputs.NAME] only"),
]


def refused_at(config, folder):
    """The StudyError of a bad study file (``FILE:LINE: key: what is wrong``) and its key."""
    path = study_file(config, folder)
    with pytest.raises(StudyError) as info:
        load_study(path)
    text = str(info.value)
    where = re.match(rf"{re.escape(str(path))}:\d+: (\S+): ", text)
    assert where, text
    return text, where.group(1)


@pytest.mark.parametrize("change, message", BAD_CONFIGS)
def test_bad_config_is_refused_naming_the_key(tmp_path, change, message):
    config = tiny_config(**change)
    text, key = refused_at(config, tmp_path)
    assert message in text
    assert key.split(".")[0] in config


def test_surrogate_study_needs_its_table(tmp_path):
    config = tiny_config()
    config["study"]["kind"] = "surrogate"
    del config["surrogate"], config["sensitivity"]
    with pytest.raises(StudyError, match=r"surrogate: the \[surrogate\] table is missing"):
        load_study(study_file(config, tmp_path))


# -- through the study runner ------------------------------------------------------------------------
def test_study_runner_resumes_from_the_same_store_and_writes_a_manifest(tiny, tmp_path):
    path = study_file(tiny_config(), tmp_path)
    # The folder holds the Python run's files (no manifest yet): --force lets the runner write there.
    assert cli.main(["run", str(path), "--output", str(tiny.out_dir), "--force", "--executor", "serial",
                     "--quiet"]) == 0
    manifest = json.loads((tiny.out_dir / "manifest.json").read_text())
    assert manifest["state"] == "complete"
    # Same store context as the Python call: nothing evaluated again (this run's record).
    record = json.loads((tiny.out_dir / "run.json").read_text())
    assert sum(r["evaluated"] for r in record["kind_details"]["runs"]) == 0


def test_study_runner_reports_a_bad_table_with_its_line(tmp_path, capsys):
    config = tiny_config()
    config["sensitivity"]["n_base"] = 100
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(config))
    assert cli.main(["run", str(path), "--executor", "serial", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "bad.toml:" in err and "sensitivity.n_base: must be a power of 2" in err


def test_pawn_noise_level_is_the_ks_critical_value():
    # Two-sample KS at 95 %: c = 1.358 for the asymptotic distribution.
    assert ss.pawn_noise_level(1000, 10) == pytest.approx(1.358 * math.sqrt(1 / 100 + 1 / 1000), rel=1e-3)
    assert scipy.stats.kstwobign.isf(0.05) == pytest.approx(1.358, rel=1e-3)


def test_status_counts_each_design_of_the_study_as_a_block(tiny, tmp_path):
    from uqspline.studies import study_status

    config = tiny_config()
    before = study_status(study_file({**config, "study": {**config["study"], "output": str(tmp_path / "none")}},
                                     tmp_path))
    blocks = [(b["block"], b["planned"], b["done"]) for b in before["blocks"]]
    assert blocks == [("saltelli", 48, 0), ("morris", 20, 0), ("design", 40, 0), ("validation", 24, 0)]
    path = study_file({**config, "study": {**config["study"], "output": str(tiny.out_dir)}}, tmp_path)
    after = study_status(path)
    runs = tiny.runs.set_index("stage")
    for b in after["blocks"]:
        assert b["done"] + b["failed"] == runs.loc[b["block"], "distinct"] == b["planned"], b
        assert b["remaining"] == 0
    assert after["remaining"] == 0
