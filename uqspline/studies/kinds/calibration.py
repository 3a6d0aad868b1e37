"""``kind = "calibration"``: Bayesian calibration of μ, clearance and SFD gas fraction against test thresholds.

A study reads ``[calibration]`` (:class:`CalibrationSettings`) and ``[priors.NAME]``
(:func:`uqspline.uq.calibration.priors_from_config`), plans its sampler runs
(:func:`planned_runs`), fits and validates the surrogate when a run needs it, samples, computes
the tables of :mod:`uqspline.uq.calibration` and writes them with the posteriors, the figures and
the report (:mod:`uqspline.report.sections.calibration`) into its output folder (files listed in
``docs/calibration.md``). :func:`validate` checks what the schema cannot before anything runs:
the tests file, the speed limit against the tests, the priors and the surrogate's speeds.
"""
from __future__ import annotations

import contextlib
import inspect
import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from uqspline.report.figures import save_figure
from uqspline.report.page import Report
from uqspline.report.sections.calibration import (add_calibration_section, calibration_figures,
                                                  with_posterior_predictive)
from uqspline.rig import Rig
from uqspline.studies.executors import make_executor
from uqspline.studies.schema import SchemaError, Table
from uqspline.studies.spec import ExecutionSpec
from uqspline.studies.schema.calibration import CALIBRATION, TABLES
from uqspline.uq.calibration import (MODEL_PARAMETERS, PARAMETERS, CalibrationData, ForwardThresholds, PriorError,
                                     PriorSpec, RigConstants, SamplerResult, ThresholdSurrogate, best_fit_misfit,
                                     build_model, check_surrogate_options, divergences, fit_threshold_surrogate,
                                     identification, load_calibration_data, log_marginal_likelihood,
                                     log_predictive_density, model_comparison, posterior_draws, posterior_predictive,
                                     posterior_predictive_table, posterior_summary, prior_draws, priors_from_config,
                                     rig_constants, run_nuts, run_smc, sampler_agreement, validate_surrogate,
                                     where_divergent, write_posterior)
from uqspline.util.atomic import atomic_write_dataframe, atomic_write_json
from uqspline.util.jsonable import jsonable

if TYPE_CHECKING:
    from uqspline.studies.runner import StudyRun
    from uqspline.studies.spec import Study

__all__ = ["CalibrationSettings", "planned_runs", "run", "run_calibration_study", "status_blocks", "validate"]

log = logging.getLogger(__name__)


# =================================================================================================
# Settings and the planned runs
# =================================================================================================
@dataclass(frozen=True)
class CalibrationSettings:
    """The ``[calibration]`` table of a study file, read: keys, defaults and bounds are those of
    :data:`uqspline.studies.schema.calibration.CALIBRATION` (and ``docs/calibration.md``)."""

    data: str | None
    series: tuple[str, ...]
    amplitude_law: str
    model_forms: tuple[str, ...]
    samplers: tuple[str, ...]
    seed: int
    speed_limit_rpm: float
    locking_sd_log: float
    hard_lock_check: bool
    smc_model_wide_prior: bool
    wider_prior_factor: float
    no_discrepancy: bool
    validation_draws: int
    posterior_check_draws: int
    compile_mode: str | None
    nuts: Mapping[str, Any]
    smc: Mapping[str, Any]
    smc_model: Mapping[str, Any]
    surrogate: Mapping[str, Any]
    simulation_check: Mapping[str, Any]

    @classmethod
    def from_table(cls, table: Mapping[str, Any] | None) -> "CalibrationSettings":
        """Read ``table`` (as given in the file, or already read by the schema) with the schema;
        a sampler table keeps its default keys first, then the other keys given."""
        t = CALIBRATION.read(_as_given(table), "calibration")
        kw = {f.name: t.get(f.name) for f in fields(cls)}
        for name in ("nuts", "smc", "smc_model"):
            kw[name] = {**_defaults(CALIBRATION.fields[name].table), **t[name]}
        kw["surrogate"] = dict(t["surrogate"])
        kw["simulation_check"] = dict(t.get("simulation_check") or {})
        _check_degree(kw["surrogate"].get("degree"))
        return cls(**kw)


def _as_given(value: Any) -> Any:
    """A table as TOML gives it: mappings as dicts, tuples as lists (so that a table already read
    by the schema reads again to the same values)."""
    if isinstance(value, Mapping):
        return {k: _as_given(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_as_given(v) for v in value]
    return value


def _defaults(table: Table) -> dict[str, Any]:
    """The keys of ``table`` that have a default, with it, in the schema's order."""
    return {k: f.default for k, f in table.fields.items() if f.default is not None}


def _check_degree(value: Any) -> None:
    if value is None:
        return
    whole = [isinstance(v, int) and not isinstance(v, bool) for v in (value if isinstance(value, list) else [value])]
    if not whole or not all(whole):
        raise SchemaError("calibration.surrogate.degree", f"must be an integer or a list of integers, got {value!r}")


def _priors(table: Mapping[str, Any] | None) -> dict[str, PriorSpec]:
    """``[priors.NAME]`` read by the schema, over the default priors; a bad prior is an error at its key."""
    try:
        return priors_from_config(TABLES["priors"].read(_as_given(table), "priors"))
    except PriorError as exc:
        raise SchemaError(exc.path, exc.reason) from None


@dataclass(frozen=True)
class _Run:
    """One calibration run of a study: which model, priors and sampler."""

    label: str
    sampler: str                 # nuts | smc
    predictor: str               # surrogate | forward
    law: str
    priors: Mapping[str, PriorSpec]
    discrepancy: bool = True
    locking_sd_log: float = 0.05


def planned_runs(s: CalibrationSettings, priors: Mapping[str, PriorSpec], wide: Mapping[str, PriorSpec]) -> list[_Run]:
    """The runs of ``calibration.samplers``: NUTS on the surrogate (also under the wider priors and
    without discrepancy), SMC on the surrogate (also with the sharp lock step), SMC on the full
    model per model form (also under the wider priors)."""
    w = float(s.locking_sd_log)
    runs = []
    if "nuts_surrogate" in s.samplers:
        runs.append(_Run("nuts_surrogate", "nuts", "surrogate", s.amplitude_law, priors, True, w))
        runs.append(_Run("nuts_surrogate_wide_prior", "nuts", "surrogate", s.amplitude_law, wide, True, w))
        if s.no_discrepancy:
            runs.append(_Run("nuts_surrogate_no_discrepancy", "nuts", "surrogate", s.amplitude_law, priors, False, w))
    if "smc_surrogate" in s.samplers:
        runs.append(_Run("smc_surrogate", "smc", "surrogate", s.amplitude_law, priors, True, w))
        if s.hard_lock_check and w > 0:
            runs.append(_Run("smc_surrogate_hard_lock", "smc", "surrogate", s.amplitude_law, priors, True, 0.0))
    if "smc_model" in s.samplers:
        for law in s.model_forms:
            runs.append(_Run(f"smc_model_{law}", "smc", "forward", law, priors, True, w))
            if s.smc_model_wide_prior:
                runs.append(_Run(f"smc_model_{law}_wide_prior", "smc", "forward", law, wide, True, w))
    return runs


def _surrogate_options(s: CalibrationSettings) -> dict[str, Any]:
    """Keyword arguments of :func:`fit_threshold_surrogate` from ``calibration.surrogate``."""
    sopt = {"speed_limit_rpm": s.speed_limit_rpm, "seed": int(s.seed), **dict(s.surrogate)}
    for key in ("degree", "speeds_rpm", "clearance_scale_range"):
        if key in sopt:
            v = sopt[key]
            sopt[key] = tuple(v) if isinstance(v, (list, tuple)) else (int(v),)
    return sopt


# =================================================================================================
# validate and run
# =================================================================================================
def validate(study: "Study") -> None:
    """The rules of ``[calibration]`` and ``[priors.NAME]`` the schema cannot check: the priors
    (fields of their distribution, support in the physical range), the tests file (exists,
    loads, has the series), the speed limit at least 1000 r/min above the highest tested speed,
    and the surrogate's speeds (three, ascending, below its speed limit)."""
    s = CalibrationSettings.from_table(study.tables.get("calibration"))
    _priors(study.tables.get("priors"))
    path = None if s.data is None else Path(study.path).parent / s.data
    if path is not None and not path.is_file():
        raise SchemaError("calibration.data", f"tests file not found: {path}")
    try:
        data = load_calibration_data(path, s.series)
    except (ValueError, KeyError) as exc:
        where = path or "the paper's experiments.csv (the default)"
        raise SchemaError("calibration.data", f"{where}: {exc}") from None
    highest = float(np.max(data.max_tested_speed_rpm))
    if s.speed_limit_rpm < highest + 1000:
        raise SchemaError("calibration.speed_limit_rpm", f"must exceed the highest tested speed ({highest:g} r/min) "
                                                         f"by 1000 r/min or more, got {s.speed_limit_rpm!r}")
    if {"nuts_surrogate", "smc_surrogate"} & set(s.samplers):
        defaults = {k: p.default for k, p in inspect.signature(fit_threshold_surrogate).parameters.items()
                    if p.default is not inspect.Parameter.empty}
        o = {**defaults, **_surrogate_options(s)}
        try:
            check_surrogate_options(o["speeds_rpm"], o["speed_limit_rpm"], o["friction_variable"], o["friction_max"],
                                    o["clearance_scale_range"])
        except ValueError as exc:
            raise SchemaError("calibration.surrogate", str(exc)) from None


def status_blocks(study: "Study") -> list[tuple[str, dict[str, Any]]]:
    """The blocks of a calibration study for ``uqspline status``: the surrogate (when a run needs
    it) and one per sampler run, each done when its output file is in the output folder (the
    samplers' model runs do not go through the evaluation store)."""
    s = CalibrationSettings.from_table(study.tables.get("calibration"))
    priors = _priors(study.tables.get("priors"))
    runs = planned_runs(s, priors, {k: p.widened(s.wider_prior_factor) for k, p in priors.items()})
    out = study.output_dir
    blocks = []
    if any(r.predictor == "surrogate" for r in runs):
        blocks.append(("surrogate", (out / "surrogate").is_dir()))
    blocks += [(f"sampler {r.label}", (out / f"posterior_{r.label}.nc").is_file()) for r in runs]
    return [(name, {"planned": 1, "done": int(done), "failed": 0, "unit": "runs"}) for name, done in blocks]


def run(run: "StudyRun") -> Mapping[str, Any]:
    """Run the calibration study of ``run`` and write its outputs under ``run.output_dir``."""
    return run_calibration_study(run.study.tables, run.study.rig, run.output_dir, run.quiet,
                                 base_dir=run.study.path.parent, execution=run.execution)


@dataclass
class _Context:
    """What every stage of a study needs, and what they collect (timings, outputs written)."""

    s: CalibrationSettings
    rig: Rig
    rig_main: Rig
    data: CalibrationData
    priors: Mapping[str, PriorSpec]
    wide: Mapping[str, PriorSpec]
    out: Path
    quiet: bool
    timings: dict[str, float] = field(default_factory=dict)
    outputs: list[str] = field(default_factory=list)
    priors_by_label: dict[str, Mapping[str, PriorSpec]] = field(default_factory=dict)
    execution: ExecutionSpec | None = None

    def say(self, text: str) -> None:
        if not self.quiet:
            log.info(text)


def run_calibration_study(config: Mapping[str, Any], rig: Rig, out_dir: str | Path, quiet: bool = False,
                          base_dir: str | Path | None = None, execution: ExecutionSpec | None = None) -> dict[str, Any]:
    """Run a calibration study and write ``out_dir`` (files listed in ``docs/calibration.md``).

    Parameters
    ----------
    config : the study's tables: ``calibration`` (:class:`CalibrationSettings`) and ``priors``
        (``[priors.NAME]``), as given or as read by the schema; other tables are ignored here.
    rig : the rig (overrides already applied); the amplitude law of each run is set on it.
    out_dir : output folder (created).
    base_dir : folder against which ``calibration.data`` is resolved (the study file's folder);
        default: the current directory. Without ``calibration.data``: the paper's Table 4.
    execution : where the forward calls of the SMC runs through the full model go (the study's
        ``[execution]`` resolved with the command line); default: this process.

    Returns
    -------
    dict
        ``summary`` (one line), ``timings``, ``counts`` (model runs of the SMC runs on the full
        model), ``headline`` (posterior mean and 90 % interval of the main run), ``outputs``.
    """
    started = time.perf_counter()
    ctx = _context(config, rig, out_dir, quiet, base_dir, execution)
    runs = planned_runs(ctx.s, ctx.priors, ctx.wide)
    constants = rig_constants(ctx.rig_main)
    surrogate, vtable = None, None
    if any(r.predictor == "surrogate" for r in runs):
        surrogate, vtable = _fit_surrogate(ctx, constants)
    results = [_sample(ctx, r, constants, surrogate) for r in runs]
    tables = _tables(ctx, results)
    posterior_check = _surrogate_check_at_posterior(ctx, surrogate, results, constants)
    _write_tables(ctx, tables, results)
    _write_figures_and_report(ctx, tables, results, surrogate, vtable, posterior_check)
    ctx.timings["total_s"] = time.perf_counter() - started
    headline = _headline(tables.summary)
    details = {
        "settings": jsonable(asdict(ctx.s)),
        "priors": {k: {"distribution": p.distribution, **p.params} for k, p in ctx.priors.items()},
        "surrogate": surrogate.to_dict() if surrogate is not None else None,
        "surrogate_check_at_posterior": posterior_check,
        "timings": ctx.timings,
        "counts": {r.label: dict(r.counts) for r in results if r.counts},
        "headline": headline,
        "outputs": ctx.outputs,
    }
    atomic_write_json(jsonable({k: v for k, v in details.items() if k != "timings"}), ctx.out / "calibration.json")
    line = (f"calibration: {len(results)} runs; " +
            "; ".join(f"{k} {v['mean']:.4g} [{v['q05']:.4g}, {v['q95']:.4g}]" for k, v in headline.items()) +
            f"; {ctx.timings['total_s']:.0f} s -> {ctx.out}")
    ctx.say(line)
    return {**details, "summary": line}


def _context(config: Mapping[str, Any], rig: Rig, out_dir: str | Path, quiet: bool,
             base_dir: str | Path | None, execution: ExecutionSpec | None = None) -> _Context:
    """Read the settings, priors and tests; create the output folders."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    s = CalibrationSettings.from_table(config.get("calibration"))
    priors = _priors(config.get("priors"))
    wide = {k: p.widened(s.wider_prior_factor) for k, p in priors.items()}
    data_path = None if s.data is None else (Path(base_dir or ".") / s.data)
    data = load_calibration_data(data_path, s.series)
    return _Context(s, rig, _rig_for(rig, s.amplitude_law), data, priors, wide, out, quiet, execution=execution)


def _rig_for(rig: Rig, law: str) -> Rig:
    return rig if rig.data.get("model", {}).get("amplitude_law") == law else rig.with_overrides({"model.amplitude_law": law})


# =================================================================================================
# Stages
# =================================================================================================
def _fit_surrogate(ctx: _Context, constants: RigConstants) -> tuple[ThresholdSurrogate, pd.DataFrame]:
    """Fit the surrogate, validate it at prior draws and write both."""
    s, seed = ctx.s, int(ctx.s.seed)
    t0 = time.perf_counter()
    sopt = _surrogate_options(s)
    surrogate = fit_threshold_surrogate(ctx.rig_main, constants, **sopt)
    ctx.timings["surrogate_fit_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    draws = prior_draws(ctx.priors, int(s.validation_draws), seed + 1)
    metrics, vtable = validate_surrogate(surrogate, ctx.rig_main, constants, ctx.data, draws)
    metrics["model_runs_fit"] = 3 * int(sopt.get("n_train", 400))
    surrogate = replace(surrogate, validation=metrics)
    ctx.timings["surrogate_validation_s"] = time.perf_counter() - t0
    surrogate.save(ctx.out / "surrogate")
    atomic_write_dataframe(vtable, ctx.out / "surrogate_validation.csv")
    ctx.outputs.extend(["surrogate/", "surrogate_validation.csv"])
    ctx.say(f"surrogate: {metrics['model_runs_fit']} runs in {ctx.timings['surrogate_fit_s']:.0f} s; against the "
            f"model at {metrics['n']} prior draws x tests: rmse {metrics['rmse_rpm']:.1f} r/min, "
            f"max {metrics['max_abs_error_rpm']:.1f}")
    return surrogate, vtable


def _sample(ctx: _Context, run: _Run, constants: RigConstants, surrogate: ThresholdSurrogate | None) -> SamplerResult:
    """Build the model of ``run`` and sample it."""
    s, seed = ctx.s, int(ctx.s.seed)
    t0 = time.perf_counter()
    with contextlib.ExitStack() as stack:
        if run.predictor == "surrogate":
            cm = build_model(ctx.data, run.priors, constants, surrogate=surrogate, discrepancy=run.discrepancy,
                             locking_sd_log=run.locking_sd_log)
        else:
            rig_law = _rig_for(ctx.rig, run.law)
            const_law = constants if run.law == s.amplitude_law else rig_constants(rig_law)
            spec = ctx.execution
            executor = None
            if spec is not None and spec.executor != "serial":
                executor = stack.enter_context(make_executor(spec.executor, spec.workers, spec.scheduler))
            ev = ForwardThresholds(rig_law, const_law, ctx.data, s.speed_limit_rpm, executor=executor)
            cm = build_model(ctx.data, run.priors, const_law, evaluator=ev, discrepancy=run.discrepancy,
                             locking_sd_log=run.locking_sd_log)
        if run.sampler == "nuts":
            res = run_nuts(cm, seed=seed, label=run.label, compile_mode=s.compile_mode, **dict(s.nuts))
        else:
            opts = dict(s.smc if run.predictor == "surrogate" else s.smc_model)
            res = run_smc(cm, seed=seed, label=run.label, compile_mode=s.compile_mode, **opts)
    ctx.priors_by_label[run.label] = run.priors
    ctx.timings[f"{run.label}_s"] = time.perf_counter() - t0
    extra = f", {divergences(res)} divergences" if run.sampler == "nuts" else ""
    if res.counts:
        extra += f", {res.counts['model_runs']} model runs in {res.counts['forward_calls']} forward calls"
    ctx.say(f"{run.label}: {ctx.timings[f'{run.label}_s']:.0f} s{extra}")
    return res


@dataclass(frozen=True)
class _Tables:
    """The tables of a study (files named in :func:`_write_tables`) and the replicated tests."""

    summary: pd.DataFrame
    diagnostics: pd.DataFrame
    ppc: pd.DataFrame
    fits: pd.DataFrame
    agreement: pd.DataFrame
    comparison: pd.DataFrame
    divergent: pd.DataFrame
    identified: pd.DataFrame
    replicates: Mapping[str, np.ndarray]


def _tables(ctx: _Context, results: Sequence[SamplerResult]) -> _Tables:
    """Summaries, diagnostics, predictive checks, adequacy, evidence and identification."""
    summary = pd.concat([posterior_summary(r, ctx.priors_by_label[r.label], PARAMETERS + ("sfd_damping_unsupplied_N_s_per_m",))
                         for r in results], ignore_index=True)
    diag_rows, ppc_tables, fit_tables, replicates = [], [], [], {}
    for r in results:
        t0 = time.perf_counter()
        rep = posterior_predictive(r, seed=int(ctx.s.seed))
        replicates[r.label] = rep
        with_posterior_predictive(r.idata, rep)  # ArviZ's PPC plot and the NetCDF read it there
        ppc_tables.append(posterior_predictive_table(r, rep))
        pred = posterior_draws(r.idata, "threshold_model_rpm")
        fit_tables.append(best_fit_misfit(pred, ctx.data, r.label))
        diag_rows.append(_diagnostics_row(r, summary, pred))
        ctx.timings[f"{r.label}_predictive_s"] = time.perf_counter() - t0
    divergent = pd.concat([where_divergent(r) for r in results if r.sampler == "nuts"] + [pd.DataFrame()],
                          ignore_index=True)
    return _Tables(summary=summary, diagnostics=pd.DataFrame(diag_rows), ppc=pd.concat(ppc_tables, ignore_index=True),
                   fits=pd.concat(fit_tables, ignore_index=True), agreement=sampler_agreement(summary),
                   comparison=model_comparison(results, ctx.priors, ctx.wide, fit_tables), divergent=divergent,
                   identified=identification(summary, ctx.priors), replicates=replicates)


def _diagnostics_row(r: SamplerResult, summary: pd.DataFrame, pred: np.ndarray) -> dict[str, Any]:
    """One row of ``diagnostics.csv``: the sampler's worst R-hat and ESS, counts and evidence."""
    sub = summary[(summary.run == r.label) & summary.parameter.isin(PARAMETERS)]
    row = {"run": r.label, "sampler": r.sampler, "predictor": r.predictor, "amplitude_law": r.amplitude_law,
           "locking_sd_log": r.calibration_model.locking_sd_log, "discrepancy": r.calibration_model.discrepancy,
           "wall_s": r.wall_s, "draws": int(pred.shape[0]), "divergences": divergences(r),
           "max_r_hat": float(sub["r_hat"].max()), "min_ess_bulk": float(sub["ess_bulk"].min()),
           "min_ess_tail": float(sub["ess_tail"].min()), **dict(r.counts)}
    if r.sampler == "smc":
        lml = log_marginal_likelihood(r)
        row.update(log_marginal_likelihood=float(np.mean(lml)),
                   log_marginal_likelihood_chains=" ".join(f"{v:.3f}" for v in lml))
    # the log pointwise predictive density of the tests under the posterior, summed: the
    # posterior predictive fit of a model form
    row["log_predictive_density"] = float(log_predictive_density(r).sum())
    return row


def _surrogate_check_at_posterior(ctx: _Context, surrogate: ThresholdSurrogate | None,
                                  results: Sequence[SamplerResult], constants: RigConstants) -> dict[str, Any]:
    """The surrogate against the full model at draws of the first surrogate posterior (written
    as ``surrogate_check_at_posterior.csv``); its metrics, or {} when not made."""
    s = ctx.s
    main = next((r for r in results if r.predictor == "surrogate"), None)
    if surrogate is None or main is None or not s.posterior_check_draws:
        return {}
    n_post = posterior_draws(main.idata, "mu").size
    idx = np.random.default_rng(int(s.seed)).choice(n_post, min(int(s.posterior_check_draws), n_post), replace=False)
    post = pd.DataFrame({v: posterior_draws(main.idata, v)[idx] for v in MODEL_PARAMETERS})
    metrics, table = validate_surrogate(surrogate, ctx.rig_main, constants, ctx.data, post)
    atomic_write_dataframe(table, ctx.out / "surrogate_check_at_posterior.csv")
    ctx.outputs.append("surrogate_check_at_posterior.csv")
    return metrics


def _write_tables(ctx: _Context, t: _Tables, results: Sequence[SamplerResult]) -> None:
    """The CSV tables, the priors and one NetCDF posterior per run."""
    # Wall times depend on the machine and its load: they are in run.json, not in the tables.
    diagnostics = t.diagnostics.drop(columns=["wall_s"], errors="ignore")
    for name, frame in (("posterior_summary.csv", t.summary), ("diagnostics.csv", diagnostics),
                        ("posterior_predictive.csv", t.ppc), ("best_fit_misfit.csv", t.fits),
                        ("sampler_agreement.csv", t.agreement), ("model_comparison.csv", t.comparison),
                        ("divergences.csv", t.divergent), ("identification.csv", t.identified),
                        ("data.csv", ctx.data.to_frame())):
        atomic_write_dataframe(frame, ctx.out / name)
        ctx.outputs.append(name)
    prior_rows = []
    for k, p in ctx.priors.items():
        q = p.quantiles()
        prior_rows.append({"parameter": k, "distribution": p.distribution,
                           "fields": "; ".join(f"{a} = {b:g}" for a, b in p.params.items()),
                           "q05": q[0], "median": q[1], "q95": q[2], "description": p.description})
    atomic_write_dataframe(pd.DataFrame(prior_rows), ctx.out / "priors.csv")
    ctx.outputs.append("priors.csv")
    for r in results:
        ctx.outputs.append(write_posterior(r.idata, ctx.out / f"posterior_{r.label}.nc").name)


def _write_figures_and_report(ctx: _Context, t: _Tables, results: Sequence[SamplerResult],
                              surrogate: ThresholdSurrogate | None, vtable: pd.DataFrame | None,
                              posterior_check: Mapping[str, Any]) -> None:
    """The figures (of the main runs, the wide-prior run and the surrogate check) and the report."""
    main_runs = [r for r in results if r.label in ("nuts_surrogate", "smc_surrogate")
                 or (r.predictor == "forward" and not r.label.endswith("_wide_prior"))]
    posteriors = {r.label: _parameter_draws(r) for r in main_runs}
    prior = {v: ctx.priors_by_label[main_runs[0].label][v].draw(20000, 1) for v in PARAMETERS} if main_runs else {}
    wide = None
    wide_run = next((r for r in results if r.label == "nuts_surrogate_wide_prior"), None)
    if wide_run is not None:
        wide = (wide_run.label, _parameter_draws(wide_run), {v: ctx.wide[v].draw(20000, 1) for v in PARAMETERS},
                ctx.s.wider_prior_factor)
    figs = calibration_figures(posteriors=posteriors, prior=prior, replicates=t.replicates, data=ctx.data, wide=wide,
                               surrogate_validation=None if surrogate is None else (vtable, surrogate.speed_limit_rpm),
                               traces={r.label: r.idata for r in main_runs}, ppc=t.ppc)
    for name, (fig, _) in figs.items():
        save_figure(fig, ctx.out / "figures" / name)
        ctx.outputs.append(f"figures/{name}")
    report = Report("Calibration of μ, clearance and SFD gas fraction")
    add_calibration_section(report, data=ctx.data, priors=ctx.priors, summary=t.summary, diagnostics=t.diagnostics,
                            ppc=t.ppc, fits=t.fits, agreement=t.agreement, comparison=t.comparison,
                            surrogate=surrogate, divergent=t.divergent, identified=t.identified,
                            posterior_check=posterior_check,
                            figures={k: (ctx.out / "figures" / k, c) for k, (_, c) in figs.items()})
    report.write(ctx.out / "report")
    ctx.outputs.append("report/")


def _parameter_draws(result: SamplerResult) -> dict[str, np.ndarray]:
    return {v: posterior_draws(result.idata, v) for v in PARAMETERS}


def _headline(summary: pd.DataFrame) -> dict[str, dict[str, float]]:
    """Posterior mean and 90 % interval of the main run (NUTS on the surrogate, else the first)."""
    runs = list(dict.fromkeys(summary.run))
    main = summary[summary.run == ("nuts_surrogate" if "nuts_surrogate" in runs else runs[0])]
    return {r.parameter: {"mean": float(r["mean"]), "q05": float(r.q05), "q95": float(r.q95)} for _, r in main.iterrows()
            if r.parameter in ("mu", "clearance_scale", "sfd_gas_fraction", "sfd_damping_unsupplied_N_s_per_m")}

