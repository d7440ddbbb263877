"""A standalone YADE script for one :class:`sdbd.Scene`.

The script runs under Debian's ``/usr/bin/python3`` inside YADE (``yade -n -j1 -x script.py
params.json``), so it uses nothing from this package: every number it needs is in
``params.json`` (SI units), written next to it.  Only the parts a scene needs are generated: no
wall code for a scene without walls, no clump code for spheres, no rain code for rounds, no
rolling-resistance law without rolling friction.

Insertion ``top``/``batch``: a ``PyRunner`` enters one round every ``round_every`` steps at the
poses of :func:`plugins.dem.entry_poses` (the same as LIGGGHTS'), shifted to ``entry_gap`` above the bed top it
measures first (the highest sphere top among slow body spheres), and records each round in
``result.json`` (``rounds``).

Model: Hertz–Mindlin contacts (``Ip2_FrictMat_FrictMat_MindlinPhys``,
``Law2_ScGeom_MindlinPhys_Mindlin``) following ``docs/contact-physics.md``: viscous damping
``2 beta sqrt(m* k)`` in the normal and the shear direction (``betan = betas``, from the scene's
restitution), a clump member's contact damped with the whole clump's mass (member
``state.mass``), rolling-moment cap ``eta = mu_r / 2``; no numerical damping unless
``settings.yade_damping`` asks for it.  Clumps by ``appendClumped`` with
``discretization`` (so YADE finds centre of mass and principal axes of the union, not of the
overlapping members), after which mass and principal moments are overwritten with the template's
exact values and YADE's own estimate is recorded.  Periodic scenes use a periodic cell with a very
tall z period and a fixed box reaching 100 periods either side as floor (an infinite ``utils.wall`` in a
periodic cell aborts the collider).  Bodies start at least one sphere radius away from every
wall: YADE 2023.02a's periodic collider missed the floor contact of bodies whose bounds already
overlapped such a box at the first step (they fell through).

Output: ``result.json`` (status, steps, kinetic-energy history, mass-property differences) and
``spheres.txt`` (one line per sphere: body, member, species, x, y, z, r; metres, positions
unwrapped).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..base import DEMSettings, EngineError
from ..dem import (GRAVITY, ROUND_MODES, START_FILE, start_settle_delay, end_criterion, engine_restitution, insertion_plan, mass_properties,
                   overlap_sample_steps, rain_sequence, entry_poses, ENTRY_STREAM, settle_speed, simulated_time_limit,
                   species_plan, time_step)

__all__ = ["build_script", "write_script", "SCRIPT_FILE", "PARAMS_FILE", "RESULT_FILE", "SPHERES_FILE"]

SCRIPT_FILE = "script.py"
PARAMS_FILE = "params.json"
RESULT_FILE = "result.json"
SPHERES_FILE = "spheres.txt"
#: the bodies as placed, before the first step of a run from given poses
START_SPHERES_FILE = "start_spheres.txt"


_HEAD = '''\
# sdbd -> YADE script (generated; do not edit).  Run: yade -n -j1 -x script.py params.json
# SI units (m, kg, s).  {scene}
import json, math, sys, time
from yade import *
from yade import utils

P = json.load(open(sys.argv[1] if len(sys.argv) > 1 else "params.json"))
T0 = time.time()
RESULT = {{"status": "failed", "message": "", "history": [], "mass_properties": {{}}}}


def write_spheres(path):
    with open(path, "w") as f:
        f.write("# body member species x y z r  (SI, unwrapped)\\n")
        for k, (cid, members, sp) in enumerate(BODIES):
            for j, mid in enumerate(members):
                b = O.bodies[mid]
                p = b.state.pos
                f.write("%d %d %d %.17g %.17g %.17g %.17g\\n" % (k, j, sp, p[0], p[1], p[2], b.shape.radius))


def finish(status, message=""):
    try:
        RESULT["pwave_dt"] = utils.PWaveTimeStep()
    except Exception:
        RESULT["pwave_dt"] = None
    RESULT["status"] = status
    RESULT["message"] = message
    RESULT["steps"] = O.iter
    RESULT["time"] = O.time
    RESULT["wall_time"] = time.time() - T0
    write_spheres("spheres.txt")
    with open("result.json", "w") as f:
        json.dump(RESULT, f)
    print("SDBD_" + status.upper(), message, flush=True)


mat = O.materials.append(FrictMat(young=P["E"], poisson=P["nu"], density=P["rho"],
                                  frictionAngle=math.atan(P["mu"]), label="grains"))
BODIES = []          # (root id, member ids, species), in insertion order
'''

_PERIODIC_CELL = '''
# periodic cell: x/y periods of the scene (or wide where the scene is walled), very tall z period
O.periodic = True
O.cell.setBox(*P["cell"])
'''

_WALLS = '''
# walls as fixed boxes (a box larger than a periodic period needs allowBiggerThanPeriod), of a material whose
# box-sphere Hertz contact (radius r/2 in YADE) has the stiffnesses of a sphere on a plane (radius r)
wall_mat = O.materials.append(FrictMat(young=P["wall_E"], poisson=P["wall_nu"], density=P["rho"],
                                       frictionAngle=math.atan(P["mu"]), label="walls"))
WALL_IDS = [O.bodies.append(utils.box(center=w["center"], extents=w["extents"], fixed=True, material=wall_mat))
            for w in P["walls"]]
'''


def plane_material(youngs_modulus: float, poisson_ratio: float) -> tuple[float, float]:
    """Young's modulus (Pa) and Poisson ratio of YADE's wall boxes.

    YADE's box-sphere contact enters ``Ip2_FrictMat_FrictMat_MindlinPhys`` with the Hertz radius
    ``R = r/2`` (the box counted as a sphere of the same radius), where a sphere on a plane has
    ``R = r`` (LIGGGHTS' walls).  YADE combines ``E* = Ea Eb / ((1 - va^2) Eb + (1 - vb^2) Ea)``,
    ``G = (Ga + Gb) / 2`` and ``v = (va + vb) / 2`` into ``kn ~ E* sqrt(R)``, ``ks ~ G sqrt(R) / (2 - v)``;
    the wall's ``(E_w, v_w)`` solving ``E* sqrt(r/2) = E / (2 (1 - v^2)) sqrt(r)`` and
    ``G sqrt(r/2) / (2 - v) = G_plane sqrt(r)`` (both stiffnesses of the plane contact, same damping
    and friction) is, with ``k = 1 / ((sqrt2 - 1)(1 - v))`` and ``c = sqrt2 / (2 - v)``::

        v_w = (c (4 - v) - 1 - k) / (c - k),   E_w = E (1 - v_w^2) / ((sqrt2 - 1)(1 - v^2))

    (``v = 0.3`` gives ``v_w = 0.524``, ``E_w = 1.93 E``: a numerical device, not a physical solid).
    """
    v = float(poisson_ratio)
    s2 = math.sqrt(2.0)
    k = 1.0 / ((s2 - 1.0) * (1.0 - v))
    c = s2 / (2.0 - v)
    v_w = (c * (4.0 - v) - 1.0 - k) / (c - k)
    return youngs_modulus * (1.0 - v_w**2) / ((s2 - 1.0) * (1.0 - v * v)), v_w

_FIXED = '''
# fixed boundary spheres of the scene
for c, r in zip(P["fixed_centers"], P["fixed_radii"]):
    O.bodies.append(sphere(c, r, fixed=True, material=mat))
'''

_BODY_SPHERE_ONLY = '''

def add_body(k, c0=None):
    sp = P["body_species"][k]
    S = P["species"][sp]
    bid = O.bodies.append(sphere(c0 or P["body_pos"][k], S["radii"][0], material=mat))
    O.bodies[bid].state.vel = Vector3(0, 0, -P["v0"])
    BODIES.append((bid, [bid], sp))
'''

_BODY_CLUMPS = '''

def rotate(q, v):
    w, x, y, z = q
    # v' = q v q*, written out
    tx = 2 * (y * v[2] - z * v[1]); ty = 2 * (z * v[0] - x * v[2]); tz = 2 * (x * v[1] - y * v[0])
    return (v[0] + w * tx + (y * tz - z * ty), v[1] + w * ty + (z * tx - x * tz), v[2] + w * tz + (x * ty - y * tx))


def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def transpose(a):
    return [[a[j][i] for j in range(3)] for i in range(3)]


def qmat(q):
    w, x, y, z = q
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]


MP = RESULT["mass_properties"]


def add_body(k, c0=None):
    sp = P["body_species"][k]
    S = P["species"][sp]
    q = P["body_quat"][k]
    c0 = c0 or P["body_pos"][k]
    if S["n"] == 1:
        bid = O.bodies.append(sphere(c0, S["radii"][0], material=mat))
        O.bodies[bid].state.vel = Vector3(0, 0, -P["v0"])
        BODIES.append((bid, [bid], sp))
        return
    members = []
    for c, r in zip(S["centers"], S["radii"]):
        d = rotate(q, c)
        members.append(sphere((c0[0] + d[0], c0[1] + d[1], c0[2] + d[2]), r, material=mat))
    cid, mids = O.bodies.appendClumped(members, discretization=P["discretization"])
    b = O.bodies[cid]
    st = b.state
    # exact inertia of the template, in YADE's principal frame of this clump
    R = qmat(q)
    Iw = matmul(matmul(R, S["inertia"]), transpose(R))
    o = st.ori
    Ry = [[o.toRotationMatrix()[i, j] for j in range(3)] for i in range(3)]
    Iy = matmul(matmul(transpose(Ry), Iw), Ry)
    diag = [Iy[0][0], Iy[1][1], Iy[2][2]]
    off = max(abs(Iy[i][j]) for i in range(3) for j in range(3) if i != j) / max(diag)
    m = MP.setdefault(str(sp), {"yade_mass_rel_diff": 0.0, "yade_inertia_rel_diff": 0.0,
                                "com_offset_rel": 0.0, "axes_offdiag_rel": 0.0, "n": 0})
    m["n"] += 1
    m["yade_mass_rel_diff"] = max(m["yade_mass_rel_diff"], abs(st.mass / S["mass"] - 1.0), key=abs)
    ir = max(abs(st.inertia[i] / diag[i] - 1.0) for i in range(3))
    m["yade_inertia_rel_diff"] = max(m["yade_inertia_rel_diff"], ir)
    dc = math.sqrt(sum((st.pos[i] - c0[i]) ** 2 for i in range(3)))
    m["com_offset_rel"] = max(m["com_offset_rel"], dc / S["size"])
    m["axes_offdiag_rel"] = max(m["axes_offdiag_rel"], off)
    m["yade_mass_last"] = st.mass
    m["exact_mass"] = S["mass"]
    st.mass = S["mass"]
    st.inertia = Vector3(*diag)
    # contact physics: a member's contact is damped with the whole body's mass (as in LIGGGHTS'
    # multisphere); members are not integrated on their own, their mass enters only the damping
    for mid in mids:
        O.bodies[mid].state.mass = S["mass"]
    st.vel = Vector3(0, 0, -P["v0"])
    BODIES.append((cid, list(mids), sp))
'''

_ENGINES = '''
ROLL = P["rolling"]
geom = [Ig2_Sphere_Sphere_ScGeom6D() if ROLL else Ig2_Sphere_Sphere_ScGeom()]
bounds = [Bo1_Sphere_Aabb()]
if P["walls"]:
    geom.append(Ig2_Box_Sphere_ScGeom6D() if ROLL else Ig2_Box_Sphere_ScGeom())
    bounds.append(Bo1_Box_Aabb())
# viscous damping 2 beta sqrt(m* k) in both directions, beta = sqrt(5/6) (-ln e) / sqrt(ln^2 e + pi^2), k the
# tangent normal / shear stiffness: LIGGGHTS' Hertz damping (YADE's en/es would damp shear with cs = cn); the
# normal force is cut off at zero, and P["e"] is the coefficient that makes such a contact rebound at P["e_nominal"]
LOG_E = math.log(P["e"])
BETA = math.sqrt(5.0 / 6.0) * -LOG_E / math.sqrt(LOG_E ** 2 + math.pi ** 2)
ip2 = Ip2_FrictMat_FrictMat_MindlinPhys(betan=MatchMaker(algo="val", val=BETA), betas=MatchMaker(algo="val", val=BETA))
law = Law2_ScGeom_MindlinPhys_Mindlin()
if ROLL:
    ip2.krot = ROLL["krot"]
    ip2.eta = ROLL["eta"]
    law.includeMoment = True
O.engines = [
    ForceResetter(),
    InsertionSortCollider(bounds, allowBiggerThanPeriod=P["periodic"]),
    InteractionLoop(geom, [ip2], [law]),
    NewtonIntegrator(gravity=(0, 0, -P["g"]), damping=P["damping"]),
]
O.dt = P["dt"]
'''

_RAIN = '''
NEXT = [0]


def rain():
    t = O.time
    while NEXT[0] < len(P["body_species"]) and P["body_time"][NEXT[0]] <= t + 0.5 * O.dt:
        add_body(NEXT[0])
        NEXT[0] += 1


O.engines = O.engines + [PyRunner(command="rain()", iterPeriod=P["rain_every"])]
rain()
'''

_ROUNDS = '''
ROUND = [0]
# one row per round: k, time, z_top, entering spheres, lowest entering sphere centre, mean vz of the
# entering bodies, spheres of earlier rounds already in the round's region (SI)
RESULT["rounds"] = []


def bed_top():
    """Highest sphere top among the slow spheres of bodies (the floor when there are none)."""
    v2 = P["slow_speed"] ** 2
    top = P["base_top"]
    for _, members, _ in BODIES:
        for mid in members:
            b = O.bodies[mid]
            if b.state.vel.squaredNorm() < v2:
                top = max(top, b.state.pos[2] + b.shape.radius)
    return top


def enter_round():
    n = len(P["body_species"])
    first = ROUND[0] * P["round_size"]
    if first >= n:
        return
    top = bed_top()
    z0 = top + P["entry_gap"] + P["half_extent"]
    before = len(BODIES)
    # spheres already in the round's region (still falling): the round time should leave none
    in_region = sum(1 for _, members, _ in BODIES for mid in members
                    if O.bodies[mid].state.pos[2] + O.bodies[mid].shape.radius > top + P["entry_gap"])
    for i in range(first, min(first + P["round_size"], n)):
        o = P["body_offset"][i]
        add_body(i, (o[0], o[1], z0 + o[2]))
    mids = [mid for _, members, _ in BODIES[before:] for mid in members]
    zmin = min(O.bodies[mid].state.pos[2] for mid in mids)
    # a clump's members take its velocity at the next step: read the clumps' own
    vz = sum(O.bodies[cid].state.vel[2] for cid, _, _ in BODIES[before:]) / (len(BODIES) - before)
    RESULT["rounds"].append([ROUND[0], O.time, top, len(mids), zmin, vz, in_region])
    ROUND[0] += 1


enter_round()
O.engines = O.engines + [PyRunner(command="enter_round()", iterPeriod=P["round_every"])]
'''

_START = '''
# the bodies at their given poses, at rest (P["v0"] = 0), in body order
for k in range(len(P["body_species"])):
    add_body(k)
write_spheres("start_spheres.txt")
'''

# YADE's periodic collider misses the contacts of bodies whose bounds already overlap a box larger than the
# period at its first (full) sort: bodies resting on the floor fall through it.  The walls therefore stand
# P["wall_retreat"] away from the bed, outside every bound, for the first step (in which a body falls by
# g dt^2 / 2, about 1e-7 sphere radii), and are then moved into place; the collider meets the new overlaps
# as it meets those of moving bodies.
_START_WALLS = '''
for wid, w in zip(WALL_IDS, P["walls"]):
    O.bodies[wid].state.pos = Vector3(*[c - (w["sign"] * P["wall_retreat"] if a == w["axis"] else 0.0)
                                        for a, c in enumerate(w["center"])])
O.run(1, True)
for wid, w in zip(WALL_IDS, P["walls"]):
    O.bodies[wid].state.pos = Vector3(*w["center"])
'''

_LOOP = '''
# largest sphere-sphere overlap of the run, relative to the pair's 2 r1 r2 / (r1 + r2), every few steps
RESULT["overlap_peak"] = 0.0


def track_overlap():
    try:
        RESULT["overlap_peak"] = max(RESULT["overlap_peak"], utils.maxOverlapRatio())
    except Exception:       # no sphere-sphere contact yet
        pass


O.engines = O.engines + [PyRunner(command="track_overlap()", iterPeriod=P["overlap_every"])]
N = len(P["body_species"])
crit = P["criterion"]
nok = 0
status, message = "not_settled", "not settled within max_time"
roots = None
for check in range(P["max_checks"]):
    O.run(P["check_steps"], True)
    ke = utils.kineticEnergy()
    try:
        ub = utils.unbalancedForce() if O.interactions.countReal() else float("nan")
    except Exception:
        ub = float("nan")
    n_in = len(BODIES)
    v2 = P["settle_speed"] ** 2
    n_fast = sum(1 for _, members, _ in BODIES for mid in members if O.bodies[mid].state.vel.squaredNorm() > v2)
    moving = n_fast / float(P["n_spheres"])
    RESULT["history"].append([O.iter, O.time, ke, ke / P["ke_ref"], n_in, ub, moving])
    print("SDBD_CHECK %d %.9g %.9g %.9g %d %.9g" % (O.iter, O.time, ke, ub, n_in, moving), flush=True)
    if not (ke == ke) or ke > P["energy_blowup"]:
        status, message = "blowup", "kinetic energy %.4e J above the bound %.4e J" % (ke, P["energy_blowup"])
        break
    lost = [k for k, (cid, _, _) in enumerate(BODIES)
            if not all(v == v for v in O.bodies[cid].state.pos) or O.bodies[cid].state.pos[2] < P["z_lost"]
            or any(not (lo <= O.bodies[cid].state.pos[a] <= hi) for a, lo, hi in P["bounds"])]
    if lost:
        pos = O.bodies[BODIES[lost[0]][0]].state.pos
        status, message = "blowup", ("lost bodies: %d left the domain (first %d, at x y z = %.4g %.4g %.4g m)"
                                     % (len(lost), lost[0], pos[0], pos[1], pos[2]))
        break
    value = ke / P["ke_ref"] if crit == "ke" else ub
    thr = P["threshold"]
    ok = value == value and value < thr
    if crit == "ke" and P["moving_fraction"] > 0 and moving <= P["moving_fraction"]:
        ok = True
    if n_in == N and ok and O.time >= P["settle_after"]:
        nok += 1
    else:
        nok = 0
    if nok >= P["settle_checks"]:
        status, message = "settled", "%s %.4e (threshold %.4e), moving fraction %.4g, at %d consecutive checks" % (
            crit, value, thr, moving, nok)
        break
finish(status, message)
'''


#: half-width of a wall box across a periodic axis, in periods
FLOOR_PERIODS = 100.0


def _walls_for_yade(scene, plan, L: float, thick: float, cell):
    """Fixed boxes standing for the scene's walls (SI)."""
    walls = []
    span_hi = [scene.base[0], scene.base[1], plan.domain_top]
    for ax, coord, sign in plan.wall_axes:
        ax = int(ax)
        center = [0.0, 0.0, 0.0]
        ext = [0.0, 0.0, 0.0]
        for a in range(3):
            if a == ax:
                center[a] = (coord - sign * thick / 2) * L
                ext[a] = thick / 2 * L
            elif a < 2 and scene.periodic[a]:
                # positions in a periodic cell are unwrapped: a body that has bounced or rolled
                # across periods is met by the box only while it is above it (a rod entering ten
                # extents above the bed wandered 2.3 periods away and fell through a box of
                # half-width 2 periods), so the box reaches far beyond any such walk
                center[a] = 0.5 * scene.base[a] * L
                ext[a] = FLOOR_PERIODS * scene.base[a] * L
            else:
                center[a] = 0.5 * span_hi[a] * L
                ext[a] = (0.5 * span_hi[a] + 2 * thick) * L
        walls.append({"center": center, "extents": ext, "axis": ax, "plane": coord * L, "sign": sign})
    return walls


def _rolling_params(mat, r_min: float, mean_mass: float):
    """YADE's moment-law parameters for a material with rolling friction (None without)."""
    if not mat.rolling_friction > 0:
        return None
    # krot: EPSD rolling stiffness 2.25 k_n mu_r^2 R*^2 at the Hertz stiffness of a contact of two of
    # the smallest spheres carrying the mean body weight (YADE's krot is one number per run).
    r_eff = r_min / 2
    e_eff = mat.youngs_modulus / (2 * (1 - mat.poisson_ratio**2))
    force = mean_mass * GRAVITY
    delta = (3 * force / (4 * e_eff * math.sqrt(r_eff))) ** (2.0 / 3.0)
    kn = 2 * e_eff * math.sqrt(r_eff * delta)
    # YADE caps the rolling moment at eta (r1 + r2) / 2 Fn, LIGGGHTS' epsd at mu_r R* Fn (R* = r1 r2 / (r1 + r2)):
    # eta = mu_r / 2 gives LIGGGHTS' cap for two equal spheres
    return {"krot": 2.25 * kn * mat.rolling_friction**2 * r_eff**2, "eta": 0.5 * mat.rolling_friction,
            "note": "YADE Mindlin moment law; krot from the EPSD formula at the mean-weight contact, "
                    "eta = mu_r / 2 (the epsd cap mu_r R* Fn for equal spheres)"}


def build_script(scene, settings: DEMSettings | None = None, start=None) -> tuple[str, dict]:
    """Script text and the parameter dict (JSON-serialisable, SI units).

    With ``start`` (a :class:`plugins.dem.StartState`) the bodies are not poured: they are placed
    at their given poses, at rest, and settle under gravity; the placed spheres are written to
    ``start_spheres.txt`` before the first step.
    """
    settings = settings or DEMSettings()
    if settings.threads != 1:
        raise EngineError("YADE runs use one thread (-j1): -j2 was not reproducible")
    mat = scene.material
    L = scene.length_unit
    species, body_species, sp_info = species_plan(scene, settings, start)
    plan = insertion_plan(scene, settings, species, start)
    ts = time_step(scene, settings, species, plan)
    dt = ts["dt"]
    rounds = start is None and settings.insertion in ROUND_MODES
    times = None
    v0 = settings.insert_velocity if start is None else 0.0
    if start is not None:
        pos, quat = start.com, start.quat
    elif rounds:
        pos, quat = entry_poses(scene, settings, plan, species, body_species)
    else:
        rng = np.random.default_rng([settings.engine_seed(scene), ENTRY_STREAM])
        pos, quat, times = rain_sequence(scene, plan, species, body_species, rng, settings.insert_velocity)
    check_steps = max(1, int(round(settings.check_interval / dt)))
    # the settle checks run from the start: the rounds' time is added to max_time
    max_time = simulated_time_limit(settings, plan) if rounds else settings.max_time
    max_checks = int(math.ceil(max_time / (check_steps * dt)))
    rb = max(sp.bounding_radius for sp in species)
    thick = max(2.0 * rb, 1.0)
    periodic = any(scene.periodic)
    cell = None
    if periodic:
        cell = [scene.base[a] * L if scene.periodic[a] else (scene.base[a] + 8 * rb + 4 * thick) * L
                for a in (0, 1)]
        cell.append(max(20.0 * plan.domain_top, 200.0 * rb) * L)
    walls = _walls_for_yade(scene, plan, L, thick, cell)
    sp_out = []
    for sp in species:
        mass, inertia = mass_properties(sp, mat.density, L)
        sp_out.append({"index": sp.index, "component": sp.component, "scale": sp.scale, "count": sp.count,
                       "n": sp.n_spheres, "centers": sp.centers(L).tolist(), "radii": sp.radii(L).tolist(),
                       "mass": mass, "inertia": inertia.tolist(), "size": 2 * sp.bounding_radius * L,
                       "template": sp.template.name})
    rolling = _rolling_params(mat, ts["r_min"], plan.mean_mass)
    wall_e, wall_nu = plane_material(mat.youngs_modulus, mat.poisson_ratio)
    bounds = []
    margin = 4 * rb
    for a in (0, 1):
        if not scene.periodic[a]:
            bounds.append([a, -margin * L, (scene.base[a] + margin) * L])
    bounds.append([2, -1e30, (plan.domain_top + 50 * rb) * L])
    params = {
        "E": mat.youngs_modulus, "nu": mat.poisson_ratio, "rho": mat.density, "mu": mat.friction,
        "e": engine_restitution(mat.restitution), "e_nominal": mat.restitution, "wall_E": wall_e, "wall_nu": wall_nu,
        "g": GRAVITY, "dt": dt, "damping": settings.yade_damping,
        "discretization": settings.yade_discretization, "rolling": rolling,
        "periodic": periodic, "cell": cell, "walls": walls,
        "fixed_centers": (scene.fixed_centers * L).tolist(), "fixed_radii": (scene.fixed_radii * L).tolist(),
        "species": sp_out, "body_species": body_species.tolist(),
        "body_pos": None if rounds else (pos * L).tolist(), "body_offset": (pos * L).tolist() if rounds else None,
        "round_size": plan.round_size, "round_every": max(1, int(math.ceil(plan.round_time / dt))),
        "entry_gap": plan.entry_gap * L, "half_extent": 0.5 * plan.extent * L, "base_top": plan.base_top * L,
        "slow_speed": plan.slow_speed,
        "body_quat": quat.tolist(), "body_time": None if times is None else times.tolist(),
        "v0": v0, "check_steps": check_steps, "max_checks": max_checks,
        "criterion": settings.end_criterion,
        "threshold": settings.settle_ke if settings.end_criterion == "ke" else settings.settle_unbalanced,
        "settle_checks": settings.settle_checks, "ke_ref": plan.ke_ref,
        "settle_speed": settle_speed(settings, plan), "moving_fraction": settings.settle_moving_fraction,
        "n_spheres": int(sum(sp.count * sp.n_spheres for sp in species)),
        "energy_blowup": settings.energy_blowup * plan.energy_bound,
        "z_lost": -2 * rb * L, "bounds": bounds,
        "rain_every": None if plan.rain_interval is None else max(1, int(plan.rain_interval / dt / 4)),
        "overlap_every": overlap_sample_steps(ts),
        "wall_retreat": 4.0 * rb * L,
        "settle_after": start_settle_delay(plan, L),
    }
    only_spheres = all(sp.is_sphere for sp in species)
    parts = [_HEAD.format(scene=repr(scene).replace("\n", " "))]
    if periodic:
        parts.append(_PERIODIC_CELL)
    if walls:
        parts.append(_WALLS)
    if len(scene.fixed_radii):
        parts.append(_FIXED)
    parts.append(_BODY_SPHERE_ONLY if only_spheres else _BODY_CLUMPS)
    parts.append(_ENGINES)
    parts.append(_START if start is not None else _ROUNDS if rounds else _RAIN)
    if start is not None and walls:
        parts.append(_START_WALLS)
    parts.append(_LOOP)
    script = "".join(parts)
    info = {
        "engine": "yade", "units": "SI (m, kg, s)", "length_unit": L,
        "species": [{k: v for k, v in s.items() if k not in ("centers", "radii", "inertia")} for s in sp_out],
        "size_distribution": sp_info, "time_step": ts, "check_steps": check_steps, "max_checks": max_checks,
        "insertion": plan.to_dict(),
        "end_criterion": end_criterion(settings, plan, dt, check_steps),
        "energy_blowup_J": params["energy_blowup"], "rolling": rolling, "walls": walls, "cell": cell,
        "model": "Hertz-Mindlin (Ip2_FrictMat_FrictMat_MindlinPhys, betan = betas from the restitution, clump "
                 "members damped with the clump mass; docs/contact-physics.md)",
        "settings": settings.to_dict(),
        "start": None if start is None else {"bodies": int(len(body_species)), "spheres": START_SPHERES_FILE},
    }
    return script, {"params": params, "info": info}


def write_script(scene, workdir, settings: DEMSettings | None = None, start=None) -> Path:
    """Write ``script.py``, ``params.json``, ``deck.json`` (derived numbers) and ``scene.json``
    (and ``start.npz``, the given poses, for a run from ``start``)."""
    script, d = build_script(scene, settings, start)
    wd = Path(workdir)
    wd.mkdir(parents=True, exist_ok=True)
    for stale in (RESULT_FILE, SPHERES_FILE, START_SPHERES_FILE, START_FILE, "run.json"):
        (wd / stale).unlink(missing_ok=True)
    if start is not None:
        start.save(wd / START_FILE)
    (wd / SCRIPT_FILE).write_text(script)
    (wd / PARAMS_FILE).write_text(json.dumps(d["params"]))
    (wd / "deck.json").write_text(json.dumps(d["info"], indent=1))
    (wd / "scene.json").write_text(scene.to_json())
    return wd / SCRIPT_FILE


# ------------------------------------------------------------------------------ drop test
DROP_SCRIPT_FILE = "drop.py"
DROP_TRACE_TEXT = "trace.txt"

_DROP = '''
# drop test: one body, no gravity; every step: time, centre-of-mass velocity, sphere heights
add_body(0)
CID, MIDS, _ = BODIES[0]
TRACE = open("trace.txt", "w")


def record():
    b = O.bodies[CID]
    v = b.state.vel
    TRACE.write("%d %.17g %.17g %.17g %.17g " % (O.iter, O.time, v[0], v[1], v[2])
                + " ".join("%.17g" % O.bodies[m].state.pos[2] for m in MIDS) + "\\n")
    if min(O.bodies[m].state.pos[2] for m in MIDS) > P["z_separated"]:
        RESULT["separated"] = True
        O.pause()


RESULT["separated"] = False
O.engines = O.engines + [PyRunner(command="record()", iterPeriod=1)]
record()
O.run(P["n_steps_max"], True)
TRACE.close()
finish("settled" if RESULT["separated"] else "not_settled", "separated" if RESULT["separated"] else
       "not separated within max_time")
'''


def build_drop_script(spec, setup: dict) -> tuple[str, dict]:
    """Script and parameters of a drop test (see :mod:`plugins.drop`): the scene run's material,
    body and contact-law parts, a floor box under z = 0, one body entering at ``-spec.speed`` with
    the template already turned into the drop orientation, no gravity, a trace line every step."""
    mat = spec.material
    settings = spec.settings()
    rb = setup["bounding_radius"]
    thick = 2.0 * rb
    floor = {"center": [0.0, 0.0, -thick / 2], "extents": [100.0 * rb, 100.0 * rb, thick / 2], "axis": 2,
             "plane": 0.0, "sign": 1.0}
    n = len(setup["radii"])
    species = [{"index": 0, "component": 0, "scale": 1.0, "count": 1, "n": n,
                "centers": np.asarray(setup["centers"]).tolist(), "radii": np.asarray(setup["radii"]).tolist(),
                "mass": setup["mass"], "inertia": np.asarray(setup["inertia"]).tolist(), "size": 2 * rb,
                "template": spec.template.name}]
    wall_e, wall_nu = plane_material(mat.youngs_modulus, mat.poisson_ratio)
    params = {"E": mat.youngs_modulus, "nu": mat.poisson_ratio, "rho": mat.density, "mu": mat.friction,
              "e": engine_restitution(mat.restitution), "e_nominal": mat.restitution, "wall_E": wall_e,
              "wall_nu": wall_nu, "g": 0.0, "dt": setup["dt"], "damping": 0.0,
              "discretization": settings.yade_discretization, "rolling": _rolling_params(mat, setup["radii"].min(),
                                                                                        setup["mass"]),
              "periodic": False, "walls": [floor], "species": species, "body_species": [0],
              "body_pos": np.asarray(setup["com"]).tolist(), "body_quat": [[1.0, 0.0, 0.0, 0.0]],
              "v0": spec.speed, "z_separated": setup["z_separated"], "n_steps_max": setup["n_steps_max"]}
    params["body_pos"] = [params["body_pos"]]
    head = _HEAD.format(scene=f"drop test {spec.template.name} {spec.orientation} {spec.speed:g} m/s")
    script = "".join([head, _WALLS, _BODY_SPHERE_ONLY if n == 1 else _BODY_CLUMPS, _ENGINES, _DROP])
    return script, params


def write_drop_script(spec, setup: dict, workdir) -> Path:
    script, params = build_drop_script(spec, setup)
    wd = Path(workdir)
    wd.mkdir(parents=True, exist_ok=True)
    for stale in (RESULT_FILE, DROP_TRACE_TEXT):
        (wd / stale).unlink(missing_ok=True)
    (wd / DROP_SCRIPT_FILE).write_text(script)
    (wd / PARAMS_FILE).write_text(json.dumps(params))
    return wd / DROP_SCRIPT_FILE
