"""Property tests: a lateral translation of a periodic bed changes no metric."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from validation import RDF, Bed, Coordination, PackingFraction, Region
from validation.testing import jittered_fcc_bed

BED = jittered_fcc_bed((4, 4, 8), spacing=1.0, jitter=0.004, seed=11)
REG = Region((2.0, 8.0))
PF0 = PackingFraction(region=REG).compute(BED)
CO0 = Coordination(contact_tol=1e-2, region=REG).compute(BED)
G0 = RDF(r_max=2.0, bin_width=0.05, region=REG).compute(BED)


@settings(max_examples=15, deadline=None)
@given(st.floats(-20, 20), st.floats(-20, 20), st.booleans())
def test_translation_invariance(dx, dy, unwrap):
    c = np.array(BED.sphere_centers) + [dx, dy, 0.0]
    if not unwrap:
        c[:, 0] %= BED.box[0]
        c[:, 1] %= BED.box[1]
    b = Bed(c, BED.sphere_radii, box=BED.box, periodic=(True, True))
    assert abs(PackingFraction(region=REG).compute(b).phi - PF0.phi) < 1e-12
    co = Coordination(contact_tol=1e-2, region=REG).compute(b)
    assert np.array_equal(co.sphere_contacts, CO0.sphere_contacts)
    g = RDF(r_max=2.0, bin_width=0.05, region=REG).compute(b)
    assert g.n_reference == G0.n_reference
    assert np.abs(g.counts - G0.counts).sum() <= 4  # round-off at bin edges only
