"""A deterministic toy model for the evaluation-machinery tests, and a CLI for subprocesses.

``toy_model`` follows the forward-function contract: y = sin(a)·exp(b) and a few other
float/bool/str outputs, with

* row failures: rows with b > 2.5 come back ``failed`` (y NaN) with a message;
* chunk failures: any row with a > 3.0 makes the *whole call* raise ``ValueError``;
* status ``locked`` for a < -0.5, ``stable_in_range`` for y < 0, else ``ok``.

``slow_toy_model`` is the same with a sleep of 20 ms per row, for the kill and concurrency
tests. Run as a script (``python _toy_model.py evaluate|put ...``) it is the body of those
subprocesses.
"""

from __future__ import annotations

import argparse
import functools
import sys
import time

import numpy as np
import pandas as pd

ROW_FAILURE_B = 2.5
CHUNK_FAILURE_A = 3.0
CONTEXT = '{"model":"toy v1"}'


def toy_model(samples: pd.DataFrame, delay_s: float = 0.0) -> pd.DataFrame:
    """y = sin(a)·exp(b) with the failure rules of the module docstring."""
    a = samples["a"].to_numpy(dtype=float)
    b = samples["b"].to_numpy(dtype=float)
    if delay_s:
        time.sleep(delay_s * len(samples))
    if np.any(a > CHUNK_FAILURE_A):
        raise ValueError(f"a > {CHUNK_FAILURE_A} in this chunk")
    y = np.sin(a) * np.exp(b)
    z = np.sqrt(a * a + b * b) / 3.0 + np.log1p(np.abs(a * b))
    status = np.where(a < -0.5, "locked", np.where(y < 0, "stable_in_range", "ok")).astype(object)
    message = np.full(len(a), "", dtype=object)
    failed = b > ROW_FAILURE_B
    status[failed] = "failed"
    message[failed] = f"b > {ROW_FAILURE_B}: toy overflow guard"
    y = np.where(failed, np.nan, y)
    return pd.DataFrame(
        {
            "y": y,
            "z": z,
            "y_positive": y > 0,
            "z_over_bound": np.where(z > 1.0, np.inf, z),
            "regime": np.where(b > 0, "high", "low"),
            "status": status,
            "message": message,
        }
    )


slow_toy_model = functools.partial(toy_model, delay_s=0.02)


def product_outputs(samples: pd.DataFrame) -> pd.DataFrame:
    """Outputs a·b and a/b, all ``ok``: the plain table the store-level tests write."""
    a = samples["a"].to_numpy(dtype=float)
    b = samples["b"].to_numpy(dtype=float)
    return pd.DataFrame({"ab": a * b, "a_over_b": a / b, "status": "ok", "message": ""})


def thread_report(samples: pd.DataFrame) -> pd.DataFrame:
    """Per row: OMP_NUM_THREADS and the largest BLAS/OpenMP pool size in the running process."""
    import os

    from threadpoolctl import threadpool_info

    pools = [pool["num_threads"] for pool in threadpool_info()] or [0]
    return pd.DataFrame(
        {
            "omp_num_threads": os.environ.get("OMP_NUM_THREADS", ""),
            "max_pool_threads": float(max(pools)),
            "pid": float(os.getpid()),
            "status": "ok",
            "message": "",
        },
        index=range(len(samples)),
    )


def toy_design(n_rows: int, seed: int = 20231181) -> pd.DataFrame:
    """``n_rows`` points with a in [-1, 3.2] and b in [-1, 3] (so both failure rules fire)."""
    rng = np.random.default_rng(seed)
    return pd.DataFrame({"a": rng.uniform(-1.0, 3.2, n_rows), "b": rng.uniform(-1.0, 3.0, n_rows)})


def _main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("mode", choices=["evaluate", "put"])
    parser.add_argument("--store", required=True)
    parser.add_argument("--start", type=int, default=0)
    parser.add_argument("--stop", type=int, default=200)
    parser.add_argument("--rows", type=int, default=200)
    parser.add_argument("--chunk", type=int, default=10)
    parser.add_argument("--delay", type=float, default=0.02)
    parser.add_argument("--executor", default="serial", choices=["serial", "processes", "dask"])
    args = parser.parse_args(argv)

    from uqspline.studies.evaluate import evaluate
    from uqspline.studies.store import EvaluationStore

    design = toy_design(args.rows).iloc[args.start : args.stop]
    model = functools.partial(toy_model, delay_s=args.delay)
    with EvaluationStore(args.store) as store:
        if args.mode == "evaluate":
            _, summary = evaluate(
                model,
                design,
                context=CONTEXT,
                store=store,
                executor=args.executor,
                chunk_size=args.chunk,
                progress=False,
            )
            print(summary, flush=True)
        else:
            # Many small transactions, so that two writers interleave.
            for start in range(0, len(design), args.chunk):
                part = design.iloc[start : start + args.chunk]
                store.put(CONTEXT, part, product_outputs(part))


if __name__ == "__main__":
    _main(sys.argv[1:])
