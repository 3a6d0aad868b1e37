"""From a rig file to a stability analysis: the deterministic model of the paper.

:func:`build_model` (:mod:`uqspline.physics.assembly`) turns a validated
:class:`uqspline.rig.Rig` into physics objects (:class:`RigModel`): the finite-element rotor, the
spline couplings, the SFD and the model-form options. :func:`prepare` assembles (and optionally
reduces) the matrices once: the explicit, reusable expensive object. :class:`OperatingPoint` holds the quantities that change per sample
without touching the matrices (μ, T, clearances, SFD damping, cross-coupling Q), and
:func:`analyze` computes the first critical speed, the threshold speed of instability, γ, the
locked state and the stability margin.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Mapping

import numpy as np
import scipy.linalg

from uqspline.physics.assembly import (RPM, OperatingPoint, OperatingPoints, RigModel, SFDModel, build_model, rad_s_to_rpm,
                                       rpm_to_rad_s)
from uqspline.physics.reduction import (ReductionCheck, check_speeds_rad_s, error_against, modes_in_range,
                                        reduction_error, reference_eigenvalues, ritz_basis)
from uqspline.physics.rotor import RotorMatrices, assemble, lateral_dof, plane_basis, realified, realify
from uqspline.physics.state_space import StateBasis
from uqspline.physics.structures import StructureBatch
from uqspline.physics.spline import friction_coefficients, x0_implied_state
from uqspline.physics.stability import (NEUTRAL_TOLERANCE, first_critical_speed, first_forward_log_decrement,
                                        log_decrement, stability_margin)
from uqspline.physics.threshold_search import ThresholdShortcuts, search as search_thresholds
from uqspline.util.blas import single_blas_thread

__all__ = ["NEUTRAL_TOLERANCE", "OperatingPoint", "OperatingPoints", "PreparedSystem", "RPM", "RigModel", "SFDModel",
           "StabilityEvaluator", "StabilityResult", "ThresholdShortcuts", "analyze", "analyze_batch", "build_model", "stability_margin",
           "first_forward_log_decrement", "make_evaluator", "prepare", "prepare_systems", "check_speeds_rad_s", "reduction_error",
           "rad_s_to_rpm", "rpm_to_rad_s", "scan_grid_rad_s"]


@dataclass(frozen=True)
class PreparedSystem:
    """Assembled matrices of one coupling state (which couplings are rigid), full and reduced.

    ``damper_*`` is the SFD's unit projector and ``cross_*`` those of the cross-couplings: a
    sample's SFD damping and Q values enter as multiples of them, without reassembly.
    ``first_critical_speed_rad_s`` is computed once here (it does not depend on μ, T, clearance
    or SFD damping). ``basis_full``/``basis_reduced`` express Eq. 58 for batched evaluation.
    """

    rigid: tuple[bool, ...]
    full: RotorMatrices
    reduced: RotorMatrices | None
    damper_full: np.ndarray
    damper_reduced: np.ndarray | None
    cross_full: tuple[np.ndarray, ...]
    cross_reduced: tuple[np.ndarray, ...]
    first_critical_speed_rad_s: float
    basis_full: StateBasis = field(repr=False, default=None)
    basis_reduced: StateBasis | None = field(repr=False, default=None)
    check: ReductionCheck | None = None

    def matrices(self, op: "OperatingPoint", reduced: bool = True) -> RotorMatrices:
        """The matrices with this sample's SFD damping and Q values in place."""
        use_reduced = reduced and self.reduced is not None
        base = self.reduced if use_reduced else self.full
        damper = self.damper_reduced if use_reduced else self.damper_full
        cross = self.cross_reduced if use_reduced else self.cross_full
        Q = sum((q * P for q, P in zip(op.cross_coupling_N_per_m, cross)), np.zeros_like(base.stiffness))
        return replace(base, damping=base.damping + op.sfd_damping_N_s_per_m * damper, cross_coupling=Q)

    def basis(self, reduced: bool = True) -> StateBasis:
        """The state-matrix basis of the reduced model (``reduced``) or the full one; a system
        prepared with ``reduced=True`` builds the full-order basis afresh on request."""
        if reduced and self.basis_reduced is not None:
            return self.basis_reduced
        if self.basis_full is not None:
            return self.basis_full
        return StateBasis.from_matrices(self.full, self.damper_full, self.cross_full)


def prepare(model: RigModel, rigid: tuple[bool, ...] | None = None, reduced: bool = True,
            n_modes: int | None = None, assembled: dict | None = None) -> PreparedSystem:
    """Assemble the rotor for one coupling state and build its reduced-order model (``n_modes``
    modes in the Ritz basis, default the rig's ``reduced_modes``), in real coordinates when the
    rig's supports need them (``model.real_coordinates``). ``assembled`` (a dict the caller
    holds) keeps the assembled matrices and their undamped modes per coupling state for bases of
    other sizes."""
    rigid = tuple(rigid) if rigid is not None else (False,) * len(model.couplings)
    rotor_with_sfd = model.rotor
    if model.sfd is not None:
        from uqspline.physics.rotor import Damper

        rotor_with_sfd = replace(model.rotor, dampers=(Damper(model.sfd.node, 1.0, "sfd"),))
    if assembled is not None and rigid in assembled:
        full0 = assembled[rigid]
    else:
        full0 = assemble(model.rotor, rigid)
        if assembled is not None:
            assembled[rigid] = full0
    T = full0.transform
    n_full = T.shape[0]

    def unit_lateral(node: int) -> np.ndarray:
        e = np.zeros(n_full)
        e[lateral_dof(node)] = 1.0
        v = T.T @ e
        return np.outer(v, v)

    damper_full = unit_lateral(model.sfd.node) if model.sfd is not None else np.zeros_like(full0.mass)
    cross_full = tuple(unit_lateral(q.node) for q in model.rotor.cross_couplings)
    full = replace(full0, cross_coupling=np.zeros_like(full0.mass))
    red = damper_red = None
    cross_red: tuple[np.ndarray, ...] = ()
    B = None
    if reduced:
        modes = assembled.get((rigid, "modes")) if assembled is not None else None
        if modes is None:
            modes = scipy.linalg.eigh(full.stiffness, full.mass)
            if assembled is not None:
                assembled[(rigid, "modes")] = modes
        B = ritz_basis(full, rotor_with_sfd, model.reduced_modes if n_modes is None else n_modes, modes)
    if model.real_coordinates:
        full = realify(full, model.rotor)
        damper_full = realified(damper_full)
        cross_full = tuple(realified(P) for P in cross_full)
        B = None if B is None else plane_basis(B)
    if reduced:
        red = full.project(B)
        damper_red = B.T @ damper_full @ B
        cross_red = tuple(B.T @ P @ B for P in cross_full)
    wn = first_critical_speed(red if red is not None else full, upper_rad_s=max(model.speed_range_rad_s[1] * 3, 1.0))
    return PreparedSystem(
        rigid, full, red, damper_full, damper_red, cross_full, cross_red, wn,
        # Only the model that will be evaluated gets its (costly for the full model) basis.
        basis_full=StateBasis.from_matrices(full, damper_full, cross_full) if red is None else None,
        basis_reduced=StateBasis.from_matrices(red, damper_red, cross_red) if red is not None else None,
    )


# --- batched evaluation ------------------------------------------------------------------------

@dataclass(frozen=True)
class StabilityEvaluator:
    """Eigenvalues of a batch of samples (operating points) of one rig, at any speeds.

    Holds the prepared systems it needs (one per coupling state that occurs: with
    ``locked_coupling = "rigid"`` a locked coupling changes the structure). Speeds are passed
    as arrays of shape (S, G) — or (G,), the same speeds for every sample — and results come
    back with shape (S, G, ...). ``structure``: the per-sample structures of a batch on one
    shared basis (:mod:`uqspline.physics.structures`; their stiffness changes are terms of the
    elastic system's state basis), each with its own first critical speed, coupling parameters
    and scan grid.
    """

    model: RigModel
    ops: OperatingPoints
    systems: Mapping[tuple[bool, ...], PreparedSystem]
    reduced: bool = True
    whirl_iterations: int = 30
    structure: StructureBatch | None = None  # per-sample structures on one shared basis

    @property
    def op(self) -> OperatingPoint:
        """The first operating point (the only one of a single-sample evaluator)."""
        o = self.ops
        return OperatingPoint(float(o.mu[0]), float(o.torque_Nm[0]), tuple(o.clearances_m[0]),
                              float(o.sfd_damping_N_s_per_m[0]), tuple(o.cross_coupling_N_per_m[0]))

    @property
    def elastic(self) -> PreparedSystem:
        return self.systems[(False,) * len(self.model.couplings)]

    @property
    def first_critical_speed_rad_s(self) -> float:
        return self.elastic.first_critical_speed_rad_s

    def critical_speeds_rad_s(self, rows=None) -> np.ndarray:
        """The first critical speed of each sample (R,): the structure's own in a shared-basis batch."""
        if self.structure is not None:
            return self.structure.rows(rows)[1]
        return np.full(len(self.ops) if rows is None else len(rows), self.first_critical_speed_rad_s)

    def _reference(self, rows):
        """wn in ω = |Ω − wn|: a scalar, or (R, 1) per structure."""
        return self.first_critical_speed_rad_s if self.structure is None else self.critical_speeds_rad_s(rows)[:, None]

    def coupling(self, k: int, rows=None):
        """Coupling ``k``, with per-sample parameters in a shared-basis batch."""
        c = self.model.couplings[k]
        return c if self.structure is None else self.structure.coupling(c, k, rows)

    def _system_for(self, locked_row: tuple[bool, ...]) -> PreparedSystem:
        if self.model.form.locked_coupling != "rigid":
            return self.elastic
        key = tuple(bool(x) for x in locked_row)
        if key not in self.systems:
            raise KeyError(f"no prepared system for coupling state {key}")
        return self.systems[key]

    def _speeds(self, speeds, rows):
        speeds = np.asarray(speeds, dtype=float)
        n = len(self.ops) if rows is None else len(rows)
        return np.broadcast_to(speeds if speeds.ndim == 2 else speeds[None, :], (n, np.shape(speeds)[-1]))

    def coefficients(self, speeds, reference, rows=None):
        """CL, CA, γ and locked of every coupling: arrays (S, G, nc)."""
        speeds = self._speeds(speeds, rows)
        ops = self.ops if rows is None else self.ops.take(rows)
        ref = np.broadcast_to(np.asarray(reference, dtype=float), speeds.shape) if np.ndim(reference) else reference
        mu, torque = ops.mu[:, None], ops.torque_Nm[:, None]
        out = [[], [], [], []]
        for k in range(len(self.model.couplings)):
            t = friction_coefficients(self.coupling(k, rows), self.model.form, mu, torque, speeds, ref, clearance_m=ops.clearances_m[:, k, None])
            for lst, arr in zip(out, (t.lateral_damping_N_s_per_m, t.angular_damping_N_m_s_per_rad,
                                      t.friction_torque_ratio, t.locked)):
                lst.append(np.broadcast_to(arr, speeds.shape))
        nc = len(self.model.couplings)
        if nc == 0:
            z = np.zeros(speeds.shape + (0,))
            return z, z, z, z.astype(bool)
        return tuple(np.stack(lst, axis=-1) for lst in out)

    def eigenvalues(self, speeds, rows=None, signed: bool = True) -> np.ndarray:
        """Eigenvalues (S, G, 2n), sorted by imaginary part; the ω reference is wn or the whirl
        frequency of the least stable forward mode (``model.form.omega_reference``). With
        ``signed`` False the real formulation skips the whirl direction (no eigenvectors): one
        member of each conjugate pair, Im λ ≥ 0 — enough for growth rates."""
        speeds = self._speeds(speeds, rows)
        wn = self._reference(rows)
        if self.model.form.omega_reference == "whirl":
            return self._eigenvalues_whirl(speeds, wn, rows)
        cl, ca, _, locked = self.coefficients(speeds, wn, rows)
        return self._eigs(speeds, cl, ca, locked, rows, signed)

    def _eigs(self, speeds, cl, ca, locked, rows, signed=True):
        ops = self.ops if rows is None else self.ops.take(rows)
        S, G = speeds.shape
        rep = lambda a: np.repeat(a, G, axis=0)  # noqa: E731  per-sample values on every speed row
        flat_speed = speeds.reshape(-1)
        flat_cl, flat_ca = cl.reshape(S * G, -1), ca.reshape(S * G, -1)
        c_sfd, q = rep(ops.sfd_damping_N_s_per_m), rep(ops.cross_coupling_N_per_m)
        dk = None if self.structure is None else rep(self.structure.rows(rows)[0])
        if self.model.form.locked_coupling != "rigid" or not locked.any():
            lam = self.elastic.basis(self.reduced).eigenvalues(flat_speed, flat_cl, flat_ca, c_sfd, q, signed, dk)
        else:
            flat_locked = locked.reshape(S * G, -1)
            width = self.elastic.basis(self.reduced).constant.shape[0] * (1 + self.elastic.full.has_hysteretic)
            lam = np.full((S * G, width), np.nan + 0j)
            for pat in {tuple(r) for r in flat_locked}:
                idx = np.flatnonzero((flat_locked == np.array(pat)).all(axis=1))
                basis = self._system_for(pat).basis(self.reduced)
                part = basis.eigenvalues(flat_speed[idx], flat_cl[idx], flat_ca[idx], c_sfd[idx], q[idx], signed)
                lam[idx, : part.shape[1]] = part
        lam = np.take_along_axis(lam, np.argsort(np.where(np.isfinite(lam), lam.imag, np.inf), axis=-1), axis=-1)
        return lam.reshape(S, G, -1)

    def _eigenvalues_whirl(self, speeds, wn, rows):
        """ω = |Ω − ωr| with ωr the whirl frequency of the least stable forward mode: fixed-point
        iteration per (sample, speed), from ωr = wn, stopped at 1e-6 relative change."""
        ref = np.array(np.broadcast_to(wn, speeds.shape), dtype=float)
        lam = None
        for _ in range(self.whirl_iterations):
            cl, ca, _, locked = self.coefficients(speeds, ref, rows)
            lam = self._eigs(speeds, cl, ca, locked, rows)
            fwd = np.where(np.isfinite(lam) & (lam.imag > 0), lam.real, -np.inf)
            k = np.argmax(fwd, axis=-1)
            new = np.take_along_axis(lam, k[..., None], axis=-1)[..., 0].imag
            if np.all(np.abs(new - ref) <= 1e-6 * np.maximum(np.abs(ref), 1.0)):
                break
            ref = new
        return lam

    def growth(self, speeds, rows=None) -> np.ndarray:
        """Largest real part (1/s) at each (sample, speed), less ``NEUTRAL_TOLERANCE``·|λ|.

        The offset keeps a neutrally stable mode (an undamped rotor without friction has
        Re λ = 0 exactly, ±1e-12 after rounding) from counting as unstable.
        """
        return self.critical(speeds, rows)[0]

    def critical(self, speeds, rows=None):
        """(:meth:`growth`, the eigenvalue that has it, the largest growth among the other
        eigenvalues, the distance from it to the nearest other eigenvalue), each (S, G); in real
        coordinates the eigenvalues are unsigned (Im λ ≥ 0)."""
        lam = self.eigenvalues(speeds, rows, signed=False)
        g = np.where(np.isfinite(lam), lam.real - NEUTRAL_TOLERANCE * np.abs(lam), -np.inf)
        k = np.argmax(g, axis=-1)[..., None]
        top, crit = np.take_along_axis(g, k, axis=-1)[..., 0], np.take_along_axis(lam, k, axis=-1)[..., 0]
        np.put_along_axis(g, k, -np.inf, axis=-1)
        dist = np.where(np.isfinite(lam), np.abs(lam - crit[..., None]), np.inf)
        np.put_along_axis(dist, k, np.inf, axis=-1)
        return top, crit, g.max(axis=-1, initial=-np.inf), dist.min(axis=-1, initial=np.inf)

    @property
    def trackable(self) -> bool:
        """One complex state matrix per (sample, speed), with friction coefficients referred to
        the first critical speed: the tracked refinement applies
        (:mod:`uqspline.physics.threshold_search`)."""
        form = self.model.form
        return (not self.model.real_coordinates and not self.elastic.full.has_hysteretic
                and form.omega_reference != "whirl" and form.locked_coupling != "rigid")

    def tracking_matrices(self, speeds, rows) -> np.ndarray:
        """State matrices (R, 2n, 2n) of the samples ``rows`` at one speed (R,) each (when
        :attr:`trackable`)."""
        speeds = np.asarray(speeds, dtype=float)
        cl, ca, _, _ = self.coefficients(speeds[:, None], self._reference(rows), rows)
        ops = self.ops.take(rows)
        dk = None if self.structure is None else self.structure.rows(rows)[0]
        return self.elastic.basis(self.reduced).state_matrices(speeds, cl[:, 0], ca[:, 0], ops.sfd_damping_N_s_per_m,
                                                               ops.cross_coupling_N_per_m, dk=dk)

    def scan_grid(self) -> np.ndarray:
        """Scan grid: uniform at the rig's scan step, plus points close to wn on both sides where
        the Coulomb coefficients are singular and thresholds start (§3.1); (S, G) in a
        shared-basis batch, each structure's own (of equal length: ``forward`` batches them so)."""
        if self.structure is None:
            return scan_grid_rad_s(self.model, self.first_critical_speed_rad_s)
        grids = [scan_grid_rad_s(self.model, w) for w in self.critical_speeds_rad_s()]
        if len({g.size for g in grids}) != 1:
            raise ValueError("the structures of a batch have scan grids of different lengths")
        return np.array(grids)


def scan_grid_rad_s(model: RigModel, wn_rad_s: float) -> np.ndarray:
    """The scan grid (rad/s) of a structure whose first critical speed is ``wn_rad_s``: uniform
    at the rig's scan step over its speed range, plus wn × (1 ± 1e-3) and wn × (1 ± 1e-2) inside
    the range (where the Coulomb coefficients are singular and thresholds start, §3.1)."""
    lo, hi = model.speed_range_rad_s
    n = max(int(np.ceil((hi - lo) / model.scan_step_rad_s)), 2)
    grid = np.linspace(lo, hi, n + 1)
    if np.isfinite(wn_rad_s) and lo < wn_rad_s < hi:
        offs = np.array([1e-3, 1e-2])
        near = np.concatenate([wn_rad_s * (1 - offs), wn_rad_s * (1 + offs)])
        grid = np.concatenate([grid, near[(near > lo) & (near < hi)]])
    grid = np.unique(grid)
    return grid[grid > 0]


def make_evaluator(model: RigModel, op=None, reduced: bool = True,
                   systems: Mapping[tuple[bool, ...], PreparedSystem] | None = None) -> StabilityEvaluator:
    """An evaluator for one operating point (default: the rig's own) or a batch
    (:class:`OperatingPoints` or a list of :class:`OperatingPoint`), with the prepared systems
    its model form needs (built here unless given)."""
    if op is None:
        ops = OperatingPoints.of([model.operating_point()])
    elif isinstance(op, OperatingPoints):
        ops = op
    elif isinstance(op, OperatingPoint):
        ops = OperatingPoints.of([op])
    else:
        ops = OperatingPoints.of(op)
    return StabilityEvaluator(model, ops, systems if systems is not None else prepare_systems(model, reduced), reduced)


def _prepare_all(model: RigModel, reduced: bool, n_modes: int | None,
                 assembled: dict | None = None) -> dict[tuple[bool, ...], PreparedSystem]:
    nc = len(model.couplings)
    systems = {(False,) * nc: prepare(model, reduced=reduced, n_modes=n_modes, assembled=assembled)}
    if model.form.locked_coupling == "rigid":
        import itertools

        for pat in itertools.product((False, True), repeat=nc):
            if any(pat):
                systems[pat] = prepare(model, pat, reduced=reduced, n_modes=n_modes, assembled=assembled)
    return systems


def prepare_systems(model: RigModel, reduced: bool = True,
                    sibling_modes: int | None = None) -> dict[tuple[bool, ...], PreparedSystem]:
    """The prepared systems a model form needs: the elastic one, plus one per combination of
    rigid couplings when ``locked_coupling = "rigid"``.

    With ``reduced``, the Ritz basis holds at least the rig's ``reduced_modes`` (m) and every
    undamped mode up to twice the top of the range, and is the smallest basis of m … 2m modes
    that agrees with a basis of 4m modes to the rig's ``reduction_tolerance``
    (:func:`reduction_error`: every mode an analysis watches has converged); if none does, the
    candidates 2m + 1 … 4m are compared with a basis of 8m modes, and so on. Once the reference
    basis would reach half the full model's size, the comparison is with the full model, and
    the full model is used when even that fails. ``sibling_modes``: the basis size that
    converged for another structure of the same call (``forward``'s first structural group),
    tried first, alone, against a basis of twice its size (the check itself always runs). Every
    system records what was checked (:class:`ReductionCheck`)."""
    n_full = model.rotor.n_dof
    tol = model.reduction_tolerance
    dof = lambda systems: systems[(False,) * len(model.couplings)].basis(reduced).constant.shape[0] // 2  # noqa: E731
    full_dof = n_full * (2 if model.real_coordinates else 1)
    if not reduced:
        systems = _prepare_all(model, False, None)
        check = ReductionCheck(0, dof(systems), full_dof, 0.0, tol)
        return {k: replace(v, check=check) for k, v in systems.items()}
    assembled: dict = {}
    lo = max(model.reduced_modes, sibling_modes or 0)
    probe = _prepare_all(model, True, lo, assembled)
    needed = modes_in_range(model, probe)
    if needed > lo:
        lo, probe = needed, _prepare_all(model, True, needed, assembled)
    # Candidates lo..hi against one reference of 2·hi modes: a sibling's size is tried alone first.
    hi = lo if sibling_modes else 2 * lo
    systems = probe
    while True:
        vs_full = 4 * hi >= n_full
        reference = None if vs_full else _prepare_all(model, True, 2 * hi, assembled)
        ref = reference_eigenvalues(model, systems if reference is None else reference, reference)
        for modes in range(lo, hi + 1):
            systems = probe if modes == lo and probe is not None else _prepare_all(model, True, modes, assembled)
            error = error_against(model, systems, ref)
            if error <= tol:
                check = ReductionCheck(modes, dof(systems), full_dof, error, tol, vs_full)
                return {k: replace(v, check=check) for k, v in systems.items()}
        if vs_full:
            systems = _prepare_all(model, False, None, assembled)
            check = ReductionCheck(0, dof(systems), full_dof, error, tol, True)
            break
        lo, hi, probe = hi + 1, 2 * hi, None
    return {k: replace(v, check=check) for k, v in systems.items()}


@dataclass(frozen=True)
class StabilityResult:
    """Deterministic result of one rig at one operating point (speeds in rad/s, SI).

    status : 'ok' (a threshold in the range), 'stable_in_range', or 'locked' (stable because every
    coupling sticks at every speed of the range).
    whirl_frequency_rad_s : of the unstable mode just above the threshold; when there is none,
    of the first forward mode at the upper end of the range.
    stability_margin_log_dec : :func:`stability_margin` at the operating speed (every mode).
    first_forward_log_dec : log decrement of the first forward mode there.
    x0_implied_eccentricity_m, x0_amplitude_m : per coupling, what the empirical X0 law implies
    (:func:`uqspline.physics.spline.x0_implied_state`) at the threshold speed, or at the
    operating speed when there is no threshold; NaN when the law does not apply.
    """

    first_critical_speed_rad_s: float
    threshold_speed_rad_s: float | None
    whirl_frequency_rad_s: float
    friction_torque_ratio: tuple[float, ...]  # per coupling, at the threshold (or at wn) speed
    locked: tuple[bool, ...]
    stability_margin_log_dec: float
    min_log_decrement: float
    growth_at_operating_1_per_s: float
    status: str
    evaluations: int
    scan_speeds_rad_s: np.ndarray = field(repr=False)
    scan_growth_1_per_s: np.ndarray = field(repr=False)
    first_forward_log_dec: float = float("nan")
    x0_implied_eccentricity_m: tuple[float, ...] = ()
    x0_amplitude_m: tuple[float, ...] = ()

    @property
    def whirl_ratio(self) -> float | None:
        """ωr/Ω of the unstable mode at the threshold (None when stable in range)."""
        if self.threshold_speed_rad_s is None:
            return None
        return self.whirl_frequency_rad_s / self.threshold_speed_rad_s


def _x0_implied(evaluator: StabilityEvaluator, speeds: np.ndarray):
    """Implied relative eccentricity and X0 amplitude (S, nc) at one speed per sample."""
    model, ops = evaluator.model, evaluator.ops
    S = len(ops)
    # Every argument a column (S, 1), as the per-sample fields of a shared-basis batch's couplings.
    col = lambda a: np.asarray(a, dtype=float)[:, None]  # noqa: E731
    ecc, amp = [], []
    for k in range(len(model.couplings)):
        e, x0 = x0_implied_state(evaluator.coupling(k), model.form, col(ops.mu), col(ops.torque_Nm), col(speeds),
                                 col(evaluator.critical_speeds_rad_s()))
        ecc.append(np.broadcast_to(e, (S, 1))[:, 0])
        amp.append(np.broadcast_to(x0, (S, 1))[:, 0])
    return (np.stack(ecc, axis=1) if ecc else np.zeros((S, 0))), (np.stack(amp, axis=1) if amp else np.zeros((S, 0)))


@single_blas_thread
def analyze_batch(evaluator: StabilityEvaluator, grid: np.ndarray | None = None,
                  shortcuts: ThresholdShortcuts | None = None) -> list[StabilityResult]:
    """First critical speed, threshold speed of instability, γ, locked state and stability margin
    of every sample of the evaluator (one batched search,
    :func:`uqspline.physics.threshold_search.search`).

    The stability margin is the smallest log decrement over every mode at the maximum operating
    speed (:func:`stability_margin`, modes whirling up to twice the top of the analysed speed
    range, and every growing mode; negative: unstable there): piecewise smooth in the
    parameters, unlike the threshold speed, which jumps to "none" when the rotor becomes stable
    in the whole range. The first forward mode's log decrement
    (:func:`first_forward_log_decrement`) is kept beside it; ``min_log_decrement`` is the plain
    smallest −2π Re λ/|Im λ| over all modes. ``shortcuts`` (default: all that apply) says
    which parts of the threshold search may be skipped; their results agree with the exhaustive
    search to the rig's threshold tolerance (tested), but ``scan_growth_1_per_s`` is NaN where
    the grid was not evaluated.
    """
    model = evaluator.model
    S = len(evaluator.ops)
    wn = evaluator.critical_speeds_rad_s()
    lo, hi = model.speed_range_rad_s
    grid = evaluator.scan_grid() if grid is None else np.asarray(grid, dtype=float)
    grid = np.unique(grid) if grid.ndim == 1 else grid
    search, critical = search_thresholds(evaluator, grid, ThresholdShortcuts() if shortcuts is None else shortcuts)
    th = search.speed_rad_s
    found = np.isfinite(th)
    # The whirl at the threshold: the critical eigenvalue the search solved there (whirl-signed
    # only in complex coordinates); otherwise a probe just above the threshold.
    at_threshold = critical.at(np.arange(S), th)[0].imag if not model.real_coordinates else np.full(S, np.nan)
    known = found & np.isfinite(at_threshold)
    # Eigenvalues at the operating speed, (where not known) just above the threshold, and at the top of the range.
    probe = np.where(found, np.minimum(th + model.threshold_tolerance_rad_s, hi), hi)
    operating = np.full(S, model.max_operating_speed_rad_s)
    lam_op = evaluator.eigenvalues(operating[:, None])[:, 0]
    # A censored sample's probe is the top of the range, usually the operating speed: solved once.
    other = np.flatnonzero(~known & (probe != operating))
    lam_probe = lam_op.copy()
    if other.size:
        lam_probe[other] = evaluator.eigenvalues(probe[other, None], other)[:, 0]
    probes = 1 + (~known & (probe != operating))
    margin = stability_margin(lam_op, 2 * hi)
    first_forward = first_forward_log_decrement(lam_op)
    min_logdec = np.nanmin(np.where(np.isfinite(lam_op), log_decrement(lam_op), np.inf), axis=1)
    growth_op = np.nanmax(np.where(np.isfinite(lam_op), lam_op.real, -np.inf), axis=1)
    k = np.nanargmax(np.where(np.isfinite(lam_probe), lam_probe.real, -np.inf), axis=1)
    whirl = lam_probe[np.arange(S), k].imag
    # No threshold: report the first forward mode at the top of the range instead of whatever
    # (possibly undamped, high-frequency) mode has the largest real part there.
    ok = np.isfinite(lam_probe) & (lam_probe.imag > 0) & (np.abs(lam_probe.real) < lam_probe.imag)
    first_fwd = np.min(np.where(ok, lam_probe.imag, np.inf), axis=1)
    whirl = np.where(known, at_threshold, np.where(found | ~np.isfinite(first_fwd), whirl, first_fwd))
    ref = np.where(found, th, np.where(np.isfinite(wn) & (lo <= wn) & (wn <= hi), wn, hi))
    _, _, gamma, locked = evaluator.coefficients(ref[:, None], evaluator._reference(None))
    _, _, _, locked_grid = evaluator.coefficients(grid, evaluator._reference(None))
    slip_possible = model.form.slip_criterion != "none" and len(model.couplings) > 0
    ecc, amp = _x0_implied(evaluator, np.where(found, th, model.max_operating_speed_rad_s))
    results = []
    for i in range(S):
        if found[i]:
            status = "ok"
        else:
            status = "locked" if slip_possible and locked_grid[i].all() else "stable_in_range"
        results.append(StabilityResult(
            first_critical_speed_rad_s=float(wn[i]),
            threshold_speed_rad_s=float(th[i]) if found[i] else None,
            whirl_frequency_rad_s=float(whirl[i]),
            friction_torque_ratio=tuple(float(g) for g in gamma[i, 0]),
            locked=tuple(bool(x) for x in locked[i, 0]),
            stability_margin_log_dec=float(margin[i]),
            min_log_decrement=float(min_logdec[i]),
            growth_at_operating_1_per_s=float(growth_op[i]),
            status=status,
            evaluations=int(search.evaluations[i] + probes[i]),
            scan_speeds_rad_s=grid if grid.ndim == 1 else grid[i],
            scan_growth_1_per_s=search.growth_1_per_s[i],
            first_forward_log_dec=float(first_forward[i]),
            x0_implied_eccentricity_m=tuple(float(x) for x in ecc[i]),
            x0_amplitude_m=tuple(float(x) for x in amp[i]),
        ))
    return results


def analyze(evaluator: StabilityEvaluator, grid: np.ndarray | None = None) -> StabilityResult:
    """:func:`analyze_batch` for a single-sample evaluator."""
    if len(evaluator.ops) != 1:
        raise ValueError(f"analyze takes a single-sample evaluator; this one has {len(evaluator.ops)} samples: use analyze_batch")
    return analyze_batch(evaluator, grid, ThresholdShortcuts(exhaustive=True))[0]
