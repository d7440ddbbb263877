"""Writers for packings: LAMMPS dump, VTK (meshio) and CSV.

All writers take any object with the sphere-level attributes of :class:`sdbd.packing.Packing`
(``sphere_centers``, ``sphere_radii``, ``sphere_body``, ``body_template``, ``box``,
``periodic``) and return the path written.  :func:`write` picks the writer from the suffix.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable

from .csv import write_csv
from .lammps import write_lammps_dump
from .vtk import write_vtk

__all__ = ["write", "write_lammps_dump", "write_vtk", "write_csv", "WRITERS"]

#: Suffix (lower case) -> writer.
WRITERS: dict[str, Callable[..., Path]] = {
    ".dump": write_lammps_dump,
    ".lammpstrj": write_lammps_dump,
    ".vtu": write_vtk,
    ".vtk": write_vtk,
    ".csv": write_csv,
}


def write(packing: Any, path: str | os.PathLike, **kwargs: Any) -> Path:
    """Write a packing, choosing the format from the file suffix.

    ``.dump`` / ``.lammpstrj``: :func:`write_lammps_dump`; ``.vtu`` / ``.vtk``:
    :func:`write_vtk`; ``.csv``: :func:`write_csv` (suffix case ignored).

    Parameters
    ----------
    packing : Packing-like
    path : str or PathLike
    **kwargs
        Passed to the writer.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ValueError
        For an unknown suffix.
    """
    p = Path(path)
    writer = WRITERS.get(p.suffix.lower())
    if writer is None:
        known = ", ".join(WRITERS)
        raise ValueError(
            f"cannot tell the output format of {str(p)!r} from its suffix "
            f"{p.suffix or '(none)'!r}; known suffixes: {known}"
        )
    return writer(packing, p, **kwargs)
