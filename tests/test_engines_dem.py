"""LIGGGHTS and YADE settling runs of small scenes, with the real programs.

Spheres, dimers and rod-3 in a periodic box and in a walled box, in both engines: the run
settles, bodies stay rigid, overlaps stay below the bound, φ_bulk and Z are measured by
``validation``.  Plus: blow-ups and lost bodies are reported, truncated/corrupted output is a
clear error, timeouts and the programs' own errors are surfaced.

All runs of the module are started once, two at a time (one per core), by the ``runs`` fixture.
"""
from __future__ import annotations

import json
import shutil
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import plugins
import validation
from plugins import BlowUp, DEMSettings, RunFailed
from plugins.liggghts import DumpError
from plugins.yade import ResultFileError
from sdbd.packing import Packing
from sdbd.scene import Scene
from sdbd.templates import parse_shape

pytestmark = pytest.mark.dem

ENGINES = ("liggghts", "yade")
SHAPES = {"sphere": 250, "rod:2": 150, "rod:3": 100}
CONTAINERS = ("periodic", "box")
BASE = 6.0
TIMEOUT = 300


def _available(name):
    return plugins.get_engine(name).available()


def _skip_unless(name):
    if not _available(name):
        pytest.skip(plugins.get_engine(name).unavailable_reason())


def scene_for(shape, container, n=None, **kw):
    mk = Scene.periodic_box if container == "periodic" else Scene.walled_box
    return mk(parse_shape(shape), SHAPES.get(shape, 100) if n is None else n, base=(BASE, BASE), seed=7, **kw)


def rough_floor_scene():
    """No wall at all: the bed rests on a square lattice of fixed unit spheres (a random
    ``rough_floor`` has holes a unit sphere falls through, which both engines report as lost)."""
    g = np.arange(int(BASE)) + 0.5
    x, y = np.meshgrid(g, g)
    fc = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 0.5)])
    return Scene.periodic_box(parse_shape("sphere"), 200, base=(BASE, BASE), floor=False, fixed_centers=fc,
                              fixed_radii=np.full(len(fc), 0.5), seed=5)


CASES = [(e, s, c) for e in ENGINES for s in SHAPES for c in CONTAINERS]
#: spheres enter by the default protocol ("top"); rods in 30-extent batches, which need fewer
#: rounds in the 6 x 6 box (rounds of "top" with rods: tests/test_dem_protocol.py)
CASE_SETTINGS = {s: DEMSettings() if s == "sphere" else DEMSettings(insertion="batch", entry_layer=30.0)
                 for s in SHAPES}
EXTRA = {
    ("liggghts", "rough-floor"): (rough_floor_scene, DEMSettings()),
    ("yade", "rough-floor"): (rough_floor_scene, DEMSettings()),
    ("liggghts", "rain"): (lambda: scene_for("rod:2", "periodic", 80), DEMSettings(insertion="rain", rain_rate=400.0)),
    ("yade", "rain"): (lambda: scene_for("rod:2", "periodic", 80), DEMSettings(insertion="rain", rain_rate=400.0)),
    ("yade", "unbalanced"): (lambda: scene_for("sphere", "periodic", 200),
                             DEMSettings(end_criterion="unbalanced", settle_unbalanced=0.01)),
}


class _Runs:
    """Start every run at first use, two at a time; results are packings or exceptions."""

    def __init__(self, root: Path):
        self.root = root
        self.lock = threading.Lock()
        self.futures = None
        self.progress = {}

    def _job(self, key, scene, settings):
        eng = plugins.get_engine(key[0])
        wd = self.root / "-".join(str(k).replace(":", "_") for k in key)
        reports = self.progress.setdefault(key, [])
        try:
            p = eng.deposit(scene, workdir=wd, settings=settings, timeout=TIMEOUT, progress=reports.append)
            return p, wd
        except Exception as exc:  # reported by the test that asks
            return exc, wd

    def start(self):
        with self.lock:
            if self.futures is not None:
                return
            ex = ThreadPoolExecutor(max_workers=2)
            self.futures = {}
            for e, s, c in CASES:
                if _available(e):
                    self.futures[(e, s, c)] = ex.submit(self._job, (e, s, c), scene_for(s, c), CASE_SETTINGS[s])
            for key, (mk, st) in EXTRA.items():
                if _available(key[0]):
                    self.futures[key] = ex.submit(self._job, key, mk(), st)
            ex.shutdown(wait=False)

    def get(self, key):
        _skip_unless(key[0])
        self.start()
        res, wd = self.futures[key].result()
        if isinstance(res, Exception):
            raise AssertionError(f"run {key} failed: {type(res).__name__}: {res}") from res
        return res, wd


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return _Runs(tmp_path_factory.mktemp("dem-runs"))


# ---------------------------------------------------------------------------- helpers
def _template_distances(packing, b):
    t = packing.templates[packing.body_template[b]]
    c = t.centers * packing.body_scale[b]
    iu = np.triu_indices(len(c), 1)
    return np.linalg.norm(c[iu[0]] - c[iu[1]], axis=1), iu


def _max_overlap(packing):
    """Independent brute-force overlap check (relative to the smaller radius)."""
    c, r, b = packing.sphere_centers, packing.sphere_radii, packing.sphere_body
    d = c[:, None, :] - c[None, :, :]
    for ax in (0, 1):
        if packing.periodic[ax]:
            d[..., ax] -= packing.box[ax] * np.round(d[..., ax] / packing.box[ax])
    dist = np.linalg.norm(d, axis=2)
    ov = (r[:, None] + r[None, :] - dist) / np.minimum(r[:, None], r[None, :])
    ov[b[:, None] == b[None, :]] = -np.inf
    worst = float(ov.max()) if len(c) > 1 else 0.0
    for w in packing.walls:
        worst = max(worst, float(np.max((r - (c @ w[:3] - w[3])) / r)))
    if len(packing.fixed_radii):
        fd = np.linalg.norm(c[:, None, :] - packing.fixed_centers[None, :, :], axis=2)
        worst = max(worst, float(np.max((r[:, None] + packing.fixed_radii[None, :] - fd)
                                        / np.minimum(r[:, None], packing.fixed_radii[None, :]))))
    return worst


# ------------------------------------------------------------------------------- runs
@pytest.mark.parametrize("case", CASES, ids=["-".join(c) for c in CASES])
def test_run_settles_rigid_without_large_overlaps(runs, case):
    packing, wd = runs.get(case)
    engine, shape, container = case
    n = SHAPES[shape]
    assert packing.engine == engine and packing.n_bodies == n
    assert packing.n_spheres == n * parse_shape(shape).n_spheres
    run = json.loads((wd / "run.json").read_text())
    assert run["status"] == "settled" and run["settled"]
    assert run["end_criterion"]["kind"] == "ke"
    last = run["ke_history"][-1]
    assert last[3] < run["end_criterion"]["threshold_ratio"] or last[5] <= run["end_criterion"]["moving_fraction"]
    # deck and log kept in the work directory
    assert Path(run["log_path"]).exists()
    assert (wd / ("deck.in" if engine == "liggghts" else "script.py")).exists()
    # rigid: every intra-body distance as in the template, to 1e-6
    off = packing.body_offsets
    worst = 0.0
    for b in range(packing.n_bodies):
        cc = packing.sphere_centers[off[b]:off[b + 1]]
        if len(cc) < 2:
            continue
        d0, iu = _template_distances(packing, b)
        d = np.linalg.norm(cc[iu[0]] - cc[iu[1]], axis=1)
        worst = max(worst, float(np.max(np.abs(d - d0) / d0)))
    assert worst < 1e-6
    # overlaps below the engine's bound (checked independently of the reader)
    bound = packing.meta["readback"]["overlap"]["bound"]
    assert _max_overlap(packing) < bound
    assert packing.meta["readback"]["overlap"]["max"] == pytest.approx(_max_overlap(packing), rel=1e-9, abs=1e-12)
    # centres of mass wrapped into the periodic cell, inside the walls otherwise
    assert np.all(packing.body_com[:, :2] >= 0) and np.all(packing.body_com[:, :2] <= BASE)


# Bulk φ and body coordination of these 6 x 6 beds (margin 1 d), measured with both engines in
# both containers (DEMSettings() defaults, friction 0.5): spheres φ 0.576-0.591 (standard errors
# up to 0.010), Z 4.58-4.95; rod:2 φ 0.565-0.578 (up to 0.018), Z 6.43-6.90 (up to 0.19);
# rod:3 φ 0.494-0.526 (up to 0.023), Z 6.09-7.09 (up to 0.61). The windows are the measured
# range widened by about two of the largest standard errors; spheres stay inside the frictional
# random packings (random loose ~0.55 to random close 0.64; 4 < Z < 6 between the frictional and
# the frictionless isostatic limits).
PHI_WINDOW = {"sphere": (0.55, 0.62), "rod:2": (0.53, 0.61), "rod:3": (0.45, 0.57)}
Z_BODY_WINDOW = {"sphere": (4.3, 5.4), "rod:2": (6.0, 7.4), "rod:3": (5.0, 8.0)}


@pytest.mark.parametrize("case", CASES, ids=["-".join(c) for c in CASES])
def test_phi_and_z_measured_by_validation(runs, case, tmp_path):
    packing, _ = runs.get(case)
    m = validation.measure(packing, margin=1.0)
    phi, z = m["phi_bulk"], m["z_body"]
    shape = case[1]
    lo, hi = PHI_WINDOW[shape]
    assert lo < phi < hi, phi
    lo, hi = Z_BODY_WINDOW[shape]
    assert lo < z < hi, z
    # the same through the .npz file every engine writes
    p = tmp_path / "bed.npz"
    packing.save(p)
    again = Packing.load(p)
    assert again.engine == packing.engine and again.n_bodies == packing.n_bodies
    assert np.array_equal(again.sphere_centers, packing.sphere_centers)
    assert validation.measure(str(p), margin=1.0)["phi_bulk"] == pytest.approx(phi, rel=1e-12)
    print(f"\n{case}: phi_bulk = {phi:.4f}, Z_body = {z:.3f}, Z_sphere = {m['z_sphere']:.3f}")


@pytest.mark.parametrize("engine", ENGINES)
def test_scene_without_walls_on_a_rough_floor(runs, engine):
    packing, wd = runs.get((engine, "rough-floor"))
    assert len(packing.walls) == 0 and len(packing.fixed_radii) > 0
    if engine == "liggghts":
        assert "wall/gran" not in (wd / "deck.in").read_text()
    else:
        assert "utils.box" not in (wd / "script.py").read_text()
    assert _max_overlap(packing) < 0.05
    # nothing fell through the fixed spheres
    assert packing.body_com[:, 2].min() > packing.fixed_centers[:, 2].min()


@pytest.mark.parametrize("engine", ENGINES)
def test_rain_insertion_settles(runs, engine):
    packing, wd = runs.get((engine, "rain"))
    run = json.loads((wd / "run.json").read_text())
    assert run["settled"] and packing.n_bodies == 80
    bodies = [h[4] for h in run["ke_history"]]
    assert bodies[0] < 80 and bodies[-1] == 80     # one body at a time
    assert _max_overlap(packing) < 0.05


def test_yade_unbalanced_force_criterion(runs):
    packing, wd = runs.get(("yade", "unbalanced"))
    run = json.loads((wd / "run.json").read_text())
    assert run["end_criterion"]["kind"] == "unbalanced" and run["settled"]
    assert "unbalanced" in run["message"]
    ub = [u for _, u in run["details"]["unbalanced_history"]]
    assert ub[-1] < 0.01


@pytest.mark.parametrize("engine", ENGINES)
def test_progress_is_reported(runs, engine):
    runs.get((engine, "sphere", "periodic"))
    reports = runs.progress[(engine, "sphere", "periodic")]
    assert len(reports) > 3
    steps = [r.step for r in reports]
    assert steps == sorted(steps)
    assert reports[-1].bodies == SHAPES["sphere"]
    assert reports[-1].ke_ratio < 1e-6 or reports[-1].moving_fraction <= 0.02
    assert max(r.ke_ratio for r in reports) > 1e-2 and max(r.moving_fraction for r in reports) > 0.5


def test_yade_records_mass_property_differences(runs):
    packing, _ = runs.get(("yade", "rod:3", "periodic"))
    mp = packing.meta["mass_properties"]["0"]
    # touching spheres: YADE's own estimate agrees; the exact values are used anyway
    assert abs(mp["yade_mass_rel_diff"]) < 1e-6 and mp["n"] == SHAPES["rod:3"]
    assert mp["com_offset_rel"] < 1e-6


# ------------------------------------------------------------------------- failures
@pytest.mark.parametrize("engine", ENGINES)
def test_energy_blowup_is_detected_and_not_read_back(engine, tmp_path):
    _skip_unless(engine)
    eng = plugins.get_engine(engine)
    sc = scene_for("sphere", "periodic", 60)
    with pytest.raises(BlowUp, match="blew up.*kinetic energy"):
        eng.deposit(sc, workdir=tmp_path, settings=DEMSettings(energy_blowup=1e-4), timeout=TIMEOUT)
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["status"] == "blowup" and not run["settled"]
    with pytest.raises(RunFailed, match="status 'blowup'.*not read back"):
        eng.read(tmp_path, sc)


def test_yade_floor_meets_a_body_periods_away_from_the_cell(tmp_path):
    """Positions in a periodic cell are unwrapped and a wall box meets only the bodies above it:
    a body that has wandered five periods from the cell still lands on the floor (with boxes of
    half-width two periods it fell through and the run was a blow-up)."""
    _skip_unless("yade")
    eng = plugins.get_engine("yade")
    sc = scene_for("sphere", "periodic", 1)
    eng.export(sc, tmp_path, DEMSettings())
    params = json.loads((tmp_path / "params.json").read_text())
    params["body_offset"][0][0] += 5 * params["cell"][0]
    (tmp_path / "params.json").write_text(json.dumps(params))
    eng.run(sc, tmp_path, timeout=TIMEOUT)
    packing = eng.read(tmp_path, sc)
    assert packing.n_bodies == 1 and abs(packing.sphere_centers[0, 2] - 0.5) < 0.01, packing.sphere_centers


def test_not_settled_is_reported(tmp_path):
    _skip_unless("liggghts")
    eng = plugins.get_engine("liggghts")
    sc = scene_for("sphere", "periodic", 60)
    with pytest.raises(RunFailed, match="did not settle within max_time = 0.05 s"):
        eng.deposit(sc, workdir=tmp_path, settings=DEMSettings(max_time=0.05), timeout=TIMEOUT)
    assert "SDBD_NOT_SETTLED" in (tmp_path / "liggghts.log").read_text()


def _copy_run(runs, key, tmp_path):
    _, wd = runs.get(key)
    dst = tmp_path / "copy"
    shutil.copytree(wd, dst)
    return dst


@pytest.mark.parametrize("shape", ["sphere", "rod:2"])
def test_truncated_or_corrupted_dump_is_a_clear_error(runs, shape, tmp_path):
    key = ("liggghts", shape, "periodic")
    wd = _copy_run(runs, key, tmp_path)
    sc = scene_for(shape, "periodic")
    dump = wd / "final.dump"
    good = dump.read_text()
    lines = good.splitlines(keepends=True)
    dump.write_text("".join(lines[:-7]))
    with pytest.raises(DumpError, match="truncated dump: the header announces \\d+ atoms, the file holds \\d+"):
        plugins.get_engine("liggghts").read(wd, sc)
    bad = lines[:]
    bad[20] = bad[20].replace(" ", " x", 1)
    dump.write_text("".join(bad))
    with pytest.raises(DumpError, match="corrupted atom line|fields"):
        plugins.get_engine("liggghts").read(wd, sc)
    dump.write_text("".join(lines[:5]))
    with pytest.raises(DumpError, match="truncated or corrupted dump header"):
        plugins.get_engine("liggghts").read(wd, sc)
    dump.write_text(good + good)
    with pytest.raises(DumpError, match="more than one frame"):
        plugins.get_engine("liggghts").read(wd, sc)
    dump.unlink()
    with pytest.raises(DumpError, match="does not exist"):
        plugins.get_engine("liggghts").read(wd, sc)


def test_lost_bodies_in_the_dump_are_a_blowup(runs, tmp_path):
    wd = _copy_run(runs, ("liggghts", "rod:2", "periodic"), tmp_path)
    sc = scene_for("rod:2", "periodic")
    dump = wd / "final.dump"
    lines = dump.read_text().splitlines(keepends=True)
    head, atoms = lines[:9], lines[9:]
    body_col = head[8].split()[2:].index("id_multisphere")
    keep = [ln for ln in atoms if ln.split()[body_col] != "5"]
    head[3] = f"{len(keep)}\n"
    dump.write_text("".join(head + keep))
    with pytest.raises(BlowUp, match="lost bodies: the scene has 150 bodies, the final state holds 149"):
        plugins.get_engine("liggghts").read(wd, sc)


def test_truncated_yade_result_is_a_clear_error(runs, tmp_path):
    wd = _copy_run(runs, ("yade", "rod:2", "periodic"), tmp_path)
    sc = scene_for("rod:2", "periodic")
    f = wd / "spheres.txt"
    text = f.read_text()
    f.write_text(text[: len(text) - 25])
    with pytest.raises(ResultFileError, match="line \\d+ has \\d+ fields, expected 7|truncated"):
        plugins.get_engine("yade").read(wd, sc)
    f.write_text("\n".join(text.splitlines()[:-4]) + "\n")
    with pytest.raises(ResultFileError, match="spheres, the scene has 300"):
        plugins.get_engine("yade").read(wd, sc)


def test_timeout_kills_the_run(tmp_path):
    _skip_unless("liggghts")
    with pytest.raises(RunFailed, match="timed out after 1 s"):
        plugins.get_engine("liggghts").deposit(scene_for("rod:3", "periodic", 100), workdir=tmp_path, timeout=1.0)


def test_engine_error_text_is_surfaced_verbatim(tmp_path):
    _skip_unless("liggghts")
    eng = plugins.get_engine("liggghts")
    sc = scene_for("sphere", "periodic", 20)
    eng.export(sc, tmp_path)
    deck = tmp_path / "deck.in"
    deck.write_text(deck.read_text().replace("pair_coeff * *", "pair_coeff * *\nbogus_command 1 2"))
    with pytest.raises(RunFailed, match="ERROR: Unknown command: bogus_command 1 2") as err:
        eng.run(sc, tmp_path)
    assert err.value.returncode != 0 and err.value.log_path.exists()


def test_yade_error_text_is_surfaced_verbatim(tmp_path):
    _skip_unless("yade")
    eng = plugins.get_engine("yade")
    sc = scene_for("sphere", "periodic", 20)
    eng.export(sc, tmp_path)
    script = tmp_path / "script.py"
    script.write_text(script.read_text().replace("O.dt = P[\"dt\"]", "O.dt = P[\"dt\"]\nraise RuntimeError('boom 42')"))
    with pytest.raises(RunFailed, match="(?s)Traceback.*RuntimeError: boom 42"):
        eng.run(sc, tmp_path)


# ----------------------------------------------------------------------- mass properties
def test_mass_property_estimates_of_the_programs_are_measured():
    from plugins.massprops import liggghts_montecarlo, yade_clump

    t = parse_shape("rod:3:0.5")            # overlapping spheres
    if _available("liggghts"):
        mc = liggghts_montecarlo(t, ntry=1_000_000)
        assert 0 < abs(mc["mass_rel_diff"]) < 5e-3 and mc["inertia_rel_diff"] < 1e-2
    if _available("yade"):
        summed = yade_clump(t, discretization=0, n_orientations=2)
        assert summed["mass_rel_diff"] == pytest.approx(0.2630, abs=2e-3)   # overlaps counted twice
        grid = yade_clump(t, discretization=30, n_orientations=4)
        assert abs(grid["mass_rel_diff"]) < 2e-2
