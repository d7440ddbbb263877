"""The integer codes the kernels and their driver share, each defined here only.

Plain Python integers (no numba import): :mod:`sdbd.deposit` reads them without loading a
kernel, and numba compiles them into the kernels as constants.
"""
from __future__ import annotations

# status returned by a deposition kernel with the index of the first body not deposited
ST_OK = 0                 #: every requested body deposited
ST_SPHERES_FULL = 1       #: the fixed-sphere buffers are full (grow, call again)
ST_GRID_FULL = 2          #: a grid level is full at its top (grow the level ``nfix[1]``, call again)
ST_CAND_FULL = 3          #: the candidate buffer of a window search is full (grow, call again)
ST_CONTACTS_FULL = 4      #: the contact lists are full (grow, call again)
ST_GUARD = 5              #: the event guard fired and the policy is "error" (or re-drops ran out)
ST_FELL_OUT = 6           #: a body fell below everything
ST_NO_FIT = 7             #: no random placement fits the container
ST_TOO_MANY_CONTACTS = 8  #: more simultaneous contacts than the contact work buffer holds
ST_GUARD_IDS_FULL = 9     #: the list of guard-frozen bodies is full (grow, call again)

# what to do when a body exceeds the event guard (``Scene.on_guard``)
GUARD_REDROP = 0
GUARD_FREEZE = 1
GUARD_ERROR = 2
GUARD_POLICY = {"redrop": GUARD_REDROP, "freeze": GUARD_FREEZE, "error": GUARD_ERROR}

# the event that ends a motion
EV_CONTACT = 1  #: a new contact closes
EV_RELEASE = 2  #: a kept contact opens (the rotation would pull the body through a pivot)
EV_BOTTOM = 3   #: the centre of mass reaches the lowest point of its circle

# counters (indices into the int64 counter array; the names are the Packing's meta keys)
COUNTER_NAMES = (
    "events", "contact_events", "releases", "bottom_events", "second_order_resolutions",
    "trial_step_resolutions", "random_axis_resolutions", "guard_hits", "redrops",
    "frozen_one_pivot", "frozen_two_pivots", "sticky_freezes", "overlap_violations",
    "search_windows", "frozen_walls_only", "max_events_one_body", "frozen_by_guard", "candidates_examined",
)
(C_EVENTS, C_CONTACT_EVENTS, C_RELEASES, C_BOTTOMS, C_SECOND_ORDER, C_TRIAL_STEP, C_RANDOM_AXIS, C_GUARD,
 C_REDROPS, C_HANG_ONE, C_HANG_TWO, C_STICKY, C_OVERLAP, C_WINDOWS, C_FLOOR_ONLY, C_MAX_EVENTS, C_FROZEN_GUARD,
 C_CANDIDATES) = range(len(COUNTER_NAMES))
N_COUNTERS = len(COUNTER_NAMES)
