"""``kind = "sweep"``: a design of experiments through the forward model.

The design is the study's uncertain inputs (``[inputs.NAME]`` sampled by ``[design]``), its test
matrix (``[[test_points]]``, ``[test_matrix]``), or both crossed; the spline oil flow becomes μ
(:func:`uqspline.physics.lubrication.friction_from_inputs`). Every run is stored, so a killed
sweep resumes and a rerun reuses its rows.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time
from typing import Any

import numpy as np
import pandas as pd

from uqspline.physics.lubrication import LUBRICATION_INPUTS, OIL_FLOW, friction_from_inputs
from uqspline.studies.spec import (DESIGN_FILE, RESULTS_CSV, RESULTS_FILE, STORE_FILE, SUMMARY_FILE, Study,
                                   model_columns)
from uqspline.studies.store import FAILED
from uqspline.uq.designs import Design, cross_with_uncertain, space_design
from uqspline.util.atomic import atomic_write_dataframe
from uqspline.util.log import stage

log = logging.getLogger(__name__)

__all__ = ["plan", "run", "sweep_design"]


def sweep_design(study: Study) -> Design:
    """The seeded design of a sweep, with its labels and the derived μ.

    * inputs only: ``design.n`` samples by ``design.method``;
    * a test matrix only: its rows;
    * both: ``design.n`` samples of the inputs at each test point
      (:func:`uqspline.uq.designs.cross_with_uncertain`, common samples unless
      ``design.common_samples = false``).

    Columns: ``test_point`` and ``series`` (with a test matrix), the test-matrix parameters, the
    uncertain inputs, lubrication inputs fixed in ``[overrides]``, and ``mu`` when the spline oil
    flow is given (:func:`uqspline.physics.lubrication.friction_from_inputs`).
    """
    spec, space, tp = study.design, study.inputs, study.test_points
    if tp is not None:
        params = tp.drop(columns="series")
        if space is not None:
            design = cross_with_uncertain(params, space, spec.n, method=spec.method, seed=spec.seed,
                                          common_samples=spec.common_samples, **spec.options)
        else:
            samples = pd.concat([pd.DataFrame({"test_point": np.arange(len(params))}), params], axis=1)
            design = Design(samples, "test_matrix", None, len(samples),
                            {"test_points": params.to_dict(orient="list")})
        samples = design.samples.copy()
        samples.insert(1, "series", tp["series"].to_numpy()[samples["test_point"].to_numpy()])
    elif space is not None:
        design = space_design(space, spec.n, method=spec.method, seed=spec.seed, **spec.options)
        samples = design.samples.copy()
    else:
        raise ValueError("a sweep needs [inputs.NAME] tables or a test matrix")
    derived = {}
    for name in LUBRICATION_INPUTS:
        if name in study.overrides and name not in samples.columns:
            samples[name] = float(study.overrides[name])
            derived[name] = float(study.overrides[name])
    if OIL_FLOW in samples.columns:
        columns = {n: samples[n].to_numpy(dtype=float) for n in LUBRICATION_INPUTS if n in samples.columns}
        samples["mu"] = friction_from_inputs(columns, len(samples))
    meta = {**design.metadata, "lubrication_overrides": derived,
            "derived": ["mu"] if "mu" in samples.columns and OIL_FLOW in samples.columns else []}
    return dataclasses.replace(design, samples=samples, metadata=meta, n=len(samples))


def _summary_by_test_point(results: pd.DataFrame) -> pd.DataFrame:
    """Per test point: counts by status, P(threshold in range) with its standard error, and
    quantiles of the threshold speed (a censored row counts at the range end, so a quantile q
    is exact while fewer than a fraction 1 − q of the rows are censored)."""
    rows = []
    tp_cols = [c for c in results.columns if c in ("test_point", "series")]
    for tp, group in results.groupby("test_point", sort=True):
        valid = group[group["status"] != FAILED]
        m = len(valid)
        p = float((valid["status"] == "ok").mean()) if m else math.nan
        th = valid["threshold_speed_rpm"].to_numpy(dtype=float)
        row = {c: group[c].iloc[0] for c in tp_cols}
        row.update(n=len(group), ok=int((group["status"] == "ok").sum()),
                   stable_in_range=int((group["status"] == "stable_in_range").sum()),
                   locked=int((group["status"] == "locked").sum()), failed=int((group["status"] == FAILED).sum()),
                   p_threshold_in_range=p, p_threshold_in_range_se=math.sqrt(p * (1 - p) / m) if m else math.nan,
                   threshold_speed_rpm_p05=float(np.quantile(th, 0.05)) if m else math.nan,
                   threshold_speed_rpm_median=float(np.median(th)) if m else math.nan,
                   threshold_speed_rpm_p95=float(np.quantile(th, 0.95)) if m else math.nan,
                   stability_margin_median=float(valid["stability_margin"].median()) if m else math.nan)
        rows.append(row)
    return pd.DataFrame(rows)


def run_sweep(run: Any) -> dict[str, Any]:
    """``kind = "sweep"``: evaluate the planned design, write design, results and a summary.

    Files (atomic): ``design.parquet``; ``results.parquet`` and ``results.csv`` (the design
    columns, then every forward output; an output whose name is a design column gets ``_out``);
    ``summary_by_test_point.csv`` when there is a test matrix.
    """
    study, out = run.study, run.output_dir
    design = study.plan if study.plan is not None else sweep_design(study)
    timings: dict[str, float] = {}
    started = time.perf_counter()
    atomic_write_dataframe(design.samples, out / DESIGN_FILE)
    samples = design.samples[model_columns(design.samples)]
    stage(log, 1, 2, f"model runs of the design ({len(samples)} rows)")
    evaluated = run.evaluate(samples, description=study.name)
    timings["evaluate_s"] = evaluated.summary.wall_s
    outputs = evaluated.results.rename(columns={c: f"{c}_out" for c in evaluated.results.columns
                                                if c in design.samples.columns})
    results = pd.concat([design.samples, outputs], axis=1)
    written = [DESIGN_FILE, RESULTS_FILE, RESULTS_CSV, STORE_FILE]
    write_started = time.perf_counter()
    stage(log, 2, 2, f"writing the results to {out}")
    atomic_write_dataframe(results, out / RESULTS_FILE)
    atomic_write_dataframe(results, out / RESULTS_CSV)
    if "test_point" in results.columns:
        atomic_write_dataframe(_summary_by_test_point(results), out / SUMMARY_FILE)
        written.append(SUMMARY_FILE)
    timings["write_s"] = time.perf_counter() - write_started
    timings["sweep_s"] = time.perf_counter() - started
    s = evaluated.summary
    by_status = {str(k): int(v) for k, v in results["status"].value_counts().sort_index().items()}
    return {
        "design": design.to_dict(),
        "seed": design.seed,
        "counts": {"rows": s.planned, "evaluations_planned": s.planned - s.duplicates, "reused": s.reused,
                   "evaluated": s.evaluated, "duplicates": s.duplicates, "failed": s.failed,
                   "by_status": by_status},
        "executor": dict(evaluated.executor),
        "timings": timings,
        "outputs": written,
        "results": results,
        "summary": (f"{study.name}: {s.planned} rows, {s.evaluated} runs ({s.reused} reused, {s.duplicates} "
                    f"repeated), {s.failed} failed, {s.wall_s:.1f} s wall, {s.runs_per_s:.1f} runs/s -> {out}"),
    }


#: Entry points of the study registry.
plan, run = sweep_design, run_sweep
