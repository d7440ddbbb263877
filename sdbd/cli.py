"""Command line: ``sdbd deposit``, ``sdbd relax``, ``sdbd info``, ``sdbd demo``.

``sdbd deposit`` builds one :class:`~sdbd.Scene` from its options and runs it with the engine
named by ``--engine`` (``sdbd`` itself, or a DEM plugin such as ``liggghts`` or ``yade``); every
engine writes the same ``.npz`` format.  ``sdbd relax`` starts a LIGGGHTS or YADE run from a
bed's exact poses at rest and writes the settled bed in that format (:mod:`plugins.relax`).
"""
from __future__ import annotations

import argparse
import gc
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from .packing import Packing
from .scene import Component, Material, Scene, SizeDistribution, Tolerances, Wall
from .templates import Template, parse_shape

__all__ = ["main", "console_main", "build_parser", "scene_from_args"]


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


def _positive_float(text: str) -> float:
    v = _finite_float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return v


def _bytes(text: str) -> float:
    from .scene import parse_bytes

    try:
        return parse_bytes(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _add_scene_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("particles")
    g.add_argument("--shape", action="append", metavar="SHAPE[@FRACTION]",
                   help="template: sphere, rod:K[:S], spiky:N, cube:N, tetrapod:K, agglomerate:K[:SEED], or "
                        "a CSV file of x,y,z,r; repeat for a mixture, with @FRACTION the number fraction "
                        "(fractions given for every shape and summing to 1, or for none: equal parts; "
                        "default: sphere)")
    g.add_argument("--size", action="append", metavar="DIST",
                   help="size distribution per shape (in --shape order, or one for all): fixed, uniform:W, "
                        "lognormal:SIGMA")
    g.add_argument("--diameter", type=_positive_float, default=1.0, help="sphere diameter of the built-in shapes")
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
    parts = [spec.rpartition("@") if "@" in spec else ("", "", spec) for spec in shapes]
    given = [bool(sep) for _, sep, _ in parts]
    if any(given) and not all(given):
        raise CLIError("give @FRACTION for every --shape or for none (equal parts)")
    fractions = []
    for (name, sep, frac), spec in zip(parts, shapes):
        if not sep:
            fractions.append(1.0 / len(shapes))
            continue
        try:
            fractions.append(float(frac))
        except ValueError:
            raise CLIError(f"bad fraction in --shape {spec!r}") from None
    if any(given) and not math.isclose(math.fsum(fractions), 1.0, rel_tol=0.0, abs_tol=1e-9):
        raise CLIError(f"the --shape fractions sum to {math.fsum(fractions):.12g}, not 1 (they are number "
                       f"fractions; nothing is rescaled)")
    # sizes first: a bad --size is refused before any template is built
    dists = [SizeDistribution.parse(size) for size in sizes]
    comps = []
    for (name, sep, _), spec, fraction, dist in zip(parts, shapes, fractions, dists):
        comps.append(Component(_template(name if sep else spec, args.diameter, args.seed), fraction, dist))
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
        # the deposition loop's rate: SDBD beds only (a DEM run's wall time is not that loop)
        "spheres_per_second": (packing.n_spheres / run) if run and "run_seconds" in meta else None,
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


def _check_outputs(paths: Sequence[str], force: bool) -> list[Path]:
    """Every output checked before any work: writable, not a duplicate, not an existing file
    unless ``force``."""
    from .io.atomic import check_writable

    out = []
    for p in paths:
        path = Path(p)
        if any(path.resolve() == q.resolve() for q in out):
            raise CLIError(f"{path} is given twice as an output")
        if path.exists() and not force:
            raise CLIError(f"{path} exists; give --force to replace it")
        path.parent.mkdir(parents=True, exist_ok=True)
        out.append(check_writable(path))
    return out


def _mass_properties(scene: Scene, quiet: bool) -> None:
    """Compute the templates' mass properties now, with a line for those that take a while."""
    for t in scene.templates:
        if t.mass_properties_known:
            continue
        if quiet or t.n_spheres < 1000:
            _ = t.volume  # the first access computes them
            continue
        print(f"template {t.name}: mass properties of {t.n_spheres:,} spheres ...", end="", file=sys.stderr,
              flush=True)
        t0 = time.perf_counter()
        _ = t.volume
        print(f" {time.perf_counter() - t0:.1f} s", file=sys.stderr)


def cmd_deposit(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if out.suffix != ".npz":
        raise CLIError(f"--out must end in .npz, got {out.name!r}")
    from .io import writer_for

    for extra in args.export or []:
        writer_for(extra)
    _check_outputs([args.out, *(args.export or [])], args.force)
    scene = scene_from_args(args)
    if args.engine == "sdbd":
        scene.check_memory(args.memory_limit)
    _mass_properties(scene, args.quiet)
    t0 = time.perf_counter()
    if args.engine == "sdbd":
        from .deposit import deposit

        bar = _Progress(scene.count, not args.quiet)
        try:
            packing = deposit(scene, progress=bar, chunk=max(1, min(20000, scene.count // 100 or 1)),
                              memory_limit=args.memory_limit)
        finally:
            bar.close()
    else:
        try:
            import plugins
        except ImportError as exc:  # pragma: no cover - plugins ship with sdbd
            raise CLIError(f"--engine {args.engine} needs the plugins package: {exc}") from None
        given = {"entry_gap": args.entry_gap} if args.entry_gap is not None else {}
        settings = plugins.DEMSettings(dt_fraction=args.dt_fraction, insertion=args.insertion, **given)

        def report(p):
            if not args.quiet:
                print(f"\rstep {p.step}  t = {p.time:.3f} s  KE/(Nmgd) = {p.ke_ratio:.3g}  bodies {p.bodies}",
                      end="", file=sys.stderr, flush=True)

        packing = plugins.deposit_with_engine(args.engine, scene, workdir=args.workdir, settings=settings,
                                              timeout=args.timeout, progress=report)
        if not args.quiet:
            print(file=sys.stderr)
    wall = time.perf_counter() - t0
    packing.save(out, compress=args.compress)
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


def cmd_relax(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if out.suffix != ".npz":
        raise CLIError(f"--out must end in .npz, got {out.name!r}")
    src = Path(args.bed)
    if not src.exists():
        raise CLIError(f"{src} does not exist")
    _check_outputs([args.out], args.force)
    if src.resolve() == out.resolve():
        raise CLIError(f"--out {out} is the input bed: write the relaxed bed to another file")
    try:
        import plugins
        from plugins.relax import relax, relax_scene
    except ImportError as exc:  # pragma: no cover - plugins ship with sdbd
        raise CLIError(f"relax needs the plugins package: {exc}") from None
    bed = Packing.load(src)
    relax_scene(bed, args.friction, args.rolling_friction)   # refuses a bed without a scene, a bad μ, now
    given = {"max_time": args.max_time} if args.max_time is not None else {}
    settings = plugins.DEMSettings(dt_fraction=args.dt_fraction, **given)

    def report(p):
        if not args.quiet:
            print(f"\rstep {p.step}  t = {p.time:.3f} s  KE/(Nmgd) = {p.ke_ratio:.3g}", end="", file=sys.stderr,
                  flush=True)

    t0 = time.perf_counter()
    relaxed = relax(bed, args.engine, friction=args.friction, rolling_friction=args.rolling_friction,
                    settings=settings, workdir=args.workdir, timeout=args.timeout, progress=report)
    wall = time.perf_counter() - t0
    if not args.quiet:
        print(file=sys.stderr)
    relaxed.save(out, compress=args.compress)
    s = summary(relaxed, wall)
    s["relax"] = relaxed.meta["relax"]
    if args.json:
        print(json.dumps(s))
        return 0
    _print_summary(s)
    r = s["relax"]
    print(f"friction          {r['friction']:g}   rolling friction {r['rolling_friction']:g}")
    print(f"start offset      {r['start']['max_sphere_offset']:.2e} (largest distance of a placed sphere from its "
          f"given position)")
    print(f"displacement      mean {r['displacement_mean']:.4f} d, largest {r['displacement_max']:.4f} d, "
          f"{100 * r['moved_fraction']:.1f} % of the bodies moved more than {r['moved_threshold']:g} d")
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

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CLIError(f"--out {out} is a file, not a folder")
    if out.is_dir() and any(out.iterdir()) and not args.force:
        raise CLIError(f"folder {out} exists and is not empty; give --force to replace the demo files in it")
    out.mkdir(parents=True, exist_ok=True)
    from .io.atomic import check_writable

    check_writable(out / "bed.npz")
    run_demo(out, count=args.count, seed=args.seed, quiet=args.quiet)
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
    d.add_argument("--force", action="store_true", help="replace existing output files (default: refuse)")
    d.add_argument("--compress", action="store_true",
                   help="deflate the .npz (smaller, several times slower to write and read)")
    d.add_argument("--memory-limit", type=_bytes, metavar="BYTES",
                   help="refuse a scene whose estimated memory exceeds BYTES (e.g. 8G; default: 80%% of the "
                        "available memory, or $SDBD_MEMORY_LIMIT)")
    d.add_argument("--timeout", type=_positive_float,
                   help="DEM engines: wall-time limit in s (> 0; default: none); the run is killed when it is "
                        "exceeded")
    d.add_argument("--dt-fraction", type=_finite_float, default=0.1,
                   help="DEM engines: time step as a fraction of the Rayleigh time")
    d.add_argument("--insertion", choices=("top", "batch", "rain"), default="top",
                   help="DEM engines: insertion mode (top: rounds entering --entry-gap body extents above "
                        "the measured bed top; batch: 10-extent clouds above it; rain: a constant rate)")
    d.add_argument("--entry-gap", type=float, default=None,
                   help="DEM engines, insertion top: gap between the bed top and the entering round, in body extents "
                        "(default: DEMSettings.entry_gap)")
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.add_argument("--json", action="store_true", help="print the summary as JSON")
    d.set_defaults(func=cmd_deposit)
    r = sub.add_parser("relax", help="settle a bed in a DEM engine, starting from its exact poses at rest")
    r.add_argument("bed", help="input bed (.npz, e.g. from sdbd deposit)")
    r.add_argument("--engine", choices=("liggghts", "yade"), required=True, help="DEM engine")
    r.add_argument("--out", required=True, help="output .npz (same format, same bodies in the same order)")
    r.add_argument("--friction", type=_finite_float, default=None,
                   help="Coulomb friction coefficient of the run (default: the bed's recorded material)")
    r.add_argument("--rolling-friction", type=_finite_float, default=None,
                   help="rolling friction coefficient of the run (default: the bed's recorded material)")
    r.add_argument("--dt-fraction", type=_finite_float, default=0.1,
                   help="time step as a fraction of the Rayleigh time")
    r.add_argument("--max-time", type=_positive_float, default=None,
                   help="simulated time limit, s (default: DEMSettings.max_time); a bed not settled by then is "
                        "an error")
    r.add_argument("--timeout", type=_positive_float,
                   help="wall-time limit in s (> 0; default: none); the run is killed when it is exceeded")
    r.add_argument("--workdir", help="run directory (deck, log and start state are kept there)")
    r.add_argument("--force", action="store_true", help="replace an existing output file (default: refuse)")
    r.add_argument("--compress", action="store_true", help="deflate the .npz")
    r.add_argument("--quiet", action="store_true", help="no progress line")
    r.add_argument("--json", action="store_true", help="print the summary as JSON")
    r.set_defaults(func=cmd_relax)
    i = sub.add_parser("info", help="summarise a packing file")
    i.add_argument("file")
    i.add_argument("--json", action="store_true")
    i.set_defaults(func=cmd_info)
    m = sub.add_parser("demo", help="deposit a demo bed and write it with a small report with pictures")
    m.add_argument("--out", default="demo", help="output folder (default: demo)")
    m.add_argument("--count", type=_positive_int, default=4000)
    m.add_argument("--seed", type=_positive_int, default=1)
    m.add_argument("--quiet", action="store_true")
    m.add_argument("--force", action="store_true", help="replace the demo files in an existing folder")
    m.set_defaults(func=cmd_demo)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        rc = args.func(args)
        sys.stdout.flush()  # a closed pipe (``| head``) is met here, not at interpreter exit
        return rc
    except BrokenPipeError:
        # the reader went away: stop quietly, and keep Python from complaining at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except KeyboardInterrupt:
        print("sdbd: interrupted (no file was replaced by a partial one)", file=sys.stderr)
        return 130
    except (CLIError, ValueError, TypeError, OSError, OverflowError, MemoryError) as exc:
        print(f"sdbd: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:  # engine failures: name them, no traceback
        from .deposit import DepositionError

        if isinstance(exc, DepositionError) or type(exc).__name__ in ("EngineError", "RunFailed", "BlowUp",
                                                                        "UnstableSettingsError"):
            print(f"sdbd: {type(exc).__name__}: {exc}", file=sys.stderr)
            return 1
        raise


def console_main() -> int:
    """The ``sdbd`` command: :func:`main` on ``sys.argv``, in a process that ends with it.

    Once a kernel is loaded the interpreter's final garbage collections walk every object numba
    made (its type registries, the loaded machine code's wrappers) and take about a third of a
    second, longer than writing a 300 000-sphere bed. The process frees all of it on exit anyway,
    so those objects are moved out of the collector's sight (``gc.freeze``) before it ends; exit
    handlers and the flushing of open files still run.
    """
    rc = main()
    gc.freeze()
    return rc


def _one_line(exc: BaseException) -> str:
    """The message of ``exc`` (its type when it has none), e.g. ``MemoryError: ...``."""
    text = str(exc) or type(exc).__name__
    if isinstance(exc, (OverflowError, MemoryError)) and not isinstance(exc, CLIError):
        text = f"{type(exc).__name__}: {text}"
    return text


if __name__ == "__main__":  # pragma: no cover
    sys.exit(console_main())
