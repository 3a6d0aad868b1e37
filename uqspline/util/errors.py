"""The kinds of failure the command line tells apart (exit codes in ``uqspline.cli``).

* :class:`InputError` — bad input from a file or the command line; the message names the field and
  the value (exit 2; nothing has been written).
* ``OSError`` (and :class:`uqspline.studies.store.StoreError`) — the operating system refused a
  read or a write: a read-only folder, a full disk, an unreachable scheduler (exit 1, one line
  naming the path or address).
* :class:`AnalysisRefused` — a study ran, but every analysis it asked for was refused (censored,
  failed or constant outputs): its outputs say why, and the command exits 1, not 0;
* anything else is a bug (exit 1, with the traceback under ``--debug``).
"""
from __future__ import annotations

__all__ = ["AnalysisRefused", "ConnectionFailed", "InputError"]


class InputError(ValueError):
    """Bad input (a rig or study file, a parameter name or value, a command-line option)."""


class ConnectionFailed(OSError):
    """A cluster (Dask scheduler) could not be reached; the message names the address."""


class AnalysisRefused(RuntimeError):
    """Every analysis a study asked for was refused; the message says where the reasons are."""
