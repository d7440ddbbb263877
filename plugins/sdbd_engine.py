"""SDBD itself as an engine, so a report treats SDBD, LIGGGHTS and YADE alike.

``export`` writes ``scene.json``; ``run`` runs :func:`sdbd.deposit` in this process (there is no
external program) and saves ``packing.npz`` and ``run.json``; ``read`` loads ``packing.npz``.
DEM settings do not apply and are recorded only.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

from .base import DEMSettings, Engine, EngineError, Progress, RunFailed, RunResult

__all__ = ["SDBDEngine"]

PACKING_FILE = "packing.npz"


def _deposit_function():
    try:
        import sdbd
        fn = getattr(sdbd, "deposit", None)
        if fn is None:
            from sdbd.deposit import deposit as fn  # type: ignore
        return fn
    except ImportError as exc:
        raise EngineError(f"the SDBD engine (sdbd.deposit) is not importable: {exc}") from exc


class SDBDEngine(Engine):
    name = "sdbd"

    @classmethod
    def available(cls) -> bool:
        try:
            _deposit_function()
            return True
        except Exception:
            return False

    @classmethod
    def unavailable_reason(cls) -> str:
        try:
            _deposit_function()
            return ""
        except Exception as exc:
            return str(exc)

    @classmethod
    def version(cls) -> str:
        try:
            from importlib.metadata import version
            return version("sdbd")
        except Exception:
            return "unknown"

    def export(self, scene, workdir, settings: DEMSettings | None = None) -> Path:
        wd = Path(workdir)
        wd.mkdir(parents=True, exist_ok=True)
        p = wd / "scene.json"
        p.write_text(scene.to_json())
        (wd / PACKING_FILE).unlink(missing_ok=True)
        return p

    def run(self, scene, workdir, settings: DEMSettings | None = None, timeout=None, progress=None) -> RunResult:
        wd = Path(workdir)
        if not (wd / "scene.json").exists():
            self.export(scene, wd, settings)
        deposit = _deposit_function()
        t0 = time.perf_counter()
        try:
            packing = deposit(scene)
        except Exception as exc:
            rr = RunResult("sdbd", None, time.perf_counter() - t0, 0, 0.0, False, "failed", {"kind": "all bodies frozen"},
                           [], "", message=f"{type(exc).__name__}: {exc}")
            rr.save(wd)
            raise RunFailed(f"sdbd.deposit failed: {type(exc).__name__}: {exc}") from exc
        wall = time.perf_counter() - t0
        packing.save(wd / PACKING_FILE)
        n = packing.n_bodies
        if progress is not None:
            progress(Progress(n, 0.0, 0.0, 0.0, n))
        rr = RunResult("sdbd", 0, wall, n, 0.0, True, "settled",
                       {"kind": "every body frozen (no dynamics)"}, [], "", version=self.version(),
                       details={"settings_ignored": (settings or DEMSettings()).to_dict()})
        rr.save(wd)
        return rr

    def read(self, workdir, scene):
        from sdbd.packing import Packing

        wd = Path(workdir)
        p = wd / PACKING_FILE
        if not p.exists():
            raise EngineError(f"{wd} holds no SDBD result ({PACKING_FILE}); run first")
        packing = Packing.load(p)
        if packing.n_bodies != scene.count:
            raise EngineError(f"{p}: {packing.n_bodies} bodies, the scene has {scene.count}")
        rr = json.loads((wd / "run.json").read_text()) if (wd / "run.json").exists() else {}
        packing.meta.setdefault("run", {k: v for k, v in rr.items() if k != "ke_history"})
        return packing
