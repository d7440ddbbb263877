"""The insertion protocol of the DEM settling runs: rounds entering a fixed gap above the bed top.

Geometry of the plan (no engine needed): the fall height in body extents is the same for every
shape and every count.  With the real programs (a few dozen rod-3 bodies): every round enters
``entry_gap`` above the bed top measured just before it, with the entry speed, read back from
the LIGGGHTS log (``SDBD_ROUND`` lines of the deck) and YADE's ``result.json``.
"""
from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import plugins
from plugins import DEMSettings
from plugins.dem import GRAVITY, entry_rounds, insertion_plan, species_plan, time_step
from sdbd.scene import Scene
from sdbd.templates import parse_shape

N_BODIES = 40
BASE = 6.0


def _scene(shape="rod:3", n=N_BODIES, base=BASE):
    return Scene.periodic_box(parse_shape(shape), n, base=(base, base), seed=7)


def _plan(scene, settings):
    species, body_species, _ = species_plan(scene, settings)
    return insertion_plan(scene, settings, species), species, body_species


@pytest.mark.parametrize("mode, layer", [("top", 1.0), ("batch", 10.0)])
def test_fall_height_in_body_extents_does_not_depend_on_shape_or_count(mode, layer):
    s = DEMSettings(insertion=mode, entry_gap=2.0)
    for shape, n, base in (("sphere", 200, 6.0), ("sphere", 2000, 6.0), ("rod:3", 250, 7.0), ("rod:4", 800, 11.0)):
        plan, species, _ = _plan(_scene(shape, n, base), s)
        extent = 2.0 * max(sp.bounding_radius for sp in species)
        assert plan.extent == pytest.approx(extent)
        assert plan.entry_gap / extent == pytest.approx(2.0)
        assert plan.entry_layer / extent == pytest.approx(layer)
        # largest fall of a body: from the top of the layer to one extent below the bed top
        assert plan.fall_height / extent == pytest.approx(2.0 + layer + 2.0)


def test_rounds_cover_every_body_once_in_order():
    scene = _scene()
    plan, _, body_species = _plan(scene, DEMSettings())
    rounds = entry_rounds(plan, len(body_species))
    assert len(rounds) == plan.n_rounds
    assert np.array_equal(np.concatenate(rounds), np.arange(scene.count))
    assert all(len(r) == plan.round_size for r in rounds[:-1])


def test_bad_entry_gap_is_refused():
    with pytest.raises(ValueError, match="entry_gap"):
        DEMSettings(entry_gap=0.0)
    with pytest.raises(ValueError, match="entry_layer"):
        DEMSettings(entry_layer=-1.0)


# ------------------------------------------------------------------------ with the programs
def _liggghts_rounds(wd):
    rows = []
    for line in (wd / "liggghts.log").read_text().splitlines():
        if line.startswith("SDBD_ROUND"):
            k, top, n, zmin, vz = line.split()[1:6]
            rows.append((int(k), float(top), int(float(n)), float(zmin), float(vz)))
    return rows


def _yade_rounds(wd):
    res = json.loads((wd / "result.json").read_text())
    rows = []
    for k, _t, top, n, zmin, vz, in_region in res["rounds"]:
        assert in_region == 0, f"round {k}: {in_region} spheres of earlier rounds still in the entry region"
        rows.append((int(k), float(top), int(n), float(zmin), float(vz)))
    return rows


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    engines = [e for e in ("liggghts", "yade") if plugins.get_engine(e).available()]
    root = tmp_path_factory.mktemp("protocol")

    def one(engine):
        wd = root / engine
        try:
            return engine, (plugins.deposit_with_engine(engine, _scene(), workdir=wd, timeout=600), wd)
        except Exception as exc:  # reported by the test of that engine
            return engine, exc

    with ThreadPoolExecutor(2) as pool:
        return dict(pool.map(one, engines))


@pytest.mark.dem
@pytest.mark.parametrize("engine", ["liggghts", "yade"])
def test_each_round_enters_the_gap_above_the_bed_top_at_the_entry_speed(runs, engine):
    if not plugins.get_engine(engine).available():
        pytest.skip(plugins.get_engine(engine).unavailable_reason())
    out = runs[engine]
    if isinstance(out, Exception):
        raise out
    packing, wd = out
    scene = _scene()
    settings = DEMSettings()
    plan, species, body_species = _plan(scene, settings)
    L = scene.length_unit
    r = float(species[0].radii()[0]) * L
    dt = time_step(scene, settings, species, plan)["dt"]
    rows = _liggghts_rounds(wd) if engine == "liggghts" else _yade_rounds(wd)
    sizes = [len(idx) for idx in entry_rounds(plan, len(body_species))]
    assert [row[0] for row in rows] == list(range(plan.n_rounds))
    assert [row[2] for row in rows] == [n * species[0].n_spheres for n in sizes]
    gap, layer, extent = plan.entry_gap * L, plan.entry_layer * L, plan.extent * L
    tops = np.array([row[1] for row in rows])
    bottoms = np.array([row[3] for row in rows]) - r     # lowest point of the entering spheres
    # within one step of motion after entering (LIGGGHTS reports after its insertion step)
    slack = 2.0 * (settings.insert_velocity + GRAVITY * dt) * dt
    assert np.all(bottoms - tops >= gap - slack), (bottoms - tops) / extent
    assert np.all(bottoms - tops <= gap + layer + extent + slack), (bottoms - tops) / extent   # the region
    for row in rows:
        assert row[4] == pytest.approx(-settings.insert_velocity, abs=2.0 * GRAVITY * dt + 1e-9)
    # the bed top follows the bed: the floor first, then it grows; the last one measured lies
    # within one body extent of the final bed's top (a slow body high up, e.g. a rod standing on
    # end, may still topple after it was measured)
    assert tops[0] == pytest.approx(plan.base_top * L)
    assert tops[-1] > tops[1]
    final_top = float(np.max(packing.sphere_centers[:, 2] + packing.sphere_radii)) * L
    assert abs(tops[-1] - final_top) <= extent
    assert packing.n_bodies == scene.count


@pytest.mark.dem
def test_both_engines_enter_the_first_round_identically(runs):
    """The first round enters above the bare floor in both programs, so the same entry poses give
    the same lowest entering sphere (within one step of motion)."""
    for engine in ("liggghts", "yade"):
        if not plugins.get_engine(engine).available():
            pytest.skip(plugins.get_engine(engine).unavailable_reason())
        if isinstance(runs[engine], Exception):
            raise runs[engine]
    lig = _liggghts_rounds(runs["liggghts"][1])
    yade = _yade_rounds(runs["yade"][1])
    scene = _scene()
    settings = DEMSettings()
    plan, species, _ = _plan(scene, settings)
    dt = time_step(scene, settings, species, plan)["dt"]
    slack = 2.0 * (settings.insert_velocity + GRAVITY * dt) * dt
    assert lig[0][1] == yade[0][1] == pytest.approx(plan.base_top * scene.length_unit)
    assert lig[0][2] == yade[0][2]
    assert lig[0][3] == pytest.approx(yade[0][3], abs=slack)
