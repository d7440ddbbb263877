"""Reference configurations with known answers (lattices, random points, jittered beds).

Used by the tests and the benchmark; every function returns a :class:`validation.bed.Bed` on a
periodic base with a floor at ``z = 0`` and an open top, sphere diameter ``d``.
"""

from __future__ import annotations

import numpy as np

from .bed import Bed

__all__ = ["lattice_bed", "fcc_bed", "hcp_bed", "sc_bed", "jittered_fcc_bed", "random_points_bed",
           "LATTICES"]

# conventional cells (in units of d) and fractional basis; z-period is the cell height
LATTICES = {
    "fcc": (np.array([np.sqrt(2.0), np.sqrt(2.0), np.sqrt(2.0)]),
            np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])),
    "hcp": (np.array([1.0, np.sqrt(3.0), np.sqrt(8.0 / 3.0)]),
            np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 1.0 / 6.0, 0.5], [0, 2.0 / 3.0, 0.5]])),
    "sc": (np.array([1.0, 1.0, 1.0]), np.array([[0.0, 0.0, 0.0]])),
}


def lattice_bed(kind, n, d=1.0, engine="lattice"):
    """A ``kind`` lattice of ``n = (nx, ny, nz)`` conventional cells, periodic in x and y,
    lowest layer touching the floor ``z = 0``.

    Returns
    -------
    Bed
        With ``meta["cell"]`` the cell lengths (the z-period is ``meta["cell"][2]``).
    """
    cell, basis = LATTICES[kind]
    cell = cell * d
    nx, ny, nz = n
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"),
                 axis=-1).reshape(-1, 1, 3)
    pts = ((g + basis[None]) * cell).reshape(-1, 3)
    pts[:, 2] += 0.5 * d
    return Bed(pts, np.full(len(pts), 0.5 * d), box=(nx * cell[0], ny * cell[1]),
               periodic=(True, True), engine=engine, meta={"cell": cell.tolist(), "kind": kind})


def fcc_bed(n=(4, 4, 8), d=1.0):
    """FCC (cubic cell along z = [001]), φ = π/√18, Z = 12."""
    return lattice_bed("fcc", n, d)


def hcp_bed(n=(6, 4, 6), d=1.0):
    """HCP (ABAB along z), φ = π/√18, Z = 12."""
    return lattice_bed("hcp", n, d)


def sc_bed(n=(6, 6, 10), d=1.0):
    """Simple cubic, φ = π/6, Z = 6."""
    return lattice_bed("sc", n, d)


def jittered_fcc_bed(n=(10, 10, 25), d=1.0, spacing=1.0, jitter=0.0, seed=0, engine="jitter"):
    """FCC with nearest-neighbour distance ``spacing·d``, each centre displaced uniformly in
    ``[-jitter, jitter]³·d`` (a fast, dense, disordered-ish bed)."""
    cell, basis = LATTICES["fcc"]
    cell = cell * d * spacing
    nx, ny, nz = n
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"),
                 axis=-1).reshape(-1, 1, 3)
    pts = ((g + basis[None]) * cell).reshape(-1, 3)
    rng = np.random.default_rng(seed)
    pts += rng.uniform(-jitter, jitter, pts.shape) * d
    pts[:, 2] += 0.5 * d + jitter * d
    box = (nx * cell[0], ny * cell[1])
    pts[:, 0] %= box[0]
    pts[:, 1] %= box[1]
    return Bed(pts, np.full(len(pts), 0.5 * d), box=box, periodic=(True, True), engine=engine)


def random_points_bed(n=20000, box=(20.0, 20.0), height=20.0, radius=0.01, seed=0):
    """Uniform random points (tiny spheres) in a periodic box of the given height: g(r) = 1."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 1, (n, 3)) * np.array([box[0], box[1], height])
    return Bed(pts, np.full(n, radius), box=box, periodic=(True, True), engine="random")
