"""Structural samples that share one reduced basis.

A sample that changes only the stiffness of isotropic supports and the face width of spline
couplings changes the stiffness matrix by terms at coordinates whose static deflections the Ritz
basis already holds (the support node, the coupling's relative lateral and angular coordinates:
:func:`uqspline.physics.reduction.ritz_basis`): K = K₀ + Σ_j Δk_j P_j with unit projectors P_j,
and the couplings' friction parameters (Eqs. 26, 31, 71) change with the face width. Such
samples are solved together, as one batch, on the nominal structure's reduced basis: the reduced
stiffness of a sample is K_r,0 + Σ_j Δk_j Bᵀ P_j B, each sample has its own first critical speed
(the synchronous critical speed of Theorem 2, ``docs/evaluation.md``) and its own coupling
parameters. A sample shares the basis when the basis holds at every corner of its box of octaves
(:func:`octave`, :func:`octave_corners`: each structural value between the nominal value times
two consecutive powers of two), so that whether it does depends on the sample alone, never on
the others of its batch.
"""
from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import scipy.linalg

from uqspline.physics.rotor import lateral_dof
from uqspline.physics.spline import SplineCoupling

__all__ = ["SHARED_FIELDS", "StructureBatch", "octave", "octave_corners", "shared_field", "stiffness_projectors",
           "structure_batch"]

#: The structural fields a shared basis takes: (table, field) of a dotted path ``table.<name>.field``.
SHARED_FIELDS = (("bearings", "stiffness_N_per_m"), ("couplings", "face_width_m"))

# Coupling fields that depend on the face width (Eqs. 15, 21 through the tooth-pair stiffness;
# the Table-1 amplitude offset of Eq. 31).
_COUPLING_FIELDS = ("face_width_m", "lateral_stiffness_N_per_m", "angular_stiffness_N_m_per_rad",
                    "lateral_amplitude_offset_m", "angular_amplitude_offset_rad")


def shared_field(path: str) -> bool:
    """True for a dotted path a shared basis takes (:data:`SHARED_FIELDS`)."""
    parts = path.split(".")
    return len(parts) == 3 and (parts[0], parts[2]) in SHARED_FIELDS


@dataclass(frozen=True, eq=False)
class StructureBatch:
    """Per-sample structure of a batch that shares one reduced basis.

    ``stiffness_change_N_per_m`` (S, nk): the change of each stiffness of
    :func:`stiffness_projectors` from the nominal structure (N/m or N·m/rad);
    ``coupling_fields``: per coupling, the per-sample values (S,) of the fields that vary;
    ``first_critical_speed_rad_s`` (S,); ``supercritical_speed_rad_s`` (S,): Ω_c of Theorem 2
    (``docs/evaluation.md``), 0 where the sample's stiffness is not positive definite.
    """

    stiffness_change_N_per_m: np.ndarray
    coupling_fields: tuple[Mapping[str, np.ndarray], ...]
    first_critical_speed_rad_s: np.ndarray
    supercritical_speed_rad_s: np.ndarray

    def coupling(self, base: SplineCoupling, k: int, rows=None) -> SplineCoupling:
        """Coupling ``k`` with its per-sample fields as column arrays (R, 1) of the ``rows``."""
        fields = self.coupling_fields[k]
        if not fields:
            return base
        out = copy.copy(base)
        for name, values in fields.items():
            v = values if rows is None else values[rows]
            object.__setattr__(out, name, np.asarray(v, dtype=float)[:, None])
        return out

    def take(self, rows) -> "StructureBatch":
        """The batch of the samples ``rows``."""
        return StructureBatch(self.stiffness_change_N_per_m[rows], tuple({f: v[rows] for f, v in c.items()}
                                                                          for c in self.coupling_fields),
                              self.first_critical_speed_rad_s[rows], self.supercritical_speed_rad_s[rows])

    def rows(self, rows=None) -> tuple[np.ndarray, np.ndarray]:
        """(stiffness changes (R, nk), first critical speeds (R,)) of the ``rows``."""
        if rows is None:
            return self.stiffness_change_N_per_m, self.first_critical_speed_rad_s
        return self.stiffness_change_N_per_m[rows], self.first_critical_speed_rad_s[rows]


def stiffness_projectors(model, bearings: Sequence[str]) -> tuple[np.ndarray, ...]:
    """Unit stiffness projectors in the full complex coordinates: each named bearing's lateral
    coordinate, then each coupling's relative lateral and relative angular projector (the KL and
    KA of :func:`uqspline.physics.rotor.assemble`)."""
    from uqspline.physics.rotor import relative_projector, tilt_dof

    n = model.rotor.n_dof
    nodes = {b.name: b.node for b in model.rotor.bearings}
    out = []
    for name in bearings:
        P = np.zeros((n, n))
        P[lateral_dof(nodes[name]), lateral_dof(nodes[name])] = 1.0
        out.append(P)
    for link in model.rotor.couplings:
        out.append(relative_projector(n, lateral_dof(link.external_node), lateral_dof(link.internal_node)))
        out.append(relative_projector(n, tilt_dof(link.external_node), tilt_dof(link.internal_node)))
    return tuple(out)


def structure_batch(model, reduced, projectors_reduced: Sequence[np.ndarray], bearings: Sequence[str],
                    stiffness: Mapping[str, np.ndarray], couplings: Sequence[Sequence[SplineCoupling]]) -> StructureBatch:
    """The batch of S structures: ``stiffness[name]`` (S,) the support stiffness of each bearing
    of ``bearings`` (N/m), ``couplings[i]`` the couplings of sample i; ``reduced`` the nominal
    structure's reduced matrices and ``projectors_reduced`` the reduced :func:`stiffness_projectors`."""
    nominal_k = {b.name: b.stiffness_N_per_m for b in model.rotor.bearings}
    S = len(couplings)
    cols = [np.asarray(stiffness[name], dtype=float) - nominal_k[name] for name in bearings]
    fields = []
    for k, c0 in enumerate(model.couplings):
        cols.append(np.array([cs[k].lateral_stiffness_N_per_m for cs in couplings]) - c0.lateral_stiffness_N_per_m)
        cols.append(np.array([cs[k].angular_stiffness_N_m_per_rad for cs in couplings]) - c0.angular_stiffness_N_m_per_rad)
        per = {f: np.array([getattr(cs[k], f) for cs in couplings], dtype=float) for f in _COUPLING_FIELDS}
        fields.append({f: v for f, v in per.items() if np.any(v != getattr(c0, f))})
    dk = np.stack(cols, axis=1) if cols else np.zeros((S, 0))
    P = np.asarray(projectors_reduced) if len(projectors_reduced) else np.zeros((0,) + reduced.stiffness.shape)
    K = reduced.stiffness[None] + np.einsum("sk,kij->sij", dk, P)
    MG = np.real(reduced.mass - reduced.gyroscopic)
    omega_c = np.full(S, np.nan)
    for i in range(S):
        try:
            nu_max = float(scipy.linalg.eigh(MG, np.real(K[i]), eigvals_only=True).max())
        except np.linalg.LinAlgError:  # not positive definite: the caller refuses the sample
            continue
        omega_c[i] = np.inf if nu_max <= 0 else 1.0 / np.sqrt(nu_max)
    upper = max(model.speed_range_rad_s[1] * 3, 1.0)
    wn = np.where(omega_c <= upper, omega_c, np.nan)  # as first_critical_speed: NaN above 3x the range
    return StructureBatch(dk, tuple(fields), wn, np.where(np.isfinite(omega_c) | (omega_c == np.inf),
                                                          omega_c * (1 - 1e-9), 0.0))


def octave(value: float, nominal: float) -> int | None:
    """The octave j of a structural value relative to its nominal value, v0·2^j ≤ v < v0·2^(j+1)
    (None unless both are positive and finite): a sample shares the basis when the basis holds
    at every corner of its box of octaves, a box that depends on the sample alone."""
    if not (np.isfinite(value) and np.isfinite(nominal) and value > 0 and nominal > 0):
        return None
    j = int(np.floor(np.log2(value / nominal)))
    # log2 rounding at an octave's edge: settle j by the exact comparison
    if np.ldexp(nominal, j) > value:
        j -= 1
    elif np.ldexp(nominal, j + 1) <= value:
        j += 1
    return j


def octave_corners(box: Sequence[int], nominal: Sequence[float]) -> list[tuple[float, ...]]:
    """The corners of a box of octaves (one octave j per field): every combination of v0·2^j and
    v0·2^(j+1), exact (powers of two)."""
    return [tuple(float(np.ldexp(v0, j + d)) for v0, j, d in zip(nominal, box, ends))
            for ends in itertools.product((0, 1), repeat=len(box))]
