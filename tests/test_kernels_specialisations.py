"""No kernel function is compiled for a literal argument type.

numba types a constant such as the ``0`` a counter starts from as ``Literal[int](0)`` and, when
that variable is handed to a jitted callee before the loop that changes it is typed, compiles
the callee (and everything it calls) a second time for the literal: seconds of cold compile per
kernel for nothing. The kernels start such counters as ``np.int64(0)``.

"""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys
import sdbd
from numba.core.registry import CPUDispatcher
for shape in ("sphere", "rod:2"):
    sdbd.deposit(sdbd.Scene.periodic_box(sdbd.parse_shape(shape), 30, base=(3.0, 3.0), seed=1))
found = {}
for name, mod in sorted(sys.modules.items()):
    if not name.startswith("sdbd._kernels"):
        continue
    for attr, obj in vars(mod).items():
        if isinstance(obj, CPUDispatcher) and obj.__module__ == name:
            literal = [str(sig) for sig in obj.overloads if "Literal" in str(sig)]
            if literal:
                found[f"{name}.{attr}"] = literal
print(json.dumps(found))
"""


@pytest.mark.slow  # compiles both kernels from scratch (about a minute)
def test_no_kernel_function_is_compiled_for_a_literal_argument(tmp_path):
    # a fresh process (the tests of single helpers call them with literals on purpose) and an
    # empty cache: a caller loaded from the cache does not register its callees' specialisations
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p),
               NUMBA_CACHE_DIR=str(tmp_path))
    res = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, timeout=1200)
    assert res.returncode == 0, res.stderr[-4000:]
    found = json.loads(res.stdout.strip().splitlines()[-1])
    assert found == {}, found
