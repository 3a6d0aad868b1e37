"""The analyses of a risk study's runs: every number its report shows, and the headline of its manifest.

From the runs of each block (:mod:`.plan`): P(unstable) against speed and the threshold
distribution at the reference point, the maps with their surrogate estimates, P(locked) over
torque, the design-review checks (:mod:`.critical`), the ranking (:mod:`.surrogate`) and the
actions (:mod:`.actions`). Every probability is a Monte Carlo estimate with its binomial standard
error and Clopper–Pearson bounds (:mod:`uqspline.uq.risk`).
"""
from __future__ import annotations

from collections.abc import Mapping, MutableMapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uqspline.report.sections.risk import CURVE_FILE
from uqspline.report.sections.risk_figures import setting_column, setting_display
from uqspline.report.sections.risk_results import MapResult, RiskResults
from uqspline.studies.kinds.risk.actions import action_result
from uqspline.studies.kinds.risk.critical import critical_result, critical_speeds_nominal, log_decrement_table
from uqspline.studies.guards import project_root
from uqspline.studies.kinds.risk.plan import derived_seed, study_folder, unstable
from uqspline.studies.kinds.risk.surrogate import (Surrogate, fit_surrogate, read_sensitivity, surrogate_cell,
                                                   surrogate_sobol)
from uqspline.studies.store import FAILED
from uqspline.uq.risk import estimate_row, p_unstable_vs_speed, probability_map, speed_setting_indicator
from uqspline.uq.risk import threshold_distribution
from uqspline.uq.risk.config import InputSource, MapSpec, RiskConfig

__all__ = ["CURVE_FILE", "analyse", "extra_files", "headline", "seeds", "shown"]

def seeds(study: Any) -> dict[str, int]:
    """The seed of the design and those derived from it for the other blocks and the surrogate."""
    seed = int(study.design.seed)
    return {"design": seed, "envelope": derived_seed(seed, "envelope"), "critical": derived_seed(seed, "critical"),
            "surrogate": derived_seed(seed, "surrogate")}


def shown(path: Path, study: Any) -> str:
    """A path as the page shows it: relative to the repository when it lies inside it."""
    root = project_root(study_folder(study))
    try:
        return str(Path(path).resolve().relative_to(root))
    except ValueError:
        return str(path)


def _block(ok: pd.DataFrame, block: str, map_name: str | None = None) -> pd.DataFrame:
    rows = ok[ok["block"] == block]
    return rows if map_name is None else rows[rows["map"] == map_name]


def _curve(cfg: RiskConfig, rows: pd.DataFrame) -> pd.DataFrame:
    return p_unstable_vs_speed(rows["threshold_speed_rpm"], rows["censored"], list(cfg.speeds_rpm), cfg.confidence,
                               beyond_range="flag")


def _speed_results(cfg: RiskConfig, ok: pd.DataFrame) -> dict[str, Any]:
    """P(unstable) against speed and P(unstable up to MCOS), at the reference point and with the
    settings uniform over the envelope."""
    mcos, conf = cfg.max_continuous_speed_rpm, cfg.confidence
    ref, env = _block(ok, "reference"), _block(ok, "envelope")
    out: dict[str, Any] = {
        "reference": ref, "curve": _curve(cfg, ref),
        "estimate": estimate_row(unstable(ref, mcos), conf, f"P(unstable up to MCOS = {mcos:g} r/min)"),
        "n_envelope": len(env)}
    if len(env):
        out["envelope_curve"] = _curve(cfg, env)
        out["envelope_estimate"] = estimate_row(unstable(env, mcos), conf,
                                                "P(unstable up to MCOS), random operating condition")
    return out


def _threshold_results(cfg: RiskConfig, ref: pd.DataFrame) -> dict[str, Any]:
    """The threshold distribution at the reference point, its quantiles with the margin to MCOS."""
    mcos = cfg.max_continuous_speed_rpm
    dist = threshold_distribution(ref["threshold_speed_rpm"], ref["censored"], mcos, cfg.quantile_levels,
                                  cfg.margin_percentile, cfg.confidence)
    q = dist.quantiles.copy()
    q["margin_to_mcos"] = (q["threshold_rpm"] - mcos) / mcos
    return {"threshold": dist, "quantiles": q}


def _level_table(cfg: RiskConfig, spec: MapSpec, rows: pd.DataFrame) -> pd.DataFrame:
    """Per level of a map: P(unstable up to MCOS), whether it got stage 2, P(locked)."""
    scale = setting_display(spec.parameter)[1]
    table = []
    for level in spec.levels:
        at = rows[rows["level"] == level]
        if at.empty:
            continue
        r = {"setting": level * scale, "level_SI": level,
             **estimate_row(unstable(at, cfg.max_continuous_speed_rpm), cfg.confidence),
             "stage2": bool((at["stage"] == 2).any())}
        r["p_locked"] = float(at["locked"].mean())
        table.append(r)
    return pd.DataFrame(table)


def _with_surrogate(cfg: RiskConfig, spec: MapSpec, table: pd.DataFrame, surrogate: Surrogate, seed: int
                    ) -> pd.DataFrame:
    """The level table with the classifier's mean P over ``n_per_cell`` input samples per level."""
    names = surrogate.space.names
    cells = [surrogate_cell(surrogate, {**{k: v for k, v in spec.fixed.items() if k in names}, spec.parameter: level},
                            cfg.surrogate_n_per_cell, seed, cfg.confidence)
             for level in table["level_SI"]]
    return pd.concat([table, pd.DataFrame(cells)], axis=1)


def _validation_rows(spec: MapSpec, table: pd.DataFrame) -> list[dict[str, Any]]:
    unit = setting_display(spec.parameter)[2]
    return [{"cell": f"{spec.name} = {r['setting']:g} {unit}".strip(), "n": r["n"], "k": r["k"], "mc_p": r["p"],
             "mc_lower": r["lower"], "mc_upper": r["upper"], "surrogate_p": r["surrogate_p"]}
            for _, r in table.iterrows()]


def _map_results(cfg: RiskConfig, ok: pd.DataFrame, surrogate: Surrogate, seed: int
                 ) -> tuple[tuple[MapResult, ...], pd.DataFrame | None]:
    """Every map with runs, and the surrogate against Monte Carlo per map level (None without
    a classifier)."""
    maps, validation = [], []
    for spec in cfg.maps:
        rows = _block(ok, "map", spec.name)
        if rows.empty:
            continue
        scale = setting_display(spec.parameter)[1]
        long = speed_setting_indicator(rows["threshold_speed_rpm"], rows["censored"],
                                       rows["level"].to_numpy(dtype=float) * scale, cfg.map_speeds_rpm)
        pmap = probability_map(long, "speed_rpm", "setting", "unstable", cfg.confidence)
        table = _level_table(cfg, spec, rows)
        if surrogate.classifier is not None:
            table = _with_surrogate(cfg, spec, table, surrogate, seed)
            validation += _validation_rows(spec, table)
        maps.append(MapResult(spec, pmap, table))
    if not validation:
        return tuple(maps), None
    v = pd.DataFrame(validation)
    v["surrogate_in_mc_ci"] = (v["surrogate_p"] >= v["mc_lower"]) & (v["surrogate_p"] <= v["mc_upper"])
    return tuple(maps), v


def _locked_table(cfg: RiskConfig, ok: pd.DataFrame) -> tuple[MapSpec, pd.DataFrame] | None:
    """P(locked) and the percentiles of the friction torque ratio γ per level of the torque map."""
    torque_map = next((m for m in cfg.maps if m.parameter == "torque_Nm"), None)
    if torque_map is None:
        return None
    rows = _block(ok, "map", torque_map.name)
    lt = []
    for level in torque_map.levels:
        at = rows[rows["level"] == level]
        if at.empty:
            continue
        g = at["friction_torque_ratio"].to_numpy(dtype=float)
        e = estimate_row(at["locked"].to_numpy(dtype=bool), cfg.confidence, "P(locked)")
        lt.append({"torque_Nm": level, **e, "gamma_p05": float(np.quantile(g, 0.05)),
                   "gamma_median": float(np.median(g)), "gamma_p95": float(np.quantile(g, 0.95))})
    return torque_map, pd.DataFrame(lt)


def _review_results(cfg: RiskConfig, study: Any, ok: pd.DataFrame, speeds: Mapping[str, Any],
                    timings: MutableMapping[str, float]) -> dict[str, Any]:
    """The separation-margin and log-decrement checks."""
    higher = [c for c in critical_speeds_nominal(study.rig, cfg.critical_modes_up_to_rpm)
              if c > 1.5 * float(ok["first_critical_speed_rpm"].median())]
    env = _block(ok, "envelope")
    return {"higher_critical_speeds_rpm": higher,
            "critical": critical_result(cfg, study.rig, _block(ok, "critical"), higher, timings),
            "log_decrement": log_decrement_table(cfg, (("reference", speeds["reference"]), ("envelope", env)))}


def _ranking_results(cfg: RiskConfig, study: Any, surrogate: Surrogate, seed: int,
                     timings: MutableMapping[str, float]) -> dict[str, Any]:
    """The Sobol' indices of a sensitivity study's output folder and of the surrogate."""
    base = study_folder(study)
    sens_dir = ((base / cfg.sensitivity_dir).resolve() if cfg.sensitivity_dir
                else project_root(base) / "reports" / "sensitivity")
    return {"sensitivity_dir": shown(sens_dir, study),
            "sensitivity": read_sensitivity(sens_dir, lambda path: shown(path, study)),
            "sobol": surrogate_sobol(cfg, surrogate, seed, timings)}


def _actions(cfg: RiskConfig, study: Any, ok: pd.DataFrame, maps: tuple[MapResult, ...], surrogate: Surrogate,
             seed: int) -> tuple:
    tables = {m.spec.name: m.table for m in maps}
    env = _block(ok, "envelope")
    model_form = study.rig.data.get("model", {})
    return tuple(action_result(cfg, spec, _block(ok, "map", spec.name), env, tables[spec.name], surrogate, seed,
                               model_form)
                 for spec in cfg.maps if spec.action != "none" and spec.name in tables)


def analyse(cfg: RiskConfig, study: Any, source: InputSource, runs: pd.DataFrame,
            timings: MutableMapping[str, float]) -> RiskResults:
    """Every result the page shows, from the successful runs (failed ones are counted only)."""
    ok = runs[runs["status"] != FAILED]
    seed = seeds(study)["surrogate"]
    speeds = _speed_results(cfg, ok)
    surrogate = fit_surrogate(cfg, study, source, runs, seed, timings)
    maps, validation = _map_results(cfg, ok, surrogate, seed)
    rig = study.rig
    return RiskResults(
        name=study.name, rig=rig, rig_file=shown(Path(rig.path), study) if rig.path else "",
        speed_range_rpm=tuple(study.settings.speed_range_rpm), overrides=dict(study.overrides), config=cfg,
        space=study.inputs, source=source, n_runs=len(runs), failed=runs[runs["status"] == FAILED], **speeds,
        **_threshold_results(cfg, speeds["reference"]), **_review_results(cfg, study, ok, speeds, timings),
        **_ranking_results(cfg, study, surrogate, seed, timings), surrogate_note=surrogate.note, maps=maps,
        locked=_locked_table(cfg, ok), actions=_actions(cfg, study, ok, maps, surrogate, seed),
        validation=validation)


def _ranking_source(results: RiskResults) -> str:
    sources = [f"sensitivity study {results.sensitivity.file}"] if results.sensitivity is not None else []
    if results.sobol is not None:
        sources.append("surrogate")
    return " and ".join(sources) or "none"


def _headline_checks(results: RiskResults) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if results.locked is not None:
        out["p_locked"] = results.locked[1][["torque_Nm", "p", "lower", "upper", "statement"]].to_dict(orient="list")
    if results.critical is not None:
        out["separation_margin_violation"] = dict(results.critical.violation)
    out["log_decrement"] = results.log_decrement.to_dict(orient="list")
    for output, rows in results.sensitivity.by_output if results.sensitivity is not None else ():
        out[f"sensitivity_sobol_total_{output}"] = dict(zip(rows["parameter"].astype(str), rows["ST"]))
    if results.sobol is not None:
        out["sobol_total"] = dict(zip(results.sobol["input"], results.sobol["ST"]))
    return out


def headline(results: RiskResults) -> dict[str, Any]:
    """The numbers of the report for ``manifest.json`` (``kind_details.headline``)."""
    cfg, source, dist = results.config, results.source, results.threshold
    out: dict[str, Any] = {"input_source": "prior" if source.kind == "prior" else f"posterior {source.file}",
                           "p_unstable_mcos_reference": results.estimate}
    if results.envelope_estimate is not None:
        out["p_unstable_mcos_envelope"] = results.envelope_estimate
    out["threshold_quantiles"] = results.quantiles.to_dict(orient="list")
    out["threshold_margin"] = {"percentile": cfg.margin_percentile, "margin": dist.margin_lower,
                               "ci": list(dist.margin_lower_ci), "statement": dist.statement()}
    for m in results.maps:
        out[f"map_{m.spec.name}"] = m.table.to_dict(orient="list")
    out.update(_headline_checks(results))
    out["ranking_source"] = _ranking_source(results)
    for a in results.actions:
        out[f"action_{a.spec.name}"] = {"setting": a.setting, "band": a.band, "explanation": a.explanation,
                                        "envelope": a.envelope_check}
    if results.validation is not None:
        out["surrogate_validation"] = {"inside": int(results.validation["surrogate_in_mc_ci"].sum()),
                                       "cells": len(results.validation)}
    return out


def extra_files(results: RiskResults) -> dict[str, pd.DataFrame]:
    """The tables written beside the page: the whole P-against-speed curve and every map cell."""
    files = {CURVE_FILE: results.curve.drop(columns=["resolved"])}
    for m in results.maps:
        files[f"map_{m.spec.name}.csv"] = m.pmap.table.rename(columns={"setting": setting_column(m.spec.parameter)})
    return files
