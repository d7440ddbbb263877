"""CSV writer: one row per sphere, ``body,template,x,y,z,radius``."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from .atomic import atomic_open
from .lammps import _packing_arrays

__all__ = ["write_csv", "CSV_HEADER"]

#: Header line of :func:`write_csv` files.
CSV_HEADER = "body,template,x,y,z,radius"


def write_csv(packing: Any, path: str | os.PathLike) -> Path:
    """Write the spheres of a packing as CSV with the header ``body,template,x,y,z,radius``.

    ``body`` is the 0-based body id, ``template`` the 0-based template index; coordinates and
    radii are in scene units, printed with 17 significant digits (exact round trip).

    Parameters
    ----------
    packing : Packing-like
        Object with ``sphere_centers``, ``sphere_radii``, ``sphere_body``, ``body_template``,
        ``box``, ``periodic``.
    path : str or PathLike
        Output file.

    Returns
    -------
    Path
        The file written.
    """
    a = _packing_arrays(packing)
    path = Path(path)
    with atomic_open(path, "w", newline="") as fh:
        fh.write(CSV_HEADER + "\n")
        for b, t, (x, y, z), r in zip(
            a["body"].tolist(), a["template"].tolist(), a["centers"].tolist(), a["radii"].tolist()
        ):
            fh.write(f"{b},{t},{x!r},{y!r},{z!r},{r!r}\n")
    return path
