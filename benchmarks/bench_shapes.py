"""Beds of every built-in shape: bulk φ, coordination, counters and the independent invariant check.

    python benchmarks/bench_shapes.py [--count 5000] [--seed 1] [--shapes sphere rod:3 ...] [--json out.json]

Prints one row per shape: bodies, spheres, CPU seconds of the deposition (compile excluded:
a small warm-up run comes first), bulk φ ± standard error, Z per sphere and per body with
errors (validation.measure, margin 3 d, contact tolerance 1e-4 d), the main counters, and the
verdict of ``sdbd.verify.check_packing`` (max overlap, unstable bodies, bodies on < 3 pivots).
"""
from __future__ import annotations

import argparse
import json
import math
import platform
import time

import numpy as np

import sdbd
from sdbd.verify import check_packing
from validation.measure import measure

DEFAULT_SHAPES = ["sphere", "rod:3", "spiky:2", "cube:2", "agglomerate:50"]


def base_for(template, count: int, target_height: float = 30.0) -> float:
    """A square base on which ``count`` bodies make a bed about ``target_height`` bodies tall."""
    area = count * template.volume / (0.4 * target_height * max(1.0, template.extent / 2))
    side = max(math.sqrt(area), 1.2 * template.extent + 1.0, 12.0)
    return float(round(side, 1))


def run(shape: str, count: int, seed: int) -> dict:
    tpl = sdbd.parse_shape(shape)
    side = base_for(tpl, count)
    scene = sdbd.Scene.periodic_box(tpl, count, (side, side), seed=seed)
    sdbd.deposit(scene.replace(count=min(50, count)))  # warm-up: load or compile the kernels
    t0 = time.process_time()
    packing = sdbd.deposit(scene)
    cpu = time.process_time() - t0
    m = measure(packing, margin=3.0, contact_tol=1e-4)
    v = check_packing(packing)
    c = packing.meta["counters"]
    return {
        "shape": shape, "bodies": packing.n_bodies, "spheres": packing.n_spheres, "base": side, "seed": seed,
        "cpu_s": cpu, "spheres_per_s": packing.n_spheres / cpu,
        "phi_bulk": m["phi_bulk"], "phi_err": m.error("phi_bulk"),
        "z_sphere": m["z_sphere"], "z_sphere_err": m.error("z_sphere"),
        "z_body": m["z_body"], "z_body_err": m.error("z_body"), "n_bodies_bulk": m["n_bodies_bulk"],
        "events_per_body": c["events"] / count, "releases": c["releases"],
        "second_order": c["second_order_resolutions"], "trial_step": c["trial_step_resolutions"],
        "random_axis": c["random_axis_resolutions"], "guard_hits": c["guard_hits"], "redrops": c["redrops"],
        "one_pivot": c["frozen_one_pivot"], "two_pivots": c["frozen_two_pivots"],
        "walls_only": c["frozen_walls_only"],
        "verify_ok": v.ok, "max_overlap": v.max_overlap, "unstable": v.n_unstable, "few_supports": v.n_few_supports,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--count", type=int, default=5000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--shapes", nargs="+", default=DEFAULT_SHAPES)
    ap.add_argument("--json", help="also write the rows as JSON")
    args = ap.parse_args(argv)
    print(f"# {platform.node()} {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
          f"numba {__import__('numba').__version__}, one core, N = {args.count} bodies, seed {args.seed}")
    rows = [run(s, args.count, args.seed) for s in args.shapes]
    head = ("shape", "bodies", "spheres", "cpu s", "sph/s", "phi_bulk", "z_sphere", "z_body", "ev/body",
            "2nd-ord", "axis", "guard", "1-piv", "2-piv", "verify")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        print(f"| {r['shape']} | {r['bodies']} | {r['spheres']} | {r['cpu_s']:.2f} | {r['spheres_per_s']:,.0f} | "
              f"{r['phi_bulk']:.4f} ± {r['phi_err']:.4f} | {r['z_sphere']:.3f} ± {r['z_sphere_err']:.3f} | "
              f"{r['z_body']:.3f} ± {r['z_body_err']:.3f} | {r['events_per_body']:.2f} | {r['second_order']} | "
              f"{r['random_axis']} | {r['guard_hits']} | {r['one_pivot']} | {r['two_pivots']} | "
              f"{'ok' if r['verify_ok'] else 'FAIL'} (overlap {r['max_overlap']:.1e}, unstable {r['unstable']}, "
              f"<3 pivots {r['few_supports']}) |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0 if all(r["verify_ok"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
