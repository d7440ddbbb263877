"""Engine benchmark: deposition speed, events per body, engine memory, cost flatness.

Targets (one core, compile time excluded):

* monodisperse spheres, 10^6: >= 250 000 spheres/s
* 10^7 spheres in <= 60 s with <= 64 bytes per sphere of engine state
* rod-4, spiky-3 and cube-5 beds of >= 10^5 spheres: >= 70 000 spheres/s each
* cost per body flat in bed size (first tenth vs last tenth of the bed)

Times are CPU seconds of this process (``time.process_time``): the machine may be shared.
Each case is run ``--repeat`` times and the fastest run is reported.

Usage::

    python benchmarks/bench_engine.py                 # full size (10^6 spheres, 10^5-sphere beds)
    python benchmarks/bench_engine.py --ci            # CI size (seconds)
    python benchmarks/bench_engine.py --big           # also the 10^7-sphere run
    python benchmarks/bench_engine.py --spheres 200000 --beds 20000 --repeat 3
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import sdbd  # noqa: E402

TARGET_SPHERES_PER_S = 250_000
TARGET_SHAPES_PER_S = 70_000
TARGET_BIG_SECONDS = 60.0
TARGET_BYTES = 64.0


def machine_info() -> str:
    import numba

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return (f"{platform.node()} | {cpu} | {os.cpu_count()} cpus | load {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} | "
            f"Python {platform.python_version()} numpy {np.__version__} numba {numba.__version__}")


def base_for(shape: str, n_spheres: int, mean_m: float) -> tuple[float, float]:
    """A periodic base of at least 20 x 20 (the benchmark's setting), larger for very long runs so that
    the bed stays a few hundred diameters high at most."""
    side = 20.0
    if shape == "sphere" and n_spheres > 2_000_000:
        side = 40.0
    return side, side


def run_case(shape: str, n_spheres: int, seed: int, repeat: int, tenths: bool = True):
    tpl = sdbd.parse_shape(shape)
    m = tpl.n_spheres
    n_bodies = max(10, int(round(n_spheres / m)))
    base = base_for(shape, n_bodies * m, m)
    scene = sdbd.Scene.periodic_box(tpl, count=n_bodies, base=base, seed=seed)
    # compile (and warm) outside the timing
    sdbd.deposit(scene.replace(count=min(n_bodies, 200)))
    best = None
    for _ in range(repeat):
        marks = []
        chunk = max(1, n_bodies // 10) if tenths else n_bodies

        def progress(done, total, marks=marks):
            marks.append((done, time.process_time()))

        t0 = time.process_time()
        p = sdbd.deposit(scene, progress=progress, chunk=chunk)
        cpu = time.process_time() - t0
        if best is None or cpu < best[0]:
            best = (cpu, p, t0, list(marks))
    cpu, p, t0, marks = best
    c = p.meta["counters"]
    first = last = float("nan")
    if tenths and len(marks) >= 2:
        prev_done, prev_t = 0, t0
        costs = []
        for done, t in marks:
            if done > prev_done:
                costs.append((t - prev_t) / (done - prev_done))
            prev_done, prev_t = done, t
        first, last = costs[0], costs[-1]
    return {
        "shape": shape, "bodies": n_bodies, "spheres": p.n_spheres, "base": base, "cpu": cpu,
        "spheres_per_s": p.n_spheres / cpu, "events_per_body": c["events"] / n_bodies,
        "bytes_per_sphere": p.meta["engine_bytes"] / p.n_spheres, "first_us": first * 1e6, "last_us": last * 1e6,
        "kernel": p.meta.get("kernel", "general"), "windows_per_body": c["search_windows"] / n_bodies,
        "cand_per_body": c["candidates_examined"] / n_bodies, "packing": p,
    }


def check_fast_path(seed: int) -> bool:
    """The single-sphere kernel must give the general kernel's packing bit for bit (everything but
    the orientation of a sphere, reported as the identity): compare them on several scenes."""
    sp = sdbd.parse_shape("sphere")
    fl = sdbd.rough_floor((8, 8), seed=seed)
    lattice = [(0.5 + i, 0.5 + j) for j in range(8) for i in range(8)]
    xy = np.array(lattice * 3 + [(1.0 + i, 0.5 + j) for j in range(8) for i in range(8)]
                  + [(1.0 + i, 1.0 + j) for j in range(8) for i in range(8)], float)
    cases = [
        ("periodic 20x20", sdbd.Scene.periodic_box(sp, count=20000, base=(20, 20), seed=seed), {}),
        ("cylinder", sdbd.Scene.cylinder_container(sp, count=1500, radius=5.0, height=12.0, seed=seed), {}),
        ("sticky floor", sdbd.Scene.periodic_box(sp, count=3000, base=(8, 8), seed=seed, sticky_floor=True), {}),
        ("rough floor", sdbd.Scene.periodic_box(sp, count=3000, base=(8, 8), seed=seed, fixed_centers=fl[0],
                                                fixed_radii=fl[1]), {}),
        ("lattice drops", sdbd.Scene.periodic_box(sp, count=len(xy) + 200, base=(8, 8), seed=seed), {"drop_xy": xy}),
    ]
    ok = True
    for name, sc, kw in cases:
        a = sdbd.deposit(sc, fast_path=False, **kw)
        b = sdbd.deposit(sc, **kw)
        A, B = a.to_arrays(), b.to_arrays()
        bad = [k for k in A if k not in ("meta", "body_quat")
               and not (A[k].shape == B[k].shape and np.array_equal(A[k], B[k]))]
        if bad and set(bad) <= {"sphere_centers", "body_com"}:
            # the one known difference: a centre that rounds onto the periodic boundary x = L is
            # reported at L by the general kernel and at 0 by the fast one (the same point)
            d = np.abs(A["sphere_centers"] - B["sphere_centers"])
            if np.all(d[:, 2] == 0) and np.all((d[:, :2] == 0) | (d[:, :2] == np.array(sc.base)[None, :])):
                bad = []
        cd = {k: (v, b.meta["counters"][k]) for k, v in a.meta["counters"].items() if v != b.meta["counters"][k]}
        same = not bad and not cd and b.meta.get("kernel") == "spheres"
        ok &= same
        print(f"check {name:>15}: {'identical' if same else f'DIFFERENT {bad} {cd}'}")
    return ok


def check_top(p, n_slab: int) -> bool:
    """The invariants at the top of the tall bed: its last ``n_slab`` bodies by the independent
    checker (``sdbd.verify.top_slab``: the earlier spheres they can touch are fixed spheres)."""
    from sdbd.verify import check_packing, top_slab

    t0 = time.perf_counter()
    slab = top_slab(p, min(n_slab, p.n_bodies))
    rep = check_packing(slab)
    z = slab.sphere_centers[:, 2]
    print(f"  top {slab.n_bodies} bodies (z {z.min():.1f} .. {z.max():.1f}, {len(slab.fixed_radii)} spheres below as "
          f"fixed): {'ok' if rep.ok else 'FAILED'}: max overlap {rep.max_overlap:.2e} (bound {rep.overlap_bound:.0e}), "
          f"{rep.n_overlaps} overlaps, {rep.n_unstable} unstable, {rep.n_bad_recorded} bad recorded contacts, "
          f"{rep.n_contacts / slab.n_bodies:.4f} contacts/body [{time.perf_counter() - t0:.0f} s]", flush=True)
    return rep.ok


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spheres", type=int, default=1_000_000, help="monodisperse sphere count (default 10^6)")
    ap.add_argument("--beds", type=int, default=100_000, help="spheres per rod-4/spiky-3/cube-5 bed (default 10^5)")
    ap.add_argument("--big", action="store_true", help="also run the 10^7-sphere case (--big-spheres)")
    ap.add_argument("--big-spheres", type=int, default=10_000_000)
    ap.add_argument("--slab", type=int, default=100_000,
                    help="bodies at the top of the --big bed checked by sdbd.verify (default 10^5)")
    ap.add_argument("--ci", action="store_true", help="CI size: 40 000 spheres, 10 000-sphere beds, one repeat")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=2, help="runs per case (the fastest is reported)")
    ap.add_argument("--shapes", default="rod:4,spiky:3,cube:5")
    ap.add_argument("--check", action="store_true",
                    help="first check that the single-sphere kernel reproduces the general kernel bit for bit")
    args = ap.parse_args(argv)
    if args.ci:
        args.spheres, args.beds, args.repeat = 40_000, 10_000, 1
    print("machine:", machine_info())
    if args.check and not check_fast_path(args.seed):
        print("the single-sphere kernel does NOT reproduce the general kernel")
        return 1
    print(f"seed {args.seed}; CPU time (process_time), best of {args.repeat}; base 20 x 20 periodic, floor")
    cases = [("sphere", args.spheres, args.repeat, TARGET_SPHERES_PER_S)]
    cases += [(s, args.beds, args.repeat, TARGET_SHAPES_PER_S) for s in args.shapes.split(",") if s]
    if args.big:
        cases.append(("sphere", args.big_spheres, 1, None))
    head = (f"{'case':>9} {'kernel':>8} {'bodies':>9} {'spheres':>9} {'cpu s':>8} {'spheres/s':>10} {'target':>8} "
            f"{'ev/body':>7} {'win/body':>8} {'cand/body':>9} {'B/sphere':>8} {'first µs':>9} {'last µs':>8} "
            f"{'last/first':>10}")
    print(head)
    print("-" * len(head))
    ok_all = True
    for shape, n, rep, target in cases:
        r = run_case(shape, n, args.seed, rep)
        if target is None:
            verdict = (f"{'ok' if r['cpu'] <= TARGET_BIG_SECONDS and r['bytes_per_sphere'] <= TARGET_BYTES else 'SHORT'}"
                       f" (<= {TARGET_BIG_SECONDS:.0f} s, <= {TARGET_BYTES:.0f} B)")
            tgt = f"{TARGET_BIG_SECONDS:.0f}s"
        else:
            verdict = "ok" if r["spheres_per_s"] >= target else "SHORT"
            tgt = f"{target // 1000}k"
        ok_all &= verdict.startswith("ok")
        print(f"{shape:>9} {r['kernel']:>8} {r['bodies']:>9} {r['spheres']:>9} {r['cpu']:>8.2f} "
              f"{r['spheres_per_s']:>10.0f} {tgt:>8} {r['events_per_body']:>7.2f} {r['windows_per_body']:>8.2f} "
              f"{r['cand_per_body']:>9.1f} {r['bytes_per_sphere']:>8.1f} {r['first_us']:>9.2f} {r['last_us']:>8.2f} "
              f"{r['last_us'] / r['first_us']:>10.2f}  {verdict}", flush=True)
        if target is None:
            ok_all &= check_top(r.pop("packing"), args.slab)
        r.pop("packing", None)
    print("all targets met" if ok_all else "some targets not met (SHORT)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
