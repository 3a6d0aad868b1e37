"""The orthonormal polynomial basis of a polynomial chaos: germ variables, recurrences,
multi-indices.

chaospy gives the distributions and the three-term recurrence coefficients of each marginal
(``chaospy.stieltjes``: analytical where known, discretised Stieltjes otherwise), numpoly the
multi-index set and its order (``numpoly.glexindex``, as ``chaospy.generate_expansion`` uses
it); the basis is *evaluated* from the recurrences (:func:`orthonormal_basis`) instead of
through numpoly, whose monomial evaluation took 21 s for 455 terms at 20 000 points here (the
recurrence: milliseconds) and loses digits at degree >= 10.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import scipy.stats

from uqspline.uq.inputs import InputSpace

__all__ = ["GERMS", "check_space_for_pce", "germ_joint", "germ_values", "multi_indices", "orthonormal_basis",
           "recurrence"]

#: uniform scores ``u`` (Legendre basis); ``normal``: standard-normal scores ``Phi^-1(u)``
#: (Hermite basis). The scores are those of :meth:`InputSpace.to_unit`, decorrelated by the
#: copula, so ``uniform`` and ``normal`` also serve correlated spaces.
GERMS = ("native", "uniform", "normal")


def orthonormal_basis(germ_values, exponents, alpha, beta, xp=np):
    """Orthonormal product basis ``Psi[:, k] = prod_j p_{exponents[k, j]}^{(j)}(x_j)``.

    Each 1-D family follows the orthonormal three-term recurrence of the monic coefficients
    ``(alpha_n, beta_n)`` of chaospy (``P_{n+1} = (x - alpha_n) P_n - beta_n P_{n-1}``):
    ``sqrt(beta_{n+1}) p_{n+1} = (x - alpha_n) p_n - sqrt(beta_n) p_{n-1}``, ``p_0 = 1``.

    Parameters
    ----------
    germ_values : array (n, d)
        Values of the germ variables. Only ``+ - * /``, column indexing, ``ones_like``,
        ``stack`` and integer-array indexing are used, so ``xp=pytensor.tensor`` builds the
        same basis symbolically.
    exponents : int array (P, d)
    alpha, beta : arrays (d, degree + 1)
    """
    exponents = np.asarray(exponents, dtype=int)
    alpha = np.asarray(alpha, dtype=float)
    beta = np.asarray(beta, dtype=float)
    d = exponents.shape[1]
    psi = None
    for j in range(d):
        top = int(exponents[:, j].max()) if len(exponents) else 0
        x = germ_values[:, j]
        cols = [xp.ones_like(x)]
        if top >= 1:
            cols.append((x - alpha[j, 0]) * cols[0] / math.sqrt(beta[j, 1]))
        for n in range(1, top):
            cols.append(
                ((x - alpha[j, n]) * cols[n] - math.sqrt(beta[j, n]) * cols[n - 1])
                / math.sqrt(beta[j, n + 1])
            )
        table = xp.stack(cols, axis=1)
        factor = table[:, exponents[:, j]]
        psi = factor if psi is None else psi * factor
    return psi


def multi_indices(degree: int, dim: int, q: float) -> np.ndarray:
    """Multi-indices of total degree <= ``degree`` (hyperbolic ``q``-norm truncation), in the
    order of ``chaospy.generate_expansion(degree, dist, cross_truncation=q)``."""
    import numpoly

    return np.asarray(
        numpoly.glexindex(
            start=0, stop=degree + 1, dimensions=dim, graded=True, reverse=True,
            cross_truncation=q,
        ),
        dtype=int,
    ).reshape(-1, dim)


def germ_joint(space: InputSpace, germ: str):
    import chaospy

    if germ == "native":
        return space.to_chaospy()
    if germ == "uniform":
        return chaospy.J(*[chaospy.Uniform(0.0, 1.0) for _ in range(space.dim)])
    return chaospy.J(*[chaospy.Normal(0.0, 1.0) for _ in range(space.dim)])


def recurrence(space: InputSpace, germ: str, degree: int) -> np.ndarray:
    """``(alpha, beta)`` of shape (2, d, degree + 1) from ``chaospy.stieltjes``."""
    import chaospy

    coeffs, _, _ = chaospy.stieltjes(int(degree), germ_joint(space, germ))
    return np.asarray(coeffs, dtype=float).reshape(2, space.dim, int(degree) + 1)


def check_space_for_pce(space: InputSpace, germ: str) -> None:
    if germ not in GERMS:
        raise ValueError(f"germ must be one of {GERMS}, got {germ!r}")
    if space.dim == 0:
        raise ValueError("the space has no uncertain parameter: nothing to expand")
    discrete = [p.name for p in space.parameters if p.distribution == "discrete"]
    if discrete:
        raise ValueError(
            f"parameter(s) {discrete} are discrete: a polynomial chaos over them is not smooth; "
            "fit one surrogate per level (designs.cross_with_uncertain) instead"
        )
    if germ == "native" and not space.is_independent:
        raise ValueError(
            "germ='native' needs independent inputs (chaospy's recurrences are per marginal); "
            "the space has a correlation: use germ='normal' or germ='uniform'"
        )


def germ_values(space: InputSpace, germ: str, samples: pd.DataFrame) -> np.ndarray:
    if not isinstance(samples, pd.DataFrame):
        raise TypeError(f"samples must be a pandas.DataFrame, got {type(samples).__name__}")
    for p in space.parameters:
        if p.is_constant and p.name in samples.columns:
            v = samples[p.name].to_numpy(dtype=float)
            if not np.allclose(v, p.params["value"], rtol=1e-12, atol=0.0):
                raise ValueError(
                    f"the surrogate was built with {p.name!r} fixed at {p.params['value']}; "
                    f"samples give values in [{v.min()}, {v.max()}]"
                )
    if germ == "native":
        missing = [n for n in space.uncertain_names if n not in samples.columns]
        if missing:
            raise ValueError(f"samples lack column(s) {missing}")
        x = samples.loc[:, space.uncertain_names].to_numpy(dtype=float)
        for j, name in enumerate(space.uncertain_names):
            lo, hi = space[name].support
            col = x[:, j]
            if np.any(~np.isfinite(col)) or np.any(col < lo) or np.any(col > hi):
                raise ValueError(
                    f"samples of {name!r} must be finite and inside its support [{lo}, {hi}]"
                )
        return x
    u = space.to_unit(samples)
    return u if germ == "uniform" else scipy.stats.norm.ppf(u)
