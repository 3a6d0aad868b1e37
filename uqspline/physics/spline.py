"""Spline coupling coefficients and the slip criterion (paper §2.2 and §3.3, Eqs. 10–34, 63–72).

Each semi-spline coupling is described by a frozen :class:`SplineCoupling` and the model-form
choices by a frozen :class:`ModelForm`. The functions are pure and broadcast over NumPy arrays
(speeds × samples). All inputs are SI: speeds in rad/s, lengths in m, torque in N·m.

The model-form choices the paper leaves open (``../shared/paper_notes.md`` §2, §4, §7):

``damping_law``
    ``"coulomb"``: the paper's friction damping, CL = 2μT/(rπωδ0cos²φ) (Eq. 26) and
    CA = μTb/(2rπωα0cos²φ) (Eq. 31), ω = |Ω − wn|. ``"viscous"``: constant coefficients given in
    the rig (measured coefficients, elastomer or oil-film couplings, the closed-form checks). A
    coupling may set its own ``damping_law`` (:attr:`SplineCoupling.damping_law`); the model's is
    the default. A viscous coupling has no Coulomb slip: the slip criterion does not lock it
    (its γ is reported as 0).

    Eq. 23 (work per cycle 4Fδ0 of a reciprocating slip) and Eq. 25 (a circular orbit) differ by
    π/2 in the energy they equate; Eq. 26 is implemented as printed, which is the Eq. 23 reading.
``amplitude_law``
    ``"clearance"``: δ0 = clearance + lateral tooth deformation and α0 = atan(2cr/l) + angular
    tooth deformation (Eq. 32, §2.2). ``"X0"``: the amplitude is the relative response X0 of the
    two spline halves (Eqs. 68–71). Substituting Eq. 71 into Eq. 26 cancels ω:
    CL = γ|b − Ω²| / ((1/me + 1/mi) Ω √(1 − γ²)), b = KL(1/me + 1/mi). The paper gives no angular
    X0: we scale CA by the same factor as CL (CA = CL · CA_clearance/CL_clearance = CL·bδ0/(4α0)),
    so under ``X0`` the clearance enters only through that ratio (δ0/α0 ≈ l/2 when the tooth
    deformation is small: nearly not at all).
``slip_criterion``
    ``"none"``: never locked; ``"constant"``: γ = μT / slip_threshold_Nm (the paper's 0.48 N·m,
    an input of the rig); ``"speed"``: the right side of Eq. 72 evaluated at every speed from the
    spline masses and the relative eccentricity. γ ≥ 1 means locked (no relative slip): the
    friction terms vanish. Under ``X0`` with ``"none"``, γ is still μT/slip_threshold_Nm (the X0
    law needs it) but is capped at ``gamma_max`` instead of locking.
``omega_reference``
    what wn in ω = |Ω − wn| is: ``"first_critical"`` (the fixed first critical speed) or
    ``"whirl"`` (the whirl frequency of the mode being evaluated; solved by iteration).
``omega_unit``
    the unit in which |Ω − wn| enters Eqs. 26, 31 and 72 (``"rad/s"`` is consistent SI; ``"rpm"``
    and ``"Hz"`` are the readings the paper's tables might have used).
``locked_coupling``
    a locked coupling keeps its springs KL, KA (``"elastic"``, the consistent reading: the teeth
    still deform) or becomes a rigid joint (``"rigid"``, the paper's words).

At Ω = wn the Coulomb coefficients are singular; ω is floored at ``omega_floor_rad_s`` (in rad/s
before the unit conversion), so the coefficients stay finite and very large there.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

DAMPING_LAWS = ("coulomb", "viscous")
AMPLITUDE_LAWS = ("clearance", "X0")
SLIP_CRITERIA = ("none", "constant", "speed")
OMEGA_REFERENCES = ("first_critical", "whirl")
OMEGA_UNITS = ("rad/s", "rpm", "Hz")
LOCKED_COUPLINGS = ("elastic", "rigid")

MU_RANGE = (0.0, 1.5)


def _choice(field: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"{field} must be one of {', '.join(allowed)}; got {value!r}")


@dataclass(frozen=True)
class ModelForm:
    """Model-form options (see the module docstring)."""

    damping_law: str = "coulomb"
    amplitude_law: str = "X0"
    slip_criterion: str = "constant"
    omega_reference: str = "first_critical"
    omega_unit: str = "rad/s"
    locked_coupling: str = "elastic"
    omega_floor_rad_s: float = 0.1
    gamma_max: float = 0.999

    def __post_init__(self) -> None:
        _choice("model.damping_law", self.damping_law, DAMPING_LAWS)
        _choice("model.amplitude_law", self.amplitude_law, AMPLITUDE_LAWS)
        _choice("model.slip_criterion", self.slip_criterion, SLIP_CRITERIA)
        _choice("model.omega_reference", self.omega_reference, OMEGA_REFERENCES)
        _choice("model.omega_unit", self.omega_unit, OMEGA_UNITS)
        _choice("model.locked_coupling", self.locked_coupling, LOCKED_COUPLINGS)
        if not (self.omega_floor_rad_s > 0 and np.isfinite(self.omega_floor_rad_s)):
            raise ValueError(f"model.omega_floor_rad_s must be > 0, got {self.omega_floor_rad_s!r}")
        if not (0 < self.gamma_max < 1):
            raise ValueError(f"model.gamma_max must be in (0, 1), got {self.gamma_max!r}")


@dataclass(frozen=True)
class SplineCoupling:
    """One semi-spline coupling (paper Fig. 7): stiffness, friction geometry and spline masses.

    Attributes
    ----------
    lateral_stiffness_N_per_m : KL, Eq. 15.
    angular_stiffness_N_m_per_rad : KA, Eq. 21.
    teeth : n, number of teeth in contact (≥ 3).
    pitch_radius_m : r, radius of the equivalent meshing force (Eq. 22).
    pressure_angle_rad : φ.
    face_width_m : b, tooth width (Eq. 21, 31).
    axial_length_m : l, axial length of the spline (Eq. 32).
    clearance_m : cr, radial clearance (Eq. 32).
    lateral_amplitude_offset_m, angular_amplitude_offset_rad : added to δ0 and α0 of Eq. 32 in place
        of (or besides) the clearance; used when a coupling is given by its Table-1 coefficients.
    external_mass_kg, internal_mass_kg : me, mi, masses of the two spline halves (Eqs. 63–72).
    relative_eccentricity_m : |e_e − e_i|, relative unbalance eccentricity (Eq. 66); for the
        ``speed`` slip criterion.
    slip_threshold_Nm : the right side of Eq. 72 used by the ``constant`` criterion (0.48 N·m in
        the paper).
    viscous_lateral_damping_N_s_per_m, viscous_angular_damping_N_m_s_per_rad : constant
        coefficients for the ``viscous`` damping law.
    damping_law : this coupling's damping law, or None for the model's (``ModelForm.damping_law``).
    """

    name: str
    lateral_stiffness_N_per_m: float
    angular_stiffness_N_m_per_rad: float
    teeth: int
    pitch_radius_m: float
    pressure_angle_rad: float
    face_width_m: float
    axial_length_m: float
    clearance_m: float
    external_mass_kg: float
    internal_mass_kg: float
    relative_eccentricity_m: float = 0.0
    slip_threshold_Nm: float = 0.48
    lateral_amplitude_offset_m: float = 0.0
    angular_amplitude_offset_rad: float = 0.0
    viscous_lateral_damping_N_s_per_m: float = 0.0
    viscous_angular_damping_N_m_s_per_rad: float = 0.0
    damping_law: str | None = None

    def __post_init__(self) -> None:
        where = f"couplings.{self.name}"
        if self.damping_law is not None:
            _choice(f"{where}.damping_law", self.damping_law, DAMPING_LAWS)
        if int(self.teeth) != self.teeth or self.teeth < 3:
            raise ValueError(f"{where}.teeth must be an integer >= 3 (Eq. 15), got {self.teeth!r}")
        positive = ("lateral_stiffness_N_per_m", "angular_stiffness_N_m_per_rad", "pitch_radius_m", "face_width_m",
                    "axial_length_m", "external_mass_kg", "internal_mass_kg", "slip_threshold_Nm")
        for f in positive:
            v = getattr(self, f)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{where}.{f} must be > 0, got {v!r}")
        nonneg = ("clearance_m", "relative_eccentricity_m", "lateral_amplitude_offset_m", "angular_amplitude_offset_rad",
                  "viscous_lateral_damping_N_s_per_m", "viscous_angular_damping_N_m_s_per_rad")
        for f in nonneg:
            v = getattr(self, f)
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"{where}.{f} must be >= 0, got {v!r}")
        if not (0 < self.pressure_angle_rad < np.pi / 2):
            raise ValueError(f"{where}.pressure_angle must be in (0, 90) deg, got {np.degrees(self.pressure_angle_rad)!r} deg")

    @property
    def tooth_pair_stiffness_N_per_m(self) -> float:
        """k = 2 KL / n (Eq. 15 inverted)."""
        return 2 * self.lateral_stiffness_N_per_m / self.teeth

    @property
    def reduced_inverse_mass_per_kg(self) -> float:
        """1/me + 1/mi (Eqs. 63–72)."""
        return 1 / self.external_mass_kg + 1 / self.internal_mass_kg

    def with_(self, **changes) -> "SplineCoupling":
        return replace(self, **changes)

    def law(self, form: "ModelForm") -> str:
        """The damping law that applies to this coupling."""
        return self.damping_law or form.damping_law


# --- stiffness (Eqs. 15, 21) ---------------------------------------------------------------

def lateral_stiffness(teeth, tooth_pair_stiffness_N_per_m):
    """KL = n k / 2 (Eq. 15), valid for n ≥ 3 evenly spaced teeth."""
    return np.asarray(teeth) * np.asarray(tooth_pair_stiffness_N_per_m) / 2


def angular_stiffness(teeth, tooth_pair_stiffness_N_per_m, face_width_m):
    """KA = b² n k / 24 (Eq. 21)."""
    return np.asarray(face_width_m) ** 2 * np.asarray(teeth) * np.asarray(tooth_pair_stiffness_N_per_m) / 24


# --- friction damping (Eqs. 22–32) ------------------------------------------------------------

def friction_force_per_tooth(mu, torque_Nm, pitch_radius_m, teeth, pressure_angle_rad):
    """Coulomb friction force per tooth pair, Fti = μT / (r n cos φ) (Eq. 22)."""
    return mu * torque_Nm / (pitch_radius_m * teeth * np.cos(pressure_angle_rad))


def tooth_deflection_m(coupling: SplineCoupling, torque_Nm):
    """Deflection of one tooth pair along the line of action under the transmitted torque:
    F/k with F = T/(r n cos φ) the normal load per tooth (the 'tooth deformation' of Eq. 32)."""
    load = np.asarray(torque_Nm) / (coupling.pitch_radius_m * coupling.teeth * np.cos(coupling.pressure_angle_rad))
    return load / coupling.tooth_pair_stiffness_N_per_m


def lateral_amplitude(coupling: SplineCoupling, torque_Nm, clearance_m=None):
    """δ0 = radial clearance + lateral tooth deformation (Eq. 32 and the text above it)."""
    cr = coupling.clearance_m if clearance_m is None else clearance_m
    return np.asarray(cr) + coupling.lateral_amplitude_offset_m + tooth_deflection_m(coupling, torque_Nm)


def angular_amplitude(coupling: SplineCoupling, torque_Nm, clearance_m=None):
    """α0 = atan(2cr/l) + angular tooth deformation (Eq. 32); the angular deformation is read as
    atan(2·tooth deflection / l), the same tilt the deflection allows over the spline length."""
    cr = coupling.clearance_m if clearance_m is None else clearance_m
    l = coupling.axial_length_m
    return (np.arctan(2 * np.asarray(cr) / l) + coupling.angular_amplitude_offset_rad
            + np.arctan(2 * tooth_deflection_m(coupling, torque_Nm) / l))


def omega_in_unit(omega_rad_s, unit: str):
    """Express ω = |Ω − wn| in the unit the model form says Eqs. 26, 31, 72 use."""
    if unit == "rad/s":
        return omega_rad_s
    if unit == "rpm":
        return omega_rad_s * 60 / (2 * np.pi)
    if unit == "Hz":
        return omega_rad_s / (2 * np.pi)
    raise ValueError(f"model.omega_unit must be one of {', '.join(OMEGA_UNITS)}; got {unit!r}")


def coulomb_lateral_damping(mu, torque_Nm, pitch_radius_m, pressure_angle_rad, omega, lateral_amplitude_m):
    """CL = 2μT / (r π ω δ0 cos²φ) (Eq. 26)."""
    return 2 * mu * torque_Nm / (pitch_radius_m * np.pi * omega * lateral_amplitude_m * np.cos(pressure_angle_rad) ** 2)


def coulomb_angular_damping(mu, torque_Nm, face_width_m, pitch_radius_m, pressure_angle_rad, omega, angular_amplitude_rad):
    """CA = μTb / (2 r π ω α0 cos²φ) (Eq. 31)."""
    return mu * torque_Nm * face_width_m / (
        2 * pitch_radius_m * np.pi * omega * angular_amplitude_rad * np.cos(pressure_angle_rad) ** 2
    )


# --- slip criterion (Eqs. 63–72) ----------------------------------------------------------------

def slip_limit_Nm(coupling: SplineCoupling, speed_rad_s, omega, relative_eccentricity_m=None):
    """Right side of Eq. 72: rπω cos²φ √(C² + D²) / (2 (1/me + 1/mi) Ω), with √(C² + D²) = Ω² e
    (Eq. 66, e the relative eccentricity), i.e. rπ ω cos²φ Ω e / (2 (1/me + 1/mi)).

    ``omega`` is |Ω − wn| already expressed in the model's unit.
    """
    e = coupling.relative_eccentricity_m if relative_eccentricity_m is None else relative_eccentricity_m
    return (coupling.pitch_radius_m * np.pi * omega * np.cos(coupling.pressure_angle_rad) ** 2
            * np.asarray(speed_rad_s) * e / (2 * coupling.reduced_inverse_mass_per_kg))


def eccentricity_for_slip_limit(coupling: SplineCoupling, slip_limit, speed_rad_s, omega):
    """Relative eccentricity (m) for which Eq. 72's right side equals ``slip_limit`` (N·m)."""
    return 2 * coupling.reduced_inverse_mass_per_kg * slip_limit / (
        coupling.pitch_radius_m * np.pi * omega * np.cos(coupling.pressure_angle_rad) ** 2 * np.asarray(speed_rad_s)
    )


def friction_torque_ratio(mu, torque_Nm, slip_limit):
    """γ = μT / (slip threshold of μT) (§3.3): γ < 1 slipping, γ ≥ 1 locked."""
    return np.asarray(mu) * np.asarray(torque_Nm) / np.asarray(slip_limit)


def relative_amplitude_X0(coupling: SplineCoupling, speed_rad_s, gamma, relative_eccentricity_m=None):
    """Self-consistent relative response X0 = √(C²+D²)·√(1−γ²) / |b − Ω²| (Eq. 71 with Eq. 72)."""
    e = coupling.relative_eccentricity_m if relative_eccentricity_m is None else relative_eccentricity_m
    s = np.asarray(speed_rad_s)
    b = coupling.lateral_stiffness_N_per_m * coupling.reduced_inverse_mass_per_kg
    g = np.clip(gamma, 0, 1)
    return s**2 * e * np.sqrt(1 - g**2) / np.abs(b - s**2)


def x0_lateral_damping(coupling: SplineCoupling, speed_rad_s, gamma):
    """CL with the amplitude X0 of Eq. 71 substituted into Eq. 26 (the ω of Eq. 26 cancels):
    CL = γ |b − Ω²| / ((1/me + 1/mi) Ω √(1 − γ²)), b = KL (1/me + 1/mi).

    γ → 1 makes CL unbounded (X0 → 0: the halves are about to stick); callers cap γ below 1.
    At Ω → 0, CL → ∞ but its cross-coupling Ω·CL stays finite; the speed is floored at 1e-6 rad/s.
    """
    s = np.maximum(np.asarray(speed_rad_s, dtype=float), 1e-6)
    m = coupling.reduced_inverse_mass_per_kg
    b = coupling.lateral_stiffness_N_per_m * m
    return gamma * np.abs(b - s**2) / (m * s * np.sqrt(1 - gamma**2))


@dataclass(frozen=True)
class FrictionCoefficients:
    """Friction terms of one coupling over a set of speeds (arrays broadcast to a common shape).

    lateral_damping_N_s_per_m : CL; angular_damping_N_m_s_per_rad : CA (zero where locked);
    friction_torque_ratio : γ; locked : bool.
    """

    lateral_damping_N_s_per_m: np.ndarray
    angular_damping_N_m_s_per_rad: np.ndarray
    friction_torque_ratio: np.ndarray
    locked: np.ndarray


def friction_coefficients(
    coupling: SplineCoupling,
    form: ModelForm,
    mu,
    torque_Nm,
    speed_rad_s,
    reference_speed_rad_s,
    clearance_m=None,
) -> FrictionCoefficients:
    """CL, CA, γ and the locked state of a coupling at running speeds Ω.

    Parameters
    ----------
    mu, torque_Nm : friction coefficient μ and transmitted torque T (broadcastable arrays).
    speed_rad_s : running speed Ω (rad/s).
    reference_speed_rad_s : wn in ω = |Ω − wn| (the first critical speed, or the whirl frequency
        of the mode when ``form.omega_reference == "whirl"``), rad/s.
    clearance_m : overrides ``coupling.clearance_m`` (arrays allowed).
    """
    mu = np.asarray(mu, dtype=float)
    torque = np.asarray(torque_Nm, dtype=float)
    speed = np.asarray(speed_rad_s, dtype=float)
    omega = omega_in_unit(np.maximum(np.abs(speed - reference_speed_rad_s), form.omega_floor_rad_s), form.omega_unit)
    shape = np.broadcast(mu, torque, speed, omega, np.asarray(reference_speed_rad_s)).shape

    if form.slip_criterion == "speed":
        limit = slip_limit_Nm(coupling, speed, omega)
    else:
        limit = coupling.slip_threshold_Nm
    with np.errstate(divide="ignore", invalid="ignore"):
        gamma = np.broadcast_to(friction_torque_ratio(mu, torque, limit), shape).astype(float)
    gamma = np.where(np.isnan(gamma), np.inf, gamma)  # zero limit (e.g. Ω = wn under "speed"): locked
    locked = np.zeros(shape, dtype=bool) if form.slip_criterion == "none" else gamma >= 1.0

    if coupling.law(form) == "viscous":
        # No Coulomb slip in a viscous coupling: never locked, γ reported as 0.
        cl = np.full(shape, coupling.viscous_lateral_damping_N_s_per_m)
        ca = np.full(shape, coupling.viscous_angular_damping_N_m_s_per_rad)
        return FrictionCoefficients(cl, ca, np.zeros(shape), np.zeros(shape, dtype=bool))
    else:
        d0 = lateral_amplitude(coupling, torque, clearance_m)
        a0 = angular_amplitude(coupling, torque, clearance_m)
        r, phi, b = coupling.pitch_radius_m, coupling.pressure_angle_rad, coupling.face_width_m
        if form.amplitude_law == "clearance":
            cl = coulomb_lateral_damping(mu, torque, r, phi, omega, d0)
            ca = coulomb_angular_damping(mu, torque, b, r, phi, omega, a0)
        else:
            g = np.clip(gamma, 0.0, form.gamma_max)
            cl = x0_lateral_damping(coupling, speed, g)
            # No angular X0 in the paper: CA scaled by the same factor as CL, i.e.
            # CA = CL · (CA/CL of Eqs. 26, 31 at the same ω) = CL · b δ0 / (4 α0).
            ca = cl * b * d0 / (4 * a0)
        cl = np.broadcast_to(cl, shape)
        ca = np.broadcast_to(ca, shape)
    cl = np.where(locked, 0.0, cl)
    ca = np.where(locked, 0.0, ca)
    return FrictionCoefficients(cl, ca, gamma, locked)


def x0_implied_state(coupling: SplineCoupling, form: ModelForm, mu, torque_Nm, speed_rad_s, reference_speed_rad_s):
    """What the empirical X0 amplitude law implies at a speed: the relative eccentricity e (m) of
    the two spline halves for which Eq. 72's right side equals the slip threshold, and the
    relative amplitude X0 (m, Eq. 71) of the halves with that e and the sample's γ.

    Under the ``speed`` criterion e is the rig's relative eccentricity (not implied); otherwise it
    is the e that makes the constant slip threshold (0.48 N·m in the paper) the Eq. 72 limit at
    this speed — on the reference rig a few millimetres, far above any real misalignment or the
    clearance, with X0 of nanometres: the law reproduces the paper's trends as an empirical law,
    not through plausible physical amplitudes. NaN for a coupling that is not Coulomb under X0.
    """
    speed = np.asarray(speed_rad_s, dtype=float)
    ref = np.asarray(reference_speed_rad_s, dtype=float)
    shape = np.broadcast(np.asarray(mu), np.asarray(torque_Nm), speed, ref).shape
    if coupling.law(form) != "coulomb" or form.amplitude_law != "X0":
        nan = np.full(shape, np.nan)
        return nan, nan
    omega = omega_in_unit(np.maximum(np.abs(speed - ref), form.omega_floor_rad_s), form.omega_unit)
    if form.slip_criterion == "speed":
        e = np.full(shape, coupling.relative_eccentricity_m)
        limit = slip_limit_Nm(coupling, speed, omega)
    else:
        limit = coupling.slip_threshold_Nm
        e = np.broadcast_to(eccentricity_for_slip_limit(coupling, limit, np.maximum(speed, 1e-6), omega), shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        gamma = np.broadcast_to(friction_torque_ratio(mu, torque_Nm, limit), shape)
    x0 = np.where(gamma < 1, relative_amplitude_X0(coupling, speed, np.clip(gamma, 0, form.gamma_max), e), 0.0)
    return np.asarray(e, dtype=float), np.asarray(x0, dtype=float)
