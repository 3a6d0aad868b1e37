"""The forward function the UQ layer sees: a table of parameter samples in, a table of
quantities of interest out, one row per sample.

>>> import uqspline, pandas as pd
>>> rig = uqspline.load_rig("data/rigs/dai2023.toml")
>>> out = uqspline.forward(rig, pd.DataFrame({"mu": [0.1, 0.2], "sfd_damping_N_s_per_m": [2.0, 2.0]}))
>>> list(out["status"])
['ok', 'ok']

Parameters are named by a short name (``mu``, ``torque_Nm``, ``clearance_m`` — every coupling —,
``sfd_gas_fraction``, ``sfd_supply_pressure_Pa``, ``sfd_damping_N_s_per_m``) or by the dotted
path of any number in the rig file (``bearings.b1.stiffness_N_per_m``,
``couplings.turbine_end.clearance_m``). Unknown names are refused before anything runs.

Samples that change only the operating point (μ, T, clearances, the SFD, cross-coupled
stiffness Q) share the assembled and reduced matrices. Samples that change only the stiffness of
isotropic supports (``bearings.<name>.stiffness_N_per_m``) and the face width of spline couplings
(``couplings.<name>.face_width_m``) share them too, on a rig in complex coordinates whose
couplings stay elastic when locked: their stiffness changes enter the nominal structure's checked
reduced basis as per-sample terms, each with its own first critical speed and coupling
parameters (:mod:`uqspline.physics.structures`), for each sample whose box of octaves (each
structural value between the nominal value times two consecutive powers of two) has that basis
within the rig's ``reduction_tolerance`` at every corner (``shared_basis=False`` solves them one
structure at a time instead). Other samples that change the structure (geometry, masses,
model form) are grouped by their structural values and each group is assembled once; a plain
numeric field is checked by itself (``uqspline.rig.check_field``) instead of copying and
revalidating the whole rig, and the tooth-pair stiffness is kept per geometry for the call.
Everything is vectorised over the samples of a group. The threshold
search skips what is provably stable (``docs/evaluation.md``, "What the threshold search
skips"; ``shortcuts=ThresholdShortcuts(exhaustive=True)`` for the plain search).

Output columns (SI, speeds in r/min as the names say):

``first_critical_speed_rpm``
    where the first forward whirl frequency equals the running speed.
``threshold_speed_rpm``, ``censored``
    lowest speed of the range where an eigenvalue's real part turns positive; when there is
    none (``censored`` True) the value is the upper end of the range.
``stability_margin``
    the smallest logarithmic decrement over every mode at the operating speed — forward and
    backward, whirling up to twice the top of the analysed range, and any growing mode
    (:func:`uqspline.physics.model.stability_margin`); negative exactly when the growth rate
    there is positive. The piecewise-smooth quantity for surrogates and Sobol indices.
``first_forward_log_decrement``
    the logarithmic decrement of the first forward whirl mode at the operating speed (the mode
    the spline friction destabilises on the reference rig; another mode may go first on
    another rotor, which ``stability_margin`` watches).
``min_log_decrement``
    the smallest −2π Re λ/|Im λ| over all modes at the operating speed (an undamped mode
    anywhere in the rotor pins it at 0).
``growth_rate_at_operating_1_per_s``
    the largest real part at the operating speed.
``whirl_ratio``
    ωr/Ω of the unstable mode at the threshold (the critical eigenvalue where the search found
    the growth positive, within the tolerance above the crossing); for a censored sample, of the
    first forward mode at the upper end of the range.
``friction_torque_ratio`` (largest over the couplings) and ``friction_torque_ratio_<coupling>``
    γ = μT / slip threshold (§3.3), at the threshold speed (or at the critical speed).
``locked``
    every coupling sticks (γ ≥ 1) at that speed.
``x0_implied_eccentricity_m_<coupling>``, ``x0_amplitude_m_<coupling>``
    what the empirical X0 amplitude law implies at the threshold speed (at the operating speed
    when there is none): the relative eccentricity of the spline halves that makes Eq. 72's
    limit the slip threshold, and the relative amplitude X0 of Eq. 71
    (:func:`uqspline.physics.spline.x0_implied_state`); NaN when the law does not apply.
``sfd_damping_N_s_per_m``, ``sfd_flooded``
    the SFD damping the sample ran with, and whether its film was full (2π) rather than
    cavitated (π) (``film = "auto"``: supply pressure against the peak dynamic pressure).
``status``, ``message``
    ``ok`` (threshold found), ``stable_in_range``, ``locked`` (stable because every coupling
    sticks over the whole range), ``failed`` (``message`` says why; its numbers are NaN).
``evaluations``
    full eigenvalue problems solved for the sample (the tracked refinement's linear solves,
    ``docs/evaluation.md``, are not counted).
``model_dof``, ``reduction_error``
    the coordinates of the model the sample was solved with (complex ones for isotropic
    supports; real ones — x, y and the two tilts per node, twice as many — for anisotropic or
    cross-coupled ones), and the convergence of that reduced model at the rig's own operating
    point: the largest relative eigenvalue difference from a basis of at least twice as many
    modes (or from the full model, once that basis would be half its size) over every
    underdamped mode whirling up to twice the top of the range, and of the first critical speed
    (0 for the full model). The basis is the smallest one within the rig's
    ``[model] reduction_tolerance``; when none is, the full model is solved and ``model_dof`` is
    the full count (:func:`uqspline.physics.model.prepare_systems`). Within one call, the
    structures after the first try its basis size first (their check runs all the same). Samples
    on the shared basis report the nominal structure's check (the check at the corners of their
    box decides only whether they share it).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import pandas as pd

from uqspline.physics.model import (
    OperatingPoint, OperatingPoints, RigModel, ThresholdShortcuts, analyze_batch, build_model, make_evaluator, prepare_systems,
    rad_s_to_rpm,
)
from uqspline.physics.reduction import ReductionCheck
from uqspline.util.blas import single_blas_thread
from uqspline.rig import SHORT_NAMES, Rig, RigError, check_field, expand_name, load_rig

#: The values of the ``status`` output column: the contract every consumer of :func:`forward`
#: (the store, the UQ layer) checks against. ``stable_in_range`` and ``locked`` are censored.
STATUSES = ("ok", "stable_in_range", "locked", "failed")
FAILED = "failed"

#: Outputs that may be missing (NaN) in a row that did not fail: they do not apply to every rig
#: or model form (the X0 law's implied values under another law; the first forward mode's log
#: decrement when no forward mode is underdamped). Every other output is a number unless failed.
NOT_APPLICABLE_OUTPUTS = ("x0_implied_eccentricity_m_", "x0_amplitude_m_", "first_forward_log_decrement")


def may_be_missing(column: str) -> bool:
    """True for an output column of :data:`NOT_APPLICABLE_OUTPUTS` (a name or a per-coupling prefix)."""
    return column.startswith(NOT_APPLICABLE_OUTPUTS)

#: Dotted paths whose change does not need a new assembly (they enter the operating point), with
#: their slot in :func:`_sample_point` (besides each coupling's clearance and each Q).
_POINT_FIELDS = {"operating.friction_coefficient": "mu", "operating.torque_Nm": "torque",
                 "operating.sfd_supply_pressure_gauge_Pa": "supply", "sfd.reference_gas_fraction": "beta0",
                 "sfd.damping_N_s_per_m": "sfd_direct"}
BATCH = 64  # samples per batched eigenvalue call (memory: 64 × grid × (2n)² complex)
# forward already runs with one BLAS thread: call the analysis without re-entering the limit
# (threadpoolctl's context costs milliseconds, as much as a whole structural sample's search).
_analyze_batch = analyze_batch.__wrapped__


def _is_fast(path: str) -> bool:
    parts = path.split(".")
    if path in _POINT_FIELDS:
        return True
    if len(parts) == 3 and parts[0] == "couplings" and parts[2] == "clearance_m":
        return True
    return len(parts) == 3 and parts[0] == "cross_couplings" and parts[2] == "q_N_per_m"


@dataclass(frozen=True)
class ParameterMap:
    """How each sample column maps onto the rig: the dotted paths it sets."""

    paths: dict[str, list[str]]

    @classmethod
    def for_columns(cls, rig: Rig, columns) -> "ParameterMap":
        paths, unknown = {}, []
        for col in columns:
            try:
                paths[col] = expand_name(rig.data, col)
            except RigError:
                if col in SHORT_NAMES:
                    raise  # a known name this rig cannot take: its own message says why
                unknown.append(col)
        if unknown:
            raise RigError(f"unknown parameter name(s): {', '.join(map(repr, unknown))} — use a short name "
                           "(mu, torque_Nm, clearance_m, sfd_gas_fraction, sfd_supply_pressure_Pa, "
                           "sfd_damping_N_s_per_m) or a dotted path into the rig file")
        return cls(paths)

    def structural_columns(self) -> list[str]:
        return [c for c, ps in self.paths.items() if not all(_is_fast(p) for p in ps)]


def _output_columns(couplings) -> list[str]:
    """The output columns, in order, for the couplings (or their names)."""
    names = [getattr(c, "name", c) for c in couplings]
    cols = ["first_critical_speed_rpm", "threshold_speed_rpm", "censored", "stability_margin",
            "first_forward_log_decrement", "min_log_decrement", "growth_rate_at_operating_1_per_s", "whirl_ratio",
            "friction_torque_ratio"]
    cols += [f"friction_torque_ratio_{n}" for n in names]
    cols += [f"{q}_{n}" for n in names for q in ("x0_implied_eccentricity_m", "x0_amplitude_m")]
    return cols + ["locked", "sfd_damping_N_s_per_m", "sfd_flooded", "status", "message", "evaluations", "model_dof",
                   "reduction_error"]


def _failed_row(couplings, message: str) -> dict:
    """A failed sample's row: NaN numbers, False flags, no evaluations."""
    row = dict.fromkeys(_output_columns(couplings), np.nan)
    row.update(censored=False, locked=False, sfd_flooded=False, status=FAILED, message=message, evaluations=0, model_dof=0)
    return row


def _sample_point(model: RigModel, values: Mapping[str, Any], paths: Mapping[str, list[str]]):
    """One sample's fast values applied to the rig's defaults and checked field by field: (μ, T,
    clearances, Q values, SFD supply pressure (Pa gauge), reference gas fraction or None, direct
    SFD damping (N·s/m) or None)."""
    d = model.rig.data
    op = d["operating"]
    slot = {"mu": op["friction_coefficient"], "torque": op["torque_Nm"],
            "supply": op.get("sfd_supply_pressure_gauge_Pa", 0.0), "beta0": None, "sfd_direct": None}
    clear = {c.name: c.clearance_m for c in model.couplings}
    q = {c.name: c.q_N_per_m for c in model.rotor.cross_couplings}
    for col, value in values.items():
        v = float(value)
        for p in paths[col]:
            parts = p.split(".")
            if p in _POINT_FIELDS:
                slot[_POINT_FIELDS[p]] = v
            elif parts[0] == "couplings":
                clear[parts[1]] = v
            elif parts[0] == "cross_couplings":
                q[parts[1]] = v
    mu = slot["mu"]
    if not (0.0 <= mu <= 1.5):
        raise ValueError(f"mu (operating.friction_coefficient) must be in [0, 1.5], got {mu!r}")
    for name, c in clear.items():
        if not c >= 0:
            raise ValueError(f"couplings.{name}.clearance_m must be >= 0, got {c!r}")
    for col, value in values.items():
        for p in paths[col]:
            check_field(d, p, float(value))
    if model.sfd is None and (slot["beta0"] is not None or slot["sfd_direct"] is not None):
        raise ValueError("the rig has no [sfd] table")
    return (mu, slot["torque"], tuple(clear[c.name] for c in model.couplings),
            tuple(q[c.name] for c in model.rotor.cross_couplings), slot["supply"], slot["beta0"], slot["sfd_direct"])


def _sfd_states(model: RigModel, supply, beta0=None, direct=None) -> tuple[np.ndarray, np.ndarray]:
    """SFD damping (N·s/m) and full-film flag at the supply pressures ``supply`` (Pa gauge; an
    array or one value) with the reference gas fractions ``beta0`` or the direct damping
    ``direct`` where given."""
    if model.sfd is None:
        return np.zeros(np.shape(supply)), np.zeros(np.shape(supply), dtype=bool)
    c = model.sfd.damping(supply, reference_gas_fraction=beta0, damping_N_s_per_m=direct)
    flooded = np.zeros(np.shape(supply), dtype=bool) if direct is not None else model.sfd.flooded(supply)
    return np.broadcast_to(np.asarray(c, dtype=float), np.shape(supply)), np.broadcast_to(flooded, np.shape(supply))


def _operating_points(model: RigModel, frame: pd.DataFrame, fast: list[str],
                      paths: Mapping[str, list[str]]) -> list[OperatingPoint | str]:
    """Each sample's operating point (rig defaults with its fast values applied), or the message
    that refuses it; the SFD damping of all of them in one vectorised call (a refused value found
    there is traced to its sample by solving them one by one)."""
    columns = {c: frame[c].to_numpy() for c in fast}
    out: list = []
    for i in range(len(frame)):
        try:
            out.append(_sample_point(model, {c: columns[c][i] for c in fast}, paths))
        except (ValueError, TypeError, KeyError) as exc:
            out.append(str(exc))
    ok = [i for i, p in enumerate(out) if not isinstance(p, str)]
    # Every point has the same fields given: a reference gas fraction or a direct damping in all or none.
    given = lambda k: None if not ok or out[ok[0]][k] is None else np.array([out[i][k] for i in ok], dtype=float)  # noqa: E731
    try:
        states = dict(zip(ok, zip(*_sfd_states(model, np.array([out[i][4] for i in ok], dtype=float), given(5), given(6)))))
    except (ValueError, TypeError):
        states = {}
        for i in ok:
            try:
                states[i] = _sfd_states(model, *out[i][4:])
            except (ValueError, TypeError) as exc:
                out[i] = str(exc)
    for i, (c_sfd, flooded) in states.items():
        mu, torque, clear, q = out[i][:4]
        try:
            out[i] = OperatingPoint(mu, torque, clear, float(c_sfd), q, bool(flooded))
        except (ValueError, TypeError) as exc:
            out[i] = str(exc)
    return out


def _results_rows(model: RigModel, results, ops: list[OperatingPoint], check: ReductionCheck) -> list[dict]:
    hi = model.speed_range_rad_s[1]
    rows = []
    for r, op in zip(results, ops):
        flooded = bool(op.sfd_flooded)
        th = r.threshold_speed_rad_s
        row = {
            "first_critical_speed_rpm": float(rad_s_to_rpm(r.first_critical_speed_rad_s)),
            "threshold_speed_rpm": float(rad_s_to_rpm(th if th is not None else hi)),
            "censored": th is None,
            "stability_margin": r.stability_margin_log_dec,
            "first_forward_log_decrement": r.first_forward_log_dec,
            "min_log_decrement": r.min_log_decrement,
            "growth_rate_at_operating_1_per_s": r.growth_at_operating_1_per_s,
            "whirl_ratio": r.whirl_frequency_rad_s / (th if th is not None else hi),
            "friction_torque_ratio": max(r.friction_torque_ratio) if r.friction_torque_ratio else 0.0,
            "locked": bool(r.locked) and all(r.locked),
            "sfd_damping_N_s_per_m": op.sfd_damping_N_s_per_m,
            "sfd_flooded": flooded,
            "status": r.status,
            "message": "",
            "evaluations": r.evaluations,
            "model_dof": check.model_dof,
            "reduction_error": check.max_relative_error if check.n_modes else 0.0,
        }
        for c, g, e, x0 in zip(model.couplings, r.friction_torque_ratio, r.x0_implied_eccentricity_m, r.x0_amplitude_m):
            row[f"friction_torque_ratio_{c.name}"] = g
            row[f"x0_implied_eccentricity_m_{c.name}"] = e
            row[f"x0_amplitude_m_{c.name}"] = x0
        rows.append(row)
    return rows


def _evaluate_group(model: RigModel, frame: pd.DataFrame, pmap: ParameterMap, fast_cols: list[str], reduced: bool,
                    shortcuts: ThresholdShortcuts | None = None, sibling_modes: int | None = None
                    ) -> tuple[list[dict], ReductionCheck]:
    """All samples of one structural group: shared matrices, batched analysis; and the check of
    the reduced model it used."""
    systems = prepare_systems(model, reduced, sibling_modes)
    check = next(iter(systems.values())).check
    rows: list[dict | None] = [None] * len(frame)
    ok_idx, ok_ops = [], []
    for i, op in enumerate(_operating_points(model, frame, fast_cols, pmap.paths)):
        if isinstance(op, str):
            rows[i] = _failed_row(model.couplings, op)
        else:
            ok_ops.append(op)
            ok_idx.append(i)
    for start in range(0, len(ok_idx), BATCH):
        idx, ops = ok_idx[start:start + BATCH], ok_ops[start:start + BATCH]
        try:
            results = _analyze_batch(make_evaluator(model, OperatingPoints.of(ops), reduced, systems), shortcuts=shortcuts)
            for i, row in zip(idx, _results_rows(model, results, ops, check)):
                rows[i] = row
        except Exception:  # isolate the failing sample(s): rerun one by one
            for i, op in zip(idx, ops):
                try:
                    res = _analyze_batch(make_evaluator(model, OperatingPoints.of([op]), reduced, systems), shortcuts=shortcuts)
                    rows[i] = _results_rows(model, res, [op], check)[0]
                except Exception as exc:  # noqa: BLE001 - recorded, never raised
                    rows[i] = _failed_row(model.couplings, f"{type(exc).__name__}: {exc}")
    return rows, check


_FIELD_CHECKED = ("bearings", "couplings", "disks", "materials", "cross_couplings")


def _structural_rig(rig: Rig, values: Mapping[str, Any], pmap: ParameterMap) -> Rig:
    """The rig with one structural group's values. A numeric field the rig file already has
    (``bearings.b1.stiffness_N_per_m``, ``couplings.x.face_width_m``) is checked by itself
    (:func:`uqspline.rig.check_field`: type, range, plausibility) and set in a copy of only the
    tables on its path; anything else goes through :meth:`Rig.with_overrides` (a deep copy and
    the full validation)."""
    paths = [(p, v) for col, v in values.items() for p in pmap.paths[col]]
    def plain(p, v):
        return (p.split(".")[0] in _FIELD_CHECKED and isinstance(v, (int, float, np.number))
                and not isinstance(v, (bool, np.bool_)) and rig.has_number(p))
    if not all(plain(p, v) for p, v in paths):
        return rig.with_overrides(values)
    # an integer stays one (teeth): the rig's integer fields refuse 20.0
    return rig.with_numbers({p: (v.item() if isinstance(v, np.number) else v) for p, v in paths})


def _shared_system(model: RigModel, basis: np.ndarray, projectors=(),
                   assembled: dict | None = None) -> tuple[dict, tuple[np.ndarray, ...]]:
    """The coupling-elastic system of ``model`` on a given Ritz ``basis`` (full coordinates), with
    the stiffness projectors ``projectors`` (full coordinates) as stiffness terms; and those
    projectors reduced. ``assembled``: the assembly cache of :func:`uqspline.physics.model.prepare`."""
    from dataclasses import replace

    from uqspline.physics.model import prepare
    from uqspline.physics.stability import first_critical_speed
    from uqspline.physics.state_space import StateBasis

    p = prepare(model, reduced=False, assembled=assembled)
    red = p.full.project(basis)
    damper = basis.T @ p.damper_full @ basis
    cross = tuple(basis.T @ P @ basis for P in p.cross_full)
    stiff = tuple(basis.T @ P @ basis for P in projectors)
    wn = first_critical_speed(red, upper_rad_s=max(model.speed_range_rad_s[1] * 3, 1.0))
    key = (False,) * len(model.couplings)
    return {key: replace(p, reduced=red, damper_reduced=damper, cross_reduced=cross, first_critical_speed_rad_s=wn,
                         basis_full=None, basis_reduced=StateBasis.from_matrices(red, damper, cross, stiff))}, stiff


def _shared_nominal(rig: Rig, pmap: ParameterMap, structural: list[str], tooth_cache: dict):
    """(the nominal model, its checked coupling-elastic system, the bearings the samples change)
    when the samples' structural fields and the rig allow one shared basis
    (:mod:`uqspline.physics.structures`), else None."""
    from uqspline.physics.structures import shared_field

    paths = [p for c in structural for p in pmap.paths[c]]
    if not all(shared_field(p) for p in paths):
        return None
    tables = rig.data["bearings"]
    bearings = sorted({p.split(".")[1] for p in paths if p.startswith("bearings.")})
    if any("stiffness_N_per_m" not in tables[b] or "speed_rpm" in tables[b] for b in bearings):
        return None
    model = build_model(rig, tooth_cache)
    form = model.form
    if (model.real_coordinates or model.rotor.supports or form.locked_coupling != "elastic"
            or form.omega_reference != "first_critical"):
        return None
    system = next(iter(prepare_systems(model, True).values()))
    if system.check.n_modes == 0 or system.reduced is None:
        return None
    return model, system, bearings


def _shared_samples(rig, model, frame, pmap, structural, fast, bearings, tooth_cache, rows):
    """Each sample's structural values checked field by field and its couplings built (a sample
    refused gets its failed row in ``rows``): (indices, operating points, couplings, stiffness of
    each bearing)."""
    from dataclasses import replace

    from uqspline.physics.assembly import _coupling_stiffness, _with_table1_amplitudes

    ok_idx, ops, couplings, stiffness = [], [], [], {b: [] for b in bearings}
    points = _operating_points(model, frame, fast, pmap.paths)
    for i, (_, sample) in enumerate(frame.iterrows()):
        try:
            data = _structural_rig(rig, {c: sample[c] for c in structural}, pmap).data
            cs = []
            for c0 in model.couplings:
                t = data["couplings"][c0.name]
                kl, ka = _coupling_stiffness(c0.name, t, tooth_cache)
                cs.append(_with_table1_amplitudes(replace(c0, face_width_m=float(t["face_width_m"]),
                                                          lateral_stiffness_N_per_m=kl, angular_stiffness_N_m_per_rad=ka), t))
            op = points[i]
            if isinstance(op, str):
                raise ValueError(op)
        except (ValueError, TypeError, KeyError, RigError) as exc:
            rows[i] = _failed_row(model.couplings, str(exc))
            continue
        ok_idx.append(i)
        ops.append(op)
        couplings.append(cs)
        for b in bearings:
            stiffness[b].append(float(data["bearings"][b]["stiffness_N_per_m"]))
    return ok_idx, ops, couplings, stiffness


def _holds_at(rig, model, basis, n_modes, corner: Mapping[str, float], pmap, tooth_cache) -> bool:
    """The shared basis (of ``n_modes`` Ritz modes) within the rig's reduction tolerance at the
    structure ``corner`` (structural column -> value): against that structure's own basis of
    twice as many modes, or its full model once that basis would reach half the full model's
    size (the reference of :func:`uqspline.physics.model.prepare_systems`;
    :func:`uqspline.physics.model.reduction_error`)."""
    from uqspline.physics.model import _prepare_all, reduction_error

    try:
        m_c = build_model(_structural_rig(rig, corner, pmap), tooth_cache)
        assembled: dict = {}  # the corner's structure, assembled once for both systems
        reference = None if 4 * n_modes >= model.rotor.n_dof else _prepare_all(m_c, True, 2 * n_modes, assembled)
        error = reduction_error(m_c, _shared_system(m_c, basis, assembled=assembled)[0], reference)
    except Exception:  # noqa: BLE001 - a structure that cannot be solved: the samples go structure by structure
        return False
    return bool(error <= model.reduction_tolerance)


def _sharing(rig, model, system, frame, ok_idx, structural, pmap, tooth_cache) -> np.ndarray:
    """Which of the samples ``ok_idx`` share the basis: those whose box of octaves
    (:func:`uqspline.physics.structures.octave`) has the basis hold at every corner (each corner
    solved once per call)."""
    from uqspline.physics.structures import octave, octave_corners

    nominal = [float(rig.get(pmap.paths[c][0])) for c in structural]
    # A corner is a numerical probe, not an input: it may lie beyond the plausible magnitudes.
    probe = Rig({**rig.data, "rig": {**rig.data.get("rig", {}), "plausibility_checks": False}}, rig.path)
    verdict: dict[tuple[float, ...], bool] = {}
    out = np.zeros(len(ok_idx), dtype=bool)
    for n, i in enumerate(ok_idx):
        box = [octave(float(frame[c].iloc[i]), v0) for c, v0 in zip(structural, nominal)]
        if any(j is None for j in box):
            continue
        corners = octave_corners(box, nominal)
        for corner in corners:
            if corner not in verdict:
                verdict[corner] = _holds_at(probe, model, system.reduced.transform, system.check.n_modes,
                                            dict(zip(structural, corner)), pmap, tooth_cache)
        out[n] = all(verdict[corner] for corner in corners)
    return out


def _analyze_shared(model, systems, batch, ops, check, shortcuts) -> list[dict]:
    """The rows of the samples of ``batch``, analysed in batches of structures whose scan grids
    have the same length (a failing batch rerun sample by sample)."""
    from uqspline.physics.model import StabilityEvaluator, scan_grid_rad_s

    def run(idx):
        part_ops = [ops[j] for j in idx]
        ev = StabilityEvaluator(model, OperatingPoints.of(part_ops), systems, True, structure=batch.take(idx))
        return _results_rows(model, _analyze_batch(ev, shortcuts=shortcuts), part_ops, check)

    rows: list[dict | None] = [None] * len(ops)
    lengths = np.array([scan_grid_rad_s(model, w).size for w in batch.first_critical_speed_rad_s])
    for size in np.unique(lengths):
        members = np.flatnonzero(lengths == size)
        for start in range(0, len(members), BATCH):
            part = members[start:start + BATCH]
            try:
                for j, row in zip(part, run(part)):
                    rows[j] = row
            except Exception:  # isolate the failing sample(s): rerun one by one
                for j in part:
                    try:
                        rows[j] = run(np.array([j]))[0]
                    except Exception as exc:  # noqa: BLE001 - recorded, never raised
                        rows[j] = _failed_row(model.couplings, f"{type(exc).__name__}: {exc}")
    return rows


def _evaluate_shared(rig: Rig, frame: pd.DataFrame, pmap: ParameterMap, structural: list[str], fast: list[str],
                     shortcuts, tooth_cache: dict, rows: list) -> np.ndarray:
    """Structural samples that change only support stiffness and spline face widths, solved as one
    batch on the nominal structure's checked reduced basis (:mod:`uqspline.physics.structures`)
    where the basis holds at the corners of the sample's box of octaves. Fills ``rows`` for them
    (and for samples refused), and returns the positions of the samples left to solve structure
    by structure (every one when the rig or the fields do not allow a shared basis)."""
    from uqspline.physics.structures import stiffness_projectors, structure_batch

    everything = np.arange(len(frame))
    nominal = _shared_nominal(rig, pmap, structural, tooth_cache)
    if nominal is None:
        return everything
    model, system, bearings = nominal
    ok_idx, ops, couplings, stiffness = _shared_samples(rig, model, frame, pmap, structural, fast, bearings,
                                                        tooth_cache, rows)
    if not ok_idx:
        return everything[[r is None for r in rows]]
    share = _sharing(rig, model, system, frame, ok_idx, structural, pmap, tooth_cache)
    systems, stiff = _shared_system(model, system.reduced.transform, stiffness_projectors(model, bearings))
    batch = structure_batch(model, next(iter(systems.values())).reduced, stiff, bearings, stiffness, couplings)
    definite = batch.supercritical_speed_rad_s > 0
    for j in np.flatnonzero(share & ~definite):
        rows[ok_idx[j]] = _failed_row(model.couplings, "the sample's stiffness matrix is not positive definite")
    keep = np.flatnonzero(share & definite)
    if keep.size:
        done = _analyze_shared(model, systems, batch.take(keep), [ops[j] for j in keep], system.check, shortcuts)
        for j, row in zip(keep, done):
            rows[ok_idx[j]] = row
    return everything[[r is None for r in rows]]


@single_blas_thread
def forward(rig: Rig | str, samples: pd.DataFrame, operating_speed_rpm: float | None = None,
            speed_range_rpm: tuple[float, float] | None = None, reduced: bool = True,
            shortcuts: ThresholdShortcuts | None = None, shared_basis: bool = True) -> pd.DataFrame:
    """Evaluate the rig at every sample (row) of ``samples``; see the module docstring.

    Parameters
    ----------
    rig : a :class:`uqspline.rig.Rig` or the path of a rig file.
    samples : one column per named parameter (SI units), one row per sample.
    operating_speed_rpm : the speed at which the stability margin is taken (default: the rig's
        ``operating.max_operating_speed_rpm``).
    speed_range_rpm : the analysed range (default: the rig's ``operating.speed_range_rpm``).
    reduced : use the reduced-order model (checked against the full-order model in the tests).
    shortcuts : which parts of the threshold search may be skipped
        (:class:`uqspline.physics.model.ThresholdShortcuts`; default: every one whose conditions
        hold; ``ThresholdShortcuts(exhaustive=True)`` for the plain search).
    shared_basis : solve structural samples that change only support stiffness and spline face
        widths as one batch on the nominal structure's checked reduced basis, each sample whose
        box of octaves has the basis hold at every corner (:mod:`uqspline.physics.structures`);
        False: one structure at a time, each with its own basis.
    """
    if not isinstance(rig, Rig):
        rig = load_rig(rig)
    if not isinstance(samples, pd.DataFrame):
        raise TypeError(f"samples must be a pandas DataFrame, got {type(samples).__name__}")
    settings = {}
    if speed_range_rpm is not None:
        settings["operating.speed_range_rpm"] = [float(speed_range_rpm[0]), float(speed_range_rpm[1])]
    if operating_speed_rpm is not None:
        settings["operating.max_operating_speed_rpm"] = float(operating_speed_rpm)
    if settings:
        rig = rig.with_overrides(settings)
    pmap = ParameterMap.for_columns(rig, samples.columns)
    structural = pmap.structural_columns()
    fast = [c for c in samples.columns if c not in structural]
    rows: list[dict | None] = [None] * len(samples)
    frame = samples.reset_index(drop=True)
    tooth_cache: dict = {}  # tooth-pair stiffness per geometry, for this call's structures
    todo = np.arange(len(frame))
    if structural and reduced and shared_basis:
        todo = _evaluate_shared(rig, frame, pmap, structural, fast, shortcuts, tooth_cache, rows)
    rest = frame.iloc[todo]
    groups = ({k: todo[v] for k, v in rest.groupby(structural, sort=False, dropna=False).indices.items()}
              if structural else {(): todo})
    columns = None
    sibling_modes = None  # the basis size that converged for this call's first structure
    for key, positions in groups.items():
        positions = np.asarray(positions)
        values = dict(zip(structural, key if isinstance(key, tuple) else (key,)))
        try:
            model = build_model(_structural_rig(rig, values, pmap) if values else rig, tooth_cache)
        except (ValueError, TypeError, KeyError) as exc:
            for p in positions:
                rows[p] = _failed_row(list(rig.data.get("couplings", {})), str(exc))
            continue
        columns = columns or _output_columns(model.couplings)
        try:
            group_rows, check = _evaluate_group(model, frame.iloc[positions], pmap, fast, reduced, shortcuts, sibling_modes)
            sibling_modes = sibling_modes or check.n_modes or None
        except Exception as exc:  # noqa: BLE001 - the structure itself cannot be analysed: every sample fails
            group_rows = [_failed_row(model.couplings, f"{type(exc).__name__}: {exc}")] * len(positions)
        for p, row in zip(positions, group_rows):
            rows[p] = row
    if columns is None:
        columns = _output_columns(build_model(rig).couplings)
    out = pd.DataFrame(rows, columns=columns, index=samples.index)
    return out.astype({"censored": bool, "locked": bool, "sfd_flooded": bool, "evaluations": int, "status": str,
                       "message": str})


__all__ = ["FAILED", "NOT_APPLICABLE_OUTPUTS", "STATUSES", "ParameterMap", "forward", "may_be_missing"]
