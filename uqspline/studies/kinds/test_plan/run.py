"""Running a test-plan study: the structural check, the estimators, the plan, the campaign, the files.

Stages (each timed in ``test_plan.json``): the full-model structural check of the calibrated
parameters over the candidate conditions (a parameter that enters no outcome is frozen in the
surrogate and reported as not identifiable); the knowledge (posterior draws, or prior draws, with
the friction curve beside them) and the pool of the estimators; the other model form's
full-model thresholds; the ranking of every candidate; the greedy plan; the linear-Gaussian
check; the simulated campaign; then the tables, figures and the report. Every forward run goes
through the study's evaluation store (:meth:`StudyRun.evaluate`): a rerun reuses them.
"""
from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from uqspline.physics.lubrication import FULL_LUBRICATION_FLOW_L_PER_MIN
from uqspline.studies.kinds.test_plan.config import PlanConfig, read_plan_config
from uqspline.studies.kinds.test_plan.write import write_outputs
from uqspline.uq.calibration import MODEL_PARAMETERS, prior_draws
from uqspline.uq.test_design import (AlternativeForm, Headline, Knowledge, SurrogateTestModel, build_pool,
                                     campaign_design, campaign_outcomes, campaign_posteriors, campaign_summary,
                                     conditions_of, data_log_density, greedy_plan, headline_table, headline_values,
                                     knowledge_from_draws, linear_gaussian_check, paired_difference, pairs, rank_tests,
                                     slipping_samples,
                                     structural_design, structural_effects, tabulated_predictions, thresholds_of)

if TYPE_CHECKING:
    from uqspline.studies.runner import StudyRun

__all__ = ["Results", "run"]

log = logging.getLogger(__name__)


@dataclass
class _Context:
    """What every stage reads: the resolved study, the runner, the clock."""

    cfg: PlanConfig
    run: "StudyRun"
    timings: dict[str, float] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def table(self) -> Mapping[str, Any]:
        return self.cfg.table

    @property
    def seed(self) -> int:
        return int(self.cfg.table["seed"])

    def say(self, text: str) -> None:
        """A stage line (stderr through logging, as every kind)."""
        log.info(text)

    def forward(self, rows: pd.DataFrame, label: str, amplitude_law: str | None = None) -> np.ndarray:
        """Thresholds (r/min) of (draw, condition) rows through the evaluation store."""
        s = self.cfg.sources
        keep, samples = slipping_samples(rows, s.constants, FULL_LUBRICATION_FLOW_L_PER_MIN, amplitude_law)
        self.counts[f"{label}_forward_runs"] = int(len(samples))
        if len(samples) == 0:
            return thresholds_of(keep, pd.DataFrame({"status": [], "censored": [], "threshold_speed_rpm": []}),
                                 s.constants, s.surrogate.speed_limit_rpm)
        result = self.run.evaluate(samples, description=f"{self.run.study.name}: {label}", block=label)
        return thresholds_of(keep, result.results, s.constants, s.surrogate.speed_limit_rpm)


@dataclass(frozen=True, eq=False)
class Results:
    """Everything a test-plan study computed (the tables written by :mod:`.write`)."""

    cfg: PlanConfig
    knowledge: Knowledge
    ranking: pd.DataFrame
    plan: pd.DataFrame
    structure: pd.DataFrame
    headlines: pd.DataFrame
    check: pd.DataFrame
    campaign: pd.DataFrame | None
    campaign_summary: pd.DataFrame | None
    frozen: Mapping[str, float]
    pool_size: int
    paired: Mapping[str, float]
    timings: Mapping[str, float]
    counts: Mapping[str, int]


def _timed(ctx: _Context, name: str, func, *args, **kwargs):
    started = time.perf_counter()
    out = func(*args, **kwargs)
    ctx.timings[f"{name}_s"] = time.perf_counter() - started
    return out


def _knowledge(ctx: _Context, model: SurrogateTestModel) -> Knowledge:
    """The knowledge draws: the posterior's, or draws of the priors, with the friction curve."""
    s = ctx.cfg.sources
    density = data_log_density(s.priors, s.data, model)
    if s.knowledge == "posterior":
        return knowledge_from_draws(s.idata, density, f"the calibration posterior {s.posterior_path.name} (run {s.run})",
                                    ctx.cfg.friction_curve, seed=ctx.seed)
    draws = prior_draws(s.priors, int(ctx.table["prior_draws"]), ctx.seed)
    return knowledge_from_draws(draws, density, "the priors", ctx.cfg.friction_curve, seed=ctx.seed)


def _structural(ctx: _Context, knowledge: Knowledge) -> tuple[pd.DataFrame, dict[str, float]]:
    """The full-model structural check (:func:`structural_effects`) and the parameters to freeze;
    beside each, the surrogate's own largest change over the same pairs (what freezing removes)."""
    s = ctx.cfg.sources
    conditions, _ = conditions_of(ctx.cfg.tests)
    design = structural_design(knowledge.draws, conditions, MODEL_PARAMETERS,
                               n_base=int(ctx.table["structural_base_draws"]), seed=ctx.seed)
    thresholds = ctx.forward(design, "structural_check")
    args = (s.constants, s.locking_sd_log, FULL_LUBRICATION_FLOW_L_PER_MIN, float(ctx.table["identifiability_tolerance_rpm"]))
    effects = structural_effects(design, thresholds, *args)
    raw = SurrogateTestModel(s.surrogate, s.constants, s.locking_sd_log)
    sur = np.empty(len(design))
    for c, sub in design.groupby("condition"):
        test = {**conditions.iloc[int(c)].to_dict(), "measurement_sd_rpm": 1.0}
        sur[sub.index] = raw.predict({k: sub[k].to_numpy() for k in knowledge.draws.columns}, test).threshold_rpm
    surrogate_effects = structural_effects(design, sur, *args).set_index("parameter")
    effects["surrogate_max_threshold_change_rpm"] = effects["parameter"].map(
        surrogate_effects["max_threshold_change_rpm"])
    frozen = {p: float(np.median(knowledge.draws[p])) for p in effects.loc[effects.verdict == "not identifiable",
                                                                            "parameter"]}
    return effects, frozen


def _headlines(ctx: _Context, pool, model: SurrogateTestModel) -> list[Headline]:
    out = []
    cols = pool.knowledge.columns()
    for name, h in ctx.cfg.headlines.items():
        point = {"torque_Nm": h["torque_Nm"], "spline_oil_flow_L_per_min": h["spline_oil_flow_L_per_min"],
                 "sfd_supply_pressure_Pa": h["sfd_supply_pressure_Pa"], "measurement_sd_rpm": 1.0}
        values = headline_values(model.predict(cols, point), h["quantity"], float(h.get("mcos_rpm", 0.0)),
                                 model.limit_rpm)
        out.append(Headline(name, h["quantity"], values, h.get("quantile")))
    return out


def _alternative(ctx: _Context, model: SurrogateTestModel) -> tuple[AlternativeForm | None, int]:
    """The other model form: full-model thresholds at its posterior draws and every condition."""
    if ctx.cfg.alternative is None:
        return None, 0
    law, path, idata, _ = ctx.cfg.alternative
    s = ctx.cfg.sources
    draws = knowledge_from_draws(idata, lambda theta: 0.0, path.name, ctx.cfg.friction_curve, seed=ctx.seed + 7)
    draws = draws.subsample(int(ctx.table["alternative"]["draws"]), ctx.seed + 8).draws
    conditions, test_condition = conditions_of(ctx.cfg.tests)
    thresholds = ctx.forward(pairs(draws, conditions), f"alternative_{law}", amplitude_law=law)
    table = thresholds.reshape(len(draws), len(conditions))
    predictions = tabulated_predictions(draws, table, ctx.cfg.tests, test_condition, s.constants, s.locking_sd_log,
                                        FULL_LUBRICATION_FLOW_L_PER_MIN)
    return AlternativeForm.with_seed(law, predictions, ctx.seed + 9), len(draws)


def _campaign(ctx: _Context, knowledge: Knowledge, model: SurrogateTestModel, plan: pd.DataFrame):
    """The simulated campaign (:mod:`uqspline.uq.test_design.campaign`), or (None, None)."""
    c = ctx.table.get("campaign") or {}
    reps, k = int(c.get("replications", 0)), len(ctx.cfg.reference)
    if reps == 0 or k == 0:
        return None, None
    pool = knowledge.subsample(int(c.get("importance_draws") or knowledge.n), ctx.seed + 11)
    truths, design = campaign_design(pool, plan["test"].to_list()[:k], ctx.cfg.reference, ctx.cfg.eligible, reps,
                                     ctx.seed + 12)
    conditions, test_condition = conditions_of(ctx.cfg.tests)
    rows = pairs(truths, conditions, design["replication"].to_numpy(), test_condition[design["test"].to_numpy()])
    thresholds = ctx.forward(rows, "campaign_truths")
    s = ctx.cfg.sources
    outcomes = campaign_outcomes(design, truths, thresholds, ctx.cfg.tests, s.constants,
                                 locking_sd_log=s.locking_sd_log, full_flow_L_per_min=FULL_LUBRICATION_FLOW_L_PER_MIN,
                                 limit_rpm=model.limit_rpm, seed=ctx.seed + 13,
                                 locking_observed=bool(ctx.table["locking_observed"]))
    results = campaign_posteriors(design, outcomes, truths, pool, model, ctx.cfg.tests,
                                  bool(ctx.table["locking_observed"]))
    return results, campaign_summary(results)


def _estimate(ctx: _Context, knowledge: Knowledge, model: SurrogateTestModel, frozen: Mapping[str, float]):
    """The pool, the ranking of every candidate and the greedy plan."""
    t = ctx.table
    pool = _timed(ctx, "pool", build_pool, knowledge, model, ctx.cfg.tests.to_dict("records"),
                  n_draws=int(t["draws"]), slots=ctx.cfg.steps, seed=ctx.seed, n_nuisance=int(t["nuisance_draws"]),
                  locking_observed=bool(t["locking_observed"]))
    alternative, n_alt = _timed(ctx, "alternative", _alternative, ctx, model)
    ctx.counts["alternative_draws"] = n_alt
    headlines = _headlines(ctx, pool, model)
    # a marginal EIG for each model parameter that enters the outcome (the joint EIG
    # covers the discrepancy sd too)
    marginal = [p for p in MODEL_PARAMETERS if p not in frozen]
    ctx.say(f"{ctx.run.study.name}: ranking {len(ctx.cfg.tests)} candidate tests on {pool.n} draws")
    ranking = _timed(ctx, "ranking", rank_tests, pool, marginal=marginal, grid_points=int(t["grid_points"]),
                     inner_draws=int(t["inner_draws"]), headlines=headlines, alternative=alternative, seed=ctx.seed)
    plan = _timed(ctx, "plan", greedy_plan, pool, ctx.cfg.steps, ctx.cfg.eligible,
                  ctx.cfg.tests["cost"].to_numpy(), bool(t["allow_repeats"]))
    first, second = ranking.sort_values("joint_eig", ascending=False)["test"].to_list()[:2] if len(ranking) > 1 \
        else (0, 0)
    paired = paired_difference(pool, first, second)
    return pool, headlines, ranking, plan, {"first": int(first), "second": int(second), "difference": paired.value,
                                            "se": paired.se}


def run(run: "StudyRun") -> dict[str, Any]:
    """Run a test-plan study (module docstring); returns the manifest's ``kind_details``."""
    started = time.perf_counter()
    ctx = _Context(read_plan_config(run.study), run)
    s = ctx.cfg.sources
    model0 = SurrogateTestModel(s.surrogate, s.constants, s.locking_sd_log)
    knowledge0 = _knowledge(ctx, model0)
    structure, frozen = _timed(ctx, "structural_check", _structural, ctx, knowledge0)
    model = SurrogateTestModel(s.surrogate, s.constants, s.locking_sd_log, frozen=frozen)
    knowledge = _knowledge(ctx, model)
    pool, headlines, ranking, plan, paired = _estimate(ctx, knowledge, model, frozen)
    check = _timed(ctx, "linear_gaussian_check", linear_gaussian_check, int(ctx.table["draws"]),
                   grid_points=int(ctx.table["grid_points"]), inner_draws=int(ctx.table["inner_draws"]), seed=ctx.seed)
    campaign, summary = _timed(ctx, "campaign", _campaign, ctx, knowledge, model, plan)
    ctx.timings["total_s"] = time.perf_counter() - started
    results = Results(ctx.cfg, knowledge, ranking, plan, structure, headline_table(headlines), check, campaign,
                      summary, frozen, pool.n, paired, dict(ctx.timings), dict(ctx.counts))
    return write_outputs(results, run.output_dir, run.study.name, run.study.path.parent)

