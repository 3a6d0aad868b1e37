"""BLAS threading for the small dense eigenproblems of the model.

The state matrices are small (18×18 reduced, ~100×100 full): OpenBLAS's threads cost far more
than they save there (a 100×100 complex ``eigvals`` takes 7 ms on one thread and 50 ms on two on
the 2-core reference machine). The model's entry points therefore run with one BLAS thread;
parallelism comes from processes (``uqspline.studies.executors``). The limit is scoped to the call
(threadpoolctl context) and restored on return.
"""
from __future__ import annotations

import functools

from threadpoolctl import threadpool_limits


def single_blas_thread(func):
    """Run ``func`` with one BLAS thread (see the module docstring)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with threadpool_limits(limits=1, user_api="blas"):
            return func(*args, **kwargs)

    return wrapper
