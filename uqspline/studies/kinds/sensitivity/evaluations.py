"""The forward evaluations of a sensitivity or surrogate study: one store, one executor started
only when a row is missing, identical tables answered from memory, one log line per stage."""
from __future__ import annotations

import functools
import time
from collections.abc import Callable
from typing import Any

import pandas as pd

from uqspline.physics.lubrication import LUBRICATION_INPUTS, friction_from_inputs
from uqspline.studies.evaluate import evaluate
from uqspline.studies.executors import make_executor
from uqspline.studies.kinds.sensitivity.config import StudyConfig
from uqspline.studies.runner import evaluation_context, study_model
from uqspline.studies.store import FAILED, STATUSES, EvaluationStore, evaluation_keys

__all__ = ["Evaluations"]


class Evaluations:
    """Evaluates sample tables through the store; starts the executor only when a row is
    missing; remembers what it returned (identical tables are answered from memory, so several
    analyses of one design cost one evaluation) and logs each stage.

    The store context is the study runner's (:func:`uqspline.studies.runner.evaluation_context`),
    so a study run from the command line and from Python share their stored rows.
    """

    def __init__(self, cfg: StudyConfig, store: EvaluationStore, executor: Any, quiet: bool,
                 chunk_size: int | None, retry_failed: bool) -> None:
        self.cfg, self.store, self.quiet = cfg, store, quiet
        self.chunk_size, self.retry_failed = chunk_size, retry_failed
        self.context = evaluation_context(cfg.study)
        self.model = study_model(cfg.study)
        self._executor_arg = executor
        self._runner: Any = None
        self._owned = False
        self._memo: list[tuple[pd.DataFrame, pd.DataFrame]] = []
        self.log: list[dict[str, Any]] = []
        self.failures: list[pd.DataFrame] = []

    def model_samples(self, samples: pd.DataFrame) -> pd.DataFrame:
        """The forward function's columns: lubrication inputs replaced by the μ they give."""
        lub = [c for c in samples.columns if c in LUBRICATION_INPUTS]
        if not lub and not self.cfg.lubrication:
            return samples
        columns = {**self.cfg.lubrication, **{c: samples[c].to_numpy(dtype=float) for c in lub}}
        out = samples.drop(columns=lub)
        out["mu"] = friction_from_inputs(columns, len(samples))
        return out

    def _executor(self) -> Any:
        if self._runner is None:
            arg = self._executor_arg
            if arg is None or isinstance(arg, str):
                self._runner, self._owned = make_executor(arg or "processes"), True
            elif hasattr(arg, "map_chunks"):
                self._runner = arg
            elif callable(arg):
                self._runner, self._owned = arg(), True
            else:
                raise ValueError(f"executor must be None, a kind, an executor or a factory, got {arg!r}")
        return self._runner

    def close(self) -> None:
        """Close the executor if it was started here."""
        if self._runner is not None and self._owned:
            self._runner.close()
        self._runner = None

    def _remembered(self, samples: pd.DataFrame) -> pd.DataFrame | None:
        for seen, results in self._memo:
            if seen.shape == samples.shape and seen.equals(samples):
                return results.set_axis(samples.index)
        return None

    def _record(self, stage: str, samples: pd.DataFrame, results: pd.DataFrame, summary: Any, keys: list,
                started: float) -> None:
        counts = results["status"].value_counts()
        self.log.append({
            "stage": stage, "rows": summary.planned, "distinct": len(set(keys)),
            "reused": summary.reused, "evaluated": summary.evaluated, "failed": summary.failed,
            **{f"n_{s}": int(counts.get(s, 0)) for s in STATUSES},
            "evaluate_wall_s": time.perf_counter() - started, "runs_per_s": summary.runs_per_s,
        })
        bad = results["status"].to_numpy() == FAILED
        if bad.any():
            self.failures.append(pd.concat([pd.DataFrame({"stage": stage}, index=samples.index[bad]),
                                            samples[bad], results.loc[bad, ["message"]]], axis=1))

    def __call__(self, samples: pd.DataFrame, stage: str) -> pd.DataFrame:
        """The forward outputs of ``samples`` (stored rows reused), logged as ``stage``."""
        remembered = self._remembered(samples)
        if remembered is not None:
            return remembered
        started = time.perf_counter()
        model_samples = self.model_samples(samples)
        keys = evaluation_keys(self.context, model_samples)
        known = self.store.fetch(keys, include_failed=not self.retry_failed)
        runner = self._executor() if any(k not in known for k in keys) else None
        results, summary = evaluate(
            self.model, model_samples, context=self.context, store=self.store, executor=runner,
            chunk_size=self.chunk_size, progress=not self.quiet,
            description=f"{self.cfg.name}: {stage}", retry_failed=self.retry_failed, block=stage,
        )
        self._record(stage, samples, results, summary, keys, started)
        self._memo.append((samples.copy(), results))
        return results

    def as_model(self, stage: str) -> Callable[[pd.DataFrame], pd.DataFrame]:
        """This evaluator as a model of :mod:`uqspline.uq.sensitivity`, logged as ``stage``."""
        return functools.partial(self.__call__, stage=stage)
