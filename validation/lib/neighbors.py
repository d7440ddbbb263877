"""Neighbour search with per-axis periodicity (scipy cKDTree)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["boxsize", "make_tree", "pairs_within", "min_image"]


def boxsize(bed):
    """cKDTree ``boxsize`` for a bed: ``L`` on periodic axes, 0 (= open) elsewhere, z open.

    scipy's cKDTree treats a boxsize entry of 0 as a non-periodic axis (checked in the tests).
    """
    b = np.zeros(3)
    for ax in range(2):
        if bed.periodic[ax]:
            b[ax] = bed.box[ax]
    return b


def make_tree(points, bed):
    """cKDTree of points (K, 3) already wrapped with ``bed.wrap``."""
    bs = boxsize(bed)
    return cKDTree(points, boxsize=bs if bs.any() else None, balanced_tree=False,
                   compact_nodes=False)


def min_image(d, bed):
    """Minimum-image separation vectors (K, 3), in place on a copy."""
    d = np.array(d, dtype=np.float64, copy=True)
    for ax in range(2):
        if bed.periodic[ax]:
            L = bed.box[ax]
            d[:, ax] -= L * np.round(d[:, ax] / L)
    return d


def pairs_within(points, bed, rmax):
    """All pairs ``i < j`` closer than ``rmax`` (minimum image): ``(pairs (K, 2), dist (K,))``."""
    tree = make_tree(points, bed)
    p = tree.query_pairs(float(rmax), output_type="ndarray")
    if p.size == 0:
        return np.zeros((0, 2), dtype=np.int64), np.zeros(0)
    d = min_image(points[p[:, 1]] - points[p[:, 0]], bed)
    return p.astype(np.int64), np.sqrt(np.einsum("ij,ij->i", d, d))
