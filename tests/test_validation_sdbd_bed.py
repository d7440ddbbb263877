"""Cross-check on a real SDBD bed (slow; needs the sdbd engine): the reference values of
docs/model.md section 7, bulk φ = 0.581 ± 0.002 and bulk Z = 6, measured by the neutral code,
also through the .npz file and the Packing object."""

import numpy as np
import pytest

from validation import Bed, measure

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def packing():
    # a DepositionError here is a failure of the engine on its reference scene, never a skip
    from sdbd.deposit import deposit
    from sdbd.scene import Component, Scene
    from sdbd.templates import parse_shape

    scene = Scene.periodic_box([Component(parse_shape("sphere"), 1.0)], 6000, base=(15.0, 15.0),
                               seed=0)
    return deposit(scene)


def test_sdbd_monodisperse_reference_values(packing, tmp_path):
    m = measure(Bed.from_packing(packing), margin=3)
    assert m["phi_bulk"] == pytest.approx(0.581, abs=0.002 + 3 * m.error("phi_bulk"))
    assert m["z_sphere"] == pytest.approx(6.0, abs=0.05)
    assert m["rattler_fraction"] == 0.0
    path = tmp_path / "bed.npz"
    packing.save(path)
    m2 = measure(Bed.from_npz(path), margin=3)
    assert m2.values == m.values
    assert np.isfinite(m.error("z_sphere"))
