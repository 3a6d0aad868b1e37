"""What the empirical X0 amplitude law implies, in words a design review can weigh.

The X0 law (:func:`uqspline.physics.spline.x0_implied_state`) reproduces the paper's trends, but
the relative eccentricity of the spline halves it implies — the e that makes Eq. 72's limit the
slip threshold — is millimetres on the reference rig, and the relative amplitude X0 nanometres.
:func:`x0_law_warning` turns the per-sample outputs of ``forward`` into one sentence when those
values are implausible: the eccentricity as a balance grade G = e·Ω at the operating speed
against ISO 21940-11's grades (G0.4 to G40 for rigid rotors of machines; G2.5 for gas turbines),
and against the couplings' clearance.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np
import pandas as pd

__all__ = ["BALANCE_GRADE_LIMIT_MM_S", "x0_law_summary", "x0_law_warning"]

#: The loosest balance grade of ISO 21940-11's table for rigid rotors (mm/s): a relative
#: eccentricity whose e·Ω exceeds it is not a misalignment any machine is built with.
BALANCE_GRADE_LIMIT_MM_S = 40.0


def x0_law_summary(frame: pd.DataFrame, couplings: Mapping[str, float], speed_rad_s: float) -> pd.DataFrame:
    """Per coupling: the median implied eccentricity (m), its balance grade at ``speed_rad_s``
    (mm/s), the median X0 (m) and the clearance (m). ``couplings`` maps name → clearance (m).
    Rows only for couplings whose columns hold values (the law applies)."""
    rows = []
    for name, clearance in couplings.items():
        e_col, x_col = f"x0_implied_eccentricity_m_{name}", f"x0_amplitude_m_{name}"
        if e_col not in frame or x_col not in frame:
            continue
        e = frame[e_col].to_numpy(dtype=float)
        e = e[np.isfinite(e)]
        if not e.size:
            continue
        x0 = frame[x_col].to_numpy(dtype=float)
        x0 = x0[np.isfinite(x0)]
        med = float(np.median(e))
        rows.append({"coupling": name, "implied_eccentricity_m": med,
                     "balance_grade_mm_s": med * speed_rad_s * 1e3,
                     "x0_amplitude_m": float(np.median(x0)) if x0.size else float("nan"),
                     "clearance_m": float(clearance)})
    return pd.DataFrame(rows)


def _grade(g: float) -> str:
    """A balance grade as ISO writes it: G2.5, G40, G1690."""
    return f"{g:.0f}" if g >= 10 else f"{g:.2g}"


def x0_law_warning(frame: pd.DataFrame, couplings: Mapping[str, float], speed_rad_s: float) -> str | None:
    """One sentence when the X0 law's implied eccentricity is beyond any balance grade or the
    clearance (None when it is plausible, or the law does not apply)."""
    summary = x0_law_summary(frame, couplings, speed_rad_s)
    if summary.empty:
        return None
    bad = summary[(summary["balance_grade_mm_s"] > BALANCE_GRADE_LIMIT_MM_S)
                  | (summary["implied_eccentricity_m"] > summary["clearance_m"])]
    if bad.empty:
        return None
    parts = [f"{r.coupling}: {r.implied_eccentricity_m * 1e3:.3g} mm (balance grade G{_grade(r.balance_grade_mm_s)} at "
             f"the operating speed; clearance {r.clearance_m * 1e6:.3g} µm), X0 {r.x0_amplitude_m * 1e9:.3g} nm"
             for r in bad.itertuples()]
    return ("The empirical X0 amplitude law implies implausible values (medians over the runs): "
            + "; ".join(parts) + f". No machine is balanced worse than G{BALANCE_GRADE_LIMIT_MM_S:g} "
            "(ISO 21940-11): the law reproduces the paper's trends, not physical amplitudes, so the "
            "friction damping it gives is an empirical fit to be confirmed by test.")
