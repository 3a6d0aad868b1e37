"""The joint input space of a study: named uncertain parameters and their dependence.

An :class:`InputSpace` is the ordered set of :class:`~uqspline.uq.parameters.UncertainParameter`
(one named input with its distribution) plus an optional Gaussian copula. Every sampling plan
of :mod:`uqspline.uq.designs`, every SALib analysis of :mod:`uqspline.uq.sensitivity` and every
surrogate of :mod:`uqspline.uq.surrogate` works on the unit hypercube and reaches physical values
only through :meth:`InputSpace.from_unit`, so the distribution conventions live in this module
and in :mod:`uqspline.uq.parameters` alone.

Conventions (see also ``docs/uq_methods.md``; the marginals' in :mod:`uqspline.uq.parameters`)
----------------------------------------------------------------------------------------------
- ``correlation`` is a Spearman rank-correlation matrix by default, realised by a Gaussian
  copula with normal-scores correlation ``R_ij = 2 sin(pi rho_ij / 6)`` (exact for a Gaussian
  copula and any continuous marginals); ``correlation_type="normal_scores"`` takes ``R`` itself.
- ``dim`` counts the non-constant parameters; the unit-hypercube columns follow
  ``uncertain_names``. Constants are carried to every sample but are no dimension of a design.
"""

from __future__ import annotations

import types
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
import scipy.stats

from uqspline.uq.hypercube import resolve_seed, unit_hypercube
from uqspline.uq.parameters import (
    DEFAULT_PHYSICAL_BOUNDS,
    DISTRIBUTION_FIELDS,
    UncertainParameter,
    check_physical_bounds,
)

__all__ = [
    "DEFAULT_PHYSICAL_BOUNDS",
    "DISTRIBUTION_FIELDS",
    "InputSpace",
    "UncertainParameter",
    "check_physical_bounds",
    "normal_scores_from_spearman",
    "spearman_from_normal_scores",
]

# Unit-hypercube points are clipped into [_U_EPS, 1 - _U_EPS] before an inverse CDF so that an
# unscrambled sequence starting at 0 does not give -inf for an unbounded marginal
# (Phi^-1(1e-12) = -7.0 sd).
_U_EPS = 1e-12


def normal_scores_from_spearman(rho: np.ndarray) -> np.ndarray:
    """Gaussian-copula correlation ``R = 2 sin(pi rho / 6)`` giving Spearman's ``rho``."""
    return 2.0 * np.sin(np.pi * np.asarray(rho, dtype=float) / 6.0)


def spearman_from_normal_scores(r: np.ndarray) -> np.ndarray:
    """Spearman's ``rho = (6 / pi) arcsin(R / 2)`` of a Gaussian copula with correlation ``R``."""
    return 6.0 / np.pi * np.arcsin(np.asarray(r, dtype=float) / 2.0)


def _freeze_matrix(m: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in m)


@dataclass(frozen=True)
class InputSpace:
    """The ordered uncertain inputs of a study and their dependence.

    Parameters
    ----------
    parameters : tuple of UncertainParameter
        Names must be distinct. Constants are allowed and fill their column in every sample.
    correlation : array (dim, dim) or mapping ``(name_a, name_b) -> value``, optional
        Dependence between the non-constant parameters (order ``uncertain_names``), as a
        Gaussian copula. By default the values are Spearman rank correlations, converted to the
        copula's normal-scores correlation ``R = 2 sin(pi rho / 6)``; with
        ``correlation_type="normal_scores"`` they are ``R`` itself. ``R`` must be positive
        definite. Discrete marginals keep the copula but ties lower their rank correlation.
    correlation_type : {"spearman", "normal_scores"}
    physical_bounds : mapping, default :data:`DEFAULT_PHYSICAL_BOUNDS`
        Name rules checked by :func:`check_physical_bounds` for every parameter.

    Notes
    -----
    With a correlation set, an LHS/Sobol design is stratified in the independent scores that
    :meth:`from_unit` receives, not in each marginal after the copula.
    """

    parameters: tuple[UncertainParameter, ...]
    correlation: Any = None
    correlation_type: str = "spearman"
    physical_bounds: Mapping[str, tuple[float, float]] = field(
        default_factory=lambda: DEFAULT_PHYSICAL_BOUNDS, hash=False
    )

    def __post_init__(self) -> None:
        params = tuple(self.parameters)
        if not params:
            raise ValueError("parameters must hold at least one UncertainParameter")
        for p in params:
            if not isinstance(p, UncertainParameter):
                raise ValueError(f"parameters must be UncertainParameter objects, got {p!r}")
        names = [p.name for p in params]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"parameter names must be distinct, repeated: {dupes}")
        object.__setattr__(self, "parameters", params)
        bounds = types.MappingProxyType(
            {str(k): (float(v[0]), float(v[1])) for k, v in dict(self.physical_bounds).items()}
        )
        object.__setattr__(self, "physical_bounds", bounds)
        for p in params:
            check_physical_bounds(p, bounds)
        if self.correlation_type not in ("spearman", "normal_scores"):
            raise ValueError(
                "correlation_type must be 'spearman' or 'normal_scores', "
                f"got {self.correlation_type!r}"
            )
        if self.correlation is not None:
            object.__setattr__(self, "correlation", _freeze_matrix(self._checked_correlation()))

    def _checked_correlation(self) -> np.ndarray:
        unc = self.uncertain_names
        d = len(unc)
        if isinstance(self.correlation, Mapping):
            m = np.eye(d)
            for pair, value in self.correlation.items():
                a, b = pair
                for n in (a, b):
                    if n not in unc:
                        raise ValueError(
                            f"correlation names {n!r}, which is not a non-constant parameter "
                            f"of this space ({unc})"
                        )
                if a == b:
                    raise ValueError(f"correlation of {a!r} with itself must not be given")
                i, j = unc.index(a), unc.index(b)
                m[i, j] = m[j, i] = float(value)
        else:
            m = np.array(self.correlation, dtype=float)
        if m.shape != (d, d):
            raise ValueError(
                f"correlation must be a ({d}, {d}) matrix over {unc}, got shape {m.shape}"
            )
        if not np.all(np.isfinite(m)):
            raise ValueError("correlation must be finite")
        if not np.allclose(m, m.T, atol=1e-12):
            raise ValueError("correlation must be symmetric")
        if not np.allclose(np.diag(m), 1.0):
            raise ValueError(f"correlation must have a unit diagonal, got {np.diag(m).tolist()}")
        for i in range(d):
            for j in range(i + 1, d):
                if not -1.0 < m[i, j] < 1.0:
                    raise ValueError(
                        f"correlation of {unc[i]!r} and {unc[j]!r} must lie in (-1, 1), "
                        f"got {m[i, j]}"
                    )
        r = normal_scores_from_spearman(m) if self.correlation_type == "spearman" else m
        np.fill_diagonal(r, 1.0)
        try:
            np.linalg.cholesky(r)
        except np.linalg.LinAlgError:
            raise ValueError(
                "correlation is not positive definite (after conversion to normal scores): "
                "no Gaussian copula has it"
            ) from None
        return m

    # -- names and marginals ---------------------------------------------------------------
    @property
    def names(self) -> list[str]:
        """All parameter names, in order (the columns of every sample table)."""
        return [p.name for p in self.parameters]

    @property
    def uncertain_names(self) -> list[str]:
        """Names of the non-constant parameters: the columns of the unit hypercube."""
        return [p.name for p in self.parameters if not p.is_constant]

    @property
    def dim(self) -> int:
        """Number of non-constant parameters (dimension of a design)."""
        return len(self.uncertain_names)

    @property
    def is_independent(self) -> bool:
        """True if no correlation is set (or it is the identity)."""
        return self.correlation is None or np.allclose(self.correlation, np.eye(self.dim))

    @property
    def correlation_matrix(self) -> np.ndarray | None:
        """The correlation as given (Spearman or normal scores), over ``uncertain_names``."""
        return None if self.correlation is None else np.array(self.correlation)

    @property
    def copula_matrix(self) -> np.ndarray:
        """Normal-scores correlation ``R`` of the Gaussian copula (identity if independent)."""
        if self.correlation is None:
            return np.eye(self.dim)
        m = np.array(self.correlation)
        r = normal_scores_from_spearman(m) if self.correlation_type == "spearman" else m
        np.fill_diagonal(r, 1.0)
        return r

    def __getitem__(self, name: str) -> UncertainParameter:
        for p in self.parameters:
            if p.name == name:
                return p
        raise KeyError(f"no parameter named {name!r}; names are {self.names}")

    def to_scipy(self) -> dict[str, Any]:
        """Frozen scipy marginals by name (all parameters; see :meth:`UncertainParameter.to_scipy`)."""
        return {p.name: p.to_scipy() for p in self.parameters}

    def to_chaospy(self):
        """chaospy joint distribution of the non-constant parameters (``uncertain_names``).

        Independent: ``chaospy.J`` of the marginals. Correlated: ``chaospy.Nataf`` of that joint
        with the copula's normal-scores correlation, which samples correctly but has no
        orthogonal polynomial expansion; :class:`uqspline.uq.surrogate.PolynomialChaos` then needs
        ``germ="normal"``.
        """
        import chaospy

        marginals = [p.to_chaospy() for p in self.parameters if not p.is_constant]
        if not marginals:
            raise ValueError("the space has no non-constant parameter: no joint distribution")
        joint = chaospy.J(*marginals)
        if self.is_independent:
            return joint
        return chaospy.Nataf(joint, self.copula_matrix)

    # -- transforms -------------------------------------------------------------------------
    def _check_unit(self, u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        if u.ndim != 2 or u.shape[1] != self.dim:
            raise ValueError(
                f"u must have shape (n, {self.dim}) with columns {self.uncertain_names}, "
                f"got shape {u.shape}"
            )
        if np.any(~np.isfinite(u)) or np.any(u < 0) or np.any(u > 1):
            raise ValueError("u must lie in the unit hypercube [0, 1]^d")
        return np.clip(u, _U_EPS, 1.0 - _U_EPS)

    def from_unit(self, u: np.ndarray) -> pd.DataFrame:
        """Map independent uniform scores ``u`` (n, dim) to a sample table (n rows, ``names``).

        ``z = Phi^-1(u)``; with a copula ``z <- z L^T`` (``L L^T = R``) and ``u <- Phi(z)``;
        then each column goes through its marginal's inverse CDF. Constants fill their column.
        """
        u = self._check_unit(u)
        if not self.is_independent:
            chol = np.linalg.cholesky(self.copula_matrix)
            z = scipy.stats.norm.ppf(u) @ chol.T
            u = np.clip(scipy.stats.norm.cdf(z), _U_EPS, 1.0 - _U_EPS)
        n = u.shape[0]
        columns: dict[str, np.ndarray] = {}
        j = 0
        for p in self.parameters:
            if p.is_constant:
                columns[p.name] = np.full(n, p.params["value"])
            else:
                columns[p.name] = p.ppf(u[:, j])
                j += 1
        return pd.DataFrame(columns)

    def to_unit(self, samples: pd.DataFrame) -> np.ndarray:
        """Inverse of :meth:`from_unit`: independent uniform scores (n, dim) of a sample table.

        Discrete parameters map to the mid-point of their CDF jump (not invertible otherwise).
        """
        x = self._columns(samples, self.uncertain_names)
        u = np.column_stack(
            [self[name].cdf(x[:, j]) for j, name in enumerate(self.uncertain_names)]
        ) if self.dim else np.empty((len(samples), 0))
        u = np.clip(u, _U_EPS, 1.0 - _U_EPS)
        if not self.is_independent:
            chol = np.linalg.cholesky(self.copula_matrix)
            z = np.linalg.solve(chol, scipy.stats.norm.ppf(u).T).T
            u = np.clip(scipy.stats.norm.cdf(z), _U_EPS, 1.0 - _U_EPS)
        return u

    def _columns(self, samples: pd.DataFrame, names: Sequence[str]) -> np.ndarray:
        missing = [n for n in names if n not in samples.columns]
        if missing:
            raise ValueError(f"samples lack column(s) {missing}")
        return samples.loc[:, list(names)].to_numpy(dtype=float)

    def sample(self, n: int, design: str = "lhs", seed: int | None = None, **options) -> pd.DataFrame:
        """``n`` samples as a table, from :func:`uqspline.uq.hypercube.unit_hypercube` (``lhs``,
        ``sobol``, ``halton``, ``mc``); ``options`` go to it (e.g. ``optimization="random-cd"``).
        The same rows as :func:`uqspline.uq.designs.space_design`, which also records the seed
        and the metadata."""
        return self.from_unit(unit_hypercube(n, self.dim, design, resolve_seed(seed), **options))

    # -- files -------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """``{"inputs": {name: {...}}, "correlation": {...}}``: ``InputSpace.from_dict(**d)``
        rebuilds the space. Physical-bound rules are not written (they belong to the code)."""
        out: dict[str, Any] = {"inputs": {p.name: p.to_dict() for p in self.parameters}}
        if self.correlation is not None:
            m = np.array(self.correlation)
            unc = self.uncertain_names
            pairs = [
                [unc[i], unc[j], float(m[i, j])]
                for i in range(len(unc))
                for j in range(i + 1, len(unc))
                if m[i, j] != 0.0
            ]
            out["correlation"] = {"type": self.correlation_type, "pairs": pairs}
        return out

    @classmethod
    def from_dict(
        cls,
        inputs: Mapping[str, Mapping[str, Any]],
        correlation: Mapping[str, Any] | None = None,
        physical_bounds: Mapping[str, tuple[float, float]] = DEFAULT_PHYSICAL_BOUNDS,
    ) -> InputSpace:
        """Build from the study-file tables.

        Parameters
        ----------
        inputs : mapping
            ``{name: {"distribution": ..., field: value}}``, i.e. the ``[inputs.NAME]`` tables
            of a study TOML, in file order.
        correlation : mapping, optional
            ``{"type": "spearman" | "normal_scores", "pairs": [[name_a, name_b, value], ...]}``;
            unlisted pairs are independent.
        """
        if not isinstance(inputs, Mapping) or not inputs:
            raise ValueError(f"inputs must be a non-empty table of parameters, got {inputs!r}")
        params = tuple(UncertainParameter.from_dict(name, spec) for name, spec in inputs.items())
        corr = None
        ctype = "spearman"
        if correlation is not None:
            unknown = sorted(set(correlation) - {"type", "pairs"})
            if unknown:
                raise ValueError(f"correlation: unknown field(s) {unknown}; expected type, pairs")
            ctype = correlation.get("type", "spearman")
            corr = {}
            for entry in correlation.get("pairs", []):
                if len(entry) != 3:
                    raise ValueError(
                        f"correlation pairs must be [name_a, name_b, value], got {entry!r}"
                    )
                corr[(entry[0], entry[1])] = entry[2]
        return cls(params, correlation=corr, correlation_type=ctype, physical_bounds=physical_bounds)
