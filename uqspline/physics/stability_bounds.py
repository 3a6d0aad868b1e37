"""Speeds at which no eigenvalue can have a positive real part: what the threshold search may skip.

Two theorems about the complex equation of motion of :mod:`uqspline.physics.rotor`,

    M q'' + (C + C_r − iΩ G) q' + (K − i Q − iΩ C_r) q = 0,

stated with their conditions in ``docs/evaluation.md`` ("What the threshold search skips").
Write an eigenpair as λ = σ + iω, v, and m = vᴴMv, k = vᴴKv, c = vᴴCv, c_r = vᴴC_r v,
g = vᴴGv (all real when the matrices are real symmetric). With Q = 0 and no hysteretic term,

    m λ² + (c + c_r) λ − iΩ g λ + k − iΩ c_r = 0,

whose imaginary part is σ (2mω − Ωg) = c_r (Ω − ω) − c ω and whose real part is
m (σ² − ω²) + (c + c_r) σ + Ωgω + k = 0.

* **No circulatory force** (c_r = 0 at that speed, m > 0, k > 0, c ≥ 0): the energy
  ½ q'ᴴMq' + ½ qᴴKq does not grow (its rate is −q'ᴴCq'), so σ ≤ 0.
* **Rotating damping as the only destabilising force** (m > 0, c ≥ 0, c_r ≥ 0): σ > 0 needs
  mω² − Ωgω − k > 0 (real part), i.e. ω above the forward root ω₊(v) of that quadratic or below
  its backward root; the imaginary part then rules out ω < 0 and ω ≥ Ω. So an unstable mode
  whirls at ω₊(v) < ω < Ω, which needs vᴴ(K − Ω²(M − G))v < 0: below the first speed Ω_c
  where K − Ω²(M − G) stops being positive definite (the first forward critical speed of the
  undamped gyroscopic rotor, from the pencil (M − G, K)) nothing can go unstable.

The functions here check the conditions on the matrices the evaluator actually solves (reduced
or full, every coupling state it may use) and on each sample (Q = 0, CL, CA, c_sfd ≥ 0); any
doubt — a hysteretic shaft, an unsymmetric or indefinite matrix, ``omega_reference = "whirl"``
(the friction coefficients then depend on the eigenvalue itself) — disables the shortcut.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from uqspline.physics.rotor import RotorMatrices

_SYMMETRY_TOL = 1e-10  # relative asymmetry accepted as round-off
_DEFINITE_TOL = 1e-10  # relative eigenvalue accepted as zero


@dataclass(frozen=True)
class SystemBounds:
    """What the theorems need of one set of matrices: whether their conditions hold
    (``dissipative``: M ≻ 0, K ≻ 0, C, C_r, every coupling and damper projector ⪰ 0, G real
    symmetric, no hysteretic term), whether C_r ≠ 0, and Ω_c (rad/s; inf when
    K − Ω²(M − G) stays positive definite at every speed)."""

    dissipative: bool
    has_rotating: bool
    supercritical_speed_rad_s: float
    reason: str = ""


def _real_symmetric(a: np.ndarray) -> bool:
    a = np.asarray(a)
    if np.iscomplexobj(a) and np.any(a.imag):
        return False
    a = np.real(a)
    scale = max(float(np.abs(a).max(initial=0.0)), 1e-300)
    return bool(np.abs(a - a.T).max(initial=0.0) <= _SYMMETRY_TOL * scale)


def _min_relative_eig(a: np.ndarray) -> float:
    """Smallest eigenvalue of the symmetric part over the largest |eigenvalue| (0 for a zero matrix)."""
    a = np.real(np.asarray(a))
    w = np.linalg.eigvalsh(0.5 * (a + a.T))
    scale = float(np.abs(w).max(initial=0.0))
    return 0.0 if scale == 0 else float(w.min() / scale)


def system_bounds(m: RotorMatrices, damper: np.ndarray | None) -> SystemBounds:
    """Check the theorems' conditions on one set of matrices and compute Ω_c."""
    if m.has_hysteretic:
        return SystemBounds(False, True, 0.0, "hysteretic shaft damping")
    if m.real or m.support_terms:
        return SystemBounds(False, True, 0.0, "supports with cross-coupled, anisotropic or speed-dependent coefficients")
    semidefinite = {"C": m.damping, "C_r": m.rotating}
    semidefinite.update({f"coupling projector {i}": P for i, P in enumerate(m.coupling_lateral + m.coupling_angular)})
    if damper is not None:
        semidefinite["SFD projector"] = damper
    for name, a in {"M": m.mass, "K": m.stiffness, "G": m.gyroscopic, **semidefinite}.items():
        if not _real_symmetric(a):
            return SystemBounds(False, True, 0.0, f"{name} is not real symmetric")
    for name, a in semidefinite.items():
        if _min_relative_eig(a) < -_DEFINITE_TOL:
            return SystemBounds(False, True, 0.0, f"{name} is not positive semidefinite")
    for name, a in {"M": m.mass, "K": m.stiffness}.items():
        if _min_relative_eig(a) <= _DEFINITE_TOL:
            return SystemBounds(False, True, 0.0, f"{name} is not positive definite (negative stiffness?)")
    # K − Ω²(M − G) ≻ 0  ⇔  1 − Ω² ν > 0 for every ν of (M − G) v = ν K v.
    nu = scipy.linalg.eigh(np.real(m.mass - m.gyroscopic), np.real(m.stiffness), eigvals_only=True)
    nu_max = float(nu.max())
    omega_c = float("inf") if nu_max <= 0 else 1.0 / np.sqrt(nu_max)
    # A hair below Ω_c: the test K − Ω²(M − G) ≻ 0 must hold with margin at a skipped point.
    return SystemBounds(True, bool(np.any(m.rotating)), omega_c * (1 - 1e-9))


def first_needed_points(evaluator, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per sample of ``evaluator`` (a :class:`uqspline.physics.model.StabilityEvaluator`): the
    index of the first grid point at or above Ω_c (0 where the supercritical bound does not
    apply), and whether no circulatory force acts at any grid point (then every grid point is
    provably stable)."""
    S, G = len(evaluator.ops), grid.shape[-1]
    none = np.zeros(S, dtype=int), np.zeros(S, dtype=bool)
    if evaluator.model.form.omega_reference == "whirl" or G == 0:
        return none
    bounds = []
    for system in evaluator.systems.values():
        use_reduced = evaluator.reduced and system.reduced is not None
        m = system.reduced if use_reduced else system.full
        bounds.append(system_bounds(m, system.damper_reduced if use_reduced else system.damper_full))
    if not all(b.dissipative for b in bounds):
        return none
    ops = evaluator.ops
    cl, ca, _, _ = evaluator.coefficients(grid, evaluator._reference(None))
    sample_ok = ((ops.cross_coupling_N_per_m == 0).all(axis=1) & (ops.sfd_damping_N_s_per_m >= 0)
                 & (cl >= 0).all(axis=(1, 2)) & (ca >= 0).all(axis=(1, 2)))
    # Ω_c per sample: the smallest over the coupling states, or each shared-basis structure's own.
    omega_c = (np.full(S, min(b.supercritical_speed_rad_s for b in bounds)) if evaluator.structure is None
               else evaluator.structure.supercritical_speed_rad_s)
    first = np.where(sample_ok, (np.broadcast_to(grid, (S, G)) < omega_c[:, None]).sum(axis=1), 0)
    no_circulation = (sample_ok & (cl == 0).all(axis=(1, 2)) & (ca == 0).all(axis=(1, 2))
                      & (not any(b.has_rotating for b in bounds)))
    return first, no_circulation
