"""One task of a suite: build a scene, run one engine, measure the bed, check invariants.

A *task spec* is a plain JSON dict (so it can be hashed, cached and shipped to a Dask worker)::

    {"id": "sdbd/sphere-mono/n10000",      # unique label within the suite
     "engine": "sdbd" | "liggghts" | "yade",
     "scene_name": "sphere-mono",           # groups tasks into one report section
     "group": "scene" | "size" | "stiffness" | "sweep" | "extreme" | "refusal" | "test",
     "scene": {...recipe, see build_scene...},
     "settings": {...DEMSettings overrides...},
     "measure": {"rdf": true, "profile": true, "verify": false, "margin": 3.0},
     "checks": {...invariants, see _checks...},
     "expect": "ok" | "refused",
     "timeout": 900,                        # seconds of wall time for the engine run
     "params": {...free-form numbers used by the plots (E, mu, insertion...)...}}

:func:`run_task` never raises for a failing run: the outcome is a result dict with a
``status`` (``ok``, ``refused``, ``failed``, ``not_settled``, ``blowup``, ``timeout``,
``error``) and the error text, so that no run is ever dropped silently.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import socket
import sys
import time
import traceback
from pathlib import Path

import numpy as np

__all__ = ["build_scene", "run_task", "task_key", "software_versions", "relevant_versions",
           "STATUS_REUSABLE", "METRICS"]

#: statuses whose cached result is reused on a rerun (deterministic outcomes); ``timeout``
#: and ``error`` (infrastructure: a killed worker, an exception in the harness) are retried.
STATUS_REUSABLE = ("ok", "refused", "failed", "not_settled", "blowup")

#: scalar metrics copied from :func:`validation.measure` into the result
METRICS = ("phi_bulk", "z_sphere", "z_body", "z_body_neighbors", "z_body_nonrattler",
           "rattler_fraction", "nematic_S", "S_vertical", "rdf_peak_r", "rdf_peak_g",
           "n_bodies_bulk", "n_spheres_bulk")

_REPO = Path(__file__).resolve().parents[2]


# --------------------------------------------------------------------------- versions
def _tree_hash(*dirs, exclude=()) -> str:
    h = hashlib.sha256()
    for d in dirs:
        root = _REPO / d
        for p in sorted(root.rglob("*.py")):
            rel = p.relative_to(_REPO).as_posix()
            if any(rel.startswith(e) for e in exclude):
                continue
            h.update(rel.encode())
            h.update(p.read_bytes())
    return h.hexdigest()[:12]


#: sdbd sources no task runs (the command line, its demo and the install's cache warm-up)
_SDBD_COMMAND_LINE = ("sdbd/cli.py", "sdbd/demo.py", "sdbd/warmup.py")

#: sdbd sources a DEM task never runs (the deposition engine, its checker, its CLI): a change
#: there must not invalidate hours of cached LIGGGHTS/YADE results
_SDBD_ENGINE_ONLY = ("sdbd/_kernels/", "sdbd/_codes.py", "sdbd/deposit.py", "sdbd/verify.py") + _SDBD_COMMAND_LINE


def software_versions() -> dict:
    """Versions of everything a result depends on. ``*_src`` are hashes of the Python sources
    (the working tree), so a changed kernel, plugin or metric invalidates the cache even when
    the package version string did not change."""
    import numba
    import scipy

    import sdbd

    v = {"python": platform.python_version(), "numpy": np.__version__, "numba": numba.__version__,
         "scipy": scipy.__version__, "sdbd": sdbd.__version__,
         "sdbd_src": _tree_hash("sdbd", exclude=_SDBD_COMMAND_LINE),
         # what a DEM run uses of sdbd: templates, scenes, the Packing; not the deposition engine
         "sdbd_model_src": _tree_hash("sdbd", exclude=_SDBD_ENGINE_ONLY),
         "plugins_src": _tree_hash("plugins"),
         "validation_src": _tree_hash("validation", exclude=("validation/report/",))}
    try:
        import matplotlib
        v["matplotlib"] = matplotlib.__version__
    except ImportError:  # pragma: no cover
        pass
    try:
        import distributed
        v["dask.distributed"] = distributed.__version__
    except ImportError:  # pragma: no cover
        pass
    for name in ("liggghts", "yade"):
        try:
            import plugins
            eng = plugins.get_engine(name)
            v[name] = eng.version() if eng.available() else "not installed"
        except Exception as exc:  # pragma: no cover - a broken plugin must not stop the report
            v[name] = f"unavailable ({type(exc).__name__})"
    return v


def relevant_versions(spec: dict, versions: dict) -> dict:
    """The subset of ``versions`` a task's result depends on (its cache key).  A relaxation
    depends on the SDBD engine too: it starts from an SDBD bed."""
    keys = ["python", "numpy", "numba", "scipy", "sdbd", "validation_src"]
    if spec.get("engine") in ("liggghts", "yade"):
        keys += ["sdbd_model_src", "plugins_src", spec["engine"]]
        if spec.get("group") == "relax":
            keys += ["sdbd_src"]
    else:
        keys += ["sdbd_src"]
    return {k: versions.get(k) for k in keys}


def task_key(spec: dict, versions: dict) -> str:
    """sha256 of the task spec and the software versions it depends on."""
    blob = json.dumps({"task": spec, "versions": relevant_versions(spec, versions)}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


# ------------------------------------------------------------------------------ scenes
def build_scene(recipe: dict):
    """A :class:`sdbd.Scene` from a JSON recipe::

        {"components": [{"shape": "sphere", "diameter": 1.0, "fraction": 1.0,
                         "size": "fixed" | "uniform:0.2" | "lognormal:0.1"}, ...],
         "count": 10000, "base": [20, 20], "container": "periodic" | "box",
         "seed": 1, "material": {...Material fields...}, "sticky_floor": false,
         "floor": "flat", "length_unit": 1e-3, "max_events_per_body": 10000}
    """
    import sdbd
    from sdbd.scene import Component, Material, SizeDistribution

    comps = []
    for c in recipe["components"]:
        tpl = sdbd.parse_shape(c["shape"], diameter=float(c.get("diameter", 1.0)), seed=int(c.get("seed", 0)))
        comps.append(Component(tpl, float(c.get("fraction", 1.0)), SizeDistribution.parse(c.get("size"))))
    kw = dict(seed=int(recipe.get("seed", 0)), material=Material(**recipe.get("material", {})),
              sticky_floor=bool(recipe.get("sticky_floor", False)),
              length_unit=float(recipe.get("length_unit", 1e-3)))
    if "max_events_per_body" in recipe:
        kw["max_events_per_body"] = int(recipe["max_events_per_body"])
    container = recipe.get("container", "periodic")
    base = tuple(float(b) for b in recipe["base"])
    if container == "periodic":
        return sdbd.Scene.periodic_box(comps, int(recipe["count"]), base=base, **kw)
    if container == "box":
        return sdbd.Scene.walled_box(comps, int(recipe["count"]), base=base, **kw)
    raise ValueError(f"unknown container {container!r} in scene recipe (known: periodic, box)")


# ----------------------------------------------------------------------------- running
def _status_of(exc) -> str:
    from plugins.base import BlowUp, RunFailed, UnstableSettingsError

    if isinstance(exc, UnstableSettingsError):
        return "refused"
    if isinstance(exc, BlowUp):
        return "blowup"
    if isinstance(exc, RunFailed):
        text = str(exc)
        if "timed out" in text:
            return "timeout"
        if "not settled" in text or "not_settled" in text:
            return "not_settled"
        return "failed"
    return "failed"


def _measure(packing, opts: dict):
    """validation.measure with g(r) when the bed allows it (r_max shrinks for small beds)."""
    import validation

    margin = float(opts.get("margin", 3.0))
    notes = []
    if opts.get("rdf", True):
        lateral = min(float(b) for b, per in zip(packing.box, packing.periodic) if per) \
            if any(packing.periodic) else math.inf
        for r in (4.0, 3.0, 2.5, 2.0, 1.5):
            d = float(np.mean(2 * packing.sphere_radii))
            if r * d >= 0.499 * lateral:
                continue
            try:
                return validation.measure(packing, margin=margin, rdf=True, rdf_r_max=r * d,
                                          rdf_max_reference=opts.get("rdf_max_reference", 20000)), notes
            except ValueError as exc:
                notes.append(f"g(r) with r_max = {r:g} d: {exc}")
        notes.append("g(r) not measured (bed too small)")
    return validation.measure(packing, margin=margin), notes


def _profile(packing, opts: dict) -> dict:
    from validation import PhiProfile

    bw = float(opts.get("profile_bin", 0.1))
    pr = PhiProfile(bin_width=bw, margin=float(opts.get("margin", 3.0))).compute(packing)
    d = float(pr._r["diameter"])
    return {"phi_z_z": [round(float(z) / d, 4) for z in pr.bin_centers],
            "phi_z": [round(float(p), 5) for p in pr.phi]}


def _run_info(packing, wall: float) -> dict:
    meta = packing.meta
    info = {"engine_wall_time": wall, "n_bodies": packing.n_bodies, "n_spheres": packing.n_spheres}
    if packing.engine == "sdbd":
        info["counters"] = meta.get("counters", {})
        info["kernel_seconds"] = meta.get("run_seconds")
    else:
        run = meta.get("run", {})
        info["steps"] = run.get("steps")
        info["simulated_time"] = run.get("simulated_time")
        info["end"] = run.get("end_criterion", {}).get("ended_by") if isinstance(run.get("end_criterion"), dict) \
            else None
        info["engine_version"] = meta.get("engine_version")
        ts = meta.get("deck", {}).get("time_step", {})
        for k in ("dt", "rayleigh_time", "dt_fraction", "hertz_time", "steps_per_contact"):
            if k in ts:
                info[k] = ts[k]
        ov = meta.get("readback", {}).get("overlap", {})
        info["overlap_peak"] = (run.get("details") or {}).get("overlap_peak")
        info["overlap_max"] = ov.get("max")
        info["overlap_mean"] = ov.get("mean")
        info["rigidity_strain"] = meta.get("readback", {}).get("rigidity_max_relative_strain")
    return info


def _verify(packing, opts: dict) -> dict:
    """Independent invariant checks (sdbd.verify when it exists, else the engine counters)."""
    try:
        from sdbd.verify import check_packing
    except ImportError:
        check_packing = None
    out = {}
    if check_packing is not None and packing.engine == "sdbd" and opts.get("verify", True):
        t0 = time.perf_counter()
        rep = check_packing(packing)
        s = rep.summary()
        out["verify"] = {k: s[k] for k in ("ok", "max_overlap", "n_overlaps", "n_unstable", "n_marginal",
                                           "n_few_supports", "n_walls_only", "n_bad_recorded", "n_contacts",
                                           "unstable_ids", "unstable_motions")}
        out["verify"]["unstable_ids"] = out["verify"]["unstable_ids"][:5]
        out["verify"]["unstable_motions"] = out["verify"]["unstable_motions"][:5]
        out["verify"]["seconds"] = time.perf_counter() - t0
        out["verify"]["method"] = "sdbd.verify.check_packing"
    elif packing.engine == "sdbd":
        c = packing.meta.get("counters", {})
        out["verify"] = {"ok": c.get("overlap_violations", 0) == 0 and c.get("frozen_by_guard", 0) == 0,
                         "method": "engine counters (overlap_violations, frozen_by_guard)"}
    return out


def _checks(spec: dict, res: dict) -> dict:
    """Invariants named in ``spec["checks"]``; each ``{"value", "bound", "pass"}``."""
    checks = {}
    want = spec.get("checks") or {}
    m = res.get("metrics", {})
    run = res.get("run", {})
    ver = res.get("verify", {})

    def val(name):
        return (m.get(name) or {}).get("value")

    def err(name):
        e = (m.get(name) or {}).get("err")
        return 0.0 if e is None else e

    if "verify" in want and ver:
        checks["independent check (overlap, stability)"] = {
            "value": {k: ver.get(k) for k in ("max_overlap", "n_overlaps", "n_unstable", "n_bad_recorded")
                      if k in ver},
            "bound": "no overlap > 2e-8 r, no unstable body", "pass": bool(ver.get("ok"))}
    if "counters" in want:
        c = run.get("counters", {})
        ok = c.get("overlap_violations", 0) == 0 and c.get("frozen_by_guard", 0) == 0
        checks["engine counters"] = {"value": {k: c.get(k) for k in ("overlap_violations", "guard_hits",
                                                                     "frozen_by_guard", "redrops")},
                                     "bound": "overlap_violations = frozen_by_guard = 0", "pass": bool(ok)}
    if "phi_bulk" in want and val("phi_bulk") is not None:
        lo, hi = want["phi_bulk"]
        v = val("phi_bulk")
        e = err("phi_bulk")
        checks["phi_bulk in range"] = {"value": v, "err": e, "bound": [lo, hi],
                                       "pass": bool(lo - 2 * e <= v <= hi + 2 * e)}
    if "z_sphere" in want and val("z_sphere") is not None:
        target, tol = want["z_sphere"]
        v = val("z_sphere")
        checks["Z per sphere"] = {"value": v, "err": err("z_sphere"), "bound": [target - tol, target + tol],
                                  "pass": bool(abs(v - target) <= tol + 2 * err("z_sphere"))}
    if "overlap_max" in want:
        v = run.get("overlap_max")
        checks["max DEM overlap"] = {"value": v, "bound": want["overlap_max"],
                                     "pass": v is not None and v <= want["overlap_max"]}
    if "profile_flat" in want and res.get("arrays", {}).get("phi_z"):
        # bulk φ of the lower and the upper half of the bulk region must agree (tall beds:
        # no drift of the packing with height, i.e. no precision loss)
        z = np.asarray(res["arrays"]["phi_z_z"])
        p = np.asarray(res["arrays"]["phi_z"])
        reg = res.get("info", {}).get("region", {}).get("z")
        d = res.get("info", {}).get("diameter", 1.0)
        if reg:
            z0, z1 = reg[0] / d, reg[1] / d
            zm = 0.5 * (z0 + z1)
            lo = p[(z >= z0) & (z < zm)].mean()
            hi = p[(z >= zm) & (z < z1)].mean()
            tol = want["profile_flat"]
            checks["phi(z) lower vs upper half of bulk"] = {"value": [float(lo), float(hi)], "bound": tol,
                                                            "pass": bool(abs(lo - hi) <= tol)}
    if spec.get("expect") == "refused":
        checks["unstable settings refused before running"] = {
            "value": res.get("status"), "bound": "refused", "pass": res.get("status") == "refused"}
    return checks


def run_task(spec: dict, versions: dict | None = None, cache_dir: str | None = None,
             workdir_root: str | None = None) -> dict:
    """Run one task and return (and, with ``cache_dir``, cache) its result dict."""
    if str(_REPO) not in sys.path:  # workers started elsewhere still find the packages
        sys.path.insert(0, str(_REPO))
    versions = versions or software_versions()
    key = task_key(spec, versions)
    running = None
    try:
        from distributed import get_worker
        worker = get_worker().address
    except Exception:  # not on a Dask worker (scheduler "none")
        worker = None
    if cache_dir:
        Path(cache_dir).mkdir(parents=True, exist_ok=True)
        running = Path(cache_dir) / f"{key}.running"
        running.write_text(json.dumps({"start": time.time(), "worker": worker, "pid": os.getpid(),
                                       "id": spec["id"]}))
    t_start = time.perf_counter()
    res = {"id": spec["id"], "key": key, "task": spec, "versions": relevant_versions(spec, versions),
           "host": socket.gethostname(), "worker": worker, "pid": os.getpid(), "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
           "status": "error", "error": "", "metrics": {}, "info": {}, "arrays": {}, "run": {}, "notes": []}
    try:
        _execute(spec, res, workdir_root)
    except Exception as exc:  # recorded, never dropped
        res["status"] = _status_of(exc) if spec.get("engine") else "failed"
        res["error"] = f"{type(exc).__name__}: {exc}"
        res["traceback"] = traceback.format_exc(limit=6)[-4000:]
    res["wall_time"] = res["run"].get("engine_wall_time")
    res["total_time"] = time.perf_counter() - t_start
    res["checks"] = _checks(spec, res)
    res["passed"] = all(c["pass"] for c in res["checks"].values()) if res["checks"] else None
    if spec.get("expect") == "refused":
        res["passed"] = res["status"] == "refused"
    res = json.loads(json.dumps(res, default=_json_default))
    if cache_dir:
        tmp = Path(cache_dir) / f"{key}.json.tmp"
        tmp.write_text(json.dumps(res))
        tmp.replace(Path(cache_dir) / f"{key}.json")
        if running is not None:
            running.unlink(missing_ok=True)
    return res


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    return str(o)


_WARM = []


def _warm_up() -> float:
    """Load/compile the numba kernels once per process, so that run times exclude the JIT."""
    if _WARM:
        return 0.0
    import sdbd

    t0 = time.perf_counter()
    sdbd.deposit(sdbd.Scene.periodic_box(sdbd.parse_shape("rod:2"), 20, base=(4.0, 4.0), seed=0))
    _WARM.append(True)
    return time.perf_counter() - t0


def _task_workdir(spec: dict, res: dict, workdir_root: str | None) -> Path:
    """The run directory of a task: named by its id and key, under ``workdir_root`` (default the
    system's temporary directory)."""
    import tempfile

    return Path(workdir_root or tempfile.gettempdir()) / (spec["id"].replace("/", "_") + "-" + res["key"][:10])


def _record_run(res: dict, packing, wall: float) -> None:
    """What the run of ``packing`` did into ``res["run"]`` (:func:`_run_info`), and the largest
    sphere-sphere overlap during a DEM run (not only at the end), in radii, as a metric."""
    res["run"].update(_run_info(packing, wall))
    if res["run"].get("overlap_peak") is not None:
        res["metrics"]["overlap_peak"] = {"value": float(res["run"]["overlap_peak"]), "err": None}


def _execute(spec: dict, res: dict, workdir_root: str | None):
    engine = spec["engine"]
    if engine == "test-sleep":  # harness self-test only: a task that hangs (see tests/test_report.py)
        time.sleep(float(spec["params"]["sleep"]))
        raise RuntimeError("test-sleep task woke up")
    scene = build_scene(spec["scene"])
    res["info"]["scene"] = repr(scene)
    if spec.get("group") == "drop":
        _execute_drop(spec, scene, res, workdir_root)
        return
    if spec.get("group") == "relax":
        _execute_relax(spec, scene, res, workdir_root)
        return
    if engine == "sdbd":
        import sdbd
        res["run"]["jit_warmup_seconds"] = _warm_up()
        t0 = time.perf_counter()
        packing = sdbd.deposit(scene)
    else:
        import plugins
        from plugins import DEMSettings

        settings = DEMSettings.from_dict(spec.get("settings", {}))
        t0 = time.perf_counter()
        wd = _task_workdir(spec, res, workdir_root)
        timeout = spec.get("timeout")
        packing = plugins.deposit_with_engine(engine, scene, workdir=wd, settings=settings, timeout=timeout)
        res["info"]["workdir"] = str(wd)
    _record_run(res, packing, time.perf_counter() - t0)
    opts = spec.get("measure", {})
    t2 = time.perf_counter()
    res["verify"] = _verify(packing, opts).get("verify", {})
    res["verify_time"] = time.perf_counter() - t2
    t1 = time.perf_counter()
    try:
        m, notes = _measure(packing, opts)
    except ValueError as exc:
        if spec.get("group") != "extreme":
            raise
        # an extreme bed too thin for a bulk region: its invariants are still checked
        res["notes"].append(f"not measured: {exc}")
        res["status"] = "ok"
        res["measure_time"] = time.perf_counter() - t1
        return
    res["notes"] += notes
    _copy_metrics(res, m)
    res["info"].update({k: m.info[k] for k in ("margin", "contact_tol", "diameter", "region", "n_blocks",
                                               "phi_method", "phi_err_stat", "phi_err_geom") if k in m.info})
    if "rdf_r" in m.arrays:
        d = float(m.info["diameter"])
        res["arrays"]["rdf_r"] = [round(float(r) / d, 4) for r in m.arrays["rdf_r"]]
        res["arrays"]["rdf_g"] = [round(float(g), 4) for g in m.arrays["rdf_g"]]
    if opts.get("profile", True):
        try:
            res["arrays"].update(_profile(packing, opts))
        except ValueError as exc:
            res["notes"].append(f"phi(z) not measured: {exc}")
    res["measure_time"] = time.perf_counter() - t1
    res["status"] = "ok"


def _metric(v, e) -> dict:
    """``{"value", "err"}`` of a result, None for what is missing or not finite."""
    return {"value": None if v is None or not math.isfinite(float(v)) else float(v),
            "err": None if e is None or not math.isfinite(float(e)) else float(e)}


def _copy_metrics(res: dict, m) -> None:
    """The scalar metrics (:data:`METRICS`) of a :func:`validation.measure` result into ``res``."""
    for k in METRICS:
        if k in m.values:
            res["metrics"][k] = _metric(m.values[k], m.errors.get(k))


def _execute_drop(spec: dict, scene, res: dict, workdir_root: str | None):
    """A drop test (plugins.drop) of the scene's template ``params.component`` (default 0) at
    ``params.orientation`` and ``params.speed`` m/s, run at the scene run's time step and at half
    of it: ``restitution`` is the value at the scene's time step, its ``err`` the change when the
    step is halved; ``peak_overlap`` is in radii of the contacting sphere."""
    from plugins import DEMSettings
    from plugins.drop import DropSpec, run_drop

    p = spec.get("params", {})
    settings = DEMSettings.from_dict(spec.get("settings", {}))
    comp = scene.components[int(p.get("component", 0))]
    root = _task_workdir(spec, res, workdir_root)
    runs = []
    for k, frac in enumerate((settings.dt_fraction, 0.5 * settings.dt_fraction)):
        d = DropSpec(comp.template, scene.material, scene.length_unit, orientation=p.get("orientation", "end-on"),
                     speed=float(p.get("speed", 1.0)), dt_fraction=frac)
        runs.append(run_drop(d, spec["engine"], root / f"dt{k}", timeout=spec.get("timeout")))
    r, half = runs
    res["metrics"]["restitution"] = {"value": r.restitution, "err": abs(r.restitution - half.restitution)}
    res["metrics"]["peak_overlap"] = {"value": r.peak_overlap, "err": abs(r.peak_overlap - half.peak_overlap)}
    res["metrics"]["max_contacts"] = {"value": r.max_contacts, "err": None}
    res["metrics"]["impacts"] = {"value": r.impacts, "err": None}
    res["run"].update({"engine_wall_time": sum(x.wall_time for x in runs), "steps": r.steps, "dt": r.dt,
                       "simulated_time": r.simulated_time, "engine_version": r.version,
                       "separated": r.separated, "restitution_half_dt": half.restitution})
    res["info"]["workdir"] = str(root)
    res["info"]["template"] = comp.template.name
    if not (r.separated and half.separated):
        res["notes"].append("the body had not left the floor for good at max_time: restitution is the last V_z")
    res["status"] = "ok"


def _execute_relax(spec: dict, scene, res: dict, workdir_root: str | None):
    """A relaxation (plugins.relax): the scene's SDBD bed (seed and count of the recipe) settled in
    ``spec["engine"]`` from its exact poses at rest, with the recipe's material (friction and
    rolling friction are the task's parameters).  Metrics: ``phi_start``/``z_start`` of the SDBD
    bed, ``phi_bulk``/``z_sphere`` (and the other bulk metrics) of the relaxed bed in the same
    bulk region rules, ``displacement_mean``/``displacement_max`` of the centres of mass and
    ``moved_fraction`` (bodies that moved more than 0.1 d), in d."""
    import sdbd
    from plugins import DEMSettings
    from plugins.relax import relax

    settings = DEMSettings.from_dict(spec.get("settings", {}))
    res["run"]["jit_warmup_seconds"] = _warm_up()
    t0 = time.perf_counter()
    bed = sdbd.deposit(scene)
    res["run"]["sdbd_seconds"] = time.perf_counter() - t0
    opts = dict(spec.get("measure", {}), rdf=False)
    m0, _ = _measure(bed, opts)
    for k, name in (("phi_bulk", "phi_start"), ("z_sphere", "z_start")):
        res["metrics"][name] = _metric(m0.values.get(k), m0.errors.get(k))
    wd = _task_workdir(spec, res, workdir_root)
    t0 = time.perf_counter()
    relaxed = relax(bed, spec["engine"], settings=settings, workdir=wd, timeout=spec.get("timeout"))
    res["info"]["workdir"] = str(wd)
    _record_run(res, relaxed, time.perf_counter() - t0)
    rx = relaxed.meta["relax"]
    res["run"]["start_offset"] = (rx.get("start") or {}).get("max_sphere_offset")
    for k in ("displacement_mean", "displacement_max", "moved_fraction"):
        res["metrics"][k] = _metric(rx[k], None)
    t1 = time.perf_counter()
    m, notes = _measure(relaxed, opts)
    res["notes"] += notes
    _copy_metrics(res, m)
    res["info"].update({k: m.info[k] for k in ("margin", "diameter", "region") if k in m.info})
    res["measure_time"] = time.perf_counter() - t1
    res["status"] = "ok"
