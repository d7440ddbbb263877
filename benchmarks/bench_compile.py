"""Compile-time benchmark: the first ``deposit`` of each kernel in a fresh process.

For each kernel (the single-sphere kernel, ``sphere``; the general kernel, ``rod:3``) a new
Python process deposits 100 bodies with numba's on-disk cache pointed at an empty directory
(``NUMBA_CACHE_DIR``): the time of that first call is the cold compile. A second process with
the same, now filled, directory gives the warm-cache load. Each time is given as wall seconds and
as CPU seconds of the process: compilation is single-threaded, so on a shared machine the CPU
seconds are the figure to compare (the load average is printed with them).

Usage::

    python benchmarks/bench_compile.py                    # both kernels
    python benchmarks/bench_compile.py --shape sphere     # one kernel
    python benchmarks/bench_compile.py --root OTHER       # the sdbd of another checkout (paired runs)
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
KERNELS = {"sphere": "spheres", "rod:3": "general"}

# run in the child: the first deposit (compile or cache load, and 100 bodies), then a second one
_CHILD = """
import json, sys, time
import sdbd
scene = sdbd.Scene.periodic_box(sdbd.parse_shape(sys.argv[1]), count=100, base=(6.0, 6.0), seed=1)
times = {}
for name in ("first", "second"):
    w, c = time.perf_counter(), time.process_time()
    sdbd.deposit(scene)
    times[name] = time.perf_counter() - w
    times[name + "_cpu"] = time.process_time() - c
print(json.dumps(times))
"""


def first_deposit(shape: str, cache_dir: str, root: str = ROOT) -> dict[str, float]:
    """Wall and CPU seconds of the first and the second ``deposit`` in a new process that
    imports sdbd from ``root``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
    # cwd=root: "python -c" puts the working directory first on sys.path, which would shadow PYTHONPATH
    out = subprocess.run([sys.executable, "-c", _CHILD, shape], env=env, cwd=root, check=True, capture_output=True,
                         text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--shape", choices=sorted(KERNELS), action="append",
                    help="the kernel to measure, by the shape that selects it (default: both)")
    ap.add_argument("--root", default=ROOT, help="the checkout whose sdbd is measured (default: this one)")
    args = ap.parse_args(argv)
    if not os.path.isfile(os.path.join(args.root, "sdbd", "__init__.py")):
        ap.error(f"--root {args.root!r} holds no sdbd package")
    shapes = args.shape or list(KERNELS)
    print(f"sdbd from {os.path.abspath(args.root)} | load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} | "
          f"{os.cpu_count()} cpus")
    print("first deposit of 100 bodies in a new process, seconds wall / CPU")
    print(f"{'kernel':<10}{'shape':<8}{'cold cache':>18}{'warm cache':>18}{'second deposit':>18}")
    for shape in shapes:
        with tempfile.TemporaryDirectory(prefix="sdbd-numba-cache-") as cache_dir:
            cold = first_deposit(shape, cache_dir, args.root)
            warm = first_deposit(shape, cache_dir, args.root)
        cells = [f"{t[k]:.2f} / {t[k + '_cpu']:.2f}" for t, k in ((cold, "first"), (warm, "first"), (warm, "second"))]
        print(f"{KERNELS[shape]:<10}{shape:<8}" + "".join(f"{c:>18}" for c in cells), flush=True)
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} after")
    return 0


if __name__ == "__main__":
    sys.exit(main())
