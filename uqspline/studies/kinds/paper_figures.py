"""The model side of the paper's Figs. 10–12, 19(b) and Table 4, for each model-form option.

For every model-form variant (amplitude law, slip criterion, ω reference, unit of |Ω − wn|,
locked coupling) this computes on the reference rig:

* Fig. 10(a)/(b): threshold and first critical speed against μ, without and with external damping;
* Fig. 11(a)/(b): the same against the torque T;
* Fig. 12: against the external (SFD) damping at μ = 0.2, T = 0.4844 N·m;
* Fig. 19(b): μT against T for μ = 0.2 and 0.8 beside the slip threshold;
* Table 4: the residual SFD damping that reproduces its first row (3681 r/min at 0.4844 N·m) and
  what the model then predicts for the other torques;

and scores the paper's statements (``paper_notes.md`` §6) one by one, each as a *prediction* (it
can fail: no number was fitted or tuned to it) or a *consistency check* (it holds by tuning or by
construction, e.g. the tuned first critical speed or γ = μT/0.48 ≥ 1 under the constant slip
criterion), with the reason in a ``why`` column. The external damping
levels of Figs. 10(b)/11(b) are given as fractions of the damping that just stabilises the rotor
at μ = 0.2, T = 0.4844 N·m (the paper does not print its levels, and the variants need damping
that differs by orders of magnitude).
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd
from scipy.optimize import brentq

from uqspline.forward import forward
from uqspline.util.log import stage
from uqspline.rig import Rig

log = logging.getLogger(__name__)
PAPER_CRITICAL_RPM = 3268.0
TABLE4 = ((0.4844, 3681.0), (1.0, 3519.0), (3.0, None), (5.0, None), (8.0, None))  # (T N·m, threshold r/min or stable)

VARIANTS: dict[str, dict[str, Any]] = {
    "X0_constant": {"model.amplitude_law": "X0", "model.slip_criterion": "constant"},
    "X0_constant_rigid": {"model.amplitude_law": "X0", "model.slip_criterion": "constant", "model.locked_coupling": "rigid"},
    "X0_speed": {"model.amplitude_law": "X0", "model.slip_criterion": "speed"},
    "clearance_constant": {"model.amplitude_law": "clearance", "model.slip_criterion": "constant"},
    "clearance_none": {"model.amplitude_law": "clearance", "model.slip_criterion": "none"},
    "clearance_none_rpm": {"model.amplitude_law": "clearance", "model.slip_criterion": "none", "model.omega_unit": "rpm"},
    "clearance_none_whirl": {"model.amplitude_law": "clearance", "model.slip_criterion": "none", "model.omega_reference": "whirl"},
}


@dataclass(frozen=True)
class FigureGrids:
    """Grids of the reproduced figures (the paper's axes)."""

    mu: tuple[float, ...] = (0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8)
    torque_Nm: tuple[float, ...] = (0.2, 0.4844, 0.75, 1.0, 1.5, 2.0, 3.0, 5.0)
    damping_fractions: tuple[float, ...] = (0.25, 0.5, 0.75)  # of the stabilising damping
    damping_sweep_fractions: tuple[float, ...] = (0.0, 0.1, 0.2, 0.35, 0.5, 0.65, 0.8, 0.9, 0.97, 1.05, 1.5)


@dataclass
class VariantResult:
    name: str
    overrides: dict
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    statements: list[dict] = field(default_factory=list)
    stabilising_damping_N_s_per_m: float = math.nan
    table4_residual_damping_N_s_per_m: float = math.nan
    slip_criterion: str = "constant"  # the rig's model.slip_criterion after the overrides
    slip_threshold_Nm: float = math.nan  # the smallest slip threshold of the couplings
    bearing_damping_N_s_per_m: float = 0.0  # the bearings' damping, summed: stationary damping besides the SFD


def _run(rig: Rig, **columns) -> pd.DataFrame:
    n = max(len(np.atleast_1d(v)) for v in columns.values())
    df = pd.DataFrame({k: np.broadcast_to(np.asarray(v, dtype=float), (n,)) for k, v in columns.items()})
    out = forward(rig, df)
    failed = out[out["status"] == "failed"]
    if len(failed):
        raise RuntimeError(f"{len(failed)} evaluations failed: {failed['message'].iloc[0]}")
    return pd.concat([df, out.drop(columns=[c for c in out.columns if c in df.columns])], axis=1)


def _threshold(rig: Rig, mu: float, torque: float, damping: float) -> float:
    """Threshold speed (r/min), +inf when stable in the range."""
    r = _run(rig, mu=mu, torque_Nm=torque, sfd_damping_N_s_per_m=damping).iloc[0]
    return math.inf if r["censored"] else float(r["threshold_speed_rpm"])


def stabilising_damping(rig: Rig, mu: float = 0.2, torque: float = 0.4844, upper: float = 1e6) -> float:
    """Smallest SFD damping (N·s/m) at which the rotor is stable over the whole range."""
    lo, hi = 0.0, 1e-8
    while math.isfinite(_threshold(rig, mu, torque, hi)):
        lo, hi = hi, hi * 10
        if hi > upper:
            return math.inf
    for _ in range(40):  # bisection on a log scale once bracketed
        mid = math.sqrt(max(lo, hi * 1e-3) * hi) if lo > 0 else hi / 10
        if math.isfinite(_threshold(rig, mu, torque, mid)):
            lo = mid
        else:
            hi = mid
        if lo > 0 and hi / lo < 1.0005:
            break
    return hi


def damping_for_threshold(rig: Rig, target_rpm: float, mu: float, torque: float, c_stable: float) -> float:
    """SFD damping that puts the threshold at ``target_rpm`` (NaN if unreachable)."""
    def f(c):
        th = _threshold(rig, mu, torque, c)
        return (th if math.isfinite(th) else 1e9) - target_rpm

    lo = 0.0
    if f(lo) > 0 or not math.isfinite(c_stable):
        return math.nan
    hi = c_stable
    if f(hi) < 0:
        return math.nan
    return brentq(f, lo, hi, xtol=max(c_stable * 1e-7, 1e-12), rtol=1e-7)


def run_variant(rig: Rig, name: str, overrides: Mapping[str, Any], grids: FigureGrids = FigureGrids()) -> VariantResult:
    """All reproduced figures and statement checks for one model-form variant."""
    r = rig.with_overrides(dict(overrides))
    res = VariantResult(name, dict(overrides), slip_criterion=str(r.get("model.slip_criterion")),
                        slip_threshold_Nm=min((float(c.get("slip_threshold_Nm", math.nan))
                                               for c in r.get("couplings").values()), default=math.nan),
                        bearing_damping_N_s_per_m=sum(float(b.get("damping_N_s_per_m", 0.0))
                                                      for b in r.get("bearings").values()))
    c_stab = stabilising_damping(r)
    res.stabilising_damping_N_s_per_m = c_stab
    levels = [f * c_stab for f in grids.damping_fractions] if math.isfinite(c_stab) else [0.0]
    mu = np.array(grids.mu)
    T = np.array(grids.torque_Nm)
    t10a = _run(r, mu=mu, torque_Nm=0.4844, sfd_damping_N_s_per_m=0.0)
    t10b = pd.concat([_run(r, mu=mu, torque_Nm=0.4844, sfd_damping_N_s_per_m=c) for c in levels], ignore_index=True)
    t11a = _run(r, mu=0.2, torque_Nm=T, sfd_damping_N_s_per_m=0.0)
    t11b = pd.concat([_run(r, mu=0.2, torque_Nm=T, sfd_damping_N_s_per_m=c) for c in levels], ignore_index=True)
    sweep = np.array(grids.damping_sweep_fractions) * (c_stab if math.isfinite(c_stab) else 1.0)
    t12 = _run(r, mu=0.2, torque_Nm=0.4844, sfd_damping_N_s_per_m=sweep)
    # Fig. 19(b): μT against T and the model's own slip decision (γ < 1) along T at μ = 0.2, 0.8.
    t_grid = np.round(np.arange(0.1, 8.0001, 0.1), 10)
    t19 = pd.concat([_run(r, mu=m, torque_Nm=t_grid, sfd_damping_N_s_per_m=0.0).assign(friction_coefficient=m)
                     for m in (0.2, 0.8)], ignore_index=True)
    t19["mu_T_Nm"] = t19["friction_coefficient"] * t19["torque_Nm"]
    t19["slipping"] = ~t19["locked"]
    c4 = damping_for_threshold(r, TABLE4[0][1], 0.2, TABLE4[0][0], c_stab)
    res.table4_residual_damping_N_s_per_m = c4
    rows = []
    for t, paper in TABLE4:
        # whether the coupling locks does not depend on the damping: the stable rows are computed
        # (at no SFD damping) even when no damping reproduces row 1
        c = c4 if math.isfinite(c4) else (0.0 if paper is None else math.nan)
        if math.isfinite(c):
            o = _run(r, mu=0.2, torque_Nm=t, sfd_damping_N_s_per_m=c).iloc[0]
            model = None if o["censored"] else float(o["threshold_speed_rpm"])
            status, gamma = o["status"], float(o["friction_torque_ratio"])
        else:
            model, status, gamma = None, "no damping reproduces row 1", math.nan
        rows.append({"torque_Nm": t, "paper_threshold_rpm": paper, "model_threshold_rpm": model, "model_status": status,
                     "friction_torque_ratio": gamma, "residual_sfd_damping_N_s_per_m": c4, "sfd_damping_N_s_per_m": c,
                     "relative_error": (model - paper) / paper if (model is not None and paper is not None) else None})
    t4 = pd.DataFrame(rows)
    res.tables = {"fig10a": t10a, "fig10b": t10b, "fig11a": t11a, "fig11b": t11b, "fig12": t12, "fig19b": t19, "table4": t4}
    res.statements = score_statements(res)
    return res


CONSISTENCY, PREDICTION = "consistency", "prediction"

#: Why each statement is of its kind; the locking statements depend on the slip criterion
#: (:func:`_locking_kind`).
WHY = {
    "critical": "tuned: the stiffness of bearing b1 is set so that the model's first critical speed is 3268 r/min",
    "critical_independent": ("by construction: the first critical speed is computed once, from the undamped rotor "
                             "without friction terms, which μ, T and the SFD damping do not enter"),
    "no_damping": ("by construction: with nothing but the SFD (off here) to damp the rotor, any rotating (friction) "
                   "damping destabilises forward whirl from the critical speed on, so the threshold sits at wn "
                   "whatever μ and T; it fails only where the coupling locks near wn"),
    "no_damping_bearings": ("can fail: the bearings' damping ({:g} N·s/m in all) is stationary damping, so the "
                            "threshold lies above wn by an amount that depends on μ and T"),
    "mu_zero": "by construction: at μ = 0 the friction terms vanish and nothing else in the rig destabilises",
    "onset": ("structural: the friction's destabilising term grows with μ and the SFD damping stabilises, so the onset "
              "μ cannot fall as the damping grows; the levels are fractions of the damping that stabilises at "
              "μ = 0.2, which puts every onset at or below 0.2; it fails only where friction cannot destabilise the "
              "rotor at all"),
    "shape": ("trend shape set by no fitted number: it can fail, and does for the clearance law (but the X0 law was "
              "chosen among these variants because it gives the shapes)"),
    "row1": "fitted: the residual SFD damping of the unsupplied damper is solved for this row",
    "row2": "out of sample: predicted with the damping fitted to row 1; nothing is tuned to this row",
}
_NEVER_LOCKS = ("fails by construction: without a slip criterion the coupling never locks, so friction acts at "
                "every torque")
_SPEED_LOCK = ("a prediction of Eq. 72 evaluated at every speed: whether the coupling locks depends on the speed and "
               "the eccentricity, not on μT alone")


def _statement(res: VariantResult, statement: str, kind: str, why: str, reproduced, value: str,
               error: float = math.nan) -> dict:
    return {"variant": res.name, "statement": statement, "kind": kind, "reproduced": bool(reproduced),
            "model_value": value, "relative_error": error, "why": why}


def _finite_thresholds(df):
    return df.loc[~df["censored"], "threshold_speed_rpm"].to_numpy()


def _decreasing(df: pd.DataFrame, x: str, wn: float) -> list[bool]:
    """Per damping level: the threshold falls strictly along ``x`` while slipping, by > 1 % of wn
    (the paper's curves fall by hundreds of r/min; a 1 r/min creep just above wn is the binary
    behaviour)."""
    scores = []
    for _, g in df.groupby("sfd_damping_N_s_per_m"):
        g = g[(g["friction_torque_ratio"] < 1) & (~g["censored"])].sort_values(x)
        if len(g) >= 3:
            th = g["threshold_speed_rpm"].to_numpy()
            scores.append(bool(np.all(np.diff(th) < 0) and th[0] - th[-1] > 0.01 * wn))
    return scores


def _onset(df: pd.DataFrame, x: str) -> list[float]:
    """Per damping level (ascending): the smallest ``x`` at which the rotor is unstable."""
    vals = []
    for _, g in df.groupby("sfd_damping_N_s_per_m"):
        unstable = g[~g["censored"]]
        vals.append(float(unstable[x].min()) if len(unstable) else math.inf)
    return vals


def _shape_predictions(res: VariantResult, wn: float) -> list[dict]:
    """The trend shapes of Figs. 10(b), 11(b) and 12."""
    t = res.tables
    s10 = _decreasing(t["fig10b"], "mu", wn)
    s11 = _decreasing(t["fig11b"], "torque_Nm", wn)
    s12 = t["fig12"].sort_values("sfd_damping_N_s_per_m")
    th12 = s12.loc[~s12["censored"], "threshold_speed_rpm"].to_numpy()
    rises = (len(th12) >= 3 and bool(np.all(np.diff(th12) > 0)) and th12[-1] - th12[0] > 0.02 * wn
             and bool(s12["censored"].iloc[-1]))
    return [
        _statement(res, "with external damping the threshold decreases with μ, by more than 1 % of wn (Fig. 10b)",
                   PREDICTION, WHY["shape"], bool(s10) and all(s10), f"{sum(s10)}/{len(s10)} damping levels"),
        _statement(res, "with external damping the threshold decreases with T while slipping, by more than 1 % of wn "
                   "(Fig. 11b)", PREDICTION, WHY["shape"], bool(s11) and all(s11),
                   f"{sum(s11)}/{len(s11)} damping levels"),
        _statement(res, "threshold increases with external damping, by more than 2 % of wn before the rotor is stable "
                   "(Fig. 12)", PREDICTION, WHY["shape"], rises,
                   f"stabilising damping {res.stabilising_damping_N_s_per_m:.3g} N·s/m"),
    ]


def _construction_checks(res: VariantResult, wn: float) -> list[dict]:
    """The statements that hold by tuning or by the model's construction (the threshold without
    external damping only while no bearing is damped: with damped bearings it is a prediction)."""
    t = res.tables
    wn_all = pd.concat([t["fig10a"], t["fig10b"], t["fig11a"], t["fig12"]])["first_critical_speed_rpm"]
    spread = (wn_all.max() - wn_all.min()) / wn
    a = pd.concat([t["fig10a"][t["fig10a"]["mu"] > 0], t["fig11a"]])
    a_slip = a[a["friction_torque_ratio"] < 1]
    th = _finite_thresholds(a_slip)
    just_above = (len(th) == len(a_slip) and len(th) > 0 and (th.max() - th.min()) < 0.005 * wn
                  and th.min() > wn * 0.999 and th.max() < wn * 1.03)
    zero = t["fig10a"][t["fig10a"]["mu"] == 0]
    on = _onset(t["fig10b"], "mu")
    crit_err = (wn - PAPER_CRITICAL_RPM) / PAPER_CRITICAL_RPM
    c_bearings = res.bearing_damping_N_s_per_m
    no_damping = (CONSISTENCY, WHY["no_damping"]) if not c_bearings > 0 else (
        PREDICTION, WHY["no_damping_bearings"].format(c_bearings))
    return [
        _statement(res, "first critical speed 3268 r/min (±0.5 %)", CONSISTENCY, WHY["critical"],
                   abs(crit_err) < 0.005, f"{wn:.1f} r/min", crit_err),
        _statement(res, "first critical speed independent of μ, T and external damping (< 0.5 %)", CONSISTENCY,
                   WHY["critical_independent"], spread < 0.005, f"spread {spread:.2%}"),
        _statement(res, "no external damping: threshold just above the critical speed, independent of μ and T",
                   *no_damping, just_above,
                   f"{th.min():.0f}–{th.max():.0f} r/min" if len(th) else "no threshold"),
        _statement(res, "μ = 0 (no friction): stable", CONSISTENCY, WHY["mu_zero"], bool(zero["censored"].all()),
                   zero["status"].iloc[0] if len(zero) else "-"),
        _statement(res, "stable until μ exceeds a value that grows with the damping (Fig. 10b)", CONSISTENCY,
                   WHY["onset"], len(on) >= 2 and all(b >= a for a, b in zip(on, on[1:])) and on[-1] > on[0],
                   ", ".join(f"{v:g}" for v in on)),
    ]


def _gamma_is_mu_T_over_threshold(df: pd.DataFrame, mu, threshold_Nm: float) -> bool:
    gamma = df["friction_torque_ratio"].to_numpy(dtype=float)
    expected = np.asarray(mu, dtype=float) * df["torque_Nm"].to_numpy(dtype=float) / threshold_Nm
    return bool(len(gamma)) and bool(np.allclose(gamma, expected, rtol=1e-9, atol=0))


def _locking_kind(res: VariantResult, table: pd.DataFrame, mu) -> tuple[str, str]:
    """Kind and reason of a statement about locking, from the variant's slip criterion; under the
    constant criterion, whether the model's γ and locking really are the arithmetic μT/threshold ≥ 1."""
    if res.slip_criterion == "none":
        return CONSISTENCY, _NEVER_LOCKS
    if res.slip_criterion != "constant":
        return PREDICTION, _SPEED_LOCK
    thr = res.slip_threshold_Nm
    if not len(table):
        return CONSISTENCY, f"arithmetic γ = μT/{thr:g} N·m ≥ 1 under the constant slip criterion; not evaluated"
    if not _gamma_is_mu_T_over_threshold(table, mu, thr):
        return PREDICTION, f"constant slip criterion, but the model's γ is not μT/{thr:g} N·m here: not arithmetic"
    gamma = table["friction_torque_ratio"].to_numpy(dtype=float)
    locked = table["locked"].to_numpy(dtype=bool) if "locked" in table else table["model_status"].eq("locked").to_numpy()
    if not np.all(locked == (gamma >= 1)):
        return PREDICTION, "constant slip criterion, but the model does not lock exactly where γ ≥ 1: not arithmetic"
    return CONSISTENCY, (f"arithmetic: γ = μT/{thr:g} N·m (checked: the model's γ equals it), and the constant slip "
                         "criterion locks the coupling exactly where γ ≥ 1")


def _table4_statements(res: VariantResult) -> list[dict]:
    """Row 1 (fitted), row 2 (predicted) and the stable rows of Table 4."""
    t4 = res.tables["table4"]
    out = []
    for torque, paper in TABLE4[:2]:
        row = t4[t4["torque_Nm"] == torque].iloc[0]
        model, err = row["model_threshold_rpm"], row["relative_error"]
        known = model is not None and not pd.isna(model)
        err = float(err) if err is not None and not pd.isna(err) else math.nan
        fitted = torque == TABLE4[0][0]
        value = (f"{model:.0f} r/min " + ("(fitted)" if fitted else f"({100 * err:+.1f} %)".replace("-", "−"))
                 if known else str(row["model_status"]))
        statement = (f"Table 4: {torque:g} N·m threshold {paper:.0f} r/min "
                     + ("(row 1, fitted: within 0.1 %)" if fitted else "within 5 % (after fitting row 1's residual damping)"))
        out.append(_statement(res, statement, CONSISTENCY if fitted else PREDICTION,
                              WHY["row1" if fitted else "row2"], abs(err) < (0.001 if fitted else 0.05), value, err))
    locked = t4[t4["torque_Nm"] >= 3]
    known = locked[locked["friction_torque_ratio"].notna()]
    kind, why = _locking_kind(res, known, 0.2)
    if len(known) < len(locked):
        why += " (some rows could not be computed)"
    elif kind == CONSISTENCY and res.slip_criterion == "constant":
        why += ": γ = " + ", ".join(f"{g:.2f}" for g in known["friction_torque_ratio"])
    out.append(_statement(res, "Table 4: stable (locked) at T = 3, 5, 8 N·m", kind, why,
                          bool((locked["model_status"] == "locked").all()), ", ".join(locked["model_status"].astype(str))))
    return out


def _fig19b_statement(res: VariantResult) -> dict:
    """Fig. 19(b): the torque from which the coupling stays locked, at μ = 0.2 and 0.8."""
    s19 = res.tables["fig19b"]
    lock_t = {}
    for m in (0.2, 0.8):
        g = s19[s19.friction_coefficient == m].sort_values("torque_Nm")
        last_slip = np.flatnonzero(g["slipping"].to_numpy())  # all larger torques locked
        lock_t[m] = float(g["torque_Nm"].iloc[last_slip[-1] + 1]) if last_slip.size and last_slip[-1] + 1 < len(g) else (
            float(g["torque_Nm"].iloc[0]) if not last_slip.size else math.inf)
    kind, why = _locking_kind(res, s19, s19["friction_coefficient"])
    if kind == CONSISTENCY and res.slip_criterion == "constant":
        why += f", i.e. from T = {res.slip_threshold_Nm:g}/μ = 2.4 and 0.6 N·m (on a 0.1 N·m grid)"
    return _statement(res, "no slip above T = 2.4 N·m at μ = 0.2 and 0.6 N·m at μ = 0.8 (Fig. 19b)", kind, why,
                      abs(lock_t[0.2] - 2.4) <= 0.1 + 1e-9 and abs(lock_t[0.8] - 0.6) <= 0.1 + 1e-9,
                      f"locked from {lock_t[0.2]:g} / {lock_t[0.8]:g} N·m")


def score_statements(res: VariantResult) -> list[dict]:
    """The paper's statements (§6 of paper_notes) checked against a variant's tables, each with
    its kind: a ``prediction`` can fail (no number was fitted or tuned to it), a ``consistency``
    check holds by tuning or by construction; ``why`` says which. Predictions come first."""
    wn = float(res.tables["fig10a"]["first_critical_speed_rpm"].iloc[0])
    table4 = _table4_statements(res)
    return (_shape_predictions(res, wn) + [table4[1]] + _construction_checks(res, wn)
            + [table4[0], table4[2], _fig19b_statement(res)])


# --- figures ---------------------------------------------------------------------------------

def run_paper_figures(study: Any, rig: Rig, out_dir: str | Path, quiet: bool = False,
                      variants: Mapping[str, Mapping[str, Any]] | None = None) -> pd.DataFrame:
    """Compute every variant, write CSV and PNG per figure under ``out_dir/<variant>/``, plus
    ``statements.csv`` (the paper's statements × variants, each with its ``kind`` and ``why``) and
    the page (``index.html``, ``summary.md``). Returns the statements table. ``study`` may carry a
    ``variants`` list (names of :data:`VARIANTS`)."""
    from uqspline.report.figures import save_figure
    from uqspline.report.sections.paper_figures import figures, page
    from uqspline.util.atomic import atomic_write_dataframe

    options = study.tables.get("paper_figures", {}) if hasattr(study, "tables") else dict(study or {})
    chosen = variants or {k: VARIANTS[k] for k in options.get("variants", VARIANTS)}
    out = Path(out_dir)
    results = []
    for name, ov in chosen.items():
        if not quiet:
            stage(log, len(results) + 1, len(chosen), f"model-form variant {name}")
        results.append(run_variant(rig, name, ov))
    statements = pd.DataFrame([s for r in results for s in r.statements])
    out.mkdir(parents=True, exist_ok=True)
    for r in results:
        (out / r.name).mkdir(parents=True, exist_ok=True)
        for key, table in r.tables.items():
            atomic_write_dataframe(table, out / r.name / f"{key}.csv")
        for key, fig in figures(r).items():
            save_figure(fig, out / r.name / f"{key}.png")
    atomic_write_dataframe(statements, out / "statements.csv")
    page(results, statements, figure_dir=out).write(out)
    return statements


def validate(study: Any) -> None:
    """The variants named in ``[paper_figures]`` exist."""
    from uqspline.studies.schema import SchemaError

    for name in study.tables.get("paper_figures", {}).get("variants", ()):
        if name not in VARIANTS:
            raise SchemaError("paper_figures.variants", f"unknown variant {name!r} (known: {', '.join(VARIANTS)})")


def run(run: Any) -> Mapping[str, Any] | None:
    """``kind = "paper_figures"``: :func:`run_paper_figures` on the study's rig."""
    from uqspline.report.sections.paper_figures import headline, scorecard

    statements = run_paper_figures(run.study, run.study.rig, run.output_dir, run.quiet)
    card = scorecard(statements)
    errors = {str(r.variant): float(r.table4_1Nm_relative_error) for r in card.itertuples()}
    return {"returned": {"rows": len(statements), "columns": [str(c) for c in statements.columns]},
            "headline": {"scorecard": headline(statements),
                         "predictions": dict(zip(card["variant"], card["predictions"])),
                         "consistency": dict(zip(card["variant"], card["consistency"])),
                         "table4_1Nm_relative_error": {k: (v if math.isfinite(v) else None) for k, v in errors.items()}}}
