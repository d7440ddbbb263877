"""g(r): lattice shells, uniform points, partial periodicity, MDAnalysis vs fast path."""

import numpy as np
import pytest

from validation import RDF, Bed, MDAnalysisRDF, Region
from validation.testing import fcc_bed, jittered_fcc_bed, random_points_bed


@pytest.mark.parametrize("method", ["cells", "ckdtree"])
def test_fcc_peaks_at_shells_and_coordination(method):
    b = fcc_bed((5, 5, 12))
    g = RDF(r_max=2.2, bin_width=0.013, margin=0.5, method=method).compute(b)
    nz = g.bin_centers[g.counts > 0]
    shells = np.array([1.0, np.sqrt(2), np.sqrt(3), 2.0])
    # every non-empty bin holds one shell, every shell is in one bin
    assert len(nz) == 4
    np.testing.assert_allclose(nz, shells, atol=0.0066)
    for r, n in zip((1.1, 1.5, 1.8, 2.1), (12, 18, 42, 54)):
        assert g.coordination(r) == pytest.approx(n)
    assert g.density == pytest.approx(np.sqrt(2), rel=0.05)


def test_uniform_random_points_g_is_one():
    b = random_points_bed(n=30000, box=(16.0, 16.0), height=16.0, seed=4)
    g = RDF(r_max=3.0, bin_width=0.1, margin=0.0, diameter=1.0).compute(b)
    sel = g.bin_centers > 0.5
    sigma = 1 / np.sqrt(np.maximum(g.counts[sel], 1))
    assert np.all(np.abs(g.rdf[sel] - 1) < 5 * sigma + 0.01)
    assert abs(np.average(g.rdf[sel], weights=g.counts[sel]) - 1) < 0.01


def test_partial_periodicity_walls_in_y():
    rng = np.random.default_rng(1)
    n = 12000
    p = rng.uniform(0, 1, (n, 3)) * [16.0, 12.0, 10.0]
    walls = [[0, 0, 1, 0], [0, 1, 0, 0], [0, -1, 0, -12.0]]
    b = Bed(p, np.full(n, 0.01), box=(16.0, 12.0), periodic=(True, False), walls=walls)
    g = RDF(r_max=2.5, bin_width=0.1, margin=0.0, diameter=1.0).compute(b)
    ref = g.reference_region
    assert ref.y == pytest.approx((2.5, 9.5)) and ref.x is None
    sel = g.bin_centers > 0.5
    assert abs(np.average(g.rdf[sel], weights=g.counts[sel]) - 1) < 0.015
    m = MDAnalysisRDF(r_max=2.5, bin_width=0.1, margin=0.0, diameter=1.0).compute(b)
    assert np.abs(m.counts - g.counts).sum() <= 1e-4 * g.counts.sum()


def test_mdanalysis_and_fast_paths_agree_on_1e4_spheres():
    b = jittered_fcc_bed((12, 12, 18), spacing=1.02, jitter=0.05, seed=7)
    assert b.n_spheres >= 10_000
    kw = dict(r_max=3.0, bin_width=0.025, margin=1.0)
    fast = RDF(**kw).compute(b)
    tree = RDF(method="ckdtree", **kw).compute(b)
    mda = MDAnalysisRDF(**kw).compute(b)
    assert np.abs(tree.counts - fast.counts).sum() <= 1e-5 * fast.counts.sum()
    assert fast.n_reference == mda.n_reference > 1000
    # identical up to float32 rounding at bin edges
    assert np.abs(mda.counts - fast.counts).sum() <= 1e-4 * fast.counts.sum()
    np.testing.assert_allclose(mda.rdf, fast.rdf, atol=0.02 * fast.rdf.max())
    assert fast.rdf[fast.bin_centers > 2.5].mean() == pytest.approx(1.0, abs=0.15)


def test_body_centres_and_same_body_exclusion():
    rng = np.random.default_rng(2)
    com = rng.uniform(0, 1, (4000, 3)) * [12.0, 12.0, 10.0]
    ax = rng.normal(size=com.shape)
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    c = np.concatenate([com - 0.21 * ax, com + 0.21 * ax])
    body = np.tile(np.arange(4000), 2)
    c[:, :2] %= 12.0
    b = Bed(c, np.full(8000, 0.01), body, box=(12.0, 12.0),
            periodic=(True, True), body_com=com)
    kw = dict(r_max=2.0, bin_width=0.05, margin=0.0, diameter=1.0)
    spheres = RDF(**kw).compute(b)
    k = np.searchsorted(spheres.bin_edges, 0.42) - 1
    assert spheres.counts[k] >= spheres.n_reference  # the intra-body distance 0.42
    ex = RDF(exclude_same_body=True, **kw).compute(b)
    assert spheres.counts[k] - ex.counts[k] == spheres.n_reference
    ext = RDF(exclude_same_body=True, method="ckdtree", **kw).compute(b)
    np.testing.assert_array_equal(ext.counts, ex.counts)
    mex = MDAnalysisRDF(exclude_same_body=True, **kw).compute(b)
    assert np.abs(mex.counts - ex.counts).sum() <= 1e-4 * ex.counts.sum()  # float32 edges
    bodies = RDF(of="bodies", **kw).compute(b)
    assert bodies.n_points == 4000
    sel = bodies.bin_centers > 0.5
    assert abs(np.average(bodies.rdf[sel], weights=bodies.counts[sel]) - 1) < 0.03


def test_r_max_just_below_half_period_is_not_rounded_up_onto_it():
    # rounding 0.499 L up to whole bins of 0.02 passes L / 2: the last bin is dropped instead
    b = fcc_bed((4, 4, 8))
    r_max = 0.499 * b.box[0]
    g = RDF(r_max=r_max, bin_width=0.02, margin=0, diameter=1.0).compute(b)
    assert g.bin_edges[-1] < 0.5 * b.box[0]
    assert g.bin_edges[-1] == pytest.approx(0.02 * np.floor(r_max / 0.02))


def test_invalid_parameters():
    b = fcc_bed((3, 3, 6))
    with pytest.raises(ValueError, match="half the period"):
        RDF(r_max=3.0, margin=0).compute(b)
    with pytest.raises(ValueError, match="method"):
        RDF(method="brute")
    with pytest.raises(ValueError, match="of must be"):
        RDF(of="atoms")
    with pytest.raises(ValueError, match="r_max"):
        RDF(r_max=-1)
    with pytest.raises(ValueError, match="reference|bulk"):
        RDF(r_max=2.0, margin=0, region=Region((3.0, 4.0))).compute(b)


def test_small_periodic_cell_list_wraps_every_cell_once():
    # r_max close to L/2: fewer cells than the neighbour stencil; compare with cKDTree
    b = random_points_bed(n=3000, box=(5.0, 5.0), height=10.0, seed=9)
    kw = dict(r_max=2.4, bin_width=0.05, margin=0.0, diameter=1.0)
    a = RDF(**kw).compute(b)
    t = RDF(method="ckdtree", **kw).compute(b)
    assert np.abs(a.counts - t.counts).sum() <= 2


def test_far_outlier_does_not_blow_up_the_cell_list():
    b0 = random_points_bed(n=3000, box=(8.0, 8.0), height=8.0, seed=3)
    c = np.array(b0.sphere_centers)
    c[0, 2] = 1e9  # a lost particle far above the bed
    b = Bed(c, b0.sphere_radii, box=(8.0, 8.0), periodic=(True, True))
    kw = dict(r_max=1.5, bin_width=0.05, region=Region((0.0, 8.0)), diameter=1.0)
    a = RDF(**kw).compute(b)
    t = RDF(method="ckdtree", **kw).compute(b)
    np.testing.assert_array_equal(a.counts[1:-1], t.counts[1:-1])
