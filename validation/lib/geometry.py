"""Exact volumes of spheres cut by slabs, boxes and cylinders.

Every function here works on flat float64 arrays and returns volumes in the cube of the
input length unit. Three levels of exactness are used, all of them exact to round-off or
to a quadrature error far below round-off of the sums they enter (checked in the tests):

* sphere ∩ z-slab: closed form (difference of two spherical caps);
* sphere ∩ (rectangle × z-slab) and sphere ∩ (disk or annulus × z-slab): the integral over
  z of the *exact* cross-section area (disk ∩ rectangle by inclusion–exclusion of closed-form
  disk ∩ quadrant areas; disk ∩ disk by the lens formula), done piecewise between the heights
  where the cross-section changes topology, after the change of variable
  ``z = a + (b - a)(3u² - 2u³)`` which removes the ``(z - z*)^{1/2}`` and ``^{3/2}`` endpoint
  singularities of the integrand, with 48-point Gauss–Legendre on each piece. The relative
  error is below 1e-12 on every configuration in the tests;
* the lens volume of two overlapping spheres: closed form.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = [
    "cap_volume",
    "sphere_below",
    "sphere_slab_volume",
    "lens_volume",
    "zbin_volumes",
    "rect_zbin_volumes",
    "disk_zbin_volumes",
    "annulus_rbin_volumes",
    "disk_rect_area",
    "disk_disk_area",
]

_GL_X, _GL_W = np.polynomial.legendre.leggauss(48)
# map Gauss-Legendre nodes from [-1, 1] to u in [0, 1]; smoothstep change of variable
_U = 0.5 * (_GL_X + 1.0)
_PHI = _U * _U * (3.0 - 2.0 * _U)
_DPHI = 6.0 * _U * (1.0 - _U) * 0.5 * _GL_W  # d phi/du * du-weight (on [0, 1])

BIG = 1e300


# ---------------------------------------------------------------------------
# closed forms
# ---------------------------------------------------------------------------
def cap_volume(r, h):
    """Volume of a spherical cap.

    Parameters
    ----------
    r : array_like
        Sphere radii (length).
    h : array_like
        Cap heights (length), clipped to ``[0, 2r]``.

    Returns
    -------
    numpy.ndarray
        ``π h² (3r - h) / 3`` (length³).
    """
    r = np.asarray(r, dtype=np.float64)
    h = np.clip(np.asarray(h, dtype=np.float64), 0.0, 2.0 * r)
    return np.pi * h * h * (3.0 * r - h) / 3.0


def sphere_below(zc, r, t):
    """Volume of the part of each sphere (centre height ``zc``, radius ``r``) below ``z = t``."""
    zc = np.asarray(zc, dtype=np.float64)
    return cap_volume(r, np.asarray(t, dtype=np.float64) - (zc - r))


def sphere_slab_volume(zc, r, z0, z1):
    """Exact volume of each sphere inside the slab ``z0 <= z <= z1`` (length³), shape of ``zc``."""
    if not z1 >= z0:
        raise ValueError(f"slab needs z1 >= z0, got z0={z0}, z1={z1}")
    return sphere_below(zc, r, z1) - sphere_below(zc, r, z0)


def lens_volume(r1, r2, d):
    """Exact volume of the intersection of two spheres (radii ``r1, r2``, centre distance ``d``)."""
    r1 = np.asarray(r1, dtype=np.float64)
    r2 = np.asarray(r2, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64)
    out = np.zeros(np.broadcast(r1, r2, d).shape)
    r1b, r2b, db = np.broadcast_arrays(r1, r2, d)
    rmin = np.minimum(r1b, r2b)
    inside = db <= np.abs(r1b - r2b)
    out[inside] = 4.0 / 3.0 * np.pi * rmin[inside] ** 3
    part = (~inside) & (db < r1b + r2b)
    a, b, dd = r1b[part], r2b[part], db[part]
    out[part] = (np.pi * (a + b - dd) ** 2
                 * (dd * dd + 2 * dd * b - 3 * b * b + 2 * dd * a + 6 * a * b - 3 * a * a)
                 / (12.0 * dd))
    return out if out.shape else float(out)


# ---------------------------------------------------------------------------
# numba kernels
# ---------------------------------------------------------------------------
@nb.njit(cache=True)
def _below(zc, r, t):
    h = t - (zc - r)
    if h <= 0.0:
        return 0.0
    if h >= 2.0 * r:
        return 4.0 / 3.0 * math.pi * r * r * r
    return math.pi * h * h * (3.0 * r - h) / 3.0


@nb.njit(cache=True)
def zbin_volumes(zc, r, w, edges, out):
    """Accumulate ``w_i · |sphere_i ∩ (z-bin k)|`` into ``out[k]`` (exact caps).

    ``edges`` (B+1,) increasing; ``out`` (B,) float64 is added to. Spheres outside the edges
    contribute nothing.
    """
    nb_ = edges.shape[0] - 1
    for i in range(zc.shape[0]):
        lo = zc[i] - r[i]
        hi = zc[i] + r[i]
        if hi <= edges[0] or lo >= edges[nb_]:
            continue
        k0 = np.searchsorted(edges, lo, side="right") - 1
        if k0 < 0:
            k0 = 0
        prev = _below(zc[i], r[i], edges[k0])
        for k in range(k0, nb_):
            if edges[k] >= hi:
                break
            cur = _below(zc[i], r[i], edges[k + 1])
            out[k] += w[i] * (cur - prev)
            prev = cur


@nb.njit(cache=True)
def _G(x, rho):
    # antiderivative of sqrt(rho^2 - x^2) on [-rho, rho]
    if x <= -rho:
        return -0.25 * math.pi * rho * rho
    if x >= rho:
        return 0.25 * math.pi * rho * rho
    s = math.sqrt(max(rho * rho - x * x, 0.0))
    return 0.5 * (x * s + rho * rho * math.asin(x / rho))


@nb.njit(cache=True)
def _quadrant(a, b, rho):
    """Area of {x <= a, y <= b} inside the disk of radius rho centred at the origin."""
    if rho <= 0.0:
        return 0.0
    if a <= -rho or b <= -rho:
        return 0.0
    if a > rho:
        a = rho
    if b >= rho:
        # half-plane x <= a: integral of 2 s
        return 2.0 * (_G(a, rho) - _G(-rho, rho))
    w = math.sqrt(max(rho * rho - b * b, 0.0))
    # pieces: [-rho, -w]: len = 2s if b > 0 else 0 ; [-w, w]: len = b + s ; [w, rho]: same as first
    total = 0.0
    # piece 1
    x1 = min(a, -w)
    if x1 > -rho and b > 0.0:
        total += 2.0 * (_G(x1, rho) - _G(-rho, rho))
    # piece 2
    if a > -w:
        x2 = min(a, w)
        total += b * (x2 + w) + _G(x2, rho) - _G(-w, rho)
    # piece 3
    if a > w and b > 0.0:
        total += 2.0 * (_G(a, rho) - _G(w, rho))
    return total


@nb.njit(cache=True)
def disk_rect_area(xc, yc, rho, x0, x1, y0, y1):
    """Exact area of the disk (centre ``(xc, yc)``, radius ``rho``) inside ``[x0,x1] × [y0,y1]``."""
    if rho <= 0.0:
        return 0.0
    ax0 = x0 - xc
    ax1 = x1 - xc
    by0 = y0 - yc
    by1 = y1 - yc
    return (_quadrant(ax1, by1, rho) - _quadrant(ax0, by1, rho)
            - _quadrant(ax1, by0, rho) + _quadrant(ax0, by0, rho))


@nb.njit(cache=True)
def disk_disk_area(rho, R, D):
    """Exact area of the intersection of two disks (radii ``rho``, ``R``, centre distance ``D``)."""
    if rho <= 0.0 or R <= 0.0:
        return 0.0
    if D >= rho + R:
        return 0.0
    if D <= abs(R - rho):
        m = min(rho, R)
        return math.pi * m * m
    c1 = (D * D + rho * rho - R * R) / (2.0 * D * rho)
    c2 = (D * D + R * R - rho * rho) / (2.0 * D * R)
    c1 = min(1.0, max(-1.0, c1))
    c2 = min(1.0, max(-1.0, c2))
    k = (-D + rho + R) * (D + rho - R) * (D - rho + R) * (D + rho + R)
    return (rho * rho * math.acos(c1) + R * R * math.acos(c2)
            - 0.5 * math.sqrt(max(k, 0.0)))


@nb.njit(cache=True)
def _insert_sorted(buf, n, v):
    buf[n] = v
    j = n
    while j > 0 and buf[j - 1] > buf[j]:
        t = buf[j - 1]
        buf[j - 1] = buf[j]
        buf[j] = t
        j -= 1
    return n + 1


@nb.njit(cache=True)
def _section(kind, xc, yc, rho, p0, p1, p2, p3):
    # kind 0: rectangle [p0,p1]x[p2,p3]; kind 1: disk centre (p0,p1) radius p2;
    # kind 2: annulus centre (p0,p1) radii p2 < p3
    if kind == 0:
        return disk_rect_area(xc, yc, rho, p0, p1, p2, p3)
    D = math.sqrt((xc - p0) ** 2 + (yc - p1) ** 2)
    if kind == 1:
        return disk_disk_area(rho, p2, D)
    return disk_disk_area(rho, p3, D) - disk_disk_area(rho, p2, D)


@nb.njit(cache=True)
def _critical(kind, xc, yc, p0, p1, p2, p3, crit):
    """Distances from the sphere axis at which the cross-section changes topology."""
    n = 0
    if kind == 0:
        dx0 = abs(xc - p0)
        dx1 = abs(xc - p1)
        dy0 = abs(yc - p2)
        dy1 = abs(yc - p3)
        crit[0] = dx0
        crit[1] = dx1
        crit[2] = dy0
        crit[3] = dy1
        crit[4] = math.sqrt(dx0 * dx0 + dy0 * dy0)
        crit[5] = math.sqrt(dx0 * dx0 + dy1 * dy1)
        crit[6] = math.sqrt(dx1 * dx1 + dy0 * dy0)
        crit[7] = math.sqrt(dx1 * dx1 + dy1 * dy1)
        n = 8
    else:
        D = math.sqrt((xc - p0) ** 2 + (yc - p1) ** 2)
        crit[0] = abs(D - p2)
        crit[1] = D + p2
        n = 2
        if kind == 2:
            crit[2] = abs(D - p3)
            crit[3] = D + p3
            n = 4
    return n


@nb.njit(cache=True)
def _integrate_piece(kind, xc, yc, zc, r, a, b, p0, p1, p2, p3, phi, dphi):
    total = 0.0
    L = b - a
    for q in range(phi.shape[0]):
        z = a + L * phi[q]
        rho2 = r * r - (z - zc) * (z - zc)
        if rho2 <= 0.0:
            continue
        total += dphi[q] * _section(kind, xc, yc, math.sqrt(rho2), p0, p1, p2, p3)
    return total * L


@nb.njit(cache=True)
def _sphere_section_volume(kind, xc, yc, zc, r, za, zb, p0, p1, p2, p3, phi, dphi, crit, buf):
    """∫_{za}^{zb} area(section) dz for one sphere, za, zb already clipped to the sphere."""
    nc = _critical(kind, xc, yc, p0, p1, p2, p3, crit)
    n = 0
    n = _insert_sorted(buf, n, za)
    n = _insert_sorted(buf, n, zb)
    if zc > za and zc < zb:
        # the equator: a topology change just above r is a near-singularity at z = zc
        n = _insert_sorted(buf, n, zc)
    for j in range(nc):
        c = crit[j]
        if c < r:
            h = math.sqrt(r * r - c * c)
            for s in (zc - h, zc + h):
                if s > za and s < zb:
                    n = _insert_sorted(buf, n, s)
    total = 0.0
    for j in range(n - 1):
        if buf[j + 1] > buf[j]:
            total += _integrate_piece(kind, xc, yc, zc, r, buf[j], buf[j + 1],
                                      p0, p1, p2, p3, phi, dphi)
    return total


@nb.njit(cache=True)
def _section_zbins(kind, x, y, zc, r, w, edges, p0, p1, p2, p3, phi, dphi, out):
    nb_ = edges.shape[0] - 1
    crit = np.empty(8)
    buf = np.empty(32)
    for i in range(zc.shape[0]):
        lo = zc[i] - r[i]
        hi = zc[i] + r[i]
        if hi <= edges[0] or lo >= edges[nb_]:
            continue
        k0 = np.searchsorted(edges, lo, side="right") - 1
        if k0 < 0:
            k0 = 0
        for k in range(k0, nb_):
            if edges[k] >= hi:
                break
            za = max(edges[k], lo)
            zb = min(edges[k + 1], hi)
            if zb > za:
                out[k] += w[i] * _sphere_section_volume(kind, x[i], y[i], zc[i], r[i], za, zb,
                                                        p0, p1, p2, p3, phi, dphi, crit, buf)


def _f(a):
    return np.ascontiguousarray(a, dtype=np.float64)


def rect_zbin_volumes(centers, radii, weights, edges, rect, out=None):
    """Exact ``Σ_i w_i |sphere_i ∩ ([x0,x1]×[y0,y1]×bin_k)|`` per z-bin.

    Parameters
    ----------
    centers : (M, 3) float
    radii, weights : (M,) float
    edges : (B+1,) float, increasing z-bin edges
    rect : (4,) float, ``[x0, x1, y0, y1]``; infinite bounds allowed
    out : (B,) float, optional, accumulated into

    Returns
    -------
    (B,) float64, volumes (length³)
    """
    edges = _f(edges)
    if out is None:
        out = np.zeros(edges.size - 1)
    c = _f(centers).reshape(-1, 3)
    rect = np.clip(np.asarray(rect, dtype=np.float64), -BIG, BIG)
    _section_zbins(0, _f(c[:, 0]), _f(c[:, 1]), _f(c[:, 2]), _f(radii), _f(weights), edges,
                   rect[0], rect[1], rect[2], rect[3], _PHI, _DPHI, out)
    return out


def disk_zbin_volumes(centers, radii, weights, edges, disk, out=None):
    """Exact volumes of spheres inside the cylinder ``disk = (cx, cy, R)`` per z-bin (see
    :func:`rect_zbin_volumes`)."""
    edges = _f(edges)
    if out is None:
        out = np.zeros(edges.size - 1)
    c = _f(centers).reshape(-1, 3)
    cx, cy, R = (float(v) for v in disk)
    _section_zbins(1, _f(c[:, 0]), _f(c[:, 1]), _f(c[:, 2]), _f(radii), _f(weights), edges,
                   cx, cy, R, 0.0, _PHI, _DPHI, out)
    return out


@nb.njit(cache=True)
def _annulus_rbins(x, y, zc, r, w, z0, z1, cx, cy, redges, phi, dphi, out):
    nb_ = redges.shape[0] - 1
    crit = np.empty(8)
    buf = np.empty(32)
    for i in range(zc.shape[0]):
        za = max(z0, zc[i] - r[i])
        zb = min(z1, zc[i] + r[i])
        if zb <= za:
            continue
        D = math.sqrt((x[i] - cx) ** 2 + (y[i] - cy) ** 2)
        for k in range(nb_):
            if redges[k] >= D + r[i]:
                break
            if redges[k + 1] <= D - r[i]:
                continue
            out[k] += w[i] * _sphere_section_volume(2, x[i], y[i], zc[i], r[i], za, zb,
                                                    cx, cy, redges[k], redges[k + 1],
                                                    phi, dphi, crit, buf)


def annulus_rbin_volumes(centers, radii, weights, redges, z0, z1, axis=(0.0, 0.0), out=None):
    """Exact sphere volumes inside annuli ``redges[k] <= ρ < redges[k+1]`` about the vertical
    line through ``axis`` and inside ``z0 <= z <= z1``; shape (B,) (length³)."""
    redges = _f(redges)
    if out is None:
        out = np.zeros(redges.size - 1)
    c = _f(centers).reshape(-1, 3)
    _annulus_rbins(_f(c[:, 0]), _f(c[:, 1]), _f(c[:, 2]), _f(radii), _f(weights),
                   float(z0), float(z1), float(axis[0]), float(axis[1]), redges, _PHI, _DPHI, out)
    return out
