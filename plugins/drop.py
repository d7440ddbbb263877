"""Drop tests: one body of a template dropped onto the floor, in LIGGGHTS or YADE.

A drop test checks the contact physics of a DEM engine on the smallest possible case: one rigid
body moving at ``speed`` straight down onto a flat floor, **without gravity** (so the impact speed
is the entry speed whatever the start height, and the rebound speed stays constant once the body
has left the floor).  The body starts with its lowest point ``gap`` sphere radii above the floor,
without rotation, in one of these orientations (from the principal axes of the template's exact
inertia tensor):

``"end-on"``
    the axis of the smallest principal moment (a rod's long axis) vertical;
``"flat"``
    the axis of the largest principal moment vertical (a rod lies flat, a plate lies on its face);
``"random:SEED"``
    a uniformly random orientation from the integer ``SEED``.

Measured (:class:`DropResult`): the effective restitution ``e = V_z(after) / speed`` of the centre
of mass, the largest sphere–floor overlap during the run in units of that sphere's radius, the
largest number of spheres touching the floor at once, the number of separate floor contacts
(impacts), steps, simulated and wall time.  The run ends when every sphere centre is more than two
bounding radii above the floor (no rotation can bring the body back) or after ``max_time``.

Both engines get the material of the scene and the same time step rule as a scene run
(``dt_fraction`` of the Rayleigh time of the smallest sphere); the deck and script are built by the
engine modules from the same pieces as a scene run (:func:`plugins.liggghts.deck.build_drop_deck`,
:func:`plugins.yade.script.build_drop_script`).  Units: SI inside, ``speed`` in m/s.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from .base import MAX_DT_FRACTION, DEMSettings, EngineError, RunFailed, UnstableSettingsError
from .dem import hertz_contact_time, mass_properties, rayleigh_time, Species

__all__ = ["DropSpec", "DropResult", "drop_rotation", "drop_setup", "analyse_trace", "run_drop",
           "DROP_ENGINES", "TRACE_FILE"]

DROP_ENGINES = ("liggghts", "yade")
#: per-step trace both engines write: time, centre-of-mass velocity, sphere centre heights
TRACE_FILE = "trace.npz"


def drop_rotation(template, orientation: str) -> Rotation:
    """Rotation from the template frame to the drop frame (z up) for ``orientation``.

    ``"end-on"`` maps the eigenvector of the smallest principal moment onto z, ``"flat"`` that of
    the largest, ``"random:SEED"`` is :meth:`Rotation.random` seeded with ``SEED``.  A sphere's
    orientation is irrelevant (identity for the principal ones).
    """
    if orientation.startswith("random:"):
        try:
            seed = int(orientation.split(":", 1)[1])
        except ValueError:
            raise ValueError(f"orientation {orientation!r}: the seed after 'random:' must be an integer") from None
        return Rotation.random(random_state=seed)
    if orientation not in ("end-on", "flat"):
        raise ValueError(f"unknown drop orientation {orientation!r} (known: 'end-on', 'flat', 'random:SEED')")
    inertia = np.asarray(template.inertia, dtype=float)
    moments, axes = np.linalg.eigh(inertia)          # ascending moments, columns are the axes
    if np.isclose(moments[0], moments[2], rtol=1e-9):
        return Rotation.identity()
    up = axes[:, 0] if orientation == "end-on" else axes[:, 2]
    # a right-handed frame whose third axis is `up`: the rotation maps it onto (x, y, z)
    side = axes[:, 2] if orientation == "end-on" else axes[:, 0]
    frame = np.column_stack([side, np.cross(up, side), up])
    return Rotation.from_matrix(frame.T)


@dataclass(frozen=True)
class DropSpec:
    """One drop test.

    Parameters
    ----------
    template : sdbd template
        The body (template units are scene length units).
    material : sdbd.scene.Material
        Density, stiffness, restitution, friction and rolling friction of body and floor.
    length_unit : float
        Metres per scene length unit.
    orientation : str
        ``"end-on"``, ``"flat"`` or ``"random:SEED"`` (see :func:`drop_rotation`).
    speed : float
        Impact speed, m/s (> 0).
    gap : float
        Start height of the body's lowest point above the floor, in radii of the smallest sphere.
    dt_fraction : float
        Time step as a fraction of the Rayleigh time of the smallest sphere (as in a scene run).
    max_time : float
        Simulated time limit after the impact, s.
    """

    template: object = field(repr=False)
    material: object
    length_unit: float = 1e-3
    orientation: str = "end-on"
    speed: float = 1.0
    gap: float = 0.05
    dt_fraction: float = 0.1
    max_time: float = 0.05

    def __post_init__(self):
        if not (self.speed > 0 and math.isfinite(self.speed)):
            raise ValueError(f"drop speed must be a positive number of m/s, got {self.speed!r}")
        if not (self.gap > 0):
            raise ValueError(f"drop gap must be positive (radii of the smallest sphere), got {self.gap!r}")
        if not (self.length_unit > 0):
            raise ValueError(f"length_unit must be positive, got {self.length_unit!r}")
        if not (self.max_time > 0):
            raise ValueError(f"max_time must be positive, got {self.max_time!r}")
        drop_rotation(self.template, self.orientation)      # refuses an unknown orientation now

    def settings(self) -> DEMSettings:
        """The DEM settings of the run (time step rule; validated like a scene run's)."""
        return DEMSettings(dt_fraction=self.dt_fraction)

    def to_dict(self) -> dict:
        return {"template": self.template.name, "orientation": self.orientation, "speed": self.speed,
                "gap": self.gap, "dt_fraction": self.dt_fraction, "max_time": self.max_time,
                "length_unit": self.length_unit, "material": asdict(self.material)}


def drop_setup(spec: DropSpec) -> dict:
    """Everything both engines need, SI units.

    Returns a dict with ``centers`` (m, 3) sphere centres relative to the centre of mass in the drop
    frame, ``radii`` (m,), ``com`` (3,) start position of the centre of mass (floor at z = 0),
    ``mass`` (kg), ``inertia`` (3, 3) in the drop frame (kg m²), ``quat`` (w, x, y, z) of the
    rotation template → drop frame, ``dt`` (s), ``bounding_radius`` (m), ``z_separated`` (m: every
    sphere centre above it means the body has left for good), ``n_steps_max``, ``hertz_time`` (s).
    """
    L = spec.length_unit
    mat = spec.material
    rot = drop_rotation(spec.template, spec.orientation)
    sp = Species(0, 0, 1.0, 1, spec.template)
    mass, inertia = mass_properties(sp, mat.density, L)
    centers = rot.apply(sp.centers(L))
    radii = sp.radii(L)
    r_min = float(radii.min())
    t_r = rayleigh_time(r_min, mat.density, mat.youngs_modulus, mat.poisson_ratio)
    settings = spec.settings()
    if settings.dt_fraction > MAX_DT_FRACTION:
        raise UnstableSettingsError(f"drop test: time step {settings.dt_fraction:g} T_R is above the stability "
                                    f"limit {MAX_DT_FRACTION:g} T_R")
    dt = settings.dt_fraction * t_r
    t_h = hertz_contact_time(r_min, mat.density, mat.youngs_modulus, mat.poisson_ratio, spec.speed)
    if t_h / dt < settings.min_steps_per_contact:
        raise UnstableSettingsError(f"drop test: the time step {dt:.3e} s resolves the Hertz contact time "
                                    f"{t_h:.3e} s at {spec.speed:g} m/s with only {t_h / dt:.1f} steps (need >= "
                                    f"{settings.min_steps_per_contact:g}); lower dt_fraction or the speed")
    lowest = float(np.min(centers[:, 2] - radii))
    com = np.array([0.0, 0.0, spec.gap * r_min - lowest])
    rb = float(np.max(np.linalg.norm(centers, axis=1) + radii))
    t_fall = spec.gap * r_min / spec.speed
    return {"centers": centers, "radii": radii, "com": com, "mass": mass,
            "inertia": rot.as_matrix() @ inertia @ rot.as_matrix().T,
            "quat": np.roll(rot.as_quat(), 1), "dt": dt, "rayleigh_time": t_r, "hertz_time": t_h,
            "bounding_radius": rb, "z_separated": 2.0 * rb,
            "n_steps_max": int(math.ceil((t_fall + spec.max_time) / dt))}


@dataclass
class DropResult:
    """Outcome of one drop test (see the module docstring for the definitions)."""

    engine: str
    orientation: str
    template: str
    restitution: float
    impact_velocity: float        # m/s, measured centre-of-mass V_z before the first contact (negative)
    rebound_velocity: float       # m/s, centre-of-mass V_z at the end
    peak_overlap: float           # largest sphere-floor overlap / that sphere's radius
    max_contacts: int             # most spheres touching the floor at once
    impacts: int                  # separate floor-contact episodes
    separated: bool               # the body left the floor for good before max_time
    steps: int
    simulated_time: float
    wall_time: float
    dt: float
    version: str = ""
    workdir: str = ""

    def to_dict(self) -> dict:
        return asdict(self)


def analyse_trace(t, vcom, z, radii, speed: float) -> dict:
    """Drop metrics from a trace.

    Parameters
    ----------
    t : (n,) s;  vcom : (n, 3) centre-of-mass velocity, m/s;  z : (n, m) sphere centre heights
    above the floor, m;  radii : (m,) m;  speed : impact speed, m/s.
    """
    t = np.asarray(t, float)
    vcom = np.asarray(vcom, float).reshape(len(t), 3)
    z = np.asarray(z, float).reshape(len(t), -1)
    radii = np.asarray(radii, float)
    if len(t) < 2:
        raise EngineError("drop trace has fewer than two samples")
    if not np.all(np.isfinite(vcom)) or not np.all(np.isfinite(z)):
        raise EngineError("drop trace holds non-finite values (the run blew up)")
    overlap = (radii[None, :] - z) / radii[None, :]
    touching = overlap > 0
    n_touch = touching.sum(axis=1)
    starts = np.flatnonzero((n_touch[1:] > 0) & (n_touch[:-1] == 0)) + 1
    impacts = int(len(starts) + (n_touch[0] > 0))
    if impacts == 0:
        raise EngineError("the body never touched the floor (drop trace too short)")
    first = int(starts[0]) if len(starts) else 0
    return {"restitution": float(vcom[-1, 2] / speed), "impact_velocity": float(vcom[max(first - 1, 0), 2]),
            "rebound_velocity": float(vcom[-1, 2]), "peak_overlap": float(max(overlap.max(), 0.0)),
            "max_contacts": int(n_touch.max()), "impacts": impacts, "touching_at_end": bool(n_touch[-1] > 0)}


def run_drop(spec: DropSpec, engine: str, workdir, timeout: float | None = 600) -> DropResult:
    """Run one drop test with ``engine`` (``"liggghts"`` or ``"yade"``) in ``workdir``.

    Raises
    ------
    RunFailed
        The program is missing or failed (its own error text is included).
    """
    if engine not in DROP_ENGINES:
        raise ValueError(f"drop tests run in {DROP_ENGINES}, not {engine!r}")
    wd = Path(workdir)
    wd.mkdir(parents=True, exist_ok=True)
    (wd / TRACE_FILE).unlink(missing_ok=True)
    setup = drop_setup(spec)
    t0 = time.perf_counter()
    if engine == "liggghts":
        from .liggghts.deck import write_drop_deck
        from .liggghts.run import run_drop_deck
        write_drop_deck(spec, setup, wd)
        out = run_drop_deck(wd, setup, timeout=timeout)
    else:
        from .yade.script import write_drop_script
        from .yade.run import run_drop_script
        write_drop_script(spec, setup, wd)
        out = run_drop_script(wd, timeout=timeout)
    wall = time.perf_counter() - t0
    if not (wd / TRACE_FILE).exists():
        raise RunFailed(f"{engine} drop test wrote no trace ({wd})")
    with np.load(wd / TRACE_FILE) as tr:
        m = analyse_trace(tr["t"], tr["vcom"], tr["z"], setup["radii"], spec.speed)
        steps = int(tr["steps"])
    res = DropResult(engine=engine, orientation=spec.orientation, template=spec.template.name,
                     restitution=m["restitution"], impact_velocity=m["impact_velocity"],
                     rebound_velocity=m["rebound_velocity"], peak_overlap=m["peak_overlap"],
                     max_contacts=m["max_contacts"], impacts=m["impacts"],
                     separated=bool(out["separated"]) and not m["touching_at_end"], steps=steps,
                     simulated_time=steps * setup["dt"], wall_time=wall, dt=setup["dt"],
                     version=out.get("version", ""), workdir=str(wd))
    tmp = wd / "drop.json.tmp"
    tmp.write_text(json.dumps({"spec": spec.to_dict(), "result": res.to_dict()}, indent=1))
    tmp.replace(wd / "drop.json")
    return res
