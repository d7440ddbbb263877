"""One interface for every deposition engine: export, run, read.

Every engine (SDBD itself, LIGGGHTS, YADE, or a further DEM code added as a plugin) turns one
:class:`sdbd.Scene` into a run in a work directory and reads the result back as a
:class:`sdbd.packing.Packing` in scene units.  The three steps are separate so that a deck can
be inspected before anything runs, and a finished run re-read without running it again:

``export(scene, workdir, settings) -> Path``
    Write the input (a LIGGGHTS deck, a YADE script, a scene file) into ``workdir``.  Every
    check that can be made before running is made here: settings that cannot be stable are
    refused with :class:`UnstableSettingsError` before any file is written.
``run(scene, workdir, settings, timeout, progress) -> RunResult``
    Run the program as a subprocess, keep its log in ``workdir``, and record the outcome in
    ``workdir/run.json``.  A failing program raises :class:`RunFailed` with its own error text.
``read(workdir, scene) -> Packing``
    Read the settled bed.  A run that blew up, lost bodies or did not settle is never read back
    as a result: :class:`BlowUp` or :class:`RunFailed` is raised instead.

Engines are found through the entry-point group ``sdbd.engines`` (see :func:`get_engine`).
"""
from __future__ import annotations

import abc
import dataclasses
import json
import math
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

__all__ = [
    "EngineError",
    "UnstableSettingsError",
    "RunFailed",
    "BlowUp",
    "DEMSettings",
    "RunResult",
    "Progress",
    "Engine",
    "ENTRY_POINT_GROUP",
    "BUILTIN_ENGINES",
    "available_engines",
    "engine_names",
    "get_engine",
]


# ------------------------------------------------------------------------------ exceptions

def check_timeout(timeout: Optional[float]) -> Optional[float]:
    """``timeout`` as a float: ``None`` (no limit) or a finite number of seconds > 0.

    Raises
    ------
    ValueError
        For zero, a negative number, NaN or inf (a limit of zero would otherwise mean "none").
    """
    if timeout is None:
        return None
    try:
        t = float(timeout)
    except (TypeError, ValueError):
        raise ValueError(f"timeout must be a number of seconds, got {timeout!r}") from None
    if not (math.isfinite(t) and t > 0):
        raise ValueError(f"timeout must be a finite number of seconds > 0 (or None for no limit), got {timeout!r}")
    return t


class EngineError(RuntimeError):
    """Base class of every engine failure (also raised for scenes an engine cannot export)."""


class UnstableSettingsError(EngineError, ValueError):
    """Settings that cannot give a stable run (refused before anything runs)."""


class RunFailed(EngineError):
    """The program failed, timed out, or did not reach the end criterion.

    Attributes
    ----------
    returncode : int or None
        Exit code of the program (None when it was killed on a timeout).
    log_path : Path or None
        The program's log, kept in the work directory.
    engine_error : str
        The program's own error text, verbatim (empty when there is none).
    """

    def __init__(self, message: str, *, returncode: int | None = None, log_path: Path | None = None,
                 engine_error: str = ""):
        full = message
        if engine_error:
            full += "\n--- engine output ---\n" + engine_error.rstrip()
        if log_path is not None:
            full += f"\n(log: {log_path})"
        super().__init__(full)
        self.returncode = returncode
        self.log_path = log_path
        self.engine_error = engine_error


class BlowUp(EngineError):
    """The run became unstable: lost bodies, growing energy, overlaps above the bound, or a
    body that is no longer rigid.  ``details`` holds the measured numbers."""

    def __init__(self, message: str, details: dict | None = None):
        super().__init__(message)
        self.details = dict(details or {})


# ------------------------------------------------------------------------------- settings
#: The largest time step, as a fraction of the Rayleigh time of the smallest sphere, that is
#: accepted at all.  Above it a Hertzian granular run is not stable in either program.
MAX_DT_FRACTION = 0.3

INSERTION_MODES = ("top", "batch", "rain")
END_CRITERIA = ("ke", "unbalanced")


@dataclass(frozen=True)
class DEMSettings:
    """Numerical settings of a DEM settling run.  All defaults are documented here; physical
    parameters (density, stiffness, restitution, friction) come from ``scene.material``.

    Parameters
    ----------
    dt_fraction : float
        Time step as a fraction of the Rayleigh time ``T_R`` of the smallest sphere
        (``T_R = pi r sqrt(rho/G) / (0.1631 nu + 0.8766)``).  Default 0.1.  Values above
        :data:`MAX_DT_FRACTION` (0.3) are refused as unstable.
    min_steps_per_contact : float
        The Hertz contact time of the hardest expected impact (two of the smallest spheres
        meeting at the largest fall speed) must span at least this many steps.  Default 10.
    insertion : {"top", "batch", "rain"}
        How bodies enter; ``"top"`` (default) and ``"batch"`` enter in *rounds*: before each
        round the bed top ``z_top`` is measured (the highest sphere top among the bodies'
        spheres slower than half the speed of a body that has fallen ``entry_gap``; the floor
        when there are none), and the round's bodies enter at random non-overlapping positions
        and random orientations in a layer whose bottom is ``entry_gap`` body extents above
        ``z_top``, all at the downward speed ``insert_velocity``.  ``"top"`` uses a layer of
        ``entry_layer`` (default 1) body extents, ``"batch"`` a cloud of ``entry_layer``
        (default 10) body extents: in both the largest fall height, in body extents, does not
        depend on the shape or the number of bodies.  The next round starts when a body from
        the top of the layer has had the time to fall to ``z_top`` plus one body extent.
        ``"rain"``: bodies enter one at a time at ``rain_rate`` bodies per second at random
        positions in a thin layer above a bed top estimated with phi = 0.40.
    insert_fraction : float
        Bodies per round (``"top"``, ``"batch"``): their bounding spheres fill this fraction of
        the layer of centres (base area x ``entry_layer``).  Default 0.2.
    entry_gap : float
        ``"top"``/``"batch"``: free height between the bed top and the lowest point of an
        entering body, in body extents (the largest bounding diameter of the scene's bodies).
        Default 1.
    entry_layer : float or None
        ``"top"``/``"batch"``: height of the layer holding the entering centres, in body
        extents; default 1 (``"top"``) or 10 (``"batch"``).
    insert_velocity : float
        Initial downward speed of inserted bodies, m/s.  Default 0.1.
    rain_rate : float or None
        Bodies per second for ``insertion="rain"``; default ``count / 0.5 s``.
    end_criterion : {"ke", "unbalanced"}
        ``"ke"``: the run has settled when the total kinetic energy (translational and
        rotational) divided by ``N m g d`` (``m``: mean body mass, ``d``: mean body size) is
        below ``settle_ke``.  ``"unbalanced"`` (YADE only): YADE's ``unbalancedForce()`` below
        ``settle_unbalanced``.  In both cases every body must have been inserted and the test
        must pass at ``settle_checks`` consecutive checks.  With ``"ke"`` the bed also counts as
        settled when at most ``settle_moving_fraction`` of its spheres move faster than the
        speed ``sqrt(2 g d settle_ke)`` that corresponds to the threshold: a few rattlers rolling
        in a cage on a frictional floor without rolling resistance keep a constant kinetic
        energy for ever (seen with LIGGGHTS), while the bed itself no longer changes.  Which of
        the two conditions ended the run is recorded.
    settle_ke : float
        Default 1e-6 (a body of 1 mm moving at about 0.14 mm/s).
    settle_unbalanced : float
        Default 0.01.
    settle_checks : int
        Consecutive passing checks required.  Default 2.
    settle_moving_fraction : float
        See ``end_criterion``; default 0.02, 0 disables the second condition.
    check_interval : float
        Simulated time between two checks (and progress reports), s.  Default 0.01.
    max_time : float
        Simulated time limit, s.  A run that has not settled by then fails with
        :class:`RunFailed` (its log says "not settled").  Default 3.0.
    overlap_bound : float
        Largest accepted overlap of two spheres (or a sphere and a wall) in the settled bed,
        as a fraction of the smaller radius.  Default 0.05.  Above it the bed is a blow-up.
    rigidity_tol : float
        Intra-body distances read back must match the template to this relative tolerance.
        Default 1e-6.
    energy_blowup : float
        The kinetic energy can never exceed the potential energy released plus the initial
        kinetic energy; a run whose kinetic energy exceeds ``energy_blowup`` times that bound
        is stopped as a blow-up.  Default 2.0.
    size_bins : int
        Continuous size distributions are represented by this many discrete sizes (equal-count
        bins of the sampled scale factors, each bin at its volume-mean scale).  Default 8.
    liggghts_mass : {"explicit", "montecarlo"}
        ``"explicit"`` (default) passes the template's exact mass and inertia tensor to
        ``particletemplate/multisphere`` (``mass ... inertia_tensor ... use_density``);
        ``"montecarlo"`` lets LIGGGHTS estimate them with ``liggghts_ntry`` samples.
    liggghts_ntry : int
        Monte Carlo samples per template (also used for the overlap check LIGGGHTS runs in any
        case).  Default 1_000_000.
    yade_discretization : int
        Grid cells per bounding-box length YADE uses to find each clump's centre of mass and
        principal axes.  Mass and principal moments are then overwritten with the template's
        exact values (the difference is recorded).  Default 30; 0 uses YADE's sum over
        members (only correct for non-overlapping members).
    yade_damping : float
        YADE's numerical (Cundall) damping; 0 (default) keeps the dynamics comparable with
        LIGGGHTS, which has none.
    rolling_viscous_damping : float
        LIGGGHTS ``epsd`` rolling viscous damping coefficient used when the material has
        rolling friction.  Default 0.3.
    threads : int
        Processes/threads; 1 (default) for reproducible runs.
    seed : int or None
        Seed of the engine's random choices; default derived from ``scene.seed``.
    extra : dict
        Engine-specific options, recorded in the metadata.
    """

    dt_fraction: float = 0.1
    min_steps_per_contact: float = 10.0
    insertion: str = "top"
    insert_fraction: float = 0.2
    entry_gap: float = 1.0
    entry_layer: Optional[float] = None
    insert_velocity: float = 0.1
    rain_rate: Optional[float] = None
    end_criterion: str = "ke"
    settle_ke: float = 1e-6
    settle_unbalanced: float = 0.01
    settle_checks: int = 2
    settle_moving_fraction: float = 0.02
    check_interval: float = 0.01
    max_time: float = 3.0
    overlap_bound: float = 0.05
    rigidity_tol: float = 1e-6
    energy_blowup: float = 2.0
    size_bins: int = 8
    liggghts_mass: str = "explicit"
    liggghts_ntry: int = 1_000_000
    yade_discretization: int = 30
    yade_damping: float = 0.0
    rolling_viscous_damping: float = 0.3
    threads: int = 1
    seed: Optional[int] = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        def positive(name):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"DEM setting {name} must be positive and finite, got {v!r}")

        for name in ("dt_fraction", "min_steps_per_contact", "insert_fraction", "settle_ke",
                     "settle_unbalanced", "check_interval", "max_time", "overlap_bound", "rigidity_tol",
                     "energy_blowup"):
            positive(name)
        if not (isinstance(self.insert_velocity, (int, float)) and math.isfinite(self.insert_velocity)
                and self.insert_velocity >= 0):
            raise ValueError(f"DEM setting insert_velocity must be >= 0 (m/s, downward), got {self.insert_velocity!r}")
        if self.insertion not in INSERTION_MODES:
            raise ValueError(f"insertion must be one of {INSERTION_MODES}, got {self.insertion!r}")
        if self.end_criterion not in END_CRITERIA:
            raise ValueError(f"end_criterion must be one of {END_CRITERIA}, got {self.end_criterion!r}")
        if not (0.0 <= self.settle_moving_fraction < 0.5):
            raise ValueError(f"settle_moving_fraction must be in [0, 0.5), got {self.settle_moving_fraction!r}")
        if self.rain_rate is not None:
            positive("rain_rate")
        positive("entry_gap")
        if self.entry_layer is not None:
            positive("entry_layer")
        if self.insert_fraction >= 0.35:
            raise ValueError(f"insert_fraction = {self.insert_fraction} is too dense for random insertion "
                             "of bounding spheres (use < 0.35)")
        for name in ("settle_checks", "size_bins", "liggghts_ntry", "threads"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"DEM setting {name} must be a positive integer, got {v!r}")
        if self.liggghts_mass not in ("explicit", "montecarlo"):
            raise ValueError(f"liggghts_mass must be 'explicit' or 'montecarlo', got {self.liggghts_mass!r}")
        if not (isinstance(self.yade_discretization, int) and self.yade_discretization >= 0):
            raise ValueError(f"yade_discretization must be an integer >= 0, got {self.yade_discretization!r}")
        if not (0.0 <= self.yade_damping < 1.0):
            raise ValueError(f"yade_damping must be in [0, 1), got {self.yade_damping!r}")
        if not (0.0 <= self.rolling_viscous_damping):
            raise ValueError(f"rolling_viscous_damping must be >= 0, got {self.rolling_viscous_damping!r}")
        # The stability limit is checked here and again (with the scene's numbers) in
        # plugins.dem.time_step, so that no engine can be handed an unstable step.
        if self.dt_fraction > MAX_DT_FRACTION:
            raise UnstableSettingsError(
                f"time step fraction dt_fraction = {self.dt_fraction:g} of the Rayleigh time is above the "
                f"stability limit {MAX_DT_FRACTION:g}: a Hertzian DEM run with such a step is not stable. "
                f"Use dt_fraction <= {MAX_DT_FRACTION:g} (0.1-0.2 is usual).")

    def replace(self, **changes) -> "DEMSettings":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "DEMSettings":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown DEM settings: {', '.join(unknown)}")
        return cls(**d)

    def engine_seed(self, scene) -> int:
        """A positive seed for the engine, from ``seed`` or the scene's seed."""
        s = self.seed if self.seed is not None else scene.seed
        return int(s) % 2_000_000_000


# ------------------------------------------------------------------------------ run result
@dataclass
class Progress:
    """One progress report of a running engine."""

    step: int
    time: float
    kinetic_energy: float          # J (SI), translational + rotational
    ke_ratio: float                # kinetic energy / (N m g d)
    bodies: int                    # bodies present so far
    unbalanced: float = float("nan")
    moving_fraction: float = float("nan")   # spheres faster than the settle speed / all spheres


@dataclass
class RunResult:
    """What a run did.  Saved as ``workdir/run.json`` (see :meth:`save`)."""

    engine: str
    returncode: Optional[int]
    wall_time: float
    steps: int
    simulated_time: float
    settled: bool
    status: str                    # "settled", "not_settled", "blowup", "failed", "timeout"
    end_criterion: dict
    ke_history: list               # [[step, time, ke (J), ke_ratio, bodies, moving_fraction], ...]
    log_path: str
    stderr_tail: str = ""
    message: str = ""
    details: dict = field(default_factory=dict)
    command: list = field(default_factory=list)
    version: str = ""

    def save(self, workdir: str | os.PathLike) -> Path:
        p = Path(workdir) / "run.json"
        p.write_text(json.dumps(dataclasses.asdict(self), indent=1, default=_json_default))
        return p

    @classmethod
    def load(cls, workdir: str | os.PathLike) -> "RunResult":
        p = Path(workdir) / "run.json"
        if not p.exists():
            raise EngineError(f"{workdir} holds no finished run (no run.json): run the engine first")
        return cls(**json.loads(p.read_text()))

    def summary(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("ke_history")
        d["n_checks"] = len(self.ke_history)
        d["final_ke_ratio"] = self.ke_history[-1][3] if self.ke_history else None
        return d


def _json_default(o):
    try:
        import numpy as np
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


ProgressCallback = Callable[[Progress], None]


# -------------------------------------------------------------------------------- engine
class Engine(abc.ABC):
    """A deposition engine.  Subclasses set :attr:`name` and implement the four methods."""

    name: str = ""
    #: Units of what :meth:`read` returns: always scene length units.
    units = "scene length units (SI metres / scene.length_unit)"

    @classmethod
    @abc.abstractmethod
    def available(cls) -> bool:
        """Whether the engine can run on this machine (its program is installed)."""

    @classmethod
    def unavailable_reason(cls) -> str:
        return "" if cls.available() else f"engine {cls.name!r} is not available"

    @classmethod
    def version(cls) -> str:
        return ""

    @abc.abstractmethod
    def export(self, scene, workdir: str | os.PathLike, settings: DEMSettings | None = None) -> Path:
        """Write the engine input into ``workdir``; returns the main input file."""

    @abc.abstractmethod
    def run(self, scene, workdir: str | os.PathLike, settings: DEMSettings | None = None,
            timeout: float | None = None, progress: ProgressCallback | None = None) -> RunResult:
        """Run the exported input (exporting first when needed)."""

    @abc.abstractmethod
    def read(self, workdir: str | os.PathLike, scene):
        """Read the settled bed as a :class:`sdbd.packing.Packing` in scene units."""

    def deposit(self, scene, workdir: str | os.PathLike | None = None, settings: DEMSettings | None = None,
                timeout: float | None = None, progress: ProgressCallback | None = None):
        """export + run + read.  Without ``workdir`` the run happens in a fresh temporary
        directory, removed once the bed is read (kept when the run fails, for its log); with
        ``workdir`` the deck, log and output stay there and ``packing.meta['workdir']`` names it."""
        settings = settings or DEMSettings()
        timeout = check_timeout(timeout)  # refused before the export, not after it
        temporary = workdir is None
        wd = Path(tempfile.mkdtemp(prefix=f"sdbd-{self.name}-")) if temporary else Path(workdir)
        wd.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        self.export(scene, wd, settings)
        self.run(scene, wd, settings, timeout=timeout, progress=progress)
        packing = self.read(wd, scene)
        if temporary:
            shutil.rmtree(wd, ignore_errors=True)
        else:
            packing.meta.setdefault("workdir", str(wd))
        packing.meta.setdefault("deposit_wall_time", time.perf_counter() - t0)
        return packing

    #: whether :meth:`export` and :meth:`run` take ``start`` (bodies at given poses, see
    #: :func:`plugins.relax.relax`)
    supports_start: bool = False

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"


# ----------------------------------------------------------------------------- discovery
ENTRY_POINT_GROUP = "sdbd.engines"
BUILTIN_ENGINES = {
    "sdbd": "plugins.sdbd_engine:SDBDEngine",
    "liggghts": "plugins.liggghts:LiggghtsEngine",
    "yade": "plugins.yade:YadeEngine",
}


def _load_target(target: str):
    import importlib

    module, _, attr = target.partition(":")
    obj = importlib.import_module(module)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


def _entry_points() -> dict[str, Any]:
    """name -> entry point (or target string) of every registered engine.

    Entry points of the group ``sdbd.engines`` come first; the three built-in engines are
    added when the package is not installed (no entry points at all) or when an installed
    distribution does not declare them.
    """
    found: dict[str, Any] = {}
    try:
        from importlib.metadata import entry_points

        eps = entry_points()
        group = eps.select(group=ENTRY_POINT_GROUP) if hasattr(eps, "select") else eps.get(ENTRY_POINT_GROUP, [])
        for ep in group:
            found.setdefault(ep.name, ep)
    except Exception:  # pragma: no cover - broken metadata must not hide the built-ins
        pass
    for name, target in BUILTIN_ENGINES.items():
        found.setdefault(name, target)
    return found


def engine_names() -> list[str]:
    """Every registered engine name (available on this machine or not)."""
    return sorted(_entry_points())


def get_engine(name: str) -> Engine:
    """An instance of the engine registered as ``name``."""
    eps = _entry_points()
    if name not in eps:
        raise EngineError(f"unknown engine {name!r}; registered engines: {', '.join(sorted(eps))}")
    ep = eps[name]
    cls = _load_target(ep) if isinstance(ep, str) else ep.load()
    engine = cls() if isinstance(cls, type) else cls
    if not isinstance(engine, Engine):
        raise EngineError(f"entry point {name!r} does not give a plugins.base.Engine (got {type(engine).__name__})")
    return engine


def available_engines() -> list[str]:
    """Names of the registered engines whose program is installed here."""
    out = []
    for name in engine_names():
        try:
            if get_engine(name).available():
                out.append(name)
        except Exception:
            continue
    return out
