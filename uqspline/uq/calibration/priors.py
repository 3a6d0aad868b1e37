"""Priors of the calibrated parameters: μ, clearance scale, SFD gas fraction, discrepancy sd.

:class:`PriorSpec` is one prior (lognormal, logit-normal, half-normal, truncated normal or
uniform), checked against the parameter's physical range; :func:`default_priors` are the priors
of ``studies/calibration.toml`` (reasons in ``docs/calibration.md``); :func:`priors_from_config`
reads the ``[priors.NAME]`` tables of a study file over them.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["MODEL_PARAMETERS", "PARAMETERS", "PHYSICAL_RANGE", "PRIOR_FIELDS", "PriorError", "PriorSpec",
           "default_priors", "prior_draws", "priors_from_config"]

#: The calibrated parameters, in the order of every table.
PARAMETERS = ("mu", "clearance_scale", "sfd_gas_fraction", "discrepancy_sd_rpm")
#: Parameters that enter the rotor model (the discrepancy enters the likelihood only).
MODEL_PARAMETERS = PARAMETERS[:3]
#: Distribution kinds of a prior and their fields.
PRIOR_FIELDS = {
    "lognormal": ("median", "sigma_log"),
    "logitnormal": ("median", "sigma_logit"),
    "halfnormal": ("sigma",),
    "truncnormal": ("mean", "sd", "lower", "upper"),
    "uniform": ("lower", "upper"),
}
#: Where each parameter lives: (lower, upper) of its physical range.
PHYSICAL_RANGE = {"mu": (0.0, 1.5), "clearance_scale": (0.0, math.inf), "sfd_gas_fraction": (0.0, 1.0),
                  "discrepancy_sd_rpm": (0.0, math.inf)}


class PriorError(ValueError):
    """A bad prior: the key path it concerns (``priors.mu.median``) and what is wrong with it."""

    def __init__(self, path: str, reason: str, sep: str = " ") -> None:
        super().__init__(f"{path}{sep}{reason}")
        self.path, self.reason = path, reason


@dataclass(frozen=True)
class PriorSpec:
    """The prior of one parameter.

    Parameters
    ----------
    name : one of :data:`PARAMETERS`.
    distribution : ``lognormal`` (median, sigma_log: ln x ~ N(ln median, sigma_log)),
        ``logitnormal`` (median, sigma_logit: logit x ~ N(logit median, sigma_logit)),
        ``halfnormal`` (sigma), ``truncnormal`` (mean, sd, lower, upper of the parent normal),
        ``uniform`` (lower, upper).
    params : the fields, in the parameter's unit.
    description : why this prior (shown in the report).
    """

    name: str
    distribution: str
    params: Mapping[str, float]
    description: str = ""

    def __post_init__(self) -> None:
        if self.name not in PARAMETERS:
            raise ValueError(f"prior name must be one of {PARAMETERS}, got {self.name!r}")
        if self.distribution not in PRIOR_FIELDS:
            raise PriorError(f"priors.{self.name}.distribution",
                             f"must be one of {sorted(PRIOR_FIELDS)}, got {self.distribution!r}")
        object.__setattr__(self, "params", self._numbers())
        self._check_values()
        self._check_support()

    def _numbers(self) -> dict[str, float]:
        """The fields of the distribution, as floats (unknown, missing or non-numeric refused)."""
        need = PRIOR_FIELDS[self.distribution]
        given = dict(self.params)
        unknown = sorted(set(given) - set(need))
        missing = [k for k in need if k not in given]
        if unknown or missing:
            raise PriorError(f"priors.{self.name}", f"a {self.distribution} prior takes {list(need)}; "
                             f"unknown {unknown}, missing {missing}", sep=": ")
        p = {}
        for k in need:
            try:
                p[k] = float(given[k])
            except (TypeError, ValueError):
                raise PriorError(f"priors.{self.name}.{k}", f"must be a number, got {given[k]!r}") from None
            if math.isnan(p[k]):
                raise PriorError(f"priors.{self.name}.{k}", "must be a number, got nan")
        return p

    def _check_values(self) -> None:
        """Spreads > 0, a lognormal median > 0, a logit-normal one in (0, 1), lower < upper."""
        p, d = self.params, self.distribution
        for k in ("sigma_log", "sigma_logit", "sigma", "sd"):
            if k in p and not p[k] > 0:
                raise PriorError(f"priors.{self.name}.{k}", f"must be > 0, got {p[k]}")
        if d == "lognormal" and not p["median"] > 0:
            raise PriorError(f"priors.{self.name}.median", f"must be > 0, got {p['median']}")
        if d == "logitnormal" and not 0 < p["median"] < 1:
            raise PriorError(f"priors.{self.name}.median", f"must be in (0, 1), got {p['median']}")
        if "lower" in p and not p["lower"] < p["upper"]:
            raise PriorError(f"priors.{self.name}", f"lower must be < upper, got {p['lower']}, {p['upper']}", sep=": ")

    def _check_support(self) -> None:
        """The support of the prior inside the parameter's :data:`PHYSICAL_RANGE`."""
        p, d = self.params, self.distribution
        support = {"lognormal": (0.0, math.inf), "logitnormal": (0.0, 1.0), "halfnormal": (0.0, math.inf)}.get(
            d, (p.get("lower"), p.get("upper")))
        lo, hi = PHYSICAL_RANGE[self.name]
        # mu may have an unbounded tail: above 1.5 every test with T >= 0.33 N*m is locked (the
        # forward model refuses mu > 1.5; a run reaching it counts as failed, zero likelihood).
        hi_check = math.inf if self.name == "mu" and d in ("lognormal", "halfnormal") else hi
        if support[0] < lo or support[1] > hi_check:
            raise PriorError(f"priors.{self.name}", f"a {d} prior with support [{support[0]}, {support[1]}] leaves "
                             f"the physical range [{lo}, {hi}]", sep=": ")

    def widened(self, factor: float) -> "PriorSpec":
        """The same family with its spread multiplied by ``factor`` (log/logit scale for
        lognormal/logitnormal; a uniform or truncated interval about its centre, kept inside the
        physical range)."""
        if not factor > 0:
            raise ValueError(f"factor must be > 0, got {factor}")
        p = dict(self.params)
        for k in ("sigma_log", "sigma_logit", "sigma", "sd"):
            if k in p:
                p[k] *= factor
        if "lower" in p:
            lo, hi = PHYSICAL_RANGE[self.name]
            mid, half = (p["lower"] + p["upper"]) / 2, (p["upper"] - p["lower"]) / 2 * factor
            p["lower"], p["upper"] = max(lo, mid - half), min(hi, mid + half)
        return replace(self, params=p, description=f"{self.description} (spread x{factor:g})".strip())

    def dist(self):
        """The unnamed PyMC distribution (``pm.X.dist``)."""
        import pymc as pm

        p = self.params
        if self.distribution == "lognormal":
            return pm.LogNormal.dist(mu=math.log(p["median"]), sigma=p["sigma_log"])
        if self.distribution == "logitnormal":
            return pm.LogitNormal.dist(mu=_logit(p["median"]), sigma=p["sigma_logit"])
        if self.distribution == "halfnormal":
            return pm.HalfNormal.dist(sigma=p["sigma"])
        if self.distribution == "truncnormal":
            return pm.TruncatedNormal.dist(mu=p["mean"], sigma=p["sd"], lower=p["lower"], upper=p["upper"])
        return pm.Uniform.dist(lower=p["lower"], upper=p["upper"])

    def rv(self):
        """The named random variable in the current ``pm.Model``."""
        import pymc as pm

        p = self.params
        if self.distribution == "lognormal":
            return pm.LogNormal(self.name, mu=math.log(p["median"]), sigma=p["sigma_log"])
        if self.distribution == "logitnormal":
            # PyMC gives LogitNormal no default transform: without logodds, NUTS would move a
            # value near 1 on the bounded scale.
            return pm.LogitNormal(self.name, mu=_logit(p["median"]), sigma=p["sigma_logit"],
                                  default_transform=pm.distributions.transforms.logodds)
        if self.distribution == "halfnormal":
            return pm.HalfNormal(self.name, sigma=p["sigma"])
        if self.distribution == "truncnormal":
            return pm.TruncatedNormal(self.name, mu=p["mean"], sigma=p["sd"], lower=p["lower"], upper=p["upper"])
        return pm.Uniform(self.name, lower=p["lower"], upper=p["upper"])

    def draw(self, n: int, seed) -> np.ndarray:
        """``n`` prior draws (PyMC's sampler of the distribution)."""
        import pymc as pm

        return np.asarray(pm.draw(self.dist(), draws=n, random_seed=seed), dtype=float).reshape(n)

    def logpdf(self, x) -> np.ndarray:
        """Log density at ``x`` (PyMC's ``logp`` of the distribution)."""
        import pymc as pm

        return np.asarray(pm.logp(self.dist(), np.asarray(x, dtype=float)).eval(), dtype=float)

    def quantiles(self, q=(0.05, 0.5, 0.95), n: int = 20000, seed: int = 0) -> np.ndarray:
        """Quantiles from ``n`` draws (for the tables)."""
        return np.quantile(self.draw(n, seed), q)


def _logit(p: float) -> float:
    return math.log(p / (1 - p))


def default_priors() -> dict[str, PriorSpec]:
    """The priors of ``studies/calibration.toml`` (reasons in ``docs/calibration.md``)."""
    return {
        "mu": PriorSpec("mu", "lognormal", {"median": 0.2, "sigma_log": 0.25},
                        "lubricated steel spline, Fig. 16: about 0.2; 90 % in [0.13, 0.30], covering "
                        "the 0.15 that Table 2 implies"),
        "clearance_scale": PriorSpec("clearance_scale", "lognormal", {"median": 1.0, "sigma_log": 0.3},
                                     "radial clearances / design values (52.4, 57.6 um), log scale; "
                                     "90 % in [0.61, 1.64]"),
        "sfd_gas_fraction": PriorSpec("sfd_gas_fraction", "logitnormal", {"median": 0.999, "sigma_logit": 2.0},
                                      "unsupplied SFD: beta0 near 1 ('minuscule' residual damping, Sec. 5); "
                                      "1 - beta0 90 % in [3.7e-5, 2.7e-2], i.e. 0.05-34 N s/m"),
        "discrepancy_sd_rpm": PriorSpec("discrepancy_sd_rpm", "halfnormal", {"sigma": 90.0},
                                        "model-test discrepancy: tests within 5 % of the model (Sec. 5), "
                                        "5 % of 3600 r/min read as two sd"),
    }


def priors_from_config(table: Mapping[str, Any] | None) -> dict[str, PriorSpec]:
    """``[priors.NAME]`` tables of a study file over :func:`default_priors`.

    Each table has ``distribution`` and its fields, optionally ``description``; a parameter
    not given keeps its default prior. A bad table raises :class:`PriorError` naming the key.
    """
    priors = default_priors()
    for name, spec in (table or {}).items():
        if name not in PARAMETERS:
            raise PriorError(f"priors.{name}", f"unknown parameter (known: {', '.join(PARAMETERS)})", sep=": ")
        if not isinstance(spec, Mapping) or "distribution" not in spec:
            raise PriorError(f"priors.{name}", "must be a table with a 'distribution' key")
        params = {k: v for k, v in spec.items() if k not in ("distribution", "description")}
        priors[name] = PriorSpec(name, str(spec["distribution"]), params, str(spec.get("description", "")))
    return priors


def prior_draws(priors: Mapping[str, PriorSpec], n: int, seed: int) -> pd.DataFrame:
    """``n`` joint draws of the independent priors, one column per parameter."""
    rng = np.random.default_rng(seed)
    return pd.DataFrame({k: priors[k].draw(n, rng.integers(2**31)) for k in PARAMETERS})
