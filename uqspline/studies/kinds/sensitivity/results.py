"""What a sensitivity or surrogate study returns, and its records in plain JSON types."""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uqspline.studies.kinds.sensitivity.config import StudyConfig, derived_seed
from uqspline.util.jsonable import jsonable

__all__ = ["RUN_RECORD_FIELDS", "StudyResult", "SurrogateOutcome", "committed", "json_safe", "seeds",
           "surrogate_record"]

#: What depends on this run rather than on the study (store state, machine speed): kept in
#: ``run.json``, left out of the committed tables, ``summary.md`` and ``results.json``.
RUN_RECORD_FIELDS = ("reused", "evaluated", "evaluate_wall_s", "runs_per_s", "fit_s")


def committed(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` without the columns of :data:`RUN_RECORD_FIELDS`."""
    return table.drop(columns=[c for c in RUN_RECORD_FIELDS if c in table.columns])


@dataclass(frozen=True, eq=False)
class SurrogateOutcome:
    """One output's polynomial chaos: the fit, its errors, its indices — or why it was refused.

    ``validation`` is a :class:`uqspline.uq.surrogate.ValidationResult` on the held-out design;
    ``meets_target`` compares its ``relative_rmse`` (RMSE / sd) with the study's target.
    """

    output: str
    pce: Any = None
    validation: Any = None
    sobol: pd.DataFrame | None = None
    n_train: int = 0
    n_validation: int = 0
    dropped: int = 0
    target_relative_rmse: float = 0.05
    refused: str | None = None
    fit_s: float = 0.0

    @property
    def meets_target(self) -> bool:
        return self.validation is not None and self.validation.relative_rmse < self.target_relative_rmse


@dataclass(frozen=True, eq=False)
class StudyResult:
    """What a sensitivity or surrogate study found and wrote.

    Attributes
    ----------
    sobol : dict output -> SobolResult; convergence : DataFrame (``sobol_convergence`` rows)
    morris, pawn : dict output -> SensitivityResult
    surrogates : dict output -> SurrogateOutcome
    comparison : DataFrame of SALib beside polynomial-chaos indices
    probabilities : DataFrame (quantity, method, probability, ci_low, ci_high, n, note)
    runs : DataFrame, one row per evaluation stage (counts by status, wall time)
    refused : list of dict (analysis, output, reason): analyses refused instead of computed
    files : list of str, written under ``out_dir``
    """

    config: StudyConfig
    out_dir: Path
    sobol: Mapping[str, Any]
    convergence: pd.DataFrame | None
    morris: Mapping[str, Any]
    pawn: Mapping[str, Any]
    surrogates: Mapping[str, SurrogateOutcome]
    comparison: pd.DataFrame | None
    probabilities: pd.DataFrame | None
    runs: pd.DataFrame
    refused: list[dict[str, str]]
    files: list[str]
    timings: Mapping[str, float]
    summary: str

    @property
    def ok(self) -> bool:
        """Nothing refused and every surrogate within its target."""
        return not self.refused and all(s.meets_target for s in self.surrogates.values())

    def manifest(self) -> dict[str, Any]:
        """The ``kind_details`` of the study runner's manifest (plain JSON types; ``summary``
        is the line it prints)."""
        return json_safe({
            "files": self.files, "runs": self.runs.to_dict(orient="records"), "refused": self.refused,
            "seeds": seeds(self.config), "targets_met": self.ok,
            "surrogates": {k: surrogate_record(s) for k, s in self.surrogates.items()},
            "timings": dict(self.timings), "summary": self.summary, "headline": self.headline(),
        })

    def headline(self) -> dict[str, Any]:
        """The numbers a reader looks for first: total Sobol' indices with their CI half-widths per
        output and input, the surrogates' held-out RMSE / sd, the refusals, and whether every
        target was met."""
        total = {out: {p: [float(row.ST), float(row.ST_conf)] for p, row in r.indices[out].iterrows()}
                 for out, r in self.sobol.items() if out in r.indices}
        rmse = {k: s.validation.relative_rmse for k, s in self.surrogates.items() if s.validation is not None}
        return {"total_sobol_index_and_ci_half_width": total, "surrogate_relative_rmse": rmse,
                "refused": len(self.refused), "targets_met": self.ok}


def json_safe(value: Any) -> Any:
    """``value`` in plain JSON types (:func:`uqspline.util.jsonable.jsonable`), with non-finite
    floats as null, as ``results.json`` and the manifest details write them."""
    if isinstance(value, (float, np.floating)) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return jsonable(value)


def seeds(cfg: StudyConfig) -> dict[str, int]:
    """The seed of every stage, as written to ``results.json`` and ``summary.md``."""
    out = {"design": cfg.design.seed}
    if cfg.sobol:
        out["saltelli"] = cfg.sobol.seed
    if cfg.morris:
        out["morris"] = cfg.morris.seed
    if cfg.surrogate:
        out["validation"] = cfg.surrogate.seed
        out["probability"] = derived_seed(cfg.design.seed, "probability")
    return out


def surrogate_record(s: SurrogateOutcome) -> dict[str, Any]:
    """One row of ``surrogate_validation.csv`` (or why the surrogate was refused)."""
    if s.pce is None:
        return {"output": s.output, "refused": s.refused}
    v = s.validation
    return {
        "output": s.output, "degree": s.pce.degree_, "terms": int(len(s.pce.coefficients_)),
        "nonzero_terms": int(np.count_nonzero(s.pce.coefficients_)), "fit_method": s.pce.fit_method,
        "n_train": s.n_train, "dropped": s.dropped, "loo_error": s.pce.loo_error_,
        "n_validation": v.n, "r2": v.r2, "relative_rmse": v.relative_rmse, "max_abs_error": v.max_abs_error,
        "target_relative_rmse": s.target_relative_rmse, "meets_target": s.meets_target,
        "mean": s.pce.mean(), "sd": math.sqrt(max(s.pce.variance(), 0.0)), "fit_s": s.fit_s,
    }
