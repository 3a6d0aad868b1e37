"""What a study file says, once validated: :class:`Study` and the specs of its common tables.

The loader (:mod:`uqspline.studies.parse`) builds these; the runner
(:mod:`uqspline.studies.runner`) and the kinds (:mod:`uqspline.studies.kinds`) read them.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from uqspline.physics.lubrication import LUBRICATION_INPUTS
from uqspline.rig import Rig
from uqspline.uq.designs import Design
from uqspline.uq.inputs import InputSpace
from uqspline.util.errors import InputError

__all__ = ["AnalysisSettings", "DesignSpec", "ExecutionSpec", "LABEL_COLUMNS", "Study", "StudyError",
           "model_columns"]

#: Columns of a design that label rows and are not model parameters.
LABEL_COLUMNS = ("test_point", "series")
#: Output file names in the study's output folder.
STORE_FILE, MANIFEST_FILE, DESIGN_FILE = "store.sqlite", "manifest.json", "design.parquet"
RUN_FILE = "run.json"
#: The headline numbers of a study beside its report (what a reader or a script looks for first).
SUMMARY_JSON = "summary.json"
RESULTS_FILE, RESULTS_CSV, SUMMARY_FILE = "results.parquet", "results.csv", "summary_by_test_point.csv"


class StudyError(InputError):
    """A study file is invalid; the message names the file, the line (when found) and the key."""


# ----------------------------------------------------------------------------------------------
# Dataclasses: what a study file says
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class AnalysisSettings:
    """The ``[settings]`` table, resolved against the rig.

    Attributes
    ----------
    speed_range_rpm : (float, float)
        Analysed speed range, r/min (default: the rig's ``operating.speed_range_rpm``).
    operating_speed_rpm : float
        Speed of the stability margin, r/min (default: the rig's
        ``operating.max_operating_speed_rpm``, else the top of the range).
    reduced : bool
        Reduced-order model (default True).
    """

    speed_range_rpm: tuple[float, float]
    operating_speed_rpm: float
    reduced: bool = True

    def to_dict(self) -> dict[str, Any]:
        return {"speed_range_rpm": list(self.speed_range_rpm), "operating_speed_rpm": self.operating_speed_rpm,
                "reduced": self.reduced}


@dataclass(frozen=True)
class DesignSpec:
    """The ``[design]`` table: how the uncertain inputs are sampled (per test point if any).

    ``method`` is ``lhs``, ``sobol``, ``halton`` or ``mc`` (``uqspline.uq.designs``); ``n`` samples
    (per test point); ``seed`` given or derived from the study name (always recorded);
    ``options`` are ``optimization``/``strength`` (lhs) or ``scramble`` (sobol, halton);
    ``common_samples`` uses the same samples at every test point.
    """

    method: str = "lhs"
    n: int | None = None
    seed: int = 0
    seed_given: bool = False
    options: Mapping[str, Any] = field(default_factory=dict)
    common_samples: bool = True


@dataclass(frozen=True)
class ExecutionSpec:
    """The ``[execution]`` table, or its resolution with the command line.

    ``executor`` is ``serial``, ``processes`` (default; all cores unless ``workers``) or ``dask``
    (``scheduler`` address, or a private LocalCluster of ``workers`` processes); ``chunk_size``
    rows per model call and store transaction (default: ``uqspline.studies.evaluate``'s);
    ``retry_failed`` evaluates stored failures again.
    """

    executor: str = "processes"
    workers: int | None = None
    chunk_size: int | None = None
    scheduler: str | None = None
    retry_failed: bool = False

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True, eq=False)
class Study:
    """A validated study file.

    Attributes
    ----------
    path : Path
        The study file. ``file_sha256``: SHA-256 of its bytes.
    name, kind, description : str
    rig_path : Path
        The rig file (resolved relative to the study file).
    rig : Rig
        The rig after the study's fixed ``[overrides]`` (model-form options included); the
        settings are not applied to it (they go to :func:`uqspline.forward.forward`).
    output_dir : Path
        Where the outputs go (``[study] output`` relative to the study file, default
        ``reports/<name>`` at the repository root).
    settings : AnalysisSettings
    overrides : mapping
        Fixed values by parameter name (rig names and lubrication inputs), as given.
    inputs : InputSpace or None
        The uncertain inputs (``[inputs.NAME]``, ``[correlation]``).
    design : DesignSpec
    test_points : DataFrame or None
        The explicit test matrix: ``series`` and one column per parameter, one row per point.
    execution : ExecutionSpec
    tables : mapping
        Kind-specific tables (e.g. ``[paper_figures]``), as read.
    plan : Design or None
        The design the kind evaluates (for kinds with a ``plan``, e.g. ``sweep``), built and
        checked while loading.
    data : mapping
        The whole file as parsed.
    """

    path: Path
    file_sha256: str
    name: str
    kind: str
    description: str
    rig_path: Path
    rig: Rig
    output_dir: Path
    settings: AnalysisSettings
    overrides: Mapping[str, Any]
    inputs: InputSpace | None
    design: DesignSpec
    test_points: pd.DataFrame | None
    execution: ExecutionSpec
    tables: Mapping[str, Any]
    data: Mapping[str, Any] = field(repr=False)
    plan: Design | None = None


def model_columns(samples: pd.DataFrame) -> list[str]:
    """The columns of a planned design that the forward function receives (labels and
    lubrication inputs dropped: their μ is there)."""
    return [c for c in samples.columns if c not in LABEL_COLUMNS and c not in LUBRICATION_INPUTS]

