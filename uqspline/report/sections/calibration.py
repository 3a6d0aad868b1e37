"""The calibration report: its figures and its section of a :class:`uqspline.report.page.Report`.

Everything here receives computed results — posterior draws as arrays by parameter, the tables
of :mod:`uqspline.uq.calibration` — and draws or lays them out; nothing is sampled or fitted.
:func:`calibration_figures` builds the figures of a study (name → (figure, caption)) and
:func:`add_calibration_section` adds the section, one small function per block: the verdict and
the warnings (:mod:`.calibration_verdict`), a table of contents, what the data identify and which
amplitude law the evidence prefers, data, priors, surrogate, divergences, evidence, the figures
(ArviZ trace, rank, pair with divergences and PPC plots among them); in the appendix the long
tables: posterior summaries, identification, diagnostics, agreement, model forms, predictive
check, adequacy.
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from uqspline.report.sections.calibration_verdict import (MAX_R_HAT, MIN_ESS_BULK, add_model_warnings,
                                                          diagnostic_problems, set_calibration_verdict)

if TYPE_CHECKING:
    from uqspline.report.page import Report
    from uqspline.uq.calibration import CalibrationData, PriorSpec, ThresholdSurrogate

__all__ = ["MAX_R_HAT", "MIN_ESS_BULK", "add_calibration_section", "calibration_figures", "diagnostic_problems",
           "group", "has_divergence_record", "plot_pair_divergences", "plot_pairs", "plot_posteriors", "plot_ppc",
           "plot_predictive", "plot_rank", "plot_surrogate_validation", "plot_trace", "preferred_law_sentence",
           "with_posterior_predictive"]

#: Draws by parameter name (chains stacked), e.g. of one posterior.
Draws = Mapping[str, np.ndarray]

_LABELS = {"mu": "friction coefficient μ", "clearance_scale": "clearance / design value",
           "sfd_gas_fraction": "log10(1 − β0)", "discrepancy_sd_rpm": "discrepancy sd (r/min)"}


def _display(name: str, x):
    """β0 is shown as log10(1 − β0): near 1 its decades are what matter."""
    x = np.asarray(x, dtype=float)
    return np.log10(np.clip(1.0 - x, 1e-300, None)) if name == "sfd_gas_fraction" else x


# ----------------------------------------------------------------------------------------------
# Figures
# ----------------------------------------------------------------------------------------------
def plot_posteriors(posteriors: Mapping[str, Draws], prior: Draws) -> Figure:
    """Posterior histograms of every parameter of ``prior`` per run (label → draws), with the
    prior's draws beside them."""
    names = list(prior)
    fig = Figure(figsize=(4.0 * len(names), 3.4))
    axes = fig.subplots(1, len(names))
    for ax, v in zip(axes, names):
        shown = _display(v, prior[v])
        lo, hi = np.quantile(shown, [0.002, 0.998])
        for draws in posteriors.values():
            x = _display(v, draws[v])
            lo, hi = min(lo, np.quantile(x, 0.002)), max(hi, np.quantile(x, 0.998))
        bins = np.linspace(lo, hi, 50)
        ax.hist(shown, bins=bins, density=True, histtype="stepfilled", color="0.85", label="prior")
        for label, draws in posteriors.items():
            ax.hist(_display(v, draws[v]), bins=bins, density=True, histtype="step", lw=1.4, label=label)
        ax.set_xlabel(_LABELS[v])
        ax.set_yticks([])
    axes[0].legend(fontsize="x-small")
    fig.tight_layout()
    return fig


def plot_pairs(label: str, draws: Draws) -> Figure:
    """Pair plot of the posterior draws of one run: which combinations the data identify."""
    names = list(draws)
    k = len(names)
    x = {v: _display(v, draws[v]) for v in names}
    fig = Figure(figsize=(2.3 * k, 2.3 * k))
    axes = fig.subplots(k, k)
    for i, vi in enumerate(names):
        for j, vj in enumerate(names):
            ax = axes[i, j]
            if j > i:
                ax.axis("off")
                continue
            if i == j:
                ax.hist(x[vi], bins=40, color="C0", alpha=0.8)
                ax.set_yticks([])
            else:
                ax.plot(x[vj], x[vi], ".", ms=1.5, alpha=0.3, color="C0")
            if i == k - 1:
                ax.set_xlabel(_LABELS[vj], fontsize="small")
            if j == 0 and i > 0:
                ax.set_ylabel(_LABELS[vi], fontsize="small")
    fig.suptitle(f"posterior pairs: {label}", fontsize="small")
    fig.tight_layout()
    return fig


def plot_predictive(replicates: Mapping[str, np.ndarray], data: "CalibrationData") -> Figure:
    """Replicated outcomes per test (violin of replicated thresholds; the share of stable
    replicates above the censoring line) against the observations; ``replicates``: run label →
    (draws, tests) array of replicated thresholds, r/min."""
    labels = list(replicates)
    d = data
    fig = Figure(figsize=(max(6.0, 1.6 * d.n * len(labels) / 2), 4.0))
    ax = fig.subplots()
    width = 0.8 / len(labels)
    for k, lab in enumerate(labels):
        _predictive_run(ax, replicates[lab], d, k, lab, (k - (len(labels) - 1) / 2) * width, width)
    for i in range(d.n):
        if d.observed[i]:
            ax.plot(i, d.value_rpm[i], "k*", ms=10, label="observed threshold" if i == 0 else None)
        else:
            ax.annotate("stable", (i, d.max_tested_speed_rpm[i]), xytext=(i, d.max_tested_speed_rpm[i] + 600),
                        ha="center", fontsize="small", arrowprops={"arrowstyle": "->"})
    ax.axhline(float(np.max(d.max_tested_speed_rpm)), color="0.4", lw=0.8, ls="--")
    ax.set_xticks(range(d.n), [f"{t}\nT = {q:g} N·m" for t, q in zip(d.test_id, d.torque_Nm)], fontsize="small")
    ax.set_ylabel("threshold speed (r/min)\nbars: P(stable) × 400 above the max tested speed")
    ax.legend(fontsize="x-small", loc="lower left")
    fig.tight_layout()
    return fig


def _predictive_run(ax, rep: np.ndarray, d: "CalibrationData", k: int, label: str, offset: float,
                    width: float) -> None:
    """One run of :func:`plot_predictive`: a violin per test and the bar of stable replicates."""
    for i in range(d.n):
        pos = i + offset
        unstable = rep[:, i][rep[:, i] < d.max_tested_speed_rpm[i] - 1e-9]
        if unstable.size > 5:
            parts = ax.violinplot([unstable], positions=[pos], widths=width * 0.9, showextrema=False)
            for b in parts["bodies"]:
                b.set_facecolor(f"C{k}")
                b.set_alpha(0.5)
        p = np.mean(rep[:, i] >= d.max_tested_speed_rpm[i] - 1e-9)
        ax.bar(pos, 400 * p, bottom=d.max_tested_speed_rpm[i], width=width * 0.9, color=f"C{k}", alpha=0.7,
               label=label if i == 0 else None)
        ax.text(pos, d.max_tested_speed_rpm[i] + 400 * p + 20, f"{p:.2f}", ha="center", fontsize="x-small")


def plot_surrogate_validation(table: pd.DataFrame, limit_rpm: float) -> Figure:
    """Surrogate threshold against the full model's at the validation pairs."""
    fig = Figure(figsize=(4.6, 4.4))
    ax = fig.subplots()
    ax.plot(table["threshold_model_rpm"], table["threshold_surrogate_rpm"], ".", ms=3, alpha=0.6)
    lo = float(np.nanmin(table["threshold_model_rpm"]))
    ax.plot([lo, limit_rpm], [lo, limit_rpm], "k-", lw=0.8)
    ax.set_xlabel("full model threshold (r/min)")
    ax.set_ylabel("surrogate threshold (r/min)")
    fig.tight_layout()
    return fig


#: The parameters ArviZ's trace and rank plots show (the calibrated ones, not the derived ones).
_TRACED = ("mu", "clearance_scale", "sfd_gas_fraction", "discrepancy_sd_rpm")


def group(idata: Any, name: str) -> Any:
    """The group ``name`` of an InferenceData (ArviZ 0.x) or DataTree (ArviZ 1.x), or None."""
    try:
        return idata[name]
    except (KeyError, AttributeError, TypeError):
        return None


def _traced(idata: Any) -> list[str]:
    posterior = group(idata, "posterior")
    return [v for v in _TRACED if posterior is not None and v in posterior]


def plot_trace(idata: Any) -> Figure:
    """ArviZ's trace plot (density per chain and the draws in order) of the calibrated parameters."""
    import arviz as az

    names = _traced(idata)
    fig = Figure(figsize=(9.0, 2.0 * len(names)), layout="constrained")
    az.plot_trace(idata, var_names=names, axes=fig.subplots(len(names), 2, squeeze=False), compact=False)
    return fig


def plot_rank(idata: Any) -> Figure:
    """ArviZ's rank plot: per chain, the histogram of the draws' ranks over all chains; flat bars
    mean the chains sample the same distribution."""
    import arviz as az

    names = _traced(idata)
    fig = Figure(figsize=(3.2 * len(names), 3.0), layout="constrained")
    az.plot_rank(idata, var_names=names, ax=fig.subplots(1, len(names), squeeze=False)[0])
    return fig


def has_divergence_record(idata: Any) -> bool:
    """Whether ``idata`` records which transitions diverged (NUTS does, SMC does not)."""
    stats = group(idata, "sample_stats")
    return stats is not None and "diverging" in stats


def plot_pair_divergences(idata: Any) -> Figure:
    """ArviZ's pair plot of the calibrated parameters with the divergent transitions in red: where
    they crowd is where the sampler could not follow the posterior."""
    import arviz as az

    names = _traced(idata)
    k = len(names)
    fig = Figure(figsize=(2.4 * (k - 1), 2.4 * (k - 1)), layout="constrained")
    az.plot_pair(idata, var_names=names, divergences=True, ax=fig.subplots(k - 1, k - 1, squeeze=False),
                 scatter_kwargs={"alpha": 0.3, "s": 3}, divergences_kwargs={"color": "red", "markersize": 4})
    return fig


def with_posterior_predictive(idata: Any, replicates: np.ndarray, name: str = "threshold_rpm") -> bool:
    """Add the replicated tests ((chains·draws, tests), r/min) to ``idata`` as its
    ``posterior_predictive`` group, beside the ``observed_data`` variable ``name``, so that
    ArviZ's PPC plot reads them; False (nothing added) when the shapes do not fit."""
    import xarray as xr

    posterior, observed = group(idata, "posterior"), group(idata, "observed_data")
    if posterior is None or observed is None or name in (group(idata, "posterior_predictive") or {}):
        return False
    chains, draws = posterior.sizes["chain"], posterior.sizes["draw"]
    dims = observed[name].dims
    rep = np.asarray(replicates, dtype=float)
    if rep.shape != (chains * draws, observed[name].size) or len(dims) != 1:
        return False
    ds = xr.Dataset({name: (("chain", "draw", dims[0]), rep.reshape(chains, draws, -1))},
                    coords={"chain": posterior["chain"].values, "draw": posterior["draw"].values,
                            dims[0]: observed[dims[0]].values})
    if hasattr(idata, "add_groups"):
        idata.add_groups(posterior_predictive=ds)
    else:  # an ArviZ 1.x DataTree
        idata["posterior_predictive"] = xr.DataTree(ds)
    return True


def plot_ppc(idata: Any, table: pd.DataFrame, label: str, name: str = "threshold_rpm") -> Figure:
    """Posterior predictive against the observed thresholds: ArviZ's PPC plot (empirical CDFs of the
    tests, replicated and observed) when ``idata`` has ``posterior_predictive`` and
    ``observed_data`` groups holding ``name``; else the replicated 5–95 % interval and median of
    each test (rows of ``table``, the posterior-predictive table of run ``label``) against the
    observed threshold."""
    import arviz as az

    pp, observed = group(idata, "posterior_predictive"), group(idata, "observed_data")
    if pp is not None and observed is not None and name in pp and name in observed:
        # one replicated value per test and draw: the tests are pooled into one empirical CDF (with
        # five tests a density would be a guess), each replicate's CDF beside the observed one
        fig = Figure(figsize=(6.4, 3.8), layout="constrained")
        ax = fig.subplots()
        az.plot_ppc(idata, var_names=[name], kind="cumulative", num_pp_samples=100, random_seed=0, ax=ax)
        ax.set_xlabel("threshold speed, tests pooled (r/min)", fontsize="small")
        ax.set_title(f"ArviZ posterior predictive check, {label}", fontsize="small")
        return fig
    rows = table[table["run"] == label].reset_index(drop=True)
    fig = Figure(figsize=(max(5.0, 1.2 * len(rows)), 3.8), layout="constrained")
    ax = fig.subplots()
    x = np.arange(len(rows))
    med = rows["replicate_median_rpm"].to_numpy(dtype=float)
    err = [med - rows["replicate_q05_rpm"].to_numpy(dtype=float), rows["replicate_q95_rpm"].to_numpy(dtype=float) - med]
    ax.errorbar(x, med, yerr=err, fmt="o", capsize=4, label="replicated: median, 5–95 %")
    ax.plot(x, rows["observed_rpm"], "k*", ms=10, label="observed threshold")
    ax.set_xticks(x, rows["test_id"])
    ax.set_ylabel("threshold speed (r/min)")
    ax.set_title(f"Posterior predictive check, {label}", fontsize="small")
    ax.legend(fontsize="x-small")
    return fig


def calibration_figures(*, posteriors: Mapping[str, Draws], prior: Draws, replicates: Mapping[str, np.ndarray],
                        data: "CalibrationData", wide: tuple[str, Draws, Draws, float] | None = None,
                        surrogate_validation: tuple[pd.DataFrame, float] | None = None,
                        traces: Mapping[str, Any] | None = None,
                        ppc: pd.DataFrame | None = None) -> dict[str, tuple[Figure, str]]:
    """The figures of a calibration study, file name → (figure, caption).

    ``posteriors``: the main runs (label → draws), ``prior``: their prior's draws;
    ``replicates``: label → replicated tests of (at least) those runs; ``wide``: (label,
    posterior draws, prior draws, spread factor) of the run under the wider priors;
    ``surrogate_validation``: the surrogate's validation table and its speed limit, r/min;
    ``traces``: label → ArviZ InferenceData of the runs to show trace, rank, pair and PPC plots of;
    ``ppc``: the posterior-predictive table (the PPC plot of a run without that group).
    """
    figs: dict[str, tuple[Figure, str]] = {}
    if posteriors:
        figs["posteriors.png"] = (plot_posteriors(posteriors, prior),
                                  "Posterior of each parameter per sampler and model form; prior in grey.")
    if wide is not None:
        label, draws, wide_prior, factor = wide
        figs["posterior_wide_prior.png"] = (plot_posteriors({label: draws}, wide_prior),
                                            f"Posterior under priors {factor:g}x wider "
                                            "(on the log or logit scale); that prior in grey.")
    for label, draws in posteriors.items():
        figs[f"pairs_{label}.png"] = (plot_pairs(label, draws), f"Pair plot of the posterior, {label}.")
    if posteriors:
        figs["posterior_predictive.png"] = (
            plot_predictive({label: replicates[label] for label in posteriors}, data),
            "Posterior predictive check per test: replicated thresholds (violins, unstable replicates) and "
            "the probability that a replicated run stays stable (bars above the highest tested speed).")
    if surrogate_validation is not None:
        figs["surrogate_validation.png"] = (plot_surrogate_validation(*surrogate_validation),
                                            "Surrogate against the full model at prior draws x tests.")
    for label, idata in (traces or {}).items():
        figs[f"trace_{label}.png"] = (plot_trace(idata), f"ArviZ trace plot, {label}: density per chain (left) and "
                                      "the draws in order (right); chains that disagree or drift have not converged.")
        figs[f"rank_{label}.png"] = (plot_rank(idata), f"ArviZ rank plot, {label}: per chain the ranks of its draws "
                                     "among all chains; bars far from flat (the dashed line) mean poor mixing.")
        if group(idata, "posterior_predictive") is not None or ppc is not None:
            figs[f"ppc_{label}.png"] = (plot_ppc(idata, ppc if ppc is not None else pd.DataFrame(), label),
                                        f"Posterior predictive check, {label}: per test, thresholds replicated from the "
                                        "posterior against the observed one (for a stable test, the highest tested speed).")
        if has_divergence_record(idata):
            n = int(group(idata, "sample_stats")["diverging"].sum())
            figs[f"pairs_divergences_{label}.png"] = (
                plot_pair_divergences(idata), f"ArviZ pair plot, {label}, with its {n} divergent transitions in red.")
    return figs


# ----------------------------------------------------------------------------------------------
# The section
# ----------------------------------------------------------------------------------------------
def add_calibration_section(report: "Report", *, data: "CalibrationData", priors: Mapping[str, "PriorSpec"],
                            summary: pd.DataFrame, diagnostics: pd.DataFrame, ppc: pd.DataFrame, fits: pd.DataFrame,
                            agreement: pd.DataFrame, identified: pd.DataFrame,
                            comparison: pd.DataFrame | None = None, surrogate: "ThresholdSurrogate | None" = None,
                            posterior_check: Mapping[str, Any] | None = None,
                            figures: Mapping[str, tuple[Path, str]] | None = None,
                            divergent: pd.DataFrame | None = None) -> None:
    """Add the calibration section (data, priors, posteriors, diagnostics, predictive checks,
    model forms, adequacy) to ``report``. The tables are those of :mod:`uqspline.uq.calibration`:
    ``summary`` (posterior_summary), ``identified`` (identification), ``diagnostics``, ``ppc``
    (posterior_predictive_table), ``fits`` (best_fit_misfit), ``agreement``
    (sampler_agreement), ``comparison`` (model_comparison), ``divergent`` (where_divergent);
    ``figures``: name → (PNG path, caption)."""
    set_calibration_verdict(report, summary=summary, identified=identified, diagnostics=diagnostics,
                            surrogate=surrogate)
    report.add_contents()
    report.add_heading("Calibration against the tests")
    add_model_warnings(report, diagnostics, surrogate, posterior_check)
    if not identified.empty:
        _add_identification_text(report, identified)
    if comparison is not None and not comparison.empty:
        report.add_paragraph(preferred_law_sentence(comparison))
    _add_data(report, data)
    _add_priors(report, priors)
    if surrogate is not None:
        _add_surrogate(report, surrogate, posterior_check)
    if divergent is not None and not divergent.empty:
        _add_divergences(report, divergent)
    if comparison is not None and not comparison.empty and "evidence_source" in comparison:
        _add_evidence_notes(report, comparison)
    if figures:
        report.add_heading("Figures")
    for path, caption in (figures or {}).values():
        report.add_figure(path, caption)
    _add_long_tables(report, summary=summary, identified=identified, diagnostics=diagnostics, agreement=agreement,
                     comparison=comparison, ppc=ppc, fits=fits)


def _add_long_tables(report: "Report", *, summary: pd.DataFrame, identified: pd.DataFrame, diagnostics: pd.DataFrame,
                     agreement: pd.DataFrame, comparison: pd.DataFrame | None, ppc: pd.DataFrame,
                     fits: pd.DataFrame) -> None:
    """The appendix: posterior summaries, identification, diagnostics, agreement, model forms,
    predictive check and adequacy, one table each."""
    report.start_appendix("Appendix: the long tables")
    cols = ["run", "parameter", "mean", "sd", "q05", "median", "q95", "prior_q05", "prior_q95", "r_hat", "ess_bulk",
            "ess_tail"]
    report.add_table(summary[[c for c in cols if c in summary.columns]], "Posterior summaries (90 % equal-tailed intervals)")
    if not identified.empty:
        report.add_table(identified, "What the data identify: posterior against prior spread, per run")
    _add_diagnostics(report, diagnostics)
    if not agreement.empty:
        report.add_table(agreement, "Posterior means against NUTS on the surrogate (in its posterior sd)")
    if comparison is not None and not comparison.empty:
        report.add_table(comparison, "Model forms compared: SMC log marginal likelihood, predictive fit, best fit")
    report.add_table(ppc, "Posterior predictive check per test")
    report.add_table(fits, "Model adequacy: best-fitting draw with measurement noise only")


def _add_data(report: "Report", data: "CalibrationData") -> None:
    """What the tests are and how each enters the likelihood, and their table."""
    report.add_paragraph(
        f"{data.n} tests, each one likelihood term: {int(data.observed.sum())} observed thresholds (normal), "
        f"{int((~data.observed).sum())} stable runs (right-censored at the highest tested speed). "
        "Locking (μT at or above the slip threshold) is the model's explanation of a stable run, not an extra datum.")
    report.add_table(data.to_frame().drop(columns="source"), "Data")


def _add_priors(report: "Report", priors: Mapping[str, "PriorSpec"]) -> None:
    """The priors and why."""
    report.add_table(pd.DataFrame([{"parameter": k, "distribution": p.distribution,
                                    "fields": ", ".join(f"{a} = {b:g}" for a, b in p.params.items()),
                                    "why": p.description} for k, p in priors.items()]), "Priors")


def _add_surrogate(report: "Report", surrogate: "ThresholdSurrogate", posterior_check: Mapping[str, Any] | None) -> None:
    """The surrogate of the NUTS path and its error against the full model."""
    v = surrogate.validation
    report.add_paragraph(
        f"Surrogate (NUTS path): PCEs of the log decrement at {', '.join(f'{x:g}' for x in surrogate.speeds_rpm)} r/min, "
        f"threshold by quadratic root in wn/Ω. Against the full model at prior draws: RMSE {v.get('rmse_rpm', float('nan')):.1f} r/min "
        f"(max {v.get('max_abs_error_rpm', float('nan')):.1f}, n = {v.get('n', 0)}), added to the noise"
        + (f"; at posterior draws RMSE {posterior_check.get('rmse_rpm', float('nan')):.1f} r/min." if posterior_check else "."))


def _add_identification_text(report: "Report", ident: pd.DataFrame) -> None:
    """What the data identify, in words, for the first run (the table comes later)."""
    main = ident[ident.run == ident.run.iloc[0]]
    words = "; ".join(f"{r.parameter} {r.verdict} (sd ratio {r.posterior_sd_over_prior_sd:.2f})"
                      for r in main.itertuples())
    text = f"What the data identify ({main.run.iloc[0]}, amplitude law {main.amplitude_law.iloc[0]}): {words}."
    clear = main[(main.parameter == "clearance_scale") & (main.verdict == "not informed")]
    if len(clear) and main.amplitude_law.iloc[0] == "X0":
        text += (" Under the X0 law the clearance does not enter the friction damping (CL has no clearance, and "
                 "CA depends on it only through a ratio in which it cancels): its posterior is its prior.")
    report.add_paragraph(text)


def preferred_law_sentence(comparison: pd.DataFrame) -> str:
    """One sentence: which amplitude law the SMC evidence prefers, by how many nats."""
    column = ("log_marginal_likelihood_preferred" if "log_marginal_likelihood_preferred" in comparison
              else "log_marginal_likelihood")
    best = comparison.groupby("amplitude_law")[column].max().dropna().sort_values(ascending=False)
    if len(best) == 0:
        return "No model form has an evidence estimate: the page cannot say which amplitude law the data prefer."
    if len(best) == 1:
        return (f"Only the {best.index[0]} amplitude law was compared: the evidence cannot prefer one amplitude law "
                "over another here.")
    gap = float(best.iloc[0] - best.iloc[1])
    strength = "strongly" if gap > 3 else "positively" if gap > 1 else "barely"
    return (f"The evidence {strength} prefers the {best.index[0]} amplitude law: its log marginal likelihood is "
            f"{gap:.1f} nats above that of the {best.index[1]} law (log Bayes factor; above 1 is positive and above 3 "
            "strong evidence on Kass and Raftery's scale), from the model-comparison table.")


def _add_diagnostics(report: "Report", diagnostics: pd.DataFrame) -> None:
    """Sampler diagnostics, model runs and the evidence per run."""
    dcols = [c for c in ["run", "draws", "divergences", "max_r_hat", "min_ess_bulk", "min_ess_tail",
                         "model_runs", "forward_calls", "log_marginal_likelihood", "log_marginal_likelihood_chains",
                         "log_predictive_density"] if c in diagnostics.columns]
    report.add_table(diagnostics[dcols], "Sampler diagnostics, model runs and model-form evidence")


def _add_divergences(report: "Report", divergent: pd.DataFrame) -> None:
    """Where the divergent NUTS transitions sit."""
    report.add_paragraph(
        "Divergent NUTS transitions, where they sit: the median of the divergent draws against all draws "
        "(divergent draws crowded at small discrepancy sd, in one chain, are the funnel between the "
        "discrepancy sd and the residual damping it lets the thresholds pin down; compare the run with its "
        "SMC counterpart in the agreement table).")
    report.add_table(divergent, "Where the divergences are")


def _add_evidence_notes(report: "Report", comparison: pd.DataFrame) -> None:
    """A note per model form whose SMC chains disagree on the evidence, saying which estimate is used."""
    for _, row in comparison.iterrows():
        if not row["evidence_reliable"]:
            report.add_paragraph(
                f"{row['run']}: the SMC chains disagree on the log marginal likelihood (spread "
                f"{row['log_marginal_likelihood_chain_spread']:.1f} nats, or a chain failed): started from the prior "
                "they did not find the same likelihood region. The comparison uses "
                + ("the estimate re-weighted from the wider-prior run "
                   f"({row['log_marginal_likelihood_preferred']:.2f}, importance ESS {row.get('reweighting_ess', float('nan')):.0f})."
                   if row["evidence_source"] == "reweighted_from_wide_prior" else
                   "SMC's own estimate all the same (no reliable wider-prior run): treat it as a rough bound."))
