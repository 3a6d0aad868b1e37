"""Tooth-pair stiffness by the Improved Integral Method (Dai et al. 2023, Eqs. 1-9)."""

import math

import numpy as np
import pytest

from uqspline.physics.tooth import (
    SplineGeometry,
    involute_tooth_profile,
    mating_internal_spline,
    profile_compliance,
    root_rotation_stiffness,
    tooth_compliance,
    tooth_pair_stiffness,
    uniform_tooth_profile,
)

STEEL_E_PA = 2.06e11
STEEL_NU = 0.3
STEEL_G_PA = STEEL_E_PA / (2 * (1 + STEEL_NU))


def _rectangular_section(half_thickness_m, face_width_m):
    area = 2 * half_thickness_m * face_width_m
    inertia = (2 * half_thickness_m) ** 3 * face_width_m / 12
    return area, inertia


# --- uniform rectangular tooth against beam closed forms -------------------------------


@pytest.mark.parametrize("shear_coefficient", [1.0, 5.0 / 6.0])  # as printed; Timoshenko
@pytest.mark.parametrize("height_m, half_thickness_m", [(10e-3, 1e-3), (3e-3, 1.5e-3)])
def test_rectangular_tooth_tip_load_matches_cantilever_bending_plus_shear(
    shear_coefficient, height_m, half_thickness_m
):
    """F h^3 / (3 E I) + F h / (kappa G A) for a tangential tip load on a constant section."""
    b = 10e-3
    profile = uniform_tooth_profile(height_m, half_thickness_m, b)
    c = profile_compliance(
        profile, height_m, 0.0, STEEL_E_PA, STEEL_G_PA, shear_coefficient=shear_coefficient
    )
    area, inertia = _rectangular_section(half_thickness_m, b)
    closed_form = height_m**3 / (3 * STEEL_E_PA * inertia) + height_m / (
        shear_coefficient * STEEL_G_PA * area
    )
    assert c.bending_tangential_m_per_N + c.shear_m_per_N == pytest.approx(closed_form, rel=0.01)
    # A purely tangential load has no radial force: no radial compression.
    assert c.compression_radial_m_per_N == 0.0


def test_rectangular_tooth_inclined_load_bending_matches_castigliano():
    """Eqs. 1, 2 and 8 project to the strain-energy result for a load at angle psi.

    With M(x) = F [cos(psi) (h - x) - sin(psi) s], Castigliano gives the load-point deflection
    along F: (cos^2 h^3 / 3 - cos sin s h^2 + sin^2 s^2 h) / (E I).
    """
    h, s, b, psi = 4e-3, 1.2e-3, 20e-3, math.radians(30.0)
    profile = uniform_tooth_profile(h, s, b)
    c = profile_compliance(profile, h, psi, STEEL_E_PA, STEEL_G_PA)
    _, inertia = _rectangular_section(s, b)
    cs, sn = math.cos(psi), math.sin(psi)
    closed_form = (cs**2 * h**3 / 3 - cs * sn * s * h**2 + sn**2 * s**2 * h) / (STEEL_E_PA * inertia)
    along_line = c.bending_tangential_m_per_N * cs - c.bending_radial_m_per_N * sn
    assert along_line == pytest.approx(closed_form, rel=1e-6)


def test_rectangular_tooth_root_rotation_and_compression_match_closed_forms():
    """Eqs. 4-5 give (h cos - s sin)^2 / km along F; Eq. 6 gives 2 F sin h / (E A)."""
    h, s, b, psi, km = 5e-3, 1e-3, 10e-3, math.radians(25.0), 2.0e4
    c = profile_compliance(uniform_tooth_profile(h, s, b), h, psi, STEEL_E_PA, STEEL_G_PA, km)
    cs, sn = math.cos(psi), math.sin(psi)
    along_line = c.root_rotation_tangential_m_per_N * cs - c.root_rotation_radial_m_per_N * sn
    assert along_line == pytest.approx((h * cs - s * sn) ** 2 / km, rel=1e-9)
    area, _ = _rectangular_section(s, b)
    assert c.compression_radial_m_per_N == pytest.approx(-2 * sn * h / (STEEL_E_PA * area), rel=1e-6)


def test_rectangular_tooth_tangential_compression_is_a_block_across_half_thickness():
    """Eq. 7 as reconstructed: a constant section reduces to Ft t_n / (Ee b r_n)."""
    h_tip, s, b = 6e-3, 1e-3, 10e-3
    c = profile_compliance(uniform_tooth_profile(h_tip, s, b), 0.5 * h_tip, 0.0, STEEL_E_PA, STEEL_G_PA)
    assert c.compression_tangential_m_per_N == pytest.approx(s / (STEEL_E_PA * b * h_tip), rel=1e-9)


# --- involute teeth --------------------------------------------------------------------


def _spur_gear(teeth):
    return SplineGeometry(
        teeth=teeth,
        module_m=3e-3,
        face_width_m=20e-3,
        pressure_angle_rad=math.radians(20.0),
        addendum_coeff=1.0,
        dedendum_coeff=1.25,
        youngs_modulus_Pa=STEEL_E_PA,
        poisson_ratio=STEEL_NU,
    )


@pytest.mark.parametrize("pinion_teeth, wheel_teeth", [(20, 20), (20, 40), (30, 40), (40, 40)])
def test_spur_gear_tooth_pair_within_factor_two_of_usual_mesh_stiffness(pinion_teeth, wheel_teeth):
    """Single-pair stiffness at the pitch point ~ 14 N/(mm um) per face width (ISO 6336 c')."""
    pinion, wheel = _spur_gear(pinion_teeth), _spur_gear(wheel_teeth)
    k = 1.0 / (tooth_compliance(pinion).total_m_per_N + tooth_compliance(wheel).total_m_per_N)  # Eq. 9
    per_width = k / pinion.face_width_m
    assert 0.5 * 1.4e10 < per_width < 2.0 * 1.4e10


def test_tooth_stiffness_is_scale_free_in_module_and_linear_in_face_width():
    """Plane elasticity: every compliance term scales as 1 / (E b), independent of size."""
    base = SplineGeometry(teeth=24, module_m=1.0e-3, face_width_m=20e-3)
    k = tooth_pair_stiffness(base)
    larger = SplineGeometry(teeth=24, module_m=2.5e-3, face_width_m=20e-3)
    wider = SplineGeometry(teeth=24, module_m=1.0e-3, face_width_m=40e-3)
    assert tooth_pair_stiffness(larger) == pytest.approx(k, rel=1e-6)
    assert tooth_pair_stiffness(wider) == pytest.approx(2 * k, rel=1e-6)


@pytest.mark.parametrize("teeth", [12, 30, 60])
def test_external_and_internal_tooth_have_half_pitch_thickness_at_pitch_circle(teeth):
    """Side fit without clearance: both teeth are pi m / 2 thick (arc) at the pitch circle."""
    ext = SplineGeometry(teeth=teeth, module_m=1.5e-3, face_width_m=20e-3)
    expected = ext.pitch_radius_m * math.sin(math.pi / (2 * teeth))  # chordal half thickness
    for geometry in (ext, mating_internal_spline(ext)):
        assert tooth_compliance(geometry).load_half_thickness_m == pytest.approx(expected, rel=1e-6)


def test_spline_geometry_radii():
    """Pitch, base, tip and root radii of an external spline and its mating internal spline
    (module m, 30 deg default pressure angle, addendum 0.5 m, dedendum 0.75 m)."""
    g = SplineGeometry(teeth=20, module_m=2e-3, face_width_m=10e-3)
    assert g.pitch_radius_m == pytest.approx(20e-3)
    assert g.base_radius_m == pytest.approx(20e-3 * math.cos(math.radians(30.0)))
    assert g.tip_radius_m == pytest.approx(21e-3) and g.root_radius_m == pytest.approx(18.5e-3)
    i = mating_internal_spline(g)
    assert i.tip_radius_m == pytest.approx(19e-3) and i.root_radius_m == pytest.approx(21.5e-3)


def test_equivalent_modulus_plane_strain_for_wide_and_plane_stress_for_narrow_teeth():
    """plane = "auto" takes E / (1 - nu^2) for a tooth wider than high and E for a narrow one."""
    wide = SplineGeometry(teeth=20, module_m=1e-3, face_width_m=20e-3)  # b / h = 16
    narrow = SplineGeometry(teeth=20, module_m=1e-3, face_width_m=2e-3)  # b / h = 1.6
    assert wide.equivalent_modulus_Pa == pytest.approx(STEEL_E_PA / (1 - STEEL_NU**2))
    assert narrow.equivalent_modulus_Pa == pytest.approx(STEEL_E_PA)


def test_sainsot_root_coefficient_stays_in_its_published_range():
    """Sainsot et al. (2004): L* lies in 6.82-6.94 over the fitted range of hfi and theta_f."""
    for teeth in (14, 20, 40, 100):
        for bore_ratio in (None, 0.2, 0.5):
            g = SplineGeometry(teeth=teeth, module_m=1e-3, face_width_m=10e-3, plane="stress")
            if bore_ratio is not None:
                g = SplineGeometry(
                    teeth=teeth, module_m=1e-3, face_width_m=10e-3, plane="stress",
                    rim_radius_m=bore_ratio * g.root_radius_m,
                )
            s_f = involute_tooth_profile(g).half_thickness_m[0]  # half root chord
            coefficient = STEEL_E_PA * g.face_width_m * (2 * s_f) ** 2 / root_rotation_stiffness(g)
            assert 6.80 < coefficient < 6.95


# --- validation ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "changes, message",
    [
        (dict(teeth=2), "teeth must be >= 3, got 2"),
        (dict(teeth=12.0), "teeth must be an integer"),
        (dict(module_m=0.0), "module_m must be > 0, got 0.0"),
        (dict(module_m=-1e-3), "module_m must be > 0, got -0.001"),
        (dict(face_width_m=-0.01), "face_width_m must be > 0, got -0.01"),
        (dict(pressure_angle_rad=0.0), "pressure_angle_rad must be in (0, 0.7854)"),
        (dict(pressure_angle_rad=math.radians(50.0)), "pressure_angle_rad must be in (0, 0.7854)"),
        (dict(poisson_ratio=0.5), "poisson_ratio must be in (0, 0.5), got 0.5"),
        (dict(youngs_modulus_Pa=0.0), "youngs_modulus_Pa must be > 0, got 0.0"),
        (dict(plane="plate"), "plane must be 'auto', 'strain' or 'stress', got 'plate'"),
        (dict(kind="male"), "kind must be 'external' or 'internal', got 'male'"),
        (dict(addendum_coeff=0.0), "addendum_coeff must be in (0, 1.5], got 0.0"),
        (dict(teeth=6, kind="internal"), "inside the base circle"),
        (dict(teeth=3, addendum_coeff=1.5), "pointed tooth"),
        (dict(rim_radius_m=0.05), "rim_radius_m (bore radius of an external spline)"),
    ],
)
def test_bad_geometry_is_rejected_with_field_and_value(changes, message):
    """Each invalid geometry raises ValueError naming the field and the value."""
    fields = dict(teeth=20, module_m=1e-3, face_width_m=10e-3) | changes
    with pytest.raises(ValueError) as info:
        SplineGeometry(**fields)
    assert message in str(info.value)


def test_load_point_off_the_flank_is_rejected():
    """A load radius or height outside the tooth flank raises ValueError."""
    g = SplineGeometry(teeth=20, module_m=1e-3, face_width_m=10e-3)
    with pytest.raises(ValueError, match="load_radius_m must lie on the flank"):
        tooth_compliance(g, load_radius_m=0.5)
    with pytest.raises(ValueError, match="load_height_m must be in"):
        profile_compliance(uniform_tooth_profile(1e-3, 1e-3, 1e-2), 2e-3, 0.0, STEEL_E_PA, STEEL_G_PA)


def test_tooth_pair_must_mesh():
    """A tooth pair of different tooth counts, or of two external splines, is refused."""
    ext = SplineGeometry(teeth=20, module_m=1e-3, face_width_m=10e-3)
    other = SplineGeometry(teeth=21, module_m=1e-3, face_width_m=10e-3, kind="internal")
    with pytest.raises(ValueError, match="internal.teeth=21 does not mesh"):
        tooth_pair_stiffness(ext, other)
    with pytest.raises(ValueError, match="internal.kind must be 'internal'"):
        tooth_pair_stiffness(ext, ext)


# --- reference rig: Table 1 of the paper -----------------------------------------------

# Table 1 of Dai et al. (2023), per semi-coupling.
TABLE1 = {
    "turbine": dict(lateral_N_m=2.2850e10, angular_Nm_rad=2.7496e6),
    "output": dict(lateral_N_m=1.6160e10, angular_Nm_rad=3.8919e5),
}
# Reconstructed geometry (docs/tooth_stiffness.md): ISO 4156 30 deg flat-root side fit,
# module 2.5 mm, steel, plane strain; b from KA / KL = b^2 / 12.
REFERENCE_GEOMETRY = {
    "turbine": dict(teeth=18, module_m=2.5e-3, face_width_m=38.0e-3, sleeve_outer_radius_m=30e-3),
    "output": dict(teeth=28, module_m=2.5e-3, face_width_m=17.0e-3, sleeve_outer_radius_m=43e-3),
}


# How close the reconstructed geometry comes to Table 1 (data/rigs/dai2023.toml [assumptions]:
# KL, KA within 1.3 % at the turbine end and 0.1 % at the output end). One tooth more or fewer
# moves KL and KA by 3.5 % or more, so these tolerances tell the tooth count apart.
TABLE1_TOLERANCE = {"turbine": 0.013, "output": 0.001}


def _reference_coupling_stiffness(end, teeth=None):
    """KL (Eq. 15) and KA (Eq. 21) of one semi-coupling of the reference geometry."""
    spec = REFERENCE_GEOMETRY[end]
    external = SplineGeometry(
        teeth=spec["teeth"] if teeth is None else teeth, module_m=spec["module_m"],
        face_width_m=spec["face_width_m"], pressure_angle_rad=math.radians(30.0), addendum_coeff=0.5,
        dedendum_coeff=0.75, youngs_modulus_Pa=STEEL_E_PA, poisson_ratio=STEEL_NU, plane="strain",
    )
    internal = mating_internal_spline(external, rim_radius_m=spec["sleeve_outer_radius_m"])
    k = tooth_pair_stiffness(external, internal)
    n, b = external.teeth, external.face_width_m
    return external, n * k / 2, b**2 * n * k / 24


def _matches_table1(end, lateral, angular):
    tol = TABLE1_TOLERANCE[end]
    return (lateral == pytest.approx(TABLE1[end]["lateral_N_m"], rel=tol)
            and angular == pytest.approx(TABLE1[end]["angular_Nm_rad"], rel=tol))


@pytest.mark.parametrize("end", ["turbine", "output"])
def test_table1_stiffness_reproduced_from_reference_geometry(end):
    """Consistency check of the reconstruction: the paper gives no spline geometry, so the tooth
    counts (18, 28), module and profile were chosen to give Table 1's KL and KA (b from KA/KL).
    This checks that Eqs. 1-9, 15 and 21 give them within the documented 1.3 % (turbine end) /
    0.1 % (output end); the next test shows the check tells one tooth from the next."""
    external, lateral, angular = _reference_coupling_stiffness(end)
    assert _matches_table1(end, lateral, angular)
    assert 20e-3 <= external.pitch_radius_m <= 40e-3


@pytest.mark.parametrize("end", ["turbine", "output"])
@pytest.mark.parametrize("extra_teeth", [-1, 1])
def test_table1_stiffness_check_rejects_one_tooth_more_or_fewer(end, extra_teeth):
    """The Table 1 check can fail: with one tooth more or fewer (17/19, 27/29 instead of 18, 28)
    KL and KA fall outside the tolerance."""
    teeth = REFERENCE_GEOMETRY[end]["teeth"] + extra_teeth
    _, lateral, angular = _reference_coupling_stiffness(end, teeth)
    assert not _matches_table1(end, lateral, angular)


def test_table1_face_widths_follow_from_angular_over_lateral_stiffness():
    """Consistency check: the face widths were chosen from Table 1's KA / KL = b^2 / 12 (Eqs. 15,
    21); this checks they are 38.0 mm and 17.0 mm to 0.1 %."""
    for end, spec in REFERENCE_GEOMETRY.items():
        b = math.sqrt(12 * TABLE1[end]["angular_Nm_rad"] / TABLE1[end]["lateral_N_m"])
        assert b == pytest.approx(spec["face_width_m"], rel=1e-3)


def test_reference_stiffness_barely_depends_on_sleeve_rim():
    """Only km sees the rim, through Sainsot's L*, which varies by ~2 % over its range."""
    ext = SplineGeometry(teeth=18, module_m=2.5e-3, face_width_m=38e-3, plane="strain")
    thin = tooth_pair_stiffness(ext, mating_internal_spline(ext, rim_radius_m=26e-3))
    thick = tooth_pair_stiffness(ext, mating_internal_spline(ext))
    assert np.isclose(thin, thick, rtol=0.01)
