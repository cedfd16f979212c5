"""The env layer's compiled step: everything of an env step after the stepper, in one call.

:func:`post_step` runs, per stepped row, the env's named rules in the order the core has
always applied them: store the stepper's wheel-soil diagnostics, the body velocity of the
reference point and the wheel odometry (:func:`body_velocity_row`); the stall timer
(:func:`~.rewards.stall_time_row`, from the physics' immobilisation rule
:func:`~rover_slip_env.physics.motion.immobilised_row` with the env's thresholds);
the task's progress and waypoint advance (:func:`~.tasks.progress_row`,
:func:`~.tasks.advance_waypoints_row`); the failure flags and termination
(:mod:`.rewards`); the raw and weighted reward terms; the info values
(:func:`info_values_row`) and the observation (:func:`~.observations.observe_rows`). Each rule
is defined once, in its module, as a numba-compiled per-row function; this module only
sequences them over the rows and writes into preallocated arrays (no Python objects, no
per-row allocation), so the Python ``step`` costs one dispatch whatever N is.

Settings travel in one record (:data:`PARAMS_DTYPE`, built by :func:`pack_params`), the
step's per-row results in one structured array (:data:`RESULT_DTYPE`); the info dicts are
built outside from it (:mod:`.infos`).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..physics.motion import immobilised_row, not_moving_row, pitch_row, roll_row
from .observations import observe_rows
from .rewards import (
    N_TERMS,
    blocked_row,
    loaded_means_row,
    motor_energy_row,
    penalty_exposure_row,
    reward_terms_row,
    stall_time_row,
    termination_row,
    tipped_row,
    weigh_row,
)
from .tasks import advance_waypoints_row, progress_row

__all__ = [
    "PARAMS_DTYPE",
    "RESULT_DTYPE",
    "body_velocity_row",
    "info_values_rows",
    "pack_params",
    "post_step",
    "trajectory_append",
]

#: The env's settings as the compiled step reads them (one record per core), SI units.
PARAMS_DTYPE = np.dtype(
    [
        ("dt", "f8"),  # s, env step
        ("radius", "f8"),  # m, wheel radius R
        ("w_max", "f8"),  # rad/s, max wheel rate
        ("mass", "f8"),  # kg
        ("goal_radius", "f8"),  # m
        ("tip_roll", "f8"),  # rad
        ("tip_pitch", "f8"),  # rad
        ("immobilised_time", "f8"),  # s
        ("immobilised_speed_fraction", "f8"),  # - (physics.motion.immobilised_row)
        ("immobilised_min_command", "f8"),  # -
        ("immobilised_rule", "i8"),  # 0 "command" (motion.immobilised_row), 1 "motion" (not_moving_row)
        ("penalty_basis", "i8"),  # rewards.PENALTY_BASIS_CODES
        ("vo_std", "f8"),  # m/s
        ("vo_rel", "f8"),  # -
        ("vo_yaw_std", "f8"),  # rad/s
        ("sinkage_limit", "f8"),  # m, SINKAGE_VALIDITY x R (info["wheel_invalid"])
        ("weights", "f8", (N_TERMS,)),  # reward weights in the order of rewards.TERM_NAMES
        ("time_limit", "i8"),  # steps (0: none of the env's own)
        ("obs_code", "i8"),  # observations.layout_code
        ("progress_code", "i8"),  # tasks.PROGRESS_MODES
    ]
)

#: One stepped row's results (what the reward, the termination and the info need).
RESULT_DTYPE = np.dtype(
    [
        ("reward", "f8"),
        ("terms", "f8", (N_TERMS,)),  # weighted, in the order of rewards.TERM_NAMES
        ("terminated", "?"),
        ("truncated", "?"),
        ("reason", "i8"),  # index into rewards.REASONS
        ("success", "?"),
        ("tipped", "?"),
        ("out_of_map", "?"),
        ("blocked", "?"),
        ("progress", "f8"),  # m
        ("energy", "f8"),  # J
        ("mean_slip", "f8"),  # -
        ("distance_to_goal", "f8"),  # m
        ("max_sinkage", "f8"),  # m
        ("obs_clipped", "?"),
        ("wheel_invalid", "u1", (6,)),  # numba cannot hold bool sub-arrays in records
    ]
)


def pack_params(**values) -> np.ndarray:
    """A (1,) :data:`PARAMS_DTYPE` array from keyword values (every field required)."""
    p = np.zeros(1, PARAMS_DTYPE)
    missing = set(PARAMS_DTYPE.names) - set(values)
    extra = set(values) - set(PARAMS_DTYPE.names)
    if missing or extra:
        raise ValueError(f"pack_params: missing {sorted(missing)}, unknown {sorted(extra)}")
    for k, v in values.items():
        p[0][k] = v
    return p


@nb.njit(cache=True)
def body_velocity_row(twist, origin, com, rotation, out):
    """The body velocity of the reference point B into ``out`` (3,): (v_x, v_y) [m/s] of
    B in the body frame and the yaw rate [rad/s] about body z, from the rigid ``twist`` (6,)
    (V at G [m/s], Omega [rad/s], world frame), B ``origin`` and G ``com`` (3,) m and the body
    axes ``rotation`` (3, 3) (columns)."""
    rx, ry, rz = origin[0] - com[0], origin[1] - com[1], origin[2] - com[2]
    ox, oy, oz = twist[3], twist[4], twist[5]
    vx = twist[0] + (oy * rz - oz * ry)
    vy = twist[1] + (oz * rx - ox * rz)
    vz = twist[2] + (ox * ry - oy * rx)
    out[0] = rotation[0, 0] * vx + rotation[1, 0] * vy + rotation[2, 0] * vz
    out[1] = rotation[0, 1] * vx + rotation[1, 1] * vy + rotation[2, 1] * vz
    out[2] = rotation[0, 2] * ox + rotation[1, 2] * oy + rotation[2, 2] * oz


@nb.njit(cache=True)
def info_values_rows(rows, pose, waypoints, waypoint, sinkage, loaded, sinkage_limit, goal, res):
    """The info values of rows ``rows`` into ``res`` (:data:`RESULT_DTYPE`, by position in
    ``rows``) and ``goal`` (len(rows), 2) m (their current waypoints): ``distance_to_goal`` [m]
    (horizontal, from B), ``max_sinkage`` [m] and ``wheel_invalid`` (loaded wheels sunk beyond
    ``sinkage_limit`` [m]), from the episode's stored sinkage (0 on unloaded wheels)."""
    for j in range(rows.shape[0]):
        r = rows[j]
        gx, gy = waypoints[r, waypoint[r], 0], waypoints[r, waypoint[r], 1]
        goal[j, 0], goal[j, 1] = gx, gy
        dx, dy = gx - pose[r, 0], gy - pose[r, 1]
        res[j].distance_to_goal = np.sqrt(dx * dx + dy * dy)
        z = sinkage[r, 0]
        for w in range(6):
            z = max(z, sinkage[r, w])
            res[j].wheel_invalid[w] = 1 if (loaded[r, w] and sinkage[r, w] > sinkage_limit) else 0
        res[j].max_sinkage = z


@nb.njit(cache=True)
def post_step(
    rows, params, om, old_pose, pose,
    twist, origin, com, rotation, hubs, in_reach, inside,
    Fn, Ft, Fl, slip, lateral_slip, sinkage, loaded, torque, motor_power, g, noise, low, high,
    steps, stall, waypoints, n_waypoints, waypoint, segment_start, odometry, wheel_rates, v_body,
    ep_slip, ep_lateral_slip, ep_sinkage, ep_normal_load, ep_forces, ep_loaded, ep_torque,
    obs, res, vo_position, dig_in_capped,
):  # fmt: skip
    """One env step of rows ``rows`` after the stepper (see the module docstring).

    Arrays with a leading axis N (all rows of the core): the commanded wheel rates ``om``
    (N, 6) rad/s, the poses before (``old_pose``) and after (``pose``) the step (N, 3), the
    stepper's StepInfo fields (``twist`` ... ``motor_power``; placement fields ``origin``,
    ``com``, ``rotation``, ``hubs``, ``in_reach``, ``inside``), gravity ``g`` (N,) and the
    episode arrays (``steps`` ... ``ep_torque``, updated in
    place; ``vo_position`` (N, 2) m, the visual-odometry dead reckoning, advanced in the sensors
    layouts with the VO goal estimate; the attitude is read from the new placement's
    ``rotation``; ``dig_in_capped`` (N, 6) bool: the stepper's flag of a capped dig-in target,
    outside the dig-in law (braking, or ``DigInParams.static_cap``), which marks a loaded wheel
    ``wheel_invalid``). By position in ``rows``:
    ``noise`` (M, 3) (sensors mode) and the outputs ``obs`` (M, D) float32 and ``res`` (M,)
    :data:`RESULT_DTYPE`. ``params``: (1,) :data:`PARAMS_DTYPE`.
    """
    p = params[0]
    dt = p.dt
    raw = np.empty(N_TERMS)
    terms = np.empty(N_TERMS)
    old_xy, new_xy = np.empty(2), np.empty(2)
    lever = np.empty((6, 3))
    roll, pitch = np.empty(rows.shape[0]), np.empty(rows.shape[0])
    for j in range(rows.shape[0]):
        r = rows[j]
        roll[j], pitch[j] = roll_row(rotation[r]), pitch_row(rotation[r])
        # the step's wheel-soil diagnostics (zero on unloaded wheels)
        for w in range(6):
            ld = loaded[r, w]
            ep_slip[r, w] = slip[r, w]
            ep_lateral_slip[r, w] = lateral_slip[r, w]
            ep_sinkage[r, w] = sinkage[r, w] if ld else 0.0
            ep_normal_load[r, w] = Fn[r, w] if ld else 0.0
            ep_forces[r, w, 0] = Fn[r, w] if ld else 0.0
            ep_forces[r, w, 1] = Ft[r, w] if ld else 0.0
            ep_forces[r, w, 2] = Fl[r, w] if ld else 0.0
            ep_loaded[r, w] = ld
            ep_torque[r, w] = torque[r, w]
            wheel_rates[r, w] = om[r, w]
        body_velocity_row(twist[r], origin[r], com[r], rotation[r], v_body[r])
        # odometry: wheel rates along the IMU heading (projected with the IMU pitch)
        s = 0.0
        for w in range(6):
            s += om[r, w]
        v_odo = p.radius * (s / 6.0) * np.cos(pitch[j])
        yaw = pose[r, 2]
        odometry[r, 0] += (v_odo * dt) * np.cos(yaw)
        odometry[r, 1] += (v_odo * dt) * np.sin(yaw)
        # stall timer, progress and waypoint advance
        for w in range(6):
            for k in range(3):
                lever[w, k] = hubs[r, w, k] - com[r, k]
        if p.immobilised_rule == 0:
            imm = immobilised_row(
                twist[r], lever, om[r], p.radius, p.w_max, p.immobilised_speed_fraction,
                p.immobilised_min_command,
            )  # fmt: skip
        else:
            imm = not_moving_row(twist[r], lever, p.radius, p.w_max, p.immobilised_speed_fraction)
        stall[r] = stall_time_row(stall[r], imm, dt)
        steps[r] += 1
        old_xy[0], old_xy[1] = old_pose[r, 0], old_pose[r, 1]
        new_xy[0], new_xy[1] = pose[r, 0], pose[r, 1]
        prog = progress_row(p.progress_code, old_xy, new_xy, waypoints[r, waypoint[r]], segment_start[r])
        waypoint[r], success = advance_waypoints_row(
            waypoints[r], n_waypoints[r], waypoint[r], segment_start[r], pose[r, 0], pose[r, 1], p.goal_radius
        )
        # failures and termination
        tip = tipped_row(roll[j], pitch[j], in_reach[r], p.tip_roll, p.tip_pitch)
        out = not inside[r]
        blk = blocked_row(stall[r], p.immobilised_time)
        term, trunc, reason = termination_row(success, tip, out, blk, steps[r], p.time_limit)
        # reward
        energy = motor_energy_row(motor_power[r], dt)
        mean_slip, mean_sink = loaded_means_row(slip[r], sinkage[r], loaded[r])
        failure = term and not success
        weight = p.mass * g[r]
        exposure = penalty_exposure_row(p.penalty_basis, dt, p.radius, om[r])
        reward_terms_row(
            prog, energy, weight, mean_slip, mean_sink, p.radius, exposure, success, failure, raw
        )  # fmt: skip
        q = res[j]
        q.reward = weigh_row(raw, p.weights, terms)
        for k in range(N_TERMS):
            q.terms[k] = terms[k]
        q.terminated, q.truncated, q.reason = term, trunc, reason
        q.success, q.tipped, q.out_of_map, q.blocked = success, tip, out, blk
        q.progress, q.energy, q.mean_slip = prog, energy, mean_slip
    goal = np.empty((rows.shape[0], 2))
    info_values_rows(rows, pose, waypoints, waypoint, ep_sinkage, ep_loaded, p.sinkage_limit, goal, res)
    clipped = np.empty(rows.shape[0], np.bool_)
    observe_rows(
        p.obs_code, rows, roll, pitch, pose, goal, v_body, odometry, wheel_rates, ep_slip, ep_lateral_slip,
        ep_sinkage, ep_normal_load, ep_torque, g, p.mass, p.radius, p.w_max, noise, p.vo_std, p.vo_rel,
        p.vo_yaw_std, low, high, obs, clipped, vo_position, dt,
    )  # fmt: skip
    for j in range(rows.shape[0]):
        r = rows[j]
        q = res[j]
        q.obs_clipped = clipped[j]
        for w in range(6):  # (-v1 only: EDRES never caps)
            if dig_in_capped[r, w] and loaded[r, w]:
                q.wheel_invalid[w] = 1


@nb.njit(cache=True)
def trajectory_append(traj, count, rows, origin):
    """Append ``origin`` (len(rows), 3) m to the ring buffers ``traj`` (N, H, 3) of rows
    ``rows`` (``count`` (N,): positions appended so far, updated)."""
    h = traj.shape[1]
    for j in range(rows.shape[0]):
        r = rows[j]
        k = count[r] % h
        for a in range(3):
            traj[r, k, a] = origin[j, a]
        count[r] += 1
