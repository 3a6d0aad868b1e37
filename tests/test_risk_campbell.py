"""The probabilistic Campbell diagram and the torque × oil-flow map of the risk page: the
eigen-analysis against speed agrees with the forward function's threshold speeds, and the
figures draw what the tables hold."""
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from uqspline.report.sections.risk_campbell import ENVELOPE_FLOOR, campbell_bands, plot_campbell, plot_envelope_map
from uqspline.studies import load_study, run_study
from uqspline.studies.kinds.risk.campbell import campbell_table, envelope_map
from uqspline.studies.kinds.risk.config import risk_config

sys.path.insert(0, str(Path(__file__).parent))
from test_status import _risk_study  # noqa: E402


@pytest.fixture(scope="module")
def small_risk(tmp_path_factory):
    folder = tmp_path_factory.mktemp("campbell")
    path = _risk_study(folder)
    run_study(path, quiet=True)
    return load_study(path), pd.read_parquet(folder / "out" / "runs.parquet"), folder / "out"


def test_smallest_log_decrement_crosses_zero_at_each_samples_threshold_speed(small_risk):
    study, runs, _ = small_risk
    table = campbell_table(study, runs, n=8, n_speeds=121)
    ref = runs[runs["block"] == "reference"].set_index("sample")
    step = np.diff(np.unique(table["speed_rpm"]))[0]
    for sample, rows in table.groupby("sample"):
        delta = rows["first_forward_log_decrement"].to_numpy()
        speeds = rows["speed_rpm"].to_numpy()
        negative = np.flatnonzero(delta < 0)
        if ref.loc[sample, "censored"]:
            assert negative.size == 0
            continue
        assert negative.size, sample
        assert abs(speeds[negative[0]] - ref.loc[sample, "threshold_speed_rpm"]) <= step + 1.0, sample
    # the whirl frequency of the first forward mode sits near the first critical speed
    whirl = table.groupby("sample")["whirl_frequency_rpm"].median()
    critical = ref.loc[whirl.index, "first_critical_speed_rpm"]
    np.testing.assert_allclose(whirl, critical, rtol=0.1)


def test_campbell_file_is_written_beside_the_page_and_drawn_as_bands(small_risk):
    study, runs, out = small_risk
    written = pd.read_csv(out / "campbell.csv")
    assert written["sample"].nunique() == min(8, (runs["block"] == "reference").sum())
    bands = campbell_bands(written, "min_log_decrement")
    assert (bands["q05"] <= bands["q50"]).all() and (bands["q50"] <= bands["q95"]).all()
    ref = runs[runs["block"] == "reference"]
    fig = plot_campbell(written, ref["threshold_speed_rpm"], ref["censored"], 4500.0)
    top, bottom = fig.axes
    one_x = [line for line in top.lines if "1×" in str(line.get_label())]
    assert len(one_x) == 1 and np.allclose(one_x[0].get_xdata(), one_x[0].get_ydata())
    assert any(line.get_label() == "threshold speed, median" for line in bottom.lines)


def test_envelope_map_counts_every_envelope_sample_once_and_marks_the_target():
    study = load_study(Path(__file__).resolve().parents[1] / "studies" / "dai2023_risk.toml")
    cfg = risk_config(study)
    rng = np.random.default_rng(0)
    n = 400
    torque = rng.uniform(0.4844, 8.0, n)
    oil = rng.uniform(0.0, 1.5, n)
    edge = 0.4844 + (8.0 - 0.4844) / 4  # the first torque bin: unstable below it, locked above
    runs = pd.DataFrame({"block": "envelope", "status": "ok", "torque_Nm": torque, "spline_oil_flow_L_per_min": oil,
                         "censored": torque > edge, "threshold_speed_rpm": np.where(torque > edge, 6000.0, 3500.0)})
    table = envelope_map(cfg, runs, bins=4)
    assert table["n"].sum() == n
    low = table["torque_Nm_high"] <= edge + 1e-9
    assert low.sum() == 4 and (table.loc[low, "k"] == table.loc[low, "n"]).all() and (table.loc[~low, "k"] == 0).all()
    fig = plot_envelope_map(table, "torque_Nm", "spline_oil_flow_L_per_min", cfg.target, "T", "Q")
    ax, bar = fig.axes
    assert ax.collections[0].norm.vmin == ENVELOPE_FLOOR and ax.collections[0].norm.vmax == 1.0
    assert sum(1 for p in ax.patches if p.get_edgecolor()[:3] == (1.0, 0.0, 0.0)) == len(table[table["p"] >= cfg.target])
    assert envelope_map(cfg, runs, x="torque_Nm", y="not_an_axis") is None
