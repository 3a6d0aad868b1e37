"""The second half of the risk page: design-review checks, what drives the risk, the actions, and
the method with the surrogate's error (each function adds one block to a
:class:`~uqspline.report.sections.risk_results.RiskPage`)."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from uqspline.report.figures import plot_sobol_total
from uqspline.report.sections.risk_figures import figure_histogram, setting_display
from uqspline.report.sections.risk_results import ActionResult, CriticalResult, RiskPage

__all__ = ["add_actions_section", "add_method_section", "add_ranking_section", "add_review_section",
           "add_validation_table"]


# ----------------------------------------------------------------------------------------------
# Design-review checks
# ----------------------------------------------------------------------------------------------
def _higher_text(page: RiskPage) -> str:
    higher = page.results.higher_critical_speeds_rpm
    if higher:
        return ", ".join(f"{c:.0f}" for c in higher) + " r/min (AF taken as ∞, the strictest requirement)"
    return f"none below {page.results.config.critical_modes_up_to_rpm:g} r/min"


def _add_separation_paragraph(page: RiskPage, crit: CriticalResult) -> None:
    cfg = page.results.config
    check = crit.check
    page.report.add_paragraph(
        f"Separation margin of the critical speeds from the operating range {cfg.min_operating_speed_rpm:g}–"
        f"{page.mcos:g} r/min. Rule: {check.rule}. The first critical speed comes from {crit.n} samples of the "
        f"structural inputs ({', '.join(cfg.critical_space.names)}); its amplification factor AF from the "
        "half-power points of the unbalance response at the sample's SFD damping (computed at "
        + ", ".join(f"{c:.3g} N·s/m → AF {a:.3g}" for c, a in zip(crit.damping_grid, crit.af_grid))
        + ", interpolated in log–log between). Higher critical speeds of the nominal structure: "
        + _higher_text(page) + f". {check.statement()}.")


def _add_separation_figure(page: RiskPage, crit: CriticalResult) -> None:
    first = crit.first
    page.report.add_figure(figure_histogram(first["actual_margin"] * 100,
                                            xlabel="Separation margin of the first critical speed below the range (%)",
                                            limits=[(float(np.median(first["required_margin"])) * 100,
                                                     "required margin (median over samples)")]),
                           caption="Distribution of the first critical speed's separation margin (N_min − Nc)/N_min "
                                   "against the API requirement.")


def _add_separation_tables(page: RiskPage, crit: CriticalResult) -> None:
    page.add_table(crit.quantiles, caption="First critical speed (r/min), its separation margin and the "
                          "required margin (fractions) and AF: 5 %, 50 % and 95 % points over the structural samples")
    violation = pd.DataFrame([{"check": "separation margin", **crit.violation}])
    page.add_table(violation, caption="Separation-margin rule: P(violated) with its Monte Carlo interval")


def _add_separation(page: RiskPage) -> None:
    crit = page.results.critical
    if crit is None:
        page.report.add_paragraph("No [risk.critical_speeds] samples: the separation margin is checked at the nominal "
                                  "structure only.")
        return
    page.key_results["API separation margin, P(rule violated)"] = crit.check.statement()
    _add_separation_paragraph(page, crit)
    _add_separation_figure(page, crit)
    _add_separation_tables(page, crit)


def _add_log_decrement_paragraph(page: RiskPage) -> None:
    page.report.add_paragraph(
        f"Log decrement at MCOS = {page.mcos:g} r/min against the API 617 acceptance level δ ≥ "
        f"{page.results.config.log_decrement_minimum:g}, read two ways: the stability margin (stability_margin), "
        "the smallest log decrement over every mode — forward and backward, up to twice the top of the analysed "
        "range, and any growing mode; negative exactly when some mode grows at MCOS — and the log decrement of the "
        "first forward whirl mode (first_forward_log_decrement), the mode the couplings destabilise on this rig. "
        "The rig's rolling bearings carry only a small damping (Krämer's rule, in the rig's assumptions), so modes "
        "far from the SFD stay lightly damped whatever the friction: where the all-mode margin fails the limit and "
        "the first forward mode passes it, another mode decides the API check, not the spline.")


def _add_log_decrement_figures(page: RiskPage) -> None:
    ref, minimum = page.results.reference, page.results.config.log_decrement_minimum
    page.report.add_figure(
        figure_histogram(ref["stability_margin"], xlabel="stability margin at MCOS (smallest log decrement, every mode)",
                         limits=[(minimum, f"API limit δ = {minimum:g}"), (0.0, "δ = 0 (onset)")]),
        caption=f"Distribution of the stability margin (smallest log decrement over every mode) at MCOS, "
                f"reference point ({len(ref)} samples).")
    if "first_forward_log_decrement" in ref:
        page.report.add_figure(
            figure_histogram(ref["first_forward_log_decrement"], xlabel="log decrement of the first forward mode at MCOS",
                             limits=[(minimum, f"API limit δ = {minimum:g}"), (0.0, "δ = 0")]),
            caption="Distribution of the first forward mode's log decrement (first_forward_log_decrement) at MCOS, "
                    "reference point: the mode the spline friction destabilises on this rig.")


def add_review_section(page: RiskPage) -> None:
    """The API separation-margin and log-decrement checks."""
    page.report.add_heading("Design-review checks (API 617 / API 684 style)")
    _add_separation(page)
    _add_log_decrement_paragraph(page)
    _add_log_decrement_figures(page)
    page.add_table(page.results.log_decrement, caption=f"Log-decrement rule δ ≥ "
                          f"{page.results.config.log_decrement_minimum:g} at MCOS: the distribution (median, 5 % and "
                          "95 % points) and P(below the limit) with its Monte Carlo interval")


# ----------------------------------------------------------------------------------------------
# What drives the risk
# ----------------------------------------------------------------------------------------------
def _add_sensitivity_study(page: RiskPage) -> None:
    sens = page.results.sensitivity
    page.report.add_paragraph(
        f"From the sensitivity study ({sens.file}, SHA-256 {sens.sha256[:16]}…): Sobol' indices (SALib, Saltelli) of "
        "the smooth quantities the risk rests on, over that study's own input space (inputs: "
        f"{sens.inputs}). The stability margin is the smallest log decrement over every mode (on this rig the first "
        "forward mode's while it is the least stable): what moves it moves the threshold and the risk while the "
        "couplings slip; locking, which the risk below also counts, is outside that study's ranges.")
    for output, rows in sens.by_output:
        shown = rows[[c for c in ("parameter", "ST", "ST_conf", "S1", "S1_conf", "n_base", "n_evaluations")
                      if c in rows.columns]]
        page.report.add_figure(plot_sobol_total(list(rows["parameter"].astype(str)), rows["ST"],
                                                rows["ST_conf"] if "ST_conf" in rows else None,
                                                first=rows["S1"] if "S1" in rows else None,
                                                first_conf=rows["S1_conf"] if "S1_conf" in rows else None),
                               caption=f"Sobol' indices of {output} from the sensitivity study ({sens.name}); error "
                                       "bars: bootstrap confidence half-widths.")
        page.add_table(shown, caption=f"Sobol' indices of {output} from the sensitivity study, ranked by the "
                                             "total index")


def _add_surrogate_ranking(page: RiskPage) -> None:
    r, idx = page.results, page.results.sobol
    page.report.add_paragraph(
        ("No sensitivity report under " + r.sensitivity_dir + ". " if r.sensitivity is None else "")
        + f"Over this report's envelope, from the surrogate: Sobol' indices (SALib, Saltelli sampling with N = "
        f"{r.config.sobol_n_base}, Jansen total index, bootstrap intervals) of the classifier's P(unstable up to "
        "MCOS | inputs), with the operating settings uniform over their ranges and the uncertain inputs from "
        f"the {r.source.kind}. They rank what moves the probability of instability, locking included; they "
        "inherit the surrogate's error (see its validation against Monte Carlo below).")
    page.report.add_figure(plot_sobol_total(list(idx["input"]), idx["ST"], idx["ST_conf"], first=idx["S1"],
                                            first_conf=idx["S1_conf"]),
                           caption="Sobol' total (and first-order) indices of P(unstable up to MCOS) over the "
                                   "envelope, from the surrogate; error bars: bootstrap confidence half-widths.")
    page.add_table(idx[["input", "ST", "ST_conf", "S1", "S1_conf"]],
                          caption="Sobol' indices of P(unstable up to MCOS) over the envelope from the surrogate, "
                                  "ranked by the total index")
    page.key_results["strongest driver (surrogate, total Sobol' index)"] = (
        f"{idx['input'].iloc[0]} (S_T = {idx['ST'].iloc[0]:.2f}), then {idx['input'].iloc[1]} "
        f"(S_T = {idx['ST'].iloc[1]:.2f})" if len(idx) > 1 else str(idx["input"].iloc[0]))


def add_ranking_section(page: RiskPage) -> None:
    """The Sobol' indices of a sensitivity study (when there is one) and of the surrogate."""
    r = page.results
    page.report.add_heading("What drives the risk")
    if r.sensitivity is not None:
        _add_sensitivity_study(page)
    if r.sobol is not None:
        _add_surrogate_ranking(page)
    elif r.sensitivity is None:
        page.report.add_paragraph(f"No ranking: no sensitivity report under {r.sensitivity_dir} and no surrogate "
                                  f"({r.surrogate_note or 'disabled'}).")


# ----------------------------------------------------------------------------------------------
# Actions and method
# ----------------------------------------------------------------------------------------------
def _add_actions_paragraph(page: RiskPage) -> None:
    from uqspline.uq.risk import samples_needed_for_zero_failures

    cfg = page.results.config
    needed = samples_needed_for_zero_failures(cfg.target, cfg.confidence)
    page.report.add_paragraph(
        f"Target: P(unstable at any speed up to MCOS = {page.mcos:g} r/min) < {cfg.target:g}, shown when the "
        f"one-sided {page.level_txt} Clopper–Pearson upper bound is below it "
        f"(uqspline.uq.risk.minimum_setting_for_target); with no unstable sample that needs n ≥ {needed} per "
        "level, which is why levels with no instability in their first samples got more (stage 2). Each level's "
        "bound holds at its own confidence; over m levels at once the confidence is at least 1 − "
        f"m·{100 * (1 - cfg.confidence):g} % (Bonferroni). Between tested levels the statement relies on the risk "
        "changing monotonically, which the table lets you check.")


def _action_row(page: RiskPage, a: ActionResult) -> dict[str, object]:
    label, scale, unit = setting_display(a.spec.parameter)
    page.key_results[f"action: {label}"] = (f"{label} = {a.setting * scale:g} {unit}".strip()
                                            if a.setting is not None else "none meets the target")
    return {"setting": label, "direction": a.spec.action, "other settings": page.fixed_text(a.spec.fixed),
            "chosen_level": (a.setting * scale) if a.setting is not None else math.nan, "unit": unit,
            "band": a.band_text, "explanation": a.explanation, "over the envelope": a.envelope_check}


def add_actions_section(page: RiskPage) -> None:
    """Per map with an action: the chosen level, its band and what it rests on."""
    cfg = page.results.config
    page.report.add_heading(f"Actions: settings that keep P(unstable) below {cfg.target:g}")
    _add_actions_paragraph(page)
    if not page.results.actions:
        page.report.add_paragraph("No map has an action configured (risk.maps.NAME.action).")
        return
    actions = pd.DataFrame([_action_row(page, a) for a in page.results.actions])
    for _, r in actions.iterrows():
        page.report.add_paragraph(f"{r['setting']} ({r['direction']} qualifying level; {r['other settings']}): "
                                  f"{r['explanation']} Band: {r['band']}. {r['over the envelope']}")
    page.add_table(actions[["setting", "direction", "chosen_level", "unit", "band"]],
                          caption=f"Actions found for the target {cfg.target:g} at {page.level_txt} confidence")


def _add_resolution_paragraph(page: RiskPage) -> None:
    cfg, n_ref = page.results.config, len(page.results.reference)
    conf, target = cfg.confidence, cfg.target
    page.report.add_paragraph(
        f"Monte Carlo resolution: with n samples and no unstable one, the {page.level_txt} one-sided bound is "
        f"1 − (1 − {conf:g})^(1/n) ≈ {-math.log(1 - conf):.1f}/n, e.g. {3.0 / max(n_ref, 1):.1e} for the "
        f"{n_ref} reference samples; a probability of {target:g} with ±10 % relative error would need about "
        f"{int(round(0.9 / target / 0.01)):d} samples per cell. Below that resolution the page states bounds, "
        "not zeros, and shows the surrogate beside the Monte Carlo numbers.")


def _add_validation(page: RiskPage) -> None:
    v = page.results.validation
    inside = int(v["surrogate_in_mc_ci"].sum())
    page.report.add_paragraph(f"Surrogate against Monte Carlo: the surrogate's estimate lies inside the "
                              f"{page.level_txt} Monte Carlo interval in {inside} of {len(v)} map cells; largest "
                              f"|difference| {float((v['surrogate_p'] - v['mc_p']).abs().max()):.2g}. Where they "
                              "disagree, the Monte Carlo number is the one to trust; the surrogate's own error is not "
                              "in its interval (the table is in the appendix).")


def add_validation_table(page: RiskPage) -> None:
    """The surrogate against Monte Carlo per map cell (for the appendix), if there is a surrogate."""
    v = page.results.validation
    if v is None:
        return
    page.report.add_heading("The surrogate against Monte Carlo: the table")
    page.add_table(v, caption="Surrogate (classifier) against Monte Carlo, per map cell at MCOS")


def add_method_section(page: RiskPage) -> None:
    """The Monte Carlo resolution, the surrogate and its agreement with the Monte Carlo cells."""
    page.report.add_heading("Method, resolution and the surrogate's error")
    _add_resolution_paragraph(page)
    if page.results.surrogate_note:
        page.report.add_paragraph(page.results.surrogate_note)
    if page.results.validation is not None:
        _add_validation(page)
