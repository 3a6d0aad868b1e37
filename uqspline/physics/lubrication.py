"""Spline lubrication: the oil flow fed to the spline teeth → the friction coefficient μ.

Dai et al. (2023) vary the spline lubrication by the oil flow to the teeth (0, 0.5, 1 and
1.5 L/min, §5) and state μ only at the two ends of their Fig. 16: about 0.8 for the dry steel
spline (0 L/min) and about 0.2 when fully lubricated (1.5 L/min). The flows in between need an
assumed curve, and that curve is itself uncertain (paper_notes §5). This module supplies it:

.. math::

    \\mu(q) = \\mu_\\mathrm{lub} + (\\mu_\\mathrm{dry} - \\mu_\\mathrm{lub})\\,
              \\frac{e^{-q/q_0} - e^{-q_\\mathrm{full}/q_0}}{1 - e^{-q_\\mathrm{full}/q_0}}
    \\quad (0 \\le q \\le q_\\mathrm{full}), \\qquad
    \\mu(q) = \\mu_\\mathrm{lub} \\quad (q > q_\\mathrm{full}).

Why this form (the reading we took):

* A saturating exponential is the usual picture of a boundary film whose coverage grows with
  the oil supply: most of the drop in friction comes with the first oil, and more oil changes
  little once the contacts are flooded.
* The plain exponential ``μ_lub + (μ_dry − μ_lub) exp(−q/q0)`` reaches μ_lub only at infinite
  flow, so its value at 1.5 L/min would move with q0. Shifting and rescaling it so that it passes
  through **both** ends the paper states (μ_dry at 0, μ_lub at ``q_full`` = 1.5 L/min, "fully
  lubricated", constant beyond) separates the parameters cleanly: μ_dry and μ_lub are the
  friction of the two states the paper measured, and the decay flow ``q0`` shapes only the
  flows in between (0.5 and 1 L/min), where the paper gives no number. That is what makes q0 a
  natural uncertain input.
* ``q0 → ∞`` gives the straight line between the two ends, ``q0 → 0`` a step to μ_lub at the
  first oil; the curve is continuous and non-increasing for every ``q0 > 0`` and
  ``μ_dry ≥ μ_lub``.

The default ``q0 = 0.5 L/min`` (a third of the full flow: 95 % of the drop would happen by
1.5 L/min on the plain exponential) gives μ ≈ 0.40 at 0.5 L/min and ≈ 0.25 at 1 L/min. It is an
assumption, not a number of the paper: make ``oil_flow_decay_L_per_min`` an uncertain input of a
study (the paper test-matrix study uses a lognormal around it).

Study inputs (names usable in ``[overrides]``, ``[inputs.NAME]`` and test matrices; see
:data:`LUBRICATION_INPUTS`): ``spline_oil_flow_L_per_min`` (q, required when any of the others is
given), ``oil_flow_decay_L_per_min`` (q0), ``mu_dry`` and ``mu_lubricated``. The study layer
turns them into the forward function's ``mu`` with :func:`friction_from_inputs` and records
both.

Examples
--------
>>> float(friction_from_oil_flow(0.0)), float(friction_from_oil_flow(1.5))
(0.8, 0.2)
>>> [round(float(m), 3) for m in friction_from_oil_flow([0.5, 1.0])]
[0.401, 0.254]
"""
from __future__ import annotations

import math
import types
from collections.abc import Mapping
from typing import Any

import numpy as np

from uqspline.physics.spline import MU_RANGE

__all__ = [
    "DEFAULT_DECAY_L_PER_MIN",
    "DRY_FRICTION",
    "FULL_LUBRICATION_FLOW_L_PER_MIN",
    "LUBRICATED_FRICTION",
    "LUBRICATION_BOUNDS",
    "LUBRICATION_INPUTS",
    "OIL_FLOW",
    "friction_from_inputs",
    "friction_from_oil_flow",
]

#: μ of the dry steel spline, 0 L/min (Fig. 16, §5).
DRY_FRICTION = 0.8
#: μ of the fully lubricated spline, 1.5 L/min (Fig. 16, §5; Table 1 is computed at it).
LUBRICATED_FRICTION = 0.2
#: The highest oil flow tested, called fully lubricated (§5), L/min.
FULL_LUBRICATION_FLOW_L_PER_MIN = 1.5
#: Assumed decay flow q0 of the curve, L/min (module docstring).
DEFAULT_DECAY_L_PER_MIN = 0.5

#: The study input that switches the curve on.
OIL_FLOW = "spline_oil_flow_L_per_min"
#: Study input name → keyword of :func:`friction_from_oil_flow`.
LUBRICATION_INPUTS: Mapping[str, str] = types.MappingProxyType(
    {
        OIL_FLOW: "flow_L_per_min",
        "oil_flow_decay_L_per_min": "decay_L_per_min",
        "mu_dry": "mu_dry",
        "mu_lubricated": "mu_lubricated",
    }
)
#: Physical bounds of the lubrication inputs (for ``InputSpace`` name rules).
LUBRICATION_BOUNDS: Mapping[str, tuple[float, float]] = types.MappingProxyType(
    {
        "L_per_min": (0.0, math.inf),  # an oil flow (or a decay flow) cannot be negative
        "mu_dry": MU_RANGE,
        "mu_lubricated": MU_RANGE,
    }
)


def _checked(name: str, value: Any, low: float, high: float, *, open_low: bool = False,
             allow_inf: bool = False) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    bad = np.isnan(arr) | (arr < low) | (arr > high)
    if open_low:
        bad |= arr <= low
    if not allow_inf:
        bad |= ~np.isfinite(arr)
    if np.any(bad):
        first = float(arr.flat[int(np.flatnonzero(bad.ravel())[0])])
        where = "" if arr.ndim == 0 else f" (element {int(np.flatnonzero(bad.ravel())[0])})"
        lo_sign = ">" if open_low else ">="
        rng = f"{lo_sign} {low}" if math.isinf(high) else f"in {'(' if open_low else '['}{low}, {high}]"
        raise ValueError(f"{name} must be {rng}, got {first!r}{where}")
    return arr


def friction_from_oil_flow(
    flow_L_per_min: Any,
    decay_L_per_min: Any = DEFAULT_DECAY_L_PER_MIN,
    mu_dry: Any = DRY_FRICTION,
    mu_lubricated: Any = LUBRICATED_FRICTION,
    full_flow_L_per_min: float = FULL_LUBRICATION_FLOW_L_PER_MIN,
) -> np.ndarray | float:
    """Friction coefficient μ of the spline teeth at an oil flow (the curve of the module docstring).

    Parameters
    ----------
    flow_L_per_min : array_like
        Oil flow to the spline q, L/min, >= 0.
    decay_L_per_min : array_like, default 0.5
        Decay flow q0, L/min, > 0 (``inf`` gives the straight line between the ends).
    mu_dry, mu_lubricated : array_like, default 0.8 and 0.2
        μ at 0 L/min and at ``full_flow_L_per_min`` (Fig. 16); in [0, 1.5] with
        ``mu_dry >= mu_lubricated`` (more oil never raises the friction).
    full_flow_L_per_min : float, default 1.5
        Flow from which the spline is fully lubricated, L/min, > 0.

    Returns
    -------
    ndarray or float
        μ, broadcast over the inputs (a float for scalar inputs). Non-increasing in the flow.

    Raises
    ------
    ValueError
        Naming the argument and the first bad value, e.g.
        ``mu_dry must be >= mu_lubricated (oil lowers friction), got mu_dry=0.1, mu_lubricated=0.2``.
    """
    q = _checked("spline_oil_flow_L_per_min", flow_L_per_min, 0.0, math.inf)
    q0 = _checked("oil_flow_decay_L_per_min", decay_L_per_min, 0.0, math.inf, open_low=True, allow_inf=True)
    dry = _checked("mu_dry", mu_dry, *MU_RANGE)
    wet = _checked("mu_lubricated", mu_lubricated, *MU_RANGE)
    q_full = float(_checked("full_flow_L_per_min", full_flow_L_per_min, 0.0, math.inf, open_low=True))
    dry, wet = np.broadcast_arrays(dry, wet)
    crossed = dry < wet
    if np.any(crossed):
        i = int(np.flatnonzero(crossed.ravel())[0])
        raise ValueError(
            f"mu_dry must be >= mu_lubricated (oil lowers friction), got mu_dry={float(dry.flat[i])!r}, "
            f"mu_lubricated={float(wet.flat[i])!r}"
        )
    qc = np.minimum(q, q_full)
    # (e^{-q/q0} - e^{-qf/q0}) / (1 - e^{-qf/q0}) written with expm1 so that it neither overflows
    # for a small q0 nor loses its digits for a large one (q0 = inf: the straight line).
    with np.errstate(divide="ignore", invalid="ignore"):
        shape = np.exp(-qc / q0) * np.expm1(-(q_full - qc) / q0) / np.expm1(-q_full / q0)
        linear = (q_full - qc) / q_full
    shape = np.where(np.isinf(q0), linear, shape)
    mu = wet + (dry - wet) * shape
    # The ends exactly (wet + (dry - wet) can miss dry by one ulp), and rounding never steps
    # outside [mu_lub, mu_dry]; both keep the curve monotone.
    mu = np.where(shape >= 1.0, dry, np.clip(mu, wet, dry))
    return float(mu) if mu.ndim == 0 else mu


def friction_from_inputs(columns: Mapping[str, Any], n: int | None = None) -> np.ndarray:
    """μ for each sample from the lubrication inputs of a study table.

    Parameters
    ----------
    columns : mapping
        Column name → values (arrays of one value per sample, or scalars); must hold
        ``spline_oil_flow_L_per_min`` and may hold ``oil_flow_decay_L_per_min``, ``mu_dry`` and
        ``mu_lubricated`` (defaults of :func:`friction_from_oil_flow` otherwise). Other columns
        are ignored.
    n : int, optional
        Number of samples to broadcast to.

    Raises
    ------
    ValueError
        When the flow is missing or a value is out of range (see :func:`friction_from_oil_flow`).
    """
    if OIL_FLOW not in columns:
        given = sorted(k for k in columns if k in LUBRICATION_INPUTS)
        raise ValueError(f"{', '.join(given) or 'the lubrication inputs'} need(s) {OIL_FLOW} as well")
    kwargs = {keyword: columns[name] for name, keyword in LUBRICATION_INPUTS.items() if name in columns}
    mu = np.asarray(friction_from_oil_flow(**kwargs), dtype=float)
    if n is not None:
        mu = np.broadcast_to(mu, (n,)).copy()
    return mu
