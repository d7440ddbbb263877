"""Pair-distance histogram of reference points against all points (numba cell list).

Bins are ``[k·dr, (k+1)·dr)`` like ``numpy.histogram`` (hence like MDAnalysis' ``InterRDF``);
self pairs (``j == i``) are excluded, and optionally pairs with equal ``ident`` (same body).
Periodic axes use the minimum image (requires ``r_max < L/2``); other axes never wrap.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["pair_histogram", "pairs_within_cells", "build_cells"]


@nb.njit(cache=True)
def _cell_index(p, lo, cs, n):
    c = np.empty((p.shape[0], 3), dtype=np.int64)
    for i in range(p.shape[0]):
        for a in range(3):
            v = int(math.floor((p[i, a] - lo[a]) / cs[a]))
            if v < 0:
                v = 0
            if v >= n[a]:
                v = n[a] - 1
            c[i, a] = v
    return c


@nb.njit(parallel=True, cache=True)
def _hist(p, ref, isref, ident, use_ident, cell3, start, n, per, wrap_pair, L, lo, cs, offx,
          offy, offz, rmax, dr, nbins, nchunks):
    """``p`` sorted by cell; ``ref`` indices into the sorted points, ``isref`` their mask.

    A pair of two references is counted once, from its lower index, with weight 2."""
    out = np.zeros((nchunks, nbins), dtype=np.int64)
    nref = ref.shape[0]
    r2max = rmax * rmax
    for ch in nb.prange(nchunks):
        a0 = ch * nref // nchunks
        a1 = (ch + 1) * nref // nchunks
        for t in range(a0, a1):
            i = ref[t]
            xi = p[i, 0]
            yi = p[i, 1]
            zi = p[i, 2]
            ci0 = cell3[i, 0]
            ci1 = cell3[i, 1]
            ci2 = cell3[i, 2]
            for ox in offx:
                nx = ox if wrap_pair[0] else ci0 + ox  # all cells once, or offsets
                sx = 0.0
                if wrap_pair[0]:
                    dxm = 0.0
                else:
                    clo = lo[0] + nx * cs[0]
                    dxm = max(0.0, clo - xi, xi - clo - cs[0])
                if wrap_pair[0]:
                    pass
                elif per[0]:
                    if nx < 0:
                        nx += n[0]
                        sx = -L[0]
                    elif nx >= n[0]:
                        nx -= n[0]
                        sx = L[0]
                elif nx < 0 or nx >= n[0]:
                    continue
                if dxm * dxm >= r2max:
                    continue
                for oy in offy:
                    ny = oy if wrap_pair[1] else ci1 + oy
                    sy = 0.0
                    if wrap_pair[1]:
                        dym = 0.0
                    else:
                        clo = lo[1] + ny * cs[1]
                        dym = max(0.0, clo - yi, yi - clo - cs[1])
                    if wrap_pair[1]:
                        pass
                    elif per[1]:
                        if ny < 0:
                            ny += n[1]
                            sy = -L[1]
                        elif ny >= n[1]:
                            ny -= n[1]
                            sy = L[1]
                    elif ny < 0 or ny >= n[1]:
                        continue
                    dxy = dxm * dxm + dym * dym
                    if dxy >= r2max:
                        continue
                    for oz in offz:
                        nz = ci2 + oz
                        if nz < 0 or nz >= n[2]:
                            continue
                        clo = lo[2] + nz * cs[2]
                        dzm = max(0.0, clo - zi, zi - clo - cs[2])
                        if dxy + dzm * dzm >= r2max:
                            continue
                        c = (nx * n[1] + ny) * n[2] + nz
                        xs = xi - sx
                        ys = yi - sy
                        for j in range(start[c], start[c + 1]):
                            if isref[j] and j <= i:
                                continue
                            dx = p[j, 0] - xs
                            dy = p[j, 1] - ys
                            dz = p[j, 2] - zi
                            if wrap_pair[0]:
                                dx -= L[0] * math.floor(dx / L[0] + 0.5)
                            if wrap_pair[1]:
                                dy -= L[1] * math.floor(dy / L[1] + 0.5)
                            r2 = dx * dx + dy * dy + dz * dz
                            if r2 < r2max:
                                if use_ident and ident[j] == ident[i]:
                                    continue
                                b = int(math.sqrt(r2) / dr)
                                if b < nbins:
                                    out[ch, b] += 2 if isref[j] else 1
    return out.sum(axis=0)


@nb.njit(parallel=True, cache=True)
def _pairs(p, cell3, start, n, per, wrap_pair, L, lo, cs, offx, offy, offz, rmax, nchunks,
           fill, base, I, J, D):
    """Pairs ``i < j`` (sorted indices) within ``rmax``: counts per point (``fill`` False) or
    written at ``base[i]`` into ``I, J, D`` (``fill`` True)."""
    nref = p.shape[0]
    cnt = np.zeros(nref, dtype=np.int64)
    r2max = rmax * rmax
    for ch in nb.prange(nchunks):
        a0 = ch * nref // nchunks
        a1 = (ch + 1) * nref // nchunks
        for t in range(a0, a1):
            i = t
            w = base[i] if fill else 0
            xi = p[i, 0]
            yi = p[i, 1]
            zi = p[i, 2]
            ci0 = cell3[i, 0]
            ci1 = cell3[i, 1]
            ci2 = cell3[i, 2]
            for ox in offx:
                nx = ox if wrap_pair[0] else ci0 + ox  # all cells once, or offsets
                sx = 0.0
                if wrap_pair[0]:
                    dxm = 0.0
                else:
                    clo = lo[0] + nx * cs[0]
                    dxm = max(0.0, clo - xi, xi - clo - cs[0])
                if wrap_pair[0]:
                    pass
                elif per[0]:
                    if nx < 0:
                        nx += n[0]
                        sx = -L[0]
                    elif nx >= n[0]:
                        nx -= n[0]
                        sx = L[0]
                elif nx < 0 or nx >= n[0]:
                    continue
                if dxm * dxm >= r2max:
                    continue
                for oy in offy:
                    ny = oy if wrap_pair[1] else ci1 + oy
                    sy = 0.0
                    if wrap_pair[1]:
                        dym = 0.0
                    else:
                        clo = lo[1] + ny * cs[1]
                        dym = max(0.0, clo - yi, yi - clo - cs[1])
                    if wrap_pair[1]:
                        pass
                    elif per[1]:
                        if ny < 0:
                            ny += n[1]
                            sy = -L[1]
                        elif ny >= n[1]:
                            ny -= n[1]
                            sy = L[1]
                    elif ny < 0 or ny >= n[1]:
                        continue
                    dxy = dxm * dxm + dym * dym
                    if dxy >= r2max:
                        continue
                    for oz in offz:
                        nz = ci2 + oz
                        if nz < 0 or nz >= n[2]:
                            continue
                        clo = lo[2] + nz * cs[2]
                        dzm = max(0.0, clo - zi, zi - clo - cs[2])
                        if dxy + dzm * dzm >= r2max:
                            continue
                        c = (nx * n[1] + ny) * n[2] + nz
                        xs = xi - sx
                        ys = yi - sy
                        for j in range(max(start[c], i + 1), start[c + 1]):
                            dx = p[j, 0] - xs
                            dy = p[j, 1] - ys
                            dz = p[j, 2] - zi
                            if wrap_pair[0]:
                                dx -= L[0] * math.floor(dx / L[0] + 0.5)
                            if wrap_pair[1]:
                                dy -= L[1] * math.floor(dy / L[1] + 0.5)
                            r2 = dx * dx + dy * dy + dz * dz
                            if r2 < r2max:
                                if fill:
                                    I[w] = i
                                    J[w] = j
                                    D[w] = math.sqrt(r2)
                                    w += 1
                                else:
                                    cnt[i] += 1
    return cnt


def build_cells(points, rmax, box=(0.0, 0.0), periodic=(False, False), cells_per_rmax=2):
    """Cell list of points for neighbour searches up to ``rmax`` (see :func:`pair_histogram`).

    Returns ``(sorted points, order, inverse order, cell of each sorted point, cell start
    offsets, cells per axis, periodic (3,), wrap_pair (3,), L (3,), lo (3,), cell size (3,),
    cell offsets per axis)``.
    """
    rmax = float(rmax)
    p = np.ascontiguousarray(points, dtype=np.float64)
    per = np.array([bool(periodic[0]), bool(periodic[1]), False])
    L = np.array([float(box[0]), float(box[1]), 0.0])
    k = max(1, int(cells_per_rmax))
    cs_target = rmax / k
    lo = p.min(axis=0)
    hi = p.max(axis=0)
    n = np.empty(3, dtype=np.int64)
    cs = np.empty(3)
    offs = []
    for a in range(3):
        if per[a]:
            if not rmax < 0.5 * L[a]:
                raise ValueError(f"r_max {rmax} must be below half the period {L[a]}")
            lo[a] = 0.0
            n[a] = max(1, int(np.floor(L[a] / cs_target)))
            cs[a] = L[a] / n[a]
            kk = int(np.ceil(rmax / cs[a]))
            offs.append(np.arange(-kk, kk + 1) if n[a] >= 2 * kk + 1 else np.arange(n[a]))
        else:
            ext = max(hi[a] - lo[a], 1e-12)
            n[a] = max(1, min(int(np.floor(ext / cs_target)), 1 << 20))
            cs[a] = max(ext / n[a], cs_target) * (1 + 1e-12)
            kk = int(np.ceil(rmax / cs[a]))
            offs.append(np.arange(-kk, kk + 1))
    # sparse beds (or far outliers): cap the number of cells at ~8 per point, coarsening the
    # open axes (periodic axes keep their cells)
    cap = max(8 * p.shape[0], 4096)
    while int(n.prod()) > cap and any(n[a] > 1 and not per[a] for a in range(3)):
        for a in range(3):
            if not per[a] and n[a] > 1:
                ext = max(hi[a] - lo[a], 1e-12)
                n[a] = max(1, n[a] // 2)
                cs[a] = max(ext / n[a], cs_target) * (1 + 1e-12)
                kk = int(np.ceil(rmax / cs[a]))
                offs[a] = np.arange(-kk, kk + 1)
    wrap_pair = np.array([per[a] and offs[a].size == n[a] and n[a] < 2 * int(np.ceil(
        rmax / cs[a])) + 1 for a in range(3)])
    cell3 = _cell_index(p, lo, cs, n)
    flat = (cell3[:, 0] * n[1] + cell3[:, 1]) * n[2] + cell3[:, 2]
    order = np.argsort(flat, kind="stable").astype(np.int64)
    inv = np.empty_like(order)
    inv[order] = np.arange(order.size)
    start = np.zeros(int(n.prod()) + 1, dtype=np.int64)
    np.cumsum(np.bincount(flat, minlength=int(n.prod())), out=start[1:])
    ps = np.ascontiguousarray(p[order])
    c3 = np.ascontiguousarray(cell3[order])
    return ps, order, inv, c3, start, n, per, wrap_pair, L, lo, cs, offs


def pair_histogram(points, ref, edges, box=(0.0, 0.0), periodic=(False, False), ident=None,
                   cells_per_rmax=2):
    """Counts of pairs (reference i, any j != i) per distance bin.

    Parameters
    ----------
    points : (M, 3) float
        All points, wrapped into ``[0, L)`` on periodic axes.
    ref : (R,) int
        Indices of the reference points.
    edges : (B+1,) float
        Equally spaced bin edges starting at 0.
    box : (2,) float
        Periods ``Lx, Ly`` (used on periodic axes).
    periodic : (2,) bool
    ident : (M,) int, optional
        Pairs with ``ident[i] == ident[j]`` are excluded (e.g. the body id).
    cells_per_rmax : int
        Cells per ``r_max`` along each axis (2 by default).

    Returns
    -------
    (B,) float64 pair counts.
    """
    edges = np.asarray(edges, dtype=np.float64)
    dr = float(edges[1] - edges[0])
    nbins = edges.size - 1
    if abs(edges[0]) > 0 or not np.allclose(np.diff(edges), dr, rtol=1e-9, atol=0):
        raise ValueError("pair_histogram needs equal bins starting at 0")
    rmax = float(edges[-1])
    cl = build_cells(points, rmax, box, periodic, cells_per_rmax)
    ps, order, inv, c3, start, n, per, wrap_pair, L, lo, cs, offs = cl
    refs = np.unique(inv[np.asarray(ref, dtype=np.int64)])  # sorted by cell: locality
    isref = np.zeros(ps.shape[0], dtype=np.bool_)
    isref[refs] = True
    use_ident = ident is not None
    idt = np.ascontiguousarray(np.asarray(ident)[order] if use_ident else np.zeros(1),
                               dtype=np.int64)
    nchunks = max(1, min(8 * nb.get_num_threads(), refs.size))
    h = _hist(ps, refs, isref, idt, use_ident, c3, start, n, per, wrap_pair, L, lo, cs, offs[0],
              offs[1], offs[2], rmax, dr, nbins, nchunks)
    return h.astype(np.float64)


def pairs_within_cells(points, rmax, box=(0.0, 0.0), periodic=(False, False)):
    """All pairs ``i < j`` closer than ``rmax`` (minimum image on periodic axes), by a parallel
    numba cell list; same result as :func:`validation.lib.neighbors.pairs_within`.

    Returns
    -------
    pairs : (K, 2) int64, ``i < j`` original indices (in no particular order)
    dist : (K,) float64
    """
    cl = build_cells(points, rmax, box, periodic, cells_per_rmax=1)
    ps, order, inv, c3, start, n, per, wrap_pair, L, lo, cs, offs = cl
    nchunks = max(1, min(8 * nb.get_num_threads(), ps.shape[0]))
    dummy_i = np.zeros(0, dtype=np.int64)
    dummy_d = np.zeros(0)
    cnt = _pairs(ps, c3, start, n, per, wrap_pair, L, lo, cs, offs[0], offs[1], offs[2],
                 float(rmax), nchunks, False, dummy_i, dummy_i, dummy_i, dummy_d)
    base = np.zeros(cnt.size + 1, dtype=np.int64)
    np.cumsum(cnt, out=base[1:])
    K = int(base[-1])
    I = np.empty(K, dtype=np.int64)
    J = np.empty(K, dtype=np.int64)
    D = np.empty(K)
    _pairs(ps, c3, start, n, per, wrap_pair, L, lo, cs, offs[0], offs[1], offs[2], float(rmax),
           nchunks, True, base, I, J, D)
    a = order[I]
    b = order[J]
    pairs = np.empty((K, 2), dtype=np.int64)
    np.minimum(a, b, out=pairs[:, 0])
    np.maximum(a, b, out=pairs[:, 1])
    return pairs, D
