"""Counter-based random numbers for the jitted loop.

Every random draw of body ``k`` at drop attempt ``j`` comes from a splitmix64 stream keyed
by ``(seed, k, j)``, so a body's randomness does not depend on how many draws earlier bodies
made, on re-drops of other bodies, or on where a resumable run was restarted.
``np.random`` is not used: its state does not reach numba kernels.
"""
from __future__ import annotations

import math

import numpy as np
from numba import uint64

from ._jit import step

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


@step()
def _mix(z):
    z = (z ^ (z >> uint64(30))) * _M1
    z = (z ^ (z >> uint64(27))) * _M2
    return z ^ (z >> uint64(31))


@step()
def stream(seed, body, attempt):
    """A fresh stream state (a one-element uint64 array) for ``(seed, body, attempt)``."""
    st = np.empty(1, dtype=np.uint64)
    z = _mix(uint64(seed) + _GOLDEN)
    z = _mix(z ^ (uint64(body) * _M2 + uint64(1)))
    z = _mix(z ^ (uint64(attempt) * _M1 + uint64(7)))
    st[0] = z
    return st


@step()
def uniform(st):
    """A double uniform on [0, 1) (53 random bits)."""
    st[0] = st[0] + _GOLDEN
    z = _mix(st[0])
    return float(z >> uint64(11)) * (1.0 / 9007199254740992.0)


@step()
def normal(st):
    """A standard normal deviate (Box–Muller, one of the pair)."""
    u1 = uniform(st)
    u2 = uniform(st)
    return math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(2.0 * math.pi * u2)


@step()
def random_quaternion(st):
    """A unit quaternion uniform on SO(3) (Shoemake's method)."""
    u1 = uniform(st)
    u2 = uniform(st) * 2.0 * math.pi
    u3 = uniform(st) * 2.0 * math.pi
    a = math.sqrt(1.0 - u1)
    b = math.sqrt(u1)
    q = np.empty(4)
    q[0] = a * math.sin(u2)
    q[1] = a * math.cos(u2)
    q[2] = b * math.sin(u3)
    q[3] = b * math.cos(u3)
    return q
