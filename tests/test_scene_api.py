"""Scene, Wall, SizeDistribution, Material, Tolerances: validation and round trips."""
import math

import numpy as np
import pytest

import sdbd
from sdbd import Component, Material, Scene, SizeDistribution, Tolerances, Wall


def rod():
    return sdbd.parse_shape("rod:3")


def test_fractions_are_normalised_and_round_trip():
    s = Scene([(rod(), 3.0), (sdbd.parse_shape("sphere"), 1.0)], 10, (8, 8), seed=4)
    assert np.allclose(s.fractions, [0.75, 0.25])
    t = Scene.from_dict(s.to_dict())
    assert t.to_dict() == s.to_dict()


@pytest.mark.parametrize("kwargs, message", [
    (dict(count=-1), "count"),
    (dict(base=(0, 5)), "base lengths must be positive"),
    (dict(base=(math.nan, 5)), "finite"),
    (dict(seed=-3), "seed"),
    (dict(fixed_centers=[[0, 0, math.nan]], fixed_radii=[0.5]), "NaN"),
    (dict(fixed_centers=[[0, 0, 1]], fixed_radii=[-0.5]), "positive"),
    (dict(fixed_centers=[[0, 0, 1]]), "together"),
    (dict(on_guard="ignore"), "on_guard"),
    (dict(floor=False), "fall forever"),
    (dict(sticky_floor=True, floor=False, fixed_centers=[[1, 1, 0.5]], fixed_radii=[0.5]), "sticky_floor"),
])
def test_bad_scene_is_refused_with_a_named_error(kwargs, message):
    args = dict(count=10, base=(8, 8))
    args.update(kwargs)
    count, base = args.pop("count"), args.pop("base")
    with pytest.raises(ValueError, match=message):
        Scene(rod(), count, base, **args)


def test_body_wider_than_periodic_base():
    with pytest.raises(ValueError, match="wider than the periodic base"):
        Scene(sdbd.parse_shape("rod:6"), 10, (5, 20))
    # fine when that axis is walled instead
    Scene(sdbd.parse_shape("rod:6"), 10, (5, 20), periodic=(False, True))


def test_wall_normal_must_be_unit():
    with pytest.raises(ValueError, match="unit vector"):
        Wall((0, 0, 2), 0.0)
    w = Wall.inclined(30.0)
    assert np.isclose(np.linalg.norm(w.normal), 1.0)


def test_size_distribution_and_material_checks():
    assert SizeDistribution.parse("uniform:0.2").width == 0.2
    with pytest.raises(ValueError, match="unknown size distribution"):
        SizeDistribution.parse("gauss:0.1")
    with pytest.raises(ValueError, match="needs width"):
        SizeDistribution("uniform", 0.0)
    with pytest.raises(ValueError, match="poisson_ratio"):
        Material(poisson_ratio=0.7)
    with pytest.raises(ValueError, match="too loose"):
        Tolerances(touch=0.1)


def test_mean_body_volume_of_uniform_sizes():
    sph = sdbd.parse_shape("sphere")
    s = Scene([Component(sph, 1.0, SizeDistribution("uniform", 0.2))], 10, (8, 8))
    rng = np.random.default_rng(0)
    scales = rng.uniform(0.8, 1.2, 400_000)
    assert np.isclose(s.mean_body_volume(), sph.volume * np.mean(scales**3), rtol=2e-3)


def test_containers_are_inferred():
    sph = sdbd.parse_shape("sphere")
    assert Scene.periodic_box(sph, 5).container == "periodic"
    assert Scene.walled_box(sph, 5).container == "box"
    cyl = Scene.cylinder_container(sph, 5, radius=4.0, height=6.0)
    assert cyl.container == "cylinder" and len(cyl.fixed_radii) > 0
    # every tile sphere sits outside the inner radius
    cx, cy, r = cyl.cylinder
    d = np.hypot(cyl.fixed_centers[:, 0] - cx, cyl.fixed_centers[:, 1] - cy)
    assert np.all(d - cyl.fixed_radii >= r - 1e-12)
