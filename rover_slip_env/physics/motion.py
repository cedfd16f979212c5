"""Rover-motion quantities that both the stepper and the envs use, each defined once here.

* :func:`raw_traction`: the raw (gross) traction ``F_t^s = F_t + R_r sign(omega)`` of a wheel
  from its net longitudinal force (docs/physics.md; :mod:`.wheel` states the departure from
  the paper's ``sign(F_t) (|F_t| + R_r)``).
* :func:`immobilised`: "commanding motion but not moving": the mean wheel-rate magnitude is at
  least ``min_command`` of the maximum wheel rate and the mean hub speed of the rigid-body
  twist is below ``speed_fraction`` of the mean rim speed. The stepper reports it
  (``StepInfo.immobilised``, default thresholds) and the envs time it (their configured
  thresholds, ``immobilised_speed_fraction`` / ``immobilised_min_command``).
* :func:`not_moving_row`: the envs' motion rule (``immobilised_rule = "motion"``): the mean
  hub speed below a fraction of the maximum rim speed, whatever the command.
* :func:`roll_row` / :func:`pitch_row`: the attitude of body axes (roll positive with the left
  side up, pitch positive nose up), one compiled definition that ``Placement.roll`` /
  ``Placement.pitch`` run over the rows (:func:`attitude`) and the envs' compiled step calls.
* :func:`max_hub_speed`: the fastest longitudinal hub speed the slip kinematics allows,
  ``R w_max / BRAKE_FLOOR + a`` (:mod:`.kinematics`), which sizes the envs' velocity bounds.

Plain functions on numpy arrays (leading axis N rovers), nothing else inside; the
immobilisation rule is one compiled row function (:func:`immobilised_row`) that
:func:`immobilised` runs over the rows and the compiled stepper (:mod:`.kernel.step`) calls.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .kinematics import BRAKE_FLOOR, SLIDE_SPEED

__all__ = [
    "attitude",
    "pitch_row",
    "roll_row",
    "IMMOBILISED_MIN_COMMAND",
    "IMMOBILISED_SPEED_FRACTION",
    "immobilised",
    "immobilised_row",
    "max_hub_speed",
    "mean_hub_speed",
    "mean_hub_speed_row",
    "not_moving_row",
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
    twist = np.ascontiguousarray(twist, dtype=float)
    lever = np.ascontiguousarray(lever, dtype=float)
    om = np.ascontiguousarray(wheel_rates, dtype=float)
    N = om.shape[0]
    R = np.ascontiguousarray(np.broadcast_to(np.asarray(radius, dtype=float), (N,)))
    wmax = np.ascontiguousarray(np.broadcast_to(np.asarray(max_wheel_rate, dtype=float), (N,)))
    return _immobilised_rows(twist, lever, om, R, wmax, float(speed_fraction), float(min_command))


@nb.njit(cache=True)
def immobilised_row(twist, lever, wheel_rates, radius, max_wheel_rate, speed_fraction, min_command):
    """:func:`immobilised` of one rover: ``twist`` (6,), ``lever`` (6, 3) m, ``wheel_rates`` (6,)
    rad/s, ``radius`` m and ``max_wheel_rate`` rad/s scalars. The means are sums over the six
    wheels in wheel order divided by 6 (numpy's order for six numbers)."""
    rate = 0.0
    for i in range(6):
        rate += abs(wheel_rates[i])
    rate = rate / 6.0
    commanding = rate >= min_command * max_wheel_rate
    still = mean_hub_speed_row(twist, lever) < speed_fraction * (rate * radius)
    return commanding and still


@nb.njit(cache=True)
def mean_hub_speed_row(twist, lever):
    """m/s, :func:`mean_hub_speed` of one rover: ``twist`` (6,), ``lever`` (6, 3) m (the sum
    over the six hubs in wheel order divided by 6)."""
    V0, V1, V2, O0, O1, O2 = twist[0], twist[1], twist[2], twist[3], twist[4], twist[5]
    hs = 0.0
    for i in range(6):
        r0, r1, r2 = lever[i, 0], lever[i, 1], lever[i, 2]
        v0 = V0 + (O1 * r2 - O2 * r1)
        v1 = V1 + (O2 * r0 - O0 * r2)
        v2 = V2 + (O0 * r1 - O1 * r0)
        hs += math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    return hs / 6.0


@nb.njit(cache=True)
def not_moving_row(twist, lever, radius, max_wheel_rate, speed_fraction):
    """The motion rule of immobilisation (the envs' ``immobilised_rule = "motion"``, the -v1
    ids): the mean hub speed of the rigid ``twist`` (6,) (``lever`` (6, 3) m) is below
    ``speed_fraction`` x the maximum rim speed ``radius`` x ``max_wheel_rate`` [m/s], whatever
    the wheels are commanded. At full wheel rate it is :func:`immobilised_row`'s test; unlike
    that rule a small (or zero) command does not count as "not trying", so a rover that
    stands still, creeps, or is held by an obstacle while commanding little is immobilised
    too (the 0.1.0 rule let a policy commanding under ``min_command`` dodge it)."""
    return mean_hub_speed_row(twist, lever) < speed_fraction * (radius * max_wheel_rate)


@nb.njit(cache=True)
def _immobilised_rows(twist, lever, wheel_rates, radius, max_wheel_rate, speed_fraction, min_command):
    out = np.empty(twist.shape[0], dtype=np.bool_)
    for r in range(twist.shape[0]):
        out[r] = immobilised_row(
            twist[r], lever[r], wheel_rates[r], radius[r], max_wheel_rate[r], speed_fraction, min_command
        )
    return out


def max_hub_speed(radius, max_wheel_rate, slide_speed=SLIDE_SPEED):
    """Fastest longitudinal hub speed [m/s] the slip kinematics gives a wheel of ``radius``
    [m] turning at most at ``max_wheel_rate`` [rad/s]: a braking wheel moves at most
    ``1 / BRAKE_FLOOR`` times its rim speed, plus the sliding speed ``slide_speed`` [m/s] at
    ``s = -1`` (:func:`.kinematics.hub_speed`). The lateral hub speed (up to the same again)
    is not included; the envs' velocity bounds take a factor 3 over this."""
    return radius * max_wheel_rate / BRAKE_FLOOR + slide_speed


@nb.njit(cache=True)
def roll_row(rotation):
    """Roll [rad] of the body axes ``rotation`` (3, 3) (columns x fwd, y left, z up, world
    frame), positive with the left side up."""
    return math.atan2(rotation[2, 1], rotation[2, 2])


@nb.njit(cache=True)
def pitch_row(rotation):
    """Pitch [rad] of the body axes ``rotation`` (3, 3), positive nose up (a rover climbing a
    slope theta has pitch theta)."""
    return math.asin(min(max(rotation[2, 0], -1.0), 1.0))


@nb.njit(cache=True)
def _attitude(rotation, roll, pitch):
    for r in range(rotation.shape[0]):
        roll[r] = roll_row(rotation[r])
        pitch[r] = pitch_row(rotation[r])


def attitude(rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(roll, pitch) (N,) rad of (N, 3, 3) body axes (:func:`roll_row`, :func:`pitch_row`)."""
    rot = np.asarray(rotation, dtype=float)
    roll, pitch = np.empty(len(rot)), np.empty(len(rot))
    _attitude(rot, roll, pitch)
    return roll, pitch
