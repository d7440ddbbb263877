"""The result of a deposition run: a frozen bed of rigid bodies.

A :class:`Packing` is what every engine returns (SDBD, LIGGGHTS, YADE) and what the
validation package measures. The ``.npz`` format is described in ``docs/ARCHITECTURE.md``.
"""
from __future__ import annotations

import json
import os
import zipfile
import zlib
from typing import Any, Sequence

import numpy as np

from .io.atomic import atomic_open
from .templates import Template

__all__ = ["Packing", "load"]

CONTACT_SPHERE, CONTACT_FIXED, CONTACT_WALL = 0, 1, 2

_REQUIRED = ("sphere_centers", "sphere_radii", "sphere_body", "body_template", "body_com", "body_quat",
             "box", "periodic")


def _row_broadcast(a: np.ndarray) -> bool:
    """``a`` repeats one C-contiguous row along its first axis (``np.broadcast_to`` of a row)."""
    return a.ndim >= 1 and len(a) > 1 and a.strides[0] == 0 and (a.ndim == 1 or a[0].flags.c_contiguous)


def _ro_array(a, dtype=None, copy: bool = True) -> np.ndarray:
    """A read-only array of ``a``: a copy, or with ``copy=False`` ``a`` itself (a read-only view
    of it) when it is already a C-contiguous array of ``dtype`` or a broadcast of one row of it
    (a constant column: kept without memory)."""
    if (not copy and isinstance(a, np.ndarray) and (a.flags.c_contiguous or _row_broadcast(a))
            and (dtype is None or a.dtype == dtype)):
        arr = a.view()
    else:
        arr = np.array(a, dtype=dtype, copy=True, order="C")
    arr.flags.writeable = False
    return arr


def templates_to_csr(templates: Sequence[Template]) -> dict[str, np.ndarray]:
    """Flatten templates into CSR arrays (``points``, ``point_count``, ``point_offset``)."""
    counts = np.array([t.n_spheres for t in templates], dtype=np.int64)
    offsets = np.zeros(len(templates) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    pts = np.concatenate([t.centers for t in templates]) if templates else np.zeros((0, 3))
    rad = np.concatenate([t.radii for t in templates]) if templates else np.zeros(0)
    return {"template_points": pts, "template_radii": rad, "template_point_count": counts,
            "template_point_offset": offsets,
            "template_volume": np.array([t.volume for t in templates], dtype=float)}


class Packing:
    """A frozen bed of rigid multisphere bodies.

    Parameters
    ----------
    sphere_centers : (M, 3) array
        Centres of every sphere of every body (scene length units). A body straddling a
        periodic boundary keeps its spheres together (unwrapped relative to its body).
    sphere_radii : (M,) array
    sphere_body : (M,) int array
        Body of each sphere, ``0..N-1`` in deposition order.
    body_template : (N,) int array
        Template index of each body.
    body_com : (N, 3) array
        Centre of mass, wrapped into the periodic cell.
    body_quat : (N, 4) array
        Orientation quaternion ``(w, x, y, z)``, body frame → world.
    box : (Lx, Ly)
    periodic : (bool, bool)
    templates : sequence of Template
    body_scale : (N,) array, optional
        Scale factor of each body's template (default 1).
    walls : (W, 4) array, optional
        ``[nx, ny, nz, offset]`` of every wall, floor included.
    fixed_centers, fixed_radii : optional
        Boundary spheres present before the first drop.
    contact_offset, contact_sphere, contact_kind, contact_index : optional
        CSR over bodies of the support contacts at freeze time (see ``docs/ARCHITECTURE.md``).
    engine : str
    meta : dict
        JSON-serialisable: scene, counters, run time, versions, settings.
    copy : bool, default True
        Copy every array (the default). With ``False``, an array that is already C-contiguous and
        of the stored dtype (float64 for coordinates, int64 for indices) is kept as a read-only
        view instead: for callers that hand over arrays they no longer use (the engine, the
        loader), which saves allocating and filling a second copy of a large bed. The caller
        must not write to those arrays afterwards. A constant column given as a broadcast of
        one row (``np.broadcast_to``: stride 0 along the first axis) is kept as that broadcast,
        so identity orientations, unit scales and one template cost no memory; such an array
        is read-only and not C-contiguous (``np.ascontiguousarray`` gives a compact copy).
    """

    def __init__(self, sphere_centers, sphere_radii, sphere_body, body_template, body_com, body_quat,
                 box, periodic, templates: Sequence[Template], *, body_scale=None, walls=None,
                 fixed_centers=None, fixed_radii=None, contact_offset=None, contact_sphere=None,
                 contact_kind=None, contact_index=None, engine: str = "sdbd",
                 meta: dict[str, Any] | None = None, copy: bool = True):
        self._c = _ro_array(sphere_centers, float, copy=copy).reshape(-1, 3)
        m = len(self._c)
        self._r = _ro_array(sphere_radii, float, copy=copy).reshape(-1)
        self._b = _ro_array(sphere_body, np.int64, copy=copy).reshape(-1)
        if len(self._r) != m or len(self._b) != m:
            raise ValueError(f"sphere arrays disagree in length: {m} centres, {len(self._r)} radii, "
                             f"{len(self._b)} body ids")
        self._bt = _ro_array(body_template, np.int64, copy=copy).reshape(-1)
        n = len(self._bt)
        self._com = _ro_array(body_com, float, copy=copy).reshape(-1, 3)
        self._q = _ro_array(body_quat, float, copy=copy).reshape(-1, 4)
        if len(self._com) != n or len(self._q) != n:
            raise ValueError(f"body arrays disagree in length: {n} templates, {len(self._com)} centres of mass, "
                             f"{len(self._q)} quaternions")
        if m and (self._b.min() < 0 or self._b.max() >= n):
            raise ValueError("sphere_body refers to a body that does not exist")
        self._box = _ro_array(box, float, copy=copy).reshape(2)
        self._per = _ro_array(periodic, bool, copy=copy).reshape(2)
        self._templates = tuple(templates)
        if n and (self._bt.min() < 0 or self._bt.max() >= len(self._templates)):
            raise ValueError("body_template refers to a template that does not exist")
        self._scale = _ro_array(np.ones(n) if body_scale is None else body_scale, float, copy=copy).reshape(-1)
        if len(self._scale) != n:
            raise ValueError("body_scale must have one entry per body")
        self._walls = _ro_array(np.zeros((0, 4)) if walls is None else walls, float, copy=copy).reshape(-1, 4)
        self._fc = _ro_array(np.zeros((0, 3)) if fixed_centers is None else fixed_centers, float,
                             copy=copy).reshape(-1, 3)
        self._fr = _ro_array(np.zeros(0) if fixed_radii is None else fixed_radii, float, copy=copy).reshape(-1)
        if contact_offset is None:
            contact_offset = np.zeros(n + 1, dtype=np.int64)
            contact_sphere = contact_kind = contact_index = np.zeros(0, dtype=np.int64)
        self._co = _ro_array(contact_offset, np.int64, copy=copy)
        self._cs = _ro_array(contact_sphere, np.int64, copy=copy)
        self._ck = _ro_array(contact_kind, np.int64, copy=copy)
        self._ci = _ro_array(contact_index, np.int64, copy=copy)
        if len(self._co) != n + 1 or not (len(self._cs) == len(self._ck) == len(self._ci) == self._co[-1]):
            raise ValueError("contact CSR arrays are inconsistent")
        self.engine = str(engine)
        self.meta = dict(meta or {})

    # ------------------------------------------------------------------ read-only arrays
    sphere_centers = property(lambda self: self._c, doc="(M, 3) sphere centres")
    sphere_radii = property(lambda self: self._r, doc="(M,) sphere radii")
    sphere_body = property(lambda self: self._b, doc="(M,) body id of each sphere")
    body_template = property(lambda self: self._bt, doc="(N,) template index of each body")
    body_com = property(lambda self: self._com, doc="(N, 3) centres of mass")
    body_quat = property(lambda self: self._q, doc="(N, 4) orientation quaternions (w, x, y, z)")
    body_scale = property(lambda self: self._scale, doc="(N,) template scale factor of each body")
    box = property(lambda self: self._box, doc="(2,) base lengths Lx, Ly")
    periodic = property(lambda self: self._per, doc="(2,) periodicity in x, y")
    walls = property(lambda self: self._walls, doc="(W, 4) walls [nx, ny, nz, offset]")
    fixed_centers = property(lambda self: self._fc, doc="(F, 3) boundary sphere centres")
    fixed_radii = property(lambda self: self._fr, doc="(F,) boundary sphere radii")
    contact_offset = property(lambda self: self._co, doc="(N+1,) CSR offsets of support contacts")
    contact_sphere = property(lambda self: self._cs, doc="(K,) global sphere index of the body's contact sphere")
    contact_kind = property(lambda self: self._ck, doc="(K,) 0 body sphere, 1 fixed sphere, 2 wall")
    contact_index = property(lambda self: self._ci, doc="(K,) index of the obstacle")
    templates = property(lambda self: self._templates, doc="templates used by the bodies")

    @property
    def n_bodies(self) -> int:
        return len(self._bt)

    @property
    def n_spheres(self) -> int:
        return len(self._c)

    @property
    def body_volume(self) -> np.ndarray:
        """(N,) union volume of each body."""
        vol = np.array([t.volume for t in self._templates], dtype=float)
        return vol[self._bt] * self._scale**3 if self.n_bodies else np.zeros(0)

    @property
    def body_offsets(self) -> np.ndarray:
        """(N+1,) CSR offsets of each body's spheres (spheres are stored body by body)."""
        counts = np.bincount(self._b, minlength=self.n_bodies)
        out = np.zeros(self.n_bodies + 1, dtype=np.int64)
        np.cumsum(counts, out=out[1:])
        return out

    def support_count(self) -> np.ndarray:
        """(N,) number of support contacts of each body at freeze time."""
        return np.diff(self._co)

    def top(self) -> float:
        """Highest point of the bed."""
        return float(np.max(self._c[:, 2] + self._r)) if self.n_spheres else 0.0

    def rough_phi(self) -> float:
        """Volume of the bodies over base × top height: a quick number for summaries, not a
        bulk measurement (use ``validation`` for that)."""
        h = self.top()
        return float(self.body_volume.sum() / (self._box[0] * self._box[1] * h)) if h > 0 else 0.0

    # -------------------------------------------------------------------------- io
    def to_arrays(self) -> dict[str, np.ndarray]:
        d = {
            "sphere_centers": self._c, "sphere_radii": self._r, "sphere_body": self._b,
            "body_template": self._bt, "body_com": self._com, "body_quat": self._q,
            "body_scale": self._scale, "body_volume": self.body_volume, "box": self._box,
            "periodic": self._per, "walls": self._walls, "fixed_centers": self._fc, "fixed_radii": self._fr,
            "contact_offset": self._co, "contact_sphere": self._cs, "contact_kind": self._ck,
            "contact_index": self._ci, "engine": np.array(self.engine),
            "meta": np.array(json.dumps(self.meta)),
            "template_names": np.array([t.name for t in self._templates]),
            # the exact templates, mass properties included (no re-estimate on load)
            "template_json": np.array(json.dumps([t.to_dict() for t in self._templates])),
        }
        d.update(templates_to_csr(self._templates))
        return d

    def save(self, path: str | os.PathLike, *, compress: bool = False) -> None:
        """Write the ``.npz`` file, atomically.

        The file is written to a temporary file in the same directory and renamed onto
        ``path`` when complete, so an interrupted save leaves any previous file intact.

        Parameters
        ----------
        path : str or PathLike
            Output file (``.npz``).
        compress : bool, default False
            Deflate the arrays (``np.savez_compressed``): for a sphere bed about 3.5 times
            smaller and ten times slower to write. :meth:`load` reads both.
        """
        savez = np.savez_compressed if compress else np.savez
        with atomic_open(path, "wb") as fh:
            savez(fh, **self.to_arrays())

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Packing":
        """Read a file written by :meth:`save` (compressed or not).

        Raises
        ------
        FileNotFoundError
            No such file.
        ValueError
            The file is not a complete packing file (truncated, not an ``.npz``, a key
            missing, inconsistent arrays); the message names the file and the problem.
        """
        name = os.fspath(path)
        try:
            with np.load(path, allow_pickle=False) as f:
                missing = [k for k in _REQUIRED if k not in f.files]
                if missing:
                    raise ValueError(f"not a packing file: missing keys {missing}")
                d = {k: f[k] for k in f.files}
            return cls._from_arrays(d)
        except (FileNotFoundError, IsADirectoryError, PermissionError):
            raise
        except (zipfile.BadZipFile, zlib.error, EOFError, OSError) as exc:
            raise ValueError(f"{name}: not a complete .npz file (truncated or damaged: {exc})") from None
        except (ValueError, TypeError, KeyError) as exc:
            raise ValueError(f"{name}: {exc}") from None

    @classmethod
    def _from_arrays(cls, d: dict[str, np.ndarray]) -> "Packing":
        templates = []
        if "template_json" in d:
            templates = [Template.from_dict(t) for t in json.loads(str(d["template_json"]))]
        elif "template_points" in d:
            names = d.get("template_names", np.array([f"template{i}" for i in range(len(d["template_point_count"]))]))
            off = d["template_point_offset"]
            for i in range(len(d["template_point_count"])):
                templates.append(Template(d["template_points"][off[i]:off[i + 1]],
                                          d["template_radii"][off[i]:off[i + 1]], name=str(names[i])))
        meta = json.loads(str(d["meta"])) if "meta" in d else {}
        return cls(d["sphere_centers"], d["sphere_radii"], d["sphere_body"], d["body_template"], d["body_com"],
                   d["body_quat"], d["box"], d["periodic"], templates, body_scale=d.get("body_scale"),
                   walls=d.get("walls"), fixed_centers=d.get("fixed_centers"), fixed_radii=d.get("fixed_radii"),
                   contact_offset=d.get("contact_offset"), contact_sphere=d.get("contact_sphere"),
                   contact_kind=d.get("contact_kind"), contact_index=d.get("contact_index"),
                   engine=str(d.get("engine", "sdbd")), meta=meta, copy=False)

    def __repr__(self) -> str:
        return (f"Packing(engine={self.engine!r}, bodies={self.n_bodies}, spheres={self.n_spheres}, "
                f"box={self._box.tolist()}, periodic={self._per.tolist()})")


def load(path: str | os.PathLike) -> Packing:
    """Load a packing written by :meth:`Packing.save` (any engine)."""
    return Packing.load(path)
