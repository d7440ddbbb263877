"""LAMMPS text dump writer for a packing (one frame, one atom per sphere)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from .atomic import atomic_open

__all__ = ["write_lammps_dump"]


def _packing_arrays(packing: Any) -> dict[str, np.ndarray]:
    """Read and check the sphere-level arrays of a packing (duck typed).

    Any object with ``sphere_centers`` (M, 3), ``sphere_radii`` (M,), ``sphere_body`` (M,),
    ``body_template`` (N,), ``box`` (2,) and ``periodic`` (2,) attributes will do.
    """
    try:
        c = np.asarray(packing.sphere_centers, dtype=float)
        r = np.asarray(packing.sphere_radii, dtype=float)
        b = np.asarray(packing.sphere_body)
        bt = np.asarray(packing.body_template)
        box = np.asarray(packing.box, dtype=float)
        per = np.asarray(packing.periodic, dtype=bool)
    except AttributeError as exc:
        raise TypeError(
            "expected a Packing-like object with sphere_centers, sphere_radii, sphere_body, "
            f"body_template, box and periodic: {exc}"
        ) from None
    if c.ndim != 2 or c.shape[1] != 3:
        raise ValueError(f"sphere_centers must have shape (M, 3), got {c.shape}")
    m = len(c)
    if r.shape != (m,) or b.shape != (m,):
        raise ValueError(
            f"sphere arrays disagree: centers {c.shape}, radii {r.shape}, body {b.shape}"
        )
    if box.shape != (2,) or per.shape != (2,):
        raise ValueError(f"box and periodic must have shape (2,), got {box.shape}, {per.shape}")
    if b.size and not np.issubdtype(b.dtype, np.integer):
        raise ValueError("sphere_body must be integer")
    b = b.astype(np.int64)
    bt = bt.astype(np.int64).reshape(-1)
    if m and (b.min() < 0 or b.max() >= len(bt)):
        raise ValueError("sphere_body refers to a body that has no entry in body_template")
    template = bt[b] if m else np.zeros(0, dtype=np.int64)
    return dict(centers=c, radii=r, body=b, template=template, box=box, periodic=per)


def write_lammps_dump(packing: Any, path: str | os.PathLike, timestep: int = 0) -> Path:
    """Write a packing as a single-frame LAMMPS text dump.

    The atom section is ``ITEM: ATOMS id type mol x y z radius`` with one line per sphere:
    ``id`` = sphere index + 1, ``type`` = template index + 1, ``mol`` = body id + 1.  Box
    bounds are ``[0, Lx]``, ``[0, Ly]`` (``pp`` when periodic, ``ff`` otherwise) and ``z`` from
    0 to the top of the bed, ``max(z + radius)`` (``ff``).  Coordinates are written as stored,
    with 17 significant digits: spheres of a body straddling a periodic boundary are not
    wrapped, so some centres may lie outside the bounds.

    Readable by MDAnalysis: ``mda.Universe(path, format="LAMMPSDUMP")``; radii with
    ``additional_columns=["radius"]`` in ``ts.data["radius"]``.

    Parameters
    ----------
    packing : Packing-like
        Object with ``sphere_centers`` (M, 3), ``sphere_radii`` (M,), ``sphere_body`` (M,),
        ``body_template`` (N,), ``box`` (2,), ``periodic`` (2,).
    path : str or PathLike
        Output file.
    timestep : int
        Value of the ``ITEM: TIMESTEP`` record.

    Returns
    -------
    Path
        The file written.
    """
    a = _packing_arrays(packing)
    c, r = a["centers"], a["radii"]
    m = len(r)
    lx, ly = (float(x) for x in a["box"])
    z_lo = 0.0  # the floor; readers such as MDAnalysis shift positions by the lower bounds
    z_hi = float((c[:, 2] + r).max()) if m else 0.0
    if z_hi <= z_lo:  # empty or degenerate bed: keep a non-empty box
        z_hi = z_lo + 1.0
    bx = ["pp" if p else "ff" for p in a["periodic"]]
    path = Path(path)
    with atomic_open(path, "w") as fh:
        fh.write(f"ITEM: TIMESTEP\n{int(timestep)}\n")
        fh.write(f"ITEM: NUMBER OF ATOMS\n{m}\n")
        fh.write(f"ITEM: BOX BOUNDS {bx[0]} {bx[1]} ff\n")
        fh.write(f"{0.0!r} {lx!r}\n{0.0!r} {ly!r}\n{z_lo!r} {z_hi!r}\n")
        fh.write("ITEM: ATOMS id type mol x y z radius\n")
        for i, (t, b, (x, y, z), rad) in enumerate(
            zip(a["template"].tolist(), a["body"].tolist(), c.tolist(), r.tolist()), start=1
        ):
            fh.write(f"{i} {t + 1} {b + 1} {x!r} {y!r} {z!r} {rad!r}\n")
    return path
