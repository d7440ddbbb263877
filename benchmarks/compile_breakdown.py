"""Where a kernel's cold compile goes: CPU seconds per jitted function and per numba pass.

Deposits 100 bodies in this process with numba's cache pointed at an empty directory and
listens to numba's compile events (``numba.core.event``): every compiler pass (type
inference, SSA reconstruction, lowering, ...) and every hold of the LLVM lock (optimisation and
machine code) is timed, and the time of a nested compile (a callee compiled while its caller
is typed) is charged to the callee only. A function listed with ``x2`` or more was compiled
for several argument types (e.g. once for a literal ``0`` argument and once for ``int64``).

Usage::

    python benchmarks/compile_breakdown.py sphere      # the sphere kernel
    python benchmarks/compile_breakdown.py rod:3 -n 30 # the general kernel, 30 rows per table
"""
from __future__ import annotations

import argparse
import collections
import os
import sys
import tempfile
import time

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("shape", help="the shape whose kernel is compiled: sphere (sphere kernel) or e.g. rod:3")
    ap.add_argument("-n", type=int, default=20, help="rows per table")
    args = ap.parse_args(argv)
    # before numba is imported: it reads the cache directory once
    os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="sdbd-numba-cache-")
    sys.path.insert(0, ROOT)
    from numba.core import event

    import sdbd

    stack: list[list] = []  # [key, start, seconds of nested events]
    exclusive: collections.Counter = collections.Counter()
    compiles: collections.Counter = collections.Counter()

    class Listener(event.Listener):
        def on_start(self, ev):
            if ev.kind == "numba:run_pass":
                key = (ev.data["qualname"], ev.data["name"].split(" [")[0])
            elif ev.kind == "numba:compile":
                key = (getattr(ev.data["dispatcher"], "__qualname__", "?"), "(dispatch)")
                compiles[key[0]] += 1
            else:  # the LLVM lock: charged to the function whose compile holds it
                key = (stack[-1][0][0] if stack else "?", "LLVM")
            stack.append([key, time.process_time(), 0.0])

        def on_end(self, ev):
            key, t0, nested = stack.pop()
            dt = time.process_time() - t0
            exclusive[key] += dt - nested
            if stack:
                stack[-1][2] += dt

    listener = Listener()
    scene = sdbd.Scene.periodic_box(sdbd.parse_shape(args.shape), count=100, base=(6.0, 6.0), seed=1)
    c0 = time.process_time()
    with event.install_listener("numba:run_pass", listener), event.install_listener("numba:compile", listener), \
            event.install_listener("numba:llvm_lock", listener):
        sdbd.deposit(scene)
    total = time.process_time() - c0
    per_fn: collections.Counter = collections.Counter()
    per_pass: collections.Counter = collections.Counter()
    for (fn, p), v in exclusive.items():
        per_fn[fn] += v
        per_pass[p] += v
    print(f"{args.shape}: first deposit {total:.1f} s CPU | load average "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print("-- per function (s CPU, compiles)")
    for fn, v in per_fn.most_common(args.n):
        print(f"{v:8.2f}  {fn}  x{compiles.get(fn, 0)}")
    print("-- per pass (s CPU)")
    for p, v in per_pass.most_common(args.n):
        print(f"{v:8.2f}  {p}")
    print("-- per function and pass (s CPU)")
    for (fn, p), v in exclusive.most_common(args.n):
        print(f"{v:8.2f}  {fn}: {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
