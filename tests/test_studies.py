"""Study files and the study runner (uqspline.studies, ``uqspline run|status``).

Small designs on the reference rig over a reduced speed range keep this file fast; the forward
function costs a few ms per sample.
"""
from __future__ import annotations

import json
import math
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from uqspline import cli
from uqspline.forward import forward
from uqspline.physics.lubrication import friction_from_oil_flow
from uqspline.paper_data import load_statements
from uqspline.rig import load_rig
from uqspline.studies import (
    KINDS,
    StudyError,
    StudyKind,
    evaluation_context,
    load_study,
    model_columns,
    parse_study,
    run_study,
    study_status,
    with_kind,
)

REPO = Path(__file__).resolve().parents[1]
RIG = REPO / "data" / "rigs" / "dai2023.toml"
UQSPLINE = [sys.executable, "-c", "import sys; from uqspline.cli import main; sys.exit(main())"]


def study_text(name="small", n=16, seed=7, output=None, extra="", chunk_size=None, executor="serial",
               inputs=None):
    """A small sweep: mu and SFD supply pressure uncertain, a 2500-4500 r/min range."""
    lines = [
        "[study]",
        f'name = "{name}"',
        'kind = "sweep"',
        f'rig = "{RIG}"',
        f'output = "{output or "out_" + name}"',
        "",
        "[settings]",
        "speed_range_rpm = [2500.0, 4500.0]",
        "operating_speed_rpm = 4500.0",
        "",
        inputs if inputs is not None else (
            "[inputs.mu]\ndistribution = \"uniform\"\nlower = 0.1\nupper = 0.45\n\n"
            "[inputs.sfd_supply_pressure_Pa]\ndistribution = \"uniform\"\nlower = 0.0\nupper = 4.0e5\n"
        ),
        "[design]",
        'method = "lhs"',
        f"n = {n}",
        f"seed = {seed}",
        "",
        "[execution]",
        f'executor = "{executor}"',
    ]
    if chunk_size:
        lines.append(f"chunk_size = {chunk_size}")
    return "\n".join(lines) + "\n" + extra


def write_study(folder: Path, text: str, name="study.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def stored_rows(store: Path) -> int:
    try:
        with sqlite3.connect(f"file:{store}?mode=ro", uri=True) as db:
            return db.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0]
    except sqlite3.OperationalError:  # the file exists but its schema is not committed yet
        return 0


def results_of(outcome_dir: Path) -> pd.DataFrame:
    return pd.read_parquet(outcome_dir / "results.parquet")


# --------------------------------------------------------------------------------------------
# What a run writes and what it computes
# --------------------------------------------------------------------------------------------
def test_a_sweep_writes_design_results_and_manifest_and_matches_raw_forward(tmp_path, capsys):
    path = write_study(tmp_path, study_text(n=12))
    outcome = run_study(path, quiet=True)
    out = tmp_path / "out_small"
    assert {p.name for p in out.iterdir()} >= {"design.parquet", "results.parquet", "results.csv",
                                               "manifest.json", "store.sqlite"}
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert re.search(r"12 rows, 12 runs .* 0 failed, [\d.]+ s wall, [\d.]+ runs/s", line)

    design = pd.read_parquet(out / "design.parquet")
    results = results_of(out)
    pd.testing.assert_frame_equal(results[design.columns], design)
    # the runner's outputs are raw forward's on the same rows, bit for bit
    rig = load_rig(RIG)
    raw = forward(rig, design, operating_speed_rpm=4500.0, speed_range_rpm=(2500.0, 4500.0))
    for col in ("threshold_speed_rpm", "stability_margin", "friction_torque_ratio", "first_critical_speed_rpm"):
        np.testing.assert_array_equal(results[col].to_numpy(), raw[col].to_numpy())
    assert list(results["status"]) == list(raw["status"])

    manifest = json.loads((out / "manifest.json").read_text())
    record = json.loads((out / "run.json").read_text())  # this run: counts, execution, times
    assert manifest["state"] == "complete"
    assert manifest["study"]["file_sha256"] == __import__("hashlib").sha256(path.read_bytes()).hexdigest()
    assert manifest["rig"]["sha256_after_overrides"] == rig.content_hash()
    assert manifest["design_seed"] == 7 and record["kind_details"]["design"]["seed"] == 7
    assert record["kind_details"]["counts"]["evaluated"] == 12
    assert record["execution"]["executor"] == "serial"
    assert "started_utc" not in manifest and "host" not in manifest  # the manifest is the same on any machine
    assert outcome.results is not None and len(outcome.results) == 12


def test_the_design_is_regenerated_from_its_seed_and_a_rerun_reuses_the_store(tmp_path):
    path = write_study(tmp_path, study_text(n=10))
    first = run_study(path, quiet=True)
    again = run_study(path, quiet=True)
    assert again.manifest["kind_details"]["counts"]["reused"] == 10
    assert again.manifest["kind_details"]["counts"]["evaluated"] == 0
    assert again.manifest["kind_details"]["executor"]["started"] is False
    pd.testing.assert_frame_equal(first.results.reset_index(drop=True), results_of(tmp_path / "out_small"))


def test_the_store_context_changes_with_the_rig_overrides_and_the_settings(tmp_path):
    base = load_study(write_study(tmp_path, study_text()))
    other_rig = load_study(write_study(tmp_path, study_text(extra='[overrides]\n"model.amplitude_law" = "clearance"\n'),
                                       "b.toml"))
    other_range = load_study(write_study(tmp_path, study_text().replace("[2500.0, 4500.0]", "[2400.0, 4500.0]"),
                                         "c.toml"))
    contexts = {evaluation_context(s) for s in (base, other_rig, other_range)}
    assert len(contexts) == 3
    assert json.loads(evaluation_context(base))["rig_sha256"] == load_rig(RIG).content_hash()


def test_integer_overrides_reach_the_rig_as_integers(tmp_path):
    """``"couplings.output_end.teeth" = 20`` and ``"model.reduced_modes" = 6`` in [overrides] are
    integer fields of the rig: they stay integers (a float 20.0 is refused by the rig file) and
    change the model the study runs."""
    extra = '[overrides]\n"couplings.output_end.teeth" = 20\n"model.reduced_modes" = 6\n'
    study = load_study(write_study(tmp_path, study_text(extra=extra)))
    assert study.rig.get("couplings.output_end.teeth") == 20 and isinstance(study.rig.get("couplings.output_end.teeth"), int)
    assert study.rig.get("model.reduced_modes") == 6
    from uqspline.physics.model import build_model
    assert build_model(study.rig).couplings[1].teeth == 20


def test_oil_flow_is_mapped_to_mu_and_both_are_recorded(tmp_path):
    inputs = (
        "[inputs.oil_flow_decay_L_per_min]\ndistribution = \"uniform\"\nlower = 0.2\nupper = 1.0\n\n"
    )
    extra = (
        "[[test_points]]\nspline_oil_flow_L_per_min = 0.0\n\n"
        "[[test_points]]\nspline_oil_flow_L_per_min = 0.5\n\n"
        "[[test_points]]\nspline_oil_flow_L_per_min = 1.5\n"
    )
    path = write_study(tmp_path, study_text(n=4, inputs=inputs, extra=extra))
    study = load_study(path)
    design = study.plan.samples
    assert list(model_columns(design)) == ["mu"]
    expected = friction_from_oil_flow(design["spline_oil_flow_L_per_min"], design["oil_flow_decay_L_per_min"])
    np.testing.assert_array_equal(design["mu"], expected)
    assert set(design.loc[design["spline_oil_flow_L_per_min"] == 0.0, "mu"]) == {0.8}
    assert set(design.loc[design["spline_oil_flow_L_per_min"] == 1.5, "mu"]) == {0.2}
    outcome = run_study(path, quiet=True)
    assert {"spline_oil_flow_L_per_min", "oil_flow_decay_L_per_min", "mu"} <= set(outcome.results.columns)
    # the 0 and 1.5 L/min points do not depend on q0: 4 rows each, one forward run each
    assert outcome.manifest["kind_details"]["counts"]["evaluated"] == 4 + 1 + 1


# --------------------------------------------------------------------------------------------
# The paper's test matrix
# --------------------------------------------------------------------------------------------
def _stated_values(quantity):
    table = load_statements()
    return sorted(table.loc[table["quantity"] == quantity, "value"].astype(float))


def test_paper_test_matrix_study_holds_the_papers_three_one_factor_series():
    study = load_study(REPO / "studies" / "paper_test_matrix.toml")
    tp = study.test_points
    flows, pressures_MPa, torques = (_stated_values(q) for q in (
        "spline_oil_flow_tested", "sfd_supply_pressure_tested", "torque_tested"))
    no_load = _stated_values("transmitted_torque_no_load")[0]
    oil = tp[tp["series"] == "oil_flow"]
    assert sorted(oil["spline_oil_flow_L_per_min"]) == flows
    assert set(oil["sfd_supply_pressure_Pa"]) == {0.0} and set(oil["torque_Nm"]) == {no_load}
    sfd = tp[tp["series"] == "sfd_pressure"]
    assert sorted(set(sfd["sfd_supply_pressure_Pa"])) == pytest.approx([p * 1e6 for p in pressures_MPa])
    assert sorted(set(sfd["spline_oil_flow_L_per_min"])) == [flows[0], flows[-1]]  # dry and full
    assert len(sfd) == 2 * len(pressures_MPa) and set(sfd["torque_Nm"]) == {no_load}
    tq = tp[tp["series"] == "torque"]
    assert sorted(tq["torque_Nm"]) == torques
    assert set(tq["spline_oil_flow_L_per_min"]) == {flows[-1]} and set(tq["sfd_supply_pressure_Pa"]) == {0.0}
    # uncertain inputs at every test point, mu derived from the oil flow
    plan = study.plan.samples
    n = study.design.n
    assert len(plan) == len(tp) * n
    assert {"sfd_gas_fraction", "oil_flow_decay_L_per_min", "mu"} <= set(plan.columns)
    dry = plan["spline_oil_flow_L_per_min"] == 0.0
    np.testing.assert_array_equal(plan.loc[dry, "mu"], plan.loc[dry, "mu_dry"])
    status = study_status(REPO / "studies" / "paper_test_matrix.toml")
    # the (1.5 L/min, 0 Pa, no load) point is in all three series, (0 L/min, 0 Pa, no load) in two
    assert status["planned"] == (len(tp) - 3) * n


# --------------------------------------------------------------------------------------------
# Resume, executors, concurrency
# --------------------------------------------------------------------------------------------
def test_a_killed_run_resumes_to_exactly_the_planned_evaluations_and_the_uninterrupted_results(tmp_path):
    n, chunk = 300, 5
    killed = write_study(tmp_path, study_text(name="killed", n=n, chunk_size=chunk))
    store = tmp_path / "out_killed" / "store.sqlite"
    run = subprocess.Popen([*UQSPLINE, "run", str(killed), "--quiet"], stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, cwd=tmp_path)
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            if store.exists() and stored_rows(store) >= 40:
                break
            assert run.poll() is None, run.stderr.read().decode()
            time.sleep(0.02)
        os.kill(run.pid, signal.SIGKILL)
    finally:
        run.wait(timeout=30)
    partial = stored_rows(store)
    assert 40 <= partial < n, "the run was not killed mid-way"
    assert partial % chunk == 0, "only whole chunks are stored"
    assert json.loads((tmp_path / "out_killed" / "manifest.json").read_text())["state"] == "running"
    status = study_status(killed)
    assert status["blocks"] == [{"block": "design", "planned": n, "done": partial, "failed": 0,
                                 "remaining": n - partial, "unit": "evaluations"}]
    assert {k: v for k, v in status.items() if k != "blocks"} == {"planned": n, "done": partial, "failed": 0,
                                                                   "remaining": n - partial}

    assert cli.main(["run", str(killed), "--quiet", "--executor", "serial"]) == 0
    assert json.loads((tmp_path / "out_killed" / "manifest.json").read_text())["state"] == "complete"
    record = json.loads((tmp_path / "out_killed" / "run.json").read_text())
    assert record["kind_details"]["counts"]["reused"] == partial
    assert record["kind_details"]["counts"]["evaluated"] == n - partial
    assert stored_rows(store) == n
    with sqlite3.connect(store) as db:
        assert db.execute("SELECT COUNT(DISTINCT key) FROM evaluations").fetchone()[0] == n

    reference = write_study(tmp_path, study_text(name="reference", n=n))
    run_study(reference, quiet=True)
    pd.testing.assert_frame_equal(results_of(tmp_path / "out_killed"), results_of(tmp_path / "out_reference"),
                                  check_exact=True)


def test_serial_processes_and_a_dask_local_cluster_give_identical_results(tmp_path):
    frames = {}
    for executor in ("serial", "processes", "dask"):
        path = write_study(tmp_path, study_text(name=executor, n=24, chunk_size=5), f"{executor}.toml")
        outcome = run_study(path, executor=executor, workers=None if executor == "serial" else 2, quiet=True)
        info = outcome.manifest["kind_details"]["executor"]
        assert info["kind"] == executor
        if executor != "serial":
            assert info["n_workers"] == 2
        frames[executor] = results_of(tmp_path / f"out_{executor}")
    assert "LocalCluster" in outcome.manifest["kind_details"]["executor"]["repr"]
    pd.testing.assert_frame_equal(frames["serial"], frames["processes"], check_exact=True)
    pd.testing.assert_frame_equal(frames["serial"], frames["dask"], check_exact=True)

    # an existing cluster, addressed as with --scheduler, is used and left running
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        path = write_study(tmp_path, study_text(name="remote", n=24, chunk_size=5), "remote.toml")
        outcome = run_study(path, scheduler=cluster.scheduler_address, quiet=True)
        assert outcome.manifest["kind_details"]["executor"]["scheduler"] == cluster.scheduler_address
        assert cluster.scheduler is not None and len(cluster.workers) == 2
    pd.testing.assert_frame_equal(frames["serial"], results_of(tmp_path / "out_remote"), check_exact=True)


def test_two_concurrent_runs_of_one_study_leave_one_sound_store(tmp_path):
    n = 120
    path = write_study(tmp_path, study_text(name="shared", n=n, chunk_size=4))
    runs = [subprocess.Popen([*UQSPLINE, "run", str(path), "--quiet"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, cwd=tmp_path) for _ in range(2)]
    for run in runs:
        _, err = run.communicate(timeout=120)
        assert run.returncode == 0, err
    store = tmp_path / "out_shared" / "store.sqlite"
    with sqlite3.connect(store) as db:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        assert db.execute("SELECT COUNT(*), COUNT(DISTINCT key) FROM evaluations").fetchone() == (n, n)
    assert {k: v for k, v in study_status(path).items() if k != "blocks"} == {"planned": n, "done": n, "failed": 0,
                                                                               "remaining": 0}
    reference = write_study(tmp_path, study_text(name="alone", n=n))
    run_study(reference, quiet=True)
    pd.testing.assert_frame_equal(results_of(tmp_path / "out_shared"), results_of(tmp_path / "out_alone"),
                                  check_exact=True)


def test_status_json_has_the_four_keys_and_its_blocks_and_writes_nothing_before_a_run(tmp_path, capsys):
    path = write_study(tmp_path, study_text(n=6))
    assert cli.main(["status", str(path), "--json"]) == 0
    before = json.loads(capsys.readouterr().out)
    block = {"block": "design", "unit": "evaluations"}
    assert before == {"planned": 6, "done": 0, "failed": 0, "remaining": 6,
                      "blocks": [{**block, "planned": 6, "done": 0, "failed": 0, "remaining": 6}]}
    assert not (tmp_path / "out_small").exists()
    run_study(path, quiet=True)
    capsys.readouterr()
    assert cli.main(["status", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"planned": 6, "done": 6, "failed": 0, "remaining": 0,
                                                   "blocks": [{**block, "planned": 6, "done": 6, "failed": 0,
                                                               "remaining": 0}]}


# --------------------------------------------------------------------------------------------
# Bad input: one message naming the key (and line), exit 2, nothing written
# --------------------------------------------------------------------------------------------
BASE = study_text(name="bad")

BAD_CASES = {
    # id: (replace old -> new in BASE (or append), expected message parts, text of the offending line)
    "unknown key": (("seed = 7", "seed = 7\nsedd = 3"), ["design.sedd", "unknown key"], "sedd = 3"),
    "unknown table": (("[execution]", "[desgin]\nn = 3\n\n[execution]"), ["desgin", "unknown table"], "[desgin]"),
    "wrong type n": (("n = 16", 'n = "16"'), ["design.n", "must be an integer"], 'n = "16"'),
    "wrong type range": (("speed_range_rpm = [2500.0, 4500.0]", "speed_range_rpm = 3000"),
                         ["settings.speed_range_rpm", "[low, high]"], "speed_range_rpm = 3000"),
    "wrong type executor": (('executor = "serial"', "executor = 2"), ["execution.executor", "must be a string"],
                            "executor = 2"),
    "unknown executor": (('executor = "serial"', 'executor = "threads"'), ["execution.executor", "'threads'"],
                         'executor = "threads"'),
    "inverted uniform": (("lower = 0.1\nupper = 0.45", "lower = 0.45\nupper = 0.1"),
                         ["inputs.mu", "lower must be < upper"], "lower = 0.45"),
    "negative sd": (('[inputs.mu]\ndistribution = "uniform"\nlower = 0.1\nupper = 0.45',
                     '[inputs.mu]\ndistribution = "truncnormal"\nmean = 0.2\nsd = -0.1\nlower = 0.0\nupper = 0.5'),
                    ["inputs.mu.sd", "sd must be > 0"], "sd = -0.1"),
    "unknown distribution field": (("upper = 0.45", "upper = 0.45\nstd = 0.1"), ["inputs.mu.std", "unknown field"],
                                   "std = 0.1"),
    "normal clearance": (("[design]", '[inputs.clearance_m]\ndistribution = "normal"\nmean = 5e-5\nsd = 1e-5\n\n'
                          "[design]"), ["inputs.clearance_m", "physical bounds"], "[inputs.clearance_m]"),
    "unknown parameter in inputs": (("[inputs.mu]", "[inputs.friction]"), ["inputs.friction", "unknown parameter"],
                                    "[inputs.friction]"),
    "unknown parameter in test point": (("[execution]", "[[test_points]]\nspeed_rpm = 3.0\n\n[execution]"),
                                        ["test_points[0].speed_rpm", "unknown parameter"], "speed_rpm = 3.0"),
    "value the rig refuses": (("[design]", "[overrides]\ntorque_Nm = -1.0\n\n[design]"),
                              ["overrides.torque_Nm", "operating.torque_Nm must be >= 0"], "torque_Nm = -1.0"),
    "support the rig refuses": (("[design]", '[inputs.torque_Nm]\ndistribution = "uniform"\nlower = -1.0\n'
                                 "upper = 1.0\n\n[design]"), ["inputs.torque_Nm", "operating.torque_Nm must be >= 0"],
                                "[inputs.torque_Nm]"),
    "dotted parameter path": (("[design]", '[inputs."couplings.turbine_end.clearance_m"]\ndistribution = "uniform"\n'
                               "lower = -1e-5\nupper = 5e-5\n\n[design]"),
                              ['inputs."couplings.turbine_end.clearance_m"', "clearance_m must be >= 0"],
                              '[inputs."couplings.turbine_end.clearance_m"]'),
    "missing rig": ((f'rig = "{RIG}"', 'rig = "no/such/rig.toml"'), ["study.rig", "rig file not found"],
                    'rig = "no/such/rig.toml"'),
    "missing data file": (("[execution]", '[test_matrix]\nfile = "missing.csv"\n\n[execution]'),
                          ["test_matrix.file", "data file not found"], 'file = "missing.csv"'),
    "toml syntax": (("n = 16", "n = = 16"), ["TOML syntax error", "line"], None),
    "unknown kind": (('kind = "sweep"', 'kind = "sweeep"'), ["study.kind", "unknown kind 'sweeep'"], 'kind = "sweeep"'),
    "mu given twice": (("[design]", "[overrides]\nspline_oil_flow_L_per_min = 1.0\n\n[design]"),
                       ["inputs.mu", "mu is computed from spline_oil_flow_L_per_min"], "[inputs.mu]"),
    "decay without flow": (("[design]", "[overrides]\noil_flow_decay_L_per_min = 0.4\n\n[design]"),
                           ["overrides.oil_flow_decay_L_per_min", "needs spline_oil_flow_L_per_min"],
                           "oil_flow_decay_L_per_min = 0.4"),
    "operating speed outside range": (("operating_speed_rpm = 4500.0", "operating_speed_rpm = 6000.0"),
                                      ["settings.operating_speed_rpm", "must lie in the speed range"],
                                      "operating_speed_rpm = 6000.0"),
    "inconsistent test points": (("[execution]", "[[test_points]]\ntorque_Nm = 1.0\n\n[[test_points]]\n"
                                  "sfd_gas_fraction = 0.99\n\n[execution]"),
                                 ["test_points[0]", "missing ['sfd_gas_fraction']"], "[[test_points]]"),
    "missing name": (('name = "bad"\n', ""), ["study.name", "is missing"], "[study]"),
}


@pytest.mark.parametrize("case", list(BAD_CASES), ids=list(BAD_CASES))
@pytest.mark.parametrize("command", ["run", "status"])
def test_each_bad_input_gives_one_message_naming_the_key_and_exit_2_with_nothing_written(
        tmp_path, capsys, case, command):
    (old, new), parts, line_text = BAD_CASES[case]
    assert old in BASE
    text = BASE.replace(old, new, 1)
    path = write_study(tmp_path, text)
    assert cli.main([command, str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for part in parts:
        assert part in err, err
    if line_text is not None:
        line = next(i for i, ln in enumerate(text.splitlines(), 1) if ln.strip() == line_text.strip())
        assert f"study.toml:{line}:" in err, err
    assert not (tmp_path / "out_bad").exists()


def test_a_missing_study_file_exits_2(tmp_path, capsys):
    assert cli.main(["run", str(tmp_path / "none.toml")]) == 2
    assert "study file not found" in capsys.readouterr().err


def test_the_command_line_overrides_the_execution_table():
    from uqspline.studies.runner import ExecutionSpec, resolve_execution

    study = ExecutionSpec("processes", workers=2)
    assert resolve_execution(study, None, None, None) == study
    assert resolve_execution(study, "dask", None, None) == ExecutionSpec("dask", workers=2)  # a LocalCluster of 2
    assert resolve_execution(study, "serial", None, None) == ExecutionSpec("serial")
    remote = ExecutionSpec("dask", scheduler="tcp://head:8786")
    assert resolve_execution(remote, None, None, None) == remote
    assert resolve_execution(remote, None, 3, None) == ExecutionSpec("dask", workers=3)  # --workers: LocalCluster
    assert resolve_execution(remote, "processes", None, None) == ExecutionSpec("processes")
    assert resolve_execution(ExecutionSpec("serial"), None, None, "tcp://h:1") == ExecutionSpec("dask", scheduler="tcp://h:1")


def test_command_line_executor_combinations_that_cannot_work_are_refused(tmp_path, capsys):
    path = write_study(tmp_path, study_text(name="bad"))
    assert cli.main(["run", str(path), "--executor", "processes", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "--scheduler needs --executor dask" in capsys.readouterr().err
    assert cli.main(["run", str(path), "--executor", "serial", "--workers", "2"]) == 2
    assert "does not apply to the serial executor" in capsys.readouterr().err
    assert not (tmp_path / "out_bad").exists()


# --------------------------------------------------------------------------------------------
# The kind registry
# --------------------------------------------------------------------------------------------
def test_a_registered_kind_receives_the_study_and_a_missing_module_fails_only_its_kind(tmp_path):
    seen = {}

    def handler(run):
        seen["rig"], seen["table"] = run.rig.name, dict(run.study.tables["custom"])
        evaluated = run.evaluate(pd.DataFrame({"mu": [0.2, 0.3]}))
        seen["status"] = list(evaluated.results["status"])
        return {"summary": "custom done"}

    kinds = with_kind(KINDS, StudyKind("custom", handler, tables=("custom",)))
    kinds = with_kind(kinds, StudyKind("broken", handler, module="uqspline._no_such_module"))
    text = study_text(name="custom").replace('kind = "sweep"', 'kind = "custom"') + "\n[custom]\nlevel = 3\n"
    outcome = run_study(write_study(tmp_path, text), quiet=True, kinds=kinds)
    assert seen["rig"] == "dai2023" and seen["table"] == {"level": 3} and len(seen["status"]) == 2
    assert outcome.manifest["state"] == "complete"
    broken = write_study(tmp_path, study_text(name="broken").replace('kind = "sweep"', 'kind = "broken"'), "b.toml")
    with pytest.raises(StudyError, match="needs the module uqspline._no_such_module"):
        run_study(broken, kinds=kinds)
    assert not (tmp_path / "out_broken").exists()
    # the other kinds are unaffected
    assert load_study(write_study(tmp_path, study_text(name="fine"), "c.toml")).kind == "sweep"


def test_the_registry_lists_the_later_kinds_and_imports_a_kind_module_only_to_run_it():
    assert {"sweep", "paper_figures", "sensitivity", "surrogate", "calibration", "risk"} <= set(KINDS)
    assert KINDS["paper_figures"].module == "uqspline.studies.kinds.paper_figures"
    probe = ("import sys, uqspline.studies as s; s.load_study(sys.argv[1]); "
             "print('uqspline.studies.kinds.paper_figures' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", probe, str(REPO / "studies" / "sweep_example.toml")],
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# --------------------------------------------------------------------------------------------
# Property-based checks of the schema
# --------------------------------------------------------------------------------------------
def _base_data():
    return {
        "study": {"name": "prop", "kind": "sweep", "rig": str(RIG), "output": "out_prop"},
        "settings": {"speed_range_rpm": [2500.0, 4500.0], "operating_speed_rpm": 4500.0},
        "inputs": {"mu": {"distribution": "uniform", "lower": 0.1, "upper": 0.45}},
        "design": {"method": "lhs", "n": 4, "seed": 1},
        "execution": {"executor": "serial"},
    }


_ALLOWED = {
    "study": {"name", "kind", "rig", "output", "description"},
    "settings": {"speed_range_rpm", "operating_speed_rpm", "reduced"},
    "design": {"method", "n", "seed", "optimization", "strength", "scramble", "common_samples"},
    "execution": {"executor", "workers", "chunk_size", "scheduler", "retry_failed"},
}
_KEY = st.from_regex(r"[a-z][a-z0-9_]{0,12}", fullmatch=True)
_PROPS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@_PROPS
@given(table=st.sampled_from(sorted(_ALLOWED)), key=_KEY, value=st.integers(0, 5))
def test_any_unknown_key_in_any_table_is_named_with_its_line(tmp_path, table, key, value):
    if key in _ALLOWED[table]:
        return
    data = _base_data()
    data[table][key] = value
    text = tomli_w.dumps(data)
    with pytest.raises(StudyError) as info:
        parse_study(text, tmp_path / "p.toml")
    message = str(info.value)
    lines = text.splitlines()
    header = lines.index(f"[{table}]")  # the key's line within its own table (names repeat across tables)
    line = next(i for i, ln in enumerate(lines, 1) if i > header and ln.startswith(f"{key} ="))
    assert f"p.toml:{line}: {table}.{key}: unknown key" in message


@_PROPS
@given(n=st.one_of(st.integers(max_value=0), st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=3),
                   st.booleans()))
def test_a_design_size_that_is_not_a_positive_integer_is_refused(tmp_path, n):
    data = _base_data()
    data["design"]["n"] = n
    with pytest.raises(StudyError, match=r"design\.n: must be"):
        parse_study(tomli_w.dumps(data), tmp_path / "p.toml")


@_PROPS
@given(a=st.floats(0.0, 1.5), b=st.floats(0.0, 1.5), n=st.integers(1, 8))
def test_uniform_friction_bounds_load_exactly_when_ordered_and_samples_stay_inside(tmp_path, a, b, n):
    data = _base_data()
    data["inputs"]["mu"].update(lower=a, upper=b)
    data["design"]["n"] = n
    text = tomli_w.dumps(data)
    if a < b:
        plan = parse_study(text, tmp_path / "p.toml").plan.samples
        assert len(plan) == n
        assert plan["mu"].between(a, b).all()
    else:
        with pytest.raises(StudyError, match=r"inputs\.mu.*lower must be < upper"):
            parse_study(text, tmp_path / "p.toml")


@_PROPS
@given(value=st.one_of(st.text(max_size=4), st.booleans(), st.lists(st.integers(), max_size=2),
                       st.floats(allow_nan=True).filter(lambda v: not (math.isfinite(v) and v > 0))))
def test_an_operating_speed_that_is_not_a_positive_number_is_refused(tmp_path, value):
    data = _base_data()
    data["settings"]["operating_speed_rpm"] = value
    try:
        text = tomli_w.dumps(data)
    except (TypeError, ValueError):  # e.g. NaN has a TOML form; some values do not
        return
    with pytest.raises(StudyError, match=r"settings\.operating_speed_rpm"):
        parse_study(text, tmp_path / "p.toml")
