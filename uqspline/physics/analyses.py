"""Tables a user reads off one rig: Campbell diagram, stability against speed, Bode plot, the
unstable mode shape and the modal energy report. All return pandas DataFrames with units in the
column names (speeds in r/min at this edge, SI otherwise)."""
from __future__ import annotations

import numpy as np
import pandas as pd

from uqspline.physics.model import StabilityEvaluator, StabilityResult, mode_report, rad_s_to_rpm, rpm_to_rad_s
from uqspline.physics.rotor import lateral_dof
from uqspline.physics.stability import eigen_decomposition, log_decrement, unbalance_response, undamped_gyroscopic_frequencies


def analysis_speeds_rad_s(evaluator: StabilityEvaluator, n: int = 121) -> np.ndarray:
    lo, hi = evaluator.model.speed_range_rad_s
    return np.linspace(lo, hi, n)


def campbell_table(evaluator: StabilityEvaluator, speeds_rad_s=None, n_modes: int = 6) -> pd.DataFrame:
    """Whirl frequencies of the lowest modes against speed, with and without the damping terms.

    Columns: speed_rpm, mode (0 = lowest |frequency| of its direction), direction,
    frequency_rpm (damped system with friction, SFD), undamped_frequency_rpm (gyroscopic rotor
    only), real_part_1_per_s, log_decrement.
    """
    speeds = analysis_speeds_rad_s(evaluator) if speeds_rad_s is None else np.asarray(speeds_rad_s)
    lam = evaluator.eigenvalues(speeds)[0]
    prepared = evaluator.elastic
    # the reduced model carries the low modes exactly enough (checked in the tests) at 1/30 the cost
    und = undamped_gyroscopic_frequencies(prepared.reduced if prepared.reduced is not None else prepared.full, speeds)
    rows = []
    for i, s in enumerate(speeds):
        for direction, sign in (("forward", 1), ("backward", -1)):
            l = lam[i][np.isfinite(lam[i]) & (sign * lam[i].imag > 0)]
            l = l[np.argsort(np.abs(l.imag))][:n_modes]
            u = np.sort(np.abs(und[i][sign * und[i] > 0]))[:n_modes]
            for k in range(min(len(l), len(u))):
                rows.append({
                    "speed_rpm": float(rad_s_to_rpm(s)), "mode": k, "direction": direction,
                    "frequency_rpm": float(rad_s_to_rpm(abs(l[k].imag))),
                    "undamped_frequency_rpm": float(rad_s_to_rpm(u[k])),
                    "real_part_1_per_s": float(l[k].real), "log_decrement": float(log_decrement(l[k])),
                })
    return pd.DataFrame(rows)


def stability_table(evaluator: StabilityEvaluator, speeds_rad_s=None) -> pd.DataFrame:
    """Largest real part, smallest log decrement and the friction terms against speed."""
    speeds = analysis_speeds_rad_s(evaluator, 241) if speeds_rad_s is None else np.asarray(speeds_rad_s)
    lam = evaluator.eigenvalues(speeds)[0]
    wn = evaluator.first_critical_speed_rad_s
    cl, ca, gamma, locked = (a[0] for a in evaluator.coefficients(speeds, wn))
    out = {
        "speed_rpm": rad_s_to_rpm(speeds),
        "max_real_part_1_per_s": np.nanmax(lam.real, axis=1),
        "min_log_decrement": np.nanmin(np.where(np.isfinite(lam), log_decrement(lam), np.inf), axis=1),
    }
    for k, c in enumerate(evaluator.model.couplings):
        out[f"CL_{c.name}_N_s_per_m"] = cl[:, k]
        out[f"CA_{c.name}_N_m_s_per_rad"] = ca[:, k]
        out[f"gamma_{c.name}"] = gamma[:, k]
        out[f"locked_{c.name}"] = locked[:, k]
    return pd.DataFrame(out)


def bode_table(evaluator: StabilityEvaluator, speeds_rad_s=None, nodes: list[int] | None = None) -> pd.DataFrame:
    """Synchronous unbalance response (amplitude in m, phase in deg) at chosen nodes (default:
    the unbalance nodes, the SFD node and the coupling nodes)."""
    model = evaluator.model
    speeds = analysis_speeds_rad_s(evaluator, 241) if speeds_rad_s is None else np.asarray(speeds_rad_s)
    if nodes is None:
        nodes = sorted({i // 2 for i in np.flatnonzero(model.unbalance_kg_m)}
                       | ({model.sfd.node} if model.sfd is not None else set())
                       | {c.external_node for c in model.rotor.couplings})
    wn = evaluator.first_critical_speed_rad_s
    cl, ca, _, _ = (a[0] for a in evaluator.coefficients(speeds, wn))
    m = evaluator.elastic.matrices(evaluator.op, reduced=False)
    Q = unbalance_response(m, speeds, model.unbalance_kg_m, cl, ca)
    rows = []
    for node in nodes:
        z = Q[:, lateral_dof(node)]
        rows.append(pd.DataFrame({"speed_rpm": rad_s_to_rpm(speeds), "node": node, "node_label": model.node_labels[node],
                                  "amplitude_m": np.abs(z), "phase_deg": np.degrees(np.angle(z))}))
    return pd.concat(rows, ignore_index=True)


def mode_shape_table(evaluator: StabilityEvaluator, speed_rad_s: float) -> pd.DataFrame:
    """Lateral shape of the least stable mode at a speed (the unstable mode above the threshold),
    normalised to a unit largest amplitude, along the node positions."""
    model = evaluator.model
    wn = evaluator.first_critical_speed_rad_s
    cl, ca, _, locked = (a[0] for a in evaluator.coefficients(np.array([speed_rad_s]), wn))
    sysm = evaluator._system_for(tuple(locked[0])) if model.form.locked_coupling == "rigid" else evaluator.elastic
    m = sysm.matrices(evaluator.op, reduced=False)
    lam, shapes = eigen_decomposition(m, speed_rad_s, cl[0], ca[0])
    k = int(np.nanargmax(lam.real))
    lat = np.array([lateral_dof(i) for i in range(model.rotor.n_nodes)])
    q = shapes[lat, k]
    q = q / q[np.argmax(np.abs(q))]
    return pd.DataFrame({
        "node": np.arange(model.rotor.n_nodes), "node_label": model.node_labels,
        "position_m": np.array(model.rotor.node_positions_m),
        "shaft": [lbl.split("@")[0] for lbl in model.node_labels],
        "amplitude": np.abs(q), "real": q.real, "imag": q.imag,
        "eigenvalue_real_1_per_s": lam[k].real, "whirl_frequency_rpm": float(rad_s_to_rpm(lam[k].imag)),
        "speed_rpm": float(rad_s_to_rpm(speed_rad_s)),
    })


def modal_energy_table(evaluator: StabilityEvaluator, speed_rad_s: float | None = None, n_modes: int = 4) -> pd.DataFrame:
    """Per mode: frequency, direction, share of the strain energy in each coupling spring and
    bearing, and the modal amplitude at the SFD (relative to the mode's largest amplitude)."""
    s = evaluator.first_critical_speed_rad_s if speed_rad_s is None else speed_rad_s
    rows, _, _ = mode_report(evaluator, s, n_modes)
    df = pd.DataFrame(rows)
    df.insert(0, "frequency_rpm", rad_s_to_rpm(df.pop("frequency_rad_s")))
    df.insert(0, "speed_rpm", float(rad_s_to_rpm(s)))
    return df


def summary(result: StabilityResult, evaluator: StabilityEvaluator) -> dict:
    """The CLI's summary: JSON-ready, speeds in r/min (``threshold_speed_rpm`` None when stable)."""
    th = result.threshold_speed_rad_s
    return {
        "rig": evaluator.model.rig.name,
        "first_critical_speed_rpm": float(rad_s_to_rpm(result.first_critical_speed_rad_s)),
        "threshold_speed_rpm": None if th is None else float(rad_s_to_rpm(th)),
        "whirl_ratio": result.whirl_ratio,
        "friction_torque_ratio": float(max(result.friction_torque_ratio)) if result.friction_torque_ratio else 0.0,
        "friction_torque_ratio_per_coupling": {c.name: g for c, g in zip(evaluator.model.couplings, result.friction_torque_ratio)},
        "locked": {c.name: lk for c, lk in zip(evaluator.model.couplings, result.locked)},
        "stability_margin_log_dec": result.stability_margin_log_dec,
        "first_forward_log_dec": result.first_forward_log_dec,
        "x0_implied_eccentricity_m": {c.name: e for c, e in zip(evaluator.model.couplings, result.x0_implied_eccentricity_m)},
        "x0_amplitude_m": {c.name: x for c, x in zip(evaluator.model.couplings, result.x0_amplitude_m)},
        "status": result.status,
        "speed_range_rpm": [float(x) for x in rad_s_to_rpm(np.array(evaluator.model.speed_range_rad_s))],
        "model_form": evaluator.model.form.__dict__,
    }


__all__ = ["campbell_table", "stability_table", "bode_table", "mode_shape_table", "modal_energy_table", "summary",
           "rpm_to_rad_s"]
