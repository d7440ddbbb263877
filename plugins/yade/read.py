"""Read the settled bed a YADE script wrote (``spheres.txt``) into a :class:`sdbd.packing.Packing`.

``spheres.txt`` holds one line per sphere: body (clump insertion order), member (order within
the clump, as in the template), species, x, y, z, r in metres, positions unwrapped (YADE's periodic
cell does not wrap positions).  The packing is in scene length units.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..base import DEMSettings, EngineError, RunFailed, RunResult
from ..dem import assemble_packing, check_placement, load_start, species_plan
from .script import RESULT_FILE, SPHERES_FILE, START_SPHERES_FILE

__all__ = ["read_spheres", "read_result", "ResultFileError"]


class ResultFileError(EngineError):
    """The result file is missing, truncated or corrupted."""


def read_spheres(path) -> np.ndarray:
    path = Path(path)
    if not path.exists():
        raise ResultFileError(f"{path} does not exist (the YADE script did not finish)")
    rows = []
    for k, ln in enumerate(path.read_text(errors="replace").splitlines()):
        if not ln.strip() or ln.startswith("#"):
            continue
        parts = ln.split()
        if len(parts) != 7:
            raise ResultFileError(f"{path}: line {k + 1} has {len(parts)} fields, expected 7 (truncated?)")
        try:
            rows.append([float(v) for v in parts])
        except ValueError:
            raise ResultFileError(f"{path}: line {k + 1} is corrupted: {ln[:80]!r}") from None
    a = np.array(rows, dtype=float).reshape(-1, 7)
    if not np.all(np.isfinite(a)):
        raise ResultFileError(f"{path}: non-finite numbers (the run blew up)")
    return a


def _packing(a: np.ndarray, scene, settings, species, meta: dict):
    return assemble_packing(scene, settings, species, a[:, 3:6], a[:, 6], a[:, 0].astype(np.int64),
                            a[:, 1].astype(np.int64), a[:, 2].astype(np.int64), "yade", meta)


def read_result(workdir, scene):
    """The packing of a finished, settled YADE run in ``workdir``.  For a run from given poses the
    placed bodies (``start_spheres.txt``) are first checked against them
    (:func:`plugins.dem.check_placement`; recorded as ``meta["start"]``)."""
    wd = Path(workdir)
    if not (wd / "deck.json").exists():
        raise EngineError(f"{wd} holds no YADE script (no deck.json); export first")
    info = json.loads((wd / "deck.json").read_text())
    rr = RunResult.load(wd)
    if rr.status != "settled":
        raise RunFailed(f"the YADE run in {wd} ended with status {rr.status!r} ({rr.message}); "
                        "its bed is not read back as a result", returncode=rr.returncode, log_path=Path(rr.log_path))
    settings = DEMSettings.from_dict(info["settings"])
    start = load_start(wd, scene, info)
    species, _, _ = species_plan(scene, settings, start)
    if [s.count for s in species] != [s["count"] for s in info["species"]]:
        raise EngineError(f"{wd}: the script was written for another scene (species counts differ)")
    expected = sum(s.count * s.n_spheres for s in species)
    res = json.loads((wd / RESULT_FILE).read_text())
    meta = {
        "engine": "yade", "engine_version": rr.version, "units_in_engine": "SI",
        "run": rr.summary(), "deck": {k: info[k] for k in ("time_step", "end_criterion", "size_distribution",
                                                            "insertion", "model", "rolling")},
        "mass_properties": res.get("mass_properties"), "pwave_dt": res.get("pwave_dt"),
        "settings": info["settings"], "workdir": str(wd),
    }
    files = ([(START_SPHERES_FILE, True)] if start is not None else []) + [(SPHERES_FILE, False)]
    for name, first in files:
        a = read_spheres(wd / name)
        if len(a) != expected:
            raise ResultFileError(f"{wd / name}: {len(a)} spheres, the scene has {expected} (truncated?)")
        if first:
            meta["start"] = check_placement(start, _packing(a, scene, settings, species, {}), "YADE")
    return _packing(a, scene, settings, species, meta)
