"""Squeeze film damper (SFD) damping with gas ingestion, Dai et al. 2023, Eqs. (52), (73)-(74).

The paper models the SFD as a pure viscous damper ``cxx = cyy`` (Eq. 52) whose pure-oil value
``C_pureoil`` is reduced by entrained gas, ``C_mixture = (1 - beta) C_pureoil`` (Eq. 73), with the
gas volume fraction ``beta`` following Eq. (74). The paper gives neither the damper geometry nor a
damper model for ``C_pureoil``; this module supplies the classical short-bearing (Ocvirk) model of
an open-ended damper whose journal describes a centred circular orbit (CCO), an oil viscosity
model, and the gauge-to-absolute reading of the paper's supply pressures.

Sources
-------
* Short-bearing SFD coefficients for a CCO: Vance, J. M., *Rotordynamics of Turbomachinery*,
  Wiley (1988), ch. 6; Zeidan, F. Y., San Andres, L., Vance, J. M., "Design and application of
  squeeze film dampers in rotating machinery", Proc. 25th Turbomachinery Symposium, Texas A&M
  (1996), table 1; San Andres, L., *Squeeze film dampers: operation, models and technical
  issues*, Modern Lubrication Theory, Notes 13, Texas A&M University (2010). With
  ``h = c (1 - eps cos phi)`` and the short-bearing pressure
  ``p = (6 mu / h^3) (dh/dt) (z^2 - L^2/4)`` the forces per unit orbit velocity ``e w`` are

      2pi film:  C_tt = pi mu R L^3 / (c^3 (1 - eps^2)^(3/2)),   C_rr = 0
      pi film:   C_tt = pi mu R L^3 / (2 c^3 (1 - eps^2)^(3/2)),
                 C_rr = 2 mu R L^3 eps / (c^3 (1 - eps^2)^2)

  (``F_t = -C_tt e w`` opposes the whirl velocity; ``F_r = -C_rr e w`` points to the damper
  centre). ``tests/test_sfd.py`` re-derives them by solving the Reynolds equation numerically.
* Gas volume fraction, Eq. (74): the isothermal bubbly-mixture model of Diaz, S. E.,
  San Andres, L., "A model for squeeze film dampers operating with air entrainment and
  validation with experiments", ASME J. Tribol. 123 (2001) 125-133.
* Viscosity-temperature: Walther equation as standardised in ASTM D341 (simplified form, valid
  for kinematic viscosities above about 2 mm^2/s).

All inputs are SI unless a field name says otherwise, and every public function broadcasts over
NumPy arrays (one element per sample of the UQ layer); scalar inputs give a ``float`` back.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uqspline.physics.arrays import FloatOrArray, as_array as _as_array, out as _out, require as _require
from uqspline.physics.arrays import require_ordered as _require_ordered, stored as _stored
from uqspline.physics.oil import (ISO_VG32_TURBINE_OIL, MIL_PRF_23699_OIL, Oil, kinematic_viscosity_from_temperature,
                                  oil_density_from_temperature, viscosity_from_temperature)

__all__ = [
    "STANDARD_ATMOSPHERE_PA",
    "DEFAULT_VAPOUR_PRESSURE_PA",
    "SFDGeometry",
    "short_bearing_damping",
    "short_bearing_radial_force_coefficient",
    "short_bearing_equivalent_stiffness",
    "Oil",
    "ISO_VG32_TURBINE_OIL",
    "MIL_PRF_23699_OIL",
    "kinematic_viscosity_from_temperature",
    "oil_density_from_temperature",
    "viscosity_from_temperature",
    "absolute_film_pressure",
    "gas_volume_fraction",
    "mixture_damping",
    "sfd_damping",
    "peak_dynamic_pressure",
    "flooded_film",
]


STANDARD_ATMOSPHERE_PA = 101325.0
"""Ambient (and default reference) pressure P0 of Eq. (74), Pa absolute."""

DEFAULT_VAPOUR_PRESSURE_PA = 0.0
"""Default vapour pressure Pv of Eq. (74), Pa absolute.

Lubricating and turbine oils have vapour pressures below about 10 Pa at rig temperatures (safety
data sheets quote "< 0.01 kPa at 20 degC"), i.e. below 1e-4 of the film pressures of Eq. (74);
0 Pa is used so that the default does not pretend to a precision the paper does not have. Pass a
value to model a volatile fluid (e.g. the fuel the paper mentions for engine dampers, §5).
"""

_ABSOLUTE_ZERO_C = -273.15
_FILMS = ("pi", "2pi")


# ------------------------------------------------------------------------------------ geometry
@dataclass(frozen=True)
class SFDGeometry:
    """Geometry and orbit of an open-ended squeeze film damper.

    Parameters
    ----------
    journal_radius_m : float or array
        Journal (damper) radius R, m.
    land_length_m : float or array
        Axial length L of the damper land, m. The short-bearing model assumes L/(2R) <~ 0.5.
    radial_clearance_m : float or array
        Radial clearance c, m.
    film : {'pi', '2pi'}
        'pi': cavitated (half) film, the usual state of an unpressurised or lightly pressurised
        damper (Gumbel condition: sub-ambient pressures do not act); '2pi': full film, for a
        damper supplied well above the dynamic pressure.
    orbit_eccentricity_ratio : float or array
        eps = e/c of the centred circular orbit, 0 <= eps < 1. The default 0 is the small-orbit
        limit, the one consistent with the linear rotor model of Eqs. (52)-(58).

    Notes
    -----
    Numeric fields may be arrays (e.g. sampled clearances); they must broadcast with each other
    and with the viscosity passed to the damping functions. Array-valued instances cannot be
    compared with ``==``.
    """

    journal_radius_m: FloatOrArray
    land_length_m: FloatOrArray
    radial_clearance_m: FloatOrArray
    film: Literal["pi", "2pi"] = "pi"
    orbit_eccentricity_ratio: FloatOrArray = 0.0

    def __post_init__(self) -> None:
        for name in ("journal_radius_m", "land_length_m", "radial_clearance_m"):
            arr = _as_array(name, getattr(self, name))
            _require(name, arr, arr > 0, "> 0")
            object.__setattr__(self, name, _stored(arr))
        eps = _as_array("orbit_eccentricity_ratio", self.orbit_eccentricity_ratio)
        _require("orbit_eccentricity_ratio", eps, (eps >= 0) & (eps < 1), "in [0, 1)")
        object.__setattr__(self, "orbit_eccentricity_ratio", _stored(eps))
        if self.film not in _FILMS:
            raise ValueError(f"film must be 'pi' or '2pi', got {self.film!r}")
        try:
            np.broadcast_shapes(
                *(np.shape(getattr(self, n)) for n in
                  ("journal_radius_m", "land_length_m", "radial_clearance_m",
                   "orbit_eccentricity_ratio"))
            )
        except ValueError as exc:
            raise ValueError(f"SFDGeometry fields must broadcast together: {exc}") from exc


def _viscosity(viscosity_Pa_s: ArrayLike) -> NDArray[np.float64]:
    mu = _as_array("viscosity_Pa_s", viscosity_Pa_s)
    _require("viscosity_Pa_s", mu, mu >= 0, ">= 0")
    return mu


def _short_bearing_scale(geometry: SFDGeometry, mu: NDArray[np.float64]) -> NDArray[np.float64]:
    """mu R L^3 / c^3, N s/m: the common factor of all short-bearing coefficients."""
    return (mu * np.asarray(geometry.journal_radius_m) * np.asarray(geometry.land_length_m) ** 3
            / np.asarray(geometry.radial_clearance_m) ** 3)


def short_bearing_damping(geometry: SFDGeometry, viscosity_Pa_s: ArrayLike) -> FloatOrArray:
    """Direct damping C_pureoil of an open-ended short SFD on a centred circular orbit, N s/m.

    The pure-oil coefficient ``cxx = cyy`` of Eq. (52), used as ``C_pureoil`` in Eq. (73)::

        pi film:   C = pi mu R L^3 / (2 c^3 (1 - eps^2)^(3/2))
        2pi film:  C = pi mu R L^3 / (c^3 (1 - eps^2)^(3/2))

    (Vance 1988, ch. 6; Zeidan, San Andres & Vance 1996, table 1.)

    Parameters
    ----------
    geometry : SFDGeometry
        Damper geometry, film model and orbit eccentricity ratio.
    viscosity_Pa_s : float or array
        Dynamic viscosity of the (pure) oil, Pa s; see :func:`viscosity_from_temperature`.

    Returns
    -------
    float or ndarray
        Tangential (direct) damping, N s/m, broadcast over the inputs.

    Examples
    --------
    >>> g = SFDGeometry(journal_radius_m=0.05, land_length_m=0.02, radial_clearance_m=2e-4)
    >>> round(short_bearing_damping(g, 0.02), 1)   # pi * 0.02 * 0.05 * 0.02**3 / (2 * 2e-4**3)
    1570.8
    """
    mu = _viscosity(viscosity_Pa_s)
    eps = np.asarray(geometry.orbit_eccentricity_ratio)
    film_factor = 0.5 if geometry.film == "pi" else 1.0
    return _out(film_factor * np.pi * _short_bearing_scale(geometry, mu) / (1 - eps**2) ** 1.5)


def short_bearing_radial_force_coefficient(
    geometry: SFDGeometry, viscosity_Pa_s: ArrayLike
) -> FloatOrArray:
    """Radial force coefficient C_rr of a short SFD on a centred circular orbit, N s/m.

    ``F_r = -C_rr e w`` with e the orbit radius and w the whirl frequency: on the pi film the
    radial force points to the damper centre and acts as a stiffness ``C_rr w`` (see
    :func:`short_bearing_equivalent_stiffness`); on the 2pi film it vanishes by symmetry::

        pi film:   C_rr = 2 mu R L^3 eps / (c^3 (1 - eps^2)^2)
        2pi film:  C_rr = 0

    (Vance 1988, ch. 6; Zeidan, San Andres & Vance 1996, table 1.) It is zero in the small-orbit
    limit eps -> 0, which is why the linear rotor model (Eq. 52) carries damping only.

    Parameters
    ----------
    geometry : SFDGeometry
        Damper geometry, film model and orbit eccentricity ratio.
    viscosity_Pa_s : float or array
        Dynamic viscosity of the oil, Pa s.

    Returns
    -------
    float or ndarray
        Radial force coefficient, N s/m.
    """
    mu = _viscosity(viscosity_Pa_s)
    eps = np.asarray(geometry.orbit_eccentricity_ratio)
    coefficient = 2.0 * _short_bearing_scale(geometry, mu) * eps / (1 - eps**2) ** 2
    # the full film is symmetric about the line of centres: no net radial force
    return _out(np.zeros_like(coefficient) if geometry.film == "2pi" else coefficient)


def short_bearing_equivalent_stiffness(
    geometry: SFDGeometry, viscosity_Pa_s: ArrayLike, whirl_frequency_rad_s: ArrayLike
) -> FloatOrArray:
    """Equivalent direct stiffness ``K = C_rr w`` of the pi film on a centred circular orbit, N/m.

    Not used by the rotor model of Eq. (52), which has no SFD stiffness; given so that the
    size of the neglected term can be checked for a finite orbit.

    Parameters
    ----------
    geometry, viscosity_Pa_s
        As :func:`short_bearing_radial_force_coefficient`.
    whirl_frequency_rad_s : float or array
        Whirl frequency w of the orbit, rad/s, >= 0.

    Returns
    -------
    float or ndarray
        Equivalent stiffness, N/m (0 for the 2pi film and for eps = 0).
    """
    w = _as_array("whirl_frequency_rad_s", whirl_frequency_rad_s)
    _require("whirl_frequency_rad_s", w, w >= 0, ">= 0")
    return _out(np.asarray(short_bearing_radial_force_coefficient(geometry, viscosity_Pa_s)) * w)


# ------------------------------------------------------------------------------ gas ingestion
def absolute_film_pressure(
    supply_pressure_gauge_Pa: ArrayLike, ambient_pressure_Pa: ArrayLike = STANDARD_ATMOSPHERE_PA
) -> FloatOrArray:
    """Mean film pressure, Pa absolute, from the paper's gauge supply pressure.

    Reading taken (the paper, §5, lists supply pressures 0, 0.15, 0.25, 0.35, 0.4 MPa without
    saying gauge or absolute, while Eq. 74 needs absolute pressures): the supply pressures are
    gauge, and the mean film pressure of the damper equals the supply pressure,
    ``P = P_ambient + P_supply,gauge``. The dynamic squeeze pressure oscillates about this mean
    over a whirl cycle; using the mean gives one effective damping coefficient, as the linear
    model of Eq. (52) needs.

    Parameters
    ----------
    supply_pressure_gauge_Pa : float or array
        Oil supply pressure above ambient, Pa (>= 0; 0 = unsupplied damper).
    ambient_pressure_Pa : float or array
        Ambient pressure, Pa absolute (> 0).
    """
    supply = _as_array("supply_pressure_gauge_Pa", supply_pressure_gauge_Pa)
    _require("supply_pressure_gauge_Pa", supply, supply >= 0, ">= 0")
    ambient = _as_array("ambient_pressure_Pa", ambient_pressure_Pa)
    _require("ambient_pressure_Pa", ambient, ambient > 0, "> 0")
    return _out(ambient + supply)


def gas_volume_fraction(
    film_pressure_Pa: ArrayLike,
    reference_gas_fraction: ArrayLike,
    reference_pressure_Pa: ArrayLike = STANDARD_ATMOSPHERE_PA,
    vapour_pressure_Pa: ArrayLike = DEFAULT_VAPOUR_PRESSURE_PA,
) -> FloatOrArray:
    """Gas volume fraction beta of the oil-gas mixture at film pressure P, Eq. (74).

    ::

        beta = 1 / (1 + (P - Pv) / (P0 - Pv) * (1/beta0 - 1))

    evaluated in the equivalent form ``beta0 (P0-Pv) / (beta0 (P0-Pv) + (1-beta0) (P-Pv))`` so
    that beta0 = 0 (pure oil: beta = 0) and beta0 = 1 (pure gas: beta = 1) are exact. For
    Pv = 0 this is Boyle's law for the entrained gas, which keeps its mass as it is compressed.

    Parameters
    ----------
    film_pressure_Pa : float or array
        Film pressure P, Pa absolute, with Pv <= P.
    reference_gas_fraction : float or array
        beta0, the gas volume fraction at the reference pressure, in [0, 1].
    reference_pressure_Pa : float or array
        P0, Pa absolute, > Pv (default: one standard atmosphere).
    vapour_pressure_Pa : float or array
        Pv, Pa absolute, >= 0 (default :data:`DEFAULT_VAPOUR_PRESSURE_PA`).

    Returns
    -------
    float or ndarray
        beta in [0, 1]; beta = beta0 at P = P0, falls monotonically to 0 as P grows, and is
        1 at P = Pv for beta0 > 0.
    """
    p = _as_array("film_pressure_Pa", film_pressure_Pa)
    _require("film_pressure_Pa", p, p >= 0, ">= 0 (absolute pressure)")
    beta0 = _as_array("reference_gas_fraction", reference_gas_fraction)
    _require("reference_gas_fraction", beta0, (beta0 >= 0) & (beta0 <= 1), "in [0, 1]")
    p0 = _as_array("reference_pressure_Pa", reference_pressure_Pa)
    _require("reference_pressure_Pa", p0, p0 > 0, "> 0 (absolute pressure)")
    pv = _as_array("vapour_pressure_Pa", vapour_pressure_Pa)
    _require("vapour_pressure_Pa", pv, pv >= 0, ">= 0 (absolute pressure)")
    _require_ordered("vapour_pressure_Pa", pv, "reference_pressure_Pa", p0, strict=True)
    _require_ordered("vapour_pressure_Pa", pv, "film_pressure_Pa", p, strict=False)
    gas_term = beta0 * (p0 - pv)
    oil_term = (1.0 - beta0) * (p - pv)
    denominator = gas_term + oil_term
    # denominator == 0 only for beta0 = 0 at P = Pv: no gas to expand, so beta = 0.
    beta = np.divide(gas_term, denominator, out=np.zeros(np.broadcast(gas_term, oil_term).shape),
                     where=denominator > 0)
    return _out(beta)


def mixture_damping(pure_oil_damping: ArrayLike, beta: ArrayLike) -> FloatOrArray:
    """Damping of the SFD running on an oil-gas mixture, Eq. (73): ``(1 - beta) C_pureoil``.

    Parameters
    ----------
    pure_oil_damping : float or array
        C_pureoil, N s/m (>= 0), e.g. from :func:`short_bearing_damping`.
    beta : float or array
        Gas volume fraction in [0, 1], e.g. from :func:`gas_volume_fraction`.

    Returns
    -------
    float or ndarray
        C_mixture, N s/m.
    """
    c_pure = _as_array("pure_oil_damping", pure_oil_damping)
    _require("pure_oil_damping", c_pure, c_pure >= 0, ">= 0")
    b = _as_array("beta", beta)
    _require("beta", b, (b >= 0) & (b <= 1), "in [0, 1]")
    return _out((1.0 - b) * c_pure)


def sfd_damping(
    geometry: SFDGeometry,
    viscosity_Pa_s: ArrayLike,
    reference_gas_fraction: ArrayLike,
    supply_pressure_gauge_Pa: ArrayLike,
    ambient_pressure_Pa: ArrayLike = STANDARD_ATMOSPHERE_PA,
    vapour_pressure_Pa: ArrayLike = DEFAULT_VAPOUR_PRESSURE_PA,
    reference_pressure_Pa: ArrayLike | None = None,
) -> FloatOrArray:
    """SFD damping ``cxx = cyy`` of Eq. (52) with gas ingestion, Eqs. (73)-(74), N s/m.

    Chain: gauge supply pressure -> absolute mean film pressure (:func:`absolute_film_pressure`)
    -> gas fraction beta (Eq. 74) -> ``(1 - beta) C_pureoil`` (Eq. 73) with C_pureoil from the
    short-bearing model (:func:`short_bearing_damping`).

    Parameters
    ----------
    geometry : SFDGeometry
        Damper geometry and film model.
    viscosity_Pa_s : float or array
        Dynamic viscosity of the oil, Pa s.
    reference_gas_fraction : float or array
        beta0 in [0, 1]. With the default reference pressure it is the gas fraction of the
        unsupplied damper: beta0 near 1 gives the "minuscule" residual damping of the tests
        without SFD oil (§5); beta0 = 1 gives zero damping, beta0 = 0 the pure-oil damping.
    supply_pressure_gauge_Pa : float or array
        Oil supply pressure, Pa gauge (the paper's 0-0.4 MPa, §5), >= 0.
    ambient_pressure_Pa : float or array
        Ambient pressure, Pa absolute.
    vapour_pressure_Pa : float or array
        Pv of Eq. (74), Pa absolute.
    reference_pressure_Pa : float or array, optional
        P0 of Eq. (74), Pa absolute; default: the ambient pressure, so that an unsupplied
        damper has beta = beta0.

    Returns
    -------
    float or ndarray
        C_mixture, N s/m, broadcast over all array inputs.

    Examples
    --------
    >>> g = SFDGeometry(journal_radius_m=0.05, land_length_m=0.02, radial_clearance_m=2e-4)
    >>> round(sfd_damping(g, 0.02, reference_gas_fraction=0.5, supply_pressure_gauge_Pa=0.0), 1)
    785.4
    """
    p0 = ambient_pressure_Pa if reference_pressure_Pa is None else reference_pressure_Pa
    p_film = absolute_film_pressure(supply_pressure_gauge_Pa, ambient_pressure_Pa)
    beta = gas_volume_fraction(p_film, reference_gas_fraction, p0, vapour_pressure_Pa)
    return mixture_damping(short_bearing_damping(geometry, viscosity_Pa_s), beta)


def peak_dynamic_pressure(geometry: SFDGeometry, viscosity_Pa_s: ArrayLike, whirl_rad_s: ArrayLike,
                          orbit_eccentricity_ratio: ArrayLike) -> FloatOrArray:
    """Peak dynamic (squeeze) pressure of the short-bearing film on a centred circular orbit, Pa.

    From the short-bearing pressure p = (6 mu / h^3)(dh/dt)(z^2 - L^2/4) with h = c(1 + eps cos t)
    and dh/dt = -c eps w sin t, at mid-land z = 0::

        p_dyn = (3/2) mu w eps L^2 / c^2 * max_t |sin t| / (1 + eps cos t)^3

    (about 1.5 mu w eps L^2 / c^2 for a small orbit; Zeidan, San Andres & Vance 1996, §"film
    cavitation"). The maximum over t is taken on a 1-degree grid.
    """
    mu = _viscosity(viscosity_Pa_s)
    eps = np.asarray(orbit_eccentricity_ratio, dtype=float)
    t = np.radians(np.arange(0.0, 360.0, 1.0))
    shape = np.broadcast(eps, mu).shape
    e = np.reshape(np.broadcast_to(eps, shape), shape + (1,))
    factor = np.max(np.abs(np.sin(t)) / (1 + e * np.cos(t)) ** 3, axis=-1)
    w = np.asarray(whirl_rad_s, dtype=float)
    L, c = np.asarray(geometry.land_length_m), np.asarray(geometry.radial_clearance_m)
    return _out(1.5 * mu * w * eps * L**2 / c**2 * factor)


def flooded_film(geometry: SFDGeometry, viscosity_Pa_s: ArrayLike, supply_pressure_gauge_Pa: ArrayLike,
                 whirl_rad_s: ArrayLike, orbit_eccentricity_ratio: ArrayLike):
    """True where the damper runs a full (2pi) film: the gauge supply pressure is at least the
    peak dynamic pressure (:func:`peak_dynamic_pressure`), so the film pressure nowhere falls
    below ambient and no air is drawn in (the design rule for open-ended dampers: Zeidan,
    San Andres & Vance 1996; San Andres 2010, Notes 13). Otherwise the film cavitates (pi film).
    An unsupplied damper (0 Pa gauge) is cavitated for any orbit > 0; a vanishing orbit (the
    linear limit) never cavitates."""
    supply = np.asarray(supply_pressure_gauge_Pa, dtype=float)
    p_dyn = peak_dynamic_pressure(geometry, viscosity_Pa_s, whirl_rad_s, orbit_eccentricity_ratio)
    return supply >= p_dyn
