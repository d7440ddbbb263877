"""The contact physics of docs/contact-physics.md as written into the LIGGGHTS deck and the YADE
script (no programs needed), and its restitution calibration."""
from __future__ import annotations

import math

import numpy as np
import pytest

from plugins.dem import engine_restitution, tension_free_restitution, damping_ratio
from plugins.liggghts.deck import build_deck
from plugins.yade.script import build_script, plane_material
from sdbd.scene import Material, Scene
from sdbd.templates import parse_shape


def _rough_floor_rods():
    g = np.arange(4) + 0.5
    x, y = np.meshgrid(g, g)
    fc = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 0.5)])
    return Scene.periodic_box(parse_shape("rod:3"), 20, base=(4.0, 4.0), floor=False, fixed_centers=fc,
                              fixed_radii=np.full(len(fc), 0.5), seed=5)


def test_restitution_calibration_round_trip():
    assert engine_restitution(0.3) == pytest.approx(0.16522, abs=1e-4)
    for e in (0.2, 0.3, 0.5, 0.9):
        assert tension_free_restitution(damping_ratio(engine_restitution(e))) == pytest.approx(e, abs=1e-6)
    # without the cut-off the engines' formula would be exact: the cut-off alone raises 0.3 to 0.397
    assert tension_free_restitution(damping_ratio(0.3)) == pytest.approx(0.3971, abs=1e-3)
    assert engine_restitution(1.0) == 1.0
    with pytest.raises(ValueError, match="cannot be reached"):
        engine_restitution(0.1)


def test_liggghts_deck_follows_the_convention():
    scene = Scene.walled_box(parse_shape("rod:3"), 20, base=(6.0, 6.0), seed=3)
    deck, _ = build_deck(scene)
    pair = next(ln for ln in deck.splitlines() if ln.startswith("pair_style"))
    walls = [ln for ln in deck.splitlines() if "wall/gran" in ln]
    assert pair.endswith("limitForce on") and walls and all(w.endswith("limitForce on") for w in walls)
    e_line = next(ln for ln in deck.splitlines() if "coefficientRestitution" in ln and ln.startswith("fix"))
    assert float(e_line.split()[-1]) == pytest.approx(engine_restitution(0.3))


def test_liggghts_fixed_spheres_are_frozen():
    deck, info = build_deck(_rough_floor_rods())
    lines = deck.splitlines()
    assert f"group fixed_spheres type {info['fixed_type']}" in lines
    assert "fix freeze_fixed fixed_spheres freeze" in lines
    # the group is defined before fix multisphere (which forbids later group commands)
    assert lines.index("fix freeze_fixed fixed_spheres freeze") < lines.index("fix integrate_bodies all multisphere")


def test_yade_script_follows_the_convention():
    scene = Scene.walled_box(parse_shape("rod:3"), 20, base=(6.0, 6.0), seed=3,
                             material=Material(rolling_friction=0.4))
    script, d = build_script(scene)
    p = d["params"]
    assert "betan=MatchMaker" in script and "en=MatchMaker" not in script.replace("betan=MatchMaker", "")
    assert 'O.bodies[mid].state.mass = S["mass"]' in script
    assert "material=wall_mat" in script
    assert p["e"] == pytest.approx(engine_restitution(0.3)) and p["e_nominal"] == 0.3
    assert p["rolling"]["eta"] == pytest.approx(0.2)
    assert (p["wall_E"], p["wall_nu"]) == plane_material(1e7, 0.3)


def test_plane_material_reproduces_the_plane_stiffnesses():
    """YADE's box-sphere contact (R = r/2) with the wall material has kn and ks of a sphere on a
    plane (R = r) of the body material, by YADE's combination rules."""
    E, nu, r = 1e7, 0.3, 1.0
    Ew, nuw = plane_material(E, nu)
    G, Gw = E / (2 * (1 + nu)), Ew / (2 * (1 + nuw))
    e_yade = E * Ew / ((1 - nu**2) * Ew + (1 - nuw**2) * E)
    kn_yade, kn_plane = e_yade * math.sqrt(r / 2), E / (2 * (1 - nu**2)) * math.sqrt(r)
    ks_yade = (G + Gw) / 2 * math.sqrt(r / 2) / (2 - (nu + nuw) / 2)
    ks_plane = G / (2 - nu) * math.sqrt(r)
    assert kn_yade == pytest.approx(kn_plane, rel=1e-12)
    assert ks_yade == pytest.approx(ks_plane, rel=1e-12)
