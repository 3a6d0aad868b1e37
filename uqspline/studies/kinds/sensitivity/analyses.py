"""The analyses of a sensitivity or surrogate study, each refused (with its reason) rather than
computed where its estimator would be wrong.

Sobol' indices and their convergence, Morris screening and PAWN through
:mod:`uqspline.uq.sensitivity`; one polynomial chaos per output through
:mod:`uqspline.uq.surrogate`, trained on ``[design]`` and validated on a held-out design; SALib's
indices beside the polynomial chaos's. A failed evaluation is never handed to SALib or chaospy.
"""
from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from uqspline.studies.kinds.sensitivity.config import (
    CENSORED_OUTPUTS,
    CENSORING,
    StudyConfig,
    derived_seed,
)
from uqspline.studies.kinds.sensitivity.evaluations import Evaluations
from uqspline.studies.kinds.sensitivity.results import SurrogateOutcome
from uqspline.studies.store import FAILED
from uqspline.uq.designs import Design, space_design
from uqspline.uq.sensitivity import (
    CensoredOutputError,
    ModelEvaluationError,
    morris_screening,
    pawn_analysis,
    sobol_analysis,
    sobol_convergence,
)
from uqspline.uq.surrogate import PolynomialChaos, validate

__all__ = ["ZERO_INDEX", "comparison", "refusal", "run_morris", "run_pawn", "run_sobol", "run_surrogates"]

#: Indices below this count as zero when SALib's and the polynomial chaos's are compared.
ZERO_INDEX = 1e-3

#: A design, its evaluations and the mask of the rows used.
Evaluated = tuple[Design, pd.DataFrame, np.ndarray]


def refusal(analysis: str, output: str, exc: Exception) -> dict[str, str]:
    """The record of an analysis refused instead of computed."""
    return {"analysis": analysis, "output": output, "reason": f"{type(exc).__name__}: {exc}"}


def run_sobol(cfg: StudyConfig, ev: Evaluations, refused: list) -> tuple[dict, pd.DataFrame | None]:
    """Sobol' indices of each output and their convergence over the nested prefixes."""
    spec = cfg.sobol
    kw = {"failed": cfg.failed, "max_failed_fraction": cfg.max_failed_fraction,
          "num_resamples": spec.num_resamples, "conf_level": spec.conf_level}
    results, tables = {}, []
    model = ev.as_model("saltelli")
    # One output at a time, so that one refused output (constant, failed) leaves the others;
    # the design is evaluated once (the evaluator answers repeated tables from memory).
    for name in spec.outputs:
        try:
            tables.append(sobol_convergence(model, cfg.space, [name], spec.convergence_n, spec.seed, **kw))
            if spec.second_order:
                results[name] = sobol_analysis(ev.as_model("saltelli_second_order"), cfg.space, [name],
                                               spec.n_base, spec.seed, calc_second_order=True, **kw)
            else:
                results[name] = sobol_analysis(model, cfg.space, [name], spec.n_base, spec.seed, **kw)
        except ValueError as exc:
            refused.append(refusal("sobol", name, exc))
    return results, (pd.concat(tables, ignore_index=True) if tables else None)


def run_morris(cfg: StudyConfig, ev: Evaluations, refused: list) -> dict:
    """Morris screening of each output."""
    spec, results = cfg.morris, {}
    for name in spec.outputs:
        try:
            results[name] = morris_screening(
                ev.as_model("morris"), cfg.space, [name], spec.trajectories, spec.levels, spec.seed,
                conf_level=cfg.sobol.conf_level, num_resamples=cfg.sobol.num_resamples, failed=cfg.failed,
                max_failed_fraction=cfg.max_failed_fraction)
        except ValueError as exc:
            refused.append(refusal("morris", name, exc))
    return results


def run_pawn(cfg: StudyConfig, ev: Evaluations, refused: list) -> dict:
    """PAWN of each output on the ``[design]`` points (censored values as reported)."""
    results = {}
    # The [design] points when it has no options (pawn_analysis draws space_design without them).
    stage = "pawn" if cfg.design.options else "design"
    for name in cfg.pawn.outputs:
        try:
            results[name] = pawn_analysis(
                ev.as_model(stage), cfg.space, [name], cfg.design.n, cfg.design.seed, design=cfg.design.method,
                num_slides=cfg.pawn.slides, failed=cfg.failed, max_failed_fraction=cfg.max_failed_fraction,
                censored_outputs={k: CENSORING for k in CENSORED_OUTPUTS}, allow_censored=True)
        except ValueError as exc:
            refused.append(refusal("pawn", name, exc))
    return results


def _usable(results: pd.DataFrame, policy: str, what: str) -> np.ndarray:
    """Rows to use: all, or the non-failed ones under ``failed = "drop"``."""
    bad = results["status"].to_numpy() == FAILED
    if bad.any() and policy == "raise":
        msgs = list(dict.fromkeys(results.loc[bad, "message"].astype(str)))[:3]
        raise ModelEvaluationError(
            f"{int(bad.sum())} of {len(results)} evaluations of the {what} failed (first messages: {msgs}); "
            "see failures.csv. A surrogate is never fitted to them: fix the model, or set "
            "[surrogate] failed = \"drop\" (the surrogate then describes the model where it evaluates)."
        )
    return ~bad


def _off_branch_error(name: str, status: pd.Series, off: np.ndarray, censoring: tuple[str, ...]) -> CensoredOutputError:
    """Why no polynomial is fitted: training samples off the output's smooth branch."""
    counts = status[off].value_counts().to_dict()
    return CensoredOutputError(
        f"{int(off.sum())} of {len(status)} training samples of {name!r} are off its smooth branch "
        f"(statuses {counts}; [surrogate.censored_statuses] {name} = {list(censoring)}). "
        + ("The margin jumps where the couplings lock (the friction terms vanish): narrow the inputs "
           "to the slipping regime (mu T below the slip threshold) for a surrogate; P(locked) is given "
           "by the classifier and the run counts." if name != "threshold_speed_rpm" and
           "locked" in counts else "The value there is a bound, not the quantity: no polynomial "
           "is fitted through it; P(status) is given by the classifier and the run counts."))


def _fit_surrogate(cfg: StudyConfig, name: str, train: Evaluated, val: Evaluated) -> SurrogateOutcome:
    """The polynomial chaos of one output, fitted on the training design's smooth branch and
    validated on the held-out design (raises ValueError when refused)."""
    spec = cfg.surrogate
    started = time.perf_counter()
    censoring = spec.censored_statuses.get(name, ())
    (t_design, y_train, keep_t), (v_design, y_val, keep_v) = train, val
    st = y_train.loc[keep_t, "status"]
    sv = y_val.loc[keep_v, "status"]
    pce = PolynomialChaos(cfg.space, degree=spec.degree, fit_method=spec.fit_method, q=spec.q, cv=spec.cv,
                          germ=spec.germ, random_state=derived_seed(cfg.design.seed, "pce"))
    off = st.isin(censoring).to_numpy()
    if off.any():
        raise _off_branch_error(name, st, off, censoring)
    # check_smooth (inside fit) refuses failed rows and non-finite values.
    pce.fit(t_design.samples[keep_t], y_train.loc[keep_t, name].rename(name), status=st,
            censored_statuses=censoring)
    held = sv.isin(censoring).to_numpy()
    if held.any():
        raise ValueError(f"{int(held.sum())} validation samples of {name!r} are in {list(censoring)}, "
                         "off the smooth branch the surrogate was fitted to")
    stats = validate(pce, v_design.samples[keep_v], y_val.loc[keep_v, name].to_numpy(dtype=float))
    sobol = pce.sobol_indices() if cfg.space.is_independent else None
    return SurrogateOutcome(name, pce, stats, sobol, int(keep_t.sum()), int(keep_v.sum()),
                            int((~keep_t).sum() + (~keep_v).sum()), spec.target_relative_rmse, None,
                            time.perf_counter() - started)


def run_surrogates(cfg: StudyConfig, ev: Evaluations,
                   refused: list) -> tuple[dict[str, SurrogateOutcome], Evaluated, Evaluated]:
    """The polynomial chaos of each output, and the evaluated training and validation designs."""
    spec = cfg.surrogate
    d = cfg.design
    train = space_design(cfg.space, d.n, d.method, d.seed, **d.options)
    val = space_design(cfg.space, spec.validation_n, spec.validation_method, spec.seed)
    y_train = ev(train.samples, "design")
    y_val = ev(val.samples, "validation")
    trained = (train, y_train, _usable(y_train, spec.failed, "training design"))
    held_out = (val, y_val, _usable(y_val, spec.failed, "validation design"))
    outcomes: dict[str, SurrogateOutcome] = {}
    for name in spec.outputs:
        try:
            outcomes[name] = _fit_surrogate(cfg, name, trained, held_out)
        except ValueError as exc:
            refused.append(refusal("surrogate", name, exc))
            outcomes[name] = SurrogateOutcome(name, target_relative_rmse=spec.target_relative_rmse,
                                              refused=f"{type(exc).__name__}: {exc}")
    return outcomes, trained, held_out


def comparison(sobol: Mapping[str, Any], outcomes: Mapping[str, SurrogateOutcome]) -> pd.DataFrame | None:
    """SALib's S1 and ST (with CI half-widths) beside the polynomial chaos's, per output and input."""
    rows = []
    for name, s in outcomes.items():
        if s.sobol is None:
            continue
        salib = sobol[name].indices[name] if name in sobol else None
        for param, pce_row in s.sobol.iterrows():
            row = {"output": name, "parameter": param, "S1_pce": pce_row["S1"], "ST_pce": pce_row["ST"]}
            if salib is not None:
                r = salib.loc[param]
                # An index below ZERO_INDEX is zero for this comparison: SALib gives exact zeros
                # (and zero-width CIs) for an input the output does not depend on, a regression
                # leaves ~1e-5 of noise on it.
                row.update(S1_salib=r["S1"], S1_conf=r["S1_conf"], ST_salib=r["ST"], ST_conf=r["ST_conf"],
                           S1_within_ci=bool(abs(pce_row["S1"] - r["S1"]) <= r["S1_conf"] + ZERO_INDEX),
                           ST_within_ci=bool(abs(pce_row["ST"] - r["ST"]) <= r["ST_conf"] + ZERO_INDEX))
            rows.append(row)
    return pd.DataFrame(rows) if rows else None
