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

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Mapping

import numpy as np
import scipy.linalg
from scipy.linalg import eigh

from uqspline.physics.rotor import RotorMatrices, Rotor, lateral_dof

if TYPE_CHECKING:
    from uqspline.physics.assembly import RigModel
    from uqspline.physics.model import PreparedSystem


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


# --- the check of a reduced model against a richer one (model.prepare_systems) -------------

def check_speeds_rad_s(model: RigModel, critical_speed_rad_s: float) -> np.ndarray:
    """Where the reduced model is checked against the full one: both ends and the middle of the
    analysed range, and just above the first critical speed when it lies in the range."""
    lo, hi = model.speed_range_rad_s
    speeds = [max(lo, 1e-3 * hi), 0.5 * (lo + hi), hi]
    if np.isfinite(critical_speed_rad_s) and lo < critical_speed_rad_s < hi:
        speeds.append(min(critical_speed_rad_s * 1.01, hi))
    return np.unique(speeds)


@dataclass(frozen=True)
class Reference:
    """The eigenvalues a candidate basis is compared with: a richer reduced model (or the full
    one) at the check speeds, and its first critical speed."""

    speeds_rad_s: np.ndarray
    eigenvalues: np.ndarray  # (speeds, 2n)
    first_critical_speed_rad_s: float


def reference_eigenvalues(model: RigModel, systems: Mapping[tuple[bool, ...], PreparedSystem],
               reference: Mapping[tuple[bool, ...], PreparedSystem] | None) -> Reference:
    """The richer model ``reference`` (None: the full model of ``systems``) at
    :func:`check_speeds_rad_s` of its own first critical speed, at the rig's operating point."""
    from uqspline.physics.model import make_evaluator
    from uqspline.physics.stability import first_critical_speed

    if reference is None:
        other = replace(make_evaluator(model, None, True, systems), reduced=False)
        wn = first_critical_speed(other.elastic.full, upper_rad_s=max(model.speed_range_rad_s[1] * 3, 1.0))
    else:
        other = make_evaluator(model, None, True, reference)
        wn = other.first_critical_speed_rad_s
    speeds = check_speeds_rad_s(model, wn)
    return Reference(speeds, other.eigenvalues(speeds)[0], wn)


def error_against(model: RigModel, systems: Mapping[tuple[bool, ...], PreparedSystem], ref: Reference) -> float:
    from uqspline.physics.model import make_evaluator

    reduced = make_evaluator(model, None, True, systems)
    lam_r = reduced.eigenvalues(ref.speeds_rad_s)[0]
    worst = max((float(np.max(e, initial=0.0)) for e in
                 (mode_errors(lf, lr, 2 * model.speed_range_rad_s[1])[2] for lf, lr in zip(ref.eigenvalues, lam_r))),
                default=0.0)
    wn, wn_ref = reduced.first_critical_speed_rad_s, ref.first_critical_speed_rad_s
    if np.isfinite(wn) != np.isfinite(wn_ref):
        return float("inf")
    if np.isfinite(wn) and wn_ref > 0:
        worst = max(worst, abs(wn - wn_ref) / wn_ref)
    return worst


def reduction_error(model: RigModel, systems: Mapping[tuple[bool, ...], PreparedSystem],
                    reference: Mapping[tuple[bool, ...], PreparedSystem] | None = None) -> float:
    """Largest relative difference of the reduced model ``systems`` from ``reference`` (a richer
    reduced model; None: the full model) at the rig's own operating point: over every watched
    mode of the reference (:func:`uqspline.physics.reduction.mode_errors`, whirling up to twice
    the top of the range) at :func:`check_speeds_rad_s` of the reference's first critical speed,
    and of the first critical speed."""
    return error_against(model, systems, reference_eigenvalues(model, systems, reference))


def modes_in_range(model: RigModel, systems: Mapping[tuple[bool, ...], PreparedSystem]) -> int:
    """Undamped modes of the non-rotating full model (couplings elastic, supports at their
    reference) whirling at most twice the top of the range: the fewest a basis may hold."""
    full = systems[(False,) * len(model.couplings)].full
    w2 = scipy.linalg.eigh(full.stiffness, full.mass, eigvals_only=True)
    count = int(np.sum(w2 <= (2 * model.speed_range_rad_s[1]) ** 2))
    return count // 2 if full.real else count
