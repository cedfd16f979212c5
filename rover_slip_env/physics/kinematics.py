"""Slip ratio over every (v, omega) and its inverse, the hub speed (docs/physics.md section 3).

``v`` is the hub speed along the wheel's longitudinal axis t [m/s], ``omega`` the wheel rate
[rad/s], ``R omega`` the rim speed.

* ``|R omega| >= |v|`` (driving): ``s = 1 - v / (R omega)`` in [0, 1];
* ``|v| > |R omega|`` (braking, skid): ``s = R omega / v - 1`` in [-1, 0);
* ``v = omega = 0``: ``s = 0``; opposite signs of ``v`` and ``R omega`` are clamped to +-1.

The hub speed ``f_s(s, omega)`` inverts it: ``R omega (1 - s)`` for ``s >= 0`` and
``R omega / (1 + s)`` for ``s < 0``. That is singular at ``s = -1`` (a wheel that slides
over the soil), so:

* ``1 + s`` is floored at :data:`BRAKE_FLOOR` (a braking wheel moves at most 1/BRAKE_FLOOR
  = 10 times its rim speed; braking slips below -0.9 saturate there);
* a wheel at ``s = -1`` slides ``a`` faster still, ``a`` the configured sliding speed
  (``slide_speed``, default :data:`SLIDE_SPEED`); in particular the paper's
  ``f_s(-1, 0) = a``, a locked wheel that slides, in the sense ``direction`` (default +1).

The hub speed is therefore finite for every (s, omega), exact for ``s > -0.9``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["BRAKE_FLOOR", "SLIDE_SPEED", "slip_ratio", "hub_speed"]

#: Floor of ``1 + s`` in the braking hub speed ``R omega / (1 + s)`` [-].
BRAKE_FLOOR = 0.1

#: The paper's sliding speed ``a`` = f_s(-1, 0) [m/s] of a locked wheel that slides (assumed:
#: a tenth of IARES's nominal 0.10 m/s; the paper gives no value).
SLIDE_SPEED = 0.01


def slip_ratio(v, omega, radius) -> np.ndarray:
    """Longitudinal slip ratio in [-1, 1] of a hub moving at ``v`` with wheel rate ``omega``."""
    v = np.asarray(v, dtype=float)
    rw = np.asarray(radius, dtype=float) * np.asarray(omega, dtype=float)
    av, arw = np.abs(v), np.abs(rw)
    with np.errstate(divide="ignore", invalid="ignore"):
        drive = 1.0 - v / np.where(arw > 0, rw, 1.0)
        brake = rw / np.where(av > 0, v, 1.0) - 1.0
    s = np.where(arw >= av, np.where(arw > 0, drive, 0.0), brake)
    return np.clip(s, -1.0, 1.0)


def hub_speed(slip, omega, radius, slide_speed=SLIDE_SPEED, direction=1.0) -> np.ndarray:
    """Hub speed along t [m/s] of a wheel at ``slip`` turning at ``omega``; finite everywhere.

    ``direction`` (+-1) is the sense of sliding of a locked wheel (``omega = 0``); a turning
    wheel slides in the sense of its rotation.
    """
    s = np.clip(np.asarray(slip, dtype=float), -1.0, 1.0)
    rw = np.asarray(radius, dtype=float) * np.asarray(omega, dtype=float)
    a = np.asarray(slide_speed, dtype=float)
    arw = np.abs(rw)
    sgn = np.where(rw != 0, np.sign(rw), np.sign(np.asarray(direction, dtype=float)))
    braking = arw / np.maximum(1.0 + s, BRAKE_FLOOR) + np.where(s <= -1.0, a, 0.0)
    return np.where(s >= 0, rw * (1.0 - s), sgn * braking)
