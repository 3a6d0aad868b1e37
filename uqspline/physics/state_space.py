"""The state-space form of the rotor equations (Eq. 58), batched over speeds and samples, and its
checked eigenvalue solve.

:class:`StateBasis` writes the state matrix D = [[−M⁻¹C, −M⁻¹K], [I, 0]] as a constant plus a
sum of coefficient × matrix terms (the speed- and sample-dependent parts of
:meth:`uqspline.physics.rotor.RotorMatrices.speed_terms`, and the speed tables of the supports),
so that a batch of (speed, sample) rows costs two real ``einsum`` (the real and the imaginary
parts of the top rows, the only ones the terms change) and one batched eigenvalue solve.

Two formulations share it (:mod:`uqspline.physics.rotor`). In complex coordinates (isotropic
supports) the imaginary part of an eigenvalue is the whirl frequency, positive for forward whirl.
In real coordinates (anisotropic or cross-coupled supports) D is real and its eigenvalues come in
conjugate pairs; each pair is one mode, and its direction comes from the orbit: with the
displacement part of the eigenvector split into its two planes u (x, θy) and v (y, −θx), the
motion is the sum of a forward circular part a = u + iv and a backward one b = u − iv, and the
mode is forward when the kinetic energy of a, aᴴ M₁ a (M₁ the mass matrix of one plane), is at
least that of b. A forward mode is reported as the member of its pair with Im λ > 0, a backward
one as the member with Im λ < 0 — the sign convention of the complex formulation, so every
consumer reads the same array whichever formulation produced it (an isotropic rotor solved both
ways gives the same eigenvalues at speed, tested; at rest a degenerate forward/backward pair has
no whirl direction — any combination of the two is an eigenvector — and its two members may
carry the same sign).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MAX_STATE_NORM", "StateBasis", "UntrustedEigenvalues", "checked_eig", "checked_eigvals", "forward_share",
           "real_hysteretic", "term_coefficients", "whirl_signed"]


def term_coefficients(speed, cl, ca, c_sfd, q, dk=None) -> np.ndarray:
    """Coefficients of :meth:`RotorMatrices.speed_terms` for rows of (Ω (N,), CL (N, nc),
    CA (N, nc), c_sfd (N,), q (N, nq)), then the stiffness changes ``dk`` (N, nk) of a
    :class:`StateBasis` with stiffness terms: shape (N, n_terms)."""
    speed = np.asarray(speed, dtype=float)[:, None]
    cols = [speed, cl, ca, speed * cl, speed * ca, np.asarray(c_sfd, dtype=float)[:, None], q]
    if dk is not None and np.shape(dk)[-1]:
        cols.append(np.asarray(dk, dtype=float))
    return np.concatenate(cols, axis=1)


def support_coefficients(support_terms, speed) -> np.ndarray:
    """Coefficient of every support term at every speed, (N, n_support_terms): each support's
    remainder (:meth:`uqspline.physics.supports.SupportCoefficients.remainder_at`) computed once."""
    speed = np.atleast_1d(np.asarray(speed, dtype=float))
    cache: dict[int, np.ndarray] = {}
    cols = []
    for t in support_terms:
        key = id(t.support)
        if key not in cache:
            cache[key] = t.support.remainder_at(speed)
        cols.append(cache[key][:, t.index])
    return np.stack(cols, axis=1) if cols else np.zeros((speed.size, 0))


@dataclass(frozen=True)
class StateBasis:
    """The state matrix D of Eq. 58 as D0 + Σ_t coefficient_t · D_t over the terms of
    :meth:`RotorMatrices.speed_terms` (and the tabulated support terms, whose coefficients are
    interpolated at each row's speed), built once per set of matrices. ``stiffness`` terms (unit
    stiffness projectors, K part only) take per-row stiffness changes: the structural samples that
    share one reduced basis (:mod:`uqspline.physics.structures`)."""

    constant: np.ndarray  # (2n, 2n)
    terms: np.ndarray  # (n_terms, 2n, 2n)
    hysteretic: np.ndarray | None = None  # (2n, 2n): the +iηK_e term for sgn(ω − Ω) = +1
    support_terms: tuple = ()  # the SupportTerm objects whose coefficients vary with speed
    support_matrices: np.ndarray | None = None  # (n_support_terms, 2n, 2n)
    plane_mass: np.ndarray | None = None  # real formulation: M of one plane, for the whirl direction
    hysteretic_backward: np.ndarray | None = None  # real formulation: the +iηK_e term of the backward part

    def __post_init__(self):
        # Every term sits in the top rows, [−M⁻¹C_t, −M⁻¹K_t] (the rows [I, 0] are constant), and
        # most are real or imaginary (gyroscopic and −iΩC_r terms): D is assembled from the top
        # rows' real and imaginary parts apart, in real arithmetic, each over the terms that have one.
        n = self.constant.shape[0] // 2
        terms = self.terms.reshape(-1, 2 * n, 2 * n)
        if np.any(terms[:, n:, :]):
            raise ValueError("a state-matrix term must leave the rows [I, 0] of D unchanged")
        top = terms[:, :n, :]
        real_terms = np.flatnonzero(np.any(top.real != 0, axis=(1, 2)))
        imag_terms = np.flatnonzero(np.any(np.imag(top) != 0, axis=(1, 2)))
        object.__setattr__(self, "_top_parts", (n, real_terms, np.ascontiguousarray(top.real[real_terms]), imag_terms,
                                                np.ascontiguousarray(np.imag(top)[imag_terms])))

    @classmethod
    def from_matrices(cls, m, damper: np.ndarray | None = None, cross: tuple[np.ndarray, ...] | None = None,
                      stiffness: tuple[np.ndarray, ...] = ()) -> "StateBasis":
        """The basis of :class:`uqspline.physics.rotor.RotorMatrices` ``m`` with the unit SFD
        projector ``damper``, the unit cross-coupling projectors ``cross`` and the unit stiffness
        projectors ``stiffness``."""
        n = m.n
        minv = np.linalg.inv(m.mass)
        parts = m.speed_terms(damper, cross) + [(np.zeros((n, n)), P) for P in stiffness]
        tabulated = tuple(t for t in m.support_terms if t.support.tabulated)
        fixed = [t for t in m.support_terms if not t.support.tabulated]
        complex_ = any(np.iscomplexobj(a) for pair in parts for a in pair) or any(
            np.iscomplexobj(a) for t in m.support_terms for a in (t.damping, t.stiffness)) or m.has_hysteretic

        def block(c_part, k_part):
            D = np.zeros((2 * n, 2 * n), dtype=complex if complex_ else float)
            D[:n, :n] = -minv @ c_part
            D[:n, n:] = -minv @ k_part
            return D

        c0 = m.damping + m.rotating + sum((t.damping * t.value for t in fixed), np.zeros((n, n)))
        k0 = m.stiffness + sum((t.stiffness * t.value for t in fixed), np.zeros((n, n)))
        const = block(c0, k0)
        const[n:, :n] = np.eye(n)
        hyst = hyst_b = None
        if m.has_hysteretic and m.real:
            forward_part, backward_part = real_hysteretic(m.hysteretic_stiffness)
            hyst, hyst_b = block(np.zeros((n, n)), forward_part), block(np.zeros((n, n)), backward_part)
        elif m.has_hysteretic:
            hyst = block(np.zeros((n, n)), 1j * m.hysteretic_stiffness)
        sup = np.array([block(t.damping, t.stiffness) for t in tabulated]) if tabulated else None
        plane = m.mass[: n // 2, : n // 2] if m.real else None
        return cls(const, np.array([block(c, k) for c, k in parts]), hyst, tabulated, sup, plane, hyst_b)

    def state_matrices(self, speed, cl, ca, c_sfd, q, hysteretic_sign: float = 0.0, dk=None) -> np.ndarray:
        """D for rows of (speed (N,), CL (N, nc), CA (N, nc), c_sfd (N,), q (N, nq), stiffness
        changes dk (N, nk)); the hysteretic term enters with ``hysteretic_sign`` = sgn(ω − Ω)
        (see the module docstring of :mod:`uqspline.physics.rotor`)."""
        coef = term_coefficients(speed, cl, ca, c_sfd, q, dk)
        n, real_terms, real_parts, imag_terms, imag_parts = self._top_parts
        if coef.shape[1] != self.terms.shape[0]:
            raise ValueError(f"{coef.shape[1]} term coefficients per row for a basis of {self.terms.shape[0]} terms")
        D = np.empty((coef.shape[0],) + self.constant.shape, dtype=np.result_type(self.constant, self.terms))
        D[:] = self.constant
        top = D[:, :n, :]
        if real_terms.size:
            top += np.einsum("nt,tij->nij", coef[:, real_terms], real_parts)
        if imag_terms.size:
            top.imag += np.einsum("nt,tij->nij", coef[:, imag_terms], imag_parts)
        if self.support_matrices is not None:
            D = D + np.einsum("nt,tij->nij", support_coefficients(self.support_terms, speed), self.support_matrices)
        if self.hysteretic is not None and hysteretic_sign:
            D = D + hysteretic_sign * self.hysteretic
            if self.hysteretic_backward is not None:
                D = D + self.hysteretic_backward
        return D

    def eigenvalues(self, speed, cl, ca, c_sfd, q, signed: bool = True, dk=None) -> np.ndarray:
        """Eigenvalues of D for each row, (N, 2n), whirl-signed (the module docstring; NaN where
        the real formulation's conjugate twin of a mode stood) — or (N, 4n) padded with NaN when
        the rotor has hysteretic damping: the eigenvalues of sgn = +1 with Im λ > Ω and of
        sgn = −1 with Im λ ≤ Ω (:mod:`uqspline.physics.rotor`; in real coordinates the
        representatives with Im λ ≥ 0, :func:`real_hysteretic`, then signed by their orbit).
        ``signed`` False: in real coordinates, the representatives unsigned (no eigenvectors)."""
        if self.plane_mass is not None and not signed:
            return self._unsigned(speed, cl, ca, c_sfd, q, dk)
        if self.plane_mass is not None and self.hysteretic is None:
            D = self.state_matrices(speed, cl, ca, c_sfd, q, dk=dk)
            lam, vec = checked_eig(D, speed)
            return whirl_signed(lam, vec, self.plane_mass)
        if self.plane_mass is not None:
            s = np.asarray(speed, dtype=float)[:, None]
            out = []
            for sign in (+1.0, -1.0):
                lam, vec = checked_eig(self.state_matrices(speed, cl, ca, c_sfd, q, sign, dk), speed)
                keep = lam.imag > s if sign > 0 else (lam.imag >= 0) & (lam.imag <= s)
                signed = np.where(forward_share(vec, self.plane_mass) >= 0.5, lam, lam.conj())
                out.append(np.where(keep, signed, np.nan + 0j))
            return np.concatenate(out, axis=1)
        if self.hysteretic is None:
            return checked_eigvals(self.state_matrices(speed, cl, ca, c_sfd, q, dk=dk), speed)
        speed = np.asarray(speed, dtype=float)
        up = checked_eigvals(self.state_matrices(speed, cl, ca, c_sfd, q, +1.0, dk), speed)
        down = checked_eigvals(self.state_matrices(speed, cl, ca, c_sfd, q, -1.0, dk), speed)
        s = speed[:, None]
        return np.concatenate([np.where(up.imag > s, up, np.nan), np.where(down.imag <= s, down, np.nan)], axis=1)


    def _unsigned(self, speed, cl, ca, c_sfd, q, dk=None) -> np.ndarray:
        """Real formulation, one eigenvalue per mode with Im λ ≥ 0, direction not resolved."""
        if self.hysteretic is None:
            lam = checked_eigvals(self.state_matrices(speed, cl, ca, c_sfd, q, dk=dk), speed)
            return np.where(lam.imag >= 0, lam, np.nan + 0j)
        s = np.asarray(speed, dtype=float)[:, None]
        up = checked_eigvals(self.state_matrices(speed, cl, ca, c_sfd, q, +1.0, dk), speed)
        down = checked_eigvals(self.state_matrices(speed, cl, ca, c_sfd, q, -1.0, dk), speed)
        return np.concatenate([np.where(up.imag > s, up, np.nan), np.where((down.imag >= 0) & (down.imag <= s), down, np.nan)],
                              axis=1)


def real_hysteretic(h_real: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The hysteretic term of the real formulation, split by whirl direction.

    For an eigen-solution e^{λt} with Im λ = ω ≥ 0 and coordinates [u; v], the forward part
    a = u + iv whirls at +ω, relative to the shaft at ω − Ω, and feels +iη sgn(ω − Ω) K_e; the
    backward part b = u − iv whirls at −ω, relative at −ω − Ω < 0, and feels (in the conjugate
    equation it enters) +iη K_e. With X = iηK_e and [a; b] = P[u; v], P = [[I, iI], [I, −iI]],
    the two terms are P⁻¹ diag(X, 0) P = ½[[X, iX], [−iX, X]] (multiplied by sgn(ω − Ω)) and
    P⁻¹ diag(0, X) P = ½[[X, −iX], [iX, X]]. ``h_real`` is the realified ηK_e, [[H, 0], [0, H]]."""
    h = h_real.shape[0] // 2
    X = 1j * np.asarray(h_real)[:h, :h]
    return 0.5 * np.block([[X, 1j * X], [-1j * X, X]]), 0.5 * np.block([[X, -1j * X], [1j * X, X]])


def forward_share(vec: np.ndarray, plane_mass: np.ndarray) -> np.ndarray:
    """Share of the kinetic energy in the forward circular part of each real-formulation mode:
    aᴴM₁a / (aᴴM₁a + bᴴM₁b) with a = u + iv, b = u − iv (module docstring). ``vec`` is (..., 2n, m),
    the state eigenvectors [q'; q]; returns (..., m), 1 for pure forward, 0 for pure backward
    whirl, ½ for a straight-line orbit."""
    nq = vec.shape[-2] // 2
    nc = nq // 2
    u, v = vec[..., nq: nq + nc, :], vec[..., nq + nc:, :]
    a, b = u + 1j * v, u - 1j * v
    ef = np.einsum("...im,ij,...jm->...m", a.conj(), plane_mass, a).real
    eb = np.einsum("...im,ij,...jm->...m", b.conj(), plane_mass, b).real
    total = ef + eb
    return np.where(total > 0, ef / np.where(total > 0, total, 1.0), 0.5)


def whirl_signed(lam: np.ndarray, vec: np.ndarray, plane_mass: np.ndarray) -> np.ndarray:
    """One eigenvalue per mode of a real state matrix, signed by the whirl direction of its orbit
    (the module docstring): λ of each pair with Im λ > 0 when the mode whirls forward, its
    conjugate when backward, real eigenvalues as they are, NaN in place of the twins."""
    forward = forward_share(vec, plane_mass) >= 0.5
    signed = np.where(forward, lam, lam.conj())
    return np.where(lam.imag >= 0, signed, np.nan + 0j)


class UntrustedEigenvalues(ValueError):
    """An eigenvalue problem whose result cannot be trusted (non-finite matrix or eigenvalues,
    a trace residual, or eigenvalues below the round-off of the matrix); the message says which."""


#: Largest ‖D‖_F trusted: K/M of a real rotor stays below about 1e24 1/s² (1e12 N/m on 1e-12 kg);
#: far beyond it the matrix holds a value of absurd magnitude and its low modes are round-off.
MAX_STATE_NORM = 1e40


def _where(speed_rad_s, i: int) -> str:
    if speed_rad_s is None:
        return f"row {i}"
    return f"{float(np.ravel(speed_rad_s)[i]):.6g} rad/s"


def _refuse_matrix(D: np.ndarray, speed_rad_s) -> np.ndarray:
    """‖D‖_F per row, after refusing a non-finite D or one beyond :data:`MAX_STATE_NORM`."""
    finite = np.isfinite(D).all(axis=(1, 2))
    if not finite.all():
        raise UntrustedEigenvalues(f"state matrix at {_where(speed_rad_s, int(np.flatnonzero(~finite)[0]))} is not "
                                   "finite (an input of absurd magnitude?)")
    with np.errstate(over="ignore", invalid="ignore"):
        norm = np.linalg.norm(D, axis=(1, 2))
    big = ~(norm <= MAX_STATE_NORM)
    if big.any():
        i = int(np.flatnonzero(big)[0])
        raise UntrustedEigenvalues(f"state matrix at {_where(speed_rad_s, i)} has norm {norm[i]:.3g}, beyond the "
                                   f"{MAX_STATE_NORM:g} any rotor reaches (an input of absurd magnitude?)")
    return norm


def _refuse_result(lam: np.ndarray, D: np.ndarray, norm: np.ndarray, speed_rad_s) -> None:
    with np.errstate(over="ignore", invalid="ignore"):
        mag = np.abs(lam).sum(axis=1) + norm * np.finfo(float).eps * D.shape[-1]
        residual = np.abs(lam.sum(axis=1) - np.einsum("nii->n", D))
    bad = ~np.isfinite(lam).all(axis=1) | ~(residual <= 1e-8 * mag)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise UntrustedEigenvalues(f"eigenvalues at {_where(speed_rad_s, i)} not trusted: Σλ differs from tr D by "
                                   f"{residual[i]:.3g} against Σ|λ| = {mag[i]:.3g} 1/s")


def checked_eigvals(D: np.ndarray, speed_rad_s=None) -> np.ndarray:
    """``np.linalg.eigvals`` of a stack of state matrices (N, m, m), with a sanity check.

    A row is refused (:class:`UntrustedEigenvalues`, naming the speed) when D or its
    eigenvalues are not finite, when ‖D‖_F exceeds :data:`MAX_STATE_NORM` (an input of absurd
    magnitude: the low modes would be round-off), or when Σλ differs from tr D by more than
    1e-8 (Σ|λ| + ‖D‖_F·ε·m) (a failed solve). The check costs a norm and a trace per matrix.
    """
    norm = _refuse_matrix(D, speed_rad_s)
    try:
        lam = np.linalg.eigvals(D)
    except np.linalg.LinAlgError as exc:
        raise UntrustedEigenvalues(f"eigenvalue solve failed: {exc}") from None
    _refuse_result(lam, D, norm, speed_rad_s)
    return lam


def checked_eig(D: np.ndarray, speed_rad_s=None) -> tuple[np.ndarray, np.ndarray]:
    """``np.linalg.eig`` (eigenvalues and right eigenvectors) with the checks of
    :func:`checked_eigvals`."""
    norm = _refuse_matrix(D, speed_rad_s)
    try:
        lam, vec = np.linalg.eig(D)
    except np.linalg.LinAlgError as exc:
        raise UntrustedEigenvalues(f"eigenvalue solve failed: {exc}") from None
    _refuse_result(lam, D, norm, speed_rad_s)
    return lam.astype(complex), vec.astype(complex)
