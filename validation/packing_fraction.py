"""Packing fraction: bulk value with block-averaged error, profile φ(z), radial profile φ(r).

Solid volume is the volume of the *union* of each body's spheres, cut by the region
(:mod:`validation.lib.geometry`, :mod:`validation.lib.union`): exact for spheres (caps;
lateral cuts by exact cross-section quadrature), exact for bodies whose spheres overlap at
most one earlier sphere of the same body when the lens falls in one bin, otherwise a seeded
randomised-QMC estimate whose standard error is reported separately (``phi_err_geom``).
Never ``Σ 4/3 π r³`` for overlapping spheres.

Bodies are counted separately: small *inter*-body overlaps of DEM beds (10⁻³–10⁻² d) are
counted once per body, so the packing fraction is solid mass / (density · region volume)
as in the DEM engines. Fixed boundary spheres are not counted.
"""

from __future__ import annotations

import numpy as np

from ._base import Analysis, check_positive, result
from .lib import geometry as geo
from .lib.stats import ratio_block_mean
from .lib.union import OverlapCorrection

__all__ = ["PackingFraction", "PhiProfile", "RadialPhiProfile", "solid_volume_zbins"]


def _images(centers, radii, bed, lateral):
    """Add periodic images of spheres near the wrap boundary when the lateral region is cut
    along a periodic axis (indices of the originals returned too)."""
    idx = np.arange(centers.shape[0])
    if lateral is None or lateral[0] != "rect":
        return centers, radii, idx
    bounds = ((lateral[1], lateral[2]), (lateral[3], lateral[4]))
    for ax in range(2):
        if not bed.periodic[ax] or (np.isinf(bounds[ax][0]) and np.isinf(bounds[ax][1])):
            continue
        L = bed.box[ax]
        lo = centers[:, ax] - radii < 0
        hi = centers[:, ax] + radii > L
        add_c = [centers[lo] + np.eye(3)[ax] * L, centers[hi] - np.eye(3)[ax] * L]
        centers = np.concatenate([centers] + add_c)
        radii = np.concatenate([radii, radii[lo], radii[hi]])
        idx = np.concatenate([idx, idx[lo], idx[hi]])
    return centers, radii, idx


def solid_volume_zbins(bed, edges, lateral=None, n_qmc=1024, seed=0):
    """Solid (union) volume of the bed's bodies per z-bin inside a lateral region.

    Parameters
    ----------
    bed : Bed
    edges : (B+1,) float
        Increasing z-bin edges (length).
    lateral : tuple, optional
        ``None``, ``("rect", x0, x1, y0, y1)`` (wrapped coordinates on periodic axes) or
        ``("disk", cx, cy, R)``.
    n_qmc, seed : int
        QMC points per overlapping sphere, seed (see :mod:`validation.lib.union`).

    Returns
    -------
    volume : (B,) float
        Solid volume per bin (length³).
    variance : (B,) float
        Variance of the QMC part of ``volume`` (length⁶); zero where exact.
    info : dict
        ``n_exact_lens``, ``n_qmc_spheres``.
    """
    edges = np.ascontiguousarray(edges, dtype=np.float64)
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0):
        raise ValueError("edges must be a strictly increasing 1-d array of at least 2 values")
    vol = np.zeros(edges.size - 1)
    r = np.ascontiguousarray(bed.sphere_radii)
    c = bed.wrapped_centers
    if lateral is None:
        geo.zbin_volumes(np.ascontiguousarray(c[:, 2]), r, np.ones_like(r), edges, vol)
    else:
        cc, rr, _ = _images(np.array(c), np.array(r), bed, lateral)
        if lateral[0] == "rect":
            _, x0, x1, y0, y1 = lateral
            inside = ((cc[:, 0] - rr >= x0) & (cc[:, 0] + rr <= x1)
                      & (cc[:, 1] - rr >= y0) & (cc[:, 1] + rr <= y1))
            outside = ((cc[:, 0] + rr <= x0) | (cc[:, 0] - rr >= x1)
                       | (cc[:, 1] + rr <= y0) | (cc[:, 1] - rr >= y1))
        elif lateral[0] == "disk":
            _, cx, cy, R = lateral
            D = np.hypot(cc[:, 0] - cx, cc[:, 1] - cy)
            inside = D + rr <= R
            outside = D - rr >= R
        else:
            raise ValueError(f"unknown lateral region {lateral[0]!r}")
        geo.zbin_volumes(np.ascontiguousarray(cc[inside, 2]), np.ascontiguousarray(rr[inside]),
                         np.ones(int(inside.sum())), edges, vol)
        cut = ~inside & ~outside
        if cut.any():
            f = geo.rect_zbin_volumes if lateral[0] == "rect" else geo.disk_zbin_volumes
            f(cc[cut], rr[cut], np.ones(int(cut.sum())), edges, lateral[1:], out=vol)
    var = np.zeros_like(vol)
    info = {"n_exact_lens": 0, "n_qmc_spheres": 0}
    if np.any(bed.spheres_per_body > 1):
        oc = OverlapCorrection(bed.unwrapped_centers(), r, bed.sphere_body, bed.box,
                               bed.periodic, n_qmc=n_qmc, seed=seed)
        if oc.any:
            d, v = oc.zbins(edges, lateral)
            vol += d
            var += v
            info = {"n_exact_lens": oc.n_exact, "n_qmc_spheres": oc.n_qmc}
    return vol, var, info


class PackingFraction(Analysis):
    """Bulk packing fraction with a block-averaged standard error.

    Parameters
    ----------
    margin : float
        Bulk margin in diameters (default 3). Ignored when ``region`` is given.
    region : Region, optional
        User-chosen region.
    diameter : float, optional
        Length of one diameter (default: the bed's mean sphere diameter).
    block_height : float
        Height of the z-slab blocks of the block average, in diameters (default 2.5).
    n_qmc : int
        QMC points per overlapping sphere of an aggregate (default 1024).
    seed : int
        Seed of the QMC scrambling and shifts.

    Notes
    -----
    ``phi`` is the solid volume in the region over the region volume (exact for spheres).
    The region is split into ``n_blocks`` z-slabs of about ``block_height`` diameters;
    ``phi_err_stat`` is the standard error of the ratio estimate from the scatter of the
    slab values (NaN with fewer than two slabs); ``phi_err_geom`` is the standard error of the
    QMC part of the union volumes (0 when exact); ``phi_err`` combines both in quadrature.
    """

    def __init__(self, margin=3.0, region=None, diameter=None, block_height=2.5, n_qmc=1024,
                 seed=0):
        super().__init__(margin, region, diameter)
        self.block_height = check_positive("block_height", block_height, allow_none=False)
        if int(n_qmc) < 16:
            raise ValueError(f"n_qmc must be >= 16, got {n_qmc}")
        self.n_qmc = int(n_qmc)
        self.seed = int(seed)

    def compute(self, bed):
        """Measure ``bed`` (a Bed, Packing-like object or path); returns ``self``."""
        bed, d, region = self._setup(bed)
        edges = region.z_blocks(self.block_height * d)
        vol, var, info = solid_volume_zbins(bed, edges, region.lateral(), self.n_qmc, self.seed)
        block_v = region.area(bed) * np.diff(edges)
        phi, err_stat = ratio_block_mean(vol, block_v)
        err_geom = float(np.sqrt(var.sum()) / block_v.sum())
        err = float(np.hypot(err_stat, err_geom)) if np.isfinite(err_stat) else float("nan")
        self._r = dict(region=region, diameter=d, phi=phi, phi_err=err, phi_err_stat=err_stat,
                       phi_err_geom=err_geom, block_edges=edges, block_phi=vol / block_v,
                       solid_volume=float(vol.sum()), region_volume=float(block_v.sum()),
                       n_blocks=edges.size - 1, info=info)
        return self

    phi = result("phi", "Bulk packing fraction (dimensionless).")
    phi_err = result("phi_err", "Standard error of ``phi``: block and QMC errors in quadrature.")
    phi_err_stat = result("phi_err_stat", "Block-averaging standard error.")
    phi_err_geom = result("phi_err_geom", "Standard error of the QMC union volumes (0 if exact).")
    block_edges = result("block_edges", "(B+1,) z edges of the blocks (length).")
    block_phi = result("block_phi", "(B,) packing fraction of each block.")
    n_blocks = result("n_blocks", "Number of blocks B.")
    solid_volume = result("solid_volume", "Solid volume in the region (length³).")
    region_volume = result("region_volume", "Region volume (length³).")
    info = result("info", "Counters of the union-volume method.")


class PhiProfile(Analysis):
    """Packing fraction profile φ(z) over the bed's height, inside the lateral bulk region.

    Parameters
    ----------
    bin_width : float
        Bin height in diameters (default 0.05).
    margin, region, diameter :
        As :class:`PackingFraction`; only the lateral part of the region is used (walls are
        excluded by ``margin``); the profile spans from the floor to the highest sphere top.
    n_qmc, seed : int
        As :class:`PackingFraction`.
    """

    def __init__(self, bin_width=0.05, margin=3.0, region=None, diameter=None, n_qmc=1024,
                 seed=0):
        super().__init__(margin, region, diameter)
        self.bin_width = check_positive("bin_width", bin_width, allow_none=False)
        self.n_qmc = int(n_qmc)
        self.seed = int(seed)

    def compute(self, bed):
        """Measure ``bed``; returns ``self``."""
        from .bed import Bed
        from .region import Region

        bed = Bed.from_any(bed)
        d = self.diameter_param or bed.mean_diameter
        if self.region_param is not None:
            region = self.region_param
        else:
            # lateral margins only
            try:
                region = Region.bulk(bed, margin=self.margin, diameter=d)
            except ValueError:
                region = Region.bulk(bed, margin=0.0, diameter=d)
                region = region.shrunk(lateral=self.margin * d, periodic=bed.periodic)
        z0 = bed.floor_height
        z1 = float((bed.sphere_centers[:, 2] + bed.sphere_radii).max())
        h = self.bin_width * d
        n = max(1, int(np.ceil((z1 - z0) / h)))
        edges = z0 + h * np.arange(n + 1)
        vol, var, info = solid_volume_zbins(bed, edges, region.lateral(), self.n_qmc, self.seed)
        bv = region.area(bed) * np.diff(edges)
        self._r = dict(region=region, diameter=d, bin_edges=edges,
                       bin_centers=0.5 * (edges[1:] + edges[:-1]), phi=vol / bv,
                       phi_err=np.sqrt(var) / bv, info=info)
        return self

    bin_edges = result("bin_edges", "(B+1,) z edges (length).")
    bin_centers = result("bin_centers", "(B,) z bin centres (length).")
    phi = result("phi", "(B,) packing fraction per bin.")
    phi_err = result("phi_err", "(B,) QMC standard error per bin (0 where exact).")


class RadialPhiProfile(Analysis):
    """Radial packing fraction profile φ(r) of a cylindrical bed, in the bulk z range.

    Parameters
    ----------
    bin_width : float
        Annulus width in diameters (default 0.05).
    margin, region, diameter :
        The z range is that of the bulk region (``margin`` from floor and free surface);
        the annuli span the whole cylinder radius.
    n_qmc, seed : int
        As :class:`PackingFraction`.
    """

    def __init__(self, bin_width=0.05, margin=3.0, region=None, diameter=None, n_qmc=1024,
                 seed=0):
        super().__init__(margin, region, diameter)
        self.bin_width = check_positive("bin_width", bin_width, allow_none=False)
        self.n_qmc = int(n_qmc)
        self.seed = int(seed)

    def compute(self, bed):
        """Measure ``bed`` (must have a ``cylinder``); returns ``self``."""
        from .bed import Bed

        bed = Bed.from_any(bed)
        if bed.cylinder is None:
            raise ValueError("RadialPhiProfile needs a cylindrical bed (bed.cylinder is None)")
        bed, d, region = self._setup(bed)
        cx, cy, R = bed.cylinder
        z0, z1 = region.z
        h = self.bin_width * d
        n = max(1, int(np.ceil(R / h)))
        redges = np.minimum(h * np.arange(n + 1), R)
        redges[-1] = R
        c = bed.wrapped_centers
        r = np.ascontiguousarray(bed.sphere_radii)
        vol = geo.annulus_rbin_volumes(c, r, np.ones_like(r), redges, z0, z1, axis=(cx, cy))
        var = np.zeros_like(vol)
        if np.any(bed.spheres_per_body > 1):
            oc = OverlapCorrection(bed.unwrapped_centers(), r, bed.sphere_body, bed.box,
                                   bed.periodic, n_qmc=self.n_qmc, seed=self.seed)
            dv, vv = oc.rbins(redges, z0, z1, (cx, cy))
            vol += dv
            var += vv
        shell = np.pi * np.diff(redges ** 2) * (z1 - z0)
        self._r = dict(region=region, diameter=d, bin_edges=redges,
                       bin_centers=0.5 * (redges[1:] + redges[:-1]), phi=vol / shell,
                       phi_err=np.sqrt(var) / shell)
        return self

    bin_edges = result("bin_edges", "(B+1,) radial edges from the cylinder axis (length).")
    bin_centers = result("bin_centers", "(B,) radial bin centres (length).")
    phi = result("phi", "(B,) packing fraction per annulus.")
    phi_err = result("phi_err", "(B,) QMC standard error per annulus (0 where exact).")
