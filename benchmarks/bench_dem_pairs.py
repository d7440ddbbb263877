"""Paired small DEM runs in LIGGGHTS and YADE: is a difference of the beds one of the programs?

Two experiments, each over many seeds (a settling bed is chaotic: one run per engine says
little), each seed run in both engines:

``pour``
    the suite's default insertion (rounds entering a gap above the bed top at the entry poses
    of :func:`plugins.dem.entry_poses`, the same in both programs);
``collapse``
    one random cloud of bodies at rest above the floor (random sequential placement, no
    contacts), the same start state in both programs, settled with :func:`plugins.relax.relax`:
    no insertion at all, so what differs is the dynamics of the beds.

Printed per seed and engine: the mean height of the settled bodies' centres of mass (scene
units), then per experiment the two means with their standard errors over seeds, the relative
difference YADE / LIGGGHTS − 1 and its size in combined standard errors.

    python benchmarks/bench_dem_pairs.py                                  # 60 tetrapods, 8 x 8, seeds 1-8
    python benchmarks/bench_dem_pairs.py --shape rod:3 --count 80 --base 6 --seeds 1-6 --experiments pour
    python benchmarks/bench_dem_pairs.py --friction 0 --experiments collapse

About 50 s per run for 60 tetrapods on 2 cores (the two engines run side by side).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import plugins  # noqa: E402
import sdbd  # noqa: E402
from plugins.relax import relax  # noqa: E402
from sdbd.packing import Packing  # noqa: E402
from sdbd.scene import Material  # noqa: E402

ENGINES = ("liggghts", "yade")
#: smallest gap (scene units) between spheres of different bodies in a collapse cloud
CLOUD_GAP = 0.05


def make_scene(args, seed):
    return sdbd.Scene.periodic_box(sdbd.parse_shape(args.shape), args.count, base=(args.base, args.base),
                                   seed=seed, material=Material(friction=args.friction))


def cloud(scene, seed: int, fill: float) -> Packing:
    """Bodies of ``scene`` at rest in a slab above the floor, random positions and orientations,
    no two spheres of different bodies closer than :data:`CLOUD_GAP`; the slab is as high as makes
    the bodies' bounding cubes, added up, ``fill`` times its volume (more than 1 is possible: the
    spheres of a tetrapod fill a small part of its cube)."""
    if len(scene.templates) != 1:
        raise ValueError("a collapse cloud is built for one template")
    tmpl = scene.templates[0]
    pts, rad = np.array(tmpl.centers, dtype=float), np.array(tmpl.radii, dtype=float)
    rb = float(tmpl.bounding_radius)
    lx, ly = scene.base
    height = scene.count * (2 * rb) ** 3 / (fill * lx * ly)
    rng = np.random.default_rng([seed, 0xC10D])
    coms, quats = [], []
    placed_c, placed_r = np.zeros((0, 3)), np.zeros(0)
    for _ in range(200 * scene.count + 10_000):
        if len(coms) == scene.count:
            break
        rot = Rotation.random(random_state=int(rng.integers(2**31)))
        com = np.array([rng.uniform(0, lx), rng.uniform(0, ly), rng.uniform(rb, rb + height)])
        c = com + rot.apply(pts)
        if np.min(c[:, 2] - rad) < CLOUD_GAP:
            continue
        if len(placed_c):
            d = c[:, None, :] - placed_c[None, :, :]
            d[..., 0] -= lx * np.round(d[..., 0] / lx)
            d[..., 1] -= ly * np.round(d[..., 1] / ly)
            if np.min(np.linalg.norm(d, axis=2) - rad[:, None] - placed_r[None, :]) < CLOUD_GAP:
                continue
        coms.append(com)
        quats.append(np.roll(rot.as_quat(), 1))
        placed_c, placed_r = np.vstack([placed_c, c]), np.concatenate([placed_r, rad])
    else:
        raise RuntimeError(f"could not place {scene.count} bodies in the cloud (fill {fill}); lower --fill")
    n, m = scene.count, len(rad)
    body = np.repeat(np.arange(n), m)
    com = np.array(coms)
    wrapped = com.copy()
    wrapped[:, 0] %= lx
    wrapped[:, 1] %= ly
    q = np.array(quats)
    q[q[:, 0] < 0] *= -1.0
    spheres = placed_c - com[body] + wrapped[body]
    return Packing(spheres, placed_r, body, np.zeros(n, dtype=np.int64), wrapped, q, np.array(scene.base),
                   np.array(scene.periodic), [tmpl], meta={"scene": scene.to_dict()})


def run_one(experiment, engine, args, seed, root):
    scene = make_scene(args, seed)
    wd = root / f"{experiment}-{engine}-s{seed}"
    t0 = time.perf_counter()
    if experiment == "pour":
        bed = plugins.deposit_with_engine(engine, scene, workdir=wd, timeout=args.timeout)
    else:
        bed = relax(cloud(scene, seed, args.fill), engine, workdir=wd, timeout=args.timeout)
    return {"experiment": experiment, "engine": engine, "seed": seed,
            "z_mean": float(np.mean(bed.body_com[:, 2])), "wall_s": round(time.perf_counter() - t0, 1)}


def summary(rows, experiment):
    z = {e: np.array([r["z_mean"] for r in rows if r["experiment"] == experiment and r["engine"] == e])
         for e in ENGINES}
    if any(len(v) < 2 for v in z.values()):
        return f"{experiment}: fewer than two seeds in an engine"
    m = {e: v.mean() for e, v in z.items()}
    se = {e: v.std(ddof=1) / math.sqrt(len(v)) for e, v in z.items()}
    sigma = (m["yade"] - m["liggghts"]) / math.hypot(se["liggghts"], se["yade"])
    return (f"{experiment}: LIGGGHTS {m['liggghts']:.3f} ± {se['liggghts']:.3f} (n={len(z['liggghts'])}), "
            f"YADE {m['yade']:.3f} ± {se['yade']:.3f} (n={len(z['yade'])}), "
            f"YADE/LIGGGHTS - 1 = {m['yade'] / m['liggghts'] - 1:+.4f} ({sigma:+.1f} sigma)")


def parse_seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    seeds = list(range(int(lo), int(hi or lo) + 1))
    if not seeds:
        raise argparse.ArgumentTypeError(f"empty seed range {text!r}")
    return seeds


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--shape", default="tetrapod:2")
    ap.add_argument("--count", type=int, default=60)
    ap.add_argument("--base", type=float, default=8.0, help="side of the periodic square base")
    ap.add_argument("--friction", type=float, default=0.5)
    ap.add_argument("--seeds", type=parse_seeds, default=parse_seeds("1-8"), help="e.g. 1-8")
    ap.add_argument("--experiments", nargs="+", choices=("pour", "collapse"), default=["pour", "collapse"])
    ap.add_argument("--fill", type=float, default=2.0,
                    help="collapse: the bodies' bounding cubes over the slab volume")
    ap.add_argument("--timeout", type=float, default=3600.0, help="wall-time limit per run, s")
    ap.add_argument("--workdir", type=Path, default=Path("bench_dem_pairs"))
    ap.add_argument("--json", type=Path, help="also write every row here")
    args = ap.parse_args(argv)
    for e in ENGINES:
        if not plugins.get_engine(e).available():
            ap.error(f"{e} is not available: {plugins.get_engine(e).unavailable_reason()}")
    try:
        make_scene(args, args.seeds[0])      # a bad shape or material, before any run
    except ValueError as exc:
        ap.error(str(exc))
    rows = []
    with ThreadPoolExecutor(2) as pool:
        for experiment in args.experiments:
            for seed in args.seeds:
                for row in pool.map(lambda e: run_one(experiment, e, args, seed, args.workdir), ENGINES):
                    rows.append(row)
                    print(json.dumps(row), flush=True)
    for experiment in args.experiments:
        print(summary(rows, experiment))
    if args.json:
        tmp = args.json.with_suffix(args.json.suffix + ".tmp")
        tmp.write_text(json.dumps(rows, indent=1))
        tmp.replace(args.json)


if __name__ == "__main__":
    main()
