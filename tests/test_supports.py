"""Supports with eight coefficients, constant or tabulated over speed, and the real-coordinate
formulation they need: checked against closed forms and against the complex formulation."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import uqspline
from uqspline import load_rig
from uqspline.physics.model import _prepare_all, analyze, build_model, make_evaluator, prepare_systems, reduction_error
from uqspline.physics.supports import SupportCoefficients, SupportRangeError
from uqspline.rig import RigError

RIGS = Path(__file__).parents[1] / "data" / "rigs"
RPM = 2 * math.pi / 60


def _rigid_rotor(bearing: dict, **operating) -> uqspline.rig.Rig:
    """A short thick steel rotor (0.2 m x 0.1 m, 12.3 kg) on two equal supports at its ends: its
    shaft is ~10^4 times stiffer than the supports, so its translational modes are those of a rigid
    body, m s² + 2(C s + K) = 0 in x, y (tilt decouples by symmetry)."""
    base = {
        "rig": {"name": "rigid_rotor", "source": "closed form: rigid body on two supports"},
        "model": {"slip_criterion": "none"},
        "operating": {"friction_coefficient": 0.0, "torque_Nm": 0.0, "speed_range_rpm": [0.0, 3000.0],
                      "scan_step_rpm": 100.0, **operating},
        "materials": {"steel": {"youngs_modulus_Pa": 2.1e11, "poisson_ratio": 0.3, "density_kg_per_m3": 7850.0}},
        "shafts": {"s": {"material": "steel", "start_m": 0.0,
                         "sections": [{"length_m": 0.2, "outer_diameter_m": 0.1, "elements": 2}]}},
        "bearings": {"a": {"shaft": "s", "at_m": 0.0, **bearing}, "b": {"shaft": "s", "at_m": 0.2, **bearing}},
    }
    return uqspline.rig.Rig(base)


def _with_model(rig, **fields):
    """The rig with ``[model]`` fields set (the table may be absent from the file)."""
    return uqspline.rig.Rig({**rig.data, "model": {**rig.data.get("model", {}), **fields}})


def _translational_roots(m, K, C):
    """Roots of det(m s² I + 2 s C + 2 K) = 0 (the 2x2 quadratic eigenproblem, companion form)."""
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-2 * K / m, -2 * C / m]])
    return np.linalg.eigvals(A)


@pytest.mark.parametrize("coeffs", [
    dict(kxx_N_per_m=1e5, kyy_N_per_m=2e5),
    dict(kxx_N_per_m=1e5, kyy_N_per_m=1.5e5, kxy_N_per_m=3e4, kyx_N_per_m=-1e4, cxx_N_s_per_m=40.0, cyy_N_s_per_m=90.0,
         cxy_N_s_per_m=10.0, cyx_N_s_per_m=-25.0),
    dict(kxx_N_per_m=1e5, kyy_N_per_m=1e5, kxy_N_per_m=2e4, kyx_N_per_m=-2e4),
])
def test_rigid_rotor_translation_on_general_supports_is_the_closed_form(coeffs):
    """The two lowest modes of a rigid rotor on two supports with any K, C are the roots of
    det(m s² + 2 s C + 2 K) = 0 — whirl frequency and growth rate, to 2e-5 relative."""
    rig = _rigid_rotor(coeffs)
    m = 7850.0 * math.pi / 4 * 0.1**2 * 0.2
    K = np.array([[coeffs["kxx_N_per_m"], coeffs.get("kxy_N_per_m", 0.0)], [coeffs.get("kyx_N_per_m", 0.0), coeffs["kyy_N_per_m"]]])
    C = np.array([[coeffs.get("cxx_N_s_per_m", 0.0), coeffs.get("cxy_N_s_per_m", 0.0)],
                  [coeffs.get("cyx_N_s_per_m", 0.0), coeffs.get("cyy_N_s_per_m", 0.0)]])
    expected = _translational_roots(m, K, C)
    expected = expected[expected.imag > 0]
    model = build_model(rig)
    lam = make_evaluator(model, reduced=False).eigenvalues(np.array([1000 * RPM]))[0, 0]
    lam = lam[np.isfinite(lam)]
    for e in expected:
        got = lam[np.argmin(np.abs(np.abs(lam.imag) - e.imag) + np.abs(lam.real - e.real))]
        assert abs(got.imag) == pytest.approx(e.imag, rel=2e-5)
        assert got.real == pytest.approx(e.real, rel=2e-5, abs=2e-5 * abs(e))


def test_isotropic_cross_coupling_stays_complex_and_anisotropy_goes_real():
    iso = build_model(_rigid_rotor(dict(kxx_N_per_m=1e5, kyy_N_per_m=1e5, kxy_N_per_m=2e4, kyx_N_per_m=-2e4,
                                        cxy_N_s_per_m=5.0, cyx_N_s_per_m=-5.0)))
    aniso = build_model(_rigid_rotor(dict(kxx_N_per_m=1e5, kyy_N_per_m=2e5)))
    assert not iso.real_coordinates and aniso.real_coordinates


def test_kxy_drives_forward_whirl_and_minus_kxy_backward():
    """Undamped supports with kxy = −kyx = q > 0 destabilise forward whirl (API sign convention),
    q < 0 backward whirl, in every mode; the direction comes from the orbit in real coordinates."""
    for q, direction in ((3e4, 1), (-3e4, -1)):
        rig = _rigid_rotor(dict(kxx_N_per_m=1e5, kyy_N_per_m=1.2e5, kxy_N_per_m=q, kyx_N_per_m=-q))
        lam = make_evaluator(build_model(rig), reduced=False).eigenvalues(np.array([1000 * RPM]))[0, 0]
        lam = lam[np.isfinite(lam)]
        growing = lam[lam.real > 1e-6]
        assert growing.size >= 2 and np.all(np.sign(growing.imag) == direction)


@pytest.mark.parametrize("rig_file", ["dai2023.toml", pytest.param("turboshaft_two_splines.toml", marks=pytest.mark.slow),
                                      "jeffcott_internal_damping.toml"])
def test_isotropic_rigs_agree_in_both_formulations(rig_file):
    """``formulation = "real"`` on an isotropic rig: the same eigenvalues (1e-8 relative) at two
    speeds, full and reduced, and the same thresholds and margins (rig tolerance)."""
    rig = load_rig(RIGS / rig_file)
    real = _with_model(rig, formulation="real")
    lo, hi = rig.data["operating"]["speed_range_rpm"]
    speeds = np.array([0.3, 0.9]) * hi * RPM
    for reduced in (True, False):
        a, b = (make_evaluator(build_model(r), reduced=reduced) for r in (rig, real))
        assert b.model.real_coordinates and not a.model.real_coordinates
        la, lb = a.eigenvalues(speeds)[0], b.eigenvalues(speeds)[0]
        for x, y in zip(la, lb):
            x, y = x[np.isfinite(x)], y[np.isfinite(y)]
            assert x.size == y.size
            err = np.array([np.min(np.abs(y - v)) / max(abs(v), 1.0) for v in x])
            assert err.max() < 1e-8
        ra, rb = analyze(a), analyze(b)
        tol = max(rig.data["operating"].get("threshold_tolerance_rpm", 0.1), 0.01) * RPM * 2
        assert (ra.threshold_speed_rad_s is None) == (rb.threshold_speed_rad_s is None)
        if ra.threshold_speed_rad_s is not None:
            assert rb.threshold_speed_rad_s == pytest.approx(ra.threshold_speed_rad_s, abs=tol)
        assert rb.first_critical_speed_rad_s == pytest.approx(ra.first_critical_speed_rad_s, rel=1e-6)
        assert rb.stability_margin_log_dec == pytest.approx(ra.stability_margin_log_dec, rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("ratio", [2.0, 0.5])
def test_loss_factor_in_real_coordinates_is_the_complex_result(ratio):
    """The hysteretic shaft (loss factor, sgn(ω − Ω) split by whirl direction in real
    coordinates) gives the complex formulation's eigenvalues: onset and growth of the Jeffcott
    rotor with ηk/ω_n = ratio · c_e (unstable from ω_n on for ratio 2, stable for 0.5)."""
    from test_example_rigs import jeffcott_constants

    base = load_rig(RIGS / "jeffcott_internal_damping.toml")
    k, m, ce = jeffcott_constants(base)
    eta = ratio * ce * math.sqrt(k / m) / k
    rig = base.with_overrides({"materials.massless_steel.internal_damping_s": 0.0,
                               "materials.massless_steel.loss_factor": eta})
    a, b = (make_evaluator(build_model(r), reduced=False) for r in (rig, _with_model(rig, formulation="real")))
    assert b.model.real_coordinates
    speeds = np.array([1000.0, 3000.0, 5000.0]) * RPM
    for x, y in zip(a.eigenvalues(speeds)[0], b.eigenvalues(speeds)[0]):
        x, y = x[np.isfinite(x)], y[np.isfinite(y)]
        err = np.array([np.min(np.abs(y - v)) / abs(v) for v in x])
        assert err.max() < 1e-8
    ra, rb = analyze(a), analyze(b)
    assert ra.status == rb.status == ("ok" if ratio > 1 else "stable_in_range")
    if ra.threshold_speed_rad_s is not None:
        assert rb.threshold_speed_rad_s == pytest.approx(ra.threshold_speed_rad_s, abs=0.01 * RPM)
    assert rb.growth_at_operating_1_per_s == pytest.approx(ra.growth_at_operating_1_per_s, rel=1e-6, abs=1e-9)


def test_backward_branches_fall_and_forward_rise_with_speed_on_anisotropic_bearings():
    """Friswell et al. 2010 Ex. 5.9.2 (kxx = 1, kyy = 0.8 MN/m): each pair splits into a backward
    whirl whose frequency falls with speed and a forward one that rises (gyroscopic disks)."""
    model = build_model(load_rig(RIGS / "verification" / "friswell_5_9_2_anisotropic.toml"))
    ev = make_evaluator(model, reduced=False)
    lam = ev.eigenvalues(np.array([2000 * RPM, 4000 * RPM]))[0]
    for sign in (1, -1):
        f = [np.sort(np.abs(r[np.isfinite(r) & (sign * r.imag > 0)].imag))[:3] for r in lam]
        assert np.all(np.sign(f[1] - f[0]) == sign)


# --- speed tables -----------------------------------------------------------------------------

def test_speed_table_interpolates_and_refuses_outside():
    s = SupportCoefficients(0, "b", (np.array([1e6, 3e6]), 0.0, 0.0, 1e6, 0.0, 0.0, 0.0, 0.0), np.array([0.0, 100.0]))
    assert s.at(25.0)[0, 0] == pytest.approx(1.5e6)
    with pytest.raises(SupportRangeError, match="outside its table"):
        s.at(101.0)


def test_tabulated_support_equals_the_constant_one_at_each_speed():
    """A support tabulated over speed gives, at each speed, the eigenvalues of the constant
    support with the interpolated coefficients."""
    table = dict(speed_rpm=[0.0, 1500.0, 3000.0], kxx_N_per_m=[1e5, 2e5, 4e5], kyy_N_per_m=[1.5e5, 1.5e5, 2e5],
                 cxx_N_s_per_m=[10.0, 50.0, 20.0], cyy_N_s_per_m=30.0, kxy_N_per_m=[0.0, 1e4, 3e4])
    ev = make_evaluator(build_model(_rigid_rotor(table)), reduced=False)
    for rpm, frac in ((750.0, 0.5), (2250.0, 0.5)):
        lo = 0 if rpm < 1500 else 1

        def lerp(v):
            return v[lo] + frac * (v[lo + 1] - v[lo]) if isinstance(v, list) else v
        const = {k: lerp(v) for k, v in table.items() if k != "speed_rpm"}
        ref = make_evaluator(build_model(_rigid_rotor(const)), reduced=False)
        a, b = (e.eigenvalues(np.array([rpm * RPM]))[0, 0] for e in (ev, ref))
        a, b = np.sort_complex(a[np.isfinite(a)]), np.sort_complex(b[np.isfinite(b)])
        assert np.allclose(a, b, rtol=1e-9, atol=1e-9 * np.abs(b).max())


@pytest.mark.parametrize("bearing, match", [
    (dict(speed_rpm=[500.0, 3000.0], kxx_N_per_m=[1e5, 2e5], kyy_N_per_m=1e5), "does not cover"),
    (dict(kxx_N_per_m=[1e5, 2e5], kyy_N_per_m=1e5), "speed_rpm"),
    (dict(speed_rpm=[0.0, 3000.0], kxx_N_per_m=[1e5, 2e5, 3e5], kyy_N_per_m=1e5), "3 values for the 2 speeds"),
    (dict(speed_rpm=[0.0, 3000.0, 2000.0], kxx_N_per_m=1e5, kyy_N_per_m=1e5), "ascend"),
    (dict(stiffness_N_per_m=1e5, kxx_N_per_m=1e5, kyy_N_per_m=1e5), "not both"),
    (dict(kxx_N_per_m=1e5), "kyy_N_per_m is missing"),
    (dict(kxx_N_per_m=-1e5, kyy_N_per_m=1e5), "must be > 0"),
    (dict(kxx_N_per_m=1e5, kyy_N_per_m=1e5, cxx_N_s_per_m=-3.0), "must be >= 0"),
    (dict(kxx_N_per_m=1e5, kyy_N_per_m=1e5, kxy_N_per_m=5e13), "plausible"),
    (dict(damping_N_s_per_m=5.0), "stiffness_N_per_m is missing"),
])
def test_bad_supports_are_refused_naming_the_field(bearing, match):
    with pytest.raises(RigError, match=match) as err:
        _rigid_rotor(bearing)
    assert "bearings.a" in str(err.value)


def test_sampled_support_coefficient_is_checked_like_the_file():
    rig = _rigid_rotor(dict(kxx_N_per_m=1e5, kyy_N_per_m=2e5))
    out = uqspline.forward(rig, pd.DataFrame({"bearings.a.kxx_N_per_m": [1.2e5, -1.0]}))
    assert out["status"].tolist()[0] != "failed"
    assert out["status"].tolist()[1] == "failed" and "kxx_N_per_m" in out["message"][1]


# --- the reduced model forward solves ---------------------------------------------------------

def test_reduced_basis_is_enriched_until_it_converges():
    """The two-spline turboshaft needs more than its file's reduced_modes for 1e-4: the basis
    grows until the largest eigenvalue error is within the tolerance, and forward reports its
    size (at the default 1e-5 it solves the full model)."""
    rig = _with_model(load_rig(RIGS / "turboshaft_two_splines.toml"), reduction_tolerance=1e-4)
    model = build_model(rig)
    check = next(iter(prepare_systems(model).values())).check
    assert check.n_modes > model.reduced_modes
    assert check.max_relative_error <= model.reduction_tolerance
    # the converged basis is also that close to the full model
    assert reduction_error(model, _prepare_all(model, True, check.n_modes)) <= model.reduction_tolerance
    out = uqspline.forward(rig, pd.DataFrame({"mu": [0.1]}))
    assert out["model_dof"][0] == check.model_dof < check.full_dof
    assert 0 < out["reduction_error"][0] <= model.reduction_tolerance


@pytest.mark.parametrize("rig_file, tolerance", [("dai2023.toml", 1e-5), ("turboshaft_two_splines.toml", 1e-4)])
def test_reduced_basis_is_the_smallest_that_converges(rig_file, tolerance):
    """The basis is not merely converged but the smallest candidate that is: one mode fewer
    misses the tolerance against the full model, the chosen size meets it."""
    rig = _with_model(load_rig(RIGS / rig_file), reduction_tolerance=tolerance)
    model = build_model(rig)
    check = next(iter(prepare_systems(model).values())).check
    assert check.n_modes > model.reduced_modes  # both rigs need more than their file's start
    assert reduction_error(model, _prepare_all(model, True, check.n_modes)) <= tolerance
    assert reduction_error(model, _prepare_all(model, True, check.n_modes - 1)) > tolerance


def test_forward_falls_back_to_the_full_model_and_says_so():
    rig = load_rig(RIGS / "dai2023.toml").with_overrides({"model.reduction_tolerance": 1e-15})
    model = build_model(rig)
    check = next(iter(prepare_systems(model).values())).check
    assert check.fell_back and check.model_dof == check.full_dof == model.rotor.n_dof
    out = uqspline.forward(rig, pd.DataFrame({"mu": [0.1]}))
    assert out["model_dof"][0] == model.rotor.n_dof and out["reduction_error"][0] == 0.0
    full = uqspline.forward(rig, pd.DataFrame({"mu": [0.1]}), reduced=False)
    assert out["threshold_speed_rpm"][0] == full["threshold_speed_rpm"][0]


def test_first_critical_speed_on_anisotropic_supports_is_the_lowest_unbalance_resonance():
    """Friswell Ex. 5.9.2 (kxx = 1, kyy = 0.8 MN/m) with light bearing damping and an unbalance
    on disk 1: the response peaks at the lower mode of the first pair, whose nearly straight orbit
    is (just) backward — the first critical speed is that peak, not the forward mode above it."""
    from uqspline.physics import analyses

    base = load_rig(RIGS / "verification" / "friswell_5_9_2_anisotropic.toml")
    damped = {f"bearings.{b}.cxx_N_s_per_m": 20.0 for b in base.data["bearings"]}
    damped.update({f"bearings.{b}.cyy_N_s_per_m": 20.0 for b in base.data["bearings"]})
    rig = base.with_overrides(damped)
    data = {**rig.data, "unbalance": {"u": {"shaft": "shaft", "at_m": 0.5, "amount_kg_m": 1e-4}}}
    model = build_model(uqspline.rig.Rig(data))
    ev = make_evaluator(model, reduced=False)
    speeds = np.linspace(700.0, 900.0, 2001) * RPM
    bode = analyses.bode_table(ev, speeds, nodes=[analyses.midspan_node(model)])
    a = bode["amplitude_m"].to_numpy()
    peaks = speeds[1:-1][(a[1:-1] > a[:-2]) & (a[1:-1] > a[2:])]
    assert len(peaks) == 2
    assert ev.first_critical_speed_rad_s == pytest.approx(peaks[0], rel=2e-3)
