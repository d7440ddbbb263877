"""Run a LIGGGHTS deck: ``liggghts -in deck.in -log none`` with the screen output kept as the log."""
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
from .deck import DECK_FILE, INFO_FILE

__all__ = ["executable", "liggghts_version", "run_deck", "LOG_FILE"]

LOG_FILE = "liggghts.log"
_CHECK = re.compile(r"^SDBD_CHECK\s+(\d+)\s+(\S+)\s+(\d+)\s+(\S+)")
_NUM = r"([-+0-9.eE]+|nan|-?inf)"
# step atoms ketot nfast check_dt[1] check_dt[2], then the round columns of insertion "top"/"batch"
_THERMO = re.compile(r"^\s*(\d+)\s+(\d+)\s+" + r"\s+".join([_NUM] * 4) + r"(?:\s+" + _NUM + r")*\s*$")


def executable() -> str | None:
    return shutil.which("liggghts")


@lru_cache(maxsize=1)
def liggghts_version() -> str:
    exe = executable()
    if not exe:
        return ""
    try:
        import tempfile
        with tempfile.TemporaryDirectory() as tmp:   # liggghts writes log.liggghts into its cwd
            out = subprocess.run([exe, "-h", "-log", "none"], capture_output=True, text=True, timeout=30,
                                 cwd=tmp).stdout
    except Exception:  # pragma: no cover
        return ""
    m = re.search(r"LIGGGHTS \(Version ([^,)]+)", out)
    return m.group(1).strip() if m else out.splitlines()[0] if out else ""


def _engine_error(lines: list[str]) -> str:
    """The program's own error lines, verbatim."""
    errs = [ln for ln in lines if ln.startswith("ERROR") or "ERROR:" in ln or "Segmentation" in ln
            or "signal" in ln.lower()]
    return "\n".join(errs)


def run_deck(workdir, timeout=None, progress=None) -> RunResult:
    wd = Path(workdir)
    info = json.loads((wd / INFO_FILE).read_text())
    dt = info["time_step"]["dt"]
    ke_ref = info["end_criterion"]["ke_ref_J"]
    atoms_per_body = {}
    n_bodies_total = sum(s["count"] for s in info["species"])
    exe = executable()
    if not exe:
        raise RunFailed("the liggghts program is not installed (apt-get install liggghts)")
    history: list[list] = []
    state = {"step": 0, "marker": None, "marker_line": "", "fractions": None, "natoms": 0, "inserted": None,
             "overlap_peak": None}
    n_atoms_total = info["n_atoms_total"]
    n_fixed = info["n_fixed"]
    mean_spheres = (n_atoms_total - n_fixed) / max(1, n_bodies_total)

    def on_line(line: str):
        m = _THERMO.match(line)
        if m:
            state["step"] = int(m.group(1))
            try:
                state["fractions"] = (float(m.group(5)), float(m.group(6)))
            except ValueError:
                pass
            return
        m = _CHECK.match(line)
        if m:
            natoms = int(m.group(1))
            ke = float(m.group(2))
            moving = float(m.group(4))
            step = state["step"]
            bodies = int(round((natoms - n_fixed) / mean_spheres)) if mean_spheres else 0
            history.append([step, step * dt, ke, ke / ke_ref, bodies, moving])
            if progress is not None:
                progress(Progress(step, step * dt, ke, ke / ke_ref, bodies, moving_fraction=moving))
            return
        for marker in ("SDBD_SETTLED", "SDBD_NOT_SETTLED", "SDBD_BLOWUP", "SDBD_LOST", "SDBD_INSERT_SHORT"):
            if line.startswith(marker):
                state["marker"] = marker
                state["marker_line"] = line
                return
        if line.startswith("SDBD_INSERTED"):
            state["inserted"] = line
        if line.startswith("SDBD_OVERLAP_PEAK"):
            try:        # no contact at all leaves reduce's -1e20
                state["overlap_peak"] = max(0.0, float(line.split()[1]))
            except (IndexError, ValueError):
                pass

    cmd = [exe, "-in", DECK_FILE, "-log", "none"]
    out = run_program(cmd, wd, wd / LOG_FILE, timeout=timeout, on_line=on_line)
    lines = (wd / LOG_FILE).read_text(errors="replace").splitlines()
    err = _engine_error(lines)
    done = any(ln.startswith("SDBD_DONE") for ln in lines)
    marker = state["marker"]
    status = {"SDBD_SETTLED": "settled", "SDBD_NOT_SETTLED": "not_settled", "SDBD_BLOWUP": "blowup",
              "SDBD_LOST": "blowup", "SDBD_INSERT_SHORT": "failed", None: "failed"}[marker]
    if out.returncode != 0 or err:
        status = "failed"
    steps = history[-1][0] if history else state["step"]
    result = RunResult(
        engine="liggghts", returncode=out.returncode, wall_time=out.wall_time, steps=int(steps),
        simulated_time=steps * dt, settled=status == "settled", status=status,
        end_criterion=dict(info["end_criterion"]), ke_history=history, log_path=str(wd / LOG_FILE),
        stderr_tail="\n".join(out.tail[-30:]), message=state["marker_line"],
        details={"timestep_fractions_rayleigh_hertz": state["fractions"], "inserted": state["inserted"],
                 "dump_written": done, "overlap_peak": state["overlap_peak"],
                 "overlap_peak_definition": "largest sphere-sphere overlap during the run / smallest sphere radius, "
                                            f"sampled every {info.get('overlap_sample_steps')} steps"},
        command=cmd, version=liggghts_version())
    result.save(wd)
    if status == "failed":
        if marker == "SDBD_INSERT_SHORT":
            raise RunFailed(f"LIGGGHTS could not insert every body ({state['marker_line']}); "
                            "lower insert_fraction or enlarge the base", returncode=out.returncode,
                            log_path=wd / LOG_FILE)
        raise RunFailed(f"LIGGGHTS failed (exit code {out.returncode})", returncode=out.returncode,
                        log_path=wd / LOG_FILE, engine_error=err or "\n".join(out.tail[-20:]))
    if status == "blowup":
        raise BlowUp(f"LIGGGHTS run blew up: {state['marker_line']} (log: {wd / LOG_FILE})",
                     {"marker": state["marker_line"], "history_tail": history[-5:]})
    if status == "not_settled":
        raise RunFailed(f"LIGGGHTS run did not settle within max_time = {info['settings']['max_time']:g} s "
                        f"(final kinetic energy ratio {history[-1][3] if history else float('nan'):.3e}, "
                        f"threshold {info['end_criterion']['threshold_ratio']:g})", returncode=out.returncode,
                        log_path=wd / LOG_FILE)
    return result


def _rigid_velocity(x: np.ndarray, v: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Centre-of-mass velocity (n, 3) of a rigid body from its spheres' positions ``x`` and
    velocities ``v`` (n, m, 3): the least-squares ``V, w`` of ``v_i = V + w x (x_i - X)``, ``X``
    the centre of mass fitted to ``ref`` (m, 3, template centres about the centre of mass)."""
    if x.shape[1] == 1:
        return v[:, 0, :]
    from ..dem import _kabsch
    _, com = _kabsch(ref, x)
    d = x - com[:, None, :]
    n, m = d.shape[:2]
    a = np.zeros((n, m, 3, 6))
    a[:, :, :, :3] = np.eye(3)
    # -[d]x columns: w x d = -d x w
    a[:, :, 0, 4], a[:, :, 0, 5] = d[:, :, 2], -d[:, :, 1]
    a[:, :, 1, 3], a[:, :, 1, 5] = -d[:, :, 2], d[:, :, 0]
    a[:, :, 2, 3], a[:, :, 2, 4] = d[:, :, 1], -d[:, :, 0]
    sol = np.einsum("nij,nj->ni", np.linalg.pinv(a.reshape(n, 3 * m, 6)), v.reshape(n, 3 * m))
    return sol[:, :3]


def run_drop_deck(workdir, setup: dict, timeout=None) -> dict:
    """Run a drop-test deck (:func:`plugins.liggghts.deck.build_drop_deck`) and write the trace
    (``trace.npz``: ``t`` s, ``vcom`` m/s, ``z`` sphere centre heights m, ``steps``)."""
    from ..drop import TRACE_FILE
    from .deck import DROP_DECK_FILE, DROP_DUMP_FILE

    wd = Path(workdir)
    exe = executable()
    if not exe:
        raise RunFailed("the liggghts program is not installed (apt-get install liggghts)")
    cmd = [exe, "-in", DROP_DECK_FILE, "-log", "none"]
    out = run_program(cmd, wd, wd / LOG_FILE, timeout=timeout)
    lines = (wd / LOG_FILE).read_text(errors="replace").splitlines()
    err = _engine_error(lines)
    if out.returncode != 0 or err or not any(ln.startswith("SDBD_DONE") for ln in lines):
        raise RunFailed(f"LIGGGHTS drop test failed (exit code {out.returncode})", returncode=out.returncode,
                        log_path=wd / LOG_FILE, engine_error=err or "\n".join(out.tail[-20:]))
    m = len(setup["radii"])
    steps, rows = [], []
    with open(wd / DROP_DUMP_FILE) as f:
        text = f.read().split("ITEM: TIMESTEP\n")[1:]
    for frame in text:
        parts = frame.split("\n")
        if int(parts[2]) != m:
            continue                                  # before the insertion
        arr = np.array([[float(v) for v in ln.split()] for ln in parts[8:8 + m]])
        steps.append(int(parts[0]))
        rows.append(arr[np.argsort(arr[:, 0])])
    if len(rows) < 2:
        raise RunFailed(f"LIGGGHTS drop test: the dump in {wd} holds fewer than two frames with the body")
    a = np.stack(rows)
    vcom = _rigid_velocity(a[:, :, 1:4], a[:, :, 4:7], setup["centers"])
    st = np.asarray(steps)
    np.savez(wd / TRACE_FILE, t=st * setup["dt"], vcom=vcom, z=a[:, :, 3], steps=int(st[-1]))
    return {"separated": any(ln.startswith("SDBD_DROP_SEPARATED") for ln in lines), "version": liggghts_version()}
