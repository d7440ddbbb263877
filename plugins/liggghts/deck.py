"""LIGGGHTS 3.8 deck for one :class:`sdbd.Scene` (SI units).

What the deck contains, and what it leaves out:

* box ``boundary`` periodic exactly where the scene is; a ``wall/gran`` primitive plane for each
  wall the scene has (none otherwise); fixed spheres (``create_atoms single``, never integrated,
  in a ``freeze`` group so that their contacts are damped like a wall's) only when the scene has some;
* one template per species (see :func:`plugins.dem.species_plan`):
  ``particletemplate/sphere`` for single spheres, ``particletemplate/multisphere`` otherwise.
  Multisphere mass properties are passed explicitly (``mass``, ``inertia_tensor``,
  ``use_density``: exact union mass and inertia of the template about its centre of mass) unless
  ``settings.liggghts_mass == "montecarlo"``;
* ``fix multisphere`` only when a multisphere species exists, ``nve/sphere`` (on the group of
  inserted single spheres) only when a sphere species exists;
* rolling friction (``epsd``) only when the material has some;
* insertion: rounds (``top``, ``batch``): before each round the bed top is read from a
  ``reduce max`` of the sphere tops of the slow body spheres, and each body of the round enters at
  its pose of :func:`plugins.dem.entry_poses` above it (the poses YADE uses; one ``insert/pack`` per
  body, all of them at the next step); each round
  prints ``SDBD_ROUND k z_top n_atoms z_min_centre vz_cm`` for the entering atoms.  Or
  ``insert/rate/region`` (rain, one body per insertion event);
* a settle loop of short ``run`` commands checking the kinetic energy (translational plus
  rotational, by the multisphere computes for bodies) after every ``check_interval``, printing
  ``SDBD_SETTLED``, ``SDBD_NOT_SETTLED``, ``SDBD_BLOWUP`` or ``SDBD_LOST`` before the final
  ``write_dump`` with only the columns the reader uses.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..base import DEMSettings, EngineError
from ..dem import (GRAVITY, ROUND_MODES, START_FILE, start_settle_delay, end_criterion, engine_restitution, entry_poses, entry_rounds, insertion_plan,
                   mass_properties, overlap_sample_steps, settle_speed, species_plan, time_step)

__all__ = ["build_deck", "write_deck", "DUMP_FILE", "DECK_FILE", "INFO_FILE", "next_prime"]

DECK_FILE = "deck.in"
INFO_FILE = "deck.json"
DUMP_FILE = "final.dump"
#: the bodies as placed, at step 1 of a run from given poses
START_DUMP_FILE = "start.dump"
#: half width (scene units) of the region each given body's centre of mass is inserted in
START_REGION_HALF_WIDTH = 1e-7

#: LIGGGHTS refuses Young's moduli below this in SI units unless ``soft_particles yes``.
SOFT_LIMIT = 5.0e6
#: ... and above this unless ``hard_particles yes`` ("youngsModulus <= 1e9 required for SI units").
HARD_LIMIT = 1.0e9


def next_prime(n: int) -> int:
    """Smallest prime >= n (LIGGGHTS wants prime seeds above 10000)."""
    n = max(int(n), 10007)
    while True:
        if n % 2 and all(n % p for p in range(3, int(math.isqrt(n)) + 1, 2)):
            return n
        n += 1


def _g(x: float) -> str:
    return repr(float(x))


def _pairs(n: int, value: float) -> str:
    return " ".join([_g(value)] * (n * n))


def _insert_keywords(seed: int, tid: int, v0: float) -> str:
    """FixInsert's own keywords (they come before those of the insert style)."""
    return (f"seed {seed} distributiontemplate dist_{tid} vel constant 0.0 0.0 {_g(-v0)} orientation random "
            f"overlapcheck yes all_in yes")


def _round_variables(add, plan, L: float):
    """The atoms entering a round (above ``entry_gap`` over ``v_round_top``) and the reductions
    over them that its ``SDBD_ROUND`` line prints."""
    add(f"variable round_lo equal v_round_top+{_g(plan.entry_gap * L)}")
    add("variable is_entering atom (z>v_round_lo)*v_is_body")
    add("compute entering_n all reduce sum v_is_entering")
    add("variable z_entering atom z*v_is_entering+(1-v_is_entering)*1.0e30")
    add("compute entering_zmin all reduce min v_z_entering")
    add("variable vz_entering_atom atom vz*v_is_entering")
    add("compute entering_vz all reduce sum v_vz_entering_atom")
    add("variable n_entering equal c_entering_n")
    add("variable zmin_entering equal c_entering_zmin")
    add("variable vz_entering equal c_entering_vz/(c_entering_n+(c_entering_n==0))")


def _rounds(add, scene, plan, species, body_species, seed: int, v0: float, dt: float, settings) -> dict:
    """Deck lines of the insertion rounds (unrolled); returns what the deck.json records.

    Every body enters at its pose of :func:`plugins.dem.entry_poses` (the poses YADE uses): one
    ``insert/pack`` of one body, ``orientation constant``, in a block of half width
    :data:`START_REGION_HALF_WIDTH` around its centre, at its offset above the bed top measured
    before the round.  (LIGGGHTS' own random placement, ``all_in yes``, keeps a centre one
    bounding radius inside every face of the region, periodic faces included: on a periodic base
    it left a margin of one bounding radius along every edge without entries.)
    """
    L = scene.length_unit
    steps = max(1, int(math.ceil(plan.round_time / dt)))
    offsets, quats = entry_poses(scene, settings, plan, species, body_species)
    base_z = plan.entry_gap + 0.5 * plan.extent          # scene units above the bed top
    s3 = next_prime(30011 + seed % 100000)
    counts = []
    for k, idx in enumerate(entry_rounds(plan, len(body_species))):
        add(f"# round {k}: {len(idx)} bodies")
        if k:   # before the first round the bed top is the floor (v_round_top's first value)
            add("variable round_top equal ${ztop}")
        fixes = []
        for i in idx:
            lo = _pose_block(offsets[i], scene)
            z_lo = (base_z + lo[2]) * L
            add(f"variable entry_lo equal v_round_top+{_g(z_lo)}")
            add(f"variable entry_hi equal v_round_top+{_g(z_lo + 2 * START_REGION_HALF_WIDTH * L)}")
            _insert_at_pose(add, f"entry_{i}", species[int(body_species[i])], lo, "${entry_lo}", "${entry_hi}",
                            -v0, quats[i], s3, L)
            fixes.append(f"entry_{i}")
        add("run 1")
        add(f'print "SDBD_ROUND {k} ${{round_top}} ${{n_entering}} ${{zmin_entering}} ${{vz_entering}}"')
        for f in fixes:
            add(f"unfix {f}")
        add(f"run {steps} post no")   # set up again: the insertion fixes changed
        add('print "SDBD_CHECK ${natoms} ${ketot} 0 ${moving}"')   # progress during the rounds
        counts.append(np.bincount(body_species[idx], minlength=len(species)).tolist())
    return {"round_steps": steps, "round_time_s": steps * dt, "species_per_round": counts,
            "entry": "entry_poses (the same as YADE's)",
            "round_log": "SDBD_ROUND k z_top n_atoms z_min_centre vz_cm (SI)"}


def _start_lines(add, start, species, scene, seed: int) -> None:
    """Deck lines placing the bodies of ``start`` at their poses, at rest.

    LIGGGHTS inserts multisphere bodies only through insertion fixes, so every body gets one:
    ``insert/pack`` of one body of its species' template, ``orientation constant`` (the body's
    quaternion, ``w x y z``: the template's spheres are turned by it about the centre of mass)
    in a block of half width :data:`START_REGION_HALF_WIDTH` around its centre of mass (kept
    inside the box on periodic axes), no overlap check (the bodies of a stable bed touch).  All
    of them insert at the first step, in body order; the reader checks the placed spheres
    against the given poses (``start.dump``).
    """
    L = scene.length_unit
    s3 = next_prime(30011 + seed % 100000)
    add(f"# {len(start.body_species)} bodies at given poses (one insertion fix each), at rest")
    for k, (sp_i, c, q) in enumerate(zip(start.body_species, start.com, start.quat)):
        lo = _pose_block(c, scene)
        hi = lo + 2 * START_REGION_HALF_WIDTH
        _insert_at_pose(add, f"start_{k}", species[int(sp_i)], lo, _g(lo[2] * L), _g(hi[2] * L), 0.0, q, s3, L)


def _pose_block(center, scene) -> np.ndarray:
    """Low corner (scene units) of the block of half width :data:`START_REGION_HALF_WIDTH` that
    one body is inserted in at ``center``, kept inside the box on periodic axes."""
    h = START_REGION_HALF_WIDTH
    lo = np.array(center, dtype=float) - h
    for ax in (0, 1):
        if scene.periodic[ax]:
            lo[ax] = min(max(lo[ax], 0.0), scene.base[ax] - 2 * h)
    return lo


def _insert_at_pose(add, name: str, sp, lo, z_lo: str, z_hi: str, vz: float, quat, seed: int, L: float) -> None:
    """Region ``name`` (the block at ``lo``; its z bounds are deck text, SI) and the ``insert/pack``
    fix ``name`` that enters one body of species ``sp`` there at the next step, turned by ``quat``
    (``w x y z``) about its centre of mass, moving at ``vz`` m/s along z, without overlap check."""
    h = START_REGION_HALF_WIDTH
    tid = sp.index + 1
    grp = "mobile_spheres" if sp.is_sphere else "all"
    q = np.asarray(quat, dtype=float) / math.sqrt(float(np.dot(quat, quat)))
    add(f"region {name} block {_g(lo[0] * L)} {_g((lo[0] + 2 * h) * L)} {_g(lo[1] * L)} {_g((lo[1] + 2 * h) * L)} "
        f"{z_lo} {z_hi} units box volume_limit 1e-40")
    add(f"fix {name} {grp} insert/pack seed {seed} distributiontemplate dist_{tid} vel constant 0.0 0.0 {_g(vz)} "
        f"orientation constant {' '.join(_g(v) for v in q)} overlapcheck no all_in no insert_every once "
        f"region {name} particles_in_region 1 ntry_mc 1001")


def preamble_lines(periodic) -> list[str]:
    """SI units, sphere atoms, one serial process; x/y boundaries periodic where ``periodic`` says."""
    return ["atom_style sphere", "atom_modify map array", "units si",
            "boundary {} {} f".format(*("p" if p else "f" for p in periodic)), "newton off",
            "communicate single vel yes", "processors 1 1 1"]


def stiffness_flag_lines(mat) -> list[str]:
    """LIGGGHTS refuses Young's moduli outside [SOFT_LIMIT, HARD_LIMIT] unless told they are meant."""
    if mat.youngs_modulus < SOFT_LIMIT:
        return [f"soft_particles yes   # E = {mat.youngs_modulus:g} Pa is below LIGGGHTS' {SOFT_LIMIT:g} Pa limit"]
    if mat.youngs_modulus > HARD_LIMIT:
        return [f"hard_particles yes   # E = {mat.youngs_modulus:g} Pa is above LIGGGHTS' {HARD_LIMIT:g} Pa limit"]
    return []


def overlap_tracking_lines(every: int, r_min: float) -> list[str]:
    """The largest sphere-sphere overlap of the run so far, relative to the smallest sphere radius
    ``r_min`` (m): sampled every ``every`` steps, kept by ``ave/histo``'s running maximum
    (``f_overlap_track[4]``), printed as ``SDBD_OVERLAP_PEAK`` at the end."""
    return ["compute contact_overlaps all pair/gran/local delta",
            "compute overlap_max all reduce max c_contact_overlaps[1]",
            f"variable overlap_now equal c_overlap_max/{_g(r_min)}",
            f"fix overlap_track all ave/histo {every} 1 {every} 0.0 1.0 10 v_overlap_now mode scalar ave running",
            "variable overlap_peak equal f_overlap_track[4]"]


def contact_model(mat, settings: DEMSettings) -> str:
    """The granular model of every contact (pairs and walls): Hertz normal force with its
    viscous damping, tangential history, and ``epsd`` rolling resistance when the material has
    some; see ``docs/contact-physics.md``."""
    return "model hertz tangential history" + (" rolling_friction epsd" if mat.rolling_friction > 0 else "")


#: keywords after the model (and, for walls, after the primitive): no attractive normal force at the
#: end of a damped contact (YADE's Mindlin law with betan/betas clamps the same way)
CONTACT_KEYWORDS = "limitForce on"


def contact_lines(mat, n_types: int, settings: DEMSettings) -> tuple[list[str], str]:
    """Deck lines of the material (identical for every atom type) and the pair style; returns
    them and the model string the walls must use too."""
    lines = ["# material (scene.material, identical for every atom type)",
             f"fix m_E all property/global youngsModulus peratomtype {' '.join([_g(mat.youngs_modulus)] * n_types)}",
             f"fix m_nu all property/global poissonsRatio peratomtype {' '.join([_g(mat.poisson_ratio)] * n_types)}",
             f"# restitution {mat.restitution:g} of a tension-free contact: Hertz damping coefficient "
             f"{engine_restitution(mat.restitution):.6g} with limitForce on (docs/contact-physics.md)",
             f"fix m_e all property/global coefficientRestitution peratomtypepair {n_types} "
             f"{_pairs(n_types, engine_restitution(mat.restitution))}",
             f"fix m_mu all property/global coefficientFriction peratomtypepair {n_types} {_pairs(n_types, mat.friction)}"]
    if mat.rolling_friction > 0:
        lines += [f"fix m_rmu all property/global coefficientRollingFriction peratomtypepair {n_types} "
                  f"{_pairs(n_types, mat.rolling_friction)}",
                  f"fix m_rvd all property/global coefficientRollingViscousDamping peratomtypepair {n_types} "
                  f"{_pairs(n_types, settings.rolling_viscous_damping)}"]
    model = contact_model(mat, settings)
    lines += [f"pair_style gran {model} {CONTACT_KEYWORDS}", "pair_coeff * *"]
    return lines, model


def wall_line(k: int, model: str, axis: int, coord_si: float) -> str:
    """A ``wall/gran`` primitive plane normal to ``axis`` at ``coord_si`` (m), contact model ``model``."""
    return (f"fix wall_{k} all wall/gran {model} primitive type 1 {'xyz'[int(axis)]}plane {_g(coord_si)} "
            f"{CONTACT_KEYWORDS}")


def build_deck(scene, settings: DEMSettings | None = None, start=None) -> tuple[str, dict]:
    """The deck text and a JSON-serialisable description of everything derived for it.

    With ``start`` (a :class:`plugins.dem.StartState`) the bodies are not poured: each is placed
    at its given centre of mass and orientation, at rest (:func:`_start_lines`), and the run
    settles them under gravity.
    """
    settings = settings or DEMSettings()
    if settings.end_criterion != "ke":
        raise EngineError("LIGGGHTS runs support end_criterion='ke' only (the unbalanced-force test is YADE's)")
    if settings.threads != 1:
        raise EngineError("LIGGGHTS runs are serial here (two MPI processes inserted only part of the bodies)")
    if start is not None and settings.liggghts_mass != "explicit":
        raise EngineError("a LIGGGHTS run from given poses needs liggghts_mass='explicit': with 'montecarlo' "
                          "LIGGGHTS moves each template to its Monte Carlo centre of mass, away from the given poses")
    mat = scene.material
    L = scene.length_unit
    species, body_species, sp_info = species_plan(scene, settings, start)
    plan = insertion_plan(scene, settings, species, start)
    ts = time_step(scene, settings, species, plan)
    dt = ts["dt"]
    seed = settings.engine_seed(scene)
    multi = [sp for sp in species if not sp.is_sphere]
    single = [sp for sp in species if sp.is_sphere]
    n_fixed = len(scene.fixed_radii)
    n_types = len(species) + (1 if n_fixed else 0)
    fixed_type = len(species) + 1
    r_min = ts["r_min"]
    rb_max = max(sp.bounding_radius for sp in species) * L
    check_steps = max(1, int(round(settings.check_interval / dt)))
    max_checks = int(math.ceil(settings.max_time / (check_steps * dt)))
    n_atoms_bodies = sum(sp.count * sp.n_spheres for sp in species)
    n_atoms_total = n_atoms_bodies + n_fixed
    ke_thr = settings.settle_ke * plan.ke_ref
    e_blow = settings.energy_blowup * plan.energy_bound

    lines: list[str] = []
    add = lines.append
    add(f"# sdbd -> LIGGGHTS deck (generated; do not edit). {scene!r}")
    add(f"# SI units: lengths are scene lengths x {L!r} m. Time step {dt:.6e} s = {settings.dt_fraction:g} "
        f"x Rayleigh time {ts['rayleigh_time']:.6e} s of the smallest sphere (r = {r_min:.4e} m).")
    lines += preamble_lines(scene.periodic)
    # ------------------------------------------------------------------ box
    lo, hi = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    for ax in (0, 1):
        if scene.periodic[ax]:
            lo[ax], hi[ax] = 0.0, scene.base[ax] * L
        else:
            lo[ax], hi[ax] = -2.0 * rb_max, scene.base[ax] * L + 2.0 * rb_max
    z_fixed_lo = float(np.min(scene.fixed_centers[:, 2] - scene.fixed_radii)) if n_fixed else 0.0
    # the box holds every fixed sphere: create_atoms silently skips one outside it (a tiled
    # cylinder wall taller than the poured bed)
    z_fixed_hi = float(np.max(scene.fixed_centers[:, 2] + scene.fixed_radii)) if n_fixed else 0.0
    lo[2] = (min(0.0, z_fixed_lo) * L) - 2.0 * rb_max
    hi[2] = max(plan.domain_top, z_fixed_hi) * L + 2.0 * rb_max
    add(f"region domain block {_g(lo[0])} {_g(hi[0])} {_g(lo[1])} {_g(hi[1])} {_g(lo[2])} {_g(hi[2])} units box")
    add(f"create_box {n_types} domain")
    add(f"neighbor {_g(r_min)} bin")
    add("neigh_modify delay 0")
    lines += stiffness_flag_lines(mat)
    # ------------------------------------------------------------------ material
    contact, model = contact_lines(mat, n_types, settings)
    lines += contact
    add(f"timestep {_g(dt)}")
    add(f"fix gravity all gravity {_g(GRAVITY)} vector 0.0 0.0 -1.0")
    # ------------------------------------------------------------------ walls
    walls = plan.wall_axes
    if walls:
        add("# walls of the scene (primitive planes)")
    for k, (ax, coord, _sign) in enumerate(walls):
        add(wall_line(k, model, ax, coord * L))
    # ------------------------------------------------------------------ insertion groups/regions
    if single:
        add("group mobile_spheres region domain   # empty: inserted single spheres join it")
    if n_fixed:
        add(f"# {n_fixed} fixed boundary spheres (type {fixed_type}, never integrated)")
        for c in scene.fixed_centers:
            x = c * L
            add(f"create_atoms {fixed_type} single {_g(x[0])} {_g(x[1])} {_g(x[2])} units box")
        for i, r in enumerate(scene.fixed_radii):
            add(f"set atom {i + 1} diameter {_g(2 * r * L)} density {_g(mat.density)}")
        # frozen: a contact with them is damped with the body's mass alone, as a wall's (without the
        # freeze group the fixed sphere's own mass enters m*: a sphere rebounds at 0.44 instead of 0.29)
        add(f"group fixed_spheres type {fixed_type}")
        add("fix freeze_fixed fixed_spheres freeze")
    # ------------------------------------------------------------------ templates
    ms_mass = {}
    for sp in species:
        tid = sp.index + 1
        s1, s2 = next_prime(10007 + seed % 100000 + 101 * tid), next_prime(20011 + seed % 100000 + 103 * tid)
        c = sp.centers(L)
        r = sp.radii(L)
        if sp.is_sphere:
            add(f"fix tmpl_{tid} all particletemplate/sphere {s1} atom_type {tid} density constant "
                f"{_g(mat.density)} radius constant {_g(r[0])}")
        else:
            sph = " ".join(f"{_g(x)} {_g(y)} {_g(z)} {_g(rr)}" for (x, y, z), rr in zip(c, r))
            extra = ""
            mass, inertia = mass_properties(sp, mat.density, L)
            ms_mass[sp.index] = {"mass": mass, "inertia": inertia.tolist()}
            if settings.liggghts_mass == "explicit":
                i6 = [inertia[0, 0], inertia[0, 1], inertia[0, 2], inertia[1, 1], inertia[1, 2], inertia[2, 2]]
                extra = f" mass {_g(mass)} inertia_tensor {' '.join(_g(v) for v in i6)} use_density"
            add(f"fix tmpl_{tid} all particletemplate/multisphere {s1} atom_type {tid} density constant "
                f"{_g(mat.density)} nspheres {sp.n_spheres} ntry {settings.liggghts_ntry} spheres {sph} "
                f"type {1 + multi.index(sp)}{extra}")
        add(f"fix dist_{tid} all particledistribution/discrete {s2} 1 tmpl_{tid} 1.0")
    # ------------------------------------------------------------------ integration
    if multi:
        add("fix integrate_bodies all multisphere")
    if single:
        add("fix integrate_spheres mobile_spheres nve/sphere")
    # ------------------------------------------------------------------ insertion
    v0 = settings.insert_velocity
    # the region's shape across z (z bounds appended per region)
    if plan.cylinder is not None:
        cx, cy, R = plan.cylinder
        shape_xy = f"cylinder z {_g(cx * L)} {_g(cy * L)} {_g(R * L)}"
    else:
        x0, x1, y0, y1 = plan.region[:4]
        if scene.periodic[0]:
            x0, x1 = 0.0, scene.base[0]
        if scene.periodic[1]:
            y0, y1 = 0.0, scene.base[1]
        shape_xy = f"block {_g(x0 * L)} {_g(x1 * L)} {_g(y0 * L)} {_g(y1 * L)}"
    reg = f"region insert_region {shape_xy} {_g(plan.region[4] * L)} {_g(plan.region[5] * L)} units box"
    rounds = start is None and settings.insertion in ROUND_MODES
    rain = {}
    if start is not None:
        _start_lines(add, start, species, scene, seed)
    elif not rounds:
        add(reg)
    for sp in (species if start is None else []):
        tid = sp.index + 1
        grp = "mobile_spheres" if sp.is_sphere else "all"
        s3 = next_prime(30011 + seed % 100000 + 107 * tid)
        common = _insert_keywords(s3, tid, v0)
        if not rounds:
            frac = sp.count / scene.count
            every = max(1, int(round(1.0 / (plan.rain_rate * frac * dt))))
            rate = 1.0 / (every * dt)
            rain[sp.index] = {"insert_every": every, "particlerate": rate}
            add(f"fix insert_{tid} {grp} insert/rate/region {common} nparticles {sp.count} "
                f"particlerate {_g(rate)} insert_every {every} region insert_region ntry_mc 10000")
    # ------------------------------------------------------------------ energy and settle loop
    kin = []
    if multi:
        add("compute ke_bodies all ke/multisphere")
        add("compute er_bodies all erotate/multisphere")
        kin += ["c_ke_bodies", "c_er_bodies"]
    if single:
        add("compute ke_spheres mobile_spheres ke")
        add("compute er_spheres mobile_spheres erotate/sphere")
        kin += ["c_ke_spheres", "c_er_spheres"]
    add(f"fix check_dt all check/timestep/gran {check_steps} 0.2 0.2")
    overlap_every = overlap_sample_steps(ts)
    lines += overlap_tracking_lines(overlap_every, r_min)
    add("variable natoms equal atoms")
    add(f"variable ketot equal {'+'.join(kin)}")
    v_set = settle_speed(settings, plan)
    add(f"variable speed atom sqrt(vx*vx+vy*vy+vz*vz)")
    add(f"variable fast atom v_speed>{_g(v_set)}")
    add("compute nfast all reduce sum v_fast")
    add(f"variable moving equal c_nfast/{n_atoms_bodies}")
    if rounds:
        # the bed top: highest sphere top among the slow spheres of bodies (fixed spheres excluded);
        # printed by thermo so that the compute is current at the end of every run
        # (a group would be static: the inserted atoms join "all" only; fixed atoms have the last type)
        add(f"variable is_body atom type<={len(species)}")
        add("compute sphere_radius all property/atom radius")
        add(f"variable slow_top atom (z+c_sphere_radius)*(v_speed<{_g(plan.slow_speed)})*v_is_body")
        add("compute bed_top all reduce max v_slow_top")
        base = _g(plan.base_top * L)
        add(f"variable ztop equal (c_bed_top>{base})*c_bed_top+(c_bed_top<={base})*{base}")
        # the entering atoms are those above the bottom of the current round's region (group
        # functions are refused with fix multisphere): their number, lowest centre, mean vz
        add(f"variable round_top equal {base}")
        _round_variables(add, plan, L)
    entering = " c_entering_n c_entering_zmin c_entering_vz" if rounds else ""
    add(f"thermo_style custom step atoms v_ketot c_nfast f_check_dt[1] f_check_dt[2]"
        f"{' c_bed_top' if rounds else ''}{entering}")
    add(f"thermo {check_steps}")
    add("thermo_modify lost ignore norm no flush yes")
    if not rounds:
        add("run 1")   # the batch/rain fixes insert at step 1 (a run without any atom crashes LIGGGHTS)
    if start is not None:
        cols0 = "id type id_multisphere x y z radius" if multi else "id type x y z radius"
        fmt0 = "%d %d %d %.17g %.17g %.17g %.17g" if multi else "%d %d %.17g %.17g %.17g %.17g"
        add(f'write_dump all custom {START_DUMP_FILE} {cols0} modify format "{fmt0}"')
        for k in range(len(body_species)):
            add(f"unfix start_{k}")
        # set up again (the insertion fixes are gone; the settle loop's runs skip set-up), and give a
        # balanced but unstable bed the time to start moving before the settling test may pass
        delay = max(1, int(math.ceil(start_settle_delay(plan, L) / dt)))
        add(f"run {delay} post no")
    round_info = {}
    if rounds:
        round_info = _rounds(add, scene, plan, species, body_species, seed, v0, dt, settings)
    add(f'print "SDBD_INSERTED ${{natoms}} of {n_atoms_total} atoms"')
    if rounds:
        add(f'if "${{natoms}} < {n_atoms_total}" then "print \'SDBD_INSERT_SHORT ${{natoms}} {n_atoms_total}\'" '
            f'"jump SELF finish"')
    add("variable nok equal 0")
    add(f"variable check loop {max_checks}")
    add("label settle_loop")
    add(f"run {check_steps} pre no post no")
    add(f'print "SDBD_CHECK ${{natoms}} ${{ketot}} ${{nok}} ${{moving}}"')
    add(f'if "${{ketot}} > {_g(e_blow)}" then "print \'SDBD_BLOWUP kinetic energy ${{ketot}} J above '
        f'{e_blow:.4e} J\'" "jump SELF finish"')
    if rounds:
        add(f'if "${{natoms}} < {n_atoms_total}" then "print \'SDBD_LOST ${{natoms}} of {n_atoms_total} atoms left\'" '
            f'"jump SELF finish"')
    cond = f"${{ketot}} < {_g(ke_thr)}"
    if settings.settle_moving_fraction > 0:
        cond = f"({cond} || ${{moving}} <= {_g(settings.settle_moving_fraction)})"
    add(f'if "${{natoms}} == {n_atoms_total} && {cond}" then "variable nok equal ${{nok}}+1" '
        f'else "variable nok equal 0"')
    add(f'if "${{nok}} >= {settings.settle_checks}" then "jump SELF settled"')
    add("next check")
    add("jump SELF settle_loop")
    add('print "SDBD_NOT_SETTLED"')
    add("jump SELF finish")
    add("label settled")
    add('print "SDBD_SETTLED kinetic energy ${ketot} J, moving fraction ${moving}"')
    add("label finish")
    add('print "SDBD_OVERLAP_PEAK ${overlap_peak}"')
    if multi:
        cols = "id type id_multisphere x y z radius"
        fmt = "%d %d %d %.17g %.17g %.17g %.17g"
    else:
        cols = "id type x y z radius"
        fmt = "%d %d %.17g %.17g %.17g %.17g"
    add(f'write_dump all custom {DUMP_FILE} {cols} modify format "{fmt}"')
    add('print "SDBD_DONE"')
    deck = "\n".join(lines) + "\n"
    info = {
        "engine": "liggghts",
        "units": "SI (m, kg, s)",
        "length_unit": L,
        "species": [{"index": sp.index, "component": sp.component, "scale": sp.scale, "count": sp.count,
                     "atom_type": sp.index + 1, "n_spheres": sp.n_spheres, "template": sp.template.name,
                     "multisphere": not sp.is_sphere} for sp in species],
        "size_distribution": sp_info,
        "fixed_type": fixed_type if n_fixed else None,
        "n_fixed": n_fixed,
        "n_atoms_total": n_atoms_total,
        "time_step": ts,
        "check_steps": check_steps,
        "max_checks": max_checks,
        "overlap_sample_steps": overlap_every,
        "insertion": plan.to_dict(),
        "rain": rain,
        "rounds": round_info,
        "start": None if start is None else {"bodies": int(len(body_species)), "dump": START_DUMP_FILE,
                                             "region_half_width_m": START_REGION_HALF_WIDTH * L,
                                             "settle_delay_s": start_settle_delay(plan, L)},
        "end_criterion": end_criterion(settings, plan, dt, check_steps),
        "energy_blowup_J": e_blow,
        "mass_properties": {"mode": settings.liggghts_mass, "ntry": settings.liggghts_ntry, "species": ms_mass},
        "dump_columns": cols.split(),
        "multisphere": bool(multi),
        "settings": settings.to_dict(),
    }
    return deck, info


def write_deck(scene, workdir, settings: DEMSettings | None = None, start=None) -> Path:
    """Write ``deck.in``, ``deck.json`` and ``scene.json`` into ``workdir`` (and ``start.npz``, the
    given poses, for a run from ``start``)."""
    deck, info = build_deck(scene, settings, start)
    wd = Path(workdir)
    wd.mkdir(parents=True, exist_ok=True)
    for stale in (DUMP_FILE, START_DUMP_FILE, START_FILE, "run.json"):
        (wd / stale).unlink(missing_ok=True)
    if start is not None:
        start.save(wd / START_FILE)
    (wd / DECK_FILE).write_text(deck)
    (wd / INFO_FILE).write_text(json.dumps(info, indent=1))
    (wd / "scene.json").write_text(scene.to_json())
    return wd / DECK_FILE


# ------------------------------------------------------------------------------ drop test
DROP_DECK_FILE = "drop.in"
DROP_DUMP_FILE = "drop.dump"


def build_drop_deck(spec, setup: dict) -> str:
    """Deck of a drop test (see :mod:`plugins.drop`): the scene run's preamble, material, contact
    model and floor wall; one body of the template, already turned into the drop orientation
    (``orientation template``), entering at ``-spec.speed`` along z; no gravity; every step dumped
    (``id x y z vx vy vz``); the run stops once every sphere centre is above
    ``setup["z_separated"]`` or after ``setup["n_steps_max"]`` steps."""
    mat = spec.material
    settings = spec.settings()
    c, r = setup["centers"], setup["radii"]
    rb = setup["bounding_radius"]
    eps = rb                                           # LIGGGHTS needs a region volume it can sample
    com = setup["com"]
    half = 50.0 * rb                                   # room for sideways rebounds of turned bodies
    lines = [f"# sdbd drop test -> LIGGGHTS (generated; do not edit). {spec.template.name}, {spec.orientation}, "
             f"{spec.speed:g} m/s, no gravity"]
    lines += preamble_lines((False, False))
    lines += [f"region domain block {_g(-half)} {_g(half)} {_g(-half)} {_g(half)} {_g(-2 * rb)} "
              f"{_g(setup['z_separated'] + 4 * rb)} units box", "create_box 1 domain",
              f"neighbor {_g(float(r.min()))} bin", "neigh_modify delay 0"]
    lines += stiffness_flag_lines(mat)
    contact, model = contact_lines(mat, 1, settings)
    lines += contact
    lines += [f"timestep {_g(setup['dt'])}", wall_line(0, model, 2, 0.0)]
    if len(r) == 1:
        lines.append(f"fix tmpl_1 all particletemplate/sphere 10007 atom_type 1 density constant {_g(mat.density)} "
                     f"radius constant {_g(r[0])}")
    else:
        sph = " ".join(f"{_g(x)} {_g(y)} {_g(z)} {_g(rr)}" for (x, y, z), rr in zip(c, r))
        i = setup["inertia"]
        i6 = [i[0, 0], i[0, 1], i[0, 2], i[1, 1], i[1, 2], i[2, 2]]
        lines.append(f"fix tmpl_1 all particletemplate/multisphere 10007 atom_type 1 density constant "
                     f"{_g(mat.density)} nspheres {len(r)} ntry {settings.liggghts_ntry} spheres {sph} type 1 "
                     f"mass {_g(setup['mass'])} inertia_tensor {' '.join(_g(v) for v in i6)} use_density")
    lines.append("fix dist_1 all particledistribution/discrete 20011 1 tmpl_1 1.0")
    lines.append("fix integrate all multisphere" if len(r) > 1 else "fix integrate all nve/sphere")
    # the bounding sphere must lie in the region (all_in): the centre of mass lands within eps above com
    lines.append(f"region insert_region block {_g(-rb)} {_g(rb + eps)} {_g(-rb)} {_g(rb + eps)} "
                 f"{_g(com[2] - rb)} {_g(com[2] + rb + eps)} units box")
    lines.append(f"fix insert all insert/pack seed 30011 distributiontemplate dist_1 vel constant 0.0 0.0 "
                 f"{_g(-spec.speed)} orientation template overlapcheck yes all_in yes insert_every once "
                 f"region insert_region particles_in_region 1 ntry_mc 10000")
    lines.append(f'dump trace all custom 1 {DROP_DUMP_FILE} id x y z vx vy vz')
    lines.append('dump_modify trace format "%d %.17g %.17g %.17g %.17g %.17g %.17g"')
    chunk = 50
    lines += ["compute zlow all reduce min z", "variable zlow equal c_zlow",
              "thermo_style custom step atoms c_zlow", f"thermo {chunk}", "thermo_modify lost error", "run 1",
              f"variable k loop {int(math.ceil(setup['n_steps_max'] / chunk))}", "label drop_loop",
              f"run {chunk} pre no post no",
              f'if "${{zlow}} > {_g(setup["z_separated"])}" then "jump SELF separated"',
              "next k", "jump SELF drop_loop", 'print "SDBD_DROP_NOT_SEPARATED"', "jump SELF finish",
              "label separated", 'print "SDBD_DROP_SEPARATED"', "label finish", 'print "SDBD_DONE"']
    return "\n".join(lines) + "\n"


def write_drop_deck(spec, setup: dict, workdir) -> Path:
    wd = Path(workdir)
    wd.mkdir(parents=True, exist_ok=True)
    (wd / DROP_DUMP_FILE).unlink(missing_ok=True)
    (wd / DROP_DECK_FILE).write_text(build_drop_deck(spec, setup))
    return wd / DROP_DECK_FILE
