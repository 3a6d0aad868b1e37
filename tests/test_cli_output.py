"""The command line as a user meets it: stage lines on stderr when the output goes to a file, a
version, a summary.json beside the report, and a bug that says it is one."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import tomli_w

from uqspline import __version__, cli

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "data" / "rigs" / "dai2023.toml"
UQSPLINE = [sys.executable, "-c", "import sys; from uqspline.cli import main; sys.exit(main())"]
# The command runs its serial risk study in this one process, beside the other pytest worker:
# one BLAS thread, so that OpenBLAS's threads do not oversubscribe the cores.
ONE_BLAS_THREAD = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


def _small_risk_study(folder: Path) -> Path:
    study = {
        "study": {"name": "cli_risk", "kind": "risk", "rig": str(RIG), "output": "out"},
        "settings": {"speed_range_rpm": [2500.0, 5000.0], "operating_speed_rpm": 4500.0},
        "overrides": {"torque_Nm": 0.4844, "sfd_supply_pressure_Pa": 0.0, "spline_oil_flow_L_per_min": 1.5},
        "inputs": {"mu_lubricated": {"distribution": "uniform", "lower": 0.15, "upper": 0.25}},
        "design": {"method": "sobol", "n": 16, "seed": 3},
        "execution": {"executor": "serial"},
        "risk": {"min_operating_speed_rpm": 4000.0, "target": 0.05, "speed_step_rpm": 500.0,
                 "map_speeds_rpm": [3000.0, 4500.0], "surrogate": {"enabled": False},
                 "maps": {"torque": {"parameter": "torque_Nm", "levels": [0.4844, 5.0], "n": 16}}},
    }
    path = folder / "study.toml"
    path.write_bytes(tomli_w.dumps(study).encode())
    return path


def test_stage_lines_reach_a_file_when_the_output_is_not_a_terminal(tmp_path):
    study = _small_risk_study(tmp_path)
    log = tmp_path / "log.txt"
    with open(log, "w") as handle:
        done = subprocess.run([*UQSPLINE, "report", str(study)], stdout=handle, stderr=subprocess.STDOUT,
                              env=ONE_BLAS_THREAD)
    text = log.read_text()
    assert done.returncode == 0, text
    for n in (1, 2, 3, 4):
        assert f"stage {n}/4:" in text, text
    stages = [line for line in text.splitlines() if "stage " in line]
    assert all(line.startswith("uqspline [") and " s] stage " in line for line in stages), stages
    assert "\r" not in text, "a progress bar reached a file"
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["kind"] == "risk" and "p_unstable_mcos_reference" in summary["headline"]


def test_quiet_keeps_only_the_result_line(tmp_path):
    study = _small_risk_study(tmp_path)
    done = subprocess.run([*UQSPLINE, "report", str(study), "--quiet"], capture_output=True, text=True,
                          env=ONE_BLAS_THREAD)
    assert done.returncode == 0, done.stderr
    assert "stage " not in done.stderr and done.stdout.count("\n") == 1


def test_version_is_printed(capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"uqspline {__version__}"


def test_every_option_has_help():
    parser = cli.build_parser()
    actions = [a for a in parser._actions]
    for sub in parser._subparsers._group_actions[0].choices.values():
        actions += sub._actions
    missing = [a.option_strings or a.dest for a in actions if not a.help]
    assert not missing, missing


def test_a_bug_exits_1_asking_for_a_report_and_debug_shows_the_traceback(monkeypatch, capsys, tmp_path):
    from uqspline.studies import runner

    def broken(*args, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(runner, "load_study", broken)
    study = _small_risk_study(tmp_path)
    assert cli.main(["run", str(study)]) == 1
    err = capsys.readouterr().err
    assert "this is a bug in uqspline" in err and "--debug" in err and "Traceback" not in err
    with pytest.raises(ZeroDivisionError):
        cli.main(["--debug", "run", str(study)])
    with pytest.raises(ZeroDivisionError):
        cli.main(["run", str(study), "--debug"])


def test_status_answers_for_every_kind_without_writing(tmp_path, capsys):
    study = _small_risk_study(tmp_path)
    assert cli.main(["status", str(study), "--json"]) == 0
    status = json.loads(capsys.readouterr().out)
    assert {k: status[k] for k in ("planned", "done", "failed", "remaining")} == {
        "planned": 48, "done": 0, "failed": 0, "remaining": 48}
    assert [(b["block"], b["planned"]) for b in status["blocks"]] == [("reference", 16), ("map torque", 32)]
    assert not (tmp_path / "out").exists()
    for name in ("dai2023_risk", "sensitivity", "calibration", "paper_figures", "paper_test_matrix",
                 "dai2023_next_test", "sweep_example", "calibration_full"):
        assert cli.main(["status", str(ROOT / "studies" / f"{name}.toml")]) == 0, name
        out = capsys.readouterr().out
        assert "done " in out and "block " in out and " remaining" in out, (name, out)
