"""Uniform cell grid over the fixed spheres, with per-column tops.

Layout (flat arrays only):

* ``gi = [nx, ny, nz, periodic_x, periodic_y]`` (int64)
* ``gf = [x0, y0, z0, hx, hy, hz, Lx, Ly, rmax]`` (float64): origin, cell sizes, periodic
  lengths and the largest fixed radius so far
* ``head`` (nx*ny*nz,) int32: first sphere of each cell (−1 empty); ``nxt`` (cap,) int32: next
  sphere of the same cell. Cell ``(ix, iy, iz)`` is ``(iz*ny + iy)*nx + ix`` so that growing the
  grid upward only appends cells.
* ``col_top`` (nx*ny,) float64: highest ``z + r`` of the spheres whose centre is in the column.

Fixed sphere positions are stored wrapped into the periodic cell; a query returns each
periodic image it meets once, with the shift that produces it.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

# status codes shared with the loop
OK = 0
GRID_FULL = 2
CAND_FULL = 3


@njit(cache=True, nogil=True, error_model="numpy")
def cell_x(gi, gf, x):
    ix = int(math.floor((x - gf[0]) / gf[3]))
    nx = gi[0]
    if gi[3]:
        ix = ix % nx
    elif ix < 0:
        ix = 0
    elif ix >= nx:
        ix = nx - 1
    return ix


@njit(cache=True, nogil=True, error_model="numpy")
def cell_y(gi, gf, y):
    iy = int(math.floor((y - gf[1]) / gf[4]))
    ny = gi[1]
    if gi[4]:
        iy = iy % ny
    elif iy < 0:
        iy = 0
    elif iy >= ny:
        iy = ny - 1
    return iy


@njit(cache=True, nogil=True, error_model="numpy")
def cell_z(gf, z):
    iz = int(math.floor((z - gf[2]) / gf[5]))
    return iz if iz > 0 else 0


@njit(cache=True, nogil=True, error_model="numpy")
def insert(gi, gf, head, nxt, col_top, pos, rad, j):
    """Insert fixed sphere ``j`` (already stored in ``pos``/``rad``). Returns False if the grid
    must grow upward first (nothing is changed then)."""
    ix = cell_x(gi, gf, pos[j, 0])
    iy = cell_y(gi, gf, pos[j, 1])
    iz = cell_z(gf, pos[j, 2])
    if iz >= gi[2]:
        return False
    col = iy * gi[0] + ix
    cell = iz * gi[0] * gi[1] + col
    nxt[j] = head[cell]
    head[cell] = j
    top = pos[j, 2] + rad[j]
    if top > col_top[col]:
        col_top[col] = top
    if rad[j] > gf[8]:
        gf[8] = rad[j]
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def _axis_range(lo, hi, origin, h, n, periodic):
    i0 = int(math.floor((lo - origin) / h))
    i1 = int(math.floor((hi - origin) / h))
    if not periodic:
        # spheres beyond an open edge are stored in the edge cells (``cell_x``/``cell_y``
        # clamp), so a query beyond the edge must still visit them: clamp both ends
        i0 = min(max(i0, 0), n - 1)
        i1 = min(max(i1, 0), n - 1)
    return i0, i1


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def wrap_index(ii, n, periodic, length):
    """Wrapped cell index ``ii % n`` and image shift ``((ii - iw) // n) * length`` of the unwrapped
    cell index ``ii`` (``0.0`` shift on a non-periodic axis), without integer division in the
    common cases (a division costs more than the rest of a cell visit)."""
    if periodic:
        if 0 <= ii < n:
            return ii, 0 * length
        if -n <= ii < 0:
            return ii + n, -1 * length
        if n <= ii < 2 * n:
            return ii - n, 1 * length
        iw = ii % n
        return iw, ((ii - iw) // n) * length
    return ii, 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def gather(gi, gf, head, nxt, xlo, xhi, ylo, yhi, zlo, zhi, out_idx, out_sx, out_sy, start):
    """Append to ``out_*`` (from position ``start``) every fixed sphere whose centre lies in a
    cell overlapping the box, with the periodic shift of the image met. Returns the new count,
    or ``-1`` if the buffers are full."""
    nx, ny, nz = gi[0], gi[1], gi[2]
    i0, i1 = _axis_range(xlo, xhi, gf[0], gf[3], nx, gi[3])
    j0, j1 = _axis_range(ylo, yhi, gf[1], gf[4], ny, gi[4])
    k0 = int(math.floor((zlo - gf[2]) / gf[5]))
    k1 = int(math.floor((zhi - gf[2]) / gf[5]))
    if k0 < 0:
        k0 = 0
    if k1 > nz - 1:
        k1 = nz - 1
    n = start
    cap = out_idx.shape[0]
    for k in range(k0, k1 + 1):
        for jj in range(j0, j1 + 1):
            jw, sy = wrap_index(jj, ny, gi[4] != 0, gf[7])
            for ii in range(i0, i1 + 1):
                iw, sx = wrap_index(ii, nx, gi[3] != 0, gf[6])
                s = head[(k * ny + jw) * nx + iw]
                while s >= 0:
                    if n >= cap:
                        return -1
                    out_idx[n] = s
                    out_sx[n] = sx
                    out_sy[n] = sy
                    n += 1
                    s = nxt[s]
    return n


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def columns_max(col_top, i0, i1, j0, j1, nx, ny, perx, pery, lx, ly):
    """Highest ``col_top`` over the (unwrapped) column ranges ``[i0, i1] × [j0, j1]``; scalars
    in, so the single-sphere kernel inlines it without passing arrays around."""
    if i1 - i0 >= nx:
        i0, i1 = 0, nx - 1
    if j1 - j0 >= ny:
        j0, j1 = 0, ny - 1
    top = -np.inf
    for jj in range(j0, j1 + 1):
        jw, _ = wrap_index(jj, ny, pery, ly)
        for ii in range(i0, i1 + 1):
            iw, _ = wrap_index(ii, nx, perx, lx)
            t = col_top[jw * nx + iw]
            if t > top:
                top = t
    return top


@njit(cache=True, nogil=True, error_model="numpy")
def column_top(gi, gf, col_top, xlo, xhi, ylo, yhi):
    """Highest sphere top among the columns overlapping ``[xlo, xhi] × [ylo, yhi]``."""
    nx, ny = gi[0], gi[1]
    i0, i1 = _axis_range(xlo, xhi, gf[0], gf[3], nx, gi[3])
    j0, j1 = _axis_range(ylo, yhi, gf[1], gf[4], ny, gi[4])
    return columns_max(col_top, i0, i1, j0, j1, nx, ny, gi[3] != 0, gi[4] != 0, gf[6], gf[7])
