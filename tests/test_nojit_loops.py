"""The deposition loops (``sdbd/_kernels/loop.py`` for any body, ``spheres.py`` for spheres) run
as plain Python (``NUMBA_DISABLE_JIT=1``, in a child process: the switch is read when numba is
imported) on tiny scenes and give beds equal bit for bit to the jitted ones, counters included.
This keeps the loops inspectable with a debugger and coverage, and checks that nothing in them
depends on numba's typing (integer widths, wrap-around of the uint64 stream)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sdbd
from sdbd.scene import Component, Scene, Wall
from sdbd.templates import parse_shape

ARRAYS = ("sphere_centers", "sphere_radii", "sphere_body", "body_template", "body_com", "body_quat", "body_scale",
          "contact_offset", "contact_sphere", "contact_kind", "contact_index")


def scenes():
    """(name, scene, fast_path): the sphere kernel, the general loop on spheres and on rigid
    bodies in a walled box with a fixed sphere, a mixture and a tilted wall."""
    sphere, rod = parse_shape("sphere"), parse_shape("rod:2")
    yield "spheres, sphere kernel", Scene.periodic_box([Component(sphere, 1.0)], 30, base=(3.0, 3.0), seed=1), True
    yield "spheres, general loop", Scene.periodic_box([Component(sphere, 1.0)], 30, base=(3.0, 3.0), seed=1), False
    yield "rods and spheres, walled box", Scene.walled_box(
        [Component(rod, 0.5), Component(sphere, 0.5)], 12, base=(3.0, 3.0), seed=2,
        fixed_centers=[[1.5, 1.5, 0.5]], fixed_radii=[0.5]), None
    yield "tetrapods on a tilted wall", Scene(
        [Component(parse_shape("tetrapod:2"), 1.0)], 6, base=(5.0, 5.0), periodic=(True, False), seed=3,
        walls=[Wall([0.0, 0.6, 0.8], 0.0), Wall([0.0, 1.0, 0.0], 0.0), Wall([0.0, -1.0, 0.0], -5.0)]), None


def summary(p):
    return {**{k: np.asarray(getattr(p, k)) for k in ARRAYS},
            "counters": json.dumps(p.meta["counters"], sort_keys=True)}


CHILD = r"""
import sys, warnings
import numpy as np
sys.path.insert(0, sys.argv[2])
# the uint64 mixing of the random stream wraps by design; plain numpy scalars warn about it
warnings.filterwarnings("ignore", "overflow encountered", RuntimeWarning)
import numba, sdbd
assert numba.config.DISABLE_JIT
import test_nojit_loops as T
out = {}
for i, (name, scene, fast) in enumerate(T.scenes()):
    for k, v in T.summary(sdbd.deposit(scene, fast_path=fast)).items():
        out[f"{i}/{k}"] = v
np.savez(sys.argv[1], **out)
"""


@pytest.fixture(scope="module")
def plain_python(tmp_path_factory):
    out = tmp_path_factory.mktemp("nojit") / "beds.npz"
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    res = subprocess.run([sys.executable, "-c", CHILD, str(out), str(Path(__file__).parent)], env=env,
                         capture_output=True, text=True, timeout=1200)
    assert res.returncode == 0, res.stderr[-4000:]
    with np.load(out) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.parametrize("index", range(len(list(scenes()))), ids=[s[0] for s in scenes()])
def test_plain_python_loops_match_the_jitted_ones(plain_python, index):
    name, scene, fast = list(scenes())[index]
    jit = summary(sdbd.deposit(scene, fast_path=fast))
    assert jit["counters"] == str(plain_python[f"{index}/counters"])
    assert json.loads(jit["counters"])["events"] > scene.count  # bodies did roll, not only fall
    for k in ARRAYS:
        a, b = jit[k], plain_python[f"{index}/{k}"]
        assert a.dtype == b.dtype and a.shape == b.shape, k
        assert np.array_equal(a, b), (k, np.abs(a - b).max() if a.dtype.kind == "f" else None)
