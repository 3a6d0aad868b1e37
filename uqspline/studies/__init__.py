"""Studies as files: a TOML study → validated :class:`Study` → a run of its kind.

A study file says which rig, which fixed overrides, which uncertain inputs and test matrix,
which design, which analysis (``kind``) and where the results go; ``uqspline run STUDY.toml``
runs it (format: ``docs/studies.md``; layout: ``docs/architecture.md``).

* :mod:`.schema` — the declarative schema of every table of a study file;
* :mod:`.parse` — :func:`load_study`: the whole file validated before anything is written;
* :mod:`.spec` — :class:`Study` and the specs of its common tables;
* :mod:`.registry` — :data:`KINDS`: each kind's schema and runner;
* :mod:`.runner` — :func:`run_study`, :func:`study_status`, the manifest and store context;
* :mod:`.store`, :mod:`.executors`, :mod:`.evaluate` — the resumable evaluation of samples;
* :mod:`.kinds` — one module per kind (sweep, paper_figures, sensitivity/surrogate,
  calibration, risk).
"""
from uqspline.studies.kinds.sweep import run_sweep, sweep_design
from uqspline.studies.parse import default_seed, load_study, parse_study
from uqspline.studies.registry import KINDS, StudyKind, with_kind
from uqspline.studies.runner import (MODEL_MODULES, StudyEvaluation, StudyOutcome, StudyRun, evaluation_context,
                                     model_source_sha256, run_study, study_model, study_status)
from uqspline.studies.spec import (LABEL_COLUMNS, AnalysisSettings, DesignSpec, ExecutionSpec, Study, StudyError,
                                   model_columns)

__all__ = [
    "AnalysisSettings", "DesignSpec", "ExecutionSpec", "KINDS", "LABEL_COLUMNS", "MODEL_MODULES", "Study",
    "StudyError", "StudyEvaluation", "StudyKind", "StudyOutcome", "StudyRun", "default_seed", "evaluation_context",
    "load_study", "model_columns", "model_source_sha256", "parse_study", "run_study", "run_sweep", "study_model",
    "study_status", "sweep_design", "with_kind",
]
