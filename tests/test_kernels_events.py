"""Event kernels (``sdbd/_kernels/events.py``) and the cell grid (``grid.py``) against brute
force: every fixed sphere and every periodic image is tried with the naive dense-scan root
finder, and releases are found from their *definition* (the first angle at which a motion
keeping fewer pivots becomes allowed, by the naive finite-trial rule), not from the kernel's
closed forms.

Tolerances: contact angles are compared to 1e-7 rad when the crossing is clean (the naive
bisection is exact to ~1e-15; the kernel to ~1e-13 / slope); near-grazing contacts (gap slope
below 1e-3 at the root) are compared by the gap at the kernel's angle (1e-9). Releases found
by bisection on a boolean predicate evaluated with finite steps are located to ~1e-6/slope
rad (see the test).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

import naive
from compiled import compiled
from sdbd._kernels import events as _events
from sdbd._kernels import grid as _grid
from sdbd._kernels import motion as _motion
from sdbd._kernels import rng as _rng
from sdbd._kernels import state as S
from test_kernels_motion import TOL, TRIAL, Body, bodies, pockets

EV = compiled(_events)
GR = compiled(_grid)
MO = compiled(_motion)
RNG = compiled(_rng)

TWO_PI = 2 * math.pi
EX = 40


class Bed:
    """Fixed spheres in a (periodic or not) box, inserted into a kernel grid."""

    def __init__(self, pos, rad, L=(6.0, 6.0), periodic=(True, True), walls=None, split=None):
        """``split``: a radius; the spheres up to it go on a finer first grid level."""
        self.pos = np.array(pos, float)
        self.rad = np.array(rad, float)
        self.L = L
        self.per = periodic
        n = len(self.rad)
        gi, gf = [], []
        r_his = [math.inf] if split is None else [split, math.inf]
        for r_hi in r_his:
            r = self.rad[self.rad <= r_hi] if math.isfinite(r_hi) else self.rad
            h = 2.0 * max(float(r.max()) if len(r) else 0.0, 0.7 if not math.isfinite(r_hi) else r_hi)
            nx = max(1, int(L[0] // h)) if periodic[0] else int(math.ceil((L[0] + 4 * h) / h))
            ny = max(1, int(L[1] // h)) if periodic[1] else int(math.ceil((L[1] + 4 * h) / h))
            x0 = 0.0 if periodic[0] else -2 * h
            y0 = 0.0 if periodic[1] else -2 * h
            hx = L[0] / nx if periodic[0] else h
            hy = L[1] / ny if periodic[1] else h
            z0 = -2 * h
            nz = int(math.ceil((12.0 - z0) / h))
            head_off = sum(g[0] * g[1] * g[2] for g in gi)
            col_off = sum(g[0] * g[1] for g in gi)
            gi.append([nx, ny, nz, int(periodic[0]), int(periodic[1]), head_off, col_off])
            gf.append([x0, y0, z0, hx, hy, h, L[0], L[1], 0.0, r_hi])
        self.gi = np.array(gi, np.int64)
        self.gf = np.array(gf)
        self.head = np.full(int(sum(g[0] * g[1] * g[2] for g in gi)), -1, np.int32)
        self.nxt = np.full(n + 8, -1, np.int32)
        self.col = np.full(int(sum(g[0] * g[1] for g in gi)), -np.inf)
        self.fpos = np.zeros((n + 8, 3))
        self.frad = np.zeros(n + 8)
        p = self.pos.copy()
        for a in (0, 1):
            if periodic[a]:
                p[:, a] %= L[a]
        self.fpos[:n] = p
        self.frad[:n] = self.rad
        for j in range(n):
            assert GR.insert(self.gi, self.gf, self.head, self.nxt, self.col, self.fpos, self.frad, j) < 0
        self.walls = np.zeros((0, 4)) if walls is None else np.array(walls, float).reshape(-1, 4)
        self.n = n
        # the kernel's records (sdbd/_kernels/state.py)
        self.grid = S.Grid(self.gi, self.gf, self.head, self.nxt, self.col)
        self.fixed = S.Fixed(self.fpos, self.frad, np.array([n, -1], np.int64))

    def images(self):
        """Every fixed sphere image ``(j, sx, sy, centre)`` within one period."""
        out = []
        kx = (-1, 0, 1) if self.per[0] else (0,)
        ky = (-1, 0, 1) if self.per[1] else (0,)
        for j in range(self.n):
            for a in kx:
                for b in ky:
                    sx, sy = a * self.L[0], b * self.L[1]
                    out.append((j, sx, sy, self.fpos[j] + [sx, sy, 0.0]))
        return out


@st.composite
def beds(draw):
    per = draw(st.sampled_from([(True, True), (False, False), (True, False)]))
    n = draw(st.integers(5, 40))
    rng = np.random.default_rng(draw(st.integers(0, 2**31)))
    pos = rng.uniform([0, 0, 0], [6, 6, 3], size=(n, 3))
    rad = rng.uniform(0.3, 0.6, size=n)
    walls = [[0.0, 0.0, 1.0, 0.0]] if draw(st.booleans()) else []
    if draw(st.booleans()):
        walls.append([1.0, 0.0, 0.0, -1.0])
    if draw(st.booleans()):  # two grid levels: a few large spheres among the others
        rad[rng.random(n) < 0.2] = 1.4
        return Bed(pos, rad, periodic=per, walls=walls, split=0.6)
    return Bed(pos, rad, periodic=per, walls=walls)


def _buffers():
    """The candidate buffer and the ties of an event search (as ``loop.run`` allocates them)."""
    cap = 4096
    return (S.Candidates(np.zeros(cap, np.int64), np.zeros(cap), np.zeros(cap)),
            S.Ties(np.zeros(64, np.int64), np.zeros(64, np.int64), np.zeros(64), np.zeros(64), np.zeros(64)))


def _moving(c, P, A):
    """The kernel's record of the body with centre of mass ``c`` and spheres ``P``/``A``."""
    return S.Moving(P, A, c, len(A), float(np.max(np.linalg.norm(P - c, axis=1) + A)))


def _no_contacts():
    """An empty contact list (the body touches nothing)."""
    e = np.zeros(0, np.int64)
    return S.Contacts(e, e, np.zeros(0), np.zeros(0), e)


def _body_above(draw, bed):
    m = draw(st.integers(1, 3))
    c = np.array([draw(st.floats(0, 6)), draw(st.floats(0, 6)), draw(st.floats(4.0, 6.0))])
    P = np.array([c + (np.array([draw(st.floats(-1, 1)) for _ in range(3)]) * 0.8 if i else 0.0) for i in range(m)])
    A = np.array([draw(st.floats(0.3, 0.6)) for _ in range(m)])
    # no overlap with anything at the start
    for j, sx, sy, q in bed.images():
        assume(np.all(np.linalg.norm(P - q, axis=1) > A + bed.frad[j] + 1e-6))
    for w in bed.walls:
        assume(np.all(P @ w[:3] - w[3] - A > 1e-6))
    return c, P, A


def _naive_rotation_contact(bed, P, A, mv, lim):
    """Earliest contact of the rotation with any sphere image or wall, brute force."""
    O, u = mv[4:7], mv[1:4]
    best, who = math.inf, None
    ts = np.linspace(0, min(lim, TWO_PI), 361)
    for i in range(len(A)):
        path = naive.rotate(P[i], O, u, ts)  # coarse path for a sound prefilter
        step = float(np.max(np.linalg.norm(np.diff(path, axis=0), axis=1))) if len(ts) > 1 else 0.0
        for j, sx, sy, q in bed.images():
            touch = A[i] + bed.frad[j]
            if np.min(np.linalg.norm(path - q, axis=1)) > touch + step:
                continue
            t = naive.sphere_contact_angle(P[i], q, touch, O, u, lim)
            if t < best:
                best, who = t, (i, j, sx, sy)
        for w, row in enumerate(bed.walls):
            t = naive.plane_contact_angle(P[i], A[i], row[:3], row[3], O, u, lim)
            if t < best:
                best, who = t, (i, -1 - w, 0.0, 0.0)
    return best, who


@settings(max_examples=EX)
@given(data=st.data())
def test_rotation_contacts_find_the_first_contact(data):
    bed = data.draw(beds())
    c, P, A = _body_above(data.draw, bed)
    # a rotation about a random axis through a random point below the body
    u = np.array([data.draw(st.floats(-1, 1)) for _ in range(3)])
    assume(np.linalg.norm(u) > 0.2)
    u /= np.linalg.norm(u)
    O = c + np.array([data.draw(st.floats(-1.5, 1.5)), data.draw(st.floats(-1.5, 1.5)), -data.draw(st.floats(0.5, 2.5))])
    rref = float(max(np.linalg.norm(c - O), np.max(np.linalg.norm(P - O, axis=1) + A)))
    mv = np.array([1.0, *u, *O, rref, 0.0])
    lim = data.draw(st.sampled_from([TWO_PI, 1.0, 2.5]))
    cand, ties = _buffers()
    counters = np.zeros(MO.N_COUNTERS, np.int64)
    status, t_k, ntie = EV.rotation_contacts(mv, lim, _moving(c, P, A), -1, -1, _no_contacts(), 0, bed.grid, bed.fixed,
                                             bed.walls, cand, ties, 1e-9, counters)
    assert status == 0
    t_n, who = _naive_rotation_contact(bed, P, A, mv, lim)
    if math.isinf(t_n):
        event("no contact")
        assert math.isinf(t_k) or t_k > lim - 1e-9, t_k
        return
    event("contact")
    assert math.isfinite(t_k), (t_n, who)
    i, j, sx, sy = who
    if j >= 0:
        q = bed.fpos[j] + [sx, sy, 0.0]
        g = naive.sphere_gap_along(P[i], q, A[i] + bed.frad[j], O, u)
    else:
        row = bed.walls[-1 - j]
        g = naive.plane_gap_along(P[i], A[i], row[:3], row[3], O, u)
    slope = (g(t_n + 1e-7) - g(max(t_n - 1e-7, 0))) / (t_n + 1e-7 - max(t_n - 1e-7, 0))
    if abs(slope) > 1e-3:
        assert abs(t_k - t_n) < 1e-7, (t_k, t_n, who)
        found = {(int(ties.i[q_]), int(ties.j[q_]), float(ties.sx[q_]), float(ties.sy[q_])) for q_ in range(ntie)}
        assert (i, j, float(sx), float(sy)) in found, (who, found)
    else:
        assert t_k <= t_n + 1e-6 and abs(g(t_k)) < 1e-9 or abs(t_k - t_n) < 1e-6


@settings(max_examples=EX)
@given(data=st.data())
def test_translation_contacts_find_the_first_contact(data):
    bed = data.draw(beds())
    c, P, A = _body_above(data.draw, bed)
    v = np.array([data.draw(st.floats(-0.7, 0.7)), data.draw(st.floats(-0.7, 0.7)), -1.0])
    v /= np.linalg.norm(v)
    mv = np.array([0.0, *v, 0.0, 0.0, 0.0, 1.0, 0.0])
    cand, ties = _buffers()
    counters = np.zeros(MO.N_COUNTERS, np.int64)
    status, t_k, ntie = EV.translation_contacts(mv, math.inf, _moving(c, P, A), _no_contacts(), 0, bed.grid, bed.fixed,
                                                bed.walls, cand, ties, 1e-9, counters)
    assert status == 0
    best, who = math.inf, None
    ts = np.linspace(0.0, 20.0, 2001)
    for i in range(len(A)):
        path = P[i] + np.multiply.outer(ts, v)  # sampled path (prefilter, step 0.01)
        for j, sx, sy, q in bed.images():
            if np.min(np.linalg.norm(path - q, axis=1)) > A[i] + bed.frad[j] + 0.01:
                continue
            t = naive.sphere_contact_distance(P[i], q, A[i] + bed.frad[j], v)
            if t < best:
                best, who = t, (i, j, sx, sy)
        for w, row in enumerate(bed.walls):
            t = naive.plane_contact_distance(P[i], A[i], row[:3], row[3], v)
            if t < best:
                best, who = t, (i, -1 - w, 0.0, 0.0)
    if math.isinf(best):
        event("falls through")
        # the naive twin takes a wall approached at a rate below 1e-12 as parallel; the kernel
        # gives its exact (astronomical, e.g. 2.5e135) distance: both mean "nothing to meet"
        assert math.isinf(t_k) or t_k > 1e6, t_k
        return
    event("contact")
    assert abs(t_k - best) < 1e-7 * (1 + best), (t_k, best, who)


# ------------------------------------------------------------------ releases from the rule
def _released(body, kind, g1, g2, mv, theta, first_order=False):
    """Is a motion keeping fewer pivots than ``(g1, g2)`` allowed after rotating ``theta``? With
    ``first_order``: allowed on first-order rates alone (every contact it leaves opens faster
    than the naive classifier's resolution), i.e. unambiguously released."""
    mo = naive.Motion(kind, g1, g2, True, mv[1:4], mv[4:7])
    c = mo.apply(body.c, theta)
    P = np.array([mo.apply(p, theta) for p in body.P])
    kept = [body.contacts[k] for k in range(body.nk) if body.ck_group[k] in (g1, g2)]
    best, verdicts, pivots, groups = naive.select(c, P, body.A, kept)
    n_kept = len(pivots)
    for m_, v in verdicts:
        fewer = (m_.g1 >= 0) + (m_.g2 >= 0) < n_kept
        if fewer and v["allowed"] and v["steep"] < -1e-7 and (v["order"] == "first" or not first_order):
            return True
    return False


def _first_release(body, kind, g1, g2, mv, top, first_order=False):
    """The first angle in ``(1e-4, top]`` at which :func:`_released` holds (scan, then bisection)."""
    prev = 1e-4
    for t in np.linspace(1e-4, top, 121)[1:]:
        if _released(body, kind, g1, g2, mv, t, first_order):
            lo, hi = prev, t
            for _ in range(30):
                mid = 0.5 * (lo + hi)
                if _released(body, kind, g1, g2, mv, mid, first_order):
                    hi = mid
                else:
                    lo = mid
            return hi
        prev = t
    return math.inf


# most random bodies do not select a rotation (kinds 1-3): the assume() filtering is by design
@settings(max_examples=60, suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(body=st.one_of(bodies(max_pivots=3), pockets()), seed=st.integers(0, 3))
def test_rotation_limit_is_no_later_than_the_first_release(body, seed):
    kind, g1, g2, mv, counters = body.select(seed)
    assume(kind in (1, 2, 3) and mv[8] == 0.0)
    event(f"kind {kind}")
    lim, ev = EV.rotation_limit(kind, g1, g2, mv, body.moving, body.ck, body.nk, body.pv, body.fixed, body.walls, 1e-7)
    # the bottom of the arc, brute force
    bottom = naive.bottom_angle(body.c, mv[4:7], mv[1:4], TWO_PI)
    assume(not _released(body, kind, g1, g2, mv, 1e-4))  # nothing freed right at the start
    top = min(bottom, TWO_PI)
    first = _first_release(body, kind, g1, g2, mv, top)
    event("release" if first < bottom else "bottom")
    # the kernel may stop earlier (each release condition is tracked on its own and one that
    # frees nothing just leads to the same motion again) but never later. The naive release is
    # where a finite-step verdict flips; near the flip the opening rate is ~slope·(θ - θ*)
    # and the naive classifier resolves rates to 1e-7..1e-6, so it is located to ~1e-6/slope:
    # 2e-4 rad covers slopes down to 5e-3 (a missed release is off by far more). On shallower
    # slopes (seen: a rotation about a nearly vertical line, the contact left behind closing at
    # -2e-7 per unit displacement, slope 7e-5 per rad) the naive verdict flips up to 4e-3 rad
    # before the exact zero of the rate, where the second-order trials cannot tell a slow
    # first-order closing from a second-order opening. There the bound is the angle from which
    # the release is unambiguous: every contact left behind opens at first order.
    if lim > min(first, bottom) + 2e-4 and first < bottom:
        first = _first_release(body, kind, g1, g2, mv, top, first_order=True)
        event("shallow release: first-order bound")
    expect = min(first, bottom)
    assert lim <= expect + 2e-4, (lim, ev, first, bottom)
    if math.isfinite(bottom) and first == math.inf:
        assert lim <= bottom + 1e-6


def _sphere_and_wall_against_sense():
    """A body rotating about a sphere pivot and a wall, with the motion's axis opposite to the
    wall normal: c = (0, 0, 2) is the centre of a body sphere touching the wall x = 0.5
    (normal -x); another body sphere rests on top of the fixed sphere s = (-0.6, 0.6, 0.5)."""
    P = np.array([[0.0, 0.0, 2.0], [-0.6, 0.6, 2.0]])
    s = np.array([-0.6, 0.6, 0.5])
    return Body([0.0, 0.0, 2.0], P, [0.5, 0.5], [(0, ("w", np.array([-1.0, 0.0, 0.0]), -0.5)), (1, ("s", s, 1.0))])


def test_sphere_and_wall_case_is_what_it_claims():
    body = _sphere_and_wall_against_sense()
    kind, g1, g2, mv, _ = body.select(0)
    assert kind == 3 and np.allclose(mv[1:4], [1.0, 0.0, 0.0])  # about +x = minus the wall normal
    # from the rule: the swing about s opens the wall contact once c is below s (tan θ = 2.5)
    assert not _released(body, kind, g1, g2, mv, math.atan(2.5) - 1e-3)
    assert _released(body, kind, g1, g2, mv, math.atan(2.5) + 1e-3)



def test_wall_release_uses_the_motion_sense():
    body = _sphere_and_wall_against_sense()
    kind, g1, g2, mv, _ = body.select(0)
    lim, ev = EV.rotation_limit(kind, g1, g2, mv, body.moving, body.ck, body.nk, body.pv, body.fixed, body.walls, 1e-7)
    # expected: the release at atan(2.5) = 1.1903 (swing about s opens the wall); got π/2 (the
    # slide along the wall opening the sphere contact), the wall release being computed at
    # 1.9513 for the rotation about +normal
    assert abs(lim - math.atan(2.5)) < 1e-9 and ev == EV.EV_RELEASE, (lim, ev)


# ------------------------------------------------------------------------------- grid
@settings(max_examples=EX)
@given(bed=beds(), box=st.tuples(st.floats(-2, 8), st.floats(-2, 8), st.floats(-1, 5), st.floats(0, 3)))
def test_grid_gather_is_complete(bed, box):
    """Every fixed sphere image whose centre lies in the query box is returned, with the shift
    of that image (the layers above the columns' tops skipped); nothing is returned twice."""
    x, y, z, w = box
    cand = S.Candidates(np.zeros(4096, np.int64), np.zeros(4096), np.zeros(4096))
    out_i, out_sx, out_sy = cand
    n = 0
    for lev in range(len(bed.gi)):
        n = GR.gather(bed.grid, lev, (x, x + w, y, y + w, z, z + w), cand, n)
        assert n >= 0
    got = {(int(out_i[k]), float(out_sx[k]), float(out_sy[k])) for k in range(n)}
    assert len(got) == n
    for j, sx, sy, q in bed.images():
        inside = x <= q[0] <= x + w and y <= q[1] <= y + w and z <= q[2] <= z + w
        if inside:
            assert (j, float(sx), float(sy)) in got, (j, sx, sy, q)
    for j, sx, sy in got:
        # images come from cells overlapping the box: within one cell of it in z (x and y
        # are clamped to the grid on open axes, a harmless superset)
        q = bed.fpos[j] + [sx, sy, 0.0]
        hz = bed.gf[GR.level_of(bed.gf, bed.frad[j]), 5]
        assert z - hz - 1e-9 <= q[2] <= z + w + hz + 1e-9


@pytest.mark.parametrize("split", [None, 0.5])
def test_column_top_is_the_highest_sphere_top(split):
    """Per grid level: the highest top of that level's spheres in the columns met."""
    rng = np.random.default_rng(2)
    bed = Bed(rng.uniform([0, 0, 0], [6, 6, 3], (30, 3)), rng.uniform(0.3, 0.6, 30) * rng.choice([1, 3], 30),
              split=split)
    level = np.array([GR.level_of(bed.gf, r) for r in bed.frad[:bed.n]])
    for lev in range(len(bed.gi)):
        for _ in range(50):
            x, y = rng.uniform(-1, 7, 2)
            w = rng.uniform(0.1, 3)
            top = GR.column_top(bed.gi, bed.gf, lev, bed.col, x, x + w, y, y + w)
            # brute force over images whose centre is in the columns overlapping the square
            hx, hy = bed.gf[lev, 3], bed.gf[lev, 4]
            best = -math.inf
            mine = [(j, q) for j, sx, sy, q in bed.images() if level[j] == lev]
            for j, q in mine:
                if x - hx <= q[0] <= x + w + hx and y - hy <= q[1] <= y + w + hy:
                    best = max(best, q[2] + bed.frad[j])
            exact = max((q[2] + bed.frad[j] for j, q in mine if x <= q[0] <= x + w and y <= q[1] <= y + w),
                        default=-math.inf)
            assert exact <= top <= best + 1e-12


# -------------------------------------------------------------------------------- rng
def test_rng_streams_are_deterministic_and_independent():
    a = RNG.stream(7, 3, 0)
    b = RNG.stream(7, 3, 0)
    xs = [RNG.uniform(a) for _ in range(1000)]
    ys = [RNG.uniform(b) for _ in range(1000)]
    assert xs == ys
    c = RNG.stream(7, 4, 0)
    zs = [RNG.uniform(c) for _ in range(1000)]
    assert xs != zs
    assert abs(np.corrcoef(xs, zs)[0, 1]) < 0.1
    big = np.array([RNG.uniform(RNG.stream(1, k, 0)) for k in range(20000)])
    assert 0.0 <= big.min() and big.max() < 1.0
    hist = np.histogram(big, bins=20, range=(0, 1))[0]
    chi2 = float(np.sum((hist - 1000.0) ** 2 / 1000.0))
    assert chi2 < 50.0  # 19 dof: p ~ 1e-4


def test_random_quaternions_are_uniform_on_so3():
    st_ = RNG.stream(3, 0, 0)
    q = np.array([RNG.random_quaternion(st_) for _ in range(20000)])
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    # uniform on SO(3): the rotated z axis is uniform on the sphere (mean ~0, <z_z²> = 1/3)
    R = np.array([naive.quat_matrix_scipy(x) for x in q[:5000]])
    ez = R[:, :, 2]
    assert np.all(np.abs(ez.mean(axis=0)) < 0.05)
    assert abs(np.mean(ez[:, 2] ** 2) - 1 / 3) < 0.02
    # and the rotation angle has density (1 - cos θ)/π: mean angle π/2 + 2/π
    ang = 2 * np.arccos(np.clip(np.abs(q[:, 0]), 0, 1))
    assert abs(ang.mean() - (math.pi / 2 + 2 / math.pi)) < 0.02


# ------------------------------------------------------------------- the loops as Python
import warnings  # noqa: E402

import sdbd  # noqa: E402
from sdbd._kernels import loop as LOOP  # noqa: E402
from sdbd._kernels import spheres as SPH  # noqa: E402


@pytest.mark.parametrize("shape, fast", [("sphere", True), ("sphere", False), ("rod:3", False)])
def test_deposition_loops_run_as_plain_python(monkeypatch, shape, fast):
    """``loop.run`` and ``spheres.run_spheres`` executed as plain Python (``.py_func``; the
    steps they call stay compiled, reached through trampolines) build the same bed as the
    compiled loops. Under ``NUMBA_DISABLE_JIT=1`` both sides are Python and this covers the
    loops' source."""
    if fast and hasattr(SPH.run_spheres, "py_func"):
        pytest.skip("run_spheres keeps its random stream in a uint64 scalar, which crosses the jit "
                    "boundary as a Python int: only meaningful with NUMBA_DISABLE_JIT=1")
    fc, fr = sdbd.rough_floor((6, 6), seed=1)
    sc = sdbd.Scene.periodic_box(sdbd.parse_shape(shape), 25, (6, 6), seed=3, fixed_centers=fc, fixed_radii=fr)
    ref = sdbd.deposit(sc, fast_path=fast)
    monkeypatch.setattr(LOOP, "run", naive.pyfunc(LOOP.run))
    monkeypatch.setattr(SPH, "run_spheres", naive.pyfunc(SPH.run_spheres))
    for module in (LOOP, SPH, _rng):  # the steps the plain-Python loops call
        view = compiled(module)
        for name in view.step_names():
            monkeypatch.setattr(module, name, getattr(view, name))
    with warnings.catch_warnings():
        # the counter-based streams wrap uint64 on purpose; numpy scalars warn about it
        warnings.simplefilter("ignore", RuntimeWarning)
        got = sdbd.deposit(sc, fast_path=fast)
    np.testing.assert_allclose(got.sphere_centers, ref.sphere_centers, rtol=0, atol=1e-12)
    assert np.array_equal(got.contact_index, ref.contact_index)
    assert got.meta["counters"] == ref.meta["counters"]
