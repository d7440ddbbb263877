"""Shared DEM formulas and the engine-independent half of every DEM exporter and reader.

Both the LIGGGHTS and the YADE plugin use this module, so the two runs of one scene share

* the contact-time formulas and the time step (:func:`rayleigh_time`, :func:`hertz_contact_time`,
  :func:`time_step`), with the stability refusal;
* the *species*: which template at which scale, how many bodies of each (:func:`species_plan`);
  a fixed-size component is one species, a size distribution is represented by
  ``settings.size_bins`` discrete sizes;
* the mass properties passed to the programs (:func:`mass_properties`), from the template's
  exact union volume and inertia (never from a Monte Carlo estimate of the programs);
* the insertion geometry (:func:`insertion_plan`) and the energy bound used to detect blow-ups;
* the read-back (:func:`assemble_packing`): bodies regrouped, unwrapped across periodic
  boundaries, centre of mass and orientation found by a Kabsch fit to the template, rigidity
  checked, lost bodies and overlaps above the bound reported as :class:`~plugins.base.BlowUp`.

Units: scene quantities are in scene length units; everything handed to a program is SI
(lengths times ``scene.length_unit``).  Functions say which they take.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from sdbd.verify import quaternion_matrix

from .base import BlowUp, DEMSettings, EngineError, MAX_DT_FRACTION, UnstableSettingsError

__all__ = [
    "GRAVITY",
    "rayleigh_time",
    "hertz_contact_time",
    "damping_ratio",
    "tension_free_restitution",
    "engine_restitution",
    "Species",
    "StartState",
    "MAX_START_SPECIES",
    "species_plan",
    "mass_properties",
    "InsertionPlan",
    "insertion_plan",
    "start_plan",
    "start_settle_delay",
    "START_FILE",
    "load_start",
    "check_placement",
    "time_step",
    "overlap_sample_steps",
    "settle_speed",
    "end_criterion",
    "random_quaternions",
    "quat_to_matrix",
    "matrix_to_quat",
    "random_placement",
    "rain_sequence",
    "entry_rounds",
    "round_placement",
    "entry_poses",
    "simulated_time_limit",
    "ROUND_MODES",
    "assemble_packing",
    "unwrap_bodies",
    "overlap_stats",
    "minimum_image",
]

#: Standard gravity, m/s**2, pointing along -z in every engine.
GRAVITY = 9.81

#: insertion modes that enter the bodies in rounds above the measured bed top
ROUND_MODES = ("top", "batch")
#: layer height of a round, in body extents, when ``DEMSettings.entry_layer`` is not given
DEFAULT_LAYER = {"top": 1.0, "batch": 10.0}
#: packing fraction that bounds the bed height from above (domain size, energy bound)
LOOSE_PHI = 0.2


# ----------------------------------------------------------------------------- formulas
def rayleigh_time(radius: float, density: float, youngs_modulus: float, poisson_ratio: float) -> float:
    """Rayleigh time of a sphere, s: ``pi r sqrt(rho / G) / (0.1631 nu + 0.8766)``,
    ``G = E / (2 (1 + nu))``.  All arguments SI."""
    if not (radius > 0 and density > 0 and youngs_modulus > 0):
        raise ValueError("radius, density and Young's modulus must be positive")
    g = youngs_modulus / (2.0 * (1.0 + poisson_ratio))
    return math.pi * radius * math.sqrt(density / g) / (0.1631 * poisson_ratio + 0.8766)


def hertz_contact_time(radius: float, density: float, youngs_modulus: float, poisson_ratio: float,
                       velocity: float) -> float:
    """Duration of an elastic Hertz impact of two equal spheres, s.

    ``t_H = 2.868 (m*^2 / (R* E*^2 v))^(1/5)`` with ``m* = m/2``, ``R* = r/2``,
    ``E* = E / (2 (1 - nu^2))`` and ``v`` the normal impact speed.  All arguments SI.
    """
    if velocity <= 0:
        return math.inf
    m = density * 4.0 / 3.0 * math.pi * radius**3
    m_eff, r_eff = m / 2.0, radius / 2.0
    e_eff = youngs_modulus / (2.0 * (1.0 - poisson_ratio**2))
    return 2.868 * (m_eff**2 / (r_eff * e_eff**2 * velocity)) ** 0.2


def damping_ratio(restitution: float) -> float:
    """``beta = -ln e / sqrt(ln^2 e + pi^2)``: the damping ratio both engines derive from the
    restitution coefficient they are given (LIGGGHTS' Hertz model, YADE's ``betan``/``betas`` over
    ``sqrt(5/6)``)."""
    if not 0.0 < restitution < 1.0:
        raise ValueError(f"restitution must lie in (0, 1), got {restitution!r}")
    ln_e = math.log(restitution)
    return -ln_e / math.sqrt(ln_e * ln_e + math.pi * math.pi)


def tension_free_restitution(beta: float) -> float:
    """Restitution of a Hertz contact with viscous damping ``2 sqrt(5/6) beta sqrt(m* k_n)``
    (``k_n = dF/d delta``) whose total normal force is never attractive.

    Dimensionless: ``x'' = -max(0, x^1.5 + c x^0.25 x')``, ``c = 2 sqrt(5/6) beta sqrt(1.5)``, from
    ``x = 0, x' = 1`` to the return to ``x = 0``; the result depends on ``beta`` only (not on mass,
    stiffness or speed).  Without the cut-off the same integral gives ``exp(-pi beta / sqrt(1 - beta^2))``
    (the engines' nominal restitution, to 1e-9).
    """
    from scipy.integrate import solve_ivp

    c = 2.0 * math.sqrt(5.0 / 6.0) * beta * math.sqrt(1.5)

    def rhs(_t, y):
        x = max(y[0], 0.0)
        return [y[1], -max(0.0, x**1.5 + c * x**0.25 * y[1])]

    def back(_t, y):
        return y[0]
    back.terminal, back.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 1e3), [0.0, 1.0], method="DOP853", events=back, rtol=1e-9, atol=1e-12)
    return float(-sol.y_events[0][0][1])


#: lowest restitution a tension-free damped Hertz contact reaches (beta -> 1)
MIN_TENSION_FREE_RESTITUTION = 0.136


@lru_cache(maxsize=64)
def engine_restitution(restitution: float) -> float:
    """The restitution coefficient handed to LIGGGHTS and YADE so that a sphere hitting a plane or
    a sphere head on rebounds at ``restitution`` although the contact force is never attractive
    (both engines cut the attractive end of the damped force off, which alone turns a nominal
    0.3 into 0.397).  Solves ``tension_free_restitution(beta) = restitution`` for the damping
    ratio and returns the nominal coefficient of that ratio, ``exp(-pi beta / sqrt(1 - beta^2))``.

    Raises
    ------
    ValueError
        ``restitution`` outside (MIN_TENSION_FREE_RESTITUTION, 1].
    """
    from scipy.optimize import brentq

    if restitution == 1.0:
        return 1.0                                       # no damping, nothing to cut off
    if not MIN_TENSION_FREE_RESTITUTION < restitution < 1.0:
        raise ValueError(f"restitution {restitution!r} cannot be reached by a tension-free damped Hertz contact "
                         f"(range {MIN_TENSION_FREE_RESTITUTION} .. 1)")
    beta = brentq(lambda b: tension_free_restitution(b) - restitution, 1e-9, 0.999999, xtol=1e-9)
    return float(math.exp(-math.pi * beta / math.sqrt(1.0 - beta * beta)))


# ------------------------------------------------------------------------------ species
@dataclass(frozen=True)
class Species:
    """One kind of body in a DEM run: a scene component at one scale.

    ``index`` is 0-based; LIGGGHTS atom type and multisphere type are ``index + 1``.
    """

    index: int
    component: int
    scale: float
    count: int
    template: object = field(repr=False, compare=False, hash=False)

    def centers(self, length_unit: float = 1.0) -> np.ndarray:
        return np.asarray(self.template.centers) * self.scale * length_unit

    def radii(self, length_unit: float = 1.0) -> np.ndarray:
        return np.asarray(self.template.radii) * self.scale * length_unit

    @property
    def volume(self) -> float:
        """Union volume, scene units**3."""
        return float(self.template.volume) * self.scale**3

    @property
    def bounding_radius(self) -> float:
        return float(self.template.bounding_radius) * self.scale

    @property
    def n_spheres(self) -> int:
        return int(self.template.n_spheres)

    @property
    def is_sphere(self) -> bool:
        return bool(self.template.is_sphere)


def _largest_remainder(total: int, fractions: np.ndarray) -> np.ndarray:
    raw = total * np.asarray(fractions, dtype=float)
    out = np.floor(raw).astype(int)
    rest = total - int(out.sum())
    if rest > 0:
        order = np.argsort(-(raw - out), kind="stable")
        out[order[:rest]] += 1
    return out


def _sample_scales(size, n: int, rng: np.random.Generator) -> np.ndarray:
    if size.kind == "fixed":
        return np.ones(n)
    if size.kind == "uniform":
        return rng.uniform(1.0 - size.width, 1.0 + size.width, n)
    z = rng.standard_normal(n)
    while np.any(np.abs(z) > 4.0):
        bad = np.abs(z) > 4.0
        z[bad] = rng.standard_normal(int(bad.sum()))
    return np.exp(size.sigma * z)


#: largest offset (scene units) between a packing's sphere centres and those its poses give
START_POSE_TOL = 1e-9
#: fall height (body extents) whose impact the time step of a run from given poses must resolve
START_FALL_EXTENTS = 2.0
#: simulated time a run from given poses runs before its settling test starts, in units of
#: sqrt(extent / g): a bed that is balanced but not stable has begun to move by then
START_MIN_TIME = 5.0
#: the start state of a run from given poses, in its work directory
START_FILE = "start.npz"
#: most distinct body kinds (template and scale) a run from a given state may have: each is a
#: template (and a LIGGGHTS atom type) of its own
MAX_START_SPECIES = 16


@dataclass(frozen=True)
class StartState:
    """Bodies at given poses, at rest: the start of a relaxation (see :mod:`plugins.relax`).

    ``species`` are the distinct (component, scale) pairs of the bodies, in order of first
    appearance; ``body_species`` (N,) the species of each body; ``com`` (N, 3) the centres of
    mass (scene units) and ``quat`` (N, 4) the orientations ``(w, x, y, z)``, body frame to world,
    in the packing's body order, which the relaxed packing keeps.
    """

    species: tuple
    body_species: np.ndarray = field(repr=False)
    com: np.ndarray = field(repr=False)
    quat: np.ndarray = field(repr=False)

    @classmethod
    def from_packing(cls, packing, scene) -> "StartState":
        """The start state of ``packing``, whose bodies must be ``scene``'s.

        Centres of mass outside the periodic cell are wrapped into it (the same bed).

        Raises
        ------
        EngineError
            a packing whose base, periodicity or templates are not the scene's, non-finite or
            non-unit orientations, non-positive scales, sphere centres that do not follow from the
            poses (:data:`START_POSE_TOL`), or more than :data:`MAX_START_SPECIES` distinct body
            sizes.
        """
        n = packing.n_bodies
        if n < 1:
            raise EngineError("the packing has no bodies: nothing to relax")
        if not (np.allclose(packing.box, scene.base, rtol=1e-12, atol=0)
                and tuple(bool(p) for p in packing.periodic) == tuple(bool(p) for p in scene.periodic)):
            raise EngineError(f"the packing's base {tuple(packing.box)} / periodicity {tuple(packing.periodic)} "
                              f"is not its scene's {tuple(scene.base)} / {tuple(scene.periodic)}")
        comp = np.asarray(packing.body_template, dtype=np.int64)
        if comp.max() >= len(scene.components) or len(packing.templates) > len(scene.components):
            raise EngineError(f"the packing's bodies use {len(packing.templates)} templates, its scene has "
                              f"{len(scene.components)} components")
        for i, t in enumerate(packing.templates):
            ref = scene.components[i].template
            if t.n_spheres != ref.n_spheres or not (np.allclose(t.centers, ref.centers, rtol=0, atol=1e-12)
                                                    and np.allclose(t.radii, ref.radii, rtol=0, atol=1e-12)):
                raise EngineError(f"template {i} of the packing ({t.name}) is not component {i} of its scene "
                                  f"({ref.name})")
        scale = np.asarray(packing.body_scale, dtype=float)
        if not np.all(np.isfinite(scale) & (scale > 0)):
            raise EngineError("the packing has bodies with a non-positive or non-finite scale")
        quat = np.array(packing.body_quat, dtype=float)
        norm = np.sqrt(np.sum(quat * quat, axis=1))
        if not np.all(np.isfinite(norm) & (np.abs(norm - 1.0) < 1e-9)):
            k = int(np.argmax(~np.isfinite(norm) | (np.abs(norm - 1.0) >= 1e-9)))
            raise EngineError(f"body {k} of the packing has no unit orientation quaternion (|q| = {norm[k]!r})")
        com = np.array(packing.body_com, dtype=float)
        if not np.all(np.isfinite(com)):
            raise EngineError("the packing has non-finite centres of mass")
        for ax in (0, 1):
            if scene.periodic[ax]:
                com[:, ax] -= scene.base[ax] * np.floor(com[:, ax] / scene.base[ax])
        keys, first, inverse = np.unique(np.column_stack([comp, scale]), axis=0, return_index=True,
                                         return_inverse=True)
        if len(keys) > MAX_START_SPECIES:
            raise EngineError(f"the packing has {len(keys)} distinct body sizes; a DEM run from a given state "
                              f"supports at most {MAX_START_SPECIES} (one template per size): relax beds of "
                              "fixed-size components")
        order = np.argsort(first, kind="stable")          # species in order of first appearance
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        body_species = rank[np.asarray(inverse).reshape(-1)]
        counts = np.bincount(body_species, minlength=len(order))
        species = tuple(Species(k, int(keys[j, 0]), float(keys[j, 1]), int(counts[k]),
                                scene.components[int(keys[j, 0])].template) for k, j in enumerate(order))
        state = cls(species, body_species.astype(np.int64), com, quat)
        diff = minimum_image(state.sphere_centers() - np.asarray(packing.sphere_centers, dtype=float),
                             packing.box, packing.periodic)
        worst = float(np.max(np.sqrt(np.sum(diff * diff, axis=1))))
        if worst > START_POSE_TOL:
            raise EngineError(f"the packing's sphere centres do not follow from its bodies' poses (largest offset "
                              f"{worst:.3e} scene units): its body_com/body_quat/body_scale are inconsistent")
        return state

    def save(self, path) -> None:
        """Write the state into ``path`` (``.npz``), for the reader of the run."""
        from sdbd.io.atomic import atomic_open

        with atomic_open(path, "wb") as fh:
            np.savez(fh, body_species=self.body_species, com=self.com, quat=self.quat,
                     species_component=np.array([sp.component for sp in self.species], dtype=np.int64),
                     species_scale=np.array([sp.scale for sp in self.species], dtype=float))

    @classmethod
    def load(cls, path, scene) -> "StartState":
        """The state :meth:`save` wrote, its templates taken from ``scene``'s components."""
        with np.load(path) as d:
            bs = np.asarray(d["body_species"], dtype=np.int64)
            counts = np.bincount(bs, minlength=len(d["species_scale"]))
            species = tuple(Species(k, int(c), float(sc), int(counts[k]), scene.components[int(c)].template)
                            for k, (c, sc) in enumerate(zip(d["species_component"], d["species_scale"])))
            return cls(species, bs, np.array(d["com"]), np.array(d["quat"]))

    def sphere_centers(self) -> np.ndarray:
        """(M, 3) sphere centres of every body in body order (scene units), from the poses."""
        out = []
        for k, s in enumerate(self.body_species):
            sp = self.species[s]
            out.append(self.com[k] + sp.centers() @ quat_to_matrix(self.quat[k]).T)
        return np.concatenate(out) if out else np.zeros((0, 3))


def load_start(workdir, scene, info: dict) -> StartState | None:
    """The start state a run directory was written with (``info`` is its ``deck.json``), or None."""
    if not info.get("start"):
        return None
    path = Path(workdir) / START_FILE
    if not path.exists():
        raise EngineError(f"{workdir}: the run starts from given poses but {START_FILE} is missing")
    return StartState.load(path, scene)


#: largest distance (scene units) between a placed sphere and its given position
START_PLACEMENT_TOL = 1e-5


def check_placement(start: StartState, placed, engine: str) -> dict:
    """Compare the bodies an engine placed (``placed``, a Packing read from its first frame) with
    the given poses: the largest sphere offset (minimum image on periodic axes), scene units.

    Raises
    ------
    EngineError
        an offset above :data:`START_PLACEMENT_TOL` (a body placed elsewhere, turned, or out of
        order).
    """
    ref = start.sphere_centers()
    got = np.asarray(placed.sphere_centers, dtype=float)
    if got.shape != ref.shape:
        raise EngineError(f"{engine} placed {len(got)} spheres, the start state has {len(ref)}")
    diff = minimum_image(got - ref, placed.box, placed.periodic)
    dist = np.sqrt(np.sum(diff * diff, axis=1))
    worst = int(np.argmax(dist)) if len(dist) else 0
    err = float(dist[worst]) if len(dist) else 0.0
    if err > START_PLACEMENT_TOL:
        raise EngineError(f"{engine} placed sphere {worst} (body {int(np.asarray(placed.sphere_body)[worst])}) "
                          f"{err:.3e} away from its given position (bound {START_PLACEMENT_TOL:g} scene units)")
    return {"max_sphere_offset": err, "bound": START_PLACEMENT_TOL, "units": "scene length units"}


def species_plan(scene, settings: DEMSettings | None = None, start: StartState | None = None):
    """Species of a DEM run and the species of every body, in insertion order (those of
    ``start`` when the run starts from given poses).

    Returns
    -------
    species : list of Species
    body_species : (N,) int array
        Species index of each body (a deterministic shuffle seeded by the scene), used by
        engines that place bodies themselves (YADE); LIGGGHTS only uses the counts.
    info : dict
        How size distributions were discretised (recorded in the metadata).
    """
    settings = settings or DEMSettings()
    if start is not None:
        return list(start.species), start.body_species, {"components": [], "start": "species of the given bodies"}
    if scene.count < 1:
        raise EngineError("the scene has no bodies (count = 0): nothing to settle")
    seed = settings.engine_seed(scene)
    counts = _largest_remainder(scene.count, scene.fractions)
    species: list[Species] = []
    info = {"components": []}
    for ci, (comp, n) in enumerate(zip(scene.components, counts)):
        if n == 0:
            continue
        if comp.size.kind == "fixed":
            species.append(Species(len(species), ci, 1.0, int(n), comp.template))
            info["components"].append({"component": ci, "kind": "fixed", "count": int(n)})
            continue
        rng = np.random.default_rng([seed, 0x5CA1E, ci])
        s = np.sort(_sample_scales(comp.size, int(n), rng))
        nb = min(settings.size_bins, int(n))
        bins = np.array_split(s, nb)
        reps = []
        for b in bins:
            scale = float(np.mean(b**3) ** (1.0 / 3.0))
            species.append(Species(len(species), ci, scale, len(b), comp.template))
            reps.append([scale, len(b), float(b.min()), float(b.max())])
        info["components"].append({"component": ci, "kind": comp.size.kind, "count": int(n),
                                   "bins": reps, "note": "equal-count bins at the volume-mean scale"})
    rng = np.random.default_rng([seed, 0xB0D1E5])
    body_species = np.repeat(np.arange(len(species)), [sp.count for sp in species])
    body_species = rng.permutation(body_species)
    return species, body_species, info


def mass_properties(sp: Species, density: float, length_unit: float) -> tuple[float, np.ndarray]:
    """Mass (kg) and inertia tensor about the centre of mass in the template frame (kg m²) of
    one body of species ``sp``, from the template's union volume and inertia."""
    s = sp.scale * length_unit
    mass = density * float(sp.template.volume) * s**3
    inertia = density * np.asarray(sp.template.inertia, dtype=float) * s**5
    return mass, inertia


# ------------------------------------------------------------------------------ geometry
def _supported_walls(scene):
    """Axis-aligned walls only: returns list of (axis, offset, sign) in scene units."""
    out = []
    for w in scene.all_walls():
        n = np.asarray(w.normal)
        ax = int(np.argmax(np.abs(n)))
        if abs(abs(n[ax]) - 1.0) > 1e-12:
            raise EngineError(f"wall with normal {tuple(n)} is not axis-aligned: the DEM exporters "
                              "support axis-aligned planar walls only")
        sign = 1.0 if n[ax] > 0 else -1.0
        out.append((ax, sign * w.offset, sign))   # plane coordinate x[ax] = sign*offset
    return out


@dataclass
class InsertionPlan:
    """Where bodies enter, scene units (except the SI energy bound)."""

    mode: str
    xy_lo: tuple
    xy_hi: tuple
    cylinder: tuple | None       # (cx, cy, R) of the container, or None
    base_top: float              # top of the floor / fixed spheres
    z_lo: float                  # lowest centre height of an inserted body
    z_hi: float                  # highest centre height of an inserted body
    region: tuple                # (x0, x1, y0, y1, z0, z1): region holding whole bodies
    bed_estimate: float          # expected bed top
    domain_top: float            # top of the simulation box
    rain_rate: float | None      # bodies per second
    rain_interval: float | None  # s between two entering bodies
    fall_height: float           # largest fall height of a centre, scene units
    impact_velocity: float       # m/s, largest expected impact speed
    energy_bound: float          # J: potential energy released + initial kinetic energy (bound)
    ke_ref: float                # J: N m g d, the kinetic-energy scale of the settle test
    mean_mass: float             # kg
    ref_size: float              # m, volume-equivalent diameter of the mean body
    wall_axes: list = field(default_factory=list)
    # rounds ("top", "batch"; see DEMSettings.insertion), scene units except where stated
    extent: float = 0.0          # body extent: largest bounding diameter
    entry_gap: float = 0.0       # bed top -> lowest point of an entering body
    entry_layer: float = 0.0     # height of the layer holding the entering centres
    round_size: int = 0          # bodies per round (the last round takes the rest)
    n_rounds: int = 0
    round_time: float = 0.0      # s between two rounds
    slow_speed: float = 0.0      # m/s: spheres slower than this count for the bed top

    def to_dict(self) -> dict:
        from dataclasses import asdict
        return asdict(self)


def _base_top(scene, walls) -> float:
    """Top of what the bodies rest on at the bottom: the floor plane, or the fixed spheres (not those
    of a cylinder, which are a wall), scene units."""
    fixed_top = float(np.max(scene.fixed_centers[:, 2] + scene.fixed_radii)) if len(scene.fixed_radii) else 0.0
    if scene.container == "cylinder":
        # the cylinder's spheres are walls, not a floor: bodies start above the floor
        fixed_top = 0.0
    base_top = fixed_top
    floors = [coord for ax, coord, sign in walls if ax == 2 and sign > 0]
    if floors:
        base_top = max(base_top, max(floors))
    return base_top


def _settle_scales(species: list[Species], density: float, length_unit: float) -> tuple[float, float, float]:
    """The scales of the settling test: mean body mass (kg), volume-equivalent diameter of the mean
    body (m) and ``ke_ref = N m g d`` (J)."""
    L = length_unit
    counts = np.array([sp.count for sp in species], dtype=float)
    vols = np.array([sp.volume for sp in species])
    masses = np.array([density * v * L**3 for v in vols])
    mean_mass = float((counts * masses).sum() / counts.sum())
    total_vol = float((counts * vols).sum())
    ref_size = float((6.0 / math.pi * total_vol / counts.sum()) ** (1.0 / 3.0)) * L
    ke_ref = float(counts.sum() * mean_mass * GRAVITY * ref_size)
    return mean_mass, ref_size, ke_ref


def insertion_plan(scene, settings: DEMSettings, species: list[Species],
                   start: StartState | None = None) -> InsertionPlan:
    """Where and how bodies enter (``settings.insertion``), or, with ``start``, the plan of a run
    from given poses (:func:`start_plan`)."""
    if start is not None:
        return start_plan(scene, settings, species, start)
    L = scene.length_unit
    rho = scene.material.density
    walls = _supported_walls(scene)
    rb = max(sp.bounding_radius for sp in species)
    # free space kept between a new body and a wall: the largest sphere radius (more than the
    # collider's verlet distance, see z_lo below)
    gap = max(float(np.max(sp.radii())) for sp in species)
    lx, ly = scene.base
    lo = [0.0, 0.0]
    hi = [lx, ly]
    for ax in (0, 1):
        if not scene.periodic[ax]:
            lo[ax] = rb
            hi[ax] = scene.base[ax] - rb
    for ax, coord, sign in walls:
        if ax < 2:
            if sign > 0:
                lo[ax] = max(lo[ax], coord + rb + gap)
            else:
                hi[ax] = min(hi[ax], coord - rb - gap)
    cyl = None
    if scene.container == "cylinder":
        cx, cy, R = scene.cylinder
        cyl = (cx, cy, R)
        lo = [max(lo[0], cx - R + rb), max(lo[1], cy - R + rb)]
        hi = [min(hi[0], cx + R - rb), min(hi[1], cy + R - rb)]
    if hi[0] <= lo[0] or hi[1] <= lo[1]:
        raise EngineError(f"the container is too narrow for bodies of bounding radius {rb:g}")
    area = (hi[0] - lo[0]) * (hi[1] - lo[1])
    if cyl is not None:
        area = math.pi * max(cyl[2] - rb, 1e-12) ** 2
    base_top = _base_top(scene, walls)
    counts = np.array([sp.count for sp in species], dtype=float)
    vols = np.array([sp.volume for sp in species])
    bvols = np.array([4.0 / 3.0 * math.pi * sp.bounding_radius**3 for sp in species])
    total_vol = float((counts * vols).sum())
    bed = base_top + total_vol / (area * 0.40)
    # free space under the lowest body: bodies never start within the collider's verlet distance
    # of the floor (YADE missed floor contacts of such bodies when the floor is a box bigger than
    # the periodic cell)
    z_lo = base_top + rb + gap
    rounds = {}
    if settings.insertion in ROUND_MODES:
        # sized by the area open to the centres (bounding spheres are placed there)
        rounds = _round_plan(scene, settings, rb, area, float(bvols.max()))
        # the bed top is not known in advance: bound it with a loose packing (phi = 0.2)
        bed_hi = base_top + total_vol / (area * LOOSE_PHI)
        z_lo = bed_hi + rounds["entry_gap"] + rb
        z_hi = z_lo + rounds["entry_layer"]
        rain_rate = rain_interval = None
    else:
        z_lo = bed + 2.0 * rb
        z_hi = z_lo + 0.5 * rb
        rain_rate = settings.rain_rate or scene.count / 0.5
        rain_interval = 1.0 / rain_rate
    region = (lo[0] - rb, hi[0] + rb, lo[1] - rb, hi[1] + rb, z_lo - rb, z_hi + rb)
    domain_top = max(z_hi, bed) + 4.0 * rb
    fall = z_hi - base_top
    if rounds:
        # a body falls at most from the top of the layer to one body extent below the bed top
        fall = rounds["entry_gap"] + rounds["entry_layer"] + 2.0 * rb + rounds["extent"]
    v_imp = math.sqrt(settings.insert_velocity**2 + 2.0 * GRAVITY * fall * L)
    masses = np.array([rho * v * L**3 for v in vols])
    mean_mass, ref_size, ke_ref = _settle_scales(species, rho, L)
    energy = float((counts * masses).sum() * (GRAVITY * (z_hi + rb) * L + 0.5 * settings.insert_velocity**2))
    return InsertionPlan(settings.insertion, tuple(lo), tuple(hi), cyl, base_top, z_lo, z_hi, region, bed,
                         domain_top, rain_rate, rain_interval, fall, v_imp, energy, ke_ref, mean_mass, ref_size,
                         [list(w) for w in walls], **rounds)


def start_plan(scene, settings: DEMSettings, species: list[Species], start: StartState) -> InsertionPlan:
    """The plan of a run from the bodies of ``start``, at rest, gravity on (mode ``"start"``).

    Nothing enters: the "region" is the bed's bounding box.  The domain reaches ten body extents
    above the highest body.  The energy bound is the potential energy of every body above the
    lowest height a centre of mass can reach (one bounding radius below the floor, the lowest
    fixed sphere top or the lowest body, whichever is lowest): all that gravity can release.  The
    time step must resolve the contact of a body that has fallen two body extents (bodies of a
    stable bed touch their supports; one that slides or tips off moves at about that speed when it
    meets the next).
    """
    L = scene.length_unit
    rho = scene.material.density
    walls = _supported_walls(scene)
    rb = max(sp.bounding_radius for sp in species)
    base_top = _base_top(scene, walls)
    com = start.com
    z_lo, z_hi = float(com[:, 2].min()), float(com[:, 2].max())
    lo = (float(com[:, 0].min()), float(com[:, 1].min()))
    hi = (float(com[:, 0].max()), float(com[:, 1].max()))
    region = (lo[0] - rb, hi[0] + rb, lo[1] - rb, hi[1] + rb, z_lo - rb, z_hi + rb)
    extent = 2.0 * rb
    domain_top = z_hi + rb + 10.0 * extent
    v_imp = math.sqrt(2.0 * GRAVITY * START_FALL_EXTENTS * extent * L)
    masses = np.array([rho * sp.volume * L**3 for sp in species])
    z_floor = min(base_top, z_lo) - rb
    energy = float(np.sum(masses[start.body_species] * GRAVITY * (com[:, 2] - z_floor) * L))
    mean_mass, ref_size, ke_ref = _settle_scales(species, rho, L)
    cyl = tuple(scene.cylinder) if scene.container == "cylinder" else None
    return InsertionPlan("start", lo, hi, cyl, base_top, z_lo, z_hi, region, z_hi + rb, domain_top, None, None,
                         START_FALL_EXTENTS * extent, v_imp, energy, ke_ref, mean_mass, ref_size,
                         [list(w) for w in walls], extent=extent)


def start_settle_delay(plan: InsertionPlan, length_unit: float) -> float:
    """Simulated time (s) a run from given poses runs before its settling test may pass:
    :data:`START_MIN_TIME` times ``sqrt(extent / g)`` (the time a body tipping off a balanced
    pose needs to move by its own size).  Zero for a pour."""
    if plan.mode != "start":
        return 0.0
    return START_MIN_TIME * math.sqrt(plan.extent * length_unit / GRAVITY)


def _fall_time(height_si: float, v0: float) -> float:
    """Time (s) to fall ``height_si`` metres from the downward speed ``v0`` (m/s)."""
    return (math.sqrt(v0 * v0 + 2.0 * GRAVITY * height_si) - v0) / GRAVITY


def _round_plan(scene, settings: DEMSettings, rb: float, area: float, bounding_volume: float) -> dict:
    """Round sizes and timing of ``insertion="top"``/``"batch"`` (see :class:`InsertionPlan`)."""
    L = scene.length_unit
    extent = 2.0 * rb
    layer_extents = settings.entry_layer if settings.entry_layer is not None else DEFAULT_LAYER[settings.insertion]
    gap = settings.entry_gap * extent
    layer = layer_extents * extent
    # bounding spheres fill insert_fraction of the layer of centres: a thin layer is nearly a
    # monolayer, and counting the whole region (layer + 2 r_b) there put 27 unit spheres on a
    # 6 x 6 base, an areal coverage of 0.59, more than LIGGGHTS' insertion could place
    size = int(settings.insert_fraction * area * layer / bounding_volume)
    size = max(1, min(size, scene.count))
    n_rounds = -(-scene.count // size)
    v0 = settings.insert_velocity
    # the next round waits until a body entering at the top of the layer has fallen to one body
    # extent below the bed top: the region is free again, the bed top has been reached
    round_time = _fall_time((gap + layer + 2.0 * rb + extent) * L, v0)
    slow = 0.5 * math.sqrt(v0 * v0 + 2.0 * GRAVITY * gap * L)
    return {"extent": extent, "entry_gap": gap, "entry_layer": layer, "round_size": size, "n_rounds": n_rounds,
            "round_time": round_time, "slow_speed": slow}


def entry_rounds(plan: InsertionPlan, n_bodies: int) -> list[np.ndarray]:
    """Body indices (insertion order) entering in each round of ``plan``."""
    if plan.n_rounds < 1:
        raise ValueError(f"insertion {plan.mode!r} has no rounds")
    return [np.arange(k, min(k + plan.round_size, n_bodies)) for k in range(0, n_bodies, plan.round_size)]


def simulated_time_limit(settings: DEMSettings, plan: InsertionPlan) -> float:
    """Largest simulated time of a run, s: ``max_time`` after the last round has entered."""
    return settings.max_time + plan.n_rounds * plan.round_time


def settle_speed(settings: DEMSettings, plan: InsertionPlan) -> float:
    """Speed (m/s) that corresponds to the kinetic-energy threshold: ``sqrt(2 g d settle_ke)``."""
    return math.sqrt(2.0 * GRAVITY * plan.ref_size * settings.settle_ke)


def end_criterion(settings: DEMSettings, plan: InsertionPlan, dt: float, check_steps: int) -> dict:
    """The end criterion as recorded with every run (both engines use the same definition)."""
    common = {"consecutive_checks": settings.settle_checks, "check_interval_s": check_steps * dt,
              "all_bodies_inserted": True}
    if settings.end_criterion == "unbalanced":
        return {"kind": "unbalanced", "threshold": settings.settle_unbalanced,
                "definition": "YADE unbalancedForce() below threshold", **common}
    return {"kind": "ke", "threshold_ratio": settings.settle_ke, "threshold_J": settings.settle_ke * plan.ke_ref,
            "ke_ref_J": plan.ke_ref, "ke_ref": "N m g d (mean body mass, volume-equivalent diameter)",
            "moving_fraction": settings.settle_moving_fraction, "settle_speed_m_s": settle_speed(settings, plan),
            "definition": "(translational + rotational kinetic energy) / (N m g d) below threshold_ratio, or "
                          "at most moving_fraction of the spheres faster than settle_speed", **common}


def time_step(scene, settings: DEMSettings, species: list[Species], plan: InsertionPlan) -> dict:
    """The time step (s) and the numbers it was derived from; refuses unstable settings.

    Raises
    ------
    UnstableSettingsError
        ``dt_fraction`` above :data:`~plugins.base.MAX_DT_FRACTION`, or a step that leaves fewer
        than ``settings.min_steps_per_contact`` steps in the Hertz contact time of the
        hardest expected impact.
    """
    m = scene.material
    L = scene.length_unit
    r_min = min(float(np.min(sp.radii())) for sp in species)
    if len(scene.fixed_radii):
        r_min = min(r_min, float(np.min(scene.fixed_radii)))
    r_si = r_min * L
    t_r = rayleigh_time(r_si, m.density, m.youngs_modulus, m.poisson_ratio)
    if settings.dt_fraction > MAX_DT_FRACTION:
        raise UnstableSettingsError(
            f"time step {settings.dt_fraction:g} T_R = {settings.dt_fraction * t_r:.3e} s is above the "
            f"stability limit {MAX_DT_FRACTION:g} T_R = {MAX_DT_FRACTION * t_r:.3e} s (Rayleigh time "
            f"T_R = {t_r:.3e} s of the smallest sphere, r = {r_si:.3e} m, E = {m.youngs_modulus:.3e} Pa)")
    dt = settings.dt_fraction * t_r
    t_h = hertz_contact_time(r_si, m.density, m.youngs_modulus, m.poisson_ratio, plan.impact_velocity)
    steps = t_h / dt
    if steps < settings.min_steps_per_contact:
        raise UnstableSettingsError(
            f"time step {dt:.3e} s ({settings.dt_fraction:g} T_R) resolves the Hertz contact time "
            f"{t_h:.3e} s of an impact at {plan.impact_velocity:.3g} m/s with only {steps:.1f} steps "
            f"(need >= {settings.min_steps_per_contact:g}); lower dt_fraction or the fall height")
    return {"dt": dt, "rayleigh_time": t_r, "dt_fraction": settings.dt_fraction, "r_min": r_si,
            "hertz_time": t_h, "impact_velocity": plan.impact_velocity, "steps_per_contact": steps}


def overlap_sample_steps(ts: dict) -> int:
    """Steps between two samples of the largest contact overlap: a fifth of the shortest Hertz
    contact expected (so a sample falls within about 5 % of the peak of every impact)."""
    return max(1, int(ts["steps_per_contact"] // 5))


# ------------------------------------------------------------------------------ periodic images
def minimum_image(d: np.ndarray, box, periodic) -> np.ndarray:
    """Wrap the difference vectors ``d`` (..., 3) into the nearest image on the periodic axes
    (x, y) of a cell of base ``box``, in place; returns ``d``."""
    for ax in (0, 1):
        if periodic[ax]:
            d[..., ax] -= box[ax] * np.round(d[..., ax] / box[ax])
    return d


# ------------------------------------------------------------------------------ rotations
def random_quaternions(n: int, rng: np.random.Generator) -> np.ndarray:
    """Uniformly distributed unit quaternions ``(w, x, y, z)`` (Shoemake)."""
    u1, u2, u3 = rng.random((3, n))
    a, b = np.sqrt(1.0 - u1), np.sqrt(u1)
    q = np.column_stack([a * np.sin(2 * np.pi * u2), a * np.cos(2 * np.pi * u2),
                         b * np.sin(2 * np.pi * u3), b * np.cos(2 * np.pi * u3)])
    q = q[:, [3, 0, 1, 2]]
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions (w, x, y, z), normalised first → (..., 3, 3) rotation matrices."""
    return quaternion_matrix(q)


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices → (..., 4) unit quaternions (w, x, y, z), ``w >= 0``
    (of a matrix that is not exactly orthogonal: the nearest rotation's)."""
    r = np.asarray(r, dtype=float)
    shp = r.shape[:-2]
    flat = r.reshape(-1, 3, 3)
    if len(flat) == 0:
        return np.empty(shp + (4,))
    q = Rotation.from_matrix(flat).as_quat()[:, [3, 0, 1, 2]]  # scipy's are scalar-last
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q.reshape(shp + (4,))


# ------------------------------------------------------------------------------ placement
def random_placement(scene, plan: InsertionPlan, species: list[Species], body_species: np.ndarray,
                     rng: np.random.Generator, max_tries: int = 2000):
    """Random non-overlapping centres (bounding spheres) and uniform random orientations for a
    batch insertion, scene units.  Raises :class:`EngineError` when the region is too small."""
    n = len(body_species)
    rb = np.array([species[s].bounding_radius for s in body_species])
    pos = np.empty((n, 3))
    per = scene.periodic
    box = np.array(scene.base)
    lo = np.array([plan.xy_lo[0], plan.xy_lo[1], plan.z_lo])
    hi = np.array([plan.xy_hi[0], plan.xy_hi[1], plan.z_hi])
    # bin grid for neighbour search
    cell = 2.0 * rb.max()
    placed = 0
    grid: dict = {}
    nbin = np.maximum(1, np.floor(box / cell).astype(int))

    def key(p):
        kx = int(np.floor(p[0] / cell)) % nbin[0] if per[0] else int(np.floor(p[0] / cell))
        ky = int(np.floor(p[1] / cell)) % nbin[1] if per[1] else int(np.floor(p[1] / cell))
        return kx, ky, int(np.floor(p[2] / cell))

    for i in range(n):
        ok = False
        for _ in range(max_tries):
            p = lo + rng.random(3) * (hi - lo)
            if plan.cylinder is not None:
                cx, cy, R = plan.cylinder
                if math.hypot(p[0] - cx, p[1] - cy) > R - rb[i]:
                    continue
            kx, ky, kz = key(p)
            clash = False
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    for dz in (-1, 0, 1):
                        gx, gy = kx + dx, ky + dy
                        if per[0]:
                            gx %= nbin[0]
                        if per[1]:
                            gy %= nbin[1]
                        for j in grid.get((gx, gy, kz + dz), ()):
                            d = minimum_image(pos[j] - p, box, per)
                            if d @ d < (rb[i] + rb[j]) ** 2:
                                clash = True
                                break
                        if clash:
                            break
                    if clash:
                        break
                if clash:
                    break
            if not clash:
                ok = True
                break
        if not ok:
            raise EngineError(f"could not place body {i} of {n} without overlap in the insertion region "
                              f"(z {plan.z_lo:.3g}..{plan.z_hi:.3g}); lower insert_fraction")
        pos[i] = p
        grid.setdefault(key(p), []).append(i)
        placed += 1
    quats = random_quaternions(n, rng)
    return pos, quats


#: random stream of the entry poses (a constant so that both engines draw the same ones)
ENTRY_STREAM = 0x7ADE


def round_placement(scene, plan: InsertionPlan, species: list[Species], body_species: np.ndarray,
                    rng: np.random.Generator):
    """Entry poses for the rounds of ``insertion="top"``/``"batch"``, scene units.

    Returns ``offsets`` (N, 3): x, y of each centre and its height above the bottom of the
    layer of centres (``0 .. plan.entry_layer``), non-overlapping (bounding spheres) within a
    round; and ``quats`` (N, 4).  An engine places body ``i`` of a round at
    ``z = z_top + plan.entry_gap + plan.extent / 2 + offsets[i, 2]`` (the offsets are
    non-overlapping for any common shift).
    """
    from dataclasses import replace

    layer = replace(plan, z_lo=0.0, z_hi=plan.entry_layer)
    offsets = np.empty((len(body_species), 3))
    quats = np.empty((len(body_species), 4))
    for idx in entry_rounds(plan, len(body_species)):
        offsets[idx], quats[idx] = random_placement(scene, layer, species, body_species[idx], rng)
    return offsets, quats


def entry_poses(scene, settings: DEMSettings, plan: InsertionPlan, species: list[Species],
                body_species: np.ndarray):
    """The entry poses of ``insertion="top"``/``"batch"`` that both engines use: the offsets and
    quaternions of :func:`round_placement`, drawn from the scene's engine seed, so that LIGGGHTS and
    YADE enter the same body at the same place above the bed top, turned the same way.  The
    offsets span the whole base on periodic axes."""
    rng = np.random.default_rng([settings.engine_seed(scene), ENTRY_STREAM])
    return round_placement(scene, plan, species, body_species, rng)


def rain_sequence(scene, plan: InsertionPlan, species: list[Species], body_species: np.ndarray,
                  rng: np.random.Generator, insert_velocity: float, max_tries: int = 5000):
    """Entry positions for ``insertion="rain"``: one body every ``plan.rain_interval`` s at the
    top of the rain layer, at an (x, y) that does not overlap the bodies entered earlier, which
    are assumed in free fall (true above the bed).  Scene units; returns centres, quaternions
    and entry times (s)."""
    n = len(body_species)
    L = scene.length_unit
    rb = np.array([species[s].bounding_radius for s in body_species])
    box = np.array(scene.base)
    pos = np.empty((n, 3))
    times = np.arange(n) * plan.rain_interval
    for i in range(n):
        for _ in range(max_tries):
            p = np.array([plan.xy_lo[0] + rng.random() * (plan.xy_hi[0] - plan.xy_lo[0]),
                          plan.xy_lo[1] + rng.random() * (plan.xy_hi[1] - plan.xy_lo[1]), plan.z_hi])
            if plan.cylinder is not None:
                cx, cy, R = plan.cylinder
                if math.hypot(p[0] - cx, p[1] - cy) > R - rb[i]:
                    continue
            clash = False
            j = i - 1
            while j >= 0:
                dt = times[i] - times[j]
                zj = plan.z_hi - (insert_velocity * dt + 0.5 * GRAVITY * dt * dt) / L
                if zj < p[2] - 4.0 * rb.max():
                    break
                d = minimum_image(np.array([pos[j, 0] - p[0], pos[j, 1] - p[1], zj - p[2]]), box, scene.periodic)
                if d @ d < (rb[i] + rb[j]) ** 2 * 1.1:
                    clash = True
                    break
                j -= 1
            if not clash:
                break
        else:
            raise EngineError("rain insertion: no free entry position; lower rain_rate")
        pos[i] = p
    return pos, random_quaternions(n, rng), times


# ------------------------------------------------------------------------------- reading
def _kabsch(ref: np.ndarray, pts: np.ndarray):
    """Batch Kabsch: rotations ``R`` (n,3,3) and translations ``t`` (n,3) with
    ``pts ≈ ref @ R.T + t``; ``ref`` (m,3) is centred at the centre of mass (origin)."""
    cr = ref.mean(axis=0)
    cp = pts.mean(axis=1)
    a = ref - cr
    b = pts - cp[:, None, :]
    h = np.einsum("mi,nmj->nij", a, b)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.einsum("nij,njk->nik", u, vt)))
    dm = np.ones((len(pts), 3))
    dm[:, 2] = d
    r = np.einsum("nji,nj,nkj->nik", vt, dm, u)
    t = cp - np.einsum("nij,j->ni", r, cr)
    return r, t


def overlap_stats(centers, radii, body, periodic, box, walls=None, fixed_centers=None, fixed_radii=None,
                  body_of_fixed=-1):
    """Overlaps between spheres of different bodies, with fixed spheres, and with walls.

    Overlap ``delta = r_i + r_j - |x_i - x_j|`` (or ``r - distance to the wall``), relative to
    the smaller radius.  Returns a dict: ``max``, ``mean``, ``count`` (contacts with positive
    overlap), ``max_wall``, ``worst`` (indices of the worst pair).
    """
    from scipy.spatial import cKDTree

    c = np.asarray(centers, dtype=float)
    r = np.asarray(radii, dtype=float)
    b = np.asarray(body)
    if fixed_centers is not None and len(fixed_radii):
        c = np.vstack([c, fixed_centers])
        r = np.concatenate([r, fixed_radii])
        b = np.concatenate([b, np.full(len(fixed_radii), body_of_fixed)])
    n_moving = len(centers)
    x = c.copy()
    big = 1e9
    boxsize = np.full(3, big)
    for ax in (0, 1):
        if periodic[ax]:
            x[:, ax] = np.mod(x[:, ax], box[ax])
            x[:, ax][x[:, ax] >= box[ax]] = 0.0
            boxsize[ax] = box[ax]
    shift = x.min(axis=0)
    for ax in range(3):
        if boxsize[ax] == big:
            x[:, ax] -= shift[ax]
    rel = []
    worst = None
    if len(x) > 1:
        tree = cKDTree(x, boxsize=boxsize)
        pairs = tree.query_pairs(2.0 * float(r.max()), output_type="ndarray")
        if len(pairs):
            i, j = pairs[:, 0], pairs[:, 1]
            keep = (b[i] != b[j]) & ((i < n_moving) | (j < n_moving))
            i, j = i[keep], j[keep]
            d = minimum_image(x[i] - x[j], box, periodic)
            dist = np.linalg.norm(d, axis=1)
            ov = (r[i] + r[j] - dist) / np.minimum(r[i], r[j])
            pos = ov > 0
            rel = list(ov[pos])
            if len(ov):
                k = int(np.argmax(ov))
                worst = (int(i[k]), int(j[k]), float(ov[k]))
    max_wall = 0.0
    nwall = 0
    if walls is not None:
        cm, rm = np.asarray(centers, dtype=float), np.asarray(radii, dtype=float)
        for w in np.asarray(walls, dtype=float).reshape(-1, 4):
            dist = cm @ w[:3] - w[3]
            ov = (rm - dist) / rm
            pos = ov > 0
            nwall += int(pos.sum())
            if pos.any():
                max_wall = max(max_wall, float(ov.max()))
                rel.extend(ov[pos])
    rel = np.asarray(rel)
    return {"max": float(rel.max()) if len(rel) else 0.0, "mean": float(rel.mean()) if len(rel) else 0.0,
            "count": int(len(rel)), "wall_contacts": nwall, "max_wall": max_wall,
            "worst_pair": worst}


def unwrap_order(ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A spanning tree of a template's spheres built from its shortest centre-to-centre links
    (Prim): ``(child, parent)`` index arrays in an order where every parent comes first.  Every
    link is at most the longest edge any spanning tree needs, so unwrapping along it holds while
    that edge is below half a period, whatever the body's extent."""
    m = len(ref)
    d = np.linalg.norm(ref[:, None, :] - ref[None, :, :], axis=2)
    in_tree = np.zeros(m, bool)
    in_tree[0] = True
    best = d[0].copy()
    parent_of = np.zeros(m, int)
    child, parent = [], []
    for _ in range(m - 1):
        k = int(np.argmin(np.where(in_tree, np.inf, best)))
        child.append(k)
        parent.append(int(parent_of[k]))
        in_tree[k] = True
        closer = d[k] < best
        best = np.where(closer, d[k], best)
        parent_of = np.where(closer, k, parent_of)
    return np.array(child, int), np.array(parent, int)


def unwrap_bodies(p: np.ndarray, ref: np.ndarray, box, periodic) -> None:
    """Undo periodic wrapping of bodies in place: ``p`` (k, m, 3) sphere centres of k bodies of one
    template (``ref`` (m, 3)), each sphere moved to the image nearest its parent in
    :func:`unwrap_order`.  Valid for bodies of any extent up to the scene's limit as long as the
    template's longest spanning-tree link is below half a period (a link of touching or overlapping
    spheres is at most their two radii)."""
    if p.shape[1] == 1:
        return
    child, parent = unwrap_order(ref)
    for ax in (0, 1):
        if periodic[ax]:
            for c, q in zip(child, parent):
                p[:, c, ax] -= box[ax] * np.round((p[:, c, ax] - p[:, q, ax]) / box[ax])


def assemble_packing(scene, settings: DEMSettings, species: list[Species], positions_si: np.ndarray,
                     radii_si: np.ndarray, body_key: np.ndarray, order_key: np.ndarray,
                     sphere_species: np.ndarray, engine: str, meta: dict):
    """Turn the spheres read from a DEM run into a :class:`sdbd.packing.Packing`.

    Parameters
    ----------
    positions_si, radii_si : (M, 3), (M,)
        Sphere centres and radii in metres (periodic positions may be wrapped sphere by sphere).
    body_key : (M,) int
        Body identity (LIGGGHTS ``id_multisphere`` or atom id, YADE clump order); bodies are
        numbered in increasing key order, which is the insertion order.
    order_key : (M,) int
        Order of a sphere within its body, matching the template's sphere order.
    sphere_species : (M,) int
        Species index of each sphere.

    Raises
    ------
    BlowUp
        Lost bodies, bodies with the wrong number of spheres, non-finite positions, bodies that
        are no longer rigid, or overlaps above ``settings.overlap_bound``.
    """
    from sdbd.packing import Packing

    L = scene.length_unit
    pos = np.asarray(positions_si, dtype=float) / L
    rad = np.asarray(radii_si, dtype=float) / L
    body_key = np.asarray(body_key)
    sp_of = np.asarray(sphere_species, dtype=int)
    if not np.all(np.isfinite(pos)) or not np.all(np.isfinite(rad)):
        raise BlowUp(f"{engine}: non-finite sphere positions in the final state (the run blew up)")
    order = np.lexsort((np.asarray(order_key), body_key))
    pos, rad, body_key, sp_of = pos[order], rad[order], body_key[order], sp_of[order]
    keys, start, counts = np.unique(body_key, return_index=True, return_counts=True)
    n = len(keys)
    if n != scene.count:
        raise BlowUp(f"{engine}: lost bodies: the scene has {scene.count} bodies, the final state holds {n}",
                     {"expected": scene.count, "found": int(n)})
    body_sp = sp_of[start]
    if np.any(sp_of != np.repeat(body_sp, counts)):
        raise EngineError(f"{engine}: spheres of one body carry different species")
    expected_m = np.array([species[s].n_spheres for s in body_sp])
    if np.any(counts != expected_m):
        bad = int(np.flatnonzero(counts != expected_m)[0])
        raise BlowUp(f"{engine}: body {keys[bad]} has {counts[bad]} spheres, its template has {expected_m[bad]} "
                     "(lost spheres)")
    box = np.array(scene.base)
    per = scene.periodic
    com = np.empty((n, 3))
    rot = np.empty((n, 3, 3))
    max_strain = 0.0
    max_fit = 0.0
    for sp in species:
        sel = np.flatnonzero(body_sp == sp.index)
        if len(sel) == 0:
            continue
        m = sp.n_spheres
        idx = start[sel][:, None] + np.arange(m)[None, :]
        p = pos[idx]                          # (k, m, 3)
        r = rad[idx]
        ref_r = sp.radii()
        if np.max(np.abs(r - ref_r[None, :])) > 1e-9 * float(ref_r.max()) + 1e-12:
            raise EngineError(f"{engine}: sphere radii of species {sp.index} ({sp.template.name} x {sp.scale:g}) "
                              f"do not match the template (max difference "
                              f"{np.max(np.abs(r - ref_r[None, :])):.3e})")
        ref = sp.centers()
        unwrap_bodies(p, ref, box, per)
        if m == 1:
            rr = np.broadcast_to(np.eye(3), (len(sel), 3, 3)).copy()
            t = p[:, 0, :]
        else:
            rr, t = _kabsch(ref, p)
            fit = p - (np.einsum("nij,mj->nmi", rr, ref) + t[:, None, :])
            max_fit = max(max_fit, float(np.max(np.linalg.norm(fit, axis=2))) / (2 * sp.bounding_radius))
            iu = np.triu_indices(m, 1)
            d0 = np.linalg.norm(ref[iu[0]] - ref[iu[1]], axis=1)
            d = np.linalg.norm(p[:, iu[0]] - p[:, iu[1]], axis=2)
            strain = np.abs(d - d0[None, :]) / d0[None, :]
            s_max = float(strain.max())
            max_strain = max(max_strain, s_max)
            if s_max > settings.rigidity_tol:
                k = int(np.unravel_index(np.argmax(strain), strain.shape)[0])
                raise BlowUp(f"{engine}: body {int(sel[k])} is not rigid: an intra-body distance differs from the "
                             f"template by {s_max:.3e} (relative; bound {settings.rigidity_tol:g})",
                             {"strain": s_max})
        # wrap the centre of mass into the periodic cell, move the body along
        shift = np.zeros((len(sel), 3))
        for ax in (0, 1):
            if per[ax]:
                shift[:, ax] = -box[ax] * np.floor(t[:, ax] / box[ax])
        t = t + shift
        p = p + shift[:, None, :]
        pos[idx] = p
        com[sel] = t
        rot[sel] = rr
    quat = matrix_to_quat(rot)
    sphere_body = np.repeat(np.arange(n), counts)
    # containment: every body must still be in the domain
    lo_z = -1.0 * max(sp.bounding_radius for sp in species)
    if np.any(com[:, 2] < lo_z):
        k = int(np.argmin(com[:, 2]))
        raise BlowUp(f"{engine}: body {k} fell through the floor (centre of mass at z = {com[k, 2]:.4g})",
                     {"z": float(com[k, 2])})
    walls = scene.wall_array()
    ov = overlap_stats(pos, rad, sphere_body, per, box, walls, scene.fixed_centers, scene.fixed_radii)
    ov["bound"] = settings.overlap_bound
    if ov["max"] > settings.overlap_bound:
        raise BlowUp(f"{engine}: overlap {ov['max']:.4g} of the smaller radius exceeds the bound "
                     f"{settings.overlap_bound:g} (worst pair {ov['worst_pair']}, worst wall overlap "
                     f"{ov['max_wall']:.4g})", ov)
    scales = np.array([species[s].scale for s in body_sp])
    comps = np.array([species[s].component for s in body_sp], dtype=np.int64)
    meta = dict(meta)
    meta["readback"] = {"units": "scene length units (metres / length_unit)", "length_unit": L,
                        "rigidity_max_relative_strain": max_strain, "kabsch_max_residual": max_fit,
                        "overlap": ov, "bodies": int(n), "spheres": int(len(pos)),
                        "engine_body_ids": keys.tolist(),
                        "body_identity": "packing body k is the engine's body engine_body_ids[k] (LIGGGHTS "
                                         "id_multisphere or atom id, YADE clump insertion index)"}
    meta.setdefault("scene", scene.to_dict())
    return Packing(pos, rad, sphere_body, comps, com, quat, box, per, scene.templates, body_scale=scales,
                   walls=walls, fixed_centers=scene.fixed_centers, fixed_radii=scene.fixed_radii,
                   engine=engine, meta=meta)
