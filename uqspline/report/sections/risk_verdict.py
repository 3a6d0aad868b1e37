"""The top of the risk page: the verdict (the question, the answer, three headline numbers with
their intervals, the recommended action and its caveat) and the warnings that apply.

The verdict is built from the same numbers as the rest of the page, once they are known; the
answer follows the rule the actions use: the target is met when the one-sided Clopper–Pearson
upper bound of P(unstable up to MCOS) is below it, and missed when the two-sided lower bound is
above it; in between the samples cannot tell.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from uqspline.report.page import Headline
from uqspline.report.sections.risk_figures import format_setting, setting_display
from uqspline.report.sections.risk_results import LONG_TEXT, ActionResult, RiskPage, long_text
from uqspline.report.sections.x0_law import x0_law_warning
from uqspline.uq.risk.estimates import format_probability

__all__ = ["LONG_TEXT", "SOBOL_SLACK", "add_warnings", "estimate_text", "long_text", "set_verdict"]


def estimate_text(row: Mapping[str, Any], level: str) -> str:
    """A Monte Carlo estimate row as a short text with its interval, never a bare 0."""
    k, n = int(row["k"]), int(row["n"])
    counts = f"{k} of {n} samples"
    f = format_probability  # 0.9971 reads "1 - 2.9e-03", never "1"
    if k == 0:
        return f"below {f(row['upper_one_sided'])} ({level} one-sided upper bound; {counts})"
    if k == n:
        return f"above {f(row['lower_one_sided'])} ({level} one-sided lower bound; {counts})"
    return f"{f(row['p'])} ({level} CI {f(row['lower'])} to {f(row['upper'])}; {counts})"


def _answer(page: RiskPage) -> tuple[str, bool | None]:
    est, target = page.results.estimate, page.results.config.target
    where = "at the reference operating point"
    if est["upper_one_sided"] < target:
        return (f"Yes: the target is met {where}. P(unstable up to MCOS) is below "
                f"{format_probability(est['upper_one_sided'])} with {page.level_txt} confidence, under the target "
                f"{target:g}.", True)
    if est["lower"] > target:
        return (f"No: the target is not met {where}. P(unstable up to MCOS) is "
                f"{estimate_text(est, page.level_txt)}, above the target {target:g}.", False)
    return (f"Not shown: {where} the {len(page.results.reference)} samples cannot tell P(unstable up to MCOS) from "
            f"the target {target:g} (estimate {estimate_text(est, page.level_txt)}); more samples are needed.", None)


def _threshold_text(page: RiskPage, q: float) -> str:
    rows = page.results.quantiles
    row = rows[np.isclose(rows["q"], q)]
    if not len(row):
        return "not computed"
    row = row.iloc[0]
    if not bool(row.get("identified", True)) or not math.isfinite(float(row["threshold_rpm"])):
        return f"above {page.results.speed_range_rpm[1]:g} r/min (beyond the analysed range)"
    lo, hi = float(row["lower_rpm"]), float(row["upper_rpm"])
    if math.isfinite(lo) and math.isfinite(hi):
        ci = f"{page.level_txt} CI {lo:.0f} to {hi:.0f} r/min"
    elif math.isfinite(hi):  # too few samples for an order statistic below the quantile
        ci = (f"{page.level_txt} CI up to {hi:.0f} r/min; {len(page.results.reference)} samples are too few for "
              "its lower end")
    elif math.isfinite(lo):
        ci = f"{page.level_txt} CI from {lo:.0f} r/min; its upper end is beyond the samples"
    else:
        ci = "no interval from this few samples"
    margin = (float(row["threshold_rpm"]) - page.mcos) / page.mcos
    return f"{float(row['threshold_rpm']):.0f} r/min ({ci}; {100 * margin:+.1f} % from MCOS)"


def _headlines(page: RiskPage) -> list[Headline]:
    r = page.results
    est = r.estimate
    heads = [Headline(f"P(unstable up to MCOS {page.mcos:g} r/min), reference point",
                      estimate_text(est, page.level_txt), float(est["p"]))]
    if r.envelope_estimate is not None:
        env = r.envelope_estimate
        heads.append(Headline("P(unstable up to MCOS), settings uniform over the envelope",
                              estimate_text(env, page.level_txt), float(env["p"])))
    elif r.critical is not None:
        heads.append(Headline("API separation margin, P(rule violated)", r.critical.check.statement()))
    heads.append(Headline("Threshold speed of instability, 5th percentile", _threshold_text(page, 0.05)))
    if len(heads) < 3:  # no envelope and no critical-speed block: the median threshold as the third
        heads.append(Headline("Threshold speed of instability, median", _threshold_text(page, 0.5)))
    return heads


def _chosen(page: RiskPage) -> ActionResult | None:
    return next((a for a in page.results.actions if a.setting is not None), None)


def _action_text(page: RiskPage, a: ActionResult | None) -> str:
    if not page.results.actions:
        return "None searched: no map has an action (risk.maps.NAME.action)."
    if a is None:
        return "No tested setting meets the target: see the Actions section."
    label = setting_display(a.spec.parameter)[0]
    others = f", with {page.fixed_text(a.spec.fixed)}" if a.spec.fixed else ""
    band = ""
    if a.band is not None and a.band[0] != a.band[1]:
        band = (f"; every tested level from {format_setting(a.spec.parameter, a.band[0])} to "
                f"{format_setting(a.spec.parameter, a.band[1])} meets it")
    return (f"{label} = {format_setting(a.spec.parameter, a.setting)}{others}: the {a.spec.action} tested level "
            f"that meets the target {page.results.config.target:g}{band} (details under Actions).")


def _caveat_text(page: RiskPage, a: ActionResult | None) -> str:
    if a is not None and "couplings lock" in a.explanation:
        return ("At that level the rotor is stable because the couplings lock: the action rests on the model's slip "
                "criterion (a coupling sticks when μT reaches its slip threshold), not on damping; confirm that "
                "criterion on the rig before relying on it.")
    return ("Each level's bound holds at its own confidence; between tested levels the statement relies on the risk "
            f"changing monotonically; the inputs are the {page.results.source.kind} of the study.")


def set_verdict(page: RiskPage) -> None:
    """The verdict block of the page (shown first)."""
    cfg = page.results.config
    answer, met = _answer(page)
    ref = ", ".join(format_setting(k, v) for k, v in cfg.reference.items()) or "the rig's own values"
    chosen = _chosen(page)
    page.report.set_verdict(
        f"Is P(unstable at any speed up to MCOS = {page.mcos:g} r/min) below the target {cfg.target:g} at the "
        f"reference operating point ({ref}), with {page.level_txt} confidence?",
        answer, _headlines(page), met=met, action=_action_text(page, chosen), caveat=_caveat_text(page, chosen))


#: How far outside [0, 1] a Sobol' index may stray (beyond its bootstrap half-width) before the
#: page calls it implausible: Saltelli estimates of a near-zero index are often slightly negative.
SOBOL_SLACK = 0.05


def _implausible_sobol(page: RiskPage) -> str:
    """The surrogate's Sobol' indices that lie outside [0, 1] by more than their confidence
    half-width and :data:`SOBOL_SLACK` (impossible for a share of variance), as text ("" when none)."""
    idx = page.results.sobol
    if idx is None or not len(idx):
        return ""
    bad = []
    for column in ("ST", "S1"):
        slack = np.maximum(idx.get(f"{column}_conf", 0.0 * idx[column]), SOBOL_SLACK)
        out = (idx[column] - slack > 1.0) | (idx[column] + slack < 0.0)
        bad += [f"{column} = {v:.2f} for {name}" for name, v in zip(idx.loc[out, "input"], idx.loc[out, column])]
    return ", ".join(bad)


def add_warnings(page: RiskPage) -> None:
    """Warning blocks for what weakens the numbers: the surrogate disagreeing with Monte Carlo,
    implausible implied values (a Sobol' index outside [0, 1]; the eccentricity and amplitude the
    empirical X0 law implies, :func:`uqspline.report.sections.x0_law.x0_law_warning`) and a
    posterior that may not have converged."""
    r = page.results
    implausible = _implausible_sobol(page)
    if implausible:
        page.report.add_warning(
            f"Implausible Sobol' indices from the surrogate: {implausible}, outside [0, 1] beyond their bootstrap "
            f"interval (a share of variance cannot be). With N = {r.config.sobol_n_base} base samples the estimates "
            "are too noisy to quote: read the order of the inputs, not the values.")
    v = r.validation
    if v is not None and len(v):
        outside = int((~v["surrogate_in_mc_ci"].astype(bool)).sum())
        if outside:
            page.report.add_warning(
                f"The surrogate lies outside the {page.level_txt} Monte Carlo interval in {outside} of {len(v)} map "
                f"cells (largest |difference| {float((v['surrogate_p'] - v['mc_p']).abs().max()):.2g}): where they "
                "disagree, read the Monte Carlo numbers; the surrogate's Sobol' ranking inherits its error.")
    clearances = {n: float(c["clearance_m"]) for n, c in r.rig.data.get("couplings", {}).items()}
    x0_text = x0_law_warning(r.reference, clearances, page.mcos * 2 * math.pi / 60)
    if x0_text:
        page.report.add_warning(x0_text)
    summary = r.source.summary if r.source.kind == "posterior" else None
    if summary is not None and "r_hat" in summary and (summary["r_hat"] > 1.01).any():
        page.report.add_warning("The calibration posterior the inputs come from has R-hat above 1.01: it may not "
                                "have converged (diagnostics in the appendix).")
