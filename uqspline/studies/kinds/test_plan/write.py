"""The files of a test-plan study: tables (CSV), ``test_plan.json`` and the report.

| file | content |
|---|---|
| ``ranking.csv`` | every candidate test: its settings, cost, whether the plan may use it, the joint and marginal EIGs, the predictive outcome probabilities, the headline and model-form columns (each estimate with ``_se``), ranked by joint EIG |
| ``plan.csv`` | the greedy plan: step, the test's settings, batch EIG with its error, gain, cost; ``in_plan`` marks the budget's steps (the others are the campaign's) |
| ``identifiability.csv`` | the full-model structural check per parameter, with the surrogate's own change beside it |
| ``headlines.csv`` | each headline now: mean, sd, quantile over the knowledge |
| ``linear_gaussian_check.csv`` | the estimators against the closed forms |
| ``campaign.csv``, ``campaign_summary.csv`` | the simulated campaign per replication and strategy, and its means and ratios |
| ``test_plan.json`` | settings, sources (file hashes), frozen parameters, forward-run counts, headline numbers (what the outputs are the results of: no wall times, which go to the runner's ``run.json``) |
| ``index.html``, ``summary.md``, one CSV per table (named by its caption), ``figure-N.png`` | the report (:mod:`uqspline.report.sections.test_plan`) |
"""
from __future__ import annotations

import hashlib
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from uqspline.report.page import Report
from uqspline.report.sections.test_plan import add_test_plan_section, describe_test
from uqspline.studies.schema.test_plan import SETTING_NAMES
from uqspline.util.atomic import atomic_write_dataframe, atomic_write_json
from uqspline.util.jsonable import jsonable

if TYPE_CHECKING:
    from uqspline.studies.kinds.test_plan.run import Results

__all__ = ["write_outputs"]


def _sha256(path: Path | None) -> str | None:
    if path is None:
        return None
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _tables(r: "Results") -> dict[str, pd.DataFrame]:
    """The tables, with each test's settings beside its numbers."""
    tests = r.cfg.tests.assign(plan_may_use=[i in set(r.cfg.eligible) for i in range(len(r.cfg.tests))])
    ranking = tests.join(r.ranking.set_index("test")).rename_axis("test").reset_index()
    ranking = ranking.sort_values("joint_eig", ascending=False, kind="stable").reset_index(drop=True)
    ranking.insert(0, "rank", range(1, len(ranking) + 1))
    plan = r.plan.join(r.cfg.tests.loc[:, list(SETTING_NAMES)], on="test")
    plan["in_plan"] = plan["step"] <= int(r.cfg.table["budget"])
    out = {"ranking.csv": ranking, "plan.csv": plan, "identifiability.csv": r.structure,
           "headlines.csv": r.headlines, "linear_gaussian_check.csv": r.check}
    if r.campaign is not None:
        out.update({"campaign.csv": r.campaign, "campaign_summary.csv": r.campaign_summary})
    return out


def _relative(path: Path | None, base: Path) -> str | None:
    """A path as the study file would name it (relative to its folder)."""
    return None if path is None else os.path.relpath(path, base)


def _provenance(r: "Results", base: Path) -> dict[str, Any]:
    s = r.cfg.sources
    alt = r.cfg.alternative
    return {
        "knowledge": s.knowledge, "source": r.knowledge.source, "posterior": _relative(s.posterior_path, base),
        "posterior_sha256": _sha256(s.posterior_path), "calibration_run": s.run,
        "surrogate": _relative(s.surrogate_path, base),
        "surrogate_rmse_rpm": float(s.surrogate.validation.get("rmse_rpm", 0.0)), "locking_sd_log": s.locking_sd_log,
        "knowledge_draws": r.knowledge.n, "pool_draws": r.pool_size,
        "alternative": None if alt is None else {"amplitude_law": alt[0], "posterior": _relative(alt[1], base),
                                                 "posterior_sha256": _sha256(alt[1])},
        "first_critical_speed_rpm": s.constants.first_critical_speed_rpm,
        "rig_check": " ".join(n for n in (*s.notes, alt[3] if alt else None) if n) or "manifest hashes equal",
    }


def _headline(tables: Mapping[str, pd.DataFrame], r: "Results") -> dict[str, Any]:
    ranking, plan = tables["ranking.csv"], tables["plan.csv"]
    best = ranking.iloc[0]
    out = {"best_test": describe_test(best), "best_joint_eig": float(best["joint_eig"]),
           "best_joint_eig_se": float(best["joint_eig_se"]),
           "plan": [describe_test(row) for _, row in plan[plan["in_plan"]].iterrows()],
           "plan_batch_eig": float(plan[plan["in_plan"]]["batch_eig"].iloc[-1]),
           "not_identifiable": r.structure.loc[r.structure.verdict == "not identifiable", "parameter"].tolist(),
           "linear_gaussian_max_abs_z": float(r.check["z"].abs().max()),
           "best_minus_second_joint_eig": dict(r.paired)}
    if r.campaign_summary is not None:
        out["campaign"] = r.campaign_summary.to_dict("records")
    return out


def write_outputs(r: "Results", out_dir: Path, study_name: str, study_folder: Path) -> dict[str, Any]:
    """Write every file of the study (module docstring); returns the manifest's kind_details."""
    out_dir = Path(out_dir)
    tables = _tables(r)
    for name, frame in tables.items():
        atomic_write_dataframe(frame, out_dir / name)
    provenance = _provenance(r, Path(study_folder))
    report = Report(f"Which test to run next: {study_name}")
    add_test_plan_section(report, ranking=tables["ranking.csv"], plan=tables["plan.csv"], structure=r.structure,
                          headlines=r.headlines, headline_specs=r.cfg.headlines, check=r.check,
                          campaign=r.campaign, campaign_summary=r.campaign_summary, frozen=r.frozen,
                          provenance=provenance, settings=dict(r.cfg.table), counts=r.counts,
                          paired={**r.paired, "second_test": describe_test(r.cfg.tests.iloc[r.paired["second"]])},
                          reference=[describe_test(r.cfg.tests.iloc[i]) for i in r.cfg.reference])
    report.write(out_dir)
    headline = _headline(tables, r)
    details = {"settings": jsonable(dict(r.cfg.table)), "sources": provenance, "frozen": dict(r.frozen),
               "counts": dict(r.counts), "headline": headline,
               "outputs": [*tables, "test_plan.json", "index.html", "summary.md"]}
    atomic_write_json(jsonable(details), out_dir / "test_plan.json")
    details["timings"] = dict(r.timings)
    line = (f"{study_name}: {len(r.cfg.tests)} candidate tests; best {headline['best_test']} "
            f"(joint EIG {headline['best_joint_eig']:.3f} ± {headline['best_joint_eig_se']:.3f} nats); plan of "
            f"{len(headline['plan'])}: batch EIG {headline['plan_batch_eig']:.3f} nats; "
            f"{r.timings.get('total_s', 0.0):.0f} s -> {out_dir}")
    return {**details, "summary": line}
