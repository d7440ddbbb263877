"""Size of the validation suites, and measured cost per task from a finished run.

    python benchmarks/bench_suites.py                         # tasks per suite, engine and group
    python benchmarks/bench_suites.py reports/quick/summary.json   # measured wall time per engine/group

The second form sums the measured run times of a summary (engine wall time and total task time
with measurement and checks), per engine and group, and the sphere-steps per second of the DEM
runs (the cost model used to size the suites: LIGGGHTS ~5·10⁶, YADE ~1.5·10⁶ on a 2-core Xeon).
"""
from __future__ import annotations

import json
import sys
from collections import defaultdict

from validation.report.suites import SUITES


def describe_suites():
    for name, fn in SUITES.items():
        tasks = fn()
        counts = defaultdict(int)
        for t in tasks:
            counts[(t["engine"], t.get("group"))] += 1
        print(f"{name}: {len(tasks)} tasks")
        for (eng, grp), n in sorted(counts.items()):
            print(f"    {eng:<9} {grp:<10} {n}")


def describe_summary(path):
    s = json.loads(open(path).read())
    agg = defaultdict(lambda: [0, 0.0, 0.0])
    rates = defaultdict(list)
    for t in s["tasks"].values():
        a = agg[(t["engine"], t.get("group"))]
        a[0] += 1
        a[1] += t.get("wall_time") or 0.0
        a[2] += t.get("total_time") or 0.0
        run = t.get("run", {})
        if t["engine"] != "sdbd" and run.get("steps") and t.get("wall_time"):
            rates[t["engine"]].append(run["steps"] * run.get("n_spheres", 0) / t["wall_time"])
    print(f"{path}: suite {s['suite']}, total {s['timing'].get('total_seconds', 0):.0f} s, "
          f"load {s['machine'].get('load_average_start')} -> {s['machine'].get('load_average_end')}")
    print(f"    {'engine':<9} {'group':<10} {'n':>3} {'engine s':>9} {'task s':>9}")
    for (eng, grp), (n, w, tt) in sorted(agg.items()):
        print(f"    {eng:<9} {grp:<10} {n:>3} {w:>9.1f} {tt:>9.1f}")
    for eng, r in rates.items():
        print(f"    {eng}: {sum(r) / len(r):.3g} sphere-steps per second (mean of {len(r)} runs)")


if __name__ == "__main__":
    if len(sys.argv) > 1:
        for p in sys.argv[1:]:
            describe_summary(p)
    else:
        describe_suites()
