"""PAWN, a given-data, CDF-based sensitivity index (SALib), and the sampling-noise level of its
Kolmogorov-Smirnov statistics."""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from uqspline.uq.designs import Design, space_design
from uqspline.uq.hypercube import resolve_seed
from uqspline.uq.inputs import InputSpace
from uqspline.uq.screening import (
    Model,
    check_failed_policy,
    evaluate_model,
    usable_outputs,
)
from uqspline.uq.sensitivity.base import SensitivityResult, as_list

__all__ = ["pawn_analysis", "pawn_noise_level"]


def _given_data(
    model: Model, space: InputSpace, outputs: list[str], n: int, seed: int, design: str, *,
    failed: str, max_failed_fraction: float, censored_outputs: Any, allow_censored: bool,
) -> tuple[Design, pd.DataFrame, np.ndarray, dict, dict[str, Any]]:
    """A space-filling design evaluated once, its input values, each output's usable rows and
    SALib's problem over the sampled ranges."""
    plan = space_design(space, n, method=design, seed=seed)
    evaluations = evaluate_model(model, plan.samples)
    x = plan.samples.loc[:, space.uncertain_names].to_numpy(dtype=float)
    kept = usable_outputs(evaluations, outputs, np.arange(plan.n), what="PAWN analysis", failed=failed,
                          max_failed_fraction=max_failed_fraction, censored_outputs=censored_outputs,
                          allow_censored=allow_censored)
    problem = {
        "num_vars": space.dim,
        "names": list(space.uncertain_names),
        "bounds": [[float(x[:, j].min()), float(x[:, j].max())] for j in range(space.dim)],
    }
    return plan, evaluations, x, kept, problem


def pawn_analysis(
    model: Model,
    space: InputSpace,
    outputs: str | Sequence[str],
    n: int,
    seed: int | None = None,
    *,
    design: str = "lhs",
    num_slides: int = 10,
    failed: str = "raise",
    max_failed_fraction: float = 0.05,
    censored_outputs: Sequence[str] | Mapping[str, Collection[str]] | None = None,
    allow_censored: bool = False,
) -> SensitivityResult:
    """PAWN (Pianosi & Wagener 2015, 2018), ``SALib.analyze.pawn``: Kolmogorov-Smirnov distance
    between the unconditional output CDF and the CDFs conditional on ``num_slides`` slices of
    each input. CDF-based, so a step or a point mass (a censored value reported as the bound,
    with ``allow_censored=True``) is handled as it is. A failed evaluation removes its row
    (``failed="drop"``).

    Returns
    -------
    SensitivityResult
        ``indices[output]`` has columns ``minimum, mean, median, maximum, CV`` of the KS
        statistics over the slices (``median`` is the usual PAWN index).
    """
    from SALib.analyze import pawn as pawn_analyze

    check_failed_policy(failed)
    outputs = as_list(outputs)
    seed = resolve_seed(seed)
    plan, evaluations, x, kept, problem = _given_data(
        model, space, outputs, n, seed, design, failed=failed, max_failed_fraction=max_failed_fraction,
        censored_outputs=censored_outputs, allow_censored=allow_censored,
    )
    indices, dropped = {}, {}
    for name, (screen, keep) in kept.items():
        dropped[name] = int((~keep).sum())
        # PAWN is deterministic; SALib would reseed numpy's global state if given a seed.
        si = pawn_analyze.analyze(problem, x[keep], screen.values[keep], S=num_slides)
        indices[name] = pd.DataFrame(
            {k: np.asarray(si[k], dtype=float) for k in ("minimum", "mean", "median", "maximum", "CV")},
            index=pd.Index(problem["names"], name="parameter"),
        )
    options = {"seed": seed, "n": n, "design": design, "num_slides": num_slides,
               "failed": failed, "allow_censored": allow_censored}
    return SensitivityResult("pawn", indices, plan, evaluations, dropped, options)


def pawn_noise_level(n: int, slides: int, conf_level: float = 0.95) -> float:
    """Asymptotic two-sample KS critical value between one of ``slides`` equal slices of ``n``
    points and the whole sample: c(α) √(1/m + 1/n), m = n / slides, c(0.05) = 1.358 (the
    slice is part of the sample, so this is a rough, slightly conservative level)."""
    c = math.sqrt(-0.5 * math.log((1 - conf_level) / 2))
    return c * math.sqrt(slides / n + 1 / n)
