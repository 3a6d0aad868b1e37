"""Each report page kind in a real browser: the verdict block is the first thing under the title,
every figure loads (naturalWidth > 0) and the console stays clean; the risk, calibration and
sensitivity pages, built as their studies build them."""
import sys
from pathlib import Path

import pandas as pd
import pytest

from uqspline.report.figures import save_figure
from uqspline.report.page import Report

ROOT = Path(__file__).resolve().parents[1]
TABLES = ROOT / "reports" / "calibration"

PAGE_STATE = """
const first = document.querySelector("body > h1").nextElementSibling;
return {first: first.id, firstClass: first.className,
        answer: first.querySelector(".answer") ? first.querySelector(".answer").textContent : "",
        headlines: first.querySelectorAll("dd").length,
        action: first.querySelector(".action") !== null, caveat: first.querySelector(".caveat") !== null,
        images: Array.from(document.images).map(img => ({complete: img.complete, width: img.naturalWidth})),
        csvLinks: Array.from(document.querySelectorAll("p.source a")).map(a => a.getAttribute("href"))};
"""


def check_page(driver, index: Path, min_images: int) -> dict:
    driver.get_log("browser")
    driver.get(index.resolve().as_uri())
    assert driver.execute_script("return document.readyState") == "complete"
    state = driver.execute_script(PAGE_STATE)
    assert (state["first"], state["firstClass"]) == ("verdict", "verdict"), state
    assert state["answer"] and state["headlines"] >= 3 and state["action"] and state["caveat"], state
    assert len(state["images"]) >= min_images
    assert all(img["complete"] and img["width"] > 0 for img in state["images"]), state["images"]
    for link in state["csvLinks"]:
        assert (index.parent / link).is_file() and not link.startswith("table-"), link
    assert [e for e in driver.get_log("browser") if e["level"] == "SEVERE"] == []
    return state


def test_risk_page_opens_with_its_verdict_and_every_figure_loads(chromium_driver, tmp_path):
    sys.path.insert(0, str(Path(__file__).parent))
    from test_status import _risk_study

    from uqspline.studies import run_study

    path = _risk_study(tmp_path, confirm_n=16)
    run_study(path, quiet=True, report=True)
    out = tmp_path / "out"
    state = check_page(chromium_driver, out / "index.html", min_images=5)
    assert state["answer"].startswith(("Yes", "No", "Not shown"))
    campbell = pd.read_csv(out / "campbell.csv")
    assert set(campbell.columns) == {"sample", "speed_rpm", "whirl_frequency_rpm", "first_forward_log_decrement",
                                     "min_log_decrement"}
    assert "Probabilistic Campbell diagram" in (out / "index.html").read_text(encoding="utf-8")


def test_calibration_page_opens_with_its_verdict_and_its_arviz_figures_load(chromium_driver, tmp_path):
    import arviz as az

    from uqspline.report.sections.calibration import add_calibration_section, calibration_figures
    from uqspline.uq import calibration as cal
    from uqspline.uq.calibration.data import load_calibration_data

    read = lambda name: pd.read_csv(TABLES / name)  # noqa: E731
    data = load_calibration_data(series=["table4_torque"])
    idata = az.from_netcdf(TABLES / "posterior_nuts_surrogate.nc")
    figs = calibration_figures(posteriors={}, prior={}, replicates={}, data=data, traces={"nuts_surrogate": idata},
                               ppc=read("posterior_predictive.csv"))
    assert {"trace_nuts_surrogate.png", "rank_nuts_surrogate.png", "pairs_divergences_nuts_surrogate.png",
            "ppc_nuts_surrogate.png"} <= set(figs)
    paths = {}
    for name, (fig, caption) in figs.items():
        save_figure(fig, tmp_path / name)
        paths[name] = (tmp_path / name, caption)
    report = Report("Calibration")
    add_calibration_section(report, data=data, priors=cal.default_priors(), summary=read("posterior_summary.csv"),
                            diagnostics=read("diagnostics.csv"), ppc=read("posterior_predictive.csv"),
                            fits=read("best_fit_misfit.csv"), agreement=read("sampler_agreement.csv"),
                            identified=read("identification.csv"), comparison=read("model_comparison.csv"),
                            divergent=read("divergences.csv"), figures=paths)
    state = check_page(chromium_driver, report.write(tmp_path / "report"), min_images=len(figs))
    assert "friction coefficient μ" in state["answer"]


def test_sensitivity_page_opens_with_its_verdict_and_every_figure_loads(chromium_driver, tmp_path):
    sys.path.insert(0, str(Path(__file__).parent))
    from test_sensitivity_study import load, tiny_config

    import uqspline.studies.kinds.sensitivity as ss

    result = ss.run_sensitivity_study(load(tiny_config(), tmp_path), tmp_path / "out", quiet=True, executor="serial")
    assert "report/" in result.files
    state = check_page(chromium_driver, tmp_path / "out" / "report" / "index.html", min_images=5)
    assert "is driven by" in state["answer"]
    summary = (tmp_path / "out" / "summary.md").read_text(encoding="utf-8")
    assert summary.index("## Verdict") < summary.index("## Inputs")


@pytest.mark.parametrize("first", ["paragraph", "warning"])
def test_the_probe_fails_when_the_verdict_is_not_first(chromium_driver, tmp_path, first):
    """The check above can fail: a page with a block before its verdict is refused."""
    report = Report("page")
    report.set_verdict("Q?", "A.", [("a", "1"), ("b", "2"), ("c", "3")], action="do", caveat="but")
    page = report.write(tmp_path).read_text(encoding="utf-8")
    block = "<p>before</p>" if first == "paragraph" else '<div class="warning">before</div>'
    broken = tmp_path / "broken.html"
    broken.write_text(page.replace("</h1>\n", f"</h1>\n{block}\n", 1), encoding="utf-8")
    with pytest.raises(AssertionError):
        check_page(chromium_driver, broken, min_images=0)
