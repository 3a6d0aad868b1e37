"""evaluate() returns the same bits whatever runs it, reuses the store, and resumes after a kill."""

from __future__ import annotations

import math
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _toy_model import CHUNK_FAILURE_A, CONTEXT, ROW_FAILURE_B, slow_toy_model, toy_design, toy_model

from uqspline.studies.evaluate import EvaluationSummary, evaluate
from uqspline.studies.executors import make_executor
from uqspline.studies.store import EvaluationStore

TOY_SCRIPT = str(Path(__file__).with_name("_toy_model.py"))


def assert_bit_identical(actual: pd.DataFrame, expected: pd.DataFrame) -> None:
    """Same columns, dtypes, index and values; floats compared bit by bit (NaN, -0.0 included)."""
    assert list(actual.columns) == list(expected.columns)
    assert actual.index.equals(expected.index)
    for name in expected.columns:
        assert actual[name].dtype == expected[name].dtype, name
        if expected[name].dtype == np.float64:
            assert np.array_equal(
                actual[name].to_numpy().view(np.int64), expected[name].to_numpy().view(np.int64)
            ), name
        else:
            pd.testing.assert_series_equal(actual[name], expected[name], check_exact=True)


def _shuffled_design(n_rows: int) -> pd.DataFrame:
    design = toy_design(n_rows)
    design.index = pd.Index(np.random.default_rng(1).permutation(n_rows) + 1000, name="sample_id")
    return design


def _rows_in(path: Path) -> tuple[int, int]:
    """(rows, distinct keys) in a store file, (0, 0) before its table exists."""
    try:
        with sqlite3.connect(path, timeout=10) as raw:
            return raw.execute("SELECT COUNT(*), COUNT(DISTINCT key) FROM evaluations").fetchone()
    except sqlite3.OperationalError:
        return 0, 0


# -- what evaluate returns ---------------------------------------------------------------------------
def test_results_are_aligned_with_the_samples_and_follow_the_closed_form():
    design = _shuffled_design(120)

    results, summary = evaluate(toy_model, design, context=CONTEXT, progress=False)

    assert results.index.equals(design.index)
    ok = results["status"] != "failed"
    a, b = design["a"][ok], design["b"][ok]
    np.testing.assert_allclose(results["y"][ok], [math.sin(x) * math.exp(y) for x, y in zip(a, b)], rtol=1e-15)
    assert (summary.planned, summary.reused, summary.evaluated) == (120, 0, 120)
    assert summary.failed == int(((design["b"] > ROW_FAILURE_B) | (design["a"] > CHUNK_FAILURE_A)).sum())


def test_failed_rows_say_why_and_do_not_fail_their_neighbours():
    design = _shuffled_design(200)

    results, _ = evaluate(toy_model, design, context=CONTEXT, chunk_size=50, progress=False)

    raised = design["a"] > CHUNK_FAILURE_A
    guarded = (design["b"] > ROW_FAILURE_B) & ~raised
    assert raised.any() and guarded.any()
    assert results["message"][raised].str.startswith("ValueError: a > 3.0 in this chunk").all()
    assert (results["message"][guarded] == "b > 2.5: toy overflow guard").all()
    assert (results["status"][raised | guarded] == "failed").all()
    assert (results["status"][~(raised | guarded)] != "failed").all()


def test_a_nan_output_in_an_ok_row_is_returned_and_stored_as_failed(tmp_path):
    def leaky_model(samples):
        second = samples["x"].to_numpy() == 2.0
        return pd.DataFrame({"y": np.where(second, math.nan, 1.0), "status": "ok", "message": np.where(second, "note", "")})

    with EvaluationStore(tmp_path / "s.sqlite") as store:
        results, _ = evaluate(leaky_model, pd.DataFrame({"x": [1.0, 2.0]}), context="leaky", store=store, progress=False)
        counts = store.counts("leaky")

    assert results["status"].tolist() == ["ok", "failed"]
    assert results["message"][1] == (
        "uqspline.studies.evaluate: model output rejected: missing value (NaN/None) in 'y' for status 'ok' "
        "(model message: note)"
    )
    assert (counts.done, counts.failed) == (1, 1)


def test_repeated_design_points_are_run_once():
    calls = []

    def counting_model(samples):
        calls.append(len(samples))
        return toy_model(samples)

    design = pd.DataFrame({"a": [0.5, 1.0, 0.5, 0.5], "b": [0.1, 0.2, 0.1, 0.1]})
    results, summary = evaluate(counting_model, design, context=CONTEXT, progress=False)

    assert sum(calls) == 2
    assert (summary.evaluated, summary.duplicates) == (2, 2)
    assert results["y"].tolist() == [results["y"][0], results["y"][1], results["y"][0], results["y"][0]]


def test_summary_prints_on_one_line():
    _, summary = evaluate(toy_model, toy_design(10), context=CONTEXT, progress=False, description="toy")

    text = str(summary)
    assert isinstance(summary, EvaluationSummary) and "\n" not in text
    assert text.startswith("toy: 10 planned, 0 reused, 10 evaluated, ") and text.endswith(" runs/s)")


# -- the same bits everywhere ------------------------------------------------------------------------
def test_results_are_bit_identical_across_executors_worker_counts_and_chunk_sizes():
    design = _shuffled_design(300)
    reference, _ = evaluate(toy_model, design, context=CONTEXT, progress=False)

    runs = {}
    for chunk_size in (1, 7, 300):
        runs[f"serial/{chunk_size}"] = evaluate(toy_model, design, context=CONTEXT, chunk_size=chunk_size, progress=False)[0]
    with make_executor("processes", n_workers=2) as executor:
        runs["processes(2)/13"] = evaluate(toy_model, design, context=CONTEXT, executor=executor, chunk_size=13, progress=False)[0]
    with make_executor("dask", n_workers=2) as executor:
        for chunk_size in (13, 64):
            runs[f"dask(2)/{chunk_size}"] = evaluate(
                toy_model, design, context=CONTEXT, executor=executor, chunk_size=chunk_size, progress=False
            )[0]

    for name, results in runs.items():
        try:
            assert_bit_identical(results, reference)
        except AssertionError as error:
            raise AssertionError(f"{name} differs from serial: {error}") from error


def test_stored_results_are_reused_bit_identically(tmp_path):
    design = _shuffled_design(150)
    with EvaluationStore(tmp_path / "s.sqlite") as store:
        first, first_summary = evaluate(toy_model, design.iloc[:60], context=CONTEXT, store=store, progress=False)
        full, full_summary = evaluate(toy_model, design, context=CONTEXT, store=store, progress=False)
        again, again_summary = evaluate(toy_model, design, context=CONTEXT, store=store, progress=False)
    fresh, _ = evaluate(toy_model, design, context=CONTEXT, progress=False)

    assert (full_summary.reused, full_summary.evaluated) == (60, 90)
    assert (again_summary.reused, again_summary.evaluated, again_summary.runs_per_s) == (150, 0, 0.0)
    assert_bit_identical(first, fresh.iloc[:60])
    assert_bit_identical(full, fresh)
    assert_bit_identical(again, fresh)


def test_retry_failed_replaces_stored_failures_that_now_succeed(tmp_path):
    design = toy_design(80)
    design = design[design["a"] <= CHUNK_FAILURE_A]

    def fixed_model(samples):  # the guard removed: every row succeeds
        outputs = toy_model(samples.assign(b=np.minimum(samples["b"], ROW_FAILURE_B)))
        return outputs.assign(y=np.sin(samples["a"].to_numpy()) * np.exp(samples["b"].to_numpy()))

    with EvaluationStore(tmp_path / "s.sqlite") as store:
        _, broken = evaluate(toy_model, design, context=CONTEXT, store=store, progress=False)
        _, kept = evaluate(fixed_model, design, context=CONTEXT, store=store, progress=False)
        retried, summary = evaluate(fixed_model, design, context=CONTEXT, store=store, progress=False, retry_failed=True)
        counts = store.counts(CONTEXT)

    assert broken.failed > 0 and kept.failed == broken.failed and kept.evaluated == 0
    assert (summary.evaluated, summary.failed) == (broken.failed, 0)
    assert (counts.done, counts.failed) == (len(design), 0)
    assert not retried["y"].isna().any()


# -- interruptions and concurrent runs -----------------------------------------------------------------
def test_keyboard_interrupt_leaves_only_complete_chunks_in_the_store(tmp_path):
    design = toy_design(100)
    design = design[design["a"] <= CHUNK_FAILURE_A].iloc[:50]
    calls = []

    def interrupted_on_third_chunk(samples):
        calls.append(len(samples))
        if len(calls) == 3:
            raise KeyboardInterrupt
        return toy_model(samples)

    with EvaluationStore(tmp_path / "s.sqlite") as store:
        with pytest.raises(KeyboardInterrupt):
            evaluate(interrupted_on_third_chunk, design, context=CONTEXT, store=store, chunk_size=10, progress=False)
        assert store.counts(CONTEXT).total == 20
        resumed, summary = evaluate(toy_model, design, context=CONTEXT, store=store, chunk_size=10, progress=False)

    assert (summary.reused, summary.evaluated) == (20, 30)
    assert_bit_identical(resumed, evaluate(toy_model, design, context=CONTEXT, progress=False)[0])


def test_a_run_killed_mid_way_resumes_to_exactly_the_uninterrupted_result(tmp_path):
    path = tmp_path / "study.sqlite"
    run = subprocess.Popen(
        [sys.executable, TOY_SCRIPT, "evaluate", "--store", str(path), "--rows", "200", "--chunk", "10", "--delay", "0.02"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 60
    while _rows_in(path)[0] < 40:  # 0.2 s per chunk of 10: killed a few chunks in, far from done
        assert run.poll() is None, run.stderr.read().decode()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    os.kill(run.pid, signal.SIGKILL)
    run.wait()
    run.stderr.close()
    stored_at_kill, _ = _rows_in(path)
    assert 40 <= stored_at_kill < 200 and stored_at_kill % 10 == 0  # whole chunks only

    design = toy_design(200)
    with EvaluationStore(path) as store:
        resumed, summary = evaluate(toy_model, design, context=CONTEXT, store=store, chunk_size=10, progress=False)
        with sqlite3.connect(path) as raw:
            assert raw.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    uninterrupted, _ = evaluate(slow_toy_model.func, design, context=CONTEXT, progress=False)

    assert (summary.reused, summary.evaluated) == (stored_at_kill, 200 - stored_at_kill)
    assert _rows_in(path) == (200, 200)
    assert_bit_identical(resumed, uninterrupted)


def test_ctrl_c_on_a_process_pool_run_stops_it_quickly_with_whole_chunks_stored(tmp_path):
    path = tmp_path / "study.sqlite"
    run = subprocess.Popen(
        [sys.executable, TOY_SCRIPT, "evaluate", "--store", str(path), "--executor", "processes",
         "--rows", "200", "--chunk", "10", "--delay", "0.05"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,  # its own process group, like a terminal's foreground job
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # not ignored by a shell
    )
    deadline = time.monotonic() + 60
    while _rows_in(path)[0] < 20:
        assert run.poll() is None, run.stderr.read().decode()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    os.killpg(run.pid, signal.SIGINT)  # what Ctrl-C does: the client and its workers
    _, error = run.communicate(timeout=30)

    assert run.returncode == -signal.SIGINT and b"KeyboardInterrupt" in error
    stored, distinct = _rows_in(path)
    assert stored == distinct and 20 <= stored < 200 and stored % 10 == 0


def test_two_runs_over_overlapping_designs_share_one_consistent_store(tmp_path):
    path = tmp_path / "study.sqlite"
    command = [sys.executable, TOY_SCRIPT, "evaluate", "--store", str(path), "--rows", "200", "--chunk", "10", "--delay", "0.01"]
    runs = [
        subprocess.Popen([*command, "--start", "0", "--stop", "150"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True),
        subprocess.Popen([*command, "--start", "50", "--stop", "200"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True),
    ]
    outputs = [run.communicate(timeout=120) for run in runs]
    assert [run.returncode for run in runs] == [0, 0], [error for _, error in outputs]

    design = toy_design(200)
    with sqlite3.connect(path) as raw:
        assert raw.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    assert _rows_in(path) == (200, 200)
    with EvaluationStore(path) as store:
        combined, summary = evaluate(toy_model, design, context=CONTEXT, store=store, progress=False)
    assert (summary.reused, summary.evaluated) == (200, 0)
    assert_bit_identical(combined, evaluate(toy_model, design, context=CONTEXT, progress=False)[0])
