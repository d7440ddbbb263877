"""Shared test settings: hypothesis without per-example deadlines (the first call of a numba
kernel compiles or loads it from the cache, which says nothing about the kernel), and without
the ``too_slow`` health check (a loaded 2-core CI machine makes generation slow), so CI never
fails on timing alone. The ``filter_too_much`` check stays on: degenerate and tied cases are
drawn by strategies and ``@example``s, not filtered away.

Under CI (``CI`` set) the examples are derandomised: the regression run is reproducible, and
exploring new random examples is left to developers' runs."""
import os

from hypothesis import HealthCheck, settings

settings.register_profile("sdbd", deadline=None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow],
                          derandomize=bool(os.environ.get("CI")))
settings.load_profile("sdbd")
