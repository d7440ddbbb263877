"""The DEM parts of the report from given results: seed repeats combined in the scene table,
the fall-height table, P4 worded from the friction sweep, and the suites that feed them."""
from __future__ import annotations

import math

import pytest

from validation.report import render
from validation.report.suites import DEM_SEEDS, FALL_GAPS, get_suite


def _res(engine, scene, group, count=500, params=None, settings=None, phi=0.6, phi_err=0.002, z=5.5, z_err=0.05,
         status="ok"):
    p = dict(params or {}, count=count)
    p.setdefault("seed", 11)
    return {"id": f"{engine}/{scene}/{group}/{sorted(p.items())}", "status": status, "wall_time": 10.0,
            "task": {"engine": engine, "scene_name": scene, "group": group, "scene": {"count": count},
                     "params": p, "settings": dict(settings or {})},
            "metrics": {"phi_bulk": {"value": phi, "err": phi_err}, "z_sphere": {"value": z, "err": z_err}},
            "run": {}, "info": {}, "arrays": {}, "checks": {}, "notes": []}


def _summary(results):
    return {"suite": "test", "generated": "now", "command": "python -m validation report", "machine": {},
            "timing": {"n_tasks": len(results), "n_run": len(results), "n_cached": 0, "scheduler": "none"},
            "status_counts": {"ok": len(results)}, "versions": {}, "seeds": {}}


def test_seed_mean_error_is_the_larger_of_scatter_and_within_bed_error():
    rs = [_res("liggghts", "rod-3", "scene", params={"seed": s}, phi=v, phi_err=0.001)
          for s, v in zip((11, 12, 13), (0.40, 0.41, 0.42))]
    c = render.combine_seeds(rs)
    assert c["seeds"] == [11, 12, 13]
    assert c["metrics"]["phi_bulk"]["value"] == pytest.approx(0.41)
    # scatter 0.01 -> 0.01/sqrt(3) = 0.00577 beats sqrt(3 * 0.001^2)/3 = 0.000577
    assert c["metrics"]["phi_bulk"]["err"] == pytest.approx(0.01 / math.sqrt(3))
    assert c["seed_scatter"]["phi_bulk"] == pytest.approx(0.01)
    same = [_res("liggghts", "rod-3", "scene", params={"seed": s}, phi=0.41, phi_err=0.003) for s in (11, 12, 13)]
    assert render.combine_seeds(same)["metrics"]["phi_bulk"]["err"] == pytest.approx(0.003 / math.sqrt(3))
    # a failed seed is left out and said so
    mixed = rs[:2] + [_res("liggghts", "rod-3", "scene", params={"seed": 13}, status="blowup")]
    c = render.combine_seeds(mixed)
    assert c["seeds"] == [11, 12] and "1 of 3 seeds" in c["notes"][-1]


def test_report_tables_seeds_fall_heights_and_p4(tmp_path):
    results = [_res("sdbd", "sphere-mono", "scene", params={"matched": True}, phi=0.58, z=6.0)]
    for eng in ("liggghts", "yade"):
        for s, v in zip((11, 12, 13), (0.60, 0.61, 0.62)):
            results.append(_res(eng, "sphere-mono", "scene", params={"seed": s}, phi=v))
        for gap, v in zip((0.5, 2.0, 10.0, 50.0), (0.60, 0.61, 0.62, 0.63)):
            results.append(_res(eng, "sphere-mono", "fall", params={"entry_gap": gap, "protocol": "top"},
                                settings={"insertion": "top", "entry_gap": gap}, phi=v))
        results.append(_res(eng, "sphere-mono", "fall", params={"entry_gap": 1.0, "protocol": "batch"},
                            settings={"insertion": "batch"}, phi=0.64))
        for mu, z in ((0.1, 5.71), (0.5, 5.2), (2.0, 4.53)):
            results.append(_res(eng, "sphere-mono", "sweep", z=z,
                                params={"friction": mu, "rolling_friction": 0.0, "insertion": "top"}))
    render.write_report(tmp_path, results, _summary(results))
    text = (tmp_path / "report.md").read_text()
    assert "| sphere-mono | LIGGGHTS (3 seeds) | 500 | 0.6100 ± 0.0058 |" in text
    assert "YADE − LIGGGHTS (N = 500)" in text
    assert "the DEM scene runs seeds 11, 12, 13 (" in text
    assert "| LIGGGHTS | sphere-mono | top | 50 | 51 | 0.6300 ± 0.0020 |" in text
    assert "| YADE | sphere-mono | batch | 1 | 11 | 0.6400 ± 0.0020 |" in text
    assert (tmp_path / "fall.png").exists()
    p4 = text[text.index("**P4"):].split("\n\n")[0]
    assert "5.710 ± 0.050 at μ = 0.1" in p4 and "4.530 ± 0.050 at μ = 2" in p4
    assert "it falls with μ" in p4 and "in 2 of 2 series" in p4
    assert "Z → 4 (d + 1) for infinitely rough ones (μ → ∞)" in p4
    assert "LIGGGHTS sphere-mono (top): from a gap of 0.5 to 50 body extents φ_bulk changes by +0.0300" in text


def test_engine_agreement_is_judged_scene_by_scene(tmp_path):
    results = []
    for scene, yade_phi in (("rod-3", 0.515), ("rod-4", 0.455)):
        results.append(_res("sdbd", scene, "scene", params={"matched": True}, phi=0.4, z=6.0))
        for s in (11, 12, 13):
            results.append(_res("liggghts", scene, "scene", params={"seed": s}, phi=0.515 if scene == "rod-3" else 0.465))
            results.append(_res("yade", scene, "scene", params={"seed": s}, phi=yade_phi))
    render.write_report(tmp_path, results, _summary(results))
    text = (tmp_path / "report.md").read_text()
    para = text[text.index("**The two DEM engines.**"):].split("\n\n")[0]
    # rod-4: -0.010 against a combined error of sqrt(2) * 0.002 / sqrt(3) = 0.00163: -6.1 sigma
    assert "rod-3 (N = 500, 3 / 3 seeds) +0.0000" in para
    assert "rod-4 (N = 500, 3 / 3 seeds) -0.0100 ± 0.0016 (-6.1σ)" in para
    assert "Beyond 2.5σ: rod-4." in para and "looser bed in 1 of 2" in para
    assert "largest difference is rod-4's, -0.0100" in para


def test_full_suite_has_seed_repeats_fall_series_and_yade_sweep():
    tasks = get_suite("full")
    scene_runs = {}
    for t in tasks:
        if t["engine"] != "sdbd" and t["group"] == "scene":
            scene_runs.setdefault((t["engine"], t["scene_name"]), []).append(t["params"]["seed"])
            assert t["scene"]["seed"] == t["params"]["seed"]
    assert scene_runs and all(sorted(s) == list(DEM_SEEDS) for s in scene_runs.values())
    assert len(DEM_SEEDS) >= 3
    for eng in ("liggghts", "yade"):
        for sc in ("sphere-mono", "rod-3"):
            fall = [t for t in tasks if t["group"] == "fall" and t["engine"] == eng and t["scene_name"] == sc]
            gaps = sorted(t["settings"]["entry_gap"] for t in fall if t["settings"]["insertion"] == "top")
            assert gaps == sorted(FALL_GAPS)
            assert any(t["settings"]["insertion"] == "batch" for t in fall)
    yade_sweep = [t for t in tasks if t["group"] == "sweep" and t["engine"] == "yade"]
    assert {t["scene_name"] for t in yade_sweep} == {"sphere-mono", "rod-3"}
    assert len({t["params"]["friction"] for t in yade_sweep}) >= 3


def test_quick_suite_dem_tasks_record_seed_and_protocol():
    for t in get_suite("quick"):
        if t["engine"] in ("liggghts", "yade") and t["group"] != "drop":   # drop tests settle nothing
            assert t["params"]["seed"] == t["scene"]["seed"]
            # a relaxation enters nothing: it starts from the SDBD bed's poses
            assert (t["group"] == "relax") == (t["params"]["protocol"] == "start")
            assert t["params"]["protocol"] in ("top", "batch", "rain", "start")


def test_relax_tasks_follow_the_summary_contract():
    full = [t for t in get_suite("full") if t["group"] == "relax"]
    assert {t["scene_name"] for t in full} >= {"sphere-mono", "rod-3", "spiky-2"}
    assert {t["engine"] for t in full} == {"liggghts", "yade"}
    assert {t["params"]["friction"] for t in full} >= {0.5, 1.0} and max(t["params"]["friction"] for t in full) >= 5
    assert {t["params"]["rolling_friction"] for t in full} >= {0.0, 0.3}
    for t in full:
        assert t["scene"]["material"]["friction"] == t["params"]["friction"]
        assert t["scene"]["material"]["rolling_friction"] == t["params"]["rolling_friction"]


def _relax_res(engine, scene, mu, mur, wall=5.0):
    r = {"id": f"relax/{engine}/{scene}/n500/mu{mu:g}-mur{mur:g}", "status": "ok", "wall_time": wall,
         "task": {"engine": engine, "scene_name": scene, "group": "relax",
                  "scene": {"count": 500, "material": {"friction": mu, "rolling_friction": mur}},
                  "params": {"count": 500, "base": 6.0, "seed": 11, "friction": mu, "rolling_friction": mur,
                             "protocol": "start"}, "settings": {}},
         "metrics": {"phi_start": {"value": 0.58, "err": 0.003}, "phi_bulk": {"value": 0.595, "err": 0.004},
                     "z_start": {"value": 6.0, "err": 0.0}, "z_sphere": {"value": 5.1, "err": 0.05},
                     "displacement_mean": {"value": 0.12, "err": None},
                     "displacement_max": {"value": 0.9, "err": None}, "moved_fraction": {"value": 0.4, "err": None}},
         "run": {}, "info": {}, "arrays": {}, "checks": {}, "notes": []}
    return r


def test_relax_table_pairs_each_relaxation_with_its_pour():
    pour = _res("liggghts", "sphere-mono", "sweep", params={"base": 6.0, "friction": 1.0, "rolling_friction": 0.0,
                                                            "protocol": "top"})
    pour["task"]["scene"]["material"] = {"friction": 1.0, "rolling_friction": 0.0}
    pour["wall_time"] = 123.0
    batch = _res("liggghts", "sphere-mono", "sweep", params={"base": 6.0, "friction": 1.0, "protocol": "batch"})
    batch["task"]["scene"]["material"] = {"friction": 1.0}
    batch["wall_time"] = 7.0
    rows = render._relax_section([_relax_res("liggghts", "sphere-mono", 1.0, 0.0),
                                  _relax_res("liggghts", "sphere-mono", 10.0, 0.0), pour, batch])
    text = "\n".join(rows)
    mu1 = next(ln for ln in rows if ln.startswith("| sphere-mono | 1 |"))
    mu10 = next(ln for ln in rows if ln.startswith("| sphere-mono | 10 |"))
    assert "5.00 s / 123 s" in mu1           # the "top" pour at the same friction, not the batch one
    assert mu10.endswith("5.00 s / – |")     # no pour at mu = 10 in these results
    assert "0.5800 ± 0.0030 → 0.5950 ± 0.0040" in mu1 and "0.120 / 0.900" in mu1 and "40 %" in mu1
    assert "SDBD beds as DEM starting states" in text
