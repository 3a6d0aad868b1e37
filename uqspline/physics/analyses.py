"""Tables a user reads off one rig: Campbell diagram, stability against speed, Bode plot, the
unstable mode shape and the modal energy report. All return pandas DataFrames with units in the
column names (speeds in r/min at this edge, SI otherwise)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd

from uqspline.physics.model import (StabilityEvaluator, StabilityResult, first_forward_log_decrement, make_evaluator,
                                    prepare_systems, rad_s_to_rpm, rpm_to_rad_s)
from uqspline.physics.reduction import mode_errors
from uqspline.physics.rotor import lateral_dof
from uqspline.physics.stability import (eigen_decomposition, eigenvalues, log_decrement, strain_energy_shares, unbalance_response,
                                        undamped_gyroscopic_frequencies, undamped_matrices)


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
    reduced = evaluator.reduced and prepared.reduced is not None
    und = undamped_gyroscopic_frequencies(prepared.reduced if reduced else prepared.full, speeds)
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
        x, y = orbit_phasors(Q, node, m.real, model.rotor.n_dof)
        forward, backward = 0.5 * (x + 1j * y), 0.5 * (x - 1j * y)
        rows.append(pd.DataFrame({"speed_rpm": rad_s_to_rpm(speeds), "node": node, "node_label": model.node_labels[node],
                                  "amplitude_m": np.abs(forward) + np.abs(backward),
                                  "phase_deg": np.degrees(np.angle(forward)),
                                  "amplitude_x_m": np.abs(x), "amplitude_y_m": np.abs(y)}))
    return pd.concat(rows, ignore_index=True)


def orbit_phasors(q: np.ndarray, node: int, real: bool, n_dof: int) -> tuple[np.ndarray, np.ndarray]:
    """Phasors X, Y of a node's x and y motion, x(t) = Re(X e^{st}), from nodal amplitudes ``q``
    (last axis the nodal coordinates): complex coordinates w = X e^{st} give X = w, Y = −iw; real
    ones hold X in the first ``n_dof`` coordinates and Y in the next. The orbit is the sum of a
    forward circle (X + iY)/2 and a backward one (X − iY)/2; its major semi-axis is the sum of
    their radii."""
    i = lateral_dof(node)
    if real:
        return q[..., i], q[..., n_dof + i]
    return q[..., i], -1j * q[..., i]


def _lateral_amplitudes(q: np.ndarray, real: bool, n_nodes: int, n_dof: int) -> tuple[np.ndarray, np.ndarray]:
    """Per node: the forward circular component (X + iY)/2 and the orbit's major semi-axis."""
    x, y = (np.array(v) for v in zip(*(orbit_phasors(q, i, real, n_dof) for i in range(n_nodes))))
    forward, backward = 0.5 * (x + 1j * y), 0.5 * (x - 1j * y)
    return forward, np.abs(forward) + np.abs(backward)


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
    forward, major = _lateral_amplitudes(shapes[:, k], m.real, model.rotor.n_nodes, model.rotor.n_dof)
    top = int(np.argmax(major))
    scale = major[top] * (forward[top] / abs(forward[top]) if abs(forward[top]) > 0 else 1.0)
    q = forward / scale
    return pd.DataFrame({
        "node": np.arange(model.rotor.n_nodes), "node_label": model.node_labels,
        "position_m": np.array(model.rotor.node_positions_m),
        "shaft": [lbl.split("@")[0] for lbl in model.node_labels],
        "amplitude": major / major[top], "real": q.real, "imag": q.imag,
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


def mode_report(evaluator: StabilityEvaluator, speed_rad_s: float, n_modes: int = 6):
    """The lowest forward and backward whirl modes of the undamped gyroscopic rotor (couplings
    elastic, no friction or SFD terms) at one speed: frequency, direction, the share of the
    mode's strain energy in each coupling spring (KL, KA) and in each bearing (its isotropic
    reference stiffness, over qᴴKq of the assembled matrices: on anisotropic or tabulated
    supports the shares are those of the reference rotor), and the modal amplitude at the SFD
    relative to the largest lateral amplitude of the mode.

    Returns a DataFrame-ready list of dicts (ascending |frequency|) and the nodal mode shapes.
    """
    model = evaluator.model
    full = evaluator.elastic.full
    z = np.zeros((1, len(model.couplings)))
    undamped = undamped_matrices(full)
    lam, shapes = eigen_decomposition(undamped, speed_rad_s, z, z)
    order = np.argsort(np.abs(lam.imag))[: 2 * n_modes]
    lam, shapes = lam[order], shapes[:, order]
    shares = strain_energy_shares(undamped, shapes, full)
    total = np.real(np.einsum("im,ij,jm->m", shapes.conj(), full.stiffness, shapes))
    n_dof = model.rotor.n_dof
    rows = []
    for j in range(shapes.shape[1]):
        q = shapes[:, j]
        amp = _lateral_amplitudes(q, full.real, model.rotor.n_nodes, n_dof)[1]
        row = {
            "frequency_rad_s": float(abs(lam[j].imag)),
            "direction": "forward" if lam[j].imag > 0 else "backward",
        }
        for k, c in enumerate(model.couplings):
            row[f"strain_energy_share_{c.name}_lateral"] = float(shares[k, 0, j])
            row[f"strain_energy_share_{c.name}_angular"] = float(shares[k, 1, j])
        for b in model.rotor.bearings:  # its isotropic reference stiffness (physics.supports)
            x, y = orbit_phasors(q, b.node, full.real, n_dof)
            energy = abs(x) ** 2 + abs(y) ** 2 if full.real else abs(x) ** 2
            row[f"strain_energy_share_bearing_{b.name}"] = float(b.stiffness_N_per_m * energy / total[j])
        if model.sfd is not None:
            row["sfd_relative_amplitude"] = float(amp[model.sfd.node] / amp.max()) if amp.max() > 0 else 0.0
        rows.append(row)
    return rows, shapes, lam


def reduction_table(model, speeds_rad_s=None) -> pd.DataFrame:
    """The reduced model ``forward`` solves (:func:`uqspline.physics.model.prepare_systems`,
    enriched to the rig's ``reduction_tolerance``) against the full model, per mode, at the rig's
    own operating point: every watched full-model mode (underdamped, whirling up to twice the top
    of the range) at each speed, with the nearest reduced-model eigenvalue and their relative
    distance. Columns: speed_rpm, mode (ascending |frequency|), direction, frequency_rpm and
    log_decrement of the full model, reduced_frequency_rpm, reduced_log_decrement,
    relative_error, reduced_dof, full_dof."""
    systems = prepare_systems(model, True)
    check = next(iter(systems.values())).check
    reduced = make_evaluator(model, None, True, systems)
    speeds = analysis_speeds_rad_s(reduced, 13) if speeds_rad_s is None else np.asarray(speeds_rad_s, dtype=float)
    lam_r, lam_f = reduced.eigenvalues(speeds)[0], replace(reduced, reduced=False).eigenvalues(speeds)[0]
    rows = []
    for s, lf, lr in zip(speeds, lam_f, lam_r):
        watched, matched, err = mode_errors(lf, lr, 2 * model.speed_range_rad_s[1])
        for k, j in enumerate(np.argsort(np.abs(watched.imag))):
            near = matched[j]
            rows.append({"speed_rpm": float(rad_s_to_rpm(s)), "mode": k,
                         "direction": "forward" if watched[j].imag > 0 else "backward",
                         "frequency_rpm": float(rad_s_to_rpm(abs(watched[j].imag))),
                         "log_decrement": float(log_decrement(watched[j])),
                         "reduced_frequency_rpm": float(rad_s_to_rpm(abs(np.imag(near)))),
                         "reduced_log_decrement": float(log_decrement(near)), "relative_error": float(err[j]),
                         "reduced_dof": check.model_dof, "full_dof": check.full_dof})
    return pd.DataFrame(rows)


def midspan_node(model) -> int:
    """Where API 684 level I puts the cross-coupling: at the heaviest disk when it overhangs the
    outermost bearings (an overhung impeller or disk), else the node nearest midway between them."""
    z = np.array(model.rotor.node_positions_m)
    ends = [z[b.node] for b in model.rotor.bearings]
    lo, hi = min(ends), max(ends)
    disks = [d for d in model.rotor.disks if d.mass_kg > 0]
    if disks:
        heavy = max(disks, key=lambda d: d.mass_kg)
        if not lo - 1e-9 <= z[heavy.node] <= hi + 1e-9:
            return heavy.node
    return int(np.argmin(np.abs(z - 0.5 * (lo + hi))))


def level_one_table(evaluator: StabilityEvaluator, node: int | None = None, speed_rad_s: float | None = None,
                    n_points: int = 21) -> tuple[pd.DataFrame, float]:
    """API 684 level-I style screening: the log decrement of the first forward mode at the
    maximum operating speed (default) against a cross-coupled stiffness kxy = −kyx = Q added at
    ``node`` (default :func:`midspan_node`: midspan, or the overhung disk), on the full model at the evaluator's first operating
    point. Q runs from 0 to twice the smallest Q found to drive the log decrement through zero
    (doubling from 1 kN/m; up to 1e10 N/m); returns the table (Q_N_per_m, log_decrement) and
    that Q0 (N/m, brentq to 1e-6 relative; 0 when the mode is not stable without Q, NaN when
    even 1e10 N/m leaves it stable)."""
    from scipy.optimize import brentq

    model = evaluator.model
    speed = model.max_operating_speed_rad_s if speed_rad_s is None else float(speed_rad_s)
    node = midspan_node(model) if node is None else node
    m = evaluator.elastic.matrices(evaluator.op, reduced=False)
    cl, ca, _, _ = (a[0] for a in evaluator.coefficients(np.array([speed]), evaluator.first_critical_speed_rad_s))
    T = m.transform
    half = T.shape[0] // 2 if m.real else T.shape[0]
    P = sum(np.outer(T[i], T[i]) for i in ([lateral_dof(node), half + lateral_dof(node)] if m.real else [lateral_dof(node)]))

    def delta(q: float) -> float:
        lam = eigenvalues(replace(m, cross_coupling=m.cross_coupling + q * P), np.array([speed]), cl, ca)
        return float(first_forward_log_decrement(lam)[0])

    q_hi = 1e3
    while delta(q_hi) > 0 and q_hi < 1e10:
        q_hi *= 2
    d0, d_hi = delta(0.0), delta(q_hi)
    if d0 <= 0:  # unstable (or neutral) without any added Q
        q0 = 0.0
    else:
        q0 = float(brentq(delta, 0.0, q_hi, xtol=1e-6 * q_hi)) if d_hi <= 0 else float("nan")
    qs = np.linspace(0.0, 2 * (q0 if np.isfinite(q0) else q_hi), n_points)
    return pd.DataFrame({"Q_N_per_m": qs, "log_decrement": [delta(q) for q in qs], "node": node,
                         "node_label": model.node_labels[node], "speed_rpm": float(rad_s_to_rpm(speed))}), q0


def _model_words(evaluator: StabilityEvaluator) -> str:
    m = evaluator.elastic.reduced if evaluator.reduced and evaluator.elastic.reduced is not None else evaluator.elastic.full
    coords = "real coordinates (x, y, two tilts per node)" if m.real else "complex coordinates"
    order = "reduced" if evaluator.reduced and evaluator.elastic.reduced is not None else "full order"
    return f"{order}, {m.n} {coords}"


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
        "model": _model_words(evaluator),
        "speed_range_rpm": [float(x) for x in rad_s_to_rpm(np.array(evaluator.model.speed_range_rad_s))],
        "model_form": evaluator.model.form.__dict__,
    }


__all__ = ["campbell_table", "stability_table", "bode_table", "mode_shape_table", "modal_energy_table", "summary",
           "reduction_table", "level_one_table", "midspan_node", "orbit_phasors", "rpm_to_rad_s"]
