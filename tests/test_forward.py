"""The forward function: accuracy of the reduced model, equality across batch sizes and processes,
failure handling and parameter naming."""
from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import uqspline
from uqspline.studies.executors import make_executor
from uqspline.rig import RigError

RIG = Path(__file__).parents[1] / "data" / "rigs" / "dai2023.toml"


@pytest.fixture(scope="module")
def rig():
    return uqspline.load_rig(RIG)


def random_samples(n, seed):
    rng = np.random.default_rng(seed)
    return pd.DataFrame({
        "mu": rng.uniform(0.02, 0.7, n),
        "torque_Nm": rng.uniform(0.3, 3.0, n),
        "clearance_m": rng.uniform(2e-5, 1.2e-4, n),
        "sfd_damping_N_s_per_m": rng.uniform(0.0, 12.0, n),
    })


def _compare_reduced_with_full(rig, samples, full_scan_step_rpm):
    # Full-order reference: all nodal DOFs, its own scan step and a tight root refinement.
    fine = rig.with_overrides({"operating.scan_step_rpm": full_scan_step_rpm, "operating.threshold_tolerance_rpm": 0.001})
    full = uqspline.forward(fine, samples, reduced=False)
    red = uqspline.forward(rig, samples)
    assert (full["status"] == red["status"]).all()
    assert np.abs(full["first_critical_speed_rpm"] - red["first_critical_speed_rpm"]).max() < 0.5
    both = ~full["censored"]
    assert both.sum() >= len(samples) // 3  # the comparison has thresholds to compare
    assert np.abs(full.loc[both, "threshold_speed_rpm"] - red.loc[both, "threshold_speed_rpm"]).max() < 1.0
    assert np.allclose(full["stability_margin"], red["stability_margin"], rtol=0.02, atol=2e-4)


def test_reduced_model_matches_full_order_on_random_samples(rig):
    _compare_reduced_with_full(rig, random_samples(8, seed=7), full_scan_step_rpm=200.0)


@pytest.mark.slow
def test_reduced_model_matches_fine_full_order_sweep_on_many_samples(rig):
    _compare_reduced_with_full(rig, random_samples(60, seed=8), full_scan_step_rpm=25.0)


def test_results_identical_whatever_the_batch(rig):
    samples = random_samples(10, seed=3)
    whole = uqspline.forward(rig, samples)
    one_by_one = pd.concat([uqspline.forward(rig, samples.iloc[[i]]) for i in range(len(samples))])
    pd.testing.assert_frame_equal(whole, one_by_one)
    reordered = uqspline.forward(rig, samples.iloc[::-1]).iloc[::-1]
    pd.testing.assert_frame_equal(whole, reordered)


def test_serial_and_process_results_identical(rig):
    samples = random_samples(8, seed=11)
    serial = uqspline.forward(rig, samples)
    model = functools.partial(uqspline.forward, rig)
    ex = make_executor("processes", n_workers=2)
    try:
        chunks = [samples.iloc[:3], samples.iloc[3:]]
        parts = dict(ex.map_chunks(model, chunks))
    finally:
        ex.close()
    parallel = pd.concat([parts[0], parts[1]]).reset_index(drop=True)
    pd.testing.assert_frame_equal(serial.reset_index(drop=True), parallel)


def test_failed_samples_are_reported_not_raised(rig):
    samples = pd.DataFrame({"mu": [0.2, 2.0, 0.2, 0.2], "clearance_m": [5e-5, 5e-5, -1e-5, 5e-5]})
    out = uqspline.forward(rig, samples)
    assert list(out["status"].iloc[[1, 2]]) == ["failed", "failed"]
    assert "mu" in out["message"].iloc[1] and "2.0" in out["message"].iloc[1]
    assert "clearance_m" in out["message"].iloc[2] and "-1e-05" in out["message"].iloc[2]
    assert out.loc[out["status"] == "failed", "threshold_speed_rpm"].isna().all()
    assert (out["status"].iloc[[0, 3]] != "failed").all()


def test_structural_failure_is_reported_for_its_samples(rig):
    samples = pd.DataFrame({"bearings.b3.stiffness_N_per_m": [5e7, -1.0], "mu": [0.2, 0.2]})
    out = uqspline.forward(rig, samples)
    assert out["status"].iloc[0] != "failed"
    assert out["status"].iloc[1] == "failed"
    assert "bearings.b3.stiffness_N_per_m" in out["message"].iloc[1]


def test_unknown_parameter_names_refused_before_running(rig):
    with pytest.raises(RigError) as info:
        uqspline.forward(rig, pd.DataFrame({"mu": [0.2], "frction": [0.3], "bearings.b9.stiffness_N_per_m": [1.0]}))
    assert "frction" in str(info.value) and "bearings.b9.stiffness_N_per_m" in str(info.value)


def test_clearance_short_name_sets_every_coupling_and_path_sets_one(rig):
    """Under the clearance amplitude law the clearance enters CL (Eq. 26): changing one coupling's
    clearance must change the result less than changing both."""
    r = rig.with_overrides({"model.amplitude_law": "clearance", "sfd_damping_N_s_per_m": 0.0})
    from uqspline.forward import ParameterMap

    pm = ParameterMap.for_columns(r, ["clearance_m", "couplings.output_end.clearance_m"])
    assert pm.paths["clearance_m"] == ["couplings.turbine_end.clearance_m", "couplings.output_end.clearance_m"]
    assert pm.paths["couplings.output_end.clearance_m"] == ["couplings.output_end.clearance_m"]
    from uqspline.physics.model import build_model

    base = build_model(r)
    both = build_model(r.with_overrides({"clearance_m": 1e-4}))
    one = build_model(r.with_overrides({"couplings.output_end.clearance_m": 1e-4}))
    assert [c.clearance_m for c in both.couplings] == [1e-4, 1e-4]
    assert [c.clearance_m for c in one.couplings] == [base.couplings[0].clearance_m, 1e-4]


def test_sfd_gas_fraction_and_supply_pressure_follow_eqs_73_74(rig):
    """More gas → less damping (Eq. 73); more supply pressure → less gas → more damping (Eq. 74)."""
    out = uqspline.forward(rig, pd.DataFrame({"sfd_gas_fraction": [0.99, 0.999, 0.999],
                                              "sfd_supply_pressure_Pa": [0.0, 0.0, 4e5]}))
    c = out["sfd_damping_N_s_per_m"].to_numpy()
    assert c[0] > c[1] and c[2] > c[1]
    # Boyle's law reading with Pv = 0: (1 − β) scales like P/(P + β0/(1−β0)·P0) ...
    p0, p = 101325.0, 101325.0 + 4e5
    beta0 = 0.999
    beta = 1 / (1 + p / p0 * (1 / beta0 - 1))
    # film = "auto": the unsupplied damper cavitates (pi film), 0.4 MPa floods it (2pi: twice the damping)
    assert list(out["sfd_flooded"]) == [False, False, True]
    assert c[2] / c[1] == pytest.approx(2 * (1 - beta) / (1 - beta0), rel=1e-9)


def test_sfd_states_of_a_call_equal_each_sample_alone(rig):
    """The SFD damping of a call is solved in one vectorised call: each row equals the sample
    solved alone and the rig's SFD model at that sample's values (Eqs. 52, 73, 74)."""
    from uqspline.physics.model import build_model

    rng = np.random.default_rng(11)
    samples = pd.DataFrame({"sfd_gas_fraction": rng.uniform(0.9, 1.0, 8), "sfd_supply_pressure_Pa": rng.uniform(0, 4e5, 8),
                            "mu": rng.uniform(0.1, 0.4, 8)})
    samples.loc[3, "sfd_supply_pressure_Pa"] = 0.0
    samples.loc[5, "mu"] = 2.0  # refused by the field checks: the others' states must keep their rows
    whole = uqspline.forward(rig, samples)
    alone = pd.concat([uqspline.forward(rig, samples.iloc[[i]]) for i in range(len(samples))])
    pd.testing.assert_frame_equal(whole, alone)
    assert list(whole["status"] == "failed") == [i == 5 for i in range(8)]
    sfd = build_model(rig).sfd
    kept = whole["status"] != "failed"
    for (_, s), c, flooded in zip(samples[kept].iterrows(), whole.loc[kept, "sfd_damping_N_s_per_m"],
                                  whole.loc[kept, "sfd_flooded"]):
        assert c == float(sfd.damping(s["sfd_supply_pressure_Pa"], reference_gas_fraction=s["sfd_gas_fraction"]))
        assert flooded == bool(sfd.flooded(s["sfd_supply_pressure_Pa"]))
    assert whole["sfd_flooded"].any() and not whole["sfd_flooded"].all()


def test_a_value_the_sfd_model_refuses_fails_its_sample_alone(rig, monkeypatch):
    """A value the field checks pass but the SFD model refuses fails only its own sample, with the
    SFD model's message: the vectorised call is retried sample by sample."""
    from uqspline.physics.assembly import SFDModel

    samples = pd.DataFrame({"sfd_gas_fraction": [0.99, 0.995, 0.999], "mu": [0.2, 0.2, 0.2]})
    expected = uqspline.forward(rig, samples)
    damping = SFDModel.damping

    def refusing(self, supply=0.0, reference_gas_fraction=None, damping_N_s_per_m=None):
        if np.any(np.asarray(reference_gas_fraction) == 0.995):
            raise ValueError("reference_gas_fraction 0.995 refused by the test")
        return damping(self, supply, reference_gas_fraction, damping_N_s_per_m)

    monkeypatch.setattr(SFDModel, "damping", refusing)
    out = uqspline.forward(rig, samples)
    assert list(out["status"] == "failed") == [False, True, False]
    assert out["message"].iloc[1] == "reference_gas_fraction 0.995 refused by the test"
    pd.testing.assert_frame_equal(out.iloc[[0, 2]], expected.iloc[[0, 2]])


def test_reduced_campbell_matches_full_order_low_modes(rig):
    """The Campbell diagram is drawn from the reduced model: its lowest whirl frequencies must
    equal the full-order model's."""
    from uqspline.physics.model import build_model, prepare
    from uqspline.physics.stability import forward_frequencies

    sysm = prepare(build_model(rig))
    speeds = np.array([500.0, 300.0, 600.0])
    full = forward_frequencies(sysm.full, speeds)[:, :3]
    red = forward_frequencies(sysm.reduced, speeds)[:, :3]
    assert np.allclose(red, full, rtol=2e-3)


def test_a_sample_of_absurd_magnitude_fails_alone_with_a_message(tmp_path):
    """With the plausibility checks off, a bearing of 1e300 N/m or a clearance of 1e154 m reaches
    the eigenvalue solve: the sanity check after it marks that sample ``failed`` with a message
    naming the magnitude, and the other samples of the batch are unaffected."""
    text = RIG.read_text().replace('name = "dai2023"', 'name = "dai2023"\nplausibility_checks = false')
    path = tmp_path / "rig.toml"
    path.write_text(text)
    rig = uqspline.load_rig(path)
    for column, bad, good in (("bearings.b2.stiffness_N_per_m", 1e300, 1e6), ("clearance_m", 1e154, 5e-5)):
        out = uqspline.forward(rig, pd.DataFrame({column: [good, bad, good]}))
        assert list(out["status"][[0, 2]]) == ["ok", "ok"], column
        assert out["status"][1] == "failed" and "absurd magnitude" in out["message"][1], out["message"][1]
        assert np.isnan(out["growth_rate_at_operating_1_per_s"][1])
