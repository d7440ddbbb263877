"""Command line: ``python -m validation measure BED.npz [...]``, ``compare``, ``report``."""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys

from .coordination import DEFAULT_CONTACT_TOL

__all__ = ["main"]


def _parser():
    p = argparse.ArgumentParser(prog="python -m validation",
                                description="Measure settled beds in one neutral representation.")
    sub = p.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("measure", help="measure one bed, print one JSON object")
    m.add_argument("bed", help="bed file (.npz, the sdbd Packing format)")
    m.add_argument("--margin", type=float, default=3.0,
                   help="bulk margin in diameters from floor, walls and free surface (default 3)")
    m.add_argument("--contact-tol", type=float, default=DEFAULT_CONTACT_TOL,
                   help=f"contact gap tolerance relative to the diameter (default "
                        f"{DEFAULT_CONTACT_TOL:g})")
    m.add_argument("--diameter", type=float, default=None,
                   help="length of one diameter (default: mean sphere diameter)")
    m.add_argument("--rdf", action="store_true", help="also compute g(r) of sphere centres")
    m.add_argument("--rdf-r-max", type=float, default=None, help="g(r) range (length)")
    m.add_argument("--no-curves", action="store_true", help="omit the g(r) arrays from the JSON")
    m.add_argument("--indent", type=int, default=None)
    c = sub.add_parser("compare", help="compare measured beds (.json from measure, or .npz)")
    c.add_argument("beds", nargs="+", help="NAME=PATH or PATH; the first is the reference")
    c.add_argument("--tol", action="append", default=[], metavar="METRIC=ABS",
                   help="absolute tolerance of a metric (repeatable); without any --tol every metric "
                        "with error estimates is judged by --sigma")
    c.add_argument("--sigma", type=float, default=3.0, metavar="K",
                   help="without --tol: pass when |diff| <= K combined standard errors (default 3)")
    c.add_argument("--margin", type=float, default=3.0)
    c.add_argument("--contact-tol", type=float, default=DEFAULT_CONTACT_TOL)
    c.add_argument("--format", choices=("text", "markdown", "json"), default="text")
    sub.add_parser("report", help="build the validation report (validation.report)",
                   add_help=False)
    return p


def _measure(args):
    from .measure import measure

    m = measure(args.bed, margin=args.margin, contact_tol=args.contact_tol,
                diameter=args.diameter, rdf=args.rdf, rdf_r_max=args.rdf_r_max)
    if args.no_curves:
        m.arrays.clear()
    print(json.dumps(m.to_dict(), indent=args.indent))
    return 0


def _read_measurement(path):
    """A :class:`Measurement` from a JSON file of ``measure``; one clear error otherwise."""
    from .measure import Measurement

    with open(path) as f:
        text = f.read()
    try:
        d = json.loads(text)
    except ValueError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(d, dict):
        raise ValueError(f"{path}: expected a JSON object from 'python -m validation measure', "
                         f"got {type(d).__name__}")
    m = Measurement.from_dict(d)
    if not m.values:
        raise ValueError(f"{path}: no metrics in it (not the output of 'python -m validation measure')")
    return m


def _compare(args):
    from .compare import Tolerance, compare
    from .measure import measure

    ms = {}
    for item in args.beds:
        name, _, path = item.rpartition("=")
        name = name or path
        if path.endswith(".json"):
            ms[name] = _read_measurement(path)
        else:
            ms[name] = measure(path, margin=args.margin, contact_tol=args.contact_tol)
    tols = {}
    for t in args.tol:
        k, _, v = t.partition("=")
        try:
            tols[k] = float(v)
        except ValueError:
            raise SystemExit(f"--tol needs METRIC=NUMBER, got {t!r}") from None
    if not (math.isfinite(args.sigma) and args.sigma > 0):
        raise ValueError(f"--sigma must be a positive number, got {args.sigma!r}")
    cmp = compare(ms, tols, default=None if tols else Tolerance(sigma=args.sigma))
    if args.format == "json":
        print(json.dumps(cmp.to_dict()))
    elif args.format == "markdown":
        print(cmp.to_markdown())
    else:
        print(cmp.to_text())
    return 0 if cmp.passed else 1


def main(argv=None):
    """Entry point; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "report":
        # hook: validation.report (written separately) provides main(argv)
        try:
            report = importlib.import_module("validation.report")
        except ImportError:
            report = None
        if report is None or not callable(getattr(report, "main", None)):
            print("error: validation.report is not available", file=sys.stderr)
            return 2
        return report.main(argv[1:]) or 0
    args = _parser().parse_args(argv)
    try:
        if args.cmd == "measure":
            return _measure(args)
        if args.cmd == "compare":
            return _compare(args)
    except (ValueError, OSError, KeyError, TypeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 2
