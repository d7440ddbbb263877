"""Invariants of finished beds (docs/model.md section 7), checked by the independent ``sdbd.verify``:
no overlap beyond 2e-8 of a radius, every body stable against the bodies deposited before it,
rigid bodies, bit-for-bit determinism, translation invariance, and the Visscher–Bolsterli
numbers (φ = 0.581 ± 0.002, Z = 6.00 ± 0.01) for monodisperse spheres.

Also the checker itself: it must catch overlaps, lifted, perched and hanging bodies in hand-made
packings, and agree with the engine's selection rule on random bodies.
"""
from __future__ import annotations

import importlib
import json
import math

import numpy as np
import pytest
from hypothesis import assume, event, example, given, settings
from hypothesis import strategies as st

import naive
import sdbd
from sdbd import Packing, Scene, Template, Wall, parse_shape
from sdbd.verify import check_packing, check_rigidity, quaternion_matrix
from sdbd.templates import contained_spheres
from test_kernels_motion import _corner_on_top, _groove_against_wall, bodies, pockets, ties

S = parse_shape


def deposit_and_check(scene, **kw):
    p = sdbd.deposit(scene, **kw)
    rep = check_packing(p)
    rig = check_rigidity(p)
    assert rig.ok, rig.summary()
    return p, rep


def assert_ok(p, rep):
    s = rep.summary()
    assert rep.n_overlaps == 0 and rep.max_overlap <= 2e-8, s
    assert rep.n_unstable == 0, s
    assert rep.n_bad_recorded == 0, s
    assert p.meta["counters"]["overlap_violations"] == 0
    # legitimate hanging / collinear states exist but are rare in random beds
    assert rep.n_few_supports <= max(2, 0.02 * p.n_bodies), s


# ------------------------------------------------------------------------ integration beds
BEDS = {
    "spheres": lambda: Scene.periodic_box(S("sphere"), 2000, (10, 10), seed=11),
    "rod:3": lambda: Scene.periodic_box(S("rod:3"), 800, (10, 10), seed=12),
    "spiky:2": lambda: Scene.periodic_box(S("spiky:2"), 400, (10, 10), seed=13),
    "cube:2": lambda: Scene.periodic_box(S("cube:2"), 400, (10, 10), seed=14),
    "agglomerate:50": lambda: Scene.periodic_box(S("agglomerate:50"), 150, (12, 12), seed=15),
    "rod:3 walled box": lambda: Scene.walled_box(S("rod:3"), 400, (8, 8), seed=16),
    "spheres cylinder": lambda: Scene.cylinder_container(S("sphere"), 800, radius=4.0, height=20.0, seed=17),
    "rod:3 cylinder": lambda: Scene.cylinder_container(S("rod:3"), 300, radius=4.0, height=20.0, seed=18),
    "polydisperse spheres": lambda: Scene.periodic_box(
        sdbd.Component(S("sphere"), 1.0, sdbd.SizeDistribution("uniform", width=0.4)), 1500, (10, 10), seed=19),
    "mixture on a rough floor": lambda: Scene.periodic_box(
        [(S("sphere"), 0.5), (S("rod:3"), 0.3), (S("tetrapod:2"), 0.2)], 600, (10, 10), seed=20,
        fixed_centers=sdbd.rough_floor((10, 10), seed=3)[0], fixed_radii=sdbd.rough_floor((10, 10), seed=3)[1]),
}


@pytest.mark.parametrize("name", list(BEDS))
def test_bed_invariants(name):
    p, rep = deposit_and_check(BEDS[name]())
    assert_ok(p, rep)
    assert rep.n_bodies == p.n_bodies and rep.n_contacts >= p.n_bodies


def test_walled_box_spheres():
    """Spheres against the walls of a box sit exactly in the walls' planes: grooves and pivots
    whose axis lies in a wall plane (a sense tie) are common. 4 of these 1500 bodies froze
    perched before the engine retried the blocked tie sense."""
    p, rep = deposit_and_check(Scene.walled_box(S("sphere"), 1500, (8, 8), seed=3))
    assert_ok(p, rep)


# -------------------------------------------------------------------------- determinism
def _arrays(p):
    d = p.to_arrays()
    d.pop("meta")
    return d


def _assert_identical(a, b):
    da, db = _arrays(a), _arrays(b)
    assert da.keys() == db.keys()
    for k in da:
        # compact copies: a constant column may be a stride-0 broadcast, which has no byte view
        x, y = np.ascontiguousarray(da[k]), np.ascontiguousarray(db[k])
        assert x.dtype == y.dtype and x.shape == y.shape, k
        assert np.array_equal(x, y) if x.dtype.kind not in "fc" else np.array_equal(x.view(np.uint8), y.view(np.uint8)), k
    ca, cb = a.meta["counters"], b.meta["counters"]
    assert ca == cb


@pytest.mark.parametrize("shape, n", [("sphere", 1500), ("rod:3", 300), ("agglomerate:10", 150)])
def test_same_seed_is_bit_identical_and_chunks_do_not_matter(shape, n):
    sc = Scene.periodic_box(S(shape), n, (8, 8), seed=5)
    a = sdbd.deposit(sc)
    b = sdbd.deposit(sc)
    _assert_identical(a, b)
    c = sdbd.deposit(sc, chunk=37)
    _assert_identical(a, c)
    d = sdbd.deposit(sc.replace(seed=6))
    assert not np.array_equal(a.body_com, d.body_com)


def test_sphere_fast_path_is_bit_identical_to_the_generic_loop():
    fc, fr = sdbd.rough_floor((8, 8), seed=4)
    for sc in (Scene.periodic_box(S("sphere"), 1500, (8, 8), seed=7),
               Scene.periodic_box(sdbd.Component(S("sphere"), 1.0, sdbd.SizeDistribution("lognormal", sigma=0.2)),
                                  800, (8, 8), seed=8, fixed_centers=fc, fixed_radii=fr),
               Scene.periodic_box(S("sphere"), 600, (8, 8), seed=9, sticky_floor=True)):
        fast = sdbd.deposit(sc, fast_path=True)
        slow = sdbd.deposit(sc, fast_path=False)
        assert np.array_equal(fast.sphere_centers, slow.sphere_centers)
        assert np.array_equal(fast.sphere_radii, slow.sphere_radii)
        assert np.array_equal(fast.contact_index, slow.contact_index)
        assert np.array_equal(fast.contact_kind, slow.contact_kind)
        assert np.array_equal(fast.contact_offset, slow.contact_offset)


def test_saved_packing_checks_the_same(tmp_path):
    p = sdbd.deposit(Scene.periodic_box(S("rod:3"), 200, (8, 8), seed=3))
    p.save(tmp_path / "bed.npz")
    q = sdbd.load(tmp_path / "bed.npz")
    a, b = check_packing(p).summary(), check_packing(q).summary()
    assert a == b and a["ok"]
    json.dumps(a)  # the summary is JSON-ready


def test_recorded_support_contacts_are_unique():
    # 3000 spheres, seed 1: bodies 177, 2211, 2510, 2783, 2895 record one sphere twice
    # (body 177: [72, 118, 72, 23], the second 72 appended at event 12, a rotation about the
    # pivots 118-85 during which the opening contact with 72 closes again after 0.442 rad)
    p = sdbd.deposit(Scene.periodic_box(S("sphere"), 3000, (10, 10), seed=1))
    rep = check_packing(p)
    assert rep.n_duplicate_recorded == 0, rep.n_duplicate_recorded
    assert set(p.support_count().tolist()) <= {1, 2, 3}


# --------------------------------------------------------------- translation invariance
@pytest.mark.parametrize("shape", ["sphere", "rod:3"])
def test_translating_the_periodic_cell_changes_nothing_but_the_translation(shape):
    """Shift the fixed spheres and every prescribed drop position by the same horizontal vector
    (wrapped into the cell): every body ends at the shifted place, to round-off."""
    L = 10.0
    fc, fr = sdbd.rough_floor((L, L), seed=5)
    n = 40
    rng = np.random.default_rng(1)
    xy = rng.uniform(0, L, size=(n, 2))
    q = rng.normal(size=(n, 4))
    shift = np.array([3.7, -2.15])
    a = sdbd.deposit(Scene.periodic_box(S(shape), n, (L, L), seed=2, fixed_centers=fc, fixed_radii=fr),
                     drop_xy=xy, drop_orientations=q)
    fc2 = fc.copy()
    fc2[:, :2] = (fc2[:, :2] + shift) % L
    b = sdbd.deposit(Scene.periodic_box(S(shape), n, (L, L), seed=2, fixed_centers=fc2, fixed_radii=fr),
                     drop_xy=(xy + shift) % L, drop_orientations=q)
    d = b.body_com - a.body_com
    d[:, :2] -= shift
    d[:, :2] -= L * np.round(d[:, :2] / L)
    assert np.max(np.abs(d)) < 1e-9, np.max(np.abs(d))
    np.testing.assert_allclose(b.body_quat, a.body_quat, atol=1e-9)
    assert np.array_equal(a.support_count(), b.support_count())
    assert check_packing(a).ok and check_packing(b).ok


def test_lifting_the_whole_scene_changes_nothing_but_the_height():
    """The same scene 1000 diameters higher (floor, fixed spheres and all): the bed is the same
    to the precision of the coordinates (~1e-13 at a height of 1e3; docs/model.md section 6)."""
    fc, fr = sdbd.rough_floor((8, 8), seed=2)
    n = 300
    rng = np.random.default_rng(3)
    xy = rng.uniform(0, 8, size=(n, 2))
    a = sdbd.deposit(Scene.periodic_box(S("sphere"), n, (8, 8), seed=1, fixed_centers=fc, fixed_radii=fr),
                     drop_xy=xy)
    up = 1000.0
    fc2 = fc + [0.0, 0.0, up]
    sc = Scene(S("sphere"), n, (8, 8), floor=False, walls=[Wall((0.0, 0.0, 1.0), up)], seed=1,
               fixed_centers=fc2, fixed_radii=fr)
    b = sdbd.deposit(sc, drop_xy=xy)
    d = b.body_com - a.body_com - [0.0, 0.0, up]
    assert np.max(np.abs(d)) < 1e-8, np.max(np.abs(d))
    assert check_packing(b).ok


# ------------------------------------------------------------------- Visscher–Bolsterli
def test_monodisperse_spheres_phi_and_coordination():
    """docs/model.md section 7: bulk φ = 0.581 ± 0.002 and Z = 6.00 ± 0.01 (40 000 spheres on a 20×20
    periodic base; ~5 s: deposition ~1 s, measurement and verification ~4 s)."""
    from validation.measure import measure

    p = sdbd.deposit(Scene.periodic_box(S("sphere"), 40_000, (20, 20), seed=1))
    m = measure(p)
    print(f"phi_bulk = {m['phi_bulk']:.5f} ± {m.error('phi_bulk'):.5f}, z_body = {m['z_body']:.4f} ± "
          f"{m.error('z_body'):.4f}, bulk bodies {m['n_bodies_bulk']}")
    assert abs(m["phi_bulk"] - 0.581) <= 0.002
    assert abs(m["z_body"] - 6.00) <= 0.01
    rep = check_packing(p)
    assert_ok(p, rep)
    # every sphere not on the floor rests on exactly three support pivots (found afresh)
    assert set(rep.pivot_histogram) <= {1, 2, 3} and rep.n_few_supports == 0
    assert rep.pivot_histogram[3] >= 0.99 * p.n_bodies


def test_small_bed_coordination_is_six():
    from validation.measure import measure

    p = sdbd.deposit(Scene.periodic_box(S("sphere"), 4000, (12, 12), seed=2))
    m = measure(p)
    assert abs(m["z_body"] - 6.0) < 0.03
    assert 0.57 < m["phi_bulk"] < 0.59


# ------------------------------------------------------------------ the checker itself
def _sphere_packing(centers, radii=0.5, box=(10.0, 10.0), periodic=(True, True), walls=((0, 0, 1, 0),),
                    fixed=None, meta=None):
    centers = np.asarray(centers, float).reshape(-1, 3)
    n = len(centers)
    r = np.broadcast_to(np.asarray(radii, float), (n,)).copy()
    tpl = [Template(np.zeros((1, 3)), [0.5], "sphere")]
    fc, fr = (None, None) if fixed is None else fixed
    return Packing(centers, r, np.arange(n), np.zeros(n, np.int64), centers, np.tile([1.0, 0, 0, 0], (n, 1)),
                   box, periodic, tpl, body_scale=r / 0.5, walls=np.array(walls, float).reshape(-1, 4),
                   fixed_centers=fc, fixed_radii=fr, meta=meta or {})


def test_checker_accepts_a_sphere_in_a_pocket_and_on_the_floor():
    ang = np.array([90.0, 210.0, 330.0]) * math.pi / 180
    tri = np.column_stack([5 + 0.6 * np.cos(ang), 5 + 0.6 * np.sin(ang), np.full(3, 0.5)])
    top = [5.0, 5.0, 0.5 + math.sqrt(1 - 0.36)]
    rep = check_packing(_sphere_packing(np.vstack([tri, top])))
    assert rep.ok and rep.n_walls_only == 3 and rep.pivot_histogram == {1: 3, 3: 1}


@pytest.mark.parametrize("what", ["lifted", "perched", "groove", "outside", "sunk", "image overlap", "wall overlap"])
def test_checker_catches_bad_states(what):
    ang = np.array([90.0, 210.0, 330.0]) * math.pi / 180
    tri = np.column_stack([5 + 0.6 * np.cos(ang), 5 + 0.6 * np.sin(ang), np.full(3, 0.5)])
    top = np.array([5.0, 5.0, 0.5 + math.sqrt(1 - 0.36)])
    if what == "lifted":  # 1e-6 above its pocket: no contact left, free fall allowed
        rep = check_packing(_sphere_packing(np.vstack([tri, top + [0, 0, 1e-6]])))
        assert rep.n_unstable == 1 and rep.unstable_ids == (3,) and "free fall" in rep.unstable_motions[0]
    elif what == "perched":  # balanced slightly off the top of one sphere
        s = tri[0]
        d = np.array([0.01, 0.0, 1.0])
        rep = check_packing(_sphere_packing(np.vstack([s, s + d / np.linalg.norm(d)])))
        assert rep.unstable_ids == (1,) and "swing" in rep.unstable_motions[0]
    elif what == "groove":  # exactly above the groove of two (second-order descent)
        a, b = np.array([4.5, 5, 0.5]), np.array([5.5, 5, 0.5])
        rep = check_packing(_sphere_packing([a, b, [5.0, 5.0, 0.5 + math.sqrt(0.75)]]))
        assert rep.unstable_ids == (2,) and "line" in rep.unstable_motions[0]
    elif what == "outside":  # on three spheres but c outside their triangle
        s = np.array([[4.5, 5, 0.5], [5.5, 5, 0.5], [5.0, 5.0 + math.sqrt(0.75), 0.5]])
        # touching s0 and s1 with the centre on the -y side of their line: c outside
        c = np.array([5.0, 5.0 - 0.3, 0.5 + math.sqrt(1 - 0.25 - 0.09)])
        rep = check_packing(_sphere_packing(np.vstack([s, c])))
        assert 3 in rep.unstable_ids
    elif what == "sunk":  # 1e-6 into the pocket: an overlap, reported relative to the radius
        rep = check_packing(_sphere_packing(np.vstack([tri, top - [0, 0, 1e-6]])))
        assert rep.n_overlaps == 3 and 1e-6 < rep.max_overlap < 3e-6 and not rep.ok
    elif what == "image overlap":  # overlapping only through the periodic boundary
        rep = check_packing(_sphere_packing([[0.2, 5.0, 0.5], [9.3, 5.0, 0.5]]))
        # centre distance 0.9 through the boundary: overlap 0.1 = 0.2 of a radius
        assert rep.n_overlaps == 1 and rep.max_overlap == pytest.approx(0.2)
        assert rep.worst_overlap[1] == 0
        rep = check_packing(_sphere_packing([[0.2, 5.0, 0.5], [9.3, 5.0, 0.5]], periodic=(False, True)))
        assert rep.n_overlaps == 0
    else:
        rep = check_packing(_sphere_packing([[5.0, 5.0, 0.4999]]))
        assert rep.n_overlaps == 1 and rep.worst_overlap == (0, 2, 0)


def test_checker_decides_first_order_like_the_model():
    """A sphere on an incline, wedged 2e-8 uphill of the line through two spheres of a row
    (found in an SDBD bed): sliding down the incline closes both row contacts at the first-order
    rate -2.1e-8 (beyond the model's 1e-9), so the model says stable, although a finite trial of
    1e-5 steps over the 2e-16 barrier and would see both contacts open. The checker's
    first-order probe (step 1e-10) agrees with the model."""
    c = [2.775269056753318, 8.37940650482131, 1.8458181740859176]
    fixed = np.array([[2.7752690376543088, 9.37940650482131, 1.845818165179903],
                      [2.7752690376543097, 7.3794065048213096, 1.8458181651799037],
                      [1.990383470432914, 8.879406504821311, 1.4798200144092362],
                      [1.9903834704329149, 7.879406504821312, 1.4798200144092377]])
    wall = (-0.42261826174069944, 0.0, 0.9063077870366499, 0.0)
    p = _sphere_packing([c], box=(10.0, 10.0), periodic=(False, True), walls=(wall,),
                        fixed=(fixed, np.full(4, 0.5)))
    rep = check_packing(p, contact_tol=1e-9)  # the engine's touch tolerance: 27, 32 are 1.8e-8 away
    assert rep.ok and rep.pivot_histogram == {3: 1}, rep.summary()


def test_checker_counts_hanging_bodies_and_sticky_floor():
    # a dumbbell hooked over a fixed sphere: its upper sphere rests on top of the pivot, its
    # centre of mass (between the spheres) is straight below it -> hanging, stable, counted
    tpl = Template([[0.0, 0.0, 2.0], [0.0, 0.0, -2.0]], 0.5, "dumbbell")
    P = np.array([[5.0, 5.0, 5.0], [5.0, 5.0, 1.0]])
    p = Packing(P, [0.5, 0.5], [0, 0], [0], [[5.0, 5.0, 3.0]], [[1.0, 0, 0, 0]], (10.0, 10.0), (True, True), [tpl],
                fixed_centers=[[5.0, 5.0, 4.0]], fixed_radii=[0.5])
    rep = check_packing(p)
    assert rep.ok and rep.n_few_supports == 1 and rep.few_support_ids == (0,) and rep.n_degenerate == 1
    assert check_rigidity(p).ok
    # pushed 0.01 sideways at the bottom it swings back: not stable
    P2 = P.copy()
    P2[1, 0] += 0.01
    p2 = Packing(P2, [0.5, 0.5], [0, 0], [0], [P2.mean(axis=0)], [[1.0, 0, 0, 0]], (10.0, 10.0), (True, True), [tpl],
                 fixed_centers=[[5.0, 5.0, 4.0]], fixed_radii=[0.5])
    assert check_packing(p2).n_unstable == 1
    # a sphere on the floor touching a fixed sphere from the side: stable either way
    p = _sphere_packing([[5.0, 5.0, 0.5], [6.0, 5.0, 0.5]], meta={"scene": {"sticky_floor": True}})
    rep = check_packing(p)
    assert rep.ok and rep.n_sticky == 2
    # perched on top of one sphere (not touching the floor): unstable, sticky or not
    s = np.array([5.0, 5.0, 0.5])
    d = np.array([0.01, 0.0, 1.0])
    perched = np.vstack([s, s + d / np.linalg.norm(d)])
    assert check_packing(_sphere_packing(perched)).n_unstable == 1
    assert check_packing(_sphere_packing(perched, meta={"scene": {"sticky_floor": True}})).n_unstable == 1


def test_checker_rigidity_detects_a_displaced_sphere():
    p = sdbd.deposit(Scene.periodic_box(S("rod:3"), 30, (8, 8), seed=1))
    assert check_rigidity(p).ok and check_rigidity(p).max_error < 1e-12
    c = p.sphere_centers.copy()
    c[4] += [0.0, 0.0, 1e-6]
    bad = Packing(c, p.sphere_radii, p.sphere_body, p.body_template, p.body_com, p.body_quat, p.box, p.periodic,
                  p.templates, body_scale=p.body_scale, walls=p.walls)
    r = check_rigidity(bad)
    assert not r.ok and r.bad_ids == (int(p.sphere_body[4]),)
    # the rotation matrix of the checker is a rotation
    q = np.random.default_rng(0).normal(size=(10, 4))
    R = quaternion_matrix(q)
    assert np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-14)
    assert np.allclose(np.linalg.det(R), 1.0)
    for qq, RR in zip(q, R):
        assert np.allclose(RR, naive.quat_matrix_scipy(qq / np.linalg.norm(qq)), atol=1e-14)


@settings(max_examples=60)
@given(body=st.one_of(bodies(max_pivots=4), pockets(), ties()))
@example(body=_groove_against_wall())
@example(body=_corner_on_top())
def test_checker_agrees_with_the_engine_rule_on_random_bodies(body):
    """One body with exactly touching fixed spheres and walls, as a packing: the checker calls
    it stable exactly when the kernel's ``select`` finds no motion, tied and degenerate
    positions included (``ties()`` and the two examples)."""
    best, verdicts, _, _ = naive.select(body.c, body.P, body.A, body.contacts)
    if not all(v["allowed"] is not None and "degenerate" not in mo.label for mo, v in verdicts):
        event("naive test undecided or degenerate")
    if any("other sense" in mo.label and v["allowed"] for mo, v in verdicts):
        event("tied sense")
    kind = body.select(0)[0]
    if len(contained_spheres(body.P, body.A)):  # coincident spheres: a template refuses them
        with pytest.raises(ValueError, match="inside sphere"):
            Template(body.P - body.c, body.A, "b")
        return
    fpos = body.fpos if len(body.frad) else None
    p = Packing(body.P, body.A, np.zeros(body.m, np.int64), [0], [body.c], [[1.0, 0, 0, 0]], (50.0, 50.0),
                (False, False), [Template(body.P - body.c, body.A, "b")], walls=body.walls,
                fixed_centers=fpos, fixed_radii=body.frad if len(body.frad) else None)
    rep = check_packing(p)
    # random bodies may touch or cut their fixed spheres and walls with spheres other than the
    # listed contacts: only bodies whose independent contact set is the listed one are compared
    assume(rep.n_overlaps == 0 and rep.n_contacts == body.nk)
    event("stable" if kind < 0 else "moving")
    assert (rep.n_unstable == 0) == (kind < 0), (kind, rep.summary())


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([1.0, 3.0, 50.0]), st.booleans())
def test_checker_pair_search_finds_exactly_the_touching_pairs(seed, ratio, fixed):
    """The checker's pair search (per pair of radius classes) against trying every pair and image."""
    from sdbd.verify import _touching_pairs, _wrap
    rng = np.random.default_rng(seed)
    box, per = np.array([7.0, 5.0]), np.array([True, bool(seed % 2)])
    n = 40
    r = np.where(rng.random(n) < 0.2, 0.5 * ratio / 4, 0.5) * rng.uniform(0.8, 1.2, n)
    q = _wrap(rng.uniform([0, 0, 0], [7, 5, 4], (n, 3)), box, per)
    if fixed:
        t_rad = rng.uniform(0.2, 1.5, 15)
        t = _wrap(rng.uniform([0, 0, 0], [7, 5, 1], (15, 3)), box, per)
    else:
        t, t_rad = q, r
    i, pts, src = _touching_pairs(q, r, t, t_rad, box, per, slack=1.3)
    got = sorted((int(a), int(b), *map(float, p)) for a, b, p in zip(i, src, pts))
    want = naive.touching_pairs(q, r, t, t_rad, box, per, 1.3)
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert g[:2] == w[:2] and np.allclose(g[2:], w[2:], atol=1e-12)


def test_checker_on_a_one_to_fifty_bed_matches_the_single_cutoff_search(monkeypatch):
    """Size classes change how pairs are found, not which: the report is the same as with one
    class (one cutoff set by the largest sphere, the old search)."""
    import sdbd.verify as verify
    sc = Scene.periodic_box([(parse_shape("sphere", diameter=0.1), 0.998), (parse_shape("sphere", diameter=5.0), 0.002)],
                            2000, (6.0, 6.0), seed=3)
    p = sdbd.deposit(sc)
    rep = check_packing(p)
    assert rep.ok, rep.summary()
    monkeypatch.setattr(verify, "_size_classes", lambda r: np.zeros(len(r), dtype=np.int64))
    one = check_packing(p)
    assert rep.summary() == one.summary()


@pytest.mark.parametrize("shape,n,k", [("sphere", 3000, 400), ("rod:3", 400, 60)])
def test_top_slab_checks_like_the_whole_bed_and_catches_a_moved_body(shape, n, k):
    """``top_slab`` (how the 10^7-sphere bed is checked): the last bodies with the earlier ones
    that can touch them as fixed spheres. The recorded contacts are re-indexed (a wrong index
    would be a recorded contact that does not touch), the supports found are those of the whole
    bed, and a body moved off its supports or into its neighbour is caught."""
    from sdbd.verify import top_slab
    p = sdbd.deposit(Scene.periodic_box(parse_shape(shape), n, (6, 6), seed=7))
    whole = check_packing(p)
    slab = top_slab(p, k)
    assert slab.n_bodies == k and slab.meta["slab_first_body"] == n - k
    assert np.array_equal(slab.support_count(), p.support_count()[n - k:])
    rep = check_packing(slab)
    assert whole.ok and rep.ok, rep.summary()
    assert rep.n_bad_recorded == 0 and rep.n_contacts == int(p.support_count()[n - k:].sum())
    off = slab.body_offsets
    for dz, what in ((1e-3, "n_unstable"), (-1e-3, "n_overlaps")):
        c = np.array(slab.sphere_centers)
        c[off[k - 1]:off[k], 2] += dz  # the last body, lifted or pushed down
        com = np.array(slab.body_com)
        com[k - 1, 2] += dz
        moved = Packing(c, slab.sphere_radii, slab.sphere_body, slab.body_template, com, slab.body_quat,
                        slab.box, slab.periodic, slab.templates, body_scale=slab.body_scale, walls=slab.walls,
                        fixed_centers=slab.fixed_centers, fixed_radii=slab.fixed_radii,
                        contact_offset=slab.contact_offset, contact_sphere=slab.contact_sphere,
                        contact_kind=slab.contact_kind, contact_index=slab.contact_index, meta=slab.meta)
        assert getattr(check_packing(moved), what) >= 1, what
    with pytest.raises(ValueError, match="n_bodies"):
        top_slab(p, 0)


def test_wide_size_ratios_use_a_fine_grid_level_and_give_the_same_bed_in_both_kernels():
    """Radii 1:50: the small spheres get a grid level of their own size (a body then examines a
    few hundred candidates, not a share of every small sphere), both kernels still agree bit
    for bit and the bed passes the checker. A multisphere body with radii 1:6 takes the
    general kernel's two-level path."""
    deposit_module = importlib.import_module("sdbd.deposit")
    sc = Scene.periodic_box([(parse_shape("sphere", diameter=0.1), 0.998), (parse_shape("sphere", diameter=5.0), 0.002)],
                            3000, (6.0, 6.0), seed=5)
    st = deposit_module._State(sc)
    assert st.gi.shape[0] == 2 and st.gf[0, 9] == pytest.approx(0.1) and st.gf[0, 5] == pytest.approx(0.2)
    fast, general = sdbd.deposit(sc), sdbd.deposit(sc, fast_path=False)
    for key in ("sphere_centers", "sphere_radii", "contact_offset", "contact_kind", "contact_index"):
        assert np.array_equal(getattr(fast, key), getattr(general, key)), key
    assert fast.meta["counters"] == general.meta["counters"]
    assert fast.meta["counters"]["candidates_examined"] / fast.n_bodies < 1000
    assert_ok(fast, check_packing(fast))
    bumpy = Template([[0, 0, 0], [0, 0, 0.55]], [0.6, 0.1], name="bumpy")
    sc2 = Scene.periodic_box(bumpy, 300, (5.0, 5.0), seed=2)
    assert deposit_module._State(sc2).gi.shape[0] == 2
    p, rep = deposit_and_check(sc2)
    assert_ok(p, rep)
