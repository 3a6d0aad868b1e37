"""What a risk study evaluates: the source of its uncertain inputs and its blocks of runs.

The runs come in blocks (``reference``, ``map``, ``envelope``, ``critical``; see
``docs/risk_report.md``), each a prefix of the study's seeded design where they share inputs
(common random numbers: with a Sobol' design the store answers the shorter blocks from the
longer ones), and a second stage that continues the sequence at the map levels whose first
samples show no instability up to MCOS.
"""
from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uqspline.physics.lubrication import LUBRICATION_INPUTS, OIL_FLOW, friction_from_inputs
from uqspline.studies.guards import project_root
from uqspline.studies.store import FAILED
from uqspline.uq.designs import space_design, unit_hypercube
from uqspline.uq.inputs import InputSpace, UncertainParameter
from uqspline.uq.risk.config import InputSource, RiskConfig

__all__ = ["DRAW", "LABELS", "confirmation_plan", "derived_seed", "load_input_source", "plan_risk_design",
           "study_folder", "surrogate_space", "unstable"]

#: Label columns of the risk design (not model parameters).
LABELS = ("block", "map", "level", "stage", "sample")
#: The column that indexes posterior draws (a design column, not a model parameter).
DRAW = "posterior_draw"
#: The calibration's posterior files, most wanted first: the main run (NUTS on the surrogate, then
#: SMC on the full model); the sensitivity runs (wider prior, no discrepancy term) come last.
_POSTERIOR_ORDER = ("posterior_nuts_surrogate.nc", "posterior_smc_model.nc", "posterior_smc_surrogate.nc")


def study_folder(study: Any) -> Path:
    """Folder that relative paths of the ``[risk]`` table are read from (the study file's)."""
    return Path(study.path).parent


# ----------------------------------------------------------------------------------------------
# Input source: the prior, or a calibration posterior
# ----------------------------------------------------------------------------------------------
def _posterior_candidates(cfg: RiskConfig, study: Any) -> list[Path]:
    if cfg.posterior_file is not None:
        return [(study_folder(study) / cfg.posterior_file).resolve()]
    folder = project_root(study_folder(study)) / "reports" / "calibration"
    if not folder.is_dir():
        return []

    def rank(path: Path) -> tuple[int, str]:
        if path.name in _POSTERIOR_ORDER:
            return _POSTERIOR_ORDER.index(path.name), path.name
        return (len(_POSTERIOR_ORDER) + ("wide" in path.name or "no_discrepancy" in path.name)), path.name

    return sorted(folder.glob("**/*.nc"), key=rank)


def _posterior_columns(path: Path, posterior: Any, found: Mapping[str, str], problems: list[str]
                       ) -> dict[str, np.ndarray]:
    """The draws of each input found in the posterior, chain-major (a variable with more
    dimensions than chain and draw is skipped, with a note in ``problems``)."""
    columns = {}
    for name, var in found.items():
        values = posterior[var]
        extra = [d for d in values.dims if d not in ("chain", "draw")]
        if extra:
            problems.append(f"{path}: variable {var!r} has extra dimensions {extra}; not used")
            continue
        columns[name] = values.transpose("chain", "draw").to_numpy().ravel()
    return columns


def _outside_support(draws: pd.DataFrame, space: InputSpace) -> list[str]:
    outside = []
    for name in draws:
        lo, hi = space[name].support
        share = float(((draws[name] < lo) | (draws[name] > hi)).mean())
        if share > 0:
            outside.append(f"{100 * share:.1f} % of the draws of {name} lie outside the study's prior support "
                           f"[{lo:g}, {hi:g}]")
    return outside


def _posterior_source(path: Path, idata: Any, found: Mapping[str, str], draws: pd.DataFrame,
                      space: InputSpace) -> InputSource:
    """The :class:`InputSource` of the posterior draws read from ``path``, with its diagnostics."""
    import arviz as az

    posterior = idata["posterior"]
    outside = _outside_support(draws, space)
    summary = az.summary(idata, var_names=[found[n] for n in draws.columns])
    divergences = None
    try:
        divergences = int(np.asarray(idata["sample_stats"]["diverging"]).sum())
    except Exception:  # noqa: BLE001 - no sample_stats or no divergence record
        divergences = None
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    n_chains = int(posterior.sizes.get("chain", 1))
    mapped = ", ".join(f"{name} = posterior {var!r}" if var != name else name for name, var in found.items()
                       if name in draws.columns)
    unused = sorted(set(posterior.data_vars) - set(found.values()))
    note = (f"Input uncertainty from the calibration posterior {path.name} ({len(draws)} draws from {n_chains} "
            f"chains of {mapped}); the other inputs keep their prior. "
            + (f"Posterior variables not used here: {', '.join(unused)}. " if unused else "")
            + ("; ".join(outside) + "." if outside else ""))
    return InputSource("posterior", note, path, digest, draws, summary.reset_index(names="variable"),
                       divergences, n_chains)


def _read_posterior(path: Path, wanted: Mapping[str, str], space: InputSpace, problems: list[str]
                    ) -> InputSource | None:
    """The posterior of one candidate file, or None (with the reason in ``problems``)."""
    if not path.is_file():
        problems.append(f"{path} does not exist")
        return None
    import arviz as az

    try:
        idata = az.from_netcdf(str(path))
        posterior = idata["posterior"]
    except Exception as exc:  # noqa: BLE001 - any unreadable file: say why and go on
        problems.append(f"{path}: not readable as ArviZ InferenceData ({type(exc).__name__}: {exc})")
        return None
    found = {name: var for name, var in wanted.items() if var in posterior.data_vars}
    if not found:
        problems.append(f"{path}: its posterior holds none of {sorted(set(wanted.values()))}")
        return None
    columns = _posterior_columns(path, posterior, found, problems)
    if not columns:
        return None
    return _posterior_source(path, idata, found, pd.DataFrame(columns), space)


def load_input_source(cfg: RiskConfig, study: Any) -> InputSource:
    """The prior, or the posterior draws of a calibration NetCDF (ArviZ ``InferenceData``).

    ``input_source = "prior"`` always uses the prior. ``"posterior"`` requires a file
    (``risk.posterior_file``, else the first NetCDF under ``reports/calibration/`` whose
    ``posterior`` group holds a variable named like an input or mapped by
    ``risk.posterior_variables``). ``"auto"`` uses such a file when there is one, else the prior.
    """
    if cfg.input_source == "prior":
        return InputSource("prior", "The prior of the study's [inputs] tables is used (risk.input_source = "
                                    "\"prior\").")
    wanted = {name: cfg.posterior_variables.get(name, name) for name in study.inputs.uncertain_names}
    problems: list[str] = []
    for path in _posterior_candidates(cfg, study):
        source = _read_posterior(path, wanted, study.inputs, problems)
        if source is not None:
            return source
    if cfg.input_source == "posterior":
        raise ValueError("risk.input_source = \"posterior\" but no usable posterior file: "
                         + ("; ".join(problems) or "none found under reports/calibration/"))
    where = "; ".join(problems) if problems else "no NetCDF under reports/calibration/"
    return InputSource("prior", f"No calibration posterior was found ({where}): the PRIOR of the study's [inputs] "
                                "tables is used.")


# ----------------------------------------------------------------------------------------------
# The design
# ----------------------------------------------------------------------------------------------
def _sampling_space(space: InputSpace, source: InputSource) -> InputSpace:
    """The space the design samples: the prior without the inputs the posterior replaces, plus
    one uniform column that picks a posterior draw."""
    if source.kind != "posterior":
        return space
    keep = [p for p in space.parameters if p.name not in source.draws.columns]
    draw = UncertainParameter.from_dict(DRAW, {"distribution": "uniform", "lower": 0.0, "upper": 1.0})
    return InputSpace(tuple(keep) + (draw,))


def surrogate_space(space: InputSpace, source: InputSource, envelope: Mapping[str, tuple[float, float]]
                     ) -> InputSpace:
    """The classifier's space: the prior (posterior inputs as moment-matched truncated normals:
    a draw index is not a smooth feature), plus the envelope settings, uniform."""
    params = [p for p in space.parameters if source.kind != "posterior" or p.name not in source.draws.columns]
    if source.kind == "posterior":
        for name in source.draws.columns:
            x = source.draws[name].to_numpy(dtype=float)
            sd = float(x.std(ddof=1)) if x.size > 1 else 0.0
            spec = ({"distribution": "constant", "value": float(x.mean())} if not sd > 0 else
                    {"distribution": "truncnormal", "mean": float(x.mean()), "sd": sd, "lower": float(x.min()),
                     "upper": float(x.max())})
            params.append(UncertainParameter.from_dict(name, spec))
    for name, (a, b) in envelope.items():
        params.append(UncertainParameter.from_dict(name, {"distribution": "uniform", "lower": a, "upper": b}))
    return InputSpace(tuple(params))


def _expand_draws(samples: pd.DataFrame, source: InputSource) -> pd.DataFrame:
    if source.kind != "posterior":
        return samples
    draws = source.draws
    index = np.minimum((samples[DRAW].to_numpy() * len(draws)).astype(int), len(draws) - 1)
    out = samples.copy()
    for name in draws.columns:
        out[name] = draws[name].to_numpy()[index]
    return out


def _with_settings(samples: pd.DataFrame, settings: Mapping[str, float], overrides: Mapping[str, Any]) -> pd.DataFrame:
    out = samples.copy()
    for name, value in settings.items():
        out[name] = float(value)
    for name in LUBRICATION_INPUTS:
        if name in overrides and name not in out.columns:
            out[name] = float(overrides[name])
    return out


def _finish(frame: pd.DataFrame) -> pd.DataFrame:
    """μ from the lubrication inputs (uqspline.physics.lubrication), as a sweep does."""
    if OIL_FLOW in frame.columns:
        cols = {n: frame[n].to_numpy(dtype=float) for n in LUBRICATION_INPUTS if n in frame.columns}
        frame = frame.copy()
        frame["mu"] = friction_from_inputs(cols, len(frame))
    return frame


def _labelled(frame: pd.DataFrame, block: str, map_name: str = "", level: float = math.nan, stage: int = 1,
              first: int = 0) -> pd.DataFrame:
    labels = pd.DataFrame({"block": block, "map": map_name, "level": level, "stage": stage,
                           "sample": np.arange(first, first + len(frame))})
    return pd.concat([labels, frame.reset_index(drop=True)], axis=1)


@dataclass(frozen=True, eq=False)
class _Sampler:
    """Prefixes of the study's seeded design (a Sobol' design of n points starts with the design
    of m < n points: the store then answers the shorter blocks from the longer ones)."""

    space: InputSpace
    source: InputSource
    method: str
    seed: int
    options: Mapping[str, Any]

    def draw(self, n: int, start: int = 0) -> pd.DataFrame:
        import warnings

        with warnings.catch_warnings():
            # a confirmation stage of e.g. 3072 samples is not a power of 2: scipy warns that the
            # balance of the Sobol' points is lost; the prefix is still the same sequence.
            warnings.filterwarnings("ignore", message="The balance properties of Sobol")
            u = unit_hypercube(start + n, self.space.dim, self.method, self.seed, **self.options)[start:]
        return _expand_draws(self.space.from_unit(u), self.source)


def derived_seed(seed: int, salt: str) -> int:
    """A seed of its own for a block (``salt``), derived from the design seed."""
    return int.from_bytes(hashlib.sha256(f"{seed}:{salt}".encode()).digest()[:4], "big")


def plan_risk_design(cfg: RiskConfig, study: Any, source: InputSource) -> pd.DataFrame:
    """The stage-1 design: label columns :data:`LABELS`, then the parameters (and ``mu``)."""
    sampler = _sampler(study, source)
    d = study.design
    blocks = [_labelled(_finish(_with_settings(sampler.draw(int(d.n)), cfg.reference, study.overrides)),
                        "reference")]
    for spec in cfg.maps:
        base = sampler.draw(spec.n)
        for level in spec.levels:
            frame = _with_settings(base, {**spec.fixed, spec.parameter: level}, study.overrides)
            blocks.append(_labelled(_finish(frame), "map", spec.name, level))
    if cfg.envelope_n:
        ext = InputSpace(tuple(sampler.space.parameters) + tuple(
            UncertainParameter.from_dict(k, {"distribution": "uniform", "lower": a, "upper": b})
            for k, (a, b) in cfg.envelope.items()))
        env = space_design(ext, cfg.envelope_n, method=d.method,
                           seed=derived_seed(int(d.seed), "envelope"), **d.options).samples
        others = {k: v for k, v in cfg.reference.items() if k not in cfg.envelope}
        blocks.append(_labelled(_finish(_with_settings(_expand_draws(env, source), others, study.overrides)),
                                "envelope"))
    if cfg.critical_n:
        structure = space_design(cfg.critical_space, cfg.critical_n, method=d.method,
                                 seed=derived_seed(int(d.seed), "critical"), **d.options).samples
        base = _with_settings(sampler.draw(cfg.critical_n), cfg.reference, study.overrides)
        blocks.append(_labelled(_finish(pd.concat([base.reset_index(drop=True), structure], axis=1)), "critical"))
    return pd.concat(blocks, ignore_index=True)



def _sampler(study: Any, source: InputSource) -> _Sampler:
    d = study.design
    return _Sampler(_sampling_space(study.inputs, source), source, d.method, int(d.seed), dict(d.options))


def confirmation_plan(cfg: RiskConfig, study: Any, source: InputSource, runs: pd.DataFrame) -> pd.DataFrame | None:
    """Stage 2: levels of an action map whose first ``n`` samples show no instability up to MCOS
    get ``confirm_n`` samples (the same sequence continued), so that a zero count can show
    P < target at the confidence (:func:`uqspline.uq.risk.samples_needed_for_zero_failures`)."""
    sampler = _sampler(study, source)
    blocks = []
    ok = runs[runs["status"] != FAILED]
    for spec in cfg.maps:
        if not spec.confirm_n:
            continue
        rows = ok[(ok["block"] == "map") & (ok["map"] == spec.name)]
        extra = None
        for level in spec.levels:
            at = rows[rows["level"] == level]
            if len(at) and not unstable(at, cfg.max_continuous_speed_rpm).any():
                if extra is None:
                    extra = sampler.draw(spec.confirm_n - spec.n, start=spec.n)
                frame = _with_settings(extra, {**spec.fixed, spec.parameter: level}, study.overrides)
                blocks.append(_labelled(_finish(frame), "map", spec.name, level, stage=2, first=spec.n))
    return pd.concat(blocks, ignore_index=True) if blocks else None


def block_names(plan: pd.DataFrame) -> pd.Series:
    """The block of each row as ``uqspline status`` names it: ``reference``, ``map torque``,
    ``envelope``, ``critical``, ``confirm map torque`` (stage 2)."""
    names = plan["block"].astype(str).where(plan["map"].astype(str) == "", plan["block"].astype(str) + " " + plan["map"].astype(str))
    return names.where(plan["stage"] != 2, "confirm " + names)


def status_blocks(study: Any) -> list[tuple[str, pd.DataFrame]]:
    """The stage-1 blocks of a risk study (name, model samples), before anything runs; the
    confirmations depend on the stage-1 results and are counted once recorded."""
    from uqspline.studies.kinds.risk.config import risk_config

    cfg = risk_config(study)
    design = plan_risk_design(cfg, study, load_input_source(cfg, study))
    return [(str(name), rows[model_columns(rows)]) for name, rows in design.groupby(block_names(design), sort=False)]


def model_columns(frame: pd.DataFrame) -> list[str]:
    """The columns of a block that the forward function reads (no labels, no lubrication inputs
    (their μ is a column), no posterior draw index, none left empty by the block)."""
    return [c for c in frame.columns if c not in LABELS and c not in LUBRICATION_INPUTS and c != DRAW
            and frame[c].notna().all()]


def unstable(rows: pd.DataFrame, speed_rpm: float) -> np.ndarray:
    """Unstable at ``speed_rpm``: a threshold found at or below it (censored rows are stable up
    to the top of the analysed range, which the speeds of this module never exceed)."""
    return (~rows["censored"].to_numpy(dtype=bool)) & (rows["threshold_speed_rpm"].to_numpy(dtype=float) <= speed_rpm)

