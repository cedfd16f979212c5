"""A compiled function called on fixed argument types, without numba's per-call dispatch.

Each call of a numba dispatcher types every argument (``typeof``) and looks the overload up;
for the stepper's twenty-odd arguments, most of them structured arrays, that costs ~10 us a
call, as much as the compiled EDRES step of a rover on level ground. The envs call the same
kernels with the same persistent buffers every step, so :class:`BoundCall` resolves the
overload once, for the argument types of a first call through the dispatcher, and then calls
its compiled entry point directly (which still converts each argument, ~3 us for twenty).

It is only correct while every argument keeps the type of that first call (dtype, ndim,
layout, writeability, record layout). :meth:`BoundCall.__call__` therefore checks the
cheap signature of each argument it was told may vary (``check``: positions of per-call
arrays) unless it is the very object of the first call, and falls back to the dispatcher,
which re-resolves, when one differs.
"""

from __future__ import annotations

import numpy as np

__all__ = ["BoundCall"]


def _array_key(a):
    """What numba's type of ``a`` depends on: for an array its dtype, ndim, layout ('C' when
    C-contiguous, else 'F' when F-contiguous, else 'A', as ``numba.typeof`` decides) and
    writeability."""
    if isinstance(a, np.ndarray):
        f = a.flags
        layout = "C" if f.c_contiguous else "F" if f.f_contiguous else "A"
        return (a.dtype, a.ndim, layout, f.writeable)
    return type(a)


class BoundCall:
    """``dispatcher`` bound to the argument types of ``args`` (see the module docstring).

    ``check``: positions of the arguments that may change between calls (their dtype, ndim,
    contiguity and writeability are compared with the first call's); the other arguments must
    be the same objects (or of exactly the same numba type) at every call.
    """

    def __init__(self, dispatcher, args, check=()):
        self.dispatcher = dispatcher
        self.first = dispatcher(*args)  # compiles or loads the overload; the first call's result
        sig = tuple(dispatcher.typeof_pyval(a) for a in args)
        self._entry = dispatcher.overloads[sig].entry_point
        # (position, the first call's object there, its type key): an argument that is that very
        # object again (the envs' persistent buffers) keeps its type and is not examined; numpy
        # can make an array read-only in place (``a.flags.writeable = False``), which no caller
        # of this class does to the buffers it passes
        self._checks = tuple((i, args[i], _array_key(args[i])) for i in check)

    def _same_types(self, args) -> bool:
        for i, a0, k in self._checks:
            a = args[i]
            if a is not a0 and _array_key(a) != k:
                return False
        return True

    def entry_for(self, args):
        """The compiled entry point for ``args`` (the first call's types, else the dispatcher:
        it re-resolves), for a caller that repeats exactly these argument objects."""
        return self._entry if self._same_types(args) else self.dispatcher

    def __call__(self, *args):
        return (self._entry if self._same_types(args) else self.dispatcher)(*args)
