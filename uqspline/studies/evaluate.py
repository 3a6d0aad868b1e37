"""Evaluate a model over a table of samples: reuse what is stored, run the rest in chunks.

:func:`evaluate` is model-agnostic. A *model* is a picklable callable
``model(samples: DataFrame) -> DataFrame`` returning one output row per input row, in order,
with float/bool/str columns including ``status`` (one of :data:`uqspline.studies.store.STATUSES`) and
``message``. The forward function of uqspline is used as
``functools.partial(uqspline.forward.forward, rig, ...)``.

What evaluate guarantees
------------------------
* Results come back in the order (and with the index) of ``samples``, and are bit-identical
  whatever the executor, the number of workers and the chunk size -- for a model whose rows do
  not depend on each other -- and whether a row was computed now or read from the store.
* Only the client process writes the store, one transaction per finished chunk, so an
  interrupted run (Ctrl-C, ``SIGKILL``, a lost worker) leaves only complete chunks; running the
  same call again evaluates just the rows that are missing.
* A model exception fails only the rows that raise (see :func:`uqspline.studies.executors.run_chunk`);
  a row whose status is not ``failed`` but has a NaN/None output, or an unknown status, is
  stored and returned as ``failed`` with a message saying why. So a stored non-failed row is
  always complete, and censored outputs must be coded explicitly (``inf``, a bound, or a
  status such as ``stable_in_range``), never as NaN.
* Rows that repeat a design point (the same key) are evaluated once.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from typing import Any

import pandas as pd
from tqdm import tqdm

from uqspline.studies.executors import KINDS, WORKER_ATTR, ChunkExecutor, make_executor
from uqspline.studies.store import (
    FAILED,
    MESSAGE_COLUMN,
    STATUS_COLUMN,
    EvaluationStore,
    evaluation_rows,
    output_records,
    record_problem,
    records_to_frame,
)

__all__ = ["EvaluationSummary", "evaluate", "default_chunk_size"]

#: Upper bound of the automatic chunk size: rows lost at most per interrupted chunk. A model call
#: has fixed costs (``forward``'s shared structural basis and the checks at its corners, about
#: 0.3 s on the reference rig): 400 rows make them a small share of a call of a few seconds.
MAX_AUTO_CHUNK = 400


@dataclasses.dataclass(frozen=True)
class EvaluationSummary:
    """What one :func:`evaluate` call did.

    Attributes
    ----------
    planned : int
        Rows of ``samples``.
    reused : int
        Rows answered from the store.
    evaluated : int
        Model runs (distinct design points) made by this call.
    failed : int
        Rows of the result whose status is ``failed`` (reused or new).
    wall_s : float
        Wall-clock time of the call, s (lookup, evaluation and store writes).
    runs_per_s : float
        ``evaluated / wall_s`` (0 when nothing was evaluated), runs/s.
    duplicates : int
        Rows that repeated another row's design point in this call (``planned = reused +
        evaluated + duplicates``).
    description : str
        The label given to :func:`evaluate`.
    """

    planned: int
    reused: int
    evaluated: int
    failed: int
    wall_s: float
    runs_per_s: float
    duplicates: int = 0
    description: str = "evaluate"

    def __str__(self) -> str:
        repeated = f", {self.duplicates} duplicate" if self.duplicates else ""
        return (
            f"{self.description}: {self.planned} planned, {self.reused} reused, "
            f"{self.evaluated} evaluated{repeated}, {self.failed} failed "
            f"in {self.wall_s:.2f} s ({self.runs_per_s:.1f} runs/s)"
        )


def default_chunk_size(n_rows: int, n_workers: int) -> int:
    """Rows per chunk when none is given: about four chunks per worker, 1 to :data:`MAX_AUTO_CHUNK` rows.

    Four chunks per worker balances the load when rows cost different amounts; the upper bound
    keeps the progress bar moving and bounds the work an interruption loses.
    """
    return max(1, min(MAX_AUTO_CHUNK, math.ceil(n_rows / (4 * max(1, n_workers)))))


def _checked_record(record: Mapping[str, Any]) -> dict[str, Any]:
    """``record``, or a ``failed`` copy of it saying why it breaks the output contract."""
    problem = record_problem(record)
    if problem is None:
        return dict(record)
    message = f"uqspline.studies.evaluate: model output rejected: {problem}"
    original = record.get(MESSAGE_COLUMN)
    if original:
        message += f" (model message: {original})"
    return {**record, STATUS_COLUMN: FAILED, MESSAGE_COLUMN: message}


def _chunk_records(outputs: pd.DataFrame, n_rows: int) -> list[dict[str, Any]]:
    try:
        records = output_records(outputs)
        if len(records) != n_rows:
            raise ValueError(f"executor returned {len(records)} rows for {n_rows} samples")
    except (TypeError, ValueError) as error:
        # e.g. an output column holding arrays: the whole chunk breaks the contract.
        message = f"uqspline.studies.evaluate: model output rejected: {error}"
        return [{STATUS_COLUMN: FAILED, MESSAGE_COLUMN: message} for _ in range(n_rows)]
    return [_checked_record(record) for record in records]


def _run_missing(model, samples: pd.DataFrame, todo: list[str], first_row: Mapping[str, int],
                 parameters: list, known: dict[str, dict[str, Any]], *, context: str,
                 store: EvaluationStore | None, executor: ChunkExecutor | str | None, chunk_size: int | None,
                 progress: bool, description: str) -> None:
    """Evaluate the rows of keys ``todo`` in chunks, storing each finished chunk and adding its
    records to ``known``."""
    owned = executor is None or isinstance(executor, str)
    runner = make_executor(executor or "serial") if owned else executor
    size = chunk_size or default_chunk_size(len(todo), getattr(runner, "n_workers", 1))
    chunk_keys = [todo[start : start + size] for start in range(0, len(todo), size)]
    chunks = [samples.iloc[[first_row[key] for key in group]] for group in chunk_keys]
    bar = tqdm(total=len(todo), desc=description, unit="run", disable=None if progress else True)
    n_failed = 0
    results = runner.map_chunks(model, chunks)
    try:
        for index, outputs in results:
            group = chunk_keys[index]
            records = _chunk_records(outputs, len(group))
            if store is not None:
                store.put_records(
                    context,
                    group,
                    [parameters[first_row[key]] for key in group],
                    records,
                    worker=getattr(outputs, "attrs", {}).get(WORKER_ATTR, ""),
                )
            known.update(zip(group, records))
            n_failed += sum(record[STATUS_COLUMN] == FAILED for record in records)
            bar.update(len(group))
            if n_failed:
                bar.set_postfix(failed=n_failed, refresh=False)
    finally:
        # Runs on Ctrl-C too: cancels the chunks not started; stored chunks are complete.
        close = getattr(results, "close", None)
        if close is not None:
            close()
        bar.close()
        if owned:
            runner.close()


def _check_arguments(chunk_size: int | None, executor: ChunkExecutor | str | None) -> None:
    if chunk_size is not None and (
        isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1
    ):
        raise ValueError(f"chunk_size must be an int >= 1 or None, got {chunk_size!r}")
    if isinstance(executor, str) and executor not in KINDS:
        raise ValueError(f"executor must be an executor or one of {KINDS!r}, got {executor!r}")


def evaluate(
    model: Callable[[pd.DataFrame], pd.DataFrame], samples: pd.DataFrame, *, context: str,
    store: EvaluationStore | None = None, executor: ChunkExecutor | str | None = None,
    chunk_size: int | None = None, progress: bool = True, description: str = "evaluate",
    retry_failed: bool = False, block: str | None = None,
) -> tuple[pd.DataFrame, EvaluationSummary]:
    """Evaluate ``model`` on every row of ``samples``, reusing and filling ``store``.

    Parameters
    ----------
    model : callable
        ``model(samples) -> outputs`` (see the module docstring); must pickle for the
        ``processes`` and ``dask`` executors.
    samples : pandas.DataFrame
        One column per named parameter (SI units), one row per design point.
    context : str
        Everything besides the parameters that decides the outputs (model version, rig after
        overrides and model-form options, analysis settings), e.g. built with
        :func:`uqspline.studies.store.canonical_json`. Part of every store key.
    store : EvaluationStore, optional
        Where results are looked up and each finished chunk is written. None: nothing reused.
    executor : executor object or {'serial', 'processes', 'dask'}, optional
        An executor from :func:`uqspline.studies.executors.make_executor` (left open), or a kind for
        which one is made with default settings and closed again. Default serial.
    chunk_size : int, optional
        Rows per model call and per store transaction; default :func:`default_chunk_size`.
    progress : bool, default True
        Show a tqdm bar (rate, ETA) on a terminal; False never shows it.
    description : str
        Label of the progress bar and the summary.
    retry_failed : bool, default False
        Evaluate stored ``failed`` rows again (a success replaces the stored failure).
    block : str, optional
        The study's block these samples are, recorded in the store first (``uqspline status``).

    Returns
    -------
    results : pandas.DataFrame
        Output columns (``status`` and ``message`` last), index of ``samples``.
    summary : EvaluationSummary

    Raises
    ------
    KeyboardInterrupt, or an executor error (e.g. a killed worker process)
        After cancelling the chunks not yet run; every chunk already stored is complete.
    """
    started = time.perf_counter()
    _check_arguments(chunk_size, executor)
    keys, parameters = evaluation_rows(context, samples)

    first_row: dict[str, int] = {}
    for row, key in enumerate(keys):
        first_row.setdefault(key, row)
    if store is not None and block is not None:  # before anything runs: a killed run shows it
        store.record_block(context, block, first_row)
    known = store.fetch(first_row, include_failed=not retry_failed) if store is not None else {}
    todo = [key for key in first_row if key not in known]
    reused = sum(1 for key in keys if key in known)

    if todo:
        _run_missing(model, samples, todo, first_row, parameters, known, context=context, store=store,
                     executor=executor, chunk_size=chunk_size, progress=progress, description=description)

    table = records_to_frame([known[key] for key in keys], index=samples.index)
    wall_s = time.perf_counter() - started
    summary = EvaluationSummary(
        planned=len(keys),
        reused=reused,
        evaluated=len(todo),
        failed=int((table[STATUS_COLUMN] == FAILED).sum()),
        wall_s=wall_s,
        runs_per_s=len(todo) / wall_s if todo and wall_s > 0 else 0.0,
        duplicates=len(keys) - reused - len(todo),
        description=description,
    )
    return table, summary
