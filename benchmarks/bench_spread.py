"""The spread of the 10^6-sphere speed over fresh processes.

``bench_engine.py`` reports the best of a few deposits in one process. On a machine whose
speed drifts (a virtual machine whose host takes the core away) one such figure can land on
either side of a target; this script runs it in several fresh processes and prints every
figure with the minimum, median and maximum, and the target verdict on the median:

    taskset -c 1 python benchmarks/bench_spread.py --processes 6

Everything else (seed, scene, CPU-time measurement, best of ``--repeat``) is
``bench_engine.py``'s own.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from bench_engine import TARGET_SPHERES_PER_S  # noqa: E402


def one_process(spheres: int, repeat: int, seed: int) -> tuple[float, float]:
    """``(cpu seconds, spheres/s)`` of the sphere row of one ``bench_engine.py`` process."""
    cmd = [sys.executable, os.path.join(HERE, "bench_engine.py"), "--shapes", "", "--repeat", str(repeat),
           "--spheres", str(spheres), "--seed", str(seed)]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    for line in out.splitlines():
        cols = line.split()
        if cols and cols[0] == "sphere" and len(cols) > 5:
            return float(cols[4]), float(cols[5])
    raise RuntimeError(f"no sphere row in the output of {' '.join(cmd)}:\n{out}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--processes", type=int, default=6, help="fresh processes (default 6)")
    ap.add_argument("--repeat", type=int, default=4, help="deposits per process, the fastest counts (default 4)")
    ap.add_argument("--spheres", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    if args.processes < 1 or args.repeat < 1 or args.spheres < 1:
        ap.error("--processes, --repeat and --spheres must be positive")
    rates = []
    for p in range(args.processes):
        cpu, rate = one_process(args.spheres, args.repeat, args.seed)
        rates.append(rate)
        print(f"process {p + 1}/{args.processes}: {cpu:.2f} s, {rate:.0f} spheres/s", flush=True)
    med = statistics.median(rates)
    target = TARGET_SPHERES_PER_S if args.spheres == 1_000_000 else None
    verdict = "" if target is None else (f"  target {target}: {'met' if med >= target else 'SHORT'} on the median, "
                                         f"met in {sum(r >= target for r in rates)} of {len(rates)} processes")
    print(f"{args.spheres} spheres, seed {args.seed}, best of {args.repeat} per process: spheres/s min {min(rates):.0f} "
          f"median {med:.0f} max {max(rates):.0f}{verdict}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
