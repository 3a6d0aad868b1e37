"""The blocks of a sensitivity or surrogate study as ``uqspline status`` counts them: one per
design the analyses evaluate (the stage names of :mod:`.analyses`), with its planned size from
the study file; the store's record of a run that has started a block gives its done and failed
counts (:func:`uqspline.studies.runner.study_status`)."""
from __future__ import annotations

from typing import Any

from uqspline.studies.kinds.sensitivity.config import study_config

__all__ = ["status_blocks"]


def status_blocks(study: Any) -> list[tuple[str, dict[str, int]]]:
    """(stage, {"planned": rows}) per design of the study, in the order they run."""
    cfg = study_config(study)
    d = len(cfg.space.uncertain_names)
    blocks: list[tuple[str, dict[str, int]]] = []
    if cfg.sobol is not None:
        blocks.append(("saltelli", {"planned": cfg.sobol.n_base * (d + 2)}))
        if cfg.sobol.second_order:
            blocks.append(("saltelli_second_order", {"planned": cfg.sobol.n_base * (2 * d + 2)}))
    if cfg.morris is not None:
        blocks.append(("morris", {"planned": cfg.morris.trajectories * (d + 1)}))
    if cfg.pawn is not None or cfg.surrogate is not None:
        blocks.append(("pawn" if cfg.pawn is not None and cfg.design.options else "design",
                       {"planned": int(cfg.design.n)}))
        if cfg.pawn is not None and cfg.design.options and cfg.surrogate is not None:
            blocks.append(("design", {"planned": int(cfg.design.n)}))
    if cfg.surrogate is not None:
        blocks.append(("validation", {"planned": int(cfg.surrogate.validation_n)}))
    return blocks
