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


def policy_drive_distance(ctrl, env, steps: int = 30) -> float:
    """Bind a controller (e.g. a shipped SB3 policy) to ``env``, reset with seed 0 and run up to
    ``steps`` steps; every action must lie in the Box. Returns the x distance [m] driven."""
    ctrl.bind(env)
    obs, info = env.reset(seed=0)
    ctrl.reset(info, obs)
    x0 = info["pose"][0]
    for _ in range(steps):
        a = ctrl.act(obs)
        assert a.shape == env.action_space.shape and np.all(np.abs(a) <= 1.0)
        obs, _r, term, trunc, info = env.step(a)
        if term or trunc:
            break
    return float(info["pose"][0] - x0)
