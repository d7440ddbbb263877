"""Orientation order of elongated bodies: nematic order parameter and angle to the vertical."""

from __future__ import annotations

import numpy as np

from ._base import Analysis, check_positive, result
from .bed import AXIS_DEGENERACY_RTOL
from .lib.stats import jackknife

__all__ = ["Orientation"]


def _nematic(u):
    """Largest eigenvalue and eigenvector of ``Q = 3/2 <u⊗u> - I/2`` for unit vectors (K, 3)."""
    # <u⊗u> as numpy sums, not a BLAS product (whose rounding depends on the CPU's kernel)
    uu = np.array([[np.sum(u[:, a] * u[:, b]) for b in range(3)] for a in range(3)])
    Q = 1.5 * uu / u.shape[0] - 0.5 * np.eye(3)
    w, v = np.linalg.eigh(Q)
    return float(w[-1]), v[:, -1]


class Orientation(Analysis):
    """Nematic order and angle distribution of the bulk bodies' axes.

    Parameters
    ----------
    margin, region, diameter :
        Bulk bodies have their centre of mass in the region (see :class:`Analysis`).
    body_frame_axis : (3,) float, optional
        Body-frame long axis, rotated by each body's quaternion. Default: the bed's
        ``body_axis`` if given, else the principal axis of the body's sphere centres
        (see :meth:`validation.bed.Bed.body_axis`).
    bins : int
        Number of bins of the angle histograms (default 18, i.e. 5° wide in θ).
    block_height : float
        z-slab block height in diameters for the jackknife errors (default 2.5).

    Notes
    -----
    ``S`` is the largest eigenvalue of ``Q = 3/2 <u⊗u> - I/2`` (1: perfectly aligned; about
    ``1/sqrt(K)`` for K isotropic axes), with ``director`` its eigenvector. ``S_vertical`` is
    ``<P2(cos θ)>`` with θ the angle to the vertical (1: all vertical, -1/2: all horizontal,
    0: isotropic). ``cos_theta_pdf`` is the probability density of ``|cos θ|`` on ``[0, 1]``
    (uniform = 1 when isotropic); ``theta_pdf`` that of θ in degrees on ``[0, 90]``.
    Single-sphere bodies are ignored, and so are bodies without a unique long axis when the
    axes are the principal axes of the sphere centres (see
    :data:`validation.bed.AXIS_DEGENERACY_RTOL`): for a bed of cubes or tetrapods the
    orientation is not applicable and :meth:`compute` raises ``ValueError`` saying so.
    """

    def __init__(self, margin=3.0, region=None, diameter=None, body_frame_axis=None, bins=18,
                 block_height=2.5):
        super().__init__(margin, region, diameter)
        if body_frame_axis is not None:
            a = np.asarray(body_frame_axis, dtype=np.float64).reshape(-1)
            if a.shape != (3,) or not np.linalg.norm(a) > 0:
                raise ValueError("body_frame_axis must be a non-zero 3-vector")
            body_frame_axis = a
        self.body_frame_axis = body_frame_axis
        if int(bins) != bins or bins < 1:
            raise ValueError(f"bins must be a positive integer, got {bins!r}")
        self.bins = int(bins)
        self.block_height = check_positive("block_height", block_height, allow_none=False)

    def compute(self, bed):
        """Measure ``bed``; returns ``self``."""
        bed, d, region = self._setup(bed)
        ax = np.asarray(bed.body_axis(self.body_frame_axis))
        com = bed.body_com
        bulk = region.contains(com, bed)
        if self.body_frame_axis is None and not bed.has_body_axis:
            bulk &= bed.spheres_per_body > 1
        has_axis = np.all(np.isfinite(ax), axis=1)
        use = bulk & has_axis
        n_without = int(np.count_nonzero(bulk & ~has_axis))
        u = ax[use]
        n = u.shape[0]
        if n == 0 and n_without:
            raise ValueError(
                f"no elongated body in the bulk region: orientation is not applicable, none of "
                f"the {n_without} bulk bodies has a unique long axis (the two largest principal "
                f"second moments of its sphere centres agree within a relative "
                f"{AXIS_DEGENERACY_RTOL:g}); give body_frame_axis to measure a chosen body axis")
        if n == 0:
            raise ValueError("no elongated body in the bulk region: orientation is undefined")
        edges = region.z_blocks(self.block_height * d)
        blk = np.clip(np.searchsorted(edges, com[use, 2], side="right") - 1, 0, edges.size - 2)
        S, director = _nematic(u)
        S, S_err = jackknife(lambda m: _nematic(u[m])[0], blk)
        cz = np.abs(u[:, 2])
        p2 = 1.5 * cz * cz - 0.5
        Sv, Sv_err = jackknife(lambda m: float(p2[m].mean()), blk)
        ce = np.linspace(0.0, 1.0, self.bins + 1)
        cpdf, _ = np.histogram(cz, bins=ce, density=True)
        te = np.linspace(0.0, 90.0, self.bins + 1)
        tpdf, _ = np.histogram(np.degrees(np.arccos(np.clip(cz, 0.0, 1.0))), bins=te,
                               density=True)
        self._r = dict(region=region, diameter=d, S=S, S_err=S_err, director=director,
                       S_vertical=Sv, S_vertical_err=Sv_err, cos_theta_edges=ce,
                       cos_theta_pdf=cpdf, theta_edges=te, theta_pdf=tpdf, n_bodies=n,
                       n_bodies_without_axis=n_without, axes=u)
        return self

    S = result("S", "Nematic order parameter of the bulk bodies.")
    S_err = result("S_err", "Block-jackknife standard error of ``S``.")
    director = result("director", "(3,) unit director.")
    S_vertical = result("S_vertical", "<P2(cos θ)> with respect to the vertical.")
    S_vertical_err = result("S_vertical_err", "Block-jackknife standard error.")
    cos_theta_edges = result("cos_theta_edges", "(B+1,) edges on [0, 1].")
    cos_theta_pdf = result("cos_theta_pdf", "(B,) density of |cos θ|.")
    theta_edges = result("theta_edges", "(B+1,) edges in degrees on [0, 90].")
    theta_pdf = result("theta_pdf", "(B,) density of θ (1/degree).")
    n_bodies = result("n_bodies", "Number of bulk elongated bodies used.")
    n_bodies_without_axis = result("n_bodies_without_axis",
                                   "Number of bulk bodies left out for want of a unique long axis.")
    axes = result("axes", "(K, 3) unit axes of the bodies used.")
