"""Cell grids over the fixed spheres, one per size class (level), with per-column tops.

A single cell size, twice the largest radius, makes a bed of very different sizes slow: at
1:50 one cell holds thousands of small spheres. Spheres are therefore stored on ``L`` levels;
level ``l`` holds the radii up to ``r_hi[l]`` (above the previous level's) in cells of twice
that size, and a query searches every level with its own reach ``a + rmax[l]``. A scene with
radii within a factor 4 of each other has one level.

Layout (flat arrays only; one row per level):

* ``gi`` (L, 7) int64: ``[nx, ny, nz, periodic_x, periodic_y, head_offset, column_offset]``
* ``gf`` (L, 10) float64: ``[x0, y0, z0, hx, hy, hz, Lx, Ly, rmax, r_hi]``: origin, cell sizes,
  periodic lengths, the largest radius stored so far and the largest radius the level takes
  (``inf`` for the last)
* ``head`` int32: first sphere of each cell (−1 empty), level ``l``'s cell ``(ix, iy, iz)`` at
  ``head_offset + (iz*ny + iy)*nx + ix`` (growing a level upward appends to its block);
  ``nxt`` (cap,) int32: next sphere of the same cell
* ``col_top`` float64: highest ``z + r`` of the spheres whose centre is in the column, level
  ``l``'s column ``(ix, iy)`` at ``column_offset + iy*nx + ix``

Fixed sphere positions are stored wrapped into the periodic cell; a query returns each
periodic image it meets once, with the shift that produces it. Periodicity and the periodic
lengths are the same on every level.
"""
from __future__ import annotations

import math

import numpy as np

from ._jit import entry, step


@step(arrays=True, ir_inline=True)
def level_of(gf, r):
    """The level that stores a sphere of radius ``r``."""
    lev = 0
    while lev < gf.shape[0] - 1 and r > gf[lev, 9]:
        lev += 1
    return lev


@step()
def _cell(v, origin, h, n, periodic):
    """Cell index of the coordinate ``v`` on one horizontal axis: wrapped when periodic, else
    clamped to the edge cells (spheres beyond an open edge are stored there)."""
    i = int(math.floor((v - origin) / h))
    if periodic:
        i = i % n
    elif i < 0:
        i = 0
    elif i >= n:
        i = n - 1
    return i


@step()
def cell_x(gi, gf, lev, x):
    return _cell(x, gf[lev, 0], gf[lev, 3], gi[lev, 0], gi[lev, 3] != 0)


@step()
def cell_y(gi, gf, lev, y):
    return _cell(y, gf[lev, 1], gf[lev, 4], gi[lev, 1], gi[lev, 4] != 0)


@step()
def cell_z(gf, lev, z):
    iz = int(math.floor((z - gf[lev, 2]) / gf[lev, 5]))
    return iz if iz > 0 else 0


@step()
def fits(gi, gf, z, r):
    """``-1`` if a sphere of radius ``r`` with centre height ``z`` fits in its level's grid,
    else that level (which must grow upward first)."""
    lev = level_of(gf, r)
    return -1 if cell_z(gf, lev, z) < gi[lev, 2] else lev


@entry()
def insert(gi, gf, head, nxt, col_top, pos, rad, j):
    """:func:`insert_sphere`, for Python callers."""
    return insert_sphere(gi, gf, head, nxt, col_top, pos, rad, j)


@step(arrays=True)
def insert_sphere(gi, gf, head, nxt, col_top, pos, rad, j):
    """Insert fixed sphere ``j`` (already stored in ``pos``/``rad``) into its level. Returns
    ``-1``, or the level that must grow upward first (nothing is changed then)."""
    lev = level_of(gf, rad[j])
    ix = cell_x(gi, gf, lev, pos[j, 0])
    iy = cell_y(gi, gf, lev, pos[j, 1])
    iz = cell_z(gf, lev, pos[j, 2])
    if iz >= gi[lev, 2]:
        return lev
    col = iy * gi[lev, 0] + ix
    cell = gi[lev, 5] + iz * gi[lev, 0] * gi[lev, 1] + col
    nxt[j] = head[cell]
    head[cell] = j
    top = pos[j, 2] + rad[j]
    if top > col_top[gi[lev, 6] + col]:
        col_top[gi[lev, 6] + col] = top
    if rad[j] > gf[lev, 8]:
        gf[lev, 8] = rad[j]
    return -1


@step(arrays=True)
def cell_shift(gi, gf, x, y):
    """The periodic shift ``(sx, sy)`` that brings ``(x, y)`` into the periodic cell (``0.0`` on
    an open axis): a frozen body is wrapped by the shift of its centre of mass."""
    sx = 0.0
    sy = 0.0
    if gi[0, 3]:
        sx = -math.floor(x / gf[0, 6]) * gf[0, 6]
    if gi[0, 4]:
        sy = -math.floor(y / gf[0, 7]) * gf[0, 7]
    return sx, sy


@step(arrays=True)
def wrap_shifted(gi, gf, x, y, sx, sy):
    """``(x + sx, y + sy)`` wrapped into the periodic cell: a body sphere shifted by its body's
    :func:`cell_shift`, and wrapped again in case it lies over the cell's edge."""
    x = x + sx
    y = y + sy
    if gi[0, 3]:
        x -= math.floor(x / gf[0, 6]) * gf[0, 6]
    if gi[0, 4]:
        y -= math.floor(y / gf[0, 7]) * gf[0, 7]
    return x, y


@step()
def search_cell(gf):
    """The smallest cell edge of any level: the length of a search window."""
    cell = math.inf
    for lev in range(gf.shape[0]):
        cell = min(cell, gf[lev, 3], gf[lev, 4], gf[lev, 5])
    return cell


@step(arrays=True, ir_inline=True)
def depth_below(gf, z):
    """How far below ``z`` a downward search must go before no fixed sphere can be met:
    ``z - z0 + 2 rmax + hz`` with the lowest origin, largest radius and largest cell height of
    all levels."""
    z0 = gf[0, 2]
    rmax = gf[0, 8]
    hz = gf[0, 5]
    for lev in range(1, gf.shape[0]):
        z0 = min(z0, gf[lev, 2])
        rmax = max(rmax, gf[lev, 8])
        hz = max(hz, gf[lev, 5])
    return z - z0 + 2.0 * rmax + hz


@step()
def _axis_range(lo, hi, origin, h, n, periodic):
    i0 = int(math.floor((lo - origin) / h))
    i1 = int(math.floor((hi - origin) / h))
    if not periodic:
        # spheres beyond an open edge are stored in the edge cells (``cell_x``/``cell_y``
        # clamp), so a query beyond the edge must still visit them: clamp both ends
        i0 = min(max(i0, 0), n - 1)
        i1 = min(max(i1, 0), n - 1)
    return i0, i1


@step(ir_inline=True)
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


@step(arrays=True)
def box_cells(grid, lev, box):
    """The cells of level ``lev`` that the box ``(xlo, xhi, ylo, yhi, zlo, zhi)`` overlaps, as the
    ranges ``(i0, i1, j0, j1, k0, k1)`` (horizontal indices unwrapped: see :func:`wrap_index`;
    ``k1 < k0`` when there is nothing to visit). The top is lowered to the highest layer that
    holds a sphere centre in those columns: a sphere's centre lies below its column's top (the
    highest ``z + r``), so the layers above hold nothing and the spheres met, and their order,
    are those of the whole box."""
    gi, gf = grid.gi, grid.gf
    xlo, xhi, ylo, yhi, zlo, zhi = box
    nx, ny, nz = gi[lev, 0], gi[lev, 1], gi[lev, 2]
    i0, i1 = _axis_range(xlo, xhi, gf[lev, 0], gf[lev, 3], nx, gi[lev, 3])
    j0, j1 = _axis_range(ylo, yhi, gf[lev, 1], gf[lev, 4], ny, gi[lev, 4])
    k0 = int(math.floor((zlo - gf[lev, 2]) / gf[lev, 5]))
    k1 = int(math.floor((zhi - gf[lev, 2]) / gf[lev, 5]))
    if k0 < 0:
        k0 = 0
    if k1 > nz - 1:
        k1 = nz - 1
    top = columns_max(grid.col_top, gi[lev, 6], i0, i1, j0, j1, nx, ny, gi[lev, 3] != 0, gi[lev, 4] != 0, gf[lev, 6],
                      gf[lev, 7])
    if top == -np.inf:
        return i0, i1, j0, j1, k0, -1
    kt = int(math.floor((top - gf[lev, 2]) / gf[lev, 5]))
    return i0, i1, j0, j1, k0, (kt if kt < k1 else k1)


@step(arrays=True)
def gather(grid, lev, box, cand, start):
    """Append to the candidate buffer ``cand`` (:class:`~sdbd._kernels.state.Candidates`, from
    position ``start``) every fixed sphere of level ``lev`` whose centre lies in a cell of
    :func:`box_cells`, with the periodic shift of the image met. Returns the new count, or ``-1``
    if the buffer is full."""
    gi, gf, head, nxt = grid.gi, grid.gf, grid.head, grid.nxt
    nx, ny = gi[lev, 0], gi[lev, 1]
    i0, i1, j0, j1, k0, k1 = box_cells(grid, lev, box)
    n = start
    out_idx, out_sx, out_sy = cand.idx, cand.sx, cand.sy
    cap = out_idx.shape[0]
    off = gi[lev, 5]
    # read once: to LLVM a store into the candidate buffer may alias the grid's tables, so a
    # value read from them inside the loop is loaded again at every cell
    perx, pery, lx, ly = gi[lev, 3] != 0, gi[lev, 4] != 0, gf[lev, 6], gf[lev, 7]
    for k in range(k0, k1 + 1):
        for jj in range(j0, j1 + 1):
            jw, sy = wrap_index(jj, ny, pery, ly)
            for ii in range(i0, i1 + 1):
                iw, sx = wrap_index(ii, nx, perx, lx)
                s = head[off + (k * ny + jw) * nx + iw]
                while s >= 0:
                    if n >= cap:
                        return -1
                    out_idx[n] = s
                    out_sx[n] = sx
                    out_sy[n] = sy
                    n += 1
                    s = nxt[s]
    return n


@step(arrays=True, ir_inline=True)
def columns_max(col_top, off, i0, i1, j0, j1, nx, ny, perx, pery, lx, ly):
    """Highest ``col_top`` over the (unwrapped) column ranges ``[i0, i1] × [j0, j1]`` of the level
    whose columns start at ``off``; scalars in, so the single-sphere kernel inlines it without
    passing arrays around."""
    if i1 - i0 >= nx:
        i0, i1 = 0, nx - 1
    if j1 - j0 >= ny:
        j0, j1 = 0, ny - 1
    top = -np.inf
    for jj in range(j0, j1 + 1):
        jw, _ = wrap_index(jj, ny, pery, ly)
        for ii in range(i0, i1 + 1):
            iw, _ = wrap_index(ii, nx, perx, lx)
            t = col_top[off + jw * nx + iw]
            if t > top:
                top = t
    return top


@step()
def column_top(gi, gf, lev, col_top, xlo, xhi, ylo, yhi):
    """Highest sphere top of level ``lev`` among the columns overlapping ``[xlo, xhi] × [ylo, yhi]``."""
    nx, ny = gi[lev, 0], gi[lev, 1]
    i0, i1 = _axis_range(xlo, xhi, gf[lev, 0], gf[lev, 3], nx, gi[lev, 3])
    j0, j1 = _axis_range(ylo, yhi, gf[lev, 1], gf[lev, 4], ny, gi[lev, 4])
    return columns_max(col_top, gi[lev, 6], i0, i1, j0, j1, nx, ny, gi[lev, 3] != 0, gi[lev, 4] != 0, gf[lev, 6],
                       gf[lev, 7])
