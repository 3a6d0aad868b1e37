"""The risk report page: :func:`risk_report` turns :class:`~.risk_results.RiskResults` into a
:class:`~uqspline.report.page.Report`, one block (a table, a figure, a paragraph) per function.

The page, in order: the verdict (question, answer, three headline numbers with their intervals,
the recommended action and its caveat; :mod:`.risk_verdict`), the contents, what a probability
means here, the warnings that apply, the actions, P(unstable) against speed, the threshold speed
against MCOS, the maps, P(locked) over torque, the design-review checks, what drives the risk and
the method (:mod:`.risk_review`); then the appendix: the key results, the rig and its
assumptions, the operating envelope and the input uncertainty, the long tables and the
provenance (:func:`add_provenance`). Every probability is a Monte Carlo estimate with its
standard error and Clopper–Pearson bounds; none is printed as a bare 0. Sentences (the
``statement`` columns) are in the CSV files, not in the page's table cells.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from uqspline import __version__
from uqspline.report.figures import plot_p_unstable_vs_speed, plot_threshold_distribution
from uqspline.report.page import Report, Shown
from uqspline.report.sections.risk_figures import (MAP_FLOOR, figure_locked_vs_torque, figure_map_at_mcos,
                                                   figure_probability_map, format_setting, setting_column,
                                                   setting_display)
from uqspline.report.sections.risk_campbell import add_campbell_section, add_envelope_map_section
from uqspline.report.sections.risk_results import MapResult, RiskPage, RiskResults
from uqspline.report.sections.risk_review import (add_actions_section, add_method_section, add_ranking_section,
                                                  add_review_section, add_validation_table)
from uqspline.report.sections.risk_verdict import LONG_TEXT, add_warnings, set_verdict
from uqspline.uq.inputs import InputSpace
from uqspline.uq.risk.config import InputSource

__all__ = ["CURVE_FILE", "LONG_TEXT", "add_provenance", "input_table", "risk_report"]

#: The full P-against-speed curve, written beside the page.
CURVE_FILE = "p_unstable_vs_speed.csv"


# ----------------------------------------------------------------------------------------------
# Introduction, rig, envelope and inputs
# ----------------------------------------------------------------------------------------------
def _add_introduction(page: RiskPage) -> None:
    r = page.results
    page.report.add_paragraph(
        f"Probability of spline-friction instability of the rig '{r.rig.name}' across its operating envelope, "
        f"from {r.n_runs} forward-model evaluations (uqspline {__version__}). Running speed Ω is unstable for a "
        "sample when Ω is at or above its threshold speed of instability, the lowest speed at which an "
        "eigenvalue of the state matrix D (Dai et al. 2023, Eq. 58) has a positive real part; hence "
        "P(unstable at Ω) = P(threshold ≤ Ω), and 'unstable up to MCOS' means unstable somewhere in the "
        "speed range up to the maximum continuous operating speed. Every probability is a Monte Carlo "
        f"estimate with its standard error and exact Clopper–Pearson bounds at {page.level_txt}; none is printed "
        "as a bare 0. Surrogate numbers are marked as such.")


def _add_failures(page: RiskPage) -> None:
    failed = page.results.failed
    if len(failed):
        page.report.add_warning(f"{len(failed)} of {page.results.n_runs} evaluations failed and are left out of "
                                f"every estimate (first message: {failed['message'].iloc[0]}).")


def _add_rig(page: RiskPage) -> None:
    r, report = page.results, page.report
    rig = r.rig
    head = rig.data.get("rig", {})
    report.add_heading("The rig and its assumptions")
    report.add_key_values({
        "rig": rig.name, "description": head.get("description", ""), "source": head.get("source", ""),
        "rig file": r.rig_file, "rig content SHA-256 (after overrides)": rig.content_hash(),
        "model form": ", ".join(f"{k} = {v}" for k, v in rig.data.get("model", {}).items()),
        "analysed speed range (r/min)": f"{r.speed_range_rpm[0]:g} to {r.speed_range_rpm[1]:g}",
        "fixed overrides of the study": ", ".join(f"{k} = {v}" for k, v in r.overrides.items()) or "none",
    }, caption="Rig")
    assumptions = rig.data.get("assumptions", {})
    if assumptions:
        page.add_table(pd.DataFrame({"item": list(assumptions), "assumption and its reason":
                                       [str(v) for v in assumptions.values()]}),
                         caption="Every number of the rig file that the paper does not state, with its reason "
                                 "(the rig file's [assumptions] table)")
    else:
        report.add_warning("The rig file has no [assumptions] table: the page cannot say which numbers are assumed.")


def _envelope_table(page: RiskPage) -> pd.DataFrame:
    cfg, mcos = page.results.config, page.mcos
    rows = [{"quantity": "maximum continuous operating speed MCOS", "low": mcos, "high": mcos, "unit": "r/min",
             "reference": mcos},
            {"quantity": "operating speed range (separation-margin check)", "low": cfg.min_operating_speed_rpm,
             "high": mcos, "unit": "r/min", "reference": math.nan}]
    for name, value in cfg.reference.items():
        label, scale, unit = setting_display(name)
        a, b = cfg.envelope.get(name, (value, value))
        rows.append({"quantity": label, "low": a * scale, "high": b * scale, "unit": unit, "reference": value * scale})
    return pd.DataFrame(rows)


def input_table(space: InputSpace, source: InputSource) -> pd.DataFrame:
    """The uncertain inputs: distribution, its parameters and support (posterior-replaced ones
    say so, with their prior)."""
    rows = []
    for p in space.parameters:
        spec = p.to_dict()
        replaced = source.kind == "posterior" and p.name in source.draws.columns
        rows.append({
            "input": p.name,
            "distribution": "posterior draws" if replaced else spec.get("distribution"),
            "parameters": ("replaced by the posterior (prior: " if replaced else "") + ", ".join(
                f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}" for k, v in spec.items()
                if k not in ("distribution", "description", "unit")) + (")" if replaced else ""),
            "support_low": float(p.support[0]), "support_high": float(p.support[1]),
            "description": spec.get("description", ""),
        })
    return pd.DataFrame(rows)


def _add_posterior_diagnostics(page: RiskPage) -> None:
    source, report = page.results.source, page.report
    page.add_table(source.summary, caption=f"Calibration posterior diagnostics (ArviZ summary of "
                     f"{source.file.name}: R-hat, bulk and tail effective sample sizes)")
    bad = source.summary[source.summary["r_hat"] > 1.01] if "r_hat" in source.summary else source.summary[:0]
    divergences = source.divergences if source.divergences is not None else "not recorded"
    report.add_paragraph(f"Divergent transitions: {divergences}; chains: {source.n_chains}; "
                         f"file SHA-256 {source.file_sha256}.")
    if len(bad):
        report.add_warning(f"R-hat above 1.01 for {', '.join(map(str, bad['variable']))}: the posterior may not "
                           "have converged.")


def _add_envelope_and_inputs(page: RiskPage) -> None:
    r, report = page.results, page.report
    report.add_heading("Operating envelope and input uncertainty")
    page.add_table(_envelope_table(page), caption="Operating envelope: speeds, and the operating settings with "
                                                    "their ranges and the reference operating point")
    report.add_paragraph(r.source.note)
    page.add_table(input_table(r.space, r.source), caption="Uncertain inputs (SI units; lubrication inputs "
                     "are turned into μ by the oil-flow curve of uqspline.physics.lubrication)")
    if r.source.kind == "posterior":
        _add_posterior_diagnostics(page)


# ----------------------------------------------------------------------------------------------
# P(unstable) against speed, threshold distribution
# ----------------------------------------------------------------------------------------------
def _reference_text(page: RiskPage) -> str:
    return ", ".join(format_setting(k, v) for k, v in page.results.config.reference.items()) or "the rig's own values"


def _add_reference_estimate(page: RiskPage) -> None:
    r, est = page.results, page.results.estimate
    label = "P(unstable up to MCOS), reference point"
    zero = est["k"] == 0
    page.key_results.update({
        label: est["statement"],
        f"{label}: p": Shown(est["p"], f"0 of {est['n']} samples: read the upper bound") if zero else est["p"],
        f"{label}: standard error": Shown(est["se"], "none (no unstable sample): read the upper bound")
        if zero else est["se"],
        f"{label}: upper one-sided bound": est["upper_one_sided"]})
    se = "" if est["k"] == 0 else f"; Monte Carlo standard error {est['se']:.2g}"
    page.report.add_paragraph(f"At the reference operating point ({_reference_text(page)}), {len(r.reference)} input "
                              f"samples. {est['statement']}{se}.")


def _add_speed_figures(page: RiskPage) -> None:
    r = page.results
    target = r.config.target
    page.report.add_figure(plot_p_unstable_vs_speed(r.curve, max_operating_speed_rpm=page.mcos, target=target),
                           caption="P(unstable) against running speed at the reference point "
                                   f"({_reference_text(page)}); band: {page.level_txt} Clopper–Pearson interval of "
                                   f"the Monte Carlo estimate (sampling error of {len(r.reference)} samples under the "
                                   f"{r.source.kind}); dotted: the target {target:g}.")
    page.report.add_figure(plot_p_unstable_vs_speed(r.curve, max_operating_speed_rpm=page.mcos, log_scale=True,
                                                    target=target),
                           caption="The same on a logarithmic scale; open triangles: speeds with no unstable sample, "
                                   f"drawn at their one-sided upper bound; dotted: the target {target:g}.")


def _add_speed_table(page: RiskPage) -> None:
    cfg, curve = page.results.config, page.results.curve
    every = curve["speed_rpm"].isin(list(cfg.map_speeds_rpm) + [page.mcos, cfg.min_operating_speed_rpm]) | np.isclose(
        np.mod(curve["speed_rpm"], 500.0), 0.0)
    shown = curve[every].drop(columns=["resolved"]).reset_index(drop=True)
    page.add_table(
        shown, caption=f"P(unstable) at running speeds of the maps, every 500 r/min and at MCOS, reference point "
                f"(p = k/n, se = binomial standard error, lower/upper = {page.level_txt} Clopper–Pearson); the full "
                f"curve of the figure, every {cfg.speeds_rpm[1] - cfg.speeds_rpm[0]:g} r/min, is in {CURVE_FILE}")


def _add_envelope_curve(page: RiskPage) -> None:
    r = page.results
    if r.envelope_curve is None:
        return
    page.key_results["P(unstable up to MCOS), operating settings uniform over the envelope"] = \
        r.envelope_estimate["statement"]
    page.report.add_figure(plot_p_unstable_vs_speed(r.envelope_curve, max_operating_speed_rpm=page.mcos,
                                                    target=r.config.target),
                           caption="P(unstable) against running speed with the operating settings drawn uniformly "
                                   f"over the envelope ({', '.join(r.config.envelope)}), {r.n_envelope} samples: the "
                                   "risk of a random operating condition rather than of the worst one.")


def _add_speed_section(page: RiskPage) -> None:
    page.report.add_heading("P(unstable) against running speed")
    for add in (_add_reference_estimate, _add_speed_figures, _add_envelope_curve):
        add(page)


def _quantile(q: pd.DataFrame, level: float) -> float:
    row = q[np.isclose(q["q"], level)]
    return float(row["threshold_rpm"].iloc[0]) if len(row) else math.nan


def _add_threshold_quantiles(page: RiskPage) -> None:
    q = page.results.quantiles
    page.add_table(q, caption=f"Quantiles of the threshold speed (r/min) with distribution-free "
                          f"{page.level_txt} order-statistic intervals, and the separation margin (threshold − "
                          "MCOS)/MCOS; not identified = in the censored part above the analysed range")
    page.key_results["threshold speed median (r/min)"] = _quantile(q, 0.5)
    page.key_results["threshold speed 5th percentile (r/min)"] = _quantile(q, 0.05)


def _add_threshold_margin(page: RiskPage) -> None:
    cfg, dist = page.results.config, page.results.threshold
    margin_table = pd.DataFrame([{
        "percentile": cfg.margin_percentile, "margin": dist.margin_lower, "lower": dist.margin_lower_ci[0],
        "upper": dist.margin_lower_ci[1], "p_threshold_below_mcos": dist.p_below_mcos.p,
        "p_threshold_below_mcos_upper_one_sided": dist.p_below_mcos.upper_one_sided}])
    page.add_table(margin_table, caption=f"Separation margin of the threshold speed from MCOS: its "
                          f"{cfg.margin_percentile:g}th percentile ('{100 - cfg.margin_percentile:g} % of samples "
                          "have at least this margin', a fraction; negative = below MCOS) and P(threshold < MCOS)")


def _add_threshold_section(page: RiskPage) -> None:
    r = page.results
    page.report.add_heading("Threshold speed of instability against MCOS")
    page.report.add_paragraph(r.threshold.statement())
    page.report.add_figure(
        plot_threshold_distribution(r.reference["threshold_speed_rpm"], r.reference["censored"], page.mcos),
        caption=f"Threshold speed at the reference point: histogram of the samples with a threshold in the analysed "
                f"range and the empirical CDF (exact below the top of the range, {r.speed_range_rpm[1]:g} r/min, "
                "where censored samples sit).")
    _add_threshold_quantiles(page)
    _add_threshold_margin(page)
    add_campbell_section(page)


# ----------------------------------------------------------------------------------------------
# Maps and P(locked)
# ----------------------------------------------------------------------------------------------
def _add_map_figure(page: RiskPage, m: MapResult) -> None:
    label = setting_display(m.spec.parameter)[0]
    fixed_txt = page.fixed_text(m.spec.fixed) or "nothing else fixed"
    target = page.results.config.target
    page.report.add_figure(figure_probability_map(m.pmap, m.spec.parameter, target=target, mcos=page.mcos),
                           caption=f"P(unstable) over running speed × {label} ({fixed_txt}) on a logarithmic colour "
                                   f"scale (below {MAP_FLOOR:g}: the lowest colour); red: the target {target:g} "
                                   "(the edges between cells above and below it, and its mark on the colour bar); "
                                   "dashed: MCOS. Cells are drawn to the true spacing of the speeds and levels; "
                                   f"{m.spec.n} input samples per level (common to all levels), more at confirmed levels; cells with no unstable sample "
                                   f"read '<' and their one-sided upper bound; every cell is in map_{m.spec.name}.csv.")


def _add_map_at_mcos(page: RiskPage, m: MapResult) -> None:
    cfg = page.results.config
    label = setting_display(m.spec.parameter)[0]
    page.report.add_figure(figure_map_at_mcos(m.table, m.spec.parameter, page.mcos, cfg.target),
                           caption=f"P(unstable at a speed up to MCOS = {page.mcos:g} r/min) against {label}: Monte "
                                   f"Carlo with its {page.level_txt} interval (open triangles: no unstable sample, "
                                   "drawn at the one-sided upper bound) and the surrogate's estimate from "
                                   f"{cfg.surrogate_n_per_cell} samples per level.")


def _add_map_table(page: RiskPage, m: MapResult) -> None:
    label, _, unit = setting_display(m.spec.parameter)
    fixed_txt = page.fixed_text(m.spec.fixed) or "nothing else fixed"
    shown = m.table.drop(columns=["level_SI"]).rename(columns={"setting": setting_column(m.spec.parameter)})
    page.add_table(shown, caption=f"P(unstable up to MCOS) per level of {label} ({unit or 'SI'}), "
                          f"{fixed_txt}: Monte Carlo counts, estimate, standard error, {page.level_txt} "
                          "Clopper–Pearson interval and one-sided upper bound; stage2 = the level got the "
                          "confirmation samples; p_locked = fraction of samples with every coupling stuck; "
                          "surrogate_* = classifier mean over 10⁵ input samples (interval: sampling error only)")


def _add_map_section(page: RiskPage, m: MapResult) -> None:
    page.report.add_heading(f"Map: P(unstable) over speed × {setting_display(m.spec.parameter)[0]}")
    _add_map_figure(page, m)
    _add_map_at_mcos(page, m)
    _add_map_table(page, m)


def _add_locked_section(page: RiskPage) -> None:
    spec, lt = page.results.locked
    report = page.report
    report.add_heading("P(locked) from the friction torque ratio γ over torque")
    fixed_txt = page.fixed_text(spec.fixed)
    report.add_paragraph(
        "γ = μT / slip threshold (Eq. 72 evaluated as the rig's constant slip threshold, §3.3): a coupling with "
        "γ ≥ 1 sticks and acts as a joint without friction damping, so a rotor whose couplings all stick cannot "
        f"be destabilised by them. At {fixed_txt}:")
    report.add_figure(figure_locked_vs_torque(lt, page.results.config.confidence),
                      caption=f"P(locked) against torque ({fixed_txt}) with its {page.level_txt} interval, and the "
                              "5 %, 50 % and 95 % points of γ (right axis; dotted: γ = 1).")
    page.add_table(lt, caption="P(locked) per torque level with its Monte Carlo interval, and γ's percentiles")
    for _, row in lt.iterrows():
        page.key_results[f"P(locked) at {row['torque_Nm']:g} N·m"] = row["statement"]


# ----------------------------------------------------------------------------------------------
# The page
# ----------------------------------------------------------------------------------------------
def _add_key_results(page: RiskPage) -> None:
    """Every key result of the page, in the appendix (the verdict shows the headline ones)."""
    page.report.add_heading("Key results")
    page.report.add_key_values(dict(page.key_results), caption="Key results (Monte Carlo unless marked)")


def _add_appendix(page: RiskPage) -> None:
    page.report.start_appendix("Appendix: key results, assumptions, inputs and long tables")
    _add_key_results(page)
    _add_rig(page)
    _add_envelope_and_inputs(page)
    page.report.add_heading("P(unstable) against running speed: the table")
    _add_speed_table(page)
    add_validation_table(page)


def risk_report(results: RiskResults) -> Report:
    """The risk page of ``results`` (without its provenance: :func:`add_provenance`, which adds it
    to the appendix)."""
    page = RiskPage(Report(f"Instability risk: {results.name}"), results)
    page.report.add_contents()
    _add_introduction(page)
    _add_failures(page)
    add_warnings(page)
    add_actions_section(page)
    _add_speed_section(page)
    _add_threshold_section(page)
    for m in results.maps:
        _add_map_section(page, m)
    add_envelope_map_section(page)
    if results.locked is not None:
        _add_locked_section(page)
    add_review_section(page)
    add_ranking_section(page)
    add_method_section(page)
    set_verdict(page)
    _add_appendix(page)
    return page.report


def add_provenance(report: Report, items: Mapping[str, Any]) -> None:
    """The provenance of the page (versions, hashes, seeds, counts, timings), at its end."""
    report.add_heading("Provenance")
    report.add_key_values(dict(items), caption="Provenance")
