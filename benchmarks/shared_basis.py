"""How well one Ritz basis serves a whole box of structural samples (prints figures; asserts nothing).

    python benchmarks/shared_basis.py                    # the sensitivity study's box, 24 random samples + 4 corners
    python benchmarks/shared_basis.py --spread 0.5 --n 40

A structural sample that changes the b1 support stiffness and the output-end spline's face width
(the two structural inputs of ``studies/sensitivity.toml``) changes the stiffness matrix only by
terms at coordinates whose static deflections the Ritz basis already holds (the support node,
the coupling's relative lateral and angular coordinates: :func:`uqspline.physics.reduction.ritz_basis`);
``forward`` solves such samples on the nominal structure's checked basis where that basis holds
at the corners of the sample's box of octaves (``docs/evaluation.md``, "Structural samples on one
shared basis"). This script shows the margin, and that the nominal basis is as good as each
structure's own checked basis:

* the reduction error against the full model at the rig's operating point
  (:func:`uqspline.physics.model.reduction_error`, the quantity ``prepare_systems`` checks
  against the rig's ``reduction_tolerance``) of the nominal basis at the octave corners
  b1 × 0.5 … 2, face width × 0.5 … 1.41;
* for the box corners and random samples, that error for the nominal basis and for the sample's
  own basis, and the statuses, thresholds, first critical speeds and stability margins of both
  reduced models against the full-order exhaustive search, at random operating points (μ, T,
  clearance, SFD).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from forward import load_average, random_samples  # noqa: E402


def box_samples(rig, n: int, spread: float, seed: int = 4) -> pd.DataFrame:
    """The 4 corners, then ``n`` random structures: b1 stiffness within ±``spread`` of the rig's,
    output-end face width within (1 − 1.5·spread … 1) of the rig's (70–100 % for spread 0.2); each
    with a random operating point."""
    rng = np.random.default_rng(seed)
    b1 = rig.data["bearings"]["b1"]["stiffness_N_per_m"]
    fw = rig.data["couplings"]["output_end"]["face_width_m"]
    k_lo, k_hi, w_lo = (1 - spread) * b1, (1 + spread) * b1, (1 - 1.5 * spread) * fw
    k = np.concatenate([[k_lo, k_lo, k_hi, k_hi], rng.uniform(k_lo, k_hi, n)])
    w = np.concatenate([[w_lo, fw, w_lo, fw], rng.uniform(w_lo, fw, n)])
    return random_samples(n + 4, seed=3).assign(**{"bearings.b1.stiffness_N_per_m": k,
                                                   "couplings.output_end.face_width_m": w})


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=24, help="random structures besides the 4 corners")
    p.add_argument("--spread", type=float, default=0.2, help="relative half-width of the b1 stiffness range")
    args = p.parse_args(argv)

    import importlib

    import uqspline
    from uqspline.physics import model as M
    from uqspline.physics.assembly import OperatingPoints

    fwd = importlib.import_module("uqspline.forward")
    rig = uqspline.load_rig(ROOT / "data" / "rigs" / "dai2023.toml")
    print(f"{load_average()} at the start")
    nominal = M.build_model(rig)
    system = next(iter(M.prepare_systems(nominal).values()))
    check = system.check
    basis = system.reduced.transform  # the checked basis, in full coordinates (what forward shares)
    print(f"nominal structure: {check.n_modes} Ritz modes, {basis.shape[1]} coordinates of {basis.shape[0]}, "
          f"reduction error {check.max_relative_error:.2e} (tolerance {check.tolerance:.0e})")

    def with_nominal_basis(model):
        """The sample's own full matrices projected onto the nominal structure's basis (what
        ``forward`` solves a sample on the shared basis with)."""
        return fwd._shared_system(model, basis)[0]

    b1 = rig.data["bearings"]["b1"]["stiffness_N_per_m"]
    fw = rig.data["couplings"]["output_end"]["face_width_m"]
    print("nominal basis against the full model at octave corners (rows: b1 factor; columns: face width factor):")
    factors_w = (0.5, 2 ** -0.5, 1.0, 2 ** 0.5)
    print("          " + "".join(f"{f:>10.3f}" for f in factors_w))
    for f_b in (0.5, 2 ** -0.5, 1.0, 2 ** 0.5, 2.0):
        errors = []
        for f_w in factors_w:
            m_c = M.build_model(fwd._structural_rig(rig, {"bearings.b1.stiffness_N_per_m": f_b * b1,
                                                          "couplings.output_end.face_width_m": f_w * fw},
                                                    fwd.ParameterMap.for_columns(rig, ["bearings.b1.stiffness_N_per_m",
                                                                                       "couplings.output_end.face_width_m"])))
            errors.append(M.reduction_error(m_c, with_nominal_basis(m_c), None))
        print(f"  {f_b:6.3f}  " + "".join(f"{e:10.2e}" for e in errors))

    samples = box_samples(rig, args.n, args.spread)
    pmap = fwd.ParameterMap.for_columns(rig, samples.columns)
    structural = pmap.structural_columns()
    fast = [c for c in samples.columns if c not in structural]
    rows = []
    for i, (_, r) in enumerate(samples.iterrows()):
        model = M.build_model(fwd._structural_rig(rig, {c: r[c] for c in structural}, pmap))
        point = fwd._operating_points(model, samples.iloc[[i]], fast, pmap.paths)[0]
        if isinstance(point, str):
            raise ValueError(point)
        op = OperatingPoints.of([point])
        systems = {"nominal basis": with_nominal_basis(model), "own basis": M.prepare_systems(model),
                   "full order": M.prepare_systems(model, reduced=False)}
        row = {"corner": i < 4}
        for name, sysd in systems.items():
            reduced = name != "full order"
            res = M.analyze_batch(M.make_evaluator(model, op, reduced, sysd),
                                  shortcuts=None if reduced else M.ThresholdShortcuts(exhaustive=True))[0]
            th = res.threshold_speed_rad_s
            row.update({(name, "status"): res.status, (name, "threshold_rpm"): np.nan if th is None else th / M.RPM,
                        (name, "wn_rpm"): res.first_critical_speed_rad_s / M.RPM,
                        (name, "margin"): res.stability_margin_log_dec})
            if reduced:
                row[(name, "error")] = M.reduction_error(model, sysd, None)
        rows.append(row)
    t = pd.DataFrame(rows)
    print(f"box: b1 stiffness ±{args.spread:.0%}, output-end face width {1 - 1.5 * args.spread:.0%}-100 %; "
          f"{len(t)} structures (4 corners), statuses of the full model "
          f"{t[('full order', 'status')].value_counts().to_dict()}")
    for name in ("nominal basis", "own basis"):
        err = t[(name, "error")]
        same = (t[(name, "status")] == t[("full order", "status")]).mean()
        dth = np.nanmax(np.abs(t[(name, "threshold_rpm")] - t[("full order", "threshold_rpm")]), initial=0.0)
        dwn = np.abs(t[(name, "wn_rpm")] - t[("full order", "wn_rpm")]).max()
        dm = np.abs(t[(name, "margin")] - t[("full order", "margin")]).max()
        print(f"  {name:14s} reduction error vs full: corners max {err[t['corner']].max():.2e}, all max {err.max():.2e}; "
              f"against the full-order search: statuses equal {same:.0%}, thresholds within {dth:.4f} r/min, "
              f"first critical speed within {dwn:.4f} r/min, margin within {dm:.1e}")
    print(f"{load_average()} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
