"""The deposition loop specialised to single-sphere bodies (the fast path).

:func:`run_spheres` computes exactly what :func:`sdbd._kernels.loop.run` computes for a
scene whose bodies are all single spheres (template centre at the origin) and whose walls are
all horizontal floors (normal ``+e_z``): every floating-point operation that decides the packing
is the same, in the same order, so the two give the same packing bit for bit (the tests
compare them). The formulas and rules themselves are the general kernel's steps, called from
here (``docs/ARCHITECTURE.md``, "The kernels", lists them). What differs is how the work is
organised:

* the loop (:func:`run_spheres`) reads as the model: draw a body, place it, then event by
  event select a motion (:func:`_select`), find the event that ends it (:func:`_rotation_limit`
  and :func:`_rotation_contacts`, or :func:`_fall_contacts`), apply it and update the contacts
  (:func:`_new_contacts`); freeze (:func:`_freeze`). The steps of an event are inlined by LLVM
  (see :mod:`sdbd._kernels._jit`), so the compiled loop is one function, while numba types each
  step on its own: typing and SSA passes cost more than linearly in a function's size.
* the random stream is a scalar ``uint64`` (no one-element array per body), orientations are
  not computed (a sphere's orientation means nothing: the draws are still consumed so the
  stream is the same), nothing is allocated per body or per event.
* motions that cannot exist with horizontal walls only (kinds 3, 4, 5: their ``build_motion``
  returns "not ok" without drawing) are not built.
* the fixed spheres met by a search window are processed while the grid is walked (no
  candidate buffer), with a cheap exact-safe reject before the closed-form contact angle:
  a sphere whose distance to the whole circle of the moving centre exceeds the contact
  distance by more than round-off cannot produce a root.
* per-body storage is minimal: the body's sphere *is* the body (centre of mass = sphere
  centre, orientation = identity), so only positions, radii, the grid link and the contacts
  are kept (``int32`` contact lists and offsets); the template index and scale are stored only
  when the scene has several templates or a size distribution.
"""
from __future__ import annotations

import math

import numpy as np
from numba import uint64

from ._jit import entry, step
from .._codes import (C_CANDIDATES, C_EVENTS, C_MAX_EVENTS, C_STICKY, C_WINDOWS, EV_BOTTOM, EV_CONTACT, EV_RELEASE,
                      ST_CONTACTS_FULL, ST_FELL_OUT, ST_GRID_FULL, ST_NO_FIT, ST_OK, ST_SPHERES_FULL,
                      ST_TOO_MANY_CONTACTS)
from .bookkeeping import copy_into, count_event, count_resting_state, guard_fired, reached_joins, touches_wall
from .events import rotation_event
from .loop import group_contacts, lowest_start
from .geometry import (INF, TWO_PI, arc_window_box, bottom_angle, cross, height_crossing_angle, pivot_release_angle,
                       plane_contact_angle, plane_contact_distance, plane_recontact_angle, sincos, sphere_contact_angle,
                       sphere_contact_distance, sphere_recontact_angle, window_angles)
from .grid import (box_cells, cell_shift, depth_below, fits, insert_sphere, search_cell, wrap_index,
                   wrap_shifted)
from .motion import (AXIS_DRAW, AXIS_NONE, CLOSES, FALL, NO_MOTION, OPENS, OPENS_SECOND, alternative, candidate,
                     contact_normal, count_resolutions, descent, displace, displace_trig, distance, far_side,
                     n_alternatives, n_candidates, one_pivot_axis, pivot_position, rate_verdict, replaces, roll_axis,
                     sphere_gap, sphere_rates, velocity, wall_gap, wall_rates)
from .rng import _GOLDEN, _M1, _M2, _mix

_INV53 = 1.0 / 9007199254740992.0


# ------------------------------------------------------------------ scalar random stream
@step()
def stream_state(seed, body, attempt):
    """The state of ``rng.stream(seed, body, attempt)`` as a scalar."""
    z = _mix(uint64(seed) + _GOLDEN)
    z = _mix(z ^ (uint64(body) * _M2 + uint64(1)))
    z = _mix(z ^ (uint64(attempt) * _M1 + uint64(7)))
    return z


@step()
def next_uniform(s):
    """``rng.uniform`` on a scalar state: returns ``(new_state, u)``."""
    s = s + _GOLDEN
    return s, float(_mix(s) >> uint64(11)) * _INV53


# ------------------------------------------------------------ motion algebra (scalars)
@step()
def _build(kind, sx, sy, sz, tx, ty, tz, cx, cy, cz, px, py, pz, a, tol, s):
    """``motion.build_motion`` for kinds 0, 1, 2 and a one-sphere body. Returns
    ``(ok, mv, state)``."""
    if kind == 0:
        return True, FALL, s
    dx, dy, dz = cx - sx, cy - sy, cz - sz
    drawn = 0.0
    if kind == 1:
        how, ux, uy = one_pivot_axis(dx, dy, dz, tol)
        uz = 0.0
        if how == AXIS_NONE:
            return False, NO_MOTION, s
        if how == AXIS_DRAW:
            s, u = next_uniform(s)
            ang = 2.0 * math.pi * u
            ux, uy = math.cos(ang), math.sin(ang)
            drawn = 1.0
    else:
        how, ux, uy, uz = roll_axis(tx - sx, ty - sy, tz - sz, dx, dy, dz, tol)
        if how == AXIS_NONE:
            return False, NO_MOTION, s
        if how == AXIS_DRAW:
            s, u = next_uniform(s)
            if u < 0.5:
                ux, uy, uz = -ux, -uy, -uz
            drawn = 1.0
    r = far_side(distance(cx, cy, cz, sx, sy, sz), px, py, pz, a, sx, sy, sz)
    return True, (1.0, ux, uy, uz, sx, sy, sz, r, drawn), s


@step(arrays=True)
def _contact_with(j, sx, sy, ck, nk):
    """``events.contact_index`` for one-sphere bodies: the index of the contact with ``j``
    (shifted by ``sx``, ``sy``) in ``ck[:nk]``, -1 if it is not a current contact. Compiled for
    the grid's int32 sphere ids and for int64 wall ids: widening the grid's ids in the candidate
    loop would cost a sign extension per comparison (about 5 % of a sphere run)."""
    for kk in range(nk):
        if ck.other[kk] == j and ck.sx[kk] == sx and ck.sy[kk] == sy:
            return kk
    return -1


@step(arrays=True)
def _consider(t, j, sx, sy, best, tie_eps, ties, ntie):
    """``events.consider`` for one-sphere bodies on a ``(64, 4)`` float array of rows
    ``(j, sx, sy, t)``: with the :class:`~sdbd._kernels.state.Ties` record's five arrays the
    sphere loop ran measurably slower (``docs/benchmarks.md``)."""
    if t > best + tie_eps:
        return best, ntie
    if t < best:
        best = t
        n = 0
        for q in range(ntie):
            if ties[q, 3] <= best + tie_eps:
                ties[n, 0], ties[n, 1], ties[n, 2], ties[n, 3] = ties[q, 0], ties[q, 1], ties[q, 2], ties[q, 3]
                n += 1
        ntie = n
    for q in range(ntie):
        if ties[q, 0] == j and ties[q, 1] == sx and ties[q, 2] == sy:
            if t < ties[q, 3]:
                ties[q, 3] = t
            return best, ntie
    if ntie < ties.shape[0]:
        ties[ntie, 0], ties[ntie, 1], ties[ntie, 2], ties[ntie, 3] = j, sx, sy, t
        ntie += 1
    return best, ntie



@step(arrays=True)
def _level(gi, gf, lev):
    """One grid level's geometry: ``(nx, ny, nz, head_offset, column_offset, x0, y0, z0, hx, hy,
    hz, rmax)`` (see :mod:`sdbd._kernels.grid`)."""
    return (gi[lev, 0], gi[lev, 1], gi[lev, 2], gi[lev, 5], gi[lev, 6], gf[lev, 0], gf[lev, 1], gf[lev, 2],
            gf[lev, 3], gf[lev, 4], gf[lev, 5], gf[lev, 8])


# ---------------------------------------------------------------- the Packing's columns
@entry()
def packing_contacts(coff, other, n_fixed, body, offset, sphere, index, kind, k_sphere, k_fixed, k_wall):
    """The Packing's sphere and contact columns from the kernel's (``contact_off``,
    ``contact_other``) in one pass: the body of each sphere (itself), the CSR offsets as
    ``int64``, the body (= sphere) of each contact, the obstacle's index in its kind
    (``-1 - w`` for wall ``w``, ``j`` for fixed sphere ``j``, ``j - n_fixed`` for a deposited
    sphere) and, when ``kind`` is not empty, the kind codes ``k_*``."""
    write_kind = kind.shape[0] > 0
    nb = coff.shape[0] - 1
    for b in range(nb):
        body[b] = b
        offset[b] = coff[b]
        for c in range(coff[b], coff[b + 1]):
            sphere[c] = b
            o = other[c]
            if o < 0:
                index[c] = -1 - o
                if write_kind:
                    kind[c] = k_wall
            elif o < n_fixed:
                index[c] = o
                if write_kind:
                    kind[c] = k_fixed
            else:
                index[c] = o - n_fixed
                if write_kind:
                    kind[c] = k_sphere
    offset[nb] = coff[nb]


# --------------------------------------------------------------- one body, step by step
_THETA_EPS = 1e-7   # a release root below it is the event just met (events.rotation_limit)


@step(arrays=True)
def _draw(s, tpl):
    """``loop._draw_body``: the template and scale of the next body; then the three draws of
    its orientation (a sphere's orientation means nothing: they are consumed so that the stream
    is the general kernel's). Returns ``(s, t, scale)``."""
    s, u = next_uniform(s)
    t = 0
    while t < tpl.cum.shape[0] - 1 and u >= tpl.cum[t]:
        t += 1
    skind = tpl.size_kind[t]
    spar = tpl.size_par[t]
    scale = 1.0
    if skind == 1:
        s, u = next_uniform(s)
        scale = 1.0 + spar * (2.0 * u - 1.0)
    elif skind == 2:
        while True:
            s, u1 = next_uniform(s)
            s, u2 = next_uniform(s)
            z = math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(2.0 * math.pi * u2)
            if abs(z) <= 4.0:
                break
        scale = math.exp(spar * z)
    # rng.random_quaternion
    s = s + _GOLDEN
    s = s + _GOLDEN
    s = s + _GOLDEN
    return s, t, scale


@step(arrays=True)
def _place(s, k, attempt, a, margin, box, drops, grid):
    """``loop._place`` with one sphere at the body origin: the drop position of body ``k``,
    ``margin`` above everything below it. Returns ``(ok, s, cx, cy, cz)``; not ``ok`` when no
    position clears the container."""
    region = box.region
    gxy = drops.xy.shape[0] > k and attempt == 0
    ok = False
    cx = cy = cz = 0.0
    for tries in range(100000):
        s, u = next_uniform(s)
        cx = region[0] + (region[1] - region[0]) * u
        s, u = next_uniform(s)
        cy = region[2] + (region[3] - region[2]) * u
        nan_g = True
        if gxy:
            gx, gy = drops.xy[k, 0], drops.xy[k, 1]
            if not math.isnan(gx):
                cx, cy = gx, gy
                nan_g = False
        px, py = cx + 0.0, cy + 0.0
        ok = True
        if region[4] > 0.0:
            if math.hypot(px - region[5], py - region[6]) + a > region[7]:
                ok = False
        if ok:
            cz = lowest_start(grid, box.walls, px, py, a, margin, 0.0)
            if not math.isfinite(cz):
                cz = grid.gf[0, 2]
            break
        if not nan_g:
            break
        # a new orientation (three draws) and another position
        s = s + _GOLDEN
        s = s + _GOLDEN
        s = s + _GOLDEN
    return ok, s, cx, cy, cz


@step(arrays=True)
def _pivot_positions(pv, ng, fixed):
    """The centres of the sphere pivots ``pv[:ng]`` (``motion.pivot_position``), stored with
    them: every motion tried at an event uses them."""
    for g in range(ng):
        if pv.other[g] >= 0:
            pv.x[g], pv.y[g], pv.z[g] = pivot_position(g, pv, fixed)


@step(arrays=True)
def _evaluate(mv, kind, ga, gb, c, a, bscale, nk, ck, fixed, walls, prm, trig, best_kind, best_steep):
    """``motion.evaluate`` of the motion ``mv`` (kind 0, 1 or 2, keeping the contacts of the
    pivots ``ga``, ``gb``) for the sphere centred at ``c``: whether it descends and every other
    contact allows it, to first order, second order or by the trial step ``trig = (cos, sin)``
    of ``prm.trial``. A motion drawn from the stream (a tie of equally steep axes or senses)
    that a contact blocks is retried with the other equally steep choices in a fixed order
    (``motion.select``). Returns ``(allowed, mv, steep, n2, n3)``: the motion tried last, its
    steepness and the contacts decided at second order and by the trial step."""
    tol_steep, tol_rate, trial = prm.tol_steep, prm.tol_rate, prm.trial
    cos_trial, sin_trial = trig
    fpos, frad = fixed.pos, fixed.rad
    cx, cy, cz = c
    px, py, pz = cx + 0.0, cy + 0.0, cz + 0.0
    n_alt = n_alternatives(kind, mv)
    mv0 = mv
    allowed = False
    steep = 0.0
    n2 = 0
    n3 = 0
    for k_alt in range(n_alt):
        mv = alternative(kind, mv0, k_alt, n_alt)
        vx, vy, vz, ax, ay, az = velocity(mv, cx, cy, cz)
        allowed, steep, n2 = descent(mv, vx, vy, vz, az, bscale, tol_steep)
        n3 = 0
        if not allowed:
            continue
        # a motion that cannot replace the best one needs no contact tests (a drawn one does:
        # whether it is blocked decides whether the others are tried)
        if n_alt == 1 and not replaces(steep, best_steep, best_kind, tol_steep):
            allowed = False
            break
        step = trial if mv[0] != 0.0 else trial * bscale
        # the sphere is the body: p = c (both moved by the same arithmetic), so its velocity and
        # acceleration are those of c
        for kk in range(nk):
            g = ck.group[kk]
            if g == ga or g == gb:
                continue
            j = ck.other[kk]
            if j >= 0:
                r1, r2 = sphere_rates(mv, ck.nx[kk], ck.ny[kk], ck.nz[kk], ck.d[kk], bscale, vx, vy, vz, ax, ay, az)
            else:
                w = -1 - j
                r1, r2 = wall_rates(mv, walls[w, 0], walls[w, 1], walls[w, 2], bscale, vx, vy, vz, ax, ay, az)
            verdict = rate_verdict(r1, r2, tol_rate)
            if verdict == OPENS:
                continue
            if verdict == CLOSES:
                allowed = False
                break
            if verdict == OPENS_SECOND:
                n2 += 1
                continue
            x, y, z = displace_trig(mv, step, cos_trial, sin_trial, px, py, pz)
            if j >= 0:
                qx, qy, qz = fpos[j, 0] + ck.sx[kk], fpos[j, 1] + ck.sy[kk], fpos[j, 2]
                before = sphere_gap(px, py, pz, qx, qy, qz, a, frad[j])
                after = sphere_gap(x, y, z, qx, qy, qz, a, frad[j])
            else:
                w = -1 - j
                before = wall_gap(walls, w, px, py, pz, a)
                after = wall_gap(walls, w, x, y, z, a)
            if after > before:
                n3 += 1
                continue
            allowed = False
            break
        if allowed:
            break
    return allowed, mv, steep, n2, n3


@step(arrays=True)
def _select(s, c, a, bscale, nk, ng, ck, pv, fixed, walls, prm, trig, counters):
    """``motion.select``: the steepest allowed motion of the sphere centred at ``c`` with ``nk``
    contacts on ``ng`` pivots: free fall, a roll on one sphere pivot, a roll on two. (With
    horizontal walls only, the motions on a wall pivot do not exist.) Returns
    ``(kind, g1, g2, mv, s)``; ``kind`` -1 when none is allowed (the body is stable)."""
    fpos = fixed.pos
    cx, cy, cz = c
    px, py, pz = cx + 0.0, cy + 0.0, cz + 0.0
    tol_steep = prm.tol_steep
    for kk in range(nk):
        j = ck.other[kk]
        if j >= 0:
            ck.nx[kk], ck.ny[kk], ck.nz[kk], ck.d[kk] = contact_normal(px, py, pz, fpos[j, 0], fpos[j, 1],
                                                                        fpos[j, 2], ck.sx[kk], ck.sy[kk])
    best_kind, bg1, bg2 = np.int64(-1), -1, -1
    best_mv = NO_MOTION
    best_steep = 0.0
    best_n2 = 0
    best_n3 = 0
    p1 = np.int64(0)  # not 0: candidate would also be compiled for Literal[int](0)
    p2 = np.int64(1)
    for idx in range(n_candidates(ng)):
        kind, ga, gb, p1, p2 = candidate(idx, ng, pv.other, p1, p2)
        if kind >= 3:
            continue  # horizontal walls only: these motions do not exist
        if kind == 0:
            ok, mv, s = _build(kind, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, cx, cy, cz, px, py, pz, a, tol_steep, s)
        elif kind == 1:
            ok, mv, s = _build(kind, pv.x[ga], pv.y[ga], pv.z[ga], 0.0, 0.0, 0.0, cx, cy, cz, px, py, pz, a,
                               tol_steep, s)
        else:
            ok, mv, s = _build(kind, pv.x[ga], pv.y[ga], pv.z[ga], pv.x[gb], pv.y[gb], pv.z[gb], cx, cy, cz,
                               px, py, pz, a, tol_steep, s)
        if not ok:
            continue
        allowed, mv, steep, n2, n3 = _evaluate(mv, kind, ga, gb, c, a, bscale, nk, ck, fixed, walls, prm, trig,
                                               best_kind, best_steep)
        if not allowed:
            continue
        if replaces(steep, best_steep, best_kind, tol_steep):
            best_kind, bg1, bg2, best_mv, best_steep = kind, ga, gb, mv, steep
            best_n2, best_n3 = n2, n3
            if kind == 0:
                break
    if best_kind >= 0:
        count_resolutions(counters, best_n2, best_n3, best_mv)
    return best_kind, bg1, bg2, best_mv, s


@step(arrays=True)
def _rotation_limit(kind, g1, g2, mv, c, nk, ck, pv):
    """``events.rotation_limit`` for a sphere rolling on one pivot (kind 1) or two (kind 2):
    the earliest release or bottom-of-arc angle, and which of the two it is ``(lim, ev)``."""
    cx, cy, cz = c
    px, py, pz = cx + 0.0, cy + 0.0, cz + 0.0
    ux, uy, uz = mv[1], mv[2], mv[3]
    ox, oy, oz = mv[4], mv[5], mv[6]
    lim = bottom_angle(cx, cy, cz, ox, oy, oz, ux, uy, uz, TWO_PI)
    if lim < _THETA_EPS:
        lim = INF
    lim_ev = EV_BOTTOM
    s1x, s1y, s1z = pv.x[g1], pv.y[g1], pv.z[g1]
    s2x = s2y = s2z = 0.0
    if kind == 2:
        s2x, s2y, s2z = pv.x[g2], pv.y[g2], pv.z[g2]
    for kk in range(nk):
        g = ck.group[kk]
        if g != g1 and g != g2:
            continue
        if pv.other[g] >= 0:
            tt = height_crossing_angle(px, py, pz, pv.z[g], ox, oy, oz, ux, uy, uz, lim)
            if _THETA_EPS <= tt < lim:
                lim, lim_ev = tt, EV_RELEASE
        if kind == 2:
            if g == g2:
                tt = pivot_release_angle(cx, cy, cz, px, py, pz, s1x, s1y, s1z, s2x, s2y, s2z, ux, uy, uz, lim)
            else:
                tt = pivot_release_angle(cx, cy, cz, px, py, pz, s2x, s2y, s2z, s1x, s1y, s1z, ux, uy, uz, lim)
            if _THETA_EPS <= tt < lim:
                lim, lim_ev = tt, EV_RELEASE
    return lim, lim_ev


@step(arrays=True)
def _rotation_contacts(mv, g1, g2, c, a, lim, tie_eps, cell, nk, ck, walls, grid, fixed, counters, ties):
    """``events.rotation_contacts``: the first new contact of the sphere centred at ``c`` rolling
    by ``mv``, searched a little past the limit angle ``lim`` (a contact reached at the same
    moment as a release joins the contact set with it), window by window along the arc; the
    contacts of the kept pivots ``g1``, ``g2`` are not searched. Returns ``(angle, n_ties)``,
    the ties in ``ties``."""
    cx, cy, cz = c
    px, py, pz = cx + 0.0, cy + 0.0, cz + 0.0
    gi, gf, head, nxt = grid.gi, grid.gf, grid.head, grid.nxt
    fpos, frad = fixed.pos, fixed.rad
    perx, pery = gi[0, 3] != 0, gi[0, 4] != 0
    lx, ly = gf[0, 6], gf[0, 7]
    ux, uy, uz = mv[1], mv[2], mv[3]
    ox, oy, oz = mv[4], mv[5], mv[6]
    teps = tie_eps / mv[7]
    best = INF
    ntie = np.int64(0)  # not a literal: consider would be compiled for Literal[int](0) too
    search = lim + teps
    for w in range(walls.shape[0]):
        j = -1 - w
        kf = _contact_with(j, 0.0, 0.0, ck, nk)
        if kf >= 0 and (ck.group[kf] == g1 or ck.group[kf] == g2):
            continue
        if kf >= 0:
            tt = plane_recontact_angle(px, py, pz, walls[w, 0], walls[w, 1], walls[w, 2], ox, oy, oz, ux, uy, uz,
                                       search)
        else:
            tt = plane_contact_angle(px, py, pz, a, walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3], ox, oy, oz,
                                     ux, uy, uz, search)
        if tt <= best + teps:
            best, ntie = _consider(tt, j, 0.0, 0.0, best, teps, ties, ntie)
    if best < search:
        search = best
    # geometry.decompose of p about the axis
    ddx, ddy, ddz = px - ox, py - oy, pz - oz
    par = ddx * ux + ddy * uy + ddz * uz
    q0, q1, q2 = ddx - par * ux, ddy - par * uy, ddz - par * uz
    w0, w1, w2 = cross(ux, uy, uz, q0, q1, q2)
    rr = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
    rax = 0.0
    if rr > rax:
        rax = rr
    t0 = 0.0
    while t0 < search:
        t1 = search if rax * (search - t0) <= cell else t0 + cell / rax
        counters[C_WINDOWS] += 1
        half = 0.5 * (t1 - t0)
        window = window_angles(t0, half)
        arc = rr * half + a
        ncand = 0
        # every grid level with its own reach, the levels in order (as grid.gather's callers)
        for lev in range(gi.shape[0]):
            level = _level(gi, gf, lev)
            nx, ny, nz, hoff, coff, x0, y0, z0, hx, hy, hz, rmax = level
            mx, my, mz, xlo, xhi, ylo, yhi, zlo, zhi = arc_window_box(
                (ox, oy, oz, ux, uy, uz), (par, q0, q1, q2, w0, w1, w2), rr, window, half, a + rmax)
            # grid.gather over the box, candidates processed in the same order
            i0, i1, j0, j1, kz0, kz1 = box_cells(grid, lev, (xlo, xhi, ylo, yhi, zlo, zhi))
            for kz in range(kz0, kz1 + 1):
                for jj in range(j0, j1 + 1):
                    jw, shy = wrap_index(jj, ny, pery, ly)
                    for ii in range(i0, i1 + 1):
                        iw, shx = wrap_index(ii, nx, perx, lx)
                        j = head[hoff + (kz * ny + jw) * nx + iw]
                        while j >= 0:
                            ncand += 1
                            fx, fy, fz = fpos[j, 0] + shx, fpos[j, 1] + shy, fpos[j, 2]
                            ex, ey, ez = fx - mx, fy - my, fz - mz
                            bj = frad[j]
                            lim2 = arc + bj
                            if ex * ex + ey * ey + ez * ez <= lim2 * lim2:
                                # reject spheres that do not meet the circle of p at all (no root:
                                # first_upcrossing gives inf), with a margin far above round-off
                                fdx, fdy, fdz = fx - ox, fy - oy, fz - oz
                                fpar = fdx * ux + fdy * uy + fdz * uz
                                f0, f1, f2 = fdx - fpar * ux, fdy - fpar * uy, fdz - fpar * uz
                                fr = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
                                dpar = par - fpar
                                dr = rr - fr
                                touchd = a + bj
                                if dpar * dpar + dr * dr <= touchd * touchd * (1.0 + 1e-9) + 1e-12 * (
                                        rr * rr + fr * fr + dpar * dpar):
                                    kf = _contact_with(j, shx, shy, ck, nk)
                                    if not (kf >= 0 and (ck.group[kf] == g1 or ck.group[kf] == g2)):
                                        if kf >= 0:
                                            tt = sphere_recontact_angle(px, py, pz, fx, fy, fz, ox, oy, oz, ux, uy,
                                                                        uz, search)
                                        else:
                                            tt = sphere_contact_angle(px, py, pz, fx, fy, fz, a + bj, ox, oy, oz, ux,
                                                                      uy, uz, search)
                                        if tt <= best + teps:
                                            best, ntie = _consider(tt, np.int64(j), shx, shy, best, teps,
                                                                  ties, ntie)
                            j = nxt[j]
        counters[C_CANDIDATES] += ncand
        if best < search:
            search = best
        t0 = t1
    return best, ntie


@step(arrays=True)
def _fall_contacts(mv, c, a, tie_eps, cell, nk, ck, walls, grid, fixed, counters, ties):
    """``events.translation_contacts``: the first new contact of the sphere centred at ``c``
    falling along ``mv``, window by window down the fall line. Returns ``(status, distance,
    n_ties)``; status ``ST_FELL_OUT`` when nothing lies below."""
    cx, cy, cz = c
    px, py, pz = cx + 0.0, cy + 0.0, cz + 0.0
    gi, gf, head, nxt = grid.gi, grid.gf, grid.head, grid.nxt
    fpos, frad = fixed.pos, fixed.rad
    perx, pery = gi[0, 3] != 0, gi[0, 4] != 0
    lx, ly = gf[0, 6], gf[0, 7]
    vx, vy, vz = mv[1], mv[2], mv[3]
    best = INF
    ntie = np.int64(0)  # not a literal: consider would be compiled for Literal[int](0) too
    for w in range(walls.shape[0]):
        j = -1 - w
        kf = _contact_with(j, 0.0, 0.0, ck, nk)
        if kf >= 0:
            continue
        tt = plane_contact_distance(px, py, pz, a, walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3], vx, vy, vz)
        if tt <= best + tie_eps:
            best, ntie = _consider(tt, j, 0.0, 0.0, best, tie_eps, ties, ntie)
    search = min(INF, best)
    if not math.isfinite(search) and vz < 0.0:
        zmin = INF
        if pz - a < zmin:
            zmin = pz - a
        search = max(0.0, depth_below(gf, zmin) / -vz)
    if not math.isfinite(search):
        return ST_FELL_OUT, best, ntie
    t0 = 0.0
    while t0 < search:
        t1 = min(search, t0 + cell)
        counters[C_WINDOWS] += 1
        xa, ya, za = px + t0 * vx, py + t0 * vy, pz + t0 * vz
        xb, yb, zb = px + t1 * vx, py + t1 * vy, pz + t1 * vz
        seg = t1 - t0
        ncand = 0
        for lev in range(gi.shape[0]):
            level = _level(gi, gf, lev)
            nx, ny, nz, hoff, coff, x0, y0, z0, hx, hy, hz, rmax = level
            reach = a + rmax
            box = (min(xa, xb) - reach, max(xa, xb) + reach, min(ya, yb) - reach, max(ya, yb) + reach,
                   min(za, zb) - reach, max(za, zb) + reach)
            i0, i1, j0, j1, kz0, kz1 = box_cells(grid, lev, box)
            for kz in range(kz0, kz1 + 1):
                for jj in range(j0, j1 + 1):
                    jw, shy = wrap_index(jj, ny, pery, ly)
                    for ii in range(i0, i1 + 1):
                        iw, shx = wrap_index(ii, nx, perx, lx)
                        j = head[hoff + (kz * ny + jw) * nx + iw]
                        while j >= 0:
                            ncand += 1
                            fx, fy, fz = fpos[j, 0] + shx, fpos[j, 1] + shy, fpos[j, 2]
                            ex, ey, ez = fx - xa, fy - ya, fz - za
                            along = ex * vx + ey * vy + ez * vz
                            if along < 0.0:
                                along = 0.0
                            elif along > seg:
                                along = seg
                            ex, ey, ez = ex - along * vx, ey - along * vy, ez - along * vz
                            bj = frad[j]
                            lim2 = a + bj
                            if ex * ex + ey * ey + ez * ez <= lim2 * lim2:
                                kf = _contact_with(j, shx, shy, ck, nk)
                                if kf < 0:
                                    tt = sphere_contact_distance(px, py, pz, fx, fy, fz, a + bj, vx, vy, vz)
                                    if tt <= best + tie_eps:
                                        best, ntie = _consider(tt, np.int64(j), shx, shy, best, tie_eps,
                                                              ties, ntie)
                            j = nxt[j]
        counters[C_CANDIDATES] += ncand
        if best < search:
            search = best
        t0 = t1
    return ST_OK, best, ntie


@step(arrays=True)
def _new_contacts(c, a, nk, ntie, ev, step, prm, walls, fixed, counters, ck, ties):
    """The contact set after a motion ended at ``c``: the old contacts still within the touch
    tolerance, then the ``ntie`` tied new ones that touch (or that ended the motion). Returns
    ``(status, nk)``."""
    fpos, frad = fixed.pos, fixed.rad
    cx, cy, cz = c
    px, py, pz = cx + 0.0, cy + 0.0, cz + 0.0
    n_new = np.int64(0)  # not a literal: _contact_with would be compiled for Literal[int](0) too
    lim_touch = prm.tol_touch * a
    for kk in range(nk):
        j = ck.other[kk]
        if j >= 0:
            gap = sphere_gap(px, py, pz, fpos[j, 0] + ck.sx[kk], fpos[j, 1] + ck.sy[kk], fpos[j, 2], a, frad[j])
        else:
            gap = wall_gap(walls, -1 - j, px, py, pz, a)
        if gap <= lim_touch:
            ck.other[n_new], ck.sx[n_new], ck.sy[n_new] = j, ck.sx[kk], ck.sy[kk]
            n_new += 1
    nk = n_new
    n_old = nk
    for qq in range(ntie):
        if nk >= ck.other.shape[0]:
            return ST_TOO_MANY_CONTACTS, nk
        j = int(ties[qq, 0])
        tsx, tsy = ties[qq, 1], ties[qq, 2]
        # a contact that opened and closes again within the motion is still in the list (its
        # gap is within the touch tolerance): record it once
        if _contact_with(j, tsx, tsy, ck, n_old) >= 0:
            continue
        ck.other[nk], ck.sx[nk], ck.sy[nk] = j, tsx, tsy
        if j >= 0:
            gap = sphere_gap(px, py, pz, fpos[j, 0] + tsx, fpos[j, 1] + tsy, fpos[j, 2], a, frad[j])
        else:
            gap = wall_gap(walls, -1 - j, px, py, pz, a)
        if reached_joins(gap, a, ev, ties[qq, 3], step, prm, counters):
            nk += 1
    return ST_OK, nk


@step(arrays=True)
def _freeze(k, t, scale, a, c, nk, ck, pv, grid, fixed, bodies, log):
    """Freeze body ``k`` (template ``t``, radius ``a``) at ``c`` with its ``nk`` contacts:
    classify the resting state, store the sphere (wrapped into the periodic cell) in the grid and
    the body's contacts. Returns a status; on a full buffer the counters are restored."""
    counters, saved = log.counters, log.saved
    gi, gf, head, nxt, col_top = grid.gi, grid.gf, grid.head, grid.nxt, grid.col_top
    fpos, frad, nfix = fixed.pos, fixed.rad, fixed.n
    cx, cy, cz = c
    px, py, pz = cx + 0.0, cy + 0.0, cz + 0.0
    count_resting_state(counters, pv, group_contacts(ck, nk, pv))
    n0 = nfix[0]
    lev = fits(gi, gf, pz, a)
    if lev >= 0:
        nfix[1] = lev
        copy_into(counters, saved)
        return ST_GRID_FULL
    co = bodies.contact_off[k]
    if co + nk > bodies.contact_other.shape[0]:
        copy_into(counters, saved)
        return ST_CONTACTS_FULL
    # wrap into the periodic cell: the centre of mass first, the sphere with it
    shx, shy = cell_shift(gi, gf, cx, cy)
    x, y = wrap_shifted(gi, gf, px, py, shx, shy)
    fpos[n0, 0], fpos[n0, 1], fpos[n0, 2] = x, y, pz
    frad[n0] = a
    insert_sphere(gi, gf, head, nxt, col_top, fpos, frad, n0)
    nfix[0] = n0 + 1
    if bodies.tpl.shape[0] > 0:
        bodies.tpl[k] = t
    if bodies.scale.shape[0] > 0:
        bodies.scale[k] = scale
    for kk in range(nk):
        bodies.contact_other[co + kk] = ck.other[kk]
    bodies.contact_off[k + 1] = co + nk
    return ST_OK


# ------------------------------------------------------------------------- the loop
# Compiled without the runtime's reference counting (``_nrt=False``, as every helper above;
# nothing here allocates, the caller does): with it, every helper that is handed an array costs
# an atomic increment and decrement per array and call.
@entry(arrays=True)
def run_spheres(k0, k1, seed, prm, tpl, box, drops, grid, fixed, bodies, log, ck, pv, ties):
    """Deposit single-sphere bodies ``k0 .. k1-1`` (see the module docstring): draw, place,
    descend event by event (select a motion, find the event that ends it, apply it, update the
    contacts) until no motion is allowed, freeze. The arguments are the records of
    :mod:`sdbd._kernels.state` (``bodies`` a :class:`SphereBodies`) and the work buffers: the
    contact list ``ck`` (:class:`SphereContacts`), its pivots ``pv`` (:class:`SpherePivots`) and
    the tie list ``ties`` (rows ``(party, sx, sy, t)``). Returns ``(status, k)`` like
    ``loop.run``."""
    counters = log.counters
    walls = box.walls
    sin_trial, cos_trial = sincos(prm.trial)
    trig = (cos_trial, sin_trial)
    cell = search_cell(grid.gf)
    for k in range(k0, k1):
        copy_into(log.saved, counters)
        attempt = np.int64(0)  # not a literal 0: numba would compile stream_state for Literal[int](0) too
        while True:
            s = stream_state(seed, k, attempt)
            s, t, scale = _draw(s, tpl)
            a = tpl.rad[t] * scale
            margin = prm.margin * scale * tpl.bound[t]
            ok, s, cx, cy, cz = _place(s, k, attempt, a, margin, box, drops, grid)
            if not ok:
                return ST_NO_FIT, k
            if fixed.n[0] + 1 > fixed.pos.shape[0]:
                copy_into(counters, log.saved)
                return ST_SPHERES_FULL, k
            bscale = scale * tpl.bound[t]
            # not literals: numba would compile each helper a second time for Literal[int](0) / (-1)
            nk = np.int64(0)
            events = 0
            guard = False
            while True:
                ng = group_contacts(ck, nk, pv)
                _pivot_positions(pv, ng, fixed)
                if touches_wall(ck, nk, prm.sticky_wall):
                    counters[C_STICKY] += 1
                    break
                kind, g1, g2, mv, s = _select(s, (cx, cy, cz), a, bscale, nk, ng, ck, pv, fixed, walls, prm, trig,
                                              counters)
                if kind < 0:
                    break
                if events >= prm.max_events:
                    guard = True
                    break
                events += 1
                counters[C_EVENTS] += 1
                tie_eps = 4.0 * prm.tol_touch * bscale
                if mv[0] != 0.0:
                    lim, lim_ev = _rotation_limit(kind, g1, g2, mv, (cx, cy, cz), nk, ck, pv)
                    step, ntie = _rotation_contacts(mv, g1, g2, (cx, cy, cz), a, lim, tie_eps, cell, nk, ck, walls,
                                                    grid, fixed, counters, ties)
                    step, ev, ntie = rotation_event(step, ntie, lim, lim_ev)
                else:
                    status, step, ntie = _fall_contacts(mv, (cx, cy, cz), a, tie_eps, cell, nk, ck, walls, grid, fixed,
                                                        counters, ties)
                    if status != ST_OK:
                        return status, k
                    if not math.isfinite(step):
                        return ST_FELL_OUT, k
                    ev = EV_CONTACT
                cx, cy, cz = displace(mv, step, cx, cy, cz)
                count_event(counters, ev)
                status, nk = _new_contacts((cx, cy, cz), a, nk, ntie, ev, step, prm, walls, fixed, counters, ck, ties)
                if status != ST_OK:
                    return status, k
            if guard:
                redrop, status = guard_fired(prm, log, k, attempt)
                if redrop:
                    attempt += 1
                    continue
                if status != ST_OK:
                    return status, k
            break
        if events > counters[C_MAX_EVENTS]:
            counters[C_MAX_EVENTS] = events
        status = _freeze(k, t, scale, a, (cx, cy, cz), nk, ck, pv, grid, fixed, bodies, log)
        if status != ST_OK:
            return status, k
    return ST_OK, k1
