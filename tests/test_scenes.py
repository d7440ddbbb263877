"""Small scenes with known answers, run through ``sdbd.deposit`` with prescribed drop positions
and orientations, and checked against the analytic end state (and ``sdbd.verify``)."""
from __future__ import annotations

import math

import numpy as np
import pytest

import sdbd
from sdbd import Scene, Template, Wall, parse_shape
from sdbd.verify import check_packing, check_rigidity

SPHERE = parse_shape("sphere")
ID = [[1.0, 0.0, 0.0, 0.0]]


def run(scene, xy, q=None):
    p = sdbd.deposit(scene, drop_xy=xy, drop_orientations=q)
    rep = check_packing(p)
    assert rep.ok, rep.summary()
    assert check_rigidity(p).ok
    return p, rep


def gaps_to(p, centers, radii):
    """Gap of every body sphere to every given sphere."""
    d = np.linalg.norm(p.sphere_centers[:, None, :] - np.asarray(centers)[None], axis=2)
    return d - p.sphere_radii[:, None] - np.asarray(radii)[None]


# ------------------------------------------------------------------------ single spheres
@pytest.mark.parametrize("offset", [(0.3, 0.1), (-0.05, 0.4), (0.7, -0.6), (1e-3, 0.0)])
def test_sphere_rolls_off_one_fixed_sphere_onto_the_floor(offset):
    s = np.array([5.0, 5.0, 0.5])
    sc = Scene.periodic_box(SPHERE, 1, (10, 10), fixed_centers=[s], fixed_radii=[0.5])
    p, rep = run(sc, [s[:2] + offset])
    c = p.body_com[0]
    d = np.array(offset) / np.linalg.norm(offset)
    # it swings about s in the vertical plane of the drop offset until its centre is at the
    # pivot's height, which is the floor contact: c = s + (d, 0) at unit distance
    np.testing.assert_allclose(c, [s[0] + d[0], s[1] + d[1], 0.5], atol=1e-9)
    assert abs(gaps_to(p, [s], [0.5])[0, 0]) < 1e-9
    assert sorted(p.contact_kind.tolist()) == [1, 2]  # the fixed sphere and the floor


def test_sphere_rolls_off_a_floating_sphere_and_falls_to_the_floor():
    s = np.array([5.0, 5.0, 3.0])
    sc = Scene.periodic_box(SPHERE, 1, (10, 10), fixed_centers=[s], fixed_radii=[0.5])
    p, _ = run(sc, [[5.3, 5.4]])
    d = np.array([0.3, 0.4]) / 0.5
    # released at the equator of s (horizontal distance 1), then free fall straight down
    np.testing.assert_allclose(p.body_com[0], [5 + d[0], 5 + d[1], 0.5], atol=1e-9)
    assert p.contact_kind.tolist() == [2]
    assert p.meta["counters"]["releases"] >= 1


def test_sphere_rolls_into_the_groove_of_two_and_off_it():
    s = np.array([[4.5, 5.0, 0.5], [5.5, 5.0, 0.5]])
    sc = Scene.periodic_box(SPHERE, 1, (10, 10), fixed_centers=s, fixed_radii=[0.5, 0.5])
    p, _ = run(sc, [[5.1, 5.05]])
    # lands on the right sphere, swings into the groove, rolls along it (about the line s1 s2)
    # down to the floor on the +y side: c = (5, 5 + sqrt(3)/2, 0.5), touching both and the floor
    np.testing.assert_allclose(p.body_com[0], [5.0, 5.0 + math.sqrt(0.75), 0.5], atol=1e-9)
    assert np.all(np.abs(gaps_to(p, s, [0.5, 0.5])) < 1e-9)
    assert sorted(p.contact_kind.tolist()) == [1, 1, 2]


@pytest.mark.parametrize("side, xy", [(1.0, (5.02, 5.01)), (1.2, (4.9, 5.1))])
def test_sphere_rests_in_the_pocket_of_three(side, xy):
    # an equilateral triangle of fixed spheres (floating: no floor involved)
    ang = np.array([90.0, 210.0, 330.0]) * math.pi / 180
    R = side / math.sqrt(3)
    s = np.column_stack([5 + R * np.cos(ang), 5 + R * np.sin(ang), np.full(3, 2.0)])
    sc = Scene.periodic_box(SPHERE, 1, (10, 10), fixed_centers=s, fixed_radii=[0.5] * 3, floor=False)
    p, rep = run(sc, [xy])
    height = 2.0 + math.sqrt(1.0 - R * R)
    np.testing.assert_allclose(p.body_com[0], [5.0, 5.0, height], atol=1e-9)
    assert p.support_count().tolist() == [3]
    assert rep.pivot_histogram == {3: 1}


def test_sphere_outside_the_triangle_rolls_out():
    ang = np.array([90.0, 210.0, 330.0]) * math.pi / 180
    s = np.column_stack([5 + 0.6 * np.cos(ang), 5 + 0.6 * np.sin(ang), np.full(3, 0.5)])
    sc = Scene.periodic_box(SPHERE, 1, (10, 10), fixed_centers=s, fixed_radii=[0.5] * 3)
    p, _ = run(sc, [[5.0, 6.0]])  # above the top sphere, outside the triangle
    assert p.body_com[0, 2] < 1.0  # ends at floor level, not in the pocket


# ------------------------------------------------------------------------------ bodies
def test_rod_lying_flat_lands_flat():
    rod = parse_shape("rod:3")
    sc = Scene.periodic_box(rod, 1, (10, 10))
    p, rep = run(sc, [[5.0, 5.0]], ID)
    # all three spheres touch the floor at once (tied contacts)
    np.testing.assert_allclose(p.sphere_centers[:, 2], 0.5, atol=1e-12)
    assert p.support_count().tolist() == [3] and set(p.contact_kind.tolist()) == {2}
    assert rep.n_walls_only == 1 and p.meta["counters"]["frozen_walls_only"] == 1


def test_rod_falling_slightly_tilted_stops_on_its_lower_end():
    """docs/model.md section 3: a body whose only contact is the horizontal floor cannot descend (a wall
    is a pivot at infinity; sliding on a horizontal wall is no motion), so a tilted rod stops on
    its first floor contact."""
    a = math.radians(5.0)
    q = [[math.cos(a / 2), 0.0, math.sin(a / 2), 0.0]]  # 5 degrees about y
    p, rep = run(Scene.periodic_box(parse_shape("rod:3"), 1, (10, 10)), [[5.0, 5.0]], q)
    z = np.sort(p.sphere_centers[:, 2])
    assert abs(z[0] - 0.5) < 1e-12 and z[2] > 0.5 + 0.15
    assert p.support_count().tolist() == [1]
    assert rep.n_walls_only == 1 and rep.n_unstable == 0


def _hook():
    """An arch of three spheres with two long legs hanging at x = ±1.6 (not touching the pivot
    below the arch): its centre of mass is far below the top sphere."""
    pts = [(-1.0, 0, 0), (0.0, 0, 0), (1.0, 0, 0)]
    pts += [(sx * 1.6, 0, -k) for sx in (-1, 1) for k in (0.6, 1.6, 2.6, 3.6)]
    return Template(np.array(pts, float), 0.5, name="hook")


@pytest.mark.parametrize("dx", [0.0, 0.12, -0.3])
def test_hook_hangs_below_a_single_pivot(dx):
    hook = _hook()
    s = np.array([5.0, 5.0, 8.0])
    sc = Scene.periodic_box(hook, 1, (12, 12), fixed_centers=[s], fixed_radii=[0.5])
    # the template is re-centred on its centre of mass: drop so that the arch top (sphere 1)
    # is dx beside the pivot
    top = hook.centers[1]
    p, rep = run(sc, [[s[0] + dx - top[0], s[1] - top[1]]], ID)
    c = p.body_com[0]
    # it swings about s until c is straight below s (bottom of the arc) and hangs there
    assert math.hypot(c[0] - s[0], c[1] - s[1]) < 1e-9 and c[2] < s[2]
    assert p.support_count().tolist() == [1] and p.contact_kind.tolist() == [1]
    assert p.meta["counters"]["frozen_one_pivot"] == 1
    assert rep.n_few_supports == 1 and rep.n_unstable == 0
    if dx:
        assert p.meta["counters"]["bottom_events"] >= 1


def test_body_slides_down_an_incline_into_a_corner():
    a = 30.0
    walls = [Wall.inclined(a), Wall((1.0, 0.0, 0.0), 0.0)]
    sc = Scene(SPHERE, 1, (10, 10), periodic=(False, True), walls=walls, floor=False)
    p, rep = run(sc, [[6.0, 5.0]])
    # touching the stop wall x = 0 and the incline: z = (r + r sin a) / cos a
    r = 0.5
    np.testing.assert_allclose(p.body_com[0], [r, 5.0, (r + r * math.sin(math.radians(a))) / math.cos(math.radians(a))],
                               atol=1e-9)
    assert sorted(p.contact_index.tolist()) == [0, 1] and set(p.contact_kind.tolist()) == {2}
    assert rep.n_walls_only == 1 and rep.n_unstable == 0


def test_cube_slides_down_an_incline_into_a_corner():
    cube = parse_shape("cube:2")
    a = math.radians(20.0)
    # rotated about y by the incline angle so that a face lies flat on the incline
    q = [[math.cos(-a / 2), 0.0, math.sin(-a / 2), 0.0]]
    sc = Scene(cube, 1, (10, 10), periodic=(False, True), walls=[Wall.inclined(20.0), Wall((1.0, 0, 0), 0.0)],
               floor=False)
    p, rep = run(sc, [[6.0, 5.0]], q)
    m = np.array(Wall.inclined(20.0).normal)
    gaps = p.sphere_centers @ m - 0.5
    assert np.sum(np.abs(gaps) < 1e-9) == 4  # a face on the incline
    assert np.min(p.sphere_centers[:, 0]) == pytest.approx(0.5, abs=1e-9)  # against the stop
    assert rep.n_unstable == 0


# --------------------------------------------------------------------------- sticky floor
def test_sticky_floor_freezes_at_the_first_floor_contact():
    fc, fr = sdbd.rough_floor((8, 8), diameter=0.6, seed=1, density=0.4)
    kw = dict(count=60, base=(8, 8), seed=2, fixed_centers=fc, fixed_radii=fr)
    sticky = sdbd.deposit(Scene.periodic_box(parse_shape("rod:3"), sticky_floor=True, **kw))
    rep = check_packing(sticky)
    assert rep.ok and rep.settings["sticky_floor"]
    touching = {int(b) for b, k in zip(np.repeat(np.arange(sticky.n_bodies), sticky.support_count()),
                                       sticky.contact_kind) if k == 2}
    assert sticky.meta["counters"]["sticky_freezes"] == len(touching) == rep.n_sticky > 0
    # a body touching the floor in a sticky scene stops with its first floor contact: exactly
    # one floor contact event happened for it, so all its floor contacts come from one event
    plain = sdbd.deposit(Scene.periodic_box(parse_shape("rod:3"), **kw))
    assert check_packing(plain).ok


def test_sticky_floor_stops_a_body_sliding_on_the_floor_side_wall():
    # a sphere sliding down a vertical wall (kind 4) reaches the floor: frozen either way
    walls = [Wall((1.0, 0.0, 0.0), 0.0)]
    for sticky in (False, True):
        sc = Scene(SPHERE, 1, (10, 10), periodic=(False, True), walls=walls, sticky_floor=sticky)
        p, _ = run(sc, [[0.5, 5.0]])
        np.testing.assert_allclose(p.body_com[0], [0.5, 5.0, 0.5], atol=1e-12)


# -------------------------------------------------------------------------- failures
def test_sphere_missing_everything_raises_a_clear_error():
    sc = Scene(SPHERE, 1, (10, 10), floor=False, fixed_centers=[[2.0, 2.0, 0.5]], fixed_radii=[0.5])
    with pytest.raises(sdbd.DepositionError, match=r"body 0 fell below everything"):
        sdbd.deposit(sc, drop_xy=[[8.0, 8.0]])


@pytest.mark.parametrize("make, msg", [
    (lambda: Scene(SPHERE, 1, (10, 10), fixed_centers=[[1.0, 1.0, math.nan]], fixed_radii=[0.5]), "NaN"),
    (lambda: Scene(SPHERE, 1, (10, 10), fixed_centers=[[1.0, 1.0, 0.5]], fixed_radii=[-0.5]), "positive"),
    (lambda: Scene(SPHERE, 1, (10, 10), fixed_centers=[[1.0, 1.0, 0.5]], fixed_radii=[0.0]), "positive"),
    (lambda: Scene(SPHERE, 1, (10, 10), fixed_centers=[[1.0, 1.0, 0.5]], fixed_radii=None), "together"),
    (lambda: Template([[0.0, 0.0, math.nan]], [0.5]), "NaN"),
    (lambda: Template([[0.0, 0.0, 0.0]], [-0.5]), "radii must be > 0"),
    (lambda: Scene(parse_shape("rod:12"), 1, (10, 10)), "wider than the periodic base"),
    (lambda: Scene(parse_shape("rod:5"), 1, (20, 4)), "wider than the periodic base length y"),
    (lambda: parse_shape("blob:3"), "unknown shape"),
    (lambda: parse_shape("rod:x"), "malformed shape spec"),
    (lambda: Scene(SPHERE, -1, (10, 10)), "count"),
    (lambda: Scene(SPHERE, 1, (10, math.nan)), "base"),
    (lambda: Scene(SPHERE, 1, (10, -1)), "base"),
    (lambda: Wall((1.0, 1.0, 0.0), 0.0), "unit vector"),
    (lambda: Wall((0.0, 0.0, 1.0), math.inf), "offset"),
    (lambda: Scene(SPHERE, 1, (10, 10), floor=False), "fall forever"),
    (lambda: Scene(SPHERE, 1, (10, 10), floor=False, sticky_floor=True,
                   fixed_centers=[[1, 1, 1]], fixed_radii=[0.5]), "sticky_floor needs the floor"),
])
def test_bad_inputs_raise_value_errors_naming_the_problem(make, msg):
    with pytest.raises(ValueError, match=msg):
        make()


@pytest.mark.parametrize("kw, msg", [
    (dict(drop_xy=[[math.inf, 1.0]]), "drop_xy contains inf"),
    (dict(drop_xy=[[1.0, 1.0], [2.0, 2.0]]), "drop_xy has 2 rows"),
    (dict(drop_orientations=[[0.0, 0.0, 0.0, 0.0]]), "zero quaternion"),
    (dict(chunk=0), "chunk"),
])
def test_bad_deposit_arguments(kw, msg):
    with pytest.raises(ValueError, match=msg):
        sdbd.deposit(Scene.periodic_box(SPHERE, 1, (10, 10)), **kw)


def test_deposit_needs_a_scene():
    with pytest.raises(TypeError, match="Scene"):
        sdbd.deposit({"count": 3})


# ------------------------------------------------ degenerate cases (each once broke the engine)
@pytest.mark.parametrize("scene_kind", ["corner", "groove"])
def test_tied_sense_next_to_a_wall_does_not_freeze_the_body(scene_kind):
    """c exactly above the axis through a sphere pivot and a wall (corner) or through two sphere
    pivots (groove), both senses equally steep, one of them blocked by the wall. Until the
    engine retried the other sense, the drawn sense was rejected for half the seeds and the
    body froze perched (found by the independent check in a walled box)."""
    perched = []
    for seed in range(10):
        if scene_kind == "corner":
            # a sphere dropped into the corner x = 0, y = 8 onto a fixed sphere in that corner
            sc = Scene.walled_box(SPHERE, 1, (8, 8), seed=seed, fixed_centers=[[1.0, 7.5, 0.5]], fixed_radii=[0.5])
            p = sdbd.deposit(sc, drop_xy=[[0.5, 7.5]])
        else:
            # a sphere dropped into the groove of two fixed spheres lying against the wall x = 0
            sc = Scene(SPHERE, 1, (10, 10), periodic=(False, True), walls=[Wall((1, 0, 0), 0.0)], seed=seed,
                       fixed_centers=[[0.5, 4.5, 0.5], [0.5, 5.5, 0.5]], fixed_radii=[0.5, 0.5])
            p = sdbd.deposit(sc, drop_xy=[[0.5, 5.0]])
        if p.body_com[0, 2] > 1.0 or not check_packing(p).ok:
            perched.append(seed)
    # expected: it rolls along the wall, away from the blocking side, down to the floor
    assert perched == [], f"frozen perched (unstable by the independent check) for seeds {perched}"


def test_release_coinciding_with_a_floor_contact():
    """A sphere rolling off a fixed sphere that sits 2e-16 above the floor reaches the pivot's
    height (release) 2e-16 rad before the floor: the floor contact must still be found (missing
    it, the sphere falls through the floor: 'fell below everything')."""
    s = [10.186500912929056, 18.12550844085034, 0.5000000000000002]
    sc = Scene.periodic_box(SPHERE, 1, (20, 20), fixed_centers=[s], fixed_radii=[0.5])
    p, _ = run(sc, [[10.061025838413942, 17.66151996623472]])
    assert abs(p.body_com[0, 2] - 0.5) < 1e-12


def test_release_coinciding_with_a_sphere_contact():
    """Six spheres of a crystalline patch where a pair rotation's release and a new sphere
    contact coincide to 4e-16 rad (a body sphere touches two fixed spheres at once,
    docs/model.md section 6): the new contact must join (missing it, the body passes into the
    sphere, overlap 0.96 of a radius)."""
    fc = [[18.048624717272507, 4.343319899484741, 0.5], [19.018839427338687, 4.101073297091238, 0.5],
          [18.323940360652355, 3.3819660122453223, 0.5000000000000001],
          [18.74352378395884, 5.062427184330657, 0.5000000000000002],
          [19.06247643161118, 3.3635987578706046, 1.1739637348251288],
          [18.603662642856676, 4.502273460302213, 1.3164965809277263]]
    sc = Scene.periodic_box(SPHERE, 1, (20, 20), fixed_centers=fc, fixed_radii=[0.5] * 6)
    p, rep = run(sc, [[18.625867782122427, 4.25853579749737]])
    assert rep.max_overlap < 2e-8


def test_duplicated_fixed_sphere():
    # one fixed sphere given twice would be two pivots at one point (no rotation axis): the
    # scene refuses it and names the centre, before any deposition
    with pytest.raises(ValueError, match=r"duplicate centre \[5\.0, 5\.0, 0\.5\]"):
        Scene.periodic_box(SPHERE, 1, (10, 10), fixed_centers=[[5, 5, 0.5], [1, 1, 0.5], [5, 5, 0.5]],
                           fixed_radii=[0.5, 0.5, 0.5])
    # distinct centres are accepted, and the body rolls off the single fixed sphere
    sc = Scene.periodic_box(SPHERE, 1, (10, 10), fixed_centers=[[5, 5, 0.5], [1, 1, 0.5]], fixed_radii=[0.5, 0.5])
    p, _ = run(sc, [[5.2, 5.0]])
    np.testing.assert_allclose(p.body_com[0], [6.0, 5.0, 0.5], atol=1e-9)


@pytest.mark.parametrize("fast", [True, False])
def test_bodies_beyond_the_grid_are_still_obstacles(fast):
    # open base [0, 2]^2 without side walls: the grid spans x in [-1, 3]; drop two spheres at
    # x = 5 and 5.2: the second must land on the first and roll off it (to x = 6.2 - ... )
    sc = Scene(SPHERE, 2, (2, 2), periodic=(False, False))
    p = sdbd.deposit(sc, drop_xy=[[5.0, 1.0], [5.2, 1.0]], fast_path=fast)
    rep = check_packing(p)
    # expected: second sphere on the floor touching the first at (6, 1, 0.5); got (5.2, 1, 0.5),
    # an overlap of 1.6 radii
    np.testing.assert_allclose(p.body_com[1], [6.0, 1.0, 0.5], atol=1e-9)
    assert rep.ok, rep.summary()


def test_open_base_pile():
    p = sdbd.deposit(Scene(SPHERE, 200, (4, 4), periodic=(False, False), seed=1))
    rep = check_packing(p)
    assert rep.ok, rep.summary()
