"""The test-plan report: which physical test to run next, and why.

:func:`add_test_plan_section` lays out the computed tables of a test-plan study (``ranking.csv``,
``plan.csv``, ``identifiability.csv``, ``headlines.csv``, ``linear_gaussian_check.csv``, the
campaign) as blocks of a :class:`uqspline.report.page.Report`, one small function per block:
the verdict, the reading, key results, the recommended plan, the ranked candidates, what cannot
be learned, the risk headlines, the model forms, EIG against each setting, the campaign, the
loop; in the appendix the closed-form check and the provenance. Pressures are shown in MPa, speeds in r/min; the CSVs keep
SI columns.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import pandas as pd

from uqspline.report.sections.test_plan_figures import plot_campaign, plot_eig_by_setting, plot_eig_map, plot_plan

if TYPE_CHECKING:
    from uqspline.report.page import Report

__all__ = ["add_test_plan_section", "describe_test"]

_NAMES = {"mu": "μ", "clearance_scale": "clearance", "sfd_gas_fraction": "β0 (SFD gas fraction)",
          "discrepancy_sd_rpm": "discrepancy sd"}
_TOP = 15


def describe_test(row: Mapping[str, Any]) -> str:
    """A test in words: ``T = 0.4844 N·m, 1.5 L/min, SFD 0.15 MPa, to 6000 r/min``."""
    return (f"T = {row['torque_Nm']:.4g} N·m, {row['spline_oil_flow_L_per_min']:.3g} L/min, "
            f"SFD {row['sfd_supply_pressure_Pa'] * 1e-6:.3g} MPa, to {row['max_speed_rpm']:.0f} r/min")


def _pm(row: Mapping[str, Any], column: str, digits: int = 3) -> str:
    return f"{row[column]:.{digits}f} ± {row[f'{column}_se']:.{digits}f}"


def _shown_tests(frame: pd.DataFrame) -> pd.DataFrame:
    """The settings of each test as shown (MPa, r/min)."""
    return pd.DataFrame({"T (N·m)": frame["torque_Nm"], "oil (L/min)": frame["spline_oil_flow_L_per_min"],
                         "SFD (MPa)": frame["sfd_supply_pressure_Pa"] * 1e-6, "ceiling (r/min)": frame["max_speed_rpm"]})


def _formats(frame: pd.DataFrame) -> dict[str, str]:
    """How each column is shown: settings as given, nats to three decimals, the rest to three digits."""
    fixed = {"T (N·m)": ".4g", "oil (L/min)": ".3g", "SFD (MPa)": ".3g", "ceiling (r/min)": ".0f", "cost": ".3g"}
    out = {}
    for c in frame.columns:
        nats = "eig" in c or c.startswith("log_bf") or c == "gain"
        out[c] = fixed.get(c, ".3f" if nats else ".3g")
    return out


def _with_tests(frame: pd.DataFrame, first: Sequence[str], rest: Sequence[str]) -> pd.DataFrame:
    """``first`` columns, the test's settings as shown, then ``rest``, on a fresh index."""
    frame = frame.reset_index(drop=True)
    return pd.concat([frame[list(first)], _shown_tests(frame), frame[list(rest)]], axis=1)


def _marginals(ranking: pd.DataFrame) -> list[str]:
    return [c.removeprefix("eig_") for c in ranking.columns if c.startswith("eig_") and not c.endswith("_se")]


# ----------------------------------------------------------------------------------------------
# Blocks
# ----------------------------------------------------------------------------------------------
def _reading(report: "Report", provenance: Mapping[str, Any], settings: Mapping[str, Any], n_tests: int) -> None:
    report.add_paragraph(
        f"Knowledge before the next test: {provenance['source']} ({provenance['knowledge_draws']} draws; the "
        f"estimators use a pool of {provenance['pool_draws']}). {n_tests} candidate tests — the full factorial of "
        "the settings below — are scored by the expected information gain (EIG, nats) of their outcome about the "
        "calibrated parameters, jointly (μ, clearance, β0 and the discrepancy sd) and one at a time. A test's "
        "outcome follows the calibration's own likelihood: a threshold observed below the ceiling (measurement sd "
        f"{settings['measurement_sd_rpm']:g} r/min, with the discrepancy and the surrogate's error "
        f"{provenance['surrogate_rmse_rpm']:.1f} r/min in quadrature), stable up to the ceiling (censored), or "
        "locked (a stable run unless the test records slip). The EIG is a nested Monte Carlo estimate: the "
        "prior-contrastive estimator on the pool, the marginal EIGs with an importance-sampled inner loop whose "
        "weights are the knowledge's conditional density; every candidate sees the same random numbers, so "
        "differences between candidates are sharper than each estimate's ± (one Monte Carlo standard error). The "
        "joint EIG exceeds the sum of the marginal ones where a test pins a combination of the parameters rather "
        "than each (a measured threshold fixes the residual SFD damping given μ: the two trade off).")


def _key_results(report: "Report", ranking: pd.DataFrame, plan: pd.DataFrame, structure: pd.DataFrame,
                 check: pd.DataFrame, campaign_summary: pd.DataFrame | None, paired: Mapping[str, Any]) -> None:
    best = ranking.iloc[0]
    items: list[tuple[str, Any]] = [("test that teaches the most (joint EIG, nats)",
                                     f"{describe_test(best)}: {_pm(best, 'joint_eig')}"),
                                    ("its lead over the second (paired, same random numbers; nats)",
                                     f"{paired['difference']:.3f} ± {paired['se']:.3f} over {paired['second_test']}")]
    for name in _marginals(ranking):
        row = ranking.loc[ranking[f"eig_{name}"].idxmax()]
        items.append((f"best test for {_NAMES.get(name, name)} (EIG, nats)", f"{describe_test(row)}: "
                                                                             f"{_pm(row, f'eig_{name}')}"))
    for column in [c for c in ranking.columns if c.endswith("_variance_reduction")]:
        if ranking[column].max() > 0:
            row = ranking.loc[ranking[column].idxmax()]
            name = column.removesuffix("_variance_reduction")
            items.append((f"test that most reduces the uncertainty of {name} (its sd now → expected after)",
                          f"{describe_test(row)}: {row[f'{name}_sd_now']:.3g} → {row[f'{name}_expected_sd_after']:.3g} "
                          f"(variance −{row[column]:.3g} ± {row[f'{column}_se']:.2g})"))
    other = [c for c in ranking.columns if c.startswith("log_bf_if_") and c.endswith("_true") and not c.endswith("_se")
             and c != "log_bf_if_main_true"]
    if other:
        separation = ranking[["log_bf_if_main_true", other[0]]].min(axis=1)
        label = "test that best tells the amplitude laws apart (expected log BF if the empirical X0 law / if the other is true)"
        for where, subset in (("", ranking.index), (", among the tests the calibration reads back",
                                                     ranking.index[ranking["plan_may_use"]])):
            row = ranking.loc[separation[subset].idxmax()]
            items.append((label + where, f"{describe_test(row)}: {_pm(row, 'log_bf_if_main_true', 2)} / "
                                         f"{_pm(row, other[0], 2)}"))
            if row["plan_may_use"]:
                break
    chosen = plan[plan["in_plan"]]
    items.append((f"recommended plan of {len(chosen)} (batch EIG, nats)",
                  "; ".join(describe_test(r) for _, r in chosen.iterrows()) + f": {_pm(chosen.iloc[-1], 'batch_eig')}"))
    lost = structure.loc[structure.verdict == "not identifiable", "parameter"].tolist()
    items.append(("not identifiable by any test of the space", ", ".join(_NAMES.get(p, p) for p in lost) or "none"))
    items.append(("linear-Gaussian check: largest |estimate − exact| / se", f"{check['z'].abs().max():.2f}"))
    if campaign_summary is not None:
        for _, r in campaign_summary[campaign_summary.comparison.str.startswith("plan /")].iterrows():
            items.append((f"campaign, {r.comparison}: mean sd ratio (μ, β0)",
                          f"{r.sd_ratio_mu:.3f}, {r.sd_ratio_sfd_gas_fraction:.3f}"))
    report.add_key_values(dict(items), caption="Key results (Monte Carlo estimates ± one standard error)")


def _plan_block(report: "Report", plan: pd.DataFrame, settings: Mapping[str, Any]) -> None:
    report.add_heading("The recommended plan")
    within = ("only tests at full lubrication, the tests the calibration can read back"
              if settings["plan_within_calibration"] else "any candidate")
    report.add_paragraph(
        f"Greedy: each step adds the candidate whose batch EIG gain per unit cost is largest ({within}; "
        f"{'repeats allowed' if settings['allow_repeats'] else 'no test twice'}). The plan is not adaptive: run its "
        "first test, add the outcome to the calibration and plan again (the loop below).")
    shown = _with_tests(plan, ["step"], ["batch_eig", "batch_eig_se", "gain", "cost", "in_plan"])
    report.add_table(shown, caption="Greedy plan: batch EIG (nats) after each step; in_plan marks the budget's tests",
                     float_format=_formats(shown))


def _ranking_block(report: "Report", ranking: pd.DataFrame, headlines: pd.DataFrame) -> None:
    report.add_heading("Candidate tests ranked by joint EIG")
    columns = ["joint_eig", "joint_eig_se"] + [c for m in _marginals(ranking) for c in (f"eig_{m}", f"eig_{m}_se")]
    columns += ["p_outcome_threshold", "p_outcome_stable", "cost", "plan_may_use"]
    columns += [c for c in ("log_bf_if_main_true",) if c in ranking]
    shown = _with_tests(ranking.head(_TOP), ["rank"], columns)
    report.add_table(shown, caption=f"The {_TOP} tests with the largest joint EIG (nats, with Monte Carlo se); every "
                                    "candidate is in ranking.csv", float_format=_formats(shown))


def _structure_block(report: "Report", structure: pd.DataFrame, frozen: Mapping[str, float], tolerance: float) -> None:
    report.add_heading("What no test in the space can identify")
    for _, r in structure[structure.verdict == "not identifiable"].iterrows():
        report.add_paragraph(
            f"{_NAMES.get(r.parameter, r.parameter)} is not identifiable by any candidate test: moving it between "
            f"the 5 % and 95 % points of the knowledge changes the full model's threshold by at most "
            f"{r.max_threshold_change_rpm:.2g} r/min (tolerance {tolerance:g} r/min) and P(locked) not at all, at "
            f"every condition of the space. This is a property of the model, not a small EIG; the surrogate's own "
            f"change over the same pairs, {r.surrogate_max_threshold_change_rpm:.3g} r/min, is fitting error, and the "
            f"surrogate holds it at {frozen.get(r.parameter, float('nan')):.3g} so that it is not read as "
            "information. No test of this space will move its posterior from its prior.")
    report.add_table(structure.drop(columns=["condition_of_max"]),
                     caption="Structural check through the full model: the largest change of the threshold and of "
                             "P(locked) when each parameter moves over its 90 % range", float_format=".3g")


def _headline_block(report: "Report", ranking: pd.DataFrame, headlines: pd.DataFrame,
                    specs: Mapping[str, Mapping[str, Any]]) -> None:
    if headlines.empty:
        return
    report.add_heading("The risk headlines: which test changes the decision")
    report.add_table(headlines, caption="Each headline now, over the knowledge (p_unstable: P(unstable up to MCOS | "
                                        "θ) averaged; threshold_rpm: the model threshold, r/min)", float_format=".4g")
    for _, h in headlines.iterrows():
        name = h.headline
        column = f"{name}_variance_reduction"
        spec = specs.get(name, {})
        if h["sd"] == 0:
            report.add_paragraph(f"{name} ({spec.get('description') or h.quantity}) is already decided: it is "
                                 f"{h['mean']:.4g} at every draw of the knowledge, so no test can change it.")
            continue
        top = ranking.sort_values(column, ascending=False).head(5)
        cols = [f"{name}_sd_now", f"{name}_expected_sd_after", column, f"{column}_se"]
        cols += [c for c in (f"{name}_quantile_shift", f"{name}_quantile_shift_se") if c in top]
        shown = _with_tests(top, ["rank"], cols + ["joint_eig"])
        report.add_table(shown, caption=f"{name} ({spec.get('description') or h.quantity}): the five tests with the "
                                        "largest expected reduction of its variance (sd now, expected sd after)",
                         float_format=_formats(shown))


def _model_form_block(report: "Report", ranking: pd.DataFrame) -> None:
    other = [c for c in ranking.columns if c.startswith("log_bf_if_") and c.endswith("_true") and not c.endswith("_se")
             and c != "log_bf_if_main_true"]
    if not other:
        return
    col = other[0]
    law = col.removeprefix("log_bf_if_").removesuffix("_true")
    report.add_heading("Telling the amplitude laws apart")
    frame = ranking.assign(separation=ranking[["log_bf_if_main_true", col]].min(axis=1))
    top = frame.sort_values("separation", ascending=False).head(10)
    report.add_paragraph(
        f"Expected log Bayes factor of one more test: the main law (the empirical X0 law, this surrogate) against the {law} law "
        f"(full model at its posterior draws), when the main law is true and when the {law} law is true. Ranked by "
        "the smaller of the two: a test that separates the forms whichever is true.")
    shown = _with_tests(top, ["rank"], ["log_bf_if_main_true", "log_bf_if_main_true_se", col, f"{col}_se",
                                        "joint_eig"])
    report.add_table(shown, caption=f"Expected log Bayes factor (nats) empirical X0 law against {law}", float_format=_formats(shown))


def _figures_block(report: "Report", ranking: pd.DataFrame, plan: pd.DataFrame) -> None:
    report.add_heading("EIG against each setting")
    report.add_figure(plot_eig_by_setting(ranking), caption="The largest EIG over the other settings at each level of "
                      "one setting, ± 2 standard errors", alt="EIG against torque, oil flow, SFD pressure, ceiling")
    report.add_figure(plot_eig_map(ranking), caption="Joint EIG over torque and SFD supply pressure (best oil flow "
                      "and ceiling)", alt="map of the joint EIG")
    labels = [f"T {r.torque_Nm:.3g}, {r.sfd_supply_pressure_Pa * 1e-6:.2g} MPa" for r in plan.itertuples()]
    report.add_figure(plot_plan(plan, labels), caption="Batch EIG of the greedy plan, ± 2 standard errors",
                      alt="EIG of the plan against its number of tests")


def _campaign_block(report: "Report", campaign: pd.DataFrame | None, summary: pd.DataFrame | None,
                    settings: Mapping[str, Any], reference: Sequence[str]) -> None:
    if campaign is None:
        return
    c = settings.get("campaign") or {}
    report.add_heading("Simulated campaign: plan, random tests, the paper's matrix")
    report.add_paragraph(
        f"{int(c.get('replications', 0))} synthetic truths drawn from the knowledge (those below: mean importance "
        f"ESS of each strategy's posterior in the table); for each, {len(reference)} tests "
        f"chosen by the plan (the same for every truth), {len(reference)} drawn at random from the tests the plan may "
        f"use, and {c.get('reference_name', 'the reference')} ({'; '.join(reference)}). Outcomes from the full model "
        "at the truth, then the knowledge re-weighted by them (the truth's own draw left out). A ratio below 1: the "
        "posterior sd after the tests is smaller than before (ratios of the plan to the others below 1: the plan "
        "shrinks more); entropy in nats of (log μ, logit β0).")
    report.add_table(summary, caption="Campaign: mean posterior sd ratio and entropy change per strategy, and the plan "
                                      "against the others", float_format=".3g")
    report.add_figure(plot_campaign(campaign), caption="Posterior sd after the campaign ÷ sd before, per truth",
                      alt="campaign shrinkage per strategy")


def _check_block(report: "Report", check: pd.DataFrame) -> None:
    report.add_heading("Check: a linear-Gaussian case")
    report.add_paragraph(
        "The same estimators, pool size, grid and proposals on y = Jθ + e with a correlated Gaussian knowledge, "
        "where the EIG is ½ log det(I + Σ Jᵀ R⁻¹ J) and the marginal EIG ½ log(Σ_kk / Σ′_kk) exactly. z is the "
        "error in standard errors.")
    report.add_table(check, caption="Linear-Gaussian check: exact against estimated EIG (nats)", float_format=".4g")


def _loop_block(report: "Report") -> None:
    report.add_heading("The loop")
    report.add_paragraph(
        "1. Run the plan's first test on the rig. 2. Append its row to the calibration's tests CSV (columns of "
        "data/dai2023/experiments.csv: outcome threshold with the speed, or stable with the speed ceiling as "
        "max_tested_speed_rpm; the calibration reads every row as fully lubricated). 3. Rerun the calibration "
        "(uqspline run studies/calibration.toml). 4. Rerun this plan (uqspline report on this study): it reads "
        "the new posterior and plans the next test. docs/test_planning.md gives the details.")


def _provenance_block(report: "Report", provenance: Mapping[str, Any], counts: Mapping[str, int]) -> None:
    items = [(k, v if v is not None else "–") for k, v in provenance.items() if not isinstance(v, Mapping)]
    if isinstance(provenance.get("alternative"), Mapping):
        items += [(f"alternative {k}", v) for k, v in provenance["alternative"].items()]
    items += [(k.replace("_", " "), v) for k, v in counts.items()]
    report.add_key_values(dict(items), caption="Provenance and forward-model runs")


def _verdict(report: "Report", ranking: pd.DataFrame, plan: pd.DataFrame, structure: pd.DataFrame,
             campaign_summary: pd.DataFrame | None, paired: Mapping[str, Any]) -> None:
    """The verdict block (shown first): the test to run next, the numbers it rests on."""
    best = ranking.iloc[0]
    chosen = plan[plan["in_plan"]]
    lost = [_NAMES.get(p, p) for p in structure.loc[structure.verdict == "not identifiable", "parameter"]]
    headlines = [("joint EIG of that test (nats)", _pm(best, "joint_eig"), float(best["joint_eig"])),
                 ("its lead over the next best (paired, nats)", f"{paired['difference']:.3f} ± {paired['se']:.3f}",
                  float(paired["difference"])),
                 (f"batch EIG of the plan of {len(chosen)} (nats)", _pm(chosen.iloc[-1], "batch_eig"),
                  float(chosen.iloc[-1]["batch_eig"]))]
    if campaign_summary is not None:
        row = campaign_summary.set_index("comparison").loc["plan / random"]
        headlines.append(("simulated campaign: posterior sd, plan ÷ random (μ, β0)",
                          f"{row.sd_ratio_mu:.2f}, {row.sd_ratio_sfd_gas_fraction:.2f}", float(row.sd_ratio_mu)))
    report.set_verdict(
        "Which test on the rig should be run next, and what can no test of the candidate space teach?",
        f"Run {describe_test(best)} next: of the {len(ranking)} candidates it teaches the most about the calibrated "
        f"parameters. No test of the space can identify {', '.join(lost) or 'nothing: every parameter enters'}"
        + (" (the model's outcome does not depend on it)." if lost else "."),
        headlines, met=None,
        action="Run it, append its outcome to the calibration's tests CSV, rerun the calibration and then this plan "
               f"(the loop below); the plan of {len(chosen)} is " + "; ".join(describe_test(r) for _, r in
                                                                              chosen.iterrows()) + ".",
        caveat="EIG on the calibration's surrogate (its error added to the noise), for the model forms and knowledge "
               "stated below; the plan is a batch, not adaptive.")


def add_test_plan_section(report: "Report", *, ranking: pd.DataFrame, plan: pd.DataFrame, structure: pd.DataFrame,
                          headlines: pd.DataFrame, headline_specs: Mapping[str, Mapping[str, Any]],
                          check: pd.DataFrame, campaign: pd.DataFrame | None, campaign_summary: pd.DataFrame | None,
                          frozen: Mapping[str, float], provenance: Mapping[str, Any], settings: Mapping[str, Any],
                          counts: Mapping[str, int], reference: Sequence[str], paired: Mapping[str, Any]) -> None:
    """The report of a test-plan study (module docstring); every argument is a computed table or
    mapping of the study (``uqspline.studies.kinds.test_plan.write``)."""
    _verdict(report, ranking, plan, structure, campaign_summary, paired)
    _reading(report, provenance, settings, len(ranking))
    report.add_contents()
    _key_results(report, ranking, plan, structure, check, campaign_summary, paired)
    _plan_block(report, plan, settings)
    _ranking_block(report, ranking, headlines)
    _structure_block(report, structure, frozen, float(settings["identifiability_tolerance_rpm"]))
    _headline_block(report, ranking, headlines, headline_specs)
    _model_form_block(report, ranking)
    _figures_block(report, ranking, plan)
    _campaign_block(report, campaign, campaign_summary, settings, reference)
    _loop_block(report)
    report.start_appendix()
    _check_block(report, check)
    _provenance_block(report, provenance, counts)
