"""The evaluation store is exact, refuses incomplete results, and survives concurrent writers;
atomic writes never leave a partial file."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pickle
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _toy_model import CONTEXT as TOY_CONTEXT
from _toy_model import toy_design

from uqspline.util.atomic import (
    atomic_write_bytes,
    atomic_write_dataframe,
    atomic_write_json,
    atomic_write_text,
)
from uqspline.studies.store import (
    EvaluationStore,
    canonical_json,
    evaluation_keys,
    records_to_frame,
)

TESTS = Path(__file__).parent
CONTEXT = '{"model":"store test v1"}'


def _bits(values) -> np.ndarray:
    return np.asarray(values, dtype=np.float64).view(np.int64)


def _ok(**columns) -> pd.DataFrame:
    n = len(next(iter(columns.values())))
    return pd.DataFrame({**columns, "status": ["ok"] * n, "message": [""] * n})


@pytest.fixture
def store(tmp_path):
    with EvaluationStore(tmp_path / "study.sqlite") as opened:
        yield opened


# -- exactness ---------------------------------------------------------------------------------
AWKWARD_FLOATS = [
    0.1 + 0.2,
    1.0 / 3.0,
    -0.0,
    5e-324,  # smallest subnormal
    2.2250738585072014e-308,
    1.7976931348623157e308,
    math.pi * 1e-17,
    np.nextafter(1.0, 2.0),
    math.inf,
    -math.inf,
]


def test_stored_floats_read_back_bit_identical_including_inf_and_negative_zero(store):
    samples = pd.DataFrame({"x": np.arange(len(AWKWARD_FLOATS), dtype=float)})
    store.put(CONTEXT, samples, _ok(y=AWKWARD_FLOATS, flag=[True, False] * 5, label=["é"] * 10))

    found, missing = store.lookup(CONTEXT, samples)

    assert not missing.any()
    assert np.array_equal(_bits(found["y"]), _bits(AWKWARD_FLOATS))
    assert found["flag"].tolist() == [True, False] * 5
    assert found["label"].tolist() == ["é"] * 10


def test_parameters_are_hashed_exactly_and_independently_of_column_order():
    base = pd.DataFrame({"mu": [0.3], "torque_N_m": [2]})
    reordered = pd.DataFrame({"torque_N_m": [2.0], "mu": [0.3]})
    last_bit = pd.DataFrame({"mu": [0.1 + 0.2], "torque_N_m": [2.0]})  # 0.30000000000000004
    negative_zero = pd.DataFrame({"mu": [-0.0], "torque_N_m": [2.0]})
    zero = pd.DataFrame({"mu": [0.0], "torque_N_m": [2.0]})

    key = evaluation_keys(CONTEXT, base)[0]

    assert evaluation_keys(CONTEXT, reordered)[0] == key  # order and 2 vs 2.0 do not matter
    assert evaluation_keys(CONTEXT, last_bit)[0] != key  # one ulp does
    assert evaluation_keys(CONTEXT, negative_zero) != evaluation_keys(CONTEXT, zero)
    assert evaluation_keys(CONTEXT + " ", base)[0] != key  # so does the context
    assert len(key) == 64 and int(key, 16) >= 0  # a SHA-256 hex digest


def test_canonical_json_is_stable_under_key_order_and_exact_for_floats():
    @dataclasses.dataclass(frozen=True)
    class Bearing:
        stiffness_N_m: float
        teeth: int

    one = canonical_json({"b": Bearing(1e8 / 3, 24), "a": np.float64(0.1 + 0.2)})
    other = canonical_json({"a": 0.30000000000000004, "b": Bearing(33333333.333333332, 24)})

    assert one == other
    assert json.loads(one)["a"] == 0.1 + 0.2


# -- what may be stored --------------------------------------------------------------------------
def test_nan_result_of_a_non_failed_row_is_refused_and_nothing_is_stored(store):
    samples = pd.DataFrame({"x": [1.0, 2.0]})
    outputs = _ok(y=[1.0, math.nan])

    with pytest.raises(ValueError, match=r"row 1: missing value .* 'y' for status 'ok'"):
        store.put(CONTEXT, samples, outputs)

    assert store.counts(CONTEXT).total == 0  # the good row 0 was not committed either


def test_an_output_that_does_not_apply_may_be_nan_in_an_ok_row_and_no_other(store):
    """The X0 law's implied values are NaN under the clearance law: storable in an ``ok`` row,
    read back as NaN; a NaN in any other output of the same row is still refused."""
    samples = pd.DataFrame({"x": [1.0]})
    store.put(CONTEXT, samples, _ok(y=[1.0], x0_amplitude_m_a=[math.nan]))
    found, _ = store.lookup(CONTEXT, samples)
    assert math.isnan(found["x0_amplitude_m_a"].iloc[0]) and found["y"].iloc[0] == 1.0
    with pytest.raises(ValueError, match=r"missing value .* 'y' for status 'ok'"):
        store.put(CONTEXT, pd.DataFrame({"x": [2.0]}), _ok(y=[math.nan], x0_amplitude_m_a=[math.nan]))


def test_failed_row_may_hold_nan_and_reads_back_as_nan(store):
    samples = pd.DataFrame({"x": [1.0]})
    store.put(CONTEXT, samples, pd.DataFrame({"y": [math.nan], "status": ["failed"], "message": ["no root"]}))

    found, missing = store.lookup(CONTEXT, samples)

    assert not missing.any() and math.isnan(found["y"].iloc[0])
    assert found["message"].iloc[0] == "no root"
    assert store.counts(CONTEXT).failed == 1


def test_unknown_status_and_nan_parameters_are_refused(store):
    with pytest.raises(ValueError, match="status must be one of"):
        store.put(CONTEXT, pd.DataFrame({"x": [1.0]}), pd.DataFrame({"y": [1.0], "status": ["fine"], "message": [""]}))
    with pytest.raises(ValueError, match="parameter 'x' row 1 is NaN"):
        store.put(CONTEXT, pd.DataFrame({"x": [1.0, math.nan]}), _ok(y=[1.0, 2.0]))


# -- identity and bookkeeping ----------------------------------------------------------------------
def test_lookup_aligns_with_the_samples_and_flags_unknown_rows(store):
    store.put(CONTEXT, pd.DataFrame({"x": [1.0, 3.0]}), _ok(y=[10.0, 30.0]))
    query = pd.DataFrame({"x": [3.0, 2.0, 1.0]}, index=[7, 8, 9])

    found, missing = store.lookup(CONTEXT, query)

    assert missing.tolist() == [False, True, False]
    assert list(found.index) == [7, 8, 9]
    assert found.loc[7, "y"] == 30.0 and found.loc[9, "y"] == 10.0 and math.isnan(found.loc[8, "y"])


def test_putting_the_same_points_twice_keeps_one_row_each(store):
    samples = pd.DataFrame({"x": [1.0, 2.0, 3.0]})

    first = store.put(CONTEXT, samples, _ok(y=[1.0, 2.0, 3.0]))
    second = store.put(CONTEXT, samples, _ok(y=[9.0, 9.0, 9.0]))

    assert (first, second) == (3, 0)
    assert store.counts(CONTEXT).done == 3
    assert store.lookup(CONTEXT, samples)[0]["y"].tolist() == [1.0, 2.0, 3.0]  # first write wins


def test_a_stored_failure_is_replaced_by_a_later_success_but_a_success_is_final(store):
    samples = pd.DataFrame({"x": [1.0]})
    store.put(CONTEXT, samples, pd.DataFrame({"y": [math.nan], "status": ["failed"], "message": ["timeout"]}))

    upgraded = store.put(CONTEXT, samples, _ok(y=[5.0]))
    downgraded = store.put(CONTEXT, samples, pd.DataFrame({"y": [math.nan], "status": ["failed"], "message": ["x"]}))

    assert (upgraded, downgraded) == (1, 0)
    assert store.counts(CONTEXT).by_status == {"ok": 1}
    assert store.lookup(CONTEXT, samples)[0]["y"].iloc[0] == 5.0
    assert store.lookup(CONTEXT, samples, include_failed=False)[1].tolist() == [False]


def test_contexts_are_separate_and_the_context_text_is_kept(store):
    samples = pd.DataFrame({"x": [1.0]})
    store.put(CONTEXT, samples, _ok(y=[1.0]))

    assert store.lookup('{"model":"store test v2"}', samples)[1].tolist() == [True]
    with sqlite3.connect(store.path) as raw:
        assert raw.execute("SELECT context FROM contexts").fetchall() == [(CONTEXT,)]


def test_table_lists_parameters_outputs_and_provenance(store):
    store.put(CONTEXT, pd.DataFrame({"x": [1.5], "mode": ["slip"]}), _ok(y=[2.5]), worker="node1:42")

    table = store.table(CONTEXT)

    assert table.loc[0, ["x", "mode", "y", "status", "worker"]].tolist() == [1.5, "slip", 2.5, "ok", "node1:42"]
    assert table.loc[0, "key"] == evaluation_keys(CONTEXT, pd.DataFrame({"mode": ["slip"], "x": [1.5]}))[0]


def test_store_is_in_wal_mode_and_refuses_to_be_pickled(store):
    with sqlite3.connect(store.path) as raw:
        assert raw.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    with pytest.raises(TypeError, match="only the client process writes"):
        pickle.dumps(store)


def test_a_store_of_another_schema_version_is_refused(tmp_path):
    path = tmp_path / "old.sqlite"
    EvaluationStore(path).close()
    with sqlite3.connect(path) as raw:
        raw.execute("UPDATE meta SET value = '0' WHERE name = 'schema_version'")
    with pytest.raises(ValueError, match="schema_version '0'"):
        EvaluationStore(path)


def test_records_to_frame_types_columns_from_values_alone():
    frame = records_to_frame(
        [{"y": 1.0, "ok": True, "status": "ok", "message": ""}, {"status": "failed", "message": "boom"}]
    )
    assert list(frame.columns) == ["y", "ok", "status", "message"]
    assert frame["y"].dtype == np.float64 and math.isnan(frame["y"].iloc[1])
    assert str(frame["ok"].dtype) == "boolean" and frame["ok"].isna().tolist() == [False, True]


# -- two processes --------------------------------------------------------------------------------
def test_two_writer_processes_leave_one_row_per_point_and_a_sound_file(tmp_path):
    path = tmp_path / "shared.sqlite"  # created by whichever writer comes first
    command = [sys.executable, str(TESTS / "_toy_model.py"), "put", "--store", str(path), "--rows", "400", "--chunk", "5"]
    writers = [
        subprocess.Popen([*command, "--start", "0", "--stop", "300"], stderr=subprocess.PIPE, text=True),
        subprocess.Popen([*command, "--start", "100", "--stop", "400"], stderr=subprocess.PIPE, text=True),
    ]
    errors = [writer.communicate(timeout=60)[1] for writer in writers]
    assert [writer.returncode for writer in writers] == [0, 0], errors

    design = toy_design(400)
    with sqlite3.connect(path) as raw:
        assert raw.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        rows, distinct = raw.execute("SELECT COUNT(*), COUNT(DISTINCT parameters) FROM evaluations").fetchone()
    assert rows == distinct == 400
    with EvaluationStore(path) as shared:
        found, missing = shared.lookup(TOY_CONTEXT, design)
    a, b = design["a"].to_numpy(), design["b"].to_numpy()
    assert not missing.any()
    assert np.array_equal(_bits(found["ab"]), _bits(a * b))
    assert np.array_equal(_bits(found["a_over_b"]), _bits(a / b))


# -- atomic writes ---------------------------------------------------------------------------------
def _debris(folder: Path) -> list[str]:
    return sorted(name for name in os.listdir(folder) if name.endswith(".tmp"))


def test_atomic_writers_produce_exactly_the_content(tmp_path):
    frame = pd.DataFrame({"speed_rad_s": [0.1 + 0.2, 1e-300, -0.0], "status": ["ok", "locked", "ok"]})

    atomic_write_bytes(tmp_path / "a.bin", b"\x00\x01")
    atomic_write_text(tmp_path / "a.txt", "line\n")
    atomic_write_json({"threshold_speed_rad_s": 0.1 + 0.2}, tmp_path / "a.json")
    atomic_write_dataframe(frame, tmp_path / "a.parquet")
    atomic_write_dataframe(frame, tmp_path / "a.csv")

    assert (tmp_path / "a.bin").read_bytes() == b"\x00\x01"
    assert (tmp_path / "a.txt").read_text() == "line\n"
    assert json.loads((tmp_path / "a.json").read_text())["threshold_speed_rad_s"] == 0.1 + 0.2
    for name in ("a.parquet", "a.csv"):
        back = pd.read_parquet(tmp_path / name) if name.endswith("parquet") else pd.read_csv(tmp_path / name)
        assert np.array_equal(_bits(back["speed_rad_s"]), _bits(frame["speed_rad_s"]))
    assert _debris(tmp_path) == []


def test_a_writer_that_fails_midway_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "report.txt"
    target.write_text("old report")

    with pytest.raises(UnicodeEncodeError):
        atomic_write_text(target, "new report " * 1000 + "\udc80")  # fails after writing a lot
    with pytest.raises(TypeError):
        atomic_write_json({"ok": 1.0, "bad": object()}, target)
    with pytest.raises(ValueError, match="Out of range float"):
        atomic_write_json({"nan": math.nan}, target)

    assert target.read_text() == "old report"
    assert _debris(tmp_path) == []


def test_a_failing_rename_leaves_no_file_at_all(tmp_path, monkeypatch):
    def refuse(*args):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(OSError, match="disk full"):
        atomic_write_dataframe(pd.DataFrame({"x": [1.0]}), tmp_path / "results.parquet")

    assert os.listdir(tmp_path) == []


def test_dataframe_suffix_must_be_known(tmp_path):
    with pytest.raises(ValueError, match=r"\.parquet, \.pq, \.csv or \.csv\.gz"):
        atomic_write_dataframe(pd.DataFrame({"x": [1.0]}), tmp_path / "results.xlsx")
    assert os.listdir(tmp_path) == []
