"""Radial distribution function g(r) of sphere centres or body centres.

Reference points are the points in a *reference region*: the bulk region shrunk so that every
reference is at least ``r_max`` from the floor, the walls and the free surface (on periodic axes
nothing is shrunk). Their neighbours are all points of the bed, so each reference's shells up to
``r_max`` lie inside the material. Counts are normalised by the *bulk* number density
``ρ = n_bulk / V_bulk`` (points with centre in the bulk region of margin ``margin``)::

    g(r_k) = C_k / (N_ref ρ 4/3 π (r_{k+1}³ - r_k³)),

so that g → 1 at large r. Self pairs are excluded; with ``exclude_same_body`` pairs of spheres
of the same body are excluded too. Periodic axes use the minimum image (``r_max`` must be below
half the period); z and non-periodic axes never wrap.

Three implementations give the same counts: :class:`RDF` with ``method="cells"`` (a parallel
numba cell-list histogram, the fast path for beds of 10⁶ spheres), :class:`RDF` with
``method="ckdtree"`` (scipy ``cKDTree.count_neighbors``; exact but too slow at 10⁶), and
:class:`MDAnalysisRDF` (``MDAnalysis.analysis.rdf.InterRDF`` with explicit self-pair exclusion,
for validation-sized beds).
"""

from __future__ import annotations

import numpy as np

from ._base import Analysis, check_positive, result
from .lib.neighbors import make_tree, min_image
from .lib.pairhist import pair_histogram
from .region import Region

__all__ = ["RDF", "MDAnalysisRDF"]


class RDF(Analysis):
    """g(r), fast paths (numba cell list, or scipy cKDTree).

    Parameters
    ----------
    r_max : float, optional
        Largest distance (length); default 5 diameters. Rounded up to a whole number of bins,
        or down where rounding up would reach half a periodic box length.
    bin_width : float, optional
        Bin width (length); default 0.02 diameters.
    of : {"spheres", "bodies"}
        Sphere centres, or body centres of mass.
    margin : float
        Bulk margin in diameters for the bulk density (default 3). The reference region uses
        ``max(margin, r_max / d)``.
    region : Region, optional
        User-chosen bulk region (density); references are taken in it shrunk by ``r_max`` on
        its non-periodic sides.
    diameter : float, optional
    exclude_same_body : bool
        Exclude pairs of spheres of the same body (``of="spheres"`` only). Default False.
    max_reference : int, optional
        Use at most this many reference points, a seeded random subset (speed).
    seed : int
    method : {"cells", "ckdtree"}
        ``"cells"`` (default): numba cell-list histogram, parallel (bins ``[r_k, r_{k+1})``);
        ``"ckdtree"``: scipy ``cKDTree.count_neighbors`` dual-tree counting (bins
        ``(r_k, r_{k+1}]``), exact too but about 20 times slower at 10⁵ points with 250 bins.
    """

    def __init__(self, r_max=None, bin_width=None, of="spheres", margin=3.0, region=None,
                 diameter=None, exclude_same_body=False, max_reference=None, seed=0,
                 method="cells"):
        super().__init__(margin, region, diameter)
        if method not in ("cells", "ckdtree"):
            raise ValueError(f"method must be 'cells' or 'ckdtree', got {method!r}")
        self.method = method
        self.r_max_param = check_positive("r_max", r_max)
        self.bin_width_param = check_positive("bin_width", bin_width)
        if of not in ("spheres", "bodies"):
            raise ValueError(f"of must be 'spheres' or 'bodies', got {of!r}")
        self.of = of
        self.exclude_same_body = bool(exclude_same_body)
        if max_reference is not None and int(max_reference) < 1:
            raise ValueError(f"max_reference must be >= 1, got {max_reference!r}")
        self.max_reference = None if max_reference is None else int(max_reference)
        self.seed = int(seed)

    # ------------------------------------------------------------------
    def _prepare(self, bed):
        bed, d, bulk = self._setup(bed)
        r_max = self.r_max_param or 5.0 * d
        width = self.bin_width_param or 0.02 * d
        if width >= r_max:
            raise ValueError(f"bin_width {width} must be below r_max {r_max}")
        for ax in range(2):
            if bed.periodic[ax] and not r_max < 0.5 * bed.box[ax]:
                raise ValueError(f"r_max {r_max:.4g} must be below half the period "
                                 f"{0.5 * bed.box[ax]:.4g} along {'xy'[ax]}")
        # r_max is rounded up to whole bins, or down where rounding up would reach half a period
        nb = int(np.ceil(r_max / width))
        if any(bed.periodic[ax] and nb * width >= 0.5 * bed.box[ax] for ax in range(2)):
            nb -= 1
        edges = np.linspace(0.0, nb * width, nb + 1)
        r_max = float(edges[-1])
        try:
            if self.region_param is not None:
                ref_region = bulk.shrunk(r_max, r_max, r_max, periodic=bed.periodic)
            else:
                ref_region = Region.bulk(bed, margin=max(self.margin, r_max / d), diameter=d)
        except ValueError as exc:
            raise ValueError(f"no reference region at least r_max = {r_max:.4g} inside the "
                             f"bed's boundaries ({exc})") from None
        if self.of == "spheres":
            pts = bed.wrapped_centers
            ident = bed.sphere_body
        else:
            pts = bed.body_com
            ident = np.arange(bed.n_bodies)
        rho = float(bulk.contains(pts, bed).sum()) / bulk.volume(bed)
        ref = np.flatnonzero(ref_region.contains(pts, bed))
        if ref.size == 0:
            raise ValueError("no reference point: the bed is too small for r_max and margin")
        if self.max_reference is not None and ref.size > self.max_reference:
            rng = np.random.default_rng(self.seed)
            ref = np.sort(rng.choice(ref, self.max_reference, replace=False))
        if not rho > 0:
            raise ValueError("no point in the bulk region: the bulk density is zero")
        return bed, d, bulk, ref_region, np.ascontiguousarray(pts), ident, ref, edges, rho

    def _counts(self, bed, pts, ident, ref, edges):
        same = self.exclude_same_body and self.of == "spheres"
        if self.method == "cells":
            return pair_histogram(pts, ref, edges, bed.box, bed.periodic,
                                  ident=ident if same else None)
        all_tree = make_tree(pts, bed)
        ref_tree = make_tree(pts[ref], bed)
        cum = ref_tree.count_neighbors(all_tree, edges, cumulative=True).astype(np.float64)
        counts = np.diff(cum)  # (0, r] minus self pairs at distance 0
        if same:
            counts -= self._same_body_counts(bed, pts, ident, ref, edges)
        return counts

    @staticmethod
    def _same_body_counts(bed, pts, ident, ref, edges):
        order = np.argsort(ident, kind="stable")
        start = np.searchsorted(ident[order], ident[ref], side="left")
        stop = np.searchsorted(ident[order], ident[ref], side="right")
        n = stop - start
        if n.max() <= 1:
            return np.zeros(edges.size - 1)
        a = np.repeat(ref, n)
        b = order[np.concatenate([np.arange(s, e) for s, e in zip(start, stop)])]
        keep = a != b
        dd = min_image(pts[b[keep]] - pts[a[keep]], bed)
        dist = np.sqrt(np.einsum("ij,ij->i", dd, dd))
        # cKDTree counts (r_k, r_{k+1}]; histogram right-closed bins the same way
        idx = np.searchsorted(edges, dist, side="left") - 1
        ok = (idx >= 0) & (idx < edges.size - 1)
        return np.bincount(idx[ok], minlength=edges.size - 1).astype(np.float64)

    def compute(self, bed):
        """Measure ``bed``; returns ``self``."""
        bed, d, bulk, ref_region, pts, ident, ref, edges, rho = self._prepare(bed)
        counts = self._counts(bed, pts, ident, ref, edges)
        shell = 4.0 / 3.0 * np.pi * np.diff(edges ** 3)
        g = counts / (ref.size * rho * shell)
        self._r = dict(region=bulk, diameter=d, reference_region=ref_region, bin_edges=edges,
                       bin_centers=0.5 * (edges[1:] + edges[:-1]), rdf=g, counts=counts,
                       n_reference=int(ref.size), density=rho,
                       n_points=int(pts.shape[0]))
        return self

    bin_edges = result("bin_edges", "(B+1,) bin edges (length).")
    bin_centers = result("bin_centers", "(B,) bin centres (length).")
    rdf = result("rdf", "(B,) g(r).")
    counts = result("counts", "(B,) pair counts per bin (references × neighbours).")
    n_reference = result("n_reference", "Number of reference points.")
    n_points = result("n_points", "Number of points (neighbours) in the bed.")
    density = result("density", "Bulk number density (1 / length³).")
    reference_region = result("reference_region", "Region of the reference points.")

    def coordination(self, r):
        """Mean number of neighbours within ``r`` of a reference, ``Σ_{r_k+1 <= r} C_k / N_ref``."""
        e = self.bin_edges[1:]
        return float(self.counts[e <= r + 1e-12].sum() / self.n_reference)


class MDAnalysisRDF(RDF):
    """g(r) through ``MDAnalysis.analysis.rdf.InterRDF`` (validation-sized beds).

    Same parameters and results as :class:`RDF`. The bed is put in an MDAnalysis
    ``Universe.empty`` with one residue per body. MDAnalysis boxes are periodic on all three
    axes, so every non-periodic axis (z always) gets a box length ``extent + 2 r_max + 1`` and
    points are shifted inside it, so that no image is ever within ``r_max``. ``InterRDF`` is run
    with ``g1`` = the reference atoms and ``g2`` = all atoms ordered references first, with
    ``exclusion_block=(1, 1)``: pair ``(i, j)`` is dropped when ``i == j`` in group order,
    which is exactly the self pairs. With ``exclude_same_body``, ``exclude_same="residue"``
    instead (it drops the self pairs as well; MDAnalysis does not accept both options
    together).
    ``range=(0, r_max)`` is always passed. Only ``results.count`` is used: InterRDF's own
    normalisation divides by the box volume, which is meaningless with padded open axes, so the
    counts are normalised by the bulk density as in :class:`RDF`.

    MDAnalysis stores positions in float32; distances within ~1e-7 relative of a bin edge may
    fall into the neighbouring bin, the only difference from :class:`RDF`.
    """

    def _counts(self, bed, pts, ident, ref, edges):
        import MDAnalysis as mda
        from MDAnalysis.analysis.rdf import InterRDF

        r_max = float(edges[-1])
        rest = np.setdiff1d(np.arange(pts.shape[0]), ref, assume_unique=True)
        order = np.concatenate([ref, rest])
        p = np.array(pts[order], dtype=np.float64)
        dims = np.zeros(3)
        for ax in range(3):
            if ax < 2 and bed.periodic[ax]:
                dims[ax] = bed.box[ax]
            else:
                lo, hi = p[:, ax].min(), p[:, ax].max()
                p[:, ax] -= lo - r_max - 0.5
                dims[ax] = (hi - lo) + 2.0 * r_max + 1.0
        resid = ident[order]
        _, resindex = np.unique(resid, return_inverse=True)
        u = mda.Universe.empty(p.shape[0], n_residues=int(resindex.max()) + 1,
                               atom_resindex=resindex, trajectory=True)
        u.atoms.positions = p
        u.dimensions = np.concatenate([dims, [90.0, 90.0, 90.0]])
        g1 = u.atoms[: ref.size]
        g2 = u.atoms
        kw = dict(nbins=edges.size - 1, range=(0.0, r_max), exclusion_block=(1, 1))
        if self.exclude_same_body and self.of == "spheres":
            # same-residue exclusion removes the self pairs too (MDAnalysis refuses both)
            del kw["exclusion_block"]
            kw["exclude_same"] = "residue"
        ana = InterRDF(g1, g2, **kw)
        ana.run()
        return np.asarray(ana.results.count, dtype=np.float64)
