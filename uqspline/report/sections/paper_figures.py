"""The files of a ``paper_figures`` study: one figure per table of each variant, and the page
(``index.html`` and ``summary.md``).

Figures of the model side of Figs. 10-12 and 19(b) of Dai et al. (2023): threshold and first
critical speed against μ, T and the SFD damping; μT against T beside the slip threshold. The page
scores the paper's statements per model-form variant in two parts, counted apart: predictions
(can fail: no number was fitted or tuned to them) first, then consistency checks (hold by tuning
or by construction), each statement with the reason for its kind.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uqspline.report.page import Headline, Report

__all__ = ["figures", "headline", "page", "scorecard"]


def figures(res: Any) -> dict:
    """The figures of one variant's tables (``res.tables``), by table name."""
    from matplotlib.figure import Figure

    figs = {}
    t = res.tables

    def panel(ax, df, x, xlabel, by=None):
        groups = [(None, df)] if by is None else list(df.groupby(by))
        for c, g in groups:
            g = g.sort_values(x)
            thr = g["threshold_speed_rpm"].where(~g["censored"])
            lbl = "threshold" if c is None else f"threshold, c = {c:.3g} N·s/m"
            ax.plot(g[x], thr, "o-", ms=3, label=lbl)
        ax.plot(df.sort_values(x)[x], df.sort_values(x)["first_critical_speed_rpm"], "k--", lw=1, label="first critical")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("speed (r/min)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)

    for key, x, xlabel, by in (("fig10a", "mu", "friction coefficient μ", None),
                               ("fig10b", "mu", "friction coefficient μ", "sfd_damping_N_s_per_m"),
                               ("fig11a", "torque_Nm", "torque T (N·m)", None),
                               ("fig11b", "torque_Nm", "torque T (N·m)", "sfd_damping_N_s_per_m"),
                               ("fig12", "sfd_damping_N_s_per_m", "external (SFD) damping (N·s/m)", None)):
        fig = Figure(figsize=(6, 4))
        ax = fig.add_subplot()
        panel(ax, t[key], x, xlabel, by)
        ax.set_title(f"{key} — {res.name} (no point: stable in the range)", fontsize=9)
        fig.tight_layout()
        figs[key] = fig
    fig = Figure(figsize=(6, 4))
    ax = fig.add_subplot()
    for m, g in t["fig19b"].groupby("friction_coefficient"):
        ax.plot(g["torque_Nm"], g["mu_T_Nm"], label=f"μ = {m}")
    locked = t["fig19b"][~t["fig19b"]["slipping"]]
    ax.plot(locked["torque_Nm"], locked["mu_T_Nm"], "k.", ms=3, label="model: locked (γ ≥ 1)")
    ax.set_xlabel("torque T (N·m)")
    ax.set_ylabel("μT (N·m)")
    ax.set_title("fig19b — μT against T: slip below the line, locked above", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    figs["fig19b"] = fig
    return figs


PREDICTION, CONSISTENCY = "prediction", "consistency"
_ROW2 = "Table 4: 1 N·m"  # how the statement of Table 4's second row begins
PAPER_ROW2_RPM = 3519.0  # Table 4, 1 N·m


def _signed_percent(value: float) -> str:
    return f"{100 * value:+.1f} %".replace("-", "−")


def scorecard(statements: pd.DataFrame) -> pd.DataFrame:
    """Per variant (in the order of ``statements``): the predictions and the consistency checks
    that hold, as "k/n" and as counts, and the relative error of the Table 4 prediction at 1 N·m
    (the one number predicted out of sample)."""
    rows = []
    for variant, g in statements.groupby("variant", sort=False):
        row: dict[str, Any] = {"variant": variant}
        for kind, label in ((PREDICTION, "predictions"), (CONSISTENCY, "consistency")):
            k = g[g["kind"] == kind]
            row[label] = f"{int(k['reproduced'].sum())}/{len(k)}"
            row[f"{label}_held"] = int(k["reproduced"].sum())
            row[f"{label}_total"] = len(k)
        row2 = g[g["statement"].str.startswith(_ROW2)]
        row["table4_1Nm_model"] = str(row2["model_value"].iloc[0]) if len(row2) else "–"
        row["table4_1Nm_relative_error"] = float(row2["relative_error"].iloc[0]) if len(row2) else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


def headline(statements: pd.DataFrame) -> dict[str, str]:
    """Per variant: "predictions k/n, consistency k/n" (predictions first)."""
    card = scorecard(statements)
    return {str(r.variant): f"predictions {r.predictions}, consistency {r.consistency}" for r in card.itertuples()}


def _pivot(statements: pd.DataFrame, kind: str) -> pd.DataFrame:
    """Statements of ``kind`` × variants: "yes"/"no", "–" where the statement is of the other kind
    for that variant; a last row counts what holds."""
    mine = statements["kind"] == kind
    cell = np.where(mine, np.where(statements["reproduced"], "yes", "no"), "–")
    order = [s for s in statements["statement"].drop_duplicates() if s in set(statements.loc[mine, "statement"])]
    variants = list(statements["variant"].drop_duplicates())
    table = statements.assign(cell=cell).pivot(index="statement", columns="variant", values="cell")
    table = table.reindex(index=order, columns=variants).fillna("–")
    counts = {v: f"{int((statements[mine & (statements.variant == v)]['reproduced']).sum())}/"
                 f"{int((mine & (statements.variant == v)).sum())}" for v in variants}
    table.loc["held"] = pd.Series(counts)
    table.columns.name = None
    return table.rename_axis("statement").reset_index()


def _reasons(statements: pd.DataFrame) -> pd.DataFrame:
    """One row per (statement, kind, why), with the variants it applies to."""
    g = statements.groupby(["statement", "kind", "why"], sort=False)["variant"]
    return g.apply(lambda v: ", ".join(v)).reset_index().rename(columns={"variant": "variants"})[
        ["statement", "kind", "variants", "why"]]


def _verdict(report: Report, card: pd.DataFrame) -> list[str]:
    """The verdict: which variants hold the most predictions; returns the leading variants."""
    best = int(card["predictions_held"].max())
    lead = card[card["predictions_held"] == best]
    others = card[card["predictions_held"] < best]
    first = lead.iloc[0]
    n = int(first["predictions_total"])
    err = float(first["table4_1Nm_relative_error"])
    answer = f"{' and '.join(lead['variant'])}: {best} of {n} predictions hold"
    if math.isfinite(err):
        answer += (f", among them Table 4 at 1 N·m: {PAPER_ROW2_RPM * (1 + err):.0f} against the paper's "
                   f"{PAPER_ROW2_RPM:.0f} r/min ({_signed_percent(err)})")
    if len(others):
        most = int(others["predictions_held"].max())
        answer += "; no other variant holds any" if most == 0 else f"; the other variants hold at most {most}"
    answer += ". The consistency checks hold by tuning or construction and are counted apart."
    heads = [Headline(str(r.variant), f"predictions {r.predictions}, consistency {r.consistency}",
                      float(r.predictions_held)) for r in lead.itertuples()]
    if math.isfinite(err):
        heads.append(Headline(f"Table 4 at 1 N·m, {first['variant']} (the out-of-sample number)",
                              f"{PAPER_ROW2_RPM * (1 + err):.0f} against the paper's {PAPER_ROW2_RPM:.0f} r/min "
                              f"({_signed_percent(err)}; the paper's test-to-test scatter is not given)",
                              PAPER_ROW2_RPM * (1 + err)))
    if len(others):
        best_other = others.sort_values("predictions_held", ascending=False).iloc[0]
        heads.append(Headline(f"best other variant, {best_other['variant']}",
                              f"predictions {best_other['predictions']}, consistency {best_other['consistency']}",
                              float(best_other["predictions_held"])))
    report.set_verdict(
        "Which model form reproduces the paper?", answer, heads,
        caveat=("Table 4 at 1 N·m is the one number predicted out of sample (one residual damping is fitted to "
                "row 1). The trend shapes of Figs. 10(b), 11(b) and 12 are the paper's model results, not "
                "measurements, and the empirical X0 amplitude law was chosen among these variants because it gives them: for "
                "the chosen variant they are model selection rather than independent evidence."))
    return list(lead["variant"])


def page(results: list, statements: pd.DataFrame, figure_dir: str | Path | None = None) -> Report:
    """The page of a ``paper_figures`` study: the verdict, the scorecard (predictions first), the
    statements of each kind × variants, why each statement is of its kind; in the appendix every
    value and, if ``figure_dir`` is given, the leading variant's figures (``<variant>/<key>.png``)."""
    report = Report("Paper figures reproduced by each model-form variant")
    card = scorecard(statements)
    leaders = _verdict(report, card)
    report.add_paragraph("Generated by `uqspline run studies/paper_figures.toml`; see docs/reproduction.md. A "
                         "prediction can fail: no number of the model was fitted or tuned to it. A consistency check "
                         "holds by tuning (the first critical speed, Table 4's first row) or by the model's "
                         "construction (e.g. γ = μT/0.48 ≥ 1 locks the coupling); it shows the model is what it was "
                         "built to be, not that it predicts.")
    report.add_heading("Scorecard")
    damping = {r.name: (r.stabilising_damping_N_s_per_m, r.table4_residual_damping_N_s_per_m) for r in results}
    shown = card[["variant", "predictions", "consistency", "table4_1Nm_model", "table4_1Nm_relative_error"]].assign(
        stabilising_damping_N_s_per_m=[damping.get(v, (math.nan,) * 2)[0] for v in card["variant"]],
        table4_residual_damping_N_s_per_m=[damping.get(v, (math.nan,) * 2)[1] for v in card["variant"]])
    report.add_table(shown.rename(columns={"table4_1Nm_model": "Table 4 at 1 N·m (paper 3519 r/min)",
                                           "table4_1Nm_relative_error": "relative error",
                                           "stabilising_damping_N_s_per_m": "SFD damping that stabilises (N·s/m)",
                                           "table4_residual_damping_N_s_per_m": "residual damping fitted to Table 4 "
                                                                                "row 1 (N·s/m)"}),
                     "Scorecard: predictions and consistency checks held per variant",
                     float_format={"relative error": _signed_percent})
    report.add_heading("Predictions")
    report.add_table(_pivot(statements, PREDICTION), "Predictions per variant (–: a consistency check for that "
                     "variant)")
    report.add_heading("Consistency checks")
    report.add_table(_pivot(statements, CONSISTENCY), "Consistency checks per variant: they hold by tuning or by "
                     "construction (–: a prediction for that variant)")
    report.add_heading("Why each statement is a prediction or a consistency check")
    report.add_table(_reasons(statements), "Why each statement is of its kind")
    report.start_appendix()
    report.add_heading("Every statement per variant", 3)
    report.add_table(statements, "Every statement per variant (as statements.csv)",
                     float_format={"relative_error": _signed_percent}, csv_only=("why",))
    if figure_dir is not None:
        for key in ("fig10a", "fig10b", "fig11a", "fig11b", "fig12", "fig19b"):
            png = Path(figure_dir) / leaders[0] / f"{key}.png"
            if png.exists():
                report.add_figure(png, f"{key}: {leaders[0]}")
    return report
