"""Packing fraction: lattices (exact), lateral cuts, periodic images, aggregates, profiles."""

import numpy as np
import pytest

from validation import Bed, PackingFraction, PhiProfile, RadialPhiProfile, Region
from validation.region import free_surface_height
from validation.testing import fcc_bed, hcp_bed, jittered_fcc_bed, lattice_bed, sc_bed

PHI_CP = np.pi / np.sqrt(18.0)


@pytest.mark.parametrize("make, phi", [(fcc_bed, PHI_CP), (hcp_bed, PHI_CP),
                                       (sc_bed, np.pi / 6)])
@pytest.mark.parametrize("z0", [1.0, 1.37])
def test_lattice_phi_exact_over_whole_periods(make, phi, z0):
    b = make()
    cz = b.meta["cell"][2]
    pf = PackingFraction(region=Region((z0, z0 + 3 * cz))).compute(b)
    assert pf.phi == pytest.approx(phi, abs=1e-12)
    assert pf.phi_err_geom == 0.0


def test_auto_bulk_region_margins_from_floor_and_free_surface():
    b = fcc_bed((4, 4, 8))
    top = float((b.sphere_centers[:, 2] + 0.5).max())
    assert free_surface_height(b) == pytest.approx(top)
    pf = PackingFraction(margin=2.0).compute(b)
    assert pf.region.z == pytest.approx((2.0, top - 2.0))
    assert pf.region.x is None and pf.region.y is None  # periodic: whole period
    assert pf.n_blocks == int((top - 4.0) // 2.5)
    with pytest.raises(ValueError, match="leaves no bulk"):
        PackingFraction(margin=10).compute(b)


def test_free_surface_uses_lowest_column():
    b = fcc_bed((4, 4, 8))
    c = np.array(b.sphere_centers)
    keep = ~((c[:, 0] < 2.9) & (c[:, 1] < 2.9) & (c[:, 2] > 6.0))  # dig a hole
    hole = Bed(c[keep], b.sphere_radii[keep], box=b.box, periodic=(True, True))
    assert free_surface_height(hole) < free_surface_height(b) - 4.0


def test_walled_box_lateral_cut_through_spheres_is_exact():
    b = sc_bed((8, 8, 8))
    walls = [[0, 0, 1, 0], [1, 0, 0, 0], [-1, 0, 0, -8], [0, 1, 0, 0], [0, -1, 0, -8]]
    w = Bed(b.sphere_centers, b.sphere_radii, walls=walls)
    reg = Region((0.2, 5.2), x=(0.3, 4.3), y=(1.7, 4.7))
    assert PackingFraction(region=reg).compute(w).phi == pytest.approx(np.pi / 6, abs=1e-10)
    # automatic: margins from the walls on x and y
    pf = PackingFraction(margin=1.5).compute(w)
    assert pf.region.x == pytest.approx((1.5, 6.5)) and pf.region.y == pytest.approx((1.5, 6.5))


@pytest.mark.parametrize("shift", [0.0, 0.37])
def test_periodic_sub_region_wraps_images(shift):
    """Windows of whole lattice periods measure π/√18 wherever they sit in the period; the
    lattice is shifted and wrapped so that spheres straddle x = 0 and x = Lx, and the window
    ending at Lx sees only the images of the spheres centred just above 0."""
    b = fcc_bed((4, 4, 8))
    a = b.meta["cell"][0]
    L = b.box[0]
    c = np.array(b.sphere_centers)
    c[:, 0] = np.mod(c[:, 0] + shift, L)
    b = Bed(c, b.sphere_radii, box=b.box, periodic=(True, True))
    assert np.any(c[:, 0] + 0.5 > L) or np.any(c[:, 0] - 0.5 < 0)
    for x0 in (0.0, 0.37, L - 2 * a):
        reg = Region((1.0, 1.0 + 2 * a), x=(x0, x0 + 2 * a), y=(0.1, 0.1 + 3 * a))
        assert PackingFraction(region=reg).compute(b).phi == pytest.approx(PHI_CP, abs=1e-10), x0


def test_region_across_the_periodic_boundary_is_refused():
    # Region's contract: on a periodic axis 0 <= x0 < x1 <= Lx (wrapped coordinates)
    b = fcc_bed((4, 4, 8))
    a = b.meta["cell"][0]
    reg = Region((1.0, 1.0 + 2 * a), x=(b.box[0] - a, b.box[0] + a), y=(0.1, 0.1 + 3 * a))
    with pytest.raises(ValueError, match="x"):
        PackingFraction(region=reg).compute(b)


def test_block_error_of_disordered_bed_and_consistency():
    b = jittered_fcc_bed((6, 6, 14), spacing=1.05, jitter=0.05, seed=2)
    pf = PackingFraction(margin=2).compute(b)
    assert pf.n_blocks >= 3
    assert 0 < pf.phi_err < 0.01
    assert pf.phi == pytest.approx(np.mean(pf.block_phi), rel=1e-12)  # equal blocks
    assert pf.phi == pytest.approx(pf.solid_volume / pf.region_volume)


def _dimer_bed(sep=0.6, seed=0):
    rng = np.random.default_rng(seed)
    base = lattice_bed("sc", (4, 4, 6), d=1.8).sphere_centers
    base = base + rng.uniform(-0.1, 0.1, base.shape)
    ax = rng.normal(size=base.shape)
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    c = np.concatenate([base - 0.5 * sep * ax, base + 0.5 * sep * ax])
    n = len(base)
    body = np.concatenate([np.arange(n), np.arange(n)])
    return Bed(c, np.full(2 * n, 0.5), body, box=(7.2, 7.2), periodic=(True, True)), n


def test_overlapping_dimers_union_volume_never_sum_of_spheres():
    sep = 0.6
    b, n = _dimer_bed(sep)
    r, d = 0.5, sep
    v_union = 2 * 4 / 3 * np.pi * r**3 - np.pi * (4 * r + d) * (2 * r - d) ** 2 / 12
    reg_all = Region((-1.0, 12.0))
    pf = PackingFraction(region=reg_all).compute(b)
    assert pf.solid_volume == pytest.approx(n * v_union, rel=1e-12)
    # a slab cutting many dimers: against brute-force sampling of the union
    reg = Region((2.3, 6.1))
    pf = PackingFraction(region=reg, n_qmc=1024).compute(b)
    rng = np.random.default_rng(5)
    P = rng.uniform([0, 0, 2.3], [7.2, 7.2, 6.1], (400_000, 3))
    from scipy.spatial import cKDTree
    t = cKDTree(b.wrapped_centers, boxsize=[7.2, 7.2, 0])
    inside = np.isfinite(t.query(P, distance_upper_bound=0.5)[0])
    brute = inside.mean()
    brute_se = inside.std() / np.sqrt(len(P))
    assert pf.phi_err_geom > 0
    assert abs(pf.phi - brute) < 4 * np.hypot(brute_se, pf.phi_err_geom)
    naive = PackingFraction(region=reg).compute(
        Bed(b.sphere_centers, b.sphere_radii, box=b.box, periodic=(True, True))).phi
    assert naive / pf.phi > 1.08  # Σ 4/3 π r³ would be far off


def test_phi_profile_integrates_to_solid_volume():
    b = fcc_bed((3, 3, 5))
    pr = PhiProfile(bin_width=0.1, margin=1).compute(b)
    area = b.box[0] * b.box[1]
    total = np.sum(pr.phi * area * np.diff(pr.bin_edges))
    assert total == pytest.approx(b.n_spheres * np.pi / 6, rel=1e-12)
    # first bin: caps of height 0.1 of the floor layer, 2 spheres per cell face a² = 2 d²
    cap = np.pi * 0.1**2 * (1.5 - 0.1) / 3
    assert pr.phi[0] == pytest.approx(2 * cap / (2.0 * 0.1), rel=1e-12)


def test_radial_profile_of_cylinder_bed():
    rng = np.random.default_rng(0)
    b0 = sc_bed((10, 10, 8))
    c = np.array(b0.sphere_centers) + rng.uniform(-0.05, 0.05, (b0.n_spheres, 3))
    c[:, 2] = np.maximum(c[:, 2], 0.5)
    keep = np.hypot(c[:, 0] - 5, c[:, 1] - 5) < 4.5
    b = Bed(c[keep], np.full(keep.sum(), 0.5), cylinder=(5.0, 5.0, 5.0))
    rp = RadialPhiProfile(bin_width=0.25, margin=1).compute(b)
    z0, z1 = rp.region.z
    solid = np.sum(rp.phi * np.pi * np.diff(rp.bin_edges ** 2) * (z1 - z0))
    pf = PackingFraction(region=Region((z0, z1), cylinder=(5, 5, 5))).compute(b)
    assert solid == pytest.approx(pf.solid_volume, rel=1e-10)
    assert np.all(rp.phi >= 0) and np.all(rp.phi < 1)
    assert pf.region.cylinder is not None
    with pytest.raises(ValueError, match="cylindrical"):
        RadialPhiProfile().compute(fcc_bed())


def test_parameters_validated():
    with pytest.raises(ValueError, match="margin"):
        PackingFraction(margin=-1)
    with pytest.raises(ValueError, match="block_height"):
        PackingFraction(block_height=0)
    with pytest.raises(ValueError, match="z1 > z0"):
        Region((2, 1))
    with pytest.raises(AttributeError, match="compute"):
        PackingFraction().phi


def test_annulus_volume_of_sphere_on_axis_closed_form():
    from validation.lib.geometry import annulus_rbin_volumes

    r = 0.5
    edges = np.array([0.0, 0.2, 0.35, 0.6])
    v = annulus_rbin_volumes(np.array([[1.0, 2.0, 3.0]]), np.array([r]), np.ones(1), edges,
                             2.0, 4.0, axis=(1.0, 2.0))
    # volume of the sphere within distance a of a diameter: 4/3 π (r³ - (r² - a²)^{3/2})
    inner = lambda a: 4 / 3 * np.pi * (r**3 - max(r * r - a * a, 0.0) ** 1.5)  # noqa: E731
    np.testing.assert_allclose(v, np.diff([inner(a) for a in edges]), rtol=1e-12)
