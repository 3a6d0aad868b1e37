"""What a study file, a rig file or the machine can make the tool do (docs/security.md): bad input
is refused before anything is written (exit 2, the field named), an OS fault is one line naming the
path (exit 1), outputs stay inside the project, the scheduler comes from the command line only,
workers end with their parent, and debris of a killed write is removed."""
from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from uqspline import cli
from uqspline.util.atomic import atomic_write_dataframe, remove_stale_temporaries

REPO = Path(__file__).resolve().parents[1]
RIG = REPO / "data" / "rigs" / "dai2023.toml"
UQSPLINE = [sys.executable, "-c", "import sys; from uqspline.cli import main; sys.exit(main())"]


def sweep(name="probe", *, n=4, output="out", rig=None, execution='executor = "serial"', extra=""):
    return "\n".join([
        "[study]", f'name = "{name}"', 'kind = "sweep"', f'rig = "{rig or RIG}"', f'output = "{output}"', "",
        "[settings]", "speed_range_rpm = [2500.0, 4500.0]", "operating_speed_rpm = 4500.0", "",
        '[inputs.mu]\ndistribution = "uniform"\nlower = 0.1\nupper = 0.45\n',
        "[design]", f"n = {n}", "seed = 1", "", "[execution]", execution, "", extra,
    ])


def _rig_with(tmp_path: Path, old: str, new: str) -> Path:
    text = RIG.read_text()
    assert old in text
    path = tmp_path / "rig.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def _coupling_off_node(tmp_path):
    return _rig_with(tmp_path, 'external = { shaft = "turbine", at_m = 0.50 }',
                     'external = { shaft = "turbine", at_m = 0.12345 }')


# id: (how the study is built from tmp_path, the command's extra arguments, exit code, fragment of the message)
PROBES = {
    "rig the model refuses (a coupling where no node is)":
        (lambda t: sweep(rig=_coupling_off_node(t)), [], 2, "is not a node"),
    "a design of 10^9 rows": (lambda t: sweep(n=1_000_000_000), [], 2, "design.n: a design of 1,000,000,000 rows"),
    "speed range up to 1e300 r/min":
        (lambda t: sweep().replace("speed_range_rpm = [2500.0, 4500.0]", "speed_range_rpm = [0.0, 1e300]"), [], 2,
         "plausible"),
    "density of 1e300 kg/m3":
        (lambda t: sweep(extra='[overrides]\n"materials.steel.density_kg_per_m3" = 1e300\n'), [], 2,
         "materials.steel.density_kg_per_m3 = 1e+300 is outside the plausible range"),
    "SFD supply pressure of 1e300 Pa":
        (lambda t: sweep(extra="[overrides]\nsfd_supply_pressure_Pa = 1e300\n"), [], 2,
         "sfd_supply_pressure_gauge_Pa = 1e+300 is outside the plausible range"),
    "a clearance of 1e154 m":
        (lambda t: sweep(extra="[overrides]\nclearance_m = 1e154\n"), [], 2, "clearance_m = 1e+154"),
    "a scheduler named in the study file":
        (lambda t: sweep(execution='executor = "dask"\nscheduler = "tcp://192.0.2.1:8786"'), [], 2,
         "execution.scheduler: a study file does not choose the cluster"),
    "output outside the project (relative)":
        (lambda t: sweep(output="../../../../tmp/uqspline-probe-x"), [], 2, "lies outside the project"),
    "output outside the project (absolute)":
        (lambda t: sweep(output="/tmp/uqspline-probe-abs"), [], 2, "lies outside the project"),
    "a scheduler address that is not tcp:// or tls://":
        (lambda t: sweep(), ["--scheduler", "http://127.0.0.1:1"], 2, "must be tcp://host:port or tls://host:port"),
    "a scheduler that does not answer":
        (lambda t: sweep(), ["--scheduler", "tcp://127.0.0.1:9"], 1, "Dask scheduler tcp://127.0.0.1:9"),
}


@pytest.fixture
def project(tmp_path):
    """A project folder (it holds a pyproject.toml) with the study in a subfolder."""
    (tmp_path / "pyproject.toml").write_text("[project]\nname = 'probe'\n")
    (tmp_path / "studies").mkdir()
    return tmp_path


def _files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


@pytest.mark.parametrize("probe", sorted(PROBES))
def test_bad_input_is_refused_naming_the_field_and_nothing_is_written(project, capsys, probe):
    build, extra, code, fragment = PROBES[probe]
    study = project / "studies" / "study.toml"
    study.write_text(build(project))
    before = _files(project)
    started = time.monotonic()
    assert cli.main(["run", str(study), *extra]) == code
    err = capsys.readouterr().err
    assert fragment in err, err
    assert err.count("\n") == 1, f"one line expected, got {err!r}"
    assert time.monotonic() - started < 20
    assert _files(project) == before
    for stray in ("/tmp/uqspline-probe-x", "/tmp/uqspline-probe-abs"):
        assert not Path(stray).exists()


def test_status_refuses_what_run_refuses_without_allocating(project, capsys):
    study = project / "studies" / "study.toml"
    study.write_text(sweep(n=1_000_000_000))
    assert cli.main(["status", str(study)]) == 2
    assert "design.n" in capsys.readouterr().err
    assert _files(project / "studies") == {"study.toml"}


def test_a_non_utf8_rig_file_is_named(project, capsys):
    rig = project / "rig.toml"
    rig.write_bytes(RIG.read_bytes().replace(b"# ", b"# \xff\xfe ", 1))
    assert cli.main(["analyze", str(rig)]) == 2
    err = capsys.readouterr().err
    assert str(rig) in err and "not UTF-8" in err


def test_a_folder_holding_other_files_is_refused_unless_forced(project, capsys):
    study = project / "studies" / "study.toml"
    study.write_text(sweep(n=2))
    out = project / "studies" / "out"
    out.mkdir()
    foreign = {"study": {"name": "someone_else"}, "note": "not ours"}
    (out / "manifest.json").write_text(json.dumps(foreign))
    assert cli.main(["run", str(study), "--quiet"]) == 2
    assert "not the outputs of study 'probe'" in capsys.readouterr().err
    assert json.loads((out / "manifest.json").read_text()) == foreign
    assert cli.main(["run", str(study), "--quiet", "--force"]) == 0
    assert json.loads((out / "manifest.json").read_text())["study"]["name"] == "probe"
    # the study's own folder is rerun without --force
    assert cli.main(["run", str(study), "--quiet"]) == 0


def test_an_output_folder_named_on_the_command_line_may_lie_anywhere(project, tmp_path_factory, capsys):
    study = project / "studies" / "study.toml"
    study.write_text(sweep(n=2, output="../../../../tmp/never"))
    elsewhere = tmp_path_factory.mktemp("elsewhere") / "results"
    assert cli.main(["run", str(study), "--quiet", "--output", str(elsewhere)]) == 0
    assert (elsewhere / "results.csv").is_file()
    assert not Path("/tmp/never").exists()


def test_debris_of_a_killed_write_is_removed_and_a_live_writer_is_left_alone(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead_pid = int(dead.stdout)
    debris = tmp_path / f".results.parquet.{dead_pid}.abcd1234.tmp"
    live = tmp_path / f".results.csv.{os.getpid()}.efgh5678.tmp"
    other = tmp_path / ".notes.tmp"
    for path in (debris, live, other):
        path.write_text("half")
    assert remove_stale_temporaries(tmp_path) == [debris]
    assert not debris.exists() and live.exists() and other.exists()


def test_csv_cells_that_a_spreadsheet_would_run_are_written_inert(tmp_path):
    frame = pd.DataFrame({"name": ["=HYPERLINK(\"http://x\")", "+1+1", "@SUM(A1)", "-2+3", "-0.25", "plain"],
                          "value": [-1.0, 2.0, 3.0, 4.0, 5.0, 6.0]})
    atomic_write_dataframe(frame, tmp_path / "t.csv")
    back = pd.read_csv(tmp_path / "t.csv")
    assert [v[0] for v in back["name"][:4]] == ["'"] * 4
    assert list(back["name"][4:]) == ["-0.25", "plain"]
    assert list(back["value"]) == list(frame["value"])


def _descendants(pid: int) -> set[int]:
    parents = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            with contextlib.suppress(OSError):
                parents[int(entry)] = int(Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[1])
    found, frontier = set(), [pid]
    while frontier:
        parent = frontier.pop()
        kids = [c for c, p in parents.items() if p == parent]
        found.update(kids)
        frontier += kids
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find the worker processes")
def test_no_worker_outlives_a_killed_run(project):
    study = project / "studies" / "study.toml"
    study.write_text(sweep(n=4000, execution='executor = "processes"\nworkers = 2'))
    main = subprocess.Popen([*UQSPLINE, "run", str(study), "--quiet"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        workers: set[int] = set()
        while time.monotonic() < deadline and len(workers) < 3:  # the forkserver and its two workers
            time.sleep(0.5)
            workers = _descendants(main.pid)
        assert len(workers) >= 3, "the worker processes did not start"
        main.send_signal(signal.SIGKILL)
        main.wait()
        deadline = time.monotonic() + 30  # they poll every 0.5 s; the margin is for a loaded machine
        while time.monotonic() < deadline and any(_alive(p) for p in workers):
            time.sleep(0.25)
        assert not [p for p in workers if _alive(p)], "worker processes outlived the run"
    finally:
        for pid in _descendants(main.pid) | {main.pid}:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)


# -- OS faults: a read-only folder and a full disk (a tmpfs mounted here; needs root) ----------------
@contextlib.contextmanager
def _tmpfs(path: Path, size: str):
    path.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root): {done.stderr.decode().strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


@contextlib.contextmanager
def _study_that_ran(folder: Path, size: str, n: int, capsys):
    """A project on its own tmpfs of ``size`` whose sweep of ``n`` samples has run once."""
    with _tmpfs(folder, size) as root:
        (root / "pyproject.toml").write_text("")
        study = root / "study.toml"
        study.write_text(sweep(n=n))
        assert cli.main(["run", str(study), "--quiet"]) == 0
        capsys.readouterr()
        yield root, study


def test_a_read_only_tree_is_one_message_and_status_still_reads_it(tmp_path, capsys):
    with _study_that_ran(tmp_path / "ro", "20m", 3, capsys) as (root, study):
        subprocess.run(["mount", "-o", "remount,ro", str(root)], check=True)
        assert cli.main(["status", str(study), "--json"]) == 0
        status = json.loads(capsys.readouterr().out)
        assert {k: status[k] for k in ("planned", "done", "failed", "remaining")} == {
            "planned": 3, "done": 3, "failed": 0, "remaining": 0}
        study_more = study.read_text().replace("n = 3", "n = 5")
        subprocess.run(["mount", "-o", "remount,rw", str(root)], check=True)
        study.write_text(study_more)
        subprocess.run(["mount", "-o", "remount,ro", str(root)], check=True)
        assert cli.main(["run", str(study), "--quiet"]) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and str(root) in err and "Traceback" not in err, err
        assert cli.main(["analyze", str(RIG), "--out", str(root / "analysis")]) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and str(root) in err, err


def test_a_full_disk_is_one_message_and_the_store_stays_intact(tmp_path, capsys):
    with _study_that_ran(tmp_path / "full", "600k", 2, capsys) as (root, study):
        with contextlib.suppress(OSError), open(root / "filler", "wb") as filler:  # fill what is left
            while True:
                filler.write(b"\0" * 4096)
                filler.flush()
        study.write_text(sweep(n=400))
        code = cli.main(["run", str(study), "--quiet"])
        err = capsys.readouterr().err
        assert code == 1, err
        assert err.count("\n") == 1 and "Traceback" not in err and str(root) in err, err
        import sqlite3

        (root / "filler").unlink()  # room for SQLite's shared-memory file
        with sqlite3.connect(f"file:{root / 'out' / 'store.sqlite'}?mode=ro", uri=True) as db:
            assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
            assert db.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0] >= 2


def sensitivity(n_base=16, outputs='["first_critical_speed_rpm"]', rig=None):
    """mu alone: the first critical speed does not depend on it (a constant output, refused)."""
    return "\n".join([
        "[study]", 'name = "sens_probe"', 'kind = "sensitivity"', f'rig = "{rig or RIG}"', 'output = "out"', "",
        "[settings]", "speed_range_rpm = [2500.0, 4500.0]", "operating_speed_rpm = 4500.0", "",
        '[inputs.mu]\ndistribution = "uniform"\nlower = 0.1\nupper = 0.45\n',
        '[inputs.torque_Nm]\ndistribution = "uniform"\nlower = 0.3\nupper = 0.5\n',
        "[design]", "n = 8", "seed = 1", "", "[execution]", 'executor = "serial"', "",
        "[sensitivity]", f"outputs = {outputs}", f"n_base = {n_base}", "num_resamples = 20",
    ])


def test_a_sensitivity_design_of_2_to_the_40_is_refused_before_anything_is_written(project, capsys):
    study = project / "studies" / "study.toml"
    study.write_text(sensitivity(n_base=2**40))
    before = _files(project)
    assert cli.main(["report", str(study)]) == 2
    err = capsys.readouterr().err
    assert "sensitivity.n_base: a design of" in err and "GiB" in err, err
    assert _files(project) == before


def test_a_report_whose_analyses_were_all_refused_exits_non_zero(project, capsys):
    study = project / "studies" / "study.toml"
    study.write_text(sensitivity())
    assert cli.main(["report", str(study), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "every analysis the study asks for was refused" in err and "refused.csv" in err, err
    assert (project / "studies" / "out" / "refused.csv").is_file()


def test_names_from_rig_files_are_escaped_in_markdown_and_html(project, capsys):
    hostile = '<script>alert(1)</script><b onmouseover=alert(2)>x</b>'
    rig = _rig_with(project, 'name = "dai2023"', f"name = '{hostile}'")
    study = project / "studies" / "study.toml"
    study.write_text(sensitivity(outputs='["stability_margin"]', rig=rig))
    assert cli.main(["report", str(study), "--quiet"]) == 0
    summary = (project / "studies" / "out" / "summary.md").read_text()
    import re

    assert not re.search(r"(?<!\\)<(script|b )", summary), "a tag from a name reached summary.md unescaped"
    assert r"\<script\>" in summary


def test_a_risk_study_too_large_for_the_memory_is_refused(project, capsys):
    import tomli_w

    study = {
        "study": {"name": "big_risk", "kind": "risk", "rig": str(RIG), "output": "out"},
        "settings": {"speed_range_rpm": [2500.0, 5000.0], "operating_speed_rpm": 4500.0},
        "overrides": {"torque_Nm": 0.4844, "sfd_supply_pressure_Pa": 0.0},
        "inputs": {"mu": {"distribution": "uniform", "lower": 0.15, "upper": 0.25}},
        "design": {"method": "sobol", "n": 16, "seed": 3},
        "risk": {"min_operating_speed_rpm": 4000.0, "target": 0.05,
                 "maps": {"torque": {"parameter": "torque_Nm", "levels": [0.4844, 5.0], "n": 2**40}}},
    }
    path = project / "studies" / "study.toml"
    path.write_bytes(tomli_w.dumps(study).encode())
    before = _files(project)
    assert cli.main(["report", str(path)]) == 2
    err = capsys.readouterr().err
    assert "risk: a design of" in err and "GiB" in err, err
    assert _files(project) == before
