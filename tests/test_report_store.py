"""The metrics store: results survive the loss of the cache (a new machine) and are reused."""
from __future__ import annotations

import json
import shutil

from validation.report import main


def _summary(out):
    return json.loads((out / "summary.json").read_text())


def test_a_suite_resumes_from_the_store_without_its_cache(tmp_path):
    out, store = tmp_path / "out", tmp_path / "store"
    assert main(["--suite", "tiny", "--out", str(out), "--scheduler", "none", "--no-report",
                 "--store", str(store)]) == 0
    first = _summary(out)
    files = sorted(store.glob("*.json"))
    assert [f.stem for f in files] == sorted(t["key"] for t in first["tasks"].values())
    for f in files:
        res = json.loads(f.read_text())
        assert "traceback" not in res and "workdir" not in res.get("info", {})
        assert res["status"] == "ok" and res["metrics"]["phi_bulk"]["value"] is not None
    assert "--store" in first["command"]
    shutil.rmtree(out / "cache")            # another machine: only the committed store is there
    assert main(["--suite", "tiny", "--out", str(out), "--scheduler", "none", "--no-report",
                 "--store", str(store)]) == 0
    second = _summary(out)
    assert second["timing"]["n_run"] == 0 and second["timing"]["n_from_store"] == len(files)
    for tid, t in first["tasks"].items():
        assert second["tasks"][tid]["metrics"] == t["metrics"]


def test_store_only_reports_what_is_stored_and_runs_nothing(tmp_path):
    """``--store-only`` renders a partial report: the stored results as they are, the task
    without one as ``not_run`` (named in the report), and nothing is run or stored."""
    out, store = tmp_path / "out", tmp_path / "store"
    assert main(["--suite", "tiny", "--out", str(out), "--scheduler", "none", "--no-report",
                 "--store", str(store)]) == 0
    first = _summary(out)
    dropped = sorted(store.glob("*.json"))[0]
    gone = json.loads(dropped.read_text())["id"]
    dropped.unlink()
    shutil.rmtree(out / "cache")
    assert main(["--suite", "tiny", "--out", str(out), "--scheduler", "none", "--store", str(store),
                 "--store-only"]) == 3
    second = _summary(out)
    assert second["timing"]["n_run"] == 0 and second["timing"]["n_not_run"] == 1
    assert second["tasks"][gone]["status"] == "not_run" and second["tasks"][gone]["metrics"] == {}
    assert second["command"].endswith("--store-only")
    for tid, t in first["tasks"].items():
        if tid != gone:
            assert second["tasks"][tid]["metrics"] == t["metrics"]
    assert len(list(store.glob("*.json"))) == len(first["tasks"]) - 1
    report = (out / "report.md").read_text()
    assert f"Partial report: 1 of {len(first['tasks'])} tasks have no result yet" in report
    assert f"`{gone}`" in report.split("## 6.")[1]


def test_a_task_without_a_result_is_neither_passed_nor_failed(tmp_path):
    """In a partial report the pass column of a task that has not run says so (it is not a
    failure), and its missing time step is a dash, not ``nan``."""
    out = tmp_path / "out"
    assert main(["--suite", "full", "--out", str(out), "--scheduler", "none", "--store", str(tmp_path / "empty"),
                 "--store-only", "--select", "/rod-3/n250/E1e"]) == 3
    report = (out / "report.md").read_text()
    rows = [line for line in report.splitlines() if line.startswith("| LIGGGHTS | rod-3 | 1e+")]
    assert len(rows) == 5
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert cells[3] == "–" and cells[-2:] == ["not_run", "not run"], row
    assert "FAIL" not in report and "nan" not in report
