"""Measurement regions: user-given boxes or cylinders, or the automatic bulk region."""

from __future__ import annotations

import numpy as np

from .lib.heightmap import column_tops

__all__ = ["Region", "free_surface_height"]

_INF = np.inf


class Region:
    """A measurement region: an axis-aligned box, or a vertical cylinder, times a z-slab.

    Parameters
    ----------
    z : (2,) float
        ``(z0, z1)``, ``z0 < z1``.
    x, y : (2,) float, optional
        Lateral bounds of a box; ``None`` means the whole axis (on a periodic axis: the
        whole period). On a periodic axis finite bounds are in wrapped coordinates
        ``0 <= x0 < x1 <= Lx``.
    cylinder : (3,) float, optional
        ``(cx, cy, R)``: the region is ``|(x, y) - (cx, cy)| <= R``; excludes ``x, y``.

    Notes
    -----
    All bounds are in length units (not diameters).
    """

    def __init__(self, z, x=None, y=None, cylinder=None):
        z0, z1 = (float(v) for v in z)
        if not (np.isfinite(z0) and np.isfinite(z1) and z1 > z0):
            raise ValueError(f"region z bounds must be finite with z1 > z0, got {z!r}")
        self.z = (z0, z1)
        if cylinder is not None:
            if x is not None or y is not None:
                raise ValueError("give either x/y bounds or a cylinder, not both")
            cx, cy, R = (float(v) for v in cylinder)
            if not R > 0:
                raise ValueError(f"cylinder radius must be > 0, got {R}")
            self.cylinder = (cx, cy, R)
            self.x = self.y = None
        else:
            self.cylinder = None
            for name, v in (("x", x), ("y", y)):
                if v is not None:
                    a, b = (float(t) for t in v)
                    if not b > a:
                        raise ValueError(f"region {name} bounds need {name}1 > {name}0, got {v!r}")
            self.x = None if x is None else tuple(float(t) for t in x)
            self.y = None if y is None else tuple(float(t) for t in y)

    # ------------------------------------------------------------------
    @classmethod
    def bulk(cls, bed, margin=3.0, diameter=None, column=2.0):
        """The bulk region: at least ``margin`` diameters from the floor, from every lateral
        wall (or, on non-periodic axes without walls, from the lateral extent of the spheres),
        and from the free surface.

        Parameters
        ----------
        bed : Bed
        margin : float
            ``k`` in diameters, ``>= 0``.
        diameter : float, optional
            Length of one diameter; default ``bed.mean_diameter``.
        column : float
            Width of the height-map columns in diameters (see :func:`free_surface_height`).

        Raises
        ------
        ValueError
            If the margins leave no bulk.
        """
        if not (np.isfinite(margin) and margin >= 0):
            raise ValueError(f"margin must be a finite number >= 0 (diameters), got {margin}")
        d = bed.mean_diameter if diameter is None else float(diameter)
        if not d > 0:
            raise ValueError(f"diameter must be > 0, got {diameter}")
        m = margin * d
        z0 = bed.floor_height + m
        zs = free_surface_height(bed, column=column * d)
        z1 = zs - m
        if not z1 > z0:
            raise ValueError(
                f"margin {margin} diameters leaves no bulk: floor at {bed.floor_height:.4g}, "
                f"free surface at {zs:.4g}, diameter {d:.4g}")
        if bed.cylinder is not None:
            cx, cy, R = bed.cylinder
            if not R - m > 0:
                raise ValueError(f"margin {margin} diameters leaves no bulk in the cylinder "
                                 f"of radius {R:.4g}")
            return cls((z0, z1), cylinder=(cx, cy, R - m))
        lo, hi = bed.lateral_bounds()
        lat = []
        for ax in range(2):
            if bed.periodic[ax]:
                lat.append(None)
                continue
            a, b = lo[ax] + m, hi[ax] - m
            if not b > a:
                raise ValueError(f"margin {margin} diameters leaves no bulk along "
                                 f"{'xy'[ax]} (extent {lo[ax]:.4g}..{hi[ax]:.4g})")
            lat.append((a, b))
        return cls((z0, z1), x=lat[0], y=lat[1])

    def shrunk(self, dz_low=0.0, dz_high=0.0, lateral=0.0, periodic=(False, False)):
        """A copy shrunk by the given lengths (lateral: on bounded, non-periodic sides)."""
        z0, z1 = self.z[0] + dz_low, self.z[1] - dz_high
        if not z1 > z0:
            raise ValueError("region shrinks to nothing in z")
        if self.cylinder is not None:
            cx, cy, R = self.cylinder
            if not R - lateral > 0:
                raise ValueError("region shrinks to nothing laterally")
            return Region((z0, z1), cylinder=(cx, cy, R - lateral))
        out = []
        for ax, v in enumerate((self.x, self.y)):
            if v is None or periodic[ax]:
                out.append(v)
            else:
                a, b = v[0] + lateral, v[1] - lateral
                if not b > a:
                    raise ValueError("region shrinks to nothing laterally")
                out.append((a, b))
        return Region((z0, z1), x=out[0], y=out[1])

    # ------------------------------------------------------------------
    def lateral(self):
        """``None`` (no lateral cut), ``("rect", x0, x1, y0, y1)`` or ``("disk", cx, cy, R)``."""
        if self.cylinder is not None:
            return ("disk",) + self.cylinder
        if self.x is None and self.y is None:
            return None
        x = self.x or (-_INF, _INF)
        y = self.y or (-_INF, _INF)
        return ("rect", x[0], x[1], y[0], y[1])

    def area(self, bed):
        """Lateral area (length²); whole axes take the base length of ``bed``."""
        if self.cylinder is not None:
            return float(np.pi * self.cylinder[2] ** 2)
        lo, hi = bed.lateral_bounds()
        lx = (self.x[1] - self.x[0]) if self.x is not None else hi[0] - lo[0]
        ly = (self.y[1] - self.y[0]) if self.y is not None else hi[1] - lo[1]
        return float(lx * ly)

    def volume(self, bed):
        """Volume (length³)."""
        return self.area(bed) * (self.z[1] - self.z[0])

    def check_bounds(self, bed):
        """Raise ``ValueError`` when lateral bounds leave ``[0, L]`` on a periodic axis of
        ``bed`` (points are wrapped into it, so such a region would silently lose a part)."""
        for ax, name in enumerate("xy"):
            v = (self.x, self.y)[ax]
            if v is not None and bed.periodic[ax] and not (0.0 <= v[0] and v[1] <= bed.box[ax]):
                raise ValueError(f"region {name} bounds {list(v)} leave [0, {bed.box[ax]:g}] on the periodic "
                                 f"{name} axis: give wrapped bounds 0 <= {name}0 < {name}1 <= L{name}")
        return self

    def contains(self, points, bed=None):
        """(K,) bool: points (K, 3) inside (wrapped on the periodic axes of ``bed``)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if bed is not None:
            p = bed.wrap(p)
        ok = (p[:, 2] >= self.z[0]) & (p[:, 2] <= self.z[1])
        if self.cylinder is not None:
            cx, cy, R = self.cylinder
            return ok & ((p[:, 0] - cx) ** 2 + (p[:, 1] - cy) ** 2 <= R * R)
        if self.x is not None:
            ok &= (p[:, 0] >= self.x[0]) & (p[:, 0] <= self.x[1])
        if self.y is not None:
            ok &= (p[:, 1] >= self.y[0]) & (p[:, 1] <= self.y[1])
        return ok

    def z_blocks(self, block_height):
        """Edges of equal z-slabs of height about ``block_height`` covering the region
        (at least one slab)."""
        if not block_height > 0:
            raise ValueError(f"block height must be > 0, got {block_height}")
        n = max(1, int(np.floor((self.z[1] - self.z[0]) / block_height)))
        return np.linspace(self.z[0], self.z[1], n + 1)

    def to_dict(self):
        """JSON-friendly description."""
        d = {"z": list(self.z)}
        if self.cylinder is not None:
            d["cylinder"] = list(self.cylinder)
        else:
            d["x"] = None if self.x is None else list(self.x)
            d["y"] = None if self.y is None else list(self.y)
        return d

    @classmethod
    def from_dict(cls, d):
        return cls(d["z"], x=d.get("x"), y=d.get("y"), cylinder=d.get("cylinder"))

    def __repr__(self):
        return f"Region({self.to_dict()})"


def free_surface_height(bed, column=None):
    """Height of the free surface: the lowest column top of the bed's height map.

    The base is split into square-ish columns of width ``column`` (length; default two mean
    diameters) and each column's height is the highest sphere top ``z + r`` among the spheres
    whose (wrapped) centre lies in it. The free surface height is the minimum over the
    non-empty columns (inside the cylinder for cylindrical beds), so that a region below it by
    ``k`` diameters is at least ``k`` diameters below every column top.
    """
    col = 2.0 * bed.mean_diameter if column is None else float(column)
    lo, hi = bed.lateral_bounds()
    c = bed.wrapped_centers
    tops, (ex, ey) = column_tops(c, bed.sphere_radii, lo, hi, col)
    if bed.cylinder is not None:
        cx, cy, R = bed.cylinder
        xm = 0.5 * (ex[1:] + ex[:-1])
        ym = 0.5 * (ey[1:] + ey[:-1])
        X, Y = np.meshgrid(xm, ym, indexing="ij")
        inside = (X - cx) ** 2 + (Y - cy) ** 2 <= (R - 0.5 * col) ** 2
        if inside.any():
            tops = tops[inside]
    tops = tops[np.isfinite(tops)]
    if tops.size == 0:
        raise ValueError("no sphere inside the base: cannot find the free surface")
    return float(tops.min())
