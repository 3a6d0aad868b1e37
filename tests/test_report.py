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
    assert meta["csv"] == "p-unstable-per-speed.csv"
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
    assert "(p-unstable-per-speed.csv)" in md and "| speed\\_rpm |" in md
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
    header = (tmp_path / "a-pivoted-map-keeps-its-index-as-a-column.csv").read_text().splitlines()[0]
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


# ---------------------------------------------------------------- verdict, contents, appendix
def verdict_report() -> Report:
    report = Report("Instability risk")
    report.add_contents()
    report.add_heading("Actions")
    report.add_heading("Torque", level=3)
    report.add_paragraph("Body text.")
    report.set_verdict("Is P below 1e-3?", "No: the target is not met.",
                       [("P at MCOS", "0.023 (95 % CI 0.01 to 0.04)", 0.023), ("threshold p05", "3500 r/min")],
                       met=False, action="raise the torque", caveat="rests on the slip criterion")
    report.start_appendix()
    report.add_heading("Assumptions")
    report.add_table(pd.DataFrame({"p": [0.0], "statement": ["P is below 3e-4 with 95 % confidence, a long sentence"]}),
                     caption="P", csv_only=["statement"])
    return report


def test_verdict_is_shown_first_wherever_it_is_set(tmp_path):
    report = verdict_report()
    page = report.html()
    body = page[page.index("<body>"):]
    assert body.index('<section class="verdict"') < body.index('<nav class="contents"') < body.index("Body text")
    assert 'data-value="0.023"' in body and "not-met" in body
    for text in ("Is P below 1e-3?", "raise the torque", "rests on the slip criterion", "3500 r/min"):
        assert text in body
    md = report.markdown()
    assert md.index("## Verdict") < md.index("## Contents") < md.index("## Actions")
    parsed = parse(report.write(tmp_path))
    assert parsed.errors == [] and parsed.stack == []


def test_contents_links_every_heading_added_before_or_after_it():
    report = verdict_report()
    page = report.html()
    nav = page[page.index('<nav class="contents"'):page.index("</nav>")]
    for anchor, text in (("section-1", "Actions"), ("section-2", "Torque"), ("appendix", "Appendix"),
                         ("section-4", "Assumptions")):
        assert f'<a href="#{anchor}">{text}</a>' in nav
        assert f'id="{anchor}"' in page
    with pytest.raises(ValueError, match="already"):
        report.add_contents()


def test_appendix_starts_once_and_marks_what_follows():
    report = Report("R")
    report.add_heading("Main")
    assert not report.in_appendix
    report.start_appendix("Appendix: tables")
    assert report.in_appendix
    assert '<h2 id="appendix" class="appendix">Appendix: tables</h2>' in report.html()
    with pytest.raises(ValueError, match="already"):
        report.start_appendix()


def test_tables_scroll_in_their_box_and_sentences_stay_in_the_csv(tmp_path):
    report = verdict_report()
    folder = tmp_path / "r"
    page = parse(report.write(folder))
    html_text = (folder / "index.html").read_text(encoding="utf-8")
    assert ".table-scroll { overflow-x: auto;" in html_text
    assert '<div class="table-scroll">\n<table id="table-1"' in html_text
    (table,) = page.tables.values()
    assert [c["data-column"] for c in table["cells"]] == ["p"]
    assert "long sentence" not in html_text and "long sentence" not in report.markdown()
    csv = pd.read_csv(folder / table["csv"])
    assert list(csv.columns) == ["p", "statement"] and "long sentence" in csv["statement"].iloc[0]
    with pytest.raises(ValueError, match="does not have"):
        report.add_table(pd.DataFrame({"p": [1.0]}), caption="x", csv_only=["statement"])


def test_shown_number_keeps_its_value_and_shows_its_text():
    from uqspline.report.page import Shown

    report = Report("R")
    report.add_key_values({"standard error": Shown(0.0, "none (no unstable sample)")})
    page = report.html()
    assert 'data-value="0.0">none (no unstable sample)</td>' in page
    assert ">0<" not in page


# ---------------------------------------------------------------- decision maps
def uneven_map():
    speeds, torques = [3000.0, 3500.0, 5000.0], [0.5, 1.0, 4.0]
    df = pd.DataFrame({"speed_rpm": np.repeat(speeds, 3000), "torque_Nm": np.tile(np.repeat(torques, 1000), 3)})
    i = np.arange(len(df)) % 1000
    # p = 0 at 3000 r/min, 1e-3 at 3500 r/min and 2e-2 at 5000 r/min, whatever the torque
    df["unstable"] = ((df["speed_rpm"] == 3500.0) & (i < 1)) | ((df["speed_rpm"] == 5000.0) & (i < 20))
    return risk.probability_map(df, "speed_rpm", "torque_Nm", "unstable")


def test_map_colour_scale_is_logarithmic_and_tells_1e3_from_2e2():
    from uqspline.report.sections.risk_figures import MAP_FLOOR, figure_probability_map

    fig = figure_probability_map(uneven_map(), "torque_Nm", target=1e-2, mcos=4500.0)
    mesh = fig.axes[0].collections[0]
    assert isinstance(mesh.norm, LogNorm) and mesh.norm.vmin == MAP_FLOOR and mesh.norm.vmax == 1.0
    colours = mesh.to_rgba(mesh.get_array()).reshape(3, 3, 4)  # rows: torque, columns: speed
    zero, milli, two_cent = colours[0, 0], colours[0, 1], colours[0, 2]
    assert not np.allclose(milli, two_cent) and not np.allclose(zero, milli)
    assert np.allclose(zero, mesh.cmap(0.0))  # below the floor: the lowest colour, not blank
    # a linear scale would give 1e-3 and 0 nearly the same colour: the log scale must not
    assert np.abs(milli - zero)[:3].max() > 0.1


def test_map_cells_follow_uneven_levels_with_target_and_mcos_lines():
    from uqspline.report.sections.risk_figures import figure_probability_map

    fig = figure_probability_map(uneven_map(), "torque_Nm", target=1e-2, mcos=4500.0)
    ax = fig.axes[0]
    coords = ax.collections[0].get_coordinates()
    np.testing.assert_allclose(coords[0, :, 0], [2750.0, 3250.0, 4250.0, 5750.0])  # halfway between speeds
    np.testing.assert_allclose(coords[:, 0, 1], [0.25, 0.75, 2.5, 5.5])  # and between torques
    lines = {line.get_label(): line for line in ax.lines}
    assert lines["MCOS 4500 r/min"].get_xdata()[0] == 4500.0
    assert "target P = 0.01" in lines
    # the target contour: the edge between the 3500 (1e-3) and 5000 r/min (2e-2) columns
    red = [line for line in ax.lines if line.get_color() == "red" and len(line.get_xdata())]
    assert red and all(np.allclose(line.get_xdata(), 4250.0) for line in red)


def test_speed_plot_draws_the_target():
    t = np.random.default_rng(0).normal(4000.0, 200.0, 500)
    table = risk.p_unstable_vs_speed(t, np.zeros(t.size, dtype=bool), np.linspace(3000, 5000, 11))
    fig = plotting.plot_p_unstable_vs_speed(table, max_operating_speed_rpm=3700.0, log_scale=True, target=1e-3)
    (target,) = [line for line in fig.axes[0].lines if line.get_label() == "target 0.001"]
    assert target.get_ydata()[0] == 1e-3


def test_table_csvs_are_named_by_their_captions_unique_and_linked(tmp_path):
    report = Report("names")
    for caption in ("Key results", "Key results", "Posterior of μ × γ in 90 % intervals", "¿?"):
        report.add_table(pd.DataFrame({"p": [0.5]}), caption)
    report.add_table(pd.DataFrame({"p": [0.5]}), "a long caption that is not the file name", name="Drivers")
    report.write(tmp_path)
    names = ["key-results.csv", "key-results-2.csv", "posterior-of-mu-x-gamma-in-90-pct-intervals.csv", "table.csv",
             "drivers.csv"]
    assert sorted(p.name for p in tmp_path.glob("*.csv")) == sorted(names)
    tables = parse(tmp_path / "index.html").tables
    assert [t["csv"] for t in tables.values()] == names
    html_text = (tmp_path / "index.html").read_text(encoding="utf-8")
    md = (tmp_path / "summary.md").read_text(encoding="utf-8")
    for name in names:
        assert f'<a href="{name}">{name}</a>' in html_text and f"([CSV]({name}))" in md
        assert name.isascii() and len(name) <= 64
    assert not list(tmp_path.glob("table-*.csv"))
