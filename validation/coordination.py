"""Coordination: contacts per sphere and per body, rattlers, wall contacts.

Two spheres ``i, j`` of *different* bodies are in contact when their gap
``|c_i - c_j| - (r_i + r_j) <= contact_tol · (r_i + r_j)`` (overlaps count), with the
minimum image on periodic axes: ``contact_tol`` is relative to the pair's mean diameter
``r_i + r_j``. A sphere touches a wall when ``n · c - offset - r <= contact_tol · 2r``, and a
fixed boundary sphere like another sphere. Wall and fixed-sphere contacts are *boundary*
contacts, reported apart and not included in ``z_sphere`` / ``z_body``.

Default ``contact_tol = 1e-4``: SDBD contacts are exact to round-off (~1e-12 d), far below;
DEM beds overlap by 1e-3–1e-2 d, which count as contacts at any tolerance, but their
*near* contacts need a DEM-appropriate tolerance (e.g. 1e-2), which callers pass explicitly.
The tolerance is part of every result.
"""

from __future__ import annotations

import numpy as np

from ._base import Analysis, check_positive, result
from .lib.neighbors import make_tree, min_image, pairs_within
from .lib.pairhist import pairs_within_cells
from .lib.stats import block_mean

__all__ = ["Coordination", "DEFAULT_CONTACT_TOL"]

DEFAULT_CONTACT_TOL = 1e-4


class Coordination(Analysis):
    """Contacts of a bed, per sphere and per body, with bulk means and block errors.

    Parameters
    ----------
    contact_tol : float
        Gap tolerance relative to the pair's mean diameter (default 1e-4). Must be >= 0.
    margin : float
        Bulk margin in diameters (default 3); bulk spheres have their centre in the bulk
        region, bulk bodies their centre of mass.
    region, diameter :
        See :class:`validation._base.Analysis`.
    rattler_min : int
        A body with fewer than ``rattler_min`` contact points in total (other bodies, fixed
        spheres and walls) is a rattler. Default 3: under gravity a frictional body needs
        three supports (every SDBD body has at least three). Rattlers *are* included in
        ``z_sphere`` / ``z_body``; ``z_body_nonrattler`` excludes them.
    rattler_iterative : bool
        Remove rattlers iteratively (their contacts no longer count for their neighbours), as
        for jammed packings (Donev et al.). Off by default: in a bed with a free surface the
        removal cascades down from the top layer (whose bodies have exactly their supports).
    block_height : float
        Height of the z-slab blocks for the standard errors, in diameters (default 2.5).
    """

    def __init__(self, contact_tol=DEFAULT_CONTACT_TOL, margin=3.0, region=None, diameter=None,
                 rattler_min=3, rattler_iterative=False, block_height=2.5):
        super().__init__(margin, region, diameter)
        try:
            tol = float(contact_tol)
        except (TypeError, ValueError):
            raise ValueError(f"contact_tol must be a number, got {contact_tol!r}") from None
        if not (np.isfinite(tol) and tol >= 0):
            raise ValueError(f"contact_tol must be a finite relative gap >= 0, got {contact_tol!r}")
        if tol > 0.5:
            raise ValueError(f"contact_tol {tol} is relative to the diameter and above 0.5")
        self.contact_tol = tol
        if int(rattler_min) != rattler_min or rattler_min < 0:
            raise ValueError(f"rattler_min must be an integer >= 0, got {rattler_min!r}")
        self.rattler_min = int(rattler_min)
        self.rattler_iterative = bool(rattler_iterative)
        self.block_height = check_positive("block_height", block_height, allow_none=False)

    def compute(self, bed):
        """Find the contacts of ``bed``; returns ``self``."""
        bed, d, region = self._setup(bed)
        tol = self.contact_tol
        c = bed.wrapped_centers
        r = bed.sphere_radii
        body = bed.sphere_body
        M, N = bed.n_spheres, bed.n_bodies

        # sphere-sphere
        rs = 2.0 * r.max() * (1.0 + tol)
        if all(not bed.periodic[a] or rs < 0.5 * bed.box[a] for a in range(2)):
            pairs, dist = pairs_within_cells(c, rs, bed.box, bed.periodic)  # parallel
        else:  # tiny periodic cells: cKDTree handles any image count
            pairs, dist = pairs_within(c, bed, rs)
        i, j = pairs[:, 0], pairs[:, 1]
        s = r[i] + r[j]
        gap = dist - s
        keep = (gap <= tol * s) & (body[i] != body[j])
        pairs, gap = pairs[keep], gap[keep]
        i, j = pairs[:, 0], pairs[:, 1]
        zs = np.bincount(i, minlength=M) + np.bincount(j, minlength=M)

        # walls
        wall_pairs = []
        wall_gap = []
        for k, w in enumerate(bed.walls):
            g = c @ w[:3] - w[3] - r
            hit = np.flatnonzero(g <= tol * 2.0 * r)
            wall_pairs.append(np.stack([hit, np.full(hit.size, k)], axis=1))
            wall_gap.append(g[hit])
        wall_pairs = np.concatenate(wall_pairs) if wall_pairs else np.zeros((0, 2), int)
        wall_gap = np.concatenate(wall_gap) if wall_gap else np.zeros(0)
        zw = np.bincount(wall_pairs[:, 0], minlength=M)

        # fixed boundary spheres
        fixed_pairs = np.zeros((0, 2), dtype=np.int64)
        fixed_gap = np.zeros(0)
        if bed.fixed_radii.size:
            fc = bed.wrap(bed.fixed_centers)
            fr = bed.fixed_radii
            ft = make_tree(fc, bed)
            st = make_tree(c, bed)
            lists = st.query_ball_tree(ft, (r.max() + fr.max()) * (1.0 + tol))
            a = np.repeat(np.arange(M), [len(x) for x in lists])
            b = np.fromiter((v for x in lists for v in x), dtype=np.int64, count=a.size)
            if a.size:
                dd = min_image(fc[b] - c[a], bed)
                s2 = r[a] + fr[b]
                g = np.sqrt(np.einsum("ij,ij->i", dd, dd)) - s2
                ok = g <= tol * s2
                fixed_pairs = np.stack([a[ok], b[ok]], axis=1)
                fixed_gap = g[ok]
        zf = np.bincount(fixed_pairs[:, 0], minlength=M)

        # per body
        bi, bj = body[i], body[j]
        zb = np.bincount(bi, minlength=N) + np.bincount(bj, minlength=N)
        if np.all(bed.spheres_per_body == 1):  # every pair is its own body pair
            b0, b1 = bi, bj
        else:
            key = np.unique(np.minimum(bi, bj).astype(np.int64) * N + np.maximum(bi, bj))
            b0, b1 = key // N, key % N
        nb_ = np.bincount(b0, minlength=N) + np.bincount(b1, minlength=N)
        zbw = np.bincount(body, weights=zw, minlength=N).astype(np.int64)
        zbf = np.bincount(body, weights=zf, minlength=N).astype(np.int64)

        rattler = self._rattlers(N, bi, bj, zbw + zbf)

        # bulk and blocks
        edges = region.z_blocks(self.block_height * d)
        nblk = edges.size - 1
        sb = region.contains(c, bed)
        com = bed.body_com
        bb = region.contains(com, bed)
        sblk = np.where(sb, np.clip(np.searchsorted(edges, c[:, 2], side="right") - 1, 0,
                                    nblk - 1), -1)
        bblk = np.where(bb, np.clip(np.searchsorted(edges, com[:, 2], side="right") - 1, 0,
                                    nblk - 1), -1)
        z_sphere, z_sphere_err = block_mean(zs, sblk, nblk)
        z_body, z_body_err = block_mean(zb, bblk, nblk)
        z_nb, z_nb_err = block_mean(nb_, bblk, nblk)
        z_bnd, z_bnd_err = block_mean(zw + zf, sblk, nblk)
        z_nr, z_nr_err = block_mean(zb, np.where(rattler, -1, bblk), nblk)
        nbulk = int(bb.sum())
        self._r = dict(
            region=region, diameter=d, contact_tol=tol, pairs=pairs, gaps=gap,
            wall_contacts=wall_pairs, wall_gaps=wall_gap, fixed_contacts=fixed_pairs,
            fixed_gaps=fixed_gap, sphere_contacts=zs, sphere_wall_contacts=zw,
            sphere_fixed_contacts=zf, body_contacts=zb, body_neighbors=nb_,
            body_boundary_contacts=zbw + zbf, rattlers=rattler, sphere_in_bulk=sb,
            body_in_bulk=bb, z_sphere=z_sphere, z_sphere_err=z_sphere_err, z_body=z_body,
            z_body_err=z_body_err, z_body_neighbors=z_nb, z_body_neighbors_err=z_nb_err,
            z_sphere_boundary=z_bnd, z_sphere_boundary_err=z_bnd_err,
            z_body_nonrattler=z_nr, z_body_nonrattler_err=z_nr_err,
            n_spheres_bulk=int(sb.sum()), n_bodies_bulk=nbulk,
            rattler_fraction=float(rattler[bb].mean()) if nbulk else float("nan"),
            sphere_distribution=np.bincount(zs[sb]) / max(1, int(sb.sum())),
            body_distribution=np.bincount(zb[bb]) / max(1, nbulk),
            neighbor_distribution=np.bincount(nb_[bb]) / max(1, nbulk),
            n_blocks=nblk,
        )
        return self

    def _rattlers(self, N, bi, bj, boundary):
        """Bodies with fewer than ``rattler_min`` contact points (removed iteratively when
        ``rattler_iterative``)."""
        alive = np.ones(N, dtype=bool)
        if self.rattler_min == 0:
            return ~alive
        while True:
            ok = alive[bi] & alive[bj]
            z = (np.bincount(bi[ok], minlength=N) + np.bincount(bj[ok], minlength=N) + boundary)
            new = alive & (z < self.rattler_min)
            alive &= ~new
            if not new.any() or not self.rattler_iterative:
                return ~alive

    pairs = result("pairs", "(K, 2) sphere index pairs i < j of contacts between bodies.")
    gaps = result("gaps", "(K,) gaps of ``pairs`` (length; negative = overlap).")
    wall_contacts = result("wall_contacts", "(Kw, 2) (sphere, wall index) contacts.")
    wall_gaps = result("wall_gaps", "(Kw,) gaps of the wall contacts (length).")
    fixed_contacts = result("fixed_contacts", "(Kf, 2) (sphere, fixed sphere) contacts.")
    fixed_gaps = result("fixed_gaps", "(Kf,) gaps of the fixed-sphere contacts (length).")
    sphere_contacts = result("sphere_contacts",
                             "(M,) contacts of each sphere with spheres of other bodies.")
    sphere_wall_contacts = result("sphere_wall_contacts", "(M,) wall contacts per sphere.")
    sphere_fixed_contacts = result("sphere_fixed_contacts",
                                   "(M,) fixed boundary sphere contacts per sphere.")
    body_contacts = result("body_contacts", "(N,) contact points of each body with other bodies.")
    body_neighbors = result("body_neighbors", "(N,) distinct other bodies touched by each body.")
    body_boundary_contacts = result("body_boundary_contacts",
                                    "(N,) wall and fixed-sphere contact points per body.")
    rattlers = result("rattlers", "(N,) bool, rattler bodies.")
    sphere_in_bulk = result("sphere_in_bulk", "(M,) bool, sphere centre in the region.")
    body_in_bulk = result("body_in_bulk", "(N,) bool, body centre of mass in the region.")
    z_sphere = result("z_sphere", "Bulk mean contacts per sphere with spheres of other bodies.")
    z_sphere_err = result("z_sphere_err", "Block standard error of ``z_sphere``.")
    z_body = result("z_body", "Bulk mean contact points per body with other bodies.")
    z_body_err = result("z_body_err", "Block standard error of ``z_body``.")
    z_body_neighbors = result("z_body_neighbors", "Bulk mean distinct touching bodies per body.")
    z_body_neighbors_err = result("z_body_neighbors_err", "Its block standard error.")
    z_sphere_boundary = result("z_sphere_boundary", "Bulk mean boundary contacts per sphere.")
    z_body_nonrattler = result("z_body_nonrattler", "Bulk ``z_body`` over non-rattlers.")
    z_body_nonrattler_err = result("z_body_nonrattler_err", "Its block standard error.")
    n_spheres_bulk = result("n_spheres_bulk", "Number of bulk spheres.")
    n_bodies_bulk = result("n_bodies_bulk", "Number of bulk bodies.")
    rattler_fraction = result("rattler_fraction", "Fraction of bulk bodies that are rattlers.")
    sphere_distribution = result("sphere_distribution",
                                 "P(z) of contacts per bulk sphere, index = z.")
    body_distribution = result("body_distribution", "P(z) of contact points per bulk body.")
    neighbor_distribution = result("neighbor_distribution",
                                   "P(n) of distinct touching bodies per bulk body.")
    n_blocks = result("n_blocks", "Number of z-slab blocks of the error estimate.")
