"""The neutral Bed: construction, validation, npz and Packing-like input, wrapping."""

import json

import numpy as np
import pytest

from validation import Bed


def _bed(**kw):
    c = np.array([[0.5, 0.5, 0.5], [1.5, 0.5, 0.5], [9.8, 0.5, 0.5], [10.6, 0.5, 0.5]])
    args = dict(sphere_centers=c, sphere_radii=np.full(4, 0.5), sphere_body=[0, 1, 2, 2],
                box=(10.0, 10.0), periodic=(True, True))
    args.update(kw)
    return Bed(**args)


def test_basic_properties_and_wrap():
    b = _bed()
    assert b.n_spheres == 4 and b.n_bodies == 3
    assert list(b.spheres_per_body) == [1, 1, 2]
    assert b.mean_diameter == pytest.approx(1.0)
    w = b.wrapped_centers
    assert np.all((w[:, :2] >= 0) & (w[:, :2] < 10))
    assert w[3, 0] == pytest.approx(0.6)
    # body 2 straddles the boundary: its com is wrapped, its spheres stay together unwrapped
    assert b.body_com[2, 0] == pytest.approx(0.2)
    assert not b.sphere_centers.flags.writeable
    assert np.allclose(b.walls, [[0, 0, 1, 0]])
    assert b.floor_height == 0.0


def test_unwrapped_centers_restore_bodies_stored_wrapped():
    b = _bed(sphere_centers=[[0.5, 0.5, 0.5], [1.5, 0.5, 0.5], [9.8, 0.5, 0.5], [0.6, 0.5, 0.5]])
    u = b.unwrapped_centers()
    assert u[3, 0] == pytest.approx(10.6)


@pytest.mark.parametrize("kw, msg", [
    (dict(sphere_radii=[0.5, 0.5, -1, 0.5]), "sphere_radii"),
    (dict(sphere_body=[0, 1, 3, 3]), "every id used"),
    (dict(box=None), "box"),
    (dict(periodic=(True,)), "periodic"),
    (dict(walls=[[0, 0, 2, 0]]), "unit"),
    (dict(body_com=np.zeros((2, 3))), "body_com"),
    (dict(sphere_centers=np.zeros((4, 2))), "sphere_centers"),
])
def test_invalid_input_names_the_problem(kw, msg):
    with pytest.raises(ValueError, match=msg):
        _bed(**kw)


def test_npz_round_trip_and_packing_like(tmp_path):
    b = _bed(engine="sdbd", meta={"seed": 3})
    p = tmp_path / "bed.npz"
    b.to_npz(p)
    c = Bed.from_npz(p)
    assert c.engine == "sdbd" and c.meta == {"seed": 3}
    np.testing.assert_array_equal(c.sphere_centers, b.sphere_centers)
    np.testing.assert_array_equal(c.periodic, b.periodic)

    class P:  # the attributes of docs/ARCHITECTURE.md, as a Packing has them
        sphere_centers = b.sphere_centers
        sphere_radii = b.sphere_radii
        sphere_body = b.sphere_body
        box = np.array([10.0, 10.0])
        periodic = np.array([True, True])
        walls = np.array([[0, 0, 1.0, 0]])
        body_com = np.zeros((3, 3))
        body_quat = np.tile([1.0, 0, 0, 0], (3, 1))
        body_volume = np.ones(3)
        fixed_centers = np.zeros((0, 3))
        fixed_radii = np.zeros(0)
        engine = "liggghts"
        meta = json.dumps({"scene": {"container": "periodic"}})

    d = Bed.from_packing(P())
    assert d.engine == "liggghts" and d.n_bodies == 3 and d.fixed_radii.size == 0
    assert d.meta["scene"]["container"] == "periodic"


def test_npz_written_like_the_core_format(tmp_path):
    # keys written directly with numpy, as sdbd.packing does (str engine/meta scalars)
    p = tmp_path / "core.npz"
    np.savez(p, sphere_centers=np.array([[1.0, 1, 0.5]]), sphere_radii=np.array([0.5]),
             sphere_body=np.array([0]), box=np.array([4.0, 4.0]),
             periodic=np.array([True, False]), walls=np.array([[0, 0, 1.0, 0]]),
             engine=np.array("yade"),
             meta=np.array(json.dumps({"scene": {"container": "cylinder",
                                                 "cylinder": {"center": [2, 2], "radius": 2}}})))
    with pytest.raises(ValueError, match="cylindrical container cannot be periodic"):
        Bed.from_npz(p)
    b = Bed.from_npz(p, periodic=(False, False))
    assert b.engine == "yade" and tuple(b.cylinder) == (2.0, 2.0, 2.0)


def test_body_axis_from_spheres_and_quaternion():
    c = np.array([[0, 0, 0.5], [0, 0, 1.5], [0, 0, 2.5], [3, 3, 0.5], [4, 3, 0.5]])
    b = Bed(c, np.full(5, 0.5), [0, 0, 0, 1, 1], box=(10, 10), periodic=(True, True))
    ax = b.body_axis()
    assert abs(ax[0, 2]) == pytest.approx(1.0)
    assert abs(ax[1, 0]) == pytest.approx(1.0)
    q = np.array([[np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0], [1, 0, 0, 0]])  # 90° about x
    b = Bed(c, np.full(5, 0.5), [0, 0, 0, 1, 1], box=(10, 10), periodic=(True, True), body_quat=q)
    ax = b.body_axis(body_frame_axis=[0, 0, 1])
    np.testing.assert_allclose(ax, [[0, -1, 0], [0, 0, 1]], atol=1e-12)


def test_rough_floor_raises_the_floor_height():
    fc = np.array([[0.5, 0.5, 0.5], [1.5, 0.5, 0.5], [5.0, 5.0, 6.0]])  # two floor, one obstacle
    b = _bed(fixed_centers=fc, fixed_radii=np.full(3, 0.5))
    assert b.floor_height == 1.0
