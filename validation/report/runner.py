"""Run the tasks of a suite on Dask (or in-process), with a result cache and a progress display.

* Cache: ``<out>/cache/<sha256>.json``, the key being the task spec plus the software versions
  it depends on (:func:`validation.report.tasks.task_key`).  A finished result (status in
  :data:`~validation.report.tasks.STATUS_REUSABLE`) is reused on a rerun; ``timeout`` and
  ``error`` results are retried (``retry_failed`` also retries failed runs).  Each worker writes
  its result into the cache as soon as the task ends, so an interrupted suite loses nothing.
* Store (``store_dir``, optional): a copy of every finished result (status in
  :data:`~validation.report.tasks.STATUS_REUSABLE`), without its traceback, written as
  ``<store>/<sha256>.json`` the moment the task ends and read when the cache has no result for
  the key.  The results hold metrics and small arrays (g(r), φ(z)), never beds, so the store can
  be committed next to a report: a later run, on another machine with the same software
  versions (the key), resumes a long suite instead of starting again.
* Scheduler: ``None``/``"local"`` starts a ``LocalCluster(n_workers, threads_per_worker=1,
  processes=True)``; an address (``tcp://host:8786``) connects to a running cluster (the cache
  directory must then be on a file system the workers share); ``"none"`` runs in this process.
* Timeouts: DEM runs are killed by the plugin after ``task["timeout"]`` s.  In addition a task
  that has been *running* (not queued) longer than ``timeout * 1.25 + grace`` s (grace 120 s) is recorded as
  ``timeout`` and its worker restarted (an SDBD kernel cannot be interrupted in-process).
  Worker crashes are recorded as ``error``.  Nothing is dropped: every task of the suite has a
  result.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from .tasks import STATUS_REUSABLE, run_task, task_key

__all__ = ["run_suite", "load_cached", "store_result"]

#: result fields a store copy leaves out (long, machine-specific)
_NOT_STORED = ("traceback",)


def load_cached(cache_dir: Path, key: str, retry_failed: bool = False):
    p = Path(cache_dir) / f"{key}.json"
    if not p.exists():
        return None
    try:
        res = json.loads(p.read_text())
    except (OSError, ValueError):
        return None
    ok = ("ok", "refused") if retry_failed else STATUS_REUSABLE
    return res if res.get("status") in ok else None


def store_result(store_dir, key: str, res: dict) -> bool:
    """Write ``res`` into the store (atomically) if its status is reusable; returns whether it did."""
    if res.get("status") not in STATUS_REUSABLE:
        return False
    store = Path(store_dir)
    store.mkdir(parents=True, exist_ok=True)
    keep = {k: v for k, v in res.items() if k not in _NOT_STORED and k != "cached"}
    if "workdir" in keep.get("info", {}):
        keep["info"] = {k: v for k, v in keep["info"].items() if k != "workdir"}
    tmp = store / f"{key}.json.tmp"
    tmp.write_text(json.dumps(keep, sort_keys=True, separators=(",", ":")) + "\n")
    tmp.replace(store / f"{key}.json")
    return True


#: the status of a task that ``run_suite(..., run_missing=False)`` found no result for
NOT_RUN = "not_run"


def _placeholder(spec, key, status, error):
    return {"id": spec["id"], "key": key, "task": spec, "status": status, "error": error, "metrics": {},
            "info": {}, "arrays": {}, "run": {}, "checks": {}, "passed": False if spec.get("checks") else None,
            "wall_time": None, "total_time": None, "notes": []}


class _Progress:
    def __init__(self, total, stream=sys.stderr):
        self.total, self.done, self.t0, self.stream = total, 0, time.time(), stream

    def __call__(self, res, cached=False):
        self.done += 1
        t = res.get("total_time")
        tag = "cached" if cached else (f"{t:7.1f} s" if t is not None else "      -")
        print(f"[{self.done:3d}/{self.total}] {time.time() - self.t0:7.1f} s  {res['status']:<11} {tag}  "
              f"{res['id']}", file=self.stream, flush=True)


def run_suite(tasks, out_dir, versions, scheduler=None, n_workers=2, retry_failed=False,
              workdir_root=None, progress=True, order_longest_first=True, cache_dir=None, grace=120.0,
              store_dir=None, run_missing=True):
    """Run ``tasks`` and return their results (same order as ``tasks``) and run statistics.

    ``cache_dir`` defaults to ``<out_dir>/cache``; suites may share one (``--cache``).
    ``store_dir``: the metrics store (see the module docstring), read after the cache and
    written as each task ends. ``run_missing=False`` runs nothing: a task with no result in the
    cache or the store gets the status ``not_run`` (a partial report of what has been computed)."""
    out_dir = Path(out_dir)
    cache = Path(cache_dir) if cache_dir else out_dir / "cache"
    cache.mkdir(parents=True, exist_ok=True)
    workdir_root = str(workdir_root or (cache / "work"))
    keys = [task_key(t, versions) for t in tasks]
    results = [None] * len(tasks)
    show = _Progress(len(tasks)) if progress else (lambda res, cached=False: None)
    n_stored = 0

    def prog(res, cached=False):
        if store_dir and not cached:
            store_result(store_dir, res.get("key") or task_key(res["task"], versions), res)
        show(res, cached)

    todo = []
    for i, (t, k) in enumerate(zip(tasks, keys)):
        r = load_cached(cache, k, retry_failed)
        if r is None and store_dir:
            r = load_cached(store_dir, k, retry_failed)
            n_stored += r is not None
        if r is not None:
            r["cached"] = True
            results[i] = r
            prog(r, cached=True)
        else:
            todo.append(i)
    stats = {"n_tasks": len(tasks), "n_cached": len(tasks) - len(todo), "n_run": len(todo), "n_from_store": n_stored,
             "scheduler": "none" if scheduler == "none" else (scheduler or f"LocalCluster({n_workers})")}
    if not run_missing:
        for i in todo:
            results[i] = _placeholder(tasks[i], keys[i], NOT_RUN, "not run yet: no result in the cache or the store")
        stats["n_run"], stats["n_not_run"] = 0, len(todo)
        todo = []
    t0 = time.time()
    if todo and scheduler == "none":
        for i in todo:
            r = run_task(tasks[i], versions, str(cache), workdir_root)
            r["cached"] = False
            results[i] = r
            prog(r)
    elif todo:
        _run_dask(tasks, keys, todo, results, cache, versions, scheduler, n_workers, workdir_root, prog,
                  order_longest_first, grace)
    stats["run_seconds"] = time.time() - t0
    return results, stats


def _cost(t):
    """Rough expected cost for scheduling the longest tasks first."""
    n = t["scene"].get("count", 1)
    if t["engine"] == "sdbd":
        return n * 1e-5
    if t.get("expect") == "refused":
        return 0.0
    e = t["scene"].get("material", {}).get("youngs_modulus", 1e7)
    f = 3.0 if t["engine"] == "yade" else 1.0
    return f * n * 0.05 * (e / 1e7) ** 0.5


def _run_dask(tasks, keys, todo, results, cache, versions, scheduler, n_workers, workdir_root, prog,
              order_longest_first, grace):
    from distributed import Client, LocalCluster

    cluster = None
    if scheduler in (None, "local"):
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0")
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        order = sorted(todo, key=lambda i: -_cost(tasks[i])) if order_longest_first else list(todo)
        futs = {}
        for i in order:
            f = client.submit(run_task, tasks[i], versions, str(cache), workdir_root, pure=False,
                              key=f"task-{keys[i][:16]}")
            futs[f.key] = (f, i)
        pending = dict(futs)
        while pending:
            for fk, (f, i) in list(pending.items()):
                if f.done():
                    try:
                        r = f.result()
                    except Exception as exc:  # the worker died, or the task could not be unpickled
                        r = _placeholder(tasks[i], keys[i], "error", f"{type(exc).__name__}: {exc}")
                        _write(cache, keys[i], r)
                    r["cached"] = False
                    results[i] = r
                    prog(r)
                    del pending[fk]
                    continue
                running = cache / f"{keys[i]}.running"
                if running.exists():
                    try:
                        info = json.loads(running.read_text())
                    except (OSError, ValueError):
                        continue
                    limit = float(tasks[i].get("timeout") or 3600) * 1.25 + grace
                    if time.time() - info["start"] > limit:
                        r = _placeholder(tasks[i], keys[i], "timeout",
                                         f"still running after {limit:.0f} s (task timeout "
                                         f"{tasks[i].get('timeout')} s); worker {info.get('worker')} restarted")
                        _write(cache, keys[i], r)
                        running.unlink(missing_ok=True)
                        f.cancel()
                        if info.get("worker"):
                            try:
                                client.restart_workers([info["worker"]])
                            except Exception as exc:  # pragma: no cover
                                r["error"] += f" (restart failed: {exc})"
                        r["cached"] = False
                        results[i] = r
                        prog(r)
                        del pending[fk]
            time.sleep(0.5)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _write(cache, key, r):
    p = Path(cache) / f"{key}.json"
    p.write_text(json.dumps(r))
