"""Measure how LIGGGHTS and YADE would estimate a template's mass properties themselves.

The exporters never rely on these estimates (LIGGGHTS gets the exact mass and inertia tensor,
YADE's clump mass and principal moments are overwritten), but the difference is what a user of
either program would get by default, so it is measured and reported:

* LIGGGHTS ``particletemplate/multisphere`` without ``mass``/``inertia_tensor`` estimates mass,
  centre of mass and inertia by Monte Carlo with ``ntry`` samples: :func:`liggghts_montecarlo`.
* YADE ``appendClumped`` estimates them on a grid with ``discretization`` cells per bounding-box
  length (or, with 0, sums the members as if they did not overlap): :func:`yade_clump`.

Both return relative differences to the template's exact (or QMC) union values.
"""
from __future__ import annotations

import json
import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from .base import EngineError

__all__ = ["liggghts_montecarlo", "yade_clump"]


def _exact(template, density, length_unit):
    s = length_unit
    mass = density * template.volume * s**3
    inertia = density * np.asarray(template.inertia) * s**5
    return mass, inertia


def liggghts_montecarlo(template, ntry: int = 1_000_000, density: float = 2500.0, length_unit: float = 1e-3,
                        seed: int = 15485863, timeout: float = 120) -> dict:
    """Run LIGGGHTS' Monte Carlo template estimate for ``template`` and compare with the exact values.

    Returns ``mass_rel_diff``, ``inertia_rel_diff`` (largest principal-moment difference relative
    to the largest moment), ``tensor_rel_diff`` (largest tensor element difference relative to the
    largest moment), the raw values, and ``ntry``.
    """
    from .liggghts.run import executable

    exe = executable()
    if not exe:
        raise EngineError("the liggghts program is not installed")
    if template.is_sphere:
        raise EngineError("LIGGGHTS multisphere templates need at least two spheres")
    c = np.asarray(template.centers) * length_unit
    r = np.asarray(template.radii) * length_unit
    ext = float(np.max(np.abs(c)) + r.max()) * 4
    sph = " ".join(f"{x!r} {y!r} {z!r} {rr!r}" for (x, y, z), rr in zip(c.tolist(), r.tolist()))
    deck = "\n".join([
        "atom_style sphere", "atom_modify map array", "units si", "boundary f f f",
        f"region b block {-ext!r} {ext!r} {-ext!r} {ext!r} {-ext!r} {ext!r} units box", "create_box 1 b",
        f"fix t all particletemplate/multisphere {seed} atom_type 1 density constant {density!r} "
        f"nspheres {template.n_spheres} ntry {int(ntry)} spheres {sph} type 1",
        'print "SDBD_DONE"', ""])
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "mc.in").write_text(deck)
        # the template's properties are printed to the log file only
        out = subprocess.run([exe, "-in", "mc.in", "-log", "mc.log"], cwd=tmp, capture_output=True, text=True,
                             timeout=timeout)
        log = Path(tmp) / "mc.log"
        text = out.stdout + out.stderr + (log.read_text(errors="replace") if log.exists() else "")
    if out.returncode != 0 or "SDBD_DONE" not in text:
        raise EngineError("LIGGGHTS template estimate failed:\n" + "\n".join(
            ln for ln in text.splitlines() if "ERROR" in ln))
    m = re.search(r"mass = ([-+0-9.eE]+)", text)
    pm = re.search(r"Principal moments of inertia_: ([-+0-9.eE]+), ([-+0-9.eE]+), ([-+0-9.eE]+)", text)
    rows = re.findall(r"Inertia tensor: ([-+0-9.eE]+), ([-+0-9.eE]+), ([-+0-9.eE]+)", text)
    if not (m and pm and len(rows) >= 3):
        raise EngineError("LIGGGHTS did not print the template's mass properties")
    mass = float(m.group(1))
    principal = np.sort([float(v) for v in pm.groups()])
    tensor = np.array([[float(v) for v in row] for row in rows[:3]])
    m0, i0 = _exact(template, density, length_unit)
    p0 = np.sort(np.linalg.eigvalsh(i0))
    scale = float(p0.max())
    return {"ntry": int(ntry), "mass": mass, "exact_mass": m0, "mass_rel_diff": mass / m0 - 1.0,
            "principal": principal.tolist(), "exact_principal": p0.tolist(),
            "inertia_rel_diff": float(np.max(np.abs(principal - p0)) / scale),
            "tensor_rel_diff": float(np.max(np.abs(tensor - i0)) / scale),
            "note": "LIGGGHTS re-centres the spheres at its Monte Carlo centre of mass; the tensor is "
                    "compared in the template frame"}


_YADE_SCRIPT = r'''
import json, sys, math
from yade import *
P = json.load(open(sys.argv[1]))
O.materials.append(FrictMat(density=P["rho"]))
out = []
for q in P["quats"]:
    w, x, y, z = q
    R = [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
    sph = [sphere([sum(R[i][k] * c[k] for k in range(3)) for i in range(3)], r)
           for c, r in zip(P["centers"], P["radii"])]
    cid, mids = O.bodies.appendClumped(sph, discretization=P["disc"])
    st = O.bodies[cid].state
    out.append({"mass": st.mass, "inertia": [st.inertia[i] for i in range(3)], "pos": [st.pos[i] for i in range(3)]})
    for i in mids + [cid]:
        O.bodies.erase(i)
json.dump(out, open("out.json", "w"))
print("SDBD_DONE", flush=True)
'''


def yade_clump(template, discretization: int = 30, density: float = 2500.0, length_unit: float = 1e-3,
               n_orientations: int = 8, seed: int = 0, timeout: float = 180) -> dict:
    """YADE's own clump mass properties for ``template`` at a few random orientations, compared
    with the exact values: largest relative mass difference, principal-moment difference
    (relative to the largest moment) and centre-of-mass offset (relative to the body size)."""
    from .dem import random_quaternions
    from .yade.run import executable

    exe = executable()
    if not exe:
        raise EngineError("the yade program is not installed")
    q = random_quaternions(n_orientations, np.random.default_rng(seed))
    params = {"rho": density, "disc": int(discretization), "quats": q.tolist(),
              "centers": (np.asarray(template.centers) * length_unit).tolist(),
              "radii": (np.asarray(template.radii) * length_unit).tolist()}
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "s.py").write_text(_YADE_SCRIPT)
        (Path(tmp) / "p.json").write_text(json.dumps(params))
        out = subprocess.run([exe, "-n", "-j1", "-x", "s.py", "p.json"], cwd=tmp, capture_output=True, text=True,
                             timeout=timeout)
        res_path = Path(tmp) / "out.json"
        if out.returncode != 0 or not res_path.exists():
            raise EngineError("YADE clump estimate failed:\n" + (out.stdout + out.stderr)[-2000:])
        res = json.loads(res_path.read_text())
    m0, i0 = _exact(template, density, length_unit)
    p0 = np.sort(np.linalg.eigvalsh(i0))
    size = 2 * template.bounding_radius * length_unit
    mass = np.array([r["mass"] for r in res])
    prin = np.array([np.sort(r["inertia"]) for r in res])
    com = np.array([np.linalg.norm(r["pos"]) for r in res])
    return {"discretization": int(discretization), "n_orientations": n_orientations,
            "exact_mass": m0, "mass": mass.tolist(),
            "mass_rel_diff": float(mass[np.argmax(np.abs(mass / m0 - 1))] / m0 - 1.0),
            "inertia_rel_diff": float(np.max(np.abs(prin - p0[None, :])) / p0.max()),
            "com_offset_rel": float(com.max() / size)}
