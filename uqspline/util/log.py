"""Stage lines: what a long run is doing, on stderr, whether or not it is a terminal.

Modules log through :mod:`logging` (``logging.getLogger(__name__)``); the command line
(:func:`configure`) sends the ``uqspline`` loggers to stderr as one line per stage with the time
since the start, e.g. ``uqspline [  12.3 s] stage 2/4: confirmation runs (3000 per level)``.
Progress bars (tqdm) are separate and appear only on a terminal.
"""
from __future__ import annotations

import logging
import sys

__all__ = ["configure", "stage"]


class _Elapsed(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        record.elapsed = f"{record.relativeCreated / 1000.0:7.1f} s"
        return super().format(record)


def configure(level: int = logging.INFO, stream=None) -> None:
    """Send the ``uqspline`` loggers to ``stream`` (default stderr), one line per message."""
    logger = logging.getLogger("uqspline")
    for handler in list(logger.handlers):
        if getattr(handler, "_uqspline", False):
            logger.removeHandler(handler)
    handler = logging.StreamHandler(stream or sys.stderr)
    handler._uqspline = True
    handler.setFormatter(_Elapsed("uqspline [%(elapsed)s] %(message)s"))
    logger.addHandler(handler)
    logger.setLevel(level)
    logger.propagate = False


def stage(logger: logging.Logger, number: int, total: int, text: str) -> None:
    """Log ``stage NUMBER/TOTAL: TEXT``."""
    logger.info("stage %d/%d: %s", number, total, text)
