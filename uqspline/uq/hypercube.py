"""Point sets on the unit hypercube ``[0, 1)^d`` and the seeds that regenerate them.

The one place where random and quasi-random points are drawn: ``scipy.stats.qmc`` (Latin
hypercube, scrambled Sobol', Halton) and ``numpy.random.Generator`` (plain Monte Carlo). An
:class:`~uqspline.uq.inputs.InputSpace` maps the points to physical values
(:meth:`~uqspline.uq.inputs.InputSpace.from_unit`); :mod:`uqspline.uq.designs` records them as
a :class:`~uqspline.uq.designs.Design`.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import qmc

__all__ = ["SPACE_METHODS", "check_n", "resolve_seed", "unit_hypercube"]

#: Names accepted by :func:`unit_hypercube` (and ``space_design``, ``InputSpace.sample``).
SPACE_METHODS = ("lhs", "sobol", "halton", "mc")


def resolve_seed(seed: int | None) -> int:
    """The seed to record: ``seed`` itself, or a fresh 32-bit one drawn from OS entropy."""
    if seed is None:
        return int(np.random.SeedSequence().generate_state(1)[0])
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
    return int(seed)


def check_n(n: int) -> int:
    """``n`` as an int, refused unless it is a positive integer."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    return int(n)


def unit_hypercube(
    n: int,
    d: int,
    method: str = "lhs",
    seed: int | None = None,
    *,
    optimization: str | None = None,
    strength: int = 1,
    scramble: bool = True,
) -> np.ndarray:
    """``n`` points in ``[0, 1)^d`` from scipy.stats.qmc or numpy.

    Parameters
    ----------
    method : {"lhs", "sobol", "halton", "mc"}
        ``lhs``: ``qmc.LatinHypercube(d, optimization=..., strength=...)`` (``optimization``
        ``"random-cd"`` improves the centred discrepancy, ``"lloyd"`` spreads points);
        ``sobol``: ``qmc.Sobol(d, scramble=...)`` (``n`` a power of 2 keeps its balance; scipy
        warns otherwise); ``halton``: ``qmc.Halton(d, scramble=...)``;
        ``mc``: ``numpy.random.default_rng(seed).random``.
    seed : int, optional
        Passed to the engine; the caller records it (see :func:`resolve_seed`).
    """
    n = check_n(n)
    if d == 0:
        return np.empty((n, 0))
    if method == "lhs":
        engine = qmc.LatinHypercube(d, optimization=optimization, strength=strength, seed=seed)
        return engine.random(n)
    if optimization is not None:
        raise ValueError(f"optimization applies to method 'lhs' only, got method {method!r}")
    if method == "sobol":
        return qmc.Sobol(d, scramble=scramble, seed=seed).random(n)
    if method == "halton":
        return qmc.Halton(d, scramble=scramble, seed=seed).random(n)
    if method == "mc":
        return np.random.default_rng(seed).random((n, d))
    raise ValueError(f"method must be one of {SPACE_METHODS}, got {method!r}")
