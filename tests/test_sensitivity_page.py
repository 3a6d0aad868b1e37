"""The verdict and warnings of the sensitivity page, on made-up results."""
from types import SimpleNamespace

import pandas as pd

from uqspline.report.sections.sensitivity_page import figure_caption, sensitivity_report, sensitivity_verdict


def _results(st_torque: float = 0.6, conf: float = 0.05) -> dict:
    indices = pd.DataFrame({"S1": [0.5, 0.2, 0.001], "S1_conf": [0.04, 0.03, 0.002], "ST": [st_torque, 0.3, 0.004],
                            "ST_conf": [conf, 0.04, 0.002]}, index=["torque_Nm", "mu", "clearance_m"])
    sobol = SimpleNamespace(indices={"stability_margin": indices}, design=SimpleNamespace(metadata={"n_base": 256}))
    return {"sobol": {"stability_margin": sobol}, "surrogates": {}, "refused": [], "failures": None}


def _record(rmse: float) -> dict:
    return {"output": "stability_margin", "degree": 3, "terms": 20, "n_train": 100, "loo_error": 0.01,
            "n_validation": 50, "r2": 0.99, "relative_rmse": rmse, "max_abs_error": 0.01,
            "target_relative_rmse": 0.05, "meets_target": rmse <= 0.05}


def test_verdict_names_the_two_leading_inputs_with_their_intervals_and_the_surrogate_error():
    v = sensitivity_verdict(_results(), [_record(0.02)])
    assert v["answer"].startswith("stability_margin is driven by torque (N·m) and mu; 1 of 3 inputs has")
    assert [h.value for h in v["headlines"]] == [0.6, 0.3, 0.02]
    assert v["headlines"][0].text == "0.600 (95 % CI 0.550 to 0.650)" and v["met"] is True
    assert "fix clearance (m) at nominal values" in v["action"]


def test_a_surrogate_off_target_and_an_impossible_index_are_flagged():
    res = {**_results(st_torque=1.4, conf=0.1), "failures": pd.DataFrame({"stage": ["design"]})}
    v = sensitivity_verdict(res, [_record(0.2)])
    assert v["met"] is False and "Do not use the failing surrogate" in v["action"]
    page = sensitivity_report("Sensitivity", res, inputs=pd.DataFrame(), records=[_record(0.2)]).markdown()
    warnings = [line for line in page.replace("\\", "").splitlines() if line.startswith("> **Warning:**")]
    assert len(warnings) == 3
    assert "1 model runs failed" in warnings[0] and "disagrees with the model" in warnings[1]
    assert "Implausible total Sobol' indices of stability_margin" in warnings[2] and "torque" in warnings[2]
    assert page.index("## Verdict") < page.index("## Contents")


def test_figure_captions_come_from_the_file_names():
    assert figure_caption("sobol_comparison_stability_margin.png").startswith("SALib's Sobol' indices beside")
    assert figure_caption("sobol_stability_margin.png").startswith("Sobol' indices of stability_margin (SALib)")
    assert figure_caption("parity_first_critical_speed_rpm.png").startswith("Surrogate of first_critical_speed_rpm")
