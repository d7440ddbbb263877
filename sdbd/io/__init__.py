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

__all__ = ["write", "writer_for", "write_lammps_dump", "write_vtk", "write_csv", "WRITERS"]

#: Suffix (lower case) -> writer.
WRITERS: dict[str, Callable[..., Path]] = {
    ".dump": write_lammps_dump,
    ".lammpstrj": write_lammps_dump,
    ".vtu": write_vtk,
    ".vtk": write_vtk,
    ".csv": write_csv,
}


def writer_for(path: str | os.PathLike) -> Callable[..., Path]:
    """The writer :func:`write` uses for ``path`` (from its suffix, case ignored).

    Call it before long work to refuse an unknown suffix (or a missing optional dependency)
    up front.

    Raises
    ------
    ValueError
        For an unknown suffix.
    ImportError
        For a VTK suffix when meshio is not installed.
    """
    p = Path(path)
    writer = WRITERS.get(p.suffix.lower())
    if writer is None:
        known = ", ".join(WRITERS)
        raise ValueError(
            f"cannot tell the output format of {str(p)!r} from its suffix "
            f"{p.suffix or '(none)'!r}; known suffixes: {known}"
        )
    if writer is write_vtk:
        try:
            import meshio  # noqa: F401
        except ImportError:  # pragma: no cover - depends on the environment
            raise ImportError(f"{p}: writing VTK needs meshio: pip install 'sdbd[io]'") from None
    return writer


def write(packing: Any, path: str | os.PathLike, **kwargs: Any) -> Path:
    """Write a packing, choosing the format from the file suffix.

    ``.dump`` / ``.lammpstrj``: :func:`write_lammps_dump`; ``.vtu`` / ``.vtk``:
    :func:`write_vtk`; ``.csv``: :func:`write_csv` (suffix case ignored). Every writer writes
    atomically (a temporary file renamed into place).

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
    return writer_for(path)(packing, Path(path), **kwargs)
