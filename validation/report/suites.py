"""The suites: lists of task specs (see :mod:`validation.report.tasks`).

``quick``  ≤ 10 minutes cold on a 2-core machine: every SDBD scene at 10⁴ bodies, an SDBD bed-size
           series for spheres and rod-3, DEM spheres and rod-3 (LIGGGHTS and YADE) at a few hundred
           bodies with SDBD beds on the same base, a short LIGGGHTS stiffness series for spheres, a
           small DEM-toward-SDBD sweep, refused unstable settings, cheap extreme cases.
``medium`` quick plus larger DEM beds, the LIGGGHTS stiffness series to 10¹⁰ Pa, a wider sweep.
``full``   everything: SDBD ≥ 10⁴ (up to 10⁵) bodies per scene with size series, DEM as large
           as a few-hour budget allows, E = 10⁶…10¹⁰ Pa in both engines, the full sweep (LIGGGHTS), all extremes
           at their full sizes (1:50, aspect 50, 2 000-sphere agglomerates, 10⁷ spheres), SDBD beds of
           spheres, rod-3 and spiky-2 relaxed in both engines at three frictions, with and without
           rolling resistance.
``tiny``   two SDBD tasks for the tests (seconds).

Every suite uses fixed seeds (listed in the report); a task is identified by its ``id``.
"""
from __future__ import annotations

import copy

__all__ = ["SUITES", "get_suite", "SCENES"]

SEED = 1
DEM_SEED = 11
#: seeds of the repeated DEM scene runs of ``full`` (per engine)
DEM_SEEDS = (11, 12, 13)
#: the DEM insertion protocol of runs that do not name one (``plugins.DEMSettings.insertion``)
DEFAULT_PROTOCOL = "top"
#: entry gaps (body extents) of the fall-height series
FALL_GAPS = (0.5, 2.0, 10.0, 50.0)

#: the validation scenes: name -> (components, SDBD base length for 10⁴ bodies)
SCENES = {
    "sphere-mono": ([{"shape": "sphere"}], 20.0),
    "sphere-poly20": ([{"shape": "sphere", "size": "uniform:0.2"}], 20.0),
    # 1:2 bidisperse by diameter, equal solid volume of both sizes (8 small per large)
    "sphere-bi12": ([{"shape": "sphere", "diameter": 1.0, "fraction": 8.0},
                     {"shape": "sphere", "diameter": 2.0, "fraction": 1.0}], 24.0),
    "dimer": ([{"shape": "rod:2"}], 24.0),
    "rod-3": ([{"shape": "rod:3"}], 24.0),
    "rod-4": ([{"shape": "rod:4"}], 24.0),
    "spiky-2": ([{"shape": "spiky:2"}], 28.0),
    "cube-2": ([{"shape": "cube:2"}], 28.0),
    "tetrapod": ([{"shape": "tetrapod:2"}], 28.0),
    "agglomerate": ([{"shape": "agglomerate:20:3"}], 32.0),
    "sphere-mono-box": ([{"shape": "sphere"}], 20.0),
}


def _recipe(scene_name, count, base, seed=SEED, container=None, **extra):
    comps, _ = SCENES[scene_name]
    r = {"components": copy.deepcopy(comps), "count": int(count), "base": [float(base), float(base)],
         "container": container or ("box" if scene_name.endswith("-box") else "periodic"), "seed": int(seed)}
    r.update(extra)
    return r


def _size_base(scene_name, count):
    """Base of a bed-size series: the base grows as sqrt(N), so every bed has the height of the
    10⁴-body bed (the bulk region keeps its margins and grows in proportion to N)."""
    return round(SCENES[scene_name][1] * (count / 10_000) ** 0.5, 2)


def _sdbd(scene_name, count, base=None, group="scene", tag=None, seed=SEED, **kw):
    base = base or SCENES[scene_name][1]
    tid = f"sdbd/{scene_name}/n{count}" + (f"-L{base:g}" if tag is None and base != SCENES[scene_name][1] else "") \
        + (f"/{tag}" if tag else "") + (f"/s{seed}" if seed != SEED else "")
    spec = {"id": tid, "engine": "sdbd", "scene_name": scene_name, "group": group,
            "scene": _recipe(scene_name, count, base, seed=seed),
            "measure": {"rdf": True, "profile": True, "verify": kw.pop("verify", True)},
            "params": {"count": count, "base": base, "seed": seed}, "timeout": kw.pop("timeout", 1800)}
    spec.update(kw)
    return spec


def _dem(engine, scene_name, count, base, group="scene", tag="", settings=None, material=None,
         params=None, timeout=1800, expect="ok", checks=None, seed=DEM_SEED):
    rec = _recipe(scene_name, count, base, seed=seed)
    if material:
        rec["material"] = dict(material)
    settings = dict(settings or {})
    spec = {"id": f"{engine}/{scene_name}/n{count}" + (f"/{tag}" if tag else "") + (f"/s{seed}" if seed != DEM_SEED else ""),
            "engine": engine, "scene_name": scene_name, "group": group, "scene": rec, "settings": settings,
            "measure": {"rdf": True, "profile": True}, "timeout": timeout, "expect": expect,
            "params": dict(params or {}, count=count, base=base, seed=seed,
                           protocol=settings.get("insertion", DEFAULT_PROTOCOL))}
    if checks:
        spec["checks"] = checks
    return spec


def _sdbd_matched(scene_name, count, base, group="scene"):
    """SDBD bed on the DEM base and count: finite-size effects are the same on both sides."""
    s = _sdbd(scene_name, count, base=base, group=group, tag=f"dem-matched-L{base:g}", seed=DEM_SEED)
    s["id"] = f"sdbd/{scene_name}/n{count}/dem-matched-L{base:g}"
    s["params"]["matched"] = True
    return s


def _stiffness(engine, scene_name, count, base, exponents, timeout):
    out = []
    for e in exponents:
        E = 10.0 ** e
        out.append(_dem(engine, scene_name, count, base, group="stiffness", tag=f"E1e{e}",
                        material={"youngs_modulus": E}, params={"E": E}, timeout=timeout,
                        checks={"overlap_max": 0.05}))
    return out


def _refusals(engine, scene_name, count, base):
    """Settings that must be refused before anything runs."""
    return [
        _dem(engine, scene_name, count, base, group="refusal", tag="dt0.5T_R",
             settings={"dt_fraction": 0.5}, params={"E": 1e7, "dt_fraction": 0.5}, expect="refused",
             material={"youngs_modulus": 1e7}),
        _dem(engine, scene_name, count, base, group="refusal", tag="E1e10-dt0.29-fall",
             settings={"dt_fraction": 0.29, "min_steps_per_contact": 40.0, "insert_velocity": 5.0},
             params={"E": 1e10, "dt_fraction": 0.29, "min_steps_per_contact": 40.0, "insert_velocity": 5.0},
             material={"youngs_modulus": 1e10}, expect="refused"),
    ]


def _sweep(engine, scene_name, count, base, frictions, rollings, insertions, timeout):
    """DEM toward the SDBD limit: friction, rolling resistance, insertion mode."""
    out = []
    for mu in frictions:
        for mur in rollings:
            for ins in insertions:
                tag = f"mu{mu:g}-mur{mur:g}-{ins}"
                settings = {"insertion": ins}
                if ins == "rain":
                    settings["rain_rate"] = float(count) / 1.0   # one body every ~1/N s: one at a time
                out.append(_dem(engine, scene_name, count, base, group="sweep", tag=tag, settings=settings,
                                material={"friction": mu, "rolling_friction": mur},
                                params={"friction": mu, "rolling_friction": mur, "insertion": ins},
                                timeout=timeout))
    return out


def _fall_series(engine, scene_name, count, base, gaps, timeout):
    """phi against fall height: insertion "top" at growing entry gaps (body extents), and the
    batch pour (10-extent clouds above the bed top)."""
    out = []
    for gap in gaps:
        out.append(_dem(engine, scene_name, count, base, group="fall", tag=f"top-gap{gap:g}",
                        settings={"insertion": "top", "entry_gap": gap}, params={"entry_gap": gap, "E": 1e7},
                        timeout=timeout))
    out.append(_dem(engine, scene_name, count, base, group="fall", tag="batch", settings={"insertion": "batch"},
                    params={"entry_gap": 1.0, "E": 1e7}, timeout=timeout))
    return out


def _extremes(full: bool):
    ex = []

    def add(spec, name, checks, **measure):
        spec["group"] = "extreme"
        spec["params"]["case"] = name
        spec["checks"] = checks
        spec["measure"].update(measure)
        ex.append(spec)

    # size ratio 1:50: spheres of diameter 0.1 and 5 (a few large ones, ~10 in quick, ~30 in
    # full, among many small ones: equal solid volume would need 125 000 small per large)
    # (the small and the large spheres are searched on grid levels of their own size; with one
    # level sized by the large spheres this case cost O(N^2): 297 s for the full size, now ~2 s)
    n_small = 100_000 if full else 5_000
    base = 12.0 if full else 6.0
    frac = 1e-4 if full else 1e-3
    rec = {"components": [{"shape": "sphere", "diameter": 0.1, "fraction": 1.0 - frac},
                          {"shape": "sphere", "diameter": 5.0, "fraction": frac}],
           "count": n_small, "base": [base, base], "container": "periodic", "seed": SEED}
    add({"id": f"sdbd/extreme/ratio1:50/n{n_small}", "engine": "sdbd", "scene_name": "extreme",
         "scene": rec, "measure": {"rdf": False, "profile": True, "verify": True},
         "params": {"count": n_small}, "timeout": 4 * 3600 if full else 600}, "size ratio 1:50",
        {"verify": True, "counters": True})
    # rods of aspect ratio 50 (50 touching spheres)
    n_rod = 2000 if full else 200
    rec = {"components": [{"shape": "rod:50"}], "count": n_rod, "base": [60.0, 60.0], "container": "periodic",
           "seed": SEED}
    add({"id": f"sdbd/extreme/rod50/n{n_rod}", "engine": "sdbd", "scene_name": "extreme", "scene": rec,
         "measure": {"rdf": False, "profile": True, "verify": True}, "params": {"count": n_rod},
         "timeout": 3600}, "rods of aspect ratio 50", {"verify": True, "counters": True})
    # agglomerates of 2 000 spheres
    n_agg = 200 if full else 20
    rec = {"components": [{"shape": "agglomerate:2000:5"}], "count": n_agg, "base": [40.0, 40.0],
           "container": "periodic", "seed": SEED}
    add({"id": f"sdbd/extreme/agglomerate2000/n{n_agg}", "engine": "sdbd", "scene_name": "extreme",
         "scene": rec, "measure": {"rdf": False, "profile": True, "verify": True}, "params": {"count": n_agg},
         "timeout": 3600}, "agglomerates of 2 000 spheres", {"verify": True, "counters": True})
    # exactly equal radii on a flat floor: the bulk must still give Z = 6 and phi = 0.581
    n_eq = 100_000 if full else 20_000
    rec = {"components": [{"shape": "sphere"}], "count": n_eq, "base": [30.0, 30.0], "container": "periodic",
           "seed": SEED + 1}
    add({"id": f"sdbd/extreme/equal-radii-flat-floor/n{n_eq}", "engine": "sdbd", "scene_name": "extreme",
         "scene": rec, "measure": {"rdf": False, "profile": True, "verify": True}, "params": {"count": n_eq},
         "timeout": 3600}, "exactly equal radii on a flat floor",
        {"verify": True, "counters": True, "phi_bulk": [0.579, 0.583], "z_sphere": [6.0, 0.02]})
    # tall bed: 10⁷ spheres (full) on a 20 × 20 base, ~ 15 000 diameters high
    n_tall = 10_000_000 if full else 200_000
    rec = {"components": [{"shape": "sphere"}], "count": n_tall, "base": [20.0, 20.0], "container": "periodic",
           "seed": SEED + 2}
    add({"id": f"sdbd/extreme/tall-bed/n{n_tall}", "engine": "sdbd", "scene_name": "extreme", "scene": rec,
         "measure": {"rdf": False, "profile": True, "verify": not full, "profile_bin": 1.0},
         "params": {"count": n_tall}, "timeout": 4 * 3600}, f"tall bed of {n_tall:.0e} spheres",
        {"counters": True, "phi_bulk": [0.579, 0.583], "z_sphere": [6.0, 0.02], "profile_flat": 0.003,
         **({} if full else {"verify": True})})
    return ex


def _drops(scene_names, orientations=("end-on", "flat", "random:1"), speed=1.0):
    """Drop tests (group "drop"): every template of each scene, both engines, one body onto the
    floor at ``speed`` m/s without gravity (plugins.drop); a sphere is dropped once (its
    orientation does not matter)."""
    out = []
    for name in scene_names:
        for ci, comp in enumerate(SCENES[name][0]):
            sphere = comp["shape"] == "sphere"
            for o in (orientations[:1] if sphere else orientations):
                for engine in ("liggghts", "yade"):
                    tag = f"c{ci}/" if len(SCENES[name][0]) > 1 else ""
                    out.append({"id": f"drop/{engine}/{name}/{tag}{o}", "engine": engine, "scene_name": name,
                                "group": "drop", "scene": _recipe(name, 1, SCENES[name][1]), "settings": {},
                                "params": {"orientation": o, "speed": speed, "component": ci}, "timeout": 600})
    return out


#: relaxations: scene -> (count, base), the DEM beds of the sweep / scene runs they are compared with
RELAX_BEDS = {"sphere-mono": (500, 6.0), "rod-3": (250, 7.0), "spiky-2": (300, 12.0)}


def _relaxations(scene_names, frictions, rollings, engines=("liggghts", "yade"), timeout=3600):
    """The SDBD bed of each scene (count and base of :data:`RELAX_BEDS`, the DEM seed: the bed of the
    matched SDBD task) as the starting state of a DEM run (group "relax", plugins.relax), at each
    friction and rolling friction, in both engines."""
    out = []
    for name in scene_names:
        n, base = RELAX_BEDS[name]
        for mu in frictions:
            for mur in rollings:
                for engine in engines:
                    rec = _recipe(name, n, base, seed=DEM_SEED)
                    rec["material"] = {"friction": mu, "rolling_friction": mur}
                    out.append({"id": f"relax/{engine}/{name}/n{n}/mu{mu:g}-mur{mur:g}", "engine": engine,
                                "scene_name": name, "group": "relax", "scene": rec, "settings": {},
                                "measure": {"rdf": False, "profile": False}, "timeout": timeout,
                                "params": {"count": n, "base": base, "seed": DEM_SEED, "friction": mu,
                                           "rolling_friction": mur, "protocol": "start"}})
    return out


def quick():
    tasks = []
    for name in SCENES:
        tasks.append(_sdbd(name, 10_000))
    for name in ("sphere-mono", "rod-3"):
        for n in (1000, 3000, 30_000):
            tasks.append(_sdbd(name, n, base=_size_base(name, n), group="size", verify=False))
        for s in (2, 3):
            tasks.append(_sdbd(name, 10_000, group="size", seed=s, verify=False))
    # DEM: a few hundred bodies on a 6 d periodic base, both engines, with SDBD on the same base
    # (rod-3 by the batch protocol: "top" enters 2 rods per round on this base, 5 s of simulated
    # time, beyond the time of this suite; full has both)
    dem = {"sphere-mono": (500, 6.0, None), "rod-3": (250, 7.0, {"insertion": "batch"})}
    for name, (n, base, settings) in dem.items():
        tasks.append(_sdbd_matched(name, n, base))
        for engine in ("liggghts", "yade"):
            tasks.append(_dem(engine, name, n, base, params={"E": 1e7}, timeout=900,
                              checks={"overlap_max": 0.05}, settings=settings))
    tasks += _stiffness("liggghts", "sphere-mono", 500, 6.0, (6, 8), timeout=900)
    tasks += _refusals("liggghts", "sphere-mono", 500, 6.0)
    tasks += _refusals("yade", "sphere-mono", 500, 6.0)
    tasks += _sweep("liggghts", "sphere-mono", 500, 6.0, (1.0,), (0.0, 0.3), ("batch", "rain"), timeout=900)
    tasks += _extremes(full=False)
    tasks += _drops(("sphere-mono", "dimer", "rod-3"))
    tasks += _relaxations(("rod-3",), (0.5,), (0.0,), timeout=900)
    return tasks


def medium():
    tasks = quick()
    ids = {t["id"] for t in tasks}
    more = []
    more += _stiffness("liggghts", "sphere-mono", 500, 6.0, (9, 10), timeout=3600)
    more += _stiffness("liggghts", "rod-3", 250, 7.0, (6, 8), timeout=3600)
    more += _stiffness("yade", "sphere-mono", 500, 6.0, (6, 8), timeout=3600)
    more += _sweep("liggghts", "rod-3", 250, 7.0, (0.5, 1.0), (0.0, 0.3), ("batch", "rain"), timeout=3600)
    more += _sweep("yade", "sphere-mono", 500, 6.0, (1.0,), (0.0,), ("batch", "rain"), timeout=3600)
    for name, n, base in (("sphere-mono", 2000, 10.0), ("rod-3", 1000, 11.0)):
        more.append(_sdbd_matched(name, n, base))
        more.append(_dem("liggghts", name, n, base, params={"E": 1e7}, timeout=3600,
                         checks={"overlap_max": 0.05}))
    return tasks + [t for t in more if t["id"] not in ids]


def full():
    tasks = []
    for name in SCENES:
        for n in (1000, 3000, 10_000, 30_000, 100_000):
            tasks.append(_sdbd(name, n, base=_size_base(name, n), group="scene" if n == 10_000 else "size",
                               verify=n <= 30_000))
        for s in (2, 3, 4):
            tasks.append(_sdbd(name, 10_000, group="size", seed=s, verify=False))
    # DEM: every scene at the largest size a few-hour budget allows on 2 cores (cost ∝ spheres ×
    # steps; LIGGGHTS ~5·10⁶ sphere-steps/s, YADE ~1.5·10⁶), with matched SDBD beds
    dem_sizes = {"sphere-mono": (2000, 10.0), "sphere-poly20": (2000, 10.0), "sphere-bi12": (1500, 12.0),
                 "dimer": (1000, 10.0), "rod-3": (1000, 11.0), "rod-4": (800, 11.0), "spiky-2": (300, 12.0),
                 "cube-2": (300, 12.0), "tetrapod": (300, 12.0), "agglomerate": (150, 14.0),
                 "sphere-mono-box": (2000, 10.0)}
    # the 1:2 mixture is inserted at half the usual density: at 0.2 LIGGGHTS could place only
    # 1456 of the 1500 bodies in its insertion region (both engines get the same setting)
    sparse = {"sphere-bi12": {"insert_fraction": 0.1}}
    for name, (n, base) in dem_sizes.items():
        tasks.append(_sdbd_matched(name, n, base))
        for engine in ("liggghts", "yade"):
            for seed in DEM_SEEDS:   # a chaotic pour: the scene table combines the seeds
                tasks.append(_dem(engine, name, n, base, params={"E": 1e7}, timeout=4 * 3600,
                                  checks={"overlap_max": 0.05}, settings=sparse.get(name), seed=seed))
    # impact energy: the same beds entering at growing gaps above the bed top, and the batch pour
    for name, n, base in (("sphere-mono", 500, 6.0), ("rod-3", 250, 7.0)):
        for engine in ("liggghts", "yade"):
            tasks += _fall_series(engine, name, n, base, FALL_GAPS, timeout=4 * 3600)
    # DEM statistical error against bed size (and wall time)
    for name, sizes in (("sphere-mono", ((500, 6.0), (1000, 8.0), (4000, 14.0))),
                        ("rod-3", ((250, 7.0), (500, 8.0), (2000, 14.0)))):
        for n, base in sizes:
            for engine in ("liggghts", "yade"):
                tasks.append(_dem(engine, name, n, base, group="size", params={"E": 1e7}, timeout=4 * 3600))
    for engine in ("liggghts", "yade"):
        tasks += _stiffness(engine, "sphere-mono", 500, 6.0, (6, 7, 8, 9, 10), timeout=6 * 3600)
        tasks += _stiffness(engine, "rod-3", 250, 7.0, (6, 7, 8, 9, 10), timeout=6 * 3600)
        tasks += _refusals(engine, "sphere-mono", 500, 6.0)
    # the DEM-toward-SDBD sweep: LIGGGHTS in full, YADE (about 3x the cost) at the key settings:
    # the friction series without rolling resistance and one rolling-resistance point
    for name, n, base in (("sphere-mono", 500, 6.0), ("rod-3", 250, 7.0)):
        tasks += _sweep("liggghts", name, n, base, (0.1, 0.5, 1.0, 2.0, 10.0), (0.0,), ("top",), timeout=4 * 3600)
        tasks += _sweep("liggghts", name, n, base, (1.0,), (0.1, 0.3, 1.0), ("top",), timeout=4 * 3600)
        tasks += _sweep("liggghts", name, n, base, (0.5, 1.0), (0.0, 0.3), ("batch", "rain"), timeout=4 * 3600)
        tasks += _sweep("yade", name, n, base, (0.1, 0.5, 2.0, 10.0), (0.0,), ("top",), timeout=4 * 3600)
        tasks += _sweep("yade", name, n, base, (1.0,), (0.3,), ("top",), timeout=4 * 3600)
    for name, n, base in (("sphere-mono", 500, 6.0), ("rod-3", 250, 7.0)):
        tasks.append(_sdbd_matched(name, n, base))
    tasks += _extremes(full=True)
    tasks += _drops(tuple(SCENES))
    # SDBD beds as DEM starting states: toward the high-friction limit, with and without rolling resistance
    tasks += _relaxations(tuple(RELAX_BEDS), (0.5, 1.0, 10.0), (0.0, 0.3))
    seen, out = set(), []
    for t in tasks:
        if t["id"] not in seen:
            seen.add(t["id"])
            out.append(t)
    return out


def tiny():
    """Two SDBD tasks for the tests (seconds)."""
    return [_sdbd("sphere-mono", 600, base=6.0, verify=False), _sdbd("rod-3", 300, base=7.0, verify=False)]


SUITES = {"quick": quick, "medium": medium, "full": full, "tiny": tiny}


def get_suite(name: str) -> list[dict]:
    if name not in SUITES:
        raise ValueError(f"unknown suite {name!r}; known: {', '.join(SUITES)}")
    tasks = SUITES[name]()
    ids = [t["id"] for t in tasks]
    dup = {i for i in ids if ids.count(i) > 1}
    if dup:  # pragma: no cover - a suite definition error
        raise ValueError(f"suite {name!r} has duplicate task ids: {sorted(dup)}")
    return tasks
