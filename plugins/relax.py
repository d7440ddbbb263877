"""Relaxation: a bed (an SDBD packing, or any :class:`sdbd.packing.Packing`) as the starting state
of a DEM run.

Every body starts at its exact centre of mass and orientation, at rest; gravity is on; the run
ends when the bed has settled by the same end criterion as a pour (:class:`plugins.DEMSettings`).
The relaxed bed comes back in the same format, with the same bodies in the same order, so that
each body's displacement is known.  Container, walls, fixed spheres, templates and material come
from the scene the packing records (``packing.meta["scene"]``); friction and rolling friction can
be changed for the run.

>>> from plugins.relax import relax
>>> relaxed = relax(sdbd.load("bed.npz"), "liggghts", friction=1.0)
>>> relaxed.meta["relax"]["displacement_max"]      # in sphere diameters d

``meta["relax"]`` holds the engine, the material the run used, the wall time, the largest offset
between the placed spheres and the given poses (``start``), and the displacements of the centres
of mass (minimum image across periodic boundaries) in units of ``d``, the diameter of the
largest sphere of the bodies: mean, largest, and the fraction of bodies that moved more than
0.1 d.
"""
from __future__ import annotations

import dataclasses
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from .base import DEMSettings, EngineError, check_timeout, get_engine
from .dem import StartState, minimum_image

__all__ = ["relax", "relax_scene", "body_displacements"]

#: a body "moved" when its centre of mass moved more than this, in d
MOVED_D = 0.1


def relax_scene(packing, friction: float | None = None, rolling_friction: float | None = None):
    """The :class:`sdbd.Scene` a relaxation of ``packing`` runs: the packing's recorded scene,
    with ``friction`` and ``rolling_friction`` replaced when given.

    Raises
    ------
    EngineError
        the packing records no scene, or not one with its number of bodies.
    ValueError
        a friction coefficient out of range.
    """
    from sdbd.scene import Scene

    d = packing.meta.get("scene")
    if not isinstance(d, dict):
        raise EngineError("the packing records no scene (meta['scene']): a relaxation needs its container, "
                          "templates and material")
    scene = Scene.from_dict(d)
    if scene.count != packing.n_bodies:
        raise EngineError(f"the packing holds {packing.n_bodies} bodies, its recorded scene {scene.count}")
    changes = {k: float(v) for k, v in (("friction", friction), ("rolling_friction", rolling_friction))
               if v is not None}
    if changes:
        scene = scene.replace(material=dataclasses.replace(scene.material, **changes))
    return scene


def body_displacements(before, after) -> np.ndarray:
    """(N,) distance each body's centre of mass moved from ``before`` to ``after`` (same bodies, same
    order), minimum image on the periodic axes, scene length units."""
    a = np.asarray(before.body_com, dtype=float)
    b = np.asarray(after.body_com, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"the packings hold {len(a)} and {len(b)} bodies")
    diff = minimum_image(b - a, before.box, before.periodic)
    return np.sqrt(np.sum(diff * diff, axis=1))


def relax(packing, engine: str = "liggghts", *, friction: float | None = None,
          rolling_friction: float | None = None, settings: DEMSettings | None = None, workdir=None,
          timeout: float | None = None, progress=None):
    """Settle ``packing`` under gravity in a DEM engine, starting from its exact poses at rest.

    Parameters
    ----------
    packing : sdbd.packing.Packing
        The starting bed (scene length units); its ``meta["scene"]`` gives container and material.
    engine : str
        ``"liggghts"`` or ``"yade"`` (any engine with ``supports_start``).
    friction, rolling_friction : float, optional
        Coulomb and rolling friction coefficients of the run (default: the recorded material's).
    settings : DEMSettings, optional
        Time step, end criterion, limits (the insertion settings do not apply).
    workdir : path, optional
        Run directory kept afterwards (deck, log, ``start.npz``); default a temporary one,
        removed once the bed is read (kept when the run fails).
    timeout : float, optional
        Wall-clock limit of the program, s.

    Returns
    -------
    sdbd.packing.Packing
        The relaxed bed, same bodies in the same order, ``meta["relax"]`` as described in the
        module docstring.

    Raises
    ------
    EngineError
        an engine that cannot start from given poses or is not installed, a packing without a
        scene, more distinct body sizes than a run from given poses supports, a body placed
        elsewhere than given; :class:`~plugins.base.RunFailed` / :class:`~plugins.base.BlowUp`
        for runs that did not settle.
    """
    settings = settings or DEMSettings()
    timeout = check_timeout(timeout)
    scene = relax_scene(packing, friction, rolling_friction)
    start = StartState.from_packing(packing, scene)
    eng = get_engine(engine)
    if not getattr(eng, "supports_start", False):
        raise EngineError(f"engine {engine!r} cannot start a run from given poses (relax needs liggghts or yade)")
    if not eng.available():
        raise EngineError(eng.unavailable_reason() or f"engine {engine!r} is not available on this machine")
    temporary = workdir is None
    wd = Path(tempfile.mkdtemp(prefix=f"sdbd-relax-{engine}-")) if temporary else Path(workdir)
    wd.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    eng.export(scene, wd, settings, start=start)
    run = eng.run(scene, wd, None, timeout=timeout, progress=progress)
    relaxed = eng.read(wd, scene)
    wall = time.perf_counter() - t0
    if temporary:   # kept when the run fails (the error names its log)
        shutil.rmtree(wd, ignore_errors=True)
        relaxed.meta.pop("workdir", None)
    d = max(2.0 * float(np.max(sp.radii())) for sp in start.species)
    disp = body_displacements(packing, relaxed) / d
    relaxed.meta["relax"] = {
        "engine": engine, "start_engine": packing.engine, "friction": scene.material.friction,
        "rolling_friction": scene.material.rolling_friction, "wall_time": wall, "engine_wall_time": run.wall_time,
        "steps": run.steps, "simulated_time": run.simulated_time, "start": relaxed.meta.get("start"),
        "d": d, "displacement_units": "d (diameter of the largest sphere of the bodies)",
        "displacement_mean": float(disp.mean()), "displacement_max": float(disp.max()),
        "moved_fraction": float(np.mean(disp > MOVED_D)), "moved_threshold": MOVED_D,
    }
    return relaxed
