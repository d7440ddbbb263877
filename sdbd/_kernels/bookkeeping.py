"""What both deposition loops do around the motion itself: counting events and resting states,
stopping at a sticky wall, and what the event guard does to a body.

The general loop (:mod:`sdbd._kernels.loop`) and the single-sphere loop
(:mod:`sdbd._kernels.spheres`) call these same steps, so each rule is written once.
"""
from __future__ import annotations

from ._jit import step
from .._codes import (C_BOTTOMS, C_CONTACT_EVENTS, C_FLOOR_ONLY, C_FROZEN_GUARD, C_GUARD, C_HANG_ONE, C_HANG_TWO,
                      C_OVERLAP, C_REDROPS, C_RELEASES, EV_CONTACT, EV_RELEASE, GUARD_ERROR, GUARD_REDROP, ST_GUARD,
                      ST_GUARD_IDS_FULL, ST_OK)


@step(arrays=True)
def copy_into(dst, src):
    """``dst[:] = src`` element by element: the slice assignment allocates a temporary and also
    compiles numba's message for arrays that do not broadcast (seconds of a cold compile)."""
    for i in range(dst.shape[0]):
        dst[i] = src[i]


@step(arrays=True)
def count_event(counters, ev):
    """Count the event ``ev`` (``EV_*``) that ended a motion."""
    if ev == EV_CONTACT:
        counters[C_CONTACT_EVENTS] += 1
    elif ev == EV_RELEASE:
        counters[C_RELEASES] += 1
    else:
        counters[C_BOTTOMS] += 1


@step(arrays=True)
def count_resting_state(counters, pv, ng):
    """Count the resting states ``docs/model.md`` names, from the frozen body's pivots
    ``pv[:ng]``: resting on walls alone, and resting on one or two fixed spheres and no wall
    (hanging below one pivot, hanging on or lying along two)."""
    n_sphere_pivots = 0
    for g in range(ng):
        if pv.other[g] >= 0:
            n_sphere_pivots += 1
    if n_sphere_pivots == 0:
        counters[C_FLOOR_ONLY] += 1
    elif ng == n_sphere_pivots and ng == 1:
        counters[C_HANG_ONE] += 1
    elif ng == n_sphere_pivots and ng == 2:
        counters[C_HANG_TWO] += 1


@step(arrays=True)
def reached_joins(gap, a, ev, t, step, prm, counters):
    """Whether a contact reached at ``t`` during a motion that ended with the event ``ev`` at
    ``step`` joins the contact set: its gap ``gap`` of the body sphere of radius ``a`` at the end
    is within the touch tolerance, or it is the contact that ended the motion. An overlap
    beyond ``prm.overlap_bound`` is counted."""
    if gap < -prm.overlap_bound * a:
        counters[C_OVERLAP] += 1
    return gap <= prm.tol_touch * a or (ev == EV_CONTACT and t == step)


@step(arrays=True)
def touches_wall(ck, nk, w):
    """Whether one of the contacts ``ck[:nk]`` is with wall ``w`` (``False`` for ``w < 0``)."""
    if w < 0:
        return False
    for kk in range(nk):
        if ck.other[kk] == -1 - w:
            return True
    return False


@step(arrays=True)
def guard_fired(prm, log, k, attempt):
    """The event guard stopped body ``k`` at its drop ``attempt``: count it and apply
    ``prm.guard_policy`` (drop it again, stop the run, or freeze it where it is and record its
    id). Returns ``(redrop, status)``: ``redrop`` when the body is to be dropped again, else the
    run's status (``ST_OK``: freeze it; on a full id buffer the counters are restored)."""
    counters = log.counters
    counters[C_GUARD] += 1
    if prm.guard_policy == GUARD_REDROP and attempt < prm.max_redrops:
        counters[C_REDROPS] += 1
        return True, ST_OK
    if prm.guard_policy == GUARD_ERROR or prm.guard_policy == GUARD_REDROP:
        return False, ST_GUARD
    if counters[C_FROZEN_GUARD] >= log.guard_ids.shape[0]:
        copy_into(counters, log.saved)
        return False, ST_GUARD_IDS_FULL
    log.guard_ids[counters[C_FROZEN_GUARD]] = k
    counters[C_FROZEN_GUARD] += 1
    return False, ST_OK
