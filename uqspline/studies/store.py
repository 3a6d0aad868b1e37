"""An embedded, exact, crash-safe store of model evaluations (one SQLite file per study).

Each evaluation is one row keyed by ``SHA-256(context, parameter vector)``:

* ``context`` is a string the caller builds from everything other than the parameters that
  decides the outputs -- the model version, the rig's content after overrides (including the
  model-form options), the analysis settings. :func:`canonical_json` turns such a description
  into a stable string. Change any of it and every key changes, so a stale result can never be
  reused.
* the parameter vector is canonicalised before hashing: columns sorted by name, each value
  tagged by kind and numbers written with :meth:`float.hex`, so the key is exact (``0.1 + 0.2``
  and ``0.3`` are different points; ``2`` and ``2.0`` are the same point; ``-0.0`` is not ``0.0``).

Outputs are stored as JSON text. Python writes floats with ``repr``, which reads back to the
same float64, so a reused result is bit-identical to a freshly computed one. ``inf`` is stored
(as the JSON extension ``Infinity``); ``NaN`` is accepted only in rows whose status is
``failed`` (stored as ``null``). A missing value in any other row is refused with
:class:`ValueError`: SALib and chaospy would silently turn it into a number.

Concurrency: the file is in WAL mode with a busy timeout, every write is one ``BEGIN IMMEDIATE``
transaction, and a key is written with ``INSERT ... ON CONFLICT DO ...`` so two processes
writing overlapping designs can neither corrupt the file nor duplicate a row. A stored
``failed`` row may be replaced by a later non-failed result for the same key (a retry); a
non-failed result is never overwritten. The store must live on a local file system (WAL needs
shared memory); do not pickle it to workers: only the client process writes it.

Examples
--------
>>> import pandas as pd, tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "study.sqlite"
>>> samples = pd.DataFrame({"mu": [0.1, 0.2]})
>>> outputs = pd.DataFrame({"y": [1.5, 2.5], "status": ["ok", "ok"], "message": ["", ""]})
>>> with EvaluationStore(path) as store:
...     _ = store.put("model v1", samples, outputs)
...     found, missing = store.lookup("model v1", pd.DataFrame({"mu": [0.2, 0.3]}))
>>> found["y"].tolist()[0], missing.tolist()
(2.5, [False, True])
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import json
import os
import socket
import sqlite3
import time
import types
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uqspline.studies.records import (FAILED, MESSAGE_COLUMN, STATUS_COLUMN, STATUSES, canonical_json, context_hash,
                                      decode_record, encode_outputs, evaluation_keys, evaluation_rows, output_records,
                                      record_problem, records_to_frame)

__all__ = [
    "STATUSES",
    "FAILED",
    "EvaluationStore",
    "StoreCounts",
    "StoreError",
    "canonical_json",
    "context_hash",
    "evaluation_keys",
    "evaluation_rows",
    "output_records",
    "records_to_frame",
    "record_problem",
]

SCHEMA_VERSION = "1"
# SQLite's default limit on bound parameters is 32766 since 3.32; stay far below it.
_LOOKUP_BATCH = 500

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (
    name  TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS contexts (
    context_hash TEXT PRIMARY KEY,
    context      TEXT NOT NULL,
    created_utc  TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS evaluations (
    key          TEXT PRIMARY KEY,
    context_hash TEXT NOT NULL,
    parameters   TEXT NOT NULL,
    outputs      TEXT NOT NULL,
    status       TEXT NOT NULL,
    message      TEXT NOT NULL,
    created_utc  TEXT NOT NULL,
    worker       TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS evaluations_by_context ON evaluations (context_hash, status);
CREATE TABLE IF NOT EXISTS blocks (
    context_hash TEXT NOT NULL,
    block        TEXT NOT NULL,
    key          TEXT NOT NULL,
    UNIQUE (context_hash, block, key)
);
"""

# A stored failure may be upgraded by a later success (a retry of a transient failure); a
# success is final. Everything else about a conflicting key is ignored, so no row is duplicated.
_UPSERT = """
INSERT INTO evaluations
    (key, context_hash, parameters, outputs, status, message, created_utc, worker)
VALUES (?, ?, ?, ?, ?, ?, ?, ?)
ON CONFLICT (key) DO UPDATE SET
    outputs = excluded.outputs, status = excluded.status, message = excluded.message,
    created_utc = excluded.created_utc, worker = excluded.worker
WHERE evaluations.status = 'failed' AND excluded.status <> 'failed'
"""


def _now_utc() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="microseconds")


def _this_process() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


# --------------------------------------------------------------------------------------------
# The store
# --------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class StoreCounts:
    """How many evaluations of one context the store holds.

    Attributes
    ----------
    done : int
        Rows whose status is not ``failed``.
    failed : int
        Rows whose status is ``failed``.
    by_status : Mapping[str, int]
        Rows per status value.
    """

    done: int
    failed: int
    by_status: Mapping[str, int]

    @property
    def total(self) -> int:
        return self.done + self.failed


class EvaluationStore:
    """A SQLite file of evaluations, shared safely by several processes.

    Parameters
    ----------
    path : str or os.PathLike
        The store file (created with its tables if absent); its folder must exist and be on a
        local file system.
    timeout_s : float, default 60.0
        How long a writer waits for another process's transaction (SQLite ``busy_timeout``).

    Notes
    -----
    ``synchronous=NORMAL`` in WAL mode: a committed transaction survives the process being
    killed; only a power cut may lose the last few commits, never corrupt the file.
    """

    def __init__(self, path: str | os.PathLike[str], *, timeout_s: float = 60.0, read_only: bool = False) -> None:
        if not timeout_s > 0:
            raise ValueError(f"timeout_s must be > 0, got {timeout_s!r}")
        self.path = Path(path)
        self.read_only = read_only
        if not self.path.parent.is_dir():
            raise FileNotFoundError(f"folder of store path does not exist: {str(self.path.parent)!r}")
        if read_only:
            self._connection = _read_only_connection(self.path, timeout_s)
            return
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                self._open(timeout_s)
                return
            except sqlite3.OperationalError as exc:
                # Two processes opening a new store at once: SQLite can refuse the second one's
                # switch to WAL at once ("database is locked") instead of waiting for the busy
                # timeout; the switch is idempotent, so try again until the timeout.
                if "locked" not in str(exc) or time.monotonic() > deadline:
                    raise StoreError(f"evaluation store {self.path}: {exc}") from exc
                time.sleep(0.05)
            except sqlite3.Error as exc:
                raise StoreError(f"evaluation store {self.path}: {exc}") from exc

    def _open(self, timeout_s: float) -> None:
        # isolation_level=None: no implicit transactions; every write below says BEGIN IMMEDIATE
        # itself, which takes the write lock up front (waiting up to busy_timeout) instead of
        # failing half-way through on a lock upgrade.
        self._connection = sqlite3.connect(self.path, timeout=timeout_s, isolation_level=None)
        try:
            self._connection.execute(f"PRAGMA busy_timeout = {int(timeout_s * 1000)}")
            mode = self._connection.execute("PRAGMA journal_mode = WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                raise RuntimeError(
                    f"could not put the store {str(self.path)!r} in WAL mode (got {mode!r}); "
                    "use a file on a local file system"
                )
            self._connection.execute("PRAGMA synchronous = NORMAL")
            with self._transaction():
                for statement in _SCHEMA.split(";"):
                    if statement.strip():
                        self._connection.execute(statement)
                self._connection.execute(
                    "INSERT OR IGNORE INTO meta (name, value) VALUES ('schema_version', ?)",
                    (SCHEMA_VERSION,),
                )
            version = self._connection.execute(
                "SELECT value FROM meta WHERE name = 'schema_version'"
            ).fetchone()[0]
            if version != SCHEMA_VERSION:
                raise ValueError(
                    f"store {str(self.path)!r} has schema_version {version!r}, "
                    f"this uqspline reads {SCHEMA_VERSION!r}"
                )
        except BaseException:
            self._connection.close()
            raise

    # -- plumbing ------------------------------------------------------------------------------
    def _transaction(self) -> _Transaction:
        return _Transaction(self._connection)

    @contextlib.contextmanager
    def _named_errors(self) -> Iterator[None]:
        """An SQLite failure (disk full, read-only file, I/O error) as a :class:`StoreError`
        naming the file."""
        try:
            yield
        except sqlite3.Error as exc:
            raise StoreError(f"evaluation store {self.path}: {exc}") from exc

    def __enter__(self) -> EvaluationStore:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the connection (idempotent)."""
        self._connection.close()

    def __reduce__(self) -> Any:
        raise TypeError(
            "EvaluationStore cannot be pickled: only the client process writes the store "
            "(workers return results to it); pass the path instead"
        )

    def __repr__(self) -> str:
        return f"EvaluationStore({str(self.path)!r})"

    # -- record level (used by uqspline.studies.evaluate) ----------------------------------------------
    def fetch(
        self, keys: Iterable[str], *, include_failed: bool = True
    ) -> dict[str, dict[str, Any]]:
        """Stored output records by key, for the keys that are present.

        With ``include_failed=False`` rows whose status is ``failed`` count as absent.
        """
        keys = list(dict.fromkeys(keys))
        found: dict[str, dict[str, Any]] = {}
        with self._named_errors():
            self._fetch_into(found, keys, include_failed)
        return found

    def _fetch_into(self, found: dict[str, dict[str, Any]], keys: list[str], include_failed: bool) -> None:
        for start in range(0, len(keys), _LOOKUP_BATCH):
            batch = keys[start : start + _LOOKUP_BATCH]
            placeholders = ",".join("?" * len(batch))
            rows = self._connection.execute(
                f"SELECT key, outputs, status, message FROM evaluations WHERE key IN ({placeholders})",
                batch,
            )
            for key, outputs, status, message in rows:
                if include_failed or status != FAILED:
                    found[key] = decode_record(outputs, status, message)

    def put_records(
        self,
        context: str,
        keys: Sequence[str],
        parameters: Sequence[str],
        records: Sequence[Mapping[str, Any]],
        *,
        worker: str = "",
    ) -> int:
        """Store records in one transaction; return how many rows were inserted or upgraded.

        ``parameters`` are the JSON texts from the same canonicalisation as ``keys``. Raises
        :class:`ValueError` (and stores nothing) if any record fails :func:`record_problem`.
        """
        if not len(keys) == len(parameters) == len(records):
            raise ValueError(
                f"keys, parameters and records must have equal lengths, got "
                f"{len(keys)}, {len(parameters)}, {len(records)}"
            )
        for row, record in enumerate(records):
            problem = record_problem(record)
            if problem is not None:
                raise ValueError(f"refusing to store row {row}: {problem}")
        digest = context_hash(context)
        created = _now_utc()
        worker = worker or _this_process()
        rows = [
            (key, digest, parameter, encode_outputs(record), record[STATUS_COLUMN],
             record.get(MESSAGE_COLUMN) or "", created, worker)
            for key, parameter, record in zip(keys, parameters, records)
        ]
        with self._named_errors(), self._transaction():
            self._connection.execute(
                "INSERT OR IGNORE INTO contexts (context_hash, context, created_utc) VALUES (?, ?, ?)",
                (digest, context, created),
            )
            # rowcount of executemany is the sum over rows; a conflict that is ignored adds 0.
            changed = self._connection.executemany(_UPSERT, rows).rowcount
        return int(changed)

    # -- table level ---------------------------------------------------------------------------
    def lookup(
        self, context: str, samples: pd.DataFrame, *, include_failed: bool = True
    ) -> tuple[pd.DataFrame, np.ndarray]:
        """What the store already knows about the rows of ``samples``.

        Returns
        -------
        found : pandas.DataFrame
            Output columns aligned with ``samples`` (same index and order); rows that are
            stored are filled (and NaN-free unless failed), the others are missing.
        missing : numpy.ndarray of bool
            True for rows of ``samples`` that are not stored.
        """
        keys = evaluation_keys(context, samples)
        known = self.fetch(keys, include_failed=include_failed)
        missing = np.array([key not in known for key in keys], dtype=bool)
        found = records_to_frame([known.get(key, {}) for key in keys], index=samples.index)
        return found, missing

    def put(
        self, context: str, samples: pd.DataFrame, outputs: pd.DataFrame, *, worker: str = ""
    ) -> int:
        """Store the outputs of ``samples`` (row by row, same order) in one transaction.

        Returns the number of rows inserted (or failed rows upgraded); rows already stored are
        left alone. Raises :class:`ValueError` if a non-failed row has a missing value.
        """
        if not isinstance(outputs, pd.DataFrame):
            raise TypeError(f"outputs must be a pandas.DataFrame, got {type(outputs).__name__}")
        if len(outputs) != len(samples):
            raise ValueError(
                f"outputs must have one row per sample, got {len(outputs)} for {len(samples)}"
            )
        keys, parameters = evaluation_rows(context, samples)
        return self.put_records(context, keys, parameters, output_records(outputs), worker=worker)

    def counts(self, context: str) -> StoreCounts:
        """Numbers of stored rows of ``context``: done (not failed), failed, and per status."""
        rows = self._connection.execute(
            "SELECT status, COUNT(*) FROM evaluations WHERE context_hash = ? GROUP BY status",
            (context_hash(context),),
        ).fetchall()
        by_status = {status: int(count) for status, count in sorted(rows)}
        failed = by_status.get(FAILED, 0)
        return StoreCounts(
            done=sum(by_status.values()) - failed,
            failed=failed,
            by_status=types.MappingProxyType(by_status),
        )

    def table(self, context: str) -> pd.DataFrame:
        """Every stored row of ``context`` in insertion order: parameters, outputs, status,
        message, then ``key``, ``created_utc`` and ``worker``."""
        rows = self._connection.execute(
            "SELECT key, parameters, outputs, status, message, created_utc, worker "
            "FROM evaluations WHERE context_hash = ? ORDER BY rowid",
            (context_hash(context),),
        ).fetchall()
        parameters = pd.DataFrame([json.loads(row[1]) for row in rows])
        outputs = records_to_frame([decode_record(row[2], row[3], row[4]) for row in rows])
        provenance = pd.DataFrame(
            {name: [row[i] for row in rows] for i, name in ((0, "key"), (5, "created_utc"), (6, "worker"))}
        )
        return pd.concat([parameters, outputs, provenance], axis=1)


    # -- blocks: which evaluations a study planned together (uqspline status) --------------------
    def record_block(self, context: str, block: str, keys: Iterable[str]) -> None:
        """Note that ``keys`` belong to the block ``block`` of ``context`` (a design block, stage
        or variant of a study), so that :meth:`block_counts` can count them before they are done."""
        h = context_hash(context)
        with self._named_errors(), self._transaction():
            self._connection.executemany("INSERT OR IGNORE INTO blocks (context_hash, block, key) VALUES (?, ?, ?)",
                                         ((h, str(block), k) for k in dict.fromkeys(keys)))

    def clear_blocks(self, context: str) -> None:
        """Forget the blocks of ``context`` (a new run of the study records its own)."""
        with self._named_errors(), self._transaction():
            self._connection.execute("DELETE FROM blocks WHERE context_hash = ?", (context_hash(context),))

    def block_counts(self, context: str) -> list[dict[str, Any]]:
        """Per recorded block of ``context``, in the order first recorded: ``block``, ``planned``
        (distinct evaluations), ``done``, ``failed`` and ``remaining``; [] for a store written
        before blocks were recorded."""
        has_table = self._connection.execute(
            "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'blocks'").fetchone()
        if not has_table:
            return []
        rows = self._connection.execute(
            "SELECT b.block, COUNT(*), SUM(e.status IS NOT NULL AND e.status <> ?), SUM(e.status = ?) "
            "FROM blocks b LEFT JOIN evaluations e ON e.key = b.key WHERE b.context_hash = ? "
            "GROUP BY b.block ORDER BY MIN(b.rowid)", (FAILED, FAILED, context_hash(context))).fetchall()
        return [{"block": b, "planned": int(n), "done": int(d or 0), "failed": int(f or 0),
                 "remaining": int(n) - int(d or 0) - int(f or 0)} for b, n, d, f in rows]


class StoreError(OSError):
    """The store file cannot be opened, read or written; the message names the file and the cause."""


def _read_only_connection(path: Path, timeout_s: float) -> sqlite3.Connection:
    """A connection that never writes: ``mode=ro``, or ``immutable=1`` where the folder is read-only
    (a WAL database needs its shared-memory file, which a read-only folder cannot hold; nothing can
    be writing the store there)."""
    if not path.is_file():
        raise StoreError(f"evaluation store {path}: no such file")
    uri = path.resolve().as_uri()
    last: sqlite3.Error | None = None
    for options in ("mode=ro", "mode=ro&immutable=1"):
        try:
            connection = sqlite3.connect(f"{uri}?{options}", uri=True, timeout=timeout_s, isolation_level=None)
            connection.execute("SELECT value FROM meta WHERE name = 'schema_version'").fetchone()
            return connection
        except sqlite3.Error as exc:
            last = exc
    raise StoreError(f"evaluation store {path}: {last}") from last


class _Transaction:
    """``BEGIN IMMEDIATE`` ... ``COMMIT``, rolled back on any exception (Ctrl-C included)."""

    def __init__(self, connection: sqlite3.Connection) -> None:
        self._connection = connection

    def __enter__(self) -> None:
        self._connection.execute("BEGIN IMMEDIATE")

    def __exit__(self, exc_type: object, *rest: object) -> None:
        if exc_type is None:
            self._connection.execute("COMMIT")
        elif self._connection.in_transaction:
            self._connection.execute("ROLLBACK")
