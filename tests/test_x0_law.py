"""The empirical X0 law's implied values and the report's warning about them."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import uqspline
from uqspline.physics.model import RPM, build_model
from uqspline.physics.spline import eccentricity_for_slip_limit, omega_in_unit, relative_amplitude_X0
from uqspline.report.sections.x0_law import x0_law_summary, x0_law_warning

RIG = Path(__file__).parents[1] / "data" / "rigs" / "dai2023.toml"


def test_implied_eccentricity_makes_eq_72_the_slip_threshold_at_the_threshold_speed():
    """The reported eccentricity e solves rπω cos²φ Ω e / (2(1/me + 1/mi)) = 0.48 N·m at the
    threshold speed (ω = |Ω − wn|), and X0 = Ω² e √(1 − γ²)/|b − Ω²| (Eq. 71) with that e."""
    rig = uqspline.load_rig(RIG)
    out = uqspline.forward(rig, pd.DataFrame({"mu": [0.2], "torque_Nm": [0.4844]})).iloc[0]
    model = build_model(rig)
    speed = out["threshold_speed_rpm"] * RPM
    wn = out["first_critical_speed_rpm"] * RPM
    for c in model.couplings:
        omega = omega_in_unit(abs(speed - wn), model.form.omega_unit)
        e = c.pitch_radius_m * np.pi * omega * np.cos(c.pressure_angle_rad) ** 2 * speed
        e = 2 * c.reduced_inverse_mass_per_kg * c.slip_threshold_Nm / e
        assert out[f"x0_implied_eccentricity_m_{c.name}"] == pytest.approx(e, rel=1e-9)
        assert e == pytest.approx(eccentricity_for_slip_limit(c, c.slip_threshold_Nm, speed, omega))
        gamma = 0.2 * 0.4844 / c.slip_threshold_Nm
        b = c.lateral_stiffness_N_per_m * c.reduced_inverse_mass_per_kg
        x0 = speed**2 * e * np.sqrt(1 - gamma**2) / abs(b - speed**2)
        assert out[f"x0_amplitude_m_{c.name}"] == pytest.approx(x0, rel=1e-9)
        assert x0 == pytest.approx(relative_amplitude_X0(c, speed, gamma, e))


def test_the_clearance_law_reports_no_implied_values():
    rig = uqspline.load_rig(RIG).with_overrides({"model.amplitude_law": "clearance"})
    out = uqspline.forward(rig, pd.DataFrame({"mu": [0.2]}))
    assert out.filter(like="x0_").isna().all().all()


def test_the_warning_names_the_coupling_and_its_balance_grade_when_implausible():
    frame = pd.DataFrame({"x0_implied_eccentricity_m_a": [3e-3, 4e-3, 5e-3], "x0_amplitude_m_a": [2e-8] * 3,
                          "x0_implied_eccentricity_m_b": [1e-6] * 3, "x0_amplitude_m_b": [1e-6] * 3})
    speed = 6000 * RPM
    summary = x0_law_summary(frame, {"a": 5e-5, "b": 5e-5}, speed)
    assert summary.set_index("coupling").loc["a", "balance_grade_mm_s"] == pytest.approx(4e-3 * speed * 1e3)
    text = x0_law_warning(frame, {"a": 5e-5, "b": 5e-5}, speed)
    assert text is not None and "a: 4 mm" in text and "b:" not in text
    # plausible values (1 µm at 6000 r/min is G0.63, below the clearance): no warning
    assert x0_law_warning(frame.drop(columns=["x0_implied_eccentricity_m_a", "x0_amplitude_m_a"]),
                          {"a": 5e-5, "b": 5e-5}, speed) is None
