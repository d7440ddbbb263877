"""The neutral representation of a settled bed.

A :class:`Bed` holds what every metric needs and nothing engine specific: sphere centres,
radii and body ids, the base rectangle and its per-axis periodicity, the walls, and optional
per-body data. It is built from arrays, from any object with the attributes of
``sdbd.packing.Packing`` (duck typing, see ``docs/ARCHITECTURE.md``) or from the ``.npz`` file
format, read directly with numpy.
"""

from __future__ import annotations

import json
import zipfile
import zlib
from pathlib import Path

import numpy as np

__all__ = ["Bed", "AXIS_DEGENERACY_RTOL"]

#: Relative gap ``(λ1 - λ2) / λ1`` of the two largest principal second moments of a body's
#: sphere centres at or below which the body has no unique long axis (cubes, tetrapods,
#: hexapods, flat bodies): :meth:`Bed.body_axis` is then NaN rather than an eigenvector that
#: the eigensolver picks arbitrarily, and differently with each BLAS/LAPACK build.  Round-off
#: of a rotated isotropic body gives gaps of order 1e-15.
AXIS_DEGENERACY_RTOL = 1e-9


def _ro(a):
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


def _quat_rotate(q, v):
    """Rotate vectors ``v`` (N, 3) by unit quaternions ``q`` (N, 4) ``(w, x, y, z)``."""
    w = q[:, :1]
    u = q[:, 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


class Bed:
    """A settled bed of rigid multisphere bodies, in one engine-neutral representation.

    Lengths are in scene units (default sphere diameter 1).

    Parameters
    ----------
    sphere_centers : (M, 3) array_like of float
        Centres of every sphere of every body. On periodic axes they may be unwrapped
        (spheres of a body kept together); :attr:`wrapped_centers` wraps them.
    sphere_radii : (M,) array_like of float
        Radii, all > 0.
    sphere_body : (M,) array_like of int, optional
        Body id of each sphere, ``0..N-1``, every id used. Default: one body per sphere.
    box : (2,) array_like of float, optional
        ``[Lx, Ly]``: the base rectangle ``[0, Lx] × [0, Ly]``. Required when an axis is
        periodic; otherwise the lateral extent of the walls (or of the spheres) is used.
    periodic : (2,) array_like of bool
        Periodicity in x and y. z is never periodic.
    walls : (W, 4) array_like of float, optional
        ``[nx, ny, nz, offset]``: the plane ``n · x = offset``, unit normal into the domain,
        floor included. Default: the floor ``z = 0`` only.
    body_volume : (N,) array_like of float, optional
        Union volume of each body as reported by the engine (not used by the packing fraction,
        which computes union volumes itself).
    body_com : (N, 3) array_like of float, optional
        Centre of mass of each body (wrapped into the box on periodic axes).
    body_quat : (N, 4) array_like of float, optional
        Orientation ``(w, x, y, z)`` body frame → world.
    body_axis : (N, 3) array_like of float, optional
        Unit symmetry axis of elongated bodies, world frame (for orientation order).
    body_template : (N,) array_like of int, optional
        Template index of each body.
    fixed_centers, fixed_radii : (F, 3), (F,) array_like of float, optional
        Boundary spheres placed before deposition (rough floors, obstacles). They are
        *boundary*, like walls: not counted in the packing fraction, and contacts with them
        are reported as boundary contacts.
    cylinder : (3,) array_like of float, optional
        ``(cx, cy, R)`` of a cylindrical container with vertical axis.
    engine : str
        ``"sdbd"``, ``"liggghts"``, ``"yade"``, or anything.
    meta : dict, optional
        Free-form metadata.
    """

    def __init__(self, sphere_centers, sphere_radii, sphere_body=None, box=None,
                 periodic=(False, False), walls=None, body_volume=None, body_com=None,
                 body_quat=None, body_axis=None, body_template=None, fixed_centers=None,
                 fixed_radii=None, cylinder=None, engine="unknown", meta=None):
        c = np.asarray(sphere_centers, dtype=np.float64)
        if c.ndim != 2 or c.shape[1] != 3:
            raise ValueError(f"sphere_centers must have shape (M, 3), got {c.shape}")
        M = c.shape[0]
        if M == 0:
            raise ValueError("sphere_centers is empty: a bed needs at least one sphere")
        if not np.all(np.isfinite(c)):
            raise ValueError("sphere_centers contains non-finite values")
        r = np.asarray(sphere_radii, dtype=np.float64).reshape(-1)
        if r.shape != (M,):
            raise ValueError(f"sphere_radii must have shape ({M},), got {r.shape}")
        if not (np.all(np.isfinite(r)) and np.all(r > 0)):
            raise ValueError("sphere_radii must be finite and > 0")
        if sphere_body is None:
            b = np.arange(M, dtype=np.int64)
        else:
            b = np.asarray(sphere_body).reshape(-1)
            if b.shape != (M,):
                raise ValueError(f"sphere_body must have shape ({M},), got {b.shape}")
            if not np.issubdtype(b.dtype, np.integer):
                if not np.all(b == np.round(b)):
                    raise ValueError("sphere_body must hold integer body ids")
            b = b.astype(np.int64)
            if b.min() < 0:
                raise ValueError("sphere_body ids must be >= 0")
        N = int(b.max()) + 1
        if np.bincount(b, minlength=N).min() == 0:
            raise ValueError("sphere_body ids must be 0..N-1 with every id used")
        per = np.asarray(periodic, dtype=bool).reshape(-1)
        if per.shape != (2,):
            raise ValueError(f"periodic must have shape (2,), got {per.shape}")
        if walls is None:
            w = np.array([[0.0, 0.0, 1.0, 0.0]])
        else:
            w = np.asarray(walls, dtype=np.float64).reshape(-1, 4)
            nrm = np.linalg.norm(w[:, :3], axis=1)
            if np.any(np.abs(nrm - 1.0) > 1e-9):
                raise ValueError("walls normals must be unit vectors")
        if box is None:
            if per.any():
                raise ValueError("box [Lx, Ly] is required when an axis is periodic")
            bx = None
        else:
            bx = np.asarray(box, dtype=np.float64).reshape(-1)
            if bx.shape != (2,) or not np.all(bx > 0):
                raise ValueError(f"box must be [Lx, Ly] with Lx, Ly > 0, got {box!r}")
        self._c = _ro(c)
        self._r = _ro(r)
        self._b = _ro(b)
        self._N = N
        self._per = _ro(per)
        self._w = _ro(w)
        self._box = _ro(bx) if bx is not None else None

        def opt(x, shape, name, dtype=np.float64):
            if x is None:
                return None
            a = np.asarray(x, dtype=dtype)
            if a.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
            return _ro(a)

        self._bvol = opt(body_volume, (N,), "body_volume")
        self._bcom = opt(body_com, (N, 3), "body_com")
        self._bq = opt(body_quat, (N, 4), "body_quat")
        ax = opt(body_axis, (N, 3), "body_axis")
        if ax is not None:
            n = np.linalg.norm(ax, axis=1, keepdims=True)
            if np.any(n == 0):
                raise ValueError("body_axis has zero vectors")
            ax = _ro(ax / n)
        self._bax = ax
        self._btpl = opt(body_template, (N,), "body_template", np.int64)
        if (fixed_centers is None) != (fixed_radii is None):
            raise ValueError("fixed_centers and fixed_radii must be given together")
        if fixed_centers is not None:
            fc = np.asarray(fixed_centers, dtype=np.float64).reshape(-1, 3)
            fr = np.asarray(fixed_radii, dtype=np.float64).reshape(-1)
            if fr.shape != (fc.shape[0],):
                raise ValueError("fixed_radii must match fixed_centers")
        else:
            fc, fr = np.zeros((0, 3)), np.zeros(0)
        self._fc = _ro(fc)
        self._fr = _ro(fr)
        if cylinder is not None:
            cyl = np.asarray(cylinder, dtype=np.float64).reshape(-1)
            if cyl.shape != (3,) or cyl[2] <= 0:
                raise ValueError("cylinder must be (cx, cy, R) with R > 0")
            if per.any():
                raise ValueError("a cylindrical container cannot be periodic")
            self._cyl = _ro(cyl)
        else:
            self._cyl = None
        self.engine = str(engine)
        self.meta = dict(meta or {})
        self._wrapped = None

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_packing(cls, obj, **overrides):
        """Build from any object with the attributes of ``sdbd.packing.Packing``.

        Required attributes: ``sphere_centers``, ``sphere_radii``; every other attribute of
        the ``.npz`` table in ``docs/ARCHITECTURE.md`` is used when present. ``overrides``
        replace constructor arguments.
        """
        def get(name):
            v = getattr(obj, name, None)
            return v() if callable(v) else v

        kw = {}
        for name in ("sphere_centers", "sphere_radii", "sphere_body", "box", "periodic",
                     "walls", "body_volume", "body_com", "body_quat", "body_template",
                     "fixed_centers", "fixed_radii", "engine"):
            v = get(name)
            if v is not None:
                kw[name] = v
        meta = get("meta")
        if isinstance(meta, str):
            try:
                meta = json.loads(meta)
            except ValueError:
                meta = {"raw": meta}
        kw["meta"] = meta or {}
        if "periodic" not in kw:
            kw["periodic"] = (False, False)
        kw.setdefault("cylinder", _cylinder_from_meta(kw["meta"]))
        fc = kw.get("fixed_centers")
        if fc is not None and np.asarray(fc).size == 0:
            kw.pop("fixed_centers")
            kw.pop("fixed_radii", None)
        kw.update(overrides)
        return cls(**kw)

    @classmethod
    def from_npz(cls, path, **overrides):
        """Read the ``.npz`` bed file of ``docs/ARCHITECTURE.md`` (numpy only).

        Raises
        ------
        FileNotFoundError
            No such file.
        ValueError
            The file is truncated or damaged, lacks ``sphere_centers``/``sphere_radii``, or
            holds inconsistent arrays; the message names the file and the problem.
        """
        try:
            with np.load(Path(path), allow_pickle=False) as z:
                d = {k: z[k] for k in z.files}
        except (FileNotFoundError, IsADirectoryError, PermissionError):
            raise
        except (zipfile.BadZipFile, zlib.error, EOFError, OSError) as exc:
            raise ValueError(f"{path}: not a complete .npz file (truncated or damaged: {exc})") from None
        except ValueError as exc:
            raise ValueError(f"{path}: not a bed file ({exc})") from None
        missing = [k for k in ("sphere_centers", "sphere_radii") if k not in d]
        if missing:
            raise ValueError(f"{path}: not a bed file: missing keys {missing}")

        class _NS:
            pass

        ns = _NS()
        for k, v in d.items():
            if v.ndim == 0 and v.dtype.kind in "US":
                v = str(v)
            setattr(ns, k, v)
        try:
            return cls.from_packing(ns, **overrides)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{path}: {exc}") from None

    @classmethod
    def from_any(cls, obj, **overrides):
        """A :class:`Bed` from a Bed, a path to ``.npz``, or a Packing-like object."""
        if isinstance(obj, Bed):
            return obj
        if isinstance(obj, (str, Path)):
            return cls.from_npz(obj, **overrides)
        return cls.from_packing(obj, **overrides)

    def to_packing(self):
        """The bed as a :class:`sdbd.packing.Packing` (what :meth:`to_npz` writes).

        Bodies of one sphere share one sphere template (``body_scale`` = radius / its radius);
        bodies of several spheres share a template when their spheres, seen from the body
        frame (``body_com`` and ``body_quat`` when given, else from the first sphere with the
        identity orientation), are the same. Spheres are stored body by body (the order of
        the spheres within a body is kept).
        """
        from scipy.spatial.transform import Rotation

        from sdbd.packing import Packing
        from sdbd.templates import Template

        order = np.argsort(self._b, kind="stable")
        c, r, b = self._c[order], self._r[order], self._b[order]
        off = np.zeros(self._N + 1, dtype=np.int64)
        np.cumsum(np.bincount(b, minlength=self._N), out=off[1:])
        quat = np.tile([1.0, 0.0, 0.0, 0.0], (self._N, 1)) if self._bq is None else np.array(self._bq, dtype=float)
        # scipy's quaternions are scalar-last
        rot = Rotation.from_quat(quat[:, [1, 2, 3, 0]])
        templates, keys = [], {}
        body_tpl = np.zeros(self._N, dtype=np.int64)
        body_com = np.zeros((self._N, 3))
        body_scale = np.ones(self._N)
        for k in range(self._N):
            ck, rk = c[off[k]:off[k + 1]], r[off[k]:off[k + 1]]
            ref = ck[0] if self._bcom is None else self._bcom[k]
            d = ck - ref
            for a in (0, 1):  # spheres of a body kept together across a periodic boundary
                if self._per[a]:
                    d[:, a] -= self._box[a] * np.round(d[:, a] / self._box[a])
            rel = rot[k].inv().apply(d)
            if len(rk) == 1:
                key = ("sphere",)
            else:
                key = (len(rk), (np.round(rel, 12) + 0.0).tobytes(), rk.tobytes())  # + 0.0: no -0.0
            if key not in keys:
                keys[key] = len(templates)
                templates.append(Template(rel, rk, name="sphere" if len(rk) == 1 else f"body{k}"))
            t = templates[keys[key]]
            body_tpl[k] = keys[key]
            if len(rk) == 1:
                body_scale[k] = rk[0] / t.radii[0]
                body_com[k] = ck[0]
            else:
                # the template's centres are ``rel`` shifted by its centre of mass
                body_com[k] = ref + rot[k].apply(rel[0] - t.centers[0])
        meta = dict(self.meta)
        if self._cyl is not None and _cylinder_from_meta(meta) is None:
            meta["scene"] = {**meta.get("scene", {}), "container": "cylinder", "cylinder": self._cyl.tolist()}
        return Packing(c, r, b, body_tpl, body_com, quat, self.box, self._per, templates, body_scale=body_scale,
                       walls=self._w, fixed_centers=self._fc, fixed_radii=self._fr, engine=self.engine, meta=meta)

    def to_npz(self, path, *, compress=False):
        """Write the bed in the ``.npz`` format of ``sdbd.Packing`` (:meth:`to_packing`, then
        :meth:`sdbd.packing.Packing.save`: one format, one writer, written atomically)."""
        self.to_packing().save(path, compress=compress)

    # ------------------------------------------------------------------ properties
    sphere_centers = property(lambda self: self._c, doc="(M, 3) sphere centres as given.")
    sphere_radii = property(lambda self: self._r, doc="(M,) radii.")
    sphere_body = property(lambda self: self._b, doc="(M,) body id of each sphere.")
    periodic = property(lambda self: self._per, doc="(2,) bool periodicity in x, y.")
    walls = property(lambda self: self._w, doc="(W, 4) walls [nx, ny, nz, offset].")
    body_volume = property(lambda self: self._bvol, doc="(N,) engine body volumes or None.")
    body_quat = property(lambda self: self._bq, doc="(N, 4) orientations or None.")
    body_template = property(lambda self: self._btpl, doc="(N,) template ids or None.")
    fixed_centers = property(lambda self: self._fc, doc="(F, 3) boundary sphere centres.")
    fixed_radii = property(lambda self: self._fr, doc="(F,) boundary sphere radii.")
    cylinder = property(lambda self: self._cyl, doc="(cx, cy, R) or None.")

    @property
    def has_body_axis(self):
        """True when the bed carries explicit ``body_axis`` vectors."""
        return self._bax is not None

    @property
    def n_spheres(self):
        """Number of body spheres M."""
        return self._c.shape[0]

    @property
    def n_bodies(self):
        """Number of bodies N."""
        return self._N

    @property
    def spheres_per_body(self):
        """(N,) number of spheres of each body."""
        return np.bincount(self._b, minlength=self._N)

    @property
    def mean_diameter(self):
        """Mean sphere diameter ``2 <r>`` (length): the default unit of margins and tolerances."""
        return 2.0 * float(self._r.mean())

    @property
    def box(self):
        """(2,) ``[Lx, Ly]``; inferred from walls and sphere extents when not given."""
        if self._box is not None:
            return self._box
        lo, hi = self.lateral_bounds()
        return _ro(hi - lo)

    def lateral_bounds(self):
        """``(lo, hi)`` (2,) lateral extent of the domain: ``[0, L]`` on periodic axes and
        where a box is given; otherwise from the vertical walls, else from the spheres."""
        lo = np.empty(2)
        hi = np.empty(2)
        ext_lo = (self._c[:, :2] - self._r[:, None]).min(axis=0)
        ext_hi = (self._c[:, :2] + self._r[:, None]).max(axis=0)
        for ax in range(2):
            if self._per[ax] or self._box is not None:
                lo[ax], hi[ax] = 0.0, self._box[ax]
                continue
            wl = [w[3] for w in self._w if abs(w[ax] - 1.0) < 1e-12]
            wh = [-w[3] for w in self._w if abs(w[ax] + 1.0) < 1e-12]
            lo[ax] = max(wl) if wl else ext_lo[ax]
            hi[ax] = min(wh) if wh else ext_hi[ax]
        return lo, hi

    @property
    def floor_height(self):
        """Height of the floor: the highest upward-facing horizontal wall (or, without one, the
        lowest sphere bottom), raised to the top of a rough floor: fixed boundary spheres
        whose bottom is within one diameter of that height count as floor roughness."""
        fl = [w[3] for w in self._w if abs(w[2] - 1.0) < 1e-12]
        h = float(max(fl)) if fl else float((self._c[:, 2] - self._r).min())
        if self._fr.size:
            rough = self._fc[:, 2] - self._fr <= h + 2.0 * self._fr
            if rough.any():
                h = max(h, float((self._fc[rough, 2] + self._fr[rough]).max()))
        return h

    @property
    def wrapped_centers(self):
        """(M, 3) sphere centres wrapped into ``[0, L)`` on periodic axes."""
        if self._wrapped is None:
            self._wrapped = _ro(self.wrap(self._c))
        return self._wrapped

    def wrap(self, points):
        """Wrap points (K, 3) into ``[0, L)`` on the periodic axes (a copy)."""
        p = np.array(points, dtype=np.float64, copy=True).reshape(-1, 3)
        for ax in range(2):
            if self._per[ax]:
                L = self._box[ax]
                p[:, ax] = np.mod(p[:, ax], L)
                p[p[:, ax] >= L, ax] = 0.0  # mod can round up to L
        return p

    def unwrapped_centers(self):
        """(M, 3) sphere centres with every body's spheres brought next to the body's first
        sphere by minimum image (for beds that store sphere centres wrapped)."""
        c = np.array(self._c, copy=True)
        if not self._per.any():
            return c
        first = np.full(self._N, -1, dtype=np.int64)
        order = np.arange(self.n_spheres)[::-1]
        first[self._b[order]] = order
        ref = c[first[self._b]]
        for ax in range(2):
            if self._per[ax]:
                L = self._box[ax]
                c[:, ax] -= L * np.round((c[:, ax] - ref[:, ax]) / L)
        return c

    @property
    def body_com(self):
        """(N, 3) body centres of mass, wrapped. When the bed does not carry them they are
        estimated as the r³-weighted mean of the body's (unwrapped) sphere centres, which is
        exact for non-overlapping spheres and approximate for overlapping aggregates."""
        if self._bcom is not None:
            return _ro(self.wrap(self._bcom))
        c = self.unwrapped_centers()
        w = self._r ** 3
        s = np.zeros((self._N, 3))
        for ax in range(3):
            s[:, ax] = np.bincount(self._b, weights=w * c[:, ax], minlength=self._N)
        s /= np.bincount(self._b, weights=w, minlength=self._N)[:, None]
        return _ro(self.wrap(s))

    def body_axis(self, body_frame_axis=None):
        """(N, 3) unit axis of each body, world frame.

        Order of preference: the ``body_axis`` given to the constructor; ``body_quat``
        applied to ``body_frame_axis`` (3,) when that is given; otherwise the principal axis
        of largest extent of the body's sphere centres (eigenvector of the largest eigenvalue
        of the r³-weighted second-moment tensor about their mean).  That axis is NaN for
        single spheres and for bodies without a unique long axis: the two largest
        eigenvalues equal within the relative tolerance :data:`AXIS_DEGENERACY_RTOL`
        (isotropic shapes such as cubes and tetrapods, and flat ones).  Its sign is arbitrary.
        """
        if self._bax is not None:
            return self._bax
        if body_frame_axis is not None:
            if self._bq is None:
                raise ValueError("body_frame_axis needs body_quat in the bed")
            v = np.asarray(body_frame_axis, dtype=np.float64).reshape(3)
            v = v / np.sqrt(np.sum(v * v))
            q = self._bq / np.linalg.norm(self._bq, axis=1, keepdims=True)
            return _ro(_quat_rotate(q, np.broadcast_to(v, (self._N, 3))))
        c = self.unwrapped_centers()
        w = self._r ** 3
        W = np.bincount(self._b, weights=w, minlength=self._N)
        mean = np.stack([np.bincount(self._b, weights=w * c[:, a], minlength=self._N)
                         for a in range(3)], axis=1) / W[:, None]
        d = c - mean[self._b]
        T = np.zeros((self._N, 3, 3))
        for a in range(3):
            for b in range(a, 3):
                T[:, a, b] = np.bincount(self._b, weights=w * d[:, a] * d[:, b],
                                         minlength=self._N) / W
                T[:, b, a] = T[:, a, b]
        lam, vec = np.linalg.eigh(T)  # eigenvalues ascending
        ax = vec[:, :, 2]
        no_long_axis = lam[:, 2] - lam[:, 1] <= AXIS_DEGENERACY_RTOL * np.abs(lam[:, 2])
        ax[no_long_axis | (self.spheres_per_body < 2)] = np.nan
        return _ro(ax)

    def __repr__(self):
        per = "".join(a for a, p in zip("xy", self._per) if p) or "none"
        return (f"Bed(engine={self.engine!r}, n_spheres={self.n_spheres}, "
                f"n_bodies={self.n_bodies}, periodic={per}, walls={len(self._w)})")


def _cylinder_from_meta(meta):
    """``(cx, cy, R)`` from a scene stored in meta, when it describes a cylinder."""
    if not isinstance(meta, dict):
        return None
    scene = meta.get("scene", meta)
    if not isinstance(scene, dict) or scene.get("container") != "cylinder":
        return None
    cyl = scene.get("cylinder")
    try:
        if isinstance(cyl, dict):
            c = cyl.get("center", cyl.get("centre", (cyl.get("cx", 0.0), cyl.get("cy", 0.0))))
            return (float(c[0]), float(c[1]), float(cyl["radius"]))
        if cyl is not None:
            v = [float(x) for x in cyl]
            return tuple(v[:3]) if len(v) >= 3 else None
    except (KeyError, TypeError, ValueError, IndexError):
        return None
    return None
