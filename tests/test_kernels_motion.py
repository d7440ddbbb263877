"""Motion kernels (``sdbd/_kernels/motion.py``): velocities, contact rates, motion building and
the selection rule, against brute-force twins in ``tests/naive.py``.

The naive selection enumerates the candidate motions of the model (docs/model.md section 3), applies
each one to the body for two finite steps (1e-5 and 1e-3 of the fastest point's travel) and
classifies every decisive quantity (the height of ``c``, the gap of every non-kept contact)
by Richardson extrapolation: first order when ``|rate| >= 1e-6``, second order (sign of the
curvature, ``|κ| >= 1e-3``) when ``|rate| <= 1e-7``, undecided otherwise. The kernel decides
at ``1e-9``; the band in between is where a finite test cannot agree with a first-order one,
and candidates falling in it make the example "ambiguous": only the kernel's own choice is
then checked (it must not be a motion the naive test rejects).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, event, example, given, settings
from hypothesis import strategies as st

import naive
from compiled import compiled
from sdbd._kernels import motion as _motion
from sdbd._kernels import rng as _rng
from sdbd._kernels import state as S

MO = compiled(_motion)
RNG = compiled(_rng)

TOL = 1e-9
TRIAL = 0.01
MARGIN = 1e-4
EX = 150
#: the run parameters the selection reads (its tolerances; the other fields are not used)
PRM = S.Params(max_events=0, guard_policy=0, sticky_wall=-1, max_redrops=0, tol_touch=0.0, tol_rate=TOL, tol_steep=TOL,
               trial=TRIAL, overlap_bound=0.0, margin=0.0)

coord = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)


@st.composite
def unit(draw, zmin=-1.0):
    """A unit vector with ``z >= zmin``, uniform on that cap (drawn, not filtered)."""
    z = draw(st.floats(zmin, 1.0))
    phi = draw(st.floats(0.0, 2 * math.pi))
    rho = math.sqrt(max(0.0, 1.0 - z * z))
    return np.array([rho * math.cos(phi), rho * math.sin(phi), z])


class Body:
    """A body with exactly touching contacts, in both the kernel's flat arrays and the naive
    twin's lists."""

    def __init__(self, c, P, A, contacts):
        self.c = np.asarray(c, float)
        self.P = np.asarray(P, float)
        self.A = np.asarray(A, float)
        self.m = len(A)
        self.contacts = contacts  # [(i, ("s", q, b)) | (i, ("w", m, h))]
        fpos, frad, walls = [], [], []
        ck_sphere, ck_other = [], []
        for i, ob in contacts:
            ck_sphere.append(i)
            if ob[0] == "s":
                key = next((j for j, q in enumerate(fpos) if np.array_equal(q, ob[1]) and frad[j] == ob[2]), None)
                if key is None:
                    fpos.append(np.asarray(ob[1], float))
                    frad.append(ob[2])
                    key = len(fpos) - 1
                ck_other.append(key)
            else:
                key = next((w for w, row in enumerate(walls) if np.array_equal(row, [*ob[1], ob[2]])), None)
                if key is None:
                    walls.append([*ob[1], ob[2]])
                    key = len(walls) - 1
                ck_other.append(-1 - key)
        self.fpos = np.array(fpos, float).reshape(-1, 3)
        self.frad = np.array(frad, float)
        self.walls = np.array(walls, float).reshape(-1, 4)
        nk = len(contacts)
        self.nk = nk
        self.ck_sphere = np.array(ck_sphere, np.int64)
        self.ck_other = np.array(ck_other, np.int64)
        self.ck_sx = np.zeros(nk)
        self.ck_sy = np.zeros(nk)
        groups, g_other = [], []
        for o in self.ck_other:
            if o not in g_other:
                g_other.append(o)
            groups.append(g_other.index(o))
        self.ck_group = np.array(groups, np.int64)
        self.g_other = np.array(g_other, np.int64)
        self.ng = len(g_other)
        self.g_sx = np.zeros(self.ng)
        self.g_sy = np.zeros(self.ng)
        self.bscale = float(np.max(np.linalg.norm(self.P - self.c, axis=1) + self.A))
        # the kernel's records (sdbd/_kernels/state.py) of the body, its contacts, pivots and obstacles
        self.moving = S.Moving(self.P, self.A, self.c, self.m, self.bscale)
        self.ck = S.Contacts(self.ck_sphere, self.ck_other, self.ck_sx, self.ck_sy, self.ck_group)
        self.pv = S.Pivots(self.g_other, self.g_sx, self.g_sy)
        self.fixed = S.Fixed(self.fpos, self.frad, np.array([len(self.frad), -1], np.int64))

    def __repr__(self):
        cs = ", ".join(f"({i}, ({ob[0]!r}, np.array({np.asarray(ob[1]).tolist()!r}), {float(ob[2])!r}))"
                       for i, ob in self.contacts)
        return (f"Body({self.c.tolist()!r}, {self.P.tolist()!r}, {self.A.tolist()!r}, [{cs}])")

    def select(self, seed=0):
        counters = np.zeros(MO.N_COUNTERS, np.int64)
        st_ = RNG.stream(seed, 0, 0)
        kind, g1, g2, mv = MO.select(self.moving, self.ck, self.nk, self.pv, self.ng, self.fixed, self.walls, PRM,
                                     st_, counters)
        return int(kind), int(g1), int(g2), np.array(mv, float), counters

    def naive_groups(self):
        return [int(g) for g in self.ck_group]

    def judge(self, mo):
        return naive.judge(mo, self.c, self.P, self.A, self.contacts, self.naive_groups())


@st.composite
def bodies(draw, max_pivots=4):
    m = draw(st.integers(1, 4))
    c = np.array([draw(coord), draw(coord), draw(st.floats(2.0, 4.0))])
    P = np.array([c + (np.array([draw(coord), draw(coord), draw(coord)]) * 0.6 if i else 0.0) for i in range(m)])
    A = np.array([draw(st.floats(0.3, 0.7)) for _ in range(m)])
    # the centre of mass need not be a sphere centre
    c = c + np.array([draw(coord), draw(coord), draw(coord)]) * 0.2
    npiv = draw(st.integers(0, max_pivots))
    contacts = []
    for _ in range(npiv):
        i = draw(st.integers(0, m - 1))
        if draw(st.integers(0, 4)) < 4:
            n = draw(unit(zmin=-1.0))
            if n[2] > 0.3:
                n = n * np.array([1, 1, -1])  # supports mostly from below
            b = draw(st.floats(0.3, 1.0))
            q = P[i] + (A[i] + b) * n
            contacts.append((i, ("s", q, b)))
            j = (i + 1) % m
            if draw(st.integers(0, 9)) == 0 and m > 1 and all(k != j for k, _ in contacts):
                # a second body sphere on the same fixed sphere (same pivot)
                dirn = P[j] - q
                P[j] = q + dirn / np.linalg.norm(dirn) * (A[j] + b)
                contacts.append((j, ("s", q, b)))
        else:
            mm = draw(unit(zmin=-0.2))
            h = float(mm @ P[i] - A[i])
            contacts.append((i, ("w", mm, h)))
    return _distinct_pivots(Body(c, P, A, contacts))


def _distinct_pivots(body):
    # concentric fixed spheres make two pivots at one point (Scene now refuses duplicated
    # centres, test_scenes.py::test_duplicated_fixed_sphere); (nearly) parallel walls touched
    # together are one plane given twice, whose second copy is exactly neutral to every motion
    # keeping the first: decided by round-off in the engine's trial step, by nothing here
    if len(body.fpos) > 1:
        d = np.linalg.norm(body.fpos[:, None] - body.fpos[None], axis=2) + np.eye(len(body.fpos))
        assume(d.min() > 1e-9)
    w = body.walls[:, :3]
    for i in range(len(w)):
        for j in range(i + 1, len(w)):
            assume(np.linalg.norm(np.cross(w[i], w[j])) > 1e-6)
    return body


@st.composite
def pockets(draw):
    """A body resting on three supports from below spread in azimuth (stable or not depending
    on where c is), sometimes with a wall contact too."""
    m = draw(st.integers(1, 3))
    c0 = np.array([draw(coord), draw(coord), 3.0])
    P = np.array([c0 + (np.array([draw(coord), draw(coord), draw(coord) * 0.3]) * 0.5 if i else 0.0)
                  for i in range(m)])
    A = np.array([draw(st.floats(0.3, 0.7)) for _ in range(m)])
    phi0 = draw(st.floats(0, 2 * math.pi))
    contacts = []
    for k in range(3):
        i = draw(st.integers(0, m - 1))
        phi = phi0 + 2 * math.pi * k / 3 + draw(st.floats(-0.5, 0.5))
        nz = -draw(st.floats(0.3, 0.95))
        n = np.array([math.cos(phi) * math.sqrt(1 - nz * nz), math.sin(phi) * math.sqrt(1 - nz * nz), nz])
        b = draw(st.floats(0.3, 1.0))
        contacts.append((i, ("s", P[i] + (A[i] + b) * n, b)))
    if draw(st.booleans()):
        i = draw(st.integers(0, m - 1))
        mm = draw(unit(zmin=-0.2))
        contacts.append((i, ("w", mm, float(mm @ P[i] - A[i]))))
    c = P.mean(axis=0) + np.array([draw(coord), draw(coord), draw(coord)]) * 0.1
    return _distinct_pivots(Body(c, P, A, contacts))


@st.composite
def ties(draw):
    """Bodies in the degenerate positions where engine bugs were found: ``c`` exactly above a
    single pivot (every horizontal swing axis equally steep) or exactly in the vertical plane
    of a two-pivot axis (both senses equal to first order), sometimes also touching a wall
    that blocks some of the tied choices; one to three spheres, ``c`` on the tie."""
    A = draw(st.floats(0.3, 0.7))
    s1 = np.array([draw(coord), draw(coord), 0.0])
    b1 = draw(st.floats(0.3, 1.0))
    if draw(st.booleans()):
        # c straight above the pivot s1
        p = s1 + np.array([0.0, 0.0, A + b1])
        contacts = [(0, ("s", s1, b1))]
    else:
        # a second fixed sphere; the body sphere in the vertical plane through s1 s2, above the axis
        az = draw(st.floats(0.0, 2 * math.pi))
        b2 = draw(st.floats(0.3, 1.0))
        dist = draw(st.floats(0.3, 0.95)) * (2 * A + b1 + b2)
        h = (1 if draw(st.booleans()) else 0) * draw(st.floats(-0.5, 0.5)) * dist
        e = np.array([math.cos(az), math.sin(az), 0.0])
        s2 = s1 + e * math.sqrt(max(dist * dist - h * h, 1e-6)) + np.array([0.0, 0.0, h])
        d = np.linalg.norm(s2 - s1)
        t = (s2 - s1) / d
        r1, r2 = A + b1, A + b2
        x = (d * d + r1 * r1 - r2 * r2) / (2 * d)  # along the axis from s1
        assume(r1 * r1 - x * x > 1e-6)
        up = np.array([0.0, 0.0, 1.0]) - t[2] * t
        up /= np.linalg.norm(up)
        p = s1 + x * t + math.sqrt(r1 * r1 - x * x) * up
        contacts = [(0, ("s", s1, b1)), (0, ("s", s2, b2))]
    # more body spheres stacked straight above (c stays on the tie's vertical line or plane)
    m = draw(st.integers(1, 3))
    P = np.array([p + np.array([0.0, 0.0, 2 * A * 0.9 * i]) for i in range(m)])
    c = P.mean(axis=0)
    if draw(st.booleans()):
        mm = draw(unit(zmin=-0.2))
        contacts.append((0, ("w", mm, float(mm @ P[0] - A))))
    return _distinct_pivots(Body(c, P, np.full(m, A), contacts))


def _kernel_motion(kind, g1, g2, mv):
    return naive.Motion(kind, g1, g2, mv[0] != 0.0, mv[1:4], mv[4:7], "kernel")


# ------------------------------------------------------------------ velocity and rates
@settings(max_examples=EX)
@given(body=bodies(max_pivots=3), kind_pick=st.integers(0, 20))
def test_velocity_and_contact_rates_are_derivatives(body, kind_pick):
    """``velocity`` and ``contact_rates`` are the first and second derivatives of the actual
    positions and gaps along ``displace`` (finite differences with h = 1e-4: truncation error
    ~h² ≈ 1e-8, round-off ~eps/h² ≈ 2e-8 for the second derivative)."""
    cands = []
    for kind in range(6):
        for g1 in range(-1, body.ng):
            for g2 in range(-1, body.ng):
                cands.append((kind, g1, g2))
    valid = []
    for kind, g1, g2 in cands:
        if kind == 0 and (g1, g2) == (-1, -1):
            valid.append((kind, g1, g2))
        elif kind in (1, 4) and g1 >= 0 and g2 == -1 and ((body.g_other[g1] >= 0) == (kind == 1)):
            valid.append((kind, g1, g2))
        elif kind in (2, 3, 5) and 0 <= g1 < g2 and MO.pair_kind(g1, g2, body.g_other)[0] == kind:
            valid.append(MO.pair_kind(g1, g2, body.g_other))
    kind, g1, g2 = valid[kind_pick % len(valid)]
    ok, mv = MO.build_motion(kind, g1, g2, body.pv, body.fixed, body.walls, body.moving, TOL, RNG.stream(1, 2, 3))
    assume(ok)
    mv = np.array(mv, float)
    h = 1e-4
    rref = mv[7] if mv[0] else 1.0
    for x in [body.c, *body.P]:
        v = np.array(MO.velocity(mv, *x))
        xp = np.array(MO.displace(mv, h, *x))
        xm = np.array(MO.displace(mv, -h, *x))
        np.testing.assert_allclose(v[:3], (xp - xm) / (2 * h) / rref, atol=1e-7)
        np.testing.assert_allclose(v[3:], (xp - 2 * x + xm) / h**2 / rref**2, atol=1e-6)
        # the motion is rigid: a rotation by ``step`` moves x as naive.rotate does
        if mv[0]:
            np.testing.assert_allclose(xp, naive.rotate(x, mv[4:7], mv[1:4], h), atol=1e-13)
    for k in range(body.nk):
        i = body.ck_sphere[k]
        gaps = [MO.contact_gap(k, body.moving, body.ck, body.fixed, body.walls, *MO.displace(mv, s, *body.P[i]))
                for s in (-h, 0.0, h)]
        r1, r2 = MO.contact_rates(mv, k, body.moving, body.ck, body.fixed, body.walls)
        assert abs(gaps[1]) < 1e-12
        scale2 = 1.0 / rref if mv[0] else body.bscale
        assert abs(r1 - (gaps[2] - gaps[0]) / (2 * h) / rref) < 1e-7
        assert abs(r2 - (gaps[2] - 2 * gaps[1] + gaps[0]) / h**2 * scale2) < 1e-5 * (1 + scale2)


# ------------------------------------------------------------------------ build_motion
def _groove_against_wall():
    """A sphere on two fixed spheres whose centres are, like its own, in the plane x = 0.5,
    touching the wall x = 0: c is exactly above the groove axis (both senses equal to first
    order) and one sense pushes into the wall."""
    s1, s2 = np.array([0.5, 4.5, 0.5]), np.array([0.5, 5.5, 0.5])
    p = np.array([0.5, 5.0, 0.5 + math.sqrt(0.75)])
    return Body(p, [p], [0.5], [(0, ("s", s1, 0.5)), (0, ("s", s2, 0.5)), (0, ("w", np.array([1.0, 0, 0]), 0.0))])


def _corner_on_top():
    """A sphere on top of a fixed sphere in the corner of the walls x = 0 and y = 0: every
    horizontal swing is equally steep (c exactly above the pivot); the ones away from both
    walls are allowed."""
    s = np.array([0.5, 0.5, 0.5])
    p = np.array([0.5, 0.5, 1.5])
    return Body(p, [p], [0.5], [(0, ("s", s, 0.5)), (0, ("w", np.array([1.0, 0, 0]), 0.0)),
                                (0, ("w", np.array([0.0, 1.0, 0]), 0.0))])


@settings(max_examples=EX)
@given(body=bodies(max_pivots=4))
@example(body=_groove_against_wall())
@example(body=_corner_on_top())
def test_build_motion_table(body):
    """Every motion keeps its pivots' contacts closed, has the axis of the model's table and
    (when its sense is decided to first order) lowers ``c``. The two examples build every
    kind: a sphere in a groove against a wall (0-4) and on a sphere in a corner (0, 1, 3, 5)."""
    for g1 in range(-1, body.ng):
        # g2 = -1: the one-pivot motions (swing, slide), g2 > g1: the pairs
        for g2 in [-1, *range(g1 + 1, body.ng)] if g1 >= 0 else [-1]:
            if g1 < 0:
                kind, a, b = 0, -1, -1
            elif g2 < 0:
                kind, a, b = (1 if body.g_other[g1] >= 0 else 4), g1, -1
            else:
                kind, a, b = MO.pair_kind(g1, g2, body.g_other)
            ok, mv = MO.build_motion(kind, a, b, body.pv, body.fixed, body.walls, body.moving, TOL, RNG.stream(0, 0, 0))
            if not ok:
                continue
            mv = np.array(mv, float)
            u = mv[1:4]
            assert abs(np.linalg.norm(u) - 1) < 1e-12
            mo = _kernel_motion(kind, a, b, mv)
            if kind == 1:
                s = body.fpos[body.g_other[a]]
                assert abs(u[2]) == 0.0 and np.allclose(mv[4:7], s)
                if not mv[8]:
                    assert abs(np.dot(u, body.c - s)) < 1e-12 * (1 + np.linalg.norm(body.c - s))
            elif kind == 2:
                s1, s2 = body.fpos[body.g_other[a]], body.fpos[body.g_other[b]]
                assert abs(abs(np.dot(u, (s2 - s1) / np.linalg.norm(s2 - s1))) - 1) < 1e-12
            elif kind == 3:
                m = body.walls[-1 - body.g_other[b], :3]
                assert abs(abs(np.dot(u, m)) - 1) < 1e-12
            elif kind == 4:
                m = body.walls[-1 - body.g_other[a], :3]
                assert abs(np.dot(u, m)) < 1e-12 and u[2] < 0
            elif kind == 5:
                m1, m2 = body.walls[-1 - body.g_other[a], :3], body.walls[-1 - body.g_other[b], :3]
                assert abs(np.dot(u, m1)) < 1e-12 and abs(np.dot(u, m2)) < 1e-12 and u[2] <= 0
            # kept contacts stay closed under a finite step of the motion
            step = 0.05 if mv[0] else 0.05 * body.bscale
            for k in range(body.nk):
                if body.ck_group[k] in (a, b):
                    i = body.ck_sphere[k]
                    g = naive.contact_gap(body.P, body.A, i, body.contacts[k][1], mo.apply(body.P[i], step))
                    assert abs(g) < 1e-12
            # the sense lowers c to first order, unless it was drawn (a tie). Checked on the
            # velocity of c itself: a finite step can be dominated by the second-order term
            # when the first-order rate is tiny (seen: c 2.6e-10 off the vertical plane of a
            # horizontal axis and below it; a 1e-6 step raised c by 1e-13, second order)
            if not mv[8]:
                v = np.cross(u, body.c - mv[4:7]) if mv[0] else u
                assert v[2] <= 1e-12 * np.linalg.norm(v), (kind, v)
            event(f"kind {kind} built")


# ----------------------------------------------------------------------- select (rule)
@settings(max_examples=2 * EX)
@given(body=st.one_of(bodies(max_pivots=4), pockets(), ties()), seed=st.integers(0, 3))
@example(body=_groove_against_wall(), seed=0)
@example(body=_corner_on_top(), seed=1)
def test_select_matches_naive_rule(body, seed):
    best, verdicts, pivots, groups = naive.select(body.c, body.P, body.A, body.contacts)
    kind, g1, g2, mv, counters = body.select(seed)
    ambiguous = any(v["allowed"] is None or "degenerate" in mo.label for mo, v in verdicts)
    allowed = sorted((v["steep"], i) for i, (mo, v) in enumerate(verdicts) if v["allowed"])
    if kind >= 0:
        # the kernel's choice is a motion the finite test allows (or cannot decide). Where the
        # naive classifier sees a first-order rate <= 1e-7 it decides at second order, while
        # the kernel still decides at first order down to its own tolerance 1e-9: a
        # second-order "no" of the naive judge for a first-order rate of, say, 5e-8 is the
        # two tolerances disagreeing, not the rule
        v = body.judge(_kernel_motion(kind, g1, g2, mv))
        assert v["allowed"] is not False or v["order"] == "second", (kind, g1, g2, v)
    if any(v["order"] == "second" for mo, v in verdicts):
        event("a candidate decided at second order")
    if ambiguous:
        event("ambiguous candidate: only the kernel's choice checked")
        return
    if any("other sense" in mo.label and v["allowed"] for mo, v in verdicts):
        # a sense tie (c in the vertical plane of the axis): which sense the kernel takes is
        # a seeded draw, so only "it moves" is asserted here (and in
        # test_tied_sense_blocked_on_one_side_still_moves)
        event("tied sense with an allowed side")
        assert kind >= 0
        return
    if not allowed:
        event("stable")
        assert kind == -1, (kind, g1, g2, mv)
        return
    event("moving")
    assert kind >= 0, verdicts
    if any(v["order"] == "second" for mo, v in verdicts):
        # some candidate lies in the naive judge's neutral band (|rate| < MARGIN = 1e-4), where
        # the kernel decides at first order with its 1e-9 tolerance: the two rules may then pick
        # different, almost equally steep motions (seen: -0.89485 against -0.89488); only "it
        # moves, and by a motion the naive judge does not reject" is asserted (above)
        event("choice within the neutral band: not compared")
        return
    steep_k = body.judge(_kernel_motion(kind, g1, g2, mv))["steep"]
    # the kernel takes the steepest allowed motion (its steepness equals the naive best)
    assert steep_k <= allowed[0][0] + 1e-6, (steep_k, allowed[0][0])
    if len(allowed) == 1 or allowed[1][0] > allowed[0][0] + MARGIN:
        mo = verdicts[allowed[0][1]][0]
        assert (kind, {g1, g2} - {-1}) == (mo.kind, {mo.g1, mo.g2} - {-1}), (kind, g1, g2, mo)


@settings(max_examples=EX)
@given(parties=st.lists(st.booleans(), max_size=6))
def test_candidates_are_fall_then_each_pivot_then_each_pair(parties):
    """``candidate`` enumerates the model's candidate motions in its order: free fall, the
    motion about each pivot (kind 1 about a sphere, 4 along a wall), then each pair of pivots in
    lexicographic order (kind 2 for two spheres, 3 for a sphere and a wall, sphere first, 5 for
    two walls)."""
    ng = len(parties)
    g_other = np.array([g if parties[g] else -1 - g for g in range(ng)], np.int64)  # sphere 0 included
    expect = [(0, -1, -1)] + [(1 if parties[g] else 4, g, -1) for g in range(ng)]
    for a in range(ng):
        for b in range(a + 1, ng):
            if parties[a] and parties[b]:
                expect.append((2, a, b))
            elif parties[a] or parties[b]:
                expect.append((3, a, b) if parties[a] else (3, b, a))
            else:
                expect.append((5, a, b))
    got = []
    p1, p2 = np.int64(0), np.int64(1)
    for idx in range(MO.n_candidates(ng)):
        kind, ga, gb, p1, p2 = MO.candidate(idx, ng, g_other, p1, p2)
        got.append((kind, ga, gb))
    assert got == expect


def test_free_fall_is_chosen_without_contacts():
    b = Body([0, 0, 3.0], [[0, 0, 3.0]], [0.5], [])
    kind, g1, g2, mv, _ = b.select()
    assert kind == 0 and np.allclose(mv[1:4], [0, 0, -1])


def test_single_pivot_swing_and_pocket():
    # one sphere on one fixed sphere, off-centre: swing about it
    q = np.array([0.0, 0.0, 0.0])
    n = np.array([0.3, 0.1, -1.0])
    n /= np.linalg.norm(n)
    p = q - n * 1.0
    b = Body(p, [p], [0.5], [(0, ("s", q, 0.5))])
    kind, g1, g2, mv, _ = b.select()
    assert kind == 1 and g1 == 0
    # on three spheres with c above the triangle: stable
    s = [np.array([math.cos(a), math.sin(a), 0.0]) * 0.6 for a in (0.0, 2.1, 4.2)]
    p = np.array([0.0, 0.0, math.sqrt(1 - 0.36)])
    b = Body(p, [p], [0.5], [(0, ("s", x, 0.5)) for x in s])
    assert b.select()[0] == -1
    # the same three spheres with c outside the triangle's vertical prism: it moves
    p2 = p + np.array([-0.5, 0.0, 0.0])
    ss = [p2 + (x - p2) / np.linalg.norm(x - p2) * 1.0 for x in s]
    b = Body(p2, [p2], [0.5], [(0, ("s", x, 0.5)) for x in ss])
    assert b.select()[0] >= 0


def test_hanging_below_one_pivot_is_stable():
    # c straight below the pivot: no swing lowers c (build_motion refuses kind 1)
    q = np.array([0.0, 0.0, 5.0])
    P = np.array([[0.0, 0.0, 6.0], [1.5, 0.0, 3.0], [-1.5, 0.0, 3.0]])
    c = P.mean(axis=0)
    assert c[2] < q[2]
    b = Body(c, P, [0.5, 0.5, 0.5], [(0, ("s", q, 0.5))])
    assert b.select()[0] == -1


def test_degenerate_choices_are_allowed_motions():
    """Where the axis or sense is a tie, whatever the kernel draws must be an allowed motion."""
    for make in (_groove_against_wall, _corner_on_top):
        b = make()
        for seed in range(16):
            kind, g1, g2, mv, counters = b.select(seed)
            if kind >= 0:
                v = b.judge(_kernel_motion(kind, g1, g2, mv))
                assert v["allowed"] is True, (make.__name__, seed, kind, mv, v)


@pytest.mark.parametrize("make", [_groove_against_wall, _corner_on_top])
def test_tied_sense_blocked_on_one_side_still_moves(make):
    b = make()
    best, verdicts, _, _ = naive.select(b.c, b.P, b.A, b.contacts)
    assert best is not None  # the naive rule finds an allowed motion (away from the wall(s))
    frozen = [seed for seed in range(16) if b.select(seed)[0] < 0]
    assert frozen == [], f"frozen for rng streams {frozen}"


def test_select_is_deterministic_per_stream():
    b = _corner_on_top()
    for seed in range(4):
        r1, r2 = b.select(seed), b.select(seed)
        assert r1[:3] == r2[:3] and np.array_equal(r1[3], r2[3])


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # the uint64 stream wraps by design
def test_select_py_func_agrees():
    """The plain-Python ``select`` (``.py_func``) makes the same choice, with the same motion
    and counters, as the jitted one, on bodies of one to three spheres resting on zero to
    three fixed spheres (free fall, swings, rolls in a groove, rest) and on the two tied scenes,
    where the axis or the sense is drawn from the stream."""
    rng = np.random.default_rng(5)
    sel = naive.pyfunc(MO.select)  # the steps it calls run as plain Python too
    kinds = []
    for case in range(60):
        m = 1 + case % 3
        c = rng.uniform(-1, 1, 3) + [0, 0, 3]
        P = np.array([c + (rng.uniform(-0.4, 0.4, 3) if i else 0.0) for i in range(m)])
        contacts = []
        for _ in range(rng.integers(0, 4)):
            i = int(rng.integers(0, m))
            nn = rng.normal(size=3)
            nn[2] = -abs(nn[2])
            nn /= np.linalg.norm(nn)
            contacts.append((i, ("s", P[i] + nn, 0.5)))
        b = Body(c, P, [0.5] * m, contacts)
        if case < 16:  # ties: the axis or the sense is drawn from the stream
            b = (_groove_against_wall, _corner_on_top)[case % 2]()
        args = (b.moving, b.ck, b.nk, b.pv, b.ng, b.fixed, b.walls, PRM)
        cnt1, cnt2 = np.zeros(MO.N_COUNTERS, np.int64), np.zeros(MO.N_COUNTERS, np.int64)
        r1 = MO.select(*args, RNG.stream(case, 0, 0), cnt1)
        r2 = sel(*args, RNG.stream(case, 0, 0), cnt2)
        assert r1[:3] == r2[:3], case
        np.testing.assert_allclose(np.array(r1[3], float), np.array(r2[3], float), rtol=0, atol=1e-14)
        np.testing.assert_array_equal(cnt1, cnt2)
        kinds.append(int(r1[0]))
    # the cases are not all one kind of choice
    assert {-1, 0, 1, 2} <= set(kinds), sorted(set(kinds))
