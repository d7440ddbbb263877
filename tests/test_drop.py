"""Drop tests (plugins.drop): orientation and trace analysis without the programs, and the one
contact physics of both engines with the real LIGGGHTS and YADE (``-m dem``)."""
from __future__ import annotations

import numpy as np
import pytest

import plugins
from plugins.drop import DropSpec, analyse_trace, drop_rotation, drop_setup, run_drop
from sdbd.scene import Material
from sdbd.templates import parse_shape


def test_end_on_and_flat_orient_the_long_axis():
    rod = parse_shape("rod:3")
    up = drop_setup(DropSpec(rod, Material(), orientation="end-on"))["centers"]
    flat = drop_setup(DropSpec(rod, Material(), orientation="flat"))["centers"]
    # the three spheres stacked along z end-on, at one height lying flat
    assert np.ptp(up[:, 2]) == pytest.approx(2.0e-3, rel=1e-9)
    assert np.ptp(flat[:, 2]) == pytest.approx(0.0, abs=1e-12)
    r1 = drop_rotation(rod, "random:5").as_quat()
    assert np.allclose(r1, drop_rotation(rod, "random:5").as_quat())
    assert not np.allclose(r1, drop_rotation(rod, "random:6").as_quat())


def test_setup_starts_the_lowest_point_gap_radii_above_the_floor():
    s = drop_setup(DropSpec(parse_shape("rod:2"), Material(), orientation="random:3", gap=0.1))
    z = s["com"][2] + s["centers"][:, 2] - s["radii"]
    assert z.min() == pytest.approx(0.1 * s["radii"].min(), rel=1e-9)


def test_bad_drop_input_is_refused_with_one_line():
    with pytest.raises(ValueError, match="unknown drop orientation"):
        DropSpec(parse_shape("rod:2"), Material(), orientation="sideways")
    with pytest.raises(ValueError, match="seed after 'random:'"):
        DropSpec(parse_shape("rod:2"), Material(), orientation="random:x")
    with pytest.raises(ValueError, match="speed"):
        DropSpec(parse_shape("rod:2"), Material(), speed=-1.0)


def test_analyse_trace_counts_impacts_and_peak_overlap():
    r = np.array([1.0, 1.0])
    t = np.arange(6.0)
    z = np.array([[1.2, 3], [0.9, 3], [1.1, 3], [1.05, 0.8], [1.2, 1.2], [2, 2]])
    v = np.zeros((6, 3))
    v[:, 2] = [-1, -1, 0.1, 0.2, 0.25, 0.25]
    m = analyse_trace(t, v, z, r, speed=1.0)
    assert m["impacts"] == 2 and m["max_contacts"] == 1
    assert m["peak_overlap"] == pytest.approx(0.2)
    assert m["restitution"] == pytest.approx(0.25)
    assert not m["touching_at_end"]


def _skip_unless(name):
    if not plugins.get_engine(name).available():
        pytest.skip(plugins.get_engine(name).unavailable_reason())


@pytest.mark.dem
@pytest.mark.parametrize("shape,orientation", [("sphere", "end-on"), ("rod:2", "end-on"), ("rod:2", "flat")])
def test_both_engines_give_one_restitution(tmp_path, shape, orientation):
    """The contact physics of docs/contact-physics.md: the same effective restitution (within
    0.02) and peak overlap (within 5 %) in LIGGGHTS and YADE."""
    for eng in ("liggghts", "yade"):
        _skip_unless(eng)
    spec = DropSpec(parse_shape(shape), Material(), orientation=orientation)
    res = {eng: run_drop(spec, eng, tmp_path / eng, timeout=120) for eng in ("liggghts", "yade")}
    for r in res.values():
        assert r.separated and r.impacts == 1
        assert r.impact_velocity == pytest.approx(-1.0, abs=1e-9)
        assert r.max_contacts == (2 if orientation == "flat" else 1)
    assert abs(res["yade"].restitution - res["liggghts"].restitution) <= 0.02
    assert res["yade"].peak_overlap == pytest.approx(res["liggghts"].peak_overlap, rel=0.05)


def test_bodies_longer_than_half_a_period_are_unwrapped():
    """A rod of 8 touching spheres (extent 8) in a period of 10 (the old unwrapping relative to
    the first sphere held only below 5): wrapped sphere by sphere, unwrapped back exactly."""
    from plugins.dem import unwrap_bodies

    ref = np.column_stack([np.arange(8.0) - 3.5, np.zeros(8), np.zeros(8)])
    rng = np.random.default_rng(4)
    box = np.array([10.0, 10.0, 1e9])
    rot = np.stack([np.eye(3), np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])])
    shift = rng.uniform(0, 10, (2, 3))
    true = np.einsum("nij,mj->nmi", rot, ref) + shift[:, None, :]
    wrapped = true.copy()
    wrapped[:, :, :2] = np.mod(wrapped[:, :, :2], 10.0)
    unwrap_bodies(wrapped, ref, box, (True, True))
    d = wrapped - true
    assert np.allclose(d - d[:, :1, :], 0.0, atol=1e-12)          # rigid again, up to one period shift
    assert np.allclose(d[:, 0, :2] / 10.0, np.round(d[:, 0, :2] / 10.0), atol=1e-12)
