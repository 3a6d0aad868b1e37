"""Structural samples without a per-sample rig copy and revalidation: the same outputs as the
rig rebuilt by ``with_overrides``, the same refusal of a bad value, and the tooth stiffness per
unit face width equal to the direct integral."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import uqspline
from uqspline.physics import tooth
from uqspline.rig import load_rig

RIG = Path(__file__).parents[1] / "data" / "rigs" / "dai2023.toml"
COLUMNS = ["bearings.b1.stiffness_N_per_m", "couplings.output_end.face_width_m"]


@pytest.mark.parametrize("shared_basis", [False, True])
def test_structural_samples_match_the_rig_rebuilt_with_overrides(shared_basis):
    """Structure by structure, each sample is the rebuilt rig to rounding; on the shared basis
    (the nominal structure's, ``docs/evaluation.md``) to the reduction's accuracy."""
    rig = load_rig(RIG)
    b1 = rig.data["bearings"]["b1"]["stiffness_N_per_m"]
    samples = pd.DataFrame({COLUMNS[0]: [0.8 * b1, 1.1 * b1, 1.1 * b1], COLUMNS[1]: [0.012, 0.015, 0.0169],
                            "mu": [0.2, 0.3, 0.1]})
    out = uqspline.forward(rig, samples, shared_basis=shared_basis)
    atol = ({"threshold_speed_rpm": 0.1, "first_critical_speed_rpm": 0.01, "stability_margin": 1e-5} if shared_basis
            else {"threshold_speed_rpm": 0.1, "first_critical_speed_rpm": 1e-9, "stability_margin": 1e-9})
    for i, row in samples.iterrows():
        rebuilt = rig.with_overrides({c: float(row[c]) for c in COLUMNS})
        ref = uqspline.forward(rebuilt, pd.DataFrame({"mu": [row["mu"]]}))
        for col in ("status", "threshold_speed_rpm", "first_critical_speed_rpm", "stability_margin"):
            a, b = out[col].iloc[i], ref[col].iloc[0]
            if isinstance(a, str):
                assert a == b
            else:
                np.testing.assert_allclose(a, b, rtol=0 if shared_basis else 1e-9, atol=atol[col])


def test_a_bad_structural_value_fails_its_rows_naming_the_field():
    rig = load_rig(RIG)
    out = uqspline.forward(rig, pd.DataFrame({COLUMNS[0]: [-1.0, rig.data["bearings"]["b1"]["stiffness_N_per_m"]]}))
    assert out["status"].tolist()[0] == "failed" and "bearings.b1.stiffness_N_per_m" in out["message"][0]
    assert out["status"].tolist()[1] != "failed"


def test_tooth_pair_stiffness_is_proportional_to_face_width():
    """What the per-unit-width cache relies on (plane condition fixed)."""
    for plane in ("strain", "stress"):
        per_width = []
        for b in (0.0119, 0.017, 0.038):
            g = tooth.SplineGeometry(teeth=18, module_m=0.0025, pressure_angle_rad=math.radians(30), face_width_m=b,
                                     plane=plane)
            per_width.append(tooth.tooth_pair_stiffness(g, tooth.mating_internal_spline(g, 0.03)) / b)
        np.testing.assert_allclose(per_width, per_width[0], rtol=1e-13)
