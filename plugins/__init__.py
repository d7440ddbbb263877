"""Deposition engines behind one interface: SDBD itself, LIGGGHTS and YADE (and any plugin).

>>> from plugins import get_engine, DEMSettings
>>> packing = get_engine("liggghts").deposit(scene, workdir="runs/lig", settings=DEMSettings())

Engines are registered in the entry-point group ``sdbd.engines`` (``pyproject.toml``); a further
DEM code is added by a distribution declaring an entry point ``name = "module:EngineClass"``
whose class implements :class:`plugins.base.Engine`.  Without installed metadata the three
built-in engines are used.
"""
from __future__ import annotations

from .base import (BUILTIN_ENGINES, ENTRY_POINT_GROUP, BlowUp, DEMSettings, Engine, EngineError, Progress,
                   RunFailed, RunResult, UnstableSettingsError, available_engines, engine_names, get_engine)

__all__ = [
    "Engine", "DEMSettings", "RunResult", "Progress", "EngineError", "UnstableSettingsError", "RunFailed",
    "BlowUp", "get_engine", "available_engines", "engine_names", "deposit_with_engine", "ENTRY_POINT_GROUP",
    "BUILTIN_ENGINES",
]


def deposit_with_engine(name: str, scene, workdir=None, settings: DEMSettings | None = None, timeout=None,
                        progress=None):
    """Build the bed of ``scene`` with the engine ``name`` and return its
    :class:`sdbd.packing.Packing` (scene units; ``packing.engine == name``).

    This is what ``sdbd deposit --engine NAME`` calls.  ``settings`` are the DEM settings
    (ignored by the SDBD engine); ``progress`` is called with :class:`Progress` reports.
    """
    engine = get_engine(name)
    if not engine.available():
        raise EngineError(engine.unavailable_reason() or f"engine {name!r} is not available on this machine")
    return engine.deposit(scene, workdir=workdir, settings=settings, timeout=timeout, progress=progress)
