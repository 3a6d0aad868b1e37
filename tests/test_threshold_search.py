"""The threshold search's shortcuts against the exhaustive search (``docs/evaluation.md``, "What
the threshold search skips"): on random samples of several rigs and their edge cases, the
statuses agree and the thresholds differ by at most the rig's threshold tolerance; each theorem's
conditions are detected where they fail; and what a theorem skips is stable when solved."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import uqspline
from uqspline.physics.model import RPM, OperatingPoints, ThresholdShortcuts, build_model, make_evaluator
from uqspline.physics.stability_bounds import first_needed_points
from uqspline.rig import load_rig

RIGS = Path(__file__).parents[1] / "data" / "rigs"
EXHAUSTIVE = ThresholdShortcuts(exhaustive=True)
SEAL = """
[cross_couplings.seal]
shaft = "turbine"
at_m = 0.20
q_N_per_m = {q}
"""


def random_samples(rig, n: int, seed: int) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    d = rig.data
    cols = {}
    if d.get("couplings"):
        cols["mu"] = rng.uniform(0.0, 0.7, n)
        cols["torque_Nm"] = rng.uniform(0.0, 3.0, n)
        cols["clearance_m"] = rng.uniform(2e-5, 1.2e-4, n)
    if "sfd" in d:
        cols["sfd_damping_N_s_per_m"] = rng.uniform(0.0, 15.0, n)
    return pd.DataFrame(cols)


def rig_with(tmp_path, name: str, extra: str = "", replace: dict | None = None):
    text = (RIGS / "dai2023.toml").read_text()
    for old, new in (replace or {}).items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / f"{name}.toml"
    path.write_text(text + extra)
    return load_rig(path)


def assert_same_as_exhaustive(rig, samples, **kw):
    fast = uqspline.forward(rig, samples, **kw)
    slow = uqspline.forward(rig, samples, shortcuts=EXHAUSTIVE, **kw)
    tol = build_model(rig).threshold_tolerance_rad_s / RPM
    assert list(fast["status"]) == list(slow["status"])
    assert (fast["censored"] == slow["censored"]).all()
    found = (~slow["censored"] & (slow["status"] != "failed")).to_numpy()
    diff = np.abs(fast["threshold_speed_rpm"] - slow["threshold_speed_rpm"]).to_numpy()
    assert np.all(diff[found] <= tol), diff[found].max()
    censored = (slow["censored"] & (slow["status"] != "failed")).to_numpy()
    assert np.all(diff[censored] == 0)
    # The whirl at thresholds within the tolerance of each other (read where each search solved it).
    assert np.allclose(fast["whirl_ratio"][found], slow["whirl_ratio"][found], rtol=1e-4)
    # (No bound on the count here: the batched golden-section refinement may take a few more
    # steps than per-sample Brent where a local maximum stays negative; it wins by batching.)
    return fast, slow


# The turboshaft runs its full-order model with hysteretic shaft damping: no theorem applies
# (test_hysteretic_shaft_damping_disables_the_theorems) and every random sample is stable in the
# range, so six samples check what 24 do; the 24-sample case is slow.
@pytest.mark.parametrize("name, n", [
    pytest.param("dai2023", 24, id="dai2023"),
    pytest.param("jeffcott_internal_damping", 24, id="jeffcott_internal_damping"),
    pytest.param("overhung_rotor", 24, id="overhung_rotor"),
    pytest.param("turboshaft_two_splines", 6, id="turboshaft_two_splines"),
    pytest.param("turboshaft_two_splines", 24, id="turboshaft_two_splines-24_samples", marks=pytest.mark.slow),
])
def test_shortcuts_agree_with_the_exhaustive_search_on_every_example_rig(name, n):
    rig = load_rig(RIGS / f"{name}.toml")
    samples = random_samples(rig, n, seed=11)
    if samples.empty:  # nothing but structure to vary: the first bearing's stiffness
        name_b, bearing = next(iter(rig.data["bearings"].items()))
        k = bearing["stiffness_N_per_m"] * np.linspace(0.2, 1.0, 4)
        samples = pd.DataFrame({f"bearings.{name_b}.stiffness_N_per_m": k})
    assert_same_as_exhaustive(rig, samples)


def test_reference_rig_has_locked_unstable_and_censored_samples_all_agreeing():
    rig = load_rig(RIGS / "dai2023.toml")
    samples = random_samples(rig, 60, seed=5)
    fast, slow = assert_same_as_exhaustive(rig, samples)
    assert {"ok", "locked", "stable_in_range"} <= set(slow["status"])
    # The shortcuts did their job: a locked sample costs only its output probe (the operating
    # speed is the top of the range here, so one eigenvalue problem).
    assert (fast.loc[fast["status"] == "locked", "evaluations"] == 1).all()
    assert fast["evaluations"].sum() < 0.5 * slow["evaluations"].sum()


def test_full_order_model_agrees_with_its_exhaustive_search():
    rig = load_rig(RIGS / "dai2023.toml")
    assert_same_as_exhaustive(rig, random_samples(rig, 8, seed=2), reduced=False)


@pytest.mark.parametrize("q", [-2.0e4, 3.0e3])
def test_cross_coupled_stiffness_disables_the_theorems_and_still_agrees(tmp_path, q):
    rig = rig_with(tmp_path, "seal", SEAL.format(q=q))
    samples = random_samples(rig, 16, seed=3)
    samples["cross_couplings.seal.q_N_per_m"] = np.linspace(q, 0.0, 16)
    assert_same_as_exhaustive(rig, samples)
    model = build_model(rig)
    ev = make_evaluator(model, [model.operating_point()])
    first, no_circulation = first_needed_points(ev, ev.scan_grid())
    assert first[0] == 0 and not no_circulation[0]


def test_rigid_locked_couplings_agree(tmp_path):
    rig = rig_with(tmp_path, "rigid", replace={'locked_coupling = "elastic"': 'locked_coupling = "rigid"'})
    assert_same_as_exhaustive(rig, random_samples(rig, 24, seed=7))


def test_whirl_referenced_friction_disables_the_theorems_and_still_agrees(tmp_path):
    rig = rig_with(tmp_path, "whirl", replace={'omega_reference = "first_critical"': 'omega_reference = "whirl"'})
    assert_same_as_exhaustive(rig, random_samples(rig, 12, seed=9))
    model = build_model(rig)
    ev = make_evaluator(model)
    first, no_circulation = first_needed_points(ev, ev.scan_grid())
    assert first[0] == 0 and not no_circulation[0]


def test_hysteretic_shaft_damping_disables_the_theorems():
    model = build_model(load_rig(RIGS / "turboshaft_two_splines.toml"))
    ev = make_evaluator(model)
    first, no_circulation = first_needed_points(ev, ev.scan_grid())
    assert first[0] == 0 and not no_circulation[0]


def test_shaft_internal_damping_is_circulatory_but_supercritical():
    """The Jeffcott rig's viscous internal damping is rotating damping: the no-circulation
    theorem must not apply, the supercritical one skips exactly the points below Ω_c."""
    model = build_model(load_rig(RIGS / "jeffcott_internal_damping.toml"))
    ev = make_evaluator(model)
    grid = ev.scan_grid()
    first, no_circulation = first_needed_points(ev, grid)
    assert not no_circulation[0]
    assert 0 < first[0] < grid.size
    assert grid[first[0] - 1] < ev.first_critical_speed_rad_s * (1 + 1e-6) <= grid[first[0]] * (1 + 1e-6)


def test_what_the_theorems_skip_is_stable_when_solved():
    """The theorems' claims themselves: at every grid point they skip, the exhaustively computed
    growth is not positive (reference rig, random samples including locked ones)."""
    rig = load_rig(RIGS / "dai2023.toml")
    model = build_model(rig)
    samples = random_samples(rig, 40, seed=13)
    base = model.operating_point()
    ops = [type(base)(float(r.mu), float(r.torque_Nm), (float(r.clearance_m),) * len(base.clearances_m),
                      float(r.sfd_damping_N_s_per_m), base.cross_coupling_N_per_m) for r in samples.itertuples()]
    ev = make_evaluator(model, OperatingPoints.of(ops))
    grid = ev.scan_grid()
    first, no_circulation = first_needed_points(ev, grid)
    assert no_circulation.any() and (first > 0).all()
    growth = ev.growth(grid)
    skipped = np.where(no_circulation[:, None], True, np.arange(grid.size)[None, :] < first[:, None])
    assert np.all(growth[skipped] <= 0)


def test_results_do_not_depend_on_the_batch():
    """Every output of a sample, its evaluation count included, is the same alone and in a batch."""
    rig = load_rig(RIGS / "dai2023.toml")
    samples = random_samples(rig, 12, seed=21)
    together = uqspline.forward(rig, samples)
    alone = pd.concat([uqspline.forward(rig, samples.iloc[[i]]) for i in range(len(samples))])
    pd.testing.assert_frame_equal(together.reset_index(drop=True), alone.reset_index(drop=True))
