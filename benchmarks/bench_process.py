"""Whole ``sdbd deposit`` process against its deposition.

Runs ``python -m sdbd.cli deposit --shape sphere --count 300000 --base 50 50 --seed 1`` in fresh
processes (the numba cache warm: a first, unreported run fills it) and prints, per run, the
process's wall time (start-up, imports, the deposition, writing the ``.npz``, interpreter exit)
and the deposition's own time (``setup_seconds + run_seconds`` of the bed's ``meta``), their
ratio, and the median ratio.

Usage::

    python benchmarks/bench_process.py                  # 5 runs
    python benchmarks/bench_process.py --runs 9 --count 100000
    python benchmarks/bench_process.py --root OTHER     # the sdbd of another checkout (paired runs)
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def one_run(root: str, count: int, base: float, out: str) -> tuple[float, float]:
    """(process wall seconds, deposition seconds) of one ``sdbd deposit`` process."""
    cmd = [sys.executable, "-m", "sdbd.cli", "deposit", "--shape", "sphere", "--count", str(count),
           "--base", str(base), str(base), "--seed", "1", "--out", out, "--force", "--quiet"]
    env = dict(os.environ, PYTHONPATH=os.path.abspath(root))
    t0 = time.perf_counter()
    # run from the output's directory: ``-m`` puts the working directory first on the path
    subprocess.run(cmd, env=env, cwd=os.path.dirname(out), check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    with np.load(out) as f:
        meta = json.loads(str(f["meta"]))
    return wall, meta["setup_seconds"] + meta["run_seconds"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--count", type=int, default=300_000, help="spheres (default 300 000)")
    ap.add_argument("--base", type=float, default=50.0, help="side of the square periodic base (default 50)")
    ap.add_argument("--root", default=ROOT, help="the checkout whose sdbd is measured (default: this one)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "bed.npz")
        one_run(args.root, 1000, 5.0, out)  # fills the numba cache if it is empty
        ratios = []
        for i in range(args.runs):
            wall, dep = one_run(args.root, args.count, args.base, out)
            ratios.append(wall / dep)
            print(f"run {i + 1}/{args.runs}: process {wall:.3f} s, deposition {dep:.3f} s, ratio {wall / dep:.3f}",
                  flush=True)
    print(f"{args.count} spheres, base {args.base:g} x {args.base:g}: process / deposition median "
          f"{statistics.median(ratios):.3f} (min {min(ratios):.3f}, max {max(ratios):.3f}) | "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
