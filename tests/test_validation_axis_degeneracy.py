"""Bodies without a unique long axis: NaN axes and an orientation that is "not applicable"."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import sdbd
from validation import Bed, Orientation, Region, measure
from validation.bed import AXIS_DEGENERACY_RTOL

ALL = Region((-100.0, 100.0))


def _copies(body: np.ndarray, n: int, seed: int = 0):
    """Sphere centres (n k, 3) and body ids of ``n`` randomly rotated and placed copies of
    the sphere centres ``body`` (k, 3)."""
    body = np.array(body, dtype=float)  # Rotation.apply needs a writeable array
    rot = Rotation.random(n, random_state=seed)
    com = np.random.default_rng(seed).uniform(0.0, 20.0, (n, 3))
    c = np.concatenate([com[i] + rot[i].apply(body) for i in range(n)])
    return c, np.repeat(np.arange(n), len(body))


def _bed(centers, body) -> Bed:
    return Bed(centers, np.full(len(centers), 0.5), body, box=(20.0, 20.0), periodic=(True, True))


def _bed_of(body: np.ndarray, n: int, seed: int = 0) -> Bed:
    return _bed(*_copies(body, n, seed))


@pytest.mark.parametrize("spec", ["cube:2", "tetrapod:2", "spiky:2", "cube:3"])
def test_isotropic_bodies_have_no_axis(spec):
    bed = _bed_of(sdbd.parse_shape(spec).centers, 200)
    assert np.all(np.isnan(bed.body_axis()))
    with pytest.raises(ValueError, match="not applicable, none of the 200 bulk bodies has a unique long axis"):
        Orientation(region=ALL).compute(bed)


def test_flat_body_has_no_axis_and_a_rod_has_one():
    triangle = np.array([[1.0, 0.0, 0.0], [-0.5, 0.75**0.5, 0.0], [-0.5, -(0.75**0.5), 0.0]])
    assert np.all(np.isnan(_bed_of(triangle, 50).body_axis()))
    rod = _bed_of(sdbd.parse_shape("rod:3").centers, 50)
    ax = rod.body_axis()
    assert np.all(np.isfinite(ax))
    np.testing.assert_allclose(np.linalg.norm(ax, axis=1), 1.0)


def test_tolerance_boundary():
    """A body stretched by a relative 1e-6 along z has a long axis; 1e-12 is round-off."""
    cube = sdbd.parse_shape("cube:2").centers
    for stretch, unique in ((1e-6, True), (1e-12, False)):
        body = cube * [1.0, 1.0, 1.0 + stretch]
        ax = _bed_of(body, 20).body_axis()
        assert np.all(np.isfinite(ax)) == unique and np.all(np.isnan(ax)) != unique
    assert 1e-12 < AXIS_DEGENERACY_RTOL < 2e-6  # the test brackets the tolerance


def test_mixture_uses_only_bodies_with_an_axis():
    rc, rb = _copies(sdbd.parse_shape("rod:3").centers, 30, seed=1)
    cc, cb = _copies(sdbd.parse_shape("cube:2").centers, 40, seed=2)
    bed = _bed(np.concatenate([rc, cc]), np.concatenate([rb, cb + 30]))
    o = Orientation(region=ALL).compute(bed)
    assert o.n_bodies == 30 and o.n_bodies_without_axis == 40
    assert np.isfinite(o.S) and np.isfinite(o.S_vertical)


@pytest.fixture(scope="module")
def deposited():
    out = {}
    for spec in ("cube:2", "tetrapod:2", "rod:3"):
        scene = sdbd.Scene.periodic_box(sdbd.parse_shape(spec), 120, (6.0, 6.0), seed=1)
        out[spec] = Bed.from_packing(sdbd.deposit(scene))
    return out


@pytest.mark.parametrize("spec", ["cube:2", "tetrapod:2"])
def test_measure_reports_orientation_not_applicable(deposited, spec):
    m = measure(deposited[spec], margin=1.0, orientation=True)
    assert "nematic_S" not in m.values and "S_vertical" not in m.values
    assert "orientation is not applicable" in m.info["orientation"]
    assert "unique long axis" in m.info["orientation"]


def test_measure_of_rods_gives_orientation(deposited):
    m = measure(deposited["rod:3"], margin=1.0, orientation=True)
    assert np.isfinite(m.values["nematic_S"]) and -0.5 <= m.values["S_vertical"] <= 1.0
    assert "orientation" not in m.info
