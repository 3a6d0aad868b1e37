"""One named uncertain input: its distribution, the fields that give it, its physical bounds.

An :class:`UncertainParameter` is one input with its distribution (SI units, the unit in the
name or in ``unit``); :mod:`uqspline.uq.inputs` joins them into an input space.

Conventions (see also ``docs/uq_methods.md``)
----------------------------------------------
- ``lognormal`` is given by its ``median`` (in the parameter's unit) and ``sigma_log``, the
  standard deviation of ``ln x`` (dimensionless): ``ln x ~ Normal(ln median, sigma_log)``.
  The median was chosen over ``mu`` of ``ln x`` because it carries the parameter's unit.
- ``truncnormal`` takes ``mean`` and ``sd`` of the *parent* normal, not of the truncated one.
- A physical-bound rule ``KEY -> (lo, hi)`` applies to every parameter named ``KEY`` or
  ``..._KEY`` (:func:`check_physical_bounds`).
"""

from __future__ import annotations

import math
import types
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.stats

__all__ = [
    "DEFAULT_PHYSICAL_BOUNDS",
    "DISTRIBUTION_FIELDS",
    "UncertainParameter",
    "check_physical_bounds",
]

#: Required and optional fields of each distribution kind, in the order of ``to_dict``.
DISTRIBUTION_FIELDS: Mapping[str, tuple[tuple[str, ...], tuple[str, ...]]] = types.MappingProxyType(
    {
        "uniform": (("lower", "upper"), ()),
        "normal": (("mean", "sd"), ()),
        "truncnormal": (("mean", "sd"), ("lower", "upper")),
        "lognormal": (("median", "sigma_log"), ()),
        "beta": (("alpha", "beta", "lower", "upper"), ()),
        "triangular": (("lower", "mode", "upper"), ()),
        "discrete": (("levels",), ("probabilities",)),
        "constant": (("value",), ()),
    }
)

#: Name rules applied by default: a parameter called ``KEY`` or ``..._KEY`` must have its
#: support inside the interval. Only rules that hold for every such name are listed: lengths,
#: torques or stiffnesses are not all signed the same way, so they are left to the study.
DEFAULT_PHYSICAL_BOUNDS: Mapping[str, tuple[float, float]] = types.MappingProxyType(
    {
        "clearance_m": (0.0, math.inf),  # a radial clearance cannot be negative
        "mu": (0.0, 1.5),  # friction coefficient; steel on steel is 0.2-0.8 (paper, Fig. 16)
        "gas_fraction": (0.0, 1.0),  # beta0 of Eq. (74) is a volume fraction
    }
)


def _err(name: str, message: str) -> ValueError:
    return ValueError(f"parameter {name!r}: {message}")


def _as_float(name: str, field_name: str, value: Any) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise _err(name, f"{field_name} must be a number, got {value!r}") from None
    if math.isnan(out):
        raise _err(name, f"{field_name} must be a number, got nan")
    return out


def _finite(name: str, field_name: str, value: float) -> None:
    if not math.isfinite(value):
        raise _err(name, f"{field_name} must be finite, got {value}")


def _finite_fields(name: str, p: Mapping[str, float], keys: Sequence[str]) -> None:
    for k in keys:
        _finite(name, k, p[k])


def _positive_fields(name: str, p: Mapping[str, float], keys: Sequence[str]) -> None:
    for k in keys:
        if not p[k] > 0:
            raise _err(name, f"{k} must be > 0, got {p[k]}")


def _lower_below_upper(name: str, p: Mapping[str, float]) -> None:
    if not p["lower"] < p["upper"]:
        raise _err(name, f"lower must be < upper, got lower={p['lower']}, upper={p['upper']}")


def _check_uniform(name: str, p: dict[str, float]) -> None:
    _finite_fields(name, p, ("lower", "upper"))
    _lower_below_upper(name, p)


def _check_normal(name: str, p: dict[str, float]) -> None:
    _finite_fields(name, p, ("mean", "sd"))
    _positive_fields(name, p, ("sd",))


def _check_truncnormal(name: str, p: dict[str, float]) -> None:
    """The parent normal, the window (infinite ends by default) and the mass inside it."""
    _check_normal(name, p)
    p.setdefault("lower", -math.inf)
    p.setdefault("upper", math.inf)
    _lower_below_upper(name, p)
    # A window many sd away from the mean has a mass that underflows: refuse it rather than
    # sample garbage.
    mass = scipy.stats.norm.cdf(p["upper"], p["mean"], p["sd"]) - scipy.stats.norm.cdf(
        p["lower"], p["mean"], p["sd"]
    )
    if not mass > 1e-12:
        raise _err(
            name,
            f"the interval [{p['lower']}, {p['upper']}] holds no probability of "
            f"Normal(mean={p['mean']}, sd={p['sd']}) (mass {mass:.3g})",
        )


def _check_lognormal(name: str, p: dict[str, float]) -> None:
    _finite_fields(name, p, ("median", "sigma_log"))
    _positive_fields(name, p, ("median", "sigma_log"))


def _check_beta(name: str, p: dict[str, float]) -> None:
    _finite_fields(name, p, ("alpha", "beta", "lower", "upper"))
    _positive_fields(name, p, ("alpha", "beta"))
    _lower_below_upper(name, p)


def _check_triangular(name: str, p: dict[str, float]) -> None:
    _finite_fields(name, p, ("lower", "mode", "upper"))
    _lower_below_upper(name, p)
    if not p["lower"] <= p["mode"] <= p["upper"]:
        raise _err(name, f"mode must lie in [lower, upper] = [{p['lower']}, {p['upper']}], got {p['mode']}")


def _check_constant(name: str, p: dict[str, float]) -> None:
    _finite_fields(name, p, ("value",))


#: The checks of each continuous (or constant) distribution's fields, in the order they run.
_CONTINUOUS_CHECKS = {
    "uniform": _check_uniform, "normal": _check_normal, "truncnormal": _check_truncnormal,
    "lognormal": _check_lognormal, "beta": _check_beta, "triangular": _check_triangular,
    "constant": _check_constant,
}


@dataclass(frozen=True)
class UncertainParameter:
    """One named uncertain input and its distribution.

    Parameters
    ----------
    name : str
        Column name in every sample table, SI unit in the name (``radial_clearance_m``).
    distribution : str
        One of ``uniform`` (lower, upper), ``normal`` (mean, sd), ``truncnormal`` (mean, sd,
        lower=-inf, upper=inf; mean and sd of the parent normal), ``lognormal`` (median,
        sigma_log: ``ln x ~ N(ln median, sigma_log)``), ``beta`` (alpha, beta, lower, upper),
        ``triangular`` (lower, mode, upper), ``discrete`` (levels, probabilities=equal),
        ``constant`` (value).
    params : Mapping
        The fields of the distribution, in the parameter's unit. Unknown fields are refused so
        that a typo (``std`` for ``sd``) does not pass silently.
    bounds : tuple of float, optional
        Physical bounds ``(lo, hi)`` of this parameter; the support must lie inside them.
    description, unit : str
        Free text; ``unit`` repeats the unit of the name for reports.

    Raises
    ------
    ValueError
        Naming the parameter and the field, e.g.
        ``parameter 'mu': sd must be > 0, got -0.1``.
    """

    name: str
    distribution: str
    params: Mapping[str, Any] = field(default_factory=dict, hash=False)
    bounds: tuple[float, float] | None = None
    description: str = ""
    unit: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"parameter name must be a non-empty string, got {self.name!r}")
        kind = self.distribution
        if kind not in DISTRIBUTION_FIELDS:
            raise _err(
                self.name,
                f"distribution must be one of {sorted(DISTRIBUTION_FIELDS)}, got {kind!r}",
            )
        object.__setattr__(self, "params", types.MappingProxyType(self._checked_params()))
        if self.bounds is not None:
            if len(self.bounds) != 2:
                raise _err(self.name, f"bounds must be (lo, hi), got {self.bounds!r}")
            lo = _as_float(self.name, "bounds[0]", self.bounds[0])
            hi = _as_float(self.name, "bounds[1]", self.bounds[1])
            if not lo < hi:
                raise _err(self.name, f"bounds must have lo < hi, got ({lo}, {hi})")
            object.__setattr__(self, "bounds", (lo, hi))
            _check_support_inside(self, (lo, hi), "its bounds")

    # -- validation -------------------------------------------------------------------------
    def _checked_params(self) -> dict[str, Any]:
        name, kind = self.name, self.distribution
        required, optional = DISTRIBUTION_FIELDS[kind]
        given = dict(self.params)
        unknown = sorted(set(given) - set(required) - set(optional))
        if unknown:
            raise _err(
                name,
                f"unknown field(s) {unknown} for a {kind} distribution; "
                f"expected {list(required) + list(optional)}",
            )
        missing = [f for f in required if f not in given]
        if missing:
            raise _err(name, f"a {kind} distribution needs field(s) {missing}")

        if kind == "discrete":
            return self._checked_discrete(given)

        p = {k: _as_float(name, k, v) for k, v in given.items()}
        _CONTINUOUS_CHECKS[kind](name, p)
        return p

    def _checked_discrete(self, given: dict[str, Any]) -> dict[str, Any]:
        name = self.name
        levels_in = given["levels"]
        if isinstance(levels_in, (str, bytes)) or not isinstance(levels_in, Sequence | np.ndarray):
            raise _err(name, f"levels must be a list of numbers, got {levels_in!r}")
        levels = tuple(_as_float(name, f"levels[{i}]", v) for i, v in enumerate(levels_in))
        if len(levels) < 1:
            raise _err(name, "levels must not be empty")
        for i, v in enumerate(levels):
            _finite(name, f"levels[{i}]", v)
        if len(set(levels)) != len(levels):
            raise _err(name, f"levels must be distinct, got {list(levels)}")
        order = np.argsort(levels)
        probs_in = given.get("probabilities")
        if probs_in is None:
            probs = tuple(1.0 / len(levels) for _ in levels)
        else:
            probs = tuple(_as_float(name, f"probabilities[{i}]", v) for i, v in enumerate(probs_in))
            if len(probs) != len(levels):
                raise _err(
                    name,
                    f"probabilities must have one entry per level ({len(levels)}), got {len(probs)}",
                )
            if any(pr < 0 for pr in probs):
                raise _err(name, f"probabilities must be >= 0, got {list(probs)}")
            if not math.isclose(sum(probs), 1.0, rel_tol=0, abs_tol=1e-9):
                raise _err(name, f"probabilities must sum to 1, got sum {sum(probs)!r}")
        # Stored sorted so that the inverse CDF is a search over increasing levels.
        return {
            "levels": tuple(levels[i] for i in order),
            "probabilities": tuple(probs[i] for i in order),
        }

    # -- properties -------------------------------------------------------------------------
    @property
    def is_constant(self) -> bool:
        """True for a ``constant`` parameter (no dimension of a design)."""
        return self.distribution == "constant"

    @property
    def support(self) -> tuple[float, float]:
        """Closed hull ``(lo, hi)`` of the support, in the parameter's unit."""
        p, kind = self.params, self.distribution
        if kind in ("uniform", "truncnormal", "beta", "triangular"):
            return (p["lower"], p["upper"])
        if kind == "normal":
            return (-math.inf, math.inf)
        if kind == "lognormal":
            return (0.0, math.inf)
        if kind == "discrete":
            return (min(p["levels"]), max(p["levels"]))
        return (p["value"], p["value"])

    def to_scipy(self):
        """The marginal as a frozen ``scipy.stats`` distribution.

        ``constant`` and ``discrete`` become ``scipy.stats.rv_discrete`` on their values.
        """
        p, kind = self.params, self.distribution
        st = scipy.stats
        if kind == "uniform":
            return st.uniform(loc=p["lower"], scale=p["upper"] - p["lower"])
        if kind == "normal":
            return st.norm(loc=p["mean"], scale=p["sd"])
        if kind == "truncnormal":
            a = (p["lower"] - p["mean"]) / p["sd"]
            b = (p["upper"] - p["mean"]) / p["sd"]
            return st.truncnorm(a, b, loc=p["mean"], scale=p["sd"])
        if kind == "lognormal":
            return st.lognorm(s=p["sigma_log"], scale=p["median"])
        if kind == "beta":
            return st.beta(p["alpha"], p["beta"], loc=p["lower"], scale=p["upper"] - p["lower"])
        if kind == "triangular":
            width = p["upper"] - p["lower"]
            return st.triang((p["mode"] - p["lower"]) / width, loc=p["lower"], scale=width)
        if kind == "discrete":
            return st.rv_discrete(values=(np.array(p["levels"]), np.array(p["probabilities"])))
        return st.rv_discrete(values=(np.array([p["value"]]), np.array([1.0])))

    def to_chaospy(self):
        """The marginal as a chaospy distribution (not for ``discrete`` or ``constant``)."""
        import chaospy

        p, kind = self.params, self.distribution
        if kind == "uniform":
            return chaospy.Uniform(p["lower"], p["upper"])
        if kind == "normal":
            return chaospy.Normal(p["mean"], p["sd"])
        if kind == "truncnormal":
            return chaospy.TruncNormal(lower=p["lower"], upper=p["upper"], mu=p["mean"], sigma=p["sd"])
        if kind == "lognormal":
            return chaospy.LogNormal(mu=math.log(p["median"]), sigma=p["sigma_log"])
        if kind == "beta":
            return chaospy.Beta(p["alpha"], p["beta"], lower=p["lower"], upper=p["upper"])
        if kind == "triangular":
            return chaospy.Triangle(p["lower"], p["mode"], p["upper"])
        raise ValueError(
            f"parameter {self.name!r}: a {kind} distribution has no chaospy counterpart here; "
            "treat it as a test-matrix factor (designs.cross_with_uncertain) or leave it out"
        )

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """Inverse CDF at probabilities ``u`` (array), in the parameter's unit."""
        u = np.asarray(u, dtype=float)
        if self.distribution == "constant":
            return np.full(u.shape, self.params["value"])
        if self.distribution == "discrete":
            # Smallest level whose CDF reaches u, as scipy's rv_discrete.ppf, but vectorised.
            cdf = np.cumsum(self.params["probabilities"])
            idx = np.searchsorted(cdf, u, side="left")
            return np.asarray(self.params["levels"])[np.minimum(idx, len(cdf) - 1)]
        return self.to_scipy().ppf(u)

    def cdf(self, x: np.ndarray) -> np.ndarray:
        """CDF at ``x``. For ``discrete`` the mid-point of the jump at each level is returned,
        so that :meth:`ppf` of it gives the level back."""
        x = np.asarray(x, dtype=float)
        if self.distribution == "discrete":
            levels = np.asarray(self.params["levels"])
            cdf = np.cumsum(self.params["probabilities"])
            idx = np.searchsorted(levels, x, side="right") - 1
            upper = np.where(idx >= 0, cdf[np.clip(idx, 0, None)], 0.0)
            exact = (idx >= 0) & np.isclose(levels[np.clip(idx, 0, None)], x)
            jump = np.asarray(self.params["probabilities"])[np.clip(idx, 0, None)]
            return np.where(exact, upper - 0.5 * jump, upper)
        if self.distribution == "constant":
            return np.where(x >= self.params["value"], 1.0, 0.0)
        return self.to_scipy().cdf(x)

    def to_dict(self) -> dict[str, Any]:
        """The TOML/JSON form ``{"distribution": ..., field: value, ...}``."""
        out: dict[str, Any] = {"distribution": self.distribution}
        for k, v in self.params.items():
            out[k] = list(v) if isinstance(v, tuple) else v
        if self.distribution == "truncnormal":
            # Infinite ends are the defaults: leave them out (TOML has inf, JSON does not).
            for k in ("lower", "upper"):
                if math.isinf(out[k]):
                    del out[k]
        if self.bounds is not None:
            out["bounds"] = list(self.bounds)
        if self.description:
            out["description"] = self.description
        if self.unit:
            out["unit"] = self.unit
        return out

    @classmethod
    def from_dict(cls, name: str, spec: Mapping[str, Any]) -> UncertainParameter:
        """Build from the TOML form ``[inputs.NAME] distribution = "..." field = value``."""
        if not isinstance(spec, Mapping):
            raise _err(name, f"expected a table of fields, got {spec!r}")
        spec = dict(spec)
        if "distribution" not in spec:
            raise _err(name, "the field 'distribution' is missing")
        kind = spec.pop("distribution")
        bounds = spec.pop("bounds", None)
        description = spec.pop("description", "")
        unit = spec.pop("unit", "")
        return cls(
            name=name,
            distribution=kind,
            params=spec,
            bounds=tuple(bounds) if bounds is not None else None,
            description=description,
            unit=unit,
        )


def _check_support_inside(
    parameter: UncertainParameter, interval: tuple[float, float], what: str
) -> None:
    lo, hi = interval
    s_lo, s_hi = parameter.support
    if s_lo < lo or s_hi > hi:
        hint = ""
        if parameter.distribution == "normal":
            hint = "; use a truncnormal (with lower/upper inside the bounds), lognormal or beta"
        raise _err(
            parameter.name,
            f"a {parameter.distribution} distribution with support [{s_lo}, {s_hi}] goes outside "
            f"{what} [{lo}, {hi}]{hint}",
        )


def check_physical_bounds(
    parameter: UncertainParameter,
    physical_bounds: Mapping[str, tuple[float, float]] = DEFAULT_PHYSICAL_BOUNDS,
) -> None:
    """Refuse a parameter whose support leaves a physical bound.

    A rule ``KEY -> (lo, hi)`` applies to a parameter named ``KEY`` or ending in ``_KEY``
    (so ``clearance_m`` covers ``radial_clearance_m``, ``mu`` covers ``turbine_mu`` but not
    ``emu``). Every matching rule must hold.

    Raises
    ------
    ValueError
        Naming the parameter, its support and the rule, e.g. a normal on a clearance.
    """
    for key, (lo, hi) in physical_bounds.items():
        if parameter.name == key or parameter.name.endswith("_" + key):
            _check_support_inside(parameter, (float(lo), float(hi)), f"the physical bounds of {key!r}")
