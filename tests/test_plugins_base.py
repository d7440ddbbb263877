"""Engine interface, settings, shared DEM formulas and deck/script generation (no program runs)."""
import dataclasses
import json
import math
import types

import numpy as np
import pytest

import plugins
from plugins import base, dem
from plugins.base import DEMSettings, Engine, EngineError, UnstableSettingsError
from plugins.liggghts import build_deck
from plugins.yade import build_script
from sdbd.scene import Material, Scene, Wall, rough_floor
from sdbd.templates import parse_shape


def _scene(shape="rod:3", n=50, kind="periodic", **kw):
    mk = Scene.periodic_box if kind == "periodic" else Scene.walled_box
    return mk(parse_shape(shape), n, base=(6.0, 6.0), seed=3, **kw)


# --------------------------------------------------------------------------- discovery
def test_builtin_engines_are_registered():
    assert {"sdbd", "liggghts", "yade"} <= set(plugins.engine_names())
    for name in ("sdbd", "liggghts", "yade"):
        eng = plugins.get_engine(name)
        assert isinstance(eng, Engine) and eng.name == name


def test_unknown_engine_names_the_registered_ones():
    with pytest.raises(EngineError, match="unknown engine 'nope'.*liggghts"):
        plugins.get_engine("nope")


class _DummyEngine(Engine):
    name = "dummy"

    @classmethod
    def available(cls):
        return True

    def export(self, scene, workdir, settings=None):
        return workdir

    def run(self, scene, workdir, settings=None, timeout=None, progress=None):
        return None

    def read(self, workdir, scene):
        return types.SimpleNamespace(meta={}, engine="dummy")


def test_a_plugin_engine_is_found_through_entry_points(monkeypatch, tmp_path):
    class EP:
        name = "dummy"

        def load(self):
            return _DummyEngine

    real = base._entry_points

    def fake():
        d = real()
        d["dummy"] = EP()
        return d

    monkeypatch.setattr(base, "_entry_points", fake)
    assert "dummy" in plugins.engine_names()
    assert "dummy" in plugins.available_engines()
    bed = plugins.deposit_with_engine("dummy", _scene(), workdir=tmp_path)
    assert bed.engine == "dummy" and bed.meta["workdir"] == str(tmp_path)


def test_deposit_without_workdir_removes_its_temporary_directory(monkeypatch, tmp_path):
    # the run directory is made by tempfile.mkdtemp under TMPDIR: nothing of it is left behind
    monkeypatch.setattr(base.tempfile, "tempdir", str(tmp_path))
    bed = _DummyEngine().deposit(_scene())
    assert bed.engine == "dummy" and "workdir" not in bed.meta
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------- settings
def test_unstable_time_step_fraction_is_refused_with_numbers():
    with pytest.raises(UnstableSettingsError, match=r"0\.5.*stability limit 0\.3"):
        DEMSettings(dt_fraction=0.5)


def test_hertz_resolution_refusal_names_the_numbers():
    sc = _scene()
    s = DEMSettings(dt_fraction=0.3, min_steps_per_contact=50)
    with pytest.raises(UnstableSettingsError, match=r"Hertz contact time .* only \d+\.\d steps \(need >= 50\)"):
        build_deck(sc, s)
    with pytest.raises(UnstableSettingsError):
        build_script(sc, s)


def test_refused_settings_write_nothing(tmp_path):
    sc = _scene()
    with pytest.raises(UnstableSettingsError):
        plugins.get_engine("liggghts").export(sc, tmp_path / "w", DEMSettings(dt_fraction=0.3,
                                                                              min_steps_per_contact=1e3))
    assert not (tmp_path / "w").exists() or not any((tmp_path / "w").iterdir())


@pytest.mark.parametrize("kw, msg", [
    (dict(insertion="pour"), "insertion"), (dict(end_criterion="force"), "end_criterion"),
    (dict(settle_ke=0), "settle_ke"), (dict(overlap_bound=-1), "overlap_bound"),
    (dict(insert_fraction=0.5), "insert_fraction"), (dict(liggghts_mass="guess"), "liggghts_mass"),
    (dict(threads=0), "threads"), (dict(yade_damping=1.0), "yade_damping"),
])
def test_bad_settings_are_refused(kw, msg):
    with pytest.raises(ValueError, match=msg):
        DEMSettings(**kw)


def test_settings_round_trip():
    s = DEMSettings(dt_fraction=0.15, insertion="rain", rain_rate=100.0)
    assert DEMSettings.from_dict(s.to_dict()) == s
    with pytest.raises(ValueError, match="unknown DEM settings: bogus"):
        DEMSettings.from_dict({"bogus": 1})


# ---------------------------------------------------------------------------- formulas
def test_rayleigh_time_formula():
    r, rho, E, nu = 5e-4, 2500.0, 1e7, 0.3
    G = E / (2 * (1 + nu))
    assert dem.rayleigh_time(r, rho, E, nu) == pytest.approx(math.pi * r * math.sqrt(rho / G) / (0.1631 * nu + 0.8766))
    # scales as r and E^-1/2
    assert dem.rayleigh_time(2 * r, rho, E, nu) == pytest.approx(2 * dem.rayleigh_time(r, rho, E, nu))
    assert dem.rayleigh_time(r, rho, 4 * E, nu) == pytest.approx(0.5 * dem.rayleigh_time(r, rho, E, nu))


def test_hertz_contact_time_scaling():
    t1 = dem.hertz_contact_time(5e-4, 2500, 1e7, 0.3, 1.0)
    assert dem.hertz_contact_time(5e-4, 2500, 1e7, 0.3, 32.0) == pytest.approx(t1 / 2)
    assert dem.hertz_contact_time(5e-4, 2500, 1e7, 0.3, 0.0) == math.inf
    # of order 1e-4 s for a 1 mm sphere at 1 m/s and E = 1e7 Pa
    assert 3e-5 < t1 < 3e-4


def test_time_step_uses_smallest_sphere_and_fraction():
    sc = _scene("sphere", 20)
    s = DEMSettings(dt_fraction=0.2)
    sp, _, _ = dem.species_plan(sc, s)
    plan = dem.insertion_plan(sc, s, sp)
    ts = dem.time_step(sc, s, sp, plan)
    assert ts["r_min"] == pytest.approx(0.5e-3)
    assert ts["dt"] == pytest.approx(0.2 * dem.rayleigh_time(0.5e-3, 2500, 1e7, 0.3))


def test_quaternion_round_trip_and_uniformity():
    rng = np.random.default_rng(0)
    q = dem.random_quaternions(2000, rng)
    assert np.allclose(np.linalg.norm(q, axis=1), 1)
    r = dem.quat_to_matrix(q)
    assert np.allclose(np.einsum("nij,nkj->nik", r, r), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(r), 1)
    q2 = dem.matrix_to_quat(r)
    assert np.allclose(np.abs(np.einsum("ni,ni->n", q, q2)), 1, atol=1e-10)
    # uniform orientations: the rotated x axis has mean ~0 and <z^2> ~ 1/3
    ax = r[:, :, 0]
    assert np.all(np.abs(ax.mean(axis=0)) < 0.06)
    assert abs((ax[:, 2] ** 2).mean() - 1 / 3) < 0.03


def test_species_plan_exact_counts_and_size_bins():
    from sdbd.scene import Component, SizeDistribution
    comps = [Component(parse_shape("sphere"), 0.3), Component(parse_shape("rod:2"), 0.7, SizeDistribution("uniform", 0.2))]
    sc = Scene.periodic_box(comps, 101, base=(8.0, 8.0), seed=1)
    sp, body_sp, info = dem.species_plan(sc, DEMSettings(size_bins=4))
    assert sum(s.count for s in sp) == 101
    assert [s.component for s in sp] == [0, 1, 1, 1, 1]
    assert sp[0].count == 30 and sum(s.count for s in sp[1:]) == 71
    scales = [s.scale for s in sp[1:]]
    assert scales == sorted(scales) and 0.8 <= scales[0] and scales[-1] <= 1.2
    assert np.bincount(body_sp).tolist() == [s.count for s in sp]


def test_kabsch_recovers_pose():
    t = parse_shape("tetrapod:2")
    rng = np.random.default_rng(2)
    q = dem.random_quaternions(5, rng)
    R = dem.quat_to_matrix(q)
    shift = rng.random((5, 3)) * 10
    pts = np.einsum("nij,mj->nmi", R, t.centers) + shift[:, None, :]
    R2, t2 = dem._kabsch(t.centers, pts)
    assert np.allclose(R2, R, atol=1e-12) and np.allclose(t2, shift, atol=1e-12)


# ------------------------------------------------------------------- what a deck leaves out
def _wall_lines(deck):
    return [ln for ln in deck.splitlines() if "wall/gran" in ln]


def test_scene_without_walls_gives_a_deck_without_wall_commands():
    fc, fr = rough_floor((6.0, 6.0), seed=1)
    sc = Scene.periodic_box(parse_shape("rod:2"), 30, base=(6.0, 6.0), floor=False, fixed_centers=fc,
                            fixed_radii=fr, seed=1)
    deck, info = build_deck(sc)
    assert _wall_lines(deck) == []
    assert "create_atoms" in deck and info["n_fixed"] == len(fr)
    script, _ = build_script(sc)
    assert "utils.box" not in script


def test_periodic_deck_has_only_the_floor_and_walled_box_all_five():
    deck, _ = build_deck(_scene(kind="periodic"))
    walls = _wall_lines(deck)
    assert len(walls) == 1 and "zplane 0.0" in walls[0]
    assert "boundary p p f" in deck
    deck, _ = build_deck(_scene(kind="box"))
    walls = _wall_lines(deck)
    assert len(walls) == 5 and sum("xplane" in w for w in walls) == 2 and sum("yplane" in w for w in walls) == 2
    assert "boundary f f f" in deck


def test_sphere_deck_has_no_multisphere_and_only_read_columns():
    deck, info = build_deck(_scene("sphere", 40))
    assert "multisphere" not in deck
    assert "nve/sphere" in deck
    assert info["dump_columns"] == ["id", "type", "x", "y", "z", "radius"]
    assert "rolling_friction" not in deck and "soft_particles" not in deck
    script, _ = build_script(_scene("sphere", 40))
    assert "appendClumped" not in script and "rain()" not in script


def test_multisphere_deck_passes_exact_mass_properties():
    sc = _scene("rod:3:0.5", 40)
    deck, info = build_deck(sc)
    t = sc.templates[0]
    line = next(ln for ln in deck.splitlines() if "particletemplate/multisphere" in ln)
    L = sc.length_unit
    mass = float(line.split(" mass ")[1].split()[0])
    assert mass == pytest.approx(2500 * t.volume * L**3, rel=1e-12)
    i6 = [float(v) for v in line.split("inertia_tensor ")[1].split()[:6]]
    assert i6[0] == pytest.approx(2500 * t.inertia[0, 0] * L**5, rel=1e-12)
    assert "use_density" in line
    assert info["dump_columns"] == ["id", "type", "id_multisphere", "x", "y", "z", "radius"]
    assert "nve/sphere" not in deck and "fix integrate_bodies all multisphere" in deck
    mc, _ = build_deck(sc, DEMSettings(liggghts_mass="montecarlo"))
    assert " mass " not in next(ln for ln in mc.splitlines() if "particletemplate/multisphere" in ln)


def test_material_options_appear_only_when_needed():
    soft = _scene(material=Material(youngs_modulus=1e6, rolling_friction=0.1))
    deck, _ = build_deck(soft)
    assert "soft_particles yes" in deck
    assert "rolling_friction epsd" in deck and "coefficientRollingFriction" in deck
    script, d = build_script(soft)
    # YADE caps the rolling moment at eta (r1 + r2) / 2 Fn: eta = mu_r / 2 is epsd's mu_r R* Fn (docs/contact-physics.md)
    assert d["params"]["rolling"]["eta"] == pytest.approx(0.05) and d["params"]["rolling"]["krot"] > 0


def test_inclined_walls_are_refused_by_the_exporters():
    sc = Scene(parse_shape("sphere"), 10, (6.0, 6.0), periodic=(False, True), walls=[Wall.inclined(20, 1.0)])
    with pytest.raises(EngineError, match="not axis-aligned"):
        build_deck(sc)
    with pytest.raises(EngineError, match="not axis-aligned"):
        build_script(sc)


def test_liggghts_refuses_unbalanced_criterion():
    with pytest.raises(EngineError, match="YADE"):
        build_deck(_scene(), DEMSettings(end_criterion="unbalanced"))


@pytest.mark.parametrize("mode, shape", [("top", "sphere"), ("batch", "rod:3")])
def test_yade_round_placement_does_not_overlap_within_a_round(mode, shape):
    sc = _scene(shape, 80)
    _, d = build_script(sc, DEMSettings(insertion=mode))
    p = d["params"]
    off = np.array(p["body_offset"]) / sc.length_unit
    rb = sc.templates[0].bounding_radius
    layer = {"top": 1.0, "batch": 10.0}[mode] * 2 * rb
    assert np.all((off[:, 2] >= 0) & (off[:, 2] <= layer))
    size = p["round_size"]
    assert 1 < size < len(off)
    for k in range(0, len(off), size):
        pos = off[k:k + size]
        dd = pos[:, None, :] - pos[None, :, :]
        dd[..., :2] -= 6.0 * np.round(dd[..., :2] / 6.0)
        dist = np.linalg.norm(dd, axis=2) + np.eye(len(pos)) * 1e9
        assert dist.min() >= 2 * rb


@pytest.mark.parametrize("shape, count", [("tetrapod:2", 30), ("sphere", 120)])
def test_both_engines_enter_every_body_at_the_same_pose_over_the_whole_periodic_base(shape, count):
    """The decks of a round protocol carry the same entry pose for every body: LIGGGHTS' region
    and orientation of each body's insertion fix against YADE's offsets and quaternions, and the
    centres cover the base up to its edges (LIGGGHTS' own placement kept them a bounding radius
    inside every face, periodic ones included)."""
    sc = _scene(shape, count)
    deck, _ = build_deck(sc)
    _, d = build_script(sc)
    L = sc.length_unit
    off_yade = np.array(d["params"]["body_offset"]) / L
    q_yade = np.array(d["params"]["body_quat"])
    regions, quats = {}, {}
    for line in deck.splitlines():
        w = line.split()
        if line.startswith("region entry_"):
            i = int(w[1].split("_")[1])
            regions[i] = 0.5 * (float(w[3]) + float(w[4])) / L, 0.5 * (float(w[5]) + float(w[6])) / L
        elif line.startswith("fix entry_") and "orientation constant" in line:
            k = w.index("constant", w.index("orientation"))
            quats[int(w[1].split("_")[1])] = [float(v) for v in w[k + 1:k + 5]]
    assert sorted(regions) == list(range(count)) == sorted(quats)
    xy = np.array([regions[i] for i in range(count)])
    assert np.allclose(xy, off_yade[:, :2], atol=1e-6)
    q_lig = np.array([quats[i] for i in range(count)])
    assert np.allclose(np.abs(np.sum(q_lig * q_yade, axis=1)), 1.0, atol=1e-12)
    rb = sc.templates[0].bounding_radius
    base = sc.base[0]
    assert xy.min() < rb and xy.max() > base - rb    # entries reach the periodic edges
    assert "insert/rate/region" not in deck


def test_liggghts_box_holds_every_fixed_sphere_of_a_tall_cylinder():
    """create_atoms skips an atom outside the box without a word: the box must reach the top of
    a tiled cylinder wall even when the poured bed stays far below it."""
    sc = Scene.cylinder_container(parse_shape("rod:3"), 30, radius=4.0, height=40.0, seed=2)
    deck, _ = build_deck(sc)
    box = next(line.split() for line in deck.splitlines() if line.startswith("region domain block"))
    z_hi = float(box[8]) / sc.length_unit
    assert len(sc.fixed_radii) > 0
    assert z_hi >= float(np.max(sc.fixed_centers[:, 2] + sc.fixed_radii))
    assert deck.count("create_atoms") == len(sc.fixed_radii)


# ------------------------------------------------------------------------ read-back checks
def _fake_bed(sc, pos_perturb=0.0):
    """Spheres of a valid resting layout of the scene's bodies (SI), for assemble_packing."""
    s = DEMSettings()
    sp, body_sp, _ = dem.species_plan(sc, s)
    plan = dem.insertion_plan(sc, s, sp)
    # a loose cloud standing on the floor (bounding spheres fill a tenth of it)
    rb = max(x.bounding_radius for x in sp)
    height = sc.count * 4.0 / 3.0 * math.pi * rb**3 / (0.1 * sc.base[0] * sc.base[1])
    cloud = dataclasses.replace(plan, z_lo=rb, z_hi=rb + height)
    pos, quat = dem.random_placement(sc, cloud, sp, body_sp, np.random.default_rng(0))
    R = dem.quat_to_matrix(quat)
    pts, rad, key, order, spc = [], [], [], [], []
    for k, (p, r, s_) in enumerate(zip(pos, R, body_sp)):
        c = sp[s_].centers() @ r.T + p
        pts.append(c)
        rad.append(sp[s_].radii())
        key += [k] * len(c)
        order += list(range(len(c)))
        spc += [s_] * len(c)
    pts = np.vstack(pts) * sc.length_unit
    pts[0] += pos_perturb * sc.length_unit
    return s, sp, pts, np.concatenate(rad) * sc.length_unit, np.array(key), np.array(order), np.array(spc)


def test_assemble_packing_wraps_and_fits():
    sc = _scene("rod:3", 30)
    s, sp, pts, rad, key, order, spc = _fake_bed(sc)
    pts[:, 0] += 4.5e-3            # push bodies across the periodic x boundary, wrapped sphere by sphere
    pts[:, 0] = np.mod(pts[:, 0], 6e-3)
    p = dem.assemble_packing(sc, s, sp, pts, rad, key, order, spc, "test", {})
    assert p.n_bodies == 30 and np.all((p.body_com[:, :2] >= 0) & (p.body_com[:, :2] < 6))
    off = p.body_offsets
    for b in range(p.n_bodies):
        c = p.sphere_centers[off[b]:off[b + 1]]
        assert np.allclose(np.linalg.norm(np.diff(c, axis=0), axis=1), 1.0, atol=1e-9)
    assert p.meta["readback"]["rigidity_max_relative_strain"] < 1e-9


def test_assemble_packing_detects_non_rigid_bodies_and_lost_bodies():
    sc = _scene("rod:3", 30)
    s, sp, pts, rad, key, order, spc = _fake_bed(sc, pos_perturb=1e-4)
    with pytest.raises(base.BlowUp, match="not rigid"):
        dem.assemble_packing(sc, s, sp, pts, rad, key, order, spc, "test", {})
    s, sp, pts, rad, key, order, spc = _fake_bed(sc)
    keep = key != 7
    with pytest.raises(base.BlowUp, match="lost bodies: the scene has 30 bodies, the final state holds 29"):
        dem.assemble_packing(sc, s, sp, pts[keep], rad[keep], key[keep], order[keep], spc[keep], "test", {})


def test_assemble_packing_detects_overlaps_above_the_bound():
    sc = _scene("sphere", 2)
    s = DEMSettings(overlap_bound=0.05)
    sp, _, _ = dem.species_plan(sc, s)
    L = sc.length_unit
    pts = np.array([[1.0, 1.0, 0.5], [1.9, 1.0, 0.5]]) * L      # overlap 0.1 d = 0.2 r
    with pytest.raises(base.BlowUp, match="overlap 0.2 of the smaller radius exceeds the bound 0.05"):
        dem.assemble_packing(sc, s, sp, pts, np.full(2, 0.5 * L), np.arange(2), np.zeros(2), np.zeros(2, int),
                             "test", {})


def test_empty_scene_is_refused():
    with pytest.raises(EngineError, match="no bodies"):
        build_deck(_scene(n=0))


def test_sdbd_engine_has_the_same_interface(tmp_path):
    sc = _scene("rod:2", 40)
    p = plugins.deposit_with_engine("sdbd", sc, workdir=tmp_path)
    assert p.engine == "sdbd" and p.n_bodies == 40
    assert json.loads((tmp_path / "run.json").read_text())["status"] == "settled"
    again = plugins.get_engine("sdbd").read(tmp_path, sc)
    assert np.array_equal(again.sphere_centers, p.sphere_centers)
