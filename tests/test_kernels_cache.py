"""The kernels' on-disk cache handling: stale machine code is dropped for sdbd's kernels only,
and a call that must compile is recognised beforehand."""
from __future__ import annotations

import importlib.util

import numba
from numba import njit

import sdbd._kernels as K


def test_stale_cache_invalidation_deletes_only_the_kernels_own_entries(tmp_path, monkeypatch):
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))
    ours = K._cache_dir()
    assert ours.parent == tmp_path
    other = tmp_path / "otherpkg_0123"  # another package's cache, with kernel-like file names
    other.mkdir()
    foreign = [other / "loop.run-10.py311.nbi", other / "grid.insert-3.py311.1.nbc"]
    stale = [ours / "loop.run-150.py311.nbi", ours / "spheres._run_spheres-300.py311.2.nbc"]
    kept = ours / "notakernel.f-1.py311.nbi"
    for f in foreign + stale + [kept]:
        f.touch()
    (ours / K._STAMP).write_text("an older source")
    K._invalidate_stale_cache()
    assert all(f.exists() for f in foreign) and kept.exists()
    assert not any(f.exists() for f in stale)
    # the stamp now matches: a second pass deletes nothing
    stale[0].touch()
    K._invalidate_stale_cache()
    assert stale[0].exists()


def test_must_compile_is_true_only_before_the_first_compile(tmp_path, monkeypatch):
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))
    src = tmp_path / "cached_mod.py"
    src.write_text("from numba import njit\n\n@njit(cache=True)\ndef add_one(x):\n    return x + 1.0\n")
    spec = importlib.util.spec_from_file_location("cached_mod", src)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert K.must_compile(mod.add_one, (1.0,))
    assert mod.add_one(1.0) == 2.0
    assert not K.must_compile(mod.add_one, (1.0,))
    # machine code on disk counts too: a fresh dispatcher of the same source finds it
    mod2 = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod2)
    assert not K.must_compile(mod2.add_one, (1.0,))
    assert K.must_compile(mod2.add_one, (1,))  # another signature is not cached


def test_must_compile_is_false_when_it_cannot_tell():
    @njit  # no on-disk cache
    def f(x):
        return x

    assert not K.must_compile(f, (1.0,))
