"""Sobol' indices by Saltelli sampling (SALib), and their convergence over nested designs.

``SALib.sample.sobol.sample`` draws ``N (D + 2)`` points (``N (2D + 2)`` with second-order
indices) from a scrambled Sobol' sequence on the unit hypercube; ``SALib.analyze.sobol.analyze``
gives the first-order (Saltelli 2010), total (Jansen) and second-order indices with bootstrap
confidence half-widths. A failed evaluation removes its whole Saltelli group (``failed="drop"``),
so the layout SALib expects is kept with a smaller N.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from typing import TYPE_CHECKING, Any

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
    SobolResult,
    as_list,
    require_independent,
    salib_seed,
    unit_problem,
)

if TYPE_CHECKING:
    import matplotlib.figure

__all__ = ["plot_convergence", "sobol_analysis", "sobol_convergence"]


def _saltelli_design(
    space: InputSpace, n_base: int, seed: int, calc_second_order: bool, scramble: bool
) -> Design:
    from SALib.sample import sobol as sobol_sample

    if isinstance(n_base, bool) or not isinstance(n_base, (int, np.integer)) or n_base < 2:
        raise ValueError(f"n_base must be an integer >= 2, got {n_base!r}")
    problem = unit_problem(space)
    u = sobol_sample.sample(
        problem, int(n_base), calc_second_order=calc_second_order, scramble=scramble, seed=seed
    )
    meta = {
        "n_base": int(n_base),
        "calc_second_order": calc_second_order,
        "scramble": scramble,
        "uncertain_names": list(space.uncertain_names),
    }
    return Design(space.from_unit(u), "saltelli", seed, len(u), meta, u)


def _sobol_indices(
    problem: dict[str, Any],
    y: np.ndarray,
    names: list[str],
    calc_second_order: bool,
    num_resamples: int,
    conf_level: float,
    seed: int,
) -> tuple[pd.DataFrame, pd.DataFrame | None]:
    from SALib.analyze import sobol as sobol_analyze

    si = sobol_analyze.analyze(
        problem,
        y,
        calc_second_order=calc_second_order,
        num_resamples=num_resamples,
        conf_level=conf_level,
        print_to_console=False,
        seed=salib_seed(seed),
    )
    table = pd.DataFrame(
        {k: np.asarray(si[k]) for k in ("S1", "S1_conf", "ST", "ST_conf")},
        index=pd.Index(names, name="parameter"),
    )
    second = None
    if calc_second_order:
        rows = [
            {
                "parameter_1": names[i],
                "parameter_2": names[j],
                "S2": float(si["S2"][i, j]),
                "S2_conf": float(si["S2_conf"][i, j]),
            }
            for i in range(len(names))
            for j in range(i + 1, len(names))
        ]
        second = pd.DataFrame(rows)
    return table, second


def _saltelli_groups(
    model: Model, space: InputSpace, outputs: list[str], n_base: int, seed: int, calc_second_order: bool,
    scramble: bool, *, failed: str, max_failed_fraction: float, censored_outputs: Any,
) -> tuple[Design, pd.DataFrame, np.ndarray, dict]:
    """The Saltelli design evaluated once, its group of each row and each output's usable rows."""
    design = _saltelli_design(space, n_base, seed, calc_second_order, scramble)
    evaluations = evaluate_model(model, design.samples)
    step = 2 * space.dim + 2 if calc_second_order else space.dim + 2
    group = np.arange(design.n) // step
    kept = usable_outputs(evaluations, outputs, group, what="Sobol' analysis", failed=failed,
                          max_failed_fraction=max_failed_fraction, censored_outputs=censored_outputs)
    return design, evaluations, group, kept


def sobol_analysis(
    model: Model,
    space: InputSpace,
    outputs: str | Sequence[str],
    n_base: int,
    seed: int | None = None,
    *,
    calc_second_order: bool = False,
    num_resamples: int = 100,
    conf_level: float = 0.95,
    scramble: bool = True,
    failed: str = "raise",
    max_failed_fraction: float = 0.05,
    censored_outputs: Sequence[str] | Mapping[str, Collection[str]] | None = None,
) -> SobolResult:
    """First-order, total (and second-order) Sobol' indices by Saltelli sampling.

    ``SALib.sample.sobol.sample`` draws ``n_base * (D + 2)`` (or ``(2D + 2)``) points on the unit
    hypercube from a scrambled Sobol' sequence; they are mapped by ``space.from_unit`` and
    evaluated once; ``SALib.analyze.sobol.analyze`` gives the indices (Saltelli 2010 first
    order, Jansen total) and bootstrap confidence half-widths ``*_conf`` at ``conf_level``.

    Parameters
    ----------
    n_base : int
        Base sample size N, ideally a power of 2.
    failed : {"raise", "drop"}
        See :mod:`uqspline.uq.sensitivity`: ``drop`` removes whole Saltelli groups.
    censored_outputs : list or mapping, optional
        Outputs censored where the status is ``stable_in_range``/``locked`` (list) or in given
        statuses (mapping); such an output with censored rows is refused.

    Returns
    -------
    SobolResult
        ``indices[output]`` has columns ``S1, S1_conf, ST, ST_conf`` (conf = half-width).

    Raises
    ------
    ModelEvaluationError, CensoredOutputError
        See :mod:`uqspline.uq.sensitivity`.
    """
    check_failed_policy(failed)
    require_independent(space, "Sobol' analysis")
    outputs = as_list(outputs)
    seed = resolve_seed(seed)
    design, evaluations, _, kept = _saltelli_groups(
        model, space, outputs, n_base, seed, calc_second_order, scramble, failed=failed,
        max_failed_fraction=max_failed_fraction, censored_outputs=censored_outputs)
    problem = unit_problem(space)
    indices, seconds, dropped = {}, {}, {}
    for name, (screen, keep) in kept.items():
        dropped[name] = int((~keep).sum())
        # Groups are contiguous blocks of ``step`` rows in SALib's layout, so keeping whole
        # groups keeps the layout that analyze() expects, with a smaller N.
        indices[name], seconds[name] = _sobol_indices(
            problem, screen.values[keep], problem["names"], calc_second_order, num_resamples, conf_level, seed)
    options = {"seed": seed, "n_base": int(n_base), "calc_second_order": calc_second_order,
               "num_resamples": num_resamples, "conf_level": conf_level, "failed": failed}
    return SobolResult("sobol", indices, design, evaluations, dropped, options,
                       seconds if calc_second_order else None)


def sobol_convergence(
    model: Model,
    space: InputSpace,
    outputs: str | Sequence[str],
    n_values: Sequence[int] = (64, 128, 256, 512, 1024, 2048),
    seed: int | None = None,
    *,
    num_resamples: int = 100,
    conf_level: float = 0.95,
    failed: str = "raise",
    max_failed_fraction: float = 0.05,
    censored_outputs: Sequence[str] | Mapping[str, Collection[str]] | None = None,
) -> pd.DataFrame:
    """Sobol' indices and their CI half-widths over increasing base sample sizes.

    One Saltelli design of ``max(n_values)`` base points is evaluated once; each N is analysed
    on its first N groups, which are exactly the Saltelli design of size N with the same seed
    (the scrambled Sobol' base sequence is nested). Powers of 2 keep every prefix balanced.

    Returns
    -------
    DataFrame
        Columns ``output, parameter, n_base, n_evaluations, S1, S1_conf, ST, ST_conf``.
    """
    check_failed_policy(failed)
    require_independent(space, "Sobol' analysis")
    outputs = as_list(outputs)
    n_values = sorted({int(n) for n in n_values})
    if not n_values or n_values[0] < 2:
        raise ValueError(f"n_values must be integers >= 2, got {n_values}")
    seed = resolve_seed(seed)
    _, _, group, kept = _saltelli_groups(
        model, space, outputs, n_values[-1], seed, False, True, failed=failed,
        max_failed_fraction=max_failed_fraction, censored_outputs=censored_outputs)
    problem = unit_problem(space)
    rows = []
    for name, (screen, keep) in kept.items():
        for n in n_values:
            rows_n = keep & (group < n)
            table, _ = _sobol_indices(
                problem, screen.values[rows_n], problem["names"], False, num_resamples, conf_level, seed)
            t = table.reset_index()
            t.insert(0, "output", name)
            t.insert(2, "n_base", n)
            t.insert(3, "n_evaluations", int(rows_n.sum()))
            rows.append(t)
    return pd.concat(rows, ignore_index=True)


def plot_convergence(
    table: pd.DataFrame, indices: Sequence[str] = ("S1", "ST")
) -> matplotlib.figure.Figure:
    """Indices against the base sample size, with their CI half-widths as error bars.

    One row of axes per output of ``table`` (from :func:`sobol_convergence`), one column per
    index kind, one line per parameter; log-2 horizontal axis.
    """
    import matplotlib.pyplot as plt

    outputs = list(dict.fromkeys(table["output"]))
    fig, axes = plt.subplots(
        len(outputs), len(indices), figsize=(4.5 * len(indices), 3.2 * len(outputs)),
        squeeze=False, sharex=True,
    )
    for r, out in enumerate(outputs):
        sub = table[table["output"] == out]
        for c, idx in enumerate(indices):
            ax = axes[r, c]
            for param, g in sub.groupby("parameter", sort=False):
                ax.errorbar(g["n_base"], g[idx], yerr=g[f"{idx}_conf"], marker="o", ms=3,
                            capsize=2, label=str(param))
            ax.set_xscale("log", base=2)
            ax.set_title(f"{out}: {idx}")
            ax.set_ylabel(idx)
            ax.axhline(0.0, color="0.7", lw=0.8)
            if r == len(outputs) - 1:
                ax.set_xlabel("base sample size N")
    axes[0, -1].legend(fontsize="small", loc="best")
    fig.tight_layout()
    return fig
