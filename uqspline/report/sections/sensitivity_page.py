"""The HTML page of a sensitivity or surrogate study (``report/index.html``), and its verdict.

The verdict answers which inputs drive the first analysed output and whether the surrogate can
stand in for the model: the total Sobol' index (SALib, with its bootstrap interval; the
polynomial chaos's when the study has no Sobol' analysis) of the two leading inputs and the
surrogate's validation error, the recommended action and its caveat. Warnings follow where they
apply (failed runs, a surrogate that misses its target, implausible indices, refused
analyses); then the drivers, the surrogates and the figures; the long tables in the appendix.
Everything comes computed (:mod:`uqspline.studies.kinds.sensitivity`).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from uqspline.report.page import Headline, Report
from uqspline.report.sections.sensitivity import OUTPUT_MEANINGS, STATUS_MEANINGS, SURROGATE_COLUMNS
from uqspline.report.sections.sensitivity_figures import label

__all__ = ["NEGLIGIBLE_ST", "SOBOL_SLACK", "figure_caption", "sensitivity_report", "sensitivity_verdict",
           "verdict_markdown"]

#: Captions of the study's figures by file-name prefix (the output's name follows it).
_CAPTIONS = (("sobol_comparison_", "SALib's Sobol' indices beside the polynomial chaos's, {}."),
             ("sobol_convergence", "Sobol' indices against the base sample size N (nested prefixes of one design)."),
             ("sobol_", "Sobol' indices of {} (SALib): total (ST) and first-order (S1) with bootstrap 95 % CIs."),
             ("morris_", "Morris screening of {}: μ* against σ of the elementary effects."),
             ("parity_", "Surrogate of {} against held-out model runs (parity plot)."))


def figure_caption(file_name: str) -> str:
    """The caption of a figure the study writes, from its file name (``sobol_stability_margin.png``)."""
    stem = Path(file_name).stem
    for prefix, caption in _CAPTIONS:
        if stem.startswith(prefix):
            return caption.format(stem[len(prefix):])
    return stem.replace("_", " ")

#: Inputs whose total index is below this are negligible (can be fixed at a nominal value).
NEGLIGIBLE_ST = 0.01
#: How far outside [0, 1] an index may stray beyond its half-width before it is implausible.
SOBOL_SLACK = 0.05


def _drivers(res: Mapping[str, Any]) -> tuple[str, pd.DataFrame, str] | None:
    """(output, indices with ST and ST_conf sorted by ST, source) of the first analysed output."""
    for name, r in (res.get("sobol") or {}).items():
        t = r.indices[name]
        return name, t.sort_values("ST", ascending=False), f"SALib, N = {r.design.metadata.get('n_base', '?')}"
    for name, s in (res.get("surrogates") or {}).items():
        if getattr(s, "sobol", None) is not None:
            t = s.sobol.assign(ST_conf=float("nan"))
            return name, t.sort_values("ST", ascending=False), "polynomial chaos coefficients"
    return None


def _st_text(row: pd.Series) -> str:
    conf = row.get("ST_conf", float("nan"))
    interval = f" (95 % CI {row['ST'] - conf:.3f} to {row['ST'] + conf:.3f})" if pd.notna(conf) else ""
    return f"{row['ST']:.3f}{interval}"


def _fitted(records: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    return [r for r in records if "refused" not in r]


def sensitivity_verdict(res: Mapping[str, Any], records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The verdict's fields (:meth:`uqspline.report.page.Report.set_verdict` keywords)."""
    drivers, fitted = _drivers(res), _fitted(records)
    heads: list[Headline] = []
    answer, action = [], []
    if drivers is not None:
        output, t, source = drivers
        top = t.head(2)
        for param, row in top.iterrows():
            heads.append(Headline(f"Total Sobol' index of {label(param)} on {output} ({source})", _st_text(row),
                                  float(row["ST"])))
        small = [label(p) for p in t.index[t["ST"] < NEGLIGIBLE_ST]]
        answer.append(f"{output} is driven by {' and '.join(label(p) for p in top.index)}"
                      + (f"; {len(small)} of {len(t)} inputs {'has' if len(small) == 1 else 'have'} a total index "
                         f"below {NEGLIGIBLE_ST:g}" if small else "") + ".")
        action.append(f"Narrow {' and '.join(label(p) for p in top.index)} first (calibration or a test)"
                      + (f"; fix {', '.join(small)} at nominal values" if small else "") + ".")
    if fitted:
        worst = max(fitted, key=lambda r: r["relative_rmse"])
        ok = all(bool(r["meets_target"]) for r in fitted)
        heads.append(Headline(f"Surrogate validation error (worst: {worst['output']})",
                              f"RMSE / sd {worst['relative_rmse']:.3g} (target {worst['target_relative_rmse']:g}), "
                              f"R² {worst['r2']:.4f}, n = {worst['n_validation']} held-out runs",
                              float(worst["relative_rmse"])))
        answer.append("Every surrogate meets its validation target." if ok else
                      "A surrogate misses its validation target: use the model runs, not it.")
        if not ok:
            action.append("Do not use the failing surrogate for probabilities; raise its degree or its design.")
    else:
        ok = None
    if not answer:
        answer.append("No analysis gave a number (see the refused analyses).")
    return {"question": "Which uncertain inputs drive the outputs, and can the surrogate stand in for the model?",
            "answer": " ".join(answer), "headlines": heads, "met": ok, "action": " ".join(action),
            "caveat": "Indices hold for the input ranges of the study file (its priors, not the calibration "
                      "posterior); censored outputs (the threshold speed) are left to PAWN, and a smooth output "
                      "is refused by the polynomial chaos where couplings lock."}


def verdict_markdown(verdict: Mapping[str, Any]) -> str:
    """The verdict as the Markdown of the page shows it (for ``summary.md``)."""
    report = Report("verdict")
    report.set_verdict(**verdict)
    return report.markdown().split("\n\n", 1)[1]


def _warnings(report: Report, res: Mapping[str, Any], records: Sequence[Mapping[str, Any]]) -> None:
    failures = res.get("failures")
    if failures is not None and len(failures):
        report.add_warning(f"{len(failures)} model runs failed (failures.csv): the analyses left them out "
                           "(or refused the output, beyond the study's max_failed_fraction).")
    for r in _fitted(records):
        if not bool(r["meets_target"]):
            report.add_warning(f"The surrogate of {r['output']} disagrees with the model on held-out runs: RMSE / sd "
                               f"{r['relative_rmse']:.3g} above its target {r['target_relative_rmse']:g}.")
    for name, r in (res.get("sobol") or {}).items():
        t = r.indices[name]
        bad = t[(t["ST"] - t["ST_conf"].clip(lower=SOBOL_SLACK) > 1) | (t["ST"] + t["ST_conf"].clip(lower=SOBOL_SLACK) < 0)]
        if len(bad):
            report.add_warning(f"Implausible total Sobol' indices of {name} (outside [0, 1] beyond their interval): "
                               f"{', '.join(label(p) for p in bad.index)}; more base samples are needed.")
    for r in res.get("refused") or []:
        report.add_warning(f"{r['analysis']} of {r['output']} refused: {r['reason']}")


def _drivers_section(report: Report, res: Mapping[str, Any]) -> None:
    if res.get("sobol"):
        report.add_heading("Drivers: Sobol' indices")
        for name, r in res["sobol"].items():
            report.add_table(r.indices[name].reset_index().sort_values("ST", ascending=False),
                             f"Sobol' indices of {name} (bootstrap 95 % half-widths)", float_format=".3g",
                             name=f"sobol indices {name}")


def _surrogate_section(report: Report, records: Sequence[Mapping[str, Any]]) -> None:
    fitted = _fitted(records)
    if fitted:
        report.add_heading("Surrogates against held-out model runs")
        report.add_table(pd.DataFrame(fitted)[SURROGATE_COLUMNS], "Polynomial chaos surrogates: validation",
                         float_format=".3g")


def _appendix(report: Report, res: Mapping[str, Any], inputs: pd.DataFrame) -> None:
    report.start_appendix("Appendix: inputs, meanings and long tables")
    if len(inputs):
        report.add_table(inputs[["parameter", "distribution", "support_low", "support_high"]], "Inputs")
    report.add_heading("What the outputs and statuses mean", level=3)
    for k, v in {**OUTPUT_MEANINGS, **{f"status {s}": m for s, m in STATUS_MEANINGS.items()}}.items():
        report.add_paragraph(f"{k}: {v}")
    for key, caption in (("morris", "Morris screening of {}"), ("pawn", "PAWN indices of {}")):
        for name, r in (res.get(key) or {}).items():
            report.add_table(r.indices[name].reset_index(), caption.format(name), float_format=".3g",
                             name=f"{key} {name}")
    for key, caption in (("comparison", "SALib beside the polynomial chaos"), ("probabilities", "Probabilities"),
                         ("runs", "Model runs per design")):
        if res.get(key) is not None:
            report.add_table(res[key], caption, float_format=".4g")


def sensitivity_report(title: str, res: Mapping[str, Any], *, inputs: pd.DataFrame,
                       records: Sequence[Mapping[str, Any]], figures: Sequence[tuple[Path, str]] = ()) -> Report:
    """The page: verdict, contents, warnings, drivers, surrogates, figures (PNG paths with their
    captions), appendix."""
    report = Report(title)
    report.set_verdict(**sensitivity_verdict(res, records))
    report.add_contents()
    _warnings(report, res, records)
    _drivers_section(report, res)
    _surrogate_section(report, records)
    if figures:
        report.add_heading("Figures")
        for path, caption in figures:
            report.add_figure(path, caption)
    _appendix(report, res, inputs)
    return report
