"""Actions -> wheel rates: the two action modes as plain functions on (N, A) arrays.

* ``"wheels"``: six wheel rates, each action component times the maximum wheel rate;
* ``"skid"``: (forward speed, yaw rate) in units of the maximum rim speed and of the yaw rate
  ``2 v_max / track``, mapped to left/right wheel rates of a skid-steered rover and scaled
  down together (never clipped one by one) when a wheel would exceed the maximum rate.

Each mapping is one per-row function compiled by numba (:func:`skid_wheel_rates_row`);
:func:`wheel_rates_rows` clips and counts a whole batch in one call.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = [
    "ACTION_CLIP_TOL",
    "ACTION_MODES",
    "LEFT",
    "RIGHT",
    "check_actions",
    "skid_wheel_rates",
    "skid_wheel_rates_row",
    "wheel_rates_rows",
]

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


@nb.njit(cache=True)
def skid_wheel_rates_row(a0, a1, v_max, yaw_rate_max, track, radius, w_max, out):
    """(6,) rad/s into ``out`` from one skid action: speed ``a0 v_max`` [m/s] and yaw rate
    ``a1 yaw_rate_max`` [rad/s] on a track ``track`` [m], wheels of ``radius`` [m]; both sides
    scaled down together when one exceeds ``w_max`` [rad/s]."""
    v = a0 * v_max
    yr = a1 * yaw_rate_max
    left = (v - yr * track / 2) / radius
    right = (v + yr * track / 2) / radius
    peak = max(abs(left), abs(right))
    scale = w_max / max(peak, 1e-300) if peak > w_max else 1.0
    for w in range(0, 6, 2):
        out[w] = left * scale
        out[w + 1] = right * scale


@nb.njit(cache=True)
def wheel_rates_rows(a, skid, v_max, yaw_rate_max, track, radius, w_max, tol, out, clipped):
    """Actions ``a`` (N, A) -> wheel rates ``out`` (N, 6) rad/s, each component clipped into
    [-1, 1] and counted in ``clipped`` (N,) when beyond 1 + ``tol`` in magnitude; ``skid``:
    (v, yaw rate) actions (:func:`skid_wheel_rates_row`), else six fractions of ``w_max``.
    Returns the number of clipped components of all rows, or -1 (``out`` incomplete) at the
    first non-finite component."""
    total = 0
    for i in range(a.shape[0]):
        c = 0
        for k in range(a.shape[1]):
            x = a[i, k]
            if not np.isfinite(x):
                return -1
            if abs(x) > 1.0 + tol:
                c += 1
        clipped[i] = c
        total += c
        if skid:
            a0 = min(max(a[i, 0], -1.0), 1.0)
            a1 = min(max(a[i, 1], -1.0), 1.0)
            skid_wheel_rates_row(a0, a1, v_max, yaw_rate_max, track, radius, w_max, out[i])
        else:
            for k in range(6):
                out[i, k] = min(max(a[i, k], -1.0), 1.0) * w_max
    return total


def skid_wheel_rates(a, v_max, yaw_rate_max, track, radius, w_max) -> np.ndarray:
    """(N, 6) rad/s from skid actions ``a`` (N, 2) in [-1, 1] (:func:`skid_wheel_rates_row`)."""
    a = np.asarray(a, dtype=float)
    om = np.empty((len(a), 6))
    for i in range(len(a)):
        skid_wheel_rates_row(a[i, 0], a[i, 1], v_max, yaw_rate_max, track, radius, w_max, om[i])
    return om
