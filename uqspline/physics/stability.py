"""Eigenvalue analyses: Campbell diagram, first critical speed, threshold speed (Eqs. 53–60).

The functions take :class:`uqspline.physics.rotor.RotorMatrices` (full or reduced) and arrays of speeds
and friction coefficients; they are pure. Eigenvalues λ of the state matrix D (Eq. 58): the
imaginary part is the whirl frequency (positive = forward whirl in our complex coordinates), a
positive real part is an unstable mode. The paper's text says "turns negative" once (§2.3.4) but
defines the threshold where the real part "firstly becomes positive"; we use Re λ > 0.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
import scipy.linalg
from scipy.optimize import brentq, minimize_scalar

from uqspline.physics.rotor import RotorMatrices
from uqspline.physics.state_space import StateBasis, checked_eig, forward_share, real_hysteretic


def eigenvalues(matrices: RotorMatrices, speed_rad_s, lateral_damping, angular_damping) -> np.ndarray:
    """Eigenvalues of D (Eq. 58) at a batch of speeds, shape (S, 2n), sorted by imaginary part."""
    speed = np.atleast_1d(np.asarray(speed_rad_s, dtype=float))
    cl = np.asarray(lateral_damping, dtype=float).reshape(speed.size, -1)
    ca = np.asarray(angular_damping, dtype=float).reshape(speed.size, -1)
    lam = StateBasis.from_matrices(matrices).eigenvalues(speed, cl, ca, np.zeros(speed.size), np.ones((speed.size, 1)))
    order = np.argsort(np.where(np.isfinite(lam), lam.imag, np.inf), axis=-1)
    return np.take_along_axis(lam, order, axis=-1)


def eigen_decomposition(matrices: RotorMatrices, speed_rad_s: float, lateral_damping, angular_damping):
    """Eigenvalues and right eigenvectors (nodal displacement part) at one speed, sorted by
    imaginary part: the eigenvalues of :meth:`StateBasis.eigenvalues` (whirl-signed in real
    coordinates, a backward mode's eigenvector conjugated with its eigenvalue; with hysteretic
    damping, those of each side of ω = Ω), each with its eigenvector."""
    basis = StateBasis.from_matrices(matrices)
    speed = np.array([float(speed_rad_s)])
    args = (speed, np.atleast_2d(lateral_damping), np.atleast_2d(angular_damping), np.zeros(1), np.ones((1, 1)))
    lams, vecs = [], []
    for sign in ((+1.0, -1.0) if matrices.has_hysteretic else (0.0,)):
        lam, vec = checked_eig(basis.state_matrices(*args, hysteretic_sign=sign), speed)
        lam, vec = lam[0], vec[0]
        low = lam.imag >= 0 if matrices.real else np.ones(lam.shape, dtype=bool)
        keep = {1.0: lam.imag > speed[0], -1.0: low & (lam.imag <= speed[0]), 0.0: low}[sign]
        if matrices.real:
            backward = forward_share(vec, basis.plane_mass) < 0.5
            lam, vec = np.where(backward, lam.conj(), lam), np.where(backward[None, :], vec.conj(), vec)
        lams.append(lam[keep])
        vecs.append(vec[:, keep])
    lam, vec = np.concatenate(lams), np.concatenate(vecs, axis=1)
    n = matrices.n
    disp = matrices.transform @ vec[n:, :]  # q part of the state [q', q]
    order = np.argsort(lam.imag)
    return lam[order], disp[:, order]


def log_decrement(lam) -> np.ndarray:
    """Logarithmic decrement δ = −2π Re λ / |Im λ| (inf for a non-oscillating mode)."""
    lam = np.asarray(lam)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.abs(lam.imag) > 0, -2 * np.pi * lam.real / np.abs(lam.imag), np.inf)


def bounded_log_decrement(lam) -> np.ndarray:
    """δ̃ = −2π Re λ / max(|Im λ|, |Re λ|): the log decrement of an underdamped mode
    (|Re λ| < |Im λ|), ±2π for an overdamped one, with the sign of −Re λ always — so a
    non-oscillating unstable mode (a divergence) still counts as negative, and the smallest δ̃
    over all modes is negative exactly when some mode grows. NaN where λ is NaN."""
    lam = np.asarray(lam)
    scale = np.maximum(np.abs(lam.imag), np.abs(lam.real))
    with np.errstate(divide="ignore", invalid="ignore"):
        value = np.where(scale > 0, -2 * np.pi * lam.real / np.where(scale > 0, scale, 1.0), 0.0)
    return np.where(np.isfinite(lam), value, np.nan)


def damping_ratio(lam) -> np.ndarray:
    """ζ = −Re λ / |λ|."""
    lam = np.asarray(lam)
    return -lam.real / np.abs(lam)


def undamped_gyroscopic_frequencies(matrices: RotorMatrices, speed_rad_s) -> np.ndarray:
    """Whirl frequencies (rad/s, signed: + forward, − backward) of the undamped rotor with its
    gyroscopic moments and no friction terms, shape (S, 2n), ascending."""
    speed = np.atleast_1d(np.asarray(speed_rad_s, dtype=float))
    z = np.zeros((speed.size, len(matrices.coupling_lateral)))
    lam = eigenvalues(undamped_matrices(matrices), speed, z, z)
    return lam.imag


def undamped_matrices(matrices: RotorMatrices) -> RotorMatrices:
    """The gyroscopic rotor without damping of any kind and without the ``[cross_couplings]`` Q
    (a destabilising excitation, not part of the rotor): the supports keep their whole stiffness
    matrix, cross terms included, and lose their damping."""
    zero = np.zeros_like(matrices.mass)
    return replace(matrices, damping=zero, cross_coupling=zero, rotating_damping=None, hysteretic_stiffness=None,
                   support_terms=tuple(t.with_matrices(np.zeros_like(t.damping), t.stiffness)
                                       for t in matrices.support_terms if np.any(t.stiffness)))


#: Smallest share of a mode's kinetic energy in its forward circular part for a forward rotating
#: force (unbalance) to count as exciting it (real coordinates; ``state_space.forward_share``).
UNBALANCE_SHARE = 1e-3


def forward_frequencies(matrices: RotorMatrices, speed_rad_s) -> np.ndarray:
    """Whirl frequencies (rad/s) of the undamped gyroscopic rotor's modes that unbalance — a
    forward rotating force — excites, ascending, (S, 2n) padded with inf: the forward modes in
    complex coordinates; in real coordinates every mode whose orbit has a forward circular part
    (forward share > :data:`UNBALANCE_SHARE`), since on anisotropic supports the nearly straight
    orbit of the lower mode of each pair, and an elliptical backward mode, resonate with
    unbalance too."""
    if not matrices.real:
        w = undamped_gyroscopic_frequencies(matrices, speed_rad_s)
        return np.sort(np.where(np.isfinite(w) & (w > 0), w, np.inf), axis=1)
    speed = np.atleast_1d(np.asarray(speed_rad_s, dtype=float))
    basis = StateBasis.from_matrices(undamped_matrices(matrices))
    z = np.zeros((speed.size, len(matrices.coupling_lateral)))
    lam, vec = checked_eig(basis.state_matrices(speed, z, z, np.zeros(speed.size), np.ones((speed.size, 1))), speed)
    ok = (lam.imag > 0) & (forward_share(vec, basis.plane_mass) > UNBALANCE_SHARE)
    return np.sort(np.where(ok, lam.imag, np.inf), axis=1)


def _synchronous_critical_speed(matrices: RotorMatrices) -> float | None:
    """The first Ω at which the undamped gyroscopic rotor has a forward mode whirling at Ω: the
    smallest Ω where K − Ω²(M − G) is singular, 1/√ν_max of the pencil (M − G) v = ν K v (inf when
    ν_max ≤ 0). Below it every forward whirl frequency exceeds Ω (``docs/evaluation.md``, Theorem
    2), so it is the first root of ω₁(Ω) = Ω. None when K is not positive definite or a matrix
    not real symmetric (the root search of :func:`first_critical_speed` then decides)."""
    if matrices.real or matrices.support_terms:  # K and G are not all in the three matrices
        return None
    M, K, G = (np.asarray(a) for a in (matrices.mass, matrices.stiffness, matrices.gyroscopic))
    if any(np.iscomplexobj(a) or not np.allclose(a, a.T, rtol=0, atol=1e-12 * np.abs(a).max(initial=1e-300))
           for a in (M, K, G)):
        return None
    try:
        nu = scipy.linalg.eigh(M - G, K, eigvals_only=True)
    except np.linalg.LinAlgError:  # K not positive definite
        return None
    nu_max = float(nu.max())
    return float("inf") if nu_max <= 0 else float(1.0 / np.sqrt(nu_max))


def first_critical_speed(matrices: RotorMatrices, upper_rad_s: float, xtol_rad_s: float = 1e-4) -> float:
    """First critical speed (rad/s): where the first whirl frequency unbalance excites
    (:func:`forward_frequencies`) equals Ω (Campbell diagram, §2.3.4), from the undamped
    gyroscopic rotor without friction terms (the paper finds it independent of μ and of the
    external damping). NaN if above ``upper_rad_s``, or outside the speeds every support table
    covers (coefficients are not extrapolated)."""
    exact = _synchronous_critical_speed(matrices)
    if exact is not None:
        return exact if exact <= upper_rad_s else float("nan")
    f = lambda s: forward_frequencies(matrices, s)[0, 0] - s  # noqa: E731
    low, upper_rad_s = tabulated_range(matrices, upper_rad_s)
    at_rest = float(forward_frequencies(matrices, low)[0, 0])
    if not np.isfinite(at_rest) or at_rest <= low:
        return 0.0 if low == 0 and at_rest <= 0 else float("nan")
    # The gyroscopic effect is weak: the crossing lies close to the frequency at rest.
    lo, hi = max(0.8 * at_rest, low), min(1.25 * at_rest, upper_rad_s)
    if f(lo) <= 0:
        lo = low
    while f(hi) > 0:
        if hi >= upper_rad_s:
            return float("nan")
        lo, hi = hi, min(hi * 1.5, upper_rad_s)
    return float(brentq(f, lo, hi, xtol=xtol_rad_s))


def tabulated_range(matrices: RotorMatrices, upper_rad_s: float) -> tuple[float, float]:
    """The speeds (rad/s) every speed table of the supports covers, within [0, ``upper_rad_s``]."""
    low, high = 0.0, upper_rad_s
    for t in matrices.support_terms:
        if t.support.tabulated:
            low, high = max(low, float(t.support.speeds_rad_s[0])), min(high, float(t.support.speeds_rad_s[-1]))
    return low, high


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
    stable in range, the scan grid (G,) — or (S, G), each sample's own —, the growth at the grid
    (S, G), evaluations (S,)."""

    speed_rad_s: np.ndarray
    grid_rad_s: np.ndarray
    growth_1_per_s: np.ndarray
    evaluations: np.ndarray


def _illinois_step(growth_rows, rows, idx, c, a, b, ga, gb, side, evals):
    """Evaluate the rows ``idx`` at ``c`` and update their brackets in place: c becomes the new b
    where positive, the new a otherwise; the kept end's value is halved when the same end is kept
    twice (Illinois)."""
    gc = growth_rows(c[:, None], rows[idx])[:, 0]
    evals[rows[idx]] += 1
    pos = gc > 0
    ib, ia = idx[pos], idx[~pos]
    ga[ib] = np.where(side[ib] == 1, 0.5 * ga[ib], ga[ib])
    b[ib], gb[ib], side[ib] = c[pos], gc[pos], 1
    gb[ia] = np.where(side[ia] == -1, 0.5 * gb[ia], gb[ia])
    a[ia], ga[ia], side[ia] = c[~pos], gc[~pos], -1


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
        _illinois_step(growth_rows, rows, idx, c, a, b, ga, gb, side, evals)
    return b


def _brent_peak(growth_rows, i, a, b, xtol, evals):
    """Maximise the growth of sample ``i`` on [a, b] (bounded Brent): (speed, growth)."""
    count = [0]

    def neg(s):
        count[0] += 1
        return -float(growth_rows(np.array([[s]]), np.array([i]))[0, 0])

    res = minimize_scalar(neg, bounds=(a, b), method="bounded", options={"xatol": xtol})
    evals[i] += count[0]
    return float(res.x), -float(res.fun)


def find_thresholds(
    growth_rows: Callable[[np.ndarray, np.ndarray], np.ndarray],
    grid_rad_s: np.ndarray,
    n_rows: int,
    xtol_rad_s: float = 0.01,
    refine_local_maxima: int = 4,
    exhaustive: bool = True,
    first_needed: np.ndarray | None = None,
    lazy_scan: bool = True,
    batched_refinement: bool = True,
    tracker=None,
) -> ThresholdSearch:
    """Lowest speed in the grid where the largest real part turns positive, for many samples.

    ``growth_rows(speeds, rows)`` returns the largest real part at ``speeds`` (R, K) for the
    samples ``rows`` (R,). ``grid_rad_s`` is one grid (G,) for every sample or each sample's own
    (n_rows, G), ascending. A bracketing search:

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

    ``exhaustive`` False solves only what the answer needs (:func:`_lazy_thresholds`): the grid
    in chunks, stopping at each sample's first positive point; no grid point below
    ``first_needed[i]`` − 2 (points the caller proved stable, :mod:`.stability_bounds`) and no
    local maximum whose two intervals lie below ``first_needed[i]``; the local maxima refined by
    a golden-section search batched over samples that stops at the first positive growth.
    Unevaluated entries of ``growth_1_per_s`` are NaN. ``lazy_scan`` False scans the whole rest
    of the grid in one call; ``batched_refinement`` False refines each local maximum by bounded
    Brent, one sample at a time (both for measuring what each shortcut gains). ``tracker``
    (:mod:`uqspline.physics.threshold_search`): the crossing is bracketed by following the
    critical eigenvalue (:func:`_tracked_bracket`) where it can be.
    """
    grid_in = np.asarray(grid_rad_s, dtype=float)
    if grid_in.ndim == 1:
        grid_in = np.unique(grid_in)
    grid = np.broadcast_to(grid_in, (n_rows, grid_in.shape[-1]))  # each sample's own grid (rows ascending)
    if not exhaustive:
        first_needed = np.zeros(n_rows, dtype=int) if first_needed is None else np.asarray(first_needed, dtype=int)
        res = _lazy_thresholds(growth_rows, grid, n_rows, xtol_rad_s, refine_local_maxima, first_needed,
                               lazy_scan, batched_refinement, tracker)
        return replace(res, grid_rad_s=grid_in)
    rows_all = np.arange(n_rows)
    G = grid.shape[1]
    g = np.asarray(growth_rows(grid, rows_all), dtype=float)
    evals = np.full(n_rows, G, dtype=int)
    speed = np.full(n_rows, np.nan)
    lo_b = np.full(n_rows, np.nan)
    hi_b = np.full(n_rows, np.nan)
    g_lo = np.full(n_rows, np.nan)
    g_hi = np.full(n_rows, np.nan)
    for i in range(n_rows):
        gi, xi = g[i], grid[i]
        if gi[0] > 0:
            speed[i] = xi[0]
            continue
        positive = np.flatnonzero(gi > 0)
        first = positive[0] if positive.size else G
        if positive.size:
            lo_b[i], hi_b[i], g_lo[i], g_hi[i] = xi[first - 1], xi[first], gi[first - 1], gi[first]
        peaks = [j for j in range(1, min(first, G - 1)) if gi[j] >= gi[j - 1] and gi[j] >= gi[j + 1]]
        for j in peaks[:refine_local_maxima]:
            x, gx = _brent_peak(growth_rows, i, xi[j - 1], xi[j + 1], xtol_rad_s, evals)
            if gx > 0:
                lo_b[i], hi_b[i], g_lo[i], g_hi[i] = xi[j - 1], x, gi[j - 1], gx
                break
    todo = np.flatnonzero(np.isnan(speed) & np.isfinite(lo_b))
    if todo.size:
        speed[todo] = _illinois(growth_rows, todo, lo_b[todo], hi_b[todo], g_lo[todo], g_hi[todo], xtol_rad_s, evals)
    return ThresholdSearch(speed, grid_in, g, evals)


SCAN_CHUNK = 6  # grid points per sample in the first batched call of the lazy scan
SCAN_NEXT = 2  # and in each later call (the first chunk usually reaches the first positive point)
_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


def _secant_bracket(growth_rows, rows, a, b, ga, gb, xtol, evals, max_iter=60):
    """Shrink brackets [a, b] (ga ≤ 0 < gb) to width ≤ ``xtol``, vectorised over rows: Illinois
    steps kept at least 0.45·xtol inside the bracket (Dekker's minimum step, so that a step
    landing next to the root closes the bracket instead of creeping up to it), and a bisection
    whenever two steps together failed to halve the width (the safeguard). Returns b."""
    a, b, ga, gb = (np.array(x, dtype=float) for x in (a, b, ga, gb))
    side = np.zeros(a.size, dtype=int)
    widths = np.full((2, a.size), np.inf)  # the widths one and two steps ago
    h = 0.45 * xtol
    for _ in range(max_iter):
        idx = np.flatnonzero((b - a) > xtol)
        if not idx.size:
            break
        ai, bi, gai, gbi = a[idx], b[idx], ga[idx], gb[idx]
        den = gbi - gai
        c = np.where(den > 0, bi - gbi * (bi - ai) / np.where(den > 0, den, 1.0), 0.5 * (ai + bi))
        c = np.where((bi - ai) > 0.5 * widths[1, idx], 0.5 * (ai + bi), np.clip(c, ai + h, bi - h))
        widths[1, idx], widths[0, idx] = widths[0, idx], bi - ai
        _illinois_step(growth_rows, rows, idx, c, a, b, ga, gb, side, evals)
    return b


def _lazy_scan(growth_rows, grid, start, chunk=SCAN_CHUNK, later=SCAN_NEXT):
    """Growth at the grid from index ``start[i]`` on, in chunks batched over the samples still
    scanning (``chunk`` points per sample first, ``later`` points afterwards), until each
    sample's first positive point; ``grid`` (S, G): each sample's own. Returns the growth (S, G)
    (NaN where not evaluated), the index of the first positive point (G if none) and evaluations
    (S,)."""
    S, G = grid.shape
    g = np.full((S, G), np.nan)
    first = np.full(S, G)
    evals = np.zeros(S, dtype=int)
    pos = start.copy()
    active = pos < G
    while active.any():
        rows = np.flatnonzero(active)
        k = int(min(chunk, (G - pos[rows]).max()))
        idx = np.minimum(pos[rows, None] + np.arange(k), G - 1)
        vals = np.asarray(growth_rows(grid[rows[:, None], idx], rows), dtype=float)
        g[rows[:, None], idx] = vals
        evals[rows] += np.minimum(k, G - pos[rows])  # a row's repeated last point is not its own work
        hit = vals > 0
        has = hit.any(axis=1)
        first[rows[has]] = idx[has, np.argmax(hit[has], axis=1)]
        pos[rows] += k
        active[rows] = ~has & (pos[rows] < G)
        chunk = later
    return g, first, evals


def _golden_peaks(growth_rows, a, b, rows, xtol, evals):
    """Batched golden-section maximisation of the growth on [a, b] per row, stopped for a row
    as soon as a positive growth is met. Returns (speed, growth) of the first positive point per
    row, NaN where the maximum found is not positive."""
    a, b = np.array(a, dtype=float), np.array(b, dtype=float)
    x1, x2 = b - _GOLDEN * (b - a), a + _GOLDEN * (b - a)
    f = np.asarray(growth_rows(np.stack([x1, x2], axis=1), rows), dtype=float)
    evals[rows] += 2
    f1, f2 = f[:, 0], f[:, 1]
    hit_x = np.where(f1 > 0, x1, np.where(f2 > 0, x2, np.nan))
    hit_g = np.where(f1 > 0, f1, np.where(f2 > 0, f2, np.nan))
    active = np.isnan(hit_x) & ((b - a) > xtol)
    while active.any():
        i = np.flatnonzero(active)
        left = f1[i] >= f2[i]  # the maximum lies in [a, x2]: drop (x2, b]
        b[i] = np.where(left, x2[i], b[i])
        a[i] = np.where(left, a[i], x1[i])
        nx = np.where(left, b[i] - _GOLDEN * (b[i] - a[i]), a[i] + _GOLDEN * (b[i] - a[i]))
        nf = np.asarray(growth_rows(nx[:, None], rows[i]), dtype=float)[:, 0]
        evals[rows[i]] += 1
        ox1, of1, ox2, of2 = x1[i], f1[i], x2[i], f2[i]
        # left: [a, x2] keeps x1 as its upper point; right: [x1, b] keeps x2 as its lower point.
        x1[i], f1[i] = np.where(left, nx, ox2), np.where(left, nf, of2)
        x2[i], f2[i] = np.where(left, ox1, nx), np.where(left, of1, nf)
        pos = nf > 0
        hit_x[i[pos]], hit_g[i[pos]] = nx[pos], nf[pos]
        active[i] = ~pos & ((b[i] - a[i]) > xtol)
    return hit_x, hit_g


def _tracked_bracket(growth_rows, tracker, rows, a, b, ga, gb, xtol, evals):
    """:func:`_secant_bracket` with the tracked eigenvalue's growth (``tracker.growth``; its steps
    are linear solves, not counted in ``evals`` unless solved in full), the final upper end
    verified by ``tracker.verify``; a bracket that cannot be tracked or does not stand is refined
    again with ``growth_rows``. Returns b."""
    out = np.array(b, dtype=float)
    ok = tracker.start(rows, out)
    if ok.any():
        t = np.flatnonzero(ok)
        steps = np.zeros(evals.shape, dtype=int)  # tracked steps: not eigenvalue problems
        out[t] = _secant_bracket(lambda sp, r: tracker.growth(sp, r, evals), rows[t], a[t], b[t], ga[t], gb[t], xtol,
                                 steps)
        ok[t] = tracker.verify(rows[t], out[t], evals)
    redo = np.flatnonzero(~ok)
    if redo.size:
        out[redo] = _secant_bracket(growth_rows, rows[redo], a[redo], b[redo], ga[redo], gb[redo], xtol, evals)
    return out


def _lazy_thresholds(growth_rows, grid, n_rows, xtol, refine_local_maxima, first_needed, lazy_scan=True,
                     batched_refinement=True, tracker=None) -> ThresholdSearch:
    """:func:`find_thresholds` solving only what it must (see there)."""
    G = grid.shape[1]
    start = np.where(first_needed >= G, G, np.maximum(first_needed - 2, 0))
    g, first, evals = _lazy_scan(growth_rows, grid, start, *((SCAN_CHUNK, SCAN_NEXT) if lazy_scan else (G, G)))
    speed = np.full(n_rows, np.nan)
    lo_b, hi_b, g_lo, g_hi = (np.full(n_rows, np.nan) for _ in range(4))
    at_start = (first < G) & (first == start)
    zero = at_start & (first == 0)
    speed[zero] = grid[zero, 0]
    back = np.flatnonzero(at_start & (first > 0))  # a proven-stable point rounded positive: bracket from below
    if back.size:
        g[back, first[back] - 1] = growth_rows(grid[back, first[back] - 1][:, None], back)[:, 0]
        evals[back] += 1
    bracket = (first < G) & ~(at_start & (first == 0))
    rows = np.flatnonzero(bracket)
    lo_b[rows], hi_b[rows] = grid[rows, first[rows] - 1], grid[rows, first[rows]]
    g_lo[rows], g_hi[rows] = g[rows, first[rows] - 1], g[rows, first[rows]]
    # Interior local maxima below the first positive point, lowest first, that are not provably stable.
    peaks = []
    for i in range(n_rows):
        top = min(first[i], G - 1)
        j = np.arange(max(start[i] + 1, 1), top)
        gi = g[i]
        keep = j[(gi[j] >= gi[j - 1]) & (gi[j] >= gi[j + 1])] if j.size else j
        peaks.append(keep[:refine_local_maxima] if np.isnan(speed[i]) else keep[:0])
    open_ = np.ones(n_rows, dtype=bool)
    for p in range(refine_local_maxima):
        rows = np.flatnonzero([open_[i] and len(peaks[i]) > p for i in range(n_rows)])
        if not rows.size:
            break
        j = np.array([peaks[i][p] for i in rows])
        if batched_refinement:
            x, gx = _golden_peaks(growth_rows, grid[rows, j - 1], grid[rows, j + 1], rows, xtol, evals)
        else:
            x, gx = np.array([_brent_peak(growth_rows, i, grid[i, jj - 1], grid[i, jj + 1], xtol, evals)
                              for i, jj in zip(rows, j)]).reshape(-1, 2).T
            x = np.where(gx > 0, x, np.nan)
        hit = np.isfinite(x)
        r = rows[hit]
        lo_b[r], hi_b[r], g_lo[r], g_hi[r] = grid[r, j[hit] - 1], x[hit], g[r, j[hit] - 1], gx[hit]
        open_[r] = False
    todo = np.flatnonzero(np.isnan(speed) & np.isfinite(lo_b))
    if todo.size:
        bracket = (lo_b[todo], hi_b[todo], g_lo[todo], g_hi[todo], xtol, evals)
        if tracker is None:
            speed[todo] = _secant_bracket(growth_rows, todo, *bracket)
        else:
            speed[todo] = _tracked_bracket(growth_rows, tracker, todo, *bracket)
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
    velocity in the rotating frame is zero), which the assembled terms reproduce exactly; in real
    coordinates the backward part of an elliptical response whirls at −2Ω relative to the shaft
    and feels the hysteretic term.
    Returns complex nodal amplitudes (S, n_dof_full) — in real coordinates (S, 2 n_dof_full),
    the phasors of x (first half) and y.
    """
    speed = np.atleast_1d(np.asarray(speed_rad_s, dtype=float))
    nc = len(matrices.coupling_lateral)
    cl = np.zeros((speed.size, nc)) if lateral_damping is None else np.asarray(lateral_damping).reshape(speed.size, nc)
    ca = np.zeros((speed.size, nc)) if angular_damping is None else np.asarray(angular_damping).reshape(speed.size, nc)
    C, K = matrices.system(speed, cl, ca)
    if matrices.real and matrices.has_hysteretic:  # the backward part whirls at −2Ω relative to the shaft
        K = K + real_hysteretic(matrices.hysteretic_stiffness)[1]
    w = speed[:, None, None]
    A = -(w**2) * matrices.mass + 1j * w * C + K
    u = np.asarray(force_per_speed2)
    if matrices.real:  # Fx + iFy = u Ω² e^{iΩt}: phasors uΩ² in x, −iuΩ² in y
        u = np.concatenate([u, -1j * u])
    f = (speed[:, None] ** 2) * (matrices.transform.T @ u)[None, :]
    Q = np.linalg.solve(A, f[..., None])[..., 0]
    return Q @ matrices.transform.T


#: Re λ must exceed this fraction of |λ| to count as unstable (the evaluator's growth rate and
#: :func:`stability_margin` share it).
NEUTRAL_TOLERANCE = 1e-9


def first_forward_log_decrement(lam: np.ndarray) -> np.ndarray:
    """Log decrement of the first forward whirl mode: the lowest-frequency underdamped
    (|Re λ| < Im λ) forward eigenvalue in each row of ``lam`` (..., 2n).

    This is the mode the spline friction destabilises (forward whirl below the running speed).
    The overdamped relative-motion modes of the stiff, heavily damped couplings and the backward
    modes are excluded; an undamped mode elsewhere in the rotor (the paper's bearings carry no
    damping) would otherwise pin the smallest log decrement at zero.
    """
    ok = np.isfinite(lam) & (lam.imag > 0) & (np.abs(lam.real) < lam.imag)
    freq = np.where(ok, lam.imag, np.inf)
    k = np.argmin(freq, axis=-1)
    chosen = np.take_along_axis(lam, k[..., None], axis=-1)[..., 0]
    return np.where(np.isfinite(np.min(freq, axis=-1)), log_decrement(chosen), np.nan)


def stability_margin(lam: np.ndarray, max_frequency_rad_s: float) -> np.ndarray:
    """The smallest log decrement over every mode, per row of ``lam`` (..., 2n).

    Each mode's δ̃ = −2π (Re λ − ``NEUTRAL_TOLERANCE``·|λ|) / max(|Im λ|, |Re λ|)
    (:func:`uqspline.physics.stability.bounded_log_decrement` with the neutral offset of
    :meth:`uqspline.physics.model.StabilityEvaluator.growth`): the log decrement of an underdamped mode, ±2π for an
    overdamped one. The minimum is over the modes whose whirl frequency |Im λ| is at most
    ``max_frequency_rad_s`` and over every growing mode whatever its frequency, so the margin is
    negative exactly when the growth rate is positive (any mode, forward or backward, any
    frequency). NaN when no mode qualifies.
    """
    lam = np.asarray(lam)
    shifted = lam.real - NEUTRAL_TOLERANCE * np.abs(lam) + 1j * lam.imag
    d = bounded_log_decrement(shifted)
    consider = np.isfinite(lam) & ((np.abs(lam.imag) <= max_frequency_rad_s) | (shifted.real > 0))
    m = np.min(np.where(consider, d, np.inf), axis=-1)
    return np.where(np.isfinite(m), m, np.nan)
