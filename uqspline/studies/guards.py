"""What a study may make the tool do, checked before the first file is written (``docs/security.md``).

* **Outputs stay where they belong.** A study's output folder lies inside its project (the
  nearest folder above the study file holding ``pyproject.toml`` or ``.git``, else the study's own
  folder), unless the command line names the folder; a folder that already holds files other than
  this study's outputs is refused unless ``--force``.
* **Only a trusted cluster.** A Dask scheduler address comes from the command line
  (``--scheduler``) or the environment (``UQSPLINE_DASK_SCHEDULER``), never from a study file:
  Dask unpickles what a scheduler sends, so connecting to an address from someone else's file
  could run their code. ``tcp://`` and ``tls://`` addresses are accepted; an address that does not
  answer within :data:`CONNECT_TIMEOUT_S` is one error line.
* **Designs that fit in memory.** A design whose tables would not fit in the machine's memory is
  refused with its size, before it is built.
"""
from __future__ import annotations

import json
import os
import socket
from pathlib import Path
from urllib.parse import urlsplit

from uqspline.util.errors import ConnectionFailed, InputError

__all__ = ["CONNECT_TIMEOUT_S", "SCHEDULER_ENV", "check_design_size", "check_output_folder", "check_scheduler",
           "project_root", "scheduler_from_environment"]

SCHEDULER_ENV = "UQSPLINE_DASK_SCHEDULER"
CONNECT_TIMEOUT_S = 5.0
#: Share of the machine's memory a design and its result tables may take.
MEMORY_SHARE = 0.5
#: Bytes a design cell may cost on its way through design, results, store and analysis: an upper
#: estimate (float64 frames and their copies, about 50 B per Python object of a stored record, a
#: JSON text of some 30 B), not a measurement.
BYTES_PER_CELL = 200
#: Files of an output folder that a study writes besides its kind's own (manifest, store, design).
_OWN_MARKER = "manifest.json"


def project_root(start: Path) -> Path:
    """The nearest folder at or above ``start`` holding ``pyproject.toml`` or ``.git`` (else ``start``)."""
    for folder in (start, *start.parents):
        if (folder / "pyproject.toml").is_file() or (folder / ".git").exists():
            return folder
    return start


def _inside(path: Path, folder: Path) -> bool:
    try:
        path.resolve().relative_to(folder.resolve())
    except ValueError:
        return False
    return True


def check_output_folder(output_dir: Path, study_path: Path, study_name: str, *, given_on_command_line: bool = False,
                        force: bool = False) -> None:
    """Refuse an output folder outside the study's project (unless named on the command line) and a
    non-empty folder that is not this study's own output (unless ``force``)."""
    root = project_root(study_path.resolve().parent)
    if not given_on_command_line and not _inside(output_dir, root):
        raise InputError(f"{study_path}: study.output: {output_dir} lies outside the project {root}; a study file "
                         "writes only inside its project (name another folder with --output)")
    if output_dir.exists() and not output_dir.is_dir():
        raise InputError(f"{study_path}: study.output: {output_dir} exists and is not a folder")
    if force or not output_dir.is_dir() or not any(output_dir.iterdir()):
        return
    if _written_by(output_dir) != study_name:
        raise InputError(f"{study_path}: study.output: {output_dir} already holds files that are not the outputs of "
                         f"study {study_name!r}; choose an empty folder or pass --force")


def _written_by(folder: Path) -> str | None:
    """The study whose manifest is in ``folder``, if any."""
    try:
        manifest = json.loads((folder / _OWN_MARKER).read_text())
    except (OSError, ValueError):
        return None
    study = manifest.get("study") if isinstance(manifest, dict) else None
    return study.get("name") if isinstance(study, dict) else None


def scheduler_from_environment() -> str | None:
    """The scheduler address of ``UQSPLINE_DASK_SCHEDULER`` (None when unset or empty)."""
    value = os.environ.get(SCHEDULER_ENV, "").strip()
    return value or None


def check_scheduler(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """``address`` is ``tcp://host:port`` or ``tls://host:port`` and something listens there.

    Raises :class:`InputError` for a malformed address and :class:`ConnectionFailed` when the host
    does not accept a connection within ``timeout_s``.
    """
    parts = urlsplit(address)
    if parts.scheme not in ("tcp", "tls") or not parts.hostname:
        raise InputError(f"--scheduler must be tcp://host:port or tls://host:port, got {address!r}")
    try:
        port = parts.port or 8786
    except ValueError:
        raise InputError(f"--scheduler has an invalid port: {address!r}") from None
    try:
        with socket.create_connection((parts.hostname, port), timeout=timeout_s):
            pass
    except OSError as exc:
        reason = "no answer" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise ConnectionFailed(f"Dask scheduler {address}: {reason} (within {timeout_s:g} s)") from None


def _available_memory_bytes() -> int:
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30


def check_design_size(rows: int, columns: int, where: str) -> None:
    """Refuse a design of ``rows`` × ``columns`` whose tables would take more than half the memory.

    Raises ``ValueError`` naming ``where`` (a study-file key), the size and the limit.
    """
    limit = MEMORY_SHARE * _available_memory_bytes()
    need = float(rows) * max(columns, 1) * BYTES_PER_CELL
    if need > limit:
        max_rows = int(limit / (max(columns, 1) * BYTES_PER_CELL))
        raise ValueError(f"{where}: a design of {rows:,} rows × {columns} columns needs about {need / 2**30:,.1f} GiB, "
                         f"more than half this machine's memory ({limit / 2**30:,.1f} GiB); at most about "
                         f"{max_rows:,} rows")
