"""The demo job of the README: deposit a small bed, measure it, write a report with pictures.

``sdbd demo --out demo`` writes ``demo/bed.npz`` (the packing), ``demo/bed.vtu`` (for
ParaView), ``demo/measurement.json`` and ``demo/report.md`` with PNG pictures.
"""
from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np

from .deposit import deposit
from .io.atomic import atomic_path, atomic_write_text
from .scene import Component, Scene
from .templates import parse_shape

__all__ = ["demo_scene", "run_demo"]


def demo_scene(count: int = 4000, seed: int = 1) -> Scene:
    """Rods of three touching spheres mixed 1:1 (by number) with spheres, periodic 16 × 16 base."""
    comps = [Component(parse_shape("rod:3"), 0.5), Component(parse_shape("sphere"), 0.5)]
    return Scene.periodic_box(comps, count, (16.0, 16.0), seed=seed)


def _save_figure(fig, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")


def _pictures(packing, out: Path, profile, rdf) -> list[tuple[str, str]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pics = []
    c = packing.sphere_centers
    body = packing.sphere_body
    tpl = packing.body_template[body]
    # a side view of a slice: every sphere drawn to scale, coloured by template
    lx, ly = packing.box
    sl = np.abs(c[:, 1] - ly / 2) < 1.5
    fig, ax = plt.subplots(figsize=(6, 6 * min(2.5, packing.top() / lx)))
    colours = plt.cm.tab10(tpl[sl] % 10)
    for (x, _, z), r, col in zip(c[sl], packing.sphere_radii[sl], colours):
        ax.add_patch(plt.Circle((x, z), r, color=col, ec="k", lw=0.2))
    ax.set_xlim(0, lx)
    ax.set_ylim(0, packing.top())
    ax.set_aspect("equal")
    ax.set_xlabel("x / d")
    ax.set_ylabel("z / d")
    ax.set_title("side view of a 3 d thick slice (colour: template)")
    fig.tight_layout()
    _save_figure(fig, out / "side_view.png")
    plt.close(fig)
    pics.append(("Side view", "side_view.png"))
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.plot(profile.phi, profile.bin_centers, lw=0.8)
    ax.set_xlabel("φ(z)")
    ax.set_ylabel("z / d")
    ax.set_title("packing fraction profile")
    fig.tight_layout()
    _save_figure(fig, out / "phi_profile.png")
    plt.close(fig)
    pics.append(("Packing fraction profile", "phi_profile.png"))
    if rdf is not None:
        fig, ax = plt.subplots(figsize=(5, 3.5))
        ax.plot(rdf[0], rdf[1], lw=0.9)
        ax.axhline(1.0, color="0.6", lw=0.6)
        ax.set_xlabel("r / d")
        ax.set_ylabel("g(r)")
        ax.set_title("radial distribution of sphere centres (bulk)")
        fig.tight_layout()
        _save_figure(fig, out / "rdf.png")
        plt.close(fig)
        pics.append(("Radial distribution function", "rdf.png"))
    return pics


def run_demo(out: Path, count: int = 4000, seed: int = 1, quiet: bool = False) -> dict:
    """Run the demo into the folder ``out`` and return the measured numbers."""
    from validation.measure import measure
    from validation.packing_fraction import PhiProfile

    out.mkdir(parents=True, exist_ok=True)
    scene = demo_scene(count, seed)
    t0 = time.perf_counter()
    packing = deposit(scene)
    wall = time.perf_counter() - t0
    packing.save(out / "bed.npz")
    from .io import write

    write(packing, out / "bed.vtu")
    m = measure(packing, rdf=True)
    profile = PhiProfile().compute(packing)
    rdf = (np.asarray(m.arrays["rdf_r"]), np.asarray(m.arrays["rdf_g"])) if "rdf_r" in m.arrays else None
    atomic_write_text(out / "measurement.json", m.to_json(indent=1))
    pics = _pictures(packing, out, profile, rdf)
    counters = packing.meta["counters"]
    lines = [
        "# sdbd demo bed", "",
        f"Scene: {scene!r}", "",
        "Regenerate: `sdbd demo --out " + str(out) + f" --count {count} --seed {seed}`", "",
        "| quantity | value |", "| --- | --- |",
        f"| bodies / spheres | {packing.n_bodies} / {packing.n_spheres} |",
        f"| deposition wall time (incl. first-call compile) | {wall:.2f} s |",
        f"| bulk packing fraction | {m['phi_bulk']:.4f} ± {m.error('phi_bulk'):.4f} |",
        f"| mean contacts per sphere (bulk) | {m['z_sphere']:.3f} ± {m.error('z_sphere'):.3f} |",
        f"| mean contact points per body (bulk) | {m['z_body']:.3f} ± {m.error('z_body'):.3f} |",
        f"| bodies in the bulk region | {m['n_bodies_bulk']} |",
        f"| contact tolerance (relative to d) | {m.info['contact_tol']} |",
        f"| events / releases / guard hits | {counters['events']} / {counters['releases']} / "
        f"{counters['guard_hits']} |",
        f"| machine | {platform.platform()}, Python {platform.python_version()} |", "",
    ]
    for title, fname in pics:
        lines += [f"## {title}", "", f"![{title}]({fname})", ""]
    atomic_write_text(out / "report.md", "\n".join(lines))
    if not quiet:
        print("\n".join(lines[:14]))
        print(f"wrote {out / 'bed.npz'}, {out / 'bed.vtu'}, {out / 'report.md'}")
    return {"phi_bulk": m["phi_bulk"], "z_body": m["z_body"], "wall_seconds": wall}
