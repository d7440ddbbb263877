"""All metrics of one bed in one call, as a flat, JSON-ready :class:`Measurement`."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from .bed import Bed
from .coordination import DEFAULT_CONTACT_TOL, Coordination
from .orientation import Orientation
from .packing_fraction import PackingFraction
from .rdf import RDF
from .region import Region

__all__ = ["Measurement", "measure"]


def _num(x):
    if x is None:
        return None
    if isinstance(x, (int, np.integer)) and not isinstance(x, bool):
        return int(x)
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass
class Measurement:
    """Scalar metrics of one bed with their standard errors.

    Attributes
    ----------
    values : dict[str, float]
        Metric name → value (``phi_bulk``, ``z_sphere``, ``z_body``, ...).
    errors : dict[str, float]
        Metric name → one standard error (NaN/None where not available).
    info : dict
        Everything needed to reproduce the numbers: ``margin``, ``contact_tol``,
        ``diameter``, ``region``, ``engine``, counts, methods.
    arrays : dict[str, list]
        Optional curves (e.g. ``rdf_r``, ``rdf_g``).
    """

    values: dict = field(default_factory=dict)
    errors: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    arrays: dict = field(default_factory=dict)

    def __getitem__(self, key):
        return self.values[key]

    def error(self, key):
        """Standard error of ``key`` (NaN when unknown)."""
        e = self.errors.get(key)
        return float("nan") if e is None else float(e)

    def to_dict(self):
        """One flat JSON-ready dict: every value ``k`` with its error as ``k_err``, then the
        info keys, then the arrays."""
        out = {}
        for k, v in self.values.items():
            out[k] = _num(v)
            if k in self.errors:
                out[k + "_err"] = _num(self.errors[k])
        for k, v in self.info.items():
            out[k] = v
        for k, v in self.arrays.items():
            out[k] = [_num(x) for x in np.asarray(v, dtype=float).ravel()]
        return out

    def to_json(self, **kw):
        return json.dumps(self.to_dict(), **kw)

    @classmethod
    def from_dict(cls, d, metrics=None):
        """Inverse of :meth:`to_dict` (``metrics``: names of the value keys; default every
        numeric key that is not an ``*_err`` key, an info key or a list)."""
        info_keys = set(_INFO_KEYS)
        values, errors, info, arrays = {}, {}, {}, {}
        for k, v in d.items():
            if k.endswith("_err") and k[:-4] in d:
                continue
            if isinstance(v, list):
                arrays[k] = v
            elif k in info_keys or isinstance(v, (str, dict, bool)) or (
                    metrics is not None and k not in metrics):
                info[k] = v
            else:
                values[k] = float("nan") if v is None else v
                if k + "_err" in d:
                    e = d[k + "_err"]
                    errors[k] = float("nan") if e is None else e
        return cls(values, errors, info, arrays)

    @classmethod
    def from_json(cls, text):
        return cls.from_dict(json.loads(text))


_INFO_KEYS = ("margin", "contact_tol", "diameter", "region", "engine", "n_spheres", "n_bodies",
              "n_blocks", "phi_method", "rattler_min", "n_qmc", "seed", "rdf_r_max",
              "rdf_n_reference", "block_height", "phi_err_stat", "phi_err_geom", "orientation")


def measure(bed, margin=3.0, contact_tol=DEFAULT_CONTACT_TOL, diameter=None, region=None,
            rdf=False, rdf_r_max=None, rdf_max_reference=None, orientation=None,
            body_frame_axis=None, n_qmc=1024, seed=0, rattler_min=3, block_height=2.5):
    """Measure every metric of a bed.

    Parameters
    ----------
    bed : Bed, path to ``.npz`` or Packing-like object
    margin : float
        Bulk margin in diameters (default 3).
    contact_tol : float
        Contact gap tolerance relative to the pair's mean diameter (default 1e-4).
    diameter : float, optional
        Length of one diameter (default: mean sphere diameter).
    region : Region or dict, optional
        User-chosen bulk region (overrides ``margin``).
    rdf : bool
        Also compute g(r) of sphere centres (fast path) and report its first peak.
    rdf_r_max, rdf_max_reference :
        Passed to :class:`validation.rdf.RDF`.
    orientation : bool, optional
        Compute the orientation order; default: when some body has more than one sphere.
    body_frame_axis : (3,) float, optional
        Passed to :class:`validation.orientation.Orientation`.
    n_qmc, seed, rattler_min, block_height :
        Passed to the metric classes.

    Returns
    -------
    Measurement
        Values: ``phi_bulk``, ``z_sphere``, ``z_body``, ``z_body_neighbors``,
        ``z_sphere_boundary``, ``z_body_nonrattler``, ``rattler_fraction``,
        ``n_bodies_bulk``, ``n_spheres_bulk``, and with ``orientation``:
        ``nematic_S``, ``S_vertical``; with ``rdf``: ``rdf_peak_r``, ``rdf_peak_g``.
        Errors on the first six and the orientation values. Info: ``margin``,
        ``contact_tol``, ``diameter``, ``region``, ``engine``, ``n_spheres``, ``n_bodies``,
        ``phi_err_geom``...
    """
    bed = Bed.from_any(bed)
    d = float(diameter) if diameter is not None else bed.mean_diameter
    if region is None:
        region = Region.bulk(bed, margin=margin, diameter=d)
    elif isinstance(region, dict):
        region = Region.from_dict(region)
    common = dict(margin=margin, region=region, diameter=d)
    pf = PackingFraction(block_height=block_height, n_qmc=n_qmc, seed=seed, **common).compute(bed)
    co = Coordination(contact_tol=contact_tol, rattler_min=rattler_min,
                      block_height=block_height, **common).compute(bed)
    v = {"phi_bulk": pf.phi, "z_sphere": co.z_sphere, "z_body": co.z_body,
         "z_body_neighbors": co.z_body_neighbors, "z_sphere_boundary": co.z_sphere_boundary,
         "z_body_nonrattler": co.z_body_nonrattler, "rattler_fraction": co.rattler_fraction,
         "n_bodies_bulk": co.n_bodies_bulk, "n_spheres_bulk": co.n_spheres_bulk}
    e = {"phi_bulk": pf.phi_err, "z_sphere": co.z_sphere_err, "z_body": co.z_body_err,
         "z_body_neighbors": co.z_body_neighbors_err,
         "z_body_nonrattler": co.z_body_nonrattler_err}
    info = {"margin": float(margin), "contact_tol": float(contact_tol), "diameter": d,
            "region": region.to_dict(), "engine": bed.engine, "n_spheres": bed.n_spheres,
            "n_bodies": bed.n_bodies, "n_blocks": pf.n_blocks, "block_height": block_height,
            "phi_err_stat": _num(pf.phi_err_stat), "phi_err_geom": _num(pf.phi_err_geom),
            "phi_method": ("exact" if pf.info["n_qmc_spheres"] == 0 else
                           f"union volume, {pf.info['n_qmc_spheres']} spheres by QMC"),
            "rattler_min": rattler_min, "n_qmc": n_qmc, "seed": seed}
    arrays = {}
    if orientation is None:
        orientation = bool(np.any(bed.spheres_per_body > 1)) or bed.has_body_axis
    if orientation:
        try:
            o = Orientation(body_frame_axis=body_frame_axis, block_height=block_height,
                            **common).compute(bed)
        except ValueError as exc:
            info["orientation"] = str(exc)
        else:
            v["nematic_S"], e["nematic_S"] = o.S, o.S_err
            v["S_vertical"], e["S_vertical"] = o.S_vertical, o.S_vertical_err
    if rdf:
        if rdf_r_max is None:
            rdf_r_max = 5.0 * d
            for ax in range(2):
                if bed.periodic[ax]:
                    rdf_r_max = min(rdf_r_max, 0.499 * float(bed.box[ax]))
        g = RDF(r_max=rdf_r_max, max_reference=rdf_max_reference, seed=seed,
                **common).compute(bed)
        k = int(np.argmax(g.rdf))
        v["rdf_peak_r"], v["rdf_peak_g"] = float(g.bin_centers[k]), float(g.rdf[k])
        info["rdf_r_max"] = float(g.bin_edges[-1])
        info["rdf_n_reference"] = g.n_reference
        arrays["rdf_r"] = g.bin_centers
        arrays["rdf_g"] = g.rdf
    return Measurement(v, e, info, arrays)
