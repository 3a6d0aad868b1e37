"""Polynomial chaos surrogates and probability-of-status classifiers.

- :mod:`.basis`: the orthonormal basis, evaluated from chaospy's recurrences (a test checks it
  agrees with ``chaospy.generate_expansion``);
- :mod:`.pce`: :class:`PolynomialChaos`, a scikit-learn style estimator fitted by regression
  (least squares, LARS or OMP), its degree chosen by cross-validation, its Sobol' indices,
  mean and variance from the coefficients, saved as JSON;
- :mod:`.checks`: what a surrogate may be fitted to: :func:`check_smooth` refuses failed rows
  and discontinuous outputs (the threshold speed jumps where the rotor is stable over the whole
  range);
- :mod:`.validation`: R², RMSE / sd, worst error and the parity plot on held-out data;
- :mod:`.probability`: :func:`probability_below` on a smooth quantity and
  :class:`ProbabilityClassifier` for the probability of a status;
- :mod:`.terms`: the fitted expansion as arrays (:func:`pce_to_numpy_terms`) for PyTensor.
"""

from uqspline.uq.surrogate.basis import GERMS, orthonormal_basis
from uqspline.uq.surrogate.checks import NotFittedError, check_smooth
from uqspline.uq.surrogate.pce import FIT_METHODS, PolynomialChaos, load
from uqspline.uq.surrogate.probability import (
    ProbabilityClassifier,
    ProbabilityEstimate,
    probability_below,
)
from uqspline.uq.surrogate.terms import PCETerms, pce_to_numpy_terms
from uqspline.uq.surrogate.validation import ValidationResult, parity_plot, validate

__all__ = [
    "FIT_METHODS",
    "GERMS",
    "NotFittedError",
    "PCETerms",
    "PolynomialChaos",
    "ProbabilityClassifier",
    "ProbabilityEstimate",
    "ValidationResult",
    "check_smooth",
    "load",
    "orthonormal_basis",
    "parity_plot",
    "pce_to_numpy_terms",
    "probability_below",
    "validate",
]
