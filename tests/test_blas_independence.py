"""Template mass properties and SDBD beds do not depend on the CPU's BLAS kernel.

OpenBLAS picks its kernels from the CPU, and kernels round differently (FMA, blocking), so
anything computed with ``@``/``dot``/``einsum``/``linalg`` can change in the last bit from one
machine to another.  One ULP in a template's centre of mass changes the body frame and then the
whole bed.  The tests run the same computation in subprocesses under two ``OPENBLAS_CORETYPE``
settings (which emulate two CPUs on one machine) and compare the results bit for bit.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Two OpenBLAS kernel families with different rounding (SSE without FMA vs AVX2 with FMA).
CORE_TYPES = ("Prescott", "Haswell")

SHAPES = ("agglomerate:20:3", "cube:2", "rod:3", "tetrapod:2", "spiky:2")

_ARCH = """
import json, numpy, scipy.linalg
from threadpoolctl import threadpool_info
print(json.dumps(sorted({d.get("architecture", "?") for d in threadpool_info()
                         if d.get("internal_api") == "openblas"})))
"""

# every Template attribute the engine, the packing file and the DEM exporters read
_TEMPLATE_BITS = """
import json, sys
import numpy as np
from sdbd.templates import parse_shape
out = {}
for spec in sys.argv[1:]:
    t = parse_shape(spec)
    arrays = {"centers": t.centers, "radii": t.radii, "inertia": t.inertia,
              "scalars": np.array([t.volume, t.volume_error, t.com_error, t.bounding_radius,
                                   t.extent])}
    out[spec] = {k: np.ascontiguousarray(v, dtype=np.float64).tobytes().hex()
                 for k, v in arrays.items()}
    out[spec]["method"] = t.to_dict()["method"]
print(json.dumps(out))
"""

_BED_HASH = """
import hashlib, sys
import numpy as np
import sdbd
scene = sdbd.Scene.periodic_box(sdbd.parse_shape("agglomerate:20:3"), 40, (7.0, 7.0), seed=1)
p = sdbd.deposit(scene)
h = hashlib.sha256()
for a in (p.sphere_centers, p.body_com, p.body_quat):
    h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
print(h.hexdigest())
"""

# the orientation metrics of small SDBD beds (whose bits the test above pins down)
_ORIENTATION = """
import json
import sdbd
from validation import Bed, Orientation, Region
out = {}
for spec in ("cube:2", "tetrapod:2", "rod:3"):
    scene = sdbd.Scene.periodic_box(sdbd.parse_shape(spec), 60, (6.0, 6.0), seed=2)
    bed = Bed.from_packing(sdbd.deposit(scene))
    try:
        o = Orientation(region=Region((-100.0, 100.0))).compute(bed)
    except ValueError as exc:
        out[spec] = str(exc)
    else:
        out[spec] = [float(o.S).hex(), float(o.S_vertical).hex()]
print(json.dumps(out))
"""


def _run(code: str, core_type: str, *args: str) -> str:
    env = dict(os.environ, OPENBLAS_CORETYPE=core_type, PYTHONPATH=str(ROOT),
               OPENBLAS_NUM_THREADS="1")
    res = subprocess.run([sys.executable, "-c", code, *args], env=env, cwd=ROOT,
                         capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, f"subprocess under {core_type} failed:\n{res.stderr}"
    return res.stdout.strip().splitlines()[-1]


@pytest.fixture(scope="module")
def core_types() -> tuple[str, str]:
    """The two core types, after checking that OpenBLAS really switches kernels."""
    pytest.importorskip("threadpoolctl")
    archs = [json.loads(_run(_ARCH, ct)) for ct in CORE_TYPES]
    if not all(archs) or archs[0] == archs[1]:
        pytest.skip(f"numpy/scipy's BLAS does not switch kernels with OPENBLAS_CORETYPE "
                    f"(architectures {archs}); cannot emulate a second CPU here")
    return CORE_TYPES


def test_template_mass_properties_bit_identical_across_blas_kernels(core_types):
    a, b = (json.loads(_run(_TEMPLATE_BITS, ct, *SHAPES)) for ct in core_types)
    assert a["agglomerate:20:3"]["method"] == "qmc"  # the quasi-Monte-Carlo path is covered
    for spec in SHAPES:
        for key in a[spec]:
            assert a[spec][key] == b[spec][key], f"{spec} {key} differs between {core_types}"


def test_agglomerate_bed_bit_identical_across_blas_kernels(core_types):
    a, b = (_run(_BED_HASH, ct) for ct in core_types)
    assert a == b, f"bed hashes differ between {core_types}: {a} vs {b}"


def test_orientation_metrics_independent_of_blas_kernels(core_types):
    a, b = (json.loads(_run(_ORIENTATION, ct)) for ct in core_types)
    assert a == b, f"orientation metrics differ between {core_types}: {a} vs {b}"
    assert "not applicable" in a["cube:2"] and "not applicable" in a["tetrapod:2"]
    assert isinstance(a["rod:3"], list)


def test_template_does_not_use_numpys_simd_transcendentals(monkeypatch):
    """numpy's AVX-512 sin/cos/cbrt round differently from libm.  A machine without AVX-512
    cannot show that, so numpy's functions are perturbed (by a relative 1e-6, enough for
    any use to show in the bits) and the template must not change."""
    import numpy as np

    from sdbd.templates import parse_shape

    def bits(t):
        return [np.asarray(a, dtype=float).tobytes() for a in (t.centers, t.inertia, t.volume)]

    ref = bits(parse_shape("agglomerate:20:3"))
    for name in ("sin", "cos", "cbrt"):
        f = getattr(np, name)
        monkeypatch.setattr(np, name, lambda x, *a, _f=f, **k: _f(x, *a, **k) * (1.0 + 1e-6))
    assert bits(parse_shape("agglomerate:20:3")) == ref
