"""Reading a study file: TOML text → a validated :class:`~uqspline.studies.spec.Study`.

The whole file is checked before anything runs or is written: the tables of
:mod:`uqspline.studies.schema.common` and the kind's own tables (declared with the kind in
:mod:`uqspline.studies.registry`) by their schema; parameter names against the rig (through
:class:`uqspline.forward.ParameterMap`) and the lubrication curve; values the rig refuses; the
kind's cross-field rules (its ``validate``) and its planned design. Every problem is a
:class:`~uqspline.studies.spec.StudyError` ``FILE:LINE: key.path: what is wrong``.
"""
from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import math
import os
import re
import tomllib
import types
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uqspline.forward import ParameterMap
from uqspline.physics.lubrication import LUBRICATION_BOUNDS, LUBRICATION_INPUTS, OIL_FLOW
from uqspline.physics.assembly import build_model
from uqspline.rig import Rig, RigError, load_rig
from uqspline.studies.guards import check_design_size, project_root
from uqspline.studies.registry import KINDS, StudyKind
from uqspline.studies.schema import SchemaError, is_number, join, line_of
from uqspline.studies.schema import common
from uqspline.studies.spec import LABEL_COLUMNS, AnalysisSettings, DesignSpec, ExecutionSpec, Study, StudyError
from uqspline.uq.designs import full_factorial
from uqspline.uq.inputs import DEFAULT_PHYSICAL_BOUNDS, InputSpace, UncertainParameter, check_physical_bounds

__all__ = ["default_seed", "load_study", "parse_study"]

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


def _table(value: Any, path: str) -> dict:
    if not isinstance(value, dict):
        raise SchemaError(path, f"must be a table, got {value!r}")
    return value


def _flatten(table: Mapping, path: str, is_leaf: Callable[[Any], bool]) -> dict[str, Any]:
    """Nested tables → dotted names (``a.b.c = 1`` and ``"a.b.c" = 1`` are the same name)."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        if isinstance(value, dict) and not is_leaf(value):
            for sub, leaf in _flatten(value, join(path, key), is_leaf).items():
                out[f"{key}.{sub}"] = leaf
        else:
            out[key] = value
    return out


def _scalar_value(value: Any, where: str, *, allow_list: bool = False) -> Any:
    """A parameter value: a finite number or a string (model-form options); lists in series."""
    if allow_list and isinstance(value, list):
        if not value:
            raise SchemaError(where, "a list of levels must not be empty")
        levels = [_scalar_value(v, f"{where}[{i}]") for i, v in enumerate(value)]
        if len(set(levels)) != len(levels):
            raise SchemaError(where, f"levels must be distinct, got {value!r}")
        return levels
    if isinstance(value, str):
        return value
    if not is_number(value) or not math.isfinite(value):
        raise SchemaError(where, f"must be a finite number (or a string for a model-form option), got {value!r}")
    # An integer stays one: integer fields of the rig (teeth, reduced_modes) refuse 20.0.
    return value if isinstance(value, int) else float(value)


# ----------------------------------------------------------------------------------------------
# Parsing


def default_seed(name: str) -> int:
    """The seed of a study that gives none: 32 bits of SHA-256 of its name (stable, recorded)."""
    return int.from_bytes(hashlib.sha256(f"uqspline-study:{name}".encode()).digest()[:4], "big")


def _parse_settings(data: Mapping, rig: Rig) -> AnalysisSettings:
    table = common.SETTINGS.read(data.get("settings"), "settings")
    op = rig.data["operating"]
    rng = table.get("speed_range_rpm")
    if rng is None:
        rng = tuple(float(v) for v in op["speed_range_rpm"])
    else:
        if not (isinstance(rng, list) and len(rng) == 2 and all(is_number(v) and math.isfinite(v) for v in rng)):
            raise SchemaError("settings.speed_range_rpm", f"must be [low, high] in r/min, got {rng!r}")
        if not 0 <= rng[0] < rng[1]:
            raise SchemaError("settings.speed_range_rpm", f"must satisfy 0 <= low < high, got {rng!r}")
        rng = (float(rng[0]), float(rng[1]))
    speed = table.get("operating_speed_rpm")
    if speed is None:
        speed = float(op.get("max_operating_speed_rpm", rng[1]))
        if not rng[0] <= speed <= rng[1]:
            raise SchemaError("settings.speed_range_rpm",
                       f"{list(rng)} excludes the rig's operating.max_operating_speed_rpm = {speed!r}; "
                       "set settings.operating_speed_rpm inside the range")
    elif not rng[0] <= speed <= rng[1]:
        raise SchemaError("settings.operating_speed_rpm", f"must lie in the speed range {list(rng)}, got {speed!r}")
    return AnalysisSettings(rng, speed, table["reduced"])


def _field_named(message: str, spec: Mapping[str, Any]) -> str | None:
    """The field of an input table that an inputs.py message is about (its first word, or the
    first unknown field), if it is one of the table's keys."""
    rest = re.sub(r"^parameter '[^']*': ", "", message)
    match = re.match(r"unknown field\(s\) \['([^']+)'", rest) or re.match(r"(\w+)", rest)
    name = match.group(1) if match else None
    return name if name in spec and name != "distribution" else None


def _parse_inputs(data: Mapping) -> tuple[InputSpace | None, dict[str, str]]:
    """The input space and where each input is defined (dotted key)."""
    if "inputs" not in data:
        if "correlation" in data:
            raise SchemaError("correlation", "needs [inputs.NAME] tables to correlate")
        return None, {}
    raw = _table(data["inputs"], "inputs")
    specs = _flatten(raw, "inputs", lambda v: "distribution" in v)
    if not specs:
        raise SchemaError("inputs", "must hold at least one [inputs.NAME] table")
    bounds = {**DEFAULT_PHYSICAL_BOUNDS, **LUBRICATION_BOUNDS}
    params, where = [], {}
    for name, spec in specs.items():
        key = f'inputs."{name}"' if "." in name else f"inputs.{name}"
        if name in LABEL_COLUMNS:
            raise SchemaError(key, f"{name!r} is a reserved column name")
        if not isinstance(spec, dict):
            raise SchemaError(key, f"must be a table with a distribution, got {spec!r}")
        try:
            param = UncertainParameter.from_dict(name, spec)
            check_physical_bounds(param, bounds)
        except (ValueError, TypeError) as exc:
            raise SchemaError(join(key, _field_named(str(exc), spec)) if _field_named(str(exc), spec) else key,
                       str(exc)) from None
        params.append(param)
        where[name] = key
    corr, ctype = None, "spearman"
    if "correlation" in data:
        table = common.CORRELATION.read(data["correlation"], "correlation")
        ctype = table["type"]
        pairs = table.get("pairs", [])
        if not isinstance(pairs, list):
            raise SchemaError("correlation.pairs", f"must be a list of [name_a, name_b, value], got {pairs!r}")
        corr = {}
        for i, entry in enumerate(pairs):
            if not (isinstance(entry, list) and len(entry) == 3 and isinstance(entry[0], str)
                    and isinstance(entry[1], str) and is_number(entry[2])):
                raise SchemaError(f"correlation.pairs[{i}]", f"must be [name_a, name_b, value], got {entry!r}")
            corr[(entry[0], entry[1])] = float(entry[2])
    try:
        space = InputSpace(tuple(params), correlation=corr, correlation_type=ctype, physical_bounds=bounds)
    except ValueError as exc:
        raise SchemaError("correlation", str(exc)) from None
    return space, where


def _series_rows(name: str, table: Any, path: str) -> list[dict[str, Any]]:
    table = _table(table, path)
    flat = _flatten(table, path, lambda v: False)
    if not flat:
        raise SchemaError(path, "a series needs at least one parameter")
    fixed, levels = {}, {}
    for key, value in flat.items():
        where = join(path, f'"{key}"' if "." in key else key)
        if key in LABEL_COLUMNS:
            raise SchemaError(where, f"{key!r} is a reserved column name")
        value = _scalar_value(value, where, allow_list=True)
        (levels if isinstance(value, list) else fixed)[key] = value
    combos = full_factorial(levels).samples.to_dict(orient="records") if levels else [{}]
    # Columns in the order of the file, whichever are fixed and whichever vary.
    return [{"series": name, **{k: fixed[k] if k in fixed else combo[k] for k in flat}} for combo in combos]


def _parse_test_points(data: Mapping, base: Path) -> tuple[pd.DataFrame | None, list[str]]:
    """The test matrix (series column + parameters) and, per row, the key it came from."""
    rows: list[dict[str, Any]] = []
    origins: list[str] = []
    if "test_matrix" in data:
        tm = common.TEST_MATRIX.read(data["test_matrix"], "test_matrix")
        if "file" in tm:
            file_path = (base / tm["file"]).resolve()
            if not file_path.is_file():
                raise SchemaError("test_matrix.file", f"data file not found: {file_path}")
            try:
                frame = pd.read_csv(file_path)
            except (ValueError, OSError) as exc:
                raise SchemaError("test_matrix.file", f"cannot read {file_path} as CSV: {exc}") from None
            if frame.empty:
                raise SchemaError("test_matrix.file", f"{file_path} has no rows")
            for col in frame.columns:
                if frame[col].isna().any():
                    row = int(np.flatnonzero(frame[col].isna().to_numpy())[0])
                    raise SchemaError("test_matrix.file", f"{file_path}: column {col!r} is empty in data row {row + 1}")
            for i, record in enumerate(frame.to_dict(orient="records")):
                series = str(record.pop("series", file_path.stem))
                values = {}
                for key, value in record.items():
                    if isinstance(value, (np.integer, np.floating)):
                        value = value.item()
                    values[key] = _scalar_value(value, f"test_matrix.file (row {i + 1}, column {key!r})")
                rows.append({"series": series, **values})
                origins.append("test_matrix.file")
        if "series" in tm:
            for name, table in _table(tm["series"], "test_matrix.series").items():
                path = join("test_matrix.series", name)
                new = _series_rows(name, table, path)
                rows += new
                origins += [path] * len(new)
        if not rows:
            raise SchemaError("test_matrix", "needs file = \"...\" or [test_matrix.series.NAME] tables")
    if "test_points" in data:
        points = data["test_points"]
        if not (isinstance(points, list) and all(isinstance(p, dict) for p in points)) or not points:
            raise SchemaError("test_points", "must be an array of tables ([[test_points]])")
        for i, point in enumerate(points):
            path = f"test_points[{i}]"
            flat = _flatten(point, path, lambda v: False)
            series = flat.get("series", "test_points")
            if not isinstance(series, str):
                raise SchemaError(join(path, "series"), f"must be a string, got {series!r}")
            values = {}
            for key, value in flat.items():
                if key == "series":
                    continue
                if key == "test_point":
                    raise SchemaError(join(path, key), "'test_point' is a reserved column name")
                values[key] = _scalar_value(value, join(path, f'"{key}"' if "." in key else key))
            if not values:
                raise SchemaError(path, "a test point needs at least one parameter")
            rows.append({"series": series, **values})
            origins.append(path)
    if not rows:
        return None, []
    columns = list(dict.fromkeys(k for row in rows for k in row))
    for row, origin in zip(rows, origins):
        missing = [c for c in columns if c not in row]
        if missing:
            raise SchemaError(origin, f"every test point must give every test-matrix column; missing {missing} "
                               f"(given by other test points)")
    for col in columns[1:]:
        kinds = {type(row[col]) for row in rows}
        if len(kinds) > 1:
            origin = next(o for row, o in zip(rows, origins) if isinstance(row[col], str))
            raise SchemaError(join(origin, col) if origin != "test_matrix.file" else origin,
                       f"column {col!r} mixes numbers and strings across test points")
    frame = pd.DataFrame(rows, columns=columns)
    return frame, origins


def _parse_design(data: Mapping, name: str, has_inputs: bool) -> DesignSpec:
    raw = _table(data.get("design", {}), "design")
    if not has_inputs:
        extra = [k for k in raw if k != "seed"]
        if extra:
            raise SchemaError(join("design", extra[0]), "there are no [inputs.NAME] to sample: the test matrix is "
                                                        "the whole design")
    table = common.DESIGN.read(raw, "design")
    method, n, seed = table["method"], table.get("n"), table.get("seed")
    if n is None and has_inputs:
        raise SchemaError("design.n", "is missing")
    applies = {"optimization": ("lhs",), "strength": ("lhs",), "scramble": ("sobol", "halton")}
    for key, methods in applies.items():
        if key in table and method not in methods:
            which = " and ".join(map(repr, methods))
            raise SchemaError(join("design", key), f"applies to method{'s' if len(methods) > 1 else ''} {which} only, "
                                                   f"got method {method!r}")
    options = {key: table[key] for key in applies if key in table}
    return DesignSpec(method, n, default_seed(name) if seed is None else seed, seed is not None, options,
                      table["common_samples"])


def _parse_execution(data: Mapping) -> ExecutionSpec:
    table = common.EXECUTION.read(data.get("execution"), "execution")
    executor, workers = table["executor"], table.get("workers")
    if "scheduler" in table:
        raise SchemaError("execution.scheduler", "a study file does not choose the cluster it connects to (Dask "
                                                 "runs what a scheduler sends); give --scheduler ADDRESS or "
                                                 "UQSPLINE_DASK_SCHEDULER (docs/security.md)")
    if executor == "serial" and workers not in (None, 1):
        raise SchemaError("execution.workers", f"must be 1 for executor 'serial', got {workers!r}")
    return ExecutionSpec(executor, workers, table.get("chunk_size"), None, table["retry_failed"])


def _check_rig_values(rig: Rig, values: Mapping[str, Any], where: str, what: str = "") -> None:
    try:
        rig.with_overrides(values)
    except RigError as exc:
        raise SchemaError(where, f"{what}{exc}") from None
    except (TypeError, ValueError, KeyError, IndexError) as exc:
        raise SchemaError(where, f"{what}the rig refuses it: {exc}") from None


def _check_names(study: Study, inputs_where: Mapping[str, str], test_origins: Sequence[str]) -> None:
    """Parameter names: known to the rig or to the lubrication curve, each set in one place."""
    overrides = study.overrides
    space_names = list(study.inputs.names) if study.inputs is not None else []
    tp = study.test_points
    test_names = [c for c in tp.columns if c != "series"] if tp is not None else []

    def where(name: str) -> str:
        return _where(study, inputs_where, test_origins, name)

    groups = {"[overrides]": list(overrides), "[inputs]": space_names, "the test matrix": test_names}
    seen: dict[str, str] = {}
    for label, names in groups.items():
        for name in names:
            if name in seen:
                raise SchemaError(where(name), f"{name!r} is set both in {seen[name]} and in {label}; set it in one place")
            seen[name] = label
    derived = [n for n in seen if n in LUBRICATION_INPUTS]
    if derived:
        if OIL_FLOW not in seen:
            raise SchemaError(where(derived[0]), f"{derived[0]} shapes the oil-flow curve of uqspline.physics.lubrication; it "
                                          f"needs {OIL_FLOW} (in [inputs], [overrides] or the test matrix)")
        if "mu" in seen:
            raise SchemaError(where("mu"), f"mu is computed from {OIL_FLOW} (uqspline.physics.lubrication); give one of the two")
        _check_friction_ends(study, where)
    for name in seen:
        if name in LUBRICATION_INPUTS:
            continue
        try:
            ParameterMap.for_columns(study.rig, [name])
        except RigError as exc:
            raise SchemaError(where(name), str(exc)) from None


def _where(study: Study, inputs_where: Mapping[str, str], test_origins: Sequence[str], name: str) -> str:
    """The dotted key where parameter ``name`` is set in the study file."""
    if name in inputs_where:
        return inputs_where[name]
    if name in study.overrides:
        return f'overrides."{name}"' if "." in name else f"overrides.{name}"
    tp = study.test_points
    if tp is not None and name in tp.columns and test_origins:
        origin = test_origins[0]
        return origin if origin == "test_matrix.file" else join(origin, f'"{name}"' if "." in name else name)
    return name


def _value_range(study: Study, name: str) -> tuple[float, float] | None:
    if name in study.overrides:
        v = study.overrides[name]
        return (v, v) if is_number(v) else None
    if study.inputs is not None and name in study.inputs.names:
        return study.inputs.parameters[study.inputs.names.index(name)].support
    tp = study.test_points
    if tp is not None and name in tp.columns:
        values = pd.to_numeric(tp[name], errors="coerce")
        return float(values.min()), float(values.max())
    return None


def _check_friction_ends(study: Study, where: Callable[[str], str]) -> None:
    """μ_dry can never fall below μ_lubricated anywhere in the design (oil lowers friction)."""
    from uqspline.physics.lubrication import DRY_FRICTION, LUBRICATED_FRICTION

    dry = _value_range(study, "mu_dry") or (DRY_FRICTION, DRY_FRICTION)
    wet = _value_range(study, "mu_lubricated") or (LUBRICATED_FRICTION, LUBRICATED_FRICTION)
    if dry[0] < wet[1]:
        name = "mu_dry" if _value_range(study, "mu_dry") else "mu_lubricated"
        raise SchemaError(where(name), f"mu_dry (as low as {dry[0]:g}) must never fall below mu_lubricated (as high as "
                                f"{wet[1]:g}): oil lowers friction; make their ranges disjoint")


def _check_values(study: Study, inputs_where: Mapping[str, str], test_origins: Sequence[str]) -> None:
    """Values the rig refuses are errors now, not failed rows later."""
    rig = study.rig
    tp = study.test_points
    if tp is not None:
        cols = [c for c in tp.columns if c != "series" and c not in LUBRICATION_INPUTS]
        for i, record in enumerate(tp[cols].to_dict(orient="records")):
            if record:
                _check_rig_values(rig, record, test_origins[i], f"test point {i} ({tp['series'].iloc[i]}): ")
    if study.inputs is not None:
        for p in study.inputs.parameters:
            if p.name in LUBRICATION_INPUTS:
                continue
            if p.distribution == "discrete":
                ends = list(p.params["levels"])
            else:
                ends = [v for v in p.support if math.isfinite(v)]
            for v in dict.fromkeys(ends):
                _check_rig_values(rig, {p.name: float(v)}, inputs_where[p.name],
                                  f"its support {list(p.support)} leaves the values the rig accepts: ")


def parse_study(text: str, path: str | os.PathLike[str], *, kinds: Mapping[str, StudyKind] | None = None,
                file_sha256: str | None = None) -> Study:
    """Validate the TOML ``text`` of a study file at ``path`` (used for relative paths and
    messages) and return the :class:`Study`; see :func:`load_study`."""
    kinds = KINDS if kinds is None else kinds
    path = Path(path)
    sha = file_sha256 or hashlib.sha256(text.encode("utf-8")).hexdigest()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{path}: TOML syntax error: {exc}") from None
    try:
        return _parse(data, path, sha, kinds)
    except SchemaError as bad:
        line = line_of(text, bad.path)
        at = f"{path}:{line}" if line else str(path)
        raise StudyError(f"{at}: {bad.path}: {bad.message}") from None


def load_study(path: str | os.PathLike[str], *, kinds: Mapping[str, StudyKind] | None = None) -> Study:
    """Read and validate a study file completely (rig, names, values, design) without running it.

    Raises
    ------
    FileNotFoundError
        The study file does not exist.
    StudyError
        Anything wrong in it: ``FILE:LINE: key.path: what is wrong``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"study file not found: {path}")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise StudyError(f"{path}: not UTF-8 text: {exc}") from None
    return parse_study(text, path, kinds=kinds, file_sha256=hashlib.sha256(raw).hexdigest())


def _kind_of(head: Mapping, kinds: Mapping[str, StudyKind]) -> StudyKind:
    kind_name = head["kind"]
    if kind_name not in kinds:
        raise SchemaError("study.kind", f"unknown kind {kind_name!r} (known: {', '.join(kinds)})")
    kind = kinds[kind_name]
    if kind.module is not None and importlib.util.find_spec(kind.module) is None:
        raise SchemaError("study.kind", f"kind {kind_name!r} needs the module {kind.module}, which is not available")
    return kind


def _check_tables(data: Mapping, kind: StudyKind) -> None:
    known_tables = (*common.COMMON_TABLES, *kind.tables)
    for key in data:
        if key not in known_tables:
            raise SchemaError(key, f"unknown table or key (known for kind {kind.name!r}: {', '.join(known_tables)})")


def _read_head(data: Mapping, kinds: Mapping[str, StudyKind]) -> tuple[dict[str, Any], StudyKind]:
    """The ``[study]`` table and the kind it names."""
    if "study" not in data:
        raise SchemaError("study", "the [study] table is missing (name, kind, rig)")
    raw = _table(data["study"], "study")
    head = common.STUDY.read(raw, "study")
    if not _NAME_RE.match(head["name"]):
        raise SchemaError("study.name", "must be letters, digits, '_', '-' or '.' (it names the output folder), "
                                        f"got {head['name']!r}")
    kind = _kind_of(head, kinds)
    _check_tables(data, kind)
    return head, kind


def _rig_and_output(head: Mapping, base: Path) -> tuple[Path, Rig, Path]:
    rig_path = (base / head["rig"]).resolve()
    if not rig_path.is_file():
        raise SchemaError("study.rig", f"rig file not found: {rig_path}")
    try:
        base_rig = load_rig(rig_path)
    except RigError as exc:
        raise SchemaError("study.rig", str(exc)) from None
    if head.get("output") is not None:
        output_dir = (base / head["output"]).resolve()
    else:
        output_dir = project_root(base) / "reports" / head["name"]
    if output_dir.exists() and not output_dir.is_dir():
        raise SchemaError("study.output", f"{output_dir} exists and is not a folder")
    return rig_path, base_rig, output_dir


def _override_key(key: str) -> str:
    return f'overrides."{key}"' if "." in key else f"overrides.{key}"


def _parse_overrides(data: Mapping, base_rig: Rig) -> tuple[dict[str, Any], Rig]:
    """The fixed values of ``[overrides]`` and the rig after them."""
    overrides = {}
    for key, value in _flatten(_table(data.get("overrides", {}), "overrides"), "overrides", lambda v: False).items():
        if key in LABEL_COLUMNS:
            raise SchemaError(_override_key(key), f"{key!r} is a reserved column name")
        overrides[key] = value if isinstance(value, bool) else _scalar_value(value, _override_key(key))
    rig_overrides = {k: v for k, v in overrides.items() if k not in LUBRICATION_INPUTS}
    for key, value in rig_overrides.items():
        _check_rig_values(base_rig, {key: value}, _override_key(key))
    try:
        rig = base_rig.with_overrides(rig_overrides)
        build_model(rig)  # what only the assembled model can refuse (a coupling where no node is, ...)
    except RigError as exc:
        raise SchemaError("overrides" if rig_overrides else "study.rig", str(exc)) from None
    return overrides, rig


def _kind_tables(data: Mapping, kind: StudyKind) -> Mapping[str, Any]:
    """The kind's own tables, each read by its schema (a table without one is passed as given)."""
    tables = {}
    for name in kind.tables:
        schema = kind.schema.get(name)
        if name in data:
            tables[name] = schema.read(data[name], name) if schema is not None else data[name]
        elif schema is not None and schema.required:
            raise SchemaError(name, f"a {kind.name} study needs a [{name}] table ({schema.doc})")
    return types.MappingProxyType(tables)


def _run_kind_checks(study: Study, kind: StudyKind, inputs_where: Mapping[str, str], origins: Sequence[str]) -> Study:
    """The kind's cross-field rules, then its planned design (errors at the key they concern)."""
    if kind.validate is not None:
        try:
            kind.validate(study)
        except SchemaError:
            raise
        except ValueError as exc:
            raise SchemaError(kind.tables[0] if kind.tables else "study.kind", str(exc)) from None
    if kind.plan is None:
        return study
    try:
        plan = kind.plan(study)
    except ValueError as exc:
        text = str(exc)
        culprit = next((n for n in LUBRICATION_INPUTS if text.startswith(n)), None)
        key = _where(study, inputs_where, origins, culprit) if culprit else "design"
        raise SchemaError(key, text) from None
    return dataclasses.replace(study, plan=plan)


def _parse(data: Mapping, path: Path, sha: str, kinds: Mapping[str, StudyKind]) -> Study:
    head, kind = _read_head(data, kinds)
    base = path.resolve().parent
    rig_path, base_rig, output_dir = _rig_and_output(head, base)
    overrides, rig = _parse_overrides(data, base_rig)
    settings = _parse_settings(data, rig)
    _check_rig_values(rig, {"operating.speed_range_rpm": list(settings.speed_range_rpm),
                            "operating.max_operating_speed_rpm": settings.operating_speed_rpm}, "settings")
    space, inputs_where = _parse_inputs(data)
    test_points, origins = _parse_test_points(data, base)
    if kind.needs_samples and space is None and test_points is None:
        raise SchemaError("inputs", f"a {kind.name} study needs [inputs.NAME] tables with a [design], "
                                    "[[test_points]] or a [test_matrix]")
    study = Study(path=path.resolve(), file_sha256=sha, name=head["name"], kind=kind.name,
                  description=head["description"], rig_path=rig_path, rig=rig, output_dir=output_dir,
                  settings=settings, overrides=types.MappingProxyType(overrides), inputs=space,
                  design=_parse_design(data, head["name"], space is not None), test_points=test_points,
                  execution=_parse_execution(data), tables=_kind_tables(data, kind), data=data)
    _check_names(study, inputs_where, origins)
    _check_values(study, inputs_where, origins)
    _check_design_rows(study)
    return _run_kind_checks(study, kind, inputs_where, origins)


def _check_design_rows(study: Study) -> None:
    """The common design (``design.n`` samples, at each test point if any) fits in memory."""
    points = 1 if study.test_points is None else len(study.test_points)
    n = study.design.n if study.inputs is not None else 1
    columns = len(study.inputs.names if study.inputs is not None else ()) + (
        0 if study.test_points is None else len(study.test_points.columns))
    try:
        check_design_size(int(n or 1) * points, columns + 20, "design.n" if study.inputs is not None else "test_matrix")
    except ValueError as exc:
        where, _, message = str(exc).partition(": ")
        raise SchemaError(where, message) from None
