"""Tests of sdbd.templates: union mass properties, built-in shapes, spec parsing, I/O."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy import integrate

from sdbd import templates as T
from sdbd.templates import (
    Template,
    contained_spheres,
    agglomerate,
    cube,
    parse_shape,
    rod,
    sphere,
    spiky,
    tetrapod,
)

BALL = 4.0 * math.pi / 3.0


# --------------------------------------------------------------------------------------------
# independent reference: integrate the union exactly along z lines, midpoint rule in (x, y)
# --------------------------------------------------------------------------------------------


def ray_moments(centers, radii, n=400, chunk=100_000):
    """[∫1, ∫x, ∫y, ∫z, ∫xx, ∫yy, ∫zz, ∫xy, ∫xz, ∫yz] over the union of balls.

    For each vertical line on an n x n midpoint grid over the bounding box, the union of the
    chords is computed exactly (sweep over chords sorted by their lower end) and z, z² are
    integrated in closed form along it.  Written independently of sdbd.templates.
    """
    c = np.asarray(centers, float)
    a = np.asarray(radii, float)
    lo = (c - a[:, None]).min(0)
    hi = (c + a[:, None]).max(0)
    hx = (hi[0] - lo[0]) / n
    hy = (hi[1] - lo[1]) / n
    xs = lo[0] + (np.arange(n) + 0.5) * hx
    ys = lo[1] + (np.arange(n) + 0.5) * hy
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    X, Y = X.ravel(), Y.ravel()
    out = np.zeros(10)
    for s in range(0, len(X), chunk):
        x, y = X[s : s + chunk], Y[s : s + chunk]
        h2 = a[None, :] ** 2 - (x[:, None] - c[None, :, 0]) ** 2 - (y[:, None] - c[None, :, 1]) ** 2
        hit = h2 > 0
        h = np.sqrt(np.where(hit, h2, 0.0))
        z0 = np.where(hit, c[None, :, 2] - h, -1e300)
        z1 = np.where(hit, c[None, :, 2] + h, -1e300)
        order = np.argsort(z0, axis=1)
        z0 = np.take_along_axis(z0, order, 1)
        z1 = np.take_along_axis(z1, order, 1)
        covered = np.maximum.accumulate(z1, axis=1)
        covered = np.concatenate([np.full((len(x), 1), -1e300), covered[:, :-1]], axis=1)
        start = np.maximum(z0, covered)
        seg = z1 > start
        start = np.where(seg, start, 0.0)
        end = np.where(seg, z1, 0.0)
        L = (end - start).sum(1)
        Z1 = ((end**2 - start**2) / 2).sum(1)
        Z2 = ((end**3 - start**3) / 3).sum(1)
        out += [
            L.sum(), (x * L).sum(), (y * L).sum(), Z1.sum(),
            (x * x * L).sum(), (y * y * L).sum(), Z2.sum(),
            (x * y * L).sum(), (x * Z1).sum(), (y * Z1).sum(),
        ]
    return out * hx * hy


def ref_properties(centers, radii, n=400):
    """(volume, com, inertia about com) from the ray integrator."""
    m = ray_moments(centers, radii, n)
    V = m[0]
    g = m[1:4] / V
    S = np.array([[m[4], m[7], m[8]], [m[7], m[5], m[9]], [m[8], m[9], m[6]]])
    Sc = S - V * np.outer(g, g)
    return V, g, np.trace(Sc) * np.eye(3) - Sc


def lens_volume_closed_form(a, b, d):
    """Textbook volume of the intersection of two balls (e.g. MathWorld, Sphere-Sphere
    Intersection)."""
    return math.pi * (a + b - d) ** 2 * (d * d + 2 * d * b - 3 * b * b + 2 * d * a + 6 * a * b - 3 * a * a) / (12 * d)


# --------------------------------------------------------------------------------------------
# closed forms
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("R,h", [(1.0, 0.1), (1.0, 0.7), (1.0, 1.0), (1.3, 1.9), (0.4, 0.8)])
def test_cap_moments_against_quadrature(R, h):
    v, first, axial, transverse = T._cap_moments(R, h)
    t = R - h
    area = lambda x: math.pi * (R * R - x * x)
    assert v == pytest.approx(integrate.quad(area, t, R)[0], rel=1e-12)
    assert first == pytest.approx(integrate.quad(lambda x: x * area(x), t, R)[0], rel=1e-10, abs=1e-14)
    assert axial == pytest.approx(integrate.quad(lambda x: x * x * area(x), t, R)[0], rel=1e-12)
    # transverse: ∫∫∫ y² over the cap as a genuine triple integral (no disc formula)
    tr = integrate.tplquad(
        lambda z, y, x: y * y,
        t, R,
        lambda x: -math.sqrt(max(R * R - x * x, 0.0)), lambda x: math.sqrt(max(R * R - x * x, 0.0)),
        lambda x, y: -math.sqrt(max(R * R - x * x - y * y, 0.0)),
        lambda x, y: math.sqrt(max(R * R - x * x - y * y, 0.0)),
    )[0]
    assert transverse == pytest.approx(tr, rel=1e-7)


@pytest.mark.parametrize("d", [0.2, 0.5, 0.9, 0.999])
def test_two_equal_overlapping_spheres_lens(d):
    a = 0.5
    t = Template([[0, 0, 0], [d, 0, 0]], a)
    assert t.volume_error == 0 and t.com_error == 0
    lens = math.pi * (4 * a + d) * (2 * a - d) ** 2 / 12
    assert lens == pytest.approx(lens_volume_closed_form(a, a, d), rel=1e-12)
    assert t.volume == pytest.approx(2 * BALL * a**3 - lens, rel=1e-12)
    # symmetric: centre of mass at the midpoint
    np.testing.assert_allclose(t.centers, [[-d / 2, 0, 0], [d / 2, 0, 0]], atol=1e-14)
    # inertia against the independent integrator; diagonal, two equal transverse values
    V, g, I = ref_properties(t.centers, t.radii, n=600)
    assert abs(V - t.volume) < 1e-5 * V
    np.testing.assert_allclose(t.inertia, I, atol=2e-5 * np.trace(I))
    assert t.inertia[1, 1] == pytest.approx(t.inertia[2, 2], rel=1e-12)
    assert np.count_nonzero(np.abs(t.inertia - np.diag(np.diag(t.inertia))) > 1e-15) == 0


def test_two_unequal_spheres_volume_com_inertia():
    c = np.array([[0.1, 0.2, 0.3], [0.7, 0.5, 0.1]])
    r = np.array([0.5, 0.4])
    t = Template(c, r)
    d = float(np.linalg.norm(c[1] - c[0]))
    expected = BALL * (r**3).sum() - lens_volume_closed_form(r[0], r[1], d)
    assert t.volume == pytest.approx(expected, rel=1e-12)
    V, g, I = ref_properties(c, r, n=800)
    # stored centres are relative to the com: com = original centre - stored centre
    com = c[0] - t.centers[0]
    np.testing.assert_allclose(com, g, atol=1e-5)
    np.testing.assert_allclose(t.inertia, I, atol=1e-5 * np.trace(I))
    # and not the radius-cubed weighted mean of the centres
    naive = (r[:, None] ** 3 * c).sum(0) / (r**3).sum()
    assert np.linalg.norm(naive - com) > 1e-3


def test_sphere_inside_sphere():
    # the union's mass properties are right, but a template refuses the inner sphere (a
    # second pivot at one place)
    from sdbd.templates import _union_mass_properties

    c, r = np.array([[0.0, 0, 0], [0.2, 0.1, 0]]), np.array([1.0, 0.3])
    props = _union_mass_properties(c, r, 1 << 12, 2, 0)
    assert props["volume"] == pytest.approx(BALL, rel=1e-14)
    np.testing.assert_allclose(props["com"], 0, atol=1e-15)
    np.testing.assert_allclose(props["inertia"], 0.4 * BALL * np.eye(3), rtol=1e-13)
    with pytest.raises(ValueError, match="sphere 1 inside sphere 0"):
        Template(c, r)


def test_non_overlapping_rod_sum_formula():
    a, k, s = 0.5, 5, 1.3
    t = rod(k, spacing=s)
    m1 = BALL * a**3
    assert t.volume == pytest.approx(k * m1, rel=1e-14)
    x = (np.arange(k) - 2) * s
    np.testing.assert_allclose(t.centers[:, 0], x, atol=1e-14)
    expected = np.diag([k * 0.4 * m1 * a**2, k * 0.4 * m1 * a**2 + m1 * (x**2).sum(),
                        k * 0.4 * m1 * a**2 + m1 * (x**2).sum()])
    np.testing.assert_allclose(t.inertia, expected, rtol=1e-13, atol=1e-15)


def test_single_sphere_inertia_and_recentring():
    a = 0.7
    t = Template([[3.0, -2.0, 5.0]], [a])
    m = BALL * a**3
    assert t.is_sphere and t.n_spheres == 1
    assert t.volume == pytest.approx(m, rel=1e-15)
    np.testing.assert_array_equal(t.centers, [[0.0, 0.0, 0.0]])
    np.testing.assert_allclose(t.inertia, 0.4 * m * a * a * np.eye(3), rtol=1e-14)
    assert t.bounding_radius == a and t.extent == 2 * a


# --------------------------------------------------------------------------------------------
# random pairwise-only aggregates against the independent integrator
# --------------------------------------------------------------------------------------------


def _pairwise_triple(c, r):
    m = len(r)
    ov = np.linalg.norm(c[:, None] - c[None], axis=2) < (r[:, None] + r[None]) * (1 - 1e-9)
    np.fill_diagonal(ov, False)
    return any(ov[i, j] and ov[j, k] and ov[i, k]
               for i in range(m) for j in range(i + 1, m) for k in range(j + 1, m)), ov.any()


@st.composite
def chains(draw):
    k = draw(st.integers(2, 4))
    radii = np.array([draw(st.floats(0.25, 1.0)) for _ in range(k)])
    pts = [np.zeros(3)]
    for i in range(1, k):
        u = draw(st.floats(0.2, 1.1))  # centre distance / (a + b); < |a-b|/(a+b) nests
        th = draw(st.floats(0.0, math.pi))
        ph = draw(st.floats(0.0, 2 * math.pi))
        e = np.array([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)])
        pts.append(pts[-1] + u * (radii[i - 1] + radii[i]) * e)
    return np.array(pts), radii


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(chains())
def test_pairwise_only_aggregates_against_ray_integration(geom):
    c, r = geom
    triple, any_overlap = _pairwise_triple(c, r)
    assume(any_overlap and not triple)
    if len(contained_spheres(c, r)):  # a nested chain: refused, not measured
        with pytest.raises(ValueError, match="inside sphere"):
            Template(c, r)
        return
    t = Template(c, r)
    assert t.volume_error == 0.0  # exact path
    V, g, I = ref_properties(c, r, n=400)
    scale = float(r.max())
    assert abs(t.volume - V) < 2e-4 * V
    com = c[0] - t.centers[0]
    np.testing.assert_allclose(com, g, atol=2e-4 * scale)
    np.testing.assert_allclose(t.inertia, I, atol=5e-4 * np.trace(I))
    # the union is smaller than the sum of balls
    assert t.volume < BALL * (r**3).sum()


# --------------------------------------------------------------------------------------------
# triple overlaps: quasi-Monte-Carlo path
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def triple_geometry():
    c, r = T._agglomerate_geometry(8, 1.0, 3, 0.3, 0.35)
    assert _pairwise_triple(c, r)[0]
    fine = ref_properties(c, r, n=1000)
    coarse = ref_properties(c, r, n=500)
    grid_tol_v = abs(fine[0] - coarse[0])
    grid_tol_g = float(np.linalg.norm(fine[1] - coarse[1]))
    return c, r, fine, grid_tol_v, grid_tol_g


def test_triple_overlap_qmc_within_stated_error(triple_geometry):
    c, r, (V, g, I), tol_v, tol_g = triple_geometry
    t = Template(c, r, n_samples=4096)
    assert t.volume_error > 0 and t.com_error > 0
    assert t.volume_error < 1e-3 * t.volume
    assert tol_v < t.volume_error  # the reference is finer than what it checks
    assert abs(t.volume - V) < 4 * t.volume_error + tol_v
    com = c[0] - t.centers[0]
    assert np.linalg.norm(com - g) < 4 * t.com_error + tol_g
    np.testing.assert_allclose(t.inertia, I, atol=2e-3 * np.trace(I))
    # the exact pairwise formula would be wrong here: it double-subtracts triple regions
    pair = sum(T._lens_volume(r[i], r[j], np.linalg.norm(c[i] - c[j]))
               for i in range(8) for j in range(i + 1, 8))
    assert abs(BALL * (r**3).sum() - pair - V) > 20 * t.volume_error


def test_qmc_error_is_honest(triple_geometry):
    """Over independent seeds the normalised deviations have unit scale."""
    c, r, (V, g, I), tol_v, tol_g = triple_geometry
    z = []
    for seed in range(12):
        t = Template(c, r, n_samples=2048, qmc_seed=seed)
        z.append((t.volume - V) / t.volume_error)
    rms = float(np.sqrt(np.mean(np.square(z))))
    assert 0.3 < rms < 2.5, z


def test_qmc_default_accuracy_50_sphere_agglomerate():
    t = agglomerate(50)
    assert t.volume_error > 0
    assert t.volume_error / t.volume < 1e-4
    assert t.com_error < 1e-3


def test_qmc_deterministic_and_seeded(triple_geometry):
    c, r = triple_geometry[:2]
    a = Template(c, r, n_samples=2048)
    b = Template(c, r, n_samples=2048)
    other = Template(c, r, n_samples=2048, qmc_seed=1)
    assert a.volume == b.volume
    np.testing.assert_array_equal(a.centers, b.centers)
    np.testing.assert_array_equal(a.inertia, b.inertia)
    assert other.volume != a.volume


def test_qmc_translation_invariant_and_idempotent(triple_geometry):
    c, r = triple_geometry[:2]
    t = Template(c, r, n_samples=2048)
    moved = Template(c + [7.0, -3.0, 11.0], r, n_samples=2048)
    again = Template(t.centers, t.radii, n_samples=2048)
    for u in (moved, again):
        np.testing.assert_allclose(u.centers, t.centers, rtol=0, atol=1e-13)
        assert u.volume == pytest.approx(t.volume, rel=1e-13)


def test_recentred_com_is_origin_independently(triple_geometry):
    for t in (rod(3, spacing=0.6), tetrapod(2), Template(*triple_geometry[:2])):
        V, g, _ = ref_properties(t.centers, t.radii, n=600)
        assert np.linalg.norm(g) < 4 * t.com_error + 2e-5 * t.bounding_radius


def test_large_agglomerate_works():
    t = agglomerate(400, seed=2)
    assert t.n_spheres == 400
    assert 0 < t.volume_error < 1e-4 * t.volume
    assert t.volume < BALL * (t.radii**3).sum()


# --------------------------------------------------------------------------------------------
# the Template object
# --------------------------------------------------------------------------------------------


def test_properties_read_only():
    t = rod(3)
    for arr in (t.centers, t.radii, t.inertia):
        assert not arr.flags.writeable
        with pytest.raises(ValueError):
            arr[0] = 1.0
    with pytest.raises(AttributeError):
        t.volume = 3.0


def test_input_arrays_are_copied():
    c = np.array([[0.0, 0, 0], [2.0, 0, 0]])
    t = Template(c, [0.5, 0.5])
    c[0, 0] = 100.0
    assert t.centers[0, 0] == -1.0


@pytest.mark.parametrize(
    "centers,radii,match",
    [
        (np.zeros((0, 3)), np.zeros(0), "empty"),
        ([[0, 0, np.nan]], [1.0], "NaN or inf"),
        ([[0, 0, np.inf]], [1.0], "NaN or inf"),
        ([[0, 0, 0]], [np.nan], "NaN or inf"),
        ([[0, 0, 0]], [0.0], "> 0"),
        ([[0, 0, 0], [1, 1, 1]], [1.0, -0.5], "> 0"),
        ([0, 0, 0], [1.0], r"shape \(m, 3\)"),
        ([[0, 0]], [1.0], r"shape \(m, 3\)"),
        ([[0, 0, 0]], [1.0, 2.0], r"shape \(1,\)"),
        ([[0, 0, 0]], [[1.0]], r"shape \(1,\)"),
        ([["a", 0, 0]], [1.0], "numeric"),
    ],
)
def test_validation_errors(centers, radii, match):
    with pytest.raises(ValueError, match=match):
        Template(centers, radii)


def test_scalar_radius_and_name():
    t = Template([[0, 0, 0], [3, 0, 0]], 0.5, name="pair")
    np.testing.assert_array_equal(t.radii, [0.5, 0.5])
    assert t.name == "pair" and "pair" in repr(t)
    assert Template([[0, 0, 0]], 1.0).name == "custom"


def test_bounding_radius_and_extent():
    t = rod(3)
    assert t.bounding_radius == pytest.approx(1.5)
    assert t.extent == pytest.approx(3.0)
    t = Template([[0, 0, 0], [1, 0, 0]], [1.0, 0.1])
    assert t.extent == pytest.approx(2.1)  # the small sphere sticks out by 0.1
    with pytest.raises(ValueError, match="sphere 1 inside sphere 0"):
        Template([[0, 0, 0], [0.5, 0, 0]], [1.0, 0.1])  # the small sphere is inside the big one


def test_scaled():
    t = rod(3, spacing=0.7)
    s = t.scaled(2.5)
    assert s.volume == pytest.approx(t.volume * 2.5**3, rel=1e-14)
    np.testing.assert_allclose(s.inertia, t.inertia * 2.5**5, rtol=1e-14)
    np.testing.assert_allclose(s.centers, t.centers * 2.5)
    ref = rod(3, spacing=0.7, diameter=2.5)
    assert s.volume == pytest.approx(ref.volume, rel=1e-13)
    np.testing.assert_allclose(s.inertia, ref.inertia, rtol=1e-12, atol=1e-14)
    assert s.extent == pytest.approx(2.5 * t.extent)
    for bad in (0, -1, np.nan, np.inf, "x"):
        with pytest.raises(ValueError, match="scale factor"):
            t.scaled(bad)


def test_dict_round_trip(triple_geometry):
    for t in (spiky(2), Template(*triple_geometry[:2], n_samples=2048)):
        d = json.loads(json.dumps(t.to_dict()))
        u = Template.from_dict(d)
        np.testing.assert_array_equal(u.centers, t.centers)
        np.testing.assert_array_equal(u.radii, t.radii)
        np.testing.assert_array_equal(u.inertia, t.inertia)
        assert (u.volume, u.volume_error, u.com_error, u.name) == (
            t.volume, t.volume_error, t.com_error, t.name)
    # geometry only: recomputed
    u = Template.from_dict({"centers": [[0, 0, 0], [0, 0, 1]], "radii": [0.5, 0.5]})
    assert u.volume == pytest.approx(2 * BALL / 8)
    with pytest.raises(ValueError, match="centers"):
        Template.from_dict({"radii": [1.0]})


def test_from_csv(tmp_path):
    p = tmp_path / "pair.csv"
    p.write_text("0,0,0,0.5\n1.5,0,0,0.5\n")
    t = Template.from_csv(p)
    assert t.name == "pair" and t.n_spheres == 2
    np.testing.assert_allclose(t.centers[:, 0], [-0.75, 0.75])
    q = tmp_path / "hdr.csv"
    q.write_text("# a comment\nr, z, y, x\n0.5, 0, 0, 0\n0.25, 0, 0, 2\n")
    t = Template.from_csv(q)
    np.testing.assert_allclose(t.radii, [0.5, 0.25])
    assert t.centers[1, 0] - t.centers[0, 0] == pytest.approx(2.0)
    w = tmp_path / "ws.txt"
    w.write_text("x y z radius\n0 0 0 1\n")
    assert Template.from_csv(w).volume == pytest.approx(BALL)
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z\n0,0,0\n")
    with pytest.raises(ValueError, match="lacks column"):
        Template.from_csv(bad)
    bad.write_text("0,0,0,1\n0,0\n")
    with pytest.raises(ValueError, match="line 2"):
        Template.from_csv(bad)
    bad.write_text("\n# nothing\n")
    with pytest.raises(ValueError, match="empty"):
        Template.from_csv(bad)
    bad.write_text("0,0,0,-1\n")
    with pytest.raises(ValueError, match="> 0"):
        Template.from_csv(bad)


# --------------------------------------------------------------------------------------------
# built-in shapes
# --------------------------------------------------------------------------------------------


def _nn_distances(t):
    d = np.linalg.norm(t.centers[:, None] - t.centers[None], axis=2)
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1)


def test_sphere():
    t = sphere(2.0)
    assert t.n_spheres == 1 and t.radii[0] == 1.0 and t.name == "sphere"


@pytest.mark.parametrize("k", [1, 2, 3, 7])
def test_rod(k):
    t = rod(k, diameter=0.8)
    assert t.n_spheres == k and t.name == f"rod:{k}"
    np.testing.assert_allclose(np.diff(t.centers[:, 0]), 0.8)
    np.testing.assert_array_equal(t.centers[:, 1:], 0.0)
    assert t.volume_error == 0
    assert rod(k, spacing=0.5).name == (f"rod:{k}:0.5")
    np.testing.assert_allclose(np.diff(rod(k, spacing=0.5).centers[:, 0]), 0.5)


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_spiky(n):
    t = spiky(n)
    assert t.n_spheres == 6 * n - 5
    if n > 1:
        np.testing.assert_allclose(_nn_distances(t), 1.0)
    # every sphere on a coordinate axis, arms reach (n-1) diameters
    assert np.all(np.count_nonzero(np.abs(t.centers) > 1e-12, axis=1) <= 1)
    assert np.abs(t.centers).max() == pytest.approx(n - 1)
    assert t.volume == pytest.approx((6 * n - 5) * BALL / 8, rel=1e-13)
    np.testing.assert_allclose(t.inertia, t.inertia[0, 0] * np.eye(3), rtol=1e-13)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_cube(n):
    t = cube(n, diameter=2.0)
    assert t.n_spheres == n**3 - max(n - 2, 0) ** 3
    if n > 1:
        np.testing.assert_allclose(_nn_distances(t), 2.0)
        # every sphere on the shell of the cube of half-side (n-1)
        assert np.allclose(np.abs(t.centers).max(axis=1), n - 1)
    assert len(np.unique(np.round(t.centers, 9), axis=0)) == t.n_spheres


@pytest.mark.parametrize("k", [0, 1, 2, 4])
def test_tetrapod(k):
    t = tetrapod(k)
    assert t.n_spheres == 1 + 4 * k
    if k:
        np.testing.assert_allclose(_nn_distances(t), 1.0)
        tips = t.centers[np.linalg.norm(t.centers, axis=1) > k - 0.5]
        assert len(tips) == 4
        u = tips / np.linalg.norm(tips, axis=1, keepdims=True)
        cosines = (u @ u.T)[np.triu_indices(4, 1)]
        np.testing.assert_allclose(cosines, -1.0 / 3.0, atol=1e-12)
        assert t.volume_error == 0
    np.testing.assert_allclose(t.centers[0], 0.0, atol=1e-12)


def test_agglomerate_construction_rules():
    k, d, p, o = 30, 1.0, 0.3, 0.2
    t = agglomerate(k, diameter=d, seed=5, polydispersity=p, overlap=o)
    c, r = t.centers, t.radii
    assert t.n_spheres == k
    assert np.all(r >= d / 2 * (1 - p)) and np.all(r <= d / 2 * (1 + p))
    assert len(np.unique(r)) == k  # polydisperse
    dist = np.linalg.norm(c[:, None] - c[None], axis=2)
    lim = (r[:, None] + r[None]) * (1 - o)
    iu = np.triu_indices(k, 1)
    assert np.all(dist[iu] >= lim[iu] * (1 - 1e-9))
    # each sphere after the first sits at exactly the stick distance from an earlier one
    for i in range(1, k):
        assert np.min(np.abs(dist[i, :i] - lim[i, :i])) < 1e-9


def test_agglomerate_deterministic_from_seed():
    a, b, c = agglomerate(20, seed=7), agglomerate(20, seed=7), agglomerate(20, seed=8)
    np.testing.assert_array_equal(a.centers, b.centers)
    np.testing.assert_array_equal(a.radii, b.radii)
    assert a.volume == b.volume
    assert not np.array_equal(a.radii, c.radii)
    s = parse_shape("agglomerate:20:7")
    np.testing.assert_array_equal(s.centers, a.centers)
    np.testing.assert_array_equal(parse_shape("agglomerate:20", seed=7).radii, a.radii)
    assert s.name == "agglomerate:20:7"


def test_agglomerate_monodisperse_touching_is_exact():
    t = agglomerate(12, polydispersity=0.0, overlap=0.0, seed=1)
    np.testing.assert_allclose(t.radii, 0.5)
    assert t.volume_error == 0.0
    assert t.volume == pytest.approx(12 * BALL / 8, rel=1e-9)


@pytest.mark.parametrize(
    "spec,n",
    [("sphere", 1), ("rod:2", 2), ("rod:3:0.5", 3), ("spiky:3", 13), ("cube:3", 26),
     ("tetrapod:2", 9), ("agglomerate:6", 6), (" rod:4 ", 4), ("rod:2:1e-1", 2)],
)
def test_parse_shape(spec, n):
    t = parse_shape(spec, diameter=2.0)
    assert t.n_spheres == n
    assert t.name == spec.strip()
    np.testing.assert_allclose(t.radii.mean(), 1.0, rtol=0.35)


def test_parse_shape_spacing_and_diameter():
    t = parse_shape("rod:3:0.5", diameter=2.0)
    np.testing.assert_allclose(np.diff(t.centers[:, 0]), 1.0)
    np.testing.assert_allclose(t.radii, 1.0)


@pytest.mark.parametrize(
    "spec,match",
    [
        ("rdo:3", r"unknown shape 'rdo:3'; known: sphere, rod:K\[:S\]"),
        ("", "unknown shape"),
        ("Sphere", "unknown shape"),
        ("rod", "malformed shape spec 'rod'; expected rod:K"),
        ("rod:", "malformed"),
        ("rod:x", "malformed"),
        ("rod:3:", "malformed"),
        ("rod:3:0.5:1", "malformed"),
        ("rod:-3", "malformed"),
        ("spiky:2.5", "malformed"),
        ("sphere:2", "malformed"),
        ("agglomerate:3:x", "malformed"),
        ("rod:0", "bad shape spec 'rod:0'.*>= 1"),
        ("rod:3:0", "bad shape spec.*spacing"),
        ("cube:0", ">= 1"),
        ("spiky:0", ">= 1"),
    ],
)
def test_parse_shape_errors(spec, match):
    with pytest.raises(ValueError, match=match):
        parse_shape(spec)


def test_builtin_argument_errors():
    with pytest.raises(ValueError, match="diameter"):
        sphere(0)
    with pytest.raises(ValueError, match="diameter"):
        rod(2, diameter=np.nan)
    with pytest.raises(ValueError, match="spacing"):
        rod(2, spacing=-1)
    with pytest.raises(ValueError, match="integer"):
        rod(2.5)
    with pytest.raises(ValueError, match="integer"):
        cube(True)
    with pytest.raises(ValueError, match="polydispersity"):
        agglomerate(3, polydispersity=1.0)
    with pytest.raises(ValueError, match="overlap"):
        agglomerate(3, overlap=-0.1)
    with pytest.raises(ValueError, match="str"):
        parse_shape(3)
