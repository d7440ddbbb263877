"""Column-top height map of a bed (numba)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["column_tops"]


@nb.njit(cache=True)
def _column_tops(x, y, top, x0, y0, dx, dy, nx, ny, out):
    for i in range(x.shape[0]):
        ix = int(math.floor((x[i] - x0) / dx))
        iy = int(math.floor((y[i] - y0) / dy))
        if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
            continue
        if top[i] > out[ix, iy]:
            out[ix, iy] = top[i]


def column_tops(centers, radii, lo, hi, column):
    """Highest sphere top ``z + r`` of the spheres whose centre lies in each column.

    Parameters
    ----------
    centers : (M, 3) float
        Sphere centres, wrapped on periodic axes.
    radii : (M,) float
    lo, hi : (2,) float
        Lateral extent of the base.
    column : float
        Target column width (length); the base is split into ``max(1, floor(L / column))``
        columns per axis.

    Returns
    -------
    tops : (nx, ny) float
        ``-inf`` for empty columns.
    edges : tuple of two arrays
        Column edges in x and y.
    """
    if not column > 0:
        raise ValueError(f"column width must be > 0, got {column}")
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    n = np.maximum(1, np.floor((hi - lo) / column).astype(int))
    d = (hi - lo) / n
    out = np.full((n[0], n[1]), -np.inf)
    c = np.ascontiguousarray(centers, dtype=np.float64)
    _column_tops(np.ascontiguousarray(c[:, 0]), np.ascontiguousarray(c[:, 1]),
                 np.ascontiguousarray(c[:, 2] + radii), lo[0], lo[1], d[0], d[1],
                 n[0], n[1], out)
    return out, (np.linspace(lo[0], hi[0], n[0] + 1), np.linspace(lo[1], hi[1], n[1] + 1))
