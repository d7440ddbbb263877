"""The jitted deposition loop: drop, descend event by event, freeze, insert.

:func:`run` deposits bodies ``k0 .. k1-1`` into preallocated, fixed-capacity buffers and
returns a status; when a buffer is full it stops *before* the body that needs more room, the
caller grows the buffer and calls again from that body. Because every random draw of a body
comes from its own counter-based stream (``rng.stream(seed, body, attempt)``) the result is
bit-for-bit the same however the run is split.
"""
from __future__ import annotations

import math

import numpy as np

from ._jit import entry, step
from . import rng
from .._codes import (C_EVENTS, C_MAX_EVENTS, C_STICKY, ST_CAND_FULL, ST_CONTACTS_FULL,
                      ST_GRID_FULL, ST_NO_FIT, ST_OK, ST_SPHERES_FULL, ST_TOO_MANY_CONTACTS)
from .bookkeeping import copy_into, count_event, count_resting_state, guard_fired, reached_joins, touches_wall
from .events import contact_index, next_event
from .geometry import INF, quat_mul, quat_rotate
from .grid import cell_shift, column_top, fits, insert_sphere, wrap_shifted
from .motion import contact_gap, displace, select
from .state import Contacts, Moving, Pivots, Ties


@step(arrays=True)
def _draw_body(st, tpl):
    """Draw the template and the scale of the next body from the stream ``st``."""
    u = rng.uniform(st)
    t = 0
    while t < tpl.cum.shape[0] - 1 and u >= tpl.cum[t]:
        t += 1
    kind = tpl.size_kind[t]
    par = tpl.size_par[t]
    scale = 1.0
    if kind == 1:
        scale = 1.0 + par * (2.0 * rng.uniform(st) - 1.0)
    elif kind == 2:
        while True:
            z = rng.normal(st)
            if abs(z) <= 4.0:
                break
        scale = math.exp(par * z)
    return t, scale


@step(arrays=True)
def lowest_start(grid, walls, x, y, a, margin, dz):
    """The lowest height of a body's centre at which its sphere of radius ``a``, centred at
    ``(x, y)`` and ``dz`` above the body's centre, is ``margin`` above every column top within
    reach and every upward-facing wall (``-inf`` when nothing is below)."""
    gi, gf = grid.gi, grid.gf
    top = -INF
    for lev in range(gi.shape[0]):
        reach = a + gf[lev, 8]
        t_lev = column_top(gi, gf, lev, grid.col_top, x - reach, x + reach, y - reach, y + reach)
        if t_lev > top:
            top = t_lev
    cz = top + a + margin - dz
    for w in range(walls.shape[0]):
        mz = walls[w, 2]
        if mz > 1e-12:
            need = (walls[w, 3] + a + margin - walls[w, 0] * x - walls[w, 1] * y) / mz - dz
            if need > cz:
                cz = need
    return cz


@step(arrays=True)
def _place(st, t, scale, q, tpl, box, grid, margin, rel, P, A, gx, gy):
    """Draw a horizontal position where the body (template ``t`` at ``scale``, orientation ``q``)
    fits in the container ``box`` (or take ``(gx, gy)`` if not NaN) and put it ``margin`` above
    everything below: its spheres in ``P``/``A`` (``rel`` relative to the centre of mass).
    Returns ``(ok, m, cx, cy, cz)``."""
    tpl_pts, tpl_rad, tpl_off = tpl.pts, tpl.rad, tpl.off
    region, walls = box.region, box.walls
    gf = grid.gf
    a0 = tpl_off[t]
    m = tpl_off[t + 1] - a0
    for i in range(m):
        x, y, z = quat_rotate(q, tpl_pts[a0 + i, 0] * scale, tpl_pts[a0 + i, 1] * scale, tpl_pts[a0 + i, 2] * scale)
        rel[i, 0], rel[i, 1], rel[i, 2] = x, y, z
        A[i] = tpl_rad[a0 + i] * scale
    nw = walls.shape[0]
    cx = region[0] + (region[1] - region[0]) * rng.uniform(st)
    cy = region[2] + (region[3] - region[2]) * rng.uniform(st)
    if not math.isnan(gx):
        cx, cy = gx, gy
    # fits laterally: vertical walls and the cylinder
    for i in range(m):
        px, py = cx + rel[i, 0], cy + rel[i, 1]
        for w in range(nw):
            if abs(walls[w, 2]) < 1e-12:
                if walls[w, 0] * px + walls[w, 1] * py - walls[w, 3] < A[i]:
                    return False, m, cx, cy, 0.0
        if region[4] > 0.0:
            if math.hypot(px - region[5], py - region[6]) + A[i] > region[7]:
                return False, m, cx, cy, 0.0
    # above every column top and every upward-facing wall
    cz = -INF
    for i in range(m):
        need = lowest_start(grid, walls, cx + rel[i, 0], cy + rel[i, 1], A[i], margin, rel[i, 2])
        if need > cz:
            cz = need
    if not math.isfinite(cz):
        # nothing below at all: start at the bottom of the grid (the fall will report it)
        cz = gf[0, 2]
    for i in range(m):
        P[i, 0], P[i, 1], P[i, 2] = cx + rel[i, 0], cy + rel[i, 1], cz + rel[i, 2]
        for w in range(nw):
            if walls[w, 2] < -1e-12:
                if walls[w, 0] * P[i, 0] + walls[w, 1] * P[i, 1] + walls[w, 2] * P[i, 2] - walls[w, 3] < A[i]:
                    return False, m, cx, cy, cz
    return True, m, cx, cy, cz


@step(arrays=True)
def group_contacts(ck, nk, pv):
    """Group the contacts ``ck[:nk]`` by pivot (the other party with its periodic shift) into
    ``pv``; ``ck.group`` gets each contact's pivot. Returns the number of pivots."""
    ck_other, ck_sx, ck_sy, ck_group = ck.other, ck.sx, ck.sy, ck.group
    g_other, g_sx, g_sy = pv.other, pv.sx, pv.sy
    ng = 0
    for k in range(nk):
        found = -1
        for g in range(ng):
            if g_other[g] == ck_other[k] and g_sx[g] == ck_sx[k] and g_sy[g] == ck_sy[k]:
                found = g
                break
        if found < 0:
            g_other[ng], g_sx[ng], g_sy[ng] = ck_other[k], ck_sx[k], ck_sy[k]
            found = ng
            ng += 1
        ck_group[k] = found
    return ng


@step()
def _apply(mv, step, body, q):
    """Move ``body`` (and its orientation ``q``) by the motion ``mv`` for ``step``."""
    P, c = body.P, body.c
    for i in range(body.m):
        P[i, 0], P[i, 1], P[i, 2] = displace(mv, step, P[i, 0], P[i, 1], P[i, 2])
    c[0], c[1], c[2] = displace(mv, step, c[0], c[1], c[2])
    if mv[0] != 0.0:
        h = 0.5 * step
        s = math.sin(h)
        r = np.empty(4)
        r[0], r[1], r[2], r[3] = math.cos(h), mv[1] * s, mv[2] * s, mv[3] * s
        qn = quat_mul(r, q)
        nrm = math.sqrt(qn[0] ** 2 + qn[1] ** 2 + qn[2] ** 2 + qn[3] ** 2)
        for d in range(4):
            q[d] = qn[d] / nrm


@step(arrays=True)
def _contacts_after(ev, step, body, ck, nk, ties, ntie, fixed, walls, prm, counters):
    """The contact set after a motion that ended with the event ``ev`` at ``step``: the contacts
    ``ck[:nk]`` still touching (within the touch tolerance), then those reached (``ties[:ntie]``)
    that touch or that the event is, each once; an overlap beyond the bound is counted.
    Returns the number of contacts, -1 when the contact list is full."""
    P, A = body.P, body.A
    ck_sphere, ck_other, ck_sx, ck_sy = ck.sphere, ck.other, ck.sx, ck.sy
    tie_i, tie_j, tie_sx, tie_sy, tie_t = ties
    touch = prm.tol_touch
    n_new = np.int64(0)  # not 0: contact_gap would also be compiled for Literal[int](0)
    for kk in range(nk):
        i = ck_sphere[kk]
        gap = contact_gap(kk, body, ck, fixed, walls, P[i, 0], P[i, 1], P[i, 2])
        if gap <= touch * A[i]:
            ck_sphere[n_new], ck_other[n_new], ck_sx[n_new], ck_sy[n_new] = (ck_sphere[kk], ck_other[kk],
                                                                              ck_sx[kk], ck_sy[kk])
            n_new += 1
    nk = n_new
    n_old = nk
    for qq in range(ntie):
        if nk >= ck_sphere.shape[0]:
            return -1
        # a contact that opened and closes again within the motion is still in the
        # list (its gap is within the touch tolerance): record it once
        if contact_index(tie_i[qq], tie_j[qq], tie_sx[qq], tie_sy[qq], ck, n_old) >= 0:
            continue
        ck_sphere[nk], ck_other[nk], ck_sx[nk], ck_sy[nk] = tie_i[qq], tie_j[qq], tie_sx[qq], tie_sy[qq]
        i = tie_i[qq]
        gap = contact_gap(nk, body, ck, fixed, walls, P[i, 0], P[i, 1], P[i, 2])
        if reached_joins(gap, A[i], ev, tie_t[qq], step, prm, counters):
            nk += 1
    return nk


@step(arrays=True)
def _freeze(k, t, scale, body, q, ck, nk, pv, grid, fixed, bodies, log):
    """Classify the frozen state of body ``k`` (template ``t`` at ``scale``, orientation ``q``)
    and store it: its spheres wrapped into the periodic cell, in the grid, its contacts. Returns
    ``ST_OK`` or the status of the buffer that is full (nothing is stored then and the counters
    are restored)."""
    P, A, c, m = body.P, body.A, body.c, body.m
    gi, gf, head, nxt, col_top = grid.gi, grid.gf, grid.head, grid.nxt, grid.col_top
    fpos, frad, nfix = fixed.pos, fixed.rad, fixed.n
    counters, saved = log.counters, log.saved
    count_resting_state(counters, pv, group_contacts(ck, nk, pv))
    # room for it?
    n0 = nfix[0]
    for i in range(m):
        lev = fits(gi, gf, P[i, 2], A[i])
        if lev >= 0:
            nfix[1] = lev
            copy_into(counters, saved)
            return ST_GRID_FULL
    if bodies.contact_off[k] + nk > bodies.contact_sph.shape[0]:
        copy_into(counters, saved)
        return ST_CONTACTS_FULL
    # wrap into the periodic cell: the centre of mass first, the spheres with it
    sx, sy = cell_shift(gi, gf, c[0], c[1])
    for i in range(m):
        x, y = wrap_shifted(gi, gf, P[i, 0], P[i, 1], sx, sy)
        fpos[n0 + i, 0], fpos[n0 + i, 1], fpos[n0 + i, 2] = x, y, P[i, 2]
        frad[n0 + i] = A[i]
        insert_sphere(gi, gf, head, nxt, col_top, fpos, frad, n0 + i)
    nfix[0] = n0 + m
    bodies.tpl[k] = t
    bodies.scale[k] = scale
    bodies.com[k, 0], bodies.com[k, 1], bodies.com[k, 2] = c[0] + sx, c[1] + sy, c[2]
    for d in range(4):
        bodies.quat[k, d] = q[d]
    bodies.off[k + 1] = bodies.off[k] + m
    co = bodies.contact_off[k]
    for kk in range(nk):
        bodies.contact_sph[co + kk] = ck.sphere[kk]
        bodies.contact_other[co + kk] = ck.other[kk]
    bodies.contact_off[k + 1] = co + nk
    return ST_OK


@entry()
def run(k0, k1, seed, prm, tpl, box, drops, grid, fixed, bodies, log, cand, mcap):
    """Deposit bodies ``k0 .. k1-1``. Returns ``(status, k)``: ``k`` is the first body not
    deposited. The records are those of :mod:`sdbd._kernels.state` (``cand``: the candidate
    buffer of a window search, :class:`~sdbd._kernels.state.Candidates`); ``mcap`` is the
    largest number of spheres of a template.

    ``drops.xy`` (N, 2) and ``drops.q`` (N, 4) prescribe drop positions and orientations
    (NaN: draw it); arrays of length 0 prescribe nothing."""
    max_events, sticky_wall = prm.max_events, prm.sticky_wall
    walls = box.walls
    given_xy, given_q = drops.xy, drops.q
    fpos, nfix = fixed.pos, fixed.n
    counters, saved = log.counters, log.saved
    P = np.empty((mcap, 3))
    A = np.empty(mcap)
    rel = np.empty((mcap, 3))
    c = np.empty(3)
    kcap = 4096  # contacts (and pivots) of the body being deposited
    ck = Contacts(np.empty(kcap, np.int64), np.empty(kcap, np.int64), np.empty(kcap), np.empty(kcap),
                  np.empty(kcap, np.int64))
    pv = Pivots(np.empty(kcap, np.int64), np.empty(kcap), np.empty(kcap))
    ntie_cap = 64  # contacts reached at one event
    ties = Ties(np.empty(ntie_cap, np.int64), np.empty(ntie_cap, np.int64), np.empty(ntie_cap), np.empty(ntie_cap),
                np.empty(ntie_cap))
    for k in range(k0, k1):
        copy_into(saved, counters)
        # np.int64(0), not 0, for every counter a jitted callee takes: numba would also compile the
        # callee for the argument type Literal[int](0) (a second specialisation, seconds of compile)
        attempt = np.int64(0)
        while True:
            st = rng.stream(seed, k, attempt)
            t, scale = _draw_body(st, tpl)
            q = rng.random_quaternion(st)
            gx, gy = np.nan, np.nan
            if given_xy.shape[0] > k and attempt == 0:
                gx, gy = given_xy[k, 0], given_xy[k, 1]
            if given_q.shape[0] > k and attempt == 0 and not math.isnan(given_q[k, 0]):
                for d in range(4):
                    q[d] = given_q[k, d]
            ok = False
            for tries in range(100000):
                ok, m, cx, cy, cz = _place(st, t, scale, q, tpl, box, grid, prm.margin * scale * tpl.bound[t], rel, P,
                                           A, gx, gy)
                if ok or not math.isnan(gx):
                    break
                q = rng.random_quaternion(st)
            if not ok:
                return ST_NO_FIT, k
            if nfix[0] + m > fpos.shape[0]:
                copy_into(counters, saved)
                return ST_SPHERES_FULL, k
            c[0], c[1], c[2] = cx, cy, cz
            body = Moving(P, A, c, m, scale * tpl.bound[t])
            nk = np.int64(0)
            events = 0
            guard = False
            while True:
                ng = group_contacts(ck, nk, pv)
                if touches_wall(ck, nk, sticky_wall):
                    counters[C_STICKY] += 1
                    break
                # select the steepest allowed motion, find the event that ends it, apply it
                kind, g1, g2, mv = select(body, ck, nk, pv, ng, fixed, walls, prm, st, counters)
                if kind < 0:
                    break
                if events >= max_events:
                    guard = True
                    break
                events += 1
                counters[C_EVENTS] += 1
                status, step, ev, ntie = next_event((kind, g1, g2, mv), body, ck, nk, pv, grid, fixed, walls, cand,
                                                    ties, prm, counters)
                if status != ST_OK:
                    if status == ST_CAND_FULL:
                        copy_into(counters, saved)
                    return status, k
                _apply(mv, step, body, q)
                count_event(counters, ev)
                # the new contact set: the old contacts still touching, plus the contacts reached
                nk = _contacts_after(ev, step, body, ck, nk, ties, ntie, fixed, walls, prm, counters)
                if nk < 0:
                    return ST_TOO_MANY_CONTACTS, k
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
        status = _freeze(k, t, scale, body, q, ck, nk, pv, grid, fixed, bodies, log)
        if status != ST_OK:
            return status, k
    return ST_OK, k1
