"""BoundCall (physics/kernel/dispatch.py): the compiled entry point bound to a first call's
argument types, with the dispatcher's answer whenever an argument's numba type differs."""

import numba as nb
import numpy as np

from rover_slip_env.physics.kernel.dispatch import BoundCall


@nb.njit
def _double_into(x, out):
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            out[i, j] = 2.0 * x[i, j]
    return x.shape[0]


def _call(bound, x):
    out = np.zeros(x.shape)
    n = bound(x, out)
    assert n == x.shape[0]
    np.testing.assert_array_equal(out, 2.0 * x)


def test_bound_call_agrees_with_the_dispatcher_on_every_layout():
    """Bound to an F-ordered array: a C-ordered and a strided ('A') array are other numba types
    and go through the dispatcher; the results are right whichever path ran (an F entry point
    given a strided array would read the wrong elements)."""
    rng = np.random.default_rng(0)
    base = rng.normal(size=(5, 8))
    first = np.asfortranarray(base[:, :4])
    bound = BoundCall(_double_into, (first, np.zeros((5, 4))), check=(0, 1))
    assert bound.entry_for((first, np.zeros((5, 4)))) is not bound.dispatcher  # same object
    strided = base[:, ::2]
    assert not strided.flags.c_contiguous and not strided.flags.f_contiguous
    for x in (np.asfortranarray(base[:, 4:]), base[:, :4].copy(), strided):
        same_type = x.flags.f_contiguous and not x.flags.c_contiguous
        entry = bound.entry_for((x, np.zeros(x.shape)))
        assert (entry is not bound.dispatcher) == same_type, x.flags
        _call(bound, x)


def test_bound_call_keeps_the_entry_for_a_single_row():
    """A (1, k) C array is also F-contiguous, and numba types it 'C' as any C array: a call
    bound to an (N, k) C buffer keeps its entry point for it (a partial step with one row)."""
    x = np.arange(12.0).reshape(3, 4)
    bound = BoundCall(_double_into, (x, np.zeros((3, 4))), check=(0, 1))
    one = x[1:2].copy()
    assert one.flags.c_contiguous and one.flags.f_contiguous
    assert bound.entry_for((one, np.zeros((1, 4)))) is not bound.dispatcher
    _call(bound, one)


def test_bound_call_first_result_and_read_only_argument():
    x = np.arange(6.0).reshape(2, 3)
    bound = BoundCall(_double_into, (x, np.zeros((2, 3))), check=(0,))
    assert bound.first == 2
    ro = x.copy()
    ro.flags.writeable = False  # a read-only input is another type (readonly array)
    assert bound.entry_for((ro, np.zeros((2, 3)))) is bound.dispatcher
    _call(bound, ro)
