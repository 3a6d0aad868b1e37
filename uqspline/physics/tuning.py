"""Tuning one rig number to a stated first critical speed (how the reference rig was built).

The paper states the model's first critical speed (3268 r/min) but not the bearing stiffness that
produced it; :func:`tune_to_critical_speed` finds the value of one rig field (a dotted path, e.g.
``bearings.b1.stiffness_N_per_m``) that reproduces a target, by Brent's method on its logarithm.
"""
from __future__ import annotations

import math

from scipy.optimize import brentq

from uqspline.physics.model import build_model, prepare, rad_s_to_rpm
from uqspline.rig import Rig


def first_critical_speed_rpm(rig: Rig) -> float:
    """First critical speed (r/min) of the rig at its own operating point (couplings elastic)."""
    return float(rad_s_to_rpm(prepare(build_model(rig), reduced=False).first_critical_speed_rad_s))


def tune_to_critical_speed(rig: Rig, path: str, target_rpm: float, lower: float, upper: float, rtol: float = 1e-6) -> float:
    """Value of the rig field ``path`` in [lower, upper] that gives the target first critical speed."""
    f = lambda logv: first_critical_speed_rpm(rig.with_overrides({path: math.exp(logv)})) - target_rpm  # noqa: E731
    return math.exp(brentq(f, math.log(lower), math.log(upper), rtol=rtol))
