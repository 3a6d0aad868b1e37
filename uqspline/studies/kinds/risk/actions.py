"""The risk study's actions: per map with an action, the setting that keeps P(unstable up to MCOS)
below the target (:func:`uqspline.uq.risk.minimum_setting_for_target`), the band of tested
levels that all meet it, that band checked over the rest of the envelope, and what the claim
rests on when the couplings lock."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from uqspline.report.sections.risk_figures import setting_display
from uqspline.report.sections.risk_results import ActionResult
from uqspline.studies.kinds.risk.plan import unstable
from uqspline.studies.kinds.risk.surrogate import Surrogate, surrogate_cell
from uqspline.uq.risk import count_estimate, estimate_row, minimum_setting_for_target, qualifying_band
from uqspline.uq.risk.config import MapSpec, RiskConfig

__all__ = ["action_result"]


def _level_txt(cfg: RiskConfig) -> str:
    return f"{100 * cfg.confidence:g} %"


def _none_could(cfg: RiskConfig, spec: MapSpec, t: pd.DataFrame) -> str | None:
    """The explanation when every level's one-sided lower bound is above the target: no level
    could meet it with more samples (None otherwise)."""
    conf, target = cfg.confidence, cfg.target
    lower = np.array([count_estimate(int(k), int(n), conf).lower_one_sided for k, n in zip(t["k"], t["n"])])
    if not (lower > target).all():
        return None
    label, scale, unit = setting_display(spec.parameter)
    best = int(np.argmin(t["p"].to_numpy()))
    e = count_estimate(int(t["k"].iloc[best]), int(t["n"].iloc[best]), conf)
    return (f"No tested level meets the target, and none could with more samples: every level's "
            f"P(unstable) is above {target:g} with {_level_txt(cfg)} confidence; the lowest is at {label} = "
            f"{t['setting'].iloc[best] * scale:g} {unit}: {e.statement()} (one-sided lower bound "
            f"{e.lower_one_sided:.2g}).")


def _band_text(cfg: RiskConfig, spec: MapSpec, t: pd.DataFrame, band: tuple[float, float]) -> str:
    """The band of tested levels, their counts and the next tested level outside it."""
    label, scale, unit = setting_display(spec.parameter)
    band_levels = t[(t["setting"] >= band[0]) & (t["setting"] <= band[1])]
    text = (f"{label} in [{band[0] * scale:g}, {band[1] * scale:g}] {unit} (tested levels "
            f"{', '.join(f'{v * scale:g}' for v in band_levels['setting'])}; largest upper bound "
            f"{band_levels['upper_one_sided'].max():.2g}, {int(band_levels['k'].sum())} unstable in "
            f"{int(band_levels['n'].sum())} samples)")
    outside = t[(t["setting"] < band[0])] if spec.action == "smallest" else t[(t["setting"] > band[1])]
    if len(outside):
        nxt = outside.iloc[-1] if spec.action == "smallest" else outside.iloc[0]
        e = count_estimate(int(nxt["k"]), int(nxt["n"]), cfg.confidence)
        text += f"; the next tested level, {nxt['setting'] * scale:g} {unit}, has {e.statement()}"
    return text


def _envelope_check(cfg: RiskConfig, spec: MapSpec, band: tuple[float, float], env: pd.DataFrame,
                    surrogate: Surrogate, seed: int) -> str:
    """P(unstable up to MCOS) among the envelope samples whose setting lies in the band (and the
    surrogate's over the envelope with the setting drawn over the band)."""
    if not (len(env) and spec.parameter in cfg.envelope):
        return ""
    inside = env[(env[spec.parameter] >= band[0]) & (env[spec.parameter] <= band[1])]
    if not len(inside):
        return ""
    label = setting_display(spec.parameter)[0]
    ee = estimate_row(unstable(inside, cfg.max_continuous_speed_rpm), cfg.confidence)
    text = (f"Over the rest of the envelope (other settings uniform over their ranges): "
            f"{ee['statement']} among envelope samples with {label} in the band")
    if surrogate.classifier is not None:
        cell = surrogate_cell(surrogate, {}, cfg.surrogate_n_per_cell, seed, cfg.confidence,
                              ranges={spec.parameter: band})
        text += (f"; surrogate {cell['surrogate_p']:.2g} ({_level_txt(cfg)} sampling interval "
                 f"{cell['surrogate_lower']:.2g} to {cell['surrogate_upper']:.2g})")
    return text + "."


def _locking_note(setting: float, levels: pd.DataFrame, slip_criterion: Any) -> str:
    """At a chosen level where the couplings lock, what the action rests on ("" otherwise)."""
    chosen = levels[np.isclose(levels["level_SI"], setting)]
    p_locked = float(chosen["p_locked"].iloc[0]) if len(chosen) else 0.0
    if p_locked < 0.99:
        return ""
    # stable because every coupling sticks, not because of damping: say what that rests on
    return (f" At this level the rotor is stable because the couplings lock (fraction of samples "
            f"locked {p_locked:.3g}): the action rests on the model's slip criterion "
            f"(model.slip_criterion = {slip_criterion!r}; a coupling sticks when μT "
            "reaches its slip threshold), not on damping; confirm that criterion on the "
            "machine before relying on it.")


def action_result(cfg: RiskConfig, spec: MapSpec, rows: pd.DataFrame, env: pd.DataFrame, levels: pd.DataFrame,
                  surrogate: Surrogate, seed: int, model_form: Mapping[str, Any]) -> ActionResult:
    """The action search of map ``spec`` over its runs ``rows``; ``levels`` is its map table
    (for P(locked) at the chosen level), ``model_form`` the rig's ``[model]`` table."""
    rows = rows.copy()
    rows["unstable_mcos"] = unstable(rows, cfg.max_continuous_speed_rpm)
    search = minimum_setting_for_target(rows, "level", "unstable_mcos", cfg.target, cfg.confidence, spec.action)
    t = search.table.sort_values("setting")
    band = qualifying_band(t["setting"], t["qualifies"].to_numpy(), spec.action)
    explanation = search.explanation
    if band is None:
        explanation = _none_could(cfg, spec, t) or explanation
    band_text, envelope_check = "no band of tested levels meets the target", ""
    if band is not None:
        band_text = _band_text(cfg, spec, t, band)
        envelope_check = _envelope_check(cfg, spec, band, env, surrogate, seed)
    if search.setting is not None:
        explanation += _locking_note(search.setting, levels, model_form.get("slip_criterion", "constant"))
    return ActionResult(spec, search.setting, band, band_text, explanation, envelope_check)
