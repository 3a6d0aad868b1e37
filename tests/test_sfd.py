"""Tests of uqspline.physics.sfd: short-bearing SFD damping, oil viscosity, gas ingestion (Eqs. 73-74)."""

import numpy as np
import pytest
from scipy.integrate import simpson

from uqspline.physics.sfd import (
    ISO_VG32_TURBINE_OIL,
    MIL_PRF_23699_OIL,
    STANDARD_ATMOSPHERE_PA,
    Oil,
    SFDGeometry,
    absolute_film_pressure,
    gas_volume_fraction,
    kinematic_viscosity_from_temperature,
    mixture_damping,
    oil_density_from_temperature,
    sfd_damping,
    short_bearing_damping,
    short_bearing_equivalent_stiffness,
    short_bearing_radial_force_coefficient,
    viscosity_from_temperature,
)

R, L, C = 0.05, 0.02, 2.0e-4  # m: a damper of the size of a small rig's bearing housing
MU = 0.02  # Pa s


def _reynolds_film_forces(radius, length, clearance, mu, eps, film, n_theta=4001, n_z=41):
    """Film force on a journal on a centred circular orbit, from the Reynolds equation solved
    numerically (no closed-form integral used).

    Journal centre at (e, 0) whirling at w = 1 rad/s (velocity e w along +y). The short-bearing
    Reynolds equation d/dz(h^3/(12 mu) dp/dz) = dh/dt, p(+-L/2) = 0, is solved by finite
    differences in z for each theta; dh/dt comes from a finite difference in time of the moving
    gap h(theta, t) = c - e cos(theta - w t). The pi film drops the sub-ambient pressures
    (Gumbel). Returns (F_x, F_y, e w) in N, N and m/s.
    """
    e, w, dt = eps * clearance, 1.0, 1e-6
    theta = np.linspace(0.0, 2 * np.pi, n_theta)

    def gap(t):
        return clearance - e * np.cos(theta - w * t)

    h = gap(0.0)
    dh_dt = (gap(dt) - gap(-dt)) / (2 * dt)
    z = np.linspace(-length / 2, length / 2, n_z)
    dz = z[1] - z[0]
    n_in = n_z - 2
    second_difference = (np.diag(-2.0 * np.ones(n_in)) + np.diag(np.ones(n_in - 1), 1)
                         + np.diag(np.ones(n_in - 1), -1)) / dz**2
    p = np.zeros((n_theta, n_z))
    for i in range(n_theta):
        rhs = np.full(n_in, 12.0 * mu * dh_dt[i] / h[i] ** 3)
        p[i, 1:-1] = np.linalg.solve(second_difference, rhs)
    if film == "pi":
        p = np.clip(p, 0.0, None)
    p_axial = simpson(p, x=z, axis=1)
    force_x = -simpson(p_axial * np.cos(theta), x=theta) * radius
    force_y = -simpson(p_axial * np.sin(theta), x=theta) * radius
    return force_x, force_y, e * w


@pytest.mark.parametrize("film", ["pi", "2pi"])
@pytest.mark.parametrize("eps", [0.0, 0.3, 0.6])
def test_short_bearing_damping_matches_numerical_reynolds_solution(film, eps):
    _, force_y, orbit_speed = _reynolds_film_forces(R, L, C, MU, max(eps, 1e-3), film)
    numerical_damping = -force_y / orbit_speed
    geometry = SFDGeometry(R, L, C, film=film, orbit_eccentricity_ratio=max(eps, 1e-3))
    assert short_bearing_damping(geometry, MU) == pytest.approx(numerical_damping, rel=1e-6)


@pytest.mark.parametrize("eps", [0.3, 0.6])
def test_pi_film_radial_force_coefficient_matches_numerical_reynolds_solution(eps):
    force_x, _, orbit_speed = _reynolds_film_forces(R, L, C, MU, eps, "pi")
    assert force_x < 0  # the cavitated film pushes the journal back to the damper centre
    geometry = SFDGeometry(R, L, C, film="pi", orbit_eccentricity_ratio=eps)
    assert short_bearing_radial_force_coefficient(geometry, MU) == pytest.approx(
        -force_x / orbit_speed, rel=1e-6)


def test_full_film_has_no_radial_force_and_twice_the_pi_film_damping():
    force_x, force_y, orbit_speed = _reynolds_film_forces(R, L, C, MU, 0.4, "2pi")
    assert abs(force_x) < 1e-8 * abs(force_y)
    full = SFDGeometry(R, L, C, film="2pi", orbit_eccentricity_ratio=0.4)
    half = SFDGeometry(R, L, C, film="pi", orbit_eccentricity_ratio=0.4)
    assert short_bearing_radial_force_coefficient(full, MU) == 0.0
    assert short_bearing_damping(full, MU) == pytest.approx(2 * short_bearing_damping(half, MU))


def test_small_orbit_pi_film_damping_closed_form():
    # pi mu R L^3 / (2 c^3) with eps = 0
    expected = np.pi * MU * R * L**3 / (2 * C**3)
    assert short_bearing_damping(SFDGeometry(R, L, C), MU) == pytest.approx(expected, rel=1e-12)
    assert short_bearing_radial_force_coefficient(SFDGeometry(R, L, C), MU) == 0.0


def test_equivalent_stiffness_is_radial_coefficient_times_whirl_frequency():
    g = SFDGeometry(R, L, C, orbit_eccentricity_ratio=0.5)
    w = 2 * np.pi * 3268 / 60
    expected = 2 * MU * R * L**3 * 0.5 / (C**3 * (1 - 0.25) ** 2) * w
    assert short_bearing_equivalent_stiffness(g, MU, w) == pytest.approx(expected, rel=1e-12)


def test_damping_broadcasts_over_sampled_viscosity_and_clearance():
    clearances = np.array([1.5e-4, 2.0e-4, 3.0e-4])
    viscosities = np.array([[0.01], [0.03]])
    result = short_bearing_damping(SFDGeometry(R, L, clearances), viscosities)
    assert result.shape == (2, 3)
    expected = np.pi * viscosities * R * L**3 / (2 * clearances**3)
    np.testing.assert_allclose(result, expected, rtol=1e-12)
    assert isinstance(short_bearing_damping(SFDGeometry(R, L, C), MU), float)


# ------------------------------------------------------------------------------------ viscosity
@pytest.mark.parametrize("oil", [ISO_VG32_TURBINE_OIL, MIL_PRF_23699_OIL])
def test_viscosity_reproduces_both_reference_points(oil):
    """Consistency check: the Walther line is defined by the oil's two reference points, so it
    must return their viscosities (to 1e-10); the next test checks the law between and beyond."""
    nu = kinematic_viscosity_from_temperature([oil.temperature_1_C, oil.temperature_2_C], oil)
    np.testing.assert_allclose(
        nu, [oil.kinematic_viscosity_1_mm2_s * 1e-6, oil.kinematic_viscosity_2_mm2_s * 1e-6],
        rtol=1e-10)


def test_viscosity_follows_walther_straight_line_between_and_beyond_references():
    temps_C = np.array([20.0, 40.0, 70.0, 100.0, 130.0])
    nu_cSt = np.asarray(kinematic_viscosity_from_temperature(temps_C)) * 1e6
    x = np.log10(temps_C + 273.15)
    y = np.log10(np.log10(nu_cSt + 0.7))
    slope, intercept = np.polyfit(x, y, 1)
    np.testing.assert_allclose(y, slope * x + intercept, atol=1e-12)
    assert np.all(np.diff(nu_cSt) < 0)
    # a VG 32 turbine oil is roughly 80-100 cSt at 20 degC (VI ~ 100)
    assert 75.0 < nu_cSt[0] < 100.0


def test_dynamic_viscosity_is_density_times_kinematic_viscosity():
    t = 60.0
    rho = 860.0 * (1 - 6.4e-4 * (t - 15.0))
    assert oil_density_from_temperature(t) == pytest.approx(rho, rel=1e-12)
    assert viscosity_from_temperature(t) == pytest.approx(
        rho * kinematic_viscosity_from_temperature(t), rel=1e-12)
    assert viscosity_from_temperature(40.0) == pytest.approx(
        32e-6 * 860.0 * (1 - 6.4e-4 * 25.0), rel=1e-10)


# -------------------------------------------------------------------------------- gas ingestion
def test_gas_fraction_equals_reference_fraction_at_reference_pressure():
    beta0 = np.array([0.0, 0.05, 0.5, 0.95, 1.0])
    np.testing.assert_allclose(gas_volume_fraction(2.0e5, beta0, reference_pressure_Pa=2.0e5,
                                                   vapour_pressure_Pa=1.0e3), beta0, atol=1e-15)


def test_gas_fraction_matches_eq74_as_printed():
    p, beta0, p0, pv = np.array([1.2e5, 3.0e5, 5.0e5]), 0.7, 1.0e5, 2.0e3
    printed = 1.0 / (1.0 + (p - pv) / (p0 - pv) * (1.0 / beta0 - 1.0))
    np.testing.assert_allclose(gas_volume_fraction(p, beta0, p0, pv), printed, rtol=1e-13)


def test_gas_fraction_with_zero_vapour_pressure_is_boyles_law():
    # isothermal ideal gas carried by incompressible oil: V_gas/V_oil = beta0/(1-beta0) * P0/P
    beta0, p0, p = 0.8, 101325.0, np.array([101325.0, 2.5e5, 5.01325e5])
    gas_per_oil = beta0 / (1 - beta0) * p0 / p
    np.testing.assert_allclose(gas_volume_fraction(p, beta0, p0, 0.0),
                               gas_per_oil / (1 + gas_per_oil), rtol=1e-13)


def test_gas_fraction_falls_monotonically_to_zero_with_pressure():
    p = np.geomspace(101325.0, 1e12, 200)
    beta = gas_volume_fraction(p, 0.9)
    assert np.all(np.diff(beta) < 0)
    assert beta[0] == pytest.approx(0.9)
    assert beta[-1] < 1e-6
    assert gas_volume_fraction(500.0, 0.3, vapour_pressure_Pa=500.0) == 1.0  # P = Pv: all gas
    assert gas_volume_fraction(500.0, 0.0, vapour_pressure_Pa=500.0) == 0.0  # no gas to expand


def test_mixture_damping_is_eq73():
    np.testing.assert_allclose(mixture_damping(400.0, [0.0, 0.25, 1.0]), [400.0, 300.0, 0.0])


def test_gauge_supply_pressure_converts_to_absolute_film_pressure():
    supplies_MPa = np.array([0.0, 0.15, 0.25, 0.35, 0.4])  # the paper's SFD cases, §5
    np.testing.assert_allclose(absolute_film_pressure(supplies_MPa * 1e6),
                               101325.0 + supplies_MPa * 1e6, rtol=1e-15)
    assert absolute_film_pressure(0.4e6, ambient_pressure_Pa=9.5e4) == pytest.approx(4.95e5)


def test_sfd_damping_chains_short_bearing_gas_fraction_and_mixture():
    g = SFDGeometry(R, L, C)
    pure = np.pi * MU * R * L**3 / (2 * C**3)
    # unsupplied damper: P = P0 = ambient, beta = beta0
    assert sfd_damping(g, MU, 0.9, 0.0) == pytest.approx(0.1 * pure, rel=1e-12)
    # 0.4 MPa gauge: P = 501325 Pa abs, Eq. 74 with Pv = 0
    beta = 1 / (1 + 501325.0 / 101325.0 * (1 / 0.9 - 1))
    assert sfd_damping(g, MU, 0.9, 0.4e6) == pytest.approx((1 - beta) * pure, rel=1e-12)
    assert sfd_damping(g, MU, 1.0, 0.4e6) == 0.0  # all gas: no damping
    assert sfd_damping(g, MU, 0.0, 0.4e6) == pytest.approx(pure, rel=1e-12)  # pure oil
    # an explicit reference pressure other than ambient
    beta_ref = 1 / (1 + (201325.0 - 1e3) / (2e5 - 1e3) * (1 / 0.5 - 1))
    assert sfd_damping(g, MU, 0.5, 1e5, vapour_pressure_Pa=1e3, reference_pressure_Pa=2e5) == \
        pytest.approx((1 - beta_ref) * pure, rel=1e-12)


def test_sfd_damping_rises_with_supply_pressure_and_broadcasts_over_samples():
    g = SFDGeometry(R, L, C)
    beta0 = np.array([0.5, 0.9, 0.99, 0.999])
    supplies = np.array([[0.0], [0.15e6], [0.25e6], [0.35e6], [0.4e6]])
    damping = sfd_damping(g, np.full(4, MU), beta0, supplies)
    assert damping.shape == (5, 4)
    assert np.all(np.diff(damping, axis=0) > 0)
    assert np.all(np.diff(damping, axis=1) < 0)


# ---------------------------------------------------------------------------------- bad inputs
@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: SFDGeometry(-0.05, L, C), r"journal_radius_m must be > 0, got -0\.05"),
        (lambda: SFDGeometry(R, 0.0, C), r"land_length_m must be > 0, got 0\.0"),
        (lambda: SFDGeometry(R, L, [2e-4, -1e-5]),
         r"radial_clearance_m must be > 0, got -1e-05 \(at index 1\)"),
        (lambda: SFDGeometry(R, L, C, film="half"), r"film must be 'pi' or '2pi', got 'half'"),
        (lambda: SFDGeometry(R, L, C, orbit_eccentricity_ratio=1.0),
         r"orbit_eccentricity_ratio must be in \[0, 1\), got 1\.0"),
        (lambda: SFDGeometry(R, L, float("nan")), r"radial_clearance_m must be finite, got nan"),
        (lambda: short_bearing_damping(SFDGeometry(R, L, C), -0.01),
         r"viscosity_Pa_s must be >= 0, got -0\.01"),
        (lambda: gas_volume_fraction(2e5, 1.5), r"reference_gas_fraction must be in \[0, 1\], got 1\.5"),
        (lambda: gas_volume_fraction(2e5, -0.1), r"reference_gas_fraction must be in \[0, 1\], got -0\.1"),
        (lambda: gas_volume_fraction(-1.0, 0.5), r"film_pressure_Pa must be >= 0 .*got -1\.0"),
        (lambda: gas_volume_fraction(2e5, 0.5, vapour_pressure_Pa=-5.0),
         r"vapour_pressure_Pa must be >= 0 .*got -5\.0"),
        (lambda: gas_volume_fraction(1e3, 0.5, vapour_pressure_Pa=2e3),
         r"film_pressure_Pa must be >= vapour_pressure_Pa, got film_pressure_Pa=1000\.0 "
         r"and vapour_pressure_Pa=2000\.0"),
        (lambda: gas_volume_fraction(2e5, 0.5, reference_pressure_Pa=1e3, vapour_pressure_Pa=1e3),
         r"reference_pressure_Pa must be > vapour_pressure_Pa"),
        (lambda: mixture_damping(100.0, 1.2), r"beta must be in \[0, 1\], got 1\.2"),
        (lambda: mixture_damping(-100.0, 0.2), r"pure_oil_damping must be >= 0, got -100\.0"),
        (lambda: sfd_damping(SFDGeometry(R, L, C), MU, 0.5, -1e5),
         r"supply_pressure_gauge_Pa must be >= 0, got -100000\.0"),
        (lambda: sfd_damping(SFDGeometry(R, L, C), MU, 0.5, 1e5, ambient_pressure_Pa=0.0),
         r"ambient_pressure_Pa must be > 0, got 0\.0"),
        (lambda: viscosity_from_temperature(-300.0), r"temperature_C must be > -273\.15, got -300\.0"),
        (lambda: viscosity_from_temperature("hot"), r"temperature_C must be a number"),
        (lambda: Oil("x", 40.0, 32.0, 100.0, 40.0, 860.0), r"kinematic viscosity must fall"),
        (lambda: Oil("x", 40.0, 32.0, 40.0, 5.0, 860.0), r"temperature_2_C must differ"),
        (lambda: Oil("x", 40.0, 32.0, 100.0, 1.0, 860.0),
         r"kinematic_viscosity_2_mm2_s must be >= 2 mm\^2/s.*got 1\.0"),
        (lambda: Oil("x", 40.0, 32.0, 100.0, 5.0, -1.0), r"density_15C_kg_m3 must be > 0, got -1\.0"),
    ],
)
def test_bad_inputs_raise_value_error_naming_field_and_value(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_geometry_fields_that_do_not_broadcast_are_rejected():
    with pytest.raises(ValueError, match="SFDGeometry fields must broadcast"):
        SFDGeometry([0.05, 0.06], L, [1e-4, 2e-4, 3e-4])


def test_default_ambient_is_one_standard_atmosphere():
    assert STANDARD_ATMOSPHERE_PA == 101325.0
