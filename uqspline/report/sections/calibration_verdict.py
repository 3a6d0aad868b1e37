"""The top of the calibration page: the verdict (the question, what the tests identify, the
posterior median and interval of μ, clearance and gas fraction, the recommended action and its
caveat) and the warnings on what weakens those numbers (sampler diagnostics, failed model runs,
the surrogate disagreeing with the full model).

The verdict reads the main run: NUTS on the surrogate when the study has it, else the first run.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from uqspline.report.page import Headline

if TYPE_CHECKING:
    from uqspline.report.page import Report
    from uqspline.uq.calibration import ThresholdSurrogate

__all__ = ["MAX_R_HAT", "MIN_ESS_BULK", "SURROGATE_SLACK", "add_model_warnings", "diagnostic_problems",
           "main_run", "set_calibration_verdict"]

#: Limits of the sampler diagnostics beyond which a run's posterior is flagged (Vehtari et al. 2021).
MAX_R_HAT = 1.01
MIN_ESS_BULK = 400
#: The surrogate's error at posterior draws may exceed its error at prior draws (the one the
#: likelihood adds to the noise) by this factor before the page warns.
SURROGATE_SLACK = 1.5

_NAMES = {"mu": "friction coefficient μ", "clearance_scale": "clearance / design value",
          "sfd_gas_fraction": "SFD gas fraction β0"}


def diagnostic_problems(row: Mapping[str, Any]) -> list[str]:
    """What is wrong with one run's sampler diagnostics (max R-hat, min bulk ESS, divergences)."""
    problems = []
    r_hat, ess, div = row.get("max_r_hat"), row.get("min_ess_bulk"), row.get("divergences")
    if r_hat is not None and np.isfinite(r_hat) and r_hat > MAX_R_HAT:
        problems.append(f"max R-hat {r_hat:.4f} > {MAX_R_HAT:g}")
    if ess is not None and np.isfinite(ess) and ess < MIN_ESS_BULK:
        problems.append(f"min bulk ESS {ess:.4g} < {MIN_ESS_BULK}")
    if div is not None and np.isfinite(div) and div > 0:
        problems.append(f"{int(div)} divergent transitions")
    return problems


def main_run(summary: pd.DataFrame) -> str:
    """The run the verdict reads: NUTS on the surrogate when there is one, else the first."""
    runs = list(dict.fromkeys(summary["run"]))
    return "nuts_surrogate" if "nuts_surrogate" in runs else runs[0]


def _interval(row: Mapping[str, Any], name: str) -> str:
    digits = {"sfd_gas_fraction": ".5f", "clearance_scale": ".3f"}.get(name, ".3g")
    return (f"median {format(row['median'], digits)} (90 % interval {format(row['q05'], digits)} to "
            f"{format(row['q95'], digits)}; prior {format(row['prior_q05'], digits)} to "
            f"{format(row['prior_q95'], digits)})")


def _headlines(summary: pd.DataFrame, run: str) -> list[Headline]:
    rows = summary[summary["run"] == run].set_index("parameter")
    return [Headline(f"{label}, {run}", _interval(rows.loc[name], name), float(rows.loc[name, "median"]))
            for name, label in _NAMES.items() if name in rows.index]


def _answer(identified: pd.DataFrame, run: str) -> str:
    rows = identified[identified["run"] == run]
    if rows.empty:
        return f"Run {run}: no identification table (posterior against prior spread) was computed."
    by = {v: [_NAMES.get(p, p) for p in rows.loc[rows["verdict"] == v, "parameter"] if p in _NAMES]
          for v in dict.fromkeys(rows["verdict"])}
    parts = [f"{v}: {', '.join(names)}" for v, names in by.items() if names]
    return f"What the tests pin down ({run}, amplitude law {rows['amplitude_law'].iloc[0]}): " + "; ".join(parts) + "."


def _action(identified: pd.DataFrame, run: str, problems: list[str]) -> str:
    if problems:
        return (f"Do not use the posterior of {run} yet ({'; '.join(problems)}): rerun it with more draws or "
                "tuning steps, then read the numbers.")
    rows = identified[identified["run"] == run]
    weak = [_NAMES[p] for p in rows.loc[rows["verdict"] != "identified", "parameter"] if p in _NAMES]
    if weak:
        return (f"Use this posterior for the risk study; to learn {', '.join(weak)}, run the test the test-plan "
                "study ranks first (expected information gain).")
    return "Use this posterior for the risk study."


def _caveat(surrogate: "ThresholdSurrogate | None", run: str) -> str:
    text = ("The posterior holds for the model form and amplitude law it was fitted with; the stable runs enter as "
            "censored (threshold above the highest tested speed), the locking as the model's slip criterion.")
    if surrogate is not None and run.startswith("nuts_surrogate"):
        rmse = surrogate.validation.get("rmse_rpm", float("nan"))
        text += f" It rests on the surrogate (RMSE {rmse:.1f} r/min against the full model, added to the noise)."
    return text


def set_calibration_verdict(report: "Report", *, summary: pd.DataFrame, identified: pd.DataFrame,
                            diagnostics: pd.DataFrame, surrogate: "ThresholdSurrogate | None" = None) -> None:
    """The verdict block of the calibration page (shown first)."""
    run = main_run(summary)
    row = diagnostics[diagnostics["run"] == run]
    problems = diagnostic_problems(row.iloc[0].to_dict()) if len(row) else []
    report.set_verdict("What do the tests say about the friction coefficient μ, the spline clearance and the SFD "
                       "gas fraction β0, and can the posterior be used?", _answer(identified, run),
                       _headlines(summary, run), met=False if problems else None,
                       action=_action(identified, run, problems), caveat=_caveat(surrogate, run))


def add_model_warnings(report: "Report", diagnostics: pd.DataFrame, surrogate: "ThresholdSurrogate | None",
                       posterior_check: Mapping[str, Any] | None) -> None:
    """Warnings per run whose chains have not converged, mix poorly or diverge, per run with failed
    model runs, and when the surrogate disagrees with the full model."""
    for row in diagnostics.to_dict(orient="records"):
        problems = diagnostic_problems(row)
        if problems:
            report.add_warning(f"Run {row.get('run', '?')}: {'; '.join(problems)}. Its posterior may not be a "
                               "reliable sample: read its numbers with care, or rerun it longer or re-parametrised.")
        failed = row.get("failed_runs")
        if failed is not None and np.isfinite(failed) and failed > 0:
            report.add_warning(f"Run {row.get('run', '?')}: {int(failed)} model runs failed; the likelihood gives "
                               "them zero weight, so the posterior avoids where they occurred.")
    if surrogate is None:
        return
    v = surrogate.validation
    if v.get("failed"):
        report.add_warning(f"{int(v['failed'])} full-model runs of the surrogate validation failed: its error is "
                           "measured without them.")
    prior_rmse, post_rmse = v.get("rmse_rpm", float("nan")), (posterior_check or {}).get("rmse_rpm", float("nan"))
    if np.isfinite(prior_rmse) and np.isfinite(post_rmse) and post_rmse > SURROGATE_SLACK * prior_rmse:
        report.add_warning(f"The surrogate disagrees with the full model at posterior draws: RMSE {post_rmse:.1f} r/min "
                           f"against {prior_rmse:.1f} r/min at prior draws (the error the likelihood allows for). "
                           "Read the SMC runs on the full model where they differ.")
