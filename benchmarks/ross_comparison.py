"""ROSS comparison of the rotor without splines (a benchmark: prints figures, asserts nothing).

    python benchmarks/ross_comparison.py [rig.toml]      # needs the bench extra (ROSS 2.3)

ROSS (``ross-rotordynamics``) has no rotating damping and no node-to-node tilt coupling, so it can
only check the rotor *without* the friction terms of Dai et al. (2023): the rig with every spline
coupling made a rigid joint (``model.locked_coupling = "rigid"``, the internal-spline node merged
into the external-spline node, Eqs. 35–58 without Eqs. 26–34). The SFD is a fixed viscous damper
(``SFD_DAMPING_N_S_PER_M`` in both codes, a ROSS ``BearingElement`` cxx = cyy at its node).

Figures (``compare_with_ross``):

* first critical speed (forward whirl crossing of 1×): uqspline full and reduced order against
  ROSS (the crossing of ROSS's forward ``wd`` located by ``brentq`` over ``run_modal``, and ROSS's
  own ``run_critical_speed``);
* the lowest natural frequencies at rest and at the top speed of the rig;
* the time of a 50-speed Campbell diagram: uqspline ``undamped_gyroscopic_frequencies`` (full and
  reduced) against ROSS ``run_campbell``;
* the time of a threshold-speed search with a destabilising cross-coupled stiffness Q at the
  first coupling's node (uqspline: a ``[cross_couplings]`` table, kxy = −kyx = q; ROSS: a
  ``BearingElement`` with kxy = Q, kyx = −Q). Both codes scan uqspline's speed grid and refine the
  first sign change to the rig's ``threshold_tolerance_rpm`` (uqspline: ``find_threshold``,
  Illinois; ROSS: ``scipy.optimize.brentq`` over ``run_modal``).

The threshold criterion is the sign of the log decrement of the *first forward whirl mode*
(uqspline's ``first_forward_log_decrement``, ROSS's ``log_dec`` of its first ``Forward`` mode), not
the largest real part over all modes: a speed-independent Q with a single damper destabilises, at
every speed, the modes that barely move the damper (on the reference rig the third forward mode,
and the high-frequency shaft modes of the full-order model at a few tens of N/m), and their
neutral Q grows with speed. On the reference rig we found no constant Q with an all-modes onset
inside the speed range (with the Q used here ``analyze`` reports the bottom of the range). The
first forward mode's neutral Q falls slowly with speed (its frequency rises by 2 % up to 6000
r/min, but the gyroscopic moments move its shape away from the damper, towards the Q node), so Q
is chosen as that mode's neutral Q at mid-range and its onset falls inside the range. This is a
code-against-code check of one tracked mode, not a stability statement about the rig.

Modelling differences (uqspline against ROSS 2.3):

* both: Timoshenko beams (Nelson 1980 form) with rotary inertia and gyroscopic moments, Cowper's
  shear coefficient of a hollow circle (ROSS ``shear_method_calc="cowper"`` is the same formula;
  checked per element below), G = E / (2(1 + ν)); rigid disks (m, Id, Ip); isotropic bearings;
  lumped SFD damping. The assembled lateral M and K agree to rounding (checked below).
* uqspline writes the isotropic rotor in complex coordinates (2 complex DOFs per node); ROSS uses 6
  real DOFs per node (x, y, z, α, β, θ). ROSS's axial and torsional DOFs are decoupled from bending
  for cylindrical elements without axial load; they add rigid-body modes (filtered by ROSS) and
  torsional modes (whirl ``None``, excluded from the frequency comparison here).
* ROSS reports damped frequencies ``wd``; uqspline's Campbell diagram and first critical speed are
  of the undamped gyroscopic rotor. With 20 N·s/m at the SFD the first mode's ζ ≈ 0.004 shifts wd
  by ζ²/2 ≈ 1e-5 relative; the damped uqspline frequencies are printed too and agree to rounding.
* ROSS ``run_modal`` (default ``sparse=True``) computes the lowest eigenvalues by ARPACK and builds
  mode-shape objects for them; uqspline computes every eigenvalue of the full or reduced state
  matrix at a batch of speeds in one call. ``run_modal`` is ``lru_cache``-d per speed: its cache is
  cleared before every timed ROSS repetition.
* Timings are CPU-time medians (with min–max) of interleaved runs — each round runs uqspline full,
  uqspline reduced and ROSS once, so a change of the shared machine's load hits all alike — on one
  BLAS thread (``threadpoolctl``), printed with the load average. The fair ratio is full-order
  uqspline against ROSS (same finite-element rotor, same grid, same tolerance); the reduced
  model (the converged basis ``forward`` solves) is printed beside it with its own difference
  from ROSS, and its ratio counts as like-for-like only when that difference is within the
  tolerance (the line says which). Model building (uqspline
  ``prepare``, ROSS ``Rotor``) and ROSS's import (about 5 s) are outside the timed searches and
  reported separately.
"""
from __future__ import annotations

import argparse
import contextlib
import copy
import math
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "data" / "rigs" / "dai2023.toml"
INSTALL_HINT = "install the bench extra: pip install -e '.[bench]'"

SFD_DAMPING_N_S_PER_M = 20.0  # fixed SFD damping in both codes (the short-bearing model is ours only)
CAMPBELL_SPEEDS = 50
N_FREQUENCIES = 4  # lateral mode pairs compared at rest and at the top speed
ROSS_NUM_MODES = 2 * (2 * N_FREQUENCIES + 2)  # room for the torsional mode among the lowest ones


# --- ROSS import ------------------------------------------------------------------------------

@contextlib.contextmanager
def _quiet_fds():
    """Silence file descriptors 1 and 2: ROSS's import chain prints a REFPROP notice from C code."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, null):
            os.close(fd)


def import_ross():
    """Import ROSS quietly; returns (module, import time in s). Raises ImportError with the hint."""
    t = time.perf_counter()
    try:
        with _quiet_fds():
            import ross
    except ImportError as exc:
        raise ImportError(f"ROSS is not installed ({exc}); {INSTALL_HINT}") from exc
    return ross, time.perf_counter() - t


# --- the rotor without splines in uqspline ---------------------------------------------------

def rotor_without_splines_rig(rig, q_N_per_m: float | None = None):
    """The rig with every coupling a rigid joint, the SFD a fixed damper and, optionally, a
    cross-coupled stiffness q at the first coupling's external-spline node.

    The couplings are made to stick at every speed (γ = μT / slip threshold = 10 ≥ 1 under the
    ``constant`` slip criterion) so that ``locked_coupling = "rigid"`` merges their nodes; their
    friction terms are then zero (a locked coupling has none).
    """
    from uqspline.rig import Rig

    data = copy.deepcopy(rig.data)
    model = data.setdefault("model", {})
    model["locked_coupling"] = "rigid"
    model["slip_criterion"] = "constant"
    op = data["operating"]
    op["friction_coefficient"] = 1.0
    op["torque_Nm"] = 10.0 * max(c.get("slip_threshold_Nm", 0.48) for c in data["couplings"].values())
    if "sfd" in data:
        data["sfd"]["damping_N_s_per_m"] = SFD_DAMPING_N_S_PER_M
    data.pop("cross_couplings", None)
    if q_N_per_m is not None:
        first = next(iter(data["couplings"].values()))["external"]
        data["cross_couplings"] = {"benchmark_q": {"shaft": first["shaft"], "at_m": first["at_m"], "q_N_per_m": float(q_N_per_m)}}
    return Rig(data, rig.path)


def uqspline_systems(model):
    """The prepared systems of the rotor without splines (all couplings rigid), full and reduced,
    plus the all-elastic one that an evaluator needs as its key (it is never used here). The
    reduced ones are the basis ``forward`` would solve: enriched until it has converged at the
    rig's operating point (``prepare_systems``), its cross-coupled stiffness included."""
    from uqspline.physics.model import prepare, prepare_systems

    nc = len(model.couplings)
    full = {(False,) * nc: prepare(model, reduced=False), (True,) * nc: prepare(model, (True,) * nc, reduced=False)}
    return {False: full, True: prepare_systems(model, True)}


def rigid_system(systems, reduced: bool):
    nc = len(next(iter(systems[reduced])))
    return systems[reduced][(True,) * nc]


def evaluator(model, systems, reduced: bool, op=None):
    """A StabilityEvaluator of the rotor without splines; checks that every coupling is locked."""
    from uqspline.physics.model import make_evaluator

    ev = make_evaluator(model, op, reduced=reduced, systems=systems[reduced])
    lo, hi = model.speed_range_rad_s
    _, _, _, locked = ev.coefficients(np.linspace(lo, hi, 7), ev.first_critical_speed_rad_s)
    if not locked.all():
        raise RuntimeError("the couplings of the rotor without splines must stick at every speed")
    return ev


# --- the same rotor in ROSS ------------------------------------------------------------------

def ross_rotor(rs, model, q_N_per_m: float = 0.0, q_node: int | None = None):
    """The ROSS rotor equivalent to the uqspline rotor without splines.

    Coupling node pairs are merged (internal into external), the beams must then form one shaft
    line; disks (spline halves included) keep their mass and inertias; the bearings, the SFD and
    the cross-coupled stiffness become one ``BearingElement`` per node (kxx = kyy, cxx = cyy,
    kxy = q, kyx = −q: ROSS's force is −K q, so Fx = −q y, Fy = +q x as in uqspline).

    Returns (rotor, info) with info: node map, largest relative differences of κ and Φ.
    """
    r = model.rotor
    parent = list(range(r.n_nodes))
    for link in r.couplings:
        parent[link.internal_node] = link.external_node

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    pos = r.node_positions_m
    roots = sorted({root(i) for i in range(r.n_nodes)}, key=lambda i: pos[i])
    ross_node = {i: roots.index(root(i)) for i in range(r.n_nodes)}
    beams = sorted(r.beams, key=lambda b: pos[b.node])
    materials, shaft = {}, []
    kappa_diff = phi_diff = 0.0
    for k, b in enumerate(beams):
        if (ross_node[b.node], ross_node[b.node + 1]) != (k, k + 1):
            raise ValueError(f"beam at {pos[b.node]:.4f} m does not continue a single shaft line after merging the couplings")
        key = (b.density_kg_per_m3, b.youngs_modulus_Pa, b.shear_modulus_Pa)
        if key not in materials:
            materials[key] = rs.Material(name=f"uqspline_material_{len(materials)}", rho=key[0], E=key[1], G_s=key[2])
        el = rs.ShaftElement(L=b.length_m, idl=b.inner_diameter_m, odl=b.outer_diameter_m, material=materials[key], n=k,
                             shear_effects=True, rotary_inertia=True, gyroscopic=True, shear_method_calc="cowper")
        kappa_diff = max(kappa_diff, abs(el.kappa / b.shear_coefficient - 1))
        phi_diff = max(phi_diff, abs(el.phi / b.shear_parameter - 1))
        shaft.append(el)
    disks = [rs.DiskElement(n=ross_node[d.node], m=d.mass_kg, Id=d.diametral_inertia_kg_m2, Ip=d.polar_inertia_kg_m2,
                            tag=(d.name or f"disk_{i}").replace(".", "_")) for i, d in enumerate(r.disks)]
    ground: dict[int, list[float]] = {}  # ROSS node -> [k, c, q]
    for b in r.bearings:
        if b.angular_stiffness_N_m_per_rad:
            raise ValueError(f"bearing {b.name!r} has angular_stiffness_N_m_per_rad = {b.angular_stiffness_N_m_per_rad}: "
                             "ROSS's BearingElement has no tilt stiffness")
        g = ground.setdefault(ross_node[b.node], [0.0, 0.0, 0.0])
        g[0] += b.stiffness_N_per_m
        g[1] += b.damping_N_s_per_m
    if model.sfd is not None:
        ground.setdefault(ross_node[model.sfd.node], [0.0, 0.0, 0.0])[1] += SFD_DAMPING_N_S_PER_M
    if q_N_per_m:
        ground.setdefault(ross_node[q_node], [0.0, 0.0, 0.0])[2] += q_N_per_m
    bearings = [rs.BearingElement(n=n, kxx=k, cxx=c, kxy=q, kyx=-q, tag=f"ground_{n}")
                for n, (k, c, q) in sorted(ground.items())]
    rotor = rs.Rotor(shaft, disks, bearings)
    return rotor, {"node_map": ross_node, "kappa_max_rel_diff": kappa_diff, "phi_max_rel_diff": phi_diff}


def ross_index_of(matrices, node_map) -> np.ndarray:
    """ROSS DOF of each uqspline coordinate of a (merged) full-order system: its bending plane
    x–β, i.e. the real parts of w = x + iy and ψ = θy − iθx (ROSS: 6 DOFs x, y, z, α, β, θ)."""
    from uqspline.physics.rotor import DOF_PER_NODE

    nodal = np.argmax(matrices.transform, axis=0)  # one nodal DOF each coordinate stands for
    node, kind = np.divmod(nodal, DOF_PER_NODE)
    return np.array([6 * node_map[int(n)] + (4 if k else 0) for n, k in zip(node, kind)])


def assembled_differences(rotor, matrices, node_map) -> tuple[float, float]:
    """Largest relative differences of the assembled mass and stiffness matrices (ROSS's x–β
    plane against uqspline's real symmetric blocks)."""
    idx = np.ix_(*(2 * (ross_index_of(matrices, node_map),)))
    dm = np.abs(rotor.M()[idx] - matrices.mass).max() / np.abs(matrices.mass).max()
    dk = np.abs(rotor.K(0.0)[idx] - matrices.stiffness).max() / np.abs(matrices.stiffness).max()
    return float(dm), float(dk)


def _ross_lateral(modal):
    """(wd, whirl) of the lateral modes of a ROSS ModalResults, ascending wd."""
    whirl = np.asarray(modal.whirl_direction())
    lateral = whirl != "None"
    return np.asarray(modal.wd)[lateral], whirl[lateral], np.asarray(modal.log_dec)[lateral]


def ross_first_forward(rotor, speed_rad_s: float):
    """(wd, log_dec) of ROSS's lowest forward-whirl mode at a speed (one ``run_modal``)."""
    wd, whirl, logdec = _ross_lateral(rotor.run_modal(float(speed_rad_s)))
    k = np.flatnonzero(whirl == "Forward")
    # A degenerate pair (at rest, without Q) comes back as arbitrary "Mixed" combinations: refuse
    # rather than skip to the next forward mode.
    if not k.size or np.any(whirl[: k[0]] == "Mixed"):
        raise RuntimeError(f"ROSS's lowest lateral modes at {speed_rad_s} rad/s are {list(whirl[:4])}: no clear first forward mode")
    return wd[k[0]], logdec[k[0]]


def ross_first_critical_speed(rotor, at_rest_rad_s: float, xtol_rad_s: float) -> tuple[float, int]:
    """Forward 1× crossing of ROSS's first forward wd, bracketed as uqspline's
    ``first_critical_speed`` does and refined by brentq to the same tolerance."""
    calls = [0]

    def f(s):
        calls[0] += 1
        return ross_first_forward(rotor, s)[0] - s

    lo, hi = 0.8 * at_rest_rad_s, 1.25 * at_rest_rad_s
    while f(hi) > 0:
        lo, hi = hi, hi * 1.5
    return float(brentq(f, lo, hi, xtol=xtol_rad_s)), calls[0]


def ross_threshold(rotor, grid_rad_s: np.ndarray, xtol_rad_s: float) -> tuple[float | None, int]:
    """Lowest speed where ROSS's first forward mode has a negative log decrement: scan the grid
    with ``run_modal``, then brentq in the first bracket. Returns (speed or None, run_modal calls)."""
    calls = [0]

    def growth(s):
        calls[0] += 1
        return -ross_first_forward(rotor, s)[1]

    g_prev = growth(grid_rad_s[0])
    if g_prev > 0:
        return float(grid_rad_s[0]), calls[0]
    for a, b in zip(grid_rad_s[:-1], grid_rad_s[1:]):
        g = growth(b)
        if g > 0:
            return float(brentq(growth, a, b, xtol=xtol_rad_s)), calls[0]
    return None, calls[0]


# --- the uqspline side of the threshold search ------------------------------------------------

def first_forward_growth(ev):
    """−(log decrement of the first forward whirl mode) at speeds (G,), uqspline's selection."""
    from uqspline.physics.model import first_forward_log_decrement

    return lambda speeds: -first_forward_log_decrement(ev.eigenvalues(np.asarray(speeds, dtype=float))[0])


def neutral_q(model, systems, speed_rad_s: float) -> float:
    """Q (N/m) at which the first forward mode is neutral (log decrement 0) at one speed, from the
    full-order model: Q changes the operating point only, the matrices are not reassembled."""
    from dataclasses import replace

    base = model.operating_point()

    def logdec_growth(q):
        ev = evaluator(model, systems, reduced=False, op=replace(base, cross_coupling_N_per_m=(q,)))
        return float(first_forward_growth(ev)(np.array([speed_rad_s]))[0])

    if logdec_growth(0.0) >= 0:
        raise RuntimeError("the first forward mode is not damped without Q: no threshold to search")
    hi = 1e3
    while logdec_growth(hi) <= 0:
        hi *= 2
        if hi > 1e12:
            raise RuntimeError("no Q up to 1e12 N/m destabilises the first forward mode")
    return float(brentq(logdec_growth, 0.0, hi, xtol=1e-9 * hi))


# --- timing -----------------------------------------------------------------------------------

def _median_time(fn, repeat: int, before=None):
    from threadpoolctl import threadpool_limits

    times, out = [], None
    with threadpool_limits(1):
        fn()  # warm-up (first calls compile or allocate)
        for _ in range(repeat):
            if before is not None:
                before()
            t = time.perf_counter()
            out = fn()
            times.append(time.perf_counter() - t)
    return statistics.median(times), out


def _interleaved_times(fns: dict, rounds: int) -> dict:
    """CPU time (one BLAS thread) of each of ``fns`` ({name: (fn, before)}), run in turn once per
    round so that a change of the machine's load hits every code alike: {name: (median, min,
    max, last result)}. One untimed warm-up call each."""
    from threadpoolctl import threadpool_limits

    times = {k: [] for k in fns}
    last = {}
    with threadpool_limits(1):
        for k, (fn, before) in fns.items():
            if before is not None:
                before()
            fn()
        for _ in range(rounds):
            for k, (fn, before) in fns.items():
                if before is not None:
                    before()
                t = time.process_time()
                last[k] = fn()
                times[k].append(time.process_time() - t)
    return {k: (statistics.median(v), min(v), max(v), last[k]) for k, v in times.items()}


def load_average() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f}, {five:.2f}, {fifteen:.2f} on {os.cpu_count()} cores"


# --- the comparison ---------------------------------------------------------------------------

def compare_with_ross(rig_path=RIG, repeat_uqspline: int = 20, repeat_ross: int = 3) -> dict:
    """Compare the rotor without splines of a rig with ROSS (see the module docstring).

    Everything runs on one BLAS thread. Returns a flat dict of figures: speeds in r/min,
    frequencies in Hz, times in s, Q in N/m, relative differences as fractions. Raises
    ImportError (with the install hint) when ROSS is not installed.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        return _compare(rig_path, repeat_uqspline, repeat_ross)


def _compare(rig_path, repeat_uqspline: int, repeat_ross: int) -> dict:
    import uqspline
    from uqspline.physics.model import RPM, build_model
    from uqspline.physics.stability import find_threshold, first_critical_speed, undamped_gyroscopic_frequencies

    rs, t_import = import_ross()
    rig = uqspline.load_rig(rig_path)
    out: dict = {"rig": str(rig_path), "ross_version": rs.__version__, "ross_import_s": t_import,
                 "sfd_damping_N_s_per_m": SFD_DAMPING_N_S_PER_M}

    # 1. the two models
    model = build_model(rotor_without_splines_rig(rig))
    t = time.perf_counter()
    systems = uqspline_systems(model)
    out["uqspline_prepare_s"] = time.perf_counter() - t
    full, red = rigid_system(systems, False).full, rigid_system(systems, True).reduced
    out["uqspline_dof_full"], out["uqspline_dof_reduced"] = full.n, red.n
    with _quiet_fds():
        t = time.perf_counter()
        rotor, info = ross_rotor(rs, model)
        out["ross_build_s"] = time.perf_counter() - t
    out["ross_dof"] = rotor.ndof
    out["shear_coefficient_max_rel_diff"] = info["kappa_max_rel_diff"]
    out["shear_parameter_max_rel_diff"] = info["phi_max_rel_diff"]
    out["mass_matrix_max_rel_diff"], out["stiffness_matrix_max_rel_diff"] = assembled_differences(rotor, full, info["node_map"])
    lo, hi = model.speed_range_rad_s
    top = model.max_operating_speed_rad_s
    out["top_speed_rpm"] = top / RPM

    # 2. first critical speed and natural frequencies
    xtol = 1e-4  # rad/s, uqspline's first_critical_speed default
    out["first_critical_speed_rpm_uqspline_full"] = first_critical_speed(full, upper_rad_s=3 * hi, xtol_rad_s=xtol) / RPM
    out["first_critical_speed_rpm_uqspline_reduced"] = first_critical_speed(red, upper_rad_s=3 * hi, xtol_rad_s=xtol) / RPM
    with _quiet_fds():
        at_rest = float(np.min(_ross_lateral(rotor.run_modal(0.0))[0]))  # forward = backward at rest
        wc, _ = ross_first_critical_speed(rotor, at_rest, xtol)
        cs = rotor.run_critical_speed(num_modes=12)  # ROSS's own: Newton, rtol 0.5 %
    out["first_critical_speed_rpm_ross"] = wc / RPM
    fwd = np.flatnonzero(np.asarray(cs.whirl_direction) == "Forward")
    out["first_critical_speed_rpm_ross_run_critical_speed"] = float(np.asarray(cs.wd())[fwd[0]]) / RPM if fwd.size else math.nan
    out["first_critical_speed_rel_diff"] = out["first_critical_speed_rpm_uqspline_full"] / out["first_critical_speed_rpm_ross"] - 1

    damped_ev = evaluator(model, systems, reduced=False)
    for label, speed in (("at_rest", 0.0), ("at_top_speed", top)):
        w = undamped_gyroscopic_frequencies(full, [speed])[0]
        lam = damped_ev.eigenvalues(np.array([speed]))[0, 0]
        lam = lam[np.isfinite(lam) & (np.abs(lam.real) < np.abs(lam.imag))]  # oscillating modes
        with _quiet_fds():
            wd, whirl, _ = _ross_lateral(rotor.run_modal(float(speed), num_modes=ROSS_NUM_MODES))
        n = 2 * N_FREQUENCIES
        ours = np.sort(np.abs(w[w != 0]))[:n] / (2 * np.pi)
        ours_damped = np.sort(np.abs(lam.imag))[:n] / (2 * np.pi)
        theirs = np.sort(wd)[:n] / (2 * np.pi)
        out[f"frequencies_hz_{label}_uqspline"] = ours.tolist()
        out[f"frequencies_hz_{label}_uqspline_damped"] = ours_damped.tolist()
        out[f"frequencies_hz_{label}_ross"] = theirs.tolist()
        out[f"frequencies_{label}_max_rel_diff"] = float(np.max(np.abs(ours / theirs - 1)))
        out[f"frequencies_{label}_damped_max_rel_diff"] = float(np.max(np.abs(ours_damped / theirs - 1)))
        if speed > 0:
            # Directions: uqspline's sign of the whirl frequency against ROSS's whirl label.
            signed = w[np.argsort(np.abs(w))][:n]
            ours_dir = np.where(signed > 0, "Forward", "Backward")
            out[f"whirl_directions_{label}_agree"] = bool(np.all(ours_dir == whirl[np.argsort(wd)][:n]))

    # 3. a 50-speed Campbell diagram
    speeds = np.linspace(lo, hi, CAMPBELL_SPEEDS)
    with _quiet_fds():
        times = _interleaved_times({
            "uqspline_full": (lambda: undamped_gyroscopic_frequencies(full, speeds), None),
            "uqspline_reduced": (lambda: undamped_gyroscopic_frequencies(red, speeds), None),
            "ross": (lambda: rotor.run_campbell(speeds), rotor.run_modal.cache_clear),
        }, repeat_ross)
    for k, (med, tmin, tmax, _) in times.items():
        out[f"campbell_time_s_{k}"], out[f"campbell_time_spread_s_{k}"] = med, (tmin, tmax)
    out["campbell_time_ratio_full"] = out["campbell_time_s_ross"] / out["campbell_time_s_uqspline_full"]
    out["campbell_time_ratio_reduced"] = out["campbell_time_s_ross"] / out["campbell_time_s_uqspline_reduced"]

    # 4. threshold speed with a cross-coupled stiffness Q at the first coupling's node
    probe = build_model(rotor_without_splines_rig(rig, q_N_per_m=1.0))
    probe_systems = uqspline_systems(probe)
    q_lo, q_hi = neutral_q(probe, probe_systems, lo), neutral_q(probe, probe_systems, hi)
    out["neutral_q_N_per_m_at_range_start"], out["neutral_q_N_per_m_at_range_end"] = q_lo, q_hi
    if not q_lo > q_hi:
        out["threshold_note"] = "the first forward mode's neutral Q does not fall with speed: no onset inside the range"
        return out
    q = neutral_q(probe, probe_systems, 0.5 * (lo + hi))
    qmodel = build_model(rotor_without_splines_rig(rig, q_N_per_m=q))
    t = time.perf_counter()
    qsystems = uqspline_systems(qmodel)
    out["uqspline_prepare_with_q_s"] = time.perf_counter() - t
    q_node = qmodel.rotor.cross_couplings[0].node
    out["q_N_per_m"], out["q_at_m"] = q, qmodel.rotor.node_positions_m[q_node]
    tol = qmodel.threshold_tolerance_rad_s
    out["threshold_tolerance_rpm"] = tol / RPM
    grid = evaluator(qmodel, qsystems, reduced=True).scan_grid()
    out["threshold_grid_points"] = int(grid.size)
    growths = {label: first_forward_growth(evaluator(qmodel, qsystems, reduced=reduced))
               for reduced, label in ((False, "full"), (True, "reduced"))}
    # The production criterion (all modes, uqspline.physics.model.analyze) for the record.
    from uqspline.physics.model import analyze

    ev = evaluator(qmodel, qsystems, reduced=True)
    out["threshold_time_s_all_modes_analyze"], res = _median_time(lambda: analyze(ev, grid), repeat_uqspline)
    out["threshold_speed_rpm_all_modes_analyze"] = res.threshold_speed_rad_s / RPM if res.threshold_speed_rad_s is not None else None
    with _quiet_fds():
        t = time.perf_counter()
        qrotor, _ = ross_rotor(rs, qmodel, q_N_per_m=q, q_node=q_node)
        out["ross_build_with_q_s"] = time.perf_counter() - t
        times = _interleaved_times({
            "full": (lambda: find_threshold(growths["full"], grid, xtol_rad_s=tol), None),
            "reduced": (lambda: find_threshold(growths["reduced"], grid, xtol_rad_s=tol), None),
            "ross": (lambda: ross_threshold(qrotor, grid, tol), qrotor.run_modal.cache_clear),
        }, repeat_ross)
    for label in ("full", "reduced"):
        med, tmin, tmax, res = times[label]
        out[f"threshold_time_s_uqspline_{label}"], out[f"threshold_time_spread_s_uqspline_{label}"] = med, (tmin, tmax)
        out[f"threshold_speed_rpm_uqspline_{label}"] = res.speed_rad_s / RPM if res.speed_rad_s is not None else None
        out[f"threshold_evaluations_uqspline_{label}"] = res.evaluations
    dt, tmin, tmax, (speed, calls) = times["ross"]
    out["threshold_time_s_ross"], out["threshold_time_spread_s_ross"] = dt, (tmin, tmax)
    out["threshold_speed_rpm_ross"] = speed / RPM if speed is not None else None
    out["threshold_evaluations_ross"] = calls
    out["threshold_time_ratio_full"] = dt / out["threshold_time_s_uqspline_full"]
    out["threshold_time_ratio_reduced"] = dt / out["threshold_time_s_uqspline_reduced"]
    if speed is not None and out["threshold_speed_rpm_uqspline_full"] is not None:
        out["threshold_diff_rpm_full"] = out["threshold_speed_rpm_uqspline_full"] - out["threshold_speed_rpm_ross"]
        out["threshold_diff_rpm_reduced"] = out["threshold_speed_rpm_uqspline_reduced"] - out["threshold_speed_rpm_ross"]
    return out


def _fmt(x, spec: str) -> str:
    return "—" if x is None else format(x, spec)


def print_table(r: dict) -> None:
    print(f"ROSS {r['ross_version']} comparison, rotor without splines of {r['rig']} "
          f"(couplings rigid, SFD {r['sfd_damping_N_s_per_m']:g} N·s/m); one BLAS thread")
    print(f"  DOFs: uqspline {r['uqspline_dof_full']} complex (reduced {r['uqspline_dof_reduced']}), ROSS {r['ross_dof']} real; "
          f"largest relative differences: κ {r['shear_coefficient_max_rel_diff']:.1e}, Φ {r['shear_parameter_max_rel_diff']:.1e}, "
          f"M {r['mass_matrix_max_rel_diff']:.1e}, K {r['stiffness_matrix_max_rel_diff']:.1e}")
    print(f"  build: uqspline prepare (full + reduced) {r['uqspline_prepare_s'] * 1e3:.0f} ms, "
          f"ROSS Rotor {r['ross_build_s'] * 1e3:.0f} ms (ROSS import {r['ross_import_s']:.1f} s)")
    print("  first critical speed (forward 1x), r/min:")
    print(f"    uqspline full {r['first_critical_speed_rpm_uqspline_full']:.3f}, reduced {r['first_critical_speed_rpm_uqspline_reduced']:.3f}; "
          f"ROSS {r['first_critical_speed_rpm_ross']:.3f} (run_critical_speed {r['first_critical_speed_rpm_ross_run_critical_speed']:.3f}); "
          f"difference {r['first_critical_speed_rel_diff'] * 100:+.4f} %")
    for label, name in (("at_rest", "at rest"), ("at_top_speed", f"at {r['top_speed_rpm']:.0f} r/min")):
        print(f"  lowest lateral frequencies {name}, Hz (uqspline undamped | uqspline damped | ROSS wd):")
        for a, b, c in zip(r[f"frequencies_hz_{label}_uqspline"], r[f"frequencies_hz_{label}_uqspline_damped"], r[f"frequencies_hz_{label}_ross"]):
            print(f"    {a:10.4f} {b:10.4f} {c:10.4f}")
        extra = f"; whirl directions agree: {r[f'whirl_directions_{label}_agree']}" if f"whirl_directions_{label}_agree" in r else ""
        print(f"    largest relative difference: undamped {r[f'frequencies_{label}_max_rel_diff']:.1e}, "
              f"damped {r[f'frequencies_{label}_damped_max_rel_diff']:.1e}{extra}")
    print(f"  Campbell diagram, {CAMPBELL_SPEEDS} speeds: uqspline full {r['campbell_time_s_uqspline_full'] * 1e3:.2f} ms, "
          f"reduced {r['campbell_time_s_uqspline_reduced'] * 1e3:.2f} ms, ROSS {r['campbell_time_s_ross'] * 1e3:.0f} ms; "
          f"ratio ROSS/uqspline {r['campbell_time_ratio_full']:.0f}x (full), {r['campbell_time_ratio_reduced']:.0f}x (reduced)")
    if "q_N_per_m" not in r:
        print(f"  threshold search skipped: {r.get('threshold_note')}")
        return
    print(f"  threshold with Q = {r['q_N_per_m']:.6g} N/m at {r['q_at_m']:.3f} m (first forward mode neutral Q: "
          f"{r['neutral_q_N_per_m_at_range_start']:.6g} at the range start, {r['neutral_q_N_per_m_at_range_end']:.6g} at its end); "
          f"grid {r['threshold_grid_points']} speeds, tolerance {r['threshold_tolerance_rpm']:g} r/min:")
    for label in ("full", "reduced"):
        print(f"    uqspline {label:7s} {_fmt(r[f'threshold_speed_rpm_uqspline_{label}'], '.3f')} r/min in "
              f"{r[f'threshold_time_s_uqspline_{label}'] * 1e3:.2f} ms ({r[f'threshold_evaluations_uqspline_{label}']} speeds)")
    print(f"    ROSS             {_fmt(r['threshold_speed_rpm_ross'], '.3f')} r/min in {r['threshold_time_s_ross'] * 1e3:.0f} ms "
          f"({r['threshold_evaluations_ross']} run_modal calls)")
    if "threshold_diff_rpm_full" in r:
        print(f"    difference uqspline − ROSS: full {r['threshold_diff_rpm_full']:+.3f} r/min, reduced {r['threshold_diff_rpm_reduced']:+.3f} r/min")
    print(f"    time ratio ROSS/uqspline: {r['threshold_time_ratio_full']:.0f}x (full), {r['threshold_time_ratio_reduced']:.0f}x (reduced)")
    print(f"    (all-modes criterion, uqspline analyze, reduced: {_fmt(r['threshold_speed_rpm_all_modes_analyze'], '.1f')} r/min "
          f"in {r['threshold_time_s_all_modes_analyze'] * 1e3:.2f} ms: modes that barely move the SFD are unstable at every "
          "speed with this Q)")


def print_fair_ratios(r: dict) -> None:
    """The headline: full-order uqspline against ROSS (both the full finite-element model, the
    same rotor, the same grid and tolerance), CPU medians of interleaved runs with their spread."""
    def spread(key):
        lo, hi = r[key]
        return f"{lo * 1e3:.2f}-{hi * 1e3:.2f} ms"
    print("  fair ratios (full-order uqspline vs ROSS, same rotor, same grid and tolerance; interleaved CPU medians, min-max):")
    print(f"    Campbell: uqspline {r['campbell_time_s_uqspline_full'] * 1e3:.2f} ms ({spread('campbell_time_spread_s_uqspline_full')}), "
          f"ROSS {r['campbell_time_s_ross'] * 1e3:.1f} ms ({spread('campbell_time_spread_s_ross')}): "
          f"{r['campbell_time_ratio_full']:.1f}x")
    if "threshold_time_s_ross" in r:
        diff = r.get("threshold_diff_rpm_full")
        print(f"    threshold: uqspline {r['threshold_time_s_uqspline_full'] * 1e3:.2f} ms ({spread('threshold_time_spread_s_uqspline_full')}), "
              f"ROSS {r['threshold_time_s_ross'] * 1e3:.1f} ms ({spread('threshold_time_spread_s_ross')}): "
              f"{r['threshold_time_ratio_full']:.1f}x; thresholds differ by {_fmt(diff, '+.3f')} r/min "
              f"(tolerance {r['threshold_tolerance_rpm']:g} r/min)")
        red = r.get("threshold_diff_rpm_reduced")
        equal = red is not None and abs(red) <= r["threshold_tolerance_rpm"]
        print(f"    threshold, reduced uqspline (the converged basis forward solves): "
              f"{r['threshold_time_s_uqspline_reduced'] * 1e3:.2f} ms ({spread('threshold_time_spread_s_uqspline_reduced')}): "
              f"{r['threshold_time_ratio_reduced']:.1f}x; differs from ROSS by {_fmt(red, '+.3f')} r/min: "
              f"{'within' if equal else 'NOT within'} the tolerance, {'a' if equal else 'not a'} like-for-like ratio")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="Compare the rotor without splines with ROSS (bench extra).")
    p.add_argument("rig", nargs="?", default=str(RIG), help="rig TOML file (default: the reference rig)")
    p.add_argument("--repeat-ross", type=int, default=7, help="interleaved timed rounds (each code once per round)")
    args = p.parse_args(argv)
    print(f"ROSS comparison, before: {load_average()}")
    try:
        result = compare_with_ross(args.rig, repeat_ross=args.repeat_ross)
    except ImportError as exc:
        print(f"ROSS comparison not run: {exc}", file=sys.stderr)
        return 1
    print_table(result)
    print_fair_ratios(result)
    print(f"ROSS comparison, after: {load_average()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
