"""The example rigs of ``data/rigs/`` against their closed forms, and rotors where a mode other
than the first forward one decides stability.

Each example rig states its closed form in its header; these tests are the check it promises.
Predictions, not consistency checks: every expected value below comes from a formula written
here, independently of the finite-element model.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import uqspline
from uqspline.physics.model import RPM, analyze, build_model, make_evaluator
from uqspline.physics.rotor import cowper_shear_coefficient
from uqspline.physics.sfd import gas_volume_fraction, short_bearing_damping
from uqspline.physics.stability import undamped_gyroscopic_frequencies
from uqspline.rig import RigError, load_rig

RIGS = Path(__file__).parents[1] / "data" / "rigs"


def section(d_m: float) -> tuple[float, float]:
    return math.pi / 4 * d_m**2, math.pi / 64 * d_m**4


def pinned_flexibility(length_m, d_m, E, nu, bearing_N_per_m, x_load, x_resp):
    """Deflection at x_resp per unit load at x_load of a Timoshenko beam on two end springs:
    Euler–Bernoulli bending, shear (κGA) and the rigid-body motion on the supports."""
    area, inertia = section(d_m)
    kappa = cowper_shear_coefficient(d_m, 0.0, nu)
    G = E / (2 * (1 + nu))
    L, a = length_m, x_load
    b = L - a
    x = x_resp
    if x <= a:
        bend = b * x * (L**2 - b**2 - x**2) / (6 * E * inertia * L)
        shear = (b / L) * x / (kappa * G * area)
    else:
        xr = L - x
        bend = a * xr * (L**2 - a**2 - xr**2) / (6 * E * inertia * L)
        shear = (a / L) * xr / (kappa * G * area)
    r1, r2 = b / L, a / L
    support = (1 - x / L) * r1 / bearing_N_per_m + (x / L) * r2 / bearing_N_per_m
    return bend + shear + support


# --- Jeffcott rotor with shaft internal damping ---------------------------------------------

JEFFCOTT = RIGS / "jeffcott_internal_damping.toml"


def jeffcott_constants(rig):
    d = rig.data
    mat = d["materials"]["massless_steel"]
    sec = d["shafts"]["shaft"]["sections"][0]
    k = 1 / pinned_flexibility(sec["length_m"], sec["outer_diameter_m"], mat["youngs_modulus_Pa"], mat["poisson_ratio"],
                               d["bearings"]["left"]["stiffness_N_per_m"], sec["length_m"] / 2, sec["length_m"] / 2)
    # Rayleigh: the modal mass carries 17/35 of the (light) shaft's mass
    shaft_kg = mat["density_kg_per_m3"] * section(sec["outer_diameter_m"])[0] * sec["length_m"]
    m = d["disks"]["disk"]["mass_kg"] + 17 / 35 * shaft_kg
    return k, m, d["sfd"]["damping_N_s_per_m"]


def test_jeffcott_viscous_internal_damping_onset_is_wn_times_one_plus_ce_over_ci():
    """Rotating damping c_i = η_v k and stationary c_e: onset Ω = ω_n (1 + c_e/c_i), with k the
    mid-span stiffness of the Timoshenko beam on its supports (closed form), to 0.01 r/min."""
    rig = load_rig(JEFFCOTT)
    k, m, ce = jeffcott_constants(rig)
    ci = rig.data["materials"]["massless_steel"]["internal_damping_s"] * k
    wn = math.sqrt(k / m)
    out = uqspline.forward(rig, pd.DataFrame({"torque_Nm": [0.0]}))
    assert out["status"][0] == "ok"
    assert out["first_critical_speed_rpm"][0] == pytest.approx(wn / RPM, abs=0.01)
    assert out["threshold_speed_rpm"][0] == pytest.approx(wn * (1 + ce / ci) / RPM, abs=0.01)


def test_jeffcott_margin_at_operating_speed_is_the_closed_form_log_decrement():
    """At 4000 r/min (above the onset) the forward root of m λ² + (c_e + c_i) λ + k − iΩc_i = 0
    grows: the stability margin is its log decrement, −2π Re λ/Im λ, to 1e-4 relative."""
    rig = load_rig(JEFFCOTT)
    k, m, ce = jeffcott_constants(rig)
    ci = rig.data["materials"]["massless_steel"]["internal_damping_s"] * k
    omega = rig.data["operating"]["max_operating_speed_rpm"] * RPM
    roots = np.roots([m, ce + ci, k - 1j * omega * ci])
    fwd = roots[roots.imag > 0][0]
    out = uqspline.forward(rig, pd.DataFrame({"torque_Nm": [0.0]}), reduced=False)
    assert out["growth_rate_at_operating_1_per_s"][0] == pytest.approx(fwd.real, rel=1e-4)
    assert out["stability_margin"][0] == pytest.approx(-2 * math.pi * fwd.real / fwd.imag, rel=1e-4)


@pytest.mark.parametrize("ratio", [2.0, 0.5])
def test_jeffcott_hysteretic_damping_unstable_above_wn_iff_eta_k_over_wn_exceeds_ce(ratio):
    """A loss factor η instead: supercritical forward whirl feels k(1 − iη), so the rotor is
    unstable from ω_n on when η k/ω_n > c_e (growth = (ηk/ω_n − c_e)/2m to first order; exact:
    the root of m λ² + c_e λ + k(1 − iη) = 0) and stable in the whole range otherwise."""
    base = load_rig(JEFFCOTT)
    k, m, ce = jeffcott_constants(base)
    wn = math.sqrt(k / m)
    eta = ratio * ce * wn / k
    rig = base.with_overrides({"materials.massless_steel.internal_damping_s": 0.0,
                               "materials.massless_steel.loss_factor": eta})
    out = uqspline.forward(rig, pd.DataFrame({"torque_Nm": [0.0]}), reduced=False)
    omega = rig.data["operating"]["max_operating_speed_rpm"] * RPM
    roots = np.roots([m, ce, k * (1 - 1j * eta)])
    fwd = roots[roots.imag > 0][0]
    if ratio > 1:
        assert out["status"][0] == "ok"
        # the onset: Ω reaches the whirl frequency of the supercritical branch's forward root
        assert out["threshold_speed_rpm"][0] == pytest.approx(fwd.imag / RPM, abs=0.01)
        assert out["growth_rate_at_operating_1_per_s"][0] == pytest.approx(fwd.real, rel=1e-4)
    else:
        assert out["status"][0] == "stable_in_range"
        assert out["stability_margin"][0] > 0
        assert fwd.real < 0 and omega > wn


def test_rig_without_couplings_refuses_the_clearance_short_name():
    """A rig may have no spline coupling; the short name that sets every coupling's clearance
    then has nothing to set and says so."""
    with pytest.raises(RigError, match="has none"):
        uqspline.forward(load_rig(JEFFCOTT), pd.DataFrame({"clearance_m": [1e-5]}))


# --- a second mode destabilised by rotating damping -----------------------------------------

def two_disk_toml(damper_N_s_per_m: float) -> str:
    """Two 8 kg point masses at the quarter points of a 1 m × 30 mm nearly massless shaft (7 g)
    on rigid supports, viscous internal damping 1e-4 s, a stationary damper at mid-span — the
    node of the antisymmetric second mode, so the damper does not reach it."""
    return f"""
[rig]
name = "two_disk"
[operating]
friction_coefficient = 0.0
torque_Nm = 0.0
speed_range_rpm = [300.0, 20000.0]
max_operating_speed_rpm = 15000.0
scan_step_rpm = 200.0
threshold_tolerance_rpm = 0.001
[materials.s]
youngs_modulus_Pa = 2.1e11
poisson_ratio = 0.3
density_kg_per_m3 = 10.0
internal_damping_s = 1.0e-4
[shafts.shaft]
material = "s"
start_m = 0.0
sections = [ {{ length_m = 1.0, outer_diameter_m = 0.03, elements = 8 }} ]
[disks.a]
shaft = "shaft"
at_m = 0.25
mass_kg = 8.0
diametral_inertia_kg_m2 = 0.0
polar_inertia_kg_m2 = 0.0
[disks.b]
shaft = "shaft"
at_m = 0.75
mass_kg = 8.0
diametral_inertia_kg_m2 = 0.0
polar_inertia_kg_m2 = 0.0
[bearings.left]
shaft = "shaft"
at_m = 0.0
stiffness_N_per_m = 1e12
[bearings.right]
shaft = "shaft"
at_m = 1.0
stiffness_N_per_m = 1e12
[sfd]
shaft = "shaft"
at_m = 0.5
damping_N_s_per_m = {damper_N_s_per_m!r}
"""


def two_disk_frequencies():
    """ω₁, ω₂ of the two point masses from the closed-form 2×2 flexibility matrix."""
    xs = (0.25, 0.75)
    F = np.array([[pinned_flexibility(1.0, 0.03, 2.1e11, 0.3, 1e12, a, x) for a in xs] for x in xs])
    w2 = np.sort(np.linalg.eigvals(np.linalg.inv(F) / 8.0).real)
    return np.sqrt(w2)


def test_second_mode_onset_and_margin_when_the_first_forward_mode_is_damped(tmp_path):
    """The mid-span damper (500 N·s/m) keeps the first mode stable in the range; the second
    (antisymmetric) mode has no stationary damping, so it goes unstable at its own frequency,
    ω₂(1 + 0/c_i). At 15000 r/min the first forward mode's log decrement is large and positive,
    yet the rotor grows: the stability margin watches every mode and is negative. The onset is
    checked against the model's own ω₂ (0.01 r/min: the mechanism), ω₂ against the two-mass
    closed form (5e-4: the light shaft's 7 g are left out of it)."""
    path = tmp_path / "two_disk.toml"
    path.write_text(two_disk_toml(500.0))
    rig = load_rig(path)
    w1, w2 = two_disk_frequencies()
    evaluator = make_evaluator(build_model(rig), reduced=False)
    at_rest = np.sort(np.abs(undamped_gyroscopic_frequencies(evaluator.elastic.full, np.array([0.0]))[0]))
    model_w2 = at_rest[2]  # the forward/backward pairs: ω₁, ω₁, ω₂, ω₂
    assert model_w2 == pytest.approx(w2, rel=5e-4) and at_rest[0] == pytest.approx(w1, rel=5e-4)
    assert w1 / RPM < 15000.0 < 20000.0 and w2 / RPM < 15000.0
    out = uqspline.forward(rig, pd.DataFrame({"torque_Nm": [0.0]}), reduced=False)
    assert out["threshold_speed_rpm"][0] == pytest.approx(model_w2 / RPM, abs=0.01)
    assert out["growth_rate_at_operating_1_per_s"][0] > 0
    assert out["first_forward_log_decrement"][0] > 0.1
    assert out["stability_margin"][0] < 0
    red = uqspline.forward(rig, pd.DataFrame({"torque_Nm": [0.0]}))
    assert red["stability_margin"][0] < 0


def test_negative_cross_coupling_destabilises_backward_whirl_and_the_margin_sees_it(tmp_path):
    """kxy = −kyx = q < 0 at the turbine disk of the reference rig drives backward whirl: the
    rotor is unstable from the bottom of the range, the growing mode whirls backward
    (whirl ratio < 0), and the stability margin is negative although the first forward mode is
    damped."""
    text = (RIGS / "dai2023.toml").read_text() + """
[cross_couplings.seal]
shaft = "turbine"
at_m = 0.20
q_N_per_m = -2.0e4
"""
    path = tmp_path / "backward.toml"
    path.write_text(text)
    out = uqspline.forward(load_rig(path), pd.DataFrame({"mu": [0.0]}))
    lo = load_rig(path).data["operating"]["speed_range_rpm"][0]
    assert out["status"][0] == "ok"
    assert out["threshold_speed_rpm"][0] == pytest.approx(lo, abs=1e-6)
    assert out["whirl_ratio"][0] < 0
    assert out["first_forward_log_decrement"][0] > 0
    assert out["stability_margin"][0] < 0


# --- overhung rotor: gyroscopic splitting ----------------------------------------------------

def test_overhung_rotor_whirl_split_and_critical_speed_match_the_quartic():
    """The rig's header quartic in ω (two forward, two backward roots) at five speeds, and the
    first critical speed from the quadratic in Ω², both to 1e-4 relative (the clamp's 1e12 and
    the light shaft's inertia are left out of the closed form)."""
    rig = load_rig(RIGS / "overhung_rotor.toml")
    d = rig.data
    sec, disk = d["shafts"]["shaft"]["sections"][0], d["disks"]["overhung"]
    E, nu = d["materials"]["massless_steel"]["youngs_modulus_Pa"], d["materials"]["massless_steel"]["poisson_ratio"]
    L, dia = sec["length_m"], sec["outer_diameter_m"]
    area, inertia = section(dia)
    # Rayleigh: a cantilever's tip carries 33/140 of the (light) shaft's mass
    shaft_kg = d["materials"]["massless_steel"]["density_kg_per_m3"] * area * L
    m, jd, jp = disk["mass_kg"] + 33 / 140 * shaft_kg, disk["diametral_inertia_kg_m2"], disk["polar_inertia_kg_m2"]
    kappa = cowper_shear_coefficient(dia, 0.0, nu)
    ei, kga = E * inertia, kappa * E / (2 * (1 + nu)) * area
    k = np.linalg.inv(np.array([[L**3 / (3 * ei) + L / kga, L**2 / (2 * ei)], [L**2 / (2 * ei), L / ei]]))
    evaluator = make_evaluator(build_model(rig))
    speeds = np.linspace(0.0, 12000.0, 5) * RPM
    freqs = undamped_gyroscopic_frequencies(evaluator.elastic.full, speeds)
    for s, row in zip(speeds, freqs):
        roots = np.sort(np.roots([m * jd, -m * jp * s, -(m * k[1, 1] + jd * k[0, 0]), k[0, 0] * jp * s,
                                  np.linalg.det(k)]).real)
        np.testing.assert_allclose(np.sort(row[np.abs(row) < 5 * np.abs(roots).max()]), roots, rtol=1e-4)
    x = np.roots([m * (jd - jp), -(m * k[1, 1] + jd * k[0, 0] - jp * k[0, 0]), np.linalg.det(k)]).real
    assert evaluator.first_critical_speed_rad_s == pytest.approx(math.sqrt(x[x > 0].min()), rel=1e-4)


# --- turboshaft with two splines and an SFD -----------------------------------------------------

TURBOSHAFT = RIGS / "turboshaft_two_splines.toml"


def test_turboshaft_sfd_damping_is_the_short_bearing_value_of_its_film():
    """Supplied at 0.2 MPa, above the dynamic pressure of its reference orbit, the damper runs a
    full film: C = (1 − β) π μ R L³/c³ (the 2π-film short-bearing value, Vance 1988), β from
    Eq. 74 at the supply pressure; unsupplied, the film cavitates and C halves (β = β0)."""
    rig = load_rig(TURBOSHAFT)
    s = rig.data["sfd"]
    full = math.pi * s["viscosity_Pa_s"] * s["journal_radius_m"] * s["land_length_m"] ** 3 / s["radial_clearance_m"] ** 3
    p = 101325.0 + rig.data["operating"]["sfd_supply_pressure_gauge_Pa"]
    beta = gas_volume_fraction(p, s["reference_gas_fraction"], 101325.0, 0.0)
    out = uqspline.forward(rig, pd.DataFrame({"sfd_supply_pressure_Pa": [2.0e5, 0.0]}))
    assert list(out["sfd_flooded"]) == [True, False]
    assert out["sfd_damping_N_s_per_m"][0] == pytest.approx((1 - beta) * full, rel=1e-9)
    assert out["sfd_damping_N_s_per_m"][1] == pytest.approx((1 - s["reference_gas_fraction"]) * full / 2, rel=1e-9)
    from uqspline.physics.sfd import SFDGeometry
    assert full / 2 == pytest.approx(short_bearing_damping(SFDGeometry(s["journal_radius_m"], s["land_length_m"],
                                                                       s["radial_clearance_m"]), s["viscosity_Pa_s"]))


def test_turboshaft_reduced_model_margin_and_mixed_coupling_laws():
    """On random operating points: the reduced model's thresholds are those of the full model
    to 0.1 r/min, the stability margin is negative exactly where the growth rate is positive,
    and the oil-flooded viscous spline is never locked (γ = 0) while the dry one locks at high
    torque — so the rotor is never reported 'locked' as a whole."""
    rig = load_rig(TURBOSHAFT)
    rng = np.random.default_rng(7)
    samples = pd.DataFrame({"mu": np.r_[rng.uniform(0.05, 0.6, 5), 0.6], "torque_Nm": np.r_[rng.uniform(5.0, 120.0, 5), 150.0],
                            "sfd_gas_fraction": rng.uniform(0.2, 0.999, 6),
                            "sfd_supply_pressure_Pa": rng.choice([0.0, 2e5], 6)})
    red = uqspline.forward(rig, samples)
    full = uqspline.forward(rig, samples, reduced=False)
    assert (red["status"] == full["status"]).all()
    np.testing.assert_allclose(red["threshold_speed_rpm"], full["threshold_speed_rpm"], atol=0.1)
    for out in (red, full):
        margin, growth = out["stability_margin"], out["growth_rate_at_operating_1_per_s"]
        # equal signs, up to the neutral band Re λ < 1e-9 |λ| that counts as stable
        assert (growth[margin < 0] > 0).all() and (margin[growth > 1e-3] < 0).all()
        assert (out["friction_torque_ratio_quill_output"] == 0).all()
        assert (out["status"] != "locked").all()
    assert (red["friction_torque_ratio_pt_quill"] >= 1).any() and (red["friction_torque_ratio_pt_quill"] < 1).any()


def test_viscous_coupling_damping_is_not_switched_off_by_the_slip_criterion():
    """Under damping_law = "viscous" the coupling damping is the rig's constant whatever μT:
    at a torque far above the slip threshold the coupling is not locked and its rotating damping
    still destabilises the rotor (the same threshold as at low torque)."""
    rig = load_rig(RIGS / "dai2023.toml").with_overrides({
        "model.damping_law": "viscous",
        **{f"couplings.{c}.viscous_lateral_damping_N_s_per_m": 1.0e3 for c in ("turbine_end", "output_end")},
        **{f"couplings.{c}.viscous_angular_damping_N_m_s_per_rad": 20.0 for c in ("turbine_end", "output_end")},
    })
    out = uqspline.forward(rig, pd.DataFrame({"torque_Nm": [0.5, 8.0], "mu": [0.2, 0.8]}))
    assert not out["locked"].any()
    assert (out["status"] == "ok").all()
    assert out["threshold_speed_rpm"][0] == pytest.approx(out["threshold_speed_rpm"][1], abs=1e-9)
    ev = make_evaluator(build_model(rig))
    assert analyze(ev).status == "ok"
