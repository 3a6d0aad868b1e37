"""What the SALib wrappers share: their results, the unit-hypercube problem, the seeds."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from uqspline.uq.designs import Design
from uqspline.uq.inputs import InputSpace

__all__ = ["MorrisResult", "SensitivityResult", "SobolResult", "as_list", "require_independent", "salib_seed",
           "unit_problem"]


@dataclass(frozen=True, eq=False)
class SensitivityResult:
    """Indices per output, the design and the evaluations behind them.

    Attributes
    ----------
    method : str
        ``sobol``, ``morris`` or ``pawn``.
    indices : dict of str -> DataFrame
        One table per output, indexed by parameter name.
    design : Design
    evaluations : DataFrame
        The model output, one row per design row.
    dropped : dict of str -> int
        Evaluations dropped per output (``failed='drop'``).
    options : dict
        The analysis options (seed, N, conf_level, ...), for a manifest.
    """

    method: str
    indices: Mapping[str, pd.DataFrame]
    design: Design
    evaluations: pd.DataFrame
    dropped: Mapping[str, int] = field(default_factory=dict)
    options: Mapping[str, Any] = field(default_factory=dict)

    def to_frame(self) -> pd.DataFrame:
        """One tidy table: ``output``, ``parameter`` and the index columns."""
        frames = []
        for out, table in self.indices.items():
            t = table.copy()
            t.insert(0, "parameter", t.index)
            t.insert(0, "output", out)
            frames.append(t.reset_index(drop=True))
        return pd.concat(frames, ignore_index=True)

    def to_dict(self) -> dict[str, Any]:
        """Manifest entry (indices as records, design without its rows)."""
        return {
            "method": self.method,
            "options": dict(self.options),
            "design": self.design.to_dict(),
            "dropped": dict(self.dropped),
            "indices": self.to_frame().to_dict(orient="records"),
        }


@dataclass(frozen=True, eq=False)
class SobolResult(SensitivityResult):
    """Sobol' indices; ``second_order`` holds, per output, a table (``parameter_1``,
    ``parameter_2``, ``S2``, ``S2_conf``) when ``calc_second_order`` was set."""

    second_order: Mapping[str, pd.DataFrame] | None = None


MorrisResult = SensitivityResult


def unit_problem(space: InputSpace) -> dict[str, Any]:
    """SALib's problem on the unit hypercube of the space's independent scores."""
    if space.dim == 0:
        raise ValueError("the space has no uncertain parameter: nothing to analyse")
    return {
        "num_vars": space.dim,
        "names": list(space.uncertain_names),
        "bounds": [[0.0, 1.0]] * space.dim,
    }


def require_independent(space: InputSpace, what: str) -> None:
    """Refuse a correlated space for a method that assumes independent inputs."""
    if not space.is_independent:
        raise ValueError(
            f"{what} assumes independent inputs, but the space has a correlation: its indices "
            "would be those of the decorrelated scores, not of the parameters. Use "
            "pawn_analysis (a given-data method) or drop the correlation."
        )


def salib_seed(seed: int) -> int:
    """The seed given to SALib's bootstrap, derived from the design's ``seed``."""
    # SALib's bootstrap treats seed 0 as "no seed" (``if seed:``) and falls back to numpy's
    # global state: derive a non-zero seed so every bootstrap is reproducible.
    return int(np.random.SeedSequence([seed, 1]).generate_state(1)[0]) | 1


def as_list(outputs: str | Sequence[str]) -> list[str]:
    """``outputs`` as a non-empty list of names."""
    if isinstance(outputs, str):
        return [outputs]
    outputs = list(outputs)
    if not outputs:
        raise ValueError("outputs must name at least one output column")
    return outputs

