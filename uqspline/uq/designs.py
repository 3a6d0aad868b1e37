"""Sampling plans: space-filling designs, factorials, test matrices and their combination.

Every function returns a :class:`Design` whose seed is recorded (a fresh seed is drawn and kept
when none is given), so any design in a manifest can be regenerated. The point sets come from
``scipy.stats.qmc`` (Latin hypercube, scrambled Sobol', Halton) and ``numpy.random.Generator``
(plain Monte Carlo), drawn by :mod:`uqspline.uq.hypercube`; physical values come from
:meth:`uqspline.uq.inputs.InputSpace.from_unit`. The designs module knows nothing of the rotor: a
space is anything with ``dim``, ``names`` and ``from_unit``.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from uqspline.uq.hypercube import SPACE_METHODS, check_n, resolve_seed, unit_hypercube
from uqspline.uq.inputs import InputSpace

__all__ = [
    "SPACE_METHODS",
    "Design",
    "cross_with_uncertain",
    "full_factorial",
    "halton",
    "latin_hypercube",
    "monte_carlo",
    "resolve_seed",
    "sobol",
    "space_design",
    "test_matrix",
    "unit_hypercube",
]


@dataclass(frozen=True, eq=False)
class Design:
    """A sampling plan and how it was made.

    Attributes
    ----------
    samples : pandas.DataFrame
        One row per model evaluation, one column per parameter (SI units), plus ``test_point``
        for combined designs.
    method : str
        ``lhs``, ``sobol``, ``halton``, ``mc``, ``full_factorial``, ``test_matrix``,
        ``saltelli``, ``morris`` or ``test_matrix x <method>``.
    seed : int or None
        The seed that regenerates the design (None for deterministic plans).
    n : int
        Number of rows.
    metadata : dict
        Options of the method (``optimization``, ``scramble``, ...), JSON-serialisable.
    unit : ndarray or None
        The unit-hypercube points behind ``samples`` (columns ``uncertain_names``), when any.
    """

    samples: pd.DataFrame
    method: str
    seed: int | None
    n: int
    metadata: Mapping[str, Any] = field(default_factory=dict)
    unit: np.ndarray | None = None

    def to_dict(self, include_samples: bool = False) -> dict[str, Any]:
        """Manifest entry: method, seed, n, columns, metadata (and the rows if asked)."""
        out: dict[str, Any] = {
            "method": self.method,
            "seed": self.seed,
            "n": self.n,
            "columns": [str(c) for c in self.samples.columns],
            "metadata": dict(self.metadata),
        }
        if include_samples:
            out["samples"] = self.samples.to_dict(orient="list")
        return out


def space_design(
    space: InputSpace, n: int, method: str = "lhs", seed: int | None = None, **options: Any
) -> Design:
    """``n`` samples of ``space`` by ``method`` (see :func:`unit_hypercube` for options)."""
    seed = resolve_seed(seed)
    u = unit_hypercube(n, space.dim, method, seed, **options)
    meta = {"dim": space.dim, "uncertain_names": list(space.uncertain_names), **options}
    return Design(space.from_unit(u), method, seed, len(u), meta, u)


def latin_hypercube(
    space: InputSpace,
    n: int,
    seed: int | None = None,
    optimization: str | None = None,
    strength: int = 1,
) -> Design:
    """Latin hypercube of ``n`` samples (``optimization="random-cd"`` for a lower discrepancy)."""
    return space_design(space, n, "lhs", seed, optimization=optimization, strength=strength)


def sobol(space: InputSpace, n: int, seed: int | None = None, scramble: bool = True) -> Design:
    """Scrambled Sobol' design (``n`` ideally a power of 2)."""
    return space_design(space, n, "sobol", seed, scramble=scramble)


def halton(space: InputSpace, n: int, seed: int | None = None, scramble: bool = True) -> Design:
    """Scrambled Halton design."""
    return space_design(space, n, "halton", seed, scramble=scramble)


def monte_carlo(space: InputSpace, n: int, seed: int | None = None) -> Design:
    """Plain Monte Carlo design (independent uniform scores from ``numpy.random.Generator``)."""
    return space_design(space, n, "mc", seed)


def full_factorial(levels: Mapping[str, Sequence[Any]]) -> Design:
    """Every combination of the given levels, the last factor varying fastest.

    Parameters
    ----------
    levels : mapping ``name -> sequence of values``
        E.g. ``{"torque_N_m": [0.4844, 1, 3, 5, 8], "spline_oil_flow_L_min": [0, 0.5, 1, 1.5]}``.
    """
    if not levels:
        raise ValueError("levels must name at least one factor")
    for name, values in levels.items():
        if isinstance(values, (str, bytes)) or len(values) == 0:
            raise ValueError(f"levels of {name!r} must be a non-empty list, got {values!r}")
        if len(set(values)) != len(values):
            raise ValueError(f"levels of {name!r} must be distinct, got {list(values)}")
    rows = list(itertools.product(*levels.values()))
    samples = pd.DataFrame(rows, columns=list(levels))
    meta = {"levels": {k: list(v) for k, v in levels.items()}}
    return Design(samples, "full_factorial", None, len(samples), meta)


def test_matrix(rows: pd.DataFrame | Sequence[Mapping[str, Any]]) -> Design:
    """An explicit list of test points (a DataFrame or a list of dicts), checked.

    Every row must give every column, with no missing value.
    """
    if isinstance(rows, pd.DataFrame):
        samples = rows.reset_index(drop=True).copy()
    else:
        rows = list(rows)
        if not rows:
            raise ValueError("a test matrix needs at least one row")
        keys = list(rows[0])
        for i, row in enumerate(rows):
            if set(row) != set(keys):
                raise ValueError(
                    f"test matrix row {i} has columns {sorted(row)}, row 0 has {sorted(keys)}"
                )
        samples = pd.DataFrame(rows, columns=keys)
    if samples.empty or samples.shape[1] == 0:
        raise ValueError("a test matrix needs at least one row and one column")
    if samples.isna().any().any():
        bad = samples.columns[samples.isna().any()].tolist()
        raise ValueError(f"test matrix has missing values in column(s) {bad}")
    return Design(samples, "test_matrix", None, len(samples), {})


# Pytest would collect a module-level function named test_*; this is not a test.
test_matrix.__test__ = False  # type: ignore[attr-defined]


def cross_with_uncertain(
    test_points: Design | pd.DataFrame | Sequence[Mapping[str, Any]],
    space: InputSpace,
    n: int,
    method: str = "lhs",
    seed: int | None = None,
    common_samples: bool = True,
    **options: Any,
) -> Design:
    """Each test point combined with ``n`` samples of the uncertain inputs.

    The result has ``len(test_points) * n`` rows: the test-point columns, the space's columns
    and ``test_point`` (the 0-based row of the test matrix).

    Parameters
    ----------
    common_samples : bool, default True
        True: the same ``n`` samples at every test point (common random numbers, so differences
        between test points are not blurred by sampling noise). False: an independent design per
        test point, seeded from ``numpy.random.SeedSequence(seed).spawn``.

    Raises
    ------
    ValueError
        If a column is both a test factor and an uncertain input: fix it in one place.
    """
    if isinstance(test_points, Design):
        points = test_points.samples.reset_index(drop=True)
        tp_method = test_points.method
    else:
        points = test_matrix(test_points).samples
        tp_method = "test_matrix"
    clash = sorted(set(points.columns) & (set(space.names) | {"test_point"}))
    if clash:
        raise ValueError(
            f"column(s) {clash} are both test-matrix factors and inputs of the space "
            "(or the reserved name 'test_point'): remove them from one of the two"
        )
    seed = resolve_seed(seed)
    n = check_n(n)
    if common_samples:
        u = unit_hypercube(n, space.dim, method, seed, **options)
        blocks = [u] * len(points)
    else:
        children = np.random.SeedSequence(seed).spawn(len(points))
        blocks = [
            unit_hypercube(n, space.dim, method, int(c.generate_state(1)[0]), **options)
            for c in children
        ]
    frames = []
    for i, u in enumerate(blocks):
        uncertain = space.from_unit(u)
        fixed = pd.DataFrame({c: np.repeat(points[c].to_numpy()[i : i + 1], n) for c in points})
        frames.append(pd.concat([pd.DataFrame({"test_point": np.full(n, i)}), fixed, uncertain], axis=1))
    samples = pd.concat(frames, ignore_index=True)
    meta = {
        "test_points": points.to_dict(orient="list"),
        "n_per_test_point": n,
        "uncertain_method": method,
        "common_samples": common_samples,
        "uncertain_names": list(space.uncertain_names),
        **options,
    }
    return Design(samples, f"{tp_method} x {method}", seed, len(samples), meta, np.vstack(blocks))
