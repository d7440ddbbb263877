"""Benchmark: every validation metric on a 10⁶-sphere bed (fast paths).

    python benchmarks/bench_validation.py [--cells NX NY NZ] [--rdf-r-max R] [--max-reference K]

The bed is a jittered FCC (nearest-neighbour distance d, jitter ±0.005 d, so DEM-like overlaps
up to ~1 % of d) on a periodic base with an open top: 4·NX·NY·NZ spheres (default 10⁶).
Prints one row per metric: wall seconds and the process's peak RSS so far (MB). Target:
all metrics in <= 60 s and <= 4 GB on a 2-core, 24 GB machine.
"""

from __future__ import annotations

import argparse
import platform
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout


def peak_rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs=3, default=(50, 50, 100))
    ap.add_argument("--rdf-r-max", type=float, default=5.0)
    ap.add_argument("--max-reference", type=int, default=None,
                    help="subsample g(r) reference points (default: all bulk points)")
    ap.add_argument("--contact-tol", type=float, default=1e-2)
    args = ap.parse_args(argv)

    # warm the numba caches on a tiny bed so compilation is not timed
    from validation import (RDF, Coordination, PackingFraction, PhiProfile)
    from validation.testing import jittered_fcc_bed

    tiny = jittered_fcc_bed((4, 4, 8), jitter=0.005)
    PackingFraction(margin=1).compute(tiny)
    PhiProfile(margin=1).compute(tiny)

    rows = []

    def step(name, fn):
        t = time.perf_counter()
        c = time.process_time()
        out = fn()
        rows.append((name, time.perf_counter() - t, time.process_time() - c, peak_rss_mb()))
        return out

    bed = step("build bed", lambda: jittered_fcc_bed(tuple(args.cells), spacing=1.0,
                                                      jitter=0.005, seed=0))
    t_all = time.perf_counter()
    c_all = time.process_time()
    pf = step("packing fraction (bulk, blocks)", lambda: PackingFraction(margin=3).compute(bed))
    prof = step("profile phi(z), 0.05 d bins", lambda: PhiProfile(margin=3).compute(bed))
    co = step("coordination", lambda: Coordination(contact_tol=args.contact_tol,
                                                     margin=3).compute(bed))
    g = step("g(r) spheres, fast path", lambda: RDF(r_max=args.rdf_r_max, margin=3,
                                                    max_reference=args.max_reference)
             .compute(bed))
    gb = step("g(r) body centres, fast path", lambda: RDF(r_max=args.rdf_r_max, of="bodies",
                                                          margin=3,
                                                          max_reference=args.max_reference)
              .compute(bed))
    total = time.perf_counter() - t_all
    cpu = time.process_time() - c_all

    import numba
    import os

    print(f"machine: {platform.machine()}, {os.cpu_count()} cpus, numba threads "
          f"{numba.get_num_threads()}, python {platform.python_version()}, "
          f"load average {os.getloadavg()[0]:.1f}, N = {bed.n_spheres} spheres")
    w = max(len(r[0]) for r in rows)
    print(f"{'metric'.ljust(w)}  {'wall s':>8}  {'cpu s':>8}  {'peak RSS MB':>11}")
    for name, sec, cs, mb in rows:
        print(f"{name.ljust(w)}  {sec:8.2f}  {cs:8.2f}  {mb:11.0f}")
    print(f"{'all metrics (without build)'.ljust(w)}  {total:8.2f}  {cpu:8.2f}  "
          f"{peak_rss_mb():11.0f}")
    print(f"phi_bulk = {pf.phi:.5f} ± {pf.phi_err:.1e}, z_sphere = {co.z_sphere:.3f} ± "
          f"{co.z_sphere_err:.1e} (tol {co.contact_tol:g}), profile bins = {prof.phi.size}, "
          f"g(r) references = {g.n_reference}, body g(r) references = {gb.n_reference}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
