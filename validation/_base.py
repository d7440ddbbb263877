"""Shared machinery of the metric classes (freud-like: parameters in ``__init__``,
``compute(bed)`` returns ``self``, results as read-only properties)."""

from __future__ import annotations

import numpy as np

from .bed import Bed
from .region import Region

__all__ = ["Analysis", "NotComputedError", "check_margin"]


class NotComputedError(AttributeError):
    """A result was read before :meth:`compute` was called."""


def check_margin(margin):
    try:
        m = float(margin)
    except (TypeError, ValueError):
        raise ValueError(f"margin must be a number of diameters, got {margin!r}") from None
    if not (np.isfinite(m) and m >= 0):
        raise ValueError(f"margin must be a finite number of diameters >= 0, got {margin!r}")
    return m


def check_positive(name, value, allow_none=True):
    if value is None and allow_none:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {value!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


class Analysis:
    """Base of every metric.

    Parameters
    ----------
    margin : float
        Bulk margin ``k`` in diameters (distance of the bulk region from the floor, the walls
        and the free surface). Ignored when ``region`` is given.
    region : Region or dict, optional
        A user-chosen region (length units).
    diameter : float, optional
        The length of one diameter, the unit of ``margin`` and of relative tolerances.
        Default: the bed's mean sphere diameter.
    """

    _results = ()

    def __init__(self, margin=3.0, region=None, diameter=None):
        self.margin = check_margin(margin)
        if region is not None and not isinstance(region, Region):
            if isinstance(region, dict):
                region = Region.from_dict(region)
            else:
                raise ValueError(f"region must be a Region or a dict, got {type(region).__name__}")
        self.region_param = region
        self.diameter_param = check_positive("diameter", diameter)
        self._r = None

    def _setup(self, bed):
        bed = Bed.from_any(bed)
        d = self.diameter_param or bed.mean_diameter
        if self.region_param is not None:
            region = self.region_param.check_bounds(bed)
        else:
            region = Region.bulk(bed, margin=self.margin, diameter=d)
        return bed, d, region

    def _get(self, name):
        if self._r is None:
            raise NotComputedError(f"{type(self).__name__}.{name}: call compute(bed) first")
        return self._r[name]

    @property
    def region(self):
        """The :class:`Region` used by the last :meth:`compute`."""
        return self._get("region")

    @property
    def diameter(self):
        """The length of one diameter used by the last :meth:`compute`."""
        return self._get("diameter")


def result(name, doc):
    """A read-only property reading result ``name``."""
    return property(lambda self: self._get(name), doc=doc)
