"""The calibration page: what the data identify comes before the long tables, the evidence's
preferred amplitude law is said in a sentence, and unconverged runs carry a warning."""
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from uqspline.report.page import Report
from uqspline.report.sections.calibration import add_calibration_section, diagnostic_problems, preferred_law_sentence
from uqspline.uq import calibration as cal
from uqspline.uq.calibration.data import load_calibration_data

TABLES = Path(__file__).resolve().parents[1] / "reports" / "calibration"


def _section(diagnostics: pd.DataFrame, comparison: pd.DataFrame) -> str:
    report = Report("Calibration")
    read = lambda name: pd.read_csv(TABLES / name)  # noqa: E731
    add_calibration_section(report, data=load_calibration_data(series=["table4_torque"]), priors=cal.default_priors(),
                            summary=read("posterior_summary.csv"), diagnostics=diagnostics,
                            ppc=read("posterior_predictive.csv"), fits=read("best_fit_misfit.csv"),
                            agreement=read("sampler_agreement.csv"), identified=read("identification.csv"),
                            comparison=comparison)
    return report.markdown()


@pytest.fixture(scope="module")
def tables():
    return pd.read_csv(TABLES / "diagnostics.csv"), pd.read_csv(TABLES / "model_comparison.csv")


def test_what_the_data_identify_comes_before_the_first_table(tables):
    page = _section(*tables)
    assert page.index("What the data identify (") < page.index("**Table 1.**")
    sentence = preferred_law_sentence(tables[1])
    assert page.replace("\\", "").index(sentence) < page.replace("\\", "").index("**Table 1.**")


def test_an_unconverged_run_gets_a_warning_and_converged_ones_do_not(tables):
    diagnostics, comparison = tables
    good = diagnostics.assign(divergences=0, max_r_hat=1.001, min_ess_bulk=2000.0)
    assert "**Warning:**" not in _section(good, comparison)
    bad = pd.concat([good, good.iloc[[0]].assign(run="smc_bad", max_r_hat=1.55, min_ess_bulk=3.7, divergences=2)])
    warnings = [line.replace("\\", "") for line in _section(bad, comparison).splitlines()
                if line.startswith("> **Warning:**")]
    assert len(warnings) == 1 and "smc_bad" in warnings[0]
    assert "R-hat 1.5500 > 1.01" in warnings[0] and "ESS 3.7 < 400" in warnings[0] and "2 divergent" in warnings[0]
    assert diagnostic_problems({"max_r_hat": 1.0101, "min_ess_bulk": 400.0, "divergences": 0}) == ["max R-hat 1.0101 > 1.01"]


def test_the_sentence_names_the_amplitude_law_with_the_larger_evidence(tables):
    comparison = tables[1].head(1).assign(amplitude_law="X0")
    assert "Only the X0 amplitude law" in preferred_law_sentence(comparison)
    other = comparison.assign(run="smc_clearance", amplitude_law="clearance",
                              log_marginal_likelihood_preferred=comparison["log_marginal_likelihood_preferred"] + 2.0)
    sentence = preferred_law_sentence(pd.concat([comparison, other]))
    assert sentence.startswith("The evidence positively prefers the clearance amplitude law")
    assert "2.0 nats above that of the X0 law" in sentence


def test_trace_and_rank_plots_are_arviz_figures_of_the_calibrated_parameters():
    import arviz as az
    import matplotlib.pyplot as plt

    from uqspline.report.sections.calibration import plot_rank, plot_trace

    rng = np.random.default_rng(0)
    idata = az.from_dict(posterior={"mu": rng.normal(0.2, 0.01, (2, 100)),
                                    "clearance_scale": rng.normal(1.0, 0.1, (2, 100))})
    before = plt.get_fignums()
    trace, rank = plot_trace(idata), plot_rank(idata)
    assert len(trace.axes) == 4 and len(rank.axes) == 2
    assert [ax.get_title() for ax in rank.axes] == ["mu", "clearance_scale"]
    assert plt.get_fignums() == before  # nothing through pyplot


def test_the_pair_plot_marks_the_divergent_transitions():
    import arviz as az

    from uqspline.report.sections.calibration import has_divergence_record, plot_pair_divergences

    rng = np.random.default_rng(1)
    diverging = np.zeros((2, 100), dtype=bool)
    diverging[0, :7] = True
    posterior = {"mu": rng.normal(0.2, 0.01, (2, 100)), "sfd_gas_fraction": rng.normal(0.99, 1e-3, (2, 100))}
    idata = az.from_dict(posterior=posterior, sample_stats={"diverging": diverging})
    assert has_divergence_record(idata)
    assert not has_divergence_record(az.from_dict(posterior={"mu": rng.normal(size=(2, 10))}))
    (ax,) = plot_pair_divergences(idata).axes
    marked = [line for line in ax.lines if line.get_color() == "red"]
    assert len(marked) == 1 and len(marked[0].get_xdata()) == 7


def test_the_page_opens_with_the_verdict_of_the_main_run_and_keeps_the_long_tables_in_the_appendix(tables):
    page = _section(*tables).replace("\\", "")
    assert page.index("## Verdict") < page.index("## Contents") < page.index("What the data identify (")
    verdict = page[page.index("## Verdict"):page.index("## Contents")]
    summary = pd.read_csv(TABLES / "posterior_summary.csv").query("run == 'nuts_surrogate'").set_index("parameter")
    for name, label in (("mu", "friction coefficient μ"), ("clearance_scale", "clearance / design value"),
                        ("sfd_gas_fraction", "SFD gas fraction β0")):
        line = next(x for x in verdict.splitlines() if x.startswith(f"- **{label}, nuts_surrogate:**"))
        assert "90 % interval" in line and "prior" in line
        digits = {"sfd_gas_fraction": ".5f", "clearance_scale": ".3f"}[name] if name != "mu" else ".3g"
        assert f"median {format(summary.loc[name, 'median'], digits)}" in line
    assert "identified: SFD gas fraction β0" in verdict and "**Recommended action:**" in verdict
    appendix = page.index("## Appendix: the long tables")
    assert page.index("Posterior summaries (90 % equal-tailed intervals)") > appendix
    assert page.index("Posterior predictive check per test") > appendix


def test_an_unconverged_main_run_turns_the_action_into_rerun(tables):
    diagnostics, comparison = tables
    bad = diagnostics.assign(max_r_hat=np.where(diagnostics.run == "nuts_surrogate", 1.2, 1.001))
    verdict = _section(bad, comparison).replace("\\", "").split("## Contents")[0]
    assert "Do not use the posterior of nuts_surrogate yet (max R-hat 1.2000 > 1.01" in verdict


def test_failed_model_runs_and_a_surrogate_off_at_the_posterior_get_warnings():
    from types import SimpleNamespace

    from uqspline.report.sections.calibration_verdict import add_model_warnings

    report = Report("Calibration")
    diagnostics = pd.DataFrame([{"run": "smc_model_X0", "max_r_hat": 1.0, "min_ess_bulk": 900.0, "divergences": 0,
                                 "failed_runs": 3}])
    surrogate = SimpleNamespace(validation={"rmse_rpm": 10.0, "failed": 2})
    add_model_warnings(report, diagnostics, surrogate, {"rmse_rpm": 40.0})
    warnings = [line for line in report.markdown().replace("\\", "").splitlines() if line.startswith("> **Warning:**")]
    assert len(warnings) == 3
    assert "smc_model_X0: 3 model runs failed" in warnings[0] and "2 full-model runs" in warnings[1]
    assert "RMSE 40.0 r/min against 10.0 r/min" in warnings[2]
    quiet = Report("Calibration")
    add_model_warnings(quiet, diagnostics.assign(failed_runs=0), SimpleNamespace(validation={"rmse_rpm": 10.0}),
                       {"rmse_rpm": 12.0})
    assert "Warning" not in quiet.markdown()


def test_ppc_uses_arviz_when_the_idata_has_the_groups_and_the_table_otherwise():
    import arviz as az

    from uqspline.report.sections.calibration import group, plot_ppc, with_posterior_predictive

    rng = np.random.default_rng(2)
    idata = az.from_dict(posterior={"mu": rng.normal(0.2, 0.01, (2, 50))},
                         observed_data={"threshold_rpm": np.array([3681.0, 3519.0, 6000.0])},
                         dims={"threshold_rpm": ["test"]}, coords={"test": ["a", "b", "c"]})
    table = pd.DataFrame({"run": "r", "test_id": ["a", "b", "c"], "observed_rpm": [3681.0, 3519.0, np.nan],
                          "replicate_q05_rpm": [3400.0, 3300.0, 6000.0], "replicate_median_rpm": [3650.0, 3500.0, 6000.0],
                          "replicate_q95_rpm": [3900.0, 3700.0, 6000.0]})
    (ax,) = plot_ppc(idata, table, "r").axes
    assert ax.get_title() == "Posterior predictive check, r" and len(ax.containers) == 1  # the error bars
    assert not with_posterior_predictive(idata, rng.normal(3600, 100, (99, 3)))  # wrong shape: nothing added
    assert with_posterior_predictive(idata, rng.normal(3600, 100, (100, 3)))
    assert group(idata, "posterior_predictive")["threshold_rpm"].shape == (2, 50, 3)
    (ax,) = plot_ppc(idata, table, "r").axes
    assert ax.get_title() == "ArviZ posterior predictive check, r" and len(ax.lines) > 100
