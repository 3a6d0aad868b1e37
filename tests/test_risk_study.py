"""The risk study: the whole path from a study file to the report page.

The studies here are tiny (tens of samples per block) so that the file runs in about half a
minute; the reference report is built by ``uqspline report studies/dai2023_risk.toml``.
"""
from __future__ import annotations

import html.parser
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomli_w

from uqspline.report.sections.risk_verdict import SOBOL_SLACK
from uqspline.studies import KINDS, StudyError, load_study, run_study
from uqspline.studies.kinds.risk import RUNS_FILE

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "data" / "rigs" / "dai2023.toml"
SLIP_THRESHOLD_NM = 0.48  # the rig's couplings.*.slip_threshold_Nm (paper §3.3)


def _write_study(folder: Path, study: dict) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "study.toml"
    path.write_bytes(tomli_w.dumps(study).encode())
    return path


def _run(path: Path):
    return run_study(path, report=True, quiet=True, kinds=KINDS)


def _tiny_reference_study(out: Path) -> dict:
    """The reference study's structure with every block shrunk (prior, three maps, envelope,
    structural samples, surrogate)."""
    return {
        "study": {"name": "tiny_risk", "kind": "risk", "rig": str(RIG), "output": str(out)},
        "settings": {"speed_range_rpm": [300.0, 6000.0], "operating_speed_rpm": 5000.0},
        "overrides": {"torque_Nm": 0.4844, "sfd_supply_pressure_Pa": 0.0, "spline_oil_flow_L_per_min": 1.5},
        "inputs": {
            "sfd_gas_fraction": {"distribution": "triangular", "lower": 0.99, "mode": 0.99657, "upper": 0.999},
            "mu_lubricated": {"distribution": "triangular", "lower": 0.15, "mode": 0.2, "upper": 0.25},
        },
        "design": {"method": "sobol", "n": 32, "seed": 7},
        "execution": {"executor": "serial"},
        "risk": {
            "min_operating_speed_rpm": 4000.0, "target": 0.05, "speed_step_rpm": 250.0,
            "map_speeds_rpm": [3000.0, 3500.0, 4000.0, 5000.0], "envelope_n": 32,
            "envelope": {"torque_Nm": [0.4844, 8.0], "sfd_supply_pressure_Pa": [0.0, 4.0e5],
                         "spline_oil_flow_L_per_min": [0.0, 1.5]},
            "maps": {
                "torque": {"parameter": "torque_Nm", "levels": [0.4844, 3.0, 5.0], "n": 16, "action": "smallest",
                           "confirm_n": 64},
                "sfd": {"parameter": "sfd_supply_pressure_Pa", "levels": [0.0, 4.0e5], "n": 16},
                "oil": {"parameter": "spline_oil_flow_L_per_min", "levels": [0.0, 1.5], "n": 16,
                        "fixed": {"torque_Nm": 1.0}},
            },
            "critical_speeds": {"n": 4, "inputs": {"bearings.b1.stiffness_N_per_m": {
                "distribution": "lognormal", "median": 4.6494e5, "sigma_log": 0.07}}},
            "surrogate": {"degree": 1, "n_per_cell": 1024, "sobol_n_base": 32},
        },
    }


@pytest.fixture(scope="module")
def tiny_report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("risk")
    out = folder / "report"
    path = _write_study(folder, _tiny_reference_study(out))
    outcome = _run(path)
    return out, outcome


class _Page(html.parser.HTMLParser):
    """Tables of a report page: per table its data-csv, and per row the (column, data-value)
    of every number cell; plus the key-value rows (key -> data-value or text)."""

    def __init__(self):
        super().__init__()
        self.tables: dict[str, list[dict[str, str]]] = {}
        self.csv_only: dict[str, list[str]] = {}  # columns of sentences the page leaves to the CSV
        self.key_values: dict[str, str] = {}
        self._csv = None
        self._row = None
        self._th = None
        self._cell = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table" and "data-csv" in a:
            self._csv = a["data-csv"]
            self.tables[self._csv] = []
            self.csv_only[self._csv] = [c for c in a.get("data-csv-only", "").split(", ") if c]
        elif tag == "tr":
            self._row = {}
            self._th = None
        elif tag == "td" and self._row is not None:
            if self._csv is not None and "data-column" in a:
                self._row[a["data-column"]] = a.get("data-value")  # None: a text cell
            self._cell = a.get("data-value")
        elif tag == "th" and a.get("scope") == "row":
            self._th = ""

    def handle_data(self, data):
        if self._th is not None and self._cell is None:
            self._th += data

    def handle_endtag(self, tag):
        if tag == "table":
            self._csv = None
        elif tag == "tr" and self._row is not None:
            if self._csv is not None and self._row:
                self.tables[self._csv].append(self._row)
            if self._th is not None and self._cell is not None:
                self.key_values[self._th.strip()] = self._cell
            self._row = None
        elif tag == "td":
            pass


def _page(out: Path) -> _Page:
    parser = _Page()
    parser.feed((out / "index.html").read_text(encoding="utf-8"))
    return parser


def _unstable_up_to(runs: pd.DataFrame, speed_rpm: float) -> np.ndarray:
    return (~runs["censored"].to_numpy(dtype=bool)) & (runs["threshold_speed_rpm"].to_numpy() <= speed_rpm)


# ----------------------------------------------------------------------------------------------
# The page against its tables and against the runs
# ----------------------------------------------------------------------------------------------
def test_every_number_on_the_page_equals_its_csv_cell(tiny_report):
    out, _ = tiny_report
    page = _page(out)
    assert len(page.tables) >= 10
    for csv_name, rows in page.tables.items():
        table = pd.read_csv(out / csv_name)
        assert len(rows) == len(table), csv_name
        # only sentence columns may be left to the CSV, and the CSV keeps them
        assert set(page.csv_only[csv_name]) <= {"statement", "band"} & set(table.columns), csv_name
        shown = [c for c in table.columns if c not in page.csv_only[csv_name]]
        for i, row in enumerate(rows):
            assert list(row) == shown, csv_name
            for column, value in row.items():
                expected = table[column].iloc[i]
                if value is None or isinstance(expected, (bool, np.bool_)):
                    continue
                assert float(value) == pytest.approx(float(expected), rel=0, abs=0, nan_ok=True), (csv_name, i, column)


def test_headline_probability_is_the_count_of_unstable_reference_runs(tiny_report):
    out, outcome = tiny_report
    runs = pd.read_parquet(out / RUNS_FILE)
    ref = runs[(runs["block"] == "reference") & (runs["status"] != "failed")]
    k = int(_unstable_up_to(ref, 5000.0).sum())
    page = _page(out)
    assert float(page.key_values["P(unstable up to MCOS), reference point: p"]) == k / len(ref)
    curve = pd.read_csv(out / "p_unstable_vs_speed.csv")
    at_mcos = curve[curve["speed_rpm"] == 5000.0].iloc[0]
    assert (at_mcos["k"], at_mcos["n"]) == (k, len(ref))
    # and the curve is P(threshold <= speed) at every speed
    for _, row in curve.iterrows():
        assert row["k"] == int(_unstable_up_to(ref, row["speed_rpm"]).sum())


def test_map_tables_count_the_runs_of_each_level(tiny_report):
    out, _ = tiny_report
    runs = pd.read_parquet(out / RUNS_FILE)
    page = _page(out)
    torque_csv = next(name for name, rows in page.tables.items() if rows and "torque_Nm" in rows[0]
                      and "stage2" in rows[0])
    table = pd.read_csv(out / torque_csv)
    torque = runs[(runs["block"] == "map") & (runs["map"] == "torque")]
    for _, row in table.iterrows():
        at = torque[torque["level"] == row["torque_Nm"]]
        assert row["n"] == len(at)
        assert row["k"] == int(_unstable_up_to(at, 5000.0).sum())
        assert row["p_locked"] == pytest.approx(at["locked"].mean())
    # a level with no instability in its first 16 samples got the confirmation samples
    confirmed = table[table["stage2"]]
    assert (confirmed["n"] == 64).all() and (confirmed["k"] == 0).all()


def test_report_says_which_input_source_it_used(tiny_report):
    out, outcome = tiny_report
    text = (out / "index.html").read_text(encoding="utf-8")
    assert "PRIOR of the study" in text
    assert outcome.manifest["kind_details"]["input_source"]["kind"] == "prior"


def test_report_page_loads_in_headless_chromium(tiny_report, chromium_driver):
    out, _ = tiny_report
    chromium_driver.get_log("browser")  # drop the entries of earlier tests
    chromium_driver.get((out / "index.html").as_uri())
    images = chromium_driver.find_elements("tag name", "img")
    assert len(images) >= 12
    for img in images:
        assert chromium_driver.execute_script("return arguments[0].complete && arguments[0].naturalWidth > 0;", img), \
            img.get_attribute("alt")
    severe = [e for e in chromium_driver.get_log("browser") if e.get("level") == "SEVERE"]
    assert severe == []


FIRST_BLOCK = """
const first = document.querySelector("body > h1").nextElementSibling;
const box = first.getBoundingClientRect();
return {tag: first.tagName, cls: first.className, top: box.top, screen: window.innerHeight,
        next: first.nextElementSibling.className,
        terms: Array.from(first.querySelectorAll("dt")).map(e => e.innerText),
        p: first.querySelector("dd").dataset.value,
        action: first.querySelector(".action") !== null, caveat: first.querySelector(".caveat") !== null,
        scroll: Array.from(document.querySelectorAll("table[data-csv]")).every(
            t => getComputedStyle(t.parentElement).overflowX === "auto")};
"""


def test_verdict_is_the_first_block_of_the_risk_page_and_every_figure_loads(tiny_report, chromium_driver):
    out, _ = tiny_report
    chromium_driver.get_log("browser")
    chromium_driver.get((out / "index.html").as_uri())
    first = chromium_driver.execute_script(FIRST_BLOCK)
    assert first["tag"] == "SECTION" and first["cls"] == "verdict"
    assert first["top"] < first["screen"]  # on the first screen
    assert first["next"] == "contents"  # then the table of contents
    assert len(first["terms"]) == 3 and first["action"] and first["caveat"]
    # the verdict's first number is the page's headline probability
    assert first["p"] == _page(out).key_values["P(unstable up to MCOS), reference point: p"]
    assert first["scroll"]  # every table scrolls inside its box
    images = chromium_driver.execute_script(
        "return Array.from(document.images).map(i => [i.complete, i.naturalWidth, i.naturalHeight]);")
    assert len(images) == len(list(out.glob("figure-*.png"))) >= 12
    assert all(done and w > 0 and h > 0 for done, w, h in images)
    assert [e for e in chromium_driver.get_log("browser") if e.get("level") == "SEVERE"] == []


def _csv_with(out: Path, columns: set[str]) -> pd.DataFrame:
    page = _page(out)
    name = next(n for n, rows in page.tables.items() if rows and columns <= set(pd.read_csv(out / n).columns))
    return pd.read_csv(out / name)


def test_the_page_warns_exactly_where_its_numbers_are_weak(tiny_report):
    out, _ = tiny_report
    text = (out / "summary.md").read_text(encoding="utf-8")
    main = text.split("## Appendix")[0]
    sobol = _csv_with(out, {"input", "ST", "ST_conf", "S1", "S1_conf"})
    slack = {c: np.maximum(sobol[f"{c}_conf"], SOBOL_SLACK) for c in ("ST", "S1")}
    implausible = any(((sobol[c] - slack[c] > 1) | (sobol[c] + slack[c] < 0)).any() for c in ("ST", "S1"))
    assert ("**Warning:** Implausible Sobol' indices" in main) == implausible
    validation = _csv_with(out, {"surrogate_in_mc_ci"})
    assert ("**Warning:** The surrogate lies outside" in main) == (not validation["surrogate_in_mc_ci"].all())
    # and the verdict, with its answer, comes before any of them
    assert text.index("## Verdict") < text.index("## Contents") < text.index("**Warning:**" if "**Warning:**" in text
                                                                              else "## Actions")


def test_a_sobol_index_outside_zero_one_beyond_its_interval_is_called_implausible():
    from types import SimpleNamespace

    from uqspline.report.sections.risk_verdict import _implausible_sobol

    idx = pd.DataFrame({"input": ["torque_Nm", "mu", "beta"], "ST": [1.3, 0.3, 0.01], "ST_conf": [0.1, 0.1, 0.01],
                        "S1": [0.9, -0.4, -0.02], "S1_conf": [0.2, 0.1, 0.01]})
    page = SimpleNamespace(results=SimpleNamespace(sobol=idx))
    # -0.02 is the usual noise of a near-zero index: within the slack, not flagged
    assert _implausible_sobol(page) == "ST = 1.30 for torque_Nm, S1 = -0.40 for mu"
    page.results.sobol = idx.assign(ST=0.5, S1=0.2)
    assert _implausible_sobol(page) == ""


# ----------------------------------------------------------------------------------------------
# A case with a known answer, through the whole study path
# ----------------------------------------------------------------------------------------------
def _one_parameter_study(out: Path, **risk) -> dict:
    """μ ~ U(0.05, 0.5) the only uncertain input, no external damping at all.

    Without external damping the rotor is unstable just above its first critical speed whenever
    a coupling slips (paper §3.1; paper_notes §7), and a coupling slips iff γ = μT / 0.48 N·m < 1.
    So P(unstable up to MCOS | T) = P(μ < 0.48 / T) = (0.48/T − 0.05) / 0.45, clipped to [0, 1],
    and P(locked | T) is its complement.
    """
    return {
        "study": {"name": "known_answer", "kind": "risk", "rig": str(RIG), "output": str(out)},
        "settings": {"speed_range_rpm": [300.0, 6000.0], "operating_speed_rpm": 5000.0},
        "overrides": {"torque_Nm": 1.0},
        "inputs": {"mu": {"distribution": "uniform", "lower": 0.05, "upper": 0.5},
                   "sfd_damping_N_s_per_m": {"distribution": "constant", "value": 0.0}},
        "design": {"method": "sobol", "n": 64, "seed": 11},
        "execution": {"executor": "serial"},
        "risk": {"min_operating_speed_rpm": 4000.0, "speed_step_rpm": 500.0,
                 "map_speeds_rpm": [3000.0, 5000.0],
                 "maps": {"torque": {"parameter": "torque_Nm", "levels": [1.0, 2.0, 4.0], "n": 64}},
                 "surrogate": {"enabled": False}, **risk},
    }


def _p_slipping(torque_Nm: float, low: float = 0.05, high: float = 0.5) -> float:
    return min(1.0, max(0.0, (SLIP_THRESHOLD_NM / torque_Nm - low) / (high - low)))


@pytest.fixture(scope="module")
def known_answer(tmp_path_factory):
    folder = tmp_path_factory.mktemp("known")
    out = folder / "report"
    path = _write_study(folder, _one_parameter_study(out))
    return path, out, _run(path)


def test_p_unstable_matches_the_analytic_exceedance_probability(known_answer):
    _, out, outcome = known_answer
    page = _page(out)
    table_csv = next(name for name, rows in page.tables.items() if rows and "torque_Nm" in rows[0]
                     and "stage2" in rows[0])
    table = pd.read_csv(out / table_csv)
    assert list(table["torque_Nm"]) == [1.0, 2.0, 4.0]
    for _, row in table.iterrows():
        exact = _p_slipping(row["torque_Nm"])
        assert row["lower"] <= exact <= row["upper"]
        # 64 one-dimensional Sobol' points: the fraction is within a few 1/n of the exact value
        assert abs(row["p"] - exact) <= 3 / row["n"]
        assert abs(row["p_locked"] - (1 - exact)) <= 3 / row["n"]


def test_p_unstable_against_speed_is_zero_below_and_slip_probability_above_the_critical(known_answer):
    _, out, _ = known_answer
    curve = pd.read_csv(out / "p_unstable_vs_speed.csv")
    below = curve[curve["speed_rpm"] < 3200.0]
    above = curve[curve["speed_rpm"] >= 3500.0]
    assert (below["k"] == 0).all()
    exact = _p_slipping(1.0)
    assert (abs(above["p"] - exact) <= 3 / 64).all()


def test_rerun_reuses_every_stored_evaluation(known_answer):
    path, _, first = known_answer
    again = _run(path)
    counts = again.manifest["kind_details"]["counts"]
    assert counts["evaluated"] == 0 and counts["reused"] == counts["rows"]
    assert again.manifest["kind_details"]["headline"]["p_unstable_mcos_reference"]["k"] == \
        first.manifest["kind_details"]["headline"]["p_unstable_mcos_reference"]["k"]


def test_parsed_toml_and_loaded_study_give_the_same_report_numbers(known_answer, tmp_path):
    """The registry's handler passes a Study; ``run_risk_study`` also takes the parsed TOML."""
    import tomllib

    from uqspline import load_rig
    from uqspline.studies.kinds.risk import run_risk_study

    path, _, outcome = known_answer
    config = tomllib.loads(path.read_text())
    details = run_risk_study(config, load_rig(RIG), tmp_path / "from_dict", quiet=True, executor="serial",
                             study_path=path)
    study_headline = outcome.manifest["kind_details"]["headline"]
    assert details["headline"]["map_torque"]["k"] == study_headline["map_torque"]["k"]
    assert details["headline"]["p_unstable_mcos_reference"]["k"] == study_headline["p_unstable_mcos_reference"]["k"]


def test_posterior_draws_replace_the_prior(tmp_path):
    """A calibration posterior concentrated on μ in [0.30, 0.36]: at T = 1 N·m every draw slips
    (μT < 0.48: unstable), at T = 2 N·m every draw sticks (μT > 0.48: locked, stable)."""
    az = pytest.importorskip("arviz")
    draws = np.random.default_rng(3).uniform(0.30, 0.36, size=(2, 100))
    posterior = tmp_path / "calibration" / "posterior.nc"
    posterior.parent.mkdir()
    az.from_dict(posterior={"mu": draws}).to_netcdf(str(posterior))
    study = _one_parameter_study(tmp_path / "report", input_source="posterior",
                                 posterior_file=str(posterior))
    study["risk"]["maps"]["torque"].update(levels=[1.0, 2.0], n=16)
    study["design"]["n"] = 16
    outcome = _run(_write_study(tmp_path, study))
    text = (tmp_path / "report" / "index.html").read_text(encoding="utf-8")
    assert "calibration posterior posterior.nc" in text and "r_hat" in text
    runs = outcome.results
    assert runs["mu"].between(0.30, 0.36).all()
    by_level = outcome.manifest["kind_details"]["headline"]["map_torque"]
    assert by_level["k"] == [16, 0] and by_level["p_locked"] == [0.0, 1.0]


# ----------------------------------------------------------------------------------------------
# The [risk] table is checked before anything runs
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("change, message", [
    (lambda s: s["risk"].update(colour="red"), "risk.colour: unknown key"),
    (lambda s: s["risk"]["maps"]["torque"].update(levels=[1.0, -1.0]),
     "risk.maps.torque.levels: the rig refuses torque_Nm = -1"),
    (lambda s: s["risk"].update(envelope={"torque_Nm": [0.5, 8.0]}) or s["risk"]["maps"]["torque"].update(
        levels=[1.0, 20.0]), "risk.maps.torque.levels: 20 lies outside risk.envelope.torque_Nm"),
    (lambda s: s["risk"].pop("min_operating_speed_rpm"), "risk.min_operating_speed_rpm: is missing"),
    (lambda s: s["risk"]["maps"]["torque"].update(parameter="mu"), "'mu' is an uncertain input"),
    (lambda s: s["risk"]["maps"]["torque"].update(action="maybe"), "risk.maps.torque.action: must be one of"),
    (lambda s: s["risk"].update(envelope={"torque_Nm": [2.0, 8.0]}), "excludes the reference value 1"),
])
def test_bad_risk_table_is_refused_naming_the_key(tmp_path, change, message):
    study = _one_parameter_study(tmp_path / "report")
    change(study)
    with pytest.raises(StudyError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_study(_write_study(tmp_path, study), kinds=KINDS)
    assert not (tmp_path / "report").exists()


def test_an_action_that_works_by_locking_the_couplings_says_what_it_rests_on(tiny_report):
    """The torque action of the tiny study is met at a level where every coupling sticks: the
    page must say that this stability comes from the slip criterion, not from damping."""
    out, _ = tiny_report
    actions = (out / "summary.md").read_text(encoding="utf-8").split("## Actions")[1].split("\n## ")[0]
    torque = next(line for line in actions.splitlines() if line.startswith("torque T"))
    assert "is the smallest setting that meets the target" in torque, torque
    assert "the couplings lock" in torque and "slip criterion" in torque, torque


def test_separation_margin_check_uses_the_sampled_first_critical_speeds(tiny_report):
    out, outcome = tiny_report
    runs = pd.read_parquet(out / RUNS_FILE)
    crit = runs[runs["block"] == "critical"]
    assert crit["first_critical_speed_rpm"].nunique() == len(crit)  # the support stiffness varies
    # the API rule below the range: margin (N_min − Nc)/N_min >= 16 % for a lightly damped mode
    margin = (4000.0 - crit["first_critical_speed_rpm"]) / 4000.0
    violated = int((margin < 0.16).sum())
    headline = outcome.manifest["kind_details"]["headline"]["separation_margin_violation"]
    assert headline["k"] == violated and headline["n"] == len(crit)
    assert math.isfinite(headline["upper_one_sided"])
