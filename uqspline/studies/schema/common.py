"""The tables every study file may hold, whatever its kind (format: ``docs/studies.md``).

``[overrides]``, ``[inputs.NAME]``, ``[[test_points]]`` and ``[test_matrix.series.NAME]`` take
parameter names as keys; their values are checked against the rig by the study loader
(:mod:`uqspline.studies.parse`), so only their shape is declared here.
"""
from __future__ import annotations

from uqspline.studies.schema import REQUIRED, Field, Table

EXECUTORS = ("serial", "processes", "dask")
SPACE_METHODS = ("lhs", "sobol", "halton", "mc")

STUDY = Table({
    "name": Field("str", REQUIRED, doc="letters, digits, '_', '-', '.'; names the output folder and seeds the design"),
    "kind": Field("str", REQUIRED, doc="the study kind (uqspline.studies.registry.KINDS)"),
    "rig": Field("str", REQUIRED, doc="rig TOML file, relative to the study file"),
    "output": Field("str", doc="output folder, relative to the study file (default reports/<name>)"),
    "description": Field("str", "", doc="free text, copied to the manifest"),
}, doc="[study]: what, on which rig, written where", required=True)

SETTINGS = Table({
    "speed_range_rpm": Field("any", doc="analysed speed range [low, high], r/min, 0 <= low < high"),
    "operating_speed_rpm": Field("number", low=0.0, open_low=True, doc="speed of the stability margin, r/min"),
    "reduced": Field("bool", True, doc="reduced-order model"),
}, doc="[settings]: the analysis")

DESIGN = Table({
    "method": Field("str", "lhs", choices=SPACE_METHODS, doc="sampling plan of the uncertain inputs"),
    "n": Field("int", low=1, doc="samples (per test point)"),
    "seed": Field("int", low=0, doc="seed (default: derived from the study name)"),
    "optimization": Field("str", choices=("random-cd", "lloyd"), doc="LHS optimisation"),
    "strength": Field("int", low=1, high=2, doc="LHS strength (1 or 2)"),
    "scramble": Field("bool", doc="scrambling of Sobol' and Halton sequences"),
    "common_samples": Field("bool", True, doc="the same samples at every test point"),
}, doc="[design]: how the uncertain inputs are sampled")

EXECUTION = Table({
    "executor": Field("str", "processes", choices=EXECUTORS, doc="serial, processes or dask"),
    "workers": Field("int", low=1, doc="worker processes (default: all cores)"),
    "chunk_size": Field("int", low=1, doc="rows per model call and store transaction"),
    "scheduler": Field("any", doc="refused: the scheduler comes from --scheduler or UQSPLINE_DASK_SCHEDULER"),
    "retry_failed": Field("bool", False, doc="evaluate stored failures again"),
}, doc="[execution]: how the evaluations run")

CORRELATION = Table({
    "type": Field("str", "spearman", choices=("spearman", "normal_scores"), doc="rank or normal-score correlation"),
    "pairs": Field("any", doc="list of [name_a, name_b, value]"),
}, doc="[correlation]: correlation of the uncertain inputs")

TEST_MATRIX = Table({
    "file": Field("str", doc="CSV file of test points, relative to the study file"),
    "series": Field("mapping", doc="[test_matrix.series.NAME]: parameters, lists are levels crossed"),
}, doc="[test_matrix]: an explicit test matrix")

#: Tables read by their schema; the other common tables take parameter names as keys.
TABLES = {"study": STUDY, "settings": SETTINGS, "design": DESIGN, "execution": EXECUTION,
          "correlation": CORRELATION, "test_matrix": TEST_MATRIX}
#: Every common top-level table.
COMMON_TABLES = ("study", "settings", "overrides", "inputs", "correlation", "design", "test_points",
                 "test_matrix", "execution")
