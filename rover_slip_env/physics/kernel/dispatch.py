"""A compiled function called on fixed argument types, without numba's per-call dispatch.

Each call of a numba dispatcher types every argument (``typeof``) and looks the overload up;
for the stepper's twenty-odd arguments, most of them structured arrays, that costs ~10 us a
call, as much as the compiled EDRES step of a rover on level ground. The envs call the same
kernels with the same persistent buffers every step, so :class:`BoundCall` resolves the
overload once, for the argument types of a first call through the dispatcher, and then calls
its compiled entry point directly (which still converts each argument, ~3 us for twenty).

It is only correct while every argument keeps the type of that first call (dtype, ndim,
layout, writeability, record layout). :meth:`BoundCall.__call__` therefore checks the cheap
signature of each argument it was told may vary (``check``: positions of per-call arrays)
and falls back to the dispatcher, which re-resolves, when one differs.
"""

from __future__ import annotations

import numpy as np

__all__ = ["BoundCall"]


def _array_key(a):
    if isinstance(a, np.ndarray):
        return (a.dtype, a.ndim, a.flags.c_contiguous, a.flags.writeable)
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
        self._check = tuple(check)
        self._keys = tuple(_array_key(args[i]) for i in self._check)

    def entry_for(self, args):
        """The compiled entry point for ``args`` (the first call's types, else the dispatcher:
        it re-resolves), for a caller that repeats exactly these argument objects."""
        for i, k in zip(self._check, self._keys, strict=True):
            if _array_key(args[i]) != k:
                return self.dispatcher
        return self._entry

    def __call__(self, *args):
        for i, k in zip(self._check, self._keys, strict=True):
            if _array_key(args[i]) != k:
                return self.dispatcher(*args)
        return self._entry(*args)
