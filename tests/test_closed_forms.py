"""The rotor model against closed forms derived here, independently of the code.

Each rig is written as a TOML file (the path a user takes), read with ``load_rig`` and built with
``build_model``; the closed forms are derived in the docstrings. Conventions (complex coordinates,
``uqspline.physics.rotor``): w = x + iy, forward whirl has a positive whirl frequency, q = Q e^{st}.

The one-mode ("Jeffcott") rig
-----------------------------
A disk of mass m (node D) hangs on the coupling's lateral spring k = KL from a hub node G that sits
on a bearing of stiffness kb >> k. The rig format needs a shaft for the nodes: the shaft D–G is a
placeholder of negligible stiffness and mass (a "jelly" material, E = 1 kPa, ρ = 1e-6 kg/m³, which
adds ~6e-3 N/m and ~1e-11 kg; the rig turns the plausibility checks off for it). What makes it one-mode:

* the coupling springs and dampers act on the relative lateral and the relative tilt coordinate
  separately, so the disk's translation and its tilt are uncoupled: the lateral motion of D obeys,
  with G fixed (kb/k = 1e5: wn shifts by 5e-6; the bearing damping adds < 1e-2 N·s/m),

      m z'' + (ce + ci) z' + (k − iΩ ci) z = 0,                                        (J)

  ce the SFD at D, ci the coupling's lateral (rotating) damping, whose fixed-frame form gives the
  −iΩ ci stiffness (Eqs. 33–34);
* the disk is a thin disk (Jp = 2 Jd), so no forward tilt mode can reach Ω (a crossing needs
  K − Ω²(M − G) singular, impossible when Jp > Jd): the coupling's angular damping ca, which is
  rotating damping too, only damps the tilt modes and never destabilises them;
* G's lateral bearing is damped and its tilt is damped through ca, so every mode other than (J) is
  strongly damped and high (the stability margin is the disk mode's).
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from uqspline.physics.model import RPM, analyze, build_model, make_evaluator
from uqspline.rig import load_rig
from uqspline.physics.rotor import assemble, cowper_shear_coefficient, lateral_dof, undamped_modes
from uqspline.physics.stability import find_threshold, log_decrement, unbalance_response, undamped_gyroscopic_frequencies

# --- the one-mode rig ------------------------------------------------------------------------

DISK_MASS_KG = 10.0
INTERNAL_SPLINE_MASS_KG = 1e-9  # the rig format needs a positive mass: the disk carries it all
LATERAL_STIFFNESS_N_PER_M = 1.0e6  # k: wn = sqrt(k/m) = 316.2 rad/s = 3020 r/min
ONE_MODE_MASS_KG = DISK_MASS_KG + INTERNAL_SPLINE_MASS_KG
WN_RAD_S = math.sqrt(LATERAL_STIFFNESS_N_PER_M / ONE_MODE_MASS_KG)

# Coupling geometry for the Coulomb law (Eqs. 22, 26, 32).
TEETH = 20
PITCH_RADIUS_M = 0.03
PRESSURE_ANGLE_DEG = 30.0
FACE_WIDTH_M = 0.02
CLEARANCE_M = 5.0e-5


def one_mode_rig_toml(
    *,
    damping_law: str = "viscous",
    internal_damping: float = 0.0,
    angular_damping: float = 100.0,
    sfd_damping: float = 20.0,
    lateral_stiffness: float = LATERAL_STIFFNESS_N_PER_M,
    angular_stiffness: float = 1.0e5,
    disk_diametral_inertia: float = 0.05,
    disk_polar_inertia: float = 0.10,
    hub_tilt_stiffness: float = 1.0e7,
    mu: float = 0.2,
    torque_Nm: float = 1.0,
    omega_reference: str = "first_critical",
    speed_range_rpm: tuple[float, float] = (300.0, 9000.0),
    cross_coupling: float | None = None,
    unbalance_kg_m: float | None = None,
) -> str:
    """TOML text of the one-mode rig (module docstring)."""
    text = f"""
[rig]
name = "one_mode"
description = "disk on the lateral spring of a spline coupling to a stiff hub (closed-form checks)"
plausibility_checks = false  # the placeholder "jelly" shaft is deliberately unlike any material

[model]
damping_law = "{damping_law}"
amplitude_law = "clearance"
slip_criterion = "none"
omega_reference = "{omega_reference}"
omega_unit = "rad/s"
omega_floor_rad_s = 0.1

[operating]
friction_coefficient = {mu!r}
torque_Nm = {torque_Nm!r}
speed_range_rpm = [{speed_range_rpm[0]!r}, {speed_range_rpm[1]!r}]
scan_step_rpm = 100.0
threshold_tolerance_rpm = 0.01

[materials.jelly]
youngs_modulus_Pa = 1.0e3
poisson_ratio = 0.3
density_kg_per_m3 = 1.0e-6

[shafts.hub]
material = "jelly"
start_m = 0.0
sections = [ {{ length_m = 0.1, outer_diameter_m = 0.01, elements = 1 }} ]

[disks.disk]
shaft = "hub"
at_m = 0.0
mass_kg = {DISK_MASS_KG!r}
diametral_inertia_kg_m2 = {disk_diametral_inertia!r}
polar_inertia_kg_m2 = {disk_polar_inertia!r}

[bearings.ground]
shaft = "hub"
at_m = 0.1
stiffness_N_per_m = 1.0e11
damping_N_s_per_m = 3.0e5
angular_stiffness_N_m_per_rad = {hub_tilt_stiffness!r}

[sfd]
shaft = "hub"
at_m = 0.0
damping_N_s_per_m = {sfd_damping!r}

[couplings.spline]
external = {{ shaft = "hub", at_m = 0.1 }}
internal = {{ shaft = "hub", at_m = 0.0 }}
external_spline = {{ mass_kg = 1.0, diametral_inertia_kg_m2 = 1.0e-3, polar_inertia_kg_m2 = 2.0e-3 }}
internal_spline = {{ mass_kg = {INTERNAL_SPLINE_MASS_KG!r}, diametral_inertia_kg_m2 = 0.0, polar_inertia_kg_m2 = 0.0 }}
lateral_stiffness_N_per_m = {lateral_stiffness!r}
angular_stiffness_N_m_per_rad = {angular_stiffness!r}
viscous_lateral_damping_N_s_per_m = {internal_damping!r}
viscous_angular_damping_N_m_s_per_rad = {angular_damping!r}
teeth = {TEETH}
pitch_radius_m = {PITCH_RADIUS_M!r}
pressure_angle_deg = {PRESSURE_ANGLE_DEG!r}
face_width_m = {FACE_WIDTH_M!r}
axial_length_m = {FACE_WIDTH_M!r}
clearance_m = {CLEARANCE_M!r}
"""
    if cross_coupling is not None:
        text += f"""
[cross_couplings.seal]
shaft = "hub"
at_m = 0.0
q_N_per_m = {cross_coupling!r}
"""
    if unbalance_kg_m is not None:
        text += f"""
[unbalance.disk]
shaft = "hub"
at_m = 0.0
amount_kg_m = {unbalance_kg_m!r}
phase_deg = 0.0
"""
    return text


def load_model(tmp_path, text: str, name: str = "rig.toml"):
    path = tmp_path / name
    path.write_text(text)
    return build_model(load_rig(path))


def one_mode_roots(mass, damping, complex_stiffness):
    """Both roots s of m s² + c s + k̃ = 0 (k̃ complex), the forward one (Im s > 0) first."""
    disc = np.sqrt(damping**2 - 4 * mass * complex_stiffness + 0j)
    roots = np.array([(-damping + disc) / (2 * mass), (-damping - disc) / (2 * mass)])
    return roots[np.argsort(-roots.imag)]


def disk_mode_eigenvalues(evaluator, speeds_rad_s):
    """The model's eigenvalues whose |whirl frequency| lies within ±50 % of wn: the disk mode (J),
    forward and backward. Every other mode of the rig (disk tilt, hub) stays outside the window
    at the speeds used here: asserted, so a mode mix-up fails instead of matching the wrong root."""
    lam = evaluator.eigenvalues(np.asarray(speeds_rad_s, dtype=float))
    lam = lam.reshape(-1, lam.shape[-1])  # one row per speed (single-sample evaluator)
    out = []
    for row in lam:
        near = row[np.isfinite(row) & (np.abs(np.abs(row.imag) - WN_RAD_S) < 0.5 * WN_RAD_S)]
        assert near.size == 2, f"expected one forward and one backward disk mode near wn, got {near}"
        out.append(near[np.argsort(-near.imag)])
    return np.array(out)


# --- 1. viscous internal damping: onset wn (1 + ce/ci) -------------------------------------------


def test_one_mode_rig_first_critical_speed_is_disk_on_coupling_spring(tmp_path):
    """wn = sqrt(k/m): with no gyroscopic term on a pure translation, the forward whirl
    frequency is wn at every speed, so the Campbell crossing is at Ω = wn."""
    model = load_model(tmp_path, one_mode_rig_toml(internal_damping=100.0))
    wn_model = make_evaluator(model).first_critical_speed_rad_s
    assert wn_model == pytest.approx(WN_RAD_S, rel=1e-4)
    # The non-rotating lowest natural frequency is the same mode.
    w, _ = undamped_modes(assemble(model.rotor))
    assert w[0] == pytest.approx(WN_RAD_S, rel=1e-4)


@pytest.mark.parametrize("ratio", [0.2, 0.5, 1.2])
@pytest.mark.parametrize("reduced", [True, False])
def test_viscous_internal_damping_onset_matches_jeffcott_closed_form(tmp_path, ratio, reduced):
    """Onset of (J) with constant ci: s = iω gives −mω² + k = 0 and (ce + ci) ω = Ω ci, i.e.
    ω = +wn (forward whirl) and Ω = wn (1 + ce/ci)."""
    ci = 100.0
    ce = ratio * ci
    model = load_model(tmp_path, one_mode_rig_toml(internal_damping=ci, sfd_damping=ce))
    result = analyze(make_evaluator(model, reduced=reduced))
    onset = WN_RAD_S * (1 + ce / ci)
    assert result.status == "ok"
    assert result.threshold_speed_rad_s == pytest.approx(onset, rel=5e-3)
    # The destabilised mode whirls forward at wn (a sign slip in −iΩci would give −wn).
    assert result.whirl_frequency_rad_s == pytest.approx(WN_RAD_S, rel=5e-3)
    # Stable on every scanned speed below the onset, unstable on every one above it.
    speeds, growth = result.scan_speeds_rad_s, result.scan_growth_1_per_s
    assert np.all(growth[speeds < 0.999 * onset] < 0)
    assert np.all(growth[speeds > 1.001 * onset] > 0)


def test_viscous_disk_mode_eigenvalues_match_one_mode_roots(tmp_path):
    """Both roots of (J) at speeds below, near and above the onset (ce/ci = 0.5: 1.5 wn)."""
    ci, ce = 100.0, 50.0
    model = load_model(tmp_path, one_mode_rig_toml(internal_damping=ci, sfd_damping=ce))
    evaluator = make_evaluator(model)
    speeds = WN_RAD_S * np.array([0.3, 1.0, 1.4, 1.6, 2.5])
    lam = disk_mode_eigenvalues(evaluator, speeds)
    for s, pair in zip(speeds, lam):
        expected = one_mode_roots(ONE_MODE_MASS_KG, ce + ci, LATERAL_STIFFNESS_N_PER_M - 1j * s * ci)
        np.testing.assert_allclose(pair.real, expected.real, rtol=5e-3, atol=1e-3)
        np.testing.assert_allclose(pair.imag, expected.imag, rtol=1e-4)


# --- 2. Coulomb internal damping c0/|Ω − wn|: unstable just above wn iff c0 > ce wn --------------


def coulomb_c0(mu, torque_Nm, lateral_stiffness=LATERAL_STIFFNESS_N_PER_M):
    """c0 = CL·ω of Eq. 26 with δ0 of Eq. 32: δ0 = cr + lateral tooth deformation.

    The deformation is the rig's documented reading (spline.tooth_deflection_m): the normal load per
    tooth F = T/(r n cos φ) (Eq. 22 without μ) over the pair stiffness k = 2 KL/n (Eq. 15), i.e.
    T/(2 r cos φ KL). Torque and μ are chosen so that it is 3.8 % of δ0.
    """
    phi = math.radians(PRESSURE_ANGLE_DEG)
    deformation = torque_Nm / (PITCH_RADIUS_M * TEETH * math.cos(phi)) / (2 * lateral_stiffness / TEETH)
    delta0 = CLEARANCE_M + deformation
    return 2 * mu * torque_Nm / (PITCH_RADIUS_M * math.pi * delta0 * math.cos(phi) ** 2)


@pytest.mark.parametrize("omega_reference", ["first_critical", "whirl"])
@pytest.mark.parametrize("c0_over_ce_wn", [2.0, 1.1, 0.9, 0.5])
def test_coulomb_internal_damping_unstable_above_wn_iff_c0_exceeds_ce_wn(tmp_path, c0_over_ce_wn, omega_reference):
    """(J) with ci = c0/|Ω − wn|. A neutral root s = iω needs ω² = k/m and (ce + ci) ω = Ω ci,
    i.e. ω = wn and ci (Ω − wn) = ce wn. For Ω > wn the left side is c0 at every speed: the forward
    mode is unstable at every speed above wn when c0 > ce wn, and never otherwise; below wn,
    ci (Ω − wn) = −c0 < 0 can never equal ce wn (rotating damping stabilises sub-critically).

    The model floors |Ω − wn| at omega_floor_rad_s = 0.1 rad/s (spline.ModelForm), so within
    0.1 rad/s above wn, ci (Ω − wn) = c0 (Ω − wn)/0.1: the onset is at wn + 0.1/(c0/(ce wn)) rad/s.
    With omega_reference = "whirl" the neutral mode whirls at ω = wn exactly, so the condition and
    the onset are the same.
    """
    mu, torque = 0.5, 0.1
    c0 = coulomb_c0(mu, torque)
    ce = c0 / (c0_over_ce_wn * WN_RAD_S)
    model = load_model(tmp_path, one_mode_rig_toml(damping_law="coulomb", sfd_damping=ce, mu=mu, torque_Nm=torque,
                                                   omega_reference=omega_reference))
    evaluator = make_evaluator(model)
    result = analyze(evaluator)
    speeds, growth = result.scan_speeds_rad_s, result.scan_growth_1_per_s
    assert np.all(growth[speeds < WN_RAD_S] < 0)
    if c0_over_ce_wn > 1:
        assert result.status == "ok"
        assert WN_RAD_S < result.threshold_speed_rad_s < WN_RAD_S * (1 + 5e-3)
        floor_onset = evaluator.first_critical_speed_rad_s + 0.1 / c0_over_ce_wn
        assert result.threshold_speed_rad_s == pytest.approx(floor_onset, abs=0.01)
        assert result.whirl_frequency_rad_s == pytest.approx(WN_RAD_S, rel=5e-3)
        assert np.all(growth[speeds > WN_RAD_S * 1.001] > 0)  # unstable in the whole range above
    else:
        assert result.status == "stable_in_range"
        assert result.threshold_speed_rad_s is None
        assert np.all(growth < 0)


def test_coulomb_disk_mode_eigenvalues_match_one_mode_roots(tmp_path):
    """Both roots of (J) with ci = c0/|Ω − wn| at speeds away from the floor, c0 = 2 ce wn."""
    mu, torque = 0.5, 0.1
    c0 = coulomb_c0(mu, torque)
    ce = c0 / (2.0 * WN_RAD_S)
    model = load_model(tmp_path, one_mode_rig_toml(damping_law="coulomb", sfd_damping=ce, mu=mu, torque_Nm=torque))
    evaluator = make_evaluator(model)
    speeds = WN_RAD_S * np.array([0.5, 0.9, 0.99, 1.01, 1.1, 2.0, 2.8])
    lam = disk_mode_eigenvalues(evaluator, speeds)
    for s, pair in zip(speeds, lam):
        ci = c0 / abs(s - WN_RAD_S)
        expected = one_mode_roots(ONE_MODE_MASS_KG, ce + ci, LATERAL_STIFFNESS_N_PER_M - 1j * s * ci)
        np.testing.assert_allclose(pair.real, expected.real, rtol=5e-3, atol=1e-3)
        np.testing.assert_allclose(pair.imag, expected.imag, rtol=1e-3)
        # The forward mode's growth has the sign of c0 − ce wn above wn and is negative below.
        assert np.sign(pair[0].real) == (1 if s > WN_RAD_S else -1)


# --- 3. pinned–pinned uniform shafts: Euler–Bernoulli and Timoshenko ----------------------------

STEEL_E_PA, STEEL_NU, STEEL_RHO = 2.06e11, 0.3, 7850.0


def pinned_shaft_toml(length_m, outer_diameter_m, inner_diameter_m, elements, bearing_stiffness):
    """A uniform steel shaft on two bearings at its ends: lateral stiffness ``bearing_stiffness``,
    no tilt stiffness (pinned). The rig format needs a coupling: it joins the two end nodes with
    springs of 1e-6 N/m and 1e-6 N·m/rad (negligible next to EI/L ≥ 160 N·m) and spline parts of
    1e-9 kg without inertia at the pinned ends, so it changes nothing."""
    return f"""
[rig]
name = "pinned_shaft"
plausibility_checks = false  # pinned ends as 1e14-1e15 N/m supports: idealised on purpose
[model]
damping_law = "viscous"
slip_criterion = "none"
[operating]
friction_coefficient = 0.0
torque_Nm = 0.0
speed_range_rpm = [0.0, 100.0]
[materials.steel]
youngs_modulus_Pa = {STEEL_E_PA!r}
poisson_ratio = {STEEL_NU!r}
density_kg_per_m3 = {STEEL_RHO!r}
[shafts.shaft]
material = "steel"
start_m = 0.0
sections = [ {{ length_m = {length_m!r}, outer_diameter_m = {outer_diameter_m!r}, inner_diameter_m = {inner_diameter_m!r}, elements = {elements} }} ]
[bearings.left]
shaft = "shaft"
at_m = 0.0
stiffness_N_per_m = {bearing_stiffness!r}
[bearings.right]
shaft = "shaft"
at_m = {length_m!r}
stiffness_N_per_m = {bearing_stiffness!r}
[couplings.placeholder]
external = {{ shaft = "shaft", at_m = 0.0 }}
internal = {{ shaft = "shaft", at_m = {length_m!r} }}
external_spline = {{ mass_kg = 1e-9, diametral_inertia_kg_m2 = 0.0, polar_inertia_kg_m2 = 0.0 }}
internal_spline = {{ mass_kg = 1e-9, diametral_inertia_kg_m2 = 0.0, polar_inertia_kg_m2 = 0.0 }}
lateral_stiffness_N_per_m = 1e-6
angular_stiffness_N_m_per_rad = 1e-6
teeth = 20
pitch_radius_m = 0.03
pressure_angle_deg = 30.0
face_width_m = 0.02
axial_length_m = 0.02
clearance_m = 0.0
"""


def section(outer_diameter_m, inner_diameter_m):
    area = math.pi / 4 * (outer_diameter_m**2 - inner_diameter_m**2)
    inertia = math.pi / 64 * (outer_diameter_m**4 - inner_diameter_m**4)
    return area, inertia


def euler_bernoulli_pinned_rad_s(n, length_m, outer_diameter_m, inner_diameter_m):
    """ωn = (nπ/L)² sqrt(EI/(ρA))."""
    area, inertia = section(outer_diameter_m, inner_diameter_m)
    return (n * math.pi / length_m) ** 2 * math.sqrt(STEEL_E_PA * inertia / (STEEL_RHO * area))


def timoshenko_pinned_rad_s(n, length_m, outer_diameter_m, inner_diameter_m):
    """Bending branch of the simply supported Timoshenko beam (modes sin(nπz/L), k = nπ/L):

        ρr²/(κG) ω⁴ − [1 + k²r²(1 + E/(κG))] ω² + E r² k⁴/ρ = 0,   r² = I/A,

    the lower root. κ is the model's input (Cowper's value), G = E/(2(1 + ν)).
    """
    area, inertia = section(outer_diameter_m, inner_diameter_m)
    kappa = cowper_shear_coefficient(outer_diameter_m, inner_diameter_m, STEEL_NU)
    shear_modulus = STEEL_E_PA / (2 * (1 + STEEL_NU))
    k, r2 = n * math.pi / length_m, inertia / area
    a = STEEL_RHO * r2 / (kappa * shear_modulus)
    b = 1 + k**2 * r2 * (1 + STEEL_E_PA / (kappa * shear_modulus))
    c = STEEL_E_PA * r2 * k**4 / STEEL_RHO
    return math.sqrt((b - math.sqrt(b * b - 4 * a * c)) / (2 * a))


@pytest.mark.parametrize("length_m, outer_diameter_m, inner_diameter_m", [(1.0, 0.01, 0.0), (3.0, 0.03, 0.02)])
def test_slender_pinned_shaft_matches_euler_bernoulli(tmp_path, length_m, outer_diameter_m, inner_diameter_m):
    """L/D = 100, solid and hollow: the first three frequencies within 0.5 % of
    (nπ/L)² sqrt(EI/ρA). Shear and rotary inertia lower mode n by ≈ ½ (nπ r/L)² (1 + E/(κG)),
    r² = I/A: for mode 3, 0.11 % (solid) and 0.22 % (hollow, larger r and smaller κ); at L/D = 50
    the hollow shaft would already be 0.9 % below Euler–Bernoulli. The Timoshenko closed form is
    checked to 0.05 %."""
    model = load_model(tmp_path, pinned_shaft_toml(length_m, outer_diameter_m, inner_diameter_m, 30, 1e14))
    w, _ = undamped_modes(assemble(model.rotor), 3)
    eb = [euler_bernoulli_pinned_rad_s(n, length_m, outer_diameter_m, inner_diameter_m) for n in (1, 2, 3)]
    tim = [timoshenko_pinned_rad_s(n, length_m, outer_diameter_m, inner_diameter_m) for n in (1, 2, 3)]
    np.testing.assert_allclose(w, eb, rtol=5e-3)
    np.testing.assert_allclose(w, tim, rtol=5e-4)


@pytest.mark.parametrize("length_m, outer_diameter_m, inner_diameter_m", [(0.4, 0.1, 0.0), (0.5, 0.1, 0.06)])
def test_stubby_pinned_shaft_matches_timoshenko(tmp_path, length_m, outer_diameter_m, inner_diameter_m):
    """L/D = 4 (solid) and 5 (hollow, κ from Cowper's hollow-section formula): the first three
    frequencies within 0.5 % of the Timoshenko closed form, and far from Euler–Bernoulli (so the
    check sees shear and rotary inertia)."""
    model = load_model(tmp_path, pinned_shaft_toml(length_m, outer_diameter_m, inner_diameter_m, 40, 1e15))
    w, _ = undamped_modes(assemble(model.rotor), 3)
    tim = np.array([timoshenko_pinned_rad_s(n, length_m, outer_diameter_m, inner_diameter_m) for n in (1, 2, 3)])
    eb = np.array([euler_bernoulli_pinned_rad_s(n, length_m, outer_diameter_m, inner_diameter_m) for n in (1, 2, 3)])
    np.testing.assert_allclose(w, tim, rtol=5e-3)
    assert np.all(eb[1:] / w[1:] > 1.1)


# --- 4. gyroscopic split of a disk on a tilt spring, and an overhung disk on a cantilever --------


@pytest.mark.parametrize("polar_inertia", [0.10, 0.02])  # thin disk (Jp = 2 Jd); long rotor (Jp < Jd)
def test_disk_on_tilt_spring_whirl_split_matches_closed_form(tmp_path, polar_inertia):
    """Disk tilt ψ on a pure tilt spring kθ: Jd ψ'' − iΩ Jp ψ' + kθ ψ = 0 (the −iΩG term of
    rotor.py); ψ = e^{iωt} gives Jd ω² − Jp Ω ω − kθ = 0: forward ω_f > 0, backward ω_b < 0, with
    ω_f − |ω_b| = Jp Ω / Jd and ω_f |ω_b| = kθ/Jd.

    The coupling's lateral spring is made very stiff (1e10 N/m) so that the disk's translation is
    far above the tilt modes, and the hub's tilt very stiff (1e11, so kθ = KA in series with it
    differs from KA by 1e-6)."""
    jd, k_theta = 0.05, 1.0e5
    model = load_model(tmp_path, one_mode_rig_toml(
        lateral_stiffness=1e10, angular_stiffness=k_theta, disk_diametral_inertia=jd, disk_polar_inertia=polar_inertia,
        hub_tilt_stiffness=1e11, angular_damping=0.0))
    evaluator = make_evaluator(model)
    speeds = np.linspace(300.0, 9000.0, 7) * RPM
    closed = np.array([np.sort(np.roots([jd, -polar_inertia * s, -k_theta]).real) for s in speeds])  # (backward, forward)
    # Campbell path (stability.undamped_gyroscopic_frequencies, used by first_critical_speed) ...
    freqs = undamped_gyroscopic_frequencies(evaluator.elastic.full, speeds)
    # ... and the path of the stability analysis (evaluator.eigenvalues); with no angular damping
    # the tilt modes are undamped there too.
    lam = evaluator.eigenvalues(speeds)
    lam = lam.reshape(-1, lam.shape[-1])
    for s, row, eig, (backward, forward) in zip(speeds, freqs, lam, closed):
        assert row[row > 0].min() == pytest.approx(forward, rel=1e-4)
        assert row[row < 0].max() == pytest.approx(backward, rel=1e-4)
        w = eig.imag
        assert w[w > 0].min() == pytest.approx(forward, rel=1e-4)
        assert w[w < 0].max() == pytest.approx(backward, rel=1e-4)
    assert closed[-1, 1] - closed[0, 1] > 0.1 * closed[0, 1]  # the split is large enough to see


def cantilever_toml(length_m, diameter_m, disk_mass, disk_jd, disk_jp):
    """An overhung disk at the free end of a massless cantilever (steel stiffness, ρ = 1e-6
    kg/m³: the shaft's mass is 7e-10 kg) clamped by a bearing with lateral and tilt stiffness 1e13.
    The coupling placeholder joins root and tip with 1e-6 N/m and 1e-6 N·m/rad springs."""
    return f"""
[rig]
name = "overhung"
plausibility_checks = false  # a massless shaft: idealised on purpose
[model]
damping_law = "viscous"
slip_criterion = "none"
[operating]
friction_coefficient = 0.0
torque_Nm = 0.0
speed_range_rpm = [0.0, 12000.0]
[materials.massless_steel]
youngs_modulus_Pa = {STEEL_E_PA!r}
poisson_ratio = {STEEL_NU!r}
density_kg_per_m3 = 1.0e-6
[shafts.shaft]
material = "massless_steel"
start_m = 0.0
sections = [ {{ length_m = {length_m!r}, outer_diameter_m = {diameter_m!r}, elements = 1 }} ]
[disks.overhung]
shaft = "shaft"
at_m = {length_m!r}
mass_kg = {disk_mass!r}
diametral_inertia_kg_m2 = {disk_jd!r}
polar_inertia_kg_m2 = {disk_jp!r}
[bearings.clamp]
shaft = "shaft"
at_m = 0.0
stiffness_N_per_m = 1e13
angular_stiffness_N_m_per_rad = 1e13
[couplings.placeholder]
external = {{ shaft = "shaft", at_m = 0.0 }}
internal = {{ shaft = "shaft", at_m = {length_m!r} }}
external_spline = {{ mass_kg = 1.0, diametral_inertia_kg_m2 = 1e-3, polar_inertia_kg_m2 = 2e-3 }}
internal_spline = {{ mass_kg = 1e-9, diametral_inertia_kg_m2 = 0.0, polar_inertia_kg_m2 = 0.0 }}
lateral_stiffness_N_per_m = 1e-6
angular_stiffness_N_m_per_rad = 1e-6
teeth = 20
pitch_radius_m = 0.03
pressure_angle_deg = 30.0
face_width_m = 0.02
axial_length_m = 0.02
clearance_m = 0.0
"""


def cantilever_tip_stiffness(length_m, diameter_m):
    """Inverse of the Timoshenko cantilever's tip flexibility under a tip force P and moment M:
    w = P L³/(3EI) + P L/(κGA) + M L²/(2EI), ψ = P L²/(2EI) + M L/(EI) (ψ the section rotation)."""
    area, inertia = section(diameter_m, 0.0)
    kappa = cowper_shear_coefficient(diameter_m, 0.0, STEEL_NU)
    shear_modulus = STEEL_E_PA / (2 * (1 + STEEL_NU))
    ei = STEEL_E_PA * inertia
    flex = np.array([
        [length_m**3 / (3 * ei) + length_m / (kappa * shear_modulus * area), length_m**2 / (2 * ei)],
        [length_m**2 / (2 * ei), length_m / ei],
    ])
    return np.linalg.inv(flex)


def test_overhung_disk_whirl_frequencies_and_critical_speed_match_closed_form(tmp_path):
    """det(K − ω² diag(m, Jd) + ωΩ diag(0, Jp)) = 0 with K the 2×2 tip stiffness:
    m Jd ω⁴ − m Jp Ω ω³ − (m k22 + Jd k11) ω² + k11 Jp Ω ω + det K = 0 (two forward, two backward
    roots). The first critical speed puts ω = Ω: m (Jd − Jp) X² − (m k22 + Jd k11 − Jp k11) X
    + det K = 0 in X = Ω², the smaller positive root."""
    length, diameter, m, jd, jp = 0.3, 0.03, 5.0, 0.02, 0.03
    model = load_model(tmp_path, cantilever_toml(length, diameter, m, jd, jp))
    evaluator = make_evaluator(model)
    k = cantilever_tip_stiffness(length, diameter)
    det_k = np.linalg.det(k)
    speeds = np.linspace(0.0, 12000.0, 5) * RPM
    freqs = undamped_gyroscopic_frequencies(evaluator.elastic.full, speeds)
    for s, row in zip(speeds, freqs):
        roots = np.sort(np.roots([m * jd, -m * jp * s, -(m * k[1, 1] + jd * k[0, 0]), k[0, 0] * jp * s, det_k]).real)
        model_low = np.sort(row[np.abs(row) < 5 * np.abs(roots).max()])
        np.testing.assert_allclose(model_low, roots, rtol=1e-4)
    x = np.roots([m * (jd - jp), -(m * k[1, 1] + jd * k[0, 0] - jp * k[0, 0]), det_k]).real
    critical = math.sqrt(x[x > 0].min())
    assert evaluator.first_critical_speed_rad_s == pytest.approx(critical, rel=1e-4)


# --- 5. find_threshold on synthetic growth functions --------------------------------------------


def lorentzian_band(centre_rpm, half_width_rpm, peak=1.0, baseline=-1.0):
    """Growth baseline + (peak − baseline)/(1 + x²) with x = (Ω − centre)/h: positive exactly on
    |Ω − centre| < h·sqrt(−peak/baseline), i.e. a band of half-width h when peak = −baseline."""
    def growth(speeds_rad_s):
        x = (np.asarray(speeds_rad_s) / RPM - centre_rpm) / half_width_rpm
        return baseline + (peak - baseline) / (1 + x**2)
    return growth


def test_find_threshold_finds_a_20_rpm_band_between_grid_points():
    """A band 3637–3657 r/min on a 100 r/min grid: no grid point is unstable; the search must
    still return its lower edge."""
    grid = np.arange(0.0, 6000.0 + 1, 100.0) * RPM
    growth = lorentzian_band(3647.0, 10.0)
    result = find_threshold(growth, grid, xtol_rad_s=0.01 * RPM)
    assert np.all(result.growth_1_per_s < 0)  # the grid alone would call it stable
    assert result.speed_rad_s is not None
    assert result.speed_rad_s / RPM == pytest.approx(3637.0, abs=0.05)


def test_find_threshold_returns_the_first_of_two_crossings():
    """A narrow band 2037–2057 r/min between grid points, then a broad instability from
    4210 r/min that the grid sees: the threshold is the narrow band's lower edge (2037), not the
    broad crossing."""
    grid = np.arange(0.0, 6000.0 + 1, 100.0) * RPM
    band = lorentzian_band(2047.0, 10.0)

    def growth(speeds_rad_s):
        rpm = np.asarray(speeds_rad_s) / RPM
        broad = 0.002 * (rpm - 4210.0)  # crosses zero at 4210 r/min
        return np.maximum(band(speeds_rad_s), broad)

    result = find_threshold(growth, grid, xtol_rad_s=0.01 * RPM)
    first_unstable_grid_point = grid[np.flatnonzero(result.growth_1_per_s > 0)[0]] / RPM
    assert first_unstable_grid_point == pytest.approx(4300.0)  # the grid sees only the broad one
    assert result.speed_rad_s / RPM == pytest.approx(2037.0, abs=0.05)
    # Without the narrow band the same search finds the broad crossing.
    broad_only = find_threshold(lambda s: 0.002 * (np.asarray(s) / RPM - 4210.0), grid, xtol_rad_s=0.01 * RPM)
    assert broad_only.speed_rad_s / RPM == pytest.approx(4210.0, abs=0.05)


def test_find_threshold_returns_the_lower_of_two_narrow_bands():
    """Two 20 r/min bands, 2437–2457 and 4737–4757 r/min, both between grid points."""
    grid = np.arange(0.0, 6000.0 + 1, 100.0) * RPM
    first, second = lorentzian_band(2447.0, 10.0), lorentzian_band(4747.0, 10.0)
    result = find_threshold(lambda s: np.maximum(first(s), second(s)), grid, xtol_rad_s=0.01 * RPM)
    assert result.speed_rad_s / RPM == pytest.approx(2437.0, abs=0.05)


# --- 6. cross-coupled stiffness Q: onset at Q = ce wn, log decrement ---------------------------


def test_cross_coupling_onset_at_ce_wn_forward_whirl(tmp_path):
    """m z'' + ce z' + (k − iQ) z = 0 (kxy = Q gives −iQ in the complex stiffness). A neutral root
    s = iω needs ω² = k/m and ce ω = Q: Q = ce wn, forward whirl, at every speed. Just above it
    the rotor is unstable from the first speed of the range on; just below, stable throughout."""
    ce = 40.0
    onset = ce * WN_RAD_S
    above = analyze(make_evaluator(load_model(tmp_path, one_mode_rig_toml(sfd_damping=ce, cross_coupling=1.02 * onset), "a.toml")))
    below = analyze(make_evaluator(load_model(tmp_path, one_mode_rig_toml(sfd_damping=ce, cross_coupling=0.98 * onset), "b.toml")))
    assert above.status == "ok"
    assert above.threshold_speed_rad_s == pytest.approx(300.0 * RPM)  # the start of the range
    assert above.whirl_frequency_rad_s == pytest.approx(WN_RAD_S, rel=5e-3)  # forward, at wn
    assert np.all(above.scan_growth_1_per_s > 0)
    assert below.status == "stable_in_range"
    assert np.all(below.scan_growth_1_per_s < 0)


def test_cross_coupling_log_decrement_matches_one_mode_closed_form(tmp_path):
    """Log decrement δ = −2π Re s / |Im s| of the forward root of m s² + ce s + k − iQ = 0, against
    the model's stability margin (the smallest log decrement of all modes at the maximum operating
    speed), for Q from 0 to 1.5 ce wn. To first order in the damping, Re s = −(ce − Q/wn)/(2m) and
    Im s = wn, so δ ≈ π (ce wn − Q)/k: linear in Q, zero at the onset."""
    ce = 40.0
    model = load_model(tmp_path, one_mode_rig_toml(sfd_damping=ce, cross_coupling=0.0))
    op = model.operating_point()
    for q_over in (0.0, 0.25, 0.5, 0.75, 0.95, 1.2, 1.5):
        q = q_over * ce * WN_RAD_S
        result = analyze(make_evaluator(model, replace(op, cross_coupling_N_per_m=(q,))))
        forward = one_mode_roots(ONE_MODE_MASS_KG, ce, LATERAL_STIFFNESS_N_PER_M - 1j * q)[0]
        expected = float(log_decrement(forward))
        assert result.stability_margin_log_dec == pytest.approx(expected, rel=5e-3, abs=1e-5), q_over
        first_order = math.pi * (ce * WN_RAD_S - q) / LATERAL_STIFFNESS_N_PER_M
        assert result.stability_margin_log_dec == pytest.approx(first_order, rel=1e-2, abs=1e-5), q_over


# --- 7. unbalance response ------------------------------------------------------------------------


@pytest.mark.parametrize("damping_law, internal_damping", [("viscous", 0.0), ("viscous", 500.0), ("coulomb", 0.0)])
def test_unbalance_response_matches_one_mode_and_ignores_rotating_damping(tmp_path, damping_law, internal_damping):
    """m z'' + (ce + ci) z' + (k − iΩci) z = u Ω² e^{iΩt} (u = m e, kg·m). With z = Z e^{iΩt} the
    rotating terms cancel, iΩ ci − iΩ ci = 0 (no relative velocity in the rotating frame):
    Z = u Ω² / (k − mΩ² + iΩ ce), so at Ω = wn, |Z| = u wn / ce with a phase lag of 90°. The same
    must hold with no, viscous or Coulomb (c0/|Ω − wn|) internal damping."""
    u, ce = 1.0e-4, 30.0
    model = load_model(tmp_path, one_mode_rig_toml(damping_law=damping_law, internal_damping=internal_damping,
                                                   sfd_damping=ce, mu=0.5, torque_Nm=0.1, unbalance_kg_m=u))
    evaluator = make_evaluator(model)
    speeds = WN_RAD_S * np.array([0.5, 0.9, 0.97, 1.0, 1.03, 1.2, 2.0])
    cl, ca, _, _ = evaluator.coefficients(speeds, evaluator.first_critical_speed_rad_s)
    n_couplings = len(model.couplings)
    cl, ca = cl.reshape(-1, n_couplings), ca.reshape(-1, n_couplings)  # one row per speed
    if damping_law == "coulomb" or internal_damping > 0:
        assert np.all(cl > 2 * ce)  # the rotating damping is there, and large enough to show if it acted
    matrices = evaluator.elastic.matrices(evaluator.op, reduced=False)
    disk = lateral_dof(0)
    response = unbalance_response(matrices, speeds, model.unbalance_kg_m, cl, ca)[:, disk]
    expected = u * speeds**2 / (LATERAL_STIFFNESS_N_PER_M - ONE_MODE_MASS_KG * speeds**2 + 1j * speeds * ce)
    np.testing.assert_allclose(np.abs(response), np.abs(expected), rtol=5e-3)
    np.testing.assert_allclose(np.angle(response), np.angle(expected), atol=5e-3)
    at_wn = response[3]
    assert abs(at_wn) == pytest.approx(u * WN_RAD_S / ce, rel=5e-3)
    assert np.degrees(np.angle(at_wn)) == pytest.approx(-90.0, abs=0.5)
