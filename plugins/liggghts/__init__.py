"""LIGGGHTS engine: multisphere (or sphere) settling runs with the Debian ``liggghts`` program."""
from __future__ import annotations

from pathlib import Path

from ..base import DEMSettings, Engine, RunResult
from .deck import build_deck, write_deck
from .read import DumpError, read_dump, read_result
from .run import executable, liggghts_version, run_deck

__all__ = ["LiggghtsEngine", "build_deck", "write_deck", "read_dump", "DumpError"]


class LiggghtsEngine(Engine):
    """Scene → LIGGGHTS 3.8 deck (SI) → ``liggghts -in deck.in`` → final dump → Packing.

    Work directory: ``deck.in`` (the deck), ``deck.json`` (every derived number: species, mass
    properties, time step, insertion, end criterion), ``scene.json``, ``liggghts.log`` (the
    program's screen output), ``run.json`` (the :class:`RunResult`), ``final.dump``.
    """

    name = "liggghts"

    @classmethod
    def available(cls) -> bool:
        return executable() is not None

    @classmethod
    def unavailable_reason(cls) -> str:
        return "" if cls.available() else "the liggghts program is not on PATH (apt-get install liggghts)"

    @classmethod
    def version(cls) -> str:
        return liggghts_version()

    supports_start = True

    def export(self, scene, workdir, settings: DEMSettings | None = None, start=None) -> Path:
        return write_deck(scene, workdir, settings or DEMSettings(), start)

    def run(self, scene, workdir, settings: DEMSettings | None = None, timeout=None, progress=None,
            start=None) -> RunResult:
        wd = Path(workdir)
        if not (wd / "deck.in").exists() or settings is not None or start is not None:
            self.export(scene, wd, settings, start)
        return run_deck(wd, timeout=timeout, progress=progress)

    def read(self, workdir, scene):
        return read_result(workdir, scene)
