"""``python -m validation report``: run a suite through SDBD, LIGGGHTS and YADE and write a report.

::

    python -m validation report --suite quick --out reports/quick
    python -m validation report --suite full --out reports/full --scheduler tcp://host:8786
    python -m validation report --suite quick --out /tmp/q --compare reports/quick/summary.json
    python -m validation report --suite full --out reports/full --store reports/full/store

Writes ``<out>/report.md`` (Markdown, PNG plots beside it), ``<out>/summary.json`` (per task:
metrics with standard errors, run time, status, checks; plus versions, machine, seeds,
tolerances and the regenerating command) and the result cache ``<out>/cache/``.  With
``--store DIR`` every finished task's result (metrics and small arrays, no beds) is also kept in
``DIR`` as the task ends, keyed like the cache by task and software versions: commit it, and an
interrupted suite resumes in a later run, on any machine with the same versions.  With
``--compare`` the new summary is compared with a reference summary
(:mod:`validation.report.regress`) and the exit code is 1 when a metric moved beyond its
tolerance; each such metric is named on standard error.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

from .regress import TOLERANCES, compare_summaries
from .runner import run_suite
from .suites import SUITES, get_suite
from .tasks import build_scene, run_task, software_versions, task_key

__all__ = ["main", "build_summary", "run_suite", "get_suite", "run_task", "build_scene", "task_key",
           "compare_summaries", "software_versions"]


def _parser():
    p = argparse.ArgumentParser(prog="python -m validation report",
                                description="Run a validation suite (SDBD, LIGGGHTS, YADE) and write a report.")
    p.add_argument("--suite", default="quick", choices=sorted(SUITES), help="suite to run (default quick)")
    p.add_argument("--out", required=True, help="output directory (report.md, summary.json, PNGs, cache/)")
    p.add_argument("--scheduler", default="local",
                   help="'local' (default: LocalCluster of --workers processes), a Dask scheduler "
                        "address (tcp://host:8786), or 'none' (run in this process)")
    p.add_argument("--workers", type=int, default=2, help="local workers (default 2, one task each)")
    p.add_argument("--compare", metavar="SUMMARY.json", help="reference summary for the regression check")
    p.add_argument("--sdbd-statistical", action="store_true",
                   help="compare SDBD metrics statistically (3σ) instead of exactly")
    p.add_argument("--only-common", action="store_true",
                   help="with --compare: ignore reference tasks missing from this run")
    p.add_argument("--cache", metavar="DIR", default=None,
                   help="result cache directory (default <out>/cache; suites may share one)")
    p.add_argument("--store", metavar="DIR", default=None,
                   help="metrics store: every finished task's result (metrics, no beds) is kept in DIR as it "
                        "ends and reused by a later run with the same software versions, on any machine "
                        "(commit it with the report, e.g. reports/full/store)")
    p.add_argument("--store-only", action="store_true",
                   help="run nothing: report the tasks that have a result in the cache or the --store, and "
                        "list the others as not_run (a partial report of a suite too long to run in one go)")
    p.add_argument("--retry-failed", action="store_true", help="rerun cached failed runs too")
    p.add_argument("--select", action="append", default=[],
                   help="run only tasks whose id contains this text (repeatable)")
    p.add_argument("--no-report", action="store_true", help="write summary.json only (no plots, no report.md)")
    p.add_argument("--list", action="store_true", help="list the tasks of the suite and exit")
    p.add_argument("--render-only", action="store_true",
                   help="rebuild report.md and the plots from <out>/summary.json and the cache, running "
                        "nothing (results are looked up with the software versions recorded in the summary)")
    return p


def _machine():
    info = {"hostname": platform.node(), "platform": platform.platform(), "machine": platform.machine(),
            "cpus": os.cpu_count(), "python": sys.version.split()[0]}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    info["cpu"] = line.split(":", 1)[1].strip()
                    break
        with open("/proc/meminfo") as f:
            info["memory_gb"] = round(int(f.readline().split()[1]) / 1024**2, 1)
    except OSError:  # pragma: no cover
        pass
    return info


def _command(args):
    parts = ["python -m validation report", f"--suite {args.suite}", f"--out {args.out}"]
    if args.scheduler != "local":
        parts.append(f"--scheduler {args.scheduler}")
    for s in args.select:
        parts.append(f"--select {s}")
    if args.cache:
        parts.append(f"--cache {args.cache}")
    if args.store:
        parts.append(f"--store {args.store}")
    if args.store_only:
        parts.append("--store-only")
    return " ".join(parts)


def build_summary(results, suite, command, versions, stats, machine=None):
    """The machine-readable summary (JSON-ready dict)."""
    tasks = {}
    seeds = {}
    for r in results:
        t = r["task"]
        seeds[r["id"]] = {"scene_seed": t["scene"].get("seed"),
                          "engine_seed": (t.get("settings") or {}).get("seed")}
        run = r.get("run", {})
        keep = {k: run[k] for k in ("n_bodies", "n_spheres", "steps", "dt", "dt_fraction", "rayleigh_time",
                                    "overlap_max", "overlap_mean", "simulated_time", "kernel_seconds")
                if k in run}
        if "counters" in run:
            keep["counters"] = {k: run["counters"].get(k) for k in
                                ("events", "guard_hits", "redrops", "overlap_violations", "frozen_by_guard",
                                 "second_order_resolutions", "trial_step_resolutions") if k in run["counters"]}
        tasks[r["id"]] = {
            "engine": t["engine"], "scene_name": t.get("scene_name"), "group": t.get("group"),
            "params": t.get("params", {}), "status": r["status"], "error": r.get("error", "")[:2000],
            "wall_time": r.get("wall_time"), "total_time": r.get("total_time"), "cached": r.get("cached"),
            "metrics": r.get("metrics", {}), "run": keep, "checks": r.get("checks", {}),
            "passed": r.get("passed"), "verify": r.get("verify", {}), "key": r.get("key"),
            "phi_err_stat": r.get("info", {}).get("phi_err_stat"),
            "phi_err_geom": r.get("info", {}).get("phi_err_geom")}
    return {"suite": suite, "generated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "command": command, "machine": machine or _machine(), "versions": versions, "seeds": seeds,
            "timing": stats, "tolerances": TOLERANCES,
            "status_counts": _counts(r["status"] for r in results), "tasks": tasks}


def _counts(it):
    out = {}
    for s in it:
        out[s] = out.get(s, 0) + 1
    return out


def _render_only(args, tasks, out):
    from .render import write_report
    from .runner import _placeholder, load_cached

    summary = json.loads((out / "summary.json").read_text())
    cache = Path(args.cache or summary.get("cache_dir") or (out / "cache"))
    results = []
    for t in tasks:
        k = task_key(t, summary["versions"])
        r = load_cached(cache, k) or (load_cached(args.store, k) if args.store else None) \
            or _placeholder(t, k, "missing", "no cached result for the versions of the summary")
        r["cached"] = summary["tasks"].get(t["id"], {}).get("cached", r.get("cached"))
        results.append(r)
    write_report(out, results, summary)
    missing = sum(r["status"] == "missing" for r in results)
    print(f"re-rendered {out / 'report.md'} from {cache} ({missing} task(s) without a cached result)",
          file=sys.stderr)
    return 0 if not missing else 3


def main(argv=None):
    args = _parser().parse_args(argv)
    tasks = get_suite(args.suite)
    if args.select:
        tasks = [t for t in tasks if any(s in t["id"] for s in args.select)]
    if args.list:
        for t in tasks:
            print(f"{t['engine']:<9} {t.get('group', ''):<10} {t['id']}")
        print(f"{len(tasks)} tasks", file=sys.stderr)
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.render_only:
        return _render_only(args, tasks, out)
    t0 = time.time()
    load0 = [round(x, 2) for x in os.getloadavg()]
    versions = software_versions()
    print(f"suite {args.suite}: {len(tasks)} tasks -> {out} (scheduler {args.scheduler})", file=sys.stderr)
    results, stats = run_suite(tasks, out, versions, scheduler=args.scheduler, n_workers=args.workers,
                               retry_failed=args.retry_failed, cache_dir=args.cache, store_dir=args.store,
                               run_missing=not args.store_only)
    stats["total_seconds"] = time.time() - t0
    summary = build_summary(results, args.suite, _command(args), versions, stats)
    summary["cache_dir"] = str(args.cache or (out / "cache"))
    summary["machine"]["load_average_start"] = load0
    summary["machine"]["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    (out / "summary.json").write_text(json.dumps(summary, indent=1, sort_keys=False) + "\n")
    gi = out / ".gitignore"
    if not gi.exists():
        gi.write_text("cache/\n")
    cmp = None
    if args.compare:
        ref = json.loads(Path(args.compare).read_text())
        ok, fails, rows = compare_summaries(ref, summary, sdbd_statistical=args.sdbd_statistical,
                                            only_common=args.only_common or bool(args.select))
        cmp = {"reference": args.compare, "ok": ok, "failures": fails, "n_compared": len(rows)}
    if not args.no_report:
        from .render import write_report
        write_report(out, results, summary, comparison=cmp)
    summary["timing"]["total_seconds"] = time.time() - t0
    summary["machine"]["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(f"wrote {out / 'summary.json'}" + ("" if args.no_report else f" and {out / 'report.md'}")
          + f" in {time.time() - t0:.1f} s; statuses {summary['status_counts']}", file=sys.stderr)
    if cmp is not None:
        if cmp["ok"]:
            print(f"regression check against {args.compare}: PASS ({cmp['n_compared']} metrics compared)",
                  file=sys.stderr)
            return 0
        print(f"regression check against {args.compare}: FAIL, {len(cmp['failures'])} change(s) beyond "
              "tolerance:", file=sys.stderr)
        for f in cmp["failures"]:
            print(f"  MOVED {f}", file=sys.stderr)
        return 1
    if stats.get("n_not_run"):
        print(f"{stats['n_not_run']} task(s) not run (--store-only): the report is partial", file=sys.stderr)
        return 3
    return 0
