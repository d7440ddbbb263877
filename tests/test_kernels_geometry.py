"""Closed-form geometry kernels (``sdbd/_kernels/geometry.py``) against their brute-force twins
in ``tests/naive.py`` (explicit rotation matrices, dense sampling + bisection, finite
differences).

Tolerances
----------
* A well-conditioned root (the function crosses zero with slope ``|f'| >= κ``) is computed by
  the kernel to ``~eps·scale/κ`` in angle and by the naive bisection to ``~eps``; we compare
  angles to ``1e-8`` only when ``|f'|`` at the root is at least ``1e-3`` of the function's
  amplitude (error bound ~1e-13, four orders of margin left for the coordinate magnitudes).
* Near tangency (``|C| ≈ sqrt(A² + B²)``) a root's angle is ill-conditioned: an error ``δ`` in
  the coefficients moves it by ``~sqrt(δ)``, and whether a crossing exists at all is decided by
  round-off. There we compare *gaps* instead: the gap at the kernel's angle must be zero to
  ``1e-9`` of the length scale, and when only one side finds a crossing the other side's dip
  below zero must be at round-off level (``1e-9``).
* Roots within ``1e-9`` of the ends of ``(0, theta_max]`` may legitimately be found or not.
"""
from __future__ import annotations

import math
import zlib

import numpy as np
import pytest
from hypothesis import assume, event, example, given, settings
from hypothesis import strategies as st
from numba.core.registry import CPUDispatcher

import naive
from compiled import Trampoline, compiled
from sdbd._kernels import geometry as _geometry

G = compiled(_geometry)

TWO_PI = 2 * math.pi
EX = 300  # examples per hypothesis test (the module runs in ~30 s)

coord = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)
vec = st.tuples(coord, coord, coord).map(np.array)
theta_max = st.one_of(st.floats(0.05, 7.0), st.just(TWO_PI), st.just(math.pi))
eps_off = st.sampled_from([0.0, 1e-15, -1e-15, 1e-12, -1e-12, 1e-9, -1e-9, 1e-6, -1e-6, 1e-3])


@st.composite
def unit(draw):
    v = draw(vec)
    n = np.linalg.norm(v)
    assume(n > 0.1)
    return v / n


def check_root(tk, tn, g, tm, tol, direction=-1, angle_tol=1e-8, slope_min=1e-3):
    """Compare a kernel event angle ``tk`` with the naive one ``tn`` for the function ``g``
    crossing zero in ``direction`` (-1: a gap closing, +1: a rate turning positive) on
    ``(0, tm]``. ``tol`` is the round-off level of ``g``; ``slope_min`` the slope above which a
    root counts as well conditioned (see the module docstring)."""
    top = min(tm, TWO_PI)
    if math.isinf(tk) and math.isinf(tn):
        event("no root")
        return
    if math.isfinite(tk) and math.isfinite(tn):
        lo, hi = max(tn - 1e-7, 0.0), min(tn + 1e-7, top)
        slope = (g(hi) - g(lo)) / (hi - lo) if hi > lo else 0.0
        if abs(slope) >= slope_min and 1e-6 < tn < top - 1e-6:
            event("clean root: angles compared")
            assert abs(tk - tn) <= angle_tol, (tk, tn, slope)
            return
        event("ill-conditioned root: gaps compared")
        # ill-conditioned root: the kernel's angle must be (practically) a root too, and it
        # must not lie beyond a clean crossing the scan found
        assert abs(g(tk)) <= tol or abs(tk - tn) <= 1e-6, (tk, tn, g(tk))
        assert tk <= tn + 1e-6 or abs(g(tn)) <= tol, (tk, tn)
        return
    if math.isfinite(tk):
        event("kernel-only root")
        # the scan found nothing: the kernel's crossing must be a touch (or at an end)
        assert tk < 1e-9 or tk > top - 1e-9 or abs(g(tk)) <= tol, (tk, g(tk))
        return
    # the kernel found nothing: the scan's crossing must be an end root or a graze whose
    # excursion past zero is at round-off level
    event("naive-only root")
    if tn < 1e-9 or tn > top - 1e-9:
        return
    worst, _ = naive.min_on(lambda t: -direction * g(t), top)
    assert worst >= -tol, (tn, worst)


# ---------------------------------------------------------------------- first_upcrossing
# coefficients below ~1e-150 underflow in (R - c)(R + c); they never occur in a bed
coef = st.floats(-2, 2).filter(lambda x: x == 0 or abs(x) > 1e-100)


@settings(max_examples=200)
@given(a=coef, b=coef, c=coef, tm=theta_max)
@example(a=1.0, b=0.0, c=-1.0, tm=TWO_PI)  # tangency at θ = 0: no crossing
@example(a=0.0, b=0.0, c=0.5, tm=TWO_PI)  # constant
@example(a=1.0, b=1.0, c=0.0, tm=7.0)  # theta_max beyond 2π
def test_first_upcrossing(a, b, c, tm):
    f = lambda t: a * math.cos(t) + b * math.sin(t) + c  # noqa: E731
    tk = G.first_upcrossing(a, b, c, tm)
    tn = naive.first_upcrossing(a, b, c, tm)
    r = math.hypot(a, b)
    if math.isfinite(tk):
        assert 0.0 <= tk <= min(tm, TWO_PI)
        assert abs(f(tk)) <= 1e-12 * (r + abs(c))
        # upward: the derivative at the root is >= 0 (to round-off)
        assert -a * math.sin(tk) + b * math.cos(tk) >= -1e-7 * r
    if r - abs(c) > 1e-6 * max(r, 1e-300):
        # simple root, slope sqrt(R² - c²) >= ~1e-3 R: angles agree (a root within 1e-9 of
        # the ends of the interval may be at θ = 0 / 2π, i.e. found by one side only)
        if math.isfinite(tk) and math.isfinite(tn):
            d = abs(tk - tn)
            assert min(d, abs(d - TWO_PI)) <= 1e-8 * (1 + 1 / math.sqrt(r * r - c * c)), (tk, tn)
        elif math.isfinite(tn):
            assert tn < 1e-9 or tn > min(tm, TWO_PI) - 1e-9, (tk, tn)
        elif math.isfinite(tk):
            assert tk < 1e-9 or tk > min(tm, TWO_PI) - 1e-9, (tk, tn)
    else:
        # (near-)tangency: f never goes more than round-off above its maximum -> any root the
        # kernel reports is a touching point
        pass


@settings(max_examples=100)
@given(phi=st.floats(0.0, TWO_PI), r=st.floats(1e-3, 10.0), off=eps_off)
def test_first_upcrossing_grazing(phi, r, off):
    # f = R cos(θ - φ) - R (1 - off): tangent from below at θ = φ when off = 0
    a, b, c = r * math.cos(phi), r * math.sin(phi), -r * (1.0 - off)
    tk = G.first_upcrossing(a, b, c, TWO_PI)
    f = lambda t: a * math.cos(t) + b * math.sin(t) + c  # noqa: E731
    if off <= 0:
        # the maximum is at or below zero: the only possible "crossing" is a round-off touch
        if math.isfinite(tk):
            assert abs(f(tk)) <= 1e-12 * r
    else:
        # crossing exists: the root is at φ - α with α = arccos(1 - off) ≈ sqrt(2 off)
        assert math.isfinite(tk)
        assert abs(f(tk)) <= 1e-12 * r * 4
        expect = (phi - math.acos(1.0 - off)) % TWO_PI
        d = abs(tk - expect)
        assert min(d, TWO_PI - d) <= 1e-7 + 1e-7 / math.sqrt(off), (tk, expect)


def test_first_upcrossing_py_func_agrees():
    """The jitted kernel and its plain-Python function give the same numbers (the tests of this
    module run either; ``NUMBA_DISABLE_JIT=1`` runs only the latter)."""
    rng = np.random.default_rng(1)
    f = naive.pyfunc(G.first_upcrossing)
    for a, b, c, t in rng.uniform(-2, 2, size=(500, 4)):
        tm = abs(t) * 3.5
        x, y = G.first_upcrossing(a, b, c, tm), f(a, b, c, tm)
        assert (math.isinf(x) and math.isinf(y)) or abs(x - y) <= 1e-15 * (1 + abs(x))


ATAN2_ULP = 3  # measured maximum over 1.2e7 random pairs of 40 decades (2-3 ulp)
wide = st.floats(-1e30, 1e30, allow_nan=False, allow_infinity=False)


def _atan2_close(y, x):
    got, ref = G.atan2(y, x), math.atan2(y, x)
    assert abs(got - ref) <= ATAN2_ULP * math.ulp(ref), (y, x, got, ref)
    assert math.copysign(1.0, got) == math.copysign(1.0, ref), (y, x, got, ref)


@settings(max_examples=EX)
@given(y=wide, x=wide)
@example(y=0.0, x=-0.0)  # signed zeros as IEEE: atan2(±0, -0) = ±π, atan2(±0, +0) = ±0
@example(y=-0.0, x=-0.0)
@example(y=-0.0, x=1.0)
@example(y=1.0, x=0.0)
@example(y=1e-300, x=-1.0)
@example(y=math.sqrt(2.0) - 1.0, x=1.0)  # the π/8 reduction boundary
def test_atan2_matches_libm(y, x):
    _atan2_close(y, x)


def test_atan2_matches_libm_dense():
    """Every octant and both reductions, magnitudes over 40 decades, and the edge of each
    reduction, against libm to ``ATAN2_ULP``; fails if a polynomial coefficient or a reduction
    constant is wrong (an error of 1e-15 in either is ~5 ulp here)."""
    rng = np.random.default_rng(7)
    mag = np.exp(rng.uniform(-46, 46, size=(4000, 2)))
    sign = rng.choice([-1.0, 1.0], size=(4000, 2))
    pairs = list(mag * sign) + list(rng.normal(size=(4000, 2)))
    t8 = math.sqrt(2.0) - 1.0
    for k in range(-50, 51):
        r = t8 * (1 + k * 1e-15)
        pairs += [(r, 1.0), (1.0, r), (-r, -1.0), (1.0, 1.0 + k * 1e-15)]
    for y, x in pairs:
        _atan2_close(float(y), float(x))


def test_atan2_agrees_without_jit():
    f = naive.pyfunc(G.atan2)
    rng = np.random.default_rng(3)
    for y, x in rng.normal(size=(500, 2)):
        assert G.atan2(y, x) == f(y, x)


SINCOS_ULP = 2  # measured maximum: 1 ulp for |x| <= 7 (the angles of a run), 2 up to 1e5


def _sincos_close(x):
    sn, cs = G.sincos(x)
    for got, ref in ((sn, math.sin(x)), (cs, math.cos(x))):
        assert abs(got - ref) <= SINCOS_ULP * math.ulp(ref), (x, got, ref)


@settings(max_examples=EX)
@given(x=st.one_of(st.floats(-7.0, 7.0), st.floats(-1e5, 1e5), st.floats(-1e-3, 1e-3)))
@example(x=0.0)
@example(x=-0.0)
@example(x=math.pi / 4)  # the edge of the polynomials' interval
@example(x=math.pi / 2)  # a zero of cos: the three-part reduction keeps its relative accuracy
@example(x=1e5)
def test_sincos_matches_libm(x):
    _sincos_close(x)


def test_sincos_matches_libm_dense():
    """Every quadrant, multiples of π/4 and π/2 and their neighbours, and beyond the range
    (libm itself); fails if a coefficient or a part of π/2 is off by one unit in its last
    place of 1e-15 relative."""
    rng = np.random.default_rng(11)
    k = np.arange(-40, 41)
    xs = list(rng.uniform(-7, 7, 20000)) + list(rng.uniform(-1e5, 1e5, 4000))
    for base in (k * math.pi / 2, k * math.pi / 4):
        xs += list(base) + list(np.nextafter(base, np.inf)) + list(np.nextafter(base, -np.inf))
    for x in xs:
        _sincos_close(float(x))
    for x in (1e5 * (1 + 1e-15), -3e7, 1e300):
        assert G.sincos(x) == (math.sin(x), math.cos(x))
    assert all(math.isnan(v) for v in G.sincos(math.nan)) and all(math.isnan(v) for v in G.sincos(math.inf))


def test_sincos_agrees_without_jit():
    f = naive.pyfunc(G.sincos)
    for x in np.random.default_rng(5).uniform(-8, 8, 500):
        assert G.sincos(x) == f(x)


# ----------------------------------------------------------------- rotation primitives
@settings(max_examples=100)
@given(p=vec, o=vec, u=unit(), th=st.floats(-7, 7))
def test_rotate_point_and_decompose(p, o, u, th):
    x = np.array(G.rotate_point(*p, *o, *u, math.cos(th), math.sin(th)))
    np.testing.assert_allclose(x, naive.rotate(p, o, u, th), atol=1e-13 * (1 + np.abs(p - o).max()))
    par, q0, q1, q2, w0, w1, w2 = G.decompose(*p, *o, *u)
    perp, w = np.array([q0, q1, q2]), np.array([w0, w1, w2])
    np.testing.assert_allclose(o + par * u + perp, p, atol=1e-13 * (1 + np.abs(p).max()))
    assert abs(perp @ u) <= 1e-13 * (1 + np.linalg.norm(p - o))
    np.testing.assert_allclose(w, np.cross(u, perp), atol=1e-14 * (1 + np.linalg.norm(p - o)))


@settings(max_examples=EX)
@given(p=vec, o=vec, u=unit(), t0=st.one_of(st.just(0.0), st.floats(0.0, 6.0)),
       half=st.floats(1e-6, 0.5 * math.pi), pad=st.floats(0.0, 2.0), dirs=st.integers(0, 2**32 - 1))
def test_arc_window_box_holds_the_padded_arc(p, o, u, t0, half, pad, dirs):
    """Every point within ``pad`` of the arc swept from ``t0`` to ``t0 + 2 half`` (explicit
    rotations, dense in angle, random offsets of length ``pad``) lies in the window's box, and
    ``window_angles`` is :func:`sincos` of the midpoint and of the half-angle (exactly: the
    kernels' windows must be the same whichever computes them)."""
    cm, sm, ch, sh = G.window_angles(t0, half)
    (s_m, c_m), (s_h, c_h) = G.sincos(t0 + half), G.sincos(half)
    assert (cm, sm, ch, sh) == (c_m, s_m, c_h, s_h)
    par, q0, q1, q2, w0, w1, w2 = G.decompose(*p, *o, *u)
    rr = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
    mx, my, mz, xlo, xhi, ylo, yhi, zlo, zhi = G.arc_window_box((*o, *u), (par, q0, q1, q2, w0, w1, w2), rr,
                                                                (cm, sm, ch, sh), half, pad)
    np.testing.assert_allclose([mx, my, mz], naive.rotate(p, o, u, t0 + half), atol=1e-12 * (1 + np.abs(p).max()))
    arc = naive.rotate(p, o, u, np.linspace(t0, t0 + 2 * half, 201))
    off = np.random.default_rng(dirs).normal(size=(201, 3))
    off *= pad / np.maximum(np.linalg.norm(off, axis=1), 1e-300)[:, None]
    tol = 1e-12 * (1 + np.abs(p).max() + np.abs(o).max() + pad)
    for pts in (arc, arc + off, arc - off):
        assert np.all(pts[:, 0] >= xlo - tol) and np.all(pts[:, 0] <= xhi + tol)
        assert np.all(pts[:, 1] >= ylo - tol) and np.all(pts[:, 1] <= yhi + tol)
        assert np.all(pts[:, 2] >= zlo - tol) and np.all(pts[:, 2] <= zhi + tol)


# ------------------------------------------------------------- sphere contact (rotation)
@st.composite
def sphere_rotation_case(draw):
    """A body sphere ``p`` rotating about ``(O, u)`` and a fixed sphere ``q``: either generic or
    constructed to graze the touching distance at a chosen angle."""
    p, o, u = draw(vec), draw(vec), draw(unit())
    touch = draw(st.floats(0.3, 2.0))
    tm = draw(theta_max)
    mode = draw(st.sampled_from(["generic", "near", "graze"]))
    if mode == "generic":
        q = draw(vec)
    elif mode == "near":
        # q placed so that p's circle passes at about ``touch`` from it: roots are common
        ps = naive.rotate(p, o, u, draw(st.floats(0.05, 6.2)))
        q = ps + draw(unit()) * touch * draw(st.floats(0.3, 1.5))
    else:
        th = draw(st.floats(0.05, 6.2))
        ps = naive.rotate(p, o, u, th)
        t = np.cross(u, ps - o)
        assume(np.linalg.norm(t) > 1e-3)
        n = draw(unit())
        n = n - (n @ t) / (t @ t) * t  # normal to the velocity at θ*: tangency there
        assume(np.linalg.norm(n) > 1e-3)
        q = ps + (touch + draw(eps_off)) * n / np.linalg.norm(n)
    return p, q, touch, o, u, tm


@settings(max_examples=EX)
@given(case=sphere_rotation_case())
def test_sphere_contact_angle(case):
    p, q, touch, o, u, tm = case
    g = naive.sphere_gap_along(p, q, touch, o, u)
    assume(abs(g(0.0)) > 1e-9)  # a current contact: handled by the caller, not an event
    tk = G.sphere_contact_angle(*p, *q, touch, *o, *u, tm)
    tn = naive.sphere_contact_angle(p, q, touch, o, u, tm)
    r = float(np.linalg.norm(np.cross(u, p - o)))  # radius of p's circle
    check_root(tk, tn, g, tm, tol=1e-9 * max(1.0, r), slope_min=1e-3 * max(r, 1e-3))
    if math.isfinite(tk) and math.isfinite(tn) and abs(tk - tn) < 1e-6:
        # the entering root: the gap is positive just before (when the crossing is clean)
        if tk > 1e-5 and g(tk - 1e-5) > 1e-9:
            assert g(tk + 1e-5) < g(tk - 1e-5)


def test_sphere_contact_angle_long_arc_and_exit_root():
    # p starts inside the touching distance: the kernel must return the *next entering* root,
    # after the sphere has left, more than π away
    p, o, u = np.array([1.0, 0, 0]), np.zeros(3), np.array([0.0, 0, 1])
    q, touch = np.array([1.2, 0.0, 0.0]), 0.5
    tk = G.sphere_contact_angle(*p, *q, touch, *o, *u, 7.0)
    tn = naive.sphere_contact_angle(p, q, touch, o, u, 7.0)
    assert tk > math.pi and abs(tk - tn) < 1e-9
    g = naive.sphere_gap_along(p, q, touch, o, u)
    assert abs(g(tk)) < 1e-12 and g(tk - 1e-4) > 0 > g(tk + 1e-4)


@settings(max_examples=EX)
@given(q=vec, n=unit(), touch=st.floats(0.2, 2.0), o=vec, u=unit(), tm=theta_max)
def test_sphere_recontact_angle(q, n, touch, o, u, tm):
    """A sphere touching ``q`` now: the kernel's re-closing angle against a dense scan of the
    distance along explicit rotations, when the rotation opens the contact; ``inf`` when it
    closes it."""
    p = q + touch * n
    tk = G.sphere_recontact_angle(*p, *q, *o, *u, tm)
    g = lambda t: np.linalg.norm(naive.rotate(p, o, u, t) - q, axis=-1) - touch  # noqa: E731
    rate = (g(1e-6) - g(-1e-6)) / 2e-6
    r = float(np.linalg.norm(np.cross(u, p - o)))
    if rate < -1e-6 * max(r, 1e-3):
        assert math.isinf(tk)  # closing at first order: not a re-closing
        return
    assume(rate > 1e-6 * max(r, 1e-3))
    tn = naive.sphere_recontact_angle(p, q, o, u, tm)
    check_root(tk, tn, g, tm, tol=1e-9 * max(1.0, r), slope_min=1e-3 * max(r, 1e-3))


def test_sphere_recontact_angle_tiny_opening_rate():
    """The case of the mixture bed (seed 20) that overlapped by 4 % of a radius: the rotation
    opens a current contact at a tiny first-order rate and closes it 2ε later, strongly at
    second order (the axis passes between the two centres). With the gap at -2e-15 by
    round-off, the full equation has no entering root at all (``sphere_contact_angle`` gives
    inf and the rotation went through the sphere); the re-closing angle is 2ε regardless."""
    o, u = np.zeros(3), np.array([0.0, 0.0, 1.0])
    for eps in (1e-9, 1e-7, 1e-4, 0.1):
        p = np.array([0.4 * math.cos(-eps), 0.4 * math.sin(-eps), 0.3])  # angle -ε about the axis
        q = np.array([-0.6, 0.0, 0.1])  # angle π: the axis passes between them
        touch = float(np.linalg.norm(p - q))
        tk = G.sphere_recontact_angle(*p, *q, *o, *u, 1.0)
        assert abs(tk - 2 * eps) <= 1e-9 * eps, (eps, tk)
        if eps <= 1e-7:
            inside = touch * (1 + 2e-15)
            assert math.isinf(G.sphere_contact_angle(*p, *q, inside, *o, *u, 1.0))
        # the other sense of rotation closes the contact at once: no re-closing
        assert math.isinf(G.sphere_recontact_angle(*p, *q, *o, *(-u), 1.0))


@settings(max_examples=EX)
@given(p=vec, m=unit(), o=vec, u=unit(), tm=theta_max)
def test_plane_recontact_angle(p, m, o, u, tm):
    tk = G.plane_recontact_angle(*p, *m, *o, *u, tm)
    g = lambda t: naive.rotate(p, o, u, t) @ m - float(p @ m)  # noqa: E731
    rate = (g(1e-6) - g(-1e-6)) / 2e-6
    r = float(np.linalg.norm(np.cross(u, p - o)))
    if rate < -1e-6 * max(r, 1e-3):
        assert math.isinf(tk)
        return
    assume(rate > 1e-6 * max(r, 1e-3))
    tn = naive.plane_recontact_angle(p, m, o, u, tm)
    check_root(tk, tn, g, tm, tol=1e-9 * max(1.0, r), slope_min=1e-3 * max(r, 1e-3))


# ------------------------------------------------------------------ plane contact angle
@st.composite
def plane_rotation_case(draw):
    p, o, u = draw(vec), draw(vec), draw(unit())
    a = draw(st.floats(0.1, 1.0))
    m = draw(unit())
    tm = draw(theta_max)
    mode = draw(st.sampled_from(["generic", "near", "graze"]))
    if mode == "generic":
        h = draw(coord)
    elif mode == "near":
        ps = naive.rotate(p, o, u, draw(st.floats(0.05, 6.2)))
        h = float(m @ ps) - a + draw(st.floats(-1.0, 1.0))
    else:
        # graze: choose the plane tangent to the sphere's path at θ*, normal ⊥ velocity there
        th = draw(st.floats(0.05, 6.2))
        ps = naive.rotate(p, o, u, th)
        t = np.cross(u, ps - o)
        assume(np.linalg.norm(t) > 1e-3)
        m = m - (m @ t) / (t @ t) * t
        assume(np.linalg.norm(m) > 1e-3)
        m = m / np.linalg.norm(m)
        h = float(m @ ps) - a + draw(eps_off)
    return p, a, m, h, o, u, tm


@settings(max_examples=EX)
@given(case=plane_rotation_case())
def test_plane_contact_angle(case):
    p, a, m, h, o, u, tm = case
    g = naive.plane_gap_along(p, a, m, h, o, u)
    assume(abs(g(0.0)) > 1e-9)
    tk = G.plane_contact_angle(*p, a, *m, h, *o, *u, tm)
    tn = naive.plane_contact_angle(p, a, m, h, o, u, tm)
    r = float(np.linalg.norm(np.cross(u, p - o)))
    check_root(tk, tn, g, tm, tol=1e-9 * max(1.0, r), slope_min=1e-3 * max(r, 1e-3))


@settings(max_examples=EX)
@given(p=vec, o=vec, u=unit(), th=st.floats(0.0, 6.3), dh=st.floats(-1.0, 1.0), tm=theta_max)
def test_height_crossing_angle(p, o, u, th, dh, tm):
    height = float(naive.rotate(p, o, u, th)[2]) + dh  # a height p's circle often crosses
    g = naive.height_along(p, height, o, u)
    assume(abs(g(0.0)) > 1e-9)
    tk = G.height_crossing_angle(*p, height, *o, *u, tm)
    tn = naive.height_crossing_angle(p, height, o, u, tm)
    r = float(np.linalg.norm(np.cross(u, p - o)))
    check_root(tk, tn, g, tm, tol=1e-9 * max(1.0, r), slope_min=1e-3 * max(r * math.hypot(u[0], u[1]), 1e-3))


@settings(max_examples=EX)
@given(c=vec, o=vec, u=unit(), tm=theta_max)
def test_bottom_angle(c, o, u, tm):
    tk = G.bottom_angle(*c, *o, *u, tm)
    r = float(np.linalg.norm(np.cross(u, c - o)))
    amp = r * math.hypot(u[0], u[1])  # vertical amplitude of c's circle
    assume(amp > 1e-3)
    tn = naive.bottom_angle(c, o, u, tm)
    top = min(tm, TWO_PI)
    z = lambda t: naive.rotate(c, o, u, t)[2]  # noqa: E731
    # the minimum of a cosine of amplitude ``amp`` is located to sqrt(eps·|z| / amp) by the
    # golden-section search; the ends of the interval are excluded (a minimum within 1e-3 of
    # 0 or theta_max, the grid spacing, may be seen by one side only)
    tol = 50 * math.sqrt(2.2e-16 * (1 + abs(c[2]) + r) / amp)
    if math.isfinite(tn) and math.isfinite(tk):
        assert abs(tk - tn) <= tol, (tk, tn)
    elif math.isfinite(tk):
        assert tk < 1e-3 or tk > top - 1e-3
    elif math.isfinite(tn):
        assert tn < 1e-3 or tn > top - 1e-3
    if math.isfinite(tk):
        assert z(tk) <= z(min(tk + 1e-3, top)) + 1e-12 and z(tk) <= z(max(tk - 1e-3, 0)) + 1e-12


# ------------------------------------------------------------------------ release angles
@st.composite
def pivot_release_case(draw):
    s1, s2 = draw(vec), draw(vec)
    assume(np.linalg.norm(s2 - s1) > 0.3)
    u = (s2 - s1) / np.linalg.norm(s2 - s1)
    if draw(st.booleans()):
        u = -u  # either sense of rotation about the line
    c, p = draw(vec), draw(vec)
    # the swing axis e_z × (c - s1) must exist along the whole arc: keep c off the vertical
    # through s1 (its circle about the line stays away from it)
    return c, p, s1, s2, u, draw(theta_max)


def _min_horizontal(c, s, u):
    """Smallest horizontal distance of ``c``'s circle about ``(s, u)`` from the vertical
    through ``s`` (where the single-pivot swing axis is undefined)."""
    x = naive.rotate(c, s, u, np.linspace(0, TWO_PI, 400)) - s
    return float(np.min(np.hypot(x[:, 0], x[:, 1])))


@settings(max_examples=EX)
@given(case=pivot_release_case())
def test_pivot_release_angle(case):
    c, p, s1, s2, u, tm = case
    # c's circle about the line must stay clear of the vertical through s1 (where the swing
    # axis is undefined): its horizontal distance from s1 over the arc
    assume(_min_horizontal(c, s1, u) > 0.05)
    assume(np.linalg.norm(p - s2) > 0.05)
    rate = naive.pivot_release_rate(c, p, s1, s2, u)
    assume(abs(rate(0.0)) > 1e-6)
    tk = G.pivot_release_angle(*c, *p, *s1, *s2, *u, tm)
    tn = naive.pivot_release_angle(c, p, s1, s2, u, tm)
    # the naive rate is a central difference (error ~1e-10): roots located to ~1e-10/|rate'|
    check_root(tk, tn, rate, tm, tol=1e-7, direction=+1, angle_tol=1e-6, slope_min=1e-2)


@settings(max_examples=EX)
@given(c=vec, p=vec, s=vec, m=unit(), tm=theta_max)
def test_wall_release_angle(c, p, s, m, tm):
    assume(_min_horizontal(c, s, m) > 0.05)
    rate = naive.wall_release_rate(c, p, s, m)

    assume(abs(rate(0.0)) > 1e-6)
    tk = G.wall_release_angle(*c, *p, *s, *m, tm)
    tn = naive.wall_release_angle(c, p, s, m, tm)
    check_root(tk, tn, rate, tm, tol=1e-7, direction=+1, angle_tol=1e-6, slope_min=1e-2)


@settings(max_examples=EX)
@given(c=vec, p=vec, s=vec, m=unit(), tm=theta_max)
def test_wall_release_angle_about_minus_the_normal(c, p, s, m, tm):
    """The rotation of a (sphere pivot, wall) motion may be about ``-m`` (the sense lowering
    ``c``); ``wall_release_angle_about`` takes that axis."""
    f = G.wall_release_angle_about
    assume(_min_horizontal(c, s, m) > 0.05)
    rate = naive.wall_release_rate(c, p, s, m, -m)
    assume(abs(rate(0.0)) > 1e-6)
    tk = f(*c, *p, *s, *m, *(-m), tm)
    tn = naive.wall_release_angle(c, p, s, m, tm, u=-m)
    check_root(tk, tn, rate, tm, tol=1e-7, direction=+1, angle_tol=1e-6, slope_min=1e-2)
    # about +m it is wall_release_angle
    assert f(*c, *p, *s, *m, *m, tm) == G.wall_release_angle(*c, *p, *s, *m, tm)


@settings(max_examples=EX)
@given(p=vec, s=vec, d=unit(), u=unit(), tm=theta_max)
def test_direction_release_angle(p, s, d, u, tm):
    assume(np.linalg.norm(np.cross(u, p - s)) > 0.05)

    rate = naive.direction_release_rate(p, s, d, u)
    assume(abs(rate(0.0)) > 1e-6)
    tk = G.direction_release_angle(*p, *s, *d, *u, tm)
    tn = naive.direction_release_angle(p, s, d, u, tm)
    check_root(tk, tn, rate, tm, tol=1e-7, direction=+1, angle_tol=1e-6, slope_min=1e-2)


def test_pivot_release_matches_spec_form():
    """docs/model.md section 4: release of contact 2 when ``r'_z = s'_z (c'·r') / (c'·s')`` — at the
    kernel's angle the rotated sphere centre satisfies it, and the naive swing rate changes sign."""
    rng = np.random.default_rng(7)
    n_checked = 0
    for _ in range(200):
        s1, s2, c, p = rng.uniform(-2, 2, size=(4, 3))
        u = (s2 - s1) / np.linalg.norm(s2 - s1)
        t = G.pivot_release_angle(*c, *p, *s1, *s2, *u, TWO_PI)
        if not math.isfinite(t):
            continue
        cp, rp, sp = c - s1, naive.rotate(p, s1, u, t) - s1, s2 - s1
        cs = cp @ sp
        if abs(cs) < 1e-3:
            continue
        assert abs(rp[2] - sp[2] * (cp @ (p - s1)) / cs) <= 1e-9 * (1 + abs(sp[2] * (cp @ rp) / cs))
        n_checked += 1
    assert n_checked > 50


# ------------------------------------------------------------------------- translations
@st.composite
def translation_case(draw):
    p, v = draw(vec), draw(unit())
    touch = draw(st.floats(0.3, 2.0))
    if draw(st.booleans()):
        q = draw(vec)
    else:
        # a graze: q at distance touch (+ε) from the line, beside a point ahead
        t = draw(st.floats(0.1, 4.0))
        n = draw(unit())
        n = n - (n @ v) * v
        assume(np.linalg.norm(n) > 1e-3)
        q = p + t * v + (touch + draw(eps_off)) * n / np.linalg.norm(n)
    return p, q, touch, v


@settings(max_examples=EX)
@given(case=translation_case())
def test_sphere_contact_distance(case):
    p, q, touch, v = case
    g = lambda t: np.linalg.norm(p + np.multiply.outer(t, v) - q, axis=-1) - touch  # noqa: E731
    assume(abs(g(0.0)) > 1e-9)
    tk = G.sphere_contact_distance(*p, *q, touch, *v)
    tn = naive.sphere_contact_distance(p, q, touch, v)
    rho = float(np.linalg.norm(np.cross(v, q - p)))  # impact parameter
    if g(0.0) < 0:
        # already inside: approaching -> the contact is now (0), receding -> never (inf)
        assume(abs(naive.fd_rate(g, 1e-7)) > 1e-6)  # not moving exactly tangentially
        assert tk == tn, (tk, tn)
        return
    if math.isfinite(tk):
        assert tk >= 0 and abs(g(tk)) <= 1e-12 * (1 + tk + touch) * 10
    if rho < touch * (1 - 1e-6) and math.isfinite(tn):
        # clean hit: slope at the root >= sqrt(2e-6) ~ 1.4e-3; distances agree
        assert math.isfinite(tk) and abs(tk - tn) <= 1e-9 * (1 + tn) / math.sqrt(1 - (rho / touch) ** 2)
    elif rho > touch * (1 + 1e-6):
        assert math.isinf(tk) and math.isinf(tn)
    elif math.isfinite(tn) and math.isinf(tk):
        # graze: the scan's dip must be round-off deep
        worst, _ = naive.min_on(g, tn + 1.0, period=tn + 1.0)
        assert worst >= -1e-9


@settings(max_examples=EX)
@given(p=vec, a=st.floats(0.1, 1.0), m=unit(), h=coord, v=unit())
def test_plane_contact_distance(p, a, m, h, v):
    g0 = float(m @ p - h - a)
    assume(abs(g0) > 1e-9)
    tk = G.plane_contact_distance(*p, a, *m, h, *v)
    tn = naive.plane_contact_distance(p, a, m, h, v)
    if g0 < 0:
        assume(abs(m @ v) > 1e-9)  # not moving exactly parallel to the plane
        assert tk == tn, (tk, tn)  # inside: 0 when approaching, inf when receding
        return
    if math.isinf(tn):
        assert math.isinf(tk) or abs(m @ v) < 1e-12
    else:
        assert abs(tk - tn) <= 1e-9 * (1 + tn), (tk, tn)
        assert abs(m @ (p + tk * v) - h - a) <= 1e-12 * (1 + tk) * 10


def test_free_fall_onto_sphere_matches_spec():
    """docs/model.md section 4: free fall onto a sphere drops ``z_p - z_q - sqrt((a + b)² - ρ²)``."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        p, q = rng.uniform(-2, 2, size=(2, 3))
        p[2] = q[2] + 3.0
        touch = rng.uniform(0.5, 2.0)
        rho = math.hypot(*(p - q)[:2])
        t = G.sphere_contact_distance(*p, *q, touch, 0.0, 0.0, -1.0)
        if rho < touch:
            assert abs(t - (p[2] - q[2] - math.sqrt(touch**2 - rho**2))) < 1e-12
        else:
            assert math.isinf(t)


# ------------------------------------------------------------------------- quaternions
quat = st.tuples(*[st.floats(-1, 1)] * 4).map(np.array).filter(lambda q: np.linalg.norm(q) > 0.1)


@settings(max_examples=100)
@given(a=quat, b=quat, v=vec)
def test_quaternions(a, b, v):
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    ab = G.quat_mul(a, b)
    np.testing.assert_allclose(ab, naive.quat_mul(a, b), atol=1e-15 * 8)
    np.testing.assert_allclose(np.array(G.quat_rotate(a, *v)), naive.quat_rotate(a, v), atol=1e-14 * (1 + np.abs(v).max()))
    np.testing.assert_allclose(np.array(G.quat_rotate(a, *v)), naive.quat_matrix_scipy(a) @ v,
                               atol=1e-14 * (1 + np.abs(v).max()))
    # composition: rotating by a·b is rotating by b, then by a
    np.testing.assert_allclose(np.array(G.quat_rotate(ab, *v)), naive.quat_matrix_scipy(a) @ naive.quat_matrix_scipy(b) @ v,
                               atol=1e-13 * (1 + np.abs(v).max()))


def test_translation_invariance_of_kernels():
    """Translating every input point by the same vector (a periodic cell shift, or lifting the
    whole bed) changes no event angle or distance beyond round-off of the coordinates."""
    rng = np.random.default_rng(11)
    for shift in (np.array([20.0, 0, 0]), np.array([0, -20.0, 0]), np.array([7.0, 13.0, 100.0])):
        for _ in range(100):
            p, q, o = rng.uniform(-2, 2, size=(3, 3))
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            touch = rng.uniform(0.5, 1.5)
            t0 = G.sphere_contact_angle(*p, *q, touch, *o, *u, TWO_PI)
            t1 = G.sphere_contact_angle(*(p + shift), *(q + shift), touch, *(o + shift), *u, TWO_PI)
            g = naive.sphere_gap_along(p, q, touch, o, u)
            if math.isfinite(t0):
                # same root to round-off of |shift| ~ 1e2: gaps at both angles ~1e-13
                assert math.isfinite(t1) or abs(g(t0)) < 1e-9
                if math.isfinite(t1):
                    assert abs(g(t1)) < 1e-11 * (1 + np.abs(shift).max())
            v = rng.normal(size=3)
            v /= np.linalg.norm(v)
            d0 = G.sphere_contact_distance(*p, *q, touch, *v)
            d1 = G.sphere_contact_distance(*(p + shift), *(q + shift), touch, *v)
            assert (math.isinf(d0) and math.isinf(d1)) or abs(d0 - d1) < 1e-12 * (1 + np.abs(shift).max()) / 1e-3 or \
                abs(np.linalg.norm(p + d1 * v - q) - touch) < 1e-11
            # bottom and height events do not depend on horizontal shifts at all
            c = rng.uniform(-2, 2, size=3)
            b0 = G.bottom_angle(*c, *o, *u, TWO_PI)
            b1 = G.bottom_angle(*(c + shift), *(o + shift), *u, TWO_PI)
            assert (math.isinf(b0) and math.isinf(b1)) or abs(b0 - b1) < 1e-9


def test_the_view_runs_the_compiled_step():
    """``G.f`` (``tests/compiled.py``) runs the step's machine code through a trampoline, which
    compiles the step; the step called directly from Python runs its plain-Python function."""
    step = _geometry.cross
    if not isinstance(step, CPUDispatcher):  # NUMBA_DISABLE_JIT=1: a step is a plain function
        assert G.cross is step
        return
    assert isinstance(G.cross, Trampoline)
    assert step(1.0, 0.0, 0.0, 0.0, 1.0, 0.0) == (0.0, 0.0, 1.0)
    assert G.cross(1.0, 0.0, 0.0, 0.0, 1.0, 0.0) == (0.0, 0.0, 1.0)
    assert step.signatures


@pytest.mark.parametrize("fn", ["first_upcrossing", "sphere_contact_angle", "plane_contact_angle",
                                "height_crossing_angle", "bottom_angle", "pivot_release_angle",
                                "wall_release_angle", "direction_release_angle", "sphere_contact_distance",
                                "plane_contact_distance"])
def test_py_func_matches_jit(fn):
    """Every geometry kernel gives the same result as plain Python (``.py_func``)."""
    f = getattr(G, fn)
    pf = naive.pyfunc(f)
    nargs = pf.__code__.co_argcount
    rng = np.random.default_rng(zlib.crc32(fn.encode()))  # stable across processes, unlike hash()
    finite = 0
    for _ in range(200):
        args = list(rng.uniform(-2, 2, size=nargs))
        if fn != "first_upcrossing":
            args[-1] = abs(args[-1]) * 3.5 if "angle" in fn else args[-1]
        x, y = f(*args), pf(*args)
        assert (math.isinf(x) and math.isinf(y)) or abs(x - y) <= 1e-13 * (1 + abs(x)), (fn, args, x, y)
        finite += math.isfinite(x)
    assert finite >= 10, f"{fn}: only {finite} of 200 random cases have an event"
