"""The reference rig (data/rigs/dai2023.toml) against the paper's stated numbers and trends.

Most of these are consistency checks: they hold because a rig value was tuned to the paper (the
first critical speed through bearing b1, Table 1's damping through the clearances, the polar
inertia through the disks) or by the model's construction (friction is the only destabilising
force; the constant slip criterion locks the coupling where μT/0.48 ≥ 1). The trends with
external damping (Figs. 10b, 11b) are the predictions; each docstring says which it is.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from uqspline.physics.model import OperatingPoint, analyze, build_model, make_evaluator, rad_s_to_rpm
from uqspline.paper_data import load_coupling_coefficients
from uqspline.rig import load_rig
from uqspline.physics.spline import ModelForm, angular_amplitude, coulomb_angular_damping, coulomb_lateral_damping, lateral_amplitude

RIG = Path(__file__).parents[1] / "data" / "rigs" / "dai2023.toml"
PAPER_CRITICAL_RPM = 3268.0


@pytest.fixture(scope="module")
def model():
    return build_model(load_rig(RIG))


@pytest.fixture(scope="module")
def evaluator(model):
    return make_evaluator(model)


def run(model, evaluator, mu=0.2, torque=0.4844, sfd=0.0):
    op = OperatingPoint(mu, torque, tuple(c.clearance_m for c in model.couplings), sfd)
    ev = make_evaluator(model, op, systems=evaluator.systems)
    return analyze(ev)


def threshold_rpm(result):
    assert result.threshold_speed_rad_s is not None, result.status
    return float(rad_s_to_rpm(result.threshold_speed_rad_s))


def table1():
    df = load_coupling_coefficients()
    return df[df["table"] == "Table 1"]


def test_first_critical_speed_is_the_tuned_3268_rpm(evaluator):
    """Consistency check: bearing b1's stiffness is tuned so that the first critical speed is
    3268 r/min (§3.1); this checks the tuned value survives in the rig file (within 0.5 %)."""
    wn = float(rad_s_to_rpm(evaluator.first_critical_speed_rad_s))
    assert abs(wn - PAPER_CRITICAL_RPM) / PAPER_CRITICAL_RPM < 0.005


# Table 1's KL, KA from the rig's tooth geometry: within 1.3 % (turbine end) and 0.1 % (output end),
# data/rigs/dai2023.toml [assumptions]; one tooth more or fewer moves them by 3.5 % or more.
TABLE1_STIFFNESS_TOLERANCE = {"turbine": 0.013, "output": 0.001}


def test_table1_stiffness_reproduced_through_tooth_method(model):
    """Consistency check of the reconstruction: the rig's tooth counts and module were chosen to
    give Table 1's KL and KA; this checks the assembled couplings carry them within the documented
    tolerance, tight enough to reject one tooth more or fewer (tests/test_tooth.py)."""
    df = table1()
    for cpl, end in zip(model.couplings, ("turbine", "output")):
        rows = df[df["coupling_end"] == end]
        kl = float(rows[rows["symbol"] == "KL"]["value"].iloc[0])
        ka = float(rows[rows["symbol"] == "KA"]["value"].iloc[0])
        tol = TABLE1_STIFFNESS_TOLERANCE[end]
        assert cpl.lateral_stiffness_N_per_m == pytest.approx(kl, rel=tol)
        assert cpl.angular_stiffness_N_m_per_rad == pytest.approx(ka, rel=tol)


def test_table1_damping_reproduced_from_eqs_26_31(model):
    """Consistency check: the clearances were set so that Eq. 26 gives Table 1's CL·ω (per unit
    μ, at T = 0.4844 N·m), and l = b so that CA·ω follows; this checks both within 0.2 % (the
    clearances are given to three digits)."""
    df = table1()
    torque = 0.4844
    for cpl, end in zip(model.couplings, ("turbine", "output")):
        rows = df[df["coupling_end"] == end]
        cl_paper = float(rows[rows["symbol"] == "CL"]["value"].iloc[0])
        ca_paper = float(rows[rows["symbol"] == "CA"]["value"].iloc[0])
        d0 = lateral_amplitude(cpl, torque)
        a0 = angular_amplitude(cpl, torque)
        cl = coulomb_lateral_damping(1.0, torque, cpl.pitch_radius_m, cpl.pressure_angle_rad, 1.0, d0)
        ca = coulomb_angular_damping(1.0, torque, cpl.face_width_m, cpl.pitch_radius_m, cpl.pressure_angle_rad, 1.0, a0)
        assert cl == pytest.approx(cl_paper, rel=0.002)
        assert ca == pytest.approx(ca_paper, rel=0.002)


def test_total_polar_inertia_close_to_torque_over_acceleration(model):
    """Consistency check: the disks were sized so that Jp ≈ 0.4844 N·m / 7.85 rad/s² = 0.0617 kg·m²
    (§3.1); this checks the rotor's polar inertia within 6 %."""
    jp = sum(d.polar_inertia_kg_m2 for d in model.rotor.disks)
    jp += sum(b.density_kg_per_m3 * 2 * b.second_moment_m4 * b.length_m for b in model.rotor.beams)
    assert jp == pytest.approx(0.4844 / 7.85, rel=0.06)


def test_friction_is_what_destabilises(model, evaluator):
    """By construction friction is the only destabilising force: with μ = 0.2 and no SFD damping
    the threshold lies within 1 % above wn, and with μ = 0 the rotor is stable in the range."""
    wn = float(rad_s_to_rpm(evaluator.first_critical_speed_rad_s))
    with_friction = run(model, evaluator, mu=0.2, sfd=0.0)
    assert with_friction.status == "ok"
    assert wn < threshold_rpm(with_friction) < wn * 1.01
    without = run(model, evaluator, mu=0.0, sfd=0.0)
    assert without.status == "stable_in_range"
    assert without.threshold_speed_rad_s is None


def test_first_critical_speed_unchanged_by_mu_and_sfd(model, evaluator):
    """By construction (the critical speed comes from the undamped rotor without friction): μ and
    the SFD damping move it by less than 0.5 %."""
    base = run(model, evaluator).first_critical_speed_rad_s
    for mu, sfd in ((0.0, 0.0), (0.8, 0.0), (0.2, 50.0), (0.4, 500.0)):
        wn = run(model, evaluator, mu=mu, sfd=sfd).first_critical_speed_rad_s
        assert abs(wn - base) / base < 0.005


def test_threshold_without_external_damping_independent_of_mu_and_torque(model, evaluator):
    """By construction (no stationary damping: the onset is at wn): without SFD damping the
    threshold varies by less than 0.5 % of wn over μ = 0.1-0.4 and T = 0.48-2 N·m (Figs. 10a, 11a).
    The paper's bearings carry no damping, so the rig's small bearing damping is removed here."""
    undamped = build_model(load_rig(RIG).with_overrides({f"bearings.{b}.damping_N_s_per_m": 0.0 for b in ("b2", "b3", "b4")}))
    ev = make_evaluator(undamped)
    ths = [threshold_rpm(run(undamped, ev, mu=mu, torque=t, sfd=0.0))
           for mu, t in ((0.1, 0.4844), (0.2, 0.4844), (0.4, 0.4844), (0.2, 1.0), (0.2, 2.0))]
    assert max(ths) - min(ths) < 0.005 * PAPER_CRITICAL_RPM


def test_threshold_decreases_with_mu_when_externally_damped(model, evaluator):
    """Prediction (Fig. 10b trend): with 2 N·s/m of SFD damping the threshold falls strictly as μ
    goes 0.1 → 0.2 → 0.4."""
    ths = [threshold_rpm(run(model, evaluator, mu=mu, sfd=2.0)) for mu in (0.1, 0.2, 0.4)]
    assert ths[0] > ths[1] > ths[2]


def test_threshold_decreases_with_torque_while_slipping(model, evaluator):
    """Prediction (Fig. 11b trend): with 2 N·s/m of SFD damping the threshold falls strictly as T
    goes 0.4844 → 1 → 2 N·m while the coupling slips."""
    ths = [threshold_rpm(run(model, evaluator, mu=0.2, torque=t, sfd=2.0)) for t in (0.4844, 1.0, 2.0)]
    assert ths[0] > ths[1] > ths[2]


def test_stable_until_mu_exceeds_a_value_growing_with_damping(model, evaluator):
    """Fig. 10(b), structural: with external damping the rotor is stable until μ exceeds a value,
    and that value is larger at 12 than at 3 N·s/m (and finite)."""
    def onset_mu(sfd):
        mus = np.linspace(0.005, 0.3, 60)
        for mu in mus:
            if run(model, evaluator, mu=mu, sfd=sfd).status == "ok":
                return mu
        return math.inf

    low, high = onset_mu(3.0), onset_mu(12.0)
    assert low < high < math.inf


def test_friction_torque_ratio_and_locking_at_table4_torques(model, evaluator):
    """Consistency check (the arithmetic γ = μT/0.48): at μ = 0.2 the coupling slips (γ < 1) at
    0.4844 and 1 N·m and is locked, status "locked", at 3, 5 and 8 N·m (Table 4)."""
    for t in (0.4844, 1.0):
        r = run(model, evaluator, mu=0.2, torque=t, sfd=2.0)
        assert max(r.friction_torque_ratio) < 1
        assert r.status == "ok"
    for t in (3.0, 5.0, 8.0):
        r = run(model, evaluator, mu=0.2, torque=t, sfd=2.0)
        assert min(r.friction_torque_ratio) > 1
        assert r.status == "locked" and all(r.locked)


def test_reference_rig_uses_documented_model_form(model):
    """The rig file's model-form options are those docs/reproduction.md chooses, and its tuned or
    assumed values are listed in [assumptions]."""
    assert model.form == ModelForm(damping_law="coulomb", amplitude_law="X0", slip_criterion="constant",
                                   omega_reference="first_critical", omega_unit="rad/s", locked_coupling="elastic",
                                   omega_floor_rad_s=0.1, gamma_max=0.999)
    assumptions = model.rig.data["assumptions"]
    for key in ("bearings.b1.stiffness_N_per_m", "sfd", "couplings.turbine_end.tooth", "disks.turbine_disk"):
        assert key in assumptions
