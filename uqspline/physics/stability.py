"""Eigenvalue analyses: Campbell diagram, first critical speed, threshold speed (Eqs. 53–60).

The functions take :class:`uqspline.physics.rotor.RotorMatrices` (full or reduced) and arrays of speeds
and friction coefficients; they are pure. Eigenvalues λ of the state matrix D (Eq. 58): the
imaginary part is the whirl frequency (positive = forward whirl in our complex coordinates), a
positive real part is an unstable mode. The paper's text says "turns negative" once (§2.3.4) but
defines the threshold where the real part "firstly becomes positive"; we use Re λ > 0.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from uqspline.physics.rotor import RotorMatrices


def eigenvalues(matrices: RotorMatrices, speed_rad_s, lateral_damping, angular_damping) -> np.ndarray:
    """Eigenvalues of D (Eq. 58) at a batch of speeds, shape (S, 2n), sorted by imaginary part."""
    D = matrices.state_matrices(speed_rad_s, lateral_damping, angular_damping)
    lam = np.linalg.eigvals(D)
    order = np.argsort(lam.imag, axis=-1)
    return np.take_along_axis(lam, order, axis=-1)


def eigen_decomposition(matrices: RotorMatrices, speed_rad_s: float, lateral_damping, angular_damping):
    """Eigenvalues and right eigenvectors (nodal displacement part) at one speed."""
    D = matrices.state_matrices(np.array([speed_rad_s]), np.atleast_2d(lateral_damping), np.atleast_2d(angular_damping))[0]
    lam, vec = np.linalg.eig(D)
    n = matrices.n
    disp = matrices.transform @ vec[n:, :]  # q part of the state [q', q]
    order = np.argsort(lam.imag)
    return lam[order], disp[:, order]


def log_decrement(lam) -> np.ndarray:
    """Logarithmic decrement δ = −2π Re λ / |Im λ| (inf for a non-oscillating mode)."""
    lam = np.asarray(lam)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.abs(lam.imag) > 0, -2 * np.pi * lam.real / np.abs(lam.imag), np.inf)


def damping_ratio(lam) -> np.ndarray:
    """ζ = −Re λ / |λ|."""
    lam = np.asarray(lam)
    return -lam.real / np.abs(lam)


def undamped_gyroscopic_frequencies(matrices: RotorMatrices, speed_rad_s) -> np.ndarray:
    """Whirl frequencies (rad/s, signed: + forward, − backward) of the undamped rotor with its
    gyroscopic moments and no friction terms, shape (S, 2n), ascending."""
    speed = np.atleast_1d(np.asarray(speed_rad_s, dtype=float))
    n = matrices.n
    z = np.zeros((speed.size, len(matrices.coupling_lateral)))
    undamped = RotorMatrices(
        matrices.mass, matrices.stiffness, matrices.gyroscopic, np.zeros((n, n)), np.zeros((n, n)),
        matrices.coupling_lateral, matrices.coupling_angular, matrices.coupling_lateral_stiffness,
        matrices.coupling_angular_stiffness, matrices.transform,
    )
    lam = eigenvalues(undamped, speed, z, z)
    return lam.imag


def forward_frequencies(matrices: RotorMatrices, speed_rad_s) -> np.ndarray:
    """Forward whirl frequencies (rad/s) of the undamped gyroscopic rotor, ascending, (S, n)."""
    w = undamped_gyroscopic_frequencies(matrices, speed_rad_s)
    n = matrices.n
    return w[:, n:]  # the n largest imaginary parts are the forward branches


def first_critical_speed(matrices: RotorMatrices, upper_rad_s: float, xtol_rad_s: float = 1e-4) -> float:
    """First critical speed (rad/s): where the first forward whirl frequency equals Ω (Campbell
    diagram, §2.3.4), from the undamped gyroscopic rotor without friction terms (the paper finds it
    independent of μ and of the external damping). NaN if above ``upper_rad_s``."""
    f = lambda s: forward_frequencies(matrices, s)[0, 0] - s  # noqa: E731
    at_rest = float(forward_frequencies(matrices, 0.0)[0, 0])
    if at_rest <= 0:
        return 0.0
    # The gyroscopic effect is weak: the crossing lies close to the frequency at rest.
    lo, hi = 0.8 * at_rest, 1.25 * at_rest
    if f(lo) <= 0:
        lo = 0.0
    while f(hi) > 0:
        if hi >= upper_rad_s:
            return float("nan")
        lo, hi = hi, min(hi * 1.5, upper_rad_s)
    return float(brentq(f, lo, hi, xtol=xtol_rad_s))


@dataclass(frozen=True)
class ThresholdResult:
    """Outcome of a threshold search for one sample.

    speed_rad_s : lowest speed with a positive real part, or None (stable in range).
    scanned_speeds_rad_s, growth_1_per_s : the scan grid and the largest real part there.
    evaluations : number of speeds at which eigenvalues were computed.
    """

    speed_rad_s: float | None
    scanned_speeds_rad_s: np.ndarray
    growth_1_per_s: np.ndarray
    evaluations: int


@dataclass(frozen=True)
class ThresholdSearch:
    """Outcome of a batched threshold search over S samples: ``speed_rad_s`` (S,) with NaN where
    stable in range, the scan grid (G,), the growth at the grid (S, G), evaluations (S,)."""

    speed_rad_s: np.ndarray
    grid_rad_s: np.ndarray
    growth_1_per_s: np.ndarray
    evaluations: np.ndarray


def _illinois(growth_rows, rows, a, b, ga, gb, xtol, evals, max_iter=60):
    """Vectorised Illinois (modified regula falsi) on brackets [a, b] with ga < 0 < gb, for all
    rows at once (one batched growth call per iteration). A bisection step is taken whenever an
    iteration fails to halve the bracket, so the width always converges."""
    a, b, ga, gb = (np.array(x, dtype=float) for x in (a, b, ga, gb))
    active = np.ones(a.size, dtype=bool)
    side = np.zeros(a.size, dtype=int)
    width = b - a
    for _ in range(max_iter):
        active &= (b - a) > xtol
        if not active.any():
            break
        idx = np.flatnonzero(active)
        den = gb[idx] - ga[idx]
        c = np.where(den != 0, b[idx] - gb[idx] * (b[idx] - a[idx]) / np.where(den != 0, den, 1), 0.5 * (a[idx] + b[idx]))
        slow = (b[idx] - a[idx]) > 0.5 * width[idx]
        c = np.where(slow | (c <= a[idx]) | (c >= b[idx]), 0.5 * (a[idx] + b[idx]), c)
        width[idx] = b[idx] - a[idx]
        gc = growth_rows(c[:, None], rows[idx])[:, 0]
        evals[rows[idx]] += 1
        pos = gc > 0
        # c becomes the new b where positive, the new a otherwise; halve the kept end's value
        # when the same end is kept twice (Illinois).
        ib, ia = idx[pos], idx[~pos]
        ga[ib] = np.where(side[ib] == 1, 0.5 * ga[ib], ga[ib])
        b[ib], gb[ib], side[ib] = c[pos], gc[pos], 1
        gb[ia] = np.where(side[ia] == -1, 0.5 * gb[ia], gb[ia])
        a[ia], ga[ia], side[ia] = c[~pos], gc[~pos], -1
    return b


def find_thresholds(
    growth_rows: Callable[[np.ndarray, np.ndarray], np.ndarray],
    grid_rad_s: np.ndarray,
    n_rows: int,
    xtol_rad_s: float = 0.01,
    refine_local_maxima: int = 4,
) -> ThresholdSearch:
    """Lowest speed in the grid where the largest real part turns positive, for many samples.

    ``growth_rows(speeds, rows)`` returns the largest real part at ``speeds`` (R, K) for the
    samples ``rows`` (R,). A bracketing search:

    1. scan the grid (one batched call for all samples);
    2. at each interior local maximum of a sample's sampled growth below its first positive
       sample (at most ``refine_local_maxima``, lowest first), maximise the growth over the two
       neighbouring intervals: a narrow unstable band between grid points shows up there even
       when no grid point lies inside it;
    3. locate the crossing in the lowest bracket to ``xtol_rad_s`` by the Illinois method,
       vectorised over samples.

    A band narrower than the grid step that leaves no local maximum in the sampled growth can be
    missed: the grid step is the resolution (the caller adds points where bands are expected,
    around the critical speed where the Coulomb terms are singular).
    """
    grid = np.unique(np.asarray(grid_rad_s, dtype=float))
    rows_all = np.arange(n_rows)
    g = np.asarray(growth_rows(np.broadcast_to(grid, (n_rows, grid.size)), rows_all), dtype=float)
    evals = np.full(n_rows, grid.size, dtype=int)
    speed = np.full(n_rows, np.nan)
    lo_b = np.full(n_rows, np.nan)
    hi_b = np.full(n_rows, np.nan)
    g_lo = np.full(n_rows, np.nan)
    g_hi = np.full(n_rows, np.nan)
    for i in range(n_rows):
        gi = g[i]
        if gi[0] > 0:
            speed[i] = grid[0]
            continue
        positive = np.flatnonzero(gi > 0)
        first = positive[0] if positive.size else grid.size
        if positive.size:
            lo_b[i], hi_b[i], g_lo[i], g_hi[i] = grid[first - 1], grid[first], gi[first - 1], gi[first]
        peaks = [j for j in range(1, min(first, grid.size - 1)) if gi[j] >= gi[j - 1] and gi[j] >= gi[j + 1]]
        for j in peaks[:refine_local_maxima]:
            count = [0]

            def neg(s, i=i, count=count):
                count[0] += 1
                return -float(growth_rows(np.array([[s]]), np.array([i]))[0, 0])

            res = minimize_scalar(neg, bounds=(grid[j - 1], grid[j + 1]), method="bounded", options={"xatol": xtol_rad_s})
            evals[i] += count[0]
            if -res.fun > 0:
                lo_b[i], hi_b[i], g_lo[i], g_hi[i] = grid[j - 1], float(res.x), gi[j - 1], -res.fun
                break
    todo = np.flatnonzero(np.isnan(speed) & np.isfinite(lo_b))
    if todo.size:
        speed[todo] = _illinois(growth_rows, todo, lo_b[todo], hi_b[todo], g_lo[todo], g_hi[todo], xtol_rad_s, evals)
    return ThresholdSearch(speed, grid, g, evals)


def find_threshold(
    growth: Callable[[np.ndarray], np.ndarray],
    grid_rad_s: np.ndarray,
    xtol_rad_s: float = 0.01,
    refine_local_maxima: int = 4,
) -> ThresholdResult:
    """:func:`find_thresholds` for one sample whose ``growth(speeds)`` is vectorised over speeds."""
    res = find_thresholds(lambda sp, rows: np.asarray(growth(np.asarray(sp).reshape(-1))).reshape(np.shape(sp)),
                          grid_rad_s, 1, xtol_rad_s, refine_local_maxima)
    s = res.speed_rad_s[0]
    return ThresholdResult(None if np.isnan(s) else float(s), res.grid_rad_s, res.growth_1_per_s[0], int(res.evaluations[0]))


def strain_energy_shares(matrices: RotorMatrices, mode_shapes_nodal: np.ndarray, full: RotorMatrices) -> np.ndarray:
    """Share of each mode's strain energy stored in each coupling spring.

    Returns an array (n_couplings, 2, n_modes): [k, 0] lateral spring KL, [k, 1] angular spring
    KA of coupling k, each as a fraction of qᴴ K q of the full nodal model (``full``).
    """
    q = mode_shapes_nodal
    total = np.real(np.einsum("im,ij,jm->m", q.conj(), full.stiffness, q))
    out = np.zeros((len(full.coupling_lateral), 2, q.shape[1]))
    for k, (kl, ka) in enumerate(zip(full.coupling_lateral_stiffness, full.coupling_angular_stiffness)):
        out[k, 0] = np.real(np.einsum("im,ij,jm->m", q.conj(), kl, q)) / total
        out[k, 1] = np.real(np.einsum("im,ij,jm->m", q.conj(), ka, q)) / total
    return out


def unbalance_response(matrices: RotorMatrices, speed_rad_s, force_per_speed2: np.ndarray,
                       lateral_damping=None, angular_damping=None) -> np.ndarray:
    """Synchronous forward response to unbalance F = u Ω² e^{iΩt} (u in kg·m per DOF).

    Solves (−Ω²M + iΩC(Ω) + K(Ω)) Q = u Ω² at each speed, C(Ω) including −iΩG (which gives
    +Ω²G for q = Q e^{iΩt}). Rotating damping does not act on synchronous whirl (the relative
    velocity in the rotating frame is zero), which the assembled terms reproduce exactly.
    Returns complex nodal amplitudes (S, n_dof_full).
    """
    speed = np.atleast_1d(np.asarray(speed_rad_s, dtype=float))
    nc = len(matrices.coupling_lateral)
    cl = np.zeros((speed.size, nc)) if lateral_damping is None else np.asarray(lateral_damping).reshape(speed.size, nc)
    ca = np.zeros((speed.size, nc)) if angular_damping is None else np.asarray(angular_damping).reshape(speed.size, nc)
    C, K = matrices.system(speed, cl, ca)
    w = speed[:, None, None]
    A = -(w**2) * matrices.mass + 1j * w * C + K
    f = (speed[:, None] ** 2) * (matrices.transform.T @ force_per_speed2)[None, :]
    Q = np.linalg.solve(A, f[..., None])[..., 0]
    return Q @ matrices.transform.T
