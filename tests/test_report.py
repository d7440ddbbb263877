"""The validation report harness: caching, failure recording, regression comparison.

A tiny SDBD-only suite (two beds of a few hundred bodies) run in-process (``--scheduler none``);
one test goes through a one-worker Dask ``LocalCluster`` with a task that fails.
"""
from __future__ import annotations

import copy
import json
import os

import pytest

from validation.report import compare_summaries, get_suite, main, software_versions
from validation.report.runner import run_suite
from validation.report.tasks import run_task, task_key


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny")
    rc = main(["--suite", "tiny", "--out", str(out), "--scheduler", "none", "--no-report"])
    assert rc == 0
    return out


def _summary(out):
    return json.loads((out / "summary.json").read_text())


def test_tiny_suite_runs_and_measures(tiny):
    s = _summary(tiny)
    assert s["status_counts"] == {"ok": 2}
    sph = s["tasks"]["sdbd/sphere-mono/n600-L6"]
    phi = sph["metrics"]["phi_bulk"]
    assert 0.55 < phi["value"] < 0.61 and phi["err"] > 0
    assert abs(sph["metrics"]["z_sphere"]["value"] - 6.0) < 0.05
    rod = s["tasks"]["sdbd/rod-3/n300-L7"]
    assert "S_vertical" in rod["metrics"]
    for key in ("versions", "machine", "seeds", "command", "tolerances"):
        assert key in s
    assert s["command"].startswith("python -m validation report --suite tiny")
    assert (tiny / ".gitignore").read_text().strip() == "cache/"


def test_second_run_hits_the_cache(tiny):
    first = _summary(tiny)
    rc = main(["--suite", "tiny", "--out", str(tiny), "--scheduler", "none", "--no-report"])
    assert rc == 0
    second = _summary(tiny)
    assert second["timing"]["n_cached"] == 2 and second["timing"]["n_run"] == 0
    assert all(t["cached"] for t in second["tasks"].values())
    for tid, t in first["tasks"].items():
        assert second["tasks"][tid]["metrics"] == t["metrics"]
        assert second["tasks"][tid]["key"] == t["key"]


def test_cache_key_depends_on_spec_and_versions():
    spec = get_suite("tiny")[0]
    v = software_versions()
    k = task_key(spec, v)
    s2 = copy.deepcopy(spec)
    s2["scene"]["seed"] += 1
    assert task_key(s2, v) != k
    v2 = dict(v, sdbd_src="something-else")
    assert task_key(spec, v2) != k
    # a DEM version does not invalidate SDBD results
    v3 = dict(v, liggghts="9.9.9")
    assert task_key(spec, v3) == k
    # a DEM task depends on the sdbd model sources, not on the deposition engine's
    dem = next(t for t in get_suite("quick") if t["engine"] == "liggghts")
    kd = task_key(dem, v)
    assert task_key(dem, dict(v, sdbd_src="engine-changed")) == kd
    assert task_key(dem, dict(v, sdbd_model_src="templates-changed")) != kd
    assert task_key(dem, dict(v, liggghts="9.9.9")) != kd


def test_dem_key_excludes_exactly_the_engine_sources():
    from validation.report.tasks import _SDBD_ENGINE_ONLY, _REPO
    for rel in _SDBD_ENGINE_ONLY:
        assert (_REPO / rel).exists(), rel  # a renamed file must not silently fall into the key
    # what a DEM run imports of sdbd stays in the key
    assert not any(e.startswith(("sdbd/templates", "sdbd/scene", "sdbd/packing")) for e in _SDBD_ENGINE_ONLY)


def test_no_task_imports_the_command_line_its_key_leaves_out(tmp_path):
    """``sdbd_src`` leaves out the command line: true only while no task runs it."""
    import subprocess
    import sys

    from validation.report.tasks import _REPO, _SDBD_COMMAND_LINE

    for rel in _SDBD_COMMAND_LINE:
        assert (_REPO / rel).exists(), rel
    modules = [rel[:-3].replace("/", ".") for rel in _SDBD_COMMAND_LINE]
    code = (
        "import sys\n"
        "import plugins, plugins.relax, validation.report, validation.measure\n"
        "from validation.report.suites import get_suite\n"
        "from validation.report.runner import run_suite\n"
        "from validation.report.tasks import software_versions\n"
        f"run_suite(get_suite('tiny')[:1], {str(tmp_path)!r}, software_versions(), scheduler='none', progress=False)\n"
        f"print([m for m in {modules!r} if m in sys.modules])\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=_REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"


def _failing_task():
    spec = copy.deepcopy(get_suite("tiny")[0])
    spec["id"] = "sdbd/broken/n10"
    spec["scene"]["components"] = [{"shape": "no-such-shape"}]
    return spec


def test_failure_is_recorded_not_dropped(tmp_path):
    tasks = [_failing_task(), get_suite("tiny")[1]]
    v = software_versions()
    results, stats = run_suite(tasks, tmp_path, v, scheduler="none", progress=False)
    assert [r["id"] for r in results] == [t["id"] for t in tasks]
    bad = results[0]
    assert bad["status"] == "failed"
    assert "no-such-shape" in bad["error"]
    assert results[1]["status"] == "ok"
    # the failure is cached as a finished (deterministic) outcome ...
    results2, stats2 = run_suite(tasks, tmp_path, v, scheduler="none", progress=False)
    assert stats2["n_cached"] == 2 and results2[0]["status"] == "failed"
    # ... and rerun on request
    results3, stats3 = run_suite(tasks, tmp_path, v, scheduler="none", progress=False, retry_failed=True)
    assert stats3["n_run"] == 1 and stats3["n_cached"] == 1


def test_failure_recorded_through_dask(tmp_path):
    pytest.importorskip("distributed")
    v = software_versions()
    results, stats = run_suite([_failing_task()], tmp_path, v, scheduler="local", n_workers=1, progress=False)
    assert results[0]["status"] == "failed" and "no-such-shape" in results[0]["error"]
    assert (tmp_path / "cache" / f"{results[0]['key']}.json").exists()


def test_run_task_records_unexpected_exceptions(tmp_path):
    spec = copy.deepcopy(get_suite("tiny")[0])
    spec["scene"]["container"] = "hexagonal"
    r = run_task(spec, software_versions(), str(tmp_path))
    assert r["status"] == "failed" and "hexagonal" in r["error"]
    assert json.loads((tmp_path / f"{r['key']}.json").read_text())["status"] == "failed"


def test_regression_comparison_names_the_metric(tiny, capsys):
    ref = _summary(tiny)
    ok, fails, rows = compare_summaries(ref, ref)
    assert ok and not fails and rows
    moved = copy.deepcopy(ref)
    moved["tasks"]["sdbd/rod-3/n300-L7"]["metrics"]["phi_bulk"]["value"] += 0.01
    ok, fails, _ = compare_summaries(ref, moved)
    assert not ok and len(fails) == 1
    assert "sdbd/rod-3/n300-L7" in fails[0] and "phi_bulk" in fails[0]
    # statistical mode: 0.01 is several standard errors of a 300-rod bed? the message still names it
    ok_stat, fails_stat, _ = compare_summaries(ref, moved, sdbd_statistical=True)
    err = ref["tasks"]["sdbd/rod-3/n300-L7"]["metrics"]["phi_bulk"]["err"]
    assert ok_stat == (0.01 <= 3 * (2 * err**2) ** 0.5 + 5e-4)
    # status change and missing task
    gone = copy.deepcopy(ref)
    gone["tasks"]["sdbd/sphere-mono/n600-L6"]["status"] = "failed"
    del gone["tasks"]["sdbd/rod-3/n300-L7"]
    ok, fails, _ = compare_summaries(ref, gone)
    assert not ok and any("status moved" in f for f in fails) and any("missing" in f for f in fails)


def test_cli_compare_exit_code(tiny, tmp_path, capsys):
    ref = _summary(tiny)
    perturbed = copy.deepcopy(ref)
    perturbed["tasks"]["sdbd/sphere-mono/n600-L6"]["metrics"]["z_sphere"]["value"] -= 0.5
    p = tmp_path / "ref.json"
    p.write_text(json.dumps(perturbed))
    rc = main(["--suite", "tiny", "--out", str(tiny), "--scheduler", "none", "--no-report", "--compare", str(p)])
    assert rc == 1
    err = capsys.readouterr().err
    assert "MOVED" in err and "z_sphere" in err and "sdbd/sphere-mono/n600-L6" in err
    good = tmp_path / "good.json"
    good.write_text(json.dumps(ref))
    assert main(["--suite", "tiny", "--out", str(tiny), "--scheduler", "none", "--no-report",
                 "--compare", str(good)]) == 0


def test_report_is_written(tiny):
    rc = main(["--suite", "tiny", "--out", str(tiny), "--scheduler", "none"])
    assert rc == 0
    md = (tiny / "report.md").read_text()
    assert "python -m validation report --suite tiny" in md
    for fig in ("scene_sphere-mono.png", "errtime_rod-3.png"):
        assert (tiny / fig).exists() and fig in md


def test_python_m_validation_report_dispatch(tiny):
    from validation.cli import main as vmain
    assert vmain(["report", "--suite", "tiny", "--out", str(tiny), "--list"]) == 0


def test_hanging_task_times_out_and_is_recorded(tmp_path):
    pytest.importorskip("distributed")
    hang = {"id": "test/hang", "engine": "test-sleep", "scene": {}, "params": {"sleep": 600}, "timeout": 1}
    after = _failing_task()                      # fails at once (no JIT): keeps the test short
    v = software_versions()
    t0 = __import__("time").time()
    results, _ = run_suite([hang, after], tmp_path, v, scheduler="local", n_workers=1, progress=False, grace=3.0)
    assert __import__("time").time() - t0 < 120
    assert results[0]["status"] == "timeout" and "restarted" in results[0]["error"]
    assert results[1]["status"] == "failed"      # the restarted worker went on with the next task


def test_runs_on_a_cluster_given_by_its_address(tmp_path):
    """``--scheduler ADDR``: the tasks go to an already running cluster (here a separate
    scheduler with one worker process, reached only through its address), the results come
    back in task order and land in the cache like local runs."""
    distributed = pytest.importorskip("distributed")
    tasks = get_suite("tiny")
    v = software_versions()
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        addr = cluster.scheduler_address
        assert addr.startswith("tcp://")
        results, stats = run_suite(tasks, tmp_path, v, scheduler=addr, progress=False)
        with distributed.Client(addr) as client:
            workers = set(client.scheduler_info()["workers"])
    # the work was done by the cluster's worker process, not in this one
    assert len(workers) == 1 and {r["worker"] for r in results} == workers
    assert all(r["pid"] != os.getpid() for r in results)
    assert [r["id"] for r in results] == [t["id"] for t in tasks]
    assert all(r["status"] == "ok" for r in results), [r.get("error") for r in results]
    assert stats["n_run"] == len(tasks) and stats["n_cached"] == 0
    again, stats2 = run_suite(tasks, tmp_path, v, scheduler="none", progress=False)
    assert stats2["n_cached"] == len(tasks)
    for a, b in zip(results, again):
        assert a["metrics"] == b["metrics"]
