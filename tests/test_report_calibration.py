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
