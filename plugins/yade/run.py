"""Run a generated YADE script: ``yade -n -j1 -x script.py params.json`` (no GUI, one thread)."""
from __future__ import annotations

import json
import re
import shutil
import subprocess
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..base import BlowUp, Progress, RunFailed, RunResult
from ..runner import run_program
from .script import PARAMS_FILE, RESULT_FILE, SCRIPT_FILE

__all__ = ["executable", "yade_version", "run_script", "LOG_FILE"]

LOG_FILE = "yade.log"
_CHECK = re.compile(r"^SDBD_CHECK\s+(\d+)\s+(\S+)\s+(\S+)\s+(\S+)\s+(\d+)\s+(\S+)")


def executable() -> str | None:
    return shutil.which("yade")


@lru_cache(maxsize=1)
def yade_version() -> str:
    exe = executable()
    if not exe:
        return ""
    try:
        out = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=60).stdout
    except Exception:  # pragma: no cover
        return ""
    m = re.search(r"Yade version:\s*(\S+)", out)
    return m.group(1) if m else out.strip().splitlines()[-1] if out.strip() else ""


def _engine_error(lines: list[str]) -> str:
    """YADE's own error text: the Python traceback (verbatim) or fatal lines."""
    for i, ln in enumerate(lines):
        if ln.startswith("Traceback (most recent call last)"):
            return "\n".join(lines[i:i + 60])
    errs = [ln for ln in lines if "FATAL" in ln or "Segmentation" in ln or "Assertion" in ln or "ERROR" in ln]
    return "\n".join(errs)


def run_script(workdir, timeout=None, progress=None) -> RunResult:
    wd = Path(workdir)
    info = json.loads((wd / "deck.json").read_text())
    ke_ref = info["end_criterion"].get("ke_ref_J") or json.loads((wd / PARAMS_FILE).read_text())["ke_ref"]
    exe = executable()
    if not exe:
        raise RunFailed("the yade program is not installed (apt-get install yade)")
    history: list[list] = []

    def on_line(line: str):
        m = _CHECK.match(line)
        if m:
            step, t, ke, ub, n = int(m.group(1)), float(m.group(2)), float(m.group(3)), float(m.group(4)), int(m.group(5))
            moving = float(m.group(6))
            history.append([step, t, ke, ke / ke_ref, n, moving, ub])
            if progress is not None:
                progress(Progress(step, t, ke, ke / ke_ref, n, ub, moving))

    cmd = [exe, "-n", "-j1", "-x", SCRIPT_FILE, PARAMS_FILE]
    out = run_program(cmd, wd, wd / LOG_FILE, timeout=timeout, on_line=on_line)
    lines = (wd / LOG_FILE).read_text(errors="replace").splitlines()
    err = _engine_error(lines)
    res_path = wd / RESULT_FILE
    res = json.loads(res_path.read_text()) if res_path.exists() else None
    status = res["status"] if res else "failed"
    if out.returncode != 0 and status == "settled":
        status = "failed"
    if res is None and not err:
        err = "\n".join(out.tail[-20:])
    steps = int(res["steps"]) if res else (history[-1][0] if history else 0)
    result = RunResult(
        engine="yade", returncode=out.returncode, wall_time=out.wall_time, steps=steps,
        simulated_time=float(res["time"]) if res else (history[-1][1] if history else 0.0),
        settled=status == "settled", status=status, end_criterion=dict(info["end_criterion"]),
        ke_history=[h[:6] for h in history], log_path=str(wd / LOG_FILE),
        stderr_tail="\n".join(out.tail[-30:]), message=res["message"] if res else "",
        details={"mass_properties": res.get("mass_properties") if res else None,
                 "pwave_dt": res.get("pwave_dt") if res else None,
                 "unbalanced_history": [[h[0], h[6]] for h in history],
                 "script_wall_time": res.get("wall_time") if res else None,
                 "overlap_peak": res.get("overlap_peak") if res else None,
                 "overlap_peak_definition": "largest sphere-sphere overlap during the run / (2 r1 r2 / (r1 + r2)) "
                                            "(utils.maxOverlapRatio), sampled every "
                                            f"{json.loads((wd / PARAMS_FILE).read_text()).get('overlap_every')} steps"},
        command=cmd, version=yade_version())
    result.save(wd)
    if status == "failed":
        raise RunFailed(f"YADE failed (exit code {out.returncode})", returncode=out.returncode,
                        log_path=wd / LOG_FILE, engine_error=err)
    if status == "blowup":
        raise BlowUp(f"YADE run blew up: {result.message} (log: {wd / LOG_FILE})",
                     {"message": result.message, "history_tail": history[-5:]})
    if status == "not_settled":
        last = history[-1] if history else None
        raise RunFailed(f"YADE run did not settle within max_time = {info['settings']['max_time']:g} s "
                        f"(last check: {last})", returncode=out.returncode, log_path=wd / LOG_FILE)
    return result


def run_drop_script(workdir, timeout=None) -> dict:
    """Run a drop-test script (:func:`plugins.yade.script.build_drop_script`) and write the trace
    (``trace.npz``: ``t`` s, ``vcom`` m/s, ``z`` sphere centre heights m, ``steps``)."""
    from ..drop import TRACE_FILE
    from .script import DROP_SCRIPT_FILE, DROP_TRACE_TEXT

    wd = Path(workdir)
    exe = executable()
    if not exe:
        raise RunFailed("the yade program is not installed (apt-get install yade)")
    cmd = [exe, "-n", "-j1", "-x", DROP_SCRIPT_FILE, PARAMS_FILE]
    out = run_program(cmd, wd, wd / LOG_FILE, timeout=timeout)
    lines = (wd / LOG_FILE).read_text(errors="replace").splitlines()
    res_path = wd / RESULT_FILE
    if out.returncode != 0 or not res_path.exists() or not (wd / DROP_TRACE_TEXT).exists():
        raise RunFailed(f"YADE drop test failed (exit code {out.returncode})", returncode=out.returncode,
                        log_path=wd / LOG_FILE, engine_error=_engine_error(lines) or "\n".join(out.tail[-20:]))
    res = json.loads(res_path.read_text())
    a = np.loadtxt(wd / DROP_TRACE_TEXT, ndmin=2)
    np.savez(wd / TRACE_FILE, t=a[:, 1], vcom=a[:, 2:5], z=a[:, 5:], steps=int(a[-1, 0]))
    return {"separated": bool(res.get("separated")), "version": yade_version()}
