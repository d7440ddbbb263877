"""Private numba kernels of sdbd: flat arrays in, flat arrays out.

numba's on-disk cache (``cache=True``) keys each function on its own file only, so a change
in a kernel that another kernel calls would leave a stale compiled caller. On import we hash
every kernel source and drop the cached machine code when the hash changed.

Every kernel is compiled with ``error_model="numpy"``: a float division by zero gives the IEEE
inf/nan instead of raising, which removes a zero test and branch from every division of the hot
loops (~4 % of a sphere run). Nothing relies on the exception: degenerate geometry (a zero
axis, a zero-length chord, a body vertically above its pivot) is tested for explicitly before
any division it would cause, as the spec requires.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path


def _invalidate_stale_cache() -> None:
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for src in sorted(here.glob("*.py")):
        digest.update(src.name.encode())
        digest.update(src.read_bytes())
    stamp_dir = Path(os.environ.get("NUMBA_CACHE_DIR", "")) if os.environ.get("NUMBA_CACHE_DIR") else here / "__pycache__"
    stamp = stamp_dir / "sdbd_kernels.sha256"
    try:
        if stamp.exists() and stamp.read_text() == digest.hexdigest():
            return
        if stamp_dir.exists():
            for f in stamp_dir.rglob("*"):
                if f.suffix in (".nbi", ".nbc") and f.name.split(".")[0] in {p.stem for p in here.glob("*.py")}:
                    f.unlink()
        stamp_dir.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest.hexdigest())
    except OSError:
        # a read-only install: numba then falls back to compiling in memory
        pass


_invalidate_stale_cache()
