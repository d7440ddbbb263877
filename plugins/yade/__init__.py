"""YADE engine: clump settling runs with the Debian ``yade`` program (a generated standalone script)."""
from __future__ import annotations

from pathlib import Path

from ..base import DEMSettings, Engine, RunResult
from .read import ResultFileError, read_result, read_spheres
from .run import executable, run_script, yade_version
from .script import build_script, write_script

__all__ = ["YadeEngine", "build_script", "write_script", "read_spheres", "ResultFileError"]


class YadeEngine(Engine):
    """Scene → YADE script + params.json (SI) → ``yade -n -j1 -x`` → spheres.txt → Packing.

    Work directory: ``script.py``, ``params.json`` (every input number, initial positions and
    orientations), ``deck.json`` (derived numbers), ``scene.json``, ``yade.log`` (the program's
    output), ``result.json`` (written by the script), ``spheres.txt``, ``run.json``.
    """

    name = "yade"

    @classmethod
    def available(cls) -> bool:
        return executable() is not None

    @classmethod
    def unavailable_reason(cls) -> str:
        return "" if cls.available() else "the yade program is not on PATH (apt-get install yade)"

    @classmethod
    def version(cls) -> str:
        return yade_version()

    supports_start = True

    def export(self, scene, workdir, settings: DEMSettings | None = None, start=None) -> Path:
        return write_script(scene, workdir, settings or DEMSettings(), start)

    def run(self, scene, workdir, settings: DEMSettings | None = None, timeout=None, progress=None,
            start=None) -> RunResult:
        wd = Path(workdir)
        if not (wd / "script.py").exists() or settings is not None or start is not None:
            self.export(scene, wd, settings, start)
        return run_script(wd, timeout=timeout, progress=progress)

    def read(self, workdir, scene):
        return read_result(workdir, scene)
