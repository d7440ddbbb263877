"""Union volume of overlapping spheres of one body, inside bins.

The solid volume of a body ``U = ∪_i s_i`` inside a region ``R`` is decomposed by the
*first-owner rule* (spheres in their stored order)::

    |U ∩ R| = Σ_i |s_i ∩ R|  -  Σ_i |s_i ∩ R ∩ ∪_{j<i} s_j| .

The first sum is exact (:mod:`validation.lib.geometry`). The correction term of sphere ``i``:

* is zero when it overlaps no earlier sphere of its body (every sphere of a sphere bed);
* is the exact lens volume when it overlaps exactly one earlier sphere and the lens lies in
  one bin; when the lens spans several bins the total stays exact and randomised QMC only
  splits it among the bins;
* when it overlaps several earlier spheres and lies in one bin: the sum of the exact lenses
  minus a QMC estimate of the multiple-overlap excess ``∫ (m - 1)_+`` (``m`` = number of
  earlier spheres containing the point), a control variate;
* otherwise a randomised QMC estimate.

QMC: ``n`` scrambled-Sobol points in ``s_i`` (radius from the first coordinate, direction from
the other two), randomised per sphere by a seeded Cranley–Patterson shift of the radial
coordinate and a uniform random rotation of the directions, so that every point is uniform in
the ball and the estimates of different spheres are independent (hence unbiased). The stated
error is the plain Monte Carlo standard deviation (binomial ``V_i sqrt(p(1-p)/n)``, or that
of the sampled excess) per sphere and bin, summed in quadrature over spheres; randomised QMC
is in practice more accurate (checked against brute-force sampling in the tests), and per-bin
variances summed over groups of bins over-state the error again (the multinomial
covariances are negative).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from scipy.spatial import cKDTree

__all__ = ["overlap_pairs", "OverlapCorrection", "unit_qmc"]


def overlap_pairs(centers, radii, body, rel_tol=1e-12):
    """Earlier same-body overlapping spheres, as CSR.

    Parameters
    ----------
    centers : (M, 3) float
        Sphere centres, *unwrapped relative to their body* (spheres of a body together).
    radii : (M,) float
    body : (M,) int
    rel_tol : float
        Pairs with ``|c_i - c_j| < (r_i + r_j)(1 - rel_tol)`` overlap.

    Returns
    -------
    offset : (M+1,) int64
        ``earlier[offset[i]:offset[i+1]]`` are the indices ``j < i`` of spheres of the same body
        overlapping sphere ``i``.
    earlier : (P,) int64
    """
    centers = np.asarray(centers, dtype=np.float64)
    M = centers.shape[0]
    offset = np.zeros(M + 1, dtype=np.int64)
    if M < 2:
        return offset, np.zeros(0, dtype=np.int64)
    counts = np.bincount(body)
    multi = counts[body] > 1
    idx = np.flatnonzero(multi)
    if idx.size == 0:
        return offset, np.zeros(0, dtype=np.int64)
    tree = cKDTree(centers[idx])
    pairs = tree.query_pairs(2.0 * float(radii[idx].max()), output_type="ndarray")
    if pairs.size == 0:
        return offset, np.zeros(0, dtype=np.int64)
    a = idx[pairs[:, 0]]
    b = idx[pairs[:, 1]]
    keep = body[a] == body[b]
    a, b = a[keep], b[keep]
    d = np.linalg.norm(centers[a] - centers[b], axis=1)
    keep = d < (radii[a] + radii[b]) * (1.0 - rel_tol)
    a, b = a[keep], b[keep]
    hi = np.maximum(a, b)
    lo = np.minimum(a, b)
    order = np.lexsort((lo, hi))
    hi, lo = hi[order], lo[order]
    offset[1:] = np.cumsum(np.bincount(hi, minlength=M))
    return offset, lo.astype(np.int64)


def unit_qmc(n, seed=0):
    """``n`` scrambled Sobol points in the unit cube, shape (n, 3) (n rounded up to 2^k)."""
    from scipy.stats import qmc

    m = max(4, int(math.ceil(math.log2(max(int(n), 16)))))
    return qmc.Sobol(d=3, scramble=True, seed=seed).random_base2(m)


@nb.njit(cache=True)
def _splitmix(x):
    x = (x + np.uint64(0x9E3779B97F4A7C15)) & np.uint64(0xFFFFFFFFFFFFFFFF)
    z = x
    z = ((z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & np.uint64(0xFFFFFFFFFFFFFFFF)
    z = ((z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & np.uint64(0xFFFFFFFFFFFFFFFF)
    return z ^ (z >> np.uint64(31)), x


@nb.njit(cache=True)
def _lens(r1, r2, d):
    if d >= r1 + r2:
        return 0.0
    if d <= abs(r1 - r2):
        m = min(r1, r2)
        return 4.0 / 3.0 * math.pi * m * m * m
    return (math.pi * (r1 + r2 - d) ** 2
            * (d * d + 2 * d * r2 - 3 * r2 * r2 + 2 * d * r1 + 6 * r1 * r2 - 3 * r1 * r1)
            / (12.0 * d))


@nb.njit(cache=True)
def _bin_of(mode, lat, p, x, y, z, box, periodic, edges):
    """Bin index of a point or -1. mode 0: z-bins with lateral region; mode 1: radial bins."""
    nb_ = edges.shape[0] - 1
    if periodic[0] and box[0] > 0.0:
        x = x - box[0] * math.floor(x / box[0])
    if periodic[1] and box[1] > 0.0:
        y = y - box[1] * math.floor(y / box[1])
    if mode == 0:
        if lat == 1:
            if x < p[0] or x > p[1] or y < p[2] or y > p[3]:
                return -1
        elif lat == 2:
            if (x - p[0]) ** 2 + (y - p[1]) ** 2 > p[2] * p[2]:
                return -1
        v = z
    else:
        if z < p[2] or z > p[3]:
            return -1
        v = math.sqrt((x - p[0]) ** 2 + (y - p[1]) ** 2)
    if v < edges[0] or v > edges[nb_]:
        return -1
    k = np.searchsorted(edges, v, side="right") - 1
    if k >= nb_:
        k = nb_ - 1
    return k


@nb.njit(cache=True)
def _uniform(state):
    z, state = _splitmix(state)
    return (z >> np.uint64(11)) * (1.0 / 9007199254740992.0), state


@nb.njit(cache=True)
def _one_sphere(i, mode, lat, p, box, periodic, edges, centers, radii, offset, earlier, u0s,
                dirs, seed, lateral_cut_periodic, hits, outr, varr):
    """Correction of one sphere into ``outr``/``varr``; returns 1 if exact, 2 if QMC."""
    nq = u0s.shape[0]
    nb_ = edges.shape[0] - 1
    a = offset[i]
    b = offset[i + 1]
    ci = centers[i]
    ri = radii[i]
    Vi = 4.0 / 3.0 * math.pi * ri * ri * ri
    if b - a == 1 and not lateral_cut_periodic:
        j = earlier[a]
        cj = centers[j]
        rj = radii[j]
        # bounding box of the lens
        lo0 = max(ci[0] - ri, cj[0] - rj)
        hi0 = min(ci[0] + ri, cj[0] + rj)
        lo1 = max(ci[1] - ri, cj[1] - rj)
        hi1 = min(ci[1] + ri, cj[1] + rj)
        lo2 = max(ci[2] - ri, cj[2] - rj)
        hi2 = min(ci[2] + ri, cj[2] + rj)
        single = -1
        if mode == 0:
            # (a convex lateral region not cut across a periodic axis: corners suffice)
            k0 = _bin_of(0, lat, p, lo0, lo1, lo2, box, periodic, edges)
            ok = k0 >= 0
            if ok:
                for (xx, yy, zz) in ((hi0, lo1, lo2), (lo0, hi1, lo2), (hi0, hi1, lo2),
                                     (lo0, lo1, hi2), (hi0, lo1, hi2), (lo0, hi1, hi2),
                                     (hi0, hi1, hi2)):
                    if _bin_of(0, lat, p, xx, yy, zz, box, periodic, edges) != k0:
                        ok = False
                        break
            if ok:
                single = k0
        else:
            if lo2 >= p[2] and hi2 <= p[3]:
                # radial range of the bbox about the axis
                dx = max(p[0] - hi0, 0.0, lo0 - p[0])
                dy = max(p[1] - hi1, 0.0, lo1 - p[1])
                dmin = math.sqrt(dx * dx + dy * dy)
                fx = max(abs(lo0 - p[0]), abs(hi0 - p[0]))
                fy = max(abs(lo1 - p[1]), abs(hi1 - p[1]))
                dmax = math.sqrt(fx * fx + fy * fy)
                if dmin >= edges[0] and dmax <= edges[nb_]:
                    k0 = np.searchsorted(edges, dmin, side="right") - 1
                    k1 = np.searchsorted(edges, dmax, side="right") - 1
                    if k1 >= nb_:
                        k1 = nb_ - 1
                    if k0 == k1 and k0 >= 0:
                        single = k0
        if single >= 0:
            d = math.sqrt((ci[0] - cj[0]) ** 2 + (ci[1] - cj[1]) ** 2
                          + (ci[2] - cj[2]) ** 2)
            outr[single] -= _lens(ri, rj, d)
            return 1
    # does the whole sphere lie in one bin? then only the multi-overlap excess needs QMC
    whole = -1
    if not lateral_cut_periodic:
        if mode == 0:
            k0 = _bin_of(0, lat, p, ci[0] - ri, ci[1] - ri, ci[2] - ri, box, periodic, edges)
            ok = k0 >= 0
            if ok:
                for (xx, yy, zz) in ((1.0, -1.0, -1.0), (-1.0, 1.0, -1.0), (1.0, 1.0, -1.0),
                                     (-1.0, -1.0, 1.0), (1.0, -1.0, 1.0), (-1.0, 1.0, 1.0),
                                     (1.0, 1.0, 1.0)):
                    if _bin_of(0, lat, p, ci[0] + xx * ri, ci[1] + yy * ri, ci[2] + zz * ri,
                               box, periodic, edges) != k0:
                        ok = False
                        break
            if ok:
                whole = k0
        elif ci[2] - ri >= p[2] and ci[2] + ri <= p[3]:
            D = math.sqrt((ci[0] - p[0]) ** 2 + (ci[1] - p[1]) ** 2)
            if D - ri >= edges[0] and D + ri <= edges[nb_]:
                k0 = np.searchsorted(edges, max(D - ri, 0.0), side="right") - 1
                k1 = np.searchsorted(edges, D + ri, side="right") - 1
                if k1 >= nb_:
                    k1 = nb_ - 1
                if k0 == k1 and k0 >= 0:
                    whole = k0
    # randomised QMC in sphere i
    st = np.uint64(seed) * np.uint64(1000003) + np.uint64(i)
    sh, st = _uniform(st)
    v1, st = _uniform(st)
    v2, st = _uniform(st)
    v3, st = _uniform(st)
    # uniform random rotation (Shoemake)
    qa = math.sqrt(1.0 - v1)
    qb = math.sqrt(v1)
    qx = qa * math.sin(2.0 * math.pi * v2)
    qy = qa * math.cos(2.0 * math.pi * v2)
    qz = qb * math.sin(2.0 * math.pi * v3)
    qw = qb * math.cos(2.0 * math.pi * v3)
    R00 = 1 - 2 * (qy * qy + qz * qz)
    R01 = 2 * (qx * qy - qz * qw)
    R02 = 2 * (qx * qz + qy * qw)
    R10 = 2 * (qx * qy + qz * qw)
    R11 = 1 - 2 * (qx * qx + qz * qz)
    R12 = 2 * (qy * qz - qx * qw)
    R20 = 2 * (qx * qz - qy * qw)
    R21 = 2 * (qy * qz + qx * qw)
    R22 = 1 - 2 * (qx * qx + qy * qy)
    if whole >= 0:
        # |s_i ∩ ∪ s_j| = Σ_j |s_i ∩ s_j| (exact lenses) - ∫_{s_i} (m - 1)_+ , m = number of
        # earlier spheres containing the point: QMC only for the multiple-overlap excess
        lsum = 0.0
        for t in range(a, b):
            j = earlier[t]
            cj = centers[j]
            d = math.sqrt((ci[0] - cj[0]) ** 2 + (ci[1] - cj[1]) ** 2 + (ci[2] - cj[2]) ** 2)
            lsum += _lens(ri, radii[j], d)
        e1 = 0.0
        e2 = 0.0
        for q in range(nq):
            u = u0s[q] + sh
            if u >= 1.0:
                u -= 1.0
            rr = ri * np.cbrt(u)
            d0 = dirs[q, 0]
            d1 = dirs[q, 1]
            d2 = dirs[q, 2]
            x = ci[0] + rr * (R00 * d0 + R01 * d1 + R02 * d2)
            y = ci[1] + rr * (R10 * d0 + R11 * d1 + R12 * d2)
            z = ci[2] + rr * (R20 * d0 + R21 * d1 + R22 * d2)
            m = 0
            for t in range(a, b):
                j = earlier[t]
                cj = centers[j]
                if (x - cj[0]) ** 2 + (y - cj[1]) ** 2 + (z - cj[2]) ** 2 < radii[j] ** 2:
                    m += 1
            if m > 1:
                e1 += m - 1
                e2 += (m - 1) * (m - 1)
        mean = e1 / nq
        outr[whole] -= lsum - Vi * mean
        varr[whole] += Vi * Vi * max(e2 / nq - mean * mean, 0.0) / nq
        return 2
    hits[:] = 0
    n_in = 0
    for q in range(nq):
        u = u0s[q] + sh
        if u >= 1.0:
            u -= 1.0
        rr = ri * np.cbrt(u)
        d0 = dirs[q, 0]
        d1 = dirs[q, 1]
        d2 = dirs[q, 2]
        x = ci[0] + rr * (R00 * d0 + R01 * d1 + R02 * d2)
        y = ci[1] + rr * (R10 * d0 + R11 * d1 + R12 * d2)
        z = ci[2] + rr * (R20 * d0 + R21 * d1 + R22 * d2)
        inside = False
        for t in range(a, b):
            j = earlier[t]
            cj = centers[j]
            if (x - cj[0]) ** 2 + (y - cj[1]) ** 2 + (z - cj[2]) ** 2 < radii[j] ** 2:
                inside = True
                break
        if not inside:
            continue
        n_in += 1
        k = _bin_of(mode, lat, p, x, y, z, box, periodic, edges)
        if k >= 0:
            hits[k] += 1
    if b - a == 1 and n_in > 0:
        # one earlier sphere: the lens volume is exact, QMC only splits it among bins
        j = earlier[a]
        cj = centers[j]
        d = math.sqrt((ci[0] - cj[0]) ** 2 + (ci[1] - cj[1]) ** 2 + (ci[2] - cj[2]) ** 2)
        L = _lens(ri, radii[j], d)
        for k in range(nb_):
            if hits[k] > 0:
                pk = hits[k] / n_in
                outr[k] -= L * pk
                varr[k] += L * L * pk * (1.0 - pk) / n_in
        return 2
    for k in range(nb_):
        if hits[k] > 0:
            pk = hits[k] / nq
            outr[k] -= Vi * pk
            varr[k] += Vi * Vi * pk * (1.0 - pk) / nq
    return 2


@nb.njit(parallel=True, cache=True)
def _correction(mode, lat, p, box, periodic, edges, centers, radii, offset, earlier, todo,
                u0s, dirs, seed, nchunks, out, var):
    """Overlap correction for the spheres ``todo`` (those with earlier overlaps).

    QMC points: radial coordinates ``u0s`` (nq,) and unit directions ``dirs`` (nq, 3) of a
    scrambled Sobol set; per sphere a seeded Cranley–Patterson shift of ``u0`` and a uniform
    random rotation of the directions make each point uniform in the ball, independently
    between spheres.
    """
    nb_ = edges.shape[0] - 1
    nt = todo.shape[0]
    lateral_cut_periodic = False
    if mode == 0 and lat == 1:
        if periodic[0] and (p[0] > -1e299 or p[1] < 1e299):
            lateral_cut_periodic = True
        if periodic[1] and (p[2] > -1e299 or p[3] < 1e299):
            lateral_cut_periodic = True
    if mode == 0 and lat == 2 and (periodic[0] or periodic[1]):
        lateral_cut_periodic = True
    outc = np.zeros((nchunks, nb_))
    varc = np.zeros((nchunks, nb_))
    cnt = np.zeros((nchunks, 2), dtype=np.int64)
    for ch in nb.prange(nchunks):
        hits = np.zeros(nb_, dtype=np.int64)
        for tt in range(ch * nt // nchunks, (ch + 1) * nt // nchunks):
            how = _one_sphere(todo[tt], mode, lat, p, box, periodic, edges, centers, radii,
                              offset, earlier, u0s, dirs, seed, lateral_cut_periodic, hits,
                              outc[ch], varc[ch])
            cnt[ch, how - 1] += 1
    for ch in range(nchunks):
        for k in range(nb_):
            out[k] += outc[ch, k]
            var[k] += varc[ch, k]
    return cnt[:, 0].sum(), cnt[:, 1].sum()


class OverlapCorrection:
    """Correction ``-Σ_i |s_i ∩ bin ∩ ∪_{j<i} s_j|`` per bin for overlapping body spheres.

    Parameters
    ----------
    centers : (M, 3) float
        Sphere centres unwrapped relative to their bodies.
    radii : (M,) float
    body : (M,) int
    box : (2,) float
        ``[Lx, Ly]``, used to wrap QMC points on periodic axes.
    periodic : (2,) bool
    n_qmc : int
        QMC points per sphere (rounded up to a power of two).
    seed : int
    """

    def __init__(self, centers, radii, body, box, periodic, n_qmc=1024, seed=0):
        if int(n_qmc) < 16:
            raise ValueError(f"n_qmc must be at least 16, got {n_qmc}")
        self.centers = np.ascontiguousarray(centers, dtype=np.float64)
        self.radii = np.ascontiguousarray(radii, dtype=np.float64)
        self.body = np.ascontiguousarray(body, dtype=np.int64)
        self.box = np.asarray(box, dtype=np.float64)
        self.periodic = np.asarray(periodic, dtype=np.bool_)
        self.offset, self.earlier = overlap_pairs(self.centers, self.radii, self.body)
        self.seed = int(seed)
        pts = unit_qmc(n_qmc, seed=self.seed)
        ct = 2.0 * pts[:, 1] - 1.0
        st = np.sqrt(np.maximum(0.0, 1.0 - ct * ct))
        ph = 2.0 * np.pi * pts[:, 2]
        self.u0 = np.ascontiguousarray(pts[:, 0])
        self.dirs = np.ascontiguousarray(np.stack([st * np.cos(ph), st * np.sin(ph), ct], 1))
        self.n_exact = 0
        self.n_qmc = 0

    @property
    def any(self):
        """True when some sphere overlaps an earlier sphere of its body."""
        return self.earlier.size > 0

    def zbins(self, edges, lateral=None):
        """Correction per z-bin; ``lateral`` is None, ``("rect", x0, x1, y0, y1)`` or
        ``("disk", cx, cy, R)``. Returns ``(delta (B,), variance (B,))`` (length³, length⁶)."""
        edges = np.ascontiguousarray(edges, dtype=np.float64)
        if lateral is None:
            lat, p = 0, np.zeros(4)
        elif lateral[0] == "rect":
            lat, p = 1, np.clip(np.asarray(lateral[1:], dtype=np.float64), -1e300, 1e300)
        elif lateral[0] == "disk":
            lat, p = 2, np.array([lateral[1], lateral[2], lateral[3], 0.0], dtype=np.float64)
        else:
            raise ValueError(f"unknown lateral region {lateral[0]!r}")
        return self._run(0, lat, p, edges)

    def rbins(self, redges, z0, z1, axis):
        """Correction per radial bin about the vertical line through ``axis`` within
        ``z0 <= z <= z1``. Returns ``(delta, variance)``."""
        p = np.array([axis[0], axis[1], z0, z1], dtype=np.float64)
        return self._run(1, 0, p, np.ascontiguousarray(redges, dtype=np.float64))

    def _run(self, mode, lat, p, edges):
        out = np.zeros(edges.size - 1)
        var = np.zeros(edges.size - 1)
        if not self.any:
            return out, var
        todo = np.flatnonzero(np.diff(self.offset) > 0).astype(np.int64)
        nchunks = max(1, min(8 * nb.get_num_threads(), todo.size))
        ne, nq = _correction(mode, lat, p, self.box, self.periodic, edges, self.centers,
                             self.radii, self.offset, self.earlier, todo, self.u0, self.dirs,
                             self.seed, nchunks, out, var)
        self.n_exact, self.n_qmc = int(ne), int(nq)
        return out, var
