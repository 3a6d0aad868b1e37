"""Executors run every chunk once, turn model exceptions into failed rows, and keep worker BLAS
single-threaded."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from _toy_model import CHUNK_FAILURE_A, thread_report, toy_design, toy_model

from uqspline.studies.executors import WORKER_ATTR, make_executor, run_chunk


def _chunks(design: pd.DataFrame, size: int) -> list[pd.DataFrame]:
    return [design.iloc[start : start + size] for start in range(0, len(design), size)]


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"kind": "threads"}, "kind must be one of 'serial', 'processes', 'dask', got 'threads'"),
        ({"kind": "processes", "n_workers": 0}, "n_workers must be an int >= 1 or None, got 0"),
        ({"kind": "serial", "n_workers": 4}, "n_workers must be 1 or None for kind='serial', got 4"),
        ({"kind": "processes", "scheduler_address": "tcp://h:8786"}, "scheduler_address is for kind='dask'"),
        ({"kind": "dask", "n_workers": 2, "scheduler_address": "tcp://h:8786"}, "n_workers must be None"),
    ],
)
def test_make_executor_names_the_bad_argument(arguments, message):
    with pytest.raises(ValueError, match=message):
        make_executor(**arguments)


def test_serial_executor_yields_each_chunk_once_with_its_index():
    design = pd.DataFrame({"a": np.linspace(-0.4, 2.0, 10), "b": np.linspace(-1.0, 1.0, 10)})

    with make_executor("serial") as executor:
        done = list(executor.map_chunks(toy_model, _chunks(design, 4)))

    assert [index for index, _ in done] == [0, 1, 2]
    y = pd.concat([outputs["y"] for _, outputs in done], ignore_index=True)
    np.testing.assert_array_equal(y, np.sin(design["a"]) * np.exp(design["b"]))
    assert done[0][1].attrs[WORKER_ATTR].endswith(f":{__import__('os').getpid()}")


def test_a_raising_model_fails_only_the_rows_that_raise_alone_with_type_and_text():
    chunk = pd.DataFrame({"a": [0.5, CHUNK_FAILURE_A + 0.1, 1.0], "b": [0.0, 0.0, 0.0]})

    outputs = run_chunk(toy_model, chunk)

    assert outputs["status"].tolist() == ["ok", "failed", "ok"]
    assert outputs["message"][1].startswith("ValueError: a > 3.0 in this chunk [at _toy_model.py:")
    np.testing.assert_array_equal(outputs["y"][[0, 2]], np.sin([0.5, 1.0]))


def test_without_isolation_the_whole_chunk_fails_with_the_message():
    chunk = pd.DataFrame({"a": [0.5, CHUNK_FAILURE_A + 0.1], "b": [0.0, 0.0]})

    outputs = run_chunk(toy_model, chunk, isolate_failures=False)

    assert outputs["status"].tolist() == ["failed", "failed"]
    assert outputs["message"].str.startswith("ValueError: a > 3.0").all()


CONTRACT = "uqspline.studies.executors.ModelContractError: model "


@pytest.mark.parametrize(
    ("model", "expected"),
    [
        (lambda samples: samples.iloc[:0].assign(status="ok"), CONTRACT + "returned 0 rows for 1 samples"),
        (lambda samples: {"y": [1.0]}, CONTRACT + "must return a pandas.DataFrame, got dict"),
        (lambda samples: samples.assign(y=1.0), CONTRACT + "output has no 'status' column"),
    ],
)
def test_a_model_breaking_the_output_contract_gets_failed_rows(model, expected):
    outputs = run_chunk(model, pd.DataFrame({"a": [1.0, 2.0]}))

    assert outputs["status"].tolist() == ["failed", "failed"]
    assert outputs["message"].str.startswith(expected).all(), outputs["message"][0]


def test_keyboard_interrupt_is_not_turned_into_failed_rows():
    def interrupted(samples):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_chunk(interrupted, pd.DataFrame({"a": [1.0, 2.0]}))


def test_process_workers_run_chunks_with_one_blas_thread_without_fork():
    design = toy_design(40)

    with make_executor("processes", n_workers=2) as executor:
        threads = dict(executor.map_chunks(thread_report, _chunks(design, 5)))
        toy = dict(executor.map_chunks(toy_model, _chunks(design, 5)))
        assert executor.start_method in ("forkserver", "spawn")

    report = pd.concat([threads[index] for index in sorted(threads)])
    assert set(report["omp_num_threads"]) == {"1"}
    assert set(report["max_pool_threads"]) == {1.0}  # a fresh process's OpenBLAS here runs 2 (the
    # one-thread limit of the test process, conftest.py, is not inherited)
    assert sorted(toy) == list(range(8))
    expected = toy_model(design.iloc[:5])
    pd.testing.assert_frame_equal(toy[0], expected, check_exact=True)


def test_dask_executor_on_a_given_scheduler_leaves_that_cluster_running():
    from dask.distributed import Client, LocalCluster

    design = toy_design(30)
    with LocalCluster(n_workers=1, processes=True, threads_per_worker=1, dashboard_address=None) as cluster:
        with make_executor("dask", scheduler_address=cluster.scheduler_address) as executor:
            assert executor.n_workers == 1
            threads = dict(executor.map_chunks(thread_report, _chunks(design, 10)))
            done = dict(executor.map_chunks(toy_model, _chunks(design, 10)))
        with Client(cluster) as client:  # still up after the executor closed
            assert len(client.scheduler_info()["workers"]) == 1

    assert sorted(done) == [0, 1, 2]
    pd.testing.assert_frame_equal(done[2], toy_model(design.iloc[20:]), check_exact=True)
    assert set(pd.concat(threads.values())["max_pool_threads"]) == {1.0}
