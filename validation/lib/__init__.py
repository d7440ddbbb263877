"""Numerical kernels on flat arrays (numpy, scipy, numba): geometry, union volumes,
neighbour search, height maps, block statistics."""
