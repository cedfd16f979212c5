"""Actions -> wheel rates: the two action modes as plain functions on (N, A) arrays.

* ``"wheels"``: six wheel rates, each action component times the maximum wheel rate;
* ``"skid"``: (forward speed, yaw rate) in units of the maximum rim speed and of the yaw rate
  ``2 v_max / track``, mapped to left/right wheel rates of a skid-steered rover and scaled
  down together (never clipped one by one) when a wheel would exceed the maximum rate.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ACTION_CLIP_TOL", "ACTION_MODES", "LEFT", "RIGHT", "check_actions", "skid_wheel_rates"]

ACTION_MODES = ("wheels", "skid")
#: an action component beyond [-1 - tol, 1 + tol] counts as clipped (float32 round-off does not)
ACTION_CLIP_TOL = 1e-6
LEFT, RIGHT = [0, 2, 4], [1, 3, 5]


def check_actions(actions, n: int, adim: int, mode: str) -> np.ndarray:
    """(n, adim) float actions, or ``ValueError`` naming the dtype, shape or non-finite entry."""
    raw = np.asarray(actions)
    if raw.dtype.kind not in "iuf":
        raise ValueError(
            f"action of dtype {raw.dtype} ({raw.dtype.kind!r}): actions must be real numbers in [-1, 1] "
            f"({mode} mode); complex, string, boolean and object arrays are refused"
        )
    a = raw.astype(float)
    if a.shape != (n, adim):
        raise ValueError(
            f"action must have shape {(adim,) if n == 1 else (n, adim)}, got {np.shape(actions)}"
        )
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        where = f"[{bad[1]}]" if n == 1 else f"[{bad[0]}, {bad[1]}]"
        raise ValueError(
            f"action{where} = {float(a[tuple(bad)])!r}: actions must be finite numbers in [-1, 1] "
            f"({mode} mode)"
        )
    return a


def skid_wheel_rates(a, v_max, yaw_rate_max, track, radius, w_max) -> np.ndarray:
    """(N, 6) rad/s from skid actions ``a`` (N, 2) in [-1, 1]: speed ``a0 v_max`` [m/s] and yaw
    rate ``a1 yaw_rate_max`` [rad/s] on a track ``track`` [m], wheels of ``radius`` [m]."""
    v = a[:, 0] * v_max
    yr = a[:, 1] * yaw_rate_max
    om = np.empty((len(a), 6))
    om[:, LEFT] = ((v - yr * track / 2) / radius)[:, None]
    om[:, RIGHT] = ((v + yr * track / 2) / radius)[:, None]
    peak = np.max(np.abs(om), axis=1, keepdims=True)
    return om * np.where(peak > w_max, w_max / np.maximum(peak, 1e-300), 1.0)
