"""The events that end a motion, all closed form (see docs/model.md).

For a rotation the *limit* events (release to a motion with fewer contacts, bottom of the arc)
depend only on the body and its pivots; the *contact* events need the fixed spheres near the
swept region, found window by window (each window moves no body sphere further than one cell,
so the candidate set of a window is small and complete). Translations end only at new contacts.
"""
from __future__ import annotations

import math

import numpy as np

from ._jit import step
from .._codes import C_CANDIDATES, C_WINDOWS, EV_BOTTOM, EV_CONTACT, EV_RELEASE, ST_CAND_FULL, ST_FELL_OUT, ST_OK
from .geometry import (INF, TWO_PI, arc_window_box, bottom_angle, decompose, direction_release_angle, height_crossing_angle,
                       pivot_release_angle, plane_contact_angle, plane_contact_distance, plane_recontact_angle,
                       sphere_contact_angle, sphere_recontact_angle,
                       sphere_contact_distance, wall_release_angle_about, window_angles)
from .grid import depth_below, gather, search_cell
from .motion import pivot_position


@step(arrays=True)
def rotation_limit(kind, g1, g2, mv, body, ck, nk, pv, fixed, walls, theta_eps):
    """Earliest release or bottom-of-arc angle of the rotation ``mv`` (kind 1, 2 or 3, keeping
    the pivots ``g1`` and ``g2`` of ``pv``) of ``body``, and which of the two it is.

    Each release condition is tracked on its own (e.g. "this contact sphere passes below its
    pivot"); one that is crossing right now (root below ``theta_eps``) has just been met by the
    previous event and did not free the body, so it is not an event again."""
    c, P, g_other = body.c, body.P, pv.other
    ck_sphere, ck_group = ck.sphere, ck.group
    ux, uy, uz = mv[1], mv[2], mv[3]
    ox, oy, oz = mv[4], mv[5], mv[6]
    lim = bottom_angle(c[0], c[1], c[2], ox, oy, oz, ux, uy, uz, TWO_PI)
    if lim < theta_eps:
        lim = INF
    ev = EV_BOTTOM
    s1x, s1y, s1z = pivot_position(g1, pv, fixed)
    if kind == 2:
        s2x, s2y, s2z = pivot_position(g2, pv, fixed)
    wall_mz = 0.0
    if kind == 3:
        w = -1 - g_other[g2]
        wall_mz = walls[w, 2]
    for k in range(nk):
        g = ck_group[k]
        if g != g1 and g != g2:
            continue
        i = ck_sphere[k]
        px, py, pz = P[i, 0], P[i, 1], P[i, 2]
        # free fall opens a sphere contact once its body sphere is below the pivot
        if g_other[g] >= 0 and (kind != 3 or wall_mz < 0.0):
            sx, sy, sz = pivot_position(g, pv, fixed)
            t = height_crossing_angle(px, py, pz, sz, ox, oy, oz, ux, uy, uz, lim)
            if theta_eps <= t < lim:
                lim, ev = t, EV_RELEASE
        if kind == 2:
            # the swing about one pivot starts to open the contacts of the other
            if g == g2:
                t = pivot_release_angle(c[0], c[1], c[2], px, py, pz, s1x, s1y, s1z, s2x, s2y, s2z,
                                        ux, uy, uz, lim)
            else:
                t = pivot_release_angle(c[0], c[1], c[2], px, py, pz, s2x, s2y, s2z, s1x, s1y, s1z,
                                        ux, uy, uz, lim)
            if theta_eps <= t < lim:
                lim, ev = t, EV_RELEASE
        elif kind == 3:
            w = -1 - g_other[g2]
            if g == g2:
                # the swing about the sphere pivot starts to open the wall contact
                t = wall_release_angle_about(c[0], c[1], c[2], px, py, pz, s1x, s1y, s1z,
                                             walls[w, 0], walls[w, 1], walls[w, 2], ux, uy, uz, lim)
            else:
                # the slide along the wall starts to open the sphere contact
                mx, my, mz = walls[w, 0], walls[w, 1], walls[w, 2]
                dx, dy, dz = mz * mx, mz * my, mz * mz - 1.0
                n = math.sqrt(dx * dx + dy * dy + dz * dz)
                t = INF
                if n > 1e-12:
                    t = direction_release_angle(px, py, pz, s1x, s1y, s1z, dx / n, dy / n, dz / n,
                                                ux, uy, uz, lim)
            if theta_eps <= t < lim:
                lim, ev = t, EV_RELEASE
    return lim, ev


@step(arrays=True)
def contact_index(i, j, sx, sy, ck, nk):
    """Index of the contact of body sphere ``i`` with ``j`` (shifted by ``sx``, ``sy``) in
    ``ck[:nk]``, -1 if it is not a current contact."""
    for k in range(nk):
        if ck.sphere[k] == i and ck.other[k] == j and ck.sx[k] == sx and ck.sy[k] == sy:
            return k
    return -1


@step(arrays=True)
def consider(t, i, j, sx, sy, best, tie_eps, ties, ntie):
    """Keep the earliest event and every event within ``tie_eps`` of it (simultaneous
    contacts) in ``ties[:ntie]``. Returns ``(best, ntie)``."""
    tie_i, tie_j, tie_sx, tie_sy, tie_t = ties
    if t > best + tie_eps:
        return best, ntie
    if t < best:
        best = t
        # drop ties that are no longer within reach of the new best
        n = 0
        for q in range(ntie):
            if tie_t[q] <= best + tie_eps:
                tie_i[n], tie_j[n], tie_sx[n], tie_sy[n], tie_t[n] = tie_i[q], tie_j[q], tie_sx[q], tie_sy[q], tie_t[q]
                n += 1
        ntie = n
    for q in range(ntie):
        if tie_i[q] == i and tie_j[q] == j and tie_sx[q] == sx and tie_sy[q] == sy:
            if t < tie_t[q]:
                tie_t[q] = t
            return best, ntie
    if ntie < tie_i.shape[0]:
        tie_i[ntie], tie_j[ntie], tie_sx[ntie], tie_sy[ntie], tie_t[ntie] = i, j, sx, sy, t
        ntie += 1
    return best, ntie


@step(arrays=True)
def rotation_contacts(mv, lim, body, kept1, kept2, ck, nk, grid, fixed, walls, cand, ties, tie_eps, counters):
    """Earliest new contact of ``body`` under the rotation ``mv`` (keeping the pivots ``kept1``
    and ``kept2``) within ``[0, lim]``, with the fixed spheres found in ``grid`` (through the
    candidate buffer ``cand``) or a wall.

    Returns ``(status, angle, ntie)``: ``status`` is ``ST_OK`` or ``ST_CAND_FULL`` (the
    candidate buffer is full); ``angle = inf`` when no contact comes before ``lim``; the
    contacts reached at that angle (ties included) are in ``ties``. Contacts already
    touching but not kept are opening (the selection allowed the motion): for them the event
    is the angle at which the rotation closes them again, computed with the contact taken as
    exact (:func:`geometry.sphere_recontact_angle`, :func:`geometry.plane_recontact_angle`),
    not left to the round-off of the current gap.
    """
    P, A, m = body.P, body.A, body.m
    ck_group = ck.group
    gi, gf = grid.gi, grid.gf
    fpos, frad = fixed.pos, fixed.rad
    cand_idx, cand_sx, cand_sy = cand
    ux, uy, uz = mv[1], mv[2], mv[3]
    ox, oy, oz = mv[4], mv[5], mv[6]
    best = INF
    ntie = np.int64(0)  # not a literal 0: see loop.run
    search = lim
    for i in range(m):
        for w in range(walls.shape[0]):
            j = -1 - w
            k = contact_index(i, j, 0.0, 0.0, ck, nk)
            if k >= 0 and (ck_group[k] == kept1 or ck_group[k] == kept2):
                continue
            if k >= 0:
                # a current contact: when the rotation closes it again (see sphere_recontact_angle)
                t = plane_recontact_angle(P[i, 0], P[i, 1], P[i, 2], walls[w, 0], walls[w, 1], walls[w, 2],
                                          ox, oy, oz, ux, uy, uz, search)
            else:
                t = plane_contact_angle(P[i, 0], P[i, 1], P[i, 2], A[i], walls[w, 0], walls[w, 1], walls[w, 2],
                                        walls[w, 3], ox, oy, oz, ux, uy, uz, search)
            best, ntie = consider(t, i, j, 0.0, 0.0, best, tie_eps, ties, ntie)
    if best < search:
        search = best
    # the largest distance of a body sphere from the axis sets the window angle
    rax = 0.0
    for i in range(m):
        par, q0, q1, q2, w0, w1, w2 = decompose(P[i, 0], P[i, 1], P[i, 2], ox, oy, oz, ux, uy, uz)
        r = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
        if r > rax:
            rax = r
    cell = search_cell(gf)
    t0 = 0.0
    while t0 < search:
        t1 = search if rax * (search - t0) <= cell else t0 + cell / rax
        counters[C_WINDOWS] += 1
        half = 0.5 * (t1 - t0)
        cm, sm, ch, sh = window_angles(t0, half)
        for i in range(m):
            par, q0, q1, q2, w0, w1, w2 = decompose(P[i, 0], P[i, 1], P[i, 2], ox, oy, oz, ux, uy, uz)
            rr = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
            # every grid level with its own reach, the levels in order
            n = np.int64(0)
            for lev in range(gi.shape[0]):
                mx, my, mz, xlo, xhi, ylo, yhi, zlo, zhi = arc_window_box((ox, oy, oz, ux, uy, uz),
                                                                          (par, q0, q1, q2, w0, w1, w2), rr,
                                                                          (cm, sm, ch, sh), half, A[i] + gf[lev, 8])
                n = gather(grid, lev, (xlo, xhi, ylo, yhi, zlo, zhi), cand, n)
                if n < 0:
                    return ST_CAND_FULL, 0.0, 0
            counters[C_CANDIDATES] += n
            arc = rr * half + A[i]
            for q in range(n):
                j = cand_idx[q]
                sx, sy = cand_sx[q], cand_sy[q]
                # the window's arc lies in the ball of radius rr*half around its midpoint
                dx, dy, dz = fpos[j, 0] + sx - mx, fpos[j, 1] + sy - my, fpos[j, 2] - mz
                lim2 = arc + frad[j]
                if dx * dx + dy * dy + dz * dz > lim2 * lim2:
                    continue
                k = contact_index(i, j, sx, sy, ck, nk)
                if k >= 0 and (ck_group[k] == kept1 or ck_group[k] == kept2):
                    continue
                if k >= 0:
                    # a current contact (touching now, to the touch tolerance): the root at θ = 0
                    # is factored out instead of being decided by the round-off of the gap
                    t = sphere_recontact_angle(P[i, 0], P[i, 1], P[i, 2], fpos[j, 0] + sx, fpos[j, 1] + sy,
                                               fpos[j, 2], ox, oy, oz, ux, uy, uz, search)
                else:
                    t = sphere_contact_angle(P[i, 0], P[i, 1], P[i, 2], fpos[j, 0] + sx, fpos[j, 1] + sy, fpos[j, 2],
                                             A[i] + frad[j], ox, oy, oz, ux, uy, uz, search)
                best, ntie = consider(t, i, j, sx, sy, best, tie_eps, ties, ntie)
        if best < search:
            search = best
        t0 = t1
    return ST_OK, best, ntie


@step(arrays=True)
def translation_contacts(mv, lim, body, ck, nk, grid, fixed, walls, cand, ties, tie_eps, counters):
    """Earliest new contact of ``body`` under the translation along the unit vector ``mv[1:4]``
    within ``[0, lim]`` (``lim`` may be infinite: then the search ends where the body would
    leave the grid downward, and ``inf`` is returned); returned as :func:`rotation_contacts`
    does. Current contacts are all opening or kept and a straight line never meets a sphere or
    plane it is leaving, so they are skipped."""
    P, A, m = body.P, body.A, body.m
    gi, gf = grid.gi, grid.gf
    fpos, frad = fixed.pos, fixed.rad
    cand_idx, cand_sx, cand_sy = cand
    vx, vy, vz = mv[1], mv[2], mv[3]
    best = INF
    ntie = np.int64(0)  # not a literal 0: see loop.run
    for i in range(m):
        for w in range(walls.shape[0]):
            j = -1 - w
            if contact_index(i, j, 0.0, 0.0, ck, nk) >= 0:
                continue
            t = plane_contact_distance(P[i, 0], P[i, 1], P[i, 2], A[i], walls[w, 0], walls[w, 1], walls[w, 2],
                                       walls[w, 3], vx, vy, vz)
            best, ntie = consider(t, i, j, 0.0, 0.0, best, tie_eps, ties, ntie)
    search = min(lim, best)
    # no fixed sphere lies below the lowest cell: the window search ends there, and beyond it
    # only a wall can be met (a nearly parallel wall can be 1e60 away: never walk to it)
    if vz < 0.0:
        zmin = INF
        for i in range(m):
            if P[i, 2] - A[i] < zmin:
                zmin = P[i, 2] - A[i]
        search = min(search, max(0.0, depth_below(gf, zmin) / -vz))
    if not math.isfinite(search):
        return ST_OK, INF, 0
    cell = search_cell(gf)
    t0 = 0.0
    while t0 < search:
        t1 = min(search, t0 + cell)
        counters[C_WINDOWS] += 1
        for i in range(m):
            xa, ya, za = P[i, 0] + t0 * vx, P[i, 1] + t0 * vy, P[i, 2] + t0 * vz
            xb, yb, zb = P[i, 0] + t1 * vx, P[i, 1] + t1 * vy, P[i, 2] + t1 * vz
            n = np.int64(0)
            for lev in range(gi.shape[0]):
                reach = A[i] + gf[lev, 8]
                n = gather(grid, lev, (min(xa, xb) - reach, max(xa, xb) + reach, min(ya, yb) - reach,
                                       max(ya, yb) + reach, min(za, zb) - reach, max(za, zb) + reach), cand, n)
                if n < 0:
                    return ST_CAND_FULL, 0.0, 0
            counters[C_CANDIDATES] += n
            for q in range(n):
                j = cand_idx[q]
                sx, sy = cand_sx[q], cand_sy[q]
                # closest approach of the window's segment to q must be within a + b
                ex, ey, ez = fpos[j, 0] + sx - xa, fpos[j, 1] + sy - ya, fpos[j, 2] - za
                along = ex * vx + ey * vy + ez * vz
                if along < 0.0:
                    along = 0.0
                elif along > t1 - t0:
                    along = t1 - t0
                ex, ey, ez = ex - along * vx, ey - along * vy, ez - along * vz
                lim2 = A[i] + frad[j]
                if ex * ex + ey * ey + ez * ez > lim2 * lim2:
                    continue
                if contact_index(i, j, sx, sy, ck, nk) >= 0:
                    continue
                t = sphere_contact_distance(P[i, 0], P[i, 1], P[i, 2], fpos[j, 0] + sx, fpos[j, 1] + sy, fpos[j, 2],
                                            A[i] + frad[j], vx, vy, vz)
                best, ntie = consider(t, i, j, sx, sy, best, tie_eps, ties, ntie)
        if best < search:
            search = best
        t0 = t1
    if best > lim:
        return ST_OK, INF, 0
    return ST_OK, best, ntie


@step()
def rotation_event(step, ntie, lim, lim_ev):
    """The event that ends a rotation whose first new contact is at angle ``step`` (``ntie``
    ties) and whose limit is at ``lim`` (event ``lim_ev``): the contact when it comes first,
    else the limit. The ties found just past the limit are kept: they join the contacts if
    their gap at the limit is within the touch tolerance. A rotation that meets nothing and has
    no limit turns a whole circle. Returns ``(step, ev, ntie)``; both kernels end a rotation here."""
    if step <= lim:
        return step, EV_CONTACT, ntie
    if not math.isfinite(step):
        ntie = 0
    if not math.isfinite(lim):
        return TWO_PI, lim_ev, ntie
    return lim, lim_ev, ntie


@step(arrays=True)
def next_event(motion, body, ck, nk, pv, grid, fixed, walls, cand, ties, prm, counters):
    """The event that ends ``motion`` (``select``'s ``(kind, g1, g2, mv)``) of ``body``: the
    earliest of its limit (a release or the bottom of the arc, rotations only) and its first
    new contact. Returns ``(status, step, ev, ntie)``: ``status`` is ``ST_OK``,
    ``ST_CAND_FULL`` (the candidate buffer ``cand`` is full) or ``ST_FELL_OUT`` (a translation
    meets nothing); ``step`` is the angle or distance of the event, ``ev`` its ``EV_*`` code
    and ``ties[:ntie]`` the contacts reached at it (within round-off)."""
    kind, g1, g2, mv = motion
    theta_eps = 1e-7
    tie_eps = 4.0 * prm.tol_touch * body.bound
    if mv[0] != 0.0:
        lim, lim_ev = rotation_limit(kind, g1, g2, mv, body, ck, nk, pv, fixed, walls, theta_eps)
        # contacts are searched a little past the limit event: a contact reached at the
        # same moment (to round-off) as a release must join the contact set with it
        status, step, ntie = rotation_contacts(mv, lim + tie_eps / mv[7], body, g1, g2, ck, nk, grid, fixed,
                                               walls, cand, ties, tie_eps / mv[7], counters)
        if status != ST_OK:
            return status, 0.0, EV_CONTACT, ntie
        step, ev, ntie = rotation_event(step, ntie, lim, lim_ev)
    else:
        status, step, ntie = translation_contacts(mv, INF, body, ck, nk, grid, fixed, walls, cand, ties,
                                                  tie_eps, counters)
        if status != ST_OK:
            return status, 0.0, EV_CONTACT, ntie
        if not math.isfinite(step):
            return ST_FELL_OUT, step, EV_CONTACT, ntie
        ev = EV_CONTACT
    return ST_OK, step, ev, ntie
