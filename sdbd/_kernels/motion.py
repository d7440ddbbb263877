"""Motion selection (the steepest allowed motion) and the events that end a motion.

A body's contacts are grouped by *pivot*: one fixed sphere (with a periodic image shift) or
one wall. Candidate motions keep the contacts of at most two pivots closed:

=====  =====================================  ==================================
kind   kept pivots                            motion
=====  =====================================  ==================================
0      none                                   translation straight down
1      sphere s                               rotation about ``e_z × (c - s)`` through s
2      spheres s1, s2                         rotation about the line s1–s2
3      sphere s, wall m                       rotation about ``m`` through s
4      wall m                                 translation ``-(e_z - m_z m)``
5      walls m1, m2                           translation along ``m1 × m2``
=====  =====================================  ==================================

A motion is *allowed* when it lowers the centre of mass and opens every other contact; the
tests are first order, then second order where the first is neutral, then a trial step
``Δφ`` where both are neutral (each resolution counted).

Motion parameters travel in a float array ``mv``: ``[rot, ux, uy, uz, ox, oy, oz, rref,
drawn]`` (``rot`` = 1 for rotations; ``u`` the unit axis or direction; ``O`` a point on the
axis; ``rref`` the speed normalisation: at unit parameter rate no point moves faster than 1;
``drawn`` = 1 when a first-order tie of the axis or sense was resolved by a seeded draw).
"""
from __future__ import annotations

import math

import numpy as np

from ._jit import step
from . import rng
from .._codes import C_RANDOM_AXIS, C_SECOND_ORDER, C_TRIAL_STEP, N_COUNTERS  # noqa: F401 (sizes the counters)
from .geometry import cross, rotate_point, sincos


#: the motion parameters of free fall, and of a motion that does not exist
FALL = (0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0)
NO_MOTION = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0)

#: how a roll's axis is found (:func:`one_pivot_axis`, :func:`roll_axis`): found; no roll lowers
#: the centre of mass (hanging below the pivots, or a vertical axis); equally steep choices, of
#: which the caller draws one from the body's stream
AXIS_FOUND, AXIS_NONE, AXIS_DRAW = 0, 1, 2


@step(arrays=True)
def pivot_position(g, pv, fixed):
    """Centre of the sphere pivot ``g`` (a fixed sphere, shifted by its periodic image)."""
    j = pv.other[g]
    return fixed.pos[j, 0] + pv.sx[g], fixed.pos[j, 1] + pv.sy[g], fixed.pos[j, 2]


@step()
def distance(x, y, z, ox, oy, oz):
    return math.sqrt((x - ox) ** 2 + (y - oy) ** 2 + (z - oz) ** 2)


@step()
def far_side(r, x, y, z, a, ox, oy, oz):
    """``max(r, |x - O| + a)``: ``r`` or the distance from ``O`` of the far side of the sphere of
    radius ``a`` centred at ``x``, whichever is larger."""
    d = distance(x, y, z, ox, oy, oz) + a
    return d if d > r else r


@step(arrays=True)
def _rref(body, ox, oy, oz):
    """The speed normalisation of a rotation about an axis through ``O``: the largest distance
    from ``O`` of the centre of mass and of the body's spheres (their far sides)."""
    P, A, c = body.P, body.A, body.c
    r = distance(c[0], c[1], c[2], ox, oy, oz)
    for i in range(body.m):
        r = far_side(r, P[i, 0], P[i, 1], P[i, 2], A[i], ox, oy, oz)
    return r


@step()
def one_pivot_axis(dx, dy, dz, tol):
    """The horizontal axis ``e_z × d`` (normalised) of the roll about one sphere pivot, ``d`` the
    centre of mass minus the pivot. Returns ``(how, ux, uy)``, ``how`` one of ``AXIS_*``: none
    when the centre hangs straight below the pivot; a draw when it is exactly above it (every
    horizontal axis is equally steep, to second order)."""
    ux, uy = -dy, dx
    n = math.sqrt(ux * ux + uy * uy)
    dn = math.sqrt(dx * dx + dy * dy + dz * dz)
    if n <= tol * dn:
        return (AXIS_NONE if dz <= 0.0 else AXIS_DRAW), 0.0, 0.0
    return AXIS_FOUND, ux / n, uy / n


@step()
def roll_axis(ux, uy, uz, dx, dy, dz, tol):
    """The axis ``u`` (normalised, through the pivot sphere) of a roll about two pivots, in the
    sense that lowers the centre of mass (``d`` the centre of mass minus the pivot sphere).
    Returns ``(how, ux, uy, uz)``, ``how`` one of ``AXIS_*``: none for a vertical axis or when the
    centre is below the axis (hanging on two); a draw of the sense when the centre is in the
    vertical plane of the axis (both senses equally steep to first order)."""
    n = math.sqrt(ux * ux + uy * uy + uz * uz)
    ux, uy, uz = ux / n, uy / n, uz / n
    if abs(uz) > 1.0 - 1e-14:
        return AXIS_NONE, ux, uy, uz  # vertical axis: c cannot descend
    vx, vy, vz = cross(ux, uy, uz, dx, dy, dz)
    vn = math.sqrt(vx * vx + vy * vy + vz * vz)
    if vz > tol * vn:
        return AXIS_FOUND, -ux, -uy, -uz
    if vz >= -tol * vn:
        par = dx * ux + dy * uy + dz * uz
        if dz - par * uz <= 0.0:
            return AXIS_NONE, ux, uy, uz  # below the axis: hanging on two
        return AXIS_DRAW, ux, uy, uz
    return AXIS_FOUND, ux, uy, uz


@step(arrays=True)
def velocity(mv, x, y, z):
    """Velocity and acceleration of the point ``x`` under motion ``mv`` at unit parameter rate
    scaled by ``1 / rref`` (so speeds are at most 1)."""
    if mv[0] == 0.0:
        return mv[1], mv[2], mv[3], 0.0, 0.0, 0.0
    w = 1.0 / mv[7]
    dx, dy, dz = x - mv[4], y - mv[5], z - mv[6]
    vx, vy, vz = cross(mv[1], mv[2], mv[3], dx, dy, dz)
    par = dx * mv[1] + dy * mv[2] + dz * mv[3]
    px, py, pz = dx - par * mv[1], dy - par * mv[2], dz - par * mv[3]
    return vx * w, vy * w, vz * w, -px * w * w, -py * w * w, -pz * w * w


@step()
def displace_trig(mv, step, cs, sn, x, y, z):
    """:func:`displace` with ``cs, sn = cos(step), sin(step)`` given (used for rotations only):
    the sphere kernel computes them once per event for its trial step."""
    if mv[0] == 0.0:
        return x + step * mv[1], y + step * mv[2], z + step * mv[3]
    return rotate_point(x, y, z, mv[4], mv[5], mv[6], mv[1], mv[2], mv[3], cs, sn)


@step(arrays=True)
def displace(mv, step, x, y, z):
    """Position of ``x`` after the motion by ``step`` (radians, or length for translations)."""
    sn, cs = (0.0, 1.0) if mv[0] == 0.0 else sincos(step)
    return displace_trig(mv, step, cs, sn, x, y, z)


@step()
def sphere_gap(x, y, z, qx, qy, qz, a, b):
    """Gap between a sphere of radius ``a`` centred at ``x`` and one of radius ``b`` at ``q``."""
    return distance(x, y, z, qx, qy, qz) - a - b


@step(arrays=True)
def wall_gap(walls, w, x, y, z, a):
    """Gap between a sphere of radius ``a`` centred at ``x`` and wall ``w`` (a row ``[m, h]``)."""
    return walls[w, 0] * x + walls[w, 1] * y + walls[w, 2] * z - walls[w, 3] - a


@step(arrays=True)
def contact_gap(k, body, ck, fixed, walls, x, y, z):
    """Gap of contact ``k`` if its body sphere were centred at ``(x, y, z)``."""
    j = ck.other[k]
    a = body.A[ck.sphere[k]]
    if j >= 0:
        return sphere_gap(x, y, z, fixed.pos[j, 0] + ck.sx[k], fixed.pos[j, 1] + ck.sy[k], fixed.pos[j, 2], a,
                          fixed.rad[j])
    return wall_gap(walls, -1 - j, x, y, z, a)


@step()
def contact_normal(px, py, pz, fx, fy, fz, sx, sy):
    """Unit normal from a fixed sphere (centre ``f`` shifted by ``(sx, sy)``) to ``p``, and the
    distance: the part of the rates of a contact that does not depend on the motion."""
    nx, ny, nz = px - fx - sx, py - fy - sy, pz - fz
    d = math.sqrt(nx * nx + ny * ny + nz * nz)
    return nx / d, ny / d, nz / d, d


@step()
def sphere_rates(mv, nx, ny, nz, d, bound, vx, vy, vz, ax, ay, az):
    """First and (normalised) second derivative along ``mv`` of the gap of a sphere contact of
    normal ``n`` at distance ``d`` (:func:`contact_normal`), the body sphere's centre moving with
    velocity ``v`` and acceleration ``a`` (:func:`velocity`); ``bound`` is the body's bounding
    radius, the length scale of a translation."""
    scale = mv[7] if mv[0] != 0.0 else bound
    g1 = nx * vx + ny * vy + nz * vz
    g2 = (vx * vx + vy * vy + vz * vz - g1 * g1) / d + nx * ax + ny * ay + nz * az
    return g1, g2 * scale


@step()
def wall_rates(mv, mx, my, mz, bound, vx, vy, vz, ax, ay, az):
    """:func:`sphere_rates` for a wall contact of normal ``m``."""
    scale = mv[7] if mv[0] != 0.0 else bound
    g1 = mx * vx + my * vy + mz * vz
    g2 = mx * ax + my * ay + mz * az
    return g1, g2 * scale


@step(arrays=True)
def contact_rates(mv, k, body, ck, fixed, walls):
    """First and (normalised) second derivative of the gap of contact ``k`` along ``mv``."""
    i = ck.sphere[k]
    px, py, pz = body.P[i, 0], body.P[i, 1], body.P[i, 2]
    vx, vy, vz, ax, ay, az = velocity(mv, px, py, pz)
    j = ck.other[k]
    if j >= 0:
        fpos = fixed.pos
        nx, ny, nz, d = contact_normal(px, py, pz, fpos[j, 0], fpos[j, 1], fpos[j, 2], ck.sx[k], ck.sy[k])
        return sphere_rates(mv, nx, ny, nz, d, body.bound, vx, vy, vz, ax, ay, az)
    w = -1 - j
    return wall_rates(mv, walls[w, 0], walls[w, 1], walls[w, 2], body.bound, vx, vy, vz, ax, ay, az)


@step(arrays=True)
def build_motion(kind, g1, g2, pv, fixed, walls, body, tol, st):
    """Build the motion of ``kind`` for pivots ``g1``, ``g2`` of ``pv``. Returns ``(ok, mv)`` with ``mv``
    a 9-tuple (see the module docstring; a tuple, so that trying candidates allocates nothing).
    ``ok`` is False when the motion does not exist (parallel walls, a horizontal wall alone, a
    vertical rotation axis, hanging below the pivots) — such a motion cannot lower ``c``."""
    g_other = pv.other
    c = body.c
    cx, cy, cz = c[0], c[1], c[2]
    if kind == 0:
        return True, FALL
    if kind == 4 or kind == 5:
        wa = -1 - g_other[g1]
        mx, my, mz = walls[wa, 0], walls[wa, 1], walls[wa, 2]
        if kind == 4:
            dx, dy, dz = mz * mx, mz * my, mz * mz - 1.0
        else:
            wb = -1 - g_other[g2]
            dx, dy, dz = cross(mx, my, mz, walls[wb, 0], walls[wb, 1], walls[wb, 2])
            if dz > 0.0:
                dx, dy, dz = -dx, -dy, -dz
        n = math.sqrt(dx * dx + dy * dy + dz * dz)
        if n < 1e-12:
            return False, NO_MOTION
        return True, (0.0, dx / n, dy / n, dz / n, 0.0, 0.0, 0.0, 1.0, 0.0)
    sx, sy, sz = pivot_position(g1, pv, fixed)
    dx, dy, dz = cx - sx, cy - sy, cz - sz
    drawn = 0.0
    if kind == 1:
        how, ux, uy = one_pivot_axis(dx, dy, dz, tol)
        uz = 0.0
        if how == AXIS_NONE:
            return False, NO_MOTION  # hanging straight below the pivot: no swing lowers c
        if how == AXIS_DRAW:
            # c exactly above the pivot: draw the axis from the body's stream (counted)
            ang = 2.0 * math.pi * rng.uniform(st)
            ux, uy = math.cos(ang), math.sin(ang)
            drawn = 1.0
    else:
        if kind == 2:
            tx, ty, tz = pivot_position(g2, pv, fixed)
            how, ux, uy, uz = roll_axis(tx - sx, ty - sy, tz - sz, dx, dy, dz, tol)
        else:
            w = -1 - g_other[g2]
            how, ux, uy, uz = roll_axis(walls[w, 0], walls[w, 1], walls[w, 2], dx, dy, dz, tol)
        if how == AXIS_NONE:
            return False, NO_MOTION
        if how == AXIS_DRAW:
            if rng.uniform(st) < 0.5:
                ux, uy, uz = -ux, -uy, -uz
            drawn = 1.0
    rref = _rref(body, sx, sy, sz)
    return True, (1.0, ux, uy, uz, sx, sy, sz, rref, drawn)


#: what the rates of one contact say about a motion (:func:`rate_verdict`): it opens the contact
#: to first order, or to second order; it closes it; both orders are neutral (the trial step decides)
OPENS, OPENS_SECOND, CLOSES, NEUTRAL = 0, 1, 2, 3


@step()
def rate_verdict(g1, g2, tol_rate):
    """The verdict (``OPENS`` ...) of the first and second rates ``g1``, ``g2`` of one contact's gap
    (:func:`contact_rates`) on a motion: the first order decides unless it is within ``tol_rate``
    of zero, then the second."""
    if g1 > tol_rate:
        return OPENS
    if g1 < -tol_rate:
        return CLOSES
    if g2 > tol_rate:
        return OPENS_SECOND
    if g2 < -tol_rate:
        return CLOSES
    return NEUTRAL


@step()
def descent(mv, vx, vy, vz, az, bound, tol_steep):
    """Whether the motion ``mv`` lowers the centre of mass, whose velocity is ``v`` and whose
    acceleration has the vertical component ``az`` (:func:`velocity`): to first order, or to
    second order when the first is within ``tol_steep`` of zero. Returns
    ``(descends, steepness, n2)``: the steepness ``vz / |v|`` (``-1e-300`` at second order, so
    that any first-order descent is steeper) and 1 if second order decided."""
    vn = math.sqrt(vx * vx + vy * vy + vz * vz)
    if vz < -tol_steep:
        return True, vz / vn, 0
    if vz <= tol_steep:
        scale = mv[7] if mv[0] != 0.0 else bound
        if az * scale < -tol_steep:
            return True, -1e-300, 1
    return False, 0.0, 0


@step()
def replaces(steep, best_steep, best_kind, tol_steep):
    """Whether an allowed motion of steepness ``steep`` replaces the best one so far.
    Candidates come with fewer kept pivots first; one with more replaces one with fewer only if
    it is steeper beyond the tolerance: at a release the freed motion and the constrained one
    are tangent (equally steep) and the freed one must win."""
    return steep < best_steep - tol_steep or (best_kind < 0 and steep < best_steep)


@step()
def n_candidates(ng):
    """How many candidate motions a body with ``ng`` pivots has: free fall, one per pivot, one
    per pair of pivots."""
    return 1 + ng + ng * (ng - 1) // 2


@step()
def candidate(idx, ng, g_other, p1, p2):
    """The ``idx``-th candidate motion of a body with the pivots ``g_other[:ng]`` (the other
    parties): free fall, then the motion about each pivot, then about each pair ``(p1, p2)`` in
    order (``p1``, ``p2`` start at 0, 1 and are advanced here). Returns
    ``(kind, ga, gb, p1, p2)``."""
    if idx == 0:
        return 0, -1, -1, p1, p2
    if idx <= ng:
        return (1 if g_other[idx - 1] >= 0 else 4), idx - 1, -1, p1, p2
    kind, ga, gb = pair_kind(p1, p2, g_other)
    p2 += 1
    if p2 == ng:
        p1 += 1
        p2 = p1 + 1
    return kind, ga, gb, p1, p2


@step(arrays=True)
def count_resolutions(counters, n2, n3, mv):
    """Count how the chosen motion ``mv`` was decided: contacts at second order (``n2``), by the
    trial step (``n3``), and a tie drawn from the stream."""
    counters[C_SECOND_ORDER] += n2
    counters[C_TRIAL_STEP] += n3
    if mv[8] != 0.0:
        counters[C_RANDOM_AXIS] += 1


@step()
def n_alternatives(kind, mv):
    """How many equally steep choices a motion drawn from the stream has (1 if it was not
    drawn): 8 horizontal axes for a roll over one pivot, 2 senses for a roll over two."""
    if mv[8] == 0.0:
        return 1
    return 8 if kind == 1 else 2


@step()
def alternative(kind, mv, k_alt, n_alt):
    """The ``k_alt``-th of the ``n_alt`` equally steep choices of the drawn motion ``mv``, tried
    in this fixed order when a contact blocks the one drawn (``k_alt = 0``): the axis turned by
    ``k_alt / n_alt`` of a turn about ``e_z`` (one pivot), the sense reversed (two)."""
    if k_alt == 0:
        return mv
    if kind == 1:
        ang = k_alt * (2.0 * math.pi / n_alt)
        ca, sa = math.cos(ang), math.sin(ang)
        return (1.0, mv[1] * ca - mv[2] * sa, mv[1] * sa + mv[2] * ca, 0.0, mv[4], mv[5], mv[6], mv[7], 1.0)
    return (1.0, -mv[1], -mv[2], -mv[3], mv[4], mv[5], mv[6], mv[7], 1.0)


@step(arrays=True)
def evaluate(mv, kept1, kept2, body, ck, nk, fixed, walls, prm):
    """Is ``mv`` allowed (it lowers the centre of mass and opens every contact but those of the
    kept pivots; the tolerances are those of ``prm``, :class:`~sdbd._kernels.state.Params`)?
    Returns ``(allowed, steepness, n2, n3)``: the numbers of neutral first-order tests decided
    at second order and by the trial step."""
    tol_rate, tol_steep, trial = prm.tol_rate, prm.tol_steep, prm.trial
    c, P, bscale = body.c, body.P, body.bound
    vx, vy, vz, ax, ay, az = velocity(mv, c[0], c[1], c[2])
    descends, steep, n2 = descent(mv, vx, vy, vz, az, bscale, tol_steep)
    if not descends:
        return False, 0.0, 0, 0
    n3 = 0
    step = trial if mv[0] != 0.0 else trial * bscale
    for k in range(nk):
        g = ck.group[k]
        if g == kept1 or g == kept2:
            continue
        g1, g2 = contact_rates(mv, k, body, ck, fixed, walls)
        verdict = rate_verdict(g1, g2, tol_rate)
        if verdict == OPENS:
            continue
        if verdict == CLOSES:
            return False, 0.0, 0, 0
        if verdict == OPENS_SECOND:
            n2 += 1
            continue
        i = ck.sphere[k]
        x, y, z = displace(mv, step, P[i, 0], P[i, 1], P[i, 2])
        before = contact_gap(k, body, ck, fixed, walls, P[i, 0], P[i, 1], P[i, 2])
        after = contact_gap(k, body, ck, fixed, walls, x, y, z)
        if after > before:
            n3 += 1
            continue
        return False, 0.0, 0, 0
    return True, steep, n2, n3


@step()
def pair_kind(g1, g2, g_other):
    """Kind and ordered pivots of the motion keeping pivots ``g1`` and ``g2`` (sphere first)."""
    s1 = g_other[g1] >= 0
    s2 = g_other[g2] >= 0
    if s1 and s2:
        return 2, g1, g2
    if s1:
        return 3, g1, g2
    if s2:
        return 3, g2, g1
    return 5, g1, g2


@step(arrays=True)
def select(body, ck, nk, pv, ng, fixed, walls, prm, st, counters):
    """The steepest allowed motion of ``body`` (:class:`~sdbd._kernels.state.Moving`) with the
    contacts ``ck[:nk]`` grouped into the pivots ``pv[:ng]`` (``prm`` gives the tolerances; ties
    are drawn from the stream ``st``). Returns ``(kind, g1, g2, mv)``; ``kind = -1`` when none
    is allowed (the body is stable). The resolutions of the chosen motion are counted."""
    g_other, tol_steep = pv.other, prm.tol_steep
    # not -1: replaces would also be compiled for Literal[int](-1)
    best_kind, best_g1, best_g2 = np.int64(-1), -1, -1
    best_mv = NO_MOTION
    best_steep = 0.0
    best_n2 = 0
    best_n3 = 0
    p1 = np.int64(0)  # not 0: candidate would also be compiled for Literal[int](0)
    p2 = np.int64(1)
    for idx in range(n_candidates(ng)):
        kind, a, b, p1, p2 = candidate(idx, ng, g_other, p1, p2)
        ok, mv = build_motion(kind, a, b, pv, fixed, walls, body, tol_steep, st)
        if not ok:
            continue
        # a tie drawn from the stream (equally steep axes or senses) that another contact blocks:
        # the other equally steep choices are tried in a fixed order, so the body leaves the
        # unstable equilibrium wherever it can (one evaluate call site: LLVM inlines it once)
        n_alt = n_alternatives(kind, mv)
        allowed, steep, n2, n3 = False, 0.0, 0, 0
        for k_alt in range(n_alt):
            alt = alternative(kind, mv, k_alt, n_alt)
            allowed, steep, n2, n3 = evaluate(alt, a, b, body, ck, nk, fixed, walls, prm)
            if allowed:
                mv = alt
                break
        if allowed and replaces(steep, best_steep, best_kind, tol_steep):
            best_kind, best_g1, best_g2, best_mv, best_steep = kind, a, b, mv, steep
            best_n2, best_n3 = n2, n3
            if kind == 0:
                break  # free fall is the steepest motion there is
    if best_kind >= 0:
        count_resolutions(counters, best_n2, best_n3, best_mv)
    return best_kind, best_g1, best_g2, best_mv
