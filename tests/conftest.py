"""Shared test settings: hypothesis without per-example deadlines (the first call of a numba
kernel compiles or loads it from the cache, which says nothing about the kernel)."""
from hypothesis import settings

settings.register_profile("sdbd", deadline=None, print_blob=True)
settings.load_profile("sdbd")
