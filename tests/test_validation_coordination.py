"""Coordination: lattices, hand-built contacts (periodic boundary, walls, bodies, tolerance)."""

import numpy as np
import pytest

from validation import Bed, Coordination, Region
from validation.testing import fcc_bed, hcp_bed, sc_bed

ALL = Region((-10.0, 100.0))


@pytest.mark.parametrize("make, z", [(fcc_bed, 12), (hcp_bed, 12), (sc_bed, 6)])
def test_lattice_coordination(make, z):
    co = Coordination(margin=1.5).compute(make())
    assert co.z_sphere == z and co.z_body == z and co.z_body_neighbors == z
    assert co.z_sphere_err == 0.0
    assert co.sphere_distribution[z] == 1.0
    assert co.rattler_fraction == 0.0
    assert co.contact_tol == 1e-4


def test_chain_across_periodic_boundary():
    c = np.array([[0.5, 0.5, 3.0], [1.5, 0.5, 3.0], [2.5, 0.5, 3.0]])
    per = Bed(c, np.full(3, 0.5), box=(3.0, 5.0), periodic=(True, False))
    co = Coordination(region=ALL).compute(per)
    assert list(co.sphere_contacts) == [2, 2, 2]
    assert {tuple(p) for p in co.pairs} == {(0, 1), (1, 2), (0, 2)}
    assert np.all(np.abs(co.gaps) < 1e-12)
    # the same chain without periodicity: the ends have one contact
    open_ = Bed(c, np.full(3, 0.5), box=(3.0, 5.0), periodic=(False, False))
    assert list(Coordination(region=ALL).compute(open_).sphere_contacts) == [1, 2, 1]
    # periodic in y only: a contact across y = Ly
    c2 = np.array([[1.0, 0.3, 3.0], [1.0, 4.3, 3.0]])
    b = Bed(c2, np.full(2, 0.5), box=(3.0, 5.0), periodic=(False, True))
    assert list(Coordination(region=ALL).compute(b).sphere_contacts) == [1, 1]


def test_tolerance_is_relative_to_pair_diameter():
    gap = 1e-3
    c = np.array([[1.0, 1.0, 3.0], [2.0 + gap, 1.0, 3.0]])
    b = Bed(c, np.full(2, 0.5), box=(10, 10), periodic=(True, True))
    assert Coordination(contact_tol=1e-4, region=ALL).compute(b).pairs.shape[0] == 0
    assert Coordination(contact_tol=2e-3, region=ALL).compute(b).pairs.shape[0] == 1
    # doubling all lengths: same relative gap, same answer
    b2 = Bed(2 * c, np.full(2, 1.0), box=(20, 20), periodic=(True, True))
    assert Coordination(contact_tol=1e-4, region=ALL).compute(b2).pairs.shape[0] == 0
    # an overlap (DEM) always counts
    c3 = np.array([[1.0, 1.0, 3.0], [1.99, 1.0, 3.0]])
    co = Coordination(contact_tol=0.0, region=ALL).compute(
        Bed(c3, np.full(2, 0.5), box=(10, 10), periodic=(True, True)))
    assert co.pairs.shape[0] == 1 and co.gaps[0] == pytest.approx(-0.01)


def test_wall_and_fixed_contacts_apart():
    c = np.array([[1.0, 1.0, 0.5], [2.0, 1.0, 0.5], [5.0, 5.0, 2.0]])
    b = Bed(c, np.full(3, 0.5), box=(10, 10), periodic=(True, True),
            fixed_centers=[[5.0, 5.0, 1.0]], fixed_radii=[0.5])
    co = Coordination(region=ALL, rattler_min=0).compute(b)
    assert list(co.sphere_contacts) == [1, 1, 0]
    assert list(co.sphere_wall_contacts) == [1, 1, 0]
    assert list(co.sphere_fixed_contacts) == [0, 0, 1]
    assert co.wall_contacts.tolist() == [[0, 0], [1, 0]]
    assert co.z_sphere == pytest.approx(2 / 3)
    assert co.z_sphere_boundary == pytest.approx(1.0)


def test_body_contact_points_and_distinct_neighbors():
    # two horizontal dimers stacked, touching at two points; a third body touching one sphere
    c = np.array([[1.0, 1.0, 3.0], [2.0, 1.0, 3.0],      # body 0
                  [1.0, 1.0, 4.0], [2.0, 1.0, 4.0],      # body 1
                  [3.0, 1.0, 3.0]])                      # body 2
    b = Bed(c, np.full(5, 0.5), [0, 0, 1, 1, 2], box=(10, 10), periodic=(True, True))
    co = Coordination(region=ALL, rattler_min=0).compute(b)
    assert list(co.body_contacts) == [3, 2, 1]
    assert list(co.body_neighbors) == [2, 1, 1]
    # same-body touching spheres are not contacts
    assert not any(set(p) <= {0, 1} or set(p) <= {2, 3} for p in co.pairs.tolist())
    assert co.z_body == pytest.approx(2.0)
    assert co.z_sphere == pytest.approx(6 / 5)


def test_rattlers_single_pass_and_iterative():
    # a sphere on the floor with 3 neighbours around it, and an isolated sphere
    c = np.array([[5.0, 5.0, 0.5], [6.0, 5.0, 0.5], [4.5, 5 + np.sqrt(3) / 2, 0.5],
                  [4.5, 5 - np.sqrt(3) / 2, 0.5], [1.0, 1.0, 5.0]])
    b = Bed(c, np.full(5, 0.5), box=(10, 10), periodic=(True, True))
    co = Coordination(region=ALL, rattler_min=2).compute(b)
    # outer spheres: 1 neighbour + floor = 2 -> not rattlers; the isolated one is
    assert list(co.rattlers) == [False, False, False, False, True]
    co = Coordination(region=ALL, rattler_min=3).compute(b)
    assert list(co.rattlers) == [False, True, True, True, True]
    co = Coordination(region=ALL, rattler_min=3, rattler_iterative=True).compute(b)
    # outer spheres removed first, then the centre loses its neighbours
    assert co.rattlers.all()


def test_stacked_bed_has_no_rattler_cascade():
    # a lattice bed: the top layer has fewer contacts but must not make everything a rattler
    co = Coordination(margin=1.5).compute(fcc_bed((4, 4, 8)))
    assert co.rattler_fraction == 0.0 and co.rattlers.sum() == 0


def test_bulk_selection_and_errors():
    b = fcc_bed((4, 4, 10))
    co = Coordination(margin=2).compute(b)
    z = b.sphere_centers[:, 2]
    assert co.n_spheres_bulk == int(np.sum((z >= co.region.z[0]) & (z <= co.region.z[1])))
    assert co.n_blocks >= 2
    with pytest.raises(ValueError, match="contact_tol"):
        Coordination(contact_tol=-1)
    with pytest.raises(ValueError, match="rattler_min"):
        Coordination(rattler_min=1.5)


def test_cell_list_and_ckdtree_pair_search_agree():
    from validation.lib.neighbors import pairs_within
    from validation.lib.pairhist import pairs_within_cells
    from validation.testing import jittered_fcc_bed

    for b in (jittered_fcc_bed((6, 6, 10), jitter=0.02, seed=1),
              jittered_fcc_bed((2, 2, 10), jitter=0.02, seed=2),  # fewer cells than stencil
              Bed(jittered_fcc_bed((5, 5, 5), jitter=0.02).sphere_centers, np.full(500, 0.5))):
        p1, d1 = pairs_within(b.wrapped_centers, b, 1.02)
        p2, d2 = pairs_within_cells(b.wrapped_centers, 1.02, b.box, b.periodic)
        o1 = np.lexsort((p1[:, 1], p1[:, 0]))
        o2 = np.lexsort((p2[:, 1], p2[:, 0]))
        np.testing.assert_array_equal(p1[o1], p2[o2])
        np.testing.assert_allclose(d1[o1], d2[o2], rtol=1e-14)
