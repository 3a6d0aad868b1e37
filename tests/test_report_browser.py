"""The written report in a real browser: every image loads and the console stays clean."""
import numpy as np

from uqspline.report import figures as plotting
from uqspline.uq import risk
from uqspline.report.page import Report

IMAGE_STATE = """
return Array.from(document.images).map(img => ({
    complete: img.complete, width: img.naturalWidth, height: img.naturalHeight}));
"""


def open_page(driver, path):
    driver.get_log("browser")  # drop entries left by earlier pages
    driver.get(path.resolve().as_uri())
    assert driver.execute_script("return document.readyState") == "complete"
    images = driver.execute_script(IMAGE_STATE)
    severe = [entry for entry in driver.get_log("browser") if entry["level"] == "SEVERE"]
    return images, severe


def test_report_images_load_without_console_errors(chromium_driver, tmp_path):
    rng = np.random.default_rng(0)
    t = rng.normal(4000.0, 200.0, 2000)
    c = t > 4400.0
    t[c] = 4400.0
    table = risk.p_unstable_vs_speed(t, c, np.linspace(3000, 4400, 15))
    report = Report("Instability risk")
    report.add_figure(plotting.plot_p_unstable_vs_speed(table), caption="P(unstable) vs speed")
    report.add_figure(plotting.plot_threshold_distribution(t, c, 3700.0), caption="Threshold")
    report.add_table(table, caption="P(unstable) per speed")
    images, severe = open_page(chromium_driver, report.write(tmp_path / "report"))
    assert len(images) == 2
    assert all(img["complete"] and img["width"] > 0 and img["height"] > 0 for img in images)
    assert severe == []


def test_probe_detects_a_broken_image_and_a_console_error(chromium_driver, tmp_path):
    """The checks above can fail: a missing image and a console.error are both caught."""
    page = tmp_path / "broken.html"
    page.write_text(
        '<!DOCTYPE html><html><head><link rel="icon" href="data:,"></head><body>'
        '<img src="missing.png" alt="missing"><script>console.error("boom")</script>'
        "</body></html>"
    )
    images, severe = open_page(chromium_driver, page)
    assert images[0]["width"] == 0
    assert any("boom" in entry["message"] for entry in severe)
    assert any("missing.png" in entry["message"] for entry in severe)


WIDE_TABLE_STATE = """
const box = document.querySelector(".table-scroll");
const first = document.querySelector("body > h1").nextElementSibling;
const link = document.querySelector('nav.contents a[href="#appendix"]');
return {first: first.className, boxScrolls: box.scrollWidth > box.clientWidth,
        pageFits: document.documentElement.scrollWidth <= window.innerWidth,
        target: link !== null && document.getElementById("appendix") !== null};
"""


def test_verdict_comes_first_and_a_wide_table_scrolls_inside_its_box(chromium_driver, tmp_path):
    import pandas as pd

    chromium_driver.set_window_size(1000, 800)
    report = Report("Instability risk")
    report.add_contents()
    report.add_heading("Maps")
    report.add_table(pd.DataFrame({f"column_with_a_long_name_{i}": [1.0 / (i + 1)] for i in range(30)}),
                     caption="A wide table")
    report.start_appendix()
    report.add_paragraph("Assumptions.")
    report.set_verdict("Is P below the target?", "Yes: the target is met.", [("P", "below 3e-4")], met=True)
    images, severe = open_page(chromium_driver, report.write(tmp_path / "wide"))
    state = chromium_driver.execute_script(WIDE_TABLE_STATE)
    assert state == {"first": "verdict", "boxScrolls": True, "pageFits": True, "target": True}
    assert severe == []
