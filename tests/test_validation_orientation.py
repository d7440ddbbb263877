"""Orientation order of elongated bodies."""

import numpy as np
import pytest

from validation import Bed, Orientation, Region

ALL = Region((-100.0, 100.0))


def _rods(axes, seed=0, k=3, spacing=0.5):
    rng = np.random.default_rng(seed)
    n = len(axes)
    com = rng.uniform(0, 1, (n, 3)) * [20.0, 20.0, 20.0]
    t = (np.arange(k) - (k - 1) / 2) * spacing
    c = (com[:, None, :] + t[None, :, None] * axes[:, None, :]).reshape(-1, 3)
    return Bed(c, np.full(len(c), 0.25), np.repeat(np.arange(n), k), box=(20.0, 20.0),
               periodic=(True, True))


def test_aligned_rods():
    n = 500
    vert = _rods(np.tile([0.0, 0.0, 1.0], (n, 1)))
    o = Orientation(region=ALL).compute(vert)
    assert o.S == pytest.approx(1.0) and o.S_vertical == pytest.approx(1.0)
    assert abs(o.director[2]) == pytest.approx(1.0)
    assert o.theta_pdf[0] * 5.0 == pytest.approx(1.0)  # all in the first 5° bin
    horiz = _rods(np.tile([1.0, 0.0, 0.0], (n, 1)))
    o = Orientation(region=ALL).compute(horiz)
    assert o.S == pytest.approx(1.0) and o.S_vertical == pytest.approx(-0.5)
    assert o.n_bodies == n


def test_isotropic_rods():
    rng = np.random.default_rng(3)
    ax = rng.normal(size=(4000, 3))
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    o = Orientation(region=Region((-100, 100)), block_height=2.0).compute(_rods(ax, seed=1))
    assert o.S < 0.06
    assert abs(o.S_vertical) < 4 * o.S_vertical_err + 1e-3
    assert np.allclose(o.cos_theta_pdf, 1.0, atol=4 / np.sqrt(4000 / 18))  # uniform in cos θ
    assert np.sum(o.theta_pdf * np.diff(o.theta_edges)) == pytest.approx(1.0)


def test_axis_from_quaternion_and_spheres_ignored():
    q = np.tile([np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0], (3, 1))  # 90° about y
    c = np.array([[1, 1, 3.0], [2, 2, 3.0], [3, 3, 3.0]])
    b = Bed(c, np.full(3, 0.5), body_quat=q, box=(10, 10), periodic=(True, True))
    o = Orientation(region=ALL, body_frame_axis=[0, 0, 1]).compute(b)
    assert o.S_vertical == pytest.approx(-0.5)
    with pytest.raises(ValueError, match="no elongated body"):
        Orientation(region=ALL).compute(Bed(c, np.full(3, 0.5), box=(10, 10),
                                            periodic=(True, True)))
    with pytest.raises(ValueError, match="body_frame_axis"):
        Orientation(body_frame_axis=[0, 0, 0])
