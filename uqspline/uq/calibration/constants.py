"""What the calibration needs from the rig: wn, the slip threshold, clearances, the SFD of Eqs. 73–74.

:func:`rig_constants` reads them once (:class:`RigConstants`, no hidden state);
:func:`sfd_damping` is the SFD damping of a test from β0 and its supply pressure, in NumPy or
PyTensor; :func:`forward_samples` builds the sample table of :func:`uqspline.forward` for
calibration parameters.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from uqspline.forward import forward
from uqspline.physics.model import build_model
from uqspline.rig import Rig

__all__ = ["RigConstants", "forward_samples", "rig_constants", "sfd_damping"]


@dataclass(frozen=True)
class RigConstants:
    """Numbers of the rig the likelihood uses, read once (no hidden state).

    Attributes
    ----------
    first_critical_speed_rpm : wn (independent of μ, T, clearance and SFD damping in the model;
        checked by :func:`fit_threshold_surrogate`).
    slip_threshold_Nm : the largest slip threshold of μT over the couplings (§3.3): the rotor
        is locked (every coupling sticks) when μT reaches it.
    analytic_locking : True when ``model.slip_criterion == "constant"``: then locking is the
        closed-form γ = μT / slip threshold ≥ 1; otherwise the forward model decides.
    design_clearances_m : radial clearance of each coupling in the rig file (``clearance_scale``
        multiplies them).
    sfd_pure_oil_damping_N_s_per_m : C_pureoil of Eq. 73.
    sfd_reference_pressure_Pa, sfd_vapour_pressure_Pa, sfd_ambient_pressure_Pa : P0, Pv and the
        ambient pressure of Eq. 74 (absolute; the supply pressure is gauge).
    sfd_flooded_from_gauge_Pa : under ``sfd.film = "auto"`` the gauge supply pressure from which
        the film is full (2π, twice the cavitated damping; the peak dynamic pressure,
        :func:`uqspline.physics.sfd.flooded_film`); inf when the film never changes.
    amplitude_law : the rig's ``model.amplitude_law``.
    speed_range_rpm : the rig's analysed range.
    """

    first_critical_speed_rpm: float
    slip_threshold_Nm: float
    analytic_locking: bool
    design_clearances_m: Mapping[str, float]
    sfd_pure_oil_damping_N_s_per_m: float
    sfd_reference_pressure_Pa: float
    sfd_vapour_pressure_Pa: float
    sfd_ambient_pressure_Pa: float
    amplitude_law: str
    speed_range_rpm: tuple[float, float]
    sfd_flooded_from_gauge_Pa: float = float("inf")


def rig_constants(rig: Rig) -> RigConstants:
    """Read :class:`RigConstants` from the rig (one forward call gives wn and C_pureoil)."""
    from uqspline.physics import sfd as sfdlib

    d = rig.data
    s = d.get("sfd")
    if s is None:
        raise ValueError("the rig has no [sfd] table: the SFD gas fraction cannot be calibrated")
    if "damping_N_s_per_m" in s:
        raise ValueError("sfd.damping_N_s_per_m is given directly in the rig: the gas fraction beta0 of "
                         "Eq. 74 does not act; remove it to calibrate sfd_gas_fraction")
    couplings = d["couplings"]
    clearances = {name: float(c["clearance_m"]) for name, c in couplings.items()}
    slip = max(float(c.get("slip_threshold_Nm", 0.48)) for c in couplings.values())
    probe = pd.DataFrame({"mu": [0.0], "sfd_gas_fraction": [0.0], "sfd_supply_pressure_Pa": [0.0]})
    out = forward(rig, probe).iloc[0]
    if out["status"] == "failed":
        raise ValueError(f"the rig's forward model fails at mu = 0: {out['message']}")
    amb = float(s.get("ambient_pressure_Pa", sfdlib.STANDARD_ATMOSPHERE_PA))
    sfd_model = build_model(rig).sfd
    flooded_from = float("inf")
    if sfd_model.film_auto and not bool(sfd_model.flooded(0.0)):
        flooded_from = float(sfdlib.peak_dynamic_pressure(sfd_model.geometry, sfd_model.viscosity_Pa_s,
                                                          sfd_model.dynamic_pressure_whirl_rad_s,
                                                          sfd_model.dynamic_pressure_orbit_ratio))
    m = d.get("model", {})
    lo, hi = d["operating"]["speed_range_rpm"]
    return RigConstants(
        first_critical_speed_rpm=float(out["first_critical_speed_rpm"]),
        slip_threshold_Nm=slip,
        analytic_locking=m.get("slip_criterion", "constant") == "constant",
        design_clearances_m=clearances,
        sfd_pure_oil_damping_N_s_per_m=float(out["sfd_damping_N_s_per_m"]),
        sfd_reference_pressure_Pa=float(s.get("reference_pressure_Pa", amb)),
        sfd_vapour_pressure_Pa=float(s.get("vapour_pressure_Pa", sfdlib.DEFAULT_VAPOUR_PRESSURE_PA)),
        sfd_ambient_pressure_Pa=amb,
        amplitude_law=str(m.get("amplitude_law", "X0")),
        speed_range_rpm=(float(lo), float(hi)),
        sfd_flooded_from_gauge_Pa=flooded_from,
    )


def sfd_damping(gas_fraction, supply_pressure_gauge_Pa, constants: RigConstants, xp=np):
    """SFD damping (N·s/m) from β0 and the gauge supply pressure, Eqs. 73–74.

    ``β = β0 (P0 − Pv) / (β0 (P0 − Pv) + (1 − β0)(P − Pv))`` with P = ambient + supply (absolute),
    then ``(1 − β) C_pureoil``. The same reading as :func:`uqspline.physics.sfd.sfd_damping`, written
    with ``+ - * /`` and ``where`` only so that ``xp = pytensor.tensor`` works (a test checks it
    against the forward model). At zero supply P = P0 and β = β0. Under ``film = "auto"`` the
    damping doubles from ``constants.sfd_flooded_from_gauge_Pa`` on (the full film).
    """
    p0 = constants.sfd_reference_pressure_Pa - constants.sfd_vapour_pressure_Pa
    p = constants.sfd_ambient_pressure_Pa + supply_pressure_gauge_Pa - constants.sfd_vapour_pressure_Pa
    beta = gas_fraction * p0 / (gas_fraction * p0 + (1.0 - gas_fraction) * p)
    c = (1.0 - beta) * constants.sfd_pure_oil_damping_N_s_per_m
    if not np.isfinite(constants.sfd_flooded_from_gauge_Pa):
        return c
    if isinstance(supply_pressure_gauge_Pa, (int, float, np.number, np.ndarray)):  # known pressures: a factor
        return c * (1.0 + (np.asarray(supply_pressure_gauge_Pa) >= constants.sfd_flooded_from_gauge_Pa))
    return xp.where(supply_pressure_gauge_Pa >= constants.sfd_flooded_from_gauge_Pa, 2.0 * c, c)


def forward_samples(constants: RigConstants, mu, torque_Nm, clearance_scale, supply_gauge_Pa,
                    gas_fraction=None, damping_N_s_per_m=None) -> pd.DataFrame:
    """The sample table of :func:`uqspline.forward` for calibration parameters."""
    n = len(np.atleast_1d(mu))
    cols: dict[str, Any] = {"mu": np.broadcast_to(np.asarray(mu, float), n),
                            "torque_Nm": np.broadcast_to(np.asarray(torque_Nm, float), n)}
    scale = np.broadcast_to(np.asarray(clearance_scale, float), n)
    for name, c in constants.design_clearances_m.items():
        cols[f"couplings.{name}.clearance_m"] = scale * c
    if damping_N_s_per_m is not None:
        cols["sfd_damping_N_s_per_m"] = np.broadcast_to(np.asarray(damping_N_s_per_m, float), n)
    else:
        cols["sfd_gas_fraction"] = np.broadcast_to(np.asarray(gas_fraction, float), n)
        cols["sfd_supply_pressure_Pa"] = np.broadcast_to(np.asarray(supply_gauge_Pa, float), n)
    return pd.DataFrame({k: np.array(v) for k, v in cols.items()})
