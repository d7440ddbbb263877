"""The two ways a kernel function is compiled: an entry point, or a step only jitted code calls.

Every function is compiled with numba's on-disk cache, without the GIL and with
``error_model="numpy"`` (see the package docstring).

A *step* is compiled

* without the wrappers numba otherwise builds around every function, the CPython wrapper
  (unboxing each argument, so that Python can call it) and the C wrapper. For a step handed
  records of arrays they are larger than the step itself, and each is lowered, optimised and
  turned into machine code with it, at every cold compile (``benchmarks/compile_breakdown.py``
  shows where that time goes);
* with ``forceinline`` (LLVM's ``alwaysinline``): numba types and lowers each step on its own,
  which keeps its front end fast (its passes cost more than linearly in a function's size),
  and LLVM then inlines the step into its callers, so that the machine code of a deposition
  loop is one function. A call that is not inlined passes every array of the records it is
  handed as 7-9 scalars, about 100 ns per call with the kernels' buffers.

Python cannot call a step's machine code, so a step called from Python runs as plain Python
(its ``py_func``, which calls the other steps the same way), as under ``NUMBA_DISABLE_JIT=1``;
the tests reach the compiled steps through a jitted trampoline (``tests/compiled.py``).
"""
from __future__ import annotations

from numba import njit
from numba.core.registry import CPUDispatcher

_OPTIONS = dict(cache=True, nogil=True, error_model="numpy")


class StepDispatcher(CPUDispatcher):
    """A step's dispatcher. Jitted callers call its machine code; a Python caller runs its plain
    Python function (there is no CPython wrapper: numba's own call would crash the interpreter)."""

    def __call__(self, *args, **kwargs):
        return self.py_func(*args, **kwargs)


def entry(*, arrays: bool = False):
    """Decorate a kernel that Python calls (the deposition loops, and the few helpers the
    driver calls). ``arrays``: as for :func:`step`."""
    return njit(**_OPTIONS, _nrt=not arrays)


def step(*, arrays: bool = False, ir_inline: bool = False):
    """Decorate a function that only jitted code calls (see the module docstring).

    ``arrays``: compiled without the runtime's reference counting (``_nrt=False``): with it,
    each call handed an array pays an atomic increment and decrement of its count; numba
    refuses to compile an allocation in such a function, so none can slip in.
    ``ir_inline``: numba copies the step's code into each caller before typing
    (``inline="always"``) instead of LLVM inlining it; for a few small helpers of the grid
    walk, which are then typed with their caller's scalars."""
    inlining = dict(inline="always") if ir_inline else dict(forceinline=True)

    def decorate(fn):
        dispatcher = njit(**_OPTIONS, no_cpython_wrapper=True, no_cfunc_wrapper=True, _nrt=not arrays,
                          **inlining)(fn)
        if isinstance(dispatcher, CPUDispatcher):  # not under NUMBA_DISABLE_JIT=1 (a plain function)
            dispatcher.__class__ = StepDispatcher
        return dispatcher
    return decorate
