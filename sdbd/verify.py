"""Independent verification of a finished :class:`~sdbd.Packing`.

This module re-checks the invariants of ``docs/model.md`` section 7 *without* the
engine: it uses only numpy and :class:`scipy.spatial.cKDTree`, never imports
``sdbd._kernels`` and never evaluates the engine's closed-form rate formulas. Every
decision is made by applying the rigid motion of the model to the body for a small, finite
trial displacement and looking at what actually happens to the centre of mass and to the
gaps of the contacts.

* :func:`check_packing` -- overlaps (between spheres of different bodies, boundary fixed
  spheres and walls, periodic images included), support contacts found afresh, and the
  stability of every body *against the bodies deposited before it* (plus walls and fixed
  spheres).
* :func:`check_rigidity` -- every stored sphere centre is ``com + R(q) · scale · r_i`` and
  every radius ``scale · a_i``.

The stability test
------------------
For body ``k`` the contacts are the pairs (body sphere ``i``, obstacle) with a gap of at most
``contact_tol · a_i``, where obstacles are the spheres of bodies ``< k``, the fixed boundary
spheres (each periodic image separately) and the walls. Contacts are grouped by *pivot*: one
obstacle sphere image (pivot point = its centre) or one wall (pivot at infinity). The
candidate motions are the ones of the model (``docs/model.md`` section 3):

=====================  ====================================================
kept pivots            rigid motion (both senses of every axis are tried)
=====================  ====================================================
none                   translation by ``-e_z``
sphere ``s``           rotation about ``e_z × (c - s)`` through ``s`` (when ``c``
                       is vertically above or below ``s`` to 1e-12: eight
                       horizontal axes)
spheres ``s1, s2``     rotation about the line ``s1 s2``
sphere ``s``, wall m   rotation about the axis ``m`` through ``s``
wall ``m``             translation along ``-(e_z - m_z m)`` (none if horizontal)
walls ``m1, m2``       translation along ``±(m1 × m2)``
=====================  ====================================================

Each motion keeps the contacts of its pivots exactly closed by construction (rotations about
an axis through a sphere centre, rotations about a wall normal and translations inside a wall
plane do not change those gaps). The motion is then applied for finite steps (a
translation moves the body ``step · L``, ``L`` its bounding radius; a rotation turns it by
``step · L / r`` with ``r = max(|c - O|, max_i |p_i - O| + a_i)`` about the pivot ``O``, so
that rates are per unit displacement of the fastest point, as in the model), evaluated without
cancellation (``cos θ - 1 = -2 sin²(θ/2)``; gap changes as ``(2 d·Δ + |Δ|²) / (|d + Δ| + |d|)``),
so the round-off of a change is ~1e-16 of the step itself:

1. a first-order probe, ``step = 1e-10``: second-order terms (~1e-20) are far below the rate
   tolerance ``eta = 1e-9`` (the model's own), so this is the model's first-order test by
   finite differences. ``c`` rising, or a non-kept contact closing, faster than ``eta`` per
   unit displacement rejects the motion; ``c`` falling or a contact opening faster accepts
   that test;
2. what is neutral to first order (within ``±eta``) is decided by two finite trials,
   ``step = trial`` and ``trial / 10``: ``c`` must go down by more than ``eta · step · L`` and
   no neutral contact may shrink by more than that (a contact that closes to second order
   shrinks by ``~κ step²`` ≫ ``eta step``).

A motion is *allowed* when it passes at both trial steps; a body is *unstable* when some
motion is allowed. Motions that pass at exactly one of the two trial steps are *marginal*
(counted, not failures).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

__all__ = ["VerifyReport", "RigidityReport", "check_packing", "check_rigidity", "quaternion_matrix", "top_slab"]

#: relative level below which a change of the centre height or of a gap is "no change"
ETA = 1e-9
#: c is "vertically above/below" a pivot when its horizontal offset is below this fraction
DEGENERATE_AXIS = 1e-12
#: number of horizontal axes tried for a degenerate single-pivot swing
N_DEGENERATE_AXES = 8
#: the step (relative to the body size) of the first-order probe
FIRST_ORDER_STEP = 1e-10


# ----------------------------------------------------------------------------- reports
@dataclass(frozen=True)
class VerifyReport:
    """Result of :func:`check_packing`.

    Attributes
    ----------
    n_bodies, n_spheres : int
        Size of the packing.
    max_overlap : float
        Largest overlap between a body sphere and a sphere of another body, a fixed sphere or a
        wall, relative to the smaller radius (0 when nothing overlaps).
    worst_overlap : tuple
        ``(sphere, kind, index)`` of that overlap: ``kind`` 0 body sphere, 1 fixed sphere, 2 wall.
    n_overlaps : int
        Number of pairs overlapping by more than ``overlap_bound`` (relative to the smaller
        radius).
    overlap_bound : float
    n_contacts : int
        Contacts found (each body with the obstacles deposited before it).
    n_unstable : int
        Bodies for which some candidate motion is allowed (and that are not sticky-frozen).
    unstable_ids : tuple of int
    unstable_motions : tuple of str
        For each unstable body, a description of the steepest allowed motion.
    n_marginal : int
        Bodies with a motion that works at one trial step but not at the other.
    marginal_ids : tuple of int
    n_few_supports : int
        Bodies without any wall contact and with fewer than three sphere pivots (hanging or
        collinear states; legitimate, but counted, ``docs/model.md`` section 7).
    few_support_ids : tuple of int
    n_walls_only : int
        Bodies whose only pivots are walls (e.g. lying on the floor).
    n_sticky : int
        Bodies touching the floor in a sticky-floor scene (accepted without a stability test).
    n_degenerate : int
        Single-pivot swings for which ``c`` was vertically above or below the pivot (several
        axes tried).
    n_bad_recorded : int
        Support contacts recorded by the engine (``contact_*`` arrays) whose gap, measured
        here, is not within ``contact_tol`` (or which overlap beyond the bound).
    n_duplicate_recorded : int
        Recorded support contacts that repeat an earlier entry of the same body (same body
        sphere, same obstacle). Book-keeping only (not part of :attr:`ok`); not counted when a
        periodic length is below four sphere radii, where two images of one sphere can both
        touch a body sphere.
    n_unstable_flagged : int
        How many of the unstable bodies the engine itself flagged as frozen by the event guard
        (``packing.meta["guard_frozen_bodies"]``, ``on_guard="freeze"``): expected to be
        unstable, still counted in :attr:`n_unstable`.
    pivot_histogram : dict
        Number of bodies by number of pivots.
    settings : dict
        ``overlap_bound``, ``contact_tol``, ``trial``, ``eta``, ``sticky_floor``.
    """

    n_bodies: int
    n_spheres: int
    max_overlap: float
    worst_overlap: tuple
    n_overlaps: int
    overlap_bound: float
    n_contacts: int
    n_unstable: int
    unstable_ids: tuple
    unstable_motions: tuple
    n_marginal: int
    marginal_ids: tuple
    n_few_supports: int
    few_support_ids: tuple
    n_walls_only: int
    n_sticky: int
    n_degenerate: int
    n_bad_recorded: int
    n_duplicate_recorded: int = 0
    n_unstable_flagged: int = 0
    pivot_histogram: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """No overlap beyond the bound, every body stable, every recorded contact touching."""
        return self.n_overlaps == 0 and self.n_unstable == 0 and self.n_bad_recorded == 0

    def summary(self) -> dict:
        """JSON-ready dict of the counts (ids truncated to the first 20)."""
        return {
            "ok": self.ok, "n_bodies": self.n_bodies, "n_spheres": self.n_spheres,
            "max_overlap": self.max_overlap, "n_overlaps": self.n_overlaps,
            "overlap_bound": self.overlap_bound, "n_contacts": self.n_contacts,
            "n_unstable": self.n_unstable, "unstable_ids": list(self.unstable_ids[:20]),
            "unstable_motions": list(self.unstable_motions[:20]),
            "n_marginal": self.n_marginal, "marginal_ids": list(self.marginal_ids[:20]),
            "n_few_supports": self.n_few_supports, "few_support_ids": list(self.few_support_ids[:20]),
            "n_walls_only": self.n_walls_only, "n_sticky": self.n_sticky,
            "n_degenerate": self.n_degenerate, "n_bad_recorded": self.n_bad_recorded,
            "n_duplicate_recorded": self.n_duplicate_recorded, "n_unstable_flagged": self.n_unstable_flagged,
            "pivot_histogram": {str(k): v for k, v in sorted(self.pivot_histogram.items())},
            **self.settings,
        }


@dataclass(frozen=True)
class RigidityReport:
    """Result of :func:`check_rigidity`.

    Attributes
    ----------
    max_error : float
        Largest ``|x_i - (com + R(q) scale r_i)|`` over all spheres, relative to the body size
        ``scale · bounding_radius``.
    max_radius_error : float
        Largest ``|a_i - scale · a_i^template|`` relative to the radius.
    max_quat_norm_error : float
        Largest ``| |q| - 1 |``.
    n_bad : int
        Bodies with an error above ``tol``.
    bad_ids : tuple of int
    tol : float
    """

    max_error: float
    max_radius_error: float
    max_quat_norm_error: float
    n_bad: int
    bad_ids: tuple
    tol: float

    @property
    def ok(self) -> bool:
        return self.n_bad == 0

    def summary(self) -> dict:
        return {"ok": self.ok, "max_error": self.max_error, "max_radius_error": self.max_radius_error,
                "max_quat_norm_error": self.max_quat_norm_error, "n_bad": self.n_bad,
                "bad_ids": list(self.bad_ids[:20]), "tol": self.tol}


# ----------------------------------------------------------------------------- helpers
def quaternion_matrix(q) -> np.ndarray:
    """Rotation matrices of unit quaternions ``(w, x, y, z)`` (body frame → world).

    Parameters
    ----------
    q : (..., 4) array_like
        Scalar-first quaternions, normalised first (a zero quaternion is an error).

    Returns
    -------
    (..., 3, 3) ndarray
    """
    q = np.asarray(q, dtype=float)
    if q.ndim == 0 or q.shape[-1] != 4:
        raise ValueError(f"quaternions need a last axis of length 4, got shape {q.shape}")
    flat = q.reshape(-1, 4)
    if len(flat) == 0:
        return np.empty(q.shape[:-1] + (3, 3))
    # scipy's quaternions are scalar-last (x, y, z, w)
    return Rotation.from_quat(flat[:, [1, 2, 3, 0]]).as_matrix().reshape(q.shape[:-1] + (3, 3))


def _wrap(points: np.ndarray, box: np.ndarray, periodic: np.ndarray) -> np.ndarray:
    out = np.array(points, dtype=float, copy=True)
    for a in (0, 1):
        if periodic[a]:
            out[:, a] -= np.floor(out[:, a] / box[a]) * box[a]
            out[:, a][out[:, a] >= box[a]] -= box[a]  # floor(x/L)*L can round up to x
    return out


def _images(points: np.ndarray, box: np.ndarray, periodic: np.ndarray, cut: float):
    """Wrapped points plus every periodic image within ``cut`` of the base.

    Returns ``(pos, src, shift)``: positions, index of the original point and the integer
    image multiples ``(kx, ky)``.
    """
    pos = points
    src = np.arange(len(points))
    shift = np.zeros((len(points), 2), dtype=np.int64)
    for a in (0, 1):
        if not periodic[a] or len(pos) == 0:
            continue
        L = float(box[a])
        n = int(math.ceil(cut / L))
        parts_p, parts_s, parts_k = [pos], [src], [shift]
        for k in range(-n, n + 1):
            if k == 0:
                continue
            x = pos[:, a] + k * L
            sel = (x >= -cut) & (x <= L + cut)
            if not np.any(sel):
                continue
            p = pos[sel].copy()
            p[:, a] = x[sel]
            kk = shift[sel].copy()
            kk[:, a] += k
            parts_p.append(p)
            parts_s.append(src[sel])
            parts_k.append(kk)
        pos = np.concatenate(parts_p)
        src = np.concatenate(parts_s)
        shift = np.concatenate(parts_k)
    return pos, src, shift


def _size_classes(r: np.ndarray) -> np.ndarray:
    """Radius class of every sphere: classes are factors of two in radius, so that a pair search
    between two classes needs a cutoff at most twice the largest pair's contact distance."""
    if len(r) == 0:
        return np.zeros(0, dtype=np.int64)
    return np.floor(np.log2(r / r.min())).astype(np.int64)


def _touching_pairs(query: np.ndarray, q_rad: np.ndarray, targets: np.ndarray, t_rad: np.ndarray, box, per,
                    slack: float, chunk: int = 50_000):
    """Every pair ``(i, j)`` of a query sphere and an image of a target sphere whose centres are
    at most ``slack · (q_rad[i] + t_rad[j])`` apart.

    Returns ``(i, ext, src)``: the query index of each pair, the image centre and the target
    index. Targets are wrapped points; images are taken across the periodic axes. The search
    runs per pair of radius classes with that pair's own cutoff: one cutoff set by the largest
    spheres would make every small sphere a neighbour of every other (at a 1:50 size ratio,
    10^5 small spheres gave all pairs and ran out of memory). Pairs come sorted by
    ``(i, src, image)`` whatever the class split.
    """
    empty = (np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros(0, dtype=np.int64))
    if len(query) == 0 or len(targets) == 0:
        return empty
    classes = _size_classes(np.concatenate([q_rad, t_rad]))  # one scale for both sets
    qc, tc = classes[:len(q_rad)], classes[len(q_rad):]
    q_max = {int(c): float(q_rad[qc == c].max()) for c in np.unique(qc)}
    out_i, out_p, out_s = [], [], []
    for b in np.unique(tc):
        sel_t = np.flatnonzero(tc == b)
        rb = float(t_rad[sel_t].max())
        cut_b = slack * (rb + max(q_max.values()))
        ext, src, _ = _images(targets[sel_t], box, per, cut_b)
        src = sel_t[src]
        tree = cKDTree(ext)
        for a, ra in q_max.items():
            sel_q = np.flatnonzero(qc == a)
            cut = slack * (ra + rb)
            for s0 in range(0, len(sel_q), chunk):
                rows = sel_q[s0:s0 + chunk]
                m = cKDTree(query[rows]).sparse_distance_matrix(tree, cut, output_type="ndarray")
                i, j = rows[m["i"]], m["j"].astype(np.int64)
                keep = m["v"] <= slack * (q_rad[i] + t_rad[src[j]])
                out_i.append(i[keep])
                out_p.append(ext[j[keep]])
                out_s.append(src[j[keep]])
    if not out_i:
        return empty
    i, pts, src = np.concatenate(out_i), np.concatenate(out_p), np.concatenate(out_s)
    order = np.lexsort((pts[:, 1], pts[:, 0], src, i))
    return i[order], pts[order], src[order]


def _unit(v):
    n = np.linalg.norm(v)
    return v / n, n


def _rot_displacement(x, origin, axis, theta):
    """Displacement of points ``x`` (..., 3) rotated by ``theta`` (broadcast) about ``axis``
    through ``origin``, evaluated without cancellation."""
    r = x - origin
    par = np.sum(r * axis, axis=-1, keepdims=True)
    perp = r - par * axis
    w = np.cross(axis, perp)
    half = np.sin(0.5 * theta)
    return (-2.0 * half * half) * perp + np.sin(theta) * w


# ------------------------------------------------------------------------- the checks
def check_rigidity(packing, tol: float = 1e-9) -> RigidityReport:
    """Check that every body is its template, rotated, scaled and translated.

    Parameters
    ----------
    packing : Packing
    tol : float
        Allowed error relative to the body size (``scale · bounding radius``) for positions
        and relative to the radius for radii.

    Returns
    -------
    RigidityReport
    """
    p = packing
    n = p.n_bodies
    if n == 0:
        return RigidityReport(0.0, 0.0, 0.0, 0, (), tol)
    tpl_pts = [np.asarray(t.centers, float) for t in p.templates]
    tpl_rad = [np.asarray(t.radii, float) for t in p.templates]
    counts = np.array([len(r) for r in tpl_rad])
    offs = np.concatenate([[0], np.cumsum(counts)])
    all_pts = np.concatenate(tpl_pts)
    all_rad = np.concatenate(tpl_rad)
    bt = np.asarray(p.body_template)
    m_body = counts[bt]
    order = np.argsort(p.sphere_body, kind="stable")
    body = np.asarray(p.sphere_body)[order]
    got_m = np.bincount(body, minlength=n)
    bad = np.zeros(n, dtype=bool)
    bad |= got_m != m_body
    # local index of each stored sphere within its body (spheres are stored in template order)
    start = np.concatenate([[0], np.cumsum(got_m)])[:-1]
    local = np.arange(len(body)) - start[body]
    ok_rows = local < m_body[body]
    t_idx = offs[bt[body]] + np.minimum(local, m_body[body] - 1)
    scale = np.asarray(p.body_scale)[body]
    rot = quaternion_matrix(p.body_quat)
    expected = np.asarray(p.body_com)[body] + scale[:, None] * np.einsum("kij,kj->ki", rot[body], all_pts[t_idx])
    got = np.asarray(p.sphere_centers)[order]
    size = np.array([t.bounding_radius for t in p.templates])[bt[body]] * scale
    err = np.linalg.norm(got - expected, axis=1) / np.maximum(size, np.finfo(float).tiny)
    rerr = np.abs(np.asarray(p.sphere_radii)[order] - scale * all_rad[t_idx]) / (scale * all_rad[t_idx])
    err[~ok_rows] = np.inf
    bad_sph = ~(err <= tol) | ~(rerr <= tol)
    bad |= np.bincount(body[bad_sph], minlength=n) > 0
    qn = np.abs(np.linalg.norm(p.body_quat, axis=1) - 1.0)
    bad |= ~(qn <= tol)
    ids = tuple(int(i) for i in np.flatnonzero(bad))
    return RigidityReport(float(np.max(err)), float(np.max(rerr)), float(np.max(qn)), len(ids), ids, tol)


def top_slab(packing, n_bodies: int):
    """The last ``n_bodies`` bodies of a bed, as a packing of their own that :func:`check_packing`
    checks exactly as in the whole bed: every sphere of an earlier body that can touch them
    becomes a fixed boundary sphere (its top ``z + r`` at or above the slab's lowest sphere
    bottom, so nothing a slab body touches is left out) and their recorded contacts are
    re-indexed accordingly. For beds too tall to check whole (10^7 spheres): the top is where the
    largest coordinates, hence the largest round-off, are.

    Parameters
    ----------
    packing : Packing
    n_bodies : int
        Number of bodies at the end of the deposition order, ``1 <= n_bodies <= N``.

    Returns
    -------
    Packing
        Body ids ``0 .. n_bodies-1`` are bodies ``N - n_bodies ..`` of ``packing``
        (``meta["slab_first_body"]``); the original fixed spheres come first among the fixed ones.
    """
    from .packing import CONTACT_FIXED, CONTACT_SPHERE, Packing

    p = packing
    N = p.n_bodies
    if not 1 <= int(n_bodies) <= N:
        raise ValueError(f"n_bodies must be between 1 and the bed's {N} bodies, got {n_bodies}")
    k0 = N - int(n_bodies)
    body = np.asarray(p.sphere_body)
    first = int(np.searchsorted(body, k0))  # spheres are stored body by body
    X, R = np.asarray(p.sphere_centers), np.asarray(p.sphere_radii)
    bottom = float(np.min(X[first:, 2] - R[first:]))
    below = np.flatnonzero(X[:first, 2] + R[:first] >= bottom - 1e-9 * max(1.0, abs(bottom)))
    nf0 = len(p.fixed_radii)
    fixed_c = np.concatenate([np.asarray(p.fixed_centers).reshape(-1, 3), X[below]])
    fixed_r = np.concatenate([np.asarray(p.fixed_radii), R[below]])
    as_fixed = np.full(first, -1, dtype=np.int64)
    as_fixed[below] = nf0 + np.arange(len(below))
    co = np.asarray(p.contact_offset)
    c0 = int(co[k0])
    kind = np.array(p.contact_kind[c0:], dtype=np.int64)
    index = np.array(p.contact_index[c0:], dtype=np.int64)
    sph = np.asarray(p.contact_sphere[c0:]) - first
    earlier = (kind == CONTACT_SPHERE) & (index < first)
    if np.any(as_fixed[index[earlier]] < 0):
        raise ValueError("a recorded contact of the slab refers to a sphere below its bottom")
    index[earlier] = as_fixed[index[earlier]]
    kind[earlier] = CONTACT_FIXED
    index[kind == CONTACT_SPHERE] -= first
    meta = dict(p.meta)
    meta["slab_first_body"] = k0
    meta["guard_frozen_bodies"] = [int(b) - k0 for b in p.meta.get("guard_frozen_bodies", ()) if int(b) >= k0]
    return Packing(X[first:], R[first:], body[first:] - k0, p.body_template[k0:], p.body_com[k0:], p.body_quat[k0:],
                   p.box, p.periodic, p.templates, body_scale=p.body_scale[k0:], walls=p.walls,
                   fixed_centers=fixed_c, fixed_radii=fixed_r, contact_offset=co[k0:] - c0, contact_sphere=sph,
                   contact_kind=kind, contact_index=index, engine=p.engine, meta=meta)


def check_packing(packing, *, overlap_bound: float = 2e-8, contact_tol: float | None = None,
                  trial: float = 1e-5) -> VerifyReport:
    """Independently check overlaps and the stability of every body of a packing.

    Parameters
    ----------
    packing : Packing
        A finished bed (any engine; the stability test is meaningful for SDBD beds).
    overlap_bound : float
        Allowed overlap relative to the smaller radius of the pair (the model's bound: 2e-8).
    contact_tol : float, optional
        A body sphere of radius ``a`` touches an obstacle when the gap is ``<= contact_tol · a``.
        Default: the engine's own touch tolerance from ``meta["scene"]["tolerances"]["touch"]``
        (1e-9), else 1e-7. The candidate motions of the model are defined by the contacts, so
        a looser tolerance than the engine's admits pivots the engine rightly did not have
        (seen: rods frozen on three pivots with a fourth sphere 1.6e-9 away; the rotation about
        that near pivot is then "allowed" for the checker only).
    trial : float
        Trial displacement of the fastest body point, relative to the body's bounding radius;
        every motion is also tried with ``trial / 10``.

    Returns
    -------
    VerifyReport

    Notes
    -----
    See the module docstring for the exact rules. The cost is a kd-tree pair search per pair of radius
    classes (factors of two) plus a small vectorised test per body (all its candidate motions × contacts × two steps at once).
    """
    if contact_tol is None:
        try:
            contact_tol = float(packing.meta["scene"]["tolerances"]["touch"])
        except (AttributeError, KeyError, TypeError):
            contact_tol = 1e-7
    if not (overlap_bound > 0 and contact_tol > 0 and trial > 0):
        raise ValueError("overlap_bound, contact_tol and trial must be positive")
    p = packing
    box = np.asarray(p.box, float)
    per = np.asarray(p.periodic, bool)
    X = np.asarray(p.sphere_centers, float)
    R = np.asarray(p.sphere_radii, float)
    B = np.asarray(p.sphere_body, np.int64)
    F = np.asarray(p.fixed_centers, float).reshape(-1, 3)
    FR = np.asarray(p.fixed_radii, float).reshape(-1)
    W = np.asarray(p.walls, float).reshape(-1, 4)
    M, NF, NW, N = len(X), len(F), len(W), p.n_bodies
    meta_scene = (p.meta or {}).get("scene", {}) if isinstance(p.meta, dict) else {}
    sticky = bool(meta_scene.get("sticky_floor", False))
    settings = {"contact_tol": contact_tol, "trial": trial, "eta": ETA, "sticky_floor": sticky}
    if M and not (np.all(np.isfinite(X)) and np.all(np.isfinite(R))):
        raise ValueError("packing contains non-finite sphere centres or radii")

    # ---------------------------------------------------------------- pair search
    Y = _wrap(X, box, per)
    YF = _wrap(F, box, per) if NF else F
    rmax = float(R.max()) if M else 0.0
    rmax_f = float(FR.max()) if NF else 0.0
    slack = 1.0 + max(contact_tol, 0.0) + 1e-9
    # body-body: query every body sphere against all images of body spheres
    qi, e_bb, sj = _touching_pairs(Y, R, Y, R, box, per, slack)
    keep = B[sj] < B[qi]  # each pair of different bodies once: the later body is the mover
    qi, e_bb, sj = qi[keep], e_bb[keep], sj[keep]
    d_bb = e_bb - Y[qi]
    gap_bb = np.linalg.norm(d_bb, axis=1) - R[qi] - R[sj]
    q_bb = X[qi] + d_bb  # obstacle centre in the mover's (unwrapped) frame
    key_bb = _sphere_key(sj, q_bb - Y[sj], box, per)
    # body-fixed
    if NF and M:
        fi, e_bf, sf = _touching_pairs(Y, R, YF, FR, box, per, slack)
        d_bf = e_bf - Y[fi]
        gap_bf = np.linalg.norm(d_bf, axis=1) - R[fi] - FR[sf]
        q_bf = X[fi] + d_bf
        key_bf = _sphere_key(M + sf, q_bf - YF[sf], box, per)
    else:
        fi = sf = np.zeros(0, dtype=np.int64)
        gap_bf = np.zeros(0)
        q_bf = np.zeros((0, 3))
        key_bf = np.zeros(0, dtype=np.int64)
    # walls
    if NW and M:
        gap_w = X @ W[:, :3].T - W[:, 3][None, :] - R[:, None]
    else:
        gap_w = np.zeros((M, NW))

    # ---------------------------------------------------------------- overlaps
    rel_bb = -gap_bb / np.minimum(R[qi], R[sj]) if len(qi) else np.zeros(0)
    rel_bf = -gap_bf / np.minimum(R[fi], FR[sf]) if len(fi) else np.zeros(0)
    rel_w = -gap_w / R[:, None] if gap_w.size else np.zeros((M, 0))
    n_over = int(np.sum(rel_bb > overlap_bound) + np.sum(rel_bf > overlap_bound) + np.sum(rel_w > overlap_bound))
    worst, max_over = (-1, -1, -1), 0.0
    if len(rel_bb) and rel_bb.max() > max_over:
        k = int(np.argmax(rel_bb))
        max_over, worst = float(rel_bb[k]), (int(qi[k]), 0, int(sj[k]))
    if len(rel_bf) and rel_bf.max() > max_over:
        k = int(np.argmax(rel_bf))
        max_over, worst = float(rel_bf[k]), (int(fi[k]), 1, int(sf[k]))
    if rel_w.size and rel_w.max() > max_over:
        k, w = np.unravel_index(int(np.argmax(rel_w)), rel_w.shape)
        max_over, worst = float(rel_w[k, w]), (int(k), 2, int(w))

    # ---------------------------------------------------------------- recorded contacts
    n_bad_rec = _check_recorded(p, X, R, B, Y, YF, FR, W, box, per, contact_tol, overlap_bound)
    n_dup_rec = _duplicate_recorded(p, box, per, max(rmax, rmax_f))

    # ---------------------------------------------------------------- contacts per body
    c_bb = gap_bb <= contact_tol * R[qi]
    c_bf = gap_bf <= contact_tol * R[fi] if len(fi) else np.zeros(0, dtype=bool)
    wi, ww = np.nonzero(gap_w <= contact_tol * R[:, None]) if gap_w.size else (np.zeros(0, int), np.zeros(0, int))
    n_w = len(wi)
    c_sph = np.concatenate([qi[c_bb], fi[c_bf], wi]).astype(np.int64)
    c_q = np.concatenate([q_bb[c_bb], q_bf[c_bf], np.zeros((n_w, 3))])
    c_key = np.concatenate([key_bb[c_bb], key_bf[c_bf], -1 - ww.astype(np.int64)])
    c_wall = np.concatenate([np.full(int(c_bb.sum()) + int(c_bf.sum()), -1, dtype=np.int64), ww.astype(np.int64)])
    c_body = B[c_sph]
    com = np.asarray(p.body_com, float)
    # bounding radius of every body about its centre of mass
    Lb = np.zeros(N)
    if M:
        np.maximum.at(Lb, B, np.linalg.norm(X - com[B], axis=1) + R)
    floor_walls = np.array([w for w in range(NW) if tuple(W[w]) == (0.0, 0.0, 1.0, 0.0)], dtype=np.int64)
    st = _stability(N, com, Lb, c_body, c_sph, c_q, c_key, c_wall, X, R, W, trial,
                    floor_walls if sticky else None, M, B)
    unstable = st["unstable"]
    motions = tuple(f"body {k}: {d}" for k, d in zip(unstable, st["desc"]))
    hist = {int(k): int(v) for k, v in zip(*np.unique(st["n_piv"], return_counts=True))}
    few = np.flatnonzero(~st["has_wall"] & (st["n_sph_piv"] < 3))
    n_walls_only = int(np.sum(st["n_sph_piv"] == 0))
    unstable, marginal, n_sticky, n_degenerate = (st["unstable"], st["marginal"], st["n_sticky"],
                                                  st["n_degenerate"])
    few = tuple(int(k) for k in few)

    return VerifyReport(
        n_bodies=N, n_spheres=M, max_overlap=max_over, worst_overlap=worst, n_overlaps=n_over,
        overlap_bound=overlap_bound, n_contacts=int(len(c_sph)), n_unstable=len(unstable),
        unstable_ids=tuple(unstable), unstable_motions=motions, n_marginal=len(marginal),
        marginal_ids=tuple(marginal), n_few_supports=len(few), few_support_ids=tuple(few),
        n_walls_only=n_walls_only, n_sticky=n_sticky, n_degenerate=n_degenerate,
        n_bad_recorded=n_bad_rec, n_duplicate_recorded=n_dup_rec,
        n_unstable_flagged=len(set(unstable) & set(packing.meta.get("guard_frozen_bodies", ()))),
        pivot_histogram=hist,
        settings={"overlap_bound": overlap_bound, **settings})


_KEY_SPAN = 2001  # image multiples -1000..1000 per axis


def _sphere_key(src: np.ndarray, shift_vec: np.ndarray, box, per) -> np.ndarray:
    """A unique integer per obstacle sphere image (>= 0; walls get negative keys)."""
    kx = np.zeros(len(src), dtype=np.int64)
    ky = np.zeros(len(src), dtype=np.int64)
    if per[0]:
        kx = np.rint(shift_vec[:, 0] / box[0]).astype(np.int64)
    if per[1]:
        ky = np.rint(shift_vec[:, 1] / box[1]).astype(np.int64)
    half = _KEY_SPAN // 2
    return (src.astype(np.int64) * _KEY_SPAN + (kx + half)) * _KEY_SPAN + (ky + half)


def _duplicate_recorded(p, box, per, rmax) -> int:
    """Recorded contacts repeating an earlier entry of the same body."""
    if len(p.contact_kind) == 0:
        return 0
    for a in (0, 1):
        if per[a] and box[a] < 4.0 * rmax:
            return 0  # two images of one sphere may both touch: entries are not unique
    body = np.repeat(np.arange(p.n_bodies), np.diff(np.asarray(p.contact_offset)))
    rows = np.column_stack([body, np.asarray(p.contact_sphere), np.asarray(p.contact_kind),
                            np.asarray(p.contact_index)])
    return int(len(rows) - len(np.unique(rows, axis=0)))


def _check_recorded(p, X, R, B, Y, YF, FR, W, box, per, contact_tol, overlap_bound) -> int:
    """Number of engine-recorded support contacts that do not touch (gaps measured by this module)."""
    kind = np.asarray(p.contact_kind)
    if len(kind) == 0:
        return 0
    sph = np.asarray(p.contact_sphere)
    idx = np.asarray(p.contact_index)
    gap = np.full(len(kind), np.inf)
    for kd, pos, rad in ((0, Y, R), (1, YF, FR)):
        sel = kind == kd
        if not np.any(sel):
            continue
        j = idx[sel]
        if np.any(j < 0) or np.any(j >= len(pos)):
            continue
        d = pos[j] - Y[sph[sel]]
        for a in (0, 1):
            if per[a]:
                d[:, a] -= box[a] * np.rint(d[:, a] / box[a])
        gap[sel] = np.linalg.norm(d, axis=1) - R[sph[sel]] - rad[j]
        if kd == 0:
            gap[sel] = np.where(B[j] < B[sph[sel]], gap[sel], np.inf)  # support from an earlier body
    sel = kind == 2
    if np.any(sel) and len(W):
        j = idx[sel]
        okj = (j >= 0) & (j < len(W))
        g = np.full(len(j), np.inf)
        g[okj] = np.einsum("ij,ij->i", X[sph[sel][okj]], W[j[okj], :3]) - W[j[okj], 3] - R[sph[sel][okj]]
        gap[sel] = g
    a = R[sph]
    bad = ~((gap <= contact_tol * a) & (gap >= -overlap_bound * a))
    return int(np.sum(bad))


_KINDS = ("free fall", "swing about", "rotation about the line", "rotation about the wall normal through",
          "slide on", "slide along")


def _expand(counts):
    """For CSR ``counts``: the row of each element and its position within the row."""
    counts = np.asarray(counts, dtype=np.int64)
    row = np.repeat(np.arange(len(counts)), counts)
    start = np.concatenate([[0], np.cumsum(counts)])[:-1]
    return row, np.arange(int(counts.sum())) - start[row]


def _stability(N, com, Lb, c_body, c_sph, c_q, c_key, c_wall, X, R, W, trial, floor_walls, M, B):
    """Vectorised finite-trial stability test of every body (see the module docstring)."""
    s_order = np.argsort(B, kind="stable")
    s_off = np.searchsorted(B[s_order], np.arange(N + 1))
    ez = np.array([0.0, 0.0, 1.0])
    order = np.lexsort((c_key, c_body))
    c_body, c_sph, c_q, c_key, c_wall = (a[order] for a in (c_body, c_sph, c_q, c_key, c_wall))
    nk = len(c_body)
    new = np.ones(nk, dtype=bool)
    if nk:
        new[1:] = (c_body[1:] != c_body[:-1]) | (c_key[1:] != c_key[:-1])
    grp = np.cumsum(new) - 1
    g_first = np.flatnonzero(new)
    g_body, g_key = c_body[g_first], c_key[g_first]
    g_is_wall = g_key < 0
    g_pos = c_q[g_first]
    g_m = np.zeros((len(g_first), 3))
    if np.any(g_is_wall):
        g_m[g_is_wall] = W[c_wall[g_first][g_is_wall], :3]
    n_piv = np.bincount(g_body, minlength=N)
    n_sph_piv = np.bincount(g_body[~g_is_wall], minlength=N)
    sticky = np.zeros(N, dtype=bool)
    if floor_walls is not None and len(floor_walls):
        sticky[c_body[np.isin(c_wall, floor_walls)]] = True
    active = ~sticky
    g_off = np.searchsorted(g_body, np.arange(N + 1))
    c_off = np.searchsorted(c_body, np.arange(N + 1))

    # ------------------------------------------------------------ candidate motions
    cb, crot, cu, cO, ck1, ck2, ckind = [], [], [], [], [], [], []

    def add(body, rot, u, O, k1, k2, kind):
        n = len(body)
        cb.append(np.asarray(body, dtype=np.int64))
        crot.append(np.full(n, rot))
        cu.append(np.asarray(u, dtype=float).reshape(n, 3))
        cO.append(np.asarray(O, dtype=float).reshape(n, 3))
        ck1.append(np.broadcast_to(np.asarray(k1, dtype=np.int64), (n,)))
        ck2.append(np.broadcast_to(np.asarray(k2, dtype=np.int64), (n,)))
        ckind.append(np.full(n, kind))

    bodies = np.flatnonzero(active)
    add(bodies, False, np.tile(-ez, (len(bodies), 1)), com[bodies], -1, -1, 0)
    g_act = active[g_body]
    # one sphere pivot: swing about e_z × (c - s); degenerate: several horizontal axes
    gs = np.flatnonzero(g_act & ~g_is_wall)
    cs = com[g_body[gs]] - g_pos[gs]
    u = np.column_stack([-cs[:, 1], cs[:, 0], np.zeros(len(gs))])
    un = np.linalg.norm(u, axis=1)
    deg = un <= DEGENERATE_AXIS * np.linalg.norm(cs, axis=1)
    ok = ~deg
    for sg in (1.0, -1.0):
        add(g_body[gs[ok]], True, sg * u[ok] / un[ok, None], g_pos[gs[ok]], gs[ok], -1, 1)
    n_degenerate = int(np.sum(deg))
    for t in range(N_DEGENERATE_AXES):
        ang = 2.0 * math.pi * t / N_DEGENERATE_AXES
        gd = gs[deg]
        add(g_body[gd], True, np.tile([math.cos(ang), math.sin(ang), 0.0], (len(gd), 1)), g_pos[gd], gd, -1, 1)
    # one wall: slide down inside the wall plane
    gw = np.flatnonzero(g_act & g_is_wall)
    m = g_m[gw]
    d = -(ez[None, :] - m[:, 2:3] * m)
    dn = np.linalg.norm(d, axis=1)
    ok = dn > 1e-12
    add(g_body[gw[ok]], False, d[ok] / np.where(ok, dn, 1.0)[ok, None], com[g_body[gw[ok]]], gw[ok], -1, 4)
    # two pivots of the same body
    cnt = n_piv[g_body] - (np.arange(len(g_body)) - g_off[g_body]) - 1
    row, pos = _expand(np.where(g_act, cnt, 0))
    g1 = row
    g2 = row + 1 + pos
    w1, w2 = g_is_wall[g1], g_is_wall[g2]
    ss = ~w1 & ~w2
    ax = g_pos[g2[ss]] - g_pos[g1[ss]]
    an = np.linalg.norm(ax, axis=1)
    ok = an > 0
    for sg in (1.0, -1.0):
        add(g_body[g1[ss][ok]], True, sg * ax[ok] / an[ok, None], g_pos[g1[ss][ok]], g1[ss][ok], g2[ss][ok], 2)
    ww = w1 & w2
    d = np.cross(g_m[g1[ww]], g_m[g2[ww]])
    dn = np.linalg.norm(d, axis=1)
    ok = dn > 1e-12
    for sg in (1.0, -1.0):
        add(g_body[g1[ww][ok]], False, sg * d[ok] / dn[ok, None], com[g_body[g1[ww][ok]]], g1[ww][ok], g2[ww][ok], 5)
    mx = w1 ^ w2
    gsph = np.where(w1[mx], g2[mx], g1[mx])
    gwal = np.where(w1[mx], g1[mx], g2[mx])
    for sg in (1.0, -1.0):
        add(g_body[gsph], True, sg * g_m[gwal], g_pos[gsph], g1[mx], g2[mx], 3)

    cb, crot, cu, cO = np.concatenate(cb), np.concatenate(crot), np.concatenate(cu), np.concatenate(cO)
    ck1, ck2, ckind = np.concatenate(ck1), np.concatenate(ck2), np.concatenate(ckind)
    nc = len(cb)
    c = com[cb]
    L = Lb[cb]
    # speed normalisation of a rotation (the model's): the largest distance of c or of a body
    # sphere surface from the pivot point, max(|c - O|, max_i |p_i - O| + a_i)
    reach = np.where(crot, np.linalg.norm(c - cO, axis=1), 1.0)
    rot_idx = np.flatnonzero(crot)
    if len(rot_idx):
        b_of = cb[rot_idx]
        row, pos = _expand(s_off[b_of + 1] - s_off[b_of])
        sph = s_order[s_off[b_of][row] + pos]
        far = np.linalg.norm(X[sph] - cO[rot_idx][row], axis=1) + R[sph]
        rmax = np.zeros(len(rot_idx))
        np.maximum.at(rmax, row, far)
        reach[rot_idx] = np.maximum(reach[rot_idx], rmax)

    # ------------------------------------------------------------ candidate × contact pairs
    pc, pos = _expand(c_off[cb + 1] - c_off[cb])
    pk = c_off[cb][pc] + pos
    free = (grp[pk] != ck1[pc]) & (grp[pk] != ck2[pc])
    pc, pk = pc[free], pk[free]
    p_sph = X[c_sph[pk]]
    is_w = c_wall[pk] >= 0
    dvec = p_sph - c_q[pk]
    dlen = np.linalg.norm(dvec, axis=1)
    mvec = np.where(is_w[:, None], W[np.maximum(c_wall[pk], 0), :3], 0.0) if len(W) else np.zeros_like(dvec)

    def changes(step):
        """Change of c_z and of every (candidate, free contact) gap after ``step · L``."""
        s = step * L
        theta = np.where(crot, s / reach, 0.0)
        dc = np.where(crot[:, None], _rot_displacement(c, cO, cu, theta[:, None]), s[:, None] * cu)
        dp = np.where(crot[pc, None], _rot_displacement(p_sph, cO[pc], cu[pc], theta[pc, None]),
                      s[pc, None] * cu[pc])
        num = 2.0 * np.einsum("ij,ij->i", dvec, dp) + np.einsum("ij,ij->i", dp, dp)
        dg_s = num / (np.linalg.norm(dvec + dp, axis=1) + dlen)
        dg = np.where(is_w, np.einsum("ij,ij->i", mvec, dp), dg_s)
        return s, dc, dg

    # first-order probe: a step so small (1e-10 L) that second-order terms (~1e-20 L) are far
    # below the rate tolerance: the model's first-order verdicts, by finite differences
    s0, dc0, dg0 = changes(FIRST_ORDER_STEP)
    rc = dc0[:, 2] / s0  # rate of c_z per unit displacement of the fastest point
    rg = dg0 / s0[pc]
    c_first = np.where(rc < -ETA, 1, np.where(rc > ETA, -1, 0))  # +1 descends, -1 rises
    g_close = rg < -ETA  # closes to first order: blocks
    g_neutral = np.abs(rg) <= ETA
    blocked = np.bincount(pc[g_close], minlength=nc) > 0
    works, steep = [], dc0[:, 2] / np.maximum(np.linalg.norm(dc0, axis=1), 1e-300)
    for step in (trial, trial / 10.0):
        s, dc, dg = changes(step)
        # neutral to first order: the finite trial decides (second order and beyond)
        ok_c = np.where(c_first == 0, dc[:, 2] < -ETA * s, c_first > 0)
        closes = g_neutral & (dg < -ETA * s[pc])
        works.append(ok_c & ~blocked & (np.bincount(pc[closes], minlength=nc) == 0))
    allowed = works[0] & works[1]
    marg = works[0] ^ works[1]
    unstable_b = np.bincount(cb[allowed], minlength=N) > 0
    marginal_b = (np.bincount(cb[marg], minlength=N) > 0) & ~unstable_b
    unstable = np.flatnonzero(unstable_b)
    desc = []
    for k in unstable:
        idx = np.flatnonzero(allowed & (cb == k))
        j = idx[np.argmin(steep[idx])]
        what = _KINDS[ckind[j]]
        piv = [_label(g_key[g], M, B) for g in (ck1[j], ck2[j]) if g >= 0]
        desc.append(f"{what} {' and '.join(piv)}".strip() + f" is allowed (steepness {steep[j]:.3g})")
    return {"unstable": tuple(int(k) for k in unstable), "desc": desc,
            "marginal": tuple(int(k) for k in np.flatnonzero(marginal_b)),
            "n_piv": n_piv, "n_sph_piv": n_sph_piv, "has_wall": n_piv > n_sph_piv,
            "n_sticky": int(sticky.sum()), "n_degenerate": n_degenerate}


def _label(key, M, B) -> str:
    key = int(key)
    if key < 0:
        return f"wall {-1 - key}"
    half = _KEY_SPAN // 2
    ky = key % _KEY_SPAN - half
    kx = (key // _KEY_SPAN) % _KEY_SPAN - half
    src = key // (_KEY_SPAN * _KEY_SPAN)
    img = f" (image {kx:+d},{ky:+d})" if kx or ky else ""
    if src < M:
        return f"sphere {src} of body {int(B[src])}{img}"
    return f"fixed sphere {src - M}{img}"
