"""Atomic file writes: a reader sees the old file or the new one, never half of either.

Every writer here writes to a temporary file in the *same folder* as the target (so the final
rename never crosses a file system), flushes and fsyncs it, then moves it over the target with
:func:`os.replace`, which POSIX and Windows make atomic. If anything fails before the rename,
the temporary file is removed and the target is left as it was.

Examples
--------
>>> import pathlib, tempfile
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> written = atomic_write_text(folder / "note.txt", "threshold speed in rad/s")
>>> (folder / "note.txt").read_text()
'threshold speed in rad/s'
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

__all__ = [
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_write_json",
    "atomic_write_dataframe",
    "remove_stale_temporaries",
    "spreadsheet_safe",
]

_PARQUET_SUFFIXES = (".parquet", ".pq")
_CSV_SUFFIXES = {".csv": None, ".csv.gz": "gzip"}


def _default_file_mode() -> int:
    """Permissions a plain ``open(path, 'w')`` would give (``0o666`` minus the umask).

    ``mkstemp`` creates files ``0o600``; without this every result file would be private.
    The umask is read from ``/proc`` where possible because setting it to read it back is a
    process-wide side effect.
    """
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except OSError:
        pass
    return 0o644


@contextlib.contextmanager
def _replace_on_success(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; move it over ``path`` only if the block succeeds."""
    target = Path(path)
    if target.name == "":
        raise ValueError(f"path must name a file, got {str(path)!r}")
    folder = target.parent
    if not folder.is_dir():
        raise FileNotFoundError(f"folder of path does not exist: {str(folder)!r}")
    # The writer's PID in the name: a later run can tell debris of a killed write
    # (remove_stale_temporaries) from the file a live process is writing.
    descriptor, temporary_name = tempfile.mkstemp(
        dir=folder, prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp"
    )
    os.close(descriptor)
    temporary = Path(temporary_name)
    try:
        yield temporary
        mode = target.stat().st_mode & 0o7777 if target.exists() else _default_file_mode()
        os.chmod(temporary, mode)
        # fsync before the rename: otherwise a power cut can leave the *new* name pointing at
        # an empty file on some file systems.
        with open(temporary, "rb+") as written:
            os.fsync(written.fileno())
        os.replace(temporary, target)
    except BaseException as exc:
        # BaseException on purpose: Ctrl-C in the middle of a write must not leave debris either.
        with contextlib.suppress(FileNotFoundError):
            temporary.unlink()
        if isinstance(exc, OSError) and exc.filename is None:  # e.g. a full disk: say which file
            raise OSError(exc.errno, exc.strerror or str(exc), str(target)) from exc
        raise
    _fsync_folder(folder)


def _fsync_folder(folder: Path) -> None:
    """Make the rename itself durable (POSIX); a no-op where folders cannot be opened."""
    try:
        descriptor = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(descriptor)
    except OSError:
        pass
    finally:
        os.close(descriptor)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def remove_stale_temporaries(folder: str | os.PathLike[str]) -> list[Path]:
    """Remove the temporary files that writes killed in ``folder`` (and below) left (``.NAME.PID.XXXX.tmp``
    whose process is gone); the files of live writers stay. Returns what was removed."""
    removed = []
    folder = Path(folder)
    if not folder.is_dir():
        return removed
    for candidate in folder.rglob(".*.tmp"):
        parts = candidate.name.rsplit(".", 3)  # [".NAME", PID, random, "tmp"]
        if len(parts) != 4 or not parts[1].isdigit() or _alive(int(parts[1])):
            continue
        with contextlib.suppress(FileNotFoundError):
            candidate.unlink()
            removed.append(candidate)
    return removed


_FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


def _runs_as_formula(value: Any) -> bool:
    if not isinstance(value, str) or not value.startswith(_FORMULA_STARTS):
        return False
    try:
        float(value)  # "-0.31" is a number to a spreadsheet too
    except ValueError:
        return True
    return False


def spreadsheet_safe(df: Any) -> Any:
    """``df`` with every text cell that a spreadsheet would run as a formula (one starting with
    ``=``, ``+``, ``-``, ``@``, a tab or a carriage return, and is not a number) prefixed with
    ``'``; numbers are left as they are. Returns ``df`` itself when no cell needs it."""
    import pandas as pd

    text_columns = [c for c in df.columns if df[c].dtype == object or pd.api.types.is_string_dtype(df[c].dtype)]
    changed = {}
    for column in text_columns:
        values = df[column]
        risky = values.map(_runs_as_formula)
        if risky.any():
            changed[column] = values.where(~risky, "'" + values.astype(str))
    if not changed:
        return df
    out = df.copy()
    for column, values in changed.items():
        out[column] = values
    return out


def _write_with(path: str | os.PathLike[str], writer: Callable[[Path], None]) -> Path:
    with _replace_on_success(path) as temporary:
        writer(temporary)
    return Path(path)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically and return ``path`` as a :class:`~pathlib.Path`.

    Parameters
    ----------
    path : str or os.PathLike
        Target file; its folder must exist. An existing file is replaced.
    data : bytes-like
        The complete new content.
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise TypeError(f"data must be bytes-like, got {type(data).__name__}")

    def write(temporary: Path) -> None:
        with open(temporary, "wb") as stream:
            stream.write(data)

    return _write_with(path, write)


def atomic_write_text(
    path: str | os.PathLike[str], data: str, *, encoding: str = "utf-8"
) -> Path:
    """Write the string ``data`` to ``path`` atomically (UTF-8 by default, ``\\n`` kept as is)."""
    if not isinstance(data, str):
        raise TypeError(f"data must be str, got {type(data).__name__}")

    def write(temporary: Path) -> None:
        with open(temporary, "w", encoding=encoding, newline="") as stream:
            stream.write(data)

    return _write_with(path, write)


def atomic_write_json(
    obj: Any,
    path: str | os.PathLike[str],
    *,
    indent: int | None = 2,
    sort_keys: bool = False,
    allow_nan: bool = False,
) -> Path:
    """Serialise ``obj`` as JSON and write it to ``path`` atomically.

    ``allow_nan`` is False by default: ``NaN``/``Infinity`` are not JSON, and files written
    here are read by other tools. Floats are written with ``repr``, which round-trips float64.
    """
    text = json.dumps(obj, indent=indent, sort_keys=sort_keys, allow_nan=allow_nan)
    return atomic_write_text(path, text + "\n")


def atomic_write_dataframe(df: Any, path: str | os.PathLike[str], *, index: bool = False) -> Path:
    """Write a :class:`pandas.DataFrame` atomically, as Parquet or CSV chosen by the suffix.

    Parameters
    ----------
    df : pandas.DataFrame
        The table to write.
    path : str or os.PathLike
        ``*.parquet`` / ``*.pq`` (pyarrow engine), ``*.csv`` or ``*.csv.gz``.
    index : bool, default False
        Whether to write the row index as well.

    Notes
    -----
    CSV floats are written with pandas' default formatting, which is ``repr`` and therefore
    round-trips float64 exactly; Parquet stores the binary values. Text cells of a CSV that a
    spreadsheet would run as a formula are written with a leading ``'`` (:func:`spreadsheet_safe`).
    """
    import pandas as pd  # local: keeps this module importable without pandas for bytes/text

    if not isinstance(df, pd.DataFrame):
        raise TypeError(f"df must be a pandas.DataFrame, got {type(df).__name__}")
    name = Path(path).name.lower()
    if name.endswith(_PARQUET_SUFFIXES):

        def write(temporary: Path) -> None:
            df.to_parquet(temporary, engine="pyarrow", index=index)

    else:
        compression = next(
            (codec for suffix, codec in _CSV_SUFFIXES.items() if name.endswith(suffix)), False
        )
        if compression is False:
            raise ValueError(
                "path must end in .parquet, .pq, .csv or .csv.gz, got " f"{str(path)!r}"
            )

        safe = spreadsheet_safe(df)

        def write(temporary: Path) -> None:
            safe.to_csv(temporary, index=index, compression=compression)

    return _write_with(path, write)
