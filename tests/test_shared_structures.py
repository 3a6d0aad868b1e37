"""Structural samples on one shared basis (``uqspline.physics.structures``): samples that change
only support stiffness and spline face widths are solved as one batch on the nominal structure's
reduced basis. Checked against the same samples solved one structure at a time (each with its
own checked basis) and against the full-order model, on the reference rig and on rigs without
couplings; the gate at the box corners, the refusals, and row independence."""
from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import uqspline
from uqspline.physics.model import RPM, ThresholdShortcuts, build_model
from uqspline.rig import load_rig

RIGS = Path(__file__).parents[1] / "data" / "rigs"
FORWARD = importlib.import_module("uqspline.forward")


@pytest.fixture(scope="module")
def rig():
    return load_rig(RIGS / "dai2023.toml")


def structural_samples(rig, n: int, seed: int, spread: float = 0.2) -> pd.DataFrame:
    """Random operating points, b1 stiffness within ±``spread``, output-end face width 70-100 %."""
    rng = np.random.default_rng(seed)
    b1 = rig.data["bearings"]["b1"]["stiffness_N_per_m"]
    fw = rig.data["couplings"]["output_end"]["face_width_m"]
    return pd.DataFrame({
        "mu": rng.uniform(0.02, 0.7, n),
        "torque_Nm": rng.uniform(0.3, 3.0, n),
        "clearance_m": rng.uniform(2e-5, 1.2e-4, n),
        "sfd_damping_N_s_per_m": rng.uniform(0.0, 15.0, n),
        "bearings.b1.stiffness_N_per_m": rng.uniform(1 - spread, 1 + spread, n) * b1,
        "couplings.output_end.face_width_m": rng.uniform(0.7, 1.0, n) * fw,
    })


@pytest.fixture
def shared_calls(monkeypatch):
    """Counts the batches solved on a shared basis (``forward``'s shared path)."""
    calls = []
    original = FORWARD._analyze_shared

    def counting(*args, **kwargs):
        calls.append(len(args[3]))
        return original(*args, **kwargs)

    monkeypatch.setattr(FORWARD, "_analyze_shared", counting)
    return calls


def assert_agree(a: pd.DataFrame, b: pd.DataFrame, tol_rpm: float, margin_tol: float = 1e-5) -> None:
    assert list(a["status"]) == list(b["status"])
    found = (~b["censored"] & (b["status"] != "failed")).to_numpy()
    assert np.all(np.abs(a["threshold_speed_rpm"] - b["threshold_speed_rpm"]).to_numpy()[found] <= tol_rpm)
    assert np.all(np.abs(a["first_critical_speed_rpm"] - b["first_critical_speed_rpm"]) <= 0.01)
    assert np.all(np.abs(a["stability_margin"] - b["stability_margin"]) <= margin_tol)
    assert np.allclose(a["whirl_ratio"][found], b["whirl_ratio"][found], rtol=1e-4)
    for col in a.columns:
        if col.startswith("friction_torque_ratio"):
            assert np.allclose(a[col], b[col], rtol=1e-6), col


def test_shared_basis_agrees_with_each_structures_own_basis(rig, shared_calls):
    samples = structural_samples(rig, 48, seed=1)
    shared = uqspline.forward(rig, samples)
    assert shared_calls == [48]  # one batch, on the shared basis
    own = uqspline.forward(rig, samples, shared_basis=False)
    assert len(shared_calls) == 1
    assert {"ok", "locked"} <= set(own["status"])
    # Each structure's own first critical speed (not the nominal one): they move with b1.
    assert own["first_critical_speed_rpm"].max() - own["first_critical_speed_rpm"].min() > 50
    assert_agree(shared, own, tol_rpm=build_model(rig).threshold_tolerance_rad_s / RPM)
    # The X0 law's implied state depends on the coupling's stiffness (its face width).
    x0 = [c for c in shared.columns if c.startswith("x0_")]
    assert np.allclose(shared[x0].to_numpy(), own[x0].to_numpy(), rtol=1e-5, equal_nan=True)
    assert (shared["reduction_error"] <= 1e-5).all() and (shared["model_dof"] == own["model_dof"]).all()


def test_shared_basis_agrees_with_the_full_order_model(rig, shared_calls):
    samples = structural_samples(rig, 6, seed=2, spread=0.5)
    shared = uqspline.forward(rig, samples)
    assert shared_calls == [6]
    full = uqspline.forward(rig, samples, reduced=False, shortcuts=ThresholdShortcuts(exhaustive=True))
    assert_agree(shared, full, tol_rpm=build_model(rig).threshold_tolerance_rad_s / RPM)


def test_rows_do_not_depend_on_the_batch_they_are_solved_in(rig, shared_calls):
    samples = structural_samples(rig, 20, seed=3)
    whole = uqspline.forward(rig, samples)
    parts = pd.concat([uqspline.forward(rig, samples.iloc[:7]), uqspline.forward(rig, samples.iloc[7:])])
    assert shared_calls == [20, 7, 13]
    pd.testing.assert_frame_equal(whole, parts, check_exact=True)


def test_a_sample_whose_box_the_basis_does_not_hold_is_solved_with_its_own_basis(rig, shared_calls):
    """b1 at 1 % of its value: the nominal basis misses the modes of that box of octaves, so that
    sample is solved with its own basis, exactly as with ``shared_basis=False``, and the sample
    beside it on the shared basis; each row is what it would be alone."""
    samples = structural_samples(rig, 2, seed=4)
    samples["bearings.b1.stiffness_N_per_m"] = rig.data["bearings"]["b1"]["stiffness_N_per_m"] * np.array([0.01, 1.1])
    out = uqspline.forward(rig, samples)
    assert shared_calls == [1]
    pd.testing.assert_frame_equal(out.iloc[[0]], uqspline.forward(rig, samples.iloc[[0]], shared_basis=False),
                                  check_exact=True)
    alone = pd.concat([uqspline.forward(rig, samples.iloc[[0]]), uqspline.forward(rig, samples.iloc[[1]])])
    pd.testing.assert_frame_equal(out, alone, check_exact=True)


def test_a_refused_structural_value_fails_its_sample_alone(rig, shared_calls):
    samples = structural_samples(rig, 4, seed=5)
    samples.loc[1, "couplings.output_end.face_width_m"] = -0.01
    samples.loc[2, "bearings.b1.stiffness_N_per_m"] = -1.0e5
    out = uqspline.forward(rig, samples)
    assert shared_calls == [2]
    assert list(out["status"] == "failed") == [False, True, True, False]
    assert "couplings.output_end.face_width_m" in out["message"][1]
    assert "bearings.b1.stiffness_N_per_m" in out["message"][2]
    own = uqspline.forward(rig, samples.iloc[[0, 3]], shared_basis=False)
    assert_agree(out.iloc[[0, 3]], own, tol_rpm=build_model(rig).threshold_tolerance_rad_s / RPM)


@pytest.mark.parametrize("name", ["jeffcott_internal_damping", "overhung_rotor"])
def test_rigs_without_couplings_share_a_basis_over_a_support_stiffness(name, shared_calls):
    rig = load_rig(RIGS / f"{name}.toml")
    bearing, table = next(iter(rig.data["bearings"].items()))
    samples = pd.DataFrame({f"bearings.{bearing}.stiffness_N_per_m": table["stiffness_N_per_m"] * np.linspace(0.5, 1.0, 5)})
    shared = uqspline.forward(rig, samples)
    own = uqspline.forward(rig, samples, shared_basis=False)
    assert shared_calls == [5]  # every sample on the shared basis
    assert_agree(shared, own, tol_rpm=build_model(rig).threshold_tolerance_rad_s / RPM)


def test_fields_and_rigs_a_shared_basis_cannot_take_go_structure_by_structure(tmp_path, rig, shared_calls):
    samples = structural_samples(rig, 3, seed=6).drop(columns=["couplings.output_end.face_width_m"])
    # a field outside the shared set: a disk's width changes M
    samples["disks.turbine_disk.width_m"] = rig.data["disks"]["turbine_disk"]["width_m"] * np.array([0.9, 1.0, 1.1])
    uqspline.forward(rig, samples)
    # rigid locked couplings change the structure with the slip state
    text = (RIGS / "dai2023.toml").read_text().replace('locked_coupling = "elastic"', 'locked_coupling = "rigid"')
    path = tmp_path / "rigid.toml"
    path.write_text(text)
    uqspline.forward(load_rig(path), structural_samples(rig, 3, seed=6))
    assert shared_calls == []
