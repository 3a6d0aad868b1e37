"""``uqspline status``: planned / done / failed / remaining per block, read-only, for the kinds
that plan their blocks (risk stage 1), record them as they run (risk confirmations) or write one
file per block (calibration sampler runs)."""
import os
import sys
import tomllib
from pathlib import Path

import pandas as pd
import tomli_w

from uqspline import cli
from uqspline.studies import run_study, study_status
from uqspline.studies.store import EvaluationStore

sys.path.insert(0, str(Path(__file__).parent))
from test_cli_output import _small_risk_study  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _risk_study(folder: Path, confirm_n: int | None = None) -> Path:
    """The small risk study of the command-line tests with 8 samples per block and, with
    ``confirm_n``, confirmation runs of the levels that show no instability."""
    path = _small_risk_study(folder)
    study = tomllib.loads(path.read_text())
    study["study"]["name"] = "status_risk"
    study["design"]["n"] = 8
    torque = study["risk"]["maps"]["torque"]
    torque.update(n=8, action="smallest", **({"confirm_n": confirm_n} if confirm_n else {}))
    path.write_bytes(tomli_w.dumps(study).encode())
    return path


def _files(folder: Path) -> dict[str, int]:
    """Every file and its modification time, SQLite's own shared-memory and log files aside."""
    return {str(p): p.stat().st_mtime_ns for p in folder.rglob("*") if not p.name.endswith(("-shm", "-wal"))}


def test_risk_status_counts_each_design_block_and_the_confirmations_once_run(tmp_path):
    path = _risk_study(tmp_path, confirm_n=16)
    before = study_status(path)
    assert [(b["block"], b["planned"], b["done"]) for b in before["blocks"]] == [("reference", 8, 0),
                                                                                ("map torque", 16, 0)]
    run_study(path, quiet=True)
    files = _files(tmp_path / "out")
    after = study_status(path)
    assert _files(tmp_path / "out") == files, "status wrote something"
    blocks = {b["block"]: b for b in after["blocks"]}
    assert blocks["reference"]["done"] == 8 and blocks["map torque"]["done"] == 16
    runs = pd.read_parquet(tmp_path / "out" / "runs.parquet")
    confirm = runs[runs["stage"] == 2]
    assert len(confirm), "the study was meant to confirm the locked torque level"
    assert blocks["confirm map torque"]["planned"] == len(confirm) == blocks["confirm map torque"]["done"]
    assert after["remaining"] == 0 and all(b["remaining"] == 0 for b in after["blocks"])


def test_a_recorded_block_shows_what_remains_of_it(tmp_path):
    store_path = tmp_path / "store.sqlite"
    keys = [f"k{i}" for i in range(5)]
    with EvaluationStore(store_path) as store:
        store.record_block("ctx", "stage A", keys)
        store.record_block("ctx", "stage A", keys[:2])  # recorded twice: counted once
        store.record_block("other", "stage A", keys)
        assert store.block_counts("ctx") == [{"block": "stage A", "planned": 5, "done": 0, "failed": 0,
                                              "remaining": 5}]
        store.clear_blocks("ctx")
        assert store.block_counts("ctx") == [] and len(store.block_counts("other")) == 1


def test_calibration_status_has_one_block_per_sampler_run_done_when_its_posterior_is_written(tmp_path, capsys):
    text = (ROOT / "studies" / "calibration.toml").read_text()
    study = tmp_path / "calibration.toml"
    study.write_text(text.replace('"../data/', f'"{ROOT}/data/').replace("[study]\n", '[study]\noutput = "out"\n', 1))
    before = study_status(study)
    names = [b["block"] for b in before["blocks"]]
    assert names[0] == "surrogate" and "sampler nuts_surrogate" in names
    assert all(b["unit"] == "runs" and b["done"] == 0 and b["remaining"] == 1 for b in before["blocks"])
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "posterior_nuts_surrogate.nc").write_bytes(b"")
    after = {b["block"]: b for b in study_status(study)["blocks"]}
    assert after["sampler nuts_surrogate"]["done"] == 1 and after["surrogate"]["done"] == 0
    assert cli.main(["status", str(study)]) == 0
    out = capsys.readouterr().out
    assert "sampler nuts_surrogate " in out and "(runs)" in out
    assert sorted(os.listdir(tmp_path / "out")) == ["posterior_nuts_surrogate.nc"]


def test_a_block_whose_design_repeats_a_point_is_complete_once_every_distinct_point_ran(tmp_path):
    """The committed sensitivity study's Morris design has 320 rows and 319 distinct points: once
    its run recorded the block, status counts the distinct ones (nothing remains), not the rows."""
    from uqspline.studies.runner import _status_blocks

    from uqspline.studies.records import evaluation_keys

    store_path = tmp_path / "store.sqlite"
    design = pd.DataFrame({"x": [1.0, 2.0, 1.0]})  # 3 rows planned, one point repeated
    with EvaluationStore(store_path) as store:
        store.record_block("ctx", "morris", evaluation_keys("ctx", design))
        store.put("ctx", design.iloc[:2], pd.DataFrame({"y": [1.0, 2.0], "status": ["ok", "ok"], "message": ["", ""]}))

    class Kind:
        @staticmethod
        def status_blocks(study):
            return [("morris", {"planned": 3}), ("validation", {"planned": 4})]

    with EvaluationStore(store_path, read_only=True) as store:
        blocks = {b["block"]: b for b in _status_blocks(None, Kind, store, "ctx")}
    assert blocks["morris"] == {"block": "morris", "planned": 2, "done": 2, "failed": 0, "remaining": 0,
                                "unit": "evaluations"}
    assert blocks["validation"] == {"block": "validation", "planned": 4, "done": 0, "failed": 0, "remaining": 4,
                                    "unit": "evaluations"}
