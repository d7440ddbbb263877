"""Neutral measurement of settled beds from any engine (sdbd, LIGGGHTS, YADE).

Every metric is a thin class: parameters are validated in ``__init__``, ``compute(bed)``
returns ``self``, results are read-only properties. Input is a :class:`Bed` (from arrays, a
``Packing``-like object, or the ``.npz`` bed file); numerical kernels live in
:mod:`validation.lib`.
"""

from .bed import Bed
from .compare import Comparison, Tolerance, compare
from .coordination import DEFAULT_CONTACT_TOL, Coordination
from .measure import Measurement, measure
from .orientation import Orientation
from .packing_fraction import PackingFraction, PhiProfile, RadialPhiProfile
from .rdf import RDF, MDAnalysisRDF
from .region import Region, free_surface_height

__all__ = [
    "Bed", "Region", "free_surface_height", "PackingFraction", "PhiProfile", "RadialPhiProfile",
    "Coordination", "DEFAULT_CONTACT_TOL", "RDF", "MDAnalysisRDF", "Orientation", "Measurement",
    "measure", "compare", "Comparison", "Tolerance",
]
