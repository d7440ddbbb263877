"""Union volume of overlapping spheres of one body, inside bins.

The solid volume of a body ``U = ∪_i s_i`` inside a region ``R`` is decomposed by the
*first-owner rule* (spheres in their stored order)::

    |U ∩ R| = Σ_i |s_i ∩ R|  -  Σ_i |s_i ∩ R ∩ ∪_{j<i} s_j| .

The first sum is exact (:mod:`validation.lib.geometry`). The correction term is zero for a
sphere that overlaps no earlier sphere of its body (every sphere of a sphere bed), exact (lens
volume, closed form) when the sphere overlaps exactly one earlier sphere and the lens lies in a
single bin, exact in total and split among bins by randomised quasi-Monte Carlo when it
overlaps exactly one earlier sphere whose lens spans several bins, and otherwise estimated by
randomised quasi-Monte Carlo: ``n`` scrambled-Sobol points
uniform in ``s_i``, shifted per sphere by a seeded Cranley–Patterson rotation so that the
estimates of different spheres are independent. The stated error is the binomial standard
deviation ``V_i sqrt(p(1-p)/n)`` per sphere and bin, summed in quadrature; this is an upper
bound for randomised QMC (its true error is smaller) and the per-bin variances are summed for
groups of bins, which over-states the error again (the multinomial covariances are negative).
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
def _correction(mode, lat, p, box, periodic, edges, centers, radii, body, offset, earlier,
                pts, seed, out, var):
    M = centers.shape[0]
    nq = pts.shape[0]
    nb_ = edges.shape[0] - 1
    hits = np.zeros(nb_, dtype=np.int64)
    n_exact = 0
    n_qmc = 0
    lateral_cut_periodic = False
    if mode == 0 and lat == 1:
        if periodic[0] and (p[0] > -1e299 or p[1] < 1e299):
            lateral_cut_periodic = True
        if periodic[1] and (p[2] > -1e299 or p[3] < 1e299):
            lateral_cut_periodic = True
    if mode == 0 and lat == 2 and (periodic[0] or periodic[1]):
        lateral_cut_periodic = True
    for i in range(M):
        a = offset[i]
        b = offset[i + 1]
        if b == a:
            continue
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
                d = math.sqrt((ci[0] - cj[0]) ** 2 + (ci[1] - cj[1]) ** 2 + (ci[2] - cj[2]) ** 2)
                out[single] -= _lens(ri, rj, d)
                n_exact += 1
                continue
        # randomised QMC in sphere i
        n_qmc += 1
        s0, st = _splitmix(np.uint64(seed) * np.uint64(1000003) + np.uint64(i))
        s1, st = _splitmix(st)
        s2, st = _splitmix(st)
        sh0 = (s0 >> np.uint64(11)) * (1.0 / 9007199254740992.0)
        sh1 = (s1 >> np.uint64(11)) * (1.0 / 9007199254740992.0)
        sh2 = (s2 >> np.uint64(11)) * (1.0 / 9007199254740992.0)
        hits[:] = 0
        n_in = 0
        for q in range(nq):
            u0 = pts[q, 0] + sh0
            u0 -= math.floor(u0)
            u1 = pts[q, 1] + sh1
            u1 -= math.floor(u1)
            u2 = pts[q, 2] + sh2
            u2 -= math.floor(u2)
            rr = ri * u0 ** (1.0 / 3.0)
            ct = 2.0 * u1 - 1.0
            stt = math.sqrt(max(0.0, 1.0 - ct * ct))
            ph = 2.0 * math.pi * u2
            x = ci[0] + rr * stt * math.cos(ph)
            y = ci[1] + rr * stt * math.sin(ph)
            z = ci[2] + rr * ct
            inside = False
            for t in range(a, b):
                j = earlier[t]
                cj = centers[j]
                if (x - cj[0]) ** 2 + (y - cj[1]) ** 2 + (z - cj[2]) ** 2 < radii[j] * radii[j]:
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
                    out[k] -= L * pk
                    var[k] += L * L * pk * (1.0 - pk) / n_in
            continue
        for k in range(nb_):
            if hits[k] > 0:
                pk = hits[k] / nq
                out[k] -= Vi * pk
                var[k] += Vi * Vi * pk * (1.0 - pk) / nq
    return n_exact, n_qmc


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

    def __init__(self, centers, radii, body, box, periodic, n_qmc=2048, seed=0):
        if int(n_qmc) < 16:
            raise ValueError(f"n_qmc must be at least 16, got {n_qmc}")
        self.centers = np.ascontiguousarray(centers, dtype=np.float64)
        self.radii = np.ascontiguousarray(radii, dtype=np.float64)
        self.body = np.ascontiguousarray(body, dtype=np.int64)
        self.box = np.asarray(box, dtype=np.float64)
        self.periodic = np.asarray(periodic, dtype=np.bool_)
        self.offset, self.earlier = overlap_pairs(self.centers, self.radii, self.body)
        self.seed = int(seed)
        self.pts = unit_qmc(n_qmc, seed=self.seed)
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
        ne, nq = _correction(mode, lat, p, self.box, self.periodic, edges, self.centers,
                             self.radii, self.body, self.offset, self.earlier, self.pts,
                             self.seed, out, var)
        self.n_exact, self.n_qmc = int(ne), int(nq)
        return out, var
