"""Regression comparison of two suite summaries (``summary.json``).

For every task of the reference summary and every tracked metric present in both::

    |new - ref| <= k · sqrt(err_ref² + err_new²) + floor

with ``k`` and ``floor`` per engine class (:data:`TOLERANCES`, also written into every summary):

* **SDBD** is deterministic: the same seed gives the same bed bit for bit (docs/model.md section 8), so the
  default is ``k = 0`` and a floor of 1e-9 (round-off of the measurement only).  Any larger
  change is a change of behaviour of the kernels and fails, naming the metric.  After an
  *intended* change of the kernels (one that should keep the statistics), ``--sdbd-statistical``
  uses ``k = 3`` and small floors instead, i.e. checks statistical equivalence.
* **DEM** (LIGGGHTS, YADE) runs are serial and repeatable for a fixed binary and deck, but a
  settling bed is chaotic: any change of round-off (another compiler or library build, a change
  in the plugin's deck such as the order of fixes or the settle-check interval) gives a
  different, statistically equivalent bed.  So DEM metrics are compared statistically:
  ``k = 3`` combined standard errors plus a floor that covers the underestimate of block errors
  on beds of a few hundred bodies (0.005 for φ, 0.15 for Z per sphere...).

A task whose status changed (``ok`` → ``failed`` ...), a check that flipped from pass to fail, or
a task missing from the new summary also fails.  Run times are reported, never compared.
"""
from __future__ import annotations

import math

__all__ = ["TOLERANCES", "TRACKED", "compare_summaries", "tolerance_for"]

TRACKED = ("phi_bulk", "z_sphere", "z_body", "nematic_S", "S_vertical")

TOLERANCES = {
    "sdbd": {"k": 0.0, "floor": {m: 1e-9 for m in TRACKED},
             "why": "deterministic: same seed, same bed bit for bit"},
    "sdbd-statistical": {"k": 3.0, "floor": {"phi_bulk": 5e-4, "z_sphere": 0.01, "z_body": 0.02,
                                             "nematic_S": 0.01, "S_vertical": 0.01},
                         "why": "statistical equivalence after an intended kernel change"},
    "dem": {"k": 3.0, "floor": {"phi_bulk": 0.005, "z_sphere": 0.15, "z_body": 0.3, "nematic_S": 0.05,
                                "S_vertical": 0.05},
            "why": "chaotic settling: round-off changes give a different, statistically equivalent bed"},
}


def tolerance_for(engine: str, sdbd_statistical: bool = False) -> dict:
    if engine == "sdbd":
        return TOLERANCES["sdbd-statistical" if sdbd_statistical else "sdbd"]
    return TOLERANCES["dem"]


def _fmt(v, e):
    if v is None:
        return "None"
    return f"{v:.6g}" + (f" ± {e:.2g}" if e else "")


def compare_summaries(ref: dict, new: dict, sdbd_statistical: bool = False, only_common: bool = False):
    """Compare ``new`` against ``ref``; returns ``(ok, messages, rows)``.

    ``messages`` has one line per failure, naming the task and the metric that moved.
    ``rows`` lists every comparison made (for the report).  With ``only_common`` tasks missing
    from ``new`` are ignored (comparing a partial run).
    """
    fails, rows = [], []
    rt, nt = ref.get("tasks", {}), new.get("tasks", {})
    for tid, r in rt.items():
        n = nt.get(tid)
        if n is None:
            if not only_common:
                fails.append(f"{tid}: task missing from the new summary")
            continue
        if r.get("status") != n.get("status"):
            fails.append(f"{tid}: status moved: {r.get('status')} -> {n.get('status')}"
                         + (f" ({n.get('error', '')[:200]})" if n.get("error") else ""))
            continue
        tol = tolerance_for(r.get("engine", "sdbd"), sdbd_statistical)
        for m in TRACKED:
            a, b = (r.get("metrics") or {}).get(m), (n.get("metrics") or {}).get(m)
            if not a or not b or a.get("value") is None or b.get("value") is None:
                if a and a.get("value") is not None and (not b or b.get("value") is None):
                    fails.append(f"{tid} {m}: measured in the reference ({_fmt(a['value'], a.get('err'))}), "
                                 "missing now")
                continue
            ea, eb = a.get("err") or 0.0, b.get("err") or 0.0
            se = math.sqrt(ea * ea + eb * eb)
            allowed = tol["k"] * se + tol["floor"].get(m, 0.0)
            diff = b["value"] - a["value"]
            ok = abs(diff) <= allowed
            rows.append({"task": tid, "metric": m, "ref": a["value"], "ref_err": ea, "new": b["value"],
                         "new_err": eb, "diff": diff, "allowed": allowed, "pass": ok})
            if not ok:
                fails.append(f"{tid} {m}: {_fmt(a['value'], ea)} -> {_fmt(b['value'], eb)} "
                             f"(diff {diff:+.3g}, allowed {allowed:.3g} = {tol['k']:g}·{se:.2g} + "
                             f"{tol['floor'].get(m, 0.0):g})")
        for c, cr in (r.get("checks") or {}).items():
            cn = (n.get("checks") or {}).get(c)
            if cr.get("pass") and (cn is None or not cn.get("pass")):
                fails.append(f"{tid} check {c!r}: passed in the reference, "
                             f"{'missing' if cn is None else 'fails'} now (value {None if cn is None else cn.get('value')})")
    return not fails, fails, rows
