"""sdbd._memory: large engine arrays in their own mapping behave as numpy's."""
import mmap
import pickle

import numpy as np
import pytest

from sdbd import _memory


@pytest.mark.parametrize("shape, dtype", [((10,), np.int32), ((1 << 20,), np.int64), ((300_000, 3), float)])
def test_zeros_and_full_are_numpys(shape, dtype):
    a = _memory.zeros(shape, dtype)
    assert a.shape == shape and a.dtype == dtype and a.flags.c_contiguous and a.flags.writeable
    assert not a.any()
    # large arrays own a private anonymous mapping (not numpy's huge-page advised memory)
    big = a.nbytes >= _memory._THRESHOLD
    owner = a
    while isinstance(owner, (np.ndarray, memoryview)):
        owner = owner.base if isinstance(owner, np.ndarray) else owner.obj
    assert isinstance(owner, mmap.mmap) == big
    a.reshape(-1)[-1] = 7
    assert a.reshape(-1)[-1] == 7 and a.sum() == 7
    f = _memory.full(shape, -1, dtype)
    assert f.dtype == dtype and np.all(f == -1)
    # pickles and copies like any array (the mapping is not shared)
    b = pickle.loads(pickle.dumps(a))
    assert np.array_equal(a, b) and not np.shares_memory(a, b)


def test_mapped_arrays_outlive_their_names():
    a = _memory.zeros((1 << 20,), np.int64)
    view = a[10:20]
    del a
    view[:] = 3
    assert view.sum() == 30
