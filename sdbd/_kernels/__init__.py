"""Private numba kernels of sdbd: flat arrays in, flat arrays out.

numba's on-disk cache (``cache=True``) keys each function on its own file only, so a change
in a kernel that another kernel calls would leave a stale compiled caller. On import we hash
every kernel source and, when the hash changed, drop the cached machine code of these modules
(only theirs: the directory numba caches this package's functions in, and file names that
begin with one of these modules' names).

Every kernel is compiled with ``error_model="numpy"``: a float division by zero gives the IEEE
inf/nan instead of raising, which removes a zero test and branch from every division of the hot
loops (~4 % of a sphere run). Nothing relies on the exception: degenerate geometry (a zero
axis, a zero-length chord, a body vertically above its pivot) is tested for explicitly before
any division it would cause (see docs/model.md).

Python calls only the entry points (``loop.run``, ``spheres.run_spheres``,
``spheres.packing_contacts``, ``grid.insert``); every other function is a *step*
(:mod:`sdbd._kernels._jit`): compiled without a Python wrapper and inlined by LLVM into its
callers, so that each deposition loop is one function of machine code while numba types its
steps one by one. The steps handed arrays that allocate nothing (``motion.select``, the
``events`` searches, ``loop._place``, ...) are compiled without the runtime's reference
counting (``_nrt=False``): with it, every call handed a record paid an atomic increment and
decrement for each array in it.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

from numba.core.caching import FunctionCache

_HERE = Path(__file__).resolve().parent
_STAMP = "sdbd_kernels.sha256"


def _cache_dir() -> Path:
    """The directory numba caches this package's functions in (``NUMBA_CACHE_DIR``, the
    package's ``__pycache__`` or the user-wide cache, as numba decides for this file)."""
    return Path(FunctionCache(_cache_dir)._cache_path)


def _invalidate_stale_cache() -> None:
    sources = sorted(_HERE.glob("*.py"))
    digest = hashlib.sha256()
    for src in sources:
        digest.update(src.name.encode())
        digest.update(src.read_bytes())
    try:
        cache_dir = _cache_dir()
        stamp = cache_dir / _STAMP
        if stamp.exists() and stamp.read_text() == digest.hexdigest():
            return
        # numba names a cache file "<module>.<function>-<line>.py<version>.nbi" (index) or
        # "....<n>.nbc" (machine code)
        modules = {src.stem for src in sources}
        for f in cache_dir.glob("*.nb[ic]"):
            if f.name.split(".", 1)[0] in modules:
                f.unlink()
        cache_dir.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest.hexdigest())
    except (OSError, RuntimeError):
        # a read-only install (RuntimeError: numba finds no writable cache directory): numba
        # then compiles in memory
        pass


def must_compile(kernel, args) -> bool:
    """True when calling the jitted ``kernel`` with ``args`` compiles it: no machine code for
    their types in memory or in numba's on-disk cache. False when that cannot be told."""
    try:
        sig = tuple(kernel.typeof_pyval(a) for a in args)
        if sig in kernel.overloads:
            return False
        cache = kernel._cache
        key = cache._index_key(sig, kernel.targetctx.codegen())
        return key not in cache._cache_file._load_index()
    except Exception:  # numba internals differ (another version): stay silent
        return False


_invalidate_stale_cache()
