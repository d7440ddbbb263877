"""``sdbd.deposit``: run steepest descent ballistic deposition for a :class:`~sdbd.Scene`."""
from __future__ import annotations

import math
import sys
import time
from typing import Callable

import numpy as np

from . import _memory
from . import _codes as codes
from .packing import CONTACT_FIXED, CONTACT_SPHERE, CONTACT_WALL, Packing
from .scene import Scene

__all__ = ["deposit", "DepositionError", "engine_state_bytes"]


class DepositionError(RuntimeError):
    """The deposition could not continue (a body does not fit, fell out, or the event guard
    stopped the run)."""


#: overlap bound of the invariant tests (fraction of the smaller radius), docs/model.md section 7
OVERLAP_BOUND = 2e-8
#: a body starts this fraction of its bounding radius above everything below it
START_MARGIN = 1e-6


def _kernel(fast: bool):
    """The deposition kernel (imported here, so that ``import sdbd`` does not load numba, and a
    scene loads only the kernel it uses)."""
    if fast:
        from ._kernels.spheres import run_spheres

        return run_spheres
    from ._kernels.loop import run

    return run


def _sphere_fast_path(scene: Scene) -> bool:
    """True when :func:`sdbd._kernels.spheres.run_spheres` applies: every body is one sphere
    centred at its body origin and every wall is a horizontal floor (normal ``+e_z``)."""
    for c in scene.components:
        t = c.template
        if t.n_spheres != 1 or np.any(t.centers != 0.0):
            return False
    w = scene.wall_array()
    return bool(np.all((w[:, 0] == 0.0) & (w[:, 1] == 0.0) & (w[:, 2] == 1.0)))


class _State:
    """The flat, fixed-capacity buffers of one run, grown on demand between kernel calls."""

    def __init__(self, scene: Scene, fast: bool | None = None):
        from ._kernels.state import Params

        comps = scene.components
        #: the single-sphere fast path (``run_spheres``) with its lean per-body storage
        self.fast = _sphere_fast_path(scene) if fast is None else bool(fast)
        self.templates = [c.template for c in comps]
        tpl_pts = np.concatenate([t.centers for t in self.templates])
        tpl_rad = np.concatenate([t.radii for t in self.templates])
        counts = np.array([t.n_spheres for t in self.templates])
        self.tpl_off = np.zeros(len(counts) + 1, dtype=np.int64)
        np.cumsum(counts, out=self.tpl_off[1:])
        self.tpl_pts = np.ascontiguousarray(tpl_pts, dtype=float)
        self.tpl_rad = np.ascontiguousarray(tpl_rad, dtype=float)
        self.tpl_cum = np.cumsum([c.fraction for c in comps])
        self.tpl_cum[-1] = 1.0
        self.tpl_size_kind = np.array([c.size.code for c in comps], dtype=np.int64)
        self.tpl_size_par = np.array([c.size.parameter for c in comps], dtype=float)
        self.tpl_bound = np.array([t.bounding_radius for t in self.templates], dtype=float)
        self.mcap = int(counts.max())

        lx, ly = scene.base
        per = scene.periodic
        fc, fr = scene.fixed_centers, scene.fixed_radii
        body_rmax = max(float(c.template.radii.max()) * c.size.max_scale for c in comps)
        rmax = max(body_rmax, float(fr.max()) if len(fr) else 0.0)
        body_rmin = min(float(c.template.radii.min()) * c.size.min_scale for c in comps)
        rmin = min(body_rmin, float(fr.min()) if len(fr) else np.inf)
        self.walls = np.ascontiguousarray(scene.wall_array(), dtype=float)
        n_fixed = len(fr)
        mean_m = float(np.dot(scene.fractions, counts))
        cap = n_fixed + int(scene.count * mean_m * 1.02) + 4 * self.mcap + 16
        # a first guess of the bed height; the grid grows upward when needed (spheres: the
        # packing fraction is ~0.58, so 0.5 is a safe guess that keeps the grid small)
        volume = scene.count * scene.mean_body_volume()
        phi_guess = 0.5 if self.fast else 0.3

        def level(r_hi, h):
            def axis(length, periodic, coords):
                if periodic:
                    n = max(1, int(math.floor(length / h)))
                    return 0.0, length / n, n
                lo = min(0.0, float(coords.min()) if len(coords) else 0.0) - h
                hi = max(length, float(coords.max()) if len(coords) else length) + h
                n = max(1, int(math.ceil((hi - lo) / h)))
                return lo, (hi - lo) / n, n

            x0, hx, nx = axis(lx, per[0], fc[:, 0])
            y0, hy, ny = axis(ly, per[1], fc[:, 1])
            z0 = min(0.0, float(fc[:, 2].min()) if len(fc) else 0.0) - 2 * h
            height = volume / (phi_guess * lx * ly) + 4 * h + (float(fc[:, 2].max()) - z0 if len(fc) else 0.0)
            nz = max(4, int(math.ceil((height - z0) / h)))
            return [nx, ny, nz, int(per[0]), int(per[1]), 0, 0], [x0, y0, z0, hx, hy, h, lx, ly, 0.0, r_hi]

        # one grid level, cells twice the largest radius; with radii beyond a factor 4 apart a
        # second, finer level for the radii up to twice the smallest (see _kernels/grid.py),
        # unless its cells would outnumber the spheres many times over in a big bed (its cells
        # cover the whole bed, the volume of the large bodies included)
        levels = [level(np.inf, 2.0 * rmax)]
        if rmax > 4.0 * rmin:
            fine = level(2.0 * rmin, 4.0 * rmin)
            if fine[0][0] * fine[0][1] * fine[0][2] <= max(64 * cap, 1 << 22):
                levels = [fine] + levels
        gi = np.array([g for g, _ in levels], dtype=np.int64)
        gi[:, 5] = np.concatenate([[0], np.cumsum(gi[:-1, 0] * gi[:-1, 1] * gi[:-1, 2])])
        gi[:, 6] = np.concatenate([[0], np.cumsum(gi[:-1, 0] * gi[:-1, 1])])
        self.gi = gi
        self.gf = np.array([f for _, f in levels], dtype=float)
        self.head = _memory.full(int(np.sum(gi[:, 0] * gi[:, 1] * gi[:, 2])), -1, dtype=np.int32)
        self.col_top = np.full(int(np.sum(gi[:, 0] * gi[:, 1])), -np.inf)
        self.fpos = _memory.zeros((cap, 3))
        self.frad = _memory.zeros(cap)
        self.nxt = _memory.full(cap, -1, dtype=np.int32)
        # [fixed spheres stored, grid level to grow when the kernel returns GRID_FULL]
        self.nfix = np.array([n_fixed, -1], dtype=np.int64)
        n = scene.count
        if self.fast:
            # a sphere is its own body: centre of mass = sphere centre, orientation = identity,
            # body offsets = 0..n; the template index and scale only when they vary
            vary_tpl = len(comps) > 1
            vary_scale = any(c.size.code != 0 for c in comps)
            self.body_tpl = np.zeros(n if vary_tpl else 0, dtype=np.int32)
            self.body_scale = np.zeros(n if vary_scale else 0)
            self.contact_off = _memory.zeros(n + 1, dtype=np.int32)
            ccap = max(64, int(n * 3.1) + 64)
            self.contact_sph = np.zeros(0, dtype=np.int32)
            self.contact_other = _memory.zeros(ccap, dtype=np.int32)
            self.body_com = self.body_quat = self.body_off = None
            self.cand_idx = self.cand_sx = self.cand_sy = None
            # the sphere kernel's work buffers: the contact list of the body being deposited, its
            # pivots and the tie list (one allocation each: the rows of one (n, 4096) block would
            # lie a multiple of 4 KiB apart and compete for one L1 cache set)
            from ._kernels.state import SphereContacts, SpherePivots

            kcap = 4096
            self.sphere_contacts = SphereContacts(*(np.empty(kcap, dtype=np.int64 if f in ("other", "group") else float)
                                                    for f in SphereContacts._fields))
            self.sphere_pivots = SpherePivots(*(np.empty(kcap, dtype=np.int64 if f == "other" else float)
                                                for f in SpherePivots._fields))
            self.ties = np.empty((64, 4))
        else:
            self.body_tpl = _memory.zeros(n, dtype=np.int32)
            self.body_scale = _memory.zeros(n)
            self.body_com = _memory.zeros((n, 3))
            self.body_quat = _memory.zeros((n, 4))
            self.body_off = _memory.zeros(n + 1, dtype=np.int64)
            self.contact_off = _memory.zeros(n + 1, dtype=np.int64)
            ccap = max(64, int(n * 3.5) + 64)
            self.contact_sph = _memory.zeros(ccap, dtype=np.int32)
            self.contact_other = _memory.zeros(ccap, dtype=np.int32)
            self.cand_idx = np.zeros(4096, dtype=np.int64)
            self.cand_sx = np.zeros(4096)
            self.cand_sy = np.zeros(4096)
        self.n_fixed0 = n_fixed
        self.counters = np.zeros(codes.N_COUNTERS, dtype=np.int64)
        # ids of the bodies frozen by the event guard (on_guard="freeze"), grown on demand
        self.guard_ids = np.zeros(16, dtype=np.int64)
        if n_fixed:
            from ._kernels import grid

            p = np.array(fc, dtype=float)
            for a, per_a, length in ((0, per[0], lx), (1, per[1], ly)):
                if per_a:
                    p[:, a] -= np.floor(p[:, a] / length) * length
            self.fpos[:n_fixed] = p
            self.frad[:n_fixed] = fr
            for j in range(n_fixed):
                while True:
                    lev = grid.insert(self.gi, self.gf, self.head, self.nxt, self.col_top, self.fpos, self.frad, j)
                    if lev < 0:
                        break
                    self.grow_grid(lev)
        self.region = np.zeros(8)
        self.region[:4] = [0.0, lx, 0.0, ly]
        if scene.cylinder is not None:
            cx, cy, r = scene.cylinder
            self.region[:] = [cx - r, cx + r, cy - r, cy + r, 1.0, cx, cy, r]
        tol = scene.tolerances
        self.params = Params(
            max_events=int(scene.max_events_per_body), guard_policy=int(codes.GUARD_POLICY[scene.on_guard]),
            sticky_wall=0 if (scene.sticky_floor and scene.floor) else -1, max_redrops=100,
            tol_touch=float(tol.touch), tol_rate=float(tol.rate), tol_steep=float(tol.steep),
            trial=float(tol.trial_angle), overlap_bound=OVERLAP_BOUND, margin=START_MARGIN)
        self.saved = np.empty_like(self.counters)

    def grow_grid(self, lev: int):
        """Add layers on top of grid level ``lev`` (its block of ``head`` grows at its end)."""
        nx, ny, nz, off = (int(v) for v in self.gi[lev, [0, 1, 2, 5]])
        extra = max(nz // 4, 4) if self.fast else max(nz, 4)
        end = off + nx * ny * nz
        self.head = np.concatenate([self.head[:end], np.full(nx * ny * extra, -1, dtype=np.int32), self.head[end:]])
        self.gi[lev, 2] = nz + extra
        self.gi[lev + 1:, 5] += nx * ny * extra

    def grow_spheres(self):
        cap = len(self.frad)
        new = int(cap * 1.5) + 4 * self.mcap
        self.fpos = np.concatenate([self.fpos, np.zeros((new - cap, 3))])
        self.frad = np.concatenate([self.frad, np.zeros(new - cap)])
        self.nxt = np.concatenate([self.nxt, np.full(new - cap, -1, dtype=np.int32)])

    def grow_contacts(self):
        n = len(self.contact_other)
        if self.fast:
            self.contact_other = np.concatenate([self.contact_other, np.zeros(n // 4 + 64, dtype=np.int32)])
            return
        self.contact_sph = np.concatenate([self.contact_sph, np.zeros(n, dtype=np.int32)])
        self.contact_other = np.concatenate([self.contact_other, np.zeros(n, dtype=np.int32)])

    def grow_candidates(self):
        n = 4 * len(self.cand_idx)
        self.cand_idx = np.zeros(n, dtype=np.int64)
        self.cand_sx = np.zeros(n)
        self.cand_sy = np.zeros(n)

    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.fpos, self.frad, self.nxt, self.head, self.col_top, self.body_tpl,
                                      self.body_scale, self.body_com, self.body_quat, self.body_off, self.contact_off,
                                      self.contact_sph, self.contact_other) if a is not None)


def engine_state_bytes(state: "_State") -> int:
    """Bytes held by the engine's buffers (for the benchmark's bytes-per-sphere figure)."""
    return state.nbytes()


def _run_kernel(scene: Scene, state: _State, progress: Callable[[int, int], None] | None, chunk: int):
    from ._kernels import state as S

    kernel = _kernel(state.fast)
    k = 0
    n = scene.count
    while k < n:
        k_end = min(n, k + chunk)
        # the records (sdbd/_kernels/state.py) are rebuilt for every call: growing a buffer
        # replaces its array
        records = (state.params,
                   S.Templates(state.tpl_pts, state.tpl_rad, state.tpl_off, state.tpl_cum, state.tpl_size_kind,
                               state.tpl_size_par, state.tpl_bound),
                   S.Container(state.region, state.walls), S.Drops(state.given_xy, state.given_q),
                   S.Grid(state.gi, state.gf, state.head, state.nxt, state.col_top),
                   S.Fixed(state.fpos, state.frad, state.nfix))
        log = S.Log(state.counters, state.saved, state.guard_ids)
        if state.fast:
            args = (k, k_end, np.uint64(scene.seed), *records,
                    S.SphereBodies(state.body_tpl, state.body_scale, state.contact_off, state.contact_other), log,
                    state.sphere_contacts, state.sphere_pivots, state.ties)
        else:
            args = (k, k_end, np.uint64(scene.seed), *records,
                    S.Bodies(state.body_tpl, state.body_scale, state.body_com, state.body_quat, state.body_off,
                             state.contact_off, state.contact_sph, state.contact_other), log,
                    S.Candidates(state.cand_idx, state.cand_sx, state.cand_sy), state.mcap)
        if k == 0:
            _say_if_compiling(kernel, args)
        status, k_next = kernel(*args)
        k = int(k_next)
        if status == codes.ST_OK:
            if progress is not None:
                progress(k, n)
            continue
        if status == codes.ST_SPHERES_FULL:
            state.grow_spheres()
        elif status == codes.ST_GRID_FULL:
            state.grow_grid(int(state.nfix[1]))
        elif status == codes.ST_CAND_FULL:
            state.grow_candidates()
        elif status == codes.ST_CONTACTS_FULL:
            state.grow_contacts()
        elif status == codes.ST_GUARD_IDS_FULL:
            state.guard_ids = np.concatenate([state.guard_ids, np.zeros(len(state.guard_ids), dtype=np.int64)])
        elif status == codes.ST_GUARD:
            raise DepositionError(
                f"body {k}: the event guard fired (more than {scene.max_events_per_body} events) "
                f"and on_guard={scene.on_guard!r}")
        elif status == codes.ST_FELL_OUT:
            raise DepositionError(f"body {k} fell below everything: the scene has nothing to stop it there")
        elif status == codes.ST_NO_FIT:
            raise DepositionError(f"body {k}: none of 100000 random drop positions clears the side walls "
                                  f"and fixed spheres; widen the container")
        elif status == codes.ST_TOO_MANY_CONTACTS:
            raise DepositionError(f"body {k} has more than 4096 simultaneous contacts")
        else:  # pragma: no cover - a status the kernel does not produce
            raise DepositionError(f"unknown kernel status {status}")


def _say_if_compiling(kernel, args) -> None:
    """One line on stderr when ``kernel`` must be compiled for ``args`` (its on-disk cache
    holds no machine code for them): the first deposition then takes tens of seconds."""
    from ._kernels import must_compile

    if must_compile(kernel, args):
        print("sdbd: compiling the deposition kernel (once; cached afterwards)...", file=sys.stderr, flush=True)


def deposit(scene: Scene, *, progress: Callable[[int, int], None] | None = None, chunk: int = 20000,
            drop_xy=None, drop_orientations=None, fast_path: bool | None = None,
            memory_limit: float | None = None) -> Packing:
    """Deposit ``scene.count`` bodies by steepest descent ballistic deposition.

    Parameters
    ----------
    scene : Scene
        Container, mixture, count, seed and tolerances.
    progress : callable(done, total), optional
        Called after every chunk of bodies.
    chunk : int
        Bodies per kernel call (only affects how often ``progress`` is called; the result is
        the same bit for bit whatever the chunk).
    drop_xy : (n, 2) array_like, optional
        Prescribed horizontal drop positions of the centre of mass of the first ``n`` bodies
        (NaN rows: drawn as usual). Used for scenes with known answers.
    drop_orientations : (n, 4) array_like, optional
        Prescribed orientation quaternions ``(w, x, y, z)`` (normalised here; NaN rows: drawn).
    fast_path : bool, optional
        Use the single-sphere kernel (``None``, the default: whenever the scene allows it, i.e.
        every body is one sphere and every wall is a horizontal floor). It gives the same sphere
        centres, radii and contacts bit for bit as the general kernel (``False``), faster and in
        less memory; a sphere's orientation is then reported as the identity.
    memory_limit : float, optional
        Bytes the run may use; the scene is refused up front when its estimate
        (:meth:`Scene.memory_estimate`) is larger. Default: :func:`sdbd.scene.default_memory_limit`.

    Returns
    -------
    Packing
        With counters, run time and the scene in ``meta``.
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"deposit() needs a sdbd.Scene, got {type(scene).__name__}")
    if chunk < 1:
        raise ValueError("chunk must be >= 1")
    scene.check_memory(memory_limit)
    given_xy = _given(drop_xy, 2, scene.count, "drop_xy")
    given_q = _given(drop_orientations, 4, scene.count, "drop_orientations")
    if len(given_q):
        norm = np.linalg.norm(given_q, axis=1)
        ok = ~np.isnan(norm)
        if np.any(norm[ok] == 0):
            raise ValueError("drop_orientations contains a zero quaternion")
        given_q[ok] /= norm[ok, None]
    if fast_path and not _sphere_fast_path(scene):
        raise ValueError("fast_path=True needs single-sphere bodies and horizontal floors only")
    t0 = time.perf_counter()
    state = _State(scene, None if fast_path is None else bool(fast_path))
    state.given_xy, state.given_q = given_xy, given_q
    t_setup = time.perf_counter() - t0
    t1 = time.perf_counter()
    _run_kernel(scene, state, progress, chunk)
    t_run = time.perf_counter() - t1
    return _to_packing(scene, state, t_setup, t_run)


def _given(values, width: int, count: int, what: str) -> np.ndarray:
    if values is None:
        return np.zeros((0, width))
    arr = np.array(values, dtype=float).reshape(-1, width)
    if len(arr) > count:
        raise ValueError(f"{what} has {len(arr)} rows but the scene has only {count} bodies")
    if np.any(np.isinf(arr)):
        raise ValueError(f"{what} contains inf")
    return arr


def _guard_frozen(state: _State) -> list[int]:
    """Ids of the bodies the event guard froze where they were (not stable by the model: the
    independent checker reports them as unstable; they are flagged so that nobody mistakes them)."""
    return [int(k) for k in state.guard_ids[:state.counters[codes.C_FROZEN_GUARD]]]


def _to_packing(scene: Scene, state: _State, t_setup: float, t_run: float) -> Packing:
    f0 = state.n_fixed0
    nf = int(state.nfix[0])
    n = scene.count
    if state.fast:
        return _to_packing_spheres(scene, state, t_setup, t_run)
    pos = state.fpos[f0:nf].copy()
    rad = state.frad[f0:nf].copy()
    counts = np.diff(state.body_off)
    body = np.repeat(np.arange(n, dtype=np.int64), counts)
    com = state.body_com
    # spheres were wrapped one by one for the grid; store them unwrapped relative to their body
    for a in (0, 1):
        if scene.periodic[a]:
            length = scene.base[a]
            d = pos[:, a] - com[body, a]
            pos[:, a] = com[body, a] + d - length * np.round(d / length)
    nc = int(state.contact_off[-1])
    other = state.contact_other[:nc].astype(np.int64)
    csph = state.body_off[np.repeat(np.arange(n), np.diff(state.contact_off))] + state.contact_sph[:nc]
    kind = np.where(other < 0, CONTACT_WALL, np.where(other < f0, CONTACT_FIXED, CONTACT_SPHERE))
    index = np.where(other < 0, -1 - other, np.where(other < f0, other, other - f0))
    counters = {name: int(v) for name, v in zip(codes.COUNTER_NAMES, state.counters)}
    meta = {
        "scene": scene.to_dict(), "counters": counters, "run_seconds": t_run, "setup_seconds": t_setup,
        "engine_bytes": state.nbytes(), "overlap_bound": OVERLAP_BOUND,
        "guard_frozen_bodies": _guard_frozen(state),
    }
    return Packing(pos, rad, body, state.body_tpl.astype(np.int64), com, state.body_quat, scene.base,
                   scene.periodic, state.templates, body_scale=state.body_scale, walls=scene.wall_array(),
                   fixed_centers=scene.fixed_centers, fixed_radii=scene.fixed_radii,
                   contact_offset=state.contact_off, contact_sphere=csph, contact_kind=kind,
                   contact_index=index, engine="sdbd", meta=meta, copy=False)


def _to_packing_spheres(scene: Scene, state: _State, t_setup: float, t_run: float) -> Packing:
    """:func:`_to_packing` for the single-sphere kernel's lean state.

    The engine's buffers are handed over (``copy=False``) and constant columns (orientation,
    scale, template; the contact kind when every contact is with a deposited sphere) stay
    broadcasts in the Packing: 48 B per body not allocated, which at 10^6 spheres is ~0.1 s of
    page faults on this kind of machine. The sphere-body and contact columns are made in one
    pass, in memory mapped without the huge-page advice (see :mod:`sdbd._memory`)."""
    f0 = state.n_fixed0
    nf = int(state.nfix[0])
    n = scene.count
    pos = state.fpos[f0:nf]
    rad = state.frad[f0:nf]
    body = _memory.zeros(n, dtype=np.int64)
    body_tpl = state.body_tpl if len(state.body_tpl) else np.broadcast_to(np.int64(0), (n,))
    body_scale = state.body_scale if len(state.body_scale) else np.broadcast_to(1.0, (n,))
    quat = np.broadcast_to(np.array([1.0, 0.0, 0.0, 0.0]), (n, 4))
    coff = state.contact_off
    nc = int(coff[-1])
    other = state.contact_other[:nc]
    engine_bytes = state.nbytes()
    # the grid is not needed any more: freed before the arrays below are made (a lower peak)
    state.head = state.nxt = state.col_top = None
    from ._kernels.spheres import packing_contacts

    csph = _memory.zeros(nc, dtype=np.int64)
    index = _memory.zeros(nc, dtype=np.int64)
    coff64 = _memory.zeros(n + 1, dtype=np.int64)
    several_kinds = bool(f0 or (nc and other.min() < 0))
    kind = _memory.zeros(nc if several_kinds else 0, dtype=np.int64)
    packing_contacts(coff, other, f0, body, coff64, csph, index, kind, CONTACT_SPHERE, CONTACT_FIXED,
                             CONTACT_WALL)
    if not several_kinds:
        kind = np.broadcast_to(np.int64(CONTACT_SPHERE), (nc,))
    counters = {name: int(v) for name, v in zip(codes.COUNTER_NAMES, state.counters)}
    meta = {
        "scene": scene.to_dict(), "counters": counters, "run_seconds": t_run, "setup_seconds": t_setup,
        "engine_bytes": engine_bytes, "overlap_bound": OVERLAP_BOUND, "kernel": "spheres",
        "guard_frozen_bodies": _guard_frozen(state),
    }
    return Packing(pos, rad, body, body_tpl, pos, quat, scene.base,
                   scene.periodic, state.templates, body_scale=body_scale, walls=scene.wall_array(),
                   fixed_centers=scene.fixed_centers, fixed_radii=scene.fixed_radii,
                   contact_offset=coff64, contact_sphere=csph, contact_kind=kind,
                   contact_index=index, engine="sdbd", meta=meta, copy=False)
