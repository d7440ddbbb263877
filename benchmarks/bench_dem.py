"""DEM settling runs of one scene matrix in every available engine: cost and bed.

For each engine (sdbd, liggghts, yade) × shape × container: wall time, steps, simulated time,
φ_bulk and Z (``validation.measure``), largest and mean overlap, and for the DEM engines the
mass-property estimates the programs would make themselves (``plugins.massprops``).

    python benchmarks/bench_dem.py                       # the test-suite scenes
    python benchmarks/bench_dem.py --count 500 --base 10 --shapes rod:3:0.5 --engines liggghts yade
    python benchmarks/bench_dem.py --json reports/dem_bench.json
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import plugins  # noqa: E402
import validation  # noqa: E402
from plugins.massprops import liggghts_montecarlo, yade_clump  # noqa: E402
from sdbd.scene import Material, Scene  # noqa: E402
from sdbd.templates import parse_shape  # noqa: E402

DEFAULT_COUNTS = {"sphere": 250, "rod:2": 150, "rod:3": 100}


def scene(shape, container, n, base, seed, E):
    mk = Scene.periodic_box if container == "periodic" else Scene.walled_box
    return mk(parse_shape(shape), n, base=(base, base), seed=seed, material=Material(youngs_modulus=E))


def one(engine, shape, container, n, args, root):
    sc = scene(shape, container, n, args.base, args.seed, args.youngs_modulus)
    wd = root / f"{engine}-{shape.replace(':', '_')}-{container}"
    t0 = time.perf_counter()
    row = {"engine": engine, "shape": shape, "container": container, "count": n}
    try:
        p = plugins.deposit_with_engine(engine, sc, workdir=wd, settings=plugins.DEMSettings(),
                                        timeout=args.timeout)
    except Exception as exc:
        row.update(status=f"{type(exc).__name__}: {str(exc).splitlines()[0]}", wall=time.perf_counter() - t0)
        return row
    row["wall"] = time.perf_counter() - t0
    m = validation.measure(p, margin=args.margin)
    run = p.meta.get("run", {})
    ov = p.meta.get("readback", {}).get("overlap", {})
    row.update(status=run.get("status", "settled"), steps=run.get("steps"), sim_time=run.get("simulated_time"),
               phi=m["phi_bulk"], z_body=m["z_body"], z_sphere=m["z_sphere"], ov_max=ov.get("max"),
               ov_mean=ov.get("mean"), message=run.get("message", ""))
    if engine == "yade":
        row["yade_mass_props"] = p.meta.get("mass_properties")
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engines", nargs="+", default=["sdbd", "liggghts", "yade"])
    ap.add_argument("--shapes", nargs="+", default=list(DEFAULT_COUNTS))
    ap.add_argument("--containers", nargs="+", default=["periodic", "box"])
    ap.add_argument("--count", type=int, help="bodies per scene (default: 250 spheres, 150 dimers, 100 rods)")
    ap.add_argument("--base", type=float, default=6.0)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--youngs-modulus", type=float, default=1e7)
    ap.add_argument("--margin", type=float, default=1.0, help="bulk margin for validation.measure, diameters")
    ap.add_argument("--timeout", type=float, default=900)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--workdir", default="/tmp/sdbd-bench-dem")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    root = Path(args.workdir)
    root.mkdir(parents=True, exist_ok=True)
    engines = [e for e in args.engines if plugins.get_engine(e).available()]
    jobs = [(e, s, c, args.count or DEFAULT_COUNTS.get(s, 100)) for e in engines for s in args.shapes
            for c in args.containers]
    with ThreadPoolExecutor(args.workers) as ex:
        rows = list(ex.map(lambda j: one(*j, args, root), jobs))
    hdr = f"{'engine':9} {'shape':10} {'container':9} {'N':>4} {'wall s':>7} {'steps':>7} {'t sim':>6} " \
          f"{'phi':>6} {'Z_body':>6} {'Z_sph':>6} {'ov_max':>8} {'ov_mean':>8}  status"
    print(hdr)
    for r in rows:
        if "phi" not in r:
            print(f"{r['engine']:9} {r['shape']:10} {r['container']:9} {r['count']:4d} {r['wall']:7.1f}  {r['status']}")
            continue
        steps = r["steps"] if r["steps"] is not None else 0
        t = r["sim_time"] or 0.0
        print(f"{r['engine']:9} {r['shape']:10} {r['container']:9} {r['count']:4d} {r['wall']:7.1f} {steps:7d} "
              f"{t:6.3f} {r['phi']:6.4f} {r['z_body']:6.3f} {r['z_sphere']:6.3f} {r['ov_max'] or 0:8.2e} "
              f"{r['ov_mean'] or 0:8.2e}  {r['status']}")
    mass = {}
    for s in args.shapes:
        t = parse_shape(s)
        if t.is_sphere:
            continue
        mass[s] = {}
        if "liggghts" in engines:
            mass[s]["liggghts_montecarlo_1e6"] = liggghts_montecarlo(t)
        if "yade" in engines:
            mass[s]["yade_discretization_30"] = yade_clump(t, 30)
            mass[s]["yade_sum_of_members"] = yade_clump(t, 0, n_orientations=2)
    print("\nmass properties the programs would estimate themselves (relative to the exact union values):")
    for s, d in mass.items():
        for k, v in d.items():
            print(f"  {s:10} {k:26} mass {v['mass_rel_diff']:+.2e}  inertia {v['inertia_rel_diff']:.2e}"
                  + (f"  com {v['com_offset_rel']:.1e}" if "com_offset_rel" in v else ""))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"rows": rows, "mass_properties": mass}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
