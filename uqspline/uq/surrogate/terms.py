"""A fitted polynomial chaos as plain arrays, for re-expression in another array library
(PyTensor in :mod:`uqspline.uq.calibration`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uqspline.uq.surrogate.basis import orthonormal_basis
from uqspline.uq.surrogate.pce import PolynomialChaos

__all__ = ["PCETerms", "pce_to_numpy_terms"]


@dataclass(frozen=True, eq=False)
class PCETerms:
    """A fitted expansion as plain arrays, for re-expression in another array library.

    ``y(x) = sum_k coefficients[k] * prod_j p_{exponents[k, j]}^{(j)}(g_j(x))`` where ``g`` is
    the germ transform (identity for ``germ == "native"``; for ``uniform``/``normal`` the
    independent scores of ``InputSpace.to_unit``, so a calibration would rather sample the germ
    itself, e.g. ``z ~ Normal(0, 1)``) and ``p^{(j)}`` the orthonormal polynomials of the
    recurrence ``(alpha[j], beta[j])`` (see :func:`orthonormal_basis`).

    In PyTensor::

        import pytensor.tensor as pt
        g = pt.stack([theta_mu, theta_clearance], axis=1)      # (n, d) germ values
        y = pt.dot(terms.basis(g, xp=pt), terms.coefficients)
    """

    names: tuple[str, ...]
    germ: str
    exponents: np.ndarray
    coefficients: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray

    def basis(self, germ_values, xp=np):
        """Basis (n, P) at germ values (n, d) with array module ``xp``."""
        return orthonormal_basis(germ_values, self.exponents, self.alpha, self.beta, xp=xp)

    def evaluate(self, germ_values, xp=np):
        """Surrogate at germ values (n, d)."""
        return self.basis(germ_values, xp=xp) @ self.coefficients if xp is np else xp.dot(
            self.basis(germ_values, xp=xp), self.coefficients
        )


def pce_to_numpy_terms(surrogate: PolynomialChaos) -> PCETerms:
    """The fitted expansion as arrays (exponents, coefficients, recurrences); see :class:`PCETerms`."""
    surrogate._check_fitted()
    return PCETerms(
        tuple(surrogate.names_), surrogate.germ, surrogate.exponents_.copy(),
        surrogate.coefficients_.copy(), surrogate.recurrence_[0].copy(),
        surrogate.recurrence_[1].copy(),
    )
