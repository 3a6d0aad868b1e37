"""Running a sensitivity or surrogate study: the analyses in order, then the files.

:func:`run_sensitivity_study` runs a loaded study (``uqspline.studies.load_study``) into a folder
and returns its :class:`~uqspline.studies.kinds.sensitivity.results.StudyResult`; :func:`run` is
the kind's runner for ``uqspline run`` (the resolved ``[execution]``, the manifest details).
"""
from __future__ import annotations

import functools
import logging
import os
import time
from pathlib import Path
from typing import Any

import pandas as pd

from uqspline.studies.executors import make_executor
from uqspline.studies.kinds.sensitivity.analyses import (
    comparison,
    refusal,
    run_morris,
    run_pawn,
    run_sobol,
    run_surrogates,
)
from uqspline.studies.kinds.sensitivity.config import StudyConfig, study_config
from uqspline.studies.kinds.sensitivity.evaluations import Evaluations
from uqspline.studies.kinds.sensitivity.probabilities import probabilities
from uqspline.studies.kinds.sensitivity.results import StudyResult
from uqspline.studies.kinds.sensitivity.write import (
    write_report,
    write_results_json,
    write_summary,
    write_tables,
)
from uqspline.studies.runner import StudyRun
from uqspline.studies.spec import STORE_FILE, Study
from uqspline.studies.store import EvaluationStore
from uqspline.util.errors import AnalysisRefused
from uqspline.util.log import stage

log = logging.getLogger(__name__)

__all__ = ["run", "run_sensitivity_study"]


def _timed(timings: dict[str, float], key: str, fn, *args):
    t0 = time.perf_counter()
    try:
        return fn(*args)
    finally:
        timings[key] = time.perf_counter() - t0


def _surrogate_stage(cfg: StudyConfig, ev: Evaluations, res: dict[str, Any], refused: list) -> None:
    try:
        res["surrogates"], train, val = run_surrogates(cfg, ev, refused)
        res["validation"] = val
        res["comparison"] = comparison(res["sobol"], res["surrogates"])
        res["probabilities"] = probabilities(cfg, res["surrogates"], train, val, refused)
    except ValueError as exc:  # failed evaluations under failed = "raise"
        refused.append(refusal("surrogate", ", ".join(cfg.surrogate.outputs), exc))
        res["surrogates"] = {}


def _analyse(cfg: StudyConfig, ev: Evaluations, timings: dict[str, float]) -> dict[str, Any]:
    """Sobol', Morris, PAWN and the surrogates, as the study asks, in this order."""
    refused: list[dict[str, str]] = []
    res: dict[str, Any] = {"sobol": {}, "convergence": None, "morris": {}, "pawn": {}, "surrogates": {},
                           "comparison": None, "probabilities": None, "validation": None, "refused": refused}
    asked = [name for name, on in (("Sobol' indices and their convergence (Saltelli design)", cfg.sobol),
                                    ("Morris screening", cfg.morris), ("PAWN indices", cfg.pawn),
                                    ("polynomial chaos surrogates and their validation", cfg.surrogate)) if on]
    steps = iter(range(1, len(asked) + 2))
    if cfg.sobol:
        stage(log, next(steps), len(asked) + 1, asked[0])
        res["sobol"], res["convergence"] = _timed(timings, "sobol_s", run_sobol, cfg, ev, refused)
    if cfg.morris:
        stage(log, next(steps), len(asked) + 1, "Morris screening")
        res["morris"] = _timed(timings, "morris_s", run_morris, cfg, ev, refused)
    if cfg.pawn:
        stage(log, next(steps), len(asked) + 1, "PAWN indices")
        res["pawn"] = _timed(timings, "pawn_s", run_pawn, cfg, ev, refused)
    if cfg.surrogate:
        stage(log, next(steps), len(asked) + 1, asked[-1])
        _timed(timings, "surrogate_s", _surrogate_stage, cfg, ev, res, refused)
    stage(log, next(steps), len(asked) + 1, "writing the tables, figures and summary")
    return res


def _summary_line(cfg: StudyConfig, res: dict[str, Any], ev: Evaluations, total_s: float, out: Path) -> str:
    runs = res["runs"]
    n_eval = int(runs["evaluated"].sum()) if len(runs) else 0
    n_rows = int(runs["distinct"].sum()) if len(runs) else 0
    errs = ", ".join(f"{k}: RMSE/sd {s.validation.relative_rmse:.3g}" for k, s in res["surrogates"].items()
                     if s.validation is not None)
    return (f"{cfg.name}: {cfg.kind}, {n_rows} distinct design points, {n_eval} model runs "
            f"({n_rows - n_eval} reused), {sum(int(r['failed']) for r in ev.log)} failed, "
            f"{len(res['refused'])} refused{'; ' + errs if errs else ''}; {total_s:.1f} s -> {out}")


def run_sensitivity_study(study: Study, out_dir: str | os.PathLike | None = None, *, quiet: bool = False,
                          executor: Any = None, chunk_size: int | None = None, retry_failed: bool = False,
                          figures: bool = True) -> StudyResult:
    """Run a loaded sensitivity or surrogate study.

    ``kind = "sensitivity"``: Sobol' indices with CIs and their convergence, Morris screening,
    PAWN, and (with a ``[surrogate]`` table) the polynomial chaos surrogates beside SALib.
    ``kind = "surrogate"``: polynomial chaos of each ``[surrogate] outputs`` entry, trained on
    ``[design]``, validated on a held-out design (LOO error, R², RMSE / sd, worst error, parity
    plot), saved as JSON; its Sobol' indices from the coefficients; P(output < value) on the
    surrogate and P(status) by classifiers.

    Parameters
    ----------
    study : Study
        From :func:`uqspline.studies.load_study` (the kind's tables already read and validated).
    out_dir : path, optional
        Where the tables, figures, ``results.json``, ``summary.md`` and ``store.sqlite`` go
        (default: the study's output folder).
    quiet : bool
        No progress bars.
    executor : None, {"serial", "processes", "dask"}, an executor or a zero-argument factory
        Where missing evaluations run (default: processes on every core). An executor object is
        left open; one made here is closed at the end. Nothing is started when the store holds
        every row.
    chunk_size, retry_failed : see :func:`uqspline.studies.evaluate.evaluate`.
    figures : bool
        Write the PNG figures (False: tables and JSON only, for quick checks).

    Returns
    -------
    StudyResult
        Refused analyses (censored, failed or constant outputs) are listed in ``refused`` with
        their reason and written to ``refused.csv``; failed evaluations to ``failures.csv``.
    """
    started = time.perf_counter()
    cfg = study_config(study)
    out = Path(study.output_dir if out_dir is None else out_dir)
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    with EvaluationStore(out / STORE_FILE) as store:
        ev = Evaluations(cfg, store, executor, quiet, chunk_size, retry_failed)
        try:
            res = _analyse(cfg, ev, timings)
        finally:
            ev.close()
    res["runs"] = pd.DataFrame(ev.log)
    res["failures"] = pd.concat(ev.failures, ignore_index=True) if ev.failures else None
    timings["evaluate_s"] = float(res["runs"]["evaluate_wall_s"].sum()) if len(res["runs"]) else 0.0
    files = _timed(timings, "write_s", write_tables, cfg, out, res, figures)
    timings["total_s"] = time.perf_counter() - started
    res["timings"] = timings
    summary = _summary_line(cfg, res, ev, timings["total_s"], out)
    files.append(write_summary(cfg, out, res))
    files.append(_timed(timings, "report_s", write_report, cfg, out, res, files))
    result = StudyResult(cfg, out, res["sobol"], res["convergence"], res["morris"], res["pawn"], res["surrogates"],
                         res["comparison"], res["probabilities"], res["runs"], res["refused"],
                         files + ["results.json"], timings, summary)
    write_results_json(result)
    return result


def run(run: StudyRun) -> dict[str, Any]:
    """The kind's runner: run ``run.study`` into ``run.output_dir`` with the resolved
    ``[execution]``; returns the manifest details (:meth:`StudyResult.manifest`)."""
    spec = run.execution
    factory = functools.partial(make_executor, spec.executor, spec.workers, spec.scheduler)
    result = run_sensitivity_study(run.study, run.output_dir, quiet=run.quiet, executor=factory,
                                   chunk_size=spec.chunk_size, retry_failed=spec.retry_failed)
    if result.refused and not (result.sobol or result.morris or result.pawn or result.surrogates):
        raise AnalysisRefused(f"{run.study.name}: every analysis the study asks for was refused "
                              f"({len(result.refused)}); the reasons are in {run.output_dir / 'refused.csv'}")
    return result.manifest()
