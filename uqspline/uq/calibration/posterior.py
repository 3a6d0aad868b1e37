"""Reading posteriors: NetCDF files, draws, summaries, divergences and what the data identify."""
from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from uqspline.uq.calibration.priors import PARAMETERS, PriorSpec
from uqspline.uq.calibration.samplers import SamplerResult

__all__ = ["divergences", "identification", "load_posterior", "posterior_draws", "posterior_summary",
           "sampler_agreement", "where_divergent", "write_posterior"]


def load_posterior(path: str | Path):
    """Read a posterior NetCDF written by the study. Access groups as ``idata["posterior"]``,
    ``idata["sample_stats"]`` (works for ArviZ 0.x InferenceData and 1.x DataTree)."""
    import arviz as az

    return az.from_netcdf(str(path))


def posterior_draws(idata, name: str) -> np.ndarray:
    """All draws of a variable, chains stacked: (chains·draws, ...)."""
    v = idata["posterior"][name]
    arr = np.asarray(v.values)
    return arr.reshape((-1,) + arr.shape[2:])


def posterior_summary(result: SamplerResult, priors: Mapping[str, PriorSpec] | None = None,
                      var_names: Sequence[str] = PARAMETERS) -> pd.DataFrame:
    """Mean, sd, 5 %/50 %/95 % quantiles, R-hat, bulk and tail ESS (ArviZ) per parameter, with
    the prior's quantiles beside them."""
    import arviz as az

    idata = result.idata
    names = [v for v in var_names if v in idata["posterior"]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        diag = az.summary(idata, var_names=names, kind="diagnostics", round_to="none")
    rows = []
    for v in names:
        x = posterior_draws(idata, v)
        q05, q50, q95 = np.quantile(x, [0.05, 0.5, 0.95])
        row = {"run": result.label, "sampler": result.sampler, "predictor": result.predictor,
               "amplitude_law": result.amplitude_law, "parameter": v, "mean": float(x.mean()), "sd": float(x.std()),
               "q05": q05, "median": q50, "q95": q95,
               "r_hat": float(diag.loc[v, "r_hat"]), "ess_bulk": float(diag.loc[v, "ess_bulk"]),
               "ess_tail": float(diag.loc[v, "ess_tail"])}
        if priors is not None and v in priors:
            pq = priors[v].quantiles()
            row.update(prior_q05=pq[0], prior_median=pq[1], prior_q95=pq[2])
        rows.append(row)
    return pd.DataFrame(rows)


def divergences(result: SamplerResult) -> int:
    """Number of divergent NUTS transitions (0 for SMC)."""
    stats = result.idata["sample_stats"]
    return int(np.asarray(stats["diverging"].values).sum()) if "diverging" in stats else 0


def where_divergent(result: SamplerResult) -> pd.DataFrame:
    """Where the divergent NUTS transitions sit: per parameter, the median of the divergent
    draws against the median and the 5-95 % range of all draws, and the divergences per chain
    (a funnel shows as divergent draws crowded at one end of a scale parameter, often in one
    chain). Empty without divergences."""
    stats = result.idata["sample_stats"]
    if "diverging" not in stats:
        return pd.DataFrame()
    div = np.asarray(stats["diverging"].values, dtype=bool)
    if not div.any():
        return pd.DataFrame()
    flat = div.reshape(-1)
    per_chain = " ".join(str(int(c)) for c in div.sum(axis=1))
    rows = []
    for v in PARAMETERS:
        if v not in result.idata["posterior"]:
            continue
        x = posterior_draws(result.idata, v)
        q05, q50, q95 = np.quantile(x, [0.05, 0.5, 0.95])
        rows.append({"run": result.label, "parameter": v, "divergences": int(flat.sum()),
                     "divergences_per_chain": per_chain, "median_divergent": float(np.median(x[flat])),
                     "median_all": q50, "q05_all": q05, "q95_all": q95})
    return pd.DataFrame(rows)


def identification(summary: pd.DataFrame, priors: Mapping[str, PriorSpec]) -> pd.DataFrame:
    """What the data identify, per run under ``priors`` (wider-prior runs are left out) and
    parameter: posterior sd / prior sd, the shift of the mean in prior sd, and a verdict —
    ``not informed`` (sd ratio ≥ 0.9 and shift < 0.2: the posterior is the prior), ``identified``
    (sd ratio < 0.5), else ``partly informed`` (e.g. bounded on one side)."""
    rows = []
    moments = {}
    for v, p in priors.items():
        x = p.draw(20000, 0)
        moments[v] = (float(x.mean()), float(x.std()))
    for _, r in summary.iterrows():
        if r.parameter not in moments or str(r.run).endswith("_wide_prior"):
            continue
        m, sd = moments[r.parameter]
        ratio, shift = float(r["sd"]) / sd, abs(float(r["mean"]) - m) / sd
        verdict = ("not informed" if ratio >= 0.9 and shift < 0.2 else "identified" if ratio < 0.5
                   else "partly informed")
        rows.append({"run": r.run, "amplitude_law": r.amplitude_law, "parameter": r.parameter,
                     "posterior_sd_over_prior_sd": ratio, "mean_shift_in_prior_sd": shift, "verdict": verdict})
    return pd.DataFrame(rows)


def sampler_agreement(summary: pd.DataFrame) -> pd.DataFrame:
    """Posterior means of each run against the NUTS-on-surrogate run, in its posterior sd."""
    ref = summary[summary.run == "nuts_surrogate"].set_index("parameter")
    rows = []
    if ref.empty:
        return pd.DataFrame(rows)
    for run, sub in summary.groupby("run", sort=False):
        if run == "nuts_surrogate":
            continue
        for _, r in sub.iterrows():
            if r.parameter not in ref.index:
                continue
            sd = ref.loc[r.parameter, "sd"]
            rows.append({"run": run, "parameter": r.parameter, "mean": r["mean"], "reference_mean": ref.loc[r.parameter, "mean"],
                         "reference_sd": sd, "difference_in_reference_sd": (r["mean"] - ref.loc[r.parameter, "mean"]) / sd,
                         "sd_ratio": r["sd"] / sd})
    return pd.DataFrame(rows)


def write_posterior(idata, path: str | Path) -> Path:
    """Write ``idata`` as NetCDF to ``path`` (through a temporary file: a reader never sees half
    a file); :func:`load_posterior` reads it back."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    idata.to_netcdf(str(tmp))
    tmp.replace(path)
    return path
