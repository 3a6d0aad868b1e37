"""Benchmark of the forward function (prints figures; asserts nothing).

    python benchmarks/forward.py            # 300 operating points x 3 rounds, 100 structural, 1600 Sobol' rows
    python benchmarks/forward.py --quick    # 100 x 2, 50, 400

Prints, with the machine's load average before and after (the machine is shared: compare only
figures taken in the same run):
* CPU ms per operating-point sample (μ, T, clearance, SFD damping; serial, one BLAS thread) with
  every threshold-search shortcut, with none (the exhaustive search), and with each shortcut
  switched off in turn — interleaved rounds, medians — and each shortcut's share of the gain;
* the cost of one eigenvalue problem of the reduced model's size, and what the problems an
  operating-point sample solves cost at that price (the floor of the exact search);
* the agreement of the fast search with the exhaustive one, and of the reduced model with the
  full-order model (same grid and tolerance, exhaustive), in r/min; and of a smaller basis
  (``reduction_tolerance`` 1e-4) with the full-order model;
* CPU ms per structural sample (b1 stiffness and output-end face width vary in every row), on
  the shared basis and structure by structure;
* CPU ms per operating-point sample in complex coordinates, in real coordinates (the same rig
  forced) and with an anisotropic bearing (real coordinates needed), interleaved;
* a 10^5-run Sobol' study of the ``studies/sensitivity.toml`` inputs on all cores, extrapolated
  from a measured process-pool run of uniform samples of those inputs (wall time), and from the
  CPU time of the same chunks in one process (what the wall time is with nothing else running);
* the ROSS comparison of benchmarks/ross_comparison.py when ROSS is installed (bench extra).
"""
from __future__ import annotations

import argparse
import functools
import os
import statistics
import sys
import time
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "data" / "rigs" / "dai2023.toml"
STUDY = ROOT / "studies" / "sensitivity.toml"
SHORTCUTS = ("no_circulation", "supercritical", "lazy_scan", "batched_refinement", "tracked_refinement")


def load_average() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f}, {five:.2f}, {fifteen:.2f} on {os.cpu_count()} cores"


def random_samples(n: int, seed: int) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    return pd.DataFrame({
        "mu": rng.uniform(0.02, 0.7, n),
        "torque_Nm": rng.uniform(0.3, 3.0, n),
        "clearance_m": rng.uniform(2e-5, 1.2e-4, n),
        "sfd_damping_N_s_per_m": rng.uniform(0.0, 15.0, n),
    })


def structural_samples(rig, n: int) -> pd.DataFrame:
    """Random operating points with a new b1 stiffness (±20 %) and output-end face width
    (70–100 %) in every row."""
    rng = np.random.default_rng(4)
    b1 = rig.data["bearings"]["b1"]["stiffness_N_per_m"]
    fw = rig.data["couplings"]["output_end"]["face_width_m"]
    return random_samples(n, seed=3).assign(**{
        "bearings.b1.stiffness_N_per_m": rng.uniform(0.8, 1.2, n) * b1,
        "couplings.output_end.face_width_m": rng.uniform(0.7, 1.0, n) * fw,
    })


def study_samples(n: int, seed: int) -> pd.DataFrame:
    """Uniform samples of the sensitivity study's inputs (its ranges)."""
    inputs = tomllib.loads(STUDY.read_text())["inputs"]
    rng = np.random.default_rng(seed)
    return pd.DataFrame({name: rng.uniform(spec["lower"], spec["upper"], n) for name, spec in inputs.items()})


def cpu_per_sample(fn, samples) -> tuple[float, pd.DataFrame]:
    t = time.process_time()
    out = fn(samples)
    return (time.process_time() - t) / len(samples), out


def interleaved(configs: dict, samples, rounds: int) -> tuple[dict, dict]:
    """CPU s per sample of each config ({name: callable(samples)}), run in turn once per round:
    medians over the rounds and the last outputs."""
    times = {k: [] for k in configs}
    outs = {}
    for _ in range(rounds):
        for k, fn in configs.items():
            dt, outs[k] = cpu_per_sample(fn, samples)
            times[k].append(dt)
    return {k: statistics.median(v) for k, v in times.items()}, outs


def threshold_agreement(a: pd.DataFrame, b: pd.DataFrame) -> tuple[float, float]:
    same = float((a["status"] == b["status"]).mean())
    both = ~a["censored"] & ~b["censored"] & (a["status"] != "failed") & (b["status"] != "failed")
    d = np.abs(a.loc[both, "threshold_speed_rpm"] - b.loc[both, "threshold_speed_rpm"])
    return same, float(d.max()) if len(d) else 0.0


def operating_points(uqspline, ThresholdShortcuts, rig, n: int, rounds: int) -> None:
    samples = random_samples(n, seed=1)
    configs = {"all shortcuts": ThresholdShortcuts(), "exhaustive": ThresholdShortcuts(exhaustive=True)}
    configs.update({f"without {k}": replace(ThresholdShortcuts(), **{k: False}) for k in SHORTCUTS})
    calls = {k: functools.partial(uqspline.forward, rig, shortcuts=v) for k, v in configs.items()}
    t, outs = interleaved(calls, samples, rounds)
    fast, slow = outs["all shortcuts"], outs["exhaustive"]
    print(f"operating-point samples: {n} random (mu, torque_Nm, clearance_m, sfd_damping_N_s_per_m), {rounds} interleaved rounds, "
          "CPU time, serial, 1 BLAS thread")
    print(f"  status counts: {fast['status'].value_counts().to_dict()}")
    for k in configs:
        print(f"  {k:30s} {t[k] * 1e3:6.2f} ms per sample  ({outs[k]['evaluations'].mean():5.1f} eigenvalue problems per sample)")
    gain = t["exhaustive"] - t["all shortcuts"]
    print(f"  speed-up over the exhaustive search: {t['exhaustive'] / t['all shortcuts']:.2f}x")
    print("  share of the gain (time lost when the shortcut alone is switched off, over the total gain):")
    for k in SHORTCUTS:
        print(f"    {k:20s} {(t[f'without {k}'] - t['all shortcuts']) / gain:6.1%}")
    same, worst = threshold_agreement(fast, slow)
    print(f"  shortcuts vs exhaustive: statuses equal {same:.1%}, thresholds differ by at most {worst:.4f} r/min")
    return t["all shortcuts"], float(fast["evaluations"].mean())


def eigenvalue_floor(rig, ms_per_sample: float, problems_per_sample: float) -> None:
    """CPU µs of one eigenvalue problem of the reduced model's size (the rig's own operating point
    over its scan grid, batched), and what the problems a sample solves cost at that price."""
    from uqspline.physics.model import build_model, make_evaluator

    ev = make_evaluator(build_model(rig))
    grid = ev.scan_grid()
    cl, ca, _, _ = ev.coefficients(grid, ev.first_critical_speed_rad_s)
    ops, G = ev.ops, grid.size
    D = ev.elastic.basis(True).state_matrices(grid, cl[0], ca[0], np.repeat(ops.sfd_damping_N_s_per_m, G),
                                              np.repeat(ops.cross_coupling_N_per_m, G, axis=0))
    D = np.tile(D, (max(1, 600 // G), 1, 1))
    t = time.process_time()
    np.linalg.eigvals(D)
    per = (time.process_time() - t) / len(D)
    m = D.shape[-1]
    print(f"eigenvalue problems ({m} x {m} complex, {len(D)} in one batched call): {per * 1e6:.0f} us each; "
          f"{problems_per_sample:.2f} per operating-point sample -> {problems_per_sample * per * 1e3:.2f} ms of LAPACK "
          f"alone, of the {ms_per_sample * 1e3:.2f} ms a sample costs")


def accuracy(uqspline, ThresholdShortcuts, rig, n: int) -> None:
    samples = random_samples(n, seed=2)
    t = time.process_time()
    full = uqspline.forward(rig, samples, reduced=False, shortcuts=ThresholdShortcuts(exhaustive=True))
    t_full = (time.process_time() - t) / n
    red = uqspline.forward(rig, samples)
    same, worst = threshold_agreement(full, red)
    dc = np.abs(full["first_critical_speed_rpm"] - red["first_critical_speed_rpm"]).max()
    print(f"reduced model with shortcuts vs full-order model (exhaustive, the rig's grid and tolerance), {n} samples:")
    print(f"  statuses equal {same:.1%}; thresholds differ by at most {worst:.4f} r/min; first critical speed by {dc:.4f} r/min")
    print(f"  full-order exhaustive cost: {t_full * 1e3:.0f} ms per sample")
    # A looser convergence test picks a smaller basis: cheaper problems, but is it accurate enough?
    tol = 1e-4
    loose = rig.with_overrides({"model.reduction_tolerance": tol})
    t = time.process_time()
    out = uqspline.forward(loose, samples)
    t_loose = (time.process_time() - t) / n
    same, worst = threshold_agreement(full, out)
    print(f"  reduction_tolerance {tol:g} (the rig's: {rig.data.get('model', {}).get('reduction_tolerance', 1e-5):g}): "
          f"model_dof {int(out['model_dof'].iloc[0])} against {int(red['model_dof'].iloc[0])}, statuses equal {same:.1%}, "
          f"thresholds differ from the full-order model by at most {worst:.4f} r/min, {t_loose * 1e3:.2f} ms per sample")


def structural(uqspline, ThresholdShortcuts, rig, n: int) -> None:
    """One call of ``n`` samples (a study's chunk holds up to 400): on the shared basis (the
    default), structure by structure, and exhaustive on the shared basis."""
    samples = structural_samples(rig, n)
    calls = {"shared basis (default)": functools.partial(uqspline.forward, rig),
             "structure by structure": functools.partial(uqspline.forward, rig, shared_basis=False),
             "shared basis, exhaustive": functools.partial(uqspline.forward, rig, shortcuts=ThresholdShortcuts(exhaustive=True))}
    t, outs = interleaved(calls, samples, 2)
    print(f"structural samples: {n} in one call, every row a new b1 stiffness and output-end face width "
          "(+ mu, T, clearance, SFD damping):")
    for k in calls:
        print(f"  {k:30s} {t[k] * 1e3:6.2f} ms per sample  ({outs[k]['status'].value_counts().to_dict()})")
    same, worst = threshold_agreement(outs["structure by structure"], outs["shared basis (default)"])
    print(f"  shared basis vs structure by structure: {t['structure by structure'] / t['shared basis (default)']:.1f}x; "
          f"statuses equal {same:.1%}, thresholds differ by at most {worst:.4f} r/min")


def sobol_extrapolation(uqspline, rig, n: int) -> None:
    from uqspline.studies.evaluate import default_chunk_size
    from uqspline.studies.executors import make_executor

    samples = study_samples(n, seed=5)
    workers = os.cpu_count() or 1
    size = default_chunk_size(100_000, workers)  # the chunk a 10^5-run study would use
    model = functools.partial(uqspline.forward, rig)
    with make_executor("processes", n_workers=workers) as ex:
        list(ex.map_chunks(model, [samples.iloc[:2]] * workers))  # start the workers before timing
        chunks = [samples.iloc[i:i + size] for i in range(0, n, size)]
        t = time.perf_counter()
        parts = dict(ex.map_chunks(model, chunks))
        wall = (time.perf_counter() - t) / n
    out = pd.concat([parts[i] for i in range(len(chunks))])
    t = time.process_time()
    for chunk in chunks:  # the same chunks in this process: CPU time, whatever else the machine runs
        model(chunk)
    cpu = (time.process_time() - t) / n
    print(f"Sobol' study inputs ({', '.join(samples.columns)}): {n} uniform samples on {workers} worker processes, "
          f"chunks of {size} (a 10^5-run study's):")
    print(f"  {wall * 1e3:.2f} ms wall per sample -> 10^5 runs in {wall * 1e5 / 60:.1f} min (extrapolated; "
          f"statuses {out['status'].value_counts().to_dict()})")
    print(f"  {cpu * 1e3:.2f} ms CPU per sample in one process -> 10^5 runs on {workers} cores in "
          f"{cpu * 1e5 / workers / 60:.1f} min of CPU each (the wall time on a machine with nothing else running)")


def formulations(uqspline, rig, n: int, rounds: int) -> None:
    """The reference rig in complex coordinates, the same rig forced into real ones, and with its
    b1 bearing made anisotropic (kyy = 1.2 kxx: real coordinates needed), interleaved."""
    samples = random_samples(n, seed=5)
    real = uqspline.rig.Rig({**rig.data, "model": {**rig.data.get("model", {}), "formulation": "real"}})
    b1 = dict(rig.data["bearings"]["b1"])
    k = b1.pop("stiffness_N_per_m")
    c = b1.pop("damping_N_s_per_m", 0.0)
    b1.update(kxx_N_per_m=k, kyy_N_per_m=1.2 * k, cxx_N_s_per_m=c, cyy_N_s_per_m=c)
    aniso = uqspline.rig.Rig({**rig.data, "bearings": {**rig.data["bearings"], "b1": b1}})
    calls = {"complex (isotropic rig)": functools.partial(uqspline.forward, rig),
             "real (same rig, forced)": functools.partial(uqspline.forward, real),
             "real (b1 kyy = 1.2 kxx)": functools.partial(uqspline.forward, aniso)}
    t, outs = interleaved(calls, samples, rounds)
    print(f"formulations: {n} operating-point samples, {rounds} interleaved rounds, CPU time, serial, 1 BLAS thread")
    for key in calls:
        o = outs[key]
        print(f"  {key:30s} {t[key] * 1e3:6.2f} ms per sample  (model_dof {int(o['model_dof'].iloc[0])}, "
              f"{o['evaluations'].mean():5.1f} eigenvalue problems per sample)")
    base = "complex (isotropic rig)"
    print(f"  real / complex on the same rig: {t['real (same rig, forced)'] / t[base]:.2f}x; "
          f"anisotropic / complex: {t['real (b1 kyy = 1.2 kxx)'] / t[base]:.2f}x")
    same, worst = threshold_agreement(outs[base], outs["real (same rig, forced)"])
    print(f"  complex vs forced real: statuses equal {same:.1%}, thresholds differ by at most {worst:.4f} r/min")


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--quick", action="store_true")
    p.add_argument("--no-ross", action="store_true")
    args = p.parse_args(argv)
    n_op, rounds, n_acc, n_struct, n_sobol = (100, 2, 16, 50, 400) if args.quick else (300, 3, 40, 100, 1600)

    from threadpoolctl import threadpool_limits

    import uqspline
    from uqspline.physics.model import ThresholdShortcuts

    print(f"before: {load_average()}")
    rig = uqspline.load_rig(RIG)
    uqspline.forward(rig, random_samples(5, seed=0))  # warm-up (imports, first assembly)
    print(f"reference rig {RIG.relative_to(ROOT)}")
    with threadpool_limits(1):
        ms, problems = operating_points(uqspline, ThresholdShortcuts, rig, n_op, rounds)
        eigenvalue_floor(rig, ms, problems)
        accuracy(uqspline, ThresholdShortcuts, rig, n_acc)
        structural(uqspline, ThresholdShortcuts, rig, n_struct)
        formulations(uqspline, rig, n_struct, rounds)
    sobol_extrapolation(uqspline, rig, n_sobol)
    print(f"after: {load_average()}")

    if not args.no_ross:
        sys.path.insert(0, str(Path(__file__).parent))
        try:
            from ross_comparison import main as ross_main
        except ImportError as exc:
            print(f"ROSS comparison skipped ({exc}); install the bench extra: pip install -e '.[bench]'")
        else:
            ross_main([str(RIG)])
    return 0


if __name__ == "__main__":
    sys.exit(main())
