"""Finite-element rotor: elements and their assembly (paper §2.3, Eqs. 35–58).

The rotor is axisymmetric and its supports are isotropic (kx = ky, cxx = cyy, paper §2.3.3), so
the two bending planes are identical and we write them as one complex plane (a standard step,
e.g. Genta, *Dynamics of Rotating Systems*, §4): per node the complex coordinates are

    w = x + i y              (lateral displacement)
    psi = theta_y - i theta_x (tilt: dx/dz + i dy/dz)

matching the paper's pairs [x, θy] and [y, −θx]. Forward whirl has a positive imaginary part of
the eigenvalue. The equation of motion (Eq. 53 written in complex form) is

    M q'' + (C + C_r(Ω) − iΩ G) q' + (K − i Q − iΩ C_r(Ω)) q = 0

where C_r collects the rotating (internal) damping of the spline couplings and of the shaft
material. A rotating damper c acting on a relative displacement in the rotating frame gives the
fixed-frame force −c (q' − iΩ q): the −iΩ C_r term is the paper's cross-coupled stiffness
K12 = −K21 = Ω CL, K45 = −K54 = Ω CA (Eqs. 33–34), with the sign that destabilises forward whirl
above the critical speed (checked against the Jeffcott closed form in the tests). Q collects the
cross-coupled stiffness elements kxy = −kyx = q (API 617 level-I style); kxy = q gives
F = i q w, i.e. −iq in the stiffness.

Sign of the lateral cross term. Eqs. 46d and 48d of the paper print the lateral cross-coupled
stiffness of the coupling element with the sign opposite to Eqs. 33 and 59; the code follows
Eqs. 33 and 59 (K12 = +Ω CL), the sign a rotating damper has (the Jeffcott check of the tests
fails with the other one: the rotor would be stabilised above the critical speed).

Shaft internal damping (not in the paper; Genta, *Dynamics of Rotating Systems*, §4.7, and
Zorzi & Nelson, J. Eng. Power 99 (1977) 71–76). Each beam element may carry

* viscous (Kelvin–Voigt) damping σ = E (ε + η_v ε'): a rotating damping C_r = η_v K_e of the
  element's bending stiffness K_e (``internal_damping_s`` = η_v, a retardation time in s);
* hysteretic damping with loss factor η: in the rotating frame the element's stiffness is
  K_e (1 + iη sgn ω_r) for whirl at ω_r relative to the shaft, i.e. in the fixed frame the term
  +iη sgn(ω − Ω) K_e q in the stiffness, ω the whirl frequency (Im λ). The equation is linear
  on either side of ω = Ω: :class:`StateBasis` carries the term once, and the eigenvalues are
  those of the matrix with sgn = +1 whose Im λ > Ω together with those of sgn = −1 whose
  Im λ < Ω (exact for the hysteretic model; a mode exactly at ω = Ω, synchronous whirl, feels
  no hysteretic damping).

Every element is a frozen dataclass; :func:`assemble` returns an explicit :class:`RotorMatrices`
object that the caller holds. Nothing is cached.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

DOF_PER_NODE = 2  # complex: (w, psi)


def lateral_dof(node: int) -> int:
    """Index of the complex lateral coordinate w of a node."""
    return DOF_PER_NODE * node


def tilt_dof(node: int) -> int:
    """Index of the complex tilt coordinate psi of a node."""
    return DOF_PER_NODE * node + 1


def cowper_shear_coefficient(outer_diameter_m: float, inner_diameter_m: float, poisson_ratio: float) -> float:
    """Timoshenko shear coefficient κ of a hollow circular section (Cowper 1966, J. Appl. Mech. 33).

    κ = 6(1+ν)(1+m²)² / ((7+6ν)(1+m²)² + (20+12ν)m²), m = d_i/d_o; 6(1+ν)/(7+6ν) when solid.
    """
    m2 = (inner_diameter_m / outer_diameter_m) ** 2
    nu = poisson_ratio
    a = (1 + m2) ** 2
    return float(6 * (1 + nu) * a / ((7 + 6 * nu) * a + (20 + 12 * nu) * m2))


@dataclass(frozen=True)
class BeamElement:
    """Timoshenko beam element between nodes ``node`` and ``node + 1`` (Nelson 1980 form).

    Shear deformation, rotary inertia and the gyroscopic moment of the shaft are included; the
    matrices are those of one bending plane with DOFs [w1, psi1, w2, psi2] and psi = dw/dz.
    """

    node: int
    length_m: float
    outer_diameter_m: float
    inner_diameter_m: float
    youngs_modulus_Pa: float
    shear_modulus_Pa: float
    density_kg_per_m3: float
    shear_coefficient: float
    internal_damping_s: float = 0.0
    loss_factor: float = 0.0

    def __post_init__(self) -> None:
        for name in ("internal_damping_s", "loss_factor"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"beam element {name} must be >= 0, got {value!r}")
        for name in ("length_m", "outer_diameter_m", "youngs_modulus_Pa", "shear_modulus_Pa", "density_kg_per_m3", "shear_coefficient"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"beam element {name} must be > 0, got {value!r}")
        if not (0 <= self.inner_diameter_m < self.outer_diameter_m):
            raise ValueError(
                f"beam element inner_diameter_m must be in [0, outer_diameter_m={self.outer_diameter_m}), got {self.inner_diameter_m!r}"
            )

    @property
    def area_m2(self) -> float:
        return np.pi / 4 * (self.outer_diameter_m**2 - self.inner_diameter_m**2)

    @property
    def second_moment_m4(self) -> float:
        return np.pi / 64 * (self.outer_diameter_m**4 - self.inner_diameter_m**4)

    @property
    def shear_parameter(self) -> float:
        """Φ = 12 E I / (κ G A L²)."""
        return 12 * self.youngs_modulus_Pa * self.second_moment_m4 / (
            self.shear_coefficient * self.shear_modulus_Pa * self.area_m2 * self.length_m**2
        )

    def stiffness(self) -> np.ndarray:
        L, phi = self.length_m, self.shear_parameter
        c = self.youngs_modulus_Pa * self.second_moment_m4 / (L**3 * (1 + phi))
        return c * np.array(
            [
                [12, 6 * L, -12, 6 * L],
                [6 * L, (4 + phi) * L**2, -6 * L, (2 - phi) * L**2],
                [-12, -6 * L, 12, -6 * L],
                [6 * L, (2 - phi) * L**2, -6 * L, (4 + phi) * L**2],
            ]
        )

    def _rotary(self, second_moment_m4: float) -> np.ndarray:
        L, phi = self.length_m, self.shear_parameter
        m7 = 6 / 5
        m8 = 1 / 10 - phi / 2
        m9 = 2 / 15 + phi / 6 + phi**2 / 3
        m10 = -1 / 30 - phi / 6 + phi**2 / 6
        c = self.density_kg_per_m3 * second_moment_m4 / (L * (1 + phi) ** 2)
        return c * np.array(
            [
                [m7, m8 * L, -m7, m8 * L],
                [m8 * L, m9 * L**2, -m8 * L, m10 * L**2],
                [-m7, -m8 * L, m7, -m8 * L],
                [m8 * L, m10 * L**2, -m8 * L, m9 * L**2],
            ]
        )

    def mass(self) -> np.ndarray:
        L, phi = self.length_m, self.shear_parameter
        m1 = 13 / 35 + 7 * phi / 10 + phi**2 / 3
        m2 = 11 / 210 + 11 * phi / 120 + phi**2 / 24
        m3 = 9 / 70 + 3 * phi / 10 + phi**2 / 6
        m4 = 13 / 420 + 3 * phi / 40 + phi**2 / 24
        m5 = 1 / 105 + phi / 60 + phi**2 / 120
        m6 = 1 / 140 + phi / 60 + phi**2 / 120
        c = self.density_kg_per_m3 * self.area_m2 * L / (1 + phi) ** 2
        translational = c * np.array(
            [
                [m1, m2 * L, m3, -m4 * L],
                [m2 * L, m5 * L**2, m4 * L, -m6 * L**2],
                [m3, m4 * L, m1, -m2 * L],
                [-m4 * L, -m6 * L**2, -m2 * L, m5 * L**2],
            ]
        )
        return translational + self._rotary(self.second_moment_m4)

    def gyroscopic(self) -> np.ndarray:
        """Polar-inertia matrix G of the element: the rotary matrix with I replaced by Ip = 2 I."""
        return self._rotary(2 * self.second_moment_m4)

    @property
    def dofs(self) -> np.ndarray:
        return np.arange(DOF_PER_NODE * self.node, DOF_PER_NODE * self.node + 4)


def _require_non_negative(element, what: str, fields: tuple[str, ...]) -> None:
    """Each of ``fields`` of ``element`` finite and >= 0 (ValueError naming the element and field)."""
    for f in fields:
        v = getattr(element, f)
        if not np.isfinite(v) or v < 0:
            raise ValueError(f"{what} {element.name!r} {f} must be >= 0, got {v!r}")


@dataclass(frozen=True)
class Disk:
    """Rigid disk (lumped mass) at a node: mass, diametral and polar inertia (Eq. 35)."""

    node: int
    mass_kg: float
    diametral_inertia_kg_m2: float
    polar_inertia_kg_m2: float
    name: str = ""

    def __post_init__(self) -> None:
        _require_non_negative(self, "disk", ("mass_kg", "diametral_inertia_kg_m2", "polar_inertia_kg_m2"))


@dataclass(frozen=True)
class Bearing:
    """Isotropic bearing to ground at a node, kx = ky (Eq. 51); optional damping and tilt stiffness."""

    node: int
    stiffness_N_per_m: float
    damping_N_s_per_m: float = 0.0
    angular_stiffness_N_m_per_rad: float = 0.0
    name: str = ""

    def __post_init__(self) -> None:
        _require_non_negative(self, "bearing", ("stiffness_N_per_m", "damping_N_s_per_m", "angular_stiffness_N_m_per_rad"))


@dataclass(frozen=True)
class Damper:
    """Isotropic viscous damper to ground at a node, cxx = cyy, no stiffness (the SFD, Eq. 52)."""

    node: int
    damping_N_s_per_m: float
    name: str = ""

    def __post_init__(self) -> None:
        if not np.isfinite(self.damping_N_s_per_m) or self.damping_N_s_per_m < 0:
            raise ValueError(f"damper {self.name!r} damping_N_s_per_m must be >= 0, got {self.damping_N_s_per_m!r}")


@dataclass(frozen=True)
class CrossCoupledStiffness:
    """Destabilising cross-coupled stiffness at a node, kxy = −kyx = q (API 617 level-I style)."""

    node: int
    q_N_per_m: float
    name: str = ""


@dataclass(frozen=True)
class CouplingLink:
    """The elastic part of a semi-spline coupling: springs KL, KA between two nodes (Eqs. 15, 21).

    ``external_node`` carries the external spline, ``internal_node`` the internal spline (paper
    §2.3.1). The friction terms (rotating damping and its cross-coupling) are not stored here:
    they depend on the running speed and are passed to :meth:`RotorMatrices.state_matrix`.
    """

    external_node: int
    internal_node: int
    lateral_stiffness_N_per_m: float
    angular_stiffness_N_m_per_rad: float
    name: str = ""

    def __post_init__(self) -> None:
        if self.external_node == self.internal_node:
            raise ValueError(f"coupling {self.name!r} joins node {self.external_node} to itself")
        for f in ("lateral_stiffness_N_per_m", "angular_stiffness_N_m_per_rad"):
            v = getattr(self, f)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"coupling {self.name!r} {f} must be > 0, got {v!r}")


def relative_projector(n_dof: int, dof_a: int, dof_b: int) -> np.ndarray:
    """P = e eᵀ with e = e_a − e_b: a unit spring or damper on a relative coordinate."""
    e = np.zeros(n_dof)
    e[dof_a], e[dof_b] = 1.0, -1.0
    return np.outer(e, e)


@dataclass(frozen=True)
class Rotor:
    """All elements of a rotor model. Node indices run from 0 to ``n_nodes - 1``."""

    n_nodes: int
    beams: tuple[BeamElement, ...] = ()
    disks: tuple[Disk, ...] = ()
    bearings: tuple[Bearing, ...] = ()
    dampers: tuple[Damper, ...] = ()
    couplings: tuple[CouplingLink, ...] = ()
    cross_couplings: tuple[CrossCoupledStiffness, ...] = ()
    node_positions_m: tuple[float, ...] = field(default=())

    @property
    def n_dof(self) -> int:
        return DOF_PER_NODE * self.n_nodes


@dataclass(frozen=True)
class RotorMatrices:
    """Assembled matrices of a rotor in complex coordinates (real symmetric blocks).

    ``coupling_lateral[k]`` and ``coupling_angular[k]`` are the relative projectors of coupling k:
    the friction damping of that coupling enters as ``cl * coupling_lateral[k] + ca *
    coupling_angular[k]``. ``transform`` maps the (possibly constrained) coordinates used here to
    the full nodal coordinates (identity unless a coupling is rigid).
    """

    mass: np.ndarray
    stiffness: np.ndarray
    gyroscopic: np.ndarray
    damping: np.ndarray
    cross_coupling: np.ndarray
    coupling_lateral: tuple[np.ndarray, ...]
    coupling_angular: tuple[np.ndarray, ...]
    coupling_lateral_stiffness: tuple[np.ndarray, ...]
    coupling_angular_stiffness: tuple[np.ndarray, ...]
    transform: np.ndarray
    rotating_damping: np.ndarray | None = None
    hysteretic_stiffness: np.ndarray | None = None

    @property
    def n(self) -> int:
        return self.mass.shape[0]

    @property
    def rotating(self) -> np.ndarray:
        """C_r of the shaft material (viscous internal damping), zeros when there is none."""
        return np.zeros_like(self.mass) if self.rotating_damping is None else self.rotating_damping

    @property
    def has_hysteretic(self) -> bool:
        return self.hysteretic_stiffness is not None and bool(np.any(self.hysteretic_stiffness))

    def project(self, basis: np.ndarray) -> "RotorMatrices":
        """Galerkin projection q = basis @ eta onto a reduced basis (columns)."""
        b = basis
        p = lambda a: b.T @ a @ b  # noqa: E731
        return RotorMatrices(
            mass=p(self.mass),
            stiffness=p(self.stiffness),
            gyroscopic=p(self.gyroscopic),
            damping=p(self.damping),
            cross_coupling=p(self.cross_coupling),
            coupling_lateral=tuple(p(a) for a in self.coupling_lateral),
            coupling_angular=tuple(p(a) for a in self.coupling_angular),
            coupling_lateral_stiffness=tuple(p(a) for a in self.coupling_lateral_stiffness),
            coupling_angular_stiffness=tuple(p(a) for a in self.coupling_angular_stiffness),
            transform=self.transform @ b,
            rotating_damping=None if self.rotating_damping is None else p(self.rotating_damping),
            hysteretic_stiffness=None if self.hysteretic_stiffness is None else p(self.hysteretic_stiffness),
        )

    def speed_terms(self, damper: np.ndarray | None = None, cross: tuple[np.ndarray, ...] | None = None):
        """The speed- and sample-dependent parts of Eq. 53 as (C part, K part) pairs, one per
        coefficient of :func:`term_coefficients`: Ω, CL_k, CA_k, Ω·CL_k, Ω·CA_k, c_sfd, q_j.

        This is the one place where the signs of the complex equation of motion are written:
        gyroscopic −iΩG q' with the cross-coupling −iΩ C_r q of the shaft's rotating damping
        (whose C_r q' is in the constant part), rotating damping CL·P q' with its cross-coupling
        −iΩ·CL·P q (K12 = −K21 = Ω CL, Eqs. 33–34), SFD damping c·P q', cross-coupled stiffness
        −i q P q.
        ``damper`` (unit SFD projector) and ``cross`` (unit Q projectors) default to none and to
        this object's own ``cross_coupling`` matrix.
        """
        zero = np.zeros((self.n, self.n))
        damper = zero if damper is None else damper
        cross = (self.cross_coupling,) if cross is None else cross
        terms = [(-1j * self.gyroscopic, -1j * self.rotating)]
        terms += [(P, zero) for P in self.coupling_lateral]
        terms += [(P, zero) for P in self.coupling_angular]
        terms += [(zero, -1j * P) for P in self.coupling_lateral]
        terms += [(zero, -1j * P) for P in self.coupling_angular]
        terms += [(damper, zero)]
        terms += [(zero, -1j * P) for P in cross]
        return terms

    def system(self, speed_rad_s: np.ndarray, lateral_damping: np.ndarray, angular_damping: np.ndarray):
        """Damping and stiffness matrices C(Ω), K(Ω) at a batch of speeds.

        Parameters
        ----------
        speed_rad_s : array (S,)
            Running speeds Ω.
        lateral_damping, angular_damping : arrays (S, n_couplings)
            Friction damping CL, CA of each coupling at each speed (N·s/m, N·m·s/rad), Eqs. 26/31.

        Returns
        -------
        C, K : complex arrays (S, n, n)
        """
        speed = np.atleast_1d(np.asarray(speed_rad_s, dtype=float))
        cl = np.asarray(lateral_damping, dtype=float).reshape(speed.size, -1)
        ca = np.asarray(angular_damping, dtype=float).reshape(speed.size, -1)
        coef = term_coefficients(speed, cl, ca, np.zeros(speed.size), np.ones((speed.size, 1)))
        terms = self.speed_terms()
        C = self.damping + self.rotating + np.einsum("nt,tij->nij", coef, np.array([c for c, _ in terms]))
        K = self.stiffness + np.einsum("nt,tij->nij", coef, np.array([k for _, k in terms]))
        return C, K

    def state_matrices(self, speed_rad_s, lateral_damping, angular_damping) -> np.ndarray:
        """State matrices D = [[−M⁻¹C, −M⁻¹K], [I, 0]] of Eq. 58 at a batch of speeds (S, 2n, 2n)."""
        speed = np.atleast_1d(np.asarray(speed_rad_s, dtype=float))
        cl = np.asarray(lateral_damping, dtype=float).reshape(speed.size, -1)
        ca = np.asarray(angular_damping, dtype=float).reshape(speed.size, -1)
        return StateBasis.from_matrices(self).state_matrices(speed, cl, ca, np.zeros(speed.size), np.ones((speed.size, 1)))


def term_coefficients(speed, cl, ca, c_sfd, q) -> np.ndarray:
    """Coefficients of :meth:`RotorMatrices.speed_terms` for rows of (Ω (N,), CL (N, nc),
    CA (N, nc), c_sfd (N,), q (N, nq)): shape (N, n_terms)."""
    speed = np.asarray(speed, dtype=float)[:, None]
    return np.concatenate([speed, cl, ca, speed * cl, speed * ca, np.asarray(c_sfd, dtype=float)[:, None], q], axis=1)


@dataclass(frozen=True)
class StateBasis:
    """The state matrix D of Eq. 58 as D0 + Σ_t coefficient_t · D_t over the terms of
    :meth:`RotorMatrices.speed_terms`, built once so that a batch of (speed, sample) rows costs
    one ``einsum`` and one batched ``eigvals``."""

    constant: np.ndarray  # (2n, 2n)
    terms: np.ndarray  # (n_terms, 2n, 2n), complex
    hysteretic: np.ndarray | None = None  # (2n, 2n): the +iηK_e term for sgn(ω − Ω) = +1

    @classmethod
    def from_matrices(cls, m: RotorMatrices, damper: np.ndarray | None = None,
                      cross: tuple[np.ndarray, ...] | None = None) -> "StateBasis":
        n = m.n
        minv = np.linalg.inv(m.mass)

        def block(c_part, k_part):
            D = np.zeros((2 * n, 2 * n), dtype=complex)
            D[:n, :n] = -minv @ c_part
            D[:n, n:] = -minv @ k_part
            return D

        const = block(m.damping + m.rotating, m.stiffness)
        const[n:, :n] = np.eye(n)
        hyst = block(np.zeros((n, n)), 1j * m.hysteretic_stiffness) if m.has_hysteretic else None
        return cls(const, np.array([block(c, k) for c, k in m.speed_terms(damper, cross)]), hyst)

    def state_matrices(self, speed, cl, ca, c_sfd, q, hysteretic_sign: float = 0.0) -> np.ndarray:
        """D for rows of (speed (N,), CL (N, nc), CA (N, nc), c_sfd (N,), q (N, nq)); the
        hysteretic term enters with ``hysteretic_sign`` = sgn(ω − Ω) (see the module docstring)."""
        D = self.constant + np.einsum("nt,tij->nij", term_coefficients(speed, cl, ca, c_sfd, q), self.terms)
        if self.hysteretic is not None and hysteretic_sign:
            D = D + hysteretic_sign * self.hysteretic
        return D

    def eigenvalues(self, speed, cl, ca, c_sfd, q) -> np.ndarray:
        """Eigenvalues of D for each row, (N, 2n) — or (N, 4n) padded with NaN when the rotor has
        hysteretic damping: the eigenvalues of sgn = +1 with Im λ > Ω and of sgn = −1 with
        Im λ ≤ Ω (the module docstring)."""
        if self.hysteretic is None:
            return checked_eigvals(self.state_matrices(speed, cl, ca, c_sfd, q), speed)
        speed = np.asarray(speed, dtype=float)
        up = checked_eigvals(self.state_matrices(speed, cl, ca, c_sfd, q, +1.0), speed)
        down = checked_eigvals(self.state_matrices(speed, cl, ca, c_sfd, q, -1.0), speed)
        s = speed[:, None]
        return np.concatenate([np.where(up.imag > s, up, np.nan), np.where(down.imag <= s, down, np.nan)], axis=1)


class UntrustedEigenvalues(ValueError):
    """An eigenvalue problem whose result cannot be trusted (non-finite matrix or eigenvalues,
    a trace residual, or eigenvalues below the round-off of the matrix); the message says which."""


#: Largest ‖D‖_F trusted: K/M of a real rotor stays below about 1e24 1/s² (1e12 N/m on 1e-12 kg);
#: far beyond it the matrix holds a value of absurd magnitude and its low modes are round-off.
MAX_STATE_NORM = 1e40


def checked_eigvals(D: np.ndarray, speed_rad_s=None) -> np.ndarray:
    """``np.linalg.eigvals`` of a stack of state matrices (N, m, m), with a sanity check.

    A row is refused (:class:`UntrustedEigenvalues`, naming the speed) when D or its
    eigenvalues are not finite, when ‖D‖_F exceeds :data:`MAX_STATE_NORM` (an input of absurd
    magnitude: the low modes would be round-off), or when Σλ differs from tr D by more than
    1e-8 (Σ|λ| + ‖D‖_F·ε·m) (a failed solve). The check costs a norm and a trace per matrix.
    """
    def where(i):
        if speed_rad_s is None:
            return f"row {i}"
        return f"{float(np.ravel(speed_rad_s)[i]):.6g} rad/s"

    finite = np.isfinite(D).all(axis=(1, 2))
    if not finite.all():
        raise UntrustedEigenvalues(f"state matrix at {where(int(np.flatnonzero(~finite)[0]))} is not finite "
                                   "(an input of absurd magnitude?)")
    with np.errstate(over="ignore", invalid="ignore"):
        norm = np.linalg.norm(D, axis=(1, 2))
    big = ~(norm <= MAX_STATE_NORM)
    if big.any():
        i = int(np.flatnonzero(big)[0])
        raise UntrustedEigenvalues(f"state matrix at {where(i)} has norm {norm[i]:.3g}, beyond the {MAX_STATE_NORM:g} "
                                   "any rotor reaches (an input of absurd magnitude?)")
    try:
        lam = np.linalg.eigvals(D)
    except np.linalg.LinAlgError as exc:
        raise UntrustedEigenvalues(f"eigenvalue solve failed: {exc}") from None
    with np.errstate(over="ignore", invalid="ignore"):
        mag = np.abs(lam).sum(axis=1) + norm * np.finfo(float).eps * D.shape[-1]
        residual = np.abs(lam.sum(axis=1) - np.einsum("nii->n", D))
    bad = ~np.isfinite(lam).all(axis=1) | ~(residual <= 1e-8 * mag)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise UntrustedEigenvalues(f"eigenvalues at {where(i)} not trusted: Σλ differs from tr D by {residual[i]:.3g} "
                                   f"against Σ|λ| = {mag[i]:.3g} 1/s")
    return lam


def _constraint_transform(rotor: Rotor, rigid: tuple[bool, ...]) -> np.ndarray:
    """Map reduced coordinates to nodal ones, merging the internal node of each rigid coupling
    into its external node (both w and psi): a rigid joint, the paper's locked reading."""
    n = rotor.n_dof
    master = list(range(n))
    for link, is_rigid in zip(rotor.couplings, rigid):
        if is_rigid:
            for d in (0, 1):
                master[DOF_PER_NODE * link.internal_node + d] = DOF_PER_NODE * link.external_node + d

    def root(i: int) -> int:
        while master[i] != i:
            i = master[i]
        return i

    roots = sorted({root(i) for i in range(n)})
    col = {r: j for j, r in enumerate(roots)}
    T = np.zeros((n, len(roots)))
    for i in range(n):
        T[i, col[root(i)]] = 1.0
    return T


def assemble(rotor: Rotor, rigid_couplings: tuple[bool, ...] | None = None) -> RotorMatrices:
    """Assemble M, K, G, C (fixed-frame damping) and the coupling projectors.

    ``rigid_couplings[k]`` True replaces coupling k by a rigid joint (its springs removed, its
    two nodes merged); otherwise the coupling's KL and KA springs are in K.
    """
    n = rotor.n_dof
    ncpl = len(rotor.couplings)
    rigid = tuple(rigid_couplings) if rigid_couplings is not None else (False,) * ncpl
    if len(rigid) != ncpl:
        raise ValueError(f"rigid_couplings has {len(rigid)} entries for {ncpl} couplings")
    M = np.zeros((n, n))
    K = np.zeros((n, n))
    G = np.zeros((n, n))
    C = np.zeros((n, n))
    Q = np.zeros((n, n))
    Cr = np.zeros((n, n))
    H = np.zeros((n, n))
    for beam in rotor.beams:
        if beam.node + 1 >= rotor.n_nodes or beam.node < 0:
            raise ValueError(f"beam element at node {beam.node} is outside the {rotor.n_nodes} nodes")
        idx = np.ix_(beam.dofs, beam.dofs)
        Ke = beam.stiffness()
        M[idx] += beam.mass()
        K[idx] += Ke
        G[idx] += beam.gyroscopic()
        Cr[idx] += beam.internal_damping_s * Ke
        H[idx] += beam.loss_factor * Ke
    for disk in rotor.disks:
        M[lateral_dof(disk.node), lateral_dof(disk.node)] += disk.mass_kg
        M[tilt_dof(disk.node), tilt_dof(disk.node)] += disk.diametral_inertia_kg_m2
        G[tilt_dof(disk.node), tilt_dof(disk.node)] += disk.polar_inertia_kg_m2
    for b in rotor.bearings:
        K[lateral_dof(b.node), lateral_dof(b.node)] += b.stiffness_N_per_m
        K[tilt_dof(b.node), tilt_dof(b.node)] += b.angular_stiffness_N_m_per_rad
        C[lateral_dof(b.node), lateral_dof(b.node)] += b.damping_N_s_per_m
    for d in rotor.dampers:
        C[lateral_dof(d.node), lateral_dof(d.node)] += d.damping_N_s_per_m
    for q in rotor.cross_couplings:
        Q[lateral_dof(q.node), lateral_dof(q.node)] += q.q_N_per_m
    lat, ang, klat, kang = [], [], [], []
    for link, is_rigid in zip(rotor.couplings, rigid):
        pl = relative_projector(n, lateral_dof(link.external_node), lateral_dof(link.internal_node))
        pa = relative_projector(n, tilt_dof(link.external_node), tilt_dof(link.internal_node))
        if not is_rigid:
            K += link.lateral_stiffness_N_per_m * pl + link.angular_stiffness_N_m_per_rad * pa
        lat.append(pl)
        ang.append(pa)
        klat.append(link.lateral_stiffness_N_per_m * pl * (not is_rigid))
        kang.append(link.angular_stiffness_N_m_per_rad * pa * (not is_rigid))
    full = RotorMatrices(M, K, G, C, Q, tuple(lat), tuple(ang), tuple(klat), tuple(kang), np.eye(n),
                         Cr if Cr.any() else None, H if H.any() else None)
    if any(rigid):
        T = _constraint_transform(rotor, rigid)
        full = full.project(T)
        # The friction projectors of a rigid coupling are identically zero after the merge.
    return full


def undamped_modes(matrices: RotorMatrices, n_modes: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Natural frequencies (rad/s) and mass-normalised mode shapes of the non-rotating,
    undamped rotor (K φ = ω² M φ), ascending."""
    from scipy.linalg import eigh

    w2, phi = eigh(matrices.stiffness, matrices.mass)
    w2 = np.clip(w2, 0.0, None)
    if n_modes is not None:
        w2, phi = w2[:n_modes], phi[:, :n_modes]
    return np.sqrt(w2), phi
