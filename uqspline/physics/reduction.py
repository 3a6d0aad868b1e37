"""Reduced-order model: a Ritz basis of the non-rotating rotor plus static corrections.

The basis is the lowest ``n_modes`` undamped modes of the non-rotating rotor (couplings elastic)
augmented by the static deflections K⁻¹f under unit loads on every coupling's relative lateral
and angular coordinates and at every damper and cross-coupling node, so that the stiff coupling
springs and the local friction, SFD and Q terms are represented exactly in the static limit
(residual flexibility, as in Craig–Bampton). The augmented basis is M-orthonormalised and
re-diagonalised. The reduction is checked against the full-order model in the tests.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import eigh

from uqspline.physics.rotor import RotorMatrices, Rotor, lateral_dof


def ritz_basis(matrices: RotorMatrices, rotor: Rotor, n_modes: int) -> np.ndarray:
    """Columns spanning the reduced space, in the coordinates of ``matrices``."""
    n = matrices.n
    n_modes = min(n_modes, n)
    w2, phi = eigh(matrices.stiffness, matrices.mass)
    vectors = [phi[:, :n_modes]]
    loads = []
    loads.extend(matrices.coupling_lateral)
    loads.extend(matrices.coupling_angular)
    T = matrices.transform
    for node in [d.node for d in rotor.dampers] + [q.node for q in rotor.cross_couplings]:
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
