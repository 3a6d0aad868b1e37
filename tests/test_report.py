"""The HTML/Markdown report and its figures: the page parses, embeds PNGs, and equals its CSVs."""
import base64
import io
from html.parser import HTMLParser

import matplotlib.image
import numpy as np
import pandas as pd
import pytest
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from uqspline.report import figures as plotting
from uqspline.uq import risk
from uqspline.report.page import Report

VOID_ELEMENTS = {"meta", "link", "img", "br", "hr", "input"}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
TRICKY_TEXT = 'Speeds < 3700 r/min & "μT" > 0.48 N·m <script>alert(1)</script>'


class PageParser(HTMLParser):
    """Collects images, table cells and text, and checks that every element is closed in order."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.stack, self.errors, self.tags = [], [], []
        self.images, self.tables, self.text = [], {}, []
        self._table = self._cell = None

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.tags.append(tag)
        if tag not in VOID_ELEMENTS:
            self.stack.append(tag)
        if tag == "img":
            self.images.append(attrs)
        if tag == "table" and "data-csv" in attrs:
            self._table = self.tables.setdefault(
                attrs["id"], {"csv": attrs["data-csv"], "cells": []}
            )
        if tag == "td" and self._table is not None:
            self._cell = dict(attrs, text="")

    def handle_endtag(self, tag):
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1:] or 'nothing'}")
            return
        self.stack.pop()
        if tag == "td" and self._cell is not None:
            self._table["cells"].append(self._cell)
            self._cell = None
        if tag == "table":
            self._table = None

    def handle_data(self, data):
        self.text.append(data)
        if self._cell is not None:
            self._cell["text"] += data


def speed_figure():
    t = np.random.default_rng(0).normal(4000.0, 200.0, 2000)
    table = risk.p_unstable_vs_speed(t, np.zeros(t.size, dtype=bool), np.linspace(3000, 5000, 21))
    return plotting.plot_p_unstable_vs_speed(table, max_operating_speed_rpm=3700.0), table


@pytest.fixture(scope="module")
def written_report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    fig, table = speed_figure()
    png_path = plotting.save_figure(
        plotting.plot_sobol_total(["friction_coefficient", "torque_Nm"], [0.7, 0.2], [0.05, 0.03]),
        folder.parent / "sobol.png",
    )
    table = table[["speed_rpm", "p", "se", "lower", "upper", "k"]].copy()
    table.loc[0, "p"] = 1.2345678901234567e-7  # a value the page rounds and the CSV must not
    report = Report("Instability risk: reference rig")
    report.add_heading("P(unstable) against speed")
    report.add_paragraph(TRICKY_TEXT)
    report.add_warning("Speeds above 6000 r/min lie beyond the analysed range.")
    report.add_figure(fig, caption="P(unstable) with its 95 % band", alt="P(unstable) vs speed")
    report.add_figure(png_path, caption="Total Sobol indices")
    report.add_table(table, caption="P(unstable) per speed", float_format=".3g")
    report.add_key_values({"samples": 2000, "seed": 0, "model": "X0 amplitude law"}, "Provenance")
    index = report.write(folder)
    return folder, index, fig


def parse(index):
    parser = PageParser()
    parser.feed(index.read_text(encoding="utf-8"))
    parser.close()
    return parser


def test_page_parses_with_balanced_elements_and_no_script(written_report):
    _, index, _ = written_report
    page = parse(index)
    assert page.errors == [] and page.stack == []
    assert "script" not in page.tags  # the paragraph's markup was escaped, not interpreted
    assert TRICKY_TEXT in "".join(page.text)
    assert page.tags.count("h1") == 1 and "Instability risk: reference rig" in "".join(page.text)


def test_both_figures_are_embedded_pngs_of_the_stated_size(written_report):
    _, index, fig = written_report
    images = parse(index).images
    assert len(images) == 2
    for img in images:
        prefix = "data:image/png;base64,"
        assert img["src"].startswith(prefix) and img["alt"]
        png = base64.b64decode(img["src"][len(prefix):], validate=True)
        assert png.startswith(PNG_SIGNATURE)
        pixels = matplotlib.image.imread(io.BytesIO(png), format="png")  # an independent decoder
        assert pixels.shape[:2] == (int(img["height"]), int(img["width"]))
    width_in, height_in = fig.get_size_inches()
    assert (int(images[0]["width"]), int(images[0]["height"])) == (
        round(width_in * 150), round(height_in * 150)
    )


def test_numbers_on_page_equal_the_csv(written_report):
    folder, index, _ = written_report
    tables = parse(index).tables
    assert list(tables) == ["table-1"]
    meta = tables["table-1"]
    csv = pd.read_csv(folder / meta["csv"])
    cells = meta["cells"]
    assert len(cells) == csv.size
    csv_values = [(column, value) for _, row in csv.iterrows() for column, value in row.items()]
    for cell, (column, value) in zip(cells, csv_values):
        assert cell["data-column"] == column
        assert float(cell["data-value"]) == float(value)  # exact: full precision on both sides
        shown = cell["text"]
        if column == "k":
            assert shown == str(int(value))
        else:
            assert float(shown) == pytest.approx(float(value), rel=5e-3, abs=0)  # .3g on page
    first_p = next(c for c in cells if c["data-column"] == "p")
    assert first_p["text"] == "1.23e-07" and float(first_p["data-value"]) == 1.2345678901234567e-7


def test_summary_markdown_references_files_beside_it(written_report):
    folder, _, _ = written_report
    md = (folder / "summary.md").read_text(encoding="utf-8")
    assert md.startswith("# Instability risk: reference rig\n")
    for name in ("figure-1.png", "figure-2.png"):
        assert f"]({name})" in md
        assert (folder / name).read_bytes().startswith(PNG_SIGNATURE)
    assert "(table-1.csv)" in md and "| speed\\_rpm |" in md
    assert "> **Warning:** Speeds above 6000 r/min" in md
    assert "\\<script\\>" in md  # escaped in Markdown too
    assert not list(folder.glob(".*.tmp"))


def test_key_values_carry_their_numbers(written_report):
    _, index, _ = written_report
    html_text = index.read_text(encoding="utf-8")
    assert '<th scope="row">samples</th><td class="number" data-value="2000">2000</td>' in html_text
    assert "X0 amplitude law" in html_text


def test_table_formats_speeds_without_exponent_and_per_column(tmp_path):
    df = pd.DataFrame({"speed_rpm": [3000.0, 12000.0], "p": [1.23456e-4, 0.5]})
    report = Report("formats")
    report.add_table(df, "readable default")
    report.add_table(df, "per column", float_format={"p": ".2e"})
    pivot = df.assign(torque_Nm=1.0).pivot(index="torque_Nm", columns="speed_rpm", values="p")
    report.add_table(pivot, "a pivoted map keeps its index as a column")
    report.write(tmp_path)
    tables = parse(tmp_path / "index.html").tables

    def texts(name):
        return [cell["text"] for cell in tables[name]["cells"]]

    assert texts("table-1") == ["3000", "0.0001235", "12000", "0.5"]
    assert texts("table-2") == ["3000", "1.23e-04", "12000", "5.00e-01"]
    header = (tmp_path / "table-3.csv").read_text().splitlines()[0]
    assert header == "torque_Nm,3000.0,12000.0"


def test_add_figure_rejects_a_file_that_is_not_png(tmp_path):
    bogus = tmp_path / "figure.png"
    bogus.write_text("not an image")
    with pytest.raises(ValueError, match="is not a PNG file"):
        Report("r").add_figure(bogus, caption="x")


def test_save_figure_keeps_old_file_when_rendering_fails(tmp_path):
    target = tmp_path / "fig.png"
    plotting.save_figure(speed_figure()[0], target)
    before = target.read_bytes()

    class Broken(Figure):
        def savefig(self, *args, **kwargs):
            raise RuntimeError("renderer failed")

    with pytest.raises(RuntimeError):
        plotting.save_figure(Broken(), target)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.png"]


# ---------------------------------------------------------------- figures
def test_speed_plot_has_units_band_and_mcos_line():
    fig, table = speed_figure()
    ax = fig.axes[0]
    assert ax.get_xlabel() == "Running speed (r/min)" and ax.get_ylabel() == "P(unstable)"
    mcos = [line for line in ax.lines if line.get_label().startswith("MCOS")]
    assert len(mcos) == 1 and mcos[0].get_xdata()[0] == 3700.0
    band = ax.collections[0].get_paths()[0].vertices
    assert band[:, 1].min() == pytest.approx(table["lower"].min())
    assert band[:, 1].max() == pytest.approx(table["upper"].max())


def test_probability_map_log_scale_and_cell_labels_never_show_zero():
    df = pd.DataFrame(
        {
            "speed_rpm": np.repeat([3000.0, 4000.0, 5000.0], 1000),
            "torque_Nm": np.tile(np.repeat([0.5, 1.0], 500), 3),
        }
    )
    df["unstable"] = (df["speed_rpm"] > 3500) & (np.arange(len(df)) % 20 == 0)
    pmap = risk.probability_map(df, "speed_rpm", "torque_Nm", "unstable")
    fig = plotting.plot_probability_map(pmap, log_scale=True)
    ax, bar_ax = fig.axes
    assert isinstance(ax.collections[0].norm, LogNorm)
    assert ax.get_xlabel() == "speed (r/min)" and ax.get_ylabel() == "torque (N·m)"
    assert bar_ax.get_ylabel() == "P(unstable)"
    labels = sorted(t.get_text() for t in ax.texts)
    assert labels == ["0.05"] * 4 + ["<0.006"] * 2  # zero-count cells read as a bound


def test_threshold_plot_marks_mcos_and_counts_censored():
    t = np.random.default_rng(1).normal(4000.0, 200.0, 1000)
    c = t > 4300.0
    t[c] = 4300.0
    fig = plotting.plot_threshold_distribution(t, c, 3700.0)
    ax = fig.axes[0]
    assert "r/min" in ax.get_xlabel()
    labels = [text.get_text() for text in ax.get_legend().get_texts()]
    assert "MCOS 3700 r/min" in labels
    assert f"{c.sum()} samples stable to 4300 r/min (censored)" in labels


def test_sobol_bars_carry_error_bars():
    fig = plotting.plot_sobol_total(["mu", "torque_Nm"], [0.6, 0.3], [0.05, 0.02])
    ax = fig.axes[0]
    heights = [patch.get_height() for patch in ax.patches]
    assert heights == [0.6, 0.3]
    (segments,) = [c for c in ax.collections if c.get_segments()]
    spans = sorted(abs(s[1, 1] - s[0, 1]) for s in segments.get_segments())
    assert spans == pytest.approx([0.04, 0.1])
    assert [t.get_text() for t in ax.get_xticklabels()] == ["mu", "torque (N·m)"]


def test_plotting_never_touches_pyplot():
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    speed_figure()
    assert plt.get_fignums() == before


def test_axis_label_reads_units_from_names():
    assert plotting.axis_label("threshold_rpm") == "threshold (r/min)"
    assert plotting.axis_label("friction_coefficient") == "friction coefficient"
