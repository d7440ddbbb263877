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


@step(arrays=True)
def pivot_position(g, pv, fixed):
    """Centre of the sphere pivot ``g`` (a fixed sphere, shifted by its periodic image)."""
    j = pv.other[g]
    return fixed.pos[j, 0] + pv.sx[g], fixed.pos[j, 1] + pv.sy[g], fixed.pos[j, 2]


@step(arrays=True)
def _rref(body, ox, oy, oz):
    """The speed normalisation of a rotation about an axis through ``O``: the largest distance
    from ``O`` of the centre of mass and of the body's spheres (their far sides)."""
    P, A, c = body.P, body.A, body.c
    r = math.sqrt((c[0] - ox) ** 2 + (c[1] - oy) ** 2 + (c[2] - oz) ** 2)
    for i in range(body.m):
        d = math.sqrt((P[i, 0] - ox) ** 2 + (P[i, 1] - oy) ** 2 + (P[i, 2] - oz) ** 2) + A[i]
        if d > r:
            r = d
    return r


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
    return math.sqrt((x - qx) ** 2 + (y - qy) ** 2 + (z - qz) ** 2) - a - b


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
    none = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0)
    g_other = pv.other
    c = body.c
    cx, cy, cz = c[0], c[1], c[2]
    if kind == 0:
        return True, (0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0)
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
            return False, none
        return True, (0.0, dx / n, dy / n, dz / n, 0.0, 0.0, 0.0, 1.0, 0.0)
    sx, sy, sz = pivot_position(g1, pv, fixed)
    dx, dy, dz = cx - sx, cy - sy, cz - sz
    drawn = 0.0
    if kind == 1:
        ux, uy, uz = -dy, dx, 0.0  # e_z × (c - s)
        n = math.sqrt(ux * ux + uy * uy)
        dn = math.sqrt(dx * dx + dy * dy + dz * dz)
        if n <= tol * dn:
            if dz <= 0.0:
                return False, none  # hanging straight below the pivot: no swing lowers c
            # c exactly above the pivot: every horizontal axis is equally steep (second
            # order); draw one from the body's stream and count it
            ang = 2.0 * math.pi * rng.uniform(st)
            ux, uy, n = math.cos(ang), math.sin(ang), 1.0
            drawn = 1.0
        ux, uy = ux / n, uy / n
    else:
        if kind == 2:
            tx, ty, tz = pivot_position(g2, pv, fixed)
            ux, uy, uz = tx - sx, ty - sy, tz - sz
        else:
            w = -1 - g_other[g2]
            ux, uy, uz = walls[w, 0], walls[w, 1], walls[w, 2]
        n = math.sqrt(ux * ux + uy * uy + uz * uz)
        ux, uy, uz = ux / n, uy / n, uz / n
        if abs(uz) > 1.0 - 1e-14:
            return False, none  # vertical axis: c cannot descend
        vx, vy, vz = cross(ux, uy, uz, dx, dy, dz)
        vn = math.sqrt(vx * vx + vy * vy + vz * vz)
        if vz > tol * vn:
            ux, uy, uz = -ux, -uy, -uz
        elif vz >= -tol * vn:
            # c in the vertical plane of the axis: both senses equal to first order
            par = dx * ux + dy * uy + dz * uz
            if dz - par * uz <= 0.0:
                return False, none  # below the axis: hanging on two
            if rng.uniform(st) < 0.5:
                ux, uy, uz = -ux, -uy, -uz
            drawn = 1.0
    rref = _rref(body, sx, sy, sz)
    return True, (1.0, ux, uy, uz, sx, sy, sz, rref, drawn)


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
    vn = math.sqrt(vx * vx + vy * vy + vz * vz)
    n2 = 0
    n3 = 0
    if vz < -tol_steep:
        steep = vz / vn
    elif vz <= tol_steep:
        scale = mv[7] if mv[0] != 0.0 else bscale
        if az * scale < -tol_steep:
            steep = -1e-300
            n2 += 1
        else:
            return False, 0.0, 0, 0
    else:
        return False, 0.0, 0, 0
    step = trial if mv[0] != 0.0 else trial * bscale
    for k in range(nk):
        g = ck.group[k]
        if g == kept1 or g == kept2:
            continue
        g1, g2 = contact_rates(mv, k, body, ck, fixed, walls)
        if g1 > tol_rate:
            continue
        if g1 < -tol_rate:
            return False, 0.0, 0, 0
        if g2 > tol_rate:
            n2 += 1
            continue
        if g2 < -tol_rate:
            return False, 0.0, 0, 0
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
    best_kind, best_g1, best_g2 = -1, -1, -1
    best_mv = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0)
    best_steep = 0.0
    best_n2 = 0
    best_n3 = 0
    n_single = ng
    n_total = 1 + ng + ng * (ng - 1) // 2
    g1 = np.int64(0)  # not 0: pair_kind would also be compiled for Literal[int](0)
    g2 = np.int64(1)
    for idx in range(n_total):
        if idx == 0:
            kind, a, b = 0, -1, -1
        elif idx <= n_single:
            a = idx - 1
            kind, b = (1 if g_other[a] >= 0 else 4), -1
        else:
            kind, a, b = pair_kind(g1, g2, g_other)
            g2 += 1
            if g2 == ng:
                g1 += 1
                g2 = g1 + 1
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
        # candidates come with fewer kept pivots first; one with more replaces one with fewer
        # only if it is steeper beyond the tolerance: at a release the freed motion and the
        # constrained one are tangent (equally steep) and the freed one must win
        if allowed and (steep < best_steep - tol_steep or (best_kind < 0 and steep < best_steep)):
            best_kind, best_g1, best_g2, best_mv, best_steep = kind, a, b, mv, steep
            best_n2, best_n3 = n2, n3
            if kind == 0:
                break  # free fall is the steepest motion there is
    if best_kind >= 0:
        counters[C_SECOND_ORDER] += best_n2
        counters[C_TRIAL_STEP] += best_n3
        if best_mv[8] != 0.0:
            counters[C_RANDOM_AXIS] += 1
    return best_kind, best_g1, best_g2, best_mv
