"""The tracked refinement of the threshold search (``uqspline.physics.threshold_search``): the
Rayleigh-quotient iteration finds the eigenvalue nearest its shift, a bracket whose tracked
eigenvalue is not the critical one is refined again in full, the tracked search agrees with the
untracked one and solves fewer eigenvalue problems, and the whirl read at the threshold is that
of an independent eigenvalue solve there."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import uqspline
from uqspline.physics.model import RPM, OperatingPoints, ThresholdShortcuts, analyze_batch, build_model, make_evaluator
from uqspline.physics.stability import _tracked_bracket, _secant_bracket
from uqspline.physics.threshold_search import nearest_eigenvalue
from uqspline.rig import load_rig

RIGS = Path(__file__).parents[1] / "data" / "rigs"
UNTRACKED = ThresholdShortcuts(tracked_refinement=False)


def test_rayleigh_quotient_iteration_finds_the_eigenvalue_nearest_the_shift():
    rng = np.random.default_rng(1)
    m = 12
    lam = rng.normal(size=(3, m)) * 50 + 1j * rng.normal(size=(3, m)) * 400
    V = rng.normal(size=(3, m, m)) + 1j * rng.normal(size=(3, m, m))
    D = V @ (lam[:, :, None] * np.linalg.inv(V))  # non-normal, known spectrum
    target = lam[:, 4]
    gaps = np.sort(np.abs(lam - target[:, None]), axis=1)[:, 1]
    shift = target + 0.2 * gaps * np.exp(1j * np.array([0.3, 2.0, -1.1]))
    got, vec, converged = nearest_eigenvalue(D, shift)
    assert converged.all()
    assert np.allclose(got, target, rtol=1e-10, atol=0)
    residual = np.linalg.norm(D @ vec[:, :, None] - got[:, None, None] * vec[:, :, None], axis=(1, 2))
    assert np.all(residual <= 1e-9 * np.linalg.norm(D, axis=(1, 2)))


class _WrongTracker:
    """Tracks a decoy whose crossing lies 20 rad/s above the true one, and says so at the check."""

    def __init__(self, true_root):
        self.true_root = true_root
        self.verified = None

    def start(self, rows, b):
        return np.ones(rows.size, dtype=bool)

    def growth(self, speeds, rows, evals):
        return speeds - (self.true_root[rows] + 20.0)[:, None]

    def verify(self, rows, b, evals):
        evals[rows] += 1
        self.verified = b.copy()
        return np.abs(b - self.true_root[rows]) < 1.0  # the full solve disagrees with the decoy


def test_a_bracket_the_tracked_eigenvalue_does_not_stand_is_refined_again_in_full():
    root = np.array([105.0, 130.0])
    growth = lambda sp, rows: sp - root[rows][:, None]  # noqa: E731  the true (full) growth
    a, b = np.array([100.0, 100.0]), np.array([200.0, 200.0])
    ga, gb = a - root, b - root
    rows = np.arange(2)
    evals = np.zeros(2, dtype=int)
    tracker = _WrongTracker(root)
    out = _tracked_bracket(growth, tracker, rows, a, b, ga, gb, 0.01, evals)
    assert np.all(np.abs(tracker.verified - (root + 20.0)) < 0.02)  # it followed the decoy first
    ref = _secant_bracket(growth, rows, a, b, ga, gb, 0.01, np.zeros(2, dtype=int))
    assert np.allclose(out, ref) and np.all(np.abs(out - root) <= 0.01)


def random_samples(rig, n: int, seed: int) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    cols = {"sfd_damping_N_s_per_m": rng.uniform(0.0, 15.0, n)}
    if rig.data.get("couplings"):
        cols.update(mu=rng.uniform(0.02, 0.7, n), torque_Nm=rng.uniform(0.3, 3.0, n), clearance_m=rng.uniform(2e-5, 1.2e-4, n))
    return pd.DataFrame(cols)


SEAL = """
[cross_couplings.seal]
shaft = "turbine"
at_m = 0.20
q_N_per_m = 2.0e3
"""


@pytest.mark.parametrize("name, extra", [("dai2023", ""), ("dai2023", SEAL), ("jeffcott_internal_damping", "")])
def test_tracked_search_agrees_with_the_untracked_one_and_solves_fewer_problems(tmp_path, name, extra):
    path = tmp_path / "rig.toml"
    path.write_text((RIGS / f"{name}.toml").read_text() + extra)
    rig = load_rig(path)
    samples = random_samples(rig, 40, seed=8)
    tracked = uqspline.forward(rig, samples)
    plain = uqspline.forward(rig, samples, shortcuts=UNTRACKED)
    assert list(tracked["status"]) == list(plain["status"])
    found = (tracked["status"] == "ok").to_numpy()
    assert found.sum() >= 5
    tol = build_model(rig).threshold_tolerance_rad_s / RPM
    assert np.all(np.abs(tracked["threshold_speed_rpm"] - plain["threshold_speed_rpm"])[found] <= tol)
    assert np.allclose(tracked["whirl_ratio"][found], plain["whirl_ratio"][found], rtol=1e-4)  # thresholds within 0.1 r/min
    assert (tracked["evaluations"] <= plain["evaluations"] + 1).all()  # + the full solve at the end of a short bracket
    assert tracked["evaluations"][found].sum() < plain["evaluations"][found].sum()


def test_whirl_at_the_threshold_is_that_of_a_separate_solve_there():
    model = build_model(load_rig(RIGS / "dai2023.toml"))
    ops = OperatingPoints.of([dataclasses.replace(model.operating_point(), mu=mu) for mu in (0.1, 0.2, 0.3)])
    ev = make_evaluator(model, ops)
    results = analyze_batch(ev)
    for i, r in enumerate(results):
        assert r.threshold_speed_rad_s is not None
        lam = ev.eigenvalues(np.array([[r.threshold_speed_rad_s]]), np.array([i]))[0, 0]
        k = np.nanargmax(np.where(np.isfinite(lam), lam.real, -np.inf))
        assert lam[k].real > 0
        assert r.whirl_frequency_rad_s == pytest.approx(lam[k].imag, rel=1e-9)


def test_real_coordinates_and_whirl_referenced_friction_are_not_tracked(tmp_path):
    base = (RIGS / "dai2023.toml").read_text()
    for name, old, new in (("real", "[model]", '[model]\nformulation = "real"'),
                           ("whirl", 'omega_reference = "first_critical"', 'omega_reference = "whirl"')):
        path = tmp_path / f"{name}.toml"
        assert old in base
        path.write_text(base.replace(old, new, 1))
        assert not make_evaluator(build_model(load_rig(path))).trackable
    assert make_evaluator(build_model(load_rig(RIGS / "dai2023.toml"))).trackable
