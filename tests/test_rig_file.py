"""Rig files: every kind of bad input is refused with a message naming the field and the value,
through the CLI with exit code 2 and nothing written."""
from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from uqspline.cli import main
from uqspline.rig import Rig, RigError, load_rig

RIG = Path(__file__).parents[1] / "data" / "rigs" / "dai2023.toml"


def reference() -> dict:
    return tomllib.loads(RIG.read_text())


def write(tmp_path, data: dict, name="rig.toml") -> Path:
    p = tmp_path / name
    p.write_bytes(tomli_w.dumps(data).encode())
    return p


def set_path(data, path, value):
    node = data
    parts = path.split(".")
    for k in parts[:-1]:
        node = node[k]
    node[parts[-1]] = value
    return data


BAD = [
    ("couplings.turbine_end.clearance_m", -1e-5, "couplings.turbine_end.clearance_m", "-1e-05"),
    ("operating.friction_coefficient", 1.6, "operating.friction_coefficient", "1.6"),
    ("operating.friction_coefficient", -0.1, "operating.friction_coefficient", "-0.1"),
    ("couplings.output_end.teeth", 2, "couplings.output_end.teeth", "2"),
    ("operating.speed_range_rpm", [3000.0, 3000.0], "operating.speed_range_rpm", "3000.0"),
    ("operating.speed_range_rpm", [4000.0, 1000.0], "operating.speed_range_rpm", "4000.0"),
    ("bearings.b1.stiffness_N_per_m", float("nan"), "bearings.b1.stiffness_N_per_m", "nan"),
    ("bearings.b1.stifness_N_per_m", 1e6, "bearings.b1.stifness_N_per_m", "not a known field"),
    ("disks.turbine_disk.at_m", 0.123, "disks.turbine_disk.at_m", "0.123"),
    ("couplings.turbine_end.internal.shaft", "no_such_shaft", "couplings.turbine_end.internal.shaft", "no_such_shaft"),
    ("model.amplitude_law", "amplitude", "model.amplitude_law", "amplitude"),
    ("shafts.turbine.material", "unobtainium", "shafts.turbine.material", "unobtainium"),
    ("sfd.reference_gas_fraction", 1.5, "sfd.reference_gas_fraction", "1.5"),
]


@pytest.mark.parametrize("path, value, field, shown", BAD)
def test_bad_rig_value_is_refused_naming_field_and_value(tmp_path, path, value, field, shown):
    p = write(tmp_path, set_path(reference(), path, value))
    with pytest.raises(RigError) as info:
        load_rig(p) if "at_m" not in path and "shaft" not in path else _build(p)
    msg = str(info.value)
    assert field in msg and shown in msg


def _build(p):
    from uqspline.physics.model import build_model

    return build_model(load_rig(p))


def test_nodes_out_of_order_refused(tmp_path):
    data = reference()
    data["shafts"]["turbine"]["sections"][1]["length_m"] = -0.3
    with pytest.raises(RigError, match=r"shafts\.turbine\.sections\[1\]\.length_m must be > 0, got -0.3"):
        load_rig(write(tmp_path, data))


def test_toml_syntax_error_refused_with_location(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text(RIG.read_text().replace('name = "dai2023"', 'name = "dai2023'))
    with pytest.raises(RigError, match="TOML syntax error"):
        load_rig(p)


def test_missing_rig_file_refused(tmp_path):
    with pytest.raises(RigError, match="rig file not found"):
        load_rig(tmp_path / "nope.toml")


def test_cli_bad_rig_exits_2_and_writes_nothing(tmp_path, capsys):
    p = write(tmp_path, set_path(reference(), "couplings.turbine_end.clearance_m", -1e-5))
    out = tmp_path / "out"
    assert main(["analyze", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "couplings.turbine_end.clearance_m must be >= 0, got -1e-05" in err
    assert not out.exists()


def test_cli_bad_set_exits_2(capsys):
    assert main(["analyze", str(RIG), "--set", "mu=2"]) == 2
    assert "operating.friction_coefficient" in capsys.readouterr().err
    assert main(["analyze", str(RIG), "--set", "frction=0.3"]) == 2
    assert "unknown parameter 'frction'" in capsys.readouterr().err


def test_cli_json_keys_and_values(capsys):
    """`analyze --json` prints the main outputs: the (tuned) first critical speed 3268 r/min, a
    threshold above it with 2 N·s/m of SFD damping, and γ = μT/0.48."""
    assert main(["analyze", str(RIG), "--json", "--set", "sfd_damping_N_s_per_m=2", "--set", "torque_Nm=0.4844"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"first_critical_speed_rpm", "threshold_speed_rpm", "friction_torque_ratio", "status"} <= set(out)
    assert abs(out["first_critical_speed_rpm"] - 3268) < 0.005 * 3268
    assert out["status"] == "ok" and out["threshold_speed_rpm"] > out["first_critical_speed_rpm"]
    assert out["friction_torque_ratio"] == pytest.approx(0.2 * 0.4844 / 0.48)


def test_cli_json_null_threshold_when_stable(capsys):
    assert main(["analyze", str(RIG), "--json", "--set", "mu=0"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["threshold_speed_rpm"] is None and out["status"] == "stable_in_range"


def test_cli_out_writes_plots_and_tables(tmp_path):
    out = tmp_path / "analysis"
    assert main(["analyze", str(RIG), "--out", str(out), "--set", "sfd_damping_N_s_per_m=2"]) == 0
    for name in ("campbell.png", "stability.png", "bode.png", "mode_shape.png", "campbell.csv", "stability.csv",
                 "bode.csv", "mode_shape.csv", "modal_energy.csv", "summary.json"):
        assert (out / name).stat().st_size > 0, name
    assert not list(out.glob("*.tmp"))


def test_console_script_exits_2_on_bad_input(tmp_path):
    p = write(tmp_path, set_path(reference(), "operating.friction_coefficient", 2.0))
    r = subprocess.run([sys.executable, "-m", "uqspline.cli", "analyze", str(p)], capture_output=True, text=True)
    assert r.returncode == 2
    assert re.search(r"operating\.friction_coefficient must be in \[0\.0, 1\.5\], got 2\.0", r.stderr)


NUMERIC_FIELDS = [
    "operating.torque_Nm", "bearings.b2.stiffness_N_per_m", "couplings.output_end.clearance_m",
    "couplings.turbine_end.pitch_radius_m", "disks.load_disk.width_m", "sfd.land_length_m",
]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(field=st.sampled_from(NUMERIC_FIELDS), value=st.one_of(
    st.floats(max_value=-1e-12, allow_nan=False), st.just(float("nan")), st.just(float("inf")),
    st.text(max_size=5), st.booleans()))
def test_any_invalid_number_is_refused_naming_its_field(field, value):
    data = set_path(reference(), field, value)
    with pytest.raises(RigError) as info:
        Rig(data)
    assert field in str(info.value)
