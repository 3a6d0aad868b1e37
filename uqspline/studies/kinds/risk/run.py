"""Running a risk study: its blocks through the evaluation store, then the analyses and the page.

:func:`run_risk_study` evaluates the stage-1 design and the confirmations (:mod:`.plan`) through
one :class:`~uqspline.studies.store.EvaluationStore` (a rerun reuses every stored row), analyses
the runs (:mod:`.analyse`), builds the page (:mod:`uqspline.report.sections.risk`) and writes it
with ``runs.parquet`` and the tables beside it.
"""
from __future__ import annotations

import dataclasses
import hashlib
import logging
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from uqspline import __version__
from uqspline.physics.lubrication import LUBRICATION_INPUTS
from uqspline.report.sections.risk import add_provenance, risk_report
from uqspline.rig import Rig, load_rig
from uqspline.studies.kinds.risk.campbell import CAMPBELL_FILE, campbell_table, envelope_map
from uqspline.studies.kinds.risk.analyse import CURVE_FILE, analyse, extra_files, headline, seeds, shown
from uqspline.studies.kinds.risk.config import risk_config
from uqspline.studies.kinds.risk.plan import (LABELS, block_names, confirmation_plan, load_input_source,
                                              model_columns, plan_risk_design)
from uqspline.studies.store import FAILED, EvaluationStore, context_hash, evaluation_keys
from uqspline.uq.risk.config import InputSource, RiskConfig
from uqspline.util.atomic import atomic_write_dataframe
from uqspline.util.log import stage

log = logging.getLogger(__name__)

__all__ = ["RUNS_FILE", "STORE_FILE", "run", "run_risk_study"]

RUNS_FILE = "runs.parquet"
STORE_FILE = "store.sqlite"


class _Runner:
    """Evaluates design blocks through the store; starts an executor only when rows are missing."""

    def __init__(self, study: Any, out_dir: Path, executor: Any, quiet: bool):
        from uqspline.studies import evaluation_context, study_model

        self.study, self.quiet = study, quiet
        self.store_path = out_dir / STORE_FILE
        self.context = evaluation_context(study)
        self.model = study_model(study)
        self._given = executor
        self._runner = None
        self._owned = False
        self.summaries: list[Any] = []
        self.executor_info: dict[str, Any] = {"kind": None, "started": False}

    def _make(self):
        """An executor from an ExecutionSpec (the study runner's, resolved with the command line),
        or from a kind name resolved as the runner does: the study's scheduler for dask only, its
        workers for any local parallel executor."""
        from uqspline.studies.executors import make_executor

        given, spec = self._given, self.study.execution
        kind = given.executor if hasattr(given, "executor") else (given or spec.executor)
        scheduler = given.scheduler if hasattr(given, "scheduler") else (spec.scheduler if kind == "dask" else None)
        workers = given.workers if hasattr(given, "workers") else (spec.workers if scheduler is None else None)
        return make_executor(kind, None if kind == "serial" else workers, scheduler)

    def _executor(self):
        if self._runner is None:
            given = self._given
            if given is not None and not isinstance(given, str) and hasattr(given, "map_chunks"):
                self._runner, self._owned = given, False
            else:
                self._runner, self._owned = self._make(), True
            self.executor_info = {"kind": type(self._runner).__name__, "started": True,
                                  "n_workers": getattr(self._runner, "n_workers", 1), "repr": repr(self._runner)}
        return self._runner

    def close(self) -> None:
        if self._runner is not None and self._owned:
            self._runner.close()
        self._runner = None

    def __call__(self, plan: pd.DataFrame, description: str) -> pd.DataFrame:
        from uqspline.studies.evaluate import evaluate

        chunk = getattr(self._given, "chunk_size", None) or self.study.execution.chunk_size
        retry = getattr(self._given, "retry_failed", None)
        retry = self.study.execution.retry_failed if retry is None else retry
        signature = plan[[c for c in plan.columns if c not in LABELS]].notna().apply(tuple, axis=1)
        parts = []
        with EvaluationStore(self.store_path) as store:
            for (block, _), rows in plan.groupby([block_names(plan), signature], sort=False):
                samples = rows[model_columns(rows)]
                keys = evaluation_keys(self.context, samples)
                known = store.fetch(keys, include_failed=not retry)
                runner = self._executor() if any(k not in known for k in keys) else None
                results, summary = evaluate(self.model, samples, context=self.context, store=store,
                                            executor=runner, chunk_size=chunk, progress=not self.quiet,
                                            description=f"{description} {block}", retry_failed=retry,
                                            block=block)
                self.summaries.append(summary)
                results = results.rename(columns={c: f"{c}_out" for c in results.columns if c in rows.columns})
                parts.append(pd.concat([rows, results], axis=1))
        return pd.concat(parts).loc[plan.index]


def _evaluate(cfg: RiskConfig, study: Any, source: InputSource, runner: _Runner,
              timings: dict[str, float]) -> pd.DataFrame:
    """Stage 1 (every block), then the confirmations of the levels with no instability."""
    try:
        t = time.perf_counter()
        design = plan_risk_design(cfg, study, source)
        stage(log, 1, 4, f"model runs of the design ({len(design)} rows: reference point, maps, envelope)")
        runs = runner(design, f"{study.name}: stage 1")
        timings["stage1_s"] = time.perf_counter() - t
        t = time.perf_counter()
        confirm = confirmation_plan(cfg, study, source, runs)
        if confirm is not None:
            stage(log, 2, 4, f"confirmation runs of the levels with no instability ({len(confirm)} rows)")
            confirm.index = confirm.index + len(runs)
            runs = pd.concat([runs, runner(confirm, f"{study.name}: confirm")])
        else:
            stage(log, 2, 4, "no level needs confirmation runs")
        timings["stage2_s"] = time.perf_counter() - t
    finally:
        runner.close()
    return runs.reset_index(drop=True)


def _counts(runs: pd.DataFrame, runner: _Runner) -> dict[str, Any]:
    s = runner.summaries
    return {
        "rows": int(len(runs)), "evaluations_planned": int(sum(x.planned - x.duplicates for x in s)),
        "evaluated": int(sum(x.evaluated for x in s)), "reused": int(sum(x.reused for x in s)),
        "duplicates": int(sum(x.duplicates for x in s)), "failed": int((runs["status"] == FAILED).sum()),
        "by_block": {str(k): int(v) for k, v in runs["block"].value_counts().sort_index().items()},
        "by_status": {str(k): int(v) for k, v in runs["status"].value_counts().sort_index().items()},
    }


def _sha_file(path: Path | None) -> str | None:
    return hashlib.sha256(path.read_bytes()).hexdigest() if path is not None and path.is_file() else None


def _provenance(study: Any, source: InputSource, results: Any, counts: Mapping[str, Any]) -> dict[str, Any]:
    """The provenance rows of the page: versions, hashes, files, seeds and counts: what the page is
    the result of, the same for the same study, rig and code on any machine (what this run reused
    and how long it took are in ``run.json``)."""
    from uqspline.studies import evaluation_context, model_source_sha256

    rig, seed, sens = study.rig, seeds(study), results.sensitivity
    d = study.design
    return {
        "uqspline version": __version__,
        "model source SHA-256 (physics modules)": model_source_sha256(),
        "rig": rig.name,
        "rig content SHA-256 (after overrides)": rig.content_hash(),
        "rig file SHA-256": _sha_file(Path(rig.path)) if rig.path else "n/a",
        "study file": shown(study.path, study) if study.path else "n/a",
        "study SHA-256": study.file_sha256 or "n/a",
        "evaluation store context SHA-256": context_hash(evaluation_context(study)),
        "input source": source.kind + (f" ({shown(source.file, study)}, SHA-256 {source.file_sha256})"
                                       if source.file else ""),
        "sensitivity report used for the ranking": f"{sens.file}, SHA-256 {sens.sha256}" if sens else "none",
        "design": f"{d.method}, n = {int(d.n)}, seed = {int(d.seed)}",
        "seeds (envelope, critical speeds, surrogate)": ", ".join(str(seed[k]) for k in
                                                                  ("envelope", "critical", "surrogate")),
        "rows (design points incl. repeats)": counts["rows"],
        "failed evaluations": counts["failed"],
        "rows per block": ", ".join(f"{k}: {v}" for k, v in counts["by_block"].items()),
        "statuses": ", ".join(f"{k}: {v}" for k, v in counts["by_status"].items()),
        "this run (runs made, reused and repeated, executor, wall times, host)": "run.json beside this page",
    }


def _as_rig(rig: Any) -> Rig:
    return rig if isinstance(rig, Rig) else load_rig(rig)


def _as_study(config: Any, rig: Any, study_path: Any) -> Any:
    """The :class:`~uqspline.studies.Study` of ``config``: a loaded study, or the parsed TOML of
    one, read by the study loader (``study_path`` resolves its relative paths)."""
    if hasattr(config, "tables") and hasattr(config, "settings"):
        return config if rig is None or rig is config.rig else dataclasses.replace(config, rig=_as_rig(rig))
    if not isinstance(config, Mapping):
        raise ValueError("config must be a uqspline.studies.Study or the parsed study TOML, "
                         f"got {type(config).__name__}")
    import tomli_w

    from uqspline.studies import parse_study

    path = Path(study_path).resolve() if study_path is not None else Path.cwd() / "study.toml"
    study = parse_study(tomli_w.dumps(dict(config)), path)
    if rig is None:
        return study
    # The rig should come with the study's overrides applied; applying them again changes nothing
    # then, and makes a rig passed without them right (lubrication inputs are no rig values).
    overrides = {k: v for k, v in study.overrides.items() if k not in LUBRICATION_INPUTS}
    return dataclasses.replace(study, rig=_as_rig(rig).with_overrides(overrides))


def _summary_line(study: Any, counts: Mapping[str, Any], timings: Mapping[str, float], p: Any, index: Path) -> str:
    return (f"{study.name}: {counts['rows']} rows, {counts['evaluated']} runs ({counts['reused']} reused), "
            f"{counts['failed']} failed, {timings['total_s']:.1f} s; at the reference point: "
            f"{p['statement'] if p else 'n/a'} -> {index}")


def run_risk_study(config: Any, rig: Any, out_dir: str | os.PathLike, quiet: bool = False, executor: Any = None,
                   *, study_path: str | os.PathLike | None = None) -> dict[str, Any]:
    """Run a ``kind = "risk"`` study and write its report into ``out_dir``.

    Parameters
    ----------
    config : uqspline.studies.Study or mapping
        The loaded study, or its parsed TOML (read by the study loader; ``study_path`` resolves
        its relative paths, default the current folder).
    rig : Rig, path or None
        The rig after the study's ``[overrides]`` (None: the study's own).
    out_dir : path
        Output folder: ``index.html``, ``summary.md``, one CSV per table (named by its caption),
        ``figure-N.png``, ``campbell.csv``, ``runs.parquet`` and the evaluation store ``store.sqlite`` (a rerun reuses it).
    quiet : bool
        No progress bars.
    executor : executor object, kind name, ExecutionSpec or None
        Where the forward runs go (default: the study's ``[execution]``). An executor object is
        left open.

    Returns
    -------
    dict
        For ``manifest.json``: ``summary`` (one line), ``headline`` numbers, ``counts``,
        ``seeds``, ``timings``, ``input_source``, ``outputs``; ``results`` holds every run (a
        DataFrame, popped by the study runner).
    """
    started = time.perf_counter()
    timings: dict[str, float] = {}
    study = _as_study(config, rig, study_path)
    cfg = risk_config(study)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    source = load_input_source(cfg, study)
    runner = _Runner(study, out, executor, quiet)
    runs = _evaluate(cfg, study, source, runner, timings)
    atomic_write_dataframe(runs, out / RUNS_FILE)
    t = time.perf_counter()
    stage(log, 3, 4, "analysis: probabilities with their bounds, threshold distribution, surrogate, drivers")
    results = analyse(cfg, study, source, runs, timings)
    t_campbell = time.perf_counter()
    results = dataclasses.replace(results, campbell=campbell_table(study, runs), envelope_map=envelope_map(cfg, runs))
    timings["campbell_s"] = time.perf_counter() - t_campbell
    report = risk_report(results)
    timings["analysis_s"] = time.perf_counter() - t
    timings["total_s"] = time.perf_counter() - started
    counts = _counts(runs, runner)
    add_provenance(report, _provenance(study, source, results, counts))
    t = time.perf_counter()
    stage(log, 4, 4, f"writing the page and its tables to {out}")
    index = report.write(out)
    for name, frame in extra_files(results).items():
        atomic_write_dataframe(frame, out / name)
    if results.campbell is not None:
        atomic_write_dataframe(results.campbell, out / CAMPBELL_FILE)
    timings["write_s"] = time.perf_counter() - t
    numbers = headline(results)
    if source.file:  # the page and summary.json read the same in any clone
        numbers["input_source"] = f"posterior {shown(source.file, study)}"
    return {
        "summary": _summary_line(study, counts, timings, numbers.get("p_unstable_mcos_reference"), index),
        "headline": numbers, "counts": counts, "timings": timings, "seeds": seeds(study),
        "input_source": {"kind": source.kind, "file": str(source.file) if source.file else None,
                         "sha256": source.file_sha256},
        "outputs": ["index.html", "summary.md", RUNS_FILE, CURVE_FILE, CAMPBELL_FILE, STORE_FILE], "executor": runner.executor_info,
        "results": runs,
    }


def run(run: Any) -> dict[str, Any]:
    """The registry's runner of ``kind = "risk"`` (:class:`~uqspline.studies.StudyRun` → manifest details)."""
    return run_risk_study(run.study, None, run.output_dir, run.quiet, executor=run.execution)
