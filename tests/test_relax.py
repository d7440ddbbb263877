"""Relaxation: an SDBD bed as the starting state of a LIGGGHTS or YADE run (plugins.relax, ``sdbd relax``)."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import plugins
import sdbd
from plugins.dem import MAX_START_SPECIES, StartState, check_placement
from plugins.liggghts.deck import build_deck
from plugins.relax import body_displacements, relax, relax_scene
from plugins.yade.script import build_script
from sdbd.packing import Packing


@pytest.fixture(scope="module")
def rod_bed():
    scene = sdbd.Scene.periodic_box(sdbd.parse_shape("rod:3"), count=40, base=(5.0, 5.0), seed=3)
    return sdbd.deposit(scene)


def _skip_unless(name):
    if not plugins.get_engine(name).available():
        pytest.skip(plugins.get_engine(name).unavailable_reason())


def test_start_state_reproduces_the_beds_spheres(rod_bed):
    scene = relax_scene(rod_bed)
    st = StartState.from_packing(rod_bed, scene)
    assert len(st.species) == 1 and st.species[0].count == 40
    np.testing.assert_allclose(st.sphere_centers(), rod_bed.sphere_centers, atol=1e-12)


def test_start_state_of_a_mixture_keeps_body_order(tmp_path):
    comps = [sdbd.Component(sdbd.parse_shape("rod:2"), 0.5), sdbd.Component(sdbd.parse_shape("sphere"), 0.5)]
    bed = sdbd.deposit(sdbd.Scene(comps, 60, base=(5.0, 5.0), seed=2))
    st = StartState.from_packing(bed, relax_scene(bed))
    assert sorted(sp.n_spheres for sp in st.species) == [1, 2]
    # the species of each body is its template's
    assert np.array_equal([st.species[s].component for s in st.body_species], bed.body_template)
    np.testing.assert_allclose(st.sphere_centers(), bed.sphere_centers, atol=1e-12)
    st.save(tmp_path / "start.npz")
    st2 = StartState.load(tmp_path / "start.npz", relax_scene(bed))
    assert np.array_equal(st2.body_species, st.body_species) and np.array_equal(st2.quat, st.quat)
    assert [(sp.component, sp.scale, sp.count) for sp in st2.species] == \
        [(sp.component, sp.scale, sp.count) for sp in st.species]


def test_too_many_body_sizes_are_refused():
    comp = sdbd.Component(sdbd.parse_shape("rod:2"), 1.0, sdbd.SizeDistribution.parse("uniform:0.2"))
    bed = sdbd.deposit(sdbd.Scene([comp], MAX_START_SPECIES + 5, base=(6.0, 6.0), seed=1))
    with pytest.raises(plugins.EngineError, match="distinct body sizes"):
        StartState.from_packing(bed, relax_scene(bed))


def test_a_packing_without_its_scene_is_refused(rod_bed):
    bare = Packing(rod_bed.sphere_centers, rod_bed.sphere_radii, rod_bed.sphere_body, rod_bed.body_template,
                   rod_bed.body_com, rod_bed.body_quat, rod_bed.box, rod_bed.periodic, rod_bed.templates)
    with pytest.raises(plugins.EngineError, match="records no scene"):
        relax(bare, "liggghts")


def test_friction_is_replaced_and_checked(rod_bed):
    s = relax_scene(rod_bed, friction=2.0, rolling_friction=0.3)
    assert (s.material.friction, s.material.rolling_friction) == (2.0, 0.3)
    assert relax_scene(rod_bed).material.friction == rod_bed.meta["scene"]["material"]["friction"]
    with pytest.raises(ValueError, match="friction"):
        relax_scene(rod_bed, friction=-1.0)


def test_liggghts_deck_places_every_body_at_its_pose(rod_bed):
    scene = relax_scene(rod_bed)
    st = StartState.from_packing(rod_bed, scene)
    deck, info = build_deck(scene, plugins.DEMSettings(), st)
    lines = [ln for ln in deck.splitlines() if " insert/pack " in ln]
    assert len(lines) == rod_bed.n_bodies
    q = np.array([[float(v) for v in ln.split("orientation constant ")[1].split()[:4]] for ln in lines])
    np.testing.assert_allclose(q, rod_bed.body_quat / np.linalg.norm(rod_bed.body_quat, axis=1)[:, None],
                               atol=1e-15)
    assert "insert/rate/region" not in deck and info["start"]["bodies"] == 40
    assert info["insertion"]["mode"] == "start"


def test_yade_script_moves_its_walls_in_after_the_first_step(rod_bed):
    scene = relax_scene(rod_bed)
    script, d = build_script(scene, plugins.DEMSettings(), StartState.from_packing(rod_bed, scene))
    p = d["params"]
    assert p["v0"] == 0.0 and len(p["body_pos"]) == 40
    np.testing.assert_allclose(np.array(p["body_pos"]) / scene.length_unit, rod_bed.body_com, atol=1e-12)
    assert script.index("write_spheres(\"start_spheres.txt\")") < script.index("O.run(1, True)")
    assert p["wall_retreat"] > 0


def test_body_displacements_use_the_minimum_image(rod_bed):
    com = np.array(rod_bed.body_com)
    com[0, 0] += rod_bed.box[0] - 0.25     # across the periodic boundary: moved by 0.25
    moved = Packing(rod_bed.sphere_centers, rod_bed.sphere_radii, rod_bed.sphere_body, rod_bed.body_template,
                    com, rod_bed.body_quat, rod_bed.box, rod_bed.periodic, rod_bed.templates)
    d = body_displacements(rod_bed, moved)
    assert d[0] == pytest.approx(0.25) and np.all(d[1:] == 0)


def test_a_misplaced_body_is_caught(rod_bed):
    scene = relax_scene(rod_bed)
    st = StartState.from_packing(rod_bed, scene)
    assert check_placement(st, rod_bed, "test")["max_sphere_offset"] < 1e-12
    c = np.array(rod_bed.sphere_centers)
    c[rod_bed.sphere_body == 7] += [0.0, 0.0, 1e-3]
    bad = Packing(c, rod_bed.sphere_radii, rod_bed.sphere_body, rod_bed.body_template, rod_bed.body_com,
                  rod_bed.body_quat, rod_bed.box, rod_bed.periodic, rod_bed.templates)
    with pytest.raises(plugins.EngineError, match=r"body 7\)"):
        check_placement(st, bad, "test")


@pytest.mark.dem
@pytest.mark.parametrize("engine", ["liggghts", "yade"])
def test_relax_a_rod_bed(tmp_path, rod_bed, engine):
    """Both engines place the bed exactly (to the insertion region's width), keep its bodies rigid
    and in order, and settle it; the relaxed bed is written and read back in the same format."""
    _skip_unless(engine)
    out = relax(rod_bed, engine, friction=1.0, workdir=tmp_path / "run")
    assert out.n_bodies == rod_bed.n_bodies and out.n_spheres == rod_bed.n_spheres
    assert out.engine == engine
    rx = out.meta["relax"]
    assert rx["friction"] == 1.0 and rx["start"]["max_sphere_offset"] < 1e-5
    # every body stays above the floor (YADE's first collider sort would let floor bodies fall through)
    assert np.min(out.sphere_centers[:, 2] - out.sphere_radii) > -0.05
    assert 0 <= rx["displacement_mean"] <= rx["displacement_max"] < 10
    path = tmp_path / "relaxed.npz"
    out.save(path)
    back = sdbd.load(path)
    np.testing.assert_array_equal(back.sphere_centers, out.sphere_centers)
    assert back.meta["relax"]["engine"] == engine
    # relaxed again from its own state: the bed is at rest, so it barely moves
    again = relax(back, engine, workdir=tmp_path / "again")
    assert again.meta["relax"]["displacement_max"] < 0.05


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "sdbd.cli", *args], capture_output=True, text=True)


def test_cli_refuses_bad_relax_input_in_one_line(tmp_path, rod_bed):
    bed = tmp_path / "bed.npz"
    rod_bed.save(bed)
    for args, text in ((["missing.npz", "--engine", "yade", "--out", str(tmp_path / "o.npz")], "does not exist"),
                       ([str(bed), "--engine", "yade", "--out", str(tmp_path / "o.txt")], "must end in .npz"),
                       ([str(bed), "--engine", "yade", "--out", str(bed), "--force"], "is the input bed"),
                       ([str(bed), "--engine", "yade", "--out", str(bed)], "exists"),
                       ([str(bed), "--engine", "yade", "--out", str(tmp_path / "o.npz"), "--friction", "-2"],
                        "friction")):
        r = _cli("relax", *args)
        assert r.returncode == 2, (args, r.stderr)
        assert text in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


@pytest.mark.dem
def test_cli_relax_writes_the_relaxed_bed(tmp_path, rod_bed):
    _skip_unless("liggghts")
    bed = tmp_path / "bed.npz"
    rod_bed.save(bed)
    out = tmp_path / "relaxed.npz"
    r = _cli("relax", str(bed), "--engine", "liggghts", "--out", str(out), "--friction", "10", "--quiet", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["bodies"] == 40 and s["relax"]["friction"] == 10.0
    assert sdbd.load(out).n_bodies == 40


def _replace(bed, **arrays):
    kw = {k: getattr(bed, k) for k in ("sphere_centers", "sphere_radii", "sphere_body", "body_template",
                                        "body_com", "body_quat")}
    kw.update(arrays)
    return Packing(kw["sphere_centers"], kw["sphere_radii"], kw["sphere_body"], kw["body_template"],
                   kw["body_com"], kw["body_quat"], bed.box, bed.periodic, bed.templates, meta=bed.meta)


def test_inconsistent_or_bad_poses_are_refused_before_any_run(rod_bed):
    scene = relax_scene(rod_bed)
    q = np.array(rod_bed.body_quat)
    q[3] *= 1.5
    with pytest.raises(plugins.EngineError, match="body 3 .*unit orientation"):
        StartState.from_packing(_replace(rod_bed, body_quat=q), scene)
    com = np.array(rod_bed.body_com)
    com[5, 2] += 0.01                      # the spheres no longer follow from the pose
    with pytest.raises(plugins.EngineError, match="do not follow from its bodies' poses"):
        StartState.from_packing(_replace(rod_bed, body_com=com), scene)
    other = sdbd.Scene.periodic_box(sdbd.parse_shape("rod:4"), count=40, base=(5.0, 5.0), seed=3)
    with pytest.raises(plugins.EngineError, match="template 0 of the packing"):
        StartState.from_packing(rod_bed, other)


def test_centres_of_mass_outside_the_cell_are_wrapped_not_moved(rod_bed):
    L = rod_bed.box[0]
    com = np.array(rod_bed.body_com)
    c = np.array(rod_bed.sphere_centers)
    com[0, 0] += L
    c[rod_bed.sphere_body == 0, 0] += L   # the same bed, body 0 one period over
    st = StartState.from_packing(_replace(rod_bed, body_com=com, sphere_centers=c), relax_scene(rod_bed))
    assert st.com[0, 0] == pytest.approx(rod_bed.body_com[0, 0], abs=1e-12)


def test_liggghts_regions_hold_the_centres_even_at_the_cell_edges(rod_bed):
    scene = relax_scene(rod_bed)
    st = StartState.from_packing(rod_bed, scene)
    L = rod_bed.box[0]
    com = st.com.copy()
    com[0, 0], com[1, 0] = 1e-9, L - 1e-9
    edge = StartState(st.species, st.body_species, com, st.quat)
    deck, _ = build_deck(scene, plugins.DEMSettings(), edge)
    blocks = [ln.split() for ln in deck.splitlines() if ln.startswith("region start_")]
    assert len(blocks) == rod_bed.n_bodies
    for k, b in enumerate(blocks):
        lo = np.array([float(b[3]), float(b[5]), float(b[7])]) / scene.length_unit
        hi = np.array([float(b[4]), float(b[6]), float(b[8])]) / scene.length_unit
        assert np.all(hi > lo) and 0.0 <= lo[0] and hi[0] <= L and 0.0 <= lo[1] and hi[1] <= rod_bed.box[1]
        assert np.all(np.abs(0.5 * (lo + hi) - com[k]) <= 2.1e-7), k


def test_liggghts_montecarlo_mass_cannot_start_from_given_poses(rod_bed):
    scene = relax_scene(rod_bed)
    with pytest.raises(plugins.EngineError, match="liggghts_mass='explicit'"):
        build_deck(scene, plugins.DEMSettings(liggghts_mass="montecarlo"), StartState.from_packing(rod_bed, scene))


@pytest.mark.dem
@pytest.mark.parametrize("engine", ["liggghts", "yade"])
def test_relax_a_walled_mixture(tmp_path, engine):
    """Spheres and dimers interleaved in a walled box: body order, walls and both species survive."""
    _skip_unless(engine)
    comps = [sdbd.Component(sdbd.parse_shape("rod:2"), 0.5), sdbd.Component(sdbd.parse_shape("sphere"), 0.5)]
    bed = sdbd.deposit(sdbd.Scene.walled_box(comps, 50, base=(5.0, 5.0), seed=5))
    assert len(set(bed.body_template[:10].tolist())) == 2        # the species are interleaved
    out = relax(bed, engine, friction=1.0, workdir=tmp_path / "run")
    assert out.meta["relax"]["start"]["max_sphere_offset"] < 1e-5
    assert np.array_equal(out.body_template, bed.body_template)
    r = out.sphere_radii
    x = out.sphere_centers
    assert np.all(x[:, :2] - r[:, None] > -0.05) and np.all(x[:, :2] + r[:, None] < 5.05)
