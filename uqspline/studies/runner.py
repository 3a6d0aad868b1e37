"""Running a study: the manifest, the evaluation store, the executor and the kind's runner.

:func:`run_study` validates the file (:func:`uqspline.studies.parse.load_study`), writes
``manifest.json`` with ``"state": "running"``, hands a :class:`StudyRun` to the kind's runner and
rewrites the manifest as ``"complete"``. Forward evaluations go through :meth:`StudyRun.evaluate`:
an :class:`~uqspline.studies.store.EvaluationStore` at ``<output>/store.sqlite`` keyed by
:func:`evaluation_context` (a killed study resumes, a rerun reuses what is there) and the
executor of ``[execution]`` or the command line. :func:`study_status` counts done / failed /
remaining evaluations without writing anything.
"""
from __future__ import annotations

import dataclasses
import datetime
import functools
import hashlib
import importlib.util
import json
import logging
import os
import platform
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from uqspline import __version__
from uqspline.forward import forward
from uqspline.rig import Rig, load_rig
from uqspline.studies.parse import load_study
from uqspline.studies.registry import KINDS, StudyKind
from uqspline.studies.schema.common import EXECUTORS
from uqspline.studies.spec import (MANIFEST_FILE, RUN_FILE, STORE_FILE, SUMMARY_JSON, ExecutionSpec, Study, StudyError, model_columns)
from uqspline.studies.store import FAILED, EvaluationStore, canonical_json, context_hash, evaluation_keys
from uqspline.studies.guards import check_output_folder, check_scheduler, project_root, scheduler_from_environment
from uqspline.util.atomic import atomic_write_json, remove_stale_temporaries
from uqspline.util.jsonable import jsonable

log = logging.getLogger(__name__)

__all__ = ["MODEL_MODULES", "StudyEvaluation", "StudyOutcome", "StudyRun", "evaluation_context", "resolve_execution",
           "model_source_sha256", "run_study", "study_model", "study_status"]

#: Modules whose source decides a forward result; their hash is part of the store context.
MODEL_MODULES = ("uqspline.forward", "uqspline.rig", "uqspline.physics.model", "uqspline.physics.spline",
                 "uqspline.physics.sfd", "uqspline.physics.rotor", "uqspline.physics.stability",
                 "uqspline.physics.stability_bounds", "uqspline.physics.reduction", "uqspline.physics.tooth",
                 "uqspline.physics.assembly", "uqspline.physics.spline_geometry", "uqspline.physics.arrays",
                 "uqspline.physics.oil", "uqspline.physics.lubrication", "uqspline.physics.state_space",
                 "uqspline.physics.supports", "uqspline.physics.threshold_search", "uqspline.physics.structures")


@dataclass(frozen=True)
class StudyEvaluation:
    """What :meth:`StudyRun.evaluate` returns: outputs, the summary, the executor used."""

    results: pd.DataFrame
    summary: Any
    executor: Mapping[str, Any]


@dataclass(frozen=True, eq=False)
class StudyRun:
    """What a kind's handler receives: the study, where to write, how to execute.

    Handlers evaluate through :meth:`evaluate` (store, context, executor and progress handled
    here) and write their files with :mod:`uqspline.util.atomic` under ``output_dir``.
    """

    study: Study
    output_dir: Path
    execution: ExecutionSpec
    quiet: bool = False
    report: bool = False

    @property
    def rig(self) -> Rig:
        return self.study.rig

    @property
    def store_path(self) -> Path:
        return self.output_dir / STORE_FILE

    def context(self) -> str:
        return evaluation_context(self.study)

    def model(self) -> Callable[[pd.DataFrame], pd.DataFrame]:
        return study_model(self.study)

    def evaluate(self, samples: pd.DataFrame, *, description: str | None = None,
                 block: str | None = None) -> StudyEvaluation:
        """Evaluate the forward model on ``samples`` (model parameter columns only), recorded in
        the store as the block ``block`` of the study (default ``"design"``; ``uqspline status``).

        Rows already in the store are reused; an executor is started only when something is
        missing. See :func:`uqspline.studies.evaluate.evaluate` for the guarantees.
        """
        from uqspline.studies.evaluate import evaluate
        from uqspline.studies.executors import make_executor

        context = self.context()
        spec = self.execution
        info: dict[str, Any] = {"kind": spec.executor, "started": False}
        with EvaluationStore(self.store_path) as store:
            keys = evaluation_keys(context, samples)
            known = store.fetch(keys, include_failed=not spec.retry_failed)
            runner = None
            if any(key not in known for key in keys):
                started = time.perf_counter()
                runner = make_executor(spec.executor, spec.workers, spec.scheduler)
                info.update(started=True, start_s=time.perf_counter() - started, n_workers=runner.n_workers,
                            scheduler=getattr(runner, "scheduler_address", None), repr=repr(runner))
            try:
                results, summary = evaluate(
                    self.model(), samples, context=context, store=store, executor=runner,
                    chunk_size=spec.chunk_size, progress=not self.quiet,
                    description=description or self.study.name, retry_failed=spec.retry_failed,
                    block=block or "design",
                )
            finally:
                if runner is not None:
                    runner.close()
        return StudyEvaluation(results, summary, info)


@dataclass(frozen=True, eq=False)
class StudyOutcome:
    """What :func:`run_study` returns: the study, its output folder, the manifest written and
    (for a sweep) the results table."""

    study: Study
    output_dir: Path
    manifest: Mapping[str, Any]
    results: pd.DataFrame | None = None


# ----------------------------------------------------------------------------------------------


def model_source_sha256() -> str:
    """SHA-256 of the source of :data:`MODEL_MODULES` (recorded in every manifest and store context)."""
    digest = hashlib.sha256()
    for module in MODEL_MODULES:
        origin = importlib.util.find_spec(module).origin
        digest.update(module.encode() + b"\0" + Path(origin).read_bytes() + b"\0")
    return digest.hexdigest()


def evaluation_context(study: Study) -> str:
    """The store context of a study's forward evaluations: everything but the parameters that
    decides a result.

    The uqspline version, the SHA-256 of the physics modules' source (:data:`MODEL_MODULES`: an
    edit of the model never reuses stale rows), the rig's content hash after the study's fixed
    overrides (model-form options included) and the analysis settings.
    """
    return canonical_json({
        "model": "uqspline.forward.forward",
        "uqspline_version": __version__,
        "model_source_sha256": model_source_sha256(),
        "rig": study.rig.name,
        "rig_sha256": study.rig.content_hash(),
        "settings": study.settings.to_dict(),
    })


def study_model(study: Study) -> Callable[[pd.DataFrame], pd.DataFrame]:
    """The picklable forward model of a study (``functools.partial`` of
    :func:`uqspline.forward.forward` with the rig after overrides and the settings)."""
    s = study.settings
    return functools.partial(forward, study.rig, operating_speed_rpm=s.operating_speed_rpm,
                             speed_range_rpm=s.speed_range_rpm, reduced=s.reduced)


def resolve_execution(spec: ExecutionSpec, executor: str | None, workers: int | None,
                       scheduler: str | None) -> ExecutionSpec:
    """The command line over the study file's ``[execution]``.

    The study's ``workers`` apply to any local parallel executor (processes, a Dask
    LocalCluster), its ``scheduler`` to ``dask`` only; command-line combinations that cannot
    work are errors.
    """
    if executor is not None and executor not in EXECUTORS:
        raise StudyError(f"--executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise StudyError(f"--workers must be an integer >= 1, got {workers!r}")
    if scheduler is not None:
        if executor not in (None, "dask"):
            raise StudyError(f"--scheduler needs --executor dask, got --executor {executor}")
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise StudyError(f"--scheduler must be an address such as tcp://host:8786, got {scheduler!r}")
        if workers is not None:
            raise StudyError("--workers does not apply with --scheduler (the cluster has its own workers)")
        executor = "dask"
    kind = executor or spec.executor
    if kind == "serial" and workers not in (None, 1):
        raise StudyError(f"--workers {workers} does not apply to the serial executor")
    if scheduler is None and kind == "dask" and workers is None:
        scheduler = spec.scheduler
    if workers is None and kind != "serial" and scheduler is None:
        workers = spec.workers
    if kind == "serial":
        workers = None
    return dataclasses.replace(spec, executor=kind, workers=workers, scheduler=scheduler)


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def _project_path(path: Path, root: Path) -> str:
    """``path`` relative to the project ``root`` when inside it (a manifest reads the same in any clone)."""
    try:
        return Path(path).resolve().relative_to(root.resolve()).as_posix()
    except ValueError:
        return str(path)


def _manifest(study: Study) -> dict[str, Any]:
    """What the outputs are the outputs of, and nothing about this particular run: the same file for
    the same study, rig and code, on any machine and in any clone (so it can be committed)."""
    root = project_root(study.path.parent)
    return {
        "state": "running",
        "study": {"name": study.name, "kind": study.kind, "description": study.description,
                  "file": _project_path(study.path, root), "file_sha256": study.file_sha256},
        "uqspline_version": __version__,
        "model_source_sha256": model_source_sha256(),
        "rig": {"name": study.rig.name, "file": _project_path(study.rig_path, root),
                "file_content_sha256": load_rig(study.rig_path).content_hash(),
                "sha256_after_overrides": study.rig.content_hash(), "overrides": dict(study.overrides)},
        "settings": study.settings.to_dict(),
        "design_seed": study.design.seed,
        "design_seed_given": study.design.seed_given,
        "store": {"file": STORE_FILE, "context_sha256": context_hash(evaluation_context(study))},
        "run_record": RUN_FILE,
    }


def _run_record(execution: ExecutionSpec, started_utc: str) -> dict[str, Any]:
    """This run: when, where, how it was executed, its timings and the kind's details (counts of
    reused and new evaluations, executor start-up, ...); ``run.json``, not committed."""
    return {"started_utc": started_utc, "python": platform.python_version(), "host": platform.node(),
            "argv": list(sys.argv), "execution": execution.to_dict()}


def prepare_run(path: str | os.PathLike[str], executor: str | None = None, workers: int | None = None,
                scheduler: str | None = None, *, report: bool = False, output: str | os.PathLike[str] | None = None,
                force: bool = False, kinds: Mapping[str, StudyKind] | None = None) -> tuple[Study, ExecutionSpec]:
    """Everything :func:`run_study` checks before it writes: the study file, the kind, the
    execution (a given scheduler answers), the output folder (``docs/security.md``)."""
    kinds = KINDS if kinds is None else kinds
    study = load_study(path, kinds=kinds)
    if output is not None:
        study = dataclasses.replace(study, output_dir=Path(output).resolve())
    if report and not kinds[study.kind].reports:
        raise StudyError(f"{study.path}: kind {study.kind!r} writes no report; use `uqspline run`")
    execution = resolve_execution(study.execution, executor, workers, scheduler or scheduler_from_environment())
    check_output_folder(study.output_dir, study.path, study.name, given_on_command_line=output is not None,
                        force=force)
    if execution.scheduler is not None:
        check_scheduler(execution.scheduler)
    return study, execution


def run_study(path: str | os.PathLike[str], executor: str | None = None, workers: int | None = None,
              scheduler: str | None = None, quiet: bool = False, report: bool = False, *,
              output: str | os.PathLike[str] | None = None, force: bool = False,
              kinds: Mapping[str, StudyKind] | None = None) -> StudyOutcome:
    """Run a study file: validate it, then run its kind and write the manifest.

    Parameters
    ----------
    path : study TOML file.
    executor, workers, scheduler : override ``[execution]`` (``uqspline run --executor ...``).
        ``scheduler`` (or ``UQSPLINE_DASK_SCHEDULER``) implies ``dask``; ``dask`` without a
        scheduler starts a LocalCluster. A study file never names a scheduler.
    quiet : no progress bar (the one-line summary is still printed).
    report : ``uqspline report``: only for kinds that write a report.
    output : an output folder named on the command line (instead of ``[study] output``).
    force : write into an output folder that holds other files than this study's outputs.
    kinds : the registry (default :data:`KINDS`).

    Nothing is written when the study is invalid (:class:`StudyError`, exit code 2 on the
    command line). ``manifest.json`` (what the outputs are the outputs of: study, rig, code,
    seeds; the same on any machine) is written with ``"state": "running"`` before the
    evaluations and rewritten with ``"complete"`` at the end; ``run.json`` records this run
    (times, host, execution, the kind's counts). The returned manifest holds both.
    """
    started, started_utc = time.perf_counter(), _now()
    kinds = KINDS if kinds is None else kinds
    study, execution = prepare_run(path, executor, workers, scheduler, report=report, output=output, force=force,
                                   kinds=kinds)
    load_s = time.perf_counter() - started
    log.info("%s: a %s study of rig %s, checked; outputs to %s", study.name, study.kind, study.rig.name,
             study.output_dir)
    out = study.output_dir
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out)
    if (out / STORE_FILE).is_file():  # this run records the blocks it plans afresh
        with EvaluationStore(out / STORE_FILE) as store:
            store.clear_blocks(evaluation_context(study))
    run = StudyRun(study, out, execution, quiet=quiet, report=report)
    manifest, record = _manifest(study), _run_record(execution, started_utc)
    atomic_write_json(jsonable(manifest), out / MANIFEST_FILE)
    atomic_write_json(jsonable(record), out / RUN_FILE)
    details = dict(kinds[study.kind].handler(run) or {})
    results = details.pop("results", None)
    summary = details.pop("summary", None)
    manifest["state"] = "complete"
    record.update(finished_utc=_now(), kind_details=details,
                  timings={"load_s": load_s, "total_s": time.perf_counter() - started, **details.get("timings", {})})
    atomic_write_json(jsonable(record), out / RUN_FILE)
    if details.get("headline") is not None:
        atomic_write_json(jsonable({"study": study.name, "kind": study.kind, "headline": details["headline"]}),
                          out / SUMMARY_JSON)
    atomic_write_json(jsonable(manifest), out / MANIFEST_FILE)
    print(summary or f"{study.name}: {study.kind} done in {time.perf_counter() - started:.1f} s -> {out}")
    return StudyOutcome(study, out, {**manifest, **record}, results)


def study_status(path: str | os.PathLike[str], *, kinds: Mapping[str, StudyKind] | None = None) -> dict[str, Any]:
    """Planned / done / failed / remaining evaluations of a study, in total and per block, from
    its store and output folder (opened read-only: this writes nothing, runs no model, and
    works on a read-only tree).

    Returns
    -------
    dict
        ``planned`` (distinct evaluations of the design), ``done`` (stored, not failed),
        ``failed`` (stored as failed), ``remaining``, and ``blocks``: one dict per block (a design
        block, stage, variant or sampler run: ``block``, ``planned``, ``done``, ``failed``,
        ``remaining``, ``unit``). A block's planned count comes from the kind
        (``status_blocks``, or the design of a kind with ``plan``) or from what a run recorded in
        the store; a block the kind decides as it goes (risk confirmations) is known once a run
        has recorded it. Without a planned design for every evaluation the totals' ``planned`` and
        ``remaining`` are None and ``done``/``failed`` count every stored evaluation of the
        study's context.
    """
    kinds = KINDS if kinds is None else kinds
    study = load_study(path, kinds=kinds)
    store_path = study.output_dir / STORE_FILE
    context = evaluation_context(study)
    store = EvaluationStore(store_path, read_only=True) if store_path.is_file() else None
    try:
        blocks = _status_blocks(study, kinds[study.kind], store, context)
        if study.plan is not None:
            return {**_counted(study.plan.samples[model_columns(study.plan.samples)], store, context),
                    "blocks": blocks}
        counts = store.counts(context) if store is not None else None
    finally:
        if store is not None:
            store.close()
    done, failed = (counts.done, counts.failed) if counts is not None else (0, 0)
    evaluations = [b for b in blocks if b["unit"] == "evaluations"]
    if evaluations and kinds[study.kind].status_blocks is not None:
        # blocks may share evaluations (a map level equal to the reference point): what remains
        # is counted per block, what is done once per evaluation
        remaining = sum(b["remaining"] for b in evaluations)
        return {"planned": done + failed + remaining, "done": done, "failed": failed, "remaining": remaining,
                "blocks": blocks}
    return {"planned": None, "done": done, "failed": failed, "remaining": None, "blocks": blocks}


def _counted(samples: pd.DataFrame, store: EvaluationStore | None, context: str) -> dict[str, Any]:
    """Planned, done, failed and remaining evaluations of one sample table."""
    keys = list(dict.fromkeys(evaluation_keys(context, samples)))
    found = store.fetch(keys) if store is not None else {}
    failed = sum(1 for r in found.values() if r["status"] == FAILED)
    done = len(found) - failed
    return {"planned": len(keys), "done": done, "failed": failed, "remaining": len(keys) - done - failed}


def _status_blocks(study: Study, kind: StudyKind, store: EvaluationStore | None, context: str) -> list[dict[str, Any]]:
    """The blocks of :func:`study_status`: the kind's own (or its design), then those a run
    recorded in the store that the kind does not name; a recorded block of the same name gives
    the done and failed counts of a block the kind knows only the size of."""
    recorded = {b["block"]: b for b in (store.block_counts(context) if store is not None else [])}
    if kind.status_blocks is not None:
        planned = list(kind.status_blocks(study))
    elif study.plan is not None:
        planned = [("design", study.plan.samples[model_columns(study.plan.samples)])]
    else:
        planned = []
    out = []
    for name, what in planned:
        if isinstance(what, pd.DataFrame):
            out.append({"block": name, **_counted(what, store, context), "unit": "evaluations"})
        elif "done" in what:
            row = {"failed": 0, "unit": "evaluations", **what}
            out.append({"block": name, "planned": row["planned"], "done": row["done"], "failed": row["failed"],
                        "remaining": row["planned"] - row["done"] - row["failed"], "unit": row["unit"]})
        else:
            seen = recorded.get(name, {"done": 0, "failed": 0})
            # a block a run has recorded knows its distinct evaluations (a design may repeat a
            # point: Morris trajectories can share one); before that, the design's row count
            planned_n = int(seen["planned"]) if name in recorded else int(what["planned"])
            out.append({"block": name, "planned": planned_n, "done": seen["done"], "failed": seen["failed"],
                        "remaining": max(planned_n - seen["done"] - seen["failed"], 0), "unit": "evaluations"})
    named = {b["block"] for b in out}
    out += [{**b, "unit": "evaluations"} for name, b in recorded.items() if name not in named]
    return out or [_whole_run(study)]


def _whole_run(study: Study) -> dict[str, Any]:
    """The one block of a kind that names none and has recorded none: the study run itself,
    done when its manifest says complete."""
    try:
        state = json.loads((study.output_dir / MANIFEST_FILE).read_text(encoding="utf-8")).get("state")
    except (OSError, ValueError, AttributeError):
        state = None
    done = int(state == "complete")
    return {"block": "study run", "planned": 1, "done": done, "failed": 0, "remaining": 1 - done, "unit": "runs"}
