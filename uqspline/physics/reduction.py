"""Reduced-order model: a Ritz basis of the non-rotating rotor plus static corrections.

The basis is the lowest ``n_modes`` undamped modes of the non-rotating rotor (couplings elastic)
augmented by the static deflections K⁻¹f under unit loads on every coupling's relative lateral
and angular coordinates and at every damper, cross-coupling and non-constant or directional
support node, so that the stiff coupling
springs and the local friction, SFD and Q terms are represented exactly in the static limit
(residual flexibility, as in Craig–Bampton). The augmented basis is M-orthonormalised and
re-diagonalised. The reduction is checked against the full-order model in the tests.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh

from uqspline.physics.rotor import RotorMatrices, Rotor, lateral_dof


def ritz_basis(matrices: RotorMatrices, rotor: Rotor, n_modes: int,
               modes: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Columns spanning the reduced space, in the coordinates of ``matrices``: the ``n_modes``
    lowest undamped modes and the static deflections under a unit load at every coupling, damper,
    cross-coupling and support. ``modes``: the undamped eigenpairs (ω², Φ) of ``matrices`` when
    the caller has them (bases of several sizes of one structure)."""
    n = matrices.n
    n_modes = min(n_modes, n)
    w2, phi = eigh(matrices.stiffness, matrices.mass) if modes is None else modes
    vectors = [phi[:, :n_modes]]
    loads = []
    loads.extend(matrices.coupling_lateral)
    loads.extend(matrices.coupling_angular)
    T = matrices.transform
    nodes = [d.node for d in rotor.dampers] + [q.node for q in rotor.cross_couplings] + [s.node for s in rotor.supports]
    for node in nodes:
        e = np.zeros(T.shape[0])
        e[lateral_dof(node)] = 1.0
        loads.append(np.outer(T.T @ e, T.T @ e))
    if loads:
        # A rank-one projector P = e eᵀ: its column space is e; take the dominant column.
        forces = []
        for P in loads:
            j = int(np.argmax(np.abs(np.diag(P))))
            if P[j, j] > 0:
                forces.append(P[:, j] / np.sqrt(P[j, j]))
        if forces:
            vectors.append(np.linalg.solve(matrices.stiffness, np.array(forces).T))
    V = np.hstack(vectors)
    # Scale every column to unit mass norm first: static corrections of the stiff coupling
    # springs are tiny (K⁻¹f ~ 1e-10 m/N) and would otherwise look linearly dependent.
    V = V / np.sqrt(np.einsum("ij,ik,kj->j", V, matrices.mass, V))
    # Orthonormalise in the mass metric, drop dependent directions, re-diagonalise.
    Mr = V.T @ matrices.mass @ V
    s, U = np.linalg.eigh(Mr)
    keep = s > s.max() * 1e-10
    V = V @ U[:, keep] / np.sqrt(s[keep])
    w2r, Ur = eigh(V.T @ matrices.stiffness @ V)
    return V @ Ur


def reduce(matrices: RotorMatrices, rotor: Rotor, n_modes: int = 12) -> RotorMatrices:
    """Project the rotor onto its Ritz basis (mass matrix ≈ identity)."""
    return matrices.project(ritz_basis(matrices, rotor, n_modes))


def mode_errors(full: np.ndarray, reduced: np.ndarray,
                max_frequency_rad_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The modes of the full model an analysis watches — underdamped (|Re λ| < |Im λ|), whirling
    at most ``max_frequency_rad_s`` — and, for each, the nearest eigenvalue λ_r of the reduced
    model and the relative distance |λ_r − λ| / |λ|. ``full`` and ``reduced`` are one row of
    eigenvalues each (NaN ignored); returns (the watched full eigenvalues, their reduced
    matches — NaN when the reduced model has none —, the errors). Distances are taken between
    Re λ + i|Im λ|: a nearly straight orbit's whirl direction (its sign) is not a property of
    the basis."""
    f = full[np.isfinite(full)]
    r = reduced[np.isfinite(reduced)]
    watched = f[(np.abs(f.imag) <= max_frequency_rad_s) & (np.abs(f.real) < np.abs(f.imag))]
    if r.size == 0:
        return watched, np.full(watched.size, np.nan + 0j), np.full(watched.size, np.inf)
    fold = lambda z: z.real + 1j * np.abs(z.imag)  # noqa: E731
    dist = np.abs(fold(watched)[:, None] - fold(r)[None, :])
    nearest = np.argmin(dist, axis=1) if watched.size else np.zeros(0, dtype=int)
    return watched, r[nearest], dist[np.arange(watched.size), nearest] / np.abs(watched)


@dataclass(frozen=True)
class ReductionCheck:
    """What :func:`uqspline.physics.model.prepare_systems` checked: the Ritz modes of the basis
    solved (0: the full model, asked for or fallen back to), the coordinates solved and those of
    the full model, the largest relative eigenvalue difference found against the reference (of
    the last reduced basis tried, when it fell back), the tolerance, and whether the reference
    was the full model (else a reduced basis of at least twice as many modes)."""

    n_modes: int
    model_dof: int
    full_dof: int
    max_relative_error: float
    tolerance: float
    against_full: bool = True

    @property
    def fell_back(self) -> bool:
        return self.n_modes == 0 and self.max_relative_error > self.tolerance
