"""Benchmark of the forward function on the reference rig (prints figures; asserts nothing).

    python benchmarks/forward.py            # 1000-sample timing, 200-sample accuracy, ROSS if installed
    python benchmarks/forward.py --quick    # 200 / 40 samples

Prints:
* median time per sample (threshold + critical speed), one core (serial, BLAS 1 thread) and all
  cores (process pool), over a batch of random samples of μ, T, clearance and SFD damping;
* worst and median threshold difference from a full-order reference (all nodal DOFs, fine 25 r/min
  scan, 0.001 r/min root refinement) over random samples;
* the largest difference between serial and parallel results, and between batch sizes;
* the ROSS comparison of benchmarks/ross_comparison.py when ROSS is installed (bench extra).
"""
from __future__ import annotations

import argparse
import functools
import os
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "data" / "rigs" / "dai2023.toml"


def random_samples(n: int, seed: int) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    return pd.DataFrame({
        "mu": rng.uniform(0.02, 0.7, n),
        "torque_Nm": rng.uniform(0.3, 3.0, n),
        "clearance_m": rng.uniform(2e-5, 1.2e-4, n),
        "sfd_damping_N_s_per_m": rng.uniform(0.0, 15.0, n),
    })


def time_serial(rig, samples, forward):
    t = time.perf_counter()
    out = forward(rig, samples)
    return out, (time.perf_counter() - t) / len(samples)


def time_parallel(rig, samples, forward, workers):
    from uqspline.studies.executors import make_executor

    ex = make_executor("processes", n_workers=workers)
    try:
        model = functools.partial(forward, rig)
        warm = [samples.iloc[:2]] * workers
        list(ex.map_chunks(model, warm))  # start the workers before timing
        chunks = [samples.iloc[i:i + 50] for i in range(0, len(samples), 50)]
        t = time.perf_counter()
        parts = dict(ex.map_chunks(model, chunks))
        dt = time.perf_counter() - t
    finally:
        ex.close()
    out = pd.concat([parts[i] for i in range(len(chunks))])
    return out, dt / len(samples)


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--quick", action="store_true")
    p.add_argument("--no-ross", action="store_true")
    args = p.parse_args(argv)
    n_time, n_acc = (200, 40) if args.quick else (1000, 200)

    from threadpoolctl import threadpool_limits

    import uqspline

    rig = uqspline.load_rig(RIG)
    samples = random_samples(n_time, seed=1)
    uqspline.forward(rig, samples.iloc[:5])  # warm-up (imports, first assembly)
    with threadpool_limits(1):
        serial, per_serial = time_serial(rig, samples, uqspline.forward)
    workers = os.cpu_count() or 1
    parallel, per_parallel = time_parallel(rig, samples, uqspline.forward, workers)
    num = serial.select_dtypes("number").to_numpy()
    pnum = parallel.reset_index(drop=True).select_dtypes("number").to_numpy()
    same = np.nanmax(np.abs(num - pnum) / np.maximum(np.abs(num), 1e-300)) if num.size else 0.0
    halves = pd.concat([uqspline.forward(rig, samples.iloc[:37]), uqspline.forward(rig, samples.iloc[37:100])])
    batch_diff = np.nanmax(np.abs(halves.select_dtypes("number").to_numpy() - serial.iloc[:100].select_dtypes("number").to_numpy()))
    evals = serial["evaluations"].median()
    print(f"reference rig {RIG.relative_to(ROOT)}, {n_time} random samples (mu, torque_Nm, clearance_m, sfd_damping_N_s_per_m)")
    print(f"  status counts: {serial['status'].value_counts().to_dict()}")
    print(f"  time per sample, one core (serial, 1 BLAS thread): {per_serial * 1e3:.2f} ms  (median {evals:.0f} eigenvalue problems per sample)")
    print(f"  time per sample, all {workers} cores (process pool): {per_parallel * 1e3:.2f} ms")
    print(f"  serial vs parallel, largest relative difference: {same:.1e}")
    print(f"  batch 100 vs batches 37 + 63, largest difference: {batch_diff:.1e}")

    acc = random_samples(n_acc, seed=2)
    fine = rig.with_overrides({"operating.scan_step_rpm": 25.0, "operating.threshold_tolerance_rpm": 0.001})
    t = time.perf_counter()
    ref = uqspline.forward(fine, acc, reduced=False)
    t_ref = (time.perf_counter() - t) / n_acc
    red = uqspline.forward(rig, acc)
    agree = (ref["status"] == red["status"]).mean()
    both = ~ref["censored"] & ~red["censored"]
    d = np.abs(ref.loc[both, "threshold_speed_rpm"] - red.loc[both, "threshold_speed_rpm"])
    dc = np.abs(ref["first_critical_speed_rpm"] - red["first_critical_speed_rpm"])
    print(f"accuracy against the full-order reference (fine 25 r/min scan, 0.001 r/min refinement), {n_acc} samples:")
    print(f"  status agreement: {agree:.1%};  thresholds compared: {int(both.sum())}")
    print(f"  threshold difference: worst {d.max():.3f} r/min, median {d.median():.3f} r/min")
    print(f"  first critical speed difference: worst {dc.max():.4f} r/min")
    print(f"  full-order reference cost: {t_ref * 1e3:.0f} ms per sample")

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
