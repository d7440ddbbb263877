"""Obviously-correct, slow twins of the jitted kernels (plain Python + numpy, brute force).

Nothing here uses a closed form of the engine: rotations are explicit rotation matrices
(scipy's ``Rotation.from_rotvec``), events are found by dense sampling of the actual gap
along the actual motion followed by bisection, and rates are finite differences of actual
gaps under actual small rigid motions. These functions are the reference the kernel tests
compare against; they are deliberately simple and unoptimised.

Conventions follow the kernels (``sdbd/_kernels/geometry.py``): rotations are right handed
about the unit axis ``u`` through the point ``O`` by the angle ``θ``; an "event angle" is the
smallest ``θ`` in ``(0, theta_max]`` (and below ``2π``) at which the quantity crosses in the
stated direction; ``inf`` when there is none.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

INF = math.inf
TWO_PI = 2.0 * math.pi
EZ = np.array([0.0, 0.0, 1.0])

#: samples per full turn of the dense scans
N_SAMPLES = 4096
#: bisection iterations (interval shrinks by 2**-N: far below double precision)
N_BISECT = 80


def pyfunc(f):
    """The plain-Python function behind a numba dispatcher (itself when JIT is disabled)."""
    return getattr(f, "py_func", f)


# --------------------------------------------------------------------------- rotations
def rotation_matrix(u, theta):
    """3×3 matrix of the right-handed rotation by ``theta`` about the unit axis ``u``."""
    u = np.asarray(u, dtype=float)
    return Rotation.from_rotvec(u / np.linalg.norm(u) * theta).as_matrix()


def rotate(p, O, u, theta):
    """``p`` rotated by ``theta`` about the axis ``u`` through ``O`` (scipy rotation vectors).

    Broadcasts: ``theta`` may be an array (then the result has one row per angle), ``u`` and
    ``p`` may have one row per angle as well."""
    p, O, u = np.asarray(p, float), np.asarray(O, float), np.asarray(u, float)
    th = np.asarray(theta, float)
    if th.ndim == 0 and u.ndim == 1 and p.ndim == 1:
        return O + rotation_matrix(u, float(th)) @ (p - O)
    n = max(th.size, len(u) if u.ndim == 2 else 1, len(p) if p.ndim == 2 else 1)
    uu = np.broadcast_to(u / np.linalg.norm(u, axis=-1, keepdims=True), (n, 3))
    rv = np.array(uu * np.broadcast_to(th.reshape(-1, 1) if th.ndim else th, (n, 1)))
    return O + Rotation.from_rotvec(rv).apply(np.array(np.broadcast_to(p - O, (n, 3))))


def _vals(g, ts):
    """``g`` on an array of parameters (vectorised when ``g`` accepts arrays)."""
    try:
        v = np.asarray(g(ts), dtype=float)
        if v.shape == ts.shape:
            return v
    except (TypeError, ValueError):
        pass
    return np.array([float(g(t)) for t in ts])


# ------------------------------------------------------------------------ root finding
def _golden_min(f, lo, hi, it=100):
    gr = (math.sqrt(5) - 1) / 2
    for _ in range(it):
        a = hi - gr * (hi - lo)
        b = lo + gr * (hi - lo)
        if f(a) < f(b):
            hi = b
        else:
            lo = a
    t = 0.5 * (lo + hi)
    return t, f(t)


def _bisect(g, lo, hi, s):
    for _ in range(N_BISECT):
        mid = 0.5 * (lo + hi)
        v = float(g(mid))
        if (v >= 0) if s > 0 else (v <= 0):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def first_crossing(g, theta_max, direction=-1, n=N_SAMPLES, period=TWO_PI):
    """Smallest ``θ`` in ``(0, min(theta_max, period)]`` where ``g`` crosses zero in
    ``direction`` (-1: from ``>= 0`` to ``< 0``; +1: from ``<= 0`` to ``> 0``); ``inf`` if there
    is none. Crossings are bracketed on a uniform grid of ``n`` samples per ``period``; dips
    narrower than the grid are found by refining every sampled local extremum on the far side
    (golden-section search); roots are then refined by bisection."""
    top = min(theta_max, period)
    if not top > 0:
        return INF
    k = max(8, int(math.ceil(n * top / period)))
    ts = np.linspace(0.0, top, k + 1)
    vals = _vals(g, ts)
    s = -direction  # sign of g before the crossing
    sv = s * vals  # >= 0 before, < 0 after (in the "downward" sense of s*g)
    for i in range(k):
        if sv[i] >= 0 and sv[i + 1] < 0:
            return _bisect(g, ts[i], ts[i + 1], s)
        # a dip of s*g between samples that stay >= 0: refine the local minimum
        # (a parabola through three samples f0 >= f1 <= f2 dips at most max(f0, f2) - f1 below
        # f1, so only samples closer to zero than twice that can hide a crossing)
        if (i >= 1 and sv[i] >= 0 and sv[i] < sv[i - 1] and sv[i] <= sv[i + 1]
                and sv[i] <= 2.0 * (max(sv[i - 1], sv[i + 1]) - sv[i])):
            tmin, fmin = _golden_min(lambda t: s * float(g(t)), ts[i - 1], ts[i + 1])
            if fmin < 0:
                return _bisect(g, ts[i - 1] if s * float(g(ts[i - 1])) >= 0 else ts[i], tmin, s)
    return INF


def min_on(g, theta_max, n=N_SAMPLES, period=TWO_PI):
    """Approximate minimum of ``g`` on ``[0, min(theta_max, period)]`` (dense scan plus a
    golden-section refinement around the best sample). Returns ``(value, argument)``."""
    top = min(theta_max, period)
    k = max(8, int(math.ceil(n * top / period)))
    ts = np.linspace(0.0, top, k + 1)
    vals = _vals(g, ts)
    i = int(np.argmin(vals))
    t, v = _golden_min(lambda x: float(g(x)), ts[max(i - 1, 0)], ts[min(i + 1, k)])
    return (float(vals[i]), ts[i]) if vals[i] <= v else (v, t)


# ------------------------------------------------------------------- geometry twins
def first_upcrossing(a, b, c, theta_max):
    """Twin of ``geometry.first_upcrossing``: ``a cos θ + b sin θ + c`` crossing ``<= 0 → > 0``."""
    return first_crossing(lambda t: a * np.cos(t) + b * np.sin(t) + c, theta_max, +1)


def sphere_gap_along(p, q, touch, O, u):
    """The gap ``|p(θ) - q| - touch`` as a function of ``θ`` (scalar or array)."""
    q = np.asarray(q, float)
    return lambda t: np.linalg.norm(rotate(p, O, u, t) - q, axis=-1) - touch


def sphere_contact_angle(p, q, touch, O, u, theta_max):
    """Twin of ``geometry.sphere_contact_angle``: first ``θ`` where the centre distance falls
    below ``touch``."""
    return first_crossing(sphere_gap_along(p, q, touch, O, u), theta_max, -1)


def sphere_recontact_angle(p, q, O, u, theta_max):
    """Twin of ``geometry.sphere_recontact_angle``: ``p`` touches ``q`` now (the touch distance
    is ``|p - q|``, measured on the same rotation at angle 0); the first ``θ`` where the
    distance falls below it again (from above: after the contact opened)."""
    d0 = float(np.linalg.norm(rotate(p, O, u, 0.0) - q))
    return first_crossing(lambda t: np.linalg.norm(rotate(p, O, u, t) - q, axis=-1) - d0, theta_max, -1)


def plane_recontact_angle(p, m, O, u, theta_max):
    """Twin of ``geometry.plane_recontact_angle``: ``p`` touches the plane of normal ``m`` now."""
    m = np.asarray(m, float)
    h0 = float(rotate(p, O, u, 0.0) @ m)
    return first_crossing(lambda t: rotate(p, O, u, t) @ m - h0, theta_max, -1)


def plane_gap_along(p, a, m, h, O, u):
    m = np.asarray(m, float)
    return lambda t: rotate(p, O, u, t) @ m - h - a


def plane_contact_angle(p, a, m, h, O, u, theta_max):
    """Twin of ``geometry.plane_contact_angle``: the sphere reaches the plane ``m·x = h``."""
    return first_crossing(plane_gap_along(p, a, m, h, O, u), theta_max, -1)


def height_along(p, height, O, u):
    return lambda t: rotate(p, O, u, t)[..., 2] - height


def height_crossing_angle(p, height, O, u, theta_max):
    """Twin of ``geometry.height_crossing_angle``: ``p_z`` passes below ``height``."""
    return first_crossing(height_along(p, height, O, u), theta_max, -1)


def bottom_angle(c, O, u, theta_max, n=N_SAMPLES):
    """Twin of ``geometry.bottom_angle``: first angle where ``c_z(θ)`` has a local minimum,
    found on a dense grid and refined by golden-section search."""
    top = min(theta_max, TWO_PI)
    k = max(8, int(math.ceil(n * top / TWO_PI)))
    ts = np.linspace(0.0, top, k + 1)
    z = rotate(c, O, u, ts)[:, 2]
    for i in range(1, k):
        if z[i] < z[i - 1] and z[i] <= z[i + 1]:
            t, _ = _golden_min(lambda x: rotate(c, O, u, x)[2], ts[i - 1], ts[i + 1])
            return t
    return INF


def fd_rate(gap_of_step, h=1e-6):
    """Central finite difference of a gap under a small motion parameter (rate at 0)."""
    return (gap_of_step(h) - gap_of_step(-h)) / (2.0 * h)


def swing_axis(c, s):
    """Unit axis ``e_z × (c - s)`` of the single-pivot swing (the positive sense lowers ``c``);
    rows for several ``c``."""
    u = np.cross(EZ, np.asarray(c, float) - np.asarray(s, float))
    return u / np.linalg.norm(u, axis=-1, keepdims=True)


def swing_opening_rate(c, p, s, other_gap, h=1e-6):
    """Rate at which the single-pivot swing about ``s`` changes ``other_gap(p')`` (the gap of
    another contact of the body sphere centred at ``p``): a central finite difference of the
    actual gap under actual small rotations. ``c`` and ``p`` may have one row per state."""
    w = swing_axis(c, s)
    return (other_gap(rotate(p, s, w, h)) - other_gap(rotate(p, s, w, -h))) / (2.0 * h)


def pivot_release_rate(c, p, s1, s2, u):
    """Swing-about-``s1`` opening rate of the contact at ``s2``, along the rotation about the
    line ``s1 s2`` (a function of the angle, scalar or array)."""
    s1, s2 = np.asarray(s1, float), np.asarray(s2, float)

    def rate(t):
        t = np.asarray(t, float)
        ct, pt = rotate(c, s1, u, np.atleast_1d(t)), rotate(p, s1, u, np.atleast_1d(t))
        r = swing_opening_rate(ct, pt, s1, lambda x: np.linalg.norm(x - s2, axis=-1))
        return r if t.ndim else float(r[0])

    return rate


def pivot_release_angle(c, p, s1, s2, u, theta_max):
    """Twin of ``geometry.pivot_release_angle``: rotating about the line ``s1 s2`` (axis ``u``
    through ``s1``), the first angle at which the swing about ``s1`` starts to open the
    contact of the sphere at ``p`` with ``s2`` (finite-difference rate crossing ``<= 0 → > 0``)."""
    return first_crossing(pivot_release_rate(c, p, s1, s2, u), theta_max, +1)


def wall_release_rate(c, p, s, m, u=None):
    """Swing-about-``s`` opening rate of the wall contact (normal ``m``) along the rotation
    about the axis ``u`` through ``s`` (default ``u = m``; the motion may use ``-m``)."""
    s, m = np.asarray(s, float), np.asarray(m, float)
    u = m if u is None else np.asarray(u, float)

    def rate(t):
        t = np.asarray(t, float)
        ct, pt = rotate(c, s, u, np.atleast_1d(t)), rotate(p, s, u, np.atleast_1d(t))
        r = swing_opening_rate(ct, pt, s, lambda x: x @ m)
        return r if t.ndim else float(r[0])

    return rate


def wall_release_angle(c, p, s, m, theta_max, u=None):
    """Twin of ``geometry.wall_release_angle`` (and, with ``u``, of
    ``wall_release_angle_about``): rotating about the wall normal (``u = ±m``) through ``s``,
    the first angle at which the swing about ``s`` starts to open the wall contact of the
    sphere at ``p`` (finite-difference rate of ``m·p`` crossing upward)."""
    return first_crossing(wall_release_rate(c, p, s, m, u), theta_max, +1)


def direction_release_rate(p, s, d, u, h=1e-6):
    s, d = np.asarray(s, float), np.asarray(d, float)

    def rate(t):
        pt = rotate(p, s, u, t)
        return (np.linalg.norm(pt + h * d - s, axis=-1) - np.linalg.norm(pt - h * d - s, axis=-1)) / (2 * h)

    return rate


def direction_release_angle(p, s, d, u, theta_max):
    """Twin of ``geometry.direction_release_angle``: rotating about ``u`` through ``s``, the
    first angle at which a translation along ``d`` starts to open the contact at ``s``."""
    return first_crossing(direction_release_rate(p, s, d, u), theta_max, +1)


def first_crossing_line(g, t_max, n=20000):
    """Smallest ``t`` in ``[0, t_max]`` where ``g`` crosses ``>= 0 → < 0`` (dense + bisection)."""
    return first_crossing(g, t_max, -1, n=n, period=t_max)


def sphere_contact_distance(p, q, touch, v):
    """Twin of ``geometry.sphere_contact_distance``: distance along ``v`` until the centre is
    at ``touch`` from ``q``; ``0`` when it is already at or inside ``touch`` and approaching
    (the contact is now); ``inf`` if it never gets there moving forward."""
    p, q, v = (np.asarray(x, float) for x in (p, q, v))
    g = lambda t: np.linalg.norm(p + np.multiply.outer(t, v) - q, axis=-1) - touch  # noqa: E731
    if g(0.0) <= 0.0:
        return 0.0 if fd_rate(g, 1e-7) < 0 else INF
    t_max = float(np.linalg.norm(p - q)) + touch + 1.0
    return first_crossing_line(g, t_max)


def plane_contact_distance(p, a, m, h, v):
    """Twin of ``geometry.plane_contact_distance`` (``0`` when touching or inside and
    approaching)."""
    p, m, v = (np.asarray(x, float) for x in (p, m, v))
    g = lambda t: (p + np.multiply.outer(t, v)) @ m - h - a  # noqa: E731
    approaching = g(1.0) < g(0.0)
    if not approaching:
        return INF
    if g(0.0) <= 0.0:
        return 0.0
    # bracket: double until the gap is negative
    t = 1.0
    while g(t) >= 0:
        t *= 2.0
    return first_crossing_line(g, t, n=64)


# ------------------------------------------------------------------------ quaternions
_QI = np.array([[1j, 0], [0, -1j]])
_QJ = np.array([[0, 1], [-1, 0]], dtype=complex)
_QK = np.array([[0, 1j], [1j, 0]])


def quat_to_su2(q):
    """The 2×2 complex matrix of the quaternion ``(w, x, y, z)`` (i, j, k as Pauli-type matrices)."""
    w, x, y, z = (float(v) for v in q)
    return w * np.eye(2, dtype=complex) + x * _QI + y * _QJ + z * _QK


def su2_to_quat(M):
    return np.array([M[0, 0].real, M[0, 0].imag, M[0, 1].real, M[0, 1].imag])


def quat_mul(a, b):
    """Twin of ``geometry.quat_mul`` via the matrix representation of the quaternions."""
    return su2_to_quat(quat_to_su2(a) @ quat_to_su2(b))


def quat_rotate(q, v):
    """Twin of ``geometry.quat_rotate``: ``q v q*`` in the matrix representation."""
    q = np.asarray(q, float)
    qc = np.array([q[0], -q[1], -q[2], -q[3]])
    return quat_mul(quat_mul(q, [0.0, *v]), qc)[1:]


def quat_matrix_scipy(q):
    """Rotation matrix of ``(w, x, y, z)`` from scipy (which orders quaternions ``x, y, z, w``)."""
    w, x, y, z = q
    return Rotation.from_quat([x, y, z, w]).as_matrix()


# -------------------------------------------------------------------- motion selection
class Motion:
    """A candidate rigid motion: rotation about ``u`` through ``O`` or translation along ``u``."""

    def __init__(self, kind, g1, g2, rot, u, O, label=""):
        self.kind, self.g1, self.g2, self.rot = kind, g1, g2, rot
        self.u = np.asarray(u, float)
        self.O = np.asarray(O, float)
        self.label = label

    def apply(self, x, step):
        x = np.asarray(x, float)
        if self.rot:
            return rotate(x, self.O, self.u, step)
        return x + step * self.u

    def __repr__(self):
        return f"Motion(kind={self.kind}, g=({self.g1},{self.g2}), rot={self.rot}, u={self.u}, O={self.O})"


def contact_gap(P, A, sphere, obstacle, x=None):
    """Gap of a contact. ``obstacle`` is ``("s", q, b)`` (sphere centre and radius) or
    ``("w", m, h)`` (wall); ``x`` overrides the body sphere centre."""
    p = np.asarray(P[sphere] if x is None else x, float)
    a = A[sphere]
    if obstacle[0] == "s":
        return float(np.linalg.norm(p - obstacle[1]) - a - obstacle[2])
    return float(obstacle[1] @ p - obstacle[2] - a)


def candidate_motions(c, pivots):
    """The candidate motions of the model for the pivots (``("s", s)`` or ``("w", m)``), as in
    the table of ``docs/model.md`` section 3. Senses are fixed by trial: the one that
    lowers ``c`` at a small step (both when neither does to first order)."""
    c = np.asarray(c, float)
    out = [Motion(0, -1, -1, False, -EZ, c, "free fall")]
    n = len(pivots)
    for g, (typ, v) in enumerate(pivots):
        if typ == "s":
            u = np.cross(EZ, c - v)
            if np.linalg.norm(u) < 1e-9 * np.linalg.norm(c - v):
                out.append(Motion(1, g, -1, True, np.array([1.0, 0, 0]), v, "degenerate swing"))
                continue
            out.append(Motion(1, g, -1, True, u / np.linalg.norm(u), v, "swing"))
        else:
            d = -(EZ - v[2] * v)
            if np.linalg.norm(d) > 1e-12:
                out.append(Motion(4, g, -1, False, d / np.linalg.norm(d), c, "slide"))
    for g1 in range(n):
        for g2 in range(g1 + 1, n):
            (t1, v1), (t2, v2) = pivots[g1], pivots[g2]
            if t1 == "s" and t2 == "s":
                ax = (v2 - v1) / np.linalg.norm(v2 - v1)
                out.append(Motion(2, g1, g2, True, ax, v1, "pair"))
            elif t1 == "w" and t2 == "w":
                d = np.cross(v1, v2)
                if np.linalg.norm(d) > 1e-12:
                    out.append(Motion(5, g1, g2, False, d / np.linalg.norm(d), c, "two walls"))
            else:
                s = v1 if t1 == "s" else v2
                m = v2 if t1 == "s" else v1
                out.append(Motion(3, g1, g2, True, m, s, "sphere and wall"))
    # choose senses: keep the sense that lowers c (both if neither wins to first order)
    final = []
    for mo in out:
        if mo.kind == 0:
            final.append(mo)
            continue
        h = 1e-7
        dz = mo.apply(c, h)[2] - c[2]
        dz2 = mo.apply(c, -h)[2] - c[2]
        if abs(dz - dz2) > 1e-12 * h * (1 + np.linalg.norm(c)):
            if dz2 < dz:
                mo = Motion(mo.kind, mo.g1, mo.g2, mo.rot, -mo.u, mo.O, mo.label)
            final.append(mo)
        else:
            final.append(mo)
            final.append(Motion(mo.kind, mo.g1, mo.g2, mo.rot, -mo.u, mo.O, mo.label + " (other sense)"))
    return final


def motion_scale(mo, c, P, A):
    """Largest speed of a body point (sphere surfaces and ``c``) per unit motion parameter."""
    if not mo.rot:
        return 1.0
    pts = np.vstack([np.asarray(P, float), np.asarray(c, float)[None]])
    r = np.linalg.norm(pts - mo.O, axis=1)
    r[:-1] += np.asarray(A, float)
    return float(r.max())


def classify(q_of_step, h1=1e-5, h2=1e-3):
    """Sign of the change of a quantity along a motion, from two finite steps.

    ``r(h) = (q(h) - q(0)) / h ≈ g1 + κ h / 2``; Richardson extrapolation gives the first-order
    rate ``g1`` (error ~2e-9 from the third-order term, ~3e-11 from round-off) and the curvature
    ``κ``. Returns ``(sign, how)``: ``how`` is ``"first"`` (``|g1| >= 1e-6``), ``"second"``
    (``|g1| <= 1e-7``, decided by ``κ``, ``|κ| >= 1e-3``) or ``"undecided"`` (sign 0)."""
    q0 = q_of_step(0.0)
    r1 = (q_of_step(h1) - q0) / h1
    r2 = (q_of_step(h2) - q0) / h2
    g1 = (h2 * r1 - h1 * r2) / (h2 - h1)
    kappa = 2.0 * (r2 - r1) / (h2 - h1)
    if abs(g1) >= 1e-6:
        return (1 if g1 > 0 else -1), "first"
    if abs(g1) <= 1e-7 and abs(kappa) >= 1e-3:
        return (1 if kappa > 0 else -1), "second"
    return 0, "undecided"


def judge(mo, c, P, A, contacts, groups):
    """Verdict of the model's rule on one motion, by finite trial steps. Returns a dict:
    ``allowed`` (``None`` when a decisive quantity is undecidable from finite steps),
    ``steep`` (vertical component of the unit velocity of ``c`` by finite difference),
    ``order`` (the worst resolution used: "first", "second" or "undecided")."""
    c = np.asarray(c, float)
    scale = motion_scale(mo, c, P, A)  # a unit step moves the fastest point by 1

    def cz(step):
        return float(mo.apply(c, step / scale)[2])

    h = 1e-6
    c1 = mo.apply(c, h / scale)
    dc = np.linalg.norm(c1 - c)
    steep = (c1[2] - c[2]) / dc if dc > 0 else 0.0
    signs, hows = [], []
    sign, how = classify(cz)
    signs.append(-sign)  # c going down counts as "good" (+1)
    hows.append(how)
    for (sphere, obstacle), g in zip(contacts, groups):
        if g == mo.g1 or g == mo.g2:
            continue
        sg, how = classify(lambda step: contact_gap(P, A, sphere, obstacle, mo.apply(P[sphere], step / scale)))
        signs.append(sg)  # the gap opening is good
        hows.append(how)
    if min(signs) < 0:
        verdict = False  # c rises or a contact closes: decisive whatever else is undecided
    elif min(signs) == 0:
        verdict = None
    else:
        verdict = True
    order = "undecided" if verdict is None else ("second" if "second" in hows else "first")
    return {"allowed": verdict, "steep": steep, "order": order,
            "margin": 1.0 if verdict is not None else 0.0}


def select(c, P, A, contacts):
    """Twin of ``motion.select`` on a body with centre ``c``, spheres ``P``/``A`` and contacts
    ``[(sphere, obstacle), ...]`` (``obstacle`` as in :func:`contact_gap`; sphere obstacles of
    the same centre form one pivot). Returns ``(best, verdicts)``: the steepest allowed motion
    (``None`` when none is) and every candidate with its verdict."""
    pivots, keys, groups = [], [], []
    for sphere, ob in contacts:
        key = (ob[0], tuple(np.round(np.asarray(ob[1], float), 12)), float(ob[2]))
        if key not in keys:
            keys.append(key)
            pivots.append((ob[0], np.asarray(ob[1], float)))
        groups.append(keys.index(key))
    verdicts = []
    for mo in candidate_motions(c, pivots):
        verdicts.append((mo, judge(mo, c, P, A, contacts, groups)))
    allowed = [(v["steep"], i) for i, (mo, v) in enumerate(verdicts) if v["allowed"]]
    best = verdicts[min(allowed)[1]][0] if allowed else None
    return best, verdicts, pivots, groups


def touching_pairs(query, q_rad, targets, t_rad, box, per, slack):
    """Every (query i, target j, image shift) with |q_i - (t_j + shift)| <= slack (r_i + r_j), by
    trying every pair and every image shift up to the largest reach plus one box length (slow
    twin of ``sdbd.verify._touching_pairs``). Returns a sorted list of ``(i, j, x, y, z)``."""
    out = []
    reach = slack * (max(q_rad) + max(t_rad))
    kx_max, ky_max = (int(np.ceil(reach / box[a])) + 1 if per[a] else 0 for a in (0, 1))
    shifts = [(kx * box[0], ky * box[1]) for kx in range(-kx_max, kx_max + 1) for ky in range(-ky_max, ky_max + 1)]
    for i in range(len(query)):
        for j in range(len(targets)):
            for sx, sy in shifts:
                p = np.array([targets[j, 0] + sx, targets[j, 1] + sy, targets[j, 2]])
                if np.linalg.norm(query[i] - p) <= slack * (q_rad[i] + t_rad[j]):
                    out.append((i, j, p[0], p[1], p[2]))
    return sorted(out)


# ------------------------------------------------------------------ packing contacts
def packing_contacts(coff, other, n_fixed, k_sphere, k_fixed, k_wall):
    """Twin of ``spheres.packing_contacts``: the sphere-body and contact columns by whole-array
    numpy, ``(body, offset, sphere, index, kind)``."""
    other = np.asarray(other, dtype=np.int64)
    body = np.arange(len(coff) - 1, dtype=np.int64)
    offset = np.asarray(coff, dtype=np.int64)
    sphere = np.repeat(np.arange(len(coff) - 1), np.diff(coff))
    kind = np.where(other < 0, k_wall, np.where(other < n_fixed, k_fixed, k_sphere))
    index = np.where(other < 0, -1 - other, np.where(other < n_fixed, other, other - n_fixed))
    return body, offset, sphere, index, kind
