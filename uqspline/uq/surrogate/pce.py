"""Polynomial chaos surrogates fitted by regression, their Sobol' indices and their files.

:class:`PolynomialChaos` is a scikit-learn style estimator (parameters in the constructor,
learned state with a trailing underscore) over chaospy's orthonormal expansion
(``chaospy.generate_expansion(..., normed=True)``) of the space's joint distribution or of a
standard germ (:mod:`.basis`). The regression is the call ``chaospy.fit_regression`` makes
(least squares, or ``model.fit(Psi, y).coef_`` with scikit-learn's ``LarsCV`` /
``OrthogonalMatchingPursuitCV``); Sobol' indices, mean and variance come from the coefficients
(sums of squared orthonormal coefficients over multi-indices), not from chaospy's slow
``Sens_m``/``Sens_t``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Collection, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uqspline.uq.inputs import DEFAULT_PHYSICAL_BOUNDS, InputSpace
from uqspline.uq.screening import CENSORING_STATUSES
from uqspline.uq.surrogate.basis import (
    check_space_for_pce,
    germ_joint,
    germ_values,
    multi_indices,
    orthonormal_basis,
    recurrence,
)
from uqspline.uq.surrogate.checks import NotFittedError, check_smooth, finite_values
from uqspline.uq.surrogate.validation import ValidationResult

__all__ = ["FIT_METHODS", "PolynomialChaos", "load"]

FIT_METHODS = ("lstsq", "lars", "omp")
FORMAT = "uqspline.PolynomialChaos"
FORMAT_VERSION = 1


class PolynomialChaos:
    """Polynomial chaos expansion fitted by regression, degree chosen by cross-validation.

    Parameters
    ----------
    space : InputSpace
        Inputs (discrete parameters are refused; constants are fixed, not expanded).
    degree : int or sequence of int, default (1, ..., 8)
        Total degree, or candidates among which the one with the smallest cross-validation
        error is kept.
    fit_method : {"lstsq", "lars", "omp"}
        Least squares on the full basis; or scikit-learn's ``LarsCV`` / ``OrthogonalMatching
        PursuitCV`` (``fit_intercept=False``) to select terms, followed by least squares on the
        selected terms (hybrid LAR, Blatman & Sudret 2011).
    q : float, default 1.0
        Hyperbolic truncation: keep multi-indices with ``||alpha||_q <= degree`` (chaospy's
        ``cross_truncation``); ``q < 1`` drops high interactions.
    cv : "loo" or int, default "loo"
        ``"loo"``: closed-form leave-one-out error of least squares,
        ``mean((r_i / (1 - h_ii))^2) / var(y)`` with ``h`` the hat-matrix diagonal; for
        lars/omp it is that of the final least-squares fit on the selected terms, optimistic
        since the selection saw all the data. An int K: K-fold CV of the whole procedure.
    germ : {"native", "uniform", "normal"}, default "native"
        Variables of the expansion (see :data:`GERMS`); ``normal`` for lognormal inputs or a
        correlated space.
    random_state : int, optional
        Seed of the K-fold split and of the sparse solvers' CV splits.

    Attributes
    ----------
    degree_ : int
    exponents_ : int ndarray (P, dim)
        Multi-indices of the basis, order of ``chaospy.generate_expansion``; row 0 is zero.
    coefficients_ : ndarray (P,)
        Coefficients of the orthonormal basis (zeros for terms not selected).
    recurrence_ : ndarray (2, dim, degree_ + 1)
        ``alpha, beta`` of each germ variable's monic recurrence.
    loo_error_ : float
        Relative cross-validation error of the kept degree (see ``cv``).
    degree_errors_ : dict of int -> float
        The same for every candidate tried (inf where underdetermined).
    n_samples_ : int
    expansion_ : numpoly polynomial
        chaospy's orthonormal expansion (built on access; slow to evaluate, see module doc).
    """

    def __init__(
        self,
        space: InputSpace,
        degree: int | Sequence[int] = (1, 2, 3, 4, 5, 6, 7, 8),
        fit_method: str = "lstsq",
        q: float = 1.0,
        cv: str | int = "loo",
        germ: str = "native",
        random_state: int | None = None,
    ):
        self.space, self.degree, self.fit_method, self.q = space, degree, fit_method, q
        self.cv, self.germ, self.random_state = cv, germ, random_state

    # -- fitting ---------------------------------------------------------------------------
    def _check_params(self) -> list[int]:
        if not isinstance(self.space, InputSpace):
            raise ValueError(f"space must be an InputSpace, got {type(self.space).__name__}")
        check_space_for_pce(self.space, self.germ)
        if self.fit_method not in FIT_METHODS:
            raise ValueError(f"fit_method must be one of {FIT_METHODS}, got {self.fit_method!r}")
        degrees = [self.degree] if np.isscalar(self.degree) else list(self.degree)
        if not degrees or any(
            isinstance(p, bool) or not isinstance(p, (int, np.integer)) or p < 0 for p in degrees
        ):
            raise ValueError(f"degree must be a non-negative int or a list of them, got {self.degree!r}")
        if not (isinstance(self.q, (int, float)) and 0 < self.q <= 1):
            raise ValueError(f"q must be in (0, 1], got {self.q!r}")
        if not (self.cv == "loo" or (isinstance(self.cv, int) and not isinstance(self.cv, bool) and self.cv >= 2)):
            raise ValueError(f"cv must be 'loo' or an int >= 2, got {self.cv!r}")
        return sorted({int(p) for p in degrees})

    def _sparse_model(self):
        from sklearn.linear_model import LarsCV, OrthogonalMatchingPursuitCV
        from sklearn.model_selection import KFold

        splitter = KFold(5, shuffle=True, random_state=self.random_state)
        if self.fit_method == "lars":
            return LarsCV(fit_intercept=False, cv=splitter)
        return OrthogonalMatchingPursuitCV(fit_intercept=False, cv=splitter)

    def _fit_terms(self, psi: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Coefficients (P,) and the mask of the terms kept."""
        active = np.ones(psi.shape[1], dtype=bool)
        if self.fit_method != "lstsq" and psi.shape[1] > 1:
            coef = np.asarray(self._sparse_model().fit(psi, y).coef_).ravel()
            active = np.abs(coef) > 0
            active[0] = True  # the mean term always stays
        coef = np.zeros(psi.shape[1])
        coef[active] = np.linalg.lstsq(psi[:, active], y, rcond=None)[0]
        return coef, active

    @staticmethod
    def _loo(psi: np.ndarray, y: np.ndarray, coef: np.ndarray) -> float:
        """Closed-form relative LOO error of least squares on ``psi``."""
        u, s, _ = np.linalg.svd(psi, full_matrices=False)
        rank = int((s > s[0] * max(psi.shape) * np.finfo(float).eps).sum()) if s.size else 0
        h = np.sum(u[:, :rank] ** 2, axis=1)
        if np.any(h > 1 - 1e-10):
            return math.inf
        resid = (y - psi @ coef) / (1 - h)
        return float(np.mean(resid**2) / np.var(y))

    def fit(self, samples: pd.DataFrame, y: Any, status: Any = None,
            censored_statuses: Collection[str] = CENSORING_STATUSES) -> PolynomialChaos:
        """Fit the expansion to ``y`` at ``samples``.

        Parameters
        ----------
        samples : DataFrame
            Columns of the space's uncertain parameters (SI units).
        y : array (n,) or Series
            Finite output values (a Series' name is kept as ``output_name_``).
        status : array (n,), optional
            If given, :func:`check_smooth` runs first with ``censored_statuses``.
        """
        degrees = self._check_params()
        n = len(samples)
        name = getattr(y, "name", None) or "y"
        if status is not None:
            y = check_smooth(y, status, str(name), censored_statuses)
        y = finite_values(y, n, str(name))
        if np.ptp(y) == 0:
            raise ValueError(f"{name} is constant: nothing to fit")
        g = germ_values(self.space, self.germ, samples)
        rec = recurrence(self.space, self.germ, max(degrees))
        errors: dict[int, float] = {}
        fits: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for p in degrees:
            exps = multi_indices(p, self.space.dim, float(self.q))
            if self.fit_method == "lstsq" and len(exps) >= n:
                errors[p] = math.inf  # underdetermined: no honest LOO
                continue
            psi = orthonormal_basis(g, exps, rec[0], rec[1])
            coef, active = self._fit_terms(psi, y)
            if self.cv == "loo":
                errors[p] = self._loo(psi[:, active], y, coef[active])
            else:
                errors[p] = self._kfold(psi, y)
            fits[p] = (exps, coef)
        finite = {p: e for p, e in errors.items() if math.isfinite(e)}
        if not finite:
            raise ValueError(
                f"no candidate degree {degrees} can be fitted to {n} samples by {self.fit_method} "
                f"(the smallest basis has {len(multi_indices(degrees[0], self.space.dim, float(self.q)))} "
                "terms); add samples, lower the degree or use fit_method='lars'"
            )
        best = min(finite, key=lambda p: (finite[p], p))
        self.degree_ = best
        self.exponents_, self.coefficients_ = fits[best]
        self.recurrence_ = rec[:, :, : best + 1].copy()
        self.loo_error_ = finite[best]
        self.degree_errors_ = errors
        self.n_samples_ = n
        self.output_name_ = str(name)
        self.names_ = list(self.space.uncertain_names)
        return self

    def _kfold(self, psi: np.ndarray, y: np.ndarray) -> float:
        from sklearn.model_selection import KFold

        sq = np.empty_like(y)
        for train, test in KFold(int(self.cv), shuffle=True, random_state=self.random_state).split(psi):
            coef, _ = self._fit_terms(psi[train], y[train])
            sq[test] = (y[test] - psi[test] @ coef) ** 2
        return float(np.mean(sq) / np.var(y))

    # -- using the fit -----------------------------------------------------------------------
    def _check_fitted(self) -> None:
        if not hasattr(self, "coefficients_"):
            raise NotFittedError("this PolynomialChaos is not fitted yet: call fit() first")

    def basis(self, samples: pd.DataFrame) -> np.ndarray:
        """The orthonormal basis (n, P) at ``samples``."""
        self._check_fitted()
        g = germ_values(self.space, self.germ, samples)
        return orthonormal_basis(g, self.exponents_, self.recurrence_[0], self.recurrence_[1])

    def predict(self, samples: pd.DataFrame) -> np.ndarray:
        """Surrogate values (n,) at ``samples``."""
        return self.basis(samples) @ self.coefficients_

    def mean(self) -> float:
        """Mean of the surrogate under the input distribution: the constant coefficient."""
        self._check_fitted()
        return float(self.coefficients_[0])

    def variance(self) -> float:
        """Variance of the surrogate: the sum of the other squared coefficients."""
        self._check_fitted()
        return float(np.sum(self.coefficients_[1:] ** 2))

    def sobol_indices(self, second_order: bool = False) -> pd.DataFrame:
        """First-order and total Sobol' indices from the coefficients (Sudret 2008).

        ``S1_i`` sums ``c_alpha^2`` over multi-indices with only ``alpha_i > 0``, ``ST_i`` over
        those with ``alpha_i > 0``, both divided by the variance. With ``second_order`` the
        columns ``S2_<name>`` hold the pure pair indices.

        Raises
        ------
        ValueError
            For a correlated space: coefficient indices would be those of the decorrelated
            scores, which depend on the parameter order (Mara & Tarantola 2015).
        """
        self._check_fitted()
        if not self.space.is_independent:
            raise ValueError(
                "Sobol' indices from the coefficients need independent inputs; with a copula "
                "they are indices of the decorrelated normal scores (order-dependent), not of "
                "the parameters. mean() and variance() remain valid."
            )
        c2 = self.coefficients_**2
        var = c2[1:].sum()
        if var <= 0:
            raise ValueError("the surrogate has zero variance: indices undefined")
        active = self.exponents_ > 0
        order = active.sum(axis=1)
        s1 = np.array([c2[(order == 1) & active[:, i]].sum() for i in range(active.shape[1])]) / var
        st = np.array([c2[active[:, i]].sum() for i in range(active.shape[1])]) / var
        table = pd.DataFrame({"S1": s1, "ST": st}, index=pd.Index(self.names_, name="parameter"))
        if second_order:
            for j, nj in enumerate(self.names_):
                table[f"S2_{nj}"] = [
                    c2[(order == 2) & active[:, i] & active[:, j]].sum() / var if i != j else np.nan
                    for i in range(len(self.names_))
                ]
        return table

    @property
    def expansion_(self):
        """chaospy's orthonormal expansion on the germ joint, same term order as the
        coefficients (``chaospy.generate_expansion(degree_, joint, normed=True,
        cross_truncation=q)``). Built on each access (not cached, so never stale)."""
        import chaospy

        self._check_fitted()
        return chaospy.generate_expansion(
            self.degree_, germ_joint(self.space, self.germ), normed=True,
            cross_truncation=float(self.q),
        )

    def to_chaospy(self):
        """The fitted surrogate as a numpoly polynomial in the germ variables (slow to
        evaluate at high degree; for chaospy's ``E``, ``Var``, derivatives...)."""
        import numpoly

        return numpoly.sum(self.expansion_ * self.coefficients_, axis=-1)

    # -- files ------------------------------------------------------------------------------
    def save(self, path: str | Path, validation: ValidationResult | None = None) -> None:
        """Write the fitted surrogate as JSON (not pickle).

        The file holds the space (``InputSpace.to_dict`` and its physical-bound rules), the
        germ, the multi-indices, the coefficients, the recurrence coefficients, the fit's
        settings and errors and, if given, ``validation``. Floats are written by ``repr``, so
        :func:`load` predicts bit for bit what this object predicts. Infinite bounds are
        written as the strings ``"inf"``/``"-inf"`` to keep the file strict JSON.
        """
        self._check_fitted()
        doc = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "output_name": self.output_name_,
            "space": _encode_inf(self.space.to_dict()),
            "physical_bounds": _encode_inf({k: list(v) for k, v in self.space.physical_bounds.items()}),
            "germ": self.germ,
            "names": self.names_,
            "degree": int(self.degree_),
            "q": float(self.q),
            "fit_method": self.fit_method,
            "cv": self.cv,
            "n_samples": int(self.n_samples_),
            "loo_error": self.loo_error_,
            "degree_errors": {str(k): (v if math.isfinite(v) else None) for k, v in self.degree_errors_.items()},
            "exponents": self.exponents_.tolist(),
            "coefficients": self.coefficients_.tolist(),
            "recurrence": {"alpha": self.recurrence_[0].tolist(), "beta": self.recurrence_[1].tolist()},
            "validation": None if validation is None else validation.to_dict(),
        }
        Path(path).write_text(json.dumps(doc, indent=1, allow_nan=False))

    @classmethod
    def load(cls, path: str | Path) -> PolynomialChaos:
        """Read a file written by :meth:`save`; the result predicts exactly as the original."""
        doc = json.loads(Path(path).read_text())
        if doc.get("format") != FORMAT:
            raise ValueError(f"{path}: not a {FORMAT} file (format {doc.get('format')!r})")
        if doc.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"{path}: format_version {doc.get('format_version')} is not {FORMAT_VERSION}")
        bounds = {k: tuple(v) for k, v in _decode_inf(doc.get("physical_bounds", {})).items()}
        space_doc = _decode_inf(doc["space"])
        space = InputSpace.from_dict(
            space_doc["inputs"], space_doc.get("correlation"), physical_bounds=bounds or DEFAULT_PHYSICAL_BOUNDS
        )
        obj = cls(space, degree=doc["degree"], fit_method=doc["fit_method"], q=doc["q"],
                  cv=doc["cv"], germ=doc["germ"])
        obj.degree_ = int(doc["degree"])
        obj.exponents_ = np.asarray(doc["exponents"], dtype=int).reshape(-1, space.dim)
        obj.coefficients_ = np.asarray(doc["coefficients"], dtype=float)
        rec = doc["recurrence"]
        obj.recurrence_ = np.stack([np.asarray(rec["alpha"], float), np.asarray(rec["beta"], float)])
        obj.loo_error_ = doc["loo_error"]
        obj.degree_errors_ = {int(k): (math.inf if v is None else v) for k, v in doc["degree_errors"].items()}
        obj.n_samples_ = doc["n_samples"]
        obj.output_name_ = doc["output_name"]
        obj.names_ = list(doc["names"])
        if obj.names_ != space.uncertain_names:
            raise ValueError(f"{path}: names {obj.names_} do not match the space {space.uncertain_names}")
        obj.validation_ = None if doc.get("validation") is None else ValidationResult(**doc["validation"])
        return obj


def load(path: str | Path) -> PolynomialChaos:
    """:meth:`PolynomialChaos.load`."""
    return PolynomialChaos.load(path)


def _encode_inf(obj: Any) -> Any:
    if isinstance(obj, float) and math.isinf(obj):
        return "inf" if obj > 0 else "-inf"
    if isinstance(obj, Mapping):
        return {k: _encode_inf(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_encode_inf(v) for v in obj]
    return obj


def _decode_inf(obj: Any) -> Any:
    if obj == "inf":
        return math.inf
    if obj == "-inf":
        return -math.inf
    if isinstance(obj, Mapping):
        return {k: _decode_inf(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_decode_inf(v) for v in obj]
    return obj
