"""The named records a deposition kernel takes: each buffer and parameter defined once, here.

They are ``namedtuple`` classes: numba compiles a named tuple of arrays and scalars into a
plain struct (each field a static offset, nothing looked up at run time), a kernel reads
``grid.head`` instead of the 14th positional argument, and typing a record costs about what
typing its fields costs. Arrays inside a record are mutable as usual; a record
is rebuilt by the driver (:mod:`sdbd.deposit`) for each kernel call, because growing a
buffer replaces the array.
"""
from __future__ import annotations

from collections import namedtuple

#: scalar parameters of a run (``Scene`` settings and tolerances)
Params = namedtuple("Params", [
    "max_events",      # int: events one body may have before the event guard fires
    "guard_policy",    # int: _codes.GUARD_* (what the guard does)
    "sticky_wall",     # int: index of the wall that freezes a body it touches, -1 for none
    "max_redrops",     # int: re-drops of one body before the guard gives up
    "tol_touch",       # float: a gap within tol_touch * radius is a contact
    "tol_rate",        # float: first- and second-order rates within it are neutral
    "tol_steep",       # float: descent rates within it are neutral
    "trial",           # float: the trial step (radians) deciding doubly neutral contacts
    "overlap_bound",   # float: an overlap beyond it (fraction of the radius) is counted
    "margin",          # float: a body starts this fraction of its bound above everything
])

#: the body templates: ``pts``/``rad`` the template spheres (template ``t`` at rows
#: ``off[t]:off[t+1]``), ``cum`` the cumulative number fractions, ``size_kind``/``size_par`` the
#: size distribution (:class:`sdbd.scene.SizeDistribution` codes), ``bound`` the bounding radii
Templates = namedtuple("Templates", "pts rad off cum size_kind size_par bound")

#: the container: ``region`` ``[x0, x1, y0, y1, cylinder?, cx, cy, r]`` where bodies are
#: dropped, ``walls`` (W, 4) rows ``[mx, my, mz, h]`` of the planes ``m·x = h``
Container = namedtuple("Container", "region walls")

#: prescribed drops: ``xy`` (N, 2) positions, ``q`` (N, 4) orientations (NaN or length 0: drawn)
Drops = namedtuple("Drops", "xy q")

#: the cell grid (layout in :mod:`sdbd._kernels.grid`)
Grid = namedtuple("Grid", "gi gf head nxt col_top")

#: the fixed spheres (boundary spheres first, then the deposited ones): centres (wrapped into
#: the periodic cell) and radii; ``n`` is ``[spheres stored, grid level to grow on GRID_FULL]``
Fixed = namedtuple("Fixed", "pos rad n")

#: the run's counters (``_codes.COUNTER_NAMES``), a copy of them taken before each body
#: (restored when the body must be deposited again after a buffer grew) and the ids of the
#: bodies the guard froze
Log = namedtuple("Log", "counters saved guard_ids")

#: what the general kernel stores per body: template index, scale, centre of mass,
#: orientation quaternion, sphere offsets (CSR) and the contacts (CSR offsets, the body's sphere
#: and the other party of each, ``-1 - w`` for wall ``w``)
Bodies = namedtuple("Bodies", "tpl scale com quat off contact_off contact_sph contact_other")

#: the candidate buffer of a window search (fixed sphere and periodic shift)
Candidates = namedtuple("Candidates", "idx sx sy")

#: the body being deposited (rebuilt for each drop; the arrays are moved by every motion)
Moving = namedtuple("Moving", [
    "P",      # (mcap, 3) float: centres of its spheres, rows 0 .. m-1
    "A",      # (mcap,) float: radii of its spheres
    "c",      # (3,) float: its centre of mass
    "m",      # int: number of its spheres
    "bound",  # float: its bounding radius (scale * template bound), the length scale of a translation
])

#: the contacts an event search reached at its earliest event or within ``tie_eps`` after it
Ties = namedtuple("Ties", [
    "i",   # int array: the body sphere
    "j",   # int array: the other party, a fixed sphere or ``-1 - w`` for wall ``w``
    "sx",  # float array: periodic shift (x) of the fixed sphere
    "sy",  # float array: periodic shift (y) of the fixed sphere
    "t",   # float array: the angle (rotation) or distance (translation) at which it is reached
])

#: the contact list of the body being deposited (its sphere, the other party and its periodic
#: shift, the pivot group) and the pivots of the general kernel
Contacts = namedtuple("Contacts", "sphere other sx sy group")
Pivots = namedtuple("Pivots", "other sx sy")

#: what the sphere kernel stores per body (the body's sphere is the body: its centre and radius
#: are in :class:`Fixed`): template index and scale (length 0: not written, the scene has one
#: template or no size distribution) and the contacts (CSR offsets and the other party)
SphereBodies = namedtuple("SphereBodies", "tpl scale contact_off contact_other")

#: the contact list of the sphere being deposited: the other party, its periodic shift, the
#: pivot group, and the unit normal and distance of a sphere contact at the current event
SphereContacts = namedtuple("SphereContacts", "other sx sy group nx ny nz d")

#: the pivots (distinct contact parties) of the sphere being deposited and their positions
SpherePivots = namedtuple("SpherePivots", "other sx sy x y z")
