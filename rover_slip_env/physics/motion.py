"""Rover-motion quantities that both the stepper and the envs use, each defined once here.

* :func:`raw_traction`: the raw (gross) traction ``F_t^s = F_t + R_r sign(omega)`` of a wheel
  from its net longitudinal force (docs/physics.md; :mod:`.wheel` states the departure from
  the paper's ``sign(F_t) (|F_t| + R_r)``).
* :func:`immobilised`: "commanding motion but not moving": the mean wheel-rate magnitude is at
  least ``min_command`` of the maximum wheel rate and the mean hub speed of the rigid-body
  twist is below ``speed_fraction`` of the mean rim speed. The stepper reports it
  (``StepInfo.immobilised``, default thresholds) and the envs time it (their configured
  thresholds, ``immobilised_speed_fraction`` / ``immobilised_min_command``).
* :func:`max_hub_speed`: the fastest longitudinal hub speed the slip kinematics allows,
  ``R w_max / BRAKE_FLOOR + a`` (:mod:`.kinematics`), which sizes the envs' velocity bounds.

Plain functions on numpy arrays (leading axis N rovers), nothing else inside.
"""

from __future__ import annotations

import numpy as np

from .kinematics import BRAKE_FLOOR, SLIDE_SPEED

__all__ = [
    "IMMOBILISED_MIN_COMMAND",
    "IMMOBILISED_SPEED_FRACTION",
    "immobilised",
    "max_hub_speed",
    "mean_hub_speed",
    "raw_traction",
]

#: "not moving": mean hub speed below this fraction of the mean rim speed [-]
IMMOBILISED_SPEED_FRACTION = 0.05
#: "commanding motion": mean |wheel rate| at least this fraction of the maximum wheel rate [-]
IMMOBILISED_MIN_COMMAND = 0.1


def raw_traction(Ft, R_r, omega):
    """Raw traction ``F_t + R_r sign(omega)`` [N] of wheels with net longitudinal force ``Ft``
    [N] and compaction resistance ``R_r`` [N] at wheel rate ``omega`` [rad/s] (the resistance
    opposes the rolling direction; a locked wheel has none)."""
    return Ft + R_r * np.sign(omega)


def mean_hub_speed(twist, lever):
    """Mean over the six hubs of ``|V + Omega x r_i|`` [m/s]: ``twist`` (N, 6) = (V at G [m/s],
    Omega [rad/s]), ``lever`` (N, 6, 3) = hub positions minus G [m]."""
    V, Om = twist[:, :3], twist[:, 3:]
    v = V[:, None] + np.cross(Om[:, None], lever)
    return np.mean(np.linalg.norm(v, axis=-1), axis=-1)


def immobilised(
    twist,
    lever,
    wheel_rates,
    radius,
    max_wheel_rate,
    speed_fraction: float = IMMOBILISED_SPEED_FRACTION,
    min_command: float = IMMOBILISED_MIN_COMMAND,
):
    """(N,) bool: the wheels are commanded (mean |wheel rate| >= ``min_command`` x
    ``max_wheel_rate`` [rad/s]) but the rover does not move (mean hub speed of the rigid
    ``twist`` below ``speed_fraction`` x the mean rim speed ``mean |omega| R``).

    ``wheel_rates`` (N, 6) rad/s, ``radius`` [m] and ``max_wheel_rate`` [rad/s] scalars or (N,).
    The hub speeds (not the speed of G) count, so a rover turning on the spot moves.
    """
    rate = np.mean(np.abs(wheel_rates), axis=-1)
    commanding = rate >= min_command * max_wheel_rate
    still = mean_hub_speed(twist, lever) < speed_fraction * (rate * radius)
    return commanding & still


def max_hub_speed(radius, max_wheel_rate, slide_speed=SLIDE_SPEED):
    """Fastest longitudinal hub speed [m/s] the slip kinematics gives a wheel of ``radius``
    [m] turning at most at ``max_wheel_rate`` [rad/s]: a braking wheel moves at most
    ``1 / BRAKE_FLOOR`` times its rim speed, plus the sliding speed ``slide_speed`` [m/s] at
    ``s = -1`` (:func:`.kinematics.hub_speed`). The lateral hub speed (up to the same again)
    is not included; the envs' velocity bounds take a factor 3 over this."""
    return radius * max_wheel_rate / BRAKE_FLOOR + slide_speed
