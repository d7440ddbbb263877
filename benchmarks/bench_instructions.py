"""Instructions executed by the compiled kernels: a count that does not depend on the machine's load.

Times on a shared or virtual machine drift from run to run; the number of machine instructions
a deposit executes does not. This script deposits a bed under valgrind's ``callgrind`` tool and
prints the instructions executed in numba-compiled code (the Python interpreter's own work is
left out), per sphere. The same tree and arguments give the same count, whatever else the
machine is doing, so two checkouts can be compared without pairing runs in time.

The kernels are compiled for a fixed target, ``haswell`` with its AVX2 feature set
(``NUMBA_CPU_NAME``/``NUMBA_CPU_FEATURES``), into a cache directory of their own: valgrind
runs no AVX-512 code, and a fixed target makes the count the same on every host. It is a
proxy, not a time: code tuned for the host can order the same work differently (see
``docs/benchmarks.md``, where a change that lowered the count ran slower with the host's tuning).

Usage (needs valgrind, Debian package ``valgrind``)::

    python benchmarks/bench_instructions.py                       # this checkout, 50 000 spheres
    python benchmarks/bench_instructions.py --root A --root B     # two checkouts
    python benchmarks/bench_instructions.py --shape rod:3 --spheres 30000
"""
from __future__ import annotations

import argparse
import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
CPU_NAME = "haswell"
CPU_FEATURES = ("+64bit,+avx,+avx2,+bmi,+bmi2,+cmov,+cx16,+f16c,+fma,+fxsr,+lzcnt,+mmx,+movbe,+popcnt,+sse,+sse2,"
                "+sse3,+sse4.1,+sse4.2,+ssse3,+xsave")

_CHILD = """
import sys
import sdbd
tpl = sdbd.parse_shape(sys.argv[1])
n_bodies = max(10, round(int(sys.argv[2]) / tpl.n_spheres))
packing = sdbd.deposit(sdbd.Scene.periodic_box(tpl, count=n_bodies, base=(20.0, 20.0), seed=1))
print(packing.n_spheres, packing.meta["counters"]["events"])
"""

# a callgrind_annotate row of code without a symbol in an object without a file: numba's code
_JIT_ROW = re.compile(r"^\s*([\d,]+)\s+\([^)]*\)\s+\?\?\?:0x[0-9a-f]+ \[\?\?\?\]\s*$")


def _env(root: str) -> dict:
    tag = hashlib.sha256(os.path.abspath(root).encode()).hexdigest()[:12]
    cache = os.path.join(tempfile.gettempdir(), f"sdbd-instructions-cache-{tag}")
    return dict(os.environ, PYTHONPATH=os.path.abspath(root), NUMBA_CPU_NAME=CPU_NAME, NUMBA_CPU_FEATURES=CPU_FEATURES,
                NUMBA_CACHE_DIR=cache)


def count(root: str, shape: str, n_spheres: int) -> tuple[int, int, int]:
    """``(spheres, events, jit_instructions)`` of one deposit of ``root``'s sdbd under callgrind."""
    env = _env(root)
    # compile (or load) natively first: compiling under valgrind takes about 50 times longer
    subprocess.run([sys.executable, "-c", _CHILD, shape, "200"], check=True, env=env, cwd=root,
                   capture_output=True)
    with tempfile.TemporaryDirectory(prefix="sdbd-callgrind-") as tmp:
        out = os.path.join(tmp, "callgrind.out")
        run = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable, "-c",
                              _CHILD, shape, str(n_spheres)], env=env, cwd=root, capture_output=True, text=True)
        if run.returncode != 0:
            raise RuntimeError(f"the deposit under valgrind failed:\n{run.stderr[-2000:]}")
        spheres, events = (int(v) for v in run.stdout.split())
        report = subprocess.run(["callgrind_annotate", "--threshold=100", out], check=True, capture_output=True,
                                text=True).stdout
    jit = sum(int(m.group(1).replace(",", "")) for m in map(_JIT_ROW.match, report.splitlines()) if m)
    if jit == 0:
        raise RuntimeError("callgrind_annotate lists no compiled code: its output format is not the expected one")
    return spheres, events, jit


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", action="append", help="a checkout whose sdbd is measured (repeatable; default: this one)")
    ap.add_argument("--shape", default="sphere", help="the shape deposited (default sphere)")
    ap.add_argument("--spheres", type=int, default=50_000, help="spheres in the bed (default 50 000)")
    args = ap.parse_args(argv)
    roots = args.root or [ROOT]
    for root in roots:
        if not os.path.isfile(os.path.join(root, "sdbd", "__init__.py")):
            ap.error(f"--root {root!r} holds no sdbd package")
    if args.spheres < 1:
        ap.error("--spheres must be positive")
    for tool in ("valgrind", "callgrind_annotate"):
        if shutil.which(tool) is None:
            ap.error(f"{tool} is not installed (Debian package valgrind)")
    print(f"{args.shape}, {args.spheres} spheres, seed 1, 20 x 20 periodic base; code compiled for {CPU_NAME}")
    print(f"{'checkout':<40}{'spheres':>9}{'events':>9}{'instructions':>16}{'per sphere':>12}")
    for root in roots:
        spheres, events, jit = count(root, args.shape, args.spheres)
        print(f"{os.path.abspath(root):<40}{spheres:>9}{events:>9}{jit:>16,}{jit / spheres:>12.0f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
