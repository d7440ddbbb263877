"""sdbd: steepest descent ballistic deposition of rigid multisphere particles.

>>> import sdbd
>>> scene = sdbd.Scene.periodic_box(sdbd.parse_shape("rod:3"), count=100, base=(10, 10), seed=1)
>>> packing = sdbd.deposit(scene)
"""
from .deposit import DepositionError, deposit
from .packing import Packing, load
from .scene import Component, Material, Scene, SizeDistribution, Tolerances, Wall, cylinder_spheres, rough_floor
from .templates import Template, parse_shape

__version__ = "0.1.0"

__all__ = [
    "Template", "parse_shape", "Scene", "Wall", "Component", "SizeDistribution", "Material", "Tolerances",
    "rough_floor", "cylinder_spheres", "deposit", "DepositionError", "Packing", "load", "__version__",
]
