"""Packing: the .npz round trip and its errors."""
import numpy as np
import pytest

import sdbd
from sdbd import Packing


@pytest.fixture(scope="module")
def packing():
    sc = sdbd.Scene.periodic_box([(sdbd.parse_shape("rod:3"), 1), (sdbd.parse_shape("agglomerate:12"), 1)], 60,
                                 (8, 8), seed=5)
    return sdbd.deposit(sc)


def test_npz_round_trip_is_exact(packing, tmp_path):
    path = tmp_path / "p.npz"
    packing.save(path)
    q = sdbd.load(path)
    for key in ("sphere_centers", "sphere_radii", "sphere_body", "body_template", "body_com", "body_quat",
                "box", "periodic", "walls", "contact_offset", "contact_sphere", "contact_kind", "contact_index"):
        assert np.array_equal(getattr(q, key), getattr(packing, key)), key
    assert [t.to_dict() for t in q.templates] == [t.to_dict() for t in packing.templates]
    assert q.meta["counters"] == packing.meta["counters"]
    with np.load(path) as f:  # the keys the format promises, with their shapes
        n, m = packing.n_bodies, packing.n_spheres
        assert f["sphere_centers"].shape == (m, 3) and f["body_quat"].shape == (n, 4)
        assert f["box"].shape == (2,) and f["periodic"].dtype == bool


def test_npz_round_trip_of_broadcast_columns(tmp_path):
    """The sphere kernel's constant columns are stride-0 broadcasts; the file holds them in full."""
    p = sdbd.deposit(sdbd.Scene.periodic_box(sdbd.parse_shape("sphere"), 300, (6, 6), seed=4))
    assert p.body_quat.strides[0] == 0
    p.save(tmp_path / "s.npz")
    q = sdbd.load(tmp_path / "s.npz")
    for key in ("body_template", "body_quat", "body_scale", "contact_kind", "sphere_centers", "contact_index"):
        a, b = getattr(q, key), getattr(p, key)
        assert a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b), key
        assert a.flags.c_contiguous, key
    assert np.array_equal(q.body_quat, np.tile([1.0, 0.0, 0.0, 0.0], (300, 1)))


def test_spheres_of_a_body_are_kept_together_across_the_boundary(packing):
    off = packing.body_offsets
    for b in range(packing.n_bodies):
        pts = packing.sphere_centers[off[b]:off[b + 1]]
        assert np.ptp(pts[:, 0]) < 4 and np.ptp(pts[:, 1]) < 4  # never split by a wrap (box is 8)
        assert 0 <= packing.body_com[b, 0] < 8 and 0 <= packing.body_com[b, 1] < 8


def test_arrays_are_read_only(packing):
    with pytest.raises(ValueError):
        packing.sphere_centers[0, 0] = 1.0


def test_not_a_packing_file(tmp_path):
    np.savez(tmp_path / "x.npz", a=np.zeros(3))
    with pytest.raises(ValueError, match="missing keys"):
        sdbd.load(tmp_path / "x.npz")


def test_inconsistent_arrays_are_refused():
    t = [sdbd.parse_shape("sphere")]
    with pytest.raises(ValueError, match="disagree"):
        Packing(np.zeros((2, 3)), np.ones(3), np.zeros(2), [0], np.zeros((1, 3)), [[1, 0, 0, 0]], (1, 1),
                (True, True), t)
    with pytest.raises(ValueError, match="body that does not exist"):
        Packing(np.zeros((1, 3)), np.ones(1), [3], [0], np.zeros((1, 3)), [[1, 0, 0, 0]], (1, 1), (True, True), t)


def _array_properties(p):
    return {k: getattr(p, k) for k in ("sphere_centers", "sphere_radii", "sphere_body", "body_template", "body_com",
                                       "body_quat", "body_scale", "box", "periodic", "walls", "fixed_centers",
                                       "fixed_radii", "contact_offset", "contact_sphere", "contact_kind",
                                       "contact_index")}


def test_copy_false_keeps_matching_arrays_and_copies_the_rest():
    c = np.arange(12, dtype=float).reshape(4, 3)
    r = np.full(4, 0.5)
    tpl = sdbd.parse_shape("sphere")
    quat = np.broadcast_to(np.array([1.0, 0, 0, 0]), (4, 4))
    kept = Packing(c, r, np.arange(4), np.zeros(4, np.int32), c, quat, (5, 5), (True, True), [tpl], copy=False)
    copied = Packing(c, r, np.arange(4), np.zeros(4, np.int32), c, quat, (5, 5), (True, True), [tpl])
    assert np.shares_memory(kept.sphere_centers, c) and np.shares_memory(kept.sphere_radii, r)
    assert not np.shares_memory(copied.sphere_centers, c) and not np.shares_memory(copied.sphere_radii, r)
    # another dtype (int32 template ids) is materialised, C-contiguous; a broadcast row is kept
    # as it is by copy=False (no memory) and materialised by a copy
    assert kept.body_template.dtype == np.int64
    assert kept.body_quat.strides == (0, 8) and np.shares_memory(kept.body_quat, quat)
    for p in (kept, copied):
        for name, a in _array_properties(p).items():
            assert not a.flags.writeable, name
            assert a.flags.c_contiguous or (p is kept and name == "body_quat"), name
        assert np.array_equal(p.body_quat, np.tile([1.0, 0, 0, 0], (4, 1)))
    c[0, 0] = 99.0  # the kept view follows its owner: that is what copy=False promises (and warns of)
    assert kept.sphere_centers[0, 0] == 99.0 and copied.sphere_centers[0, 0] == 0.0


def test_copy_false_materialises_strided_arrays_that_are_not_row_broadcasts():
    c = np.arange(24, dtype=float).reshape(8, 3)
    com = np.broadcast_to(np.arange(4.0)[:, None], (4, 3))  # stride 0 along axis 1, not a repeated row
    quat = np.tile([1.0, 0, 0, 0], (4, 1))
    tpl = sdbd.parse_shape("sphere")
    p = Packing(c[::2], np.ones(4), np.arange(4), np.zeros(4, np.int64), com, quat, (5, 5), (True, True), [tpl],
                copy=False)
    for name, a in _array_properties(p).items():
        assert a.flags.c_contiguous, name
    assert np.array_equal(p.sphere_centers, c[::2]) and np.array_equal(p.body_com, np.repeat(np.arange(4.0), 3).reshape(4, 3))


@pytest.mark.parametrize("shape", ["sphere", "rod:3"])
def test_deposit_hands_over_read_only_arrays(shape):
    p = sdbd.deposit(sdbd.Scene.periodic_box(sdbd.parse_shape(shape), 200, (6, 6), seed=2))
    # the sphere kernel's constant columns are broadcasts (no memory); everything else compact
    constant = {"body_quat", "body_scale", "body_template"} if shape == "sphere" else set()
    for name, a in _array_properties(p).items():
        assert not a.flags.writeable, name
        if name in constant:
            assert a.strides[0] == 0, name
        else:
            assert a.flags.c_contiguous, name
    ref = Packing(*(getattr(p, k) for k in ("sphere_centers", "sphere_radii", "sphere_body", "body_template",
                                            "body_com", "body_quat", "box", "periodic")), p.templates,
                  body_scale=p.body_scale, walls=p.walls, contact_offset=p.contact_offset,
                  contact_sphere=p.contact_sphere, contact_kind=p.contact_kind, contact_index=p.contact_index)
    for name, a in _array_properties(ref).items():
        b = getattr(p, name)
        assert a.dtype == b.dtype and np.array_equal(a, b), name


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_packing_contacts_kernel_matches_numpy(seed):
    """The sphere kernel's one-pass sphere-body and contact columns against whole-array numpy
    (tests/naive.py), with walls, fixed and deposited spheres, bodies without contacts, and
    without kinds."""
    import naive
    from sdbd._kernels import spheres
    from sdbd.packing import CONTACT_FIXED, CONTACT_SPHERE, CONTACT_WALL

    rng = np.random.default_rng(seed)
    counts = rng.integers(0, 5, size=300)
    coff = np.zeros(301, dtype=np.int32)
    np.cumsum(counts, out=coff[1:])
    n_fixed = int(rng.integers(0, 50))
    other = rng.integers(-3, n_fixed + 400, size=int(coff[-1])).astype(np.int32)
    ref = naive.packing_contacts(coff, other, n_fixed, CONTACT_SPHERE, CONTACT_FIXED, CONTACT_WALL)
    out = [np.full(300, -99, dtype=np.int64), np.full(301, -99, dtype=np.int64)]
    out += [np.full(len(other), -99, dtype=np.int64) for _ in range(3)]
    spheres.packing_contacts(coff, other, n_fixed, *out, CONTACT_SPHERE, CONTACT_FIXED, CONTACT_WALL)
    for a, b in zip(out, ref):
        assert a.dtype == np.int64 and np.array_equal(a, b)
    none = np.zeros(0, dtype=np.int64)
    body, off = np.empty(300, np.int64), np.empty(301, np.int64)
    sph, idx = np.empty(len(other), np.int64), np.empty(len(other), np.int64)
    spheres.packing_contacts(coff, other, n_fixed, body, off, sph, idx, none, CONTACT_SPHERE, CONTACT_FIXED,
                             CONTACT_WALL)
    assert np.array_equal(sph, ref[2]) and np.array_equal(idx, ref[3])
    assert np.array_equal(body, ref[0]) and np.array_equal(off, ref[1])
