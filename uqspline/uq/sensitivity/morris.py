"""Morris elementary-effects screening (SALib) on the unit hypercube of probability scores."""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence

import numpy as np
import pandas as pd

from uqspline.uq.designs import Design
from uqspline.uq.hypercube import resolve_seed
from uqspline.uq.inputs import InputSpace
from uqspline.uq.screening import (
    Model,
    check_failed_policy,
    evaluate_model,
    usable_outputs,
)
from uqspline.uq.sensitivity.base import (
    SensitivityResult,
    as_list,
    require_independent,
    salib_seed,
    unit_problem,
)

__all__ = ["morris_screening"]


def morris_screening(
    model: Model,
    space: InputSpace,
    outputs: str | Sequence[str],
    num_trajectories: int,
    num_levels: int = 4,
    seed: int | None = None,
    *,
    optimal_trajectories: int | None = None,
    num_resamples: int = 100,
    conf_level: float = 0.95,
    failed: str = "raise",
    max_failed_fraction: float = 0.05,
    censored_outputs: Sequence[str] | Mapping[str, Collection[str]] | None = None,
) -> SensitivityResult:
    """Morris elementary-effects screening (``SALib.sample.morris`` / ``SALib.analyze.morris``).

    The trajectories live on the unit hypercube of probability scores, so ``mu_star`` is in
    output units per unit of the input's CDF (a step of ``num_levels / (2 (num_levels - 1))``
    in probability), comparable across inputs of different units. A failed evaluation removes
    its whole trajectory (``failed="drop"``).

    Returns
    -------
    SensitivityResult
        ``indices[output]`` has columns ``mu, mu_star, sigma, mu_star_conf``.
    """
    from SALib.analyze import morris as morris_analyze
    from SALib.sample import morris as morris_sample

    check_failed_policy(failed)
    require_independent(space, "Morris screening")
    outputs = as_list(outputs)
    seed = resolve_seed(seed)
    problem = unit_problem(space)
    u = morris_sample.sample(
        problem, int(num_trajectories), num_levels=num_levels,
        optimal_trajectories=optimal_trajectories, seed=seed,
    )
    meta = {
        "num_trajectories": int(num_trajectories),
        "num_levels": num_levels,
        "optimal_trajectories": optimal_trajectories,
        "uncertain_names": list(space.uncertain_names),
    }
    design = Design(space.from_unit(u), "morris", seed, len(u), meta, u)
    evaluations = evaluate_model(model, design.samples)
    group = np.arange(design.n) // (space.dim + 1)
    kept = usable_outputs(evaluations, outputs, group, what="Morris screening", failed=failed,
                          max_failed_fraction=max_failed_fraction, censored_outputs=censored_outputs)
    indices, dropped = {}, {}
    for name, (screen, keep) in kept.items():
        dropped[name] = int((~keep).sum())
        si = morris_analyze.analyze(
            problem, u[keep], screen.values[keep], num_resamples=num_resamples,
            conf_level=conf_level, num_levels=num_levels, seed=salib_seed(seed),
        )
        indices[name] = pd.DataFrame(
            {k: np.asarray(si[k], dtype=float) for k in ("mu", "mu_star", "sigma", "mu_star_conf")},
            index=pd.Index(problem["names"], name="parameter"),
        )
    options = {"seed": seed, **meta, "conf_level": conf_level, "failed": failed}
    return SensitivityResult("morris", indices, design, evaluations, dropped, options)
