"""The files of a sensitivity or surrogate study: tables (CSV, written atomically), figures (PNG),
the surrogates (JSON), ``summary.md`` and ``results.json`` (the list is in ``docs/sensitivity.md``)."""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uqspline.report.figures import save_figure
from uqspline.report.sections.sensitivity import summary_markdown
from uqspline.report.sections.sensitivity_page import (figure_caption, sensitivity_report, sensitivity_verdict,
                                                       verdict_markdown)
from uqspline.report.sections.sensitivity_figures import (
    plot_index_comparison,
    plot_morris,
    plot_sobol,
)
from uqspline.studies.kinds.sensitivity.config import StudyConfig
from uqspline.studies.kinds.sensitivity.results import (
    RUN_RECORD_FIELDS,
    StudyResult,
    committed,
    json_safe,
    seeds,
    surrogate_record,
)
from uqspline.uq.inputs import InputSpace
from uqspline.uq.sensitivity import plot_convergence
from uqspline.uq.surrogate import parity_plot
from uqspline.util.atomic import (
    atomic_write_dataframe,
    atomic_write_json,
    atomic_write_text,
)

__all__ = ["REPORT_FOLDER", "inputs_table", "write_report", "write_results_json", "write_summary", "write_tables"]

#: The folder of the HTML page (``report/index.html``) inside the study's output folder.
REPORT_FOLDER = "report"


def _safe(name: str) -> str:
    return name.replace(".", "_")


def _release(fig) -> None:
    """Close a pyplot figure (``plot_convergence``, ``parity_plot``); a Figure outside pyplot needs nothing."""
    try:
        import matplotlib.pyplot as plt

        plt.close(fig)
    except Exception:  # noqa: BLE001 - a Figure outside pyplot needs nothing
        pass


def inputs_table(space: InputSpace) -> pd.DataFrame:
    """``inputs.csv``: each input's distribution, its parameters, support, unit and description."""
    rows = []
    for p in space.parameters:
        lo, hi = p.support
        rows.append({"parameter": p.name, "distribution": p.distribution,
                     "parameters": json.dumps(json_safe(dict(p.params))), "support_low": lo, "support_high": hi,
                     "unit": p.unit, "description": p.description})
    return pd.DataFrame(rows)


class _Files:
    """Writes tables and figures under ``out`` and lists what it wrote."""

    def __init__(self, out: Path, figures: bool) -> None:
        self.out, self.figures, self.files = out, figures, []

    def table(self, df: pd.DataFrame, name: str) -> None:
        atomic_write_dataframe(df, self.out / name)
        self.files.append(name)

    def figure(self, fig, name: str) -> None:
        if self.figures:
            save_figure(fig, self.out / name)
            self.files.append(name)
        _release(fig)


def _sobol_files(w: _Files, cfg: StudyConfig, res: dict[str, Any]) -> None:
    sobol = res["sobol"]
    if sobol:
        frames = [r.to_frame().assign(n_base=cfg.sobol.n_base, n_evaluations=r.design.n) for r in sobol.values()]
        w.table(pd.concat(frames, ignore_index=True), "sobol_indices.csv")
        seconds = [r.second_order[k].assign(output=k) for k, r in sobol.items() if r.second_order]
        if seconds:
            w.table(pd.concat(seconds, ignore_index=True), "sobol_second_order.csv")
        for name, r in sobol.items():
            w.figure(plot_sobol(r, name, cfg.sobol.n_base), f"sobol_{_safe(name)}.png")
    if res["convergence"] is not None:
        w.table(res["convergence"], "sobol_convergence.csv")
        w.figure(plot_convergence(res["convergence"]), "sobol_convergence.png")


def _screening_files(w: _Files, res: dict[str, Any]) -> None:
    if res["morris"]:
        w.table(pd.concat([r.to_frame() for r in res["morris"].values()], ignore_index=True), "morris.csv")
        for name, r in res["morris"].items():
            w.figure(plot_morris(r, name), f"morris_{_safe(name)}.png")
    if res["pawn"]:
        w.table(pd.concat([r.to_frame() for r in res["pawn"].values()], ignore_index=True), "pawn.csv")


def _surrogate_tables(w: _Files, outcomes: dict[str, Any]) -> None:
    fitted = [r for r in (surrogate_record(s) for s in outcomes.values()) if "refused" not in r]
    if fitted:
        w.table(committed(pd.DataFrame(fitted)), "surrogate_validation.csv")
    # A candidate with at least as many terms as samples is not fitted (no honest LOO).
    deg_rows = [{"output": k, "degree": p, "loo_error": e if math.isfinite(e) else np.nan,
                 "fitted": math.isfinite(e), "chosen": p == s.pce.degree_}
                for k, s in outcomes.items() if s.pce is not None for p, e in s.pce.degree_errors_.items()]
    if deg_rows:
        w.table(pd.DataFrame(deg_rows), "surrogate_degree_errors.csv")


def _surrogate_files(w: _Files, res: dict[str, Any]) -> None:
    outcomes = res["surrogates"]
    if not outcomes:
        return
    val_design, y_val, keep_v = res["validation"]
    _surrogate_tables(w, outcomes)
    for name, s in outcomes.items():
        if s.pce is None:
            continue
        path = w.out / f"surrogate_{_safe(name)}.json"
        tmp = path.with_name(path.name + ".tmp")
        s.pce.save(tmp, validation=s.validation)
        os.replace(tmp, path)  # written whole or not at all, like uqspline.util.atomic
        w.files.append(path.name)
        w.figure(parity_plot(s.pce, val_design.samples[keep_v], y_val.loc[keep_v, name].to_numpy(dtype=float),
                             label=name), f"parity_{_safe(name)}.png")
        if s.sobol is not None:
            w.table(s.sobol.reset_index().assign(output=name)[["output", "parameter", "S1", "ST"]],
                    f"surrogate_sobol_{_safe(name)}.csv")


def _comparison_files(w: _Files, res: dict[str, Any]) -> None:
    if res["comparison"] is not None:
        w.table(res["comparison"], "sobol_comparison.csv")
        for name in dict.fromkeys(res["comparison"]["output"]):
            w.figure(plot_index_comparison(res["comparison"], name), f"sobol_comparison_{_safe(name)}.png")


def _run_files(w: _Files, res: dict[str, Any]) -> None:
    if res["probabilities"] is not None:
        w.table(res["probabilities"], "probabilities.csv")
    w.table(committed(res["runs"]), "runs.csv")
    if res["failures"] is not None:
        w.table(res["failures"], "failures.csv")
    if res["refused"]:
        w.table(pd.DataFrame(res["refused"]), "refused.csv")


def write_tables(cfg: StudyConfig, out: Path, res: dict[str, Any], figures: bool = True) -> list[str]:
    """Every table, figure and surrogate file of the study (``figures=False``: no PNG); returns
    the file names in the order written."""
    w = _Files(out, figures)
    w.table(inputs_table(cfg.space), "inputs.csv")
    _sobol_files(w, cfg, res)
    _screening_files(w, res)
    _surrogate_files(w, res)
    _comparison_files(w, res)
    _run_files(w, res)
    return w.files


def _records(res: dict[str, Any]) -> list[dict[str, Any]]:
    return [{f: v for f, v in surrogate_record(x).items() if f not in RUN_RECORD_FIELDS}
            for x in res["surrogates"].values()]


def write_summary(cfg: StudyConfig, out: Path, res: dict[str, Any]) -> str:
    """``summary.md``: the verdict of the page, then
    :func:`uqspline.report.sections.sensitivity.summary_markdown`; returns its name."""
    records = _records(res)
    text = summary_markdown(cfg, {**res, "runs": committed(res["runs"])}, inputs=inputs_table(cfg.space),
                            seeds=seeds(cfg), records=records)
    title, rest = text.split("\n", 1)
    verdict = verdict_markdown(sensitivity_verdict(res, records))
    atomic_write_text(out / "summary.md", f"{title}\n\n{verdict}\n{rest}")
    return "summary.md"


def write_report(cfg: StudyConfig, out: Path, res: dict[str, Any], files: list[str]) -> str:
    """The HTML page ``report/index.html`` (with its tables and figures beside it,
    :func:`uqspline.report.sections.sensitivity_page.sensitivity_report`); returns its folder."""
    figures = [(out / f, figure_caption(f)) for f in files if f.endswith(".png")]
    report = sensitivity_report(f"{cfg.kind.capitalize()} study {cfg.name}", {**res, "runs": committed(res["runs"])},
                                inputs=inputs_table(cfg.space), records=_records(res), figures=figures)
    report.write(out / REPORT_FOLDER)
    return f"{REPORT_FOLDER}/"


def write_results_json(result: StudyResult) -> None:
    """``results.json``: study, kind, rig, settings, seeds, inputs, targets, refusals, surrogates,
    runs and files (this run's counts, timings and summary line are in ``run.json``)."""
    cfg = result.config
    atomic_write_json(json_safe({
        "study": cfg.name, "kind": cfg.kind, "rig": cfg.rig.name, "settings": cfg.settings.to_dict(),
        "seeds": seeds(cfg), "inputs": cfg.space.to_dict(), "targets_met": result.ok, "refused": result.refused,
        "surrogates": {k: {f: v for f, v in surrogate_record(s).items() if f not in RUN_RECORD_FIELDS}
                       for k, s in result.surrogates.items()},
        "runs": committed(result.runs).to_dict(orient="records"), "files": result.files,
    }), result.out_dir / "results.json")
