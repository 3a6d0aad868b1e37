"""Where model evaluations run: in this process, in local worker processes, or on Dask.

An executor maps a model over a list of sample chunks and yields ``(chunk_index, outputs)``
*as chunks complete* (not in order), so the caller can store each chunk as soon as it arrives.
Every chunk runs through :func:`run_chunk`, which turns a model exception into ``failed`` rows
instead of stopping the batch. Only the machinery failing (a worker process killed, a lost
Dask worker) raises out of :meth:`map_chunks`; chunks already yielded stay valid.

Kinds
-----
``serial``
    The calling process, chunk after chunk. No start-up cost; the reference for the others.
``processes``
    A :class:`concurrent.futures.ProcessPoolExecutor` using the ``forkserver`` start method
    (``spawn`` where there is none). Never ``fork``: forking a process whose BLAS or Dask has
    started threads can deadlock the child. Like ``spawn``, ``forkserver`` re-imports the main
    module in each worker, so a script must guard its entry point with
    ``if __name__ == "__main__":`` and the model must be importable (a module-level function or a
    :func:`functools.partial` of one). Each worker limits BLAS/OpenMP to one thread
    (``OMP_NUM_THREADS=1`` and friends, plus :mod:`threadpoolctl` when it is installed, for
    libraries already loaded when the worker starts): ``n_workers`` processes each running a
    multi-threaded BLAS would oversubscribe the cores.
``dask``
    :class:`dask.distributed.Client` on ``scheduler_address`` (``tcp://host:8786``), or on a
    :class:`~dask.distributed.LocalCluster` of ``n_workers`` single-threaded worker processes
    that the executor starts and closes. Dask's nanny already sets ``OMP_NUM_THREADS=1`` etc. in
    local workers (config ``distributed.nanny.pre-spawn-environ``); on a remote cluster the
    thread settings are the cluster's business. The model is scattered to the workers once per
    :meth:`map_chunks` call.

Examples
--------
>>> import pandas as pd
>>> def double(samples):
...     return pd.DataFrame({"y": 2 * samples["x"], "status": "ok", "message": ""})
>>> chunks = [pd.DataFrame({"x": [1.0, 2.0]}), pd.DataFrame({"x": [3.0]})]
>>> with make_executor("serial") as executor:
...     done = dict(executor.map_chunks(double, chunks))
>>> done[1]["y"].tolist()
[6.0]
"""

from __future__ import annotations

import multiprocessing
import os
import socket
import time
import traceback
import uuid
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import TYPE_CHECKING, Any, Protocol

# Only the standard library at import time: a process worker imports this module (for its
# initializer) before any task, so the thread limits below are set before NumPy loads its BLAS
# -- unless the main script imported NumPy already, which is what threadpoolctl is for.
if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "ChunkExecutor",
    "SerialExecutor",
    "ProcessExecutor",
    "DaskExecutor",
    "ModelContractError",
    "make_executor",
    "run_chunk",
    "KINDS",
]

KINDS = ("serial", "processes", "dask")
#: DataFrame.attrs entry that carries "host:pid" of the process that ran a chunk.
WORKER_ATTR = "uqspline_worker"
_THREAD_VARIABLES = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)

Model = Callable[["pd.DataFrame"], "pd.DataFrame"]


class ModelContractError(Exception):
    """The model returned something other than one output row (with ``status``) per sample."""


# --------------------------------------------------------------------------------------------
# Running one chunk (in whichever process the executor chose)
# --------------------------------------------------------------------------------------------
def _describe(error: BaseException) -> str:
    """``module.Type: text [at file:line in function]`` of an exception, on one line."""
    kind = type(error)
    name = kind.__qualname__ if kind.__module__ == "builtins" else f"{kind.__module__}.{kind.__qualname__}"
    text = " ".join(str(error).split())
    frames = traceback.extract_tb(error.__traceback__)
    where = f" [at {os.path.basename(frames[-1].filename)}:{frames[-1].lineno} in {frames[-1].name}]" if frames else ""
    return f"{name}: {text}{where}"


def _failed_rows(n_rows: int, message: str) -> pd.DataFrame:
    import pandas as pd

    return pd.DataFrame({"status": ["failed"] * n_rows, "message": [message] * n_rows})


def _call_model(model: Model, chunk: pd.DataFrame) -> pd.DataFrame:
    from uqspline.uq.screening import output_problem

    outputs = model(chunk)
    problem = output_problem(outputs, len(chunk))
    if problem is not None:
        raise ModelContractError(problem)
    outputs = outputs.reset_index(drop=True)  # also a new object: the attrs set below are ours
    if "message" not in outputs.columns:
        outputs["message"] = ""
    return outputs


def run_chunk(model: Model, chunk: pd.DataFrame, *, isolate_failures: bool = True) -> pd.DataFrame:
    """Evaluate ``model`` on one chunk; exceptions become ``failed`` rows, never escape.

    If the model raises for the chunk (or breaks the output contract) and
    ``isolate_failures`` is True, each row is retried alone, so only the rows that fail by
    themselves are marked ``failed`` and a row's result does not depend on which rows shared
    its chunk. Each failed row's ``message`` is ``"Type: text [at file:line in function]"``.
    ``KeyboardInterrupt`` and other non-``Exception`` errors propagate.

    Returns
    -------
    pandas.DataFrame
        One row per sample, in order, with ``attrs["uqspline_worker"] = "host:pid"``.
    """
    import pandas as pd

    try:
        outputs = _call_model(model, chunk)
    except Exception as error:
        if not isolate_failures or len(chunk) <= 1:
            outputs = _failed_rows(len(chunk), _describe(error))
        else:
            rows = []
            for position in range(len(chunk)):
                try:
                    rows.append(_call_model(model, chunk.iloc[[position]]))
                except Exception as row_error:
                    rows.append(_failed_rows(1, _describe(row_error)))
            outputs = pd.concat(rows, ignore_index=True, sort=False)
    outputs.attrs = {WORKER_ATTR: f"{socket.gethostname()}:{os.getpid()}"}
    return outputs


# --------------------------------------------------------------------------------------------
# Executors
# --------------------------------------------------------------------------------------------
class ChunkExecutor(Protocol):
    """What :func:`uqspline.studies.evaluate.evaluate` needs from an executor."""

    kind: str

    @property
    def n_workers(self) -> int: ...

    def map_chunks(
        self, model: Model, chunks: Sequence[pd.DataFrame]
    ) -> Iterator[tuple[int, pd.DataFrame]]: ...

    def close(self) -> None: ...


class _ContextManager:
    def __enter__(self) -> Any:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError


class SerialExecutor(_ContextManager):
    """Run the chunks one after the other in the calling process (yielded in order)."""

    kind = "serial"
    n_workers = 1

    def map_chunks(
        self, model: Model, chunks: Sequence[pd.DataFrame]
    ) -> Iterator[tuple[int, pd.DataFrame]]:
        for index, chunk in enumerate(chunks):
            yield index, run_chunk(model, chunk)

    def close(self) -> None:
        """Nothing to release."""

    def __repr__(self) -> str:
        return "SerialExecutor()"


def _exit_with(parent_pid: int, poll_s: float = 0.5) -> None:
    """End this worker when the process that started the pool is gone.

    ``kill -9`` of the main process gives its workers no signal: without this they (and the
    forkserver) would run on as orphans. A daemon thread checks every ``poll_s`` seconds; on
    Linux the kernel is also asked to kill the worker with its parent (``PR_SET_PDEATHSIG``).
    """
    import ctypes
    import threading

    try:  # Linux: SIGKILL when the parent (the forkserver) dies
        ctypes.CDLL(None, use_errno=True).prctl(1, 9)  # PR_SET_PDEATHSIG = 1, SIGKILL = 9
    except (OSError, AttributeError):
        pass

    def watch() -> None:
        while True:
            time.sleep(poll_s)
            try:
                os.kill(parent_pid, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:
                pass

    threading.Thread(target=watch, name="uqspline-parent-watch", daemon=True).start()


def _start_worker(parent_pid: int) -> None:
    """Initializer of each process worker: one BLAS/OpenMP thread, and an end with the parent."""
    _exit_with(parent_pid)
    _limit_worker_threads()


def _limit_worker_threads() -> None:
    """One BLAS/OpenMP thread per worker."""
    for variable in _THREAD_VARIABLES:
        os.environ[variable] = "1"
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # optional: the variables above cover libraries loaded from now on
        return
    threadpool_limits(limits=1)


def _start_method() -> str:
    return "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"


class ProcessExecutor(_ContextManager):
    """Run chunks in a pool of ``n_workers`` local processes (see the module docstring).

    Workers start on first use and are reused by later :meth:`map_chunks` calls until
    :meth:`close`.
    """

    kind = "processes"

    def __init__(self, n_workers: int | None = None) -> None:
        self._n_workers = _checked_workers(n_workers) or os.cpu_count() or 1
        self.start_method = _start_method()
        self._pool = ProcessPoolExecutor(
            max_workers=self._n_workers,
            mp_context=multiprocessing.get_context(self.start_method),
            initializer=_start_worker,
            initargs=(os.getpid(),),
        )

    @property
    def n_workers(self) -> int:
        return self._n_workers

    def map_chunks(
        self, model: Model, chunks: Sequence[pd.DataFrame]
    ) -> Iterator[tuple[int, pd.DataFrame]]:
        futures: dict[Future[Any], int] = {
            self._pool.submit(run_chunk, model, chunk): index for index, chunk in enumerate(chunks)
        }
        pending = set(futures)
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                # Sorted so that chunks finishing together are yielded in a fixed order.
                for future in sorted(done, key=futures.__getitem__):
                    yield futures[future], future.result()
        finally:
            # Reached on normal exit, on an error, on Ctrl-C and when the caller stops early.
            for future in pending:
                future.cancel()

    def close(self) -> None:
        """Cancel what has not started, wait for running chunks, stop the workers."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __repr__(self) -> str:
        return f"ProcessExecutor(n_workers={self._n_workers}, start_method={self.start_method!r})"


class DaskExecutor(_ContextManager):
    """Run chunks on a Dask cluster: remote at ``scheduler_address`` or a private LocalCluster."""

    kind = "dask"

    def __init__(self, n_workers: int | None = None, scheduler_address: str | None = None) -> None:
        from dask.distributed import Client, LocalCluster

        self._cluster = None
        if scheduler_address is not None:
            self._client = Client(scheduler_address)
        else:
            self._cluster = LocalCluster(
                n_workers=_checked_workers(n_workers) or os.cpu_count() or 1,
                processes=True,
                threads_per_worker=1,
                dashboard_address=None,
            )
            try:
                self._client = Client(self._cluster)
            except BaseException:
                self._cluster.close()
                raise
        self.scheduler_address = self._client.scheduler.address

    @property
    def client(self) -> Any:
        """The :class:`dask.distributed.Client` (for inspection; closed by :meth:`close`)."""
        return self._client

    @property
    def n_workers(self) -> int:
        """Worker threads the scheduler knows of now (at least 1)."""
        workers = self._client.scheduler_info().get("workers", {})
        return max(1, sum(int(worker.get("nthreads", 1)) for worker in workers.values()))

    def map_chunks(
        self, model: Model, chunks: Sequence[pd.DataFrame]
    ) -> Iterator[tuple[int, pd.DataFrame]]:
        from dask.distributed import as_completed

        batch = uuid.uuid4().hex
        # One copy of the model (a rig can be large) per worker instead of one per task.
        model_future = self._client.scatter(model, broadcast=True, hash=False)
        futures = [
            self._client.submit(run_chunk, model_future, chunk, key=f"uqspline-chunk-{batch}-{index}", pure=False)
            for index, chunk in enumerate(chunks)
        ]
        index_of = {future.key: index for index, future in enumerate(futures)}
        try:
            for future in as_completed(futures):
                outputs = future.result()
                index = index_of[future.key]
                future.release()
                yield index, outputs
        finally:
            self._client.cancel([future for future in futures if not future.done()])
            model_future.release()

    def close(self) -> None:
        """Close the client, and the LocalCluster if this executor started it."""
        try:
            self._client.close()
        finally:
            if self._cluster is not None:
                self._cluster.close()

    def __repr__(self) -> str:
        where = "LocalCluster" if self._cluster is not None else "remote"
        return f"DaskExecutor({where} at {self.scheduler_address!r})"


def _checked_workers(n_workers: int | None) -> int | None:
    if n_workers is None:
        return None
    if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
        raise ValueError(f"n_workers must be an int >= 1 or None, got {n_workers!r}")
    return n_workers


def make_executor(
    kind: str = "serial", n_workers: int | None = None, scheduler_address: str | None = None
) -> SerialExecutor | ProcessExecutor | DaskExecutor:
    """Create an executor; close it with ``.close()`` or use it as a context manager.

    Parameters
    ----------
    kind : {'serial', 'processes', 'dask'}
        See the module docstring.
    n_workers : int, optional
        Worker processes for ``processes`` and a Dask LocalCluster; default ``os.cpu_count()``.
        Must be None (or 1 for ``serial``) otherwise: a remote cluster has its own size.
    scheduler_address : str, optional
        ``dask`` only: connect to this scheduler (``tcp://host:port``) instead of starting a
        LocalCluster.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {', '.join(map(repr, KINDS))}, got {kind!r}")
    _checked_workers(n_workers)
    if scheduler_address is not None:
        if kind != "dask":
            raise ValueError(f"scheduler_address is for kind='dask' only, got kind={kind!r}")
        if not isinstance(scheduler_address, str) or not scheduler_address.strip():
            raise ValueError(f"scheduler_address must be a non-empty str, got {scheduler_address!r}")
        if n_workers is not None:
            raise ValueError(
                f"n_workers must be None with a scheduler_address (the cluster has its own workers), got {n_workers!r}"
            )
    if kind == "serial":
        if n_workers not in (None, 1):
            raise ValueError(f"n_workers must be 1 or None for kind='serial', got {n_workers!r}")
        return SerialExecutor()
    if kind == "processes":
        return ProcessExecutor(n_workers)
    return DaskExecutor(n_workers, scheduler_address)
