"""Plots (matplotlib, PNG) and the Markdown report of a suite run."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .runner import NOT_RUN

__all__ = ["write_report"]

ENGINE_COLORS = {"sdbd": "#1f77b4", "sdbd-matched": "#7fb7e6", "liggghts": "#d62728", "yade": "#2ca02c"}
ENGINE_LABEL = {"sdbd": "SDBD", "liggghts": "LIGGGHTS", "yade": "YADE"}


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _v(r, m):
    x = (r.get("metrics") or {}).get(m) or {}
    return x.get("value")


def _e(r, m):
    x = (r.get("metrics") or {}).get(m) or {}
    e = x.get("err")
    return 0.0 if e is None else e


def _fmt(v, e=None, nd=4):
    """``v ± e`` with the error to two significant digits (``nd`` decimals without an error)."""
    if v is None:
        return "–"
    if e and math.isfinite(e) and e > 0:
        dec = min(8, max(0, 1 - int(math.floor(math.log10(e)))))
        return f"{v:.{dec}f} ± {e:.{dec}f}"
    return f"{v:.{nd}f}" if abs(v) < 100 else f"{v:.4g}"


def _t(x):
    if x is None:
        return "–"
    return f"{x:.2f} s" if x < 10 else f"{x:.0f} s"


def _ok(r):
    return r.get("status") == "ok"


def _pass_cell(r, passed):
    """The pass column: a task with no result yet is neither passed nor failed."""
    if r.get("status") == NOT_RUN:
        return "not run"
    return "PASS" if passed else "FAIL"


def _series_label(r):
    e = r["task"]["engine"]
    if e == "sdbd" and r["task"].get("params", {}).get("matched"):
        return "sdbd-matched"
    return e


#: metrics combined over the seed repeats of a DEM scene
SEED_METRICS = ("phi_bulk", "z_sphere", "z_body", "S_vertical", "nematic_S")


def combine_seeds(rs):
    """One result standing for the seed repeats ``rs`` of a DEM scene run.

    Each metric is the mean over the seeds that finished; its error is the larger of the
    standard error of that mean estimated from the seed-to-seed scatter, ``s / sqrt(k)``, and
    the error the within-bed errors alone give the mean, ``sqrt(sum e_i^2) / k``.  The scatter
    holds the within-bed noise as well as the differences between pours, so adding both in
    quadrature would count the within-bed part twice; with three seeds the scatter is itself
    uncertain (two degrees of freedom), and the second term keeps a small spread from
    understating the error.  ``seeds`` lists the seeds combined, ``seed_scatter`` the standard
    deviation of each metric over them.
    """
    ok = [r for r in rs if _ok(r)]
    if len(rs) == 1 or not ok:
        return rs[0]
    out = dict(ok[0])
    out["metrics"] = dict(ok[0].get("metrics") or {})
    out["seeds"] = [r["task"].get("params", {}).get("seed") for r in ok]
    out["seed_scatter"] = {}
    for m in SEED_METRICS:
        vals = [(_v(r, m), _e(r, m)) for r in ok if _v(r, m) is not None]
        if not vals:
            continue
        v = np.array([a for a, _ in vals])
        e = np.array([b for _, b in vals])
        k = len(v)
        scatter = float(v.std(ddof=1)) if k > 1 else 0.0
        err = max(scatter / math.sqrt(k), float(np.sqrt(np.sum(e**2))) / k)
        out["metrics"][m] = {"value": float(v.mean()), "err": err}
        out["seed_scatter"][m] = scatter
    walls = [r.get("wall_time") for r in ok if r.get("wall_time") is not None]
    out["wall_time"] = float(np.mean(walls)) if walls else None
    if len(ok) < len(rs):
        out["status"] = "ok"
        out["notes"] = list(out.get("notes", [])) + [f"{len(rs) - len(ok)} of {len(rs)} seeds did not finish"]
    return out


# ------------------------------------------------------------------------------- figures
def _scene_figure(out, name, rs):
    """φ_bulk bars, g(r) overlay, φ(z) profiles of one scene."""
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    labels, vals, errs, cols = [], [], [], []
    for r in rs:
        if not _ok(r) or _v(r, "phi_bulk") is None:
            continue
        s = _series_label(r)
        n = r["task"]["scene"]["count"]
        labels.append(f"{ENGINE_LABEL.get(r['task']['engine'], s)}\nN={n}" + ("\n(DEM base)" if s == "sdbd-matched"
                                                                               else ""))
        vals.append(_v(r, "phi_bulk"))
        errs.append(_e(r, "phi_bulk"))
        cols.append(ENGINE_COLORS.get(s, "grey"))
    if vals:
        x = np.arange(len(vals))
        ax[0].bar(x, vals, yerr=errs, color=cols, capsize=4)
        ax[0].set_xticks(x, labels, fontsize=8)
        lo = min(v - e for v, e in zip(vals, errs))
        hi = max(v + e for v, e in zip(vals, errs))
        pad = max(0.01, 0.15 * (hi - lo))
        ax[0].set_ylim(lo - pad, hi + pad)
    ax[0].set_ylabel("φ_bulk (± 1 s.e.)")
    ax[0].set_title(f"{name}: bulk packing fraction")
    for r in rs:
        a = r.get("arrays") or {}
        s = _series_label(r)
        if a.get("rdf_r"):
            ax[1].plot(a["rdf_r"], a["rdf_g"], color=ENGINE_COLORS.get(s), lw=1.0,
                       label=f"{ENGINE_LABEL.get(r['task']['engine'])} N={r['task']['scene']['count']}"
                             + (" (DEM base)" if s == "sdbd-matched" else ""))
        if a.get("phi_z"):
            ax[2].plot(a["phi_z_z"], a["phi_z"], color=ENGINE_COLORS.get(s), lw=0.8,
                       label=f"{ENGINE_LABEL.get(r['task']['engine'])} N={r['task']['scene']['count']}")
    ax[1].set_xlabel("r / d")
    ax[1].set_ylabel("g(r) of sphere centres")
    ax[1].set_title("g(r)")
    ax[1].set_ylim(0, None)
    ax[2].set_xlabel("z / d")
    ax[2].set_ylabel("φ(z) (bins of 0.1 d, bulk lateral region)")
    ax[2].set_title("φ(z)")
    for a_ in ax[1:]:
        if a_.get_legend_handles_labels()[0]:
            a_.legend(fontsize=7)
    fig.tight_layout()
    fn = f"scene_{name}.png"
    fig.savefig(out / fn, dpi=90)
    plt.close(fig)
    return fn


def _errtime_figure(out, name, rs, stiff):
    """Error of φ_bulk against wall time: SDBD (bed sizes), DEM (statistical; stiffness)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    any_point = False
    for eng in ("sdbd", "liggghts", "yade"):
        pts = [(r["wall_time"], _e(r, "phi_bulk"), r["task"]["scene"]["count"]) for r in rs
               if _ok(r) and r["task"]["engine"] == eng and r["wall_time"] and _e(r, "phi_bulk") > 0]
        if not pts:
            continue
        any_point = True
        pts.sort()
        x, y, n = zip(*pts)
        ax.loglog(x, y, "o-" if eng == "sdbd" else "s", color=ENGINE_COLORS[eng],
                  label=f"{ENGINE_LABEL[eng]}: statistical s.e. (bed size)")
        for xi, yi, ni in pts:
            ax.annotate(f"{ni}", (xi, yi), fontsize=6, xytext=(3, 3), textcoords="offset points")
    for (eng, _), srs in stiff.items():
        ok = [r for r in srs if _ok(r) and _v(r, "phi_bulk") is not None]
        if len(ok) < 2:
            continue
        ref = max(ok, key=lambda r: r["task"]["params"]["E"])
        for r in ok:
            if r is ref:
                continue
            dev = abs(_v(r, "phi_bulk") - _v(ref, "phi_bulk"))
            se = math.hypot(_e(r, "phi_bulk"), _e(ref, "phi_bulk"))
            ax.errorbar([r["wall_time"]], [max(dev, 1e-5)], yerr=[[min(se, 0.9 * max(dev, 1e-5))], [se]],
                        fmt="^", color=ENGINE_COLORS[eng], mfc="none", capsize=3)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.annotate(f"E={r['task']['params']['E']:.0e}", (r["wall_time"], max(dev, 1e-5)), fontsize=6,
                        xytext=(3, -8), textcoords="offset points")
        any_point = True
        ax.loglog([], [], "^", color=ENGINE_COLORS[eng], mfc="none",
                  label=f"{ENGINE_LABEL[eng]}: |φ(E) − φ(E={ref['task']['params']['E']:.0e})| (stiffness; "
                        "bar: combined s.e.)")
    if not any_point:
        plt.close(fig)
        return None
    ax.set_xlabel("wall time of the run (s, one core)")
    ax.set_ylabel("error of φ_bulk")
    ax.set_title(f"{name}: error of φ_bulk against run time")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fn = f"errtime_{name}.png"
    fig.savefig(out / fn, dpi=90)
    plt.close(fig)
    return fn


def _sweep_figure(out, sweeps, refs):
    plt = _plt()
    keys = sorted(sweeps)
    if not keys:
        return None
    fig, axes = plt.subplots(1, len(keys), figsize=(6.5 * len(keys), 4.5), squeeze=False)
    for ax, key in zip(axes[0], keys):
        eng, scene = key
        rs = sorted(sweeps[key], key=lambda r: (r["task"]["params"]["insertion"], r["task"]["params"]["friction"],
                                               r["task"]["params"]["rolling_friction"]))
        lab = [f"μ={r['task']['params']['friction']:g}\nμr={r['task']['params']['rolling_friction']:g}\n"
               f"{r['task']['params']['insertion']}" for r in rs]
        x = np.arange(len(rs))
        y = [_v(r, "phi_bulk") if _ok(r) else np.nan for r in rs]
        e = [_e(r, "phi_bulk") if _ok(r) else 0 for r in rs]
        ax.errorbar(x, [np.nan if v is None else v for v in y], yerr=e, fmt="o", color=ENGINE_COLORS[eng],
                    capsize=4, label=f"{ENGINE_LABEL[eng]} φ_bulk")
        for xi, r in zip(x, rs):
            if not _ok(r):
                ax.annotate(r["status"], (xi, ax.get_ylim()[0]), fontsize=7, color="red")
        ref = refs.get((scene, rs[0]["task"]["scene"]["count"]))
        if ref is not None and _ok(ref) and _v(ref, "phi_bulk") is not None:
            v, s = _v(ref, "phi_bulk"), _e(ref, "phi_bulk")
            ax.axhspan(v - s, v + s, color=ENGINE_COLORS["sdbd"], alpha=0.25)
            ax.axhline(v, color=ENGINE_COLORS["sdbd"], label=f"SDBD, same base and N: {v:.4f} ± {s:.4f}")
        ax.set_xticks(x, lab, fontsize=7)
        ax.set_ylabel("φ_bulk")
        ax.set_title(f"{ENGINE_LABEL[eng]}, {scene}: DEM toward the SDBD limit")
        ax.legend(fontsize=7)
    return _save_figure(plt, fig, out, "sweep.png")


def _save_figure(plt, fig, out, fn):
    fig.tight_layout()
    fig.savefig(out / fn, dpi=90)
    plt.close(fig)
    return fn


def _stiffness_figure(out, stiff):
    plt = _plt()
    if not stiff:
        return None
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    for (eng, scene), rs in sorted(stiff.items()):
        ok = sorted([r for r in rs if _ok(r)], key=lambda r: r["task"]["params"]["E"])
        if not ok:
            continue
        E = [r["task"]["params"]["E"] for r in ok]
        mk = "o-" if scene.startswith("sphere") else "s--"
        lab = f"{ENGINE_LABEL[eng]} {scene}"
        ax[0].loglog(E, [r["wall_time"] for r in ok], mk, color=ENGINE_COLORS[eng], label=f"{lab}: wall time")
        ax0b = getattr(ax[0], "_steps_axis", None) or ax[0].twinx()
        ax[0]._steps_axis = ax0b
        ax0b.loglog(E, [r["run"].get("steps") or np.nan for r in ok], mk, color=ENGINE_COLORS[eng], alpha=0.45,
                    mfc="none", label=f"{lab}: steps")
        ax0b.set_ylabel("time steps (open markers; machine-independent cost)")
        ax[1].loglog(E, [r["run"].get("overlap_max") or np.nan for r in ok], mk, color=ENGINE_COLORS[eng],
                     label=lab)
        ax[2].errorbar(E, [_v(r, "phi_bulk") for r in ok], yerr=[_e(r, "phi_bulk") for r in ok], fmt=mk,
                       color=ENGINE_COLORS[eng], label=lab, capsize=3)
    ax[2].set_xscale("log")
    ax[0].set_ylabel("wall time (s)")
    ax[1].set_ylabel("largest overlap / smaller radius")
    ax[2].set_ylabel("φ_bulk")
    for a in ax:
        a.set_xlabel("Young's modulus E (Pa)")
        a.grid(True, which="both", alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7)
    ax[0].set_title("cost against stiffness (time step ∝ E^-1/2)")
    ax[1].set_title("overlap against stiffness")
    ax[2].set_title("φ_bulk against stiffness")
    fig.tight_layout()
    fn = "stiffness.png"
    fig.savefig(out / fn, dpi=90)
    plt.close(fig)
    return fn


# ---------------------------------------------------------------------------------- text
def _diff(a, b, m):
    if a is None or b is None:
        return None
    va, vb = _v(a, m), _v(b, m)
    if va is None or vb is None:
        return None
    se = math.hypot(_e(a, m), _e(b, m))
    d = vb - va
    return d, se, (d / se if se > 0 else math.inf if d else 0.0)


def _fmt_diff(x, nd=4):
    if x is None:
        return "–"
    d, se, z = x
    zs = f"{z:+.1f}σ" if math.isfinite(z) else "exact"
    return f"{d:+.{nd}f} ± {se:.{nd}f} ({zs})"


def write_report(out, results, summary, comparison=None):
    out = Path(out)
    L = []
    add = L.append
    by_scene = {}
    for r in results:
        by_scene.setdefault(r["task"].get("scene_name"), []).append(r)
    main = {}          # scene -> main SDBD result (group scene, not matched)
    matched = {}       # (scene, N) -> SDBD result on the DEM base and count
    dem = {}           # (scene, engine) -> DEM scene result
    stiff = {}         # (engine, scene) -> stiffness results
    sweeps = {}
    falls = {}         # (engine, scene) -> fall-height series
    for r in results:
        t = r["task"]
        g = t.get("group")
        sc = t.get("scene_name")
        if t["engine"] == "sdbd" and g == "scene":
            if t.get("params", {}).get("matched"):
                matched[(sc, t["scene"]["count"])] = r
            else:
                main[sc] = r
        elif g == "scene":
            dem.setdefault((sc, t["engine"], t["scene"]["count"]), []).append(r)
        elif g == "fall":
            falls.setdefault((t["engine"], sc), []).append(r)
        elif g == "stiffness":
            stiff.setdefault((t["engine"], sc), []).append(r)
        elif g == "sweep":
            sweeps.setdefault((t["engine"], sc), []).append(r)
    dem = {key: combine_seeds(rs) for key, rs in dem.items()}
    # the E = 1e7 scene runs are the baseline stiffness point
    for (sc, eng, n), r in dem.items():
        if (eng, sc) in stiff and n == stiff[(eng, sc)][0]["task"]["scene"]["count"]:
            stiff[(eng, sc)].append(r)

    tim = summary["timing"]
    add(f"# SDBD validation report — suite `{summary['suite']}`\n")
    add(f"Generated {summary['generated']} on `{summary['machine'].get('hostname')}` "
        f"({summary['machine'].get('cpus')} cores). Regenerate with:\n")
    add(f"```\n{summary['command']}\n```\n")
    add(f"{tim['n_tasks']} tasks: {tim['n_run']} run now, {tim['n_cached']} reused from the cache "
        f"(`{summary.get('cache_dir', 'cache/')}`, keyed by task and software version); "
        f"scheduler {tim['scheduler']}; run phase {tim.get('run_seconds', 0):.0f} s. "
        f"Statuses: " + ", ".join(f"{k} {v}" for k, v in sorted(summary["status_counts"].items())) + ".\n")
    la = summary["machine"].get("load_average_start"), summary["machine"].get("load_average_end")
    if la[0] and la[1]:
        add(f"Run times are wall times of one task on one core. Load average (1, 5, 15 min) at the start "
            f"{la[0]}, at the end {la[1]} on {summary['machine'].get('cpus')} cores: a load above the core "
            "count means other jobs shared the machine and the run times are inflated accordingly.\n")
    not_run = [r for r in results if r["status"] == NOT_RUN]
    bad = [r for r in results if r["status"] not in ("ok", "refused", NOT_RUN) or
           (r["task"].get("expect") == "refused" and r["status"] not in ("refused", NOT_RUN))]
    if not_run:
        add(f"**Partial report: {len(not_run)} of {len(results)} tasks have no result yet** (status `{NOT_RUN}`; "
            "rendered with `--store-only` from the results computed so far). Every table, figure and conclusion "
            "below uses only the tasks that ran; the others are listed in section 6.\n")
    if bad:
        add(f"**{len(bad)} run(s) did not finish as expected** — listed in section 6, with their error text.\n")
    if comparison is not None:
        add(f"Regression check against `{comparison['reference']}`: "
            f"**{'PASS' if comparison['ok'] else 'FAIL'}** ({comparison['n_compared']} metrics compared).\n")
        for f in comparison["failures"]:
            add(f"- MOVED {f}")
        add("")

    # ------------------------------------------------------------------ 1. per scene
    add("## 1. Per scene: φ_bulk, Z, g(r), φ(z)\n")
    add("Bulk region: 3 diameters from the floor, the walls and the free surface. Errors are one standard "
        "error (z-block jackknife/batch means of `validation`; QMC error added for overlapping spheres). "
        "Z per sphere counts contacts between spheres of different bodies (gap < 10⁻⁴ d), Z per body counts "
        "bodies touching; S_vert = ⟨P₂(cos θ)⟩ of the body axis with the vertical (−½ all horizontal, "
        "0 isotropic). SDBD rows with 'DEM base' are SDBD beds on the same base and count as the DEM runs "
        "(same finite-size effects). DEM rows over several seeds show the mean over the seeds; its error is "
        "the larger of the standard error of the seed mean from the seed-to-seed scatter (s/√k) and the error "
        "the within-bed errors alone give the mean (√Σe²/k): the scatter already holds the within-bed noise, "
        "so a quadrature sum would count it twice, and with three seeds the scatter itself is uncertain.\n")
    add("| scene | engine | N | φ_bulk | Z/sphere | Z/body | S_vert | run time | status |")
    add("|---|---|---|---|---|---|---|---|---|")
    for sc in by_scene:
        if sc in ("extreme",):
            continue
        sizes = sorted({n for (s_, n) in matched if s_ == sc} | {n for (s_, e, n) in dem if s_ == sc})
        rows = [main.get(sc)] + [x for n in sizes for x in
                                 (matched.get((sc, n)), dem.get((sc, "liggghts", n)), dem.get((sc, "yade", n)))]
        for r in rows:
            if r is None:
                continue
            eng = ENGINE_LABEL[r["task"]["engine"]] + (" (DEM base)" if r["task"].get("params", {}).get("matched")
                                                        else "") \
                + (f" ({len(r['seeds'])} seed{'s' if len(r['seeds']) > 1 else ''})" if r.get("seeds") else "")
            add(f"| {sc} | {eng} | {r['task']['scene']['count']} | {_fmt(_v(r, 'phi_bulk'), _e(r, 'phi_bulk'))} | "
                f"{_fmt(_v(r, 'z_sphere'), _e(r, 'z_sphere'), 3)} | {_fmt(_v(r, 'z_body'), _e(r, 'z_body'), 3)} | "
                f"{_fmt(_v(r, 'S_vertical'), _e(r, 'S_vertical'), 3)} | {_t(r.get('wall_time'))} | {r['status']} |")
    add("")
    for sc, rs in by_scene.items():
        if sc == "extreme":
            continue
        sizes = sorted({n for (s_, n) in matched if s_ == sc} | {n for (s_, e, n) in dem if s_ == sc})
        shown = [r for r in [main.get(sc)] + [x for n in sizes for x in (matched.get((sc, n)), dem.get((sc, "liggghts", n)),
                                                                         dem.get((sc, "yade", n)))]
                 if r is not None]
        if not shown:
            continue
        fn = _scene_figure(out, sc, shown)
        add(f"### {sc}\n")
        add(f"![{sc}]({fn})\n")
        lines = []
        for (s_, eng, n), r in sorted(dem.items()):
            ref = matched.get((sc, n))
            if s_ != sc or ref is None:
                continue
            if not _ok(r):
                lines.append(f"- {ENGINE_LABEL[eng]}: run {r['status']} — no comparison ({r.get('error', '')[:200]})")
                continue
            lines.append(f"- {ENGINE_LABEL[eng]} − SDBD (N = {n}, same base): Δφ_bulk = {_fmt_diff(_diff(ref, r, 'phi_bulk'))}, "
                         f"ΔZ/sphere = {_fmt_diff(_diff(ref, r, 'z_sphere'), 3)}, "
                         f"ΔZ/body = {_fmt_diff(_diff(ref, r, 'z_body'), 3)}"
                         + (f", ΔS_vert = {_fmt_diff(_diff(ref, r, 'S_vertical'), 3)}"
                            if _v(r, "S_vertical") is not None else ""))
        for s_, n, r, lig in _engine_pairs(dem):
            if s_ != sc:
                continue
            lines.append(f"- YADE − LIGGGHTS (N = {n}): Δφ_bulk = {_fmt_diff(_diff(lig, r, 'phi_bulk'))}, "
                         f"ΔZ/sphere = {_fmt_diff(_diff(lig, r, 'z_sphere'), 3)}")
        if lines:
            add("Differences DEM − SDBD and between the engines (± combined standard error, significance in σ):\n")
            L.extend(lines)
            add("")
    agreement = _engine_agreement(dem)
    if agreement:
        add(agreement + "\n")
    add(_limit_section(main, matched, dem, sweeps))

    # ------------------------------------------------------------------ 2. error vs time
    add("## 2. Error of φ_bulk against run time\n")
    add("SDBD: statistical standard error of φ_bulk for beds of increasing size (labels: number of bodies; "
        "the base grows as √N so every bed has the same height) against the wall time of the deposition (one core, numba JIT excluded). DEM: "
        "statistical standard error of each run, and the stiffness error |φ(E) − φ(E_max)| of the runs of the "
        "stiffness series (triangles) against their wall time. The seed repeats at N = 10⁴ test the quoted "
        "errors: the spread of φ over seeds should match the quoted standard error.\n")
    for sc, rs in by_scene.items():
        if sc == "extreme":
            continue
        cand = [r for r in rs if r["task"].get("group") in ("scene", "size")
                and not r["task"].get("params", {}).get("matched")]
        st = {k: v for k, v in stiff.items() if k[1] == sc}
        fn = _errtime_figure(out, sc, cand, st)
        if fn:
            add(f"### {sc}\n\n![error vs time, {sc}]({fn})\n")
            seeds = [r for r in rs if r["task"]["engine"] == "sdbd" and _ok(r) and r["task"]["scene"]["count"] == 10_000
                     and not r["task"].get("params", {}).get("matched")]
            if len(seeds) >= 3:
                phis = np.array([_v(r, "phi_bulk") for r in seeds])
                errs = np.array([_e(r, "phi_bulk") for r in seeds])
                add(f"Seed repeats at N = 10⁴ ({len(seeds)} seeds): φ_bulk = "
                    + ", ".join(f"{p:.4f}" for p in phis)
                    + f"; standard deviation over seeds {phis.std(ddof=1):.4f} against a mean quoted standard "
                      f"error {errs.mean():.4f}.\n")
    # ------------------------------------------------------------------ 3. sweep
    add("## 3. DEM toward the SDBD limit\n")
    add("SDBD is the limit of no sliding (infinite friction), no rolling, no inertia and frozen-once-stable "
        "bodies. The sweep raises friction and rolling resistance under the insertion protocols of the DEM runs "
        "— `top`: rounds of bodies entering one body extent above the measured bed top at 0.1 m/s; `batch`: "
        "rounds of 10-extent clouds above the bed top; `rain`: one body at a time from a layer above a bed top "
        "estimated with φ = 0.40 — and compares φ_bulk with the SDBD bed on the same base and count "
        "(band: ± 1 s.e.).\n")
    fn = _sweep_figure(out, sweeps, matched)
    if fn:
        add(f"![sweep]({fn})\n")
        add("| engine | scene | μ | μ_roll | insertion | φ_bulk | φ − φ_SDBD | Z/sphere | run time | status |")
        add("|---|---|---|---|---|---|---|---|---|---|")
        for (eng, sc), rs in sorted(sweeps.items()):
            for r in sorted(rs, key=lambda r: (r["task"]["params"]["insertion"], r["task"]["params"]["friction"],
                                               r["task"]["params"]["rolling_friction"])):
                p = r["task"]["params"]
                ref = matched.get((sc, r["task"]["scene"]["count"]))
                add(f"| {ENGINE_LABEL[eng]} | {sc} | {p['friction']:g} | {p['rolling_friction']:g} | {p['insertion']} | "
                    f"{_phi_z_cells(r, ref)} |")
        add("")
        for (eng, sc), rs in sorted(sweeps.items()):
            ok = [r for r in rs if _ok(r)]
            n = rs[0]["task"]["scene"]["count"]
            ref = matched.get((sc, n))
            b = dem.get((sc, eng, n))
            ok = [r for r in ok if _v(r, "phi_bulk") is not None]
            if ok and ref is not None and _ok(ref) and _v(ref, "phi_bulk") is not None:
                best = min(ok, key=lambda r: abs(_v(r, "phi_bulk") - _v(ref, "phi_bulk")))
                p = best["task"]["params"]
                add(f"- {ENGINE_LABEL[eng]} {sc}: closest to SDBD is μ = {p['friction']:g}, μ_roll = "
                    f"{p['rolling_friction']:g}, {p['insertion']}: Δφ = {_fmt_diff(_diff(ref, best, 'phi_bulk'))}"
                    + (f"; the scene run (μ = 0.5, {b['task']['params'].get('protocol', 'batch')}) is at "
                       f"Δφ = {_fmt_diff(_diff(ref, b, 'phi_bulk'))}."
                       if b is not None and _ok(b) else "."))
        add("")
    else:
        add("No sweep runs in this suite.\n")

    _fall_section(add, out, falls, matched)

    # ------------------------------------------------------------------ 4. stiff & extremes
    add("## 4. Stiff and extreme cases\n")
    add("### DEM stiffness: time step, cost and overlap against Young's modulus\n")
    add("The time step is derived from the Rayleigh time of the smallest sphere (dt = 0.1 T_R, T_R ∝ E^-1/2). "
        "Pass: the run settled and the largest overlap is below 5 % of the radius.\n")
    fn = _stiffness_figure(out, stiff)
    if fn:
        add(f"![stiffness]({fn})\n")
    add("| engine | scene | E (Pa) | dt (s) | steps | largest overlap | φ_bulk | run time | status | pass |")
    add("|---|---|---|---|---|---|---|---|---|---|")
    for (eng, sc), rs in sorted(stiff.items()):
        for r in sorted(rs, key=lambda r: r["task"]["params"].get("E", 1e7)):
            ru = r.get("run", {})
            E = r["task"]["params"].get("E", 1e7)
            ov = ru.get("overlap_max")
            passed = _ok(r) and ov is not None and ov <= 0.05
            dt_cell = "–" if ru.get("dt") is None else f"{ru['dt']:.3g}"
            add(f"| {ENGINE_LABEL[eng]} | {sc} | {E:.0e} | {dt_cell} | {ru.get('steps', '–')} | "
                f"{'–' if ov is None else f'{ov:.2e}'} | {_fmt(_v(r, 'phi_bulk'), _e(r, 'phi_bulk'))} | "
                f"{_t(r.get('wall_time'))} | {r['status']} | {_pass_cell(r, passed)} |")
    add("")
    ref_rs = [r for r in results if r["task"].get("group") == "refusal"]
    if ref_rs:
        add("### Unstable settings, refused before anything runs\n")
        add("| engine | settings | outcome | message | pass |")
        add("|---|---|---|---|---|")
        for r in ref_rs:
            p = {k: v for k, v in r["task"]["params"].items() if k not in ("count", "base")}
            msg = (r.get("error") or "").replace("|", "/").replace("\n", " ")[:260]
            add(f"| {ENGINE_LABEL[r['task']['engine']]} | {p} | {r['status']} | {msg} | "
                f"{_pass_cell(r, r.get('passed'))} |")
        add("")
    ex = [r for r in results if r["task"].get("group") == "extreme"]
    if ex:
        add("### SDBD extreme cases, with their invariants checked\n")
        add("Independent check: `sdbd.verify.check_packing` (overlaps between bodies, walls and fixed spheres "
            "with periodic images; stability of every body against the bodies deposited before it, by finite "
            "trial motions, not by the engine's formulas). Engine counters: overlap violations and event-guard "
            "freezes recorded by the kernels.\n")
        add("| case | N bodies | spheres | checks | numbers | run time | pass |")
        add("|---|---|---|---|---|---|---|")
        for r in ex:
            ch = r.get("checks", {})
            nums = []
            want = r["task"].get("checks") or {}
            if _v(r, "phi_bulk") is not None and "phi_bulk" in want:
                nums.append(f"φ_bulk {_fmt(_v(r, 'phi_bulk'), _e(r, 'phi_bulk'))}")
            if _v(r, "z_sphere") is not None and "z_sphere" in want:
                nums.append(f"Z {_fmt(_v(r, 'z_sphere'), _e(r, 'z_sphere'), 3)}")
            ver = r.get("verify") or {}
            if "max_overlap" in ver:
                nums.append(f"max overlap {ver['max_overlap']:.1e} r, unstable {ver['n_unstable']}, "
                            f"marginal {ver.get('n_marginal')}, few supports {ver.get('n_few_supports')}")
                if ver.get("unstable_ids"):
                    nums.append(f"unstable bodies {ver['unstable_ids']}")
            for note in r.get("notes") or []:
                if note.startswith("not measured"):
                    nums.append(note)
            c = (r.get("run") or {}).get("counters", {})
            if c:
                nums.append(f"guard hits {c.get('guard_hits')}, redrops {c.get('redrops')}, "
                            f"overlap violations {c.get('overlap_violations')}")
            chk = "; ".join(f"{k}: {'pass' if v['pass'] else 'FAIL'}" for k, v in ch.items())
            if r["status"] != "ok":
                chk = f"run {r['status']}: {(r.get('error') or '')[:200]}"
            add(f"| {r['task']['params'].get('case')} | {r['task']['scene']['count']} | "
                f"{(r.get('run') or {}).get('n_spheres', '–')} | {chk} | {'; '.join(nums)} | "
                f"{_t(r.get('wall_time'))} (+ check {_t(r.get('verify_time'))}) | "
                f"{_pass_cell(r, r.get('passed') and r['status'] == 'ok')} |")
        add("")
    # SDBD scene invariants (every SDBD bed is checked)
    chk_rows = [r for r in results if r["task"]["engine"] == "sdbd" and "max_overlap" in (r.get("verify") or {})
                and r["task"].get("group") != "extreme"]
    if chk_rows:
        add("### Independent check of the SDBD scene beds\n")
        add("`sdbd.verify.check_packing` on every SDBD scene bed (the bed-size series and seed repeats are "
            "not checked, to save time). 'few supports': bodies held by fewer than three sphere pivots and no "
            "wall (hanging or collinear states, legitimate but counted); 'unstable': bodies for which the "
            "independent test finds a motion that lowers the centre of mass (a disagreement between the "
            "engine and the checker, to be investigated).\n")
        add("| task | result | max overlap (r) | unstable | marginal | few supports | check time | unstable bodies: motion |")
        add("|---|---|---|---|---|---|---|---|")
        for r in chk_rows:
            v = r["verify"]
            mo = v.get("max_overlap")
            add(f"| {r['id']} | {'ok' if v.get('ok') else 'FAIL'} | {'–' if mo is None else f'{mo:.1e}'} | "
                f"{v.get('n_unstable', '–')} | {v.get('n_marginal', '–')} | {v.get('n_few_supports', '–')} | "
                f"{_t(v.get('seconds'))} | "
                + "; ".join(f"{i}: {m}" for i, m in zip(v.get("unstable_ids") or [], v.get("unstable_motions") or []))
                .replace("|", "/")[:300] + " |")
        add("")

    L += _drop_section(results)
    L += _relax_section(results)
    L += _overlap_section(results)

    # ------------------------------------------------------------------ 5/6
    add("## 5. Software, machine, seeds\n")
    add("| software | version |")
    add("|---|---|")
    for k, v in summary["versions"].items():
        add(f"| {k} | {v} |")
    add("")
    m = summary["machine"]
    add("Machine: " + ", ".join(f"{k} {v}" for k, v in m.items()) + ".\n")
    dem_seeds = sorted({r["task"].get("params", {}).get("seed") for r in results
                        if r["task"]["engine"] in ("liggghts", "yade") and r["task"].get("group") == "scene"} - {None})
    add("Seeds: every SDBD scene uses scene seed 1 (seed repeats 2, 3, ...; extremes 1–3), the DEM scene runs "
        f"seed{'s' if len(dem_seeds) > 1 else ''} {', '.join(str(x) for x in dem_seeds) or '11'} (the engine seed is "
        "derived from it; `params.seed`); each task's seeds are in `summary.json` (`seeds`).\n")
    add(f"Regenerate: `{summary['command']}` (add `--compare reports/{summary['suite']}/summary.json` for the "
        "regression check; tolerances in `summary.json` → `tolerances`).\n")
    add("## 6. Runs that did not finish as expected\n")
    if not bad:
        add("None: every run finished (refusals were expected).\n")
    else:
        add("| task | status | error |")
        add("|---|---|---|")
        for r in bad:
            msg = (r.get("error") or "").replace("|", "/").replace("\n", " ")[:400]
            add(f"| {r['id']} | {r['status']} | {msg} |")
        add("")
    if not_run:
        add(f"Not run yet ({len(not_run)}): " + ", ".join(f"`{r['id']}`" for r in not_run) + ".\n")
    (out / "report.md").write_text("\n".join(L) + "\n")


def _phi_z_cells(r, ref):
    """Table cells: φ_bulk | φ − φ_ref | Z/sphere | run time | status."""
    d = _diff(ref, r, "phi_bulk") if (ref is not None and _ok(r)) else None
    return (f"{_fmt(_v(r, 'phi_bulk'), _e(r, 'phi_bulk'))} | {_fmt_diff(d)} | "
            f"{_fmt(_v(r, 'z_sphere'), _e(r, 'z_sphere'), 3)} | {_t(r.get('wall_time'))} | {r['status']}")


def _fall_figure(out, falls):
    plt = _plt()
    keys = sorted(falls)
    if not keys:
        return None
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for eng, scene in keys:
        tops = sorted([r for r in falls[(eng, scene)] if _ok(r) and r["task"]["params"].get("protocol") == "top"],
                      key=lambda r: r["task"]["params"]["entry_gap"])
        mk = "o-" if scene.startswith("sphere") else "s--"
        if tops:
            ax.errorbar([r["task"]["params"]["entry_gap"] for r in tops], [_v(r, "phi_bulk") for r in tops],
                        yerr=[_e(r, "phi_bulk") for r in tops], fmt=mk, color=ENGINE_COLORS[eng], capsize=3,
                        label=f"{ENGINE_LABEL[eng]} {scene}, top")
        for r in falls[(eng, scene)]:
            if _ok(r) and r["task"]["params"].get("protocol") == "batch":
                ax.errorbar([_largest_fall(r)], [_v(r, "phi_bulk")], yerr=[_e(r, "phi_bulk")], fmt=mk[0],
                            mfc="none", color=ENGINE_COLORS[eng], capsize=3, label=f"{ENGINE_LABEL[eng]} {scene}, batch")
    ax.set_xscale("log")
    ax.set_xlabel("entry gap above the bed top (body extents); batch: gap + cloud height")
    ax.set_ylabel("φ_bulk")
    ax.set_title("φ_bulk against fall height")
    ax.legend(fontsize=7)
    return _save_figure(plt, fig, out, "fall.png")


def _largest_fall(r):
    """Largest free fall above the bed top, in body extents (entry gap plus layer of centres)."""
    ins = (r.get("task") or {}).get("settings") or {}
    layer = ins.get("entry_layer") or (10.0 if ins.get("insertion") == "batch" else 1.0)
    return float(ins.get("entry_gap", 1.0)) + float(layer)


def _fall_section(add, out, falls, matched):
    add("### Fall height\n")
    if not falls:
        add("No fall-height series in this suite.\n")
        return
    add("The same scene entering at growing gaps above the measured bed top (protocol `top`, gap in body extents, "
        "entry speed 0.1 m/s), and the batch pour (10-extent clouds above the bed top). A body falls at most "
        "gap + layer of centres (1 extent for `top`, 10 for `batch`) plus the roughness of the bed top. "
        "SDBD (same base and count) has no impact at all.\n")
    fn = _fall_figure(out, falls)
    if fn:
        add(f"![fall height]({fn})\n")
    add("| engine | scene | protocol | gap (extents) | largest fall (extents) | φ_bulk | φ − φ_SDBD | Z/sphere | "
        "run time | status |")
    add("|---|---|---|---|---|---|---|---|---|---|")
    for (eng, sc), rs in sorted(falls.items()):
        ref = matched.get((sc, rs[0]["task"]["scene"]["count"]))
        for r in sorted(rs, key=_largest_fall):
            p = r["task"]["params"]
            add(f"| {ENGINE_LABEL[eng]} | {sc} | {p.get('protocol')} | {p.get('entry_gap', 1.0):g} | "
                f"{_largest_fall(r):g} | {_phi_z_cells(r, ref)} |")
    add("")
    for (eng, sc), rs in sorted(falls.items()):
        ok = sorted([r for r in rs if _ok(r) and _v(r, "phi_bulk") is not None
                     and r["task"]["params"].get("protocol") == "top"], key=_largest_fall)
        if len(ok) >= 2:
            lo, hi = ok[0], ok[-1]
            add(f"- {ENGINE_LABEL[eng]} {sc} (top): from a gap of {lo['task']['params']['entry_gap']:g} to "
                f"{hi['task']['params']['entry_gap']:g} body extents φ_bulk changes by "
                f"{_fmt_diff(_diff(lo, hi, 'phi_bulk'))}.")
    add("")


def _sphere_friction_series(sweeps):
    """(engine, scene) -> sphere sweep runs without rolling resistance, by friction."""
    out = {}
    for (eng, sc), rs in sweeps.items():
        if not sc.startswith("sphere"):
            continue
        ok = [r for r in rs if _ok(r) and _v(r, "z_sphere") is not None
              and r["task"]["params"].get("rolling_friction", 0.0) == 0.0]
        prots = sorted({r["task"]["params"].get("insertion") for r in ok})
        for prot in prots:
            series = sorted([r for r in ok if r["task"]["params"].get("insertion") == prot],
                            key=lambda r: r["task"]["params"]["friction"])
            if len(series) >= 2:
                out[(eng, sc, prot)] = series
    return out


def _engine_pairs(dem):
    """``(scene, count, yade, liggghts)`` for every scene and count that both engines ran to the
    end, in scene order."""
    for (sc, eng, n), r in sorted(dem.items()):
        lig = dem.get((sc, "liggghts", n))
        if eng == "yade" and lig is not None and _ok(r) and _ok(lig):
            yield sc, n, r, lig


ENGINE_AGREEMENT_SIGMA = 2.5  # |YADE - LIGGGHTS| in phi_bulk allowed, in combined standard errors


def _engine_agreement(dem):
    """One paragraph: YADE − LIGGGHTS in φ_bulk for every scene both engines ran, judged
    against :data:`ENGINE_AGREEMENT_SIGMA` combined standard errors."""
    rows = []
    for sc, n, r, lig in _engine_pairs(dem):
        d = _diff(lig, r, "phi_bulk")
        if d is not None:
            rows.append((sc, n, d, len(r.get("seeds") or [None]), len(lig.get("seeds") or [None])))
    if not rows:
        return ""
    beyond = [sc for sc, n, d, sy, sl in rows if abs(d[2]) > ENGINE_AGREEMENT_SIGMA]
    largest = max(rows, key=lambda row: abs(row[2][0]))
    text = ("**The two DEM engines.** YADE − LIGGGHTS in φ_bulk, the same scene in both (seed means, ± "
            "combined standard error): "
            + "; ".join(f"{sc} (N = {n}, {sy} / {sl} seeds) {_fmt_diff(d)}" for sc, n, d, sy, sl in rows) + ". ")
    if beyond:
        text += f"Beyond {ENGINE_AGREEMENT_SIGMA:g}σ: {', '.join(beyond)}. "
    else:
        text += f"Within {ENGINE_AGREEMENT_SIGMA:g}σ in all {len(rows)} scenes. "
    text += (f"YADE gives the looser bed in {sum(d[0] < 0 for _, _, d, _, _ in rows)} of {len(rows)}; the "
             f"largest difference is {largest[0]}'s, {largest[2][0]:+.4f}.")
    return text


def _verdict(d, sign=-1):
    """Prediction ``sign · diff > 0``, judged by its significance."""
    diff, se, z = d
    if sign * diff <= 0:
        return "not confirmed (opposite sign)" if abs(z) >= 2 else "not confirmed (no significant difference)"
    return "confirmed (≥ 2σ)" if abs(z) >= 2 else "same sign as predicted, below 2σ: not significant here"


def _limit_section(main, matched, dem, sweeps=None):
    """What the SDBD limit predicts, tested with the measured numbers."""
    L = ["### What the SDBD limit predicts, and what was measured\n"]
    sweeps = sweeps or {}
    zb = [(sc, _v(r, "z_body"), _e(r, "z_body")) for sc, r in main.items() if _ok(r) and _v(r, "z_body") is not None]
    if zb:
        L.append("**P1 — isostatic beds.** Every SDBD body freezes on exactly three support contacts (or a wall), and "
                 "never gains or loses one later; each contact is shared by two bodies, so the bulk Z per body "
                 "must be 6 for every shape. Measured Z/body (largest SDBD bed of each scene): "
                 + ", ".join(f"{sc} {_fmt(v, e)}" for sc, v, e in zb) + ". DEM beds are not bound to this: "
                 + ", ".join(f"{ENGINE_LABEL[e]} {sc} Z/body {_v(r, 'z_body'):.2f} ± {_e(r, 'z_body'):.2f}"
                             for (sc, e, n), r in dem.items() if _ok(r) and _v(r, "z_body") is not None) + ".\n")
    dphi = []
    for (sc, e, n), r in dem.items():
        ref = matched.get((sc, n))
        if ref is not None and _ok(r) and _ok(ref):
            dphi.append((sc, n, e, _diff(ref, r, "phi_bulk")))
    if dphi:
        L.append("**P2 — no sliding, no inertia: looser than DEM, and more so for elongated bodies.** A SDBD body "
                 "stops at the first stable position on its way down; a DEM body with finite friction can still "
                 "slide and is pushed by later impacts. Measured φ_DEM − φ_SDBD (same base and count): "
                 + "; ".join(f"{ENGINE_LABEL[e]} {sc} (N = {n}) {_fmt_diff(d)}" for sc, n, e, d in dphi) + ".")
        sph = [d[0] for sc, n, e, d in dphi if sc.startswith("sphere")]
        rod = [d[0] for sc, n, e, d in dphi if sc.startswith("rod")]
        rod_names = sorted({sc for sc, n, e, d in dphi if sc.startswith("rod")})
        if sph and rod:
            L.append(f" The gap is {np.mean(rod) / max(np.mean(sph), 1e-9):.1f} times larger for the rods "
                     f"({', '.join(rod_names)}: {np.mean(rod):+.3f}) than for spheres ({np.mean(sph):+.3f})"
                     + (": prediction confirmed." if np.mean(rod) > np.mean(sph) > 0 else
                        ": prediction NOT confirmed by these runs."))
        L.append("\n")
    sv = [(sc, e, r) for (sc, e, n), r in dem.items() if _ok(r) and _v(r, "S_vertical") is not None]
    if sv:
        L.append("**P3 — frozen once stable: orientation order.** In SDBD a rod keeps the orientation in which it "
                 "first becomes stable (often resting on two pivots, tilted); in DEM rods keep sliding and "
                 "toppling until they lie flatter. Prediction: S_vert (−½ = all horizontal) is closer to −½ in "
                 "DEM than in SDBD. Measured: ")
        parts = []
        for sc, e, r in sv:
            ref = matched.get((sc, r["task"]["scene"]["count"]))
            if ref is not None and _ok(ref) and _v(ref, "S_vertical") is not None:
                d = _diff(ref, r, "S_vertical")
                parts.append(f"{sc} (N = {r['task']['scene']['count']}): SDBD {_fmt(_v(ref, 'S_vertical'), _e(ref, 'S_vertical'), 3)}, "
                             f"{ENGINE_LABEL[e]} {_fmt(_v(r, 'S_vertical'), _e(r, 'S_vertical'), 3)} "
                             f"(Δ {_fmt_diff(d, 3)}, {_verdict(d)})")
        L.append("; ".join(parts) + ".\n")
    zs = [(f"{sc} (N = {n})", e, r) for (sc, e, n), r in dem.items() if _ok(r) and sc.startswith("sphere")]
    series = _sphere_friction_series(sweeps)
    if zs or series:
        L.append("**P4 — spheres: Z = 6 in SDBD by counting, not by infinite friction.** A SDBD sphere freezes on "
                 "exactly three supports and each contact is shared by two spheres, so Z = 2 × 3 = 6 whatever "
                 "the friction. Frictional DEM packings go the other way with friction: isostatic counting gives "
                 "Z → 6 for frictionless spheres (μ → 0) and Z → 4 (d + 1) for infinitely rough ones (μ → ∞), "
                 "so a frictional DEM bed approaches SDBD's Z = 6 as friction vanishes, not as it grows.")
        if series:
            parts = []
            for (eng, sc, prot), rs in sorted(series.items()):
                z = [(r["task"]["params"]["friction"], _v(r, "z_sphere"), _e(r, "z_sphere")) for r in rs]
                trend = ("falls" if z[-1][1] < z[0][1] else "rises")
                parts.append(f"{ENGINE_LABEL[eng]} {sc} ({prot}): Z/sphere "
                             + ", ".join(f"{_fmt(v, e, 3)} at μ = {mu:g}" for mu, v, e in z)
                             + f" — it {trend} with μ")
            falling = sum(1 for (_k, rs) in series.items() if _v(rs[-1], "z_sphere") < _v(rs[0], "z_sphere"))
            L.append(" Measured in the friction sweep: " + "; ".join(parts) + ". "
                     + (f"Z decreases from low to high friction in {falling} of {len(series)} series, as the "
                        "counting argument predicts." if falling == len(series) else
                        f"Z decreases from low to high friction in only {falling} of {len(series)} series: "
                        "see the table of section 3."))
        if zs:
            L.append(" Scene runs (μ = 0.5): " + "; ".join(
                f"{ENGINE_LABEL[e]} {sc} Z/sphere {_fmt(_v(r, 'z_sphere'), _e(r, 'z_sphere'), 3)}" for sc, e, r in zs) + ".")
        L.append("\n")
    return "\n".join(L)


#: largest accepted |e_YADE - e_LIGGGHTS| of a drop test (docs/contact-physics.md)
DROP_TOLERANCE = 0.02


def _drop_section(results) -> list[str]:
    """Drop tests (group "drop"): both engines side by side per template and orientation."""
    rows = {}
    for r in results:
        t = r["task"]
        if t.get("group") != "drop":
            continue
        key = (t["scene_name"], t["params"].get("component", 0), t["params"]["orientation"])
        rows.setdefault(key, {})[t["engine"]] = r
    if not rows:
        return []
    L = ["### Drop tests: one contact physics in LIGGGHTS and YADE\n",
         "One body of the scene's template onto the floor at 1 m/s, no gravity (plugins/drop.py); e = rebound / "
         "impact speed of the centre of mass at the scene runs' time step, ± its change when the step is halved; "
         "peak overlap in radii of the contacting sphere; contacts = most spheres on the floor at once. "
         f"Target |Δe| ≤ {DROP_TOLERANCE} (docs/contact-physics.md).\n",
         "| scene | template | orientation | e LIGGGHTS | e YADE | \\|Δe\\| | peak overlap L / Y (r) | contacts L / Y | |",
         "|---|---|---|---|---|---|---|---|---|"]
    for (sc, comp, o), d in sorted(rows.items()):
        lg, yd = d.get("liggghts"), d.get("yade")
        tpl = next((x["info"].get("template") for x in (lg, yd) if x and x.get("info", {}).get("template")), "–")
        el = _v(lg, "restitution") if lg and _ok(lg) else None
        ey = _v(yd, "restitution") if yd and _ok(yd) else None
        diff = abs(el - ey) if el is not None and ey is not None else None
        verdict = "–" if diff is None else ("ok" if diff <= DROP_TOLERANCE else "**above**")
        po = " / ".join(_fmt(_v(x, "peak_overlap"), None, 4) if x and _ok(x) else "–" for x in (lg, yd))
        nc = " / ".join(str(_v(x, "max_contacts")) if x and _ok(x) else "–" for x in (lg, yd))
        L.append(f"| {sc} | {tpl} | {o} | {_fmt(el, _e(lg, 'restitution')) if el is not None else '–'} | "
                 f"{_fmt(ey, _e(yd, 'restitution')) if ey is not None else '–'} | "
                 f"{'–' if diff is None else f'{diff:.4f}'} | {po} | {nc} | {verdict} |")
    L.append("")
    return L


def _pour_of(relax_result, results):
    """The DEM pour (insertion "top" at the default entry gap) of the same engine, scene, count, base
    and friction as a relaxation, or None."""
    t = relax_result["task"]
    mat = t["scene"].get("material", {})
    want = (float(mat.get("friction", 0.5)), float(mat.get("rolling_friction", 0.0)))
    best = None
    for r in results:
        u = r["task"]
        if (u.get("engine") != t["engine"] or u.get("scene_name") != t["scene_name"] or not _ok(r)
                or u.get("group") not in ("scene", "sweep", "size") or (u.get("settings") or {}).get("entry_gap")
                or u.get("params", {}).get("protocol", "top") != "top"):
            continue
        p = u.get("params", {})
        m = u["scene"].get("material", {})
        if (p.get("count"), p.get("base")) != (t["params"]["count"], t["params"]["base"]) or \
                (float(m.get("friction", 0.5)), float(m.get("rolling_friction", 0.0))) != want or \
                float(m.get("youngs_modulus", 1e7)) != float(mat.get("youngs_modulus", 1e7)):
            continue
        if best is None or (r.get("wall_time") or 0) < (best.get("wall_time") or 0):
            best = r
    return best


def _relax_section(results) -> list[str]:
    """Relaxations (group "relax"): SDBD beds as DEM starting states, per scene, friction and engine."""
    rs = [r for r in results if r["task"].get("group") == "relax"]
    if not rs:
        return []
    L = ["### SDBD beds as DEM starting states (relaxation)\n",
         "The SDBD bed (same count, base and seed as the matched SDBD task) placed in the DEM engine at its exact "
         "poses, at rest, gravity on, run until settled by the pours' end criterion (plugins/relax.py; "
         "`sdbd relax`). φ and Z per sphere before → after in the same bulk-region rules; displacement of the "
         "centres of mass in d (mean, largest, bodies that moved more than 0.1 d); DEM wall time of the "
         "relaxation against the pour of the same engine, bed and material that reaches a settled bed "
         "(– where the suite has no such pour).\n",
         "| scene | μ | μr | engine | φ before → after | Z before → after | displacement mean / max (d) | moved | "
         "wall time relax / pour |",
         "|---|---|---|---|---|---|---|---|---|"]
    key = lambda r: (r["task"]["scene_name"], r["task"]["params"]["friction"], r["task"]["params"]["rolling_friction"],
                     r["task"]["engine"])
    for r in sorted(rs, key=key):
        sc, mu, mur, eng = key(r)
        if not _ok(r):
            L.append(f"| {sc} | {mu:g} | {mur:g} | {eng} | {r.get('status')}: {str(r.get('error', ''))[:80]} "
                     "| | | | |")
            continue
        pour = _pour_of(r, results)
        pt = _t(pour.get("wall_time")) if pour else "–"
        L.append(f"| {sc} | {mu:g} | {mur:g} | {eng} | {_fmt(_v(r, 'phi_start'), _e(r, 'phi_start'))} → "
                 f"{_fmt(_v(r, 'phi_bulk'), _e(r, 'phi_bulk'))} | {_fmt(_v(r, 'z_start'), _e(r, 'z_start'), 3)} → "
                 f"{_fmt(_v(r, 'z_sphere'), _e(r, 'z_sphere'), 3)} | {_v(r, 'displacement_mean'):.3f} / "
                 f"{_v(r, 'displacement_max'):.3f} | {100 * _v(r, 'moved_fraction'):.0f} % | "
                 f"{_t(r.get('wall_time'))} / {pt} |")
    L.append("")
    return L


#: transient overlaps above this (in sphere radii) are flagged: the Hertz contact radius sqrt(delta r)
#: is then above 0.3 r, outside the small-strain range the law is derived for
OVERLAP_PEAK_BOUND = 0.1


def _overlap_section(results) -> list[str]:
    """Largest overlap during every DEM run (metric ``overlap_peak``), flagged above the bound."""
    rs = [r for r in results if r["task"]["engine"] in ("liggghts", "yade") and _ok(r)
          and _v(r, "overlap_peak") is not None]
    if not rs:
        return []
    L = ["### Transient overlaps of the DEM runs\n",
         "Largest sphere–sphere overlap during the run (sampled five times per shortest Hertz contact), in radii "
         "(LIGGGHTS: of the smallest sphere; YADE: 2 r1 r2 / (r1 + r2)), against the overlap left in the settled bed. "
         f"Runs above {OVERLAP_PEAK_BOUND} r are flagged.\n",
         "| task | peak overlap (r) | final overlap (r) | |", "|---|---|---|---|"]
    for r in sorted(rs, key=lambda x: x["id"]):
        pk = _v(r, "overlap_peak")
        fin = r.get("run", {}).get("overlap_max")
        L.append(f"| {r['id']} | {pk:.4f} | {'–' if fin is None else f'{fin:.4f}'} | "
                 f"{'**above bound**' if pk > OVERLAP_PEAK_BOUND else 'ok'} |")
    L.append("")
    return L
