"""VTK writer (via meshio): the spheres of a packing as a point cloud."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from .atomic import atomic_path
from .lammps import _packing_arrays

__all__ = ["write_vtk"]


def write_vtk(packing: Any, path: str | os.PathLike, file_format: str | None = None) -> Path:
    """Write the spheres of a packing as a VTK point cloud.

    One point per sphere centre, one ``vertex`` cell per point, and point data ``radius``
    (float64), ``body`` (int64, body id) and ``template`` (int64, template index).  In
    ParaView, glyph the points with spheres scaled by ``radius``.

    Parameters
    ----------
    packing : Packing-like
        Object with ``sphere_centers``, ``sphere_radii``, ``sphere_body``, ``body_template``,
        ``box``, ``periodic``.
    path : str or PathLike
        Output file; ``.vtu`` gives VTK XML unstructured grid, ``.vtk`` legacy VTK.
    file_format : str, optional
        meshio format name (``"vtu"`` or ``"vtk"``) overriding the suffix; default from the
        suffix, ``"vtu"`` for any other suffix.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ImportError
        If meshio is not installed (``pip install sdbd[io]``).
    """
    try:
        import meshio
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("write_vtk needs meshio: pip install 'sdbd[io]'") from exc
    a = _packing_arrays(packing)
    path = Path(path)
    if file_format is None:
        file_format = "vtk" if path.suffix.lower() == ".vtk" else "vtu"
    m = len(a["radii"])
    mesh = meshio.Mesh(
        points=np.ascontiguousarray(a["centers"], dtype=float).reshape(m, 3),
        cells=[("vertex", np.arange(m, dtype=np.int64).reshape(m, 1))],
        point_data={
            "radius": np.ascontiguousarray(a["radii"], dtype=float),
            "body": np.ascontiguousarray(a["body"], dtype=np.int64),
            "template": np.ascontiguousarray(a["template"], dtype=np.int64),
        },
    )
    with atomic_path(path) as tmp:
        mesh.write(tmp, file_format=file_format)
    return path
