"""Closed-form geometry of SDBD motions (one place for every formula).

All functions are numba-jitted, take and return plain floats or small arrays, and are the
single source of these formulas for the engine, its tests and the exporters.

Every event of a rotation reduces to "a linear trigonometric function of the rotation
angle crosses zero upward": ``f(θ) = a cos θ + b sin θ + c``. :func:`first_upcrossing`
solves that one equation; the other functions only build ``(a, b, c)``.
"""
from __future__ import annotations

import math

import numpy as np

from ._jit import step

TWO_PI = 2.0 * math.pi
INF = math.inf


#: minimax coefficients of ``(atan(u) - u) / u³`` as a polynomial in ``z = u²`` on
#: ``0 <= z <= tan²(π/8)`` (Remez exchange in 40-digit arithmetic on the relative error of
#: ``atan``; approximation error 3.5e-17, a third of an ulp, before rounding)
_ATAN_P = (-0.3333333333333015, 0.19999999999088958, -0.14285714195261662, 0.11111106653603098,
           -0.0909078241284395, 0.07690068305680631, -0.06641121231628062, 0.056925391671597776,
           -0.043590956524437834, 0.021259847946894866)
_TAN_PI_8 = math.sqrt(2.0) - 1.0


@step()
def atan2(y, x):
    """``math.atan2`` for finite arguments, to within 3 ulp of the result (tested against libm).

    Why not libm: ``atan2`` is called once per candidate contact of every rotation (~19 times per
    sphere of a bed) and libm's is an opaque call of ~80 cycles, a tenth of a sphere run. This
    one inlines into the caller: one division and a degree-9 polynomial, with selects instead
    of branches. The argument is reduced to ``|u| <= tan(π/8)`` by the octant symmetries and
    ``atan t = π/4 + atan((t - 1)/(t + 1))``. Signed zeros follow IEEE (``atan2(±0, -0) = ±π``);
    two infinite arguments give nan.
    """
    ax = abs(x)
    ay = abs(y)
    swap = ay > ax
    num = ax if swap else ay
    den = ay if swap else ax
    big = num > _TAN_PI_8 * den
    n2 = num - den if big else num
    d2 = num + den if big else den
    u = n2 / d2 if d2 != 0.0 else 0.0
    z = u * u
    # Estrin's scheme: a dependency chain of 5 multiply-adds instead of Horner's 10
    z2 = z * z
    z4 = z2 * z2
    c = _ATAN_P
    p01 = (c[0] + c[1] * z) + (c[2] + c[3] * z) * z2
    p23 = (c[4] + c[5] * z) + (c[6] + c[7] * z) * z2
    p = p01 + (p23 + (c[8] + c[9] * z) * z4) * z4
    r = u + u * (z * p)
    if big:
        r = 0.25 * math.pi + r
    if swap:
        r = 0.5 * math.pi - r
    if math.copysign(1.0, x) < 0.0:
        r = math.pi - r
    return math.copysign(r, y)


#: minimax coefficients (Remez, 40 digits, relative error) on ``|r| <= π/4`` of
#: ``(sin r - r) / r³`` and ``(cos r - 1 + r²/2) / r⁴`` as polynomials in ``z = r²``
#: (approximation errors 3.6e-18 and 5.6e-20 before rounding)
_SIN_P = (-0.1666666666666663, 0.008333333333322118, -0.00019841269829589544, 2.7557313621387717e-06,
          -2.5050747763152074e-08, 1.5896230173878751e-10)
_COS_P = (0.041666666666666595, -0.0013888888888873056, 2.480158728885172e-05, -2.7557314179301685e-07,
          2.0875700842635763e-09, -1.1358536555064266e-11)
#: π/2 in three parts (Cody and Waite), the first two of 33 significant bits: ``k·_PIO2_1`` and
#: ``k·_PIO2_2`` are exact for the ``|k| < 2^20`` of :func:`sincos`'s range
_PIO2_1, _PIO2_2, _PIO2_3 = 1.5707963267341256, 6.077100506303966e-11, 2.0222662487959506e-21
_SINCOS_MAX = 1.0e5


@step()
def sincos(x):
    """``(sin x, cos x)``, each within 2 ulp of libm's (tested); libm beyond ``|x| = 1e5``.

    For the same reason as :func:`atan2`: the rotation windows and every rotation event need a
    cosine and a sine (~6 per sphere of a bed), and this inlines. ``x`` is reduced to
    ``|r| <= π/4`` by the nearest multiple ``k`` of π/2, then the quadrant ``k mod 4`` picks
    and signs the two polynomials.
    """
    if not abs(x) <= _SINCOS_MAX:
        if not math.isfinite(x):
            return math.nan, math.nan  # as libm, without the ValueError of plain Python's math
        return math.sin(x), math.cos(x)
    k = math.floor(x * (2.0 / math.pi) + 0.5)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    z = r * r
    z2 = z * z
    a = _SIN_P
    ps = (a[0] + a[1] * z) + (a[2] + a[3] * z) * z2 + (a[4] + a[5] * z) * (z2 * z2)
    sn = r + r * (z * ps)
    b = _COS_P
    pc = (b[0] + b[1] * z) + (b[2] + b[3] * z) * z2 + (b[4] + b[5] * z) * (z2 * z2)
    hz = 0.5 * z
    w = 1.0 - hz
    # 1 - z/2 rounds; its rounding error, ((1 - w) - hz), is added back with the small terms
    cs = w + (((1.0 - w) - hz) + z2 * pc)
    q = int(k) & 3
    if q == 0:
        return sn, cs
    if q == 1:
        return cs, -sn
    if q == 2:
        return -sn, -cs
    return -cs, sn


@step()
def first_upcrossing(a, b, c, theta_max):
    """Smallest ``θ`` in ``(0, theta_max]`` at which ``a cos θ + b sin θ + c`` crosses zero
    going from negative to positive; ``inf`` when there is none.

    Writing ``f = R cos(θ - φ) + c`` with ``R = hypot(a, b)``, ``φ = atan2(b, a)``, the
    roots are ``θ = φ ± α`` with ``α = arccos(-c / R)``; the upward crossing is ``φ - α``.
    With ``s = sqrt(R² - c²) = R sin α`` and ``-c = R cos α`` the difference is one angle,
    ``φ - α = atan2(-b c - a s, -a c + b s)`` (the angle-difference formulas, times ``R²``):
    one ``atan2`` (:func:`atan2`) and no ``hypot``, with the same absolute accuracy as the
    difference of the two angles. At tangency (``c² = R²``) the function only touches zero: no crossing.
    """
    r2 = a * a + b * b
    if not (r2 > c * c):
        return INF
    s = math.sqrt(r2 - c * c)
    th = atan2(-b * c - a * s, b * s - a * c)
    if th < 0.0:
        th += TWO_PI
    if th >= TWO_PI:
        th -= TWO_PI
    if th <= theta_max:
        return th
    return INF


@step()
def cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@step()
def decompose(px, py, pz, ox, oy, oz, ux, uy, uz):
    """Split ``p - O`` into its component along the unit axis ``u`` and the rest.

    Returns ``(par, perp_x, perp_y, perp_z, w_x, w_y, w_z)`` with ``w = u × perp``; then
    ``p(θ) = O + par u + perp cos θ + w sin θ``.
    """
    dx, dy, dz = px - ox, py - oy, pz - oz
    par = dx * ux + dy * uy + dz * uz
    qx, qy, qz = dx - par * ux, dy - par * uy, dz - par * uz
    wx, wy, wz = cross(ux, uy, uz, qx, qy, qz)
    return par, qx, qy, qz, wx, wy, wz


@step()
def rotate_point(px, py, pz, ox, oy, oz, ux, uy, uz, cs, sn):
    """Rotate ``p`` by the angle with cosine ``cs`` and sine ``sn`` about the unit axis ``u``
    through ``O`` (right-handed)."""
    par, qx, qy, qz, wx, wy, wz = decompose(px, py, pz, ox, oy, oz, ux, uy, uz)
    return (ox + par * ux + qx * cs + wx * sn,
            oy + par * uy + qy * cs + wy * sn,
            oz + par * uz + qz * cs + wz * sn)


@step(ir_inline=True)
def window_angles(t0, half):
    """``(cos θm, sin θm, cos half, sin half)`` of the search window ``[t0, t0 + 2 half]`` with
    midpoint ``θm = t0 + half``. The first window (``t0 = 0``) has ``θm = half``: one ``sincos``
    instead of two, for most windows."""
    sh, ch = sincos(half)
    if t0 == 0.0:
        return ch, sh, ch, sh
    sm, cm = sincos(t0 + half)
    return cm, sm, ch, sh


@step(ir_inline=True)
def arc_window_box(axis, circle, rr, window, half, pad):
    """Axis-aligned box holding every point within ``pad`` of the arc ``p(θ)``, ``θ`` in
    ``[θm - half, θm + half]`` of the circle ``O + par u + q cos θ + w sin θ``
    of radius ``rr``: ``axis`` is ``(ox, oy, oz, ux, uy, uz)``, ``circle`` is
    ``(par, q0, q1, q2, w0, w1, w2)`` (:func:`decompose` of the moving point) and ``window`` is
    ``(cos θm, sin θm, cos half, sin half)`` (:func:`window_angles`).

    Returns ``(mx, my, mz, xlo, xhi, ylo, yhi, zlo, zhi)``, ``m`` the arc's midpoint. The box is
    the intersection of two that both hold the arc: the cube of half-side ``rr·half`` (its
    length from the midpoint) around ``m``, and the chord's box grown by the sagitta
    ``rr (1 - cos half)`` (no point of the arc is farther than that from its chord). The second
    is much thinner across the motion, which is where most of a window's cells are (it is
    used only up to a half circle, ``half <= π/2``).
    """
    ox, oy, oz, ux, uy, uz = axis
    par, q0, q1, q2, w0, w1, w2 = circle
    cm, sm, ch, sh = window
    ax, ay, az = ox + par * ux, oy + par * uy, oz + par * uz
    mx = ax + q0 * cm + w0 * sm
    my = ay + q1 * cm + w1 * sm
    mz = az + q2 * cm + w2 * sm
    ball = rr * half + pad
    grow = rr * (1.0 - ch) + pad
    # chord: centre a + R ch, half-extent |T| sh (R, T: radial and tangent vectors at θm)
    rx, ry, rz = q0 * cm + w0 * sm, q1 * cm + w1 * sm, q2 * cm + w2 * sm
    tx, ty, tz = w0 * cm - q0 * sm, w1 * cm - q1 * sm, w2 * cm - q2 * sm
    # round-off allowance far above the error of these few operations
    eps = 1e-9 * (rr + pad + abs(ax) + abs(ay) + abs(az))
    ex, ey, ez = abs(tx) * sh + grow + eps, abs(ty) * sh + grow + eps, abs(tz) * sh + grow + eps
    if not half <= 0.5 * math.pi:
        # beyond a half circle the arc leaves its chord's box sideways: the cube alone
        ex = ey = ez = INF
    cx, cy, cz = ax + rx * ch, ay + ry * ch, az + rz * ch
    return (mx, my, mz,
            max(mx - ball, cx - ex), min(mx + ball, cx + ex),
            max(my - ball, cy - ey), min(my + ball, cy + ey),
            max(mz - ball, cz - ez), min(mz + ball, cz + ez))


@step()
def sphere_contact_angle(px, py, pz, qx, qy, qz, touch, ox, oy, oz, ux, uy, uz, theta_max):
    """Angle at which a sphere centred at ``p`` (rotating about axis ``u`` through ``O``)
    first touches a fixed sphere centred at ``q`` with ``|p - q| = touch``; ``inf`` if it
    does not within ``theta_max``.

    ``|p(θ) - q|² - touch² = C - A cos θ - B sin θ`` with ``A = 2 p⊥·q⊥``,
    ``B = 2 u·(p⊥ × q⊥)``, ``C = (p∥ - q∥)² + |p⊥|² + |q⊥|² - touch²``; the entering root is
    the upward crossing of ``A cos θ + B sin θ - C``.
    """
    pa, p0, p1, p2, _, _, _ = decompose(px, py, pz, ox, oy, oz, ux, uy, uz)
    qa, q0, q1, q2, _, _, _ = decompose(qx, qy, qz, ox, oy, oz, ux, uy, uz)
    c0, c1, c2 = cross(p0, p1, p2, q0, q1, q2)
    A = 2.0 * (p0 * q0 + p1 * q1 + p2 * q2)
    B = 2.0 * (ux * c0 + uy * c1 + uz * c2)
    dpar = pa - qa
    C = dpar * dpar + (p0 * p0 + p1 * p1 + p2 * p2) + (q0 * q0 + q1 * q1 + q2 * q2) - touch * touch
    return first_upcrossing(A, B, -C, theta_max)


@step()
def sphere_recontact_angle(px, py, pz, qx, qy, qz, ox, oy, oz, ux, uy, uz, theta_max):
    """For a sphere centred at ``p`` that touches a fixed sphere centred at ``q`` now (a current
    contact) and rotates about axis ``u`` through ``O``: the angle at which it closes that
    contact again after opening it; ``inf`` if it does not within ``theta_max`` or if the
    rotation does not open it to first order.

    With the contact taken as exact (``C = A`` in :func:`sphere_contact_angle`'s notation),
    ``|p(θ) - q|² - touch² = A (1 - cos θ) - B sin θ = 2 sin(θ/2) (A sin(θ/2) - B cos(θ/2))``:
    the root ``θ = 0`` (the contact itself) factors out, and the contact opens (``B < 0``)
    and closes again at ``θ = 2 atan2(-B, -A)``. Solving the full equation instead decides
    this by the round-off of the current gap: a contact that opens at a tiny first-order rate
    and closes again a fraction of a microradian later (strongly at second order) has no
    entering root at all when the gap starts at -1e-15, and the rotation runs through it.
    """
    pa, p0, p1, p2, _, _, _ = decompose(px, py, pz, ox, oy, oz, ux, uy, uz)
    qa, q0, q1, q2, _, _, _ = decompose(qx, qy, qz, ox, oy, oz, ux, uy, uz)
    c0, c1, c2 = cross(p0, p1, p2, q0, q1, q2)
    A = 2.0 * (p0 * q0 + p1 * q1 + p2 * q2)
    B = 2.0 * (ux * c0 + uy * c1 + uz * c2)
    if not B < 0.0:
        return INF
    th = 2.0 * atan2(-B, -A)
    if th <= theta_max:
        return th
    return INF


@step()
def plane_recontact_angle(px, py, pz, mx, my, mz, ox, oy, oz, ux, uy, uz, theta_max):
    """:func:`sphere_recontact_angle` for a sphere touching the plane of unit normal ``m`` now:
    with the gap ``m·p(θ) - h - a`` zero at ``θ = 0`` it is
    ``-2 sin(θ/2) (m·q sin(θ/2) - m·w cos(θ/2))``; the contact opens when ``m·w > 0`` and
    closes again at ``θ = 2 atan2(m·w, m·q)``."""
    par, q0, q1, q2, w0, w1, w2 = decompose(px, py, pz, ox, oy, oz, ux, uy, uz)
    mq = mx * q0 + my * q1 + mz * q2
    mw = mx * w0 + my * w1 + mz * w2
    if not mw > 0.0:
        return INF
    th = 2.0 * atan2(mw, mq)
    if th <= theta_max:
        return th
    return INF


@step()
def plane_contact_angle(px, py, pz, a, mx, my, mz, h, ox, oy, oz, ux, uy, uz, theta_max):
    """Angle at which a sphere (centre ``p``, radius ``a``) rotating about ``u`` through ``O``
    first touches the plane ``m·x = h`` from its positive side; ``inf`` if not within
    ``theta_max``. The gap ``m·p(θ) - h - a`` is linear in ``cos θ, sin θ``."""
    par, q0, q1, q2, w0, w1, w2 = decompose(px, py, pz, ox, oy, oz, ux, uy, uz)
    mo = mx * ox + my * oy + mz * oz
    mu = mx * ux + my * uy + mz * uz
    mq = mx * q0 + my * q1 + mz * q2
    mw = mx * w0 + my * w1 + mz * w2
    return first_upcrossing(-mq, -mw, h + a - mo - par * mu, theta_max)


@step()
def height_crossing_angle(px, py, pz, height, ox, oy, oz, ux, uy, uz, theta_max):
    """Angle at which the point ``p`` rotating about ``u`` through ``O`` first passes *below*
    the height ``height`` (``p_z`` crossing downward)."""
    par, q0, q1, q2, w0, w1, w2 = decompose(px, py, pz, ox, oy, oz, ux, uy, uz)
    return first_upcrossing(-q2, -w2, height - oz - par * uz, theta_max)


@step()
def bottom_angle(cx, cy, cz, ox, oy, oz, ux, uy, uz, theta_max):
    """Angle at which the point ``c`` rotating about ``u`` through ``O`` reaches the lowest
    point of its circle (``dc_z/dθ`` crossing zero upward)."""
    par, q0, q1, q2, w0, w1, w2 = decompose(cx, cy, cz, ox, oy, oz, ux, uy, uz)
    # c_z(θ) = const + q_z cos θ + w_z sin θ  ->  dc_z/dθ = w_z cos θ - q_z sin θ
    return first_upcrossing(w2, -q2, 0.0, theta_max)


@step()
def pivot_release_angle(cx, cy, cz, px, py, pz, s1x, s1y, s1z, s2x, s2y, s2z, ux, uy, uz, theta_max):
    """Rotating about the line through pivots ``s1`` and ``s2`` (unit direction ``u``): the angle
    at which the single-pivot swing about ``s1`` starts to open the contact of the moving
    sphere centred at ``p`` with the pivot ``s2``.

    With ``c' = c - s1``, ``r' = p - s1``, ``s' = s2 - s1`` the swing's opening rate of that
    contact is proportional (with a positive factor) to ``s'_z (c'·r') - r'_z (c'·s')``. Both
    dot products are invariant under the rotation, so the release is "``r'_z`` reaches a fixed
    height" and the crossing is upward in the rate.
    """
    cpx, cpy, cpz = cx - s1x, cy - s1y, cz - s1z
    rx, ry, rz = px - s1x, py - s1y, pz - s1z
    sx, sy, sz = s2x - s1x, s2y - s1y, s2z - s1z
    cr = cpx * rx + cpy * ry + cpz * rz
    cs = cpx * sx + cpy * sy + cpz * sz
    par, q0, q1, q2, w0, w1, w2 = decompose(px, py, pz, s1x, s1y, s1z, ux, uy, uz)
    # r'_z(θ) = par u_z + q_z cos θ + w_z sin θ;  f = s'_z cr - r'_z(θ) cs
    return first_upcrossing(-q2 * cs, -w2 * cs, sz * cr - par * uz * cs, theta_max)


@step()
def wall_release_angle(cx, cy, cz, px, py, pz, sx, sy, sz, mx, my, mz, theta_max):
    """:func:`wall_release_angle_about` for the rotation about ``+m``."""
    return wall_release_angle_about(cx, cy, cz, px, py, pz, sx, sy, sz, mx, my, mz, mx, my, mz, theta_max)


@step()
def wall_release_angle_about(cx, cy, cz, px, py, pz, sx, sy, sz, mx, my, mz, ux, uy, uz, theta_max):
    """Rotating about the axis ``m`` (a wall normal) through the sphere pivot ``s``: the angle at
    which the single-pivot swing about ``s`` starts to open the contact of the sphere centred at
    ``p`` with the wall. The opening rate is proportional to ``(m·c') r'_z - m_z (c'·r')``
    (``c' = c - s``, ``r' = p - s``), the limit of :func:`pivot_release_angle` for a pivot at
    infinity in direction ``-m``. The rotation is about the unit axis ``u = ±m`` (the sense
    that lowers ``c``)."""
    cpx, cpy, cpz = cx - sx, cy - sy, cz - sz
    rx, ry, rz = px - sx, py - sy, pz - sz
    mc = mx * cpx + my * cpy + mz * cpz
    cr = cpx * rx + cpy * ry + cpz * rz
    par, q0, q1, q2, w0, w1, w2 = decompose(px, py, pz, sx, sy, sz, ux, uy, uz)
    return first_upcrossing(mc * q2, mc * w2, mc * par * uz - mz * cr, theta_max)


@step()
def direction_release_angle(px, py, pz, sx, sy, sz, dx, dy, dz, ux, uy, uz, theta_max):
    """Rotating about ``u`` through the pivot ``s``: the angle at which a translation along
    ``d`` starts to open the contact at ``s`` of the sphere centred at ``p``, i.e. the upward
    crossing of ``d·(p(θ) - s)``."""
    par, q0, q1, q2, w0, w1, w2 = decompose(px, py, pz, sx, sy, sz, ux, uy, uz)
    return first_upcrossing(dx * q0 + dy * q1 + dz * q2, dx * w0 + dy * w1 + dz * w2,
                            par * (dx * ux + dy * uy + dz * uz), theta_max)


@step()
def sphere_contact_distance(px, py, pz, qx, qy, qz, touch, vx, vy, vz):
    """Distance ``t >= 0`` a sphere centred at ``p`` translates along the unit vector ``v``
    before its centre is at ``touch`` from ``q``; ``inf`` if it never gets there moving
    forward (or is moving away).

    ``|Δ + t v|² = touch²`` with ``Δ = p - q``; the entering root ``t = cc / (-b + sqrt(b² - cc))``
    (``b = v·Δ``, ``cc = |Δ|² - touch²``) is the cancellation-free form of ``-b - sqrt(b² - cc)``.
    For free fall (``v = -e_z``) it equals ``z_p - z_q - sqrt(touch² - ρ²)``.
    """
    dx, dy, dz = px - qx, py - qy, pz - qz
    b = vx * dx + vy * dy + vz * dz
    if b >= 0.0:
        return INF
    cc = dx * dx + dy * dy + dz * dz - touch * touch
    disc = b * b - cc
    if disc <= 0.0:
        return INF
    if cc <= 0.0:
        # already touching (to round-off) and approaching: the contact is now
        return 0.0
    return cc / (-b + math.sqrt(disc))


@step()
def plane_contact_distance(px, py, pz, a, mx, my, mz, h, vx, vy, vz):
    """Distance a sphere translating along ``v`` travels before touching the plane ``m·x = h``."""
    mv = mx * vx + my * vy + mz * vz
    if mv >= 0.0:
        return INF
    t = (h + a - (mx * px + my * py + mz * pz)) / mv
    if t < 0.0:
        # already touching (to round-off) and approaching: the contact is now
        return 0.0
    return t


@step()
def quat_mul(a, b):
    """Hamilton product of quaternions ``(w, x, y, z)``."""
    out = np.empty(4)
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3]
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2]
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1]
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]
    return out


@step()
def quat_rotate(q, vx, vy, vz):
    """Rotate the vector ``v`` by the unit quaternion ``q``."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    # t = 2 q_vec × v ; v' = v + w t + q_vec × t
    tx, ty, tz = cross(x, y, z, vx, vy, vz)
    tx, ty, tz = 2.0 * tx, 2.0 * ty, 2.0 * tz
    cx, cy, cz = cross(x, y, z, tx, ty, tz)
    return vx + w * tx + cx, vy + w * ty + cy, vz + w * tz + cz
