"""Lubricating oil: viscosity and density against temperature (for the SFD's pure-oil damping).

Viscosity-temperature: Walther equation as standardised in ASTM D341 (simplified form, valid for
kinematic viscosities above about 2 mm^2/s); density by linear thermal expansion. Every
function broadcasts over NumPy arrays; scalar inputs give a ``float`` back.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from uqspline.physics.arrays import FloatOrArray, as_array as _as_array, out as _out, require as _require

__all__ = ["ISO_VG32_TURBINE_OIL", "MIL_PRF_23699_OIL", "Oil", "kinematic_viscosity_from_temperature",
           "oil_density_from_temperature", "viscosity_from_temperature"]

_ABSOLUTE_ZERO_C = -273.15


@dataclass(frozen=True)
class Oil:
    """A lubricating oil described by two kinematic viscosities and a density.

    The viscosity between and around the two reference points follows the Walther equation
    (ASTM D341, simplified form)::

        log10(log10(nu + 0.7)) = A - B log10(T),   nu in mm^2/s, T in K,

    with A and B fixed by the two points. The density follows a linear thermal expansion
    ``rho(T) = rho_15 (1 - alpha (T - 15 degC))``.

    Parameters
    ----------
    name : str
        Label for reports.
    temperature_1_C, kinematic_viscosity_1_mm2_s : float
        First reference point (typically 40 degC), degC and mm^2/s (cSt).
    temperature_2_C, kinematic_viscosity_2_mm2_s : float
        Second reference point (typically 100 degC), degC and mm^2/s (cSt). Viscosity must
        fall with temperature; both viscosities must be >= 2 mm^2/s, the range of the
        simplified Walther form.
    density_15C_kg_m3 : float
        Density at 15 degC, kg/m^3.
    thermal_expansion_per_K : float
        Volumetric expansion coefficient alpha, 1/K (6.4e-4 /K is typical of mineral oils).
    """

    name: str
    temperature_1_C: float
    kinematic_viscosity_1_mm2_s: float
    temperature_2_C: float
    kinematic_viscosity_2_mm2_s: float
    density_15C_kg_m3: float
    thermal_expansion_per_K: float = 6.4e-4

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        for field_name in ("temperature_1_C", "temperature_2_C"):
            arr = _as_array(field_name, getattr(self, field_name))
            _require(field_name, arr, arr > _ABSOLUTE_ZERO_C, f"> {_ABSOLUTE_ZERO_C}")
            object.__setattr__(self, field_name, float(arr))
        for field_name in ("kinematic_viscosity_1_mm2_s", "kinematic_viscosity_2_mm2_s"):
            arr = _as_array(field_name, getattr(self, field_name))
            _require(field_name, arr, arr >= 2.0,
                     ">= 2 mm^2/s (range of the simplified Walther/ASTM D341 form)")
            object.__setattr__(self, field_name, float(arr))
        rho = _as_array("density_15C_kg_m3", self.density_15C_kg_m3)
        _require("density_15C_kg_m3", rho, rho > 0, "> 0")
        object.__setattr__(self, "density_15C_kg_m3", float(rho))
        alpha = _as_array("thermal_expansion_per_K", self.thermal_expansion_per_K)
        _require("thermal_expansion_per_K", alpha, (alpha >= 0) & (alpha < 0.01), "in [0, 0.01)")
        object.__setattr__(self, "thermal_expansion_per_K", float(alpha))
        if self.temperature_1_C == self.temperature_2_C:
            raise ValueError(
                f"temperature_2_C must differ from temperature_1_C, got {self.temperature_2_C!r}")
        hot_is_2 = self.temperature_2_C > self.temperature_1_C
        thinner_hot = (self.kinematic_viscosity_2_mm2_s < self.kinematic_viscosity_1_mm2_s
                       if hot_is_2 else
                       self.kinematic_viscosity_1_mm2_s < self.kinematic_viscosity_2_mm2_s)
        if not thinner_hot:
            raise ValueError(
                "kinematic viscosity must fall with temperature, got "
                f"kinematic_viscosity_1_mm2_s={self.kinematic_viscosity_1_mm2_s!r} at "
                f"{self.temperature_1_C!r} degC and kinematic_viscosity_2_mm2_s="
                f"{self.kinematic_viscosity_2_mm2_s!r} at {self.temperature_2_C!r} degC")


ISO_VG32_TURBINE_OIL = Oil(
    name="ISO VG 32 mineral turbine oil",
    temperature_1_C=40.0, kinematic_viscosity_1_mm2_s=32.0,
    temperature_2_C=100.0, kinematic_viscosity_2_mm2_s=5.4,
    density_15C_kg_m3=860.0,
)
"""Default oil: ISO VG 32 mineral turbine oil (e.g. L-TSA 32 to GB 11120, ISO 8068).

32 mm^2/s at 40 degC is the ISO 3448 mid-point of grade VG 32; 5.4 mm^2/s at 100 degC
corresponds to a viscosity index of about 100; 860 kg/m^3 at 15 degC is typical of such oils.
The paper does not name its oil (§5); a VG 32 turbine oil is the usual lubricant of test rigs
and of industrial SFDs, hence the default. Its viscosity is an assumption of the rig.
"""

MIL_PRF_23699_OIL = Oil(
    name="MIL-PRF-23699-like 5 cSt synthetic ester jet oil",
    temperature_1_C=40.0, kinematic_viscosity_1_mm2_s=25.0,
    temperature_2_C=100.0, kinematic_viscosity_2_mm2_s=5.0,
    density_15C_kg_m3=1000.0, thermal_expansion_per_K=7.0e-4,
)
"""Aero-engine alternative: a 5 cSt ester oil of the MIL-PRF-23699 kind.

The specification asks 4.9-5.4 mm^2/s at 100 degC and at least 23 mm^2/s at 40 degC; 25 mm^2/s
is a round typical value; esters of this class weigh about 1000 kg/m^3 at 15 degC.
"""


def _walther(value_mm2_s: float) -> float:
    return float(np.log10(np.log10(value_mm2_s + 0.7)))


def _temperature(temperature_C: ArrayLike):
    t = _as_array("temperature_C", temperature_C)
    _require("temperature_C", t, t > _ABSOLUTE_ZERO_C, f"> {_ABSOLUTE_ZERO_C}")
    return t


def kinematic_viscosity_from_temperature(
    temperature_C: ArrayLike, oil: Oil = ISO_VG32_TURBINE_OIL
) -> FloatOrArray:
    """Kinematic viscosity nu(T) of ``oil`` by the Walther equation (ASTM D341), m^2/s.

    Parameters
    ----------
    temperature_C : float or array
        Oil temperature, degC (> -273.15).
    oil : Oil
        The oil; default :data:`ISO_VG32_TURBINE_OIL`.

    Returns
    -------
    float or ndarray
        Kinematic viscosity, m^2/s. Outside the two reference temperatures the value is an
        extrapolation; ASTM D341 considers the form reliable while nu stays above ~2 mm^2/s.
    """
    t = _temperature(temperature_C)
    log_t1 = np.log10(oil.temperature_1_C - _ABSOLUTE_ZERO_C)
    log_t2 = np.log10(oil.temperature_2_C - _ABSOLUTE_ZERO_C)
    w1 = _walther(oil.kinematic_viscosity_1_mm2_s)
    w2 = _walther(oil.kinematic_viscosity_2_mm2_s)
    slope_b = (w1 - w2) / (log_t2 - log_t1)
    intercept_a = w1 + slope_b * log_t1
    walther = intercept_a - slope_b * np.log10(t - _ABSOLUTE_ZERO_C)
    nu_mm2_s = 10.0 ** (10.0 ** walther) - 0.7
    return _out(nu_mm2_s * 1e-6)


def oil_density_from_temperature(
    temperature_C: ArrayLike, oil: Oil = ISO_VG32_TURBINE_OIL
) -> FloatOrArray:
    """Density rho(T) = rho_15 (1 - alpha (T - 15 degC)) of ``oil`` at ``temperature_C`` (degC), kg/m^3;
    parameters as :func:`kinematic_viscosity_from_temperature`."""
    t = _temperature(temperature_C)
    rho = oil.density_15C_kg_m3 * (1.0 - oil.thermal_expansion_per_K * (t - 15.0))
    _require("temperature_C", t, rho > 0, "low enough for a positive linearised density")
    return _out(rho)


def viscosity_from_temperature(
    temperature_C: ArrayLike, oil: Oil = ISO_VG32_TURBINE_OIL
) -> FloatOrArray:
    """Dynamic viscosity mu(T) = rho(T) nu(T) of ``oil`` at ``temperature_C`` (degC), Pa s; parameters
    as :func:`kinematic_viscosity_from_temperature`.

    Examples
    --------
    >>> round(viscosity_from_temperature(40.0), 5)   # 32e-6 m^2/s * 860 (1 - 6.4e-4 * 25) kg/m^3
    0.02708
    """
    nu = np.asarray(kinematic_viscosity_from_temperature(temperature_C, oil))
    rho = np.asarray(oil_density_from_temperature(temperature_C, oil))
    return _out(nu * rho)
