"""Large write-once arrays in their own anonymous memory mapping.

numpy asks the kernel for transparent huge pages (``madvise(MADV_HUGEPAGE)``) on every
allocation of 4 MiB or more. With the Linux setting ``defrag=madvise`` (common on cloud
virtual machines) the first touch of such memory may stall in direct compaction, and on a
virtual machine whose host reclaims freed guest memory every huge page is also new to the
host: on a 2-core Xeon VM first touch cost ~2 ms/MB with the advice and ~0.4 ms/MB without it.
The engine's buffers and the Packing's arrays are written once, front to back, and worked on
near their ends (the top of the bed), so huge pages buy them nothing: they are mapped here
without the advice. numpy's own (global) setting is left alone.
"""
from __future__ import annotations

import mmap

import numpy as np

# numpy's own threshold for the huge-page advice: below it there is nothing to avoid
_THRESHOLD = 1 << 22
_FLAGS = getattr(mmap, "MAP_PRIVATE", None)


def zeros(shape, dtype=float) -> np.ndarray:
    """``np.zeros(shape, dtype)``, from an anonymous private mapping when 4 MiB or larger
    (zero-filled by the operating system, page by page at first touch). The array owns the
    mapping (its ``base``); it is unmapped when the last view of it goes."""
    dtype = np.dtype(dtype)
    count = int(np.prod(shape, dtype=np.int64))
    nbytes = count * dtype.itemsize
    if nbytes < _THRESHOLD or _FLAGS is None:
        return np.zeros(shape, dtype)
    buf = mmap.mmap(-1, nbytes, flags=_FLAGS | mmap.MAP_ANONYMOUS)
    return np.frombuffer(buf, dtype=dtype, count=count).reshape(shape)


def full(shape, value, dtype=float) -> np.ndarray:
    """``np.full(shape, value, dtype)``, mapped as :func:`zeros`."""
    out = zeros(shape, dtype)
    if value != 0:
        out.fill(value)
    return out
