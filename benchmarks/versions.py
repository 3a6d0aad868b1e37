"""Two versions of the forward function side by side (prints figures; asserts nothing).

    python benchmarks/versions.py REV [--rounds 3]     # REV: a commit, e.g. HEAD~1

Checks REV out in a temporary ``git worktree`` and times, alternately in fresh processes (one BLAS
thread, CPU time), that version's ``forward`` and the working tree's on the same 300 random
operating-point samples and 100 structural samples (b1 stiffness and output-end face width vary;
one call of 100 rows, a small study's chunk) of the reference rig; prints each run with the load average,
then the medians and their ratios.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, os, sys, time
sys.path.append(os.environ["UQSPLINE_BENCH_DIR"])  # this tree's benchmarks/forward.py: the samples
import uqspline
from uqspline.rig import load_rig
from forward import random_samples, structural_samples
rig = load_rig(os.environ["UQSPLINE_BENCH_RIG"])
op = random_samples(300, 1)
uqspline.forward(rig, op.iloc[:3])
t = time.process_time(); out = uqspline.forward(rig, op); t_op = (time.process_time() - t) / len(op)
st = structural_samples(rig, 100)
t = time.process_time(); uqspline.forward(rig, st); t_st = (time.process_time() - t) / len(st)
print(json.dumps({"op_ms": t_op * 1e3, "problems": float(out["evaluations"].mean()), "struct_ms": t_st * 1e3,
                  "model_dof": int(out["model_dof"].iloc[0]), "load": os.getloadavg()[0]}))
"""


def run(source: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(source), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "UQSPLINE_BENCH_RIG": str(ROOT / "data" / "rigs" / "dai2023.toml"), "UQSPLINE_BENCH_DIR": str(ROOT / "benchmarks")}
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, cwd=tempfile.gettempdir(),
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("rev", help="the other version (a git revision)")
    p.add_argument("--rounds", type=int, default=3)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old), args.rev],
                       check=True, capture_output=True)
        try:
            runs: dict[str, list[dict]] = {args.rev: [], "working tree": []}
            for _ in range(args.rounds):
                for label, source in ((args.rev, old), ("working tree", ROOT)):
                    r = run(source)
                    runs[label].append(r)
                    print(f"{label:14s} {json.dumps(r)}", flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], check=False)
    med = {k: {q: statistics.median(r[q] for r in v) for q in ("op_ms", "problems", "struct_ms")} for k, v in runs.items()}
    for k, m in med.items():
        print(f"median {k:14s} operating point {m['op_ms']:.2f} ms ({m['problems']:.2f} problems), "
              f"structural {m['struct_ms']:.1f} ms")
    a, b = med[args.rev], med["working tree"]
    print(f"speed-up of the working tree: operating point {a['op_ms'] / b['op_ms']:.2f}x, "
          f"structural {a['struct_ms'] / b['struct_ms']:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
