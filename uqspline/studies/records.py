"""Canonical forms of evaluations: exact keys of parameter vectors and JSON-safe output records.

A key is ``SHA-256(context, parameter vector)``: columns sorted by name, each value tagged by
kind and numbers written with :meth:`float.hex`, so the key is exact (``0.1 + 0.2`` and ``0.3``
are different points; ``2`` and ``2.0`` are the same point; ``-0.0`` is not ``0.0``). Output
records keep every float bit for bit; a missing value is allowed only in a ``failed`` row (and in
the outputs that do not apply to every rig, :data:`uqspline.forward.NOT_APPLICABLE_OUTPUTS`).
Used by :class:`uqspline.studies.store.EvaluationStore` and :func:`uqspline.studies.evaluate.evaluate`.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from uqspline.forward import FAILED, STATUSES, may_be_missing

__all__ = ["FAILED", "MESSAGE_COLUMN", "STATUSES", "STATUS_COLUMN", "canonical_json", "context_hash",
           "evaluation_keys", "evaluation_rows", "output_records", "record_problem", "records_to_frame"]

#: The two output columns every model returns; all others are quantities of interest.
STATUS_COLUMN = "status"
MESSAGE_COLUMN = "message"

_KEY_VERSION = "uqspline-evaluation-key-v1"
_MAX_EXACT_INT = 2**53


def _plain(value: Any) -> Any:
    """Turn dataclasses, mappings, sequences, paths and NumPy values into JSON-able Python."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {"__dataclass__": type(value).__qualname__} | {
            field.name: _plain(getattr(value, field.name)) for field in dataclasses.fields(value)
        }
    if isinstance(value, enum.Enum):
        return _plain(value.value)
    if isinstance(value, Mapping):
        return {str(name): _plain(item) for name, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    if isinstance(value, np.ndarray):
        return [_plain(item) for item in value.tolist()]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if value is None or isinstance(value, str):
        return value
    raise TypeError(f"cannot put a {type(value).__name__} into a context key: {value!r}")


def canonical_json(obj: Any) -> str:
    """A stable JSON text of ``obj``, for building the ``context`` string of a study.

    Keys are sorted, floats are written with ``repr`` (the shortest text that reads back to the
    same float64, hence unique), frozen dataclasses become dictionaries tagged with their class
    name, enums their values, NumPy arrays and scalars lists and numbers; anything else raises
    :class:`TypeError` (so nothing is silently left out of the key).

    Examples
    --------
    >>> canonical_json({"rig": {"clearance_m": 1e-05, "teeth": 24}, "model": "forward v1"})
    '{"model":"forward v1","rig":{"clearance_m":1e-05,"teeth":24}}'
    """
    return json.dumps(_plain(obj), sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def context_hash(context: str) -> str:
    """SHA-256 (hex) of a context string."""
    if not isinstance(context, str) or context == "":
        raise ValueError(f"context must be a non-empty str, got {context!r}")
    return hashlib.sha256(context.encode("utf-8")).hexdigest()


def _check_samples(samples: Any) -> None:
    if not isinstance(samples, pd.DataFrame):
        raise TypeError(f"samples must be a pandas.DataFrame, got {type(samples).__name__}")
    names = list(samples.columns)
    if not names:
        raise ValueError("samples must have at least one parameter column, got none")
    bad = [name for name in names if not isinstance(name, str)]
    if bad:
        raise ValueError(f"parameter names must be str, got {bad!r}")
    if len(set(names)) != len(names):
        duplicated = sorted({name for name in names if names.count(name) > 1})
        raise ValueError(f"parameter names must be unique, got duplicates {duplicated!r}")


def _canonical_value(name: str, row: int, value: Any) -> tuple[str, Any]:
    """(key token, JSON value) of one parameter value; raises on NaN and unsupported kinds."""
    if isinstance(value, (bool, np.bool_)):
        return ("b:true" if value else "b:false"), bool(value)
    if isinstance(value, (int, np.integer)):
        if abs(int(value)) > _MAX_EXACT_INT:
            raise ValueError(f"parameter {name!r} row {row}: integer {value} is not exact as float64")
        value = float(value)
    if isinstance(value, (float, np.floating)):
        number = float(value)
        if math.isnan(number):
            raise ValueError(f"parameter {name!r} row {row} is NaN; a design point must be a number")
        return "f:" + number.hex(), number
    if isinstance(value, str):
        return "s:" + value, value
    raise ValueError(
        f"parameter {name!r} row {row} must be a number, bool or str, got {type(value).__name__}"
    )


def _canonical_column(name: str, column: pd.Series) -> tuple[list[str], list[Any]]:
    dtype = column.dtype
    if pd.api.types.is_float_dtype(dtype) and not isinstance(dtype, pd.api.extensions.ExtensionDtype):
        values = column.to_numpy(dtype=np.float64)
        nan_rows = np.flatnonzero(np.isnan(values))
        if nan_rows.size:
            raise ValueError(
                f"parameter {name!r} row {int(nan_rows[0])} is NaN; a design point must be a number"
            )
        numbers = values.tolist()
        return ["f:" + number.hex() for number in numbers], numbers
    tokens, plain = [], []
    for row, value in enumerate(column.tolist()):
        if value is None or value is pd.NA:
            raise ValueError(f"parameter {name!r} row {row} is missing; a design point must be complete")
        token, number = _canonical_value(name, row, value)
        tokens.append(token)
        plain.append(number)
    return tokens, plain


def evaluation_rows(context: str, samples: pd.DataFrame) -> tuple[list[str], list[str]]:
    """Store keys and parameter JSON texts of every row of ``samples`` under ``context``."""
    _check_samples(samples)
    prefix = f"{_KEY_VERSION}\n{context_hash(context)}\n"
    names = sorted(samples.columns)
    columns = [_canonical_column(name, samples[name]) for name in names]
    keys, parameters = [], []
    names_json = json.dumps(names, ensure_ascii=False)
    for row in range(len(samples)):
        tokens = [column[0][row] for column in columns]
        text = prefix + names_json + "\n" + json.dumps(tokens, ensure_ascii=False)
        keys.append(hashlib.sha256(text.encode("utf-8")).hexdigest())
        parameters.append(
            json.dumps(dict(zip(names, (column[1][row] for column in columns))), ensure_ascii=False)
        )
    return keys, parameters


def evaluation_keys(context: str, samples: pd.DataFrame) -> list[str]:
    """The store key (SHA-256 hex) of every row of ``samples`` under ``context``.

    Column order does not matter; values are hashed exactly (see the module docstring).
    """
    return evaluation_rows(context, samples)[0]


# --------------------------------------------------------------------------------------------
# Output records: one dict of plain Python scalars per row
# --------------------------------------------------------------------------------------------
def _is_missing(value: Any) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def _plain_output(column: str, value: Any) -> Any:
    if value is None or value is pd.NA or value is pd.NaT:
        return None
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer, float, np.floating)):
        # Integers become floats: the contract says outputs are floats, bools or strings.
        return float(value)
    if isinstance(value, str):
        return value
    raise TypeError(
        f"output {column!r} must hold floats, bools or strings, got {type(value).__name__}: {value!r}"
    )


def output_records(outputs: pd.DataFrame) -> list[dict[str, Any]]:
    """Rows of a model's output table as dicts of plain Python ``float``/``bool``/``str``/None.

    ``status`` and ``message`` are always strings (a missing message becomes ``""``; a missing
    status stays None and is caught by :func:`record_problem`). Integers become floats.
    """
    names = list(outputs.columns)
    bad = [name for name in names if not isinstance(name, str)]
    if bad:
        raise ValueError(f"output column names must be str, got {bad!r}")
    columns = {
        name: [_plain_output(name, value) for value in outputs[name].tolist()] for name in names
    }
    records = []
    for row in range(len(outputs)):
        record = {name: columns[name][row] for name in names}
        message = record.get(MESSAGE_COLUMN)
        record[MESSAGE_COLUMN] = "" if _is_missing(message) else str(message)
        records.append(record)
    return records


def record_problem(record: Mapping[str, Any]) -> str | None:
    """Why ``record`` may not be stored as it is, or None if it may.

    A record needs a ``status`` among :data:`STATUSES`; unless it is ``failed``, none of its
    outputs may be missing (NaN or None), but those that do not apply to every rig or model form
    (:func:`uqspline.forward.may_be_missing`).
    """
    status = record.get(STATUS_COLUMN)
    if status not in STATUSES:
        return f"status must be one of {', '.join(STATUSES)}, got {status!r}"
    if status == FAILED:
        return None
    missing = [
        name for name, value in record.items()
        if name != MESSAGE_COLUMN and _is_missing(value) and not may_be_missing(name)
    ]
    if missing:
        return f"missing value (NaN/None) in {', '.join(map(repr, missing))} for status {status!r}"
    return None


def _column_array(values: list[Any]) -> Any:
    """One output column, typed from its values only (so the same values give the same dtype)."""
    present = [value for value in values if not _is_missing(value)]
    kinds = {type(value) for value in present}
    has_missing = len(present) < len(values)
    if kinds <= {float}:
        return np.array([math.nan if _is_missing(v) else v for v in values], dtype=np.float64)
    if kinds == {bool}:
        if has_missing:
            return pd.array([None if _is_missing(v) else v for v in values], dtype="boolean")
        return np.array(values, dtype=bool)
    cleaned = [None if _is_missing(value) else value for value in values]
    if kinds == {str}:
        return pd.Series(cleaned, dtype=None).array  # pandas' default string dtype for the version
    return np.array(cleaned, dtype=object)


def records_to_frame(records: Sequence[Mapping[str, Any]], index: Any = None) -> pd.DataFrame:
    """A DataFrame of output records, with ``status`` and ``message`` as the last columns.

    Other columns keep their order of first appearance. Missing floats are NaN, a bool column
    with missing values is pandas' nullable ``boolean``.
    """
    names: dict[str, None] = {}
    for record in records:
        names.update(dict.fromkeys(record))
    for fixed in (STATUS_COLUMN, MESSAGE_COLUMN):
        names.pop(fixed, None)
    ordered = [*names, STATUS_COLUMN, MESSAGE_COLUMN]
    data = {name: _column_array([record.get(name) for record in records]) for name in ordered}
    return pd.DataFrame(data, index=index if index is not None else pd.RangeIndex(len(records)))


def encode_outputs(record: Mapping[str, Any]) -> str:
    values = {
        name: (None if _is_missing(value) else value)
        for name, value in record.items()
        if name not in (STATUS_COLUMN, MESSAGE_COLUMN)
    }
    # allow_nan=True only lets +-inf through as ``Infinity``: NaN was mapped to null above.
    return json.dumps(values, ensure_ascii=False, allow_nan=True)


def decode_record(outputs: str, status: str, message: str) -> dict[str, Any]:
    record = json.loads(outputs)
    record[STATUS_COLUMN] = status
    record[MESSAGE_COLUMN] = message
    return record
