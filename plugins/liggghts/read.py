"""Read the final LIGGGHTS ``dump custom`` frame back into a :class:`sdbd.packing.Packing`.

The frame is parsed by MDAnalysis (``LAMMPSDUMP``: atom ids, types, box, positions, and the extra
per-atom columns ``id_multisphere`` and ``radius`` through ``additional_columns``).  MDAnalysis
keeps positions in single precision (about 7 digits), which cannot show rigidity to 1e-6 of a
sphere distance, so the coordinates of the same lines are also read in double precision and the
two are checked against each other; the double-precision values are used.

Units: the dump is SI (metres); the packing is in scene length units (metres / length_unit).
"""
from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from ..base import DEMSettings, EngineError, RunFailed, RunResult
from ..dem import assemble_packing, check_placement, load_start, species_plan
from .deck import DUMP_FILE, INFO_FILE, START_DUMP_FILE

__all__ = ["read_dump", "read_result", "DumpError"]


class DumpError(EngineError):
    """The dump file is missing, truncated or corrupted."""


def read_dump(path, columns: list[str]) -> dict[str, np.ndarray]:
    """Read the one frame of a LIGGGHTS/LAMMPS ``dump custom`` file.

    Returns a dict with ``id``, ``type`` (int arrays), ``x`` (M, 3) float64 positions,
    ``box`` (3, 2) and every other requested column (float64), sorted by atom id.

    Raises
    ------
    DumpError
        missing file, truncated frame, wrong columns, or unparsable numbers.
    """
    path = Path(path)
    if not path.exists():
        raise DumpError(f"dump file {path} does not exist (the run did not reach write_dump)")
    text = path.read_text(errors="replace")
    lines = text.splitlines()
    try:
        if lines[0].strip() != "ITEM: TIMESTEP" or lines[2].strip() != "ITEM: NUMBER OF ATOMS":
            raise DumpError(f"{path}: not a LAMMPS dump (bad header)")
        n = int(lines[3])
        if not lines[4].startswith("ITEM: BOX BOUNDS"):
            raise DumpError(f"{path}: no box bounds in the header")
        box = np.array([[float(v) for v in lines[5 + k].split()[:2]] for k in range(3)])
        head = lines[8].split()
    except (IndexError, ValueError) as exc:
        raise DumpError(f"{path}: truncated or corrupted dump header ({exc})") from None
    if head[:2] != ["ITEM:", "ATOMS"]:
        raise DumpError(f"{path}: expected 'ITEM: ATOMS', found {lines[8]!r}")
    cols = head[2:]
    if cols != list(columns):
        raise DumpError(f"{path}: dump columns {cols} differ from the deck's {list(columns)}")
    if any(ln.startswith("ITEM: TIMESTEP") for ln in lines[9:]):
        raise DumpError(f"{path}: more than one frame (the reader expects the single final frame)")
    body = [ln for ln in lines[9:] if ln.strip()]
    if len(body) != n:
        raise DumpError(f"{path}: truncated dump: the header announces {n} atoms, the file holds {len(body)} "
                        "atom lines")
    try:
        arr = np.array([[float(v) for v in ln.split()] for ln in body], dtype=float)
    except ValueError as exc:
        raise DumpError(f"{path}: corrupted atom line ({exc})") from None
    if arr.ndim != 2 or arr.shape[1] != len(cols):
        bad = next((i for i, ln in enumerate(body) if len(ln.split()) != len(cols)), 0)
        raise DumpError(f"{path}: atom line {bad + 1} has {len(body[bad].split())} fields, expected {len(cols)}")
    if not np.all(np.isfinite(arr)):
        raise DumpError(f"{path}: non-finite numbers in the dump (the run blew up)")
    idx = {c: i for i, c in enumerate(cols)}
    order = np.argsort(arr[:, idx["id"]], kind="stable")
    arr = arr[order]

    # the same frame through MDAnalysis: structure, ids, types, box and the extra columns
    try:
        import MDAnalysis as mda
    except ImportError as exc:  # pragma: no cover
        raise EngineError("reading LIGGGHTS dumps needs MDAnalysis (pip install MDAnalysis)") from exc
    extra = [c for c in cols if c not in ("id", "type", "x", "y", "z")]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            u = mda.Universe(str(path), format="LAMMPSDUMP", topology_format="LAMMPSDUMP",
                             additional_columns=extra, dt=1.0)
            ts = u.trajectory[-1]
        mda_pos = np.asarray(ts.positions, dtype=float)
        mda_ids = np.asarray(u.atoms.ids)
        mda_types = np.asarray(u.atoms.types).astype(int)
        mda_extra = {c: np.asarray(ts.data[c], dtype=float) for c in extra}
        mda_dims = np.asarray(ts.dimensions[:3], dtype=float)
        n_frames = len(u.trajectory)
    except DumpError:
        raise
    except Exception as exc:
        raise DumpError(f"{path}: MDAnalysis cannot read the dump: {type(exc).__name__}: {exc}") from None
    if n_frames != 1:
        raise DumpError(f"{path}: {n_frames} frames, expected the single final frame")
    ids = arr[:, idx["id"]].astype(np.int64)
    # MDAnalysis sorts by id and shifts the box to the origin
    if not np.array_equal(np.sort(mda_ids), ids):
        raise DumpError(f"{path}: MDAnalysis and the direct parse disagree on the atom ids")
    x = arr[:, [idx["x"], idx["y"], idx["z"]]]
    scale = float(np.max(np.abs(box))) or 1.0
    if np.max(np.abs((x - box[:, 0]) - mda_pos)) > 1e-6 * scale:
        raise DumpError(f"{path}: MDAnalysis and the direct parse disagree on positions")
    if not np.allclose(mda_dims, box[:, 1] - box[:, 0], rtol=1e-6):
        raise DumpError(f"{path}: MDAnalysis and the direct parse disagree on the box")
    mda_order = np.argsort(mda_ids)
    if not np.array_equal(mda_types[mda_order], arr[:, idx["type"]].astype(int)):
        raise DumpError(f"{path}: MDAnalysis and the direct parse disagree on atom types")
    out = {"id": ids, "type": mda_types[mda_order], "x": x, "box": box}
    for c in extra:
        out[c] = mda_extra[c]
        if not np.allclose(out[c], arr[:, idx[c]], rtol=1e-12, atol=0):
            raise DumpError(f"{path}: MDAnalysis and the direct parse disagree on column {c}")
    return out


def _packing(d: dict, info: dict, scene, settings, species, meta: dict, wd: Path):
    """The bodies of one dump frame ``d`` of the run in ``wd`` as a Packing (scene units)."""
    types = d["type"]
    fixed_type = info["fixed_type"]
    moving = types != fixed_type if fixed_type else np.ones(len(types), bool)
    if fixed_type is not None:
        n_fixed = int((~moving).sum())
        if n_fixed != info["n_fixed"]:
            raise EngineError(f"{wd}: {n_fixed} fixed spheres in the dump, the scene has {info['n_fixed']}")
    ids = d["id"][moving]
    sp_of = types[moving] - 1
    if np.any(sp_of < 0) or np.any(sp_of >= len(species)):
        raise EngineError(f"{wd}: atom types in the dump do not match the deck's species")
    if info["multisphere"]:
        ms = d["id_multisphere"][moving].astype(np.int64)
        # single spheres (sphere species in a mixture) are bodies of their own; every body is keyed by
        # its smallest atom id: atoms are numbered as they are created, so bodies sort in insertion order
        group = np.where(ms < 0, -1 - ids, ms)
        _, inv = np.unique(group, return_inverse=True)
        inv = np.asarray(inv).reshape(-1)
        first = np.full(int(inv.max(initial=-1)) + 1, np.iinfo(np.int64).max, dtype=np.int64)
        np.minimum.at(first, inv, ids)
        body = first[inv]
    else:
        body = ids
    return assemble_packing(scene, settings, species, d["x"][moving], d["radius"][moving], body, ids, sp_of,
                            "liggghts", meta)


def read_result(workdir, scene):
    """The packing of a finished, settled LIGGGHTS run in ``workdir``.  For a run from given poses
    the placed bodies (``start.dump``) are first checked against them
    (:func:`plugins.dem.check_placement`; recorded as ``meta["start"]``)."""
    wd = Path(workdir)
    if not (wd / INFO_FILE).exists():
        raise EngineError(f"{wd} holds no LIGGGHTS deck (no {INFO_FILE}); export first")
    info = json.loads((wd / INFO_FILE).read_text())
    rr = RunResult.load(wd)
    if rr.status != "settled":
        raise RunFailed(f"the LIGGGHTS run in {wd} ended with status {rr.status!r} ({rr.message}); "
                        "its bed is not read back as a result", returncode=rr.returncode, log_path=Path(rr.log_path))
    settings = DEMSettings.from_dict(info["settings"])
    start = load_start(wd, scene, info)
    species, _, _ = species_plan(scene, settings, start)
    if [s.count for s in species] != [s["count"] for s in info["species"]]:
        raise EngineError(f"{wd}: the deck was written for another scene (species counts differ)")
    meta = {
        "engine": "liggghts", "engine_version": rr.version, "units_in_engine": "SI",
        "run": rr.summary(), "deck": {k: info[k] for k in ("time_step", "end_criterion", "mass_properties",
                                                            "size_distribution", "insertion", "rain")},
        "settings": info["settings"], "workdir": str(wd),
    }
    if start is not None:
        placed = _packing(read_dump(wd / START_DUMP_FILE, info["dump_columns"]), info, scene, settings, species,
                          {}, wd)
        meta["start"] = check_placement(start, placed, "LIGGGHTS")
    return _packing(read_dump(wd / DUMP_FILE, info["dump_columns"]), info, scene, settings, species, meta, wd)
