"""The kernels' compiled steps, called from Python.

A step of the kernels (``sdbd._kernels._jit.step``) is compiled without a Python entry, so a
test reaches its machine code through a jitted trampoline: ``compiled(module)`` is a view of a
kernel module in which each step is such a trampoline (``.py_func`` is still the step's plain
Python source) and every other name is the module's own. Under ``NUMBA_DISABLE_JIT=1`` the
steps are plain functions and the view hands them out unchanged.
"""
from __future__ import annotations

import functools
import inspect

from numba import njit

from sdbd._kernels._jit import StepDispatcher


class Trampoline:
    """``step`` called through a jitted function that has a Python entry."""

    def __init__(self, step: StepDispatcher):
        self.py_func = step.py_func
        # explicit parameters, not *args: numba cannot inline a step compiled with
        # inline="always" into a function that forwards *args
        names = ", ".join(inspect.signature(step.py_func).parameters)
        namespace = {"_compiled_step": step}  # a name no step's parameter has
        exec(f"def call({names}):\n    return _compiled_step({names})\n", namespace)
        self._call = njit(namespace["call"])
        functools.update_wrapper(self, step.py_func)

    def __call__(self, *args):
        return self._call(*args)


def trampoline(obj):
    """``obj`` callable from Python: a trampoline for a step, ``obj`` itself otherwise."""
    return Trampoline(obj) if isinstance(obj, StepDispatcher) else obj


class compiled:
    """A kernel module whose steps are callable from Python (one trampoline per step, built on
    first use)."""

    def __init__(self, module):
        self._module = module
        self._made: dict[str, object] = {}

    def __getattr__(self, name):
        if name not in self._made:
            self._made[name] = trampoline(getattr(self._module, name))
        return self._made[name]

    def step_names(self) -> list[str]:
        """The names of the steps in the module's namespace (its own and those it imports)."""
        return [n for n, v in vars(self._module).items() if isinstance(v, StepDispatcher)]
