"""The threshold search of a batch of samples: the shortcuts it may take, the eigenvalue it
keeps at every solved speed, and the tracked refinement of the crossing.

:func:`search` runs :func:`uqspline.physics.stability.find_thresholds` on a
:class:`uqspline.physics.model.StabilityEvaluator` with the shortcuts of
:class:`ThresholdShortcuts` whose conditions hold (``docs/evaluation.md``, "What the threshold
search skips"). For every (sample, speed) it solves it keeps the critical eigenvalue — the one
with the largest growth — and the largest growth among the others (:class:`CriticalEigenvalues`):
the whirl frequency at the threshold is read there instead of being solved again.

**Tracked refinement.** Once a sample's crossing is bracketed, [a, b] with growth ≤ 0 at a and
> 0 at b, and one eigenvalue alone is positive at b, the safeguarded secant steps of the
refinement follow that eigenvalue (:func:`nearest_eigenvalue`: a few batched linear solves of
the state matrix, about a fifteenth of a full eigenvalue problem each here) instead of solving
the whole spectrum at every step. A tracked step is accepted only while the eigenvalue stays
within half its distance from the nearest other eigenvalue at b; otherwise that step is solved in
full. The final b is solved in full (it gives the whirl frequency as well): the bracket is kept
when the largest growth there is positive, belongs to the tracked eigenvalue, and every other
eigenvalue is stable there — the other eigenvalues are then stable at both ends of the bracket
(at a grid point below, at b), the evidence the grid search has for any interval. Otherwise the
sample's bracket is refined again with full eigenvalue problems. Conditions: the complex
formulation without hysteretic damping, the ω reference the first critical speed, and locked
couplings elastic (one state matrix per speed).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uqspline.physics.stability import NEUTRAL_TOLERANCE, ThresholdSearch, find_thresholds
from uqspline.physics.stability_bounds import first_needed_points

__all__ = ["CriticalEigenvalues", "ThresholdShortcuts", "nearest_eigenvalue", "search"]


@dataclass(frozen=True)
class ThresholdShortcuts:
    """Which shortcuts the threshold search of :func:`uqspline.physics.model.analyze_batch` takes
    (``docs/evaluation.md``, "What the threshold search skips"); each is applied only where its
    conditions hold.

    exhaustive : the plain search (every grid point, every local maximum; the others are then off).
    no_circulation : skip a sample with no circulatory force at any grid point (energy argument).
    supercritical : skip the grid below the first forward critical speed Ω_c when rotating
        damping is the only destabilising force.
    lazy_scan : scan in chunks and stop at a sample's first positive point.
    batched_refinement : refine local maxima by a golden-section search batched over samples.
    tracked_refinement : bracket the crossing by following the critical eigenvalue (module
        docstring) instead of solving every refinement step in full.
    """

    exhaustive: bool = False
    no_circulation: bool = True
    supercritical: bool = True
    lazy_scan: bool = True
    batched_refinement: bool = True
    tracked_refinement: bool = True


class CriticalEigenvalues:
    """Per sample, for every speed solved: the critical eigenvalue, the largest growth among the
    other eigenvalues (NaN for a tracked step, which knows only its own eigenvalue) and the
    distance from the critical eigenvalue to the nearest other one (NaN likewise). Filled by the
    search as it goes; a later full solve at a speed replaces a tracked value."""

    def __init__(self, n_rows: int):
        self._rows: list[dict[float, tuple[complex, float, float]]] = [{} for _ in range(n_rows)]

    def add(self, rows, speeds, lam, second, gap) -> None:
        """Record (R, K) values at the speeds (R, K) of the samples ``rows`` (R,)."""
        for r, sp, lm, se, ga in zip(rows, np.atleast_2d(speeds), np.atleast_2d(lam), np.atleast_2d(second),
                                     np.atleast_2d(gap)):
            entries = self._rows[int(r)]
            for s, lk, sk, gk in zip(sp.tolist(), lm.tolist(), se.tolist(), ga.tolist()):
                entries[s] = (lk, sk, gk)

    def at(self, rows, speeds) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(critical eigenvalue, other growth, gap) at one speed per sample, NaN where not solved."""
        out = [self._rows[int(r)].get(float(s), (complex(np.nan, np.nan), np.nan, np.nan)) for r, s in zip(rows, speeds)]
        if not out:
            return np.zeros(0, complex), np.zeros(0), np.zeros(0)
        lam, second, gap = zip(*out)
        return np.array(lam, dtype=complex), np.array(second, dtype=float), np.array(gap, dtype=float)


def nearest_eigenvalue(D: np.ndarray, shift: np.ndarray, vector: np.ndarray | None = None, max_iter: int = 10,
                       rtol: float = 1e-12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The eigenvalue of each matrix of the stack ``D`` (R, m, m) nearest ``shift`` (R,): one step
    of inverse iteration with the fixed shift from ``vector`` (R, m; default all ones), then
    Rayleigh-quotient iteration (the shift updated to the Rayleigh quotient of the iterate).
    Returns (λ (R,), its unit eigenvector (R, m), converged (R,)): converged where λ changed by
    at most ``rtol``·|λ| in the last step."""
    D = np.asarray(D, dtype=complex)
    R, m, _ = D.shape
    sigma = np.array(shift, dtype=complex)
    x = np.full((R, m), 1.0 / np.sqrt(m), dtype=complex) if vector is None else np.array(vector, dtype=complex)
    lam = sigma.copy()
    done = np.zeros(R, dtype=bool)
    for k in range(max_iter):
        idx = np.flatnonzero(~done)
        if not idx.size:
            break
        Di = D[idx]
        y = _shifted_solve(Di, sigma[idx], x[idx])
        norm = np.linalg.norm(y, axis=1)
        good = np.isfinite(norm) & (norm > 0)
        xi = np.where(good[:, None], y / np.where(good, norm, 1.0)[:, None], x[idx])
        new = np.einsum("ri,rij,rj->r", xi.conj(), Di, xi)  # row by row: the same bits in any batch
        if k >= 1:
            done[idx] = np.abs(new - lam[idx]) <= rtol * np.abs(new)
        x[idx], lam[idx] = xi, new
        sigma[idx] = np.where(done[idx], sigma[idx], new)
    return lam, x, done & np.isfinite(lam)


def _shifted_solve(D: np.ndarray, sigma: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(D − σI)⁻¹x row by row; a row whose σ is an eigenvalue to the last bit has σ moved off it
    by 1e-12·|σ| (only that row: a result never depends on the other rows of the batch)."""
    eye = np.eye(D.shape[-1])
    try:
        return np.linalg.solve(D - sigma[:, None, None] * eye, x[:, :, None])[..., 0]
    except np.linalg.LinAlgError:
        out = np.empty_like(x)
        for i in range(D.shape[0]):
            try:
                out[i] = np.linalg.solve(D[i] - sigma[i] * eye, x[i])
            except np.linalg.LinAlgError:
                out[i] = np.linalg.solve(D[i] - sigma[i] * (1 + 1e-12) * eye - 1e-12 * eye, x[i])
        return out


class _Tracker:
    """The tracked refinement's state for one search: each sample's eigenvalue at the start of
    its bracket (b), its distance from the others there and the current shift."""

    def __init__(self, evaluator, record: CriticalEigenvalues, n_rows: int):
        self.evaluator, self.record = evaluator, record
        self.start_lam = np.full(n_rows, np.nan + 0j)
        self.reach = np.full(n_rows, np.nan)
        self.shift = np.full(n_rows, np.nan + 0j)
        self.vector: dict[int, np.ndarray] = {}  # the last eigenvector of each tracked row

    def start(self, rows, b) -> np.ndarray:
        """Begin at the fully solved upper ends ``b``; returns which rows can be tracked (one
        eigenvalue positive there, the others stable)."""
        lam, second, gap = self.record.at(rows, b)
        ok = np.isfinite(lam) & (second <= 0) & (gap > 0)
        self.start_lam[rows], self.reach[rows], self.shift[rows] = lam, 0.5 * gap, lam
        return ok

    def growth(self, speeds, rows, evals) -> np.ndarray:
        """Growth of the tracked eigenvalue at ``speeds`` (R, 1); a step that leaves its reach or
        does not converge is solved in full (counted in ``evals``)."""
        sp = np.asarray(speeds, dtype=float)[:, 0]
        D = self.evaluator.tracking_matrices(sp, rows)
        start = np.array([self.vector.get(int(r), np.full(D.shape[-1], D.shape[-1] ** -0.5 + 0j)) for r in rows])
        lam, vec, ok = nearest_eigenvalue(D, self.shift[rows], start)
        self.vector.update(zip(rows.tolist(), vec))
        ok &= np.abs(lam - self.start_lam[rows]) < self.reach[rows]
        g = lam.real - NEUTRAL_TOLERANCE * np.abs(lam)
        nan = np.full(rows.size, np.nan)
        self.record.add(rows[ok], sp[ok, None], lam[ok, None], nan[ok, None], nan[ok, None])
        full = np.flatnonzero(~ok)
        if full.size:
            gf, lf, sf, df = self.evaluator.critical(sp[full, None], rows[full])
            self.record.add(rows[full], sp[full, None], lf, sf, df)
            evals[rows[full]] += 1
            g[full], lam[full] = gf[:, 0], lf[:, 0]
        self.shift[rows] = lam
        return g[:, None]

    def verify(self, rows, b, evals) -> np.ndarray:
        """Solve the final upper ends ``b`` in full where they were tracked; True where the
        bracket stands (module docstring)."""
        tracked_lam, second, _ = self.record.at(rows, b)
        need = np.flatnonzero(np.isnan(second))
        ok = second <= 0
        if need.size:
            g, lam, other, gap = self.evaluator.critical(b[need, None], rows[need])
            self.record.add(rows[need], b[need, None], lam, other, gap)
            evals[rows[need]] += 1
            same = np.abs(lam[:, 0] - tracked_lam[need]) <= 1e-6 * np.abs(lam[:, 0])
            ok[need] = (g[:, 0] > 0) & same & (other[:, 0] <= 0)
        return ok


def search(evaluator, grid: np.ndarray, shortcuts: ThresholdShortcuts) -> tuple[ThresholdSearch, CriticalEigenvalues]:
    """The threshold search of every sample of ``evaluator`` on ``grid`` with ``shortcuts`` (those
    whose conditions hold), and the critical eigenvalues it solved."""
    S = len(evaluator.ops)
    xtol = evaluator.model.threshold_tolerance_rad_s
    record = CriticalEigenvalues(S)

    def growth(speeds, rows):
        g, lam, second, gap = evaluator.critical(speeds, rows)
        record.add(rows, np.broadcast_to(speeds, g.shape), lam, second, gap)
        return g

    if shortcuts.exhaustive:
        return find_thresholds(growth, grid, S, xtol_rad_s=xtol), record
    first = np.zeros(S, dtype=int)
    if shortcuts.supercritical or shortcuts.no_circulation:
        above_critical, no_circulation = first_needed_points(evaluator, grid)
        if shortcuts.supercritical:
            first = above_critical
        if shortcuts.no_circulation:
            first = np.where(no_circulation, grid.size, first)
    tracker = _Tracker(evaluator, record, S) if shortcuts.tracked_refinement and evaluator.trackable else None
    return find_thresholds(growth, grid, S, xtol_rad_s=xtol, exhaustive=False, first_needed=first,
                           lazy_scan=shortcuts.lazy_scan, batched_refinement=shortcuts.batched_refinement,
                           tracker=tracker), record
