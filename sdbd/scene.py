"""Scene description: container, particle mixture, count, seed, material, tolerances.

A :class:`Scene` is the one description that every engine (SDBD itself, LIGGGHTS, YADE)
turns into a run. It validates everything at construction so that bad input fails before
any work, with an error that names the problem.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

from ._codes import GUARD_POLICY
from .templates import Template

__all__ = [
    "Wall",
    "SizeDistribution",
    "Component",
    "Material",
    "Tolerances",
    "Scene",
    "rough_floor",
    "cylinder_spheres",
    "default_memory_limit",
    "parse_bytes",
]


def _finite_vector(value, n: int, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,):
        raise ValueError(f"{what} must have {n} components, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be finite, got {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class Wall:
    """The plane ``normal · x = offset``; ``normal`` is a unit vector pointing into the domain.

    Parameters
    ----------
    normal : (3,) array_like
        Direction into the domain. Must be a unit vector (to 1e-9): it is never rescaled
        silently.
    offset : float
        Plane offset, in scene length units.
    """

    normal: tuple
    offset: float

    def __post_init__(self):
        n = _finite_vector(self.normal, 3, "wall normal")
        norm = float(np.linalg.norm(n))
        if abs(norm - 1.0) > 1e-9:
            raise ValueError(f"wall normal must be a unit vector, |n| = {norm!r}")
        if not math.isfinite(self.offset):
            raise ValueError(f"wall offset must be finite, got {self.offset!r}")
        object.__setattr__(self, "normal", tuple(float(x) for x in n))
        object.__setattr__(self, "offset", float(self.offset))

    @classmethod
    def floor(cls, z: float = 0.0) -> "Wall":
        return cls((0.0, 0.0, 1.0), z)

    @classmethod
    def inclined(cls, angle_deg: float, z0: float = 0.0) -> "Wall":
        """Plane through ``(0, 0, z0)`` tilted by ``angle_deg`` about the y axis, rising with x."""
        a = math.radians(angle_deg)
        return cls((-math.sin(a), 0.0, math.cos(a)), z0 * math.cos(a))

    @property
    def is_floor(self) -> bool:
        return self.normal == (0.0, 0.0, 1.0)

    def as_row(self) -> list:
        return [*self.normal, self.offset]


@dataclass(frozen=True)
class SizeDistribution:
    """Per-body scale factor applied to a template.

    ``kind="fixed"``: 1; ``"uniform"``: uniform on ``[1 - width, 1 + width]``;
    ``"lognormal"``: median 1, log-standard deviation ``sigma``, truncated to
    ``[exp(-4 sigma), exp(4 sigma)]`` (stated, not hidden: the truncation drops 6e-5 of the
    mass of the distribution).
    """

    kind: str = "fixed"
    width: float = 0.0
    sigma: float = 0.0

    KINDS = ("fixed", "uniform", "lognormal")

    def __post_init__(self):
        if self.kind not in self.KINDS:
            raise ValueError(f"unknown size distribution {self.kind!r}; known: {', '.join(self.KINDS)}")
        if not (math.isfinite(self.width) and 0.0 <= self.width < 1.0):
            raise ValueError(f"uniform size width must be in [0, 1), got {self.width!r}")
        if not (math.isfinite(self.sigma) and 0.0 <= self.sigma <= 1.0):
            raise ValueError(f"lognormal sigma must be in [0, 1], got {self.sigma!r}")
        if self.kind == "uniform" and self.width == 0.0:
            raise ValueError("uniform size distribution needs width > 0")
        if self.kind == "lognormal" and self.sigma == 0.0:
            raise ValueError("lognormal size distribution needs sigma > 0")

    @property
    def code(self) -> int:
        return self.KINDS.index(self.kind)

    @property
    def parameter(self) -> float:
        return {"fixed": 0.0, "uniform": self.width, "lognormal": self.sigma}[self.kind]

    @property
    def max_scale(self) -> float:
        return {"fixed": 1.0, "uniform": 1.0 + self.width, "lognormal": math.exp(4 * self.sigma)}[self.kind]

    @property
    def min_scale(self) -> float:
        return {"fixed": 1.0, "uniform": 1.0 - self.width, "lognormal": math.exp(-4 * self.sigma)}[self.kind]

    @classmethod
    def parse(cls, spec: str | None) -> "SizeDistribution":
        """``None``/``"fixed"``, ``"uniform:0.2"``, ``"lognormal:0.1"``."""
        if spec is None or spec == "fixed":
            return cls()
        kind, _, value = spec.partition(":")
        try:
            x = float(value)
        except ValueError:
            raise ValueError(f"size distribution {spec!r} must be 'fixed', 'uniform:W' or 'lognormal:SIGMA'") from None
        if kind == "uniform":
            return cls("uniform", width=x)
        if kind == "lognormal":
            return cls("lognormal", sigma=x)
        raise ValueError(f"unknown size distribution {kind!r}; known: {', '.join(cls.KINDS)}")


@dataclass(frozen=True)
class Component:
    """One species of the mixture: a template, its number fraction and its size distribution."""

    template: Template
    fraction: float = 1.0
    size: SizeDistribution = field(default_factory=SizeDistribution)

    def __post_init__(self):
        if not isinstance(self.template, Template):
            raise TypeError(f"component template must be a sdbd.Template, got {type(self.template).__name__}")
        if not (math.isfinite(self.fraction) and self.fraction > 0):
            raise ValueError(f"component fraction must be positive and finite, got {self.fraction!r}")


@dataclass(frozen=True)
class Material:
    """Contact material for the DEM engines, SI units. SDBD itself ignores it.

    Defaults: glass-like density, a soft-but-stable Young's modulus (``1e7`` Pa; the DEM time
    step scales as ``E**-1/2``), Poisson ratio 0.3, restitution 0.3, Coulomb friction 0.5,
    no rolling resistance.
    """

    density: float = 2500.0
    youngs_modulus: float = 1.0e7
    poisson_ratio: float = 0.3
    restitution: float = 0.3
    friction: float = 0.5
    rolling_friction: float = 0.0

    def __post_init__(self):
        checks = {
            "density": self.density > 0,
            "youngs_modulus": self.youngs_modulus > 0,
            "poisson_ratio": -1.0 < self.poisson_ratio < 0.5,
            "restitution": 0.0 < self.restitution <= 1.0,
            "friction": self.friction >= 0,
            "rolling_friction": self.rolling_friction >= 0,
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if not (math.isfinite(value) and ok):
                raise ValueError(f"material {name} out of range: {value!r}")

    @property
    def shear_modulus(self) -> float:
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))


@dataclass(frozen=True)
class Tolerances:
    """Every tolerance of the model, named (see ``docs/model.md`` section 6).

    All are relative: ``touch`` and the rate tolerances are fractions of the moving sphere's
    radius (or of the body's bounding radius), so they mean the same at any height.

    Attributes
    ----------
    touch : float
        A sphere pair (or sphere and wall) is *in contact* when its gap is below
        ``touch * radius``.
    rate : float
        A contact *opens to first order* when its gap grows faster than ``rate`` (gap rate per
        unit displacement of the fastest-moving point); within ``±rate`` the first-order test is
        neutral and a second-order test decides.
    steep : float
        A motion lowers the centre of mass when its steepness is below ``-steep``.
    trial_angle : float
        The small trial rotation ``Δφ`` (rad) used when the first- and second-order tests are
        both neutral. The reference code uses 0.01 rad.
    """

    touch: float = 1e-9
    rate: float = 1e-9
    steep: float = 1e-9
    trial_angle: float = 0.01

    def __post_init__(self):
        for name in ("touch", "rate", "steep", "trial_angle"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"tolerance {name} must be positive and finite, got {v!r}")
        if self.touch > 1e-3:
            raise ValueError(f"tolerance touch = {self.touch} is too loose (> 1e-3 of a radius)")
        if self.trial_angle > 0.1:
            raise ValueError(f"trial_angle = {self.trial_angle} rad is too large (> 0.1)")


def rough_floor(base: Sequence[float], diameter: float = 1.0, *, seed: int = 0, density: float = 0.9,
                periodic: Sequence[bool] = (True, True)) -> tuple[np.ndarray, np.ndarray]:
    """A rough floor: equal spheres with centres on ``z = diameter / 2`` at random positions
    (random sequential addition without overlap, up to ``density`` of the jamming limit).

    Returns
    -------
    centers : (F, 3) ndarray
    radii : (F,) ndarray
    """
    lx, ly = (float(v) for v in base)
    if not (diameter > 0 and math.isfinite(diameter)):
        raise ValueError(f"rough floor diameter must be positive, got {diameter!r}")
    rng = np.random.default_rng(seed)
    target = int(density * 0.547 * lx * ly / (math.pi * diameter**2 / 4))
    tries = 0
    accepted = np.empty((0, 2))
    while len(accepted) < target and tries < 200:
        tries += 1
        cand = rng.uniform((0, 0), (lx, ly), size=(max(64, target), 2))
        for p in cand:
            if len(accepted) >= target:
                break
            if len(accepted):
                d = accepted - p
                if periodic[0]:
                    d[:, 0] -= lx * np.round(d[:, 0] / lx)
                if periodic[1]:
                    d[:, 1] -= ly * np.round(d[:, 1] / ly)
                if np.min(np.einsum("ij,ij->i", d, d)) < diameter**2:
                    continue
            accepted = np.vstack([accepted, p])
    centers = np.column_stack([accepted, np.full(len(accepted), diameter / 2)])
    return centers, np.full(len(accepted), diameter / 2)


def cylinder_spheres(radius: float, height: float, center: Sequence[float] = (0.0, 0.0),
                     diameter: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Fixed spheres tiling a vertical cylinder wall of inner radius ``radius``.

    Rings of touching spheres whose centres lie at ``radius + diameter/2`` from the axis,
    stacked every ``diameter`` in z from ``diameter/2`` to ``height``, alternate rings
    rotated by half a spacing (a staggered tiling with no gap a unit sphere could pass).
    """
    if not (radius > 0 and height > 0 and diameter > 0):
        raise ValueError("cylinder radius, height and diameter must be positive")
    r_ring = radius + diameter / 2
    n = max(3, int(math.floor(math.pi / math.asin(min(1.0, diameter / (2 * r_ring))))))
    rows = []
    k = 0
    z = diameter / 2
    while z <= height + 1e-12:
        phase = (k % 2) * math.pi / n
        ang = phase + 2 * math.pi * np.arange(n) / n
        rows.append(np.column_stack([center[0] + r_ring * np.cos(ang), center[1] + r_ring * np.sin(ang),
                                     np.full(n, z)]))
        z += diameter * math.sqrt(3) / 2
        k += 1
    c = np.vstack(rows)
    return c, np.full(len(c), diameter / 2)


_CONTAINERS = ("periodic", "box", "cylinder", "custom")
#: random drop positions the engine tries per body before it gives up (sdbd/_kernels)
DROP_TRIES = 100_000
#: below this free fraction of the base, all DROP_TRIES drops of a body miss with probability > 1e-3
_MIN_DROP_FRACTION = 7e-5
#: fraction of the available memory a scene may use unless a limit is given
MEMORY_FRACTION = 0.8


def _gb(n: float) -> str:
    return f"{n / 1e9:.3g} GB" if n >= 1e8 else f"{n / 1e6:.3g} MB"


def _n(k: int) -> str:
    return f"{k:,}" if k < 10**12 else f"{float(k):.3g}"


def default_memory_limit() -> tuple[float, str]:
    """The memory limit in bytes and where it comes from: ``SDBD_MEMORY_LIMIT`` (bytes, or with
    a suffix K, M, G) when set, else :data:`MEMORY_FRACTION` of the available memory
    (``MemAvailable`` of ``/proc/meminfo``, else the physical memory)."""
    env = os.environ.get("SDBD_MEMORY_LIMIT")
    if env:
        return parse_bytes(env, "SDBD_MEMORY_LIMIT"), "SDBD_MEMORY_LIMIT"
    avail = None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except OSError:
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        except (ValueError, OSError, AttributeError):  # pragma: no cover - exotic platforms
            return math.inf, "unknown available memory"
    return MEMORY_FRACTION * avail, f"{MEMORY_FRACTION:.0%} of the available {_gb(avail)}"


def parse_bytes(text: str, what: str = "memory limit") -> float:
    """``"8G"``, ``"500M"``, ``"1e9"`` -> bytes (K, M, G, T are powers of 1000)."""
    t = str(text).strip().upper().rstrip("B")
    factor = 1.0
    if t and t[-1] in "KMGT":
        factor = 1000.0 ** ("KMGT".index(t[-1]) + 1)
        t = t[:-1]
    try:
        v = float(t) * factor
    except ValueError:
        raise ValueError(f"{what} {text!r} is not a number of bytes (e.g. 8G, 500M)") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{what} {text!r} must be a positive number of bytes")
    return v
_GUARD_POLICIES = tuple(GUARD_POLICY)


class Scene:
    """Everything needed to build a bed, independent of the engine that builds it.

    Parameters
    ----------
    components : Template | Component | sequence of Component or (Template, fraction)
        The mixture. Fractions are number fractions and are normalised to sum to 1
        (they are ratios by definition; nothing else is rescaled).
    count : int
        Number of bodies to deposit.
    base : (Lx, Ly)
        Base rectangle ``[0, Lx] x [0, Ly]``, scene length units.
    periodic : (bool, bool)
        Lateral periodicity in x and y.
    walls : sequence of Wall, optional
        Planar walls besides the floor (side walls, inclined planes).
    floor : bool
        Whether the plane ``z = 0`` is a wall. Default True.
    fixed_centers, fixed_radii : (F, 3), (F,) array_like, optional
        Boundary spheres placed before the first drop.
    seed : int
        The one seed from which every random choice of an SDBD run flows.
    material : Material
        DEM contact material (SDBD ignores it).
    length_unit : float
        Metres per scene length unit (DEM only). Default 1e-3.
    sticky_floor : bool
        Freeze a body at its first floor contact (the reference code's rule).
    tolerances : Tolerances
    max_events_per_body : int
        Event guard: a body needing more events is handled by ``on_guard``.
    on_guard : {"redrop", "freeze", "error"}
        What the guard does: re-drop from a new random position and orientation, freeze the
        body where it is, or stop with an error.
    container : {"periodic", "box", "cylinder", "custom"}
        What the scene *is*, for the DEM exporters; inferred when not given.
    cylinder : (cx, cy, R), optional
        The cylinder's axis and inner radius for ``container="cylinder"``.
    """

    def __init__(self, components, count: int, base: Sequence[float] = (20.0, 20.0), *,
                 periodic: Sequence[bool] = (True, True), walls: Iterable[Wall] | None = None,
                 floor: bool = True, fixed_centers=None, fixed_radii=None, seed: int = 0,
                 material: Material | None = None, length_unit: float = 1e-3,
                 sticky_floor: bool = False, tolerances: Tolerances | None = None,
                 max_events_per_body: int = 10_000, on_guard: str = "redrop",
                 container: str | None = None, cylinder: Sequence[float] | None = None):
        self._components = self._parse_components(components)
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
            raise ValueError(f"count must be a non-negative integer, got {count!r}")
        self.count = int(count)
        b = _finite_vector(base, 2, "base")
        if np.any(b <= 0):
            raise ValueError(f"base lengths must be positive, got {b.tolist()}")
        self.base = (float(b[0]), float(b[1]))
        if len(periodic) != 2:
            raise ValueError("periodic must be a pair of booleans (x, y)")
        self.periodic = (bool(periodic[0]), bool(periodic[1]))
        self.walls = tuple(walls or ())
        for w in self.walls:
            if not isinstance(w, Wall):
                raise TypeError(f"walls must be sdbd.Wall objects, got {type(w).__name__}")
        self.floor = bool(floor)
        if self.floor and any(w.is_floor and w.offset == 0.0 for w in self.walls):
            raise ValueError("the floor z = 0 is given twice (floor=True and in walls)")
        self.fixed_centers, self.fixed_radii = self._parse_fixed(fixed_centers, fixed_radii)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**63:
            raise ValueError(f"seed must be an integer in [0, 2**63), got {seed!r}")
        self.seed = int(seed)
        self.material = material or Material()
        if not (math.isfinite(length_unit) and length_unit > 0):
            raise ValueError(f"length_unit must be positive, got {length_unit!r}")
        self.length_unit = float(length_unit)
        self.sticky_floor = bool(sticky_floor)
        if self.sticky_floor and not self.floor:
            raise ValueError("sticky_floor needs the floor (floor=True)")
        self.tolerances = tolerances or Tolerances()
        if not (isinstance(max_events_per_body, (int, np.integer)) and max_events_per_body >= 10):
            raise ValueError(f"max_events_per_body must be an integer >= 10, got {max_events_per_body!r}")
        self.max_events_per_body = int(max_events_per_body)
        if on_guard not in _GUARD_POLICIES:
            raise ValueError(f"on_guard must be one of {_GUARD_POLICIES}, got {on_guard!r}")
        self.on_guard = on_guard
        self.cylinder = None if cylinder is None else tuple(float(v) for v in _finite_vector(cylinder, 3, "cylinder"))
        self.container = container or self._infer_container()
        if self.container not in _CONTAINERS:
            raise ValueError(f"container must be one of {_CONTAINERS}, got {self.container!r}")
        if self.container == "cylinder" and self.cylinder is None:
            raise ValueError("container='cylinder' needs cylinder=(cx, cy, R)")
        self._check_fits()

    # ------------------------------------------------------------------ construction helpers
    @staticmethod
    def _parse_components(components) -> tuple[Component, ...]:
        if isinstance(components, (Template, Component)):
            components = [components]
        out = []
        for c in components:
            if isinstance(c, Component):
                out.append(c)
            elif isinstance(c, Template):
                out.append(Component(c, 1.0))
            elif isinstance(c, (tuple, list)) and len(c) in (2, 3):
                out.append(Component(*c))
            else:
                raise TypeError(f"cannot make a mixture component from {c!r}")
        if not out:
            raise ValueError("a scene needs at least one particle template")
        total = sum(c.fraction for c in out)
        return tuple(dataclasses.replace(c, fraction=c.fraction / total) for c in out)

    @staticmethod
    def _parse_fixed(centers, radii):
        if centers is None and radii is None:
            return np.zeros((0, 3)), np.zeros(0)
        if centers is None or radii is None:
            raise ValueError("fixed_centers and fixed_radii must be given together")
        c = np.array(centers, dtype=float).reshape(-1, 3) if np.size(centers) else np.zeros((0, 3))
        r = np.array(radii, dtype=float).reshape(-1)
        if len(c) != len(r):
            raise ValueError(f"{len(c)} fixed sphere centres but {len(r)} radii")
        if not (np.all(np.isfinite(c)) and np.all(np.isfinite(r))):
            raise ValueError("fixed spheres contain NaN or inf")
        if np.any(r <= 0):
            raise ValueError(f"fixed sphere radii must be positive (smallest {r.min()!r})")
        if len(c) > 1:
            # two fixed spheres with one centre would be two pivots at one point (no axis)
            _, first, counts = np.unique(c, axis=0, return_index=True, return_counts=True)
            if np.any(counts > 1):
                dup = c[first[np.argmax(counts > 1)]]
                raise ValueError(f"fixed spheres contain a duplicate centre {dup.tolist()} "
                                 f"({int(np.sum(counts[counts > 1]))} rows share centres)")
        c.flags.writeable = False
        r.flags.writeable = False
        return c, r

    def _infer_container(self) -> str:
        if self.cylinder is not None:
            return "cylinder"
        side = [w for w in self.walls if abs(w.normal[2]) < 1e-12]
        if not self.walls and all(self.periodic):
            return "periodic"
        if len(side) == 4 and len(self.walls) == 4 and not any(self.periodic):
            return "box"
        return "custom"

    def _check_fits(self):
        lx, ly = self.base
        for w in self.walls:
            across = [a for a in (0, 1) if self.periodic[a] and w.normal[a] != 0.0]
            if across:
                raise ValueError(
                    f"wall {w.as_row()} crosses the periodic axis {'xy'[across[0]]}: a plane whose normal has an "
                    f"{'xy'[across[0]]} component is not periodic in {'xy'[across[0]]}; make that axis non-periodic")
        for c in self._components:
            size = c.template.extent * c.size.max_scale
            for axis, (per, length) in enumerate(zip(self.periodic, (lx, ly))):
                if per and size >= length:
                    raise ValueError(
                        f"template {c.template.name!r} (extent {size:.6g}) is wider than the periodic "
                        f"base length {'xy'[axis]} = {length:.6g}")
            self._check_drop_area(c)
        if not self.floor and not self.walls and len(self.fixed_radii) == 0:
            raise ValueError("the scene has no floor, no walls and no fixed spheres: bodies would fall forever")

    def _check_drop_area(self, c: "Component") -> None:
        """Refuse a box or cylinder in which random drops would almost never clear the walls.

        A body is dropped at a uniformly random point of the base (the cylinder's bounding
        square) and redrawn, up to :data:`DROP_TRIES` times, while it cuts a side wall. Its
        largest sphere must then lie in the base inset by its radius ``a``, so a drop succeeds
        with probability at most ``p = (inset area) / (base area)``; below ``7e-5`` all the
        tries of one body fail with probability above ``1e-3``.
        """
        a = float(c.template.radii.max()) * c.size.min_scale
        lx, ly = self.base
        if self.container == "box":
            free = max(0.0, lx - 2 * a) * max(0.0, ly - 2 * a) / (lx * ly)
            where = f"a {lx:.6g} x {ly:.6g} box"
        elif self.container == "cylinder" and self.cylinder is not None:
            r = self.cylinder[2]
            free = math.pi * max(0.0, r - a) ** 2 / (4 * r * r)
            where = f"a cylinder of radius {r:.6g}"
        else:
            return
        name = c.template.name
        if free == 0.0:
            raise ValueError(f"template {name!r} does not fit in {where}: its largest sphere has radius {a:.6g}")
        if free < _MIN_DROP_FRACTION:
            raise ValueError(
                f"template {name!r} fits in {where}, but only a fraction {free:.2g} of the base is free for its "
                f"largest sphere (radius {a:.6g}): random drops ({DROP_TRIES} per body) would almost surely miss; "
                f"widen the container")

    def memory_estimate(self) -> dict:
        """Bytes the SDBD engine will hold for this scene, estimated before anything is allocated.

        The engine's sphere buffers, its search grid (cells of twice the largest radius over the
        base, up to a first guess of the bed height from an upper bound of the body volume) and
        its per-body arrays, plus the :class:`~sdbd.Packing` built from them. An estimate from
        above for ordinary scenes (the grid grows upward when the bed is higher than guessed).

        Returns
        -------
        dict
            ``bytes`` (int, the total), ``spheres``, ``bodies``, ``grid_cells`` (counts).
        """
        comps = self._components
        sizes = [float(np.sum(c.template.radii ** 3)) * c.size.max_scale ** 3 for c in comps]
        sphere_volume = 4.0 / 3.0 * math.pi * float(np.dot(self.fractions, sizes))  # >= body volume
        spheres = len(self.fixed_radii) + math.ceil(self.count * float(np.dot(
            self.fractions, [c.template.n_spheres for c in comps])))
        fr = self.fixed_radii
        rmax = max([float(c.template.radii.max()) * c.size.max_scale for c in comps]
                   + ([float(fr.max())] if len(fr) else []))
        h = 2.0 * rmax
        lx, ly = self.base

        def cells(length, periodic):
            return max(1, math.floor(length / h)) if periodic else max(1, math.ceil(length / h) + 2)

        single = all(c.template.n_spheres == 1 for c in comps) and all(
            w.normal == (0.0, 0.0, 1.0) for w in self.walls)
        height = self.count * sphere_volume / ((0.5 if single else 0.3) * lx * ly) + 6 * h
        nx, ny = cells(lx, self.periodic[0]), cells(ly, self.periodic[1])
        nz = max(4, math.ceil(height / h))
        grid_cells = nx * ny * nz
        per_sphere, per_body = (44, 80) if single else (76, 200)
        total = per_sphere * spheres + per_body * self.count + 4 * grid_cells + 8 * nx * ny
        return {"bytes": int(total), "spheres": int(spheres), "bodies": self.count, "grid_cells": int(grid_cells)}

    def check_memory(self, limit: float | None = None) -> int:
        """Refuse the scene if :meth:`memory_estimate` exceeds ``limit`` bytes.

        Parameters
        ----------
        limit : float, optional
            Bytes. Default: :func:`default_memory_limit` (a fraction of the available memory,
            or the environment variable ``SDBD_MEMORY_LIMIT``).

        Returns
        -------
        int
            The estimate, bytes.

        Raises
        ------
        MemoryError
            With the estimate and the limit, before anything is allocated.
        """
        est = self.memory_estimate()
        how = "given"
        if limit is None:
            limit, how = default_memory_limit()
        if not (isinstance(limit, (int, float)) and math.isfinite(limit) and limit > 0):
            raise ValueError(f"memory limit must be a positive number of bytes, got {limit!r}")
        if est["bytes"] > limit:
            raise MemoryError(
                f"the scene needs about {_gb(est['bytes'])} ({_n(est['spheres'])} spheres, {_n(est['bodies'])} bodies, "
                f"a search grid of {_n(est['grid_cells'])} cells), more than the memory limit {_gb(limit)} ({how})")
        return est["bytes"]
    # ---------------------------------------------------------------------- constructors
    @classmethod
    def periodic_box(cls, components, count: int, base=(20.0, 20.0), **kw) -> "Scene":
        """Periodic in x and y, floor at z = 0."""
        return cls(components, count, base, periodic=(True, True), **kw)

    @classmethod
    def walled_box(cls, components, count: int, base=(20.0, 20.0), **kw) -> "Scene":
        """Four vertical walls at x = 0, Lx and y = 0, Ly, floor at z = 0."""
        lx, ly = base
        walls = [Wall((1, 0, 0), 0.0), Wall((-1, 0, 0), -lx), Wall((0, 1, 0), 0.0), Wall((0, -1, 0), -ly)]
        return cls(components, count, base, periodic=(False, False), walls=walls, container="box", **kw)

    @classmethod
    def cylinder_container(cls, components, count: int, radius: float, height: float,
                           wall_diameter: float = 1.0, **kw) -> "Scene":
        """A vertical cylinder of inner radius ``radius`` tiled with fixed spheres, floor at z = 0.

        The base is the square ``[0, 2R'] x [0, 2R']`` around the cylinder, non-periodic.
        """
        outer = radius + wall_diameter
        cx = cy = outer
        c, r = cylinder_spheres(radius, height, (cx, cy), wall_diameter)
        return cls(components, count, (2 * outer, 2 * outer), periodic=(False, False),
                   fixed_centers=c, fixed_radii=r, container="cylinder", cylinder=(cx, cy, radius), **kw)

    # --------------------------------------------------------------------------- queries
    @property
    def components(self) -> tuple[Component, ...]:
        return self._components

    @property
    def templates(self) -> tuple[Template, ...]:
        return tuple(c.template for c in self._components)

    @property
    def fractions(self) -> np.ndarray:
        return np.array([c.fraction for c in self._components])

    @property
    def only_spheres(self) -> bool:
        return all(c.template.is_sphere for c in self._components)

    def all_walls(self) -> tuple[Wall, ...]:
        """Every wall, the floor first when present."""
        return ((Wall.floor(),) if self.floor else ()) + self.walls

    def wall_array(self) -> np.ndarray:
        """(W, 4) array of ``[nx, ny, nz, offset]``."""
        w = self.all_walls()
        return np.array([x.as_row() for x in w], dtype=float).reshape(len(w), 4)

    def mean_body_volume(self) -> float:
        """Number-weighted mean body volume (size distributions included)."""
        out = 0.0
        for c in self._components:
            s = c.size
            if s.kind == "fixed":
                m3 = 1.0
            elif s.kind == "uniform":
                w = s.width
                m3 = ((1 + w) ** 4 - (1 - w) ** 4) / (8 * w)
            else:
                m3 = math.exp(4.5 * s.sigma**2)  # truncation at 4 sigma changes this by < 1e-4
            out += c.fraction * c.template.volume * m3
        return out

    # ------------------------------------------------------------------------ (de)serialise
    def to_dict(self) -> dict:
        return {
            "components": [{"template": c.template.to_dict(), "fraction": c.fraction,
                            "size": dataclasses.asdict(c.size)} for c in self._components],
            "count": self.count, "base": list(self.base), "periodic": list(self.periodic),
            "walls": [w.as_row() for w in self.walls], "floor": self.floor,
            "fixed_centers": self.fixed_centers.tolist(), "fixed_radii": self.fixed_radii.tolist(),
            "seed": self.seed, "material": dataclasses.asdict(self.material),
            "length_unit": self.length_unit, "sticky_floor": self.sticky_floor,
            "tolerances": dataclasses.asdict(self.tolerances),
            "max_events_per_body": self.max_events_per_body, "on_guard": self.on_guard,
            "container": self.container, "cylinder": None if self.cylinder is None else list(self.cylinder),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "Scene":
        comps = [Component(Template.from_dict(c["template"]), c["fraction"], SizeDistribution(**c["size"]))
                 for c in d["components"]]
        walls = [Wall(tuple(w[:3]), w[3]) for w in d.get("walls", [])]
        fc = d.get("fixed_centers") or None
        fr = d.get("fixed_radii") or None
        return cls(comps, d["count"], tuple(d["base"]), periodic=tuple(d["periodic"]), walls=walls,
                   floor=d.get("floor", True), fixed_centers=fc, fixed_radii=fr, seed=d["seed"],
                   material=Material(**d["material"]), length_unit=d["length_unit"],
                   sticky_floor=d["sticky_floor"], tolerances=Tolerances(**d["tolerances"]),
                   max_events_per_body=d["max_events_per_body"], on_guard=d["on_guard"],
                   container=d["container"], cylinder=d.get("cylinder"))

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    def replace(self, **changes) -> "Scene":
        """A copy with some parameters changed (validated again)."""
        d = self.to_dict()
        kw = dict(components=self._components, count=self.count, base=self.base, periodic=self.periodic,
                  walls=self.walls, floor=self.floor,
                  fixed_centers=self.fixed_centers if len(self.fixed_radii) else None,
                  fixed_radii=self.fixed_radii if len(self.fixed_radii) else None, seed=self.seed,
                  material=self.material, length_unit=self.length_unit, sticky_floor=self.sticky_floor,
                  tolerances=self.tolerances, max_events_per_body=self.max_events_per_body,
                  on_guard=self.on_guard, container=d["container"], cylinder=self.cylinder)
        kw.update(changes)
        comps = kw.pop("components")
        count = kw.pop("count")
        base = kw.pop("base")
        return Scene(comps, count, base, **kw)

    def __repr__(self) -> str:
        names = ", ".join(f"{c.template.name}:{c.fraction:.3g}" for c in self._components)
        return (f"Scene([{names}], count={self.count}, base={self.base}, periodic={self.periodic}, "
                f"walls={len(self.all_walls())}, fixed={len(self.fixed_radii)}, seed={self.seed})")
