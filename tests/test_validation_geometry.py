"""Exact volume kernels against closed forms and brute-force sampling."""

import numpy as np
import pytest

from validation.lib import geometry as geo
from validation.lib.union import OverlapCorrection, overlap_pairs


def _grid_volume(inside, lo, hi, n=110):
    """Midpoint-grid volume of {inside(p)} in the box [lo, hi]."""
    axes = [lo[k] + (hi[k] - lo[k]) * (np.arange(n) + 0.5) / n for k in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    p = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    return inside(p).mean() * np.prod(np.subtract(hi, lo))


def test_caps_sum_to_sphere_and_match_closed_form():
    r = 0.7
    edges = np.array([-1.0, -0.3, 0.0, 0.2, 0.69, 1.0])
    out = np.zeros(edges.size - 1)
    geo.zbin_volumes(np.array([0.0]), np.array([r]), np.ones(1), edges, out)
    assert out.sum() == pytest.approx(4 / 3 * np.pi * r**3, rel=1e-14)
    assert out[1] == pytest.approx(geo.sphere_slab_volume(0.0, r, -0.3, 0.0), rel=1e-14)
    # hemisphere
    assert out[2:].sum() == pytest.approx(2 / 3 * np.pi * r**3, rel=1e-14)


def test_slab_cut_through_spheres_matches_brute_force_sampling():
    rng = np.random.default_rng(3)
    c = rng.uniform(-0.5, 0.5, (6, 3))
    r = rng.uniform(0.2, 0.5, 6)
    z0, z1 = -0.13, 0.21
    exact = geo.sphere_slab_volume(c[:, 2], r, z0, z1).sum()
    P = rng.uniform([-1.1, -1.1, z0], [1.1, 1.1, z1], (800_000, 3))
    hit = np.zeros(len(P), bool)
    counts = np.zeros(len(P))
    for ci, ri in zip(c, r):
        counts += np.sum((P - ci) ** 2, axis=1) < ri * ri
    vbox = 2.2 * 2.2 * (z1 - z0)
    mc = counts.mean() * vbox  # sum of individual sphere volumes (overlaps counted twice)
    se = counts.std() / np.sqrt(len(P)) * vbox
    assert abs(exact - mc) < 4 * se
    del hit


@pytest.mark.parametrize("seed", range(5))
def test_sphere_box_quadrature_matches_grid(seed):
    rng = np.random.default_rng(seed)
    c = rng.uniform(-0.3, 0.3, 3)
    r = 0.5
    rect = [-0.2, 0.35, -0.45, 0.1]
    z0, z1 = -0.25, 0.3
    v = geo.rect_zbin_volumes(c[None], np.array([r]), np.ones(1), np.array([z0, z1]), rect)[0]
    g = _grid_volume(lambda p: np.sum((p - c) ** 2, axis=1) <= r * r,
                     [rect[0], rect[2], z0], [rect[1], rect[3], z1])
    assert v == pytest.approx(g, rel=6e-4)


def test_quadrature_reduces_to_caps_without_lateral_cut_and_is_additive():
    rng = np.random.default_rng(1)
    c = rng.uniform(0, 1, (50, 3))
    r = rng.uniform(0.05, 0.3, 50)
    edges = np.linspace(-0.5, 1.5, 9)
    caps = np.zeros(8)
    geo.zbin_volumes(c[:, 2].copy(), r, np.ones(50), edges, caps)
    big = geo.rect_zbin_volumes(c, r, np.ones(50), edges, [-np.inf, np.inf, -np.inf, np.inf])
    np.testing.assert_allclose(big, caps, rtol=1e-12, atol=1e-15)
    # four quadrants add up to the whole
    q = sum(geo.rect_zbin_volumes(c, r, np.ones(50), edges, rc) for rc in
            ([-9, 0.4, -9, 0.6], [0.4, 9, -9, 0.6], [-9, 0.4, 0.6, 9], [0.4, 9, 0.6, 9]))
    np.testing.assert_allclose(q, caps, rtol=1e-11, atol=1e-14)
    # disk + annuli
    disk = geo.disk_zbin_volumes(c, r, np.ones(50), edges, (0.5, 0.5, 0.35))
    rings = geo.annulus_rbin_volumes(c, r, np.ones(50), [0.0, 0.1, 0.35], -0.5, 1.5,
                                     axis=(0.5, 0.5))
    assert disk.sum() == pytest.approx(rings.sum(), rel=1e-11)


def test_sphere_cylinder_matches_grid():
    c = np.array([0.3, 0.1, 0.05])
    r = 0.4
    v = geo.disk_zbin_volumes(c[None], np.array([r]), np.ones(1), np.array([-0.2, 0.3]),
                              (0.0, 0.0, 0.5))[0]
    g = _grid_volume(lambda p: (np.sum((p - c) ** 2, axis=1) <= r * r)
                     & (p[:, 0] ** 2 + p[:, 1] ** 2 <= 0.25), [-0.5, -0.5, -0.2], [0.5, 0.5, 0.3])
    assert v == pytest.approx(g, rel=8e-4)


def test_lens_volume_closed_form():
    # equal spheres: V = π (4r + d)(2r - d)² / 12
    r, d = 0.5, 0.6
    assert geo.lens_volume(r, r, d) == pytest.approx(np.pi * (4 * r + d) * (2 * r - d) ** 2 / 12)
    assert geo.lens_volume(0.5, 0.2, 0.1) == pytest.approx(4 / 3 * np.pi * 0.2**3)
    assert geo.lens_volume(0.5, 0.5, 1.0) == 0.0


def test_dimer_union_volume_exact_and_qmc_split_with_stated_error():
    r, d = 0.5, 0.6
    exact = 2 * 4 / 3 * np.pi * r**3 - np.pi * (4 * r + d) * (2 * r - d) ** 2 / 12
    c = np.array([[0.0, 0.0, 0.0], [d, 0.0, 0.0]])
    oc = OverlapCorrection(c, np.full(2, r), np.zeros(2, int), [10, 10], [False, False])
    # one bin containing the whole lens: exact
    edges = np.array([-1.0, 1.0])
    base = np.zeros(1)
    geo.zbin_volumes(c[:, 2].copy(), np.full(2, r), np.ones(2), edges, base)
    delta, var = oc.zbins(edges)
    assert base[0] + delta[0] == pytest.approx(exact, rel=1e-14)
    assert var[0] == 0.0 and oc.n_exact == 1
    # a slab cutting the lens: exact total, QMC split, error stated, vs brute force
    edges = np.array([-1.0, 0.1, 1.0])
    base = np.zeros(2)
    geo.zbin_volumes(c[:, 2].copy(), np.full(2, r), np.ones(2), edges, base)
    delta, var = oc.zbins(edges)
    vol = base + delta
    assert vol.sum() == pytest.approx(exact, rel=1e-13)
    assert np.all(var > 0)
    rng = np.random.default_rng(0)
    P = rng.uniform([-0.5, -0.5, -0.5], [1.1, 0.5, 0.1], (800_000, 3))
    inside = (np.sum((P - c[0]) ** 2, 1) < r * r) | (np.sum((P - c[1]) ** 2, 1) < r * r)
    brute = inside.mean() * 1.6 * 1.0 * 0.6
    brute_se = inside.std() / np.sqrt(len(P)) * 0.96
    assert abs(vol[0] - brute) < 4 * np.hypot(np.sqrt(var[0]), brute_se)


def test_trimer_union_qmc_within_stated_error():
    c = np.array([[0, 0, 0.0], [0.6, 0, 0], [0.3, 0.4, 0]])
    r = np.full(3, 0.5)
    oc = OverlapCorrection(c, r, np.zeros(3, int), [10, 10], [False, False], n_qmc=4096, seed=1)
    edges = np.array([-1.0, 1.0])
    base = np.zeros(1)
    geo.zbin_volumes(c[:, 2].copy(), r, np.ones(3), edges, base)
    delta, var = oc.zbins(edges)
    rng = np.random.default_rng(0)
    P = rng.uniform([-0.5, -0.5, -0.5], [1.1, 0.9, 0.5], (800_000, 3))
    inside = np.zeros(len(P), bool)
    for x in c:
        inside |= np.sum((P - x) ** 2, 1) < 0.25
    brute = inside.mean() * 1.6 * 1.4
    se = np.hypot(np.sqrt(var[0]), inside.std() / np.sqrt(len(P)) * 1.6 * 1.4)
    assert oc.n_qmc == 1 and var[0] > 0
    assert abs(base[0] + delta[0] - brute) < 4 * se


def test_overlap_pairs_only_within_bodies():
    c = np.array([[0, 0, 0.0], [0.5, 0, 0], [0.9, 0, 0], [5, 5, 5]])
    off, earlier = overlap_pairs(c, np.full(4, 0.5), np.array([0, 0, 1, 2]))
    assert list(off) == [0, 0, 1, 1, 1]
    assert list(earlier) == [0]
