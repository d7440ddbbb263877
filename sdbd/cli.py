"""Command line: ``sdbd deposit``, ``sdbd info``, ``sdbd demo``.

``sdbd deposit`` builds one :class:`~sdbd.Scene` from its options and runs it with the engine
named by ``--engine`` (``sdbd`` itself, or a DEM plugin such as ``liggghts`` or ``yade``); every
engine writes the same ``.npz`` format.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from .packing import Packing
from .scene import Component, Material, Scene, SizeDistribution, Tolerances, Wall
from .templates import Template, parse_shape

__all__ = ["main", "build_parser", "scene_from_args"]


class CLIError(Exception):
    """A bad command line; printed without a traceback."""


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return v


def _finite_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r} is not finite")
    return v


def _add_scene_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("particles")
    g.add_argument("--shape", action="append", metavar="SHAPE[@FRACTION]",
                   help="template: sphere, rod:K[:S], spiky:N, cube:N, tetrapod:K, agglomerate:K[:SEED], or "
                        "a CSV file of x,y,z,r; repeat for a mixture, with @FRACTION the number fraction "
                        "(default: sphere)")
    g.add_argument("--size", action="append", metavar="DIST",
                   help="size distribution per shape (in --shape order, or one for all): fixed, uniform:W, "
                        "lognormal:SIGMA")
    g.add_argument("--diameter", type=_finite_float, default=1.0, help="sphere diameter of the built-in shapes")
    g.add_argument("--count", type=_positive_int, required=True, help="number of bodies")
    g.add_argument("--seed", type=_positive_int, default=0)
    c = p.add_argument_group("container")
    c.add_argument("--base", type=_finite_float, nargs=2, metavar=("LX", "LY"), default=(20.0, 20.0))
    c.add_argument("--container", choices=("periodic", "box", "cylinder"), default="periodic",
                   help="periodic base with floor (default), walled box, or sphere-tiled cylinder")
    c.add_argument("--periodic", choices=("xy", "x", "y", "none"), default=None,
                   help="lateral periodicity (default: xy for --container periodic, none otherwise)")
    c.add_argument("--cylinder", type=_finite_float, nargs=2, metavar=("RADIUS", "HEIGHT"),
                   help="cylinder inner radius and wall height (--container cylinder)")
    c.add_argument("--wall", type=_finite_float, nargs=4, action="append", metavar=("NX", "NY", "NZ", "H"),
                   help="extra plane wall n·x = H (unit normal n into the domain); repeatable")
    c.add_argument("--no-floor", action="store_true", help="no floor plane at z = 0")
    c.add_argument("--sticky-floor", action="store_true", help="freeze a body at its first floor contact")
    m = p.add_argument_group("model and guard")
    m.add_argument("--max-events", type=_positive_int, default=10_000, help="event guard per body")
    m.add_argument("--on-guard", choices=("redrop", "freeze", "error"), default="redrop")
    m.add_argument("--touch-tol", type=_finite_float, default=Tolerances.touch)
    m.add_argument("--rate-tol", type=_finite_float, default=Tolerances.rate)
    m.add_argument("--trial-angle", type=_finite_float, default=Tolerances.trial_angle)
    d = p.add_argument_group("DEM material (SI; ignored by --engine sdbd)")
    d.add_argument("--length-unit", type=_finite_float, default=1e-3, help="metres per scene length unit")
    d.add_argument("--density", type=_finite_float, default=Material.density)
    d.add_argument("--youngs-modulus", type=_finite_float, default=Material.youngs_modulus)
    d.add_argument("--poisson-ratio", type=_finite_float, default=Material.poisson_ratio)
    d.add_argument("--restitution", type=_finite_float, default=Material.restitution)
    d.add_argument("--friction", type=_finite_float, default=Material.friction)
    d.add_argument("--rolling-friction", type=_finite_float, default=Material.rolling_friction)


def _template(spec: str, diameter: float, seed: int) -> Template:
    if spec.lower().endswith(".csv") or Path(spec).is_file():
        path = Path(spec)
        if not path.is_file():
            raise CLIError(f"template file {spec!r} does not exist")
        return Template.from_csv(path)
    return parse_shape(spec, diameter=diameter, seed=seed)


def scene_from_args(args: argparse.Namespace) -> Scene:
    """The :class:`Scene` a parsed ``sdbd deposit`` command line describes."""
    shapes = args.shape or ["sphere"]
    sizes = args.size or ["fixed"]
    if len(sizes) not in (1, len(shapes)):
        raise CLIError(f"{len(sizes)} --size options for {len(shapes)} --shape options: give one, or one per shape")
    if len(sizes) == 1:
        sizes = sizes * len(shapes)
    comps = []
    for spec, size in zip(shapes, sizes):
        name, _, frac = spec.partition("@")
        try:
            fraction = float(frac) if frac else 1.0
        except ValueError:
            raise CLIError(f"bad fraction in --shape {spec!r}") from None
        comps.append(Component(_template(name, args.diameter, args.seed), fraction, SizeDistribution.parse(size)))
    if args.container != "periodic" and args.periodic not in (None, "none"):
        raise CLIError(f"--container {args.container} cannot be periodic (--periodic {args.periodic})")
    if args.cylinder is not None and args.container != "cylinder":
        raise CLIError("--cylinder needs --container cylinder")
    periodic_flag = args.periodic or ("xy" if args.container == "periodic" else "none")
    periodic = ("x" in periodic_flag, "y" in periodic_flag)
    walls = [Wall(tuple(w[:3]), w[3]) for w in (args.wall or [])]
    material = Material(density=args.density, youngs_modulus=args.youngs_modulus, poisson_ratio=args.poisson_ratio,
                        restitution=args.restitution, friction=args.friction,
                        rolling_friction=args.rolling_friction)
    tol = Tolerances(touch=args.touch_tol, rate=args.rate_tol, steep=Tolerances.steep, trial_angle=args.trial_angle)
    common = dict(seed=args.seed, material=material, length_unit=args.length_unit, sticky_floor=args.sticky_floor,
                  tolerances=tol, max_events_per_body=args.max_events, on_guard=args.on_guard,
                  floor=not args.no_floor)
    if args.container == "box":
        if walls:
            raise CLIError("--wall cannot be combined with --container box (its four walls are fixed)")
        return Scene.walled_box(comps, args.count, tuple(args.base), **common)
    if args.container == "cylinder":
        if args.cylinder is None:
            raise CLIError("--container cylinder needs --cylinder RADIUS HEIGHT")
        radius, height = args.cylinder
        return Scene.cylinder_container(comps, args.count, radius, height, wall_diameter=args.diameter, **common)
    return Scene(comps, args.count, tuple(args.base), periodic=periodic, walls=walls, **common)


class _Progress:
    """A one-line progress bar on stderr (tqdm when installed)."""

    def __init__(self, total: int, enabled: bool):
        self.enabled = enabled and total > 0
        self.bar = None
        self.t0 = time.perf_counter()
        if self.enabled:
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=total, unit="body", file=sys.stderr, dynamic_ncols=True)
            except ImportError:
                self.bar = None
        self.done = 0

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.update(done - self.done)
        else:
            rate = done / max(time.perf_counter() - self.t0, 1e-9)
            print(f"\r{done}/{total} bodies ({rate:,.0f}/s)", end="", file=sys.stderr, flush=True)
        self.done = done

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.enabled:
            print(file=sys.stderr)


def summary(packing: Packing, wall_seconds: float | None = None) -> dict:
    """The closing summary of a run: sizes, times, a rough φ and the counters."""
    meta = packing.meta
    run = meta.get("run_seconds", wall_seconds)
    out = {
        "engine": packing.engine, "bodies": packing.n_bodies, "spheres": packing.n_spheres,
        "wall_seconds": wall_seconds, "run_seconds": run,
        "spheres_per_second": (packing.n_spheres / run) if run else None,
        "rough_phi": packing.rough_phi(), "top": packing.top(),
    }
    if "counters" in meta:
        out["counters"] = meta["counters"]
    return out


def _print_summary(s: dict, stream=sys.stdout) -> None:
    print(f"engine            {s['engine']}", file=stream)
    print(f"bodies            {s['bodies']}", file=stream)
    print(f"spheres           {s['spheres']}", file=stream)
    if s.get("wall_seconds") is not None:
        print(f"wall time         {s['wall_seconds']:.3f} s", file=stream)
    if s.get("spheres_per_second"):
        print(f"spheres/s         {s['spheres_per_second']:,.0f} (deposition loop only)", file=stream)
    print(f"bed top           {s['top']:.4g}", file=stream)
    print(f"rough phi         {s['rough_phi']:.4f} (body volume / base x top; use python -m validation "
          f"measure for the bulk value)", file=stream)
    for k, v in (s.get("counters") or {}).items():
        print(f"  {k:<26}{v}", file=stream)


def cmd_deposit(args: argparse.Namespace) -> int:
    scene = scene_from_args(args)
    out = Path(args.out)
    if out.suffix != ".npz":
        raise CLIError(f"--out must end in .npz, got {out.name!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if args.engine == "sdbd":
        from .deposit import deposit

        bar = _Progress(scene.count, not args.quiet)
        try:
            packing = deposit(scene, progress=bar, chunk=max(1, min(20000, scene.count // 100 or 1)))
        finally:
            bar.close()
    else:
        try:
            import plugins
        except ImportError as exc:  # pragma: no cover - plugins ship with sdbd
            raise CLIError(f"--engine {args.engine} needs the plugins package: {exc}") from None
        settings = plugins.DEMSettings(dt_fraction=args.dt_fraction, insertion=args.insertion)

        def report(p):
            if not args.quiet:
                print(f"\rstep {p.step}  t = {p.time:.3f} s  KE/(Nmgd) = {p.ke_ratio:.3g}  bodies {p.bodies}",
                      end="", file=sys.stderr, flush=True)

        packing = plugins.deposit_with_engine(args.engine, scene, workdir=args.workdir, settings=settings,
                                              timeout=args.timeout, progress=report)
        if not args.quiet:
            print(file=sys.stderr)
    wall = time.perf_counter() - t0
    packing.save(out)
    for extra in args.export or []:
        from .io import write

        write(packing, extra)
    s = summary(packing, wall)
    if args.json:
        print(json.dumps(s))
    else:
        _print_summary(s)
        print(f"wrote             {out}")
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    packing = Packing.load(args.file)
    s = summary(packing)
    s.update({"box": packing.box.tolist(), "periodic": packing.periodic.tolist(),
              "templates": [t.name for t in packing.templates], "walls": len(packing.walls),
              "fixed_spheres": len(packing.fixed_radii)})
    if args.json:
        print(json.dumps(s))
        return 0
    _print_summary(s)
    print(f"box               {s['box']}  periodic {s['periodic']}")
    print(f"templates         {', '.join(s['templates'])}")
    print(f"walls             {s['walls']}   fixed spheres {s['fixed_spheres']}")
    counts = np.bincount(packing.support_count()) if packing.n_bodies else np.zeros(0, int)
    if counts.size:
        print("support contacts  " + "  ".join(f"{i}:{c}" for i, c in enumerate(counts) if c))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from .demo import run_demo

    run_demo(Path(args.out), count=args.count, seed=args.seed, quiet=args.quiet)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sdbd", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("deposit", help="build a bed and write it as .npz")
    _add_scene_options(d)
    d.add_argument("--engine", default="sdbd", help="sdbd (default), liggghts, yade, or a plugin engine")
    d.add_argument("--out", required=True, help="output .npz")
    d.add_argument("--export", action="append", metavar="FILE",
                   help="also write FILE (.dump/.lammpstrj LAMMPS dump, .vtu/.vtk VTK, .csv); repeatable")
    d.add_argument("--workdir", help="DEM engines: run directory (deck and log are kept there)")
    d.add_argument("--timeout", type=_finite_float, help="DEM engines: wall-time limit, s")
    d.add_argument("--dt-fraction", type=_finite_float, default=0.1,
                   help="DEM engines: time step as a fraction of the Rayleigh time")
    d.add_argument("--insertion", choices=("batch", "rain"), default="batch", help="DEM engines: insertion mode")
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.add_argument("--json", action="store_true", help="print the summary as JSON")
    d.set_defaults(func=cmd_deposit)
    i = sub.add_parser("info", help="summarise a packing file")
    i.add_argument("file")
    i.add_argument("--json", action="store_true")
    i.set_defaults(func=cmd_info)
    m = sub.add_parser("demo", help="deposit a demo bed and write it with a small report with pictures")
    m.add_argument("--out", default="demo", help="output folder (default: demo)")
    m.add_argument("--count", type=_positive_int, default=4000)
    m.add_argument("--seed", type=_positive_int, default=1)
    m.add_argument("--quiet", action="store_true")
    m.set_defaults(func=cmd_demo)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (CLIError, ValueError, TypeError) as exc:
        print(f"sdbd: error: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"sdbd: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # engine failures: name them, no traceback
        from .deposit import DepositionError

        if isinstance(exc, DepositionError) or type(exc).__name__ in ("EngineError", "RunFailed", "BlowUp",
                                                                        "UnstableSettingsError"):
            print(f"sdbd: {type(exc).__name__}: {exc}", file=sys.stderr)
            return 1
        raise


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
