"""Compile and cache every numba kernel a deposition and its measurement use.

``python -m sdbd.warmup`` deposits two tiny beds — single spheres (the sphere kernel) and
dimers (the general kernel) — and, when the validation harness is installed, measures them
(packing fraction, coordination, g(r)). numba writes the machine code to its on-disk cache,
so later processes load it instead of compiling. The install script runs it once.
"""
from __future__ import annotations

import sys
import time


def warm(quiet: bool = False) -> dict[str, float]:
    """Deposit (and measure, if :mod:`validation` imports) one tiny bed per kernel.

    Returns the wall time in seconds of each step, keyed by its name.
    """
    from .deposit import deposit
    from .scene import Scene
    from .templates import parse_shape

    try:
        from validation.measure import measure
    except ImportError:
        measure = None
    times: dict[str, float] = {}
    for shape in ("sphere", "rod:2"):
        scene = Scene.periodic_box(parse_shape(shape), count=300, base=(4.0, 4.0), seed=1)
        t0 = time.perf_counter()
        packing = deposit(scene)
        times[f"deposit {shape}"] = time.perf_counter() - t0
        if measure is not None:
            t0 = time.perf_counter()
            measure(packing, rdf=True)
            times[f"measure {shape}"] = time.perf_counter() - t0
        if not quiet:
            steps = ", ".join(f"{k} {v:.1f} s" for k, v in times.items() if shape in k)
            print(f"   {steps}", flush=True)
    return times


if __name__ == "__main__":
    warm(quiet="-q" in sys.argv[1:])
