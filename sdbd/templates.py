"""Rigid multisphere templates: geometry and mass properties of a union of spheres.

A :class:`Template` is a rigid aggregate of ``m >= 1`` spheres given in a body frame.  On
construction it is validated and *re-centred* so that the centre of mass of the **union** of its
spheres (uniform density) is the origin.  Union volume, centre of mass and inertia tensor are
computed once:

* exactly when no point lies in three or more spheres.  The union is then the sum of the balls
  minus the sum of the pairwise intersections (lenses), and every lens is the sum of two
  spherical caps whose volume, first and second moments are known in closed form.  The check is
  conservative: as soon as three spheres overlap pairwise, the numerical path is taken, even if
  their triple intersection happens to be empty.
* otherwise by a randomised quasi-Monte-Carlo estimate (scrambled Sobol points, mapped uniformly
  into each ball and weighted by the reciprocal of the number of balls that contain them).  The
  estimate is repeated over a few independent scrambles; the mean is used and one standard
  error is reported in :attr:`Template.volume_error` and :attr:`Template.com_error`.

Built-in shapes (:func:`sphere`, :func:`rod`, :func:`spiky`, :func:`cube`, :func:`tetrapod`,
:func:`agglomerate`) and the spec parser :func:`parse_shape` live here too.

All lengths are in scene units (default sphere diameter 1).  Mass properties are per unit
density: "mass" is volume, inertia has units of length**5.
"""

from __future__ import annotations

import csv as _csv
import math
import re
from pathlib import Path
from typing import Any, Mapping

import numpy as np

__all__ = [
    "Template",
    "sphere",
    "rod",
    "spiky",
    "cube",
    "tetrapod",
    "agglomerate",
    "parse_shape",
    "KNOWN_SHAPES",
]

#: Default number of quasi-Monte-Carlo points per scramble (summed over the sampled balls).
DEFAULT_QMC_SAMPLES = 1 << 17
#: Number of independent scrambles used to estimate the standard error.
DEFAULT_QMC_REPLICATES = 8
#: Fewest points per sampled ball and per scramble.
_MIN_POINTS_PER_BALL = 256
#: Relative gap below which two spheres count as overlapping: ``d < (a + b) (1 - tol)``.
#: Pairs closer than touching by less than this (round-off of a touching construction) have
#: lens volumes of order ``tol**2 a**3`` and are ignored.
_OVERLAP_RTOL = 1e-12

_FOUR_PI_3 = 4.0 * math.pi / 3.0
_FOUR_PI_15 = 4.0 * math.pi / 15.0

# Everything that feeds the engine (geometry, centre of mass, inertia) is computed with
# elementwise products and numpy sums in a fixed order, never with ``@``/``dot``/``einsum``/
# ``linalg``: BLAS kernels round differently on different CPUs, and one ULP in a centre of
# mass changes the body frame and then the whole bed.


def _norm3(v) -> float:
    """Euclidean length of a 3-vector, independent of BLAS."""
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    return math.sqrt(x * x + y * y + z * z)


def _rotate(points: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """``points @ rotation.T`` for ``points`` (n, 3) and a (3, 3) matrix, independent of BLAS."""
    p0, p1, p2 = points[:, 0], points[:, 1], points[:, 2]
    return np.column_stack(
        [p0 * rotation[k, 0] + p1 * rotation[k, 1] + p2 * rotation[k, 2] for k in range(3)]
    )


# --------------------------------------------------------------------------------------------
# closed-form moments: balls, caps and lenses
# --------------------------------------------------------------------------------------------
#
# A moment set is (M0, M1, S): M0 = ∫ dV, M1 = ∫ r dV (3,), S = ∫ r r^T dV (3, 3), all taken
# with respect to one fixed reference point.


def _cap_moments(radius: float, height: float) -> tuple[float, float, float, float]:
    """Moments of a spherical cap in its sphere's frame.

    The cap is ``{x : |x| <= R, x . e >= t}`` with ``t = R - h``, for a unit axis ``e``.

    Parameters
    ----------
    radius : float
        Sphere radius ``R`` (length).
    height : float
        Cap height ``h`` in ``[0, 2R]`` (length); ``h = 2R`` is the whole ball.

    Returns
    -------
    volume : float
        ``∫ dV = π h² (3R - h) / 3`` (length³).
    first : float
        ``∫ x·e dV = π (R² - t²)² / 4 = π h² (2R - h)² / 4`` (length⁴), measured from the
        sphere centre.
    axial : float
        ``∫ (x·e)² dV = π (2R⁵/15 - R² t³/3 + t⁵/5)`` (length⁵).
    transverse : float
        ``∫ (x·f)² dV`` for any unit ``f ⊥ e``
        ``= π/4 (8R⁵/15 - R⁴ t + 2R² t³/3 - t⁵/5)`` (length⁵).

    Notes
    -------
    With the cross-section radius ``ρ(x)² = R² - x²`` at axial position ``x`` the three
    integrals are ``∫_t^R π ρ² x^k dx`` (k = 0, 1, 2) and, for the transverse moment, the
    disc's polar second moment ``∫ y² dA = π ρ⁴ / 4`` integrated over ``x``.
    """
    R = float(radius)
    h = float(height)
    t = R - h
    volume = math.pi * h * h * (3.0 * R - h) / 3.0
    first = 0.25 * math.pi * (h * (2.0 * R - h)) ** 2
    R2 = R * R
    t3 = t * t * t
    t5 = t3 * t * t
    axial = math.pi * (2.0 * R2 * R2 * R / 15.0 - R2 * t3 / 3.0 + t5 / 5.0)
    transverse = 0.25 * math.pi * (
        8.0 * R2 * R2 * R / 15.0 - R2 * R2 * t + 2.0 * R2 * t3 / 3.0 - t5 / 5.0
    )
    return volume, first, axial, transverse


def _ball_moments(center: np.ndarray, radius: float):
    """Moment set ``(M0, M1, S)`` of a ball of ``radius`` at ``center`` (relative to the
    reference point)."""
    c = np.asarray(center, dtype=float)
    v = _FOUR_PI_3 * radius**3
    return v, v * c, v * np.outer(c, c) + _FOUR_PI_15 * radius**5 * np.eye(3)


def _cap_global(center: np.ndarray, axis: np.ndarray, radius: float, height: float):
    """Moment set of a cap of the ball ``(center, radius)`` around the unit ``axis``."""
    v, m1, saa, stt = _cap_moments(radius, height)
    c = np.asarray(center, dtype=float)
    e = np.asarray(axis, dtype=float)
    ee = np.outer(e, e)
    M1 = v * c + m1 * e
    S = (
        v * np.outer(c, c)
        + m1 * (np.outer(c, e) + np.outer(e, c))
        + saa * ee
        + stt * (np.eye(3) - ee)
    )
    return v, M1, S


def _lens_moments(ci: np.ndarray, a: float, cj: np.ndarray, b: float):
    """Moment set of the intersection of two balls (possibly empty or one inside the other)."""
    ci = np.asarray(ci, dtype=float)
    cj = np.asarray(cj, dtype=float)
    delta = cj - ci
    d = _norm3(delta)
    if d >= a + b:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    if d <= abs(a - b):
        return _ball_moments(ci, a) if a <= b else _ball_moments(cj, b)
    e = delta / d
    x0 = (d * d + a * a - b * b) / (2.0 * d)  # intersection plane, measured from ci along e
    va, m1a, sa = _cap_global(ci, e, a, a - x0)
    vb, m1b, sb = _cap_global(cj, -e, b, b - (d - x0))
    return va + vb, m1a + m1b, sa + sb


def _lens_volume(a: float, b: float, d: float) -> float:
    """Volume of the intersection of two balls of radii ``a``, ``b`` at centre distance ``d``."""
    if d >= a + b:
        return 0.0
    if d <= abs(a - b):
        return _FOUR_PI_3 * min(a, b) ** 3
    x0 = (d * d + a * a - b * b) / (2.0 * d)
    return _cap_moments(a, a - x0)[0] + _cap_moments(b, b - (d - x0))[0]


def _mass_properties_from_moments(M0: float, M1: np.ndarray, S: np.ndarray):
    """Centre of mass and inertia about it (per unit density) from a moment set."""
    g = M1 / M0
    Sc = S - M0 * np.outer(g, g)
    inertia = np.trace(Sc) * np.eye(3) - Sc
    inertia = 0.5 * (inertia + inertia.T)
    return g, inertia


# --------------------------------------------------------------------------------------------
# overlap graph
# --------------------------------------------------------------------------------------------


def _overlap_pairs(centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """All pairs ``(i, j)``, ``i < j``, of overlapping spheres, shape ``(P, 2)``."""
    m = len(radii)
    if m < 2:
        return np.zeros((0, 2), dtype=np.int64)
    from scipy.spatial import cKDTree

    tree = cKDTree(centers)
    cand = tree.query_pairs(r=2.0 * float(radii.max()), output_type="ndarray")
    if len(cand) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    cand = np.asarray(cand, dtype=np.int64)
    d = np.linalg.norm(centers[cand[:, 0]] - centers[cand[:, 1]], axis=1)
    keep = d < (radii[cand[:, 0]] + radii[cand[:, 1]]) * (1.0 - _OVERLAP_RTOL)
    pairs = np.sort(cand[keep], axis=1)
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return pairs[order]


def _neighbours(m: int, pairs: np.ndarray) -> list[np.ndarray]:
    nb: list[list[int]] = [[] for _ in range(m)]
    for i, j in pairs:
        nb[int(i)].append(int(j))
        nb[int(j)].append(int(i))
    return [np.asarray(sorted(x), dtype=np.int64) for x in nb]


def _has_pairwise_triple(neighbours: list[np.ndarray], pairs: np.ndarray) -> bool:
    """True if some three spheres overlap pairwise (conservative test for a triple point)."""
    sets = [set(n.tolist()) for n in neighbours]
    for i, j in pairs:
        a, b = sets[int(i)], sets[int(j)]
        if len(a) > len(b):
            a, b = b, a
        if any(k in b for k in a):
            return True
    return False


# --------------------------------------------------------------------------------------------
# quasi-Monte-Carlo path
# --------------------------------------------------------------------------------------------


def _sobol_unit(n_log2: int, rng: np.random.Generator) -> np.ndarray:
    """``2**n_log2`` scrambled Sobol points in ``[0, 1)^3``."""
    from scipy.stats import qmc

    seed = int(rng.integers(0, 2**63 - 1))
    try:
        sampler = qmc.Sobol(d=3, scramble=True, rng=np.random.default_rng(seed))
    except TypeError:  # scipy < 1.15
        sampler = qmc.Sobol(d=3, scramble=True, seed=np.random.default_rng(seed))
    return sampler.random_base2(n_log2)


def _cube_to_ball(u: np.ndarray) -> np.ndarray:
    """Measure-preserving map of ``[0,1)^3`` onto the unit ball (uniform in, uniform out)."""
    # libm's cbrt/cos/sin one element at a time: numpy's own SIMD versions of these functions
    # (AVX-512) round differently from the scalar ones, which would make the template depend
    # on the CPU (and sqrt is correctly rounded everywhere)
    def libm(f, x):
        return np.fromiter(map(f, x.tolist()), dtype=float, count=len(x))

    r = libm(math.cbrt, u[:, 0])
    cos_t = 1.0 - 2.0 * u[:, 1]
    sin_t = np.sqrt(np.clip(1.0 - cos_t * cos_t, 0.0, None))
    phi = 2.0 * math.pi * u[:, 2]
    return np.column_stack((r * sin_t * libm(math.cos, phi), r * sin_t * libm(math.sin, phi), r * cos_t))


def _random_rotations(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` rotation matrices, uniform on SO(3) (normalised Gaussian quaternions), shape
    ``(n, 3, 3)``."""
    # imported here: scipy.spatial costs a quarter of a second of start-up, and a deposition
    # that draws no template never needs it
    from scipy.spatial.transform import Rotation

    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    # the draws are read as scalar-first (w, x, y, z); scipy's quaternions are scalar-last
    return Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()


def _feature_rows(p: np.ndarray) -> np.ndarray:
    """Integrand vector ``[1, x, y, z, xx, yy, zz, xy, xz, yz]`` of each point as rows of a
    C-contiguous ``(10, n)`` array (so that a sum over the points is numpy's pairwise sum)."""
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    return np.stack((np.ones(len(p)), x, y, z, x * x, y * y, z * z, x * y, x * z, y * z))


def _vec_to_moments(v: np.ndarray):
    M0 = float(v[0])
    M1 = np.array(v[1:4], dtype=float)
    S = np.array(
        [[v[4], v[7], v[8]], [v[7], v[5], v[9]], [v[8], v[9], v[6]]], dtype=float
    )
    return M0, M1, S


def _moments_to_vec(M0, M1, S) -> np.ndarray:
    return np.array(
        [M0, M1[0], M1[1], M1[2], S[0, 0], S[1, 1], S[2, 2], S[0, 1], S[0, 2], S[1, 2]]
    )


def _qmc_moments(
    centers: np.ndarray,
    radii: np.ndarray,
    neighbours: list[np.ndarray],
    exact_balls: np.ndarray,
    exact_lenses: np.ndarray,
    n_samples: int,
    replicates: int,
    seed: int,
) -> np.ndarray:
    """Per-scramble estimates of the union moment vector, shape ``(replicates, 10)``.

    Two unbiased estimators share the same points ``x`` (uniform in ball ``i``, multiplicity
    ``k(x)`` = number of balls containing ``x``) and the exact moments of the balls and lenses:

    * ``A = Σ balls - Σ_i V_i <f (1 - 1/k)>_i``: only points in overlaps contribute;
    * ``B = Σ balls - Σ lenses + Σ_i V_i <f (k-1)(k-2) / (2k)>_i``: only points in three or more
      balls contribute (inclusion–exclusion to second order, corrected).

    ``B`` has far lower variance for mild overlaps, ``A`` is safer for dense clusters; the one
    with the smaller spread of the volume over the scrambles is returned.
    """
    rng = np.random.default_rng(seed)
    sampled = np.array([i for i, nb in enumerate(neighbours) if len(nb)], dtype=np.int64)
    vols = _FOUR_PI_3 * radii**3
    # points per ball: proportional to the ball's volume, rounded to a power of two
    vmean = vols[sampled].mean()
    base = max(n_samples / len(sampled), _MIN_POINTS_PER_BALL)
    logs = np.clip(
        np.round(np.log2(base * vols[sampled] / vmean)).astype(int),
        int(math.log2(_MIN_POINTS_PER_BALL)),
        22,
    )
    log_max = int(logs.max())
    corr_a = np.zeros((replicates, 10))
    corr_b = np.zeros((replicates, 10))
    for r in range(replicates):
        unit = _cube_to_ball(_sobol_unit(log_max, rng))
        rots = _random_rotations(len(sampled), rng)
        for s, i in enumerate(sampled):
            n = 1 << int(logs[s])
            p = centers[i] + radii[i] * _rotate(unit[:n], rots[s])
            nb = neighbours[i]
            diff = p[:, None, :] - centers[nb][None, :, :]
            dx, dy, dz = diff[..., 0], diff[..., 1], diff[..., 2]
            dist2 = dx * dx + dy * dy + dz * dz
            k = 1.0 + (dist2 < radii[nb] ** 2).sum(axis=1)
            F = _feature_rows(p)
            wa = 1.0 - 1.0 / k
            wb = (k - 1.0) * (k - 2.0) / (2.0 * k)
            corr_a[r] += vols[i] / n * (F * wa).sum(axis=1)
            corr_b[r] += vols[i] / n * (F * wb).sum(axis=1)
    est_a = exact_balls[None, :] - corr_a
    est_b = exact_balls[None, :] - exact_lenses[None, :] + corr_b
    if np.std(est_b[:, 0]) <= np.std(est_a[:, 0]):
        return est_b
    return est_a


def _union_mass_properties(
    centers: np.ndarray,
    radii: np.ndarray,
    n_samples: int,
    replicates: int,
    seed: int,
) -> dict[str, Any]:
    """Volume, centre of mass, inertia and their errors of a union of balls.

    Returns a dict with ``volume``, ``com`` (3,), ``inertia`` (3, 3), ``volume_error``,
    ``com_error``, ``inertia_error`` and ``method`` (``"exact"``, ``"pairwise"`` or ``"qmc"``).
    """
    m = len(radii)
    ref = centers.mean(axis=0)
    c = centers - ref
    balls = np.zeros(10)
    for i in range(m):
        balls += _moments_to_vec(*_ball_moments(c[i], radii[i]))
    pairs = _overlap_pairs(c, radii)
    lenses = np.zeros(10)
    for i, j in pairs:
        lenses += _moments_to_vec(*_lens_moments(c[i], radii[i], c[j], radii[j]))
    neighbours = _neighbours(m, pairs)
    if len(pairs) == 0 or not _has_pairwise_triple(neighbours, pairs):
        M0, M1, S = _vec_to_moments(balls - lenses)
        g, inertia = _mass_properties_from_moments(M0, M1, S)
        return dict(
            volume=M0,
            com=g + ref,
            inertia=inertia,
            volume_error=0.0,
            com_error=0.0,
            inertia_error=0.0,
            method="exact" if len(pairs) == 0 else "pairwise",
        )
    est = _qmc_moments(c, radii, neighbours, balls, lenses, n_samples, replicates, seed)
    R = len(est)
    mean = est.mean(axis=0)
    M0, M1, S = _vec_to_moments(mean)
    g, inertia = _mass_properties_from_moments(M0, M1, S)
    gs, Is = [], []
    for row in est:
        gr, Ir = _mass_properties_from_moments(*_vec_to_moments(row))
        gs.append(gr)
        Is.append(Ir)
    gs = np.asarray(gs)
    Is = np.asarray(Is)
    vol_err = float(np.std(est[:, 0], ddof=1) / math.sqrt(R))
    com_err = float(np.sqrt(np.sum(np.var(gs, axis=0, ddof=1)) / R))
    in_err = float(np.sqrt(np.sum(np.var(Is, axis=0, ddof=1)) / R))
    return dict(
        volume=M0,
        com=g + ref,
        inertia=inertia,
        volume_error=vol_err,
        com_error=com_err,
        inertia_error=in_err,
        method="qmc",
    )


# --------------------------------------------------------------------------------------------
# Template
# --------------------------------------------------------------------------------------------


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    a.flags.writeable = False
    return a


def _validate_arrays(centers: Any, radii: Any) -> tuple[np.ndarray, np.ndarray]:
    try:
        c = np.array(centers, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"template centers must be a numeric (m, 3) array: {exc}") from None
    if c.ndim != 2 or c.shape[1] != 3:
        raise ValueError(f"template centers must have shape (m, 3), got {c.shape}")
    m = c.shape[0]
    if m == 0:
        raise ValueError("empty template: at least one sphere is required")
    try:
        r = np.array(radii, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"template radii must be a numeric (m,) array: {exc}") from None
    if r.ndim == 0:
        r = np.full(m, float(r))
    if r.shape != (m,):
        raise ValueError(
            f"template radii must have shape ({m},) to match {m} centers, got {r.shape}"
        )
    if not np.all(np.isfinite(c)):
        bad = np.argwhere(~np.isfinite(c))[0]
        raise ValueError(f"template centers contain NaN or inf (sphere {int(bad[0])})")
    if not np.all(np.isfinite(r)):
        bad = int(np.argwhere(~np.isfinite(r))[0, 0])
        raise ValueError(f"template radii contain NaN or inf (sphere {bad})")
    if np.any(r <= 0):
        bad = int(np.argwhere(r <= 0)[0, 0])
        raise ValueError(f"template radii must be > 0, sphere {bad} has radius {r[bad]!r}")
    inside = contained_spheres(c, r)
    if len(inside):
        raise ValueError(f"template has {_describe_contained(inside, lambda k: f'sphere {k}')}")
    return c, r


def _describe_contained(pairs: np.ndarray, label) -> str:
    """``"2 spheres inside others: sphere 3 inside sphere 0, ..."`` (the first five pairs)."""
    shown = ", ".join(f"{label(int(b))} inside {label(int(a))}" for a, b in pairs[:5])
    more = f" and {len(pairs) - 5} more" if len(pairs) > 5 else ""
    return (f"{len(pairs)} duplicated or contained sphere(s) (a sphere inside another adds nothing "
            f"to the shape and makes a double pivot): {shown}{more}")


def contained_spheres(centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Pairs ``(outer, inner)`` of spheres where sphere ``inner`` lies inside sphere ``outer``
    (``|c_outer - c_inner| + a_inner <= a_outer``), duplicates and coincident spheres included.

    Such a sphere adds nothing to the body's shape but is a second pivot at one place, which
    the model cannot handle (two contacts that are one). Shape ``(P, 2)``, ``outer < inner``
    for equal spheres, sorted.
    """
    m = len(radii)
    if m < 2:
        return np.zeros((0, 2), dtype=np.int64)
    from scipy.spatial import cKDTree

    reach = float(radii.max() - radii.min())
    cand = cKDTree(centers).query_pairs(r=reach, output_type="ndarray").astype(np.int64).reshape(-1, 2)
    if len(cand) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    i, j = cand[:, 0], cand[:, 1]
    # the larger sphere first (the lower index among equal ones)
    swap = (radii[j] > radii[i]) | ((radii[j] == radii[i]) & (j < i))
    outer = np.where(swap, j, i)
    inner = np.where(swap, i, j)
    d = np.linalg.norm(centers[outer] - centers[inner], axis=1)
    keep = d + radii[inner] <= radii[outer]
    out = np.column_stack([outer[keep], inner[keep]])
    return out[np.lexsort((out[:, 1], out[:, 0]))]


def _pair_extent(centers: np.ndarray, radii: np.ndarray) -> float:
    """``max_{i,j} |c_i - c_j| + a_i + a_j`` (i = j included) over all pairs, chunked."""
    best = 2.0 * float(radii.max())
    m = len(radii)
    chunk = max(1, 250_000 // max(m, 1))
    for s in range(0, m, chunk):
        d = np.linalg.norm(centers[s : s + chunk, None, :] - centers[None, :, :], axis=2)
        best = max(best, float((d + radii[s : s + chunk, None] + radii[None, :]).max()))
    return best


def _support_spheres(centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Indices of the spheres that can be farthest out in some direction.

    The pair realising the extent is a pair of spheres each farthest out (largest
    ``c · u + a``) in opposite directions ``±u``, and such a sphere can be taken among the
    vertices of the convex hull of the points ``(c, a)`` (in 3D when all radii are equal).
    The hull is taken in the affine span of the points, so that collinear and coplanar
    bodies work; should qhull fail, every sphere is returned.
    """
    from scipy.spatial import ConvexHull, QhullError

    pts = centers if np.all(radii == radii[0]) else np.column_stack([centers, radii])
    x = pts - pts.mean(axis=0)
    _, sv, vt = np.linalg.svd(x, full_matrices=False)
    rank = int(np.sum(sv > 1e-12 * sv[0])) if sv[0] > 0 else 0
    if rank <= 1:
        t = x @ vt[0]
        return np.unique([int(np.argmin(t)), int(np.argmax(t))])
    try:
        return np.sort(ConvexHull(x @ vt[:rank].T).vertices)
    except QhullError:
        return np.arange(len(radii))


def _extent(centers: np.ndarray, radii: np.ndarray) -> float:
    """``max_{i,j} |c_i - c_j| + a_i + a_j`` (i = j included): all pairs of a small template,
    the pairs of its hull spheres (:func:`_support_spheres`) of a large one."""
    if len(radii) <= 256:
        return _pair_extent(centers, radii)
    idx = _support_spheres(centers, radii)
    return _pair_extent(centers[idx], radii[idx])


class Template:
    """A rigid aggregate of spheres, re-centred on the centre of mass of their union.

    Parameters
    ----------
    centers : array_like, shape (m, 3)
        Sphere centres in the body frame (length).  Any origin; the stored :attr:`centers`
        are shifted so that the union's centre of mass is the origin.
    radii : array_like, shape (m,) or scalar
        Sphere radii (length), all finite and > 0.  A scalar applies to every sphere.
    name : str, optional
        Label, e.g. ``"rod:3"``.  Default ``"custom"``.
    n_samples : int, optional, keyword-only
        Quasi-Monte-Carlo points per scramble, summed over the sampled balls (only used when
        three or more spheres overlap pairwise).  Default :data:`DEFAULT_QMC_SAMPLES`.
    replicates : int, optional, keyword-only
        Independent scrambles used for the estimate and its standard error (>= 2).
        Default :data:`DEFAULT_QMC_REPLICATES`.
    qmc_seed : int, optional, keyword-only
        Seed of the scrambles; the result is deterministic for a given seed.  Default 0.

    Raises
    ------
    ValueError
        On wrong shapes, an empty template, NaN/inf values or non-positive radii.

    Notes
    -----
    Mass properties are per unit density (mass = volume).  They are exact (``volume_error ==
    com_error == 0``) when no three spheres overlap pairwise; otherwise they are a randomised
    QMC estimate with one standard error reported.  The estimate depends only on the centres
    relative to their mean, so it is translation invariant and re-building a template from its
    own (re-centred) :attr:`centers` reproduces them to round-off.
    """

    __slots__ = (
        "_centers",
        "_radii",
        "_name",
        "_volume",
        "_volume_error",
        "_com_error",
        "_inertia",
        "_inertia_error",
        "_method",
        "_bounding_radius",
        "_extent",
        "_pending",
    )

    def __init__(
        self,
        centers: Any,
        radii: Any,
        name: str | None = None,
        *,
        n_samples: int | None = None,
        replicates: int | None = None,
        qmc_seed: int = 0,
    ) -> None:
        c, r = _validate_arrays(centers, radii)
        if name is None:
            name = "custom"
        if not isinstance(name, str):
            raise ValueError(f"template name must be a str, got {type(name).__name__}")
        n_samples = DEFAULT_QMC_SAMPLES if n_samples is None else int(n_samples)
        replicates = DEFAULT_QMC_REPLICATES if replicates is None else int(replicates)
        if n_samples < 1:
            raise ValueError(f"n_samples must be >= 1, got {n_samples}")
        if replicates < 2:
            raise ValueError(f"replicates must be >= 2 to estimate an error, got {replicates}")
        # the cheap, translation-invariant geometry now (fit checks need only it); the mass
        # properties, and the centres re-centred on the centre of mass, on first use
        self._radii = _readonly(r)
        self._name = name
        self._extent = _extent(c, r)
        self._pending = (c, n_samples, replicates, int(qmc_seed))

    @property
    def mass_properties_known(self) -> bool:
        """False until the mass properties (and the re-centred :attr:`centers`) are computed,
        on the first access of any of them (seconds for templates of thousands of spheres)."""
        return self._pending is None

    def _resolve(self) -> None:
        if self._pending is None:
            return
        c, n_samples, replicates, qmc_seed = self._pending
        props = _union_mass_properties(c, self._radii, n_samples, replicates, qmc_seed)
        self._set(c - props["com"], self._radii, self._name, props, extent=self._extent)

    # construction without recomputation (scaled, from_dict)
    @classmethod
    def _from_parts(cls, centers, radii, name, props: Mapping[str, Any]) -> "Template":
        obj = cls.__new__(cls)
        obj._set(np.asarray(centers, dtype=float), np.asarray(radii, dtype=float), name, props)
        return obj

    def _set(self, centers, radii, name, props, extent: float | None = None) -> None:
        self._centers = _readonly(centers)
        self._radii = _readonly(radii)
        self._name = str(name)
        self._volume = float(props["volume"])
        self._volume_error = float(props["volume_error"])
        self._com_error = float(props["com_error"])
        self._inertia = _readonly(np.asarray(props["inertia"], dtype=float).reshape(3, 3))
        self._inertia_error = float(props.get("inertia_error", 0.0))
        self._method = str(props.get("method", "exact" if self._volume_error == 0 else "qmc"))
        self._bounding_radius = float(
            (np.linalg.norm(self._centers, axis=1) + self._radii).max()
        )
        self._extent = _extent(self._centers, self._radii) if extent is None else extent
        self._pending = None

    # ---- read-only properties -------------------------------------------------------------
    @property
    def centers(self) -> np.ndarray:
        """Sphere centres relative to the union centre of mass, shape (m, 3), length."""
        self._resolve()
        return self._centers

    @property
    def radii(self) -> np.ndarray:
        """Sphere radii, shape (m,), length."""
        return self._radii

    @property
    def n_spheres(self) -> int:
        """Number of spheres m."""
        return int(self._radii.shape[0])

    @property
    def volume(self) -> float:
        """Volume of the union of the spheres, length³."""
        self._resolve()
        return self._volume

    @property
    def volume_error(self) -> float:
        """One standard error of :attr:`volume` (0 where exact), length³."""
        self._resolve()
        return self._volume_error

    @property
    def com_error(self) -> float:
        """Standard error of the centre of mass (norm over the three components; 0 where
        exact), length.  The stored centres are re-centred on the estimate, so the true centre
        of mass lies within about this distance of the origin."""
        self._resolve()
        return self._com_error

    @property
    def inertia(self) -> np.ndarray:
        """Inertia tensor of the union about its centre of mass, per unit density,
        shape (3, 3), length⁵."""
        self._resolve()
        return self._inertia

    @property
    def bounding_radius(self) -> float:
        """``max_i |r_i| + a_i``: radius of the smallest origin-centred ball holding the body,
        length."""
        self._resolve()
        return self._bounding_radius

    @property
    def extent(self) -> float:
        """Largest distance between two surface points, ``max_{i,j} |r_i - r_j| + a_i + a_j``,
        length."""
        return self._extent

    @property
    def is_sphere(self) -> bool:
        """True for a single sphere."""
        return self.n_spheres == 1

    @property
    def name(self) -> str:
        """Label, e.g. ``"rod:3"``."""
        return self._name

    # ---- derived templates and serialisation ----------------------------------------------
    def scaled(self, factor: float) -> "Template":
        """A copy with every length multiplied by ``factor``.

        Mass properties are scaled exactly (volume by ``factor**3``, inertia by
        ``factor**5``), not recomputed.

        Parameters
        ----------
        factor : float
            Finite, > 0.

        Returns
        -------
        Template
        """
        try:
            f = float(factor)
        except (TypeError, ValueError):
            raise ValueError(f"scale factor must be a number, got {factor!r}") from None
        if not math.isfinite(f) or f <= 0:
            raise ValueError(f"scale factor must be finite and > 0, got {factor!r}")
        self._resolve()
        props = dict(
            volume=self._volume * f**3,
            volume_error=self._volume_error * f**3,
            com_error=self._com_error * f,
            inertia=self._inertia * f**5,
            inertia_error=self._inertia_error * f**5,
            method=self._method,
        )
        return Template._from_parts(self._centers * f, self._radii * f, self._name, props)

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible dict: geometry plus the computed mass properties.

        Returns
        -------
        dict
            Keys ``name``, ``centers`` (m lists of 3 floats), ``radii``, ``volume``,
            ``volume_error``, ``com_error``, ``inertia`` (3 lists of 3), ``inertia_error``,
            ``method``.
        """
        self._resolve()
        return {
            "name": self._name,
            "centers": self._centers.tolist(),
            "radii": self._radii.tolist(),
            "volume": self._volume,
            "volume_error": self._volume_error,
            "com_error": self._com_error,
            "inertia": self._inertia.tolist(),
            "inertia_error": self._inertia_error,
            "method": self._method,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "Template":
        """Inverse of :meth:`to_dict`.

        When the dict carries ``volume``, ``volume_error``, ``com_error`` and ``inertia`` the
        stored values are used as they are (so a round trip is bit-identical, even for QMC
        templates); otherwise they are recomputed and the centres re-centred.

        Parameters
        ----------
        data : mapping
            At least ``centers`` and ``radii``; ``name`` optional.
        """
        if "centers" not in data or "radii" not in data:
            raise ValueError("template dict needs 'centers' and 'radii'")
        name = data.get("name")
        keys = ("volume", "volume_error", "com_error", "inertia")
        if not all(k in data for k in keys):
            return cls(data["centers"], data["radii"], name)
        c, r = _validate_arrays(data["centers"], data["radii"])
        inertia = np.asarray(data["inertia"], dtype=float)
        if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)):
            raise ValueError(f"template dict 'inertia' must be a finite 3x3 array")
        vol = float(data["volume"])
        if not (math.isfinite(vol) and vol > 0):
            raise ValueError(f"template dict 'volume' must be finite and > 0, got {vol!r}")
        props = {k: data[k] for k in keys}
        props["inertia_error"] = data.get("inertia_error", 0.0)
        if "method" in data:
            props["method"] = data["method"]
        return cls._from_parts(c, r, "custom" if name is None else name, props)

    @classmethod
    def from_csv(cls, path: str | Path, name: str | None = None, **kwargs: Any) -> "Template":
        """Read a template from a CSV file of ``x,y,z,r`` rows.

        Parameters
        ----------
        path : str or Path
            Comma- (or whitespace-) separated file.  A header line is optional; when present its
            names select the columns (``x``, ``y``, ``z`` and ``r`` or ``radius``, any order,
            case-insensitive), otherwise the first four columns are ``x, y, z, r``.  Blank lines
            and lines starting with ``#`` are skipped.
        name : str, optional
            Template name; default the file stem.
        **kwargs
            Passed to :class:`Template` (``n_samples``, ``replicates``, ``qmc_seed``).

        Returns
        -------
        Template
        """
        path = Path(path)
        rows: list[list[str]] = []
        lines: list[int] = []  # the file line of each row, for the messages
        with open(path, newline="") as fh:
            for lineno, line in enumerate(fh, start=1):
                s = line.strip()
                if not s or s.startswith("#"):
                    continue
                if "," in s:
                    rows.append([f.strip() for f in next(_csv.reader([s]))])
                else:
                    rows.append(s.split())
                lines.append(lineno)
        if not rows:
            raise ValueError(f"{path}: empty template file (no x,y,z,r rows)")
        cols = [0, 1, 2, 3]
        header = rows[0]

        def _isnum(x: str) -> bool:
            try:
                float(x)
                return True
            except ValueError:
                return False

        width = 4
        if not all(_isnum(x) for x in header):
            names = [h.strip().lower() for h in header]
            if "radius" in names and "r" not in names:
                names[names.index("radius")] = "r"
            missing = [k for k in ("x", "y", "z", "r") if k not in names]
            if missing:
                raise ValueError(
                    f"{path}: header {header!r} lacks column(s) {missing}; expected x,y,z,r"
                )
            cols = [names.index(k) for k in ("x", "y", "z", "r")]
            width = len(header)
            rows, lines = rows[1:], lines[1:]
            if not rows:
                raise ValueError(f"{path}: empty template file (header only)")
        data = np.empty((len(rows), 4))
        for n, row in enumerate(rows):
            what = "four numbers x,y,z,r" if width == 4 else f"{width} fields as in the header"
            if len(row) != width:
                raise ValueError(f"{path}: line {lines[n]} {row!r} has {len(row)} fields, expected {what}")
            try:
                data[n] = [float(row[k]) for k in cols]
            except ValueError:
                raise ValueError(f"{path}: line {lines[n]} {row!r} is not {what}") from None
        inside = contained_spheres(data[:, :3], data[:, 3]) if np.all(np.isfinite(data)) else np.zeros((0, 2))
        if len(inside):
            raise ValueError(f"{path}: {_describe_contained(inside, lambda k: f'line {lines[k]}')}")
        return cls(data[:, :3], data[:, 3], path.stem if name is None else name, **kwargs)

    def __repr__(self) -> str:
        self._resolve()
        err = "" if self._volume_error == 0 else f" ± {self._volume_error:.2g}"
        return (
            f"Template(name={self._name!r}, n_spheres={self.n_spheres}, "
            f"volume={self._volume:.6g}{err}, bounding_radius={self._bounding_radius:.6g}, "
            f"mass_properties={self._method!r})"
        )


# --------------------------------------------------------------------------------------------
# built-in shapes
# --------------------------------------------------------------------------------------------


def _pos_int(value: Any, what: str, minimum: int = 1) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ValueError(f"{what} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{what} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _pos_float(value: Any, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number > 0, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"{what} must be finite and > 0, got {value!r}")
    return v


def _fmt(x: float) -> str:
    """Shortest exact text of a float, without a trailing ``.0`` for integers."""
    x = float(x)
    return str(int(x)) if x.is_integer() and abs(x) < 1e15 else repr(x)


def sphere(diameter: float = 1.0) -> Template:
    """A single sphere of the given ``diameter`` (length). Name ``"sphere"``."""
    d = _pos_float(diameter, "diameter")
    return Template(np.zeros((1, 3)), [0.5 * d], "sphere")


def rod(k: int, spacing: float = 1.0, diameter: float = 1.0) -> Template:
    """``k`` equal spheres on the x axis, centre spacing ``spacing`` diameters.

    Parameters
    ----------
    k : int
        Number of spheres, >= 1 (``rod(2)`` is the dimer).
    spacing : float
        Centre distance in units of the diameter, > 0; < 1 makes neighbours overlap.
    diameter : float
        Sphere diameter (length).

    Returns
    -------
    Template
        Named ``"rod:K"`` (``"rod:K:S"`` when ``spacing != 1``).
    """
    k = _pos_int(k, "rod sphere count K")
    s = _pos_float(spacing, "rod spacing S")
    d = _pos_float(diameter, "diameter")
    x = (np.arange(k) - 0.5 * (k - 1)) * s * d
    centers = np.column_stack((x, np.zeros(k), np.zeros(k)))
    name = f"rod:{k}" if s == 1.0 else f"rod:{k}:{_fmt(s)}"
    return Template(centers, 0.5 * d, name)


def spiky(n: int, diameter: float = 1.0) -> Template:
    """Hexapod: ``2n-1`` spheres along each of the three coordinate axes through a shared centre
    sphere, spacing one diameter; ``6n-5`` spheres in all.

    Parameters
    ----------
    n : int
        Spheres from the centre to an arm tip, centre included, >= 1 (``n = 1`` is a sphere).
    diameter : float
        Sphere diameter (length).
    """
    n = _pos_int(n, "spiky arm length N")
    d = _pos_float(diameter, "diameter")
    pts = [np.zeros(3)]
    for axis in range(3):
        for j in range(1, n):
            for sgn in (1.0, -1.0):
                p = np.zeros(3)
                p[axis] = sgn * j * d
                pts.append(p)
    return Template(np.array(pts), 0.5 * d, f"spiky:{n}")


def cube(n: int, diameter: float = 1.0) -> Template:
    """Hollow cubic shell of spheres, ``n`` per edge at spacing one diameter;
    ``n³ - (n-2)³`` spheres (``n = 1``: one sphere, ``n = 2``: eight).

    Parameters
    ----------
    n : int
        Spheres per edge, >= 1.
    diameter : float
        Sphere diameter (length).
    """
    n = _pos_int(n, "cube edge count N")
    d = _pos_float(diameter, "diameter")
    g = np.arange(n)
    I, J, K = np.meshgrid(g, g, g, indexing="ij")
    idx = np.column_stack((I.ravel(), J.ravel(), K.ravel()))
    shell = np.any((idx == 0) | (idx == n - 1), axis=1)
    centers = (idx[shell] - 0.5 * (n - 1)) * d
    return Template(centers.astype(float), 0.5 * d, f"cube:{n}")


_TETRA_DIRECTIONS = np.array(
    [[1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]]
) / math.sqrt(3.0)


def tetrapod(k: int, diameter: float = 1.0) -> Template:
    """A centre sphere and four arms of ``k`` spheres each along the tetrahedral directions
    ``(1,1,1), (1,-1,-1), (-1,1,-1), (-1,-1,1)``, spacing one diameter; ``1 + 4k`` spheres.

    Parameters
    ----------
    k : int
        Spheres per arm, >= 0 (``k = 0`` is a single sphere).
    diameter : float
        Sphere diameter (length).
    """
    k = _pos_int(k, "tetrapod arm length K", minimum=0)
    d = _pos_float(diameter, "diameter")
    pts = [np.zeros(3)]
    for u in _TETRA_DIRECTIONS:
        for j in range(1, k + 1):
            pts.append(j * d * u)
    return Template(np.array(pts), 0.5 * d, f"tetrapod:{k}")


def _agglomerate_geometry(
    k: int, diameter: float, seed: int, polydispersity: float, overlap: float,
    max_attempts: int = 10_000,
) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    radii = 0.5 * diameter * rng.uniform(1.0 - polydispersity, 1.0 + polydispersity, size=k)
    centers = np.zeros((k, 3))
    shrink = 1.0 - overlap
    for i in range(1, k):
        a = radii[i]
        for _ in range(max_attempts):
            j = int(rng.integers(i))
            u = rng.normal(size=3)
            nu = _norm3(u)
            if nu == 0.0:
                continue
            p = centers[j] + u / nu * (a + radii[j]) * shrink
            dist = np.linalg.norm(centers[:i] - p, axis=1)
            limit = (a + radii[:i]) * shrink
            ok = dist >= limit * (1.0 - 1e-12)
            ok[j] = True
            if ok.all():
                centers[i] = p
                break
        else:  # pragma: no cover - practically unreachable for sane parameters
            raise RuntimeError(
                f"agglomerate: could not attach sphere {i} after {max_attempts} attempts"
            )
    return centers, radii


def agglomerate(
    k: int,
    diameter: float = 1.0,
    seed: int = 0,
    polydispersity: float = 0.3,
    overlap: float = 0.2,
) -> Template:
    """Seeded random aggregate of ``k`` spheres built by sequential sticking.

    Radii are drawn uniformly in ``diameter/2 * [1 - polydispersity, 1 + polydispersity]``.
    Each new sphere ``i`` is attached to a uniformly chosen existing sphere ``j`` in a uniformly
    random direction at centre distance ``(a_i + a_j)(1 - overlap)``, and accepted only if it is
    no closer than ``(a_i + a_l)(1 - overlap)`` to every other sphere ``l``; otherwise a new
    ``j`` and direction are drawn.  Everything comes from ``numpy.random.default_rng(seed)``, so
    the geometry is a deterministic function of the arguments.

    Parameters
    ----------
    k : int
        Number of spheres, >= 1.
    diameter : float
        Mean sphere diameter (length).
    seed : int
        Random seed.
    polydispersity : float
        Relative half-width of the radius distribution, in ``[0, 1)``.
    overlap : float
        Relative overlap of stuck neighbours, in ``[0, 1)`` (0: touching).

    Returns
    -------
    Template
        Named ``"agglomerate:K"`` (``"agglomerate:K:SEED"`` when ``seed != 0``).
    """
    k = _pos_int(k, "agglomerate sphere count K")
    d = _pos_float(diameter, "diameter")
    seed = _pos_int(seed, "agglomerate seed", minimum=0)
    p = float(polydispersity)
    if not (math.isfinite(p) and 0.0 <= p < 1.0):
        raise ValueError(f"polydispersity must be in [0, 1), got {polydispersity!r}")
    o = float(overlap)
    if not (math.isfinite(o) and 0.0 <= o < 1.0):
        raise ValueError(f"overlap must be in [0, 1), got {overlap!r}")
    centers, radii = _agglomerate_geometry(k, d, seed, p, o)
    name = f"agglomerate:{k}" if seed == 0 else f"agglomerate:{k}:{seed}"
    return Template(centers, radii, name)


# --------------------------------------------------------------------------------------------
# spec parser
# --------------------------------------------------------------------------------------------

#: Shape spec grammar, for error messages.
KNOWN_SHAPES = (
    "sphere, rod:K[:S], spiky:N, cube:N, tetrapod:K, agglomerate:K[:SEED]"
)

_INT = r"[0-9]+"
_FLOAT = r"(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
_SPECS = {
    "sphere": re.compile(r"sphere"),
    "rod": re.compile(rf"rod:({_INT})(?::({_FLOAT}))?"),
    "spiky": re.compile(rf"spiky:({_INT})"),
    "cube": re.compile(rf"cube:({_INT})"),
    "tetrapod": re.compile(rf"tetrapod:({_INT})"),
    "agglomerate": re.compile(rf"agglomerate:({_INT})(?::({_INT}))?"),
}
_USAGE = {
    "sphere": "sphere",
    "rod": "rod:K or rod:K:S (K >= 1 spheres, spacing S > 0 diameters)",
    "spiky": "spiky:N (N >= 1)",
    "cube": "cube:N (N >= 1)",
    "tetrapod": "tetrapod:K (K >= 0)",
    "agglomerate": "agglomerate:K or agglomerate:K:SEED (K >= 1)",
}


def parse_shape(spec: str, diameter: float = 1.0, seed: int = 0) -> Template:
    """Build a built-in template from a spec string.

    Parameters
    ----------
    spec : str
        One of ``sphere``, ``rod:K``, ``rod:K:S``, ``spiky:N``, ``cube:N``, ``tetrapod:K``,
        ``agglomerate:K``, ``agglomerate:K:SEED`` (surrounding whitespace ignored).
    diameter : float
        Sphere diameter (mean diameter for agglomerates), length.
    seed : int
        Seed for ``agglomerate:K`` when the spec carries none.

    Returns
    -------
    Template
        Its :attr:`~Template.name` is the spec string.

    Raises
    ------
    ValueError
        For an unknown shape name or a malformed or out-of-range parameter.
    """
    if not isinstance(spec, str):
        raise ValueError(f"shape spec must be a str, got {type(spec).__name__}")
    s = spec.strip()
    kind = s.split(":", 1)[0]
    if kind not in _SPECS:
        raise ValueError(f"unknown shape {spec!r}; known: {KNOWN_SHAPES}")
    m = _SPECS[kind].fullmatch(s)
    if m is None:
        raise ValueError(f"malformed shape spec {spec!r}; expected {_USAGE[kind]}")
    try:
        if kind == "sphere":
            t = sphere(diameter)
        elif kind == "rod":
            spacing = 1.0 if m.group(2) is None else float(m.group(2))
            t = rod(int(m.group(1)), spacing, diameter)
        elif kind == "spiky":
            t = spiky(int(m.group(1)), diameter)
        elif kind == "cube":
            t = cube(int(m.group(1)), diameter)
        elif kind == "tetrapod":
            t = tetrapod(int(m.group(1)), diameter)
        else:
            sd = seed if m.group(2) is None else int(m.group(2))
            t = agglomerate(int(m.group(1)), diameter, seed=sd)
    except ValueError as exc:
        raise ValueError(f"bad shape spec {spec!r}: {exc}") from None
    t._name = s
    return t
