"""Helpers shared by the test modules."""

import numpy as np


def deep_equal(a, b) -> bool:
    """Exact equality of nested obs / info structures (arrays with dtype and shape, dicts,
    lists, tuples, scalars of the same type; object arrays element by element)."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(deep_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(map(deep_equal, a, b))
    if isinstance(a, np.ndarray):
        if not (isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape):
            return False
        if a.dtype == object:
            return all(deep_equal(x, y) for x, y in zip(a, b, strict=True))
        return bool(np.array_equal(a, b))
    return type(a) is type(b) and a == b
