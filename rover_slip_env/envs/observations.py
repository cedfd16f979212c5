"""Observation layouts: one table drives the spaces, the docstrings and the README table.

Every entry is ``(group, quantity, unit, low, high, note)``; ``low``/``high`` are symbols
resolved against the env's :class:`Bounds` (numbers for the rover and terrains in use).
Vector quantities (per wheel) expand to 6 entries in wheel order FL, FR, ML, MR, RL, RR.

Bounds hold by construction (angles, sines, normalised rates, slips), except four groups
whose physical worst case has no tight closed form: body velocity, yaw rate, sinkage and
normal load. Their bounds are generous multiples of the physics limits (see :class:`Bounds`)
and the value is clipped into them as a last resort; ``info["obs_clipped"]`` reports when
that happens (never in the tests' random runs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from ..physics import WHEEL_NAMES

__all__ = [
    "Bounds",
    "LAYOUTS",
    "OBS_MODES",
    "bounds_arrays",
    "groups",
    "layout",
    "observation_table",
    "layout_code",
    "observation_row",
    "observe",
    "observe_rows",
    "vo_dead_reckon_row",
    "vo_velocity_row",
    "wrap_angle",
]

OBS_MODES = ("state", "sensors", "dict")

# symbol -> (description for the docs)
SYMBOLS = {
    "pi": "pi",
    "pi/2": "pi/2",
    "1": "1",
    "0": "0",
    "v_max": "3 x v_hub (v_hub = 10 R w_max + a: the fastest hub the slip kinematics allows)",
    "r_max": "3 x v_hub / (track / 2)",
    "d_max": "terrain diagonal + rover length + v_max dt",
    "d_odo": "d_max + R w_max dt x max_episode_steps (odometry moves at most R w_max per s)",
    "z_max": "2 R (a wheel sunk by its diameter)",
    "d_vo": "d_max + sqrt(2) v_max dt x max_episode_steps (the VO reading is clipped to v_max per axis)",
    "n_max": "12 (twice the whole weight on one wheel; for torques: a shear of twice the weight at the rim)",
}

_STATE = [
    ("attitude", "roll (left side up)", "rad", "-pi/2", "pi/2", ""),
    ("attitude", "pitch (nose up)", "rad", "-pi/2", "pi/2", ""),
    ("heading", "sin(yaw)", "-", "-1", "1", "yaw: heading from +x, counter-clockwise"),
    ("heading", "cos(yaw)", "-", "-1", "1", ""),
    ("velocity", "body velocity v_x (forward)", "m/s", "-v_max", "v_max", "reference point B, body frame"),
    ("velocity", "body velocity v_y (left)", "m/s", "-v_max", "v_max", ""),
    ("velocity", "yaw rate (body z)", "rad/s", "-r_max", "r_max", ""),
    ("goal", "distance to the current waypoint", "m", "0", "d_max", "horizontal"),
    ("goal", "bearing of the current waypoint", "rad", "-pi", "pi", "relative to the heading, left positive"),
    ("wheel_rates", "wheel rate {w} / max wheel rate", "-", "-1", "1", "commanded (encoders)"),
    ("slip", "longitudinal slip {w}", "-", "-1", "1", "true (simulator)"),
    ("lateral_slip", "lateral slip {w}", "-", "-1", "1", "true (simulator)"),
    ("sinkage", "sinkage {w}", "m", "0", "z_max", "true (simulator)"),
    ("normal_load", "normal load {w} / (M g / 6)", "-", "0", "n_max", "true (simulator)"),
]

_SENSORS = [
    ("imu", "IMU roll", "rad", "-pi/2", "pi/2", ""),
    ("imu", "IMU pitch", "rad", "-pi/2", "pi/2", ""),
    ("imu", "IMU sin(yaw)", "-", "-1", "1", ""),
    ("imu", "IMU cos(yaw)", "-", "-1", "1", ""),
    ("wheel_rates", "wheel rate {w} / max wheel rate", "-", "-1", "1", "encoders"),
    ("visual_odometry", "VO body velocity v_x", "m/s", "-v_max", "v_max", "true + N(0, std + rel |v|)"),
    ("visual_odometry", "VO body velocity v_y", "m/s", "-v_max", "v_max", "true + N(0, std + rel |v|)"),
    ("visual_odometry", "VO yaw rate", "rad/s", "-r_max", "r_max", "true + N(0, yaw-rate std)"),
    (
        "wheel_odometry",
        "distance to the waypoint (odometry estimate)",
        "m",
        "0",
        "d_odo",
        "dead reckoning from wheel rates and IMU attitude: drifts with slip",
    ),
    ("wheel_odometry", "bearing of the waypoint (odometry estimate)", "rad", "-pi", "pi", ""),
]

#: What the coupled model's envs (-v1) add to the sensors: the motors' axle torques.
_TORQUES = [
    (
        "wheel_torque",
        "axle torque {w} / (R M g / 6)",
        "-",
        "-n_max",
        "n_max",
        "motor torque (current) sensing; positive drives forward",
    ),
]

#: What ``vo_goal_estimate = true`` adds to the sensors (after the torques of -v1): the goal
#: seen from the position dead-reckoned from the visual odometry and the IMU.
_VO_GOAL = [
    (
        "vo_goal",
        "distance to the waypoint (visual-odometry estimate)",
        "m",
        "0",
        "d_vo",
        "dead reckoning from the VO velocity and the IMU attitude and heading (what the heading "
        "controller integrates): drifts with the VO noise, not with slip",
    ),
    ("vo_goal", "bearing of the waypoint (visual-odometry estimate)", "rad", "-pi", "pi", ""),
]

LAYOUTS = {"state": _STATE, "sensors": _SENSORS}

_PER_WHEEL = {"wheel_rates", "slip", "lateral_slip", "sinkage", "normal_load", "wheel_torque"}


def layout(
    obs_mode: str, torques: bool = False, vo_goal: bool = False
) -> list[tuple[str, str, str, str, str, str]]:
    """Expanded entries (one per index) of a flat layout ('dict' uses the 'state' one).
    ``torques``: the sensors layout of the coupled model (-v1), with the wheel torques;
    ``vo_goal``: the sensors layout with the visual-odometry goal estimate (after them)."""
    if obs_mode not in OBS_MODES:
        raise ValueError(f"obs_mode = {obs_mode!r} is not allowed; allowed: {list(OBS_MODES)}")
    out = []
    entries = LAYOUTS["state" if obs_mode == "dict" else obs_mode]
    if torques and obs_mode == "sensors":
        entries = entries + _TORQUES
    if vo_goal and obs_mode == "sensors":
        entries = entries + _VO_GOAL
    for g, q, u, lo, hi, note in entries:
        if "{w}" in q:
            out += [(g, q.format(w=w), u, lo, hi, note) for w in WHEEL_NAMES]
        else:
            out.append((g, q, u, lo, hi, note))
    return out


def groups(obs_mode: str, torques: bool = False, vo_goal: bool = False) -> dict[str, slice]:
    """Group name -> slice of the flat vector."""
    out: dict[str, list[int]] = {}
    for i, e in enumerate(layout(obs_mode, torques, vo_goal)):
        out.setdefault(e[0], []).append(i)
    return {g: slice(v[0], v[-1] + 1) for g, v in out.items()}


@dataclass(frozen=True)
class Bounds:
    """Numbers behind the bound symbols, for one env (rover, terrains, dt)."""

    v_max: float  # m/s
    r_max: float  # rad/s
    d_max: float  # m
    d_odo: float  # m
    z_max: float  # m
    n_max: float = 12.0  # -
    d_vo: float = 0.0  # m (the VO goal estimate's distance; 0: the layout has none)

    def value(self, sym: str) -> float:
        neg = sym.startswith("-")
        s = sym[1:] if neg else sym
        v = {"pi": np.pi, "pi/2": np.pi / 2, "1": 1.0, "0": 0.0}.get(s)
        if v is None:
            v = float(getattr(self, s))
        return -v if neg else v


def bounds_arrays(
    obs_mode: str, b: Bounds, torques: bool = False, vo_goal: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """float32 (low, high) of the flat layout."""
    ent = layout(obs_mode, torques, vo_goal)
    lo = np.array([b.value(e[3]) for e in ent], dtype=np.float32)
    hi = np.array([b.value(e[4]) for e in ent], dtype=np.float32)
    return lo, hi


def observation_table(
    obs_mode: str = "state", bounds: Bounds | None = None, torques: bool = False, vo_goal: bool = False
) -> str:
    """The observation layout as a markdown table (index, quantity, unit, bounds, note).

    With ``bounds`` (an env's ``core.bounds``) the symbolic bounds get their numbers. In
    ``"dict"`` mode the first column is the key of the Dict space and the index within it.
    ``torques``: the sensors layout of the coupled-model envs (-v1), with the wheel torques;
    ``vo_goal``: with the visual-odometry goal estimate (``vo_goal_estimate = true``).
    """
    ent = layout(obs_mode, torques, vo_goal)
    first = "key[index]" if obs_mode == "dict" else "index"
    lines = [f"| {first} | quantity | unit | low | high | note |", "|---|---|---|---|---|---|"]
    sl = groups(obs_mode, torques, vo_goal)

    def fmt(sym):
        if bounds is None or sym.lstrip("-") in ("pi", "pi/2", "0", "1"):
            return sym
        return f"{sym} = {bounds.value(sym):.4g}"

    for i, (g, q, u, lo, hi, note) in enumerate(ent):
        idx = f"{g}[{i - sl[g].start}]" if obs_mode == "dict" else str(i)
        lines.append(f"| {idx} | {q} | {u} | {fmt(lo)} | {fmt(hi)} | {note} |")
    used = sorted({e[3].lstrip("-") for e in ent} | {e[4].lstrip("-") for e in ent})
    notes = [f"{s}: {SYMBOLS[s]}" for s in used if s in SYMBOLS and s not in ("pi", "pi/2", "0", "1")]
    if notes:
        lines.append("")
        lines.append(
            "Bounds: " + "; ".join(notes) + ". R wheel radius, w_max max wheel rate, a the sliding speed."
        )
    return "\n".join(lines)


#: ``obs_mode`` (torque sensing, the VO goal estimate) -> the layout code of the compiled
#: assembly (:func:`observation_row`): 0 state (also "dict"), 1 sensors, 2 sensors with wheel
#: torques, 3 and 4: 1 and 2 with the visual-odometry goal estimate
def layout_code(obs_mode: str, torques: bool = False, vo_goal: bool = False) -> int:
    if obs_mode not in OBS_MODES:
        raise ValueError(f"obs_mode = {obs_mode!r} is not allowed; allowed: {list(OBS_MODES)}")
    if obs_mode in ("state", "dict"):
        return 0
    return (2 if torques else 1) + (2 if vo_goal else 0)


@nb.njit(cache=True)
def wrap_angle(a):
    """rad, ``a`` wrapped into [-pi, pi)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


@nb.njit(cache=True)
def vo_velocity_row(v_body, noise, std, rel, yaw_std, out):
    """Visual-odometry reading of one row into ``out`` (3,): ``v_body`` (3,) plus ``noise``
    (3,) standard normals scaled by ``std + rel |v|`` [m/s] (v_x, v_y) and ``yaw_std``
    [rad/s] (yaw rate)."""
    out[0] = v_body[0] + (std + rel * abs(v_body[0])) * noise[0]
    out[1] = v_body[1] + (std + rel * abs(v_body[1])) * noise[1]
    out[2] = v_body[2] + yaw_std * noise[2]


@nb.njit(cache=True)
def _put(out, low, high, i, v):
    """out[i] = float32 v clipped into [low[i], high[i]]; True when it was outside."""
    x = np.float32(v)
    lo, hi = low[i], high[i]
    out[i] = min(max(x, lo), hi)
    return x < lo or x > hi


@nb.njit(cache=True)
def _put6(out, low, high, i, v, scale):
    c = False
    for w in range(6):
        c |= _put(out, low, high, i + w, v[w] / scale)
    return c


@nb.njit(cache=True)
def observation_row(
    code, roll, pitch, yaw, v_body, rel_goal, rates, slip, lateral_slip, sinkage, loads, vo, torques,
    low, high, out, rel_vo_goal,
):
    """One row of the layout ``code`` (:func:`layout_code`) into ``out`` (float32, clipped into
    [``low``, ``high``]); returns True when a value was clipped.

    State layout (code 0): attitude ``roll``, ``pitch`` [rad], ``yaw`` [rad], body velocity
    ``v_body`` (3,), goal vector ``rel_goal`` (2,) m, then (6,) each: normalised wheel
    ``rates``, ``slip``, ``lateral_slip``, ``sinkage`` [m] and normalised normal ``loads``.
    Sensors layout (codes 1, 2): attitude and yaw, ``rates``, the visual-odometry velocity
    ``vo`` (3,), the goal vector ``rel_goal`` (2,) m of the odometry estimate, and with code
    2 and 4 the normalised axle ``torques`` (6,); codes 3 and 4 then the goal vector
    ``rel_vo_goal`` (2,) m of the visual-odometry estimate. Unused arguments are ignored."""
    c = _put(out, low, high, 0, roll)
    c |= _put(out, low, high, 1, pitch)
    c |= _put(out, low, high, 2, np.sin(yaw))
    c |= _put(out, low, high, 3, np.cos(yaw))
    dist = np.sqrt(rel_goal[0] * rel_goal[0] + rel_goal[1] * rel_goal[1])
    bearing = wrap_angle(np.arctan2(rel_goal[1], rel_goal[0]) - yaw)
    if code == 0:
        for k in range(3):
            c |= _put(out, low, high, 4 + k, v_body[k])
        c |= _put(out, low, high, 7, dist)
        c |= _put(out, low, high, 8, bearing)
        c |= _put6(out, low, high, 9, rates, 1.0)
        c |= _put6(out, low, high, 15, slip, 1.0)
        c |= _put6(out, low, high, 21, lateral_slip, 1.0)
        c |= _put6(out, low, high, 27, sinkage, 1.0)
        c |= _put6(out, low, high, 33, loads, 1.0)
    else:
        c |= _put6(out, low, high, 4, rates, 1.0)
        for k in range(3):
            c |= _put(out, low, high, 10 + k, vo[k])
        c |= _put(out, low, high, 13, dist)
        c |= _put(out, low, high, 14, bearing)
        k = 15
        if code == 2 or code == 4:
            c |= _put6(out, low, high, 15, torques, 1.0)
            k = 21
        if code >= 3:
            d_vo = np.sqrt(rel_vo_goal[0] * rel_vo_goal[0] + rel_vo_goal[1] * rel_vo_goal[1])
            c |= _put(out, low, high, k, d_vo)
            c |= _put(out, low, high, k + 1, wrap_angle(np.arctan2(rel_vo_goal[1], rel_vo_goal[0]) - yaw))
    return c


@nb.njit(cache=True)
def vo_dead_reckon_row(position, vo, roll, pitch, yaw, dt):
    """Advance one row's visual-odometry position ``position`` (2,) m in place by ``dt`` [s]
    of the VO reading ``vo`` (3,) (body v_x, v_y [m/s]) projected to the horizontal with the
    IMU ``pitch`` / ``roll`` and turned by the IMU ``yaw`` [rad]: the dead reckoning of
    :class:`~rover_slip_env.controllers.HeadingKeeper` (``pos += dt R(yaw) (v_x cos pitch,
    v_y cos roll)``), so the estimate drifts with the VO noise, not with the wheels' slip."""
    hx, hy = vo[0] * np.cos(pitch), vo[1] * np.cos(roll)
    c, s = np.cos(yaw), np.sin(yaw)
    position[0] += dt * (c * hx - s * hy)
    position[1] += dt * (s * hx + c * hy)


@nb.njit(cache=True)
def observe_rows(
    code, rows, roll, pitch, pose, goal, v_body, odometry, wheel_rates, slip, lateral_slip, sinkage,
    normal_load, torque, g, mass, radius, w_max, noise, vo_std, vo_rel, vo_yaw_std, low, high, out, clipped,
    vo_position, dt,
):
    """Observations of rows ``rows`` of the per-row arrays (leading axis N; ``roll``,
    ``pitch`` [rad] and ``goal`` (len(rows), 2) m, the current waypoints, and ``noise``
    (len(rows), 3) standard normals for the sensors' visual odometry, by position in ``rows``)
    into ``out`` (len(rows), D) float32 and ``clipped`` (len(rows),) bool. ``mass`` kg,
    ``radius`` m, ``w_max`` rad/s (normalisers: ``M g / 6`` for loads, ``R M g / 6`` for
    torques), ``vo_*`` the visual-odometry noise (:func:`vo_velocity_row`). With the VO goal
    estimate (codes 3, 4) each row's ``vo_position`` (N, 2) m advances by ``dt`` [s] of this
    observation's VO reading, clipped into its bounds as observed (:func:`vo_dead_reckon_row`;
    ``dt`` 0 at a reset)."""
    rates, loads, torques = np.empty(6), np.empty(6), np.empty(6)
    rel, vo, rel_vo, vc = np.empty(2), np.empty(3), np.zeros(2), np.zeros(2)
    for j in range(rows.shape[0]):
        r = rows[j]
        mg6 = mass * g[r] / 6.0
        tref = radius * mass * g[r] / 6.0
        for w in range(6):
            rates[w] = wheel_rates[r, w] / w_max
            loads[w] = normal_load[r, w] / mg6
            torques[w] = torque[r, w] / tref
        if code == 0:
            rel[0], rel[1] = goal[j, 0] - pose[r, 0], goal[j, 1] - pose[r, 1]
        else:
            rel[0], rel[1] = goal[j, 0] - odometry[r, 0], goal[j, 1] - odometry[r, 1]
            vo_velocity_row(v_body[r], noise[j], vo_std, vo_rel, vo_yaw_std, vo)
            if code >= 3:  # the reading as observed: clipped into the VO bounds (indices 10, 11)
                vc[0], vc[1] = min(max(vo[0], low[10]), high[10]), min(max(vo[1], low[11]), high[11])
                vo_dead_reckon_row(vo_position[r], vc, roll[j], pitch[j], pose[r, 2], dt)
                rel_vo[0], rel_vo[1] = goal[j, 0] - vo_position[r, 0], goal[j, 1] - vo_position[r, 1]
        clipped[j] = observation_row(
            code, roll[j], pitch[j], pose[r, 2], v_body[r], rel, rates, slip[r], lateral_slip[r],
            sinkage[r], loads, vo, torques, low, high, out[j], rel_vo,
        )


def observe(core, rows, rngs):
    """Observations of rows ``rows`` of a :class:`~.core.RoverSlipCore` (float32, fresh) in its
    ``obs_mode`` and (N,) bool: some value was clipped into the bounds. ``rngs``: one generator per
    row (the sensors mode draws its noise from them)."""
    rows = np.asarray(rows, dtype=np.int64)
    ep = core._ep
    pl = ep.placement
    roll, pitch = pl.roll[rows], pl.pitch[rows]
    out = np.empty((len(rows), len(core.obs_low)), dtype=np.float32)
    clipped = np.empty(len(rows), dtype=bool)
    observe_rows(
        core.obs_code, rows, roll, pitch, core.state.pose, ep.current_waypoint(rows), ep.v_body,
        ep.odometry, ep.wheel_rates, ep.slip, ep.lateral_slip, ep.sinkage, ep.normal_load, ep.torque,
        core.sim.g, core.rover.mass, core.R, core.w_max, core.draw_noise(rngs), core.vo_std, core.vo_rel,
        core.vo_yaw_std, core.obs_low, core.obs_high, out, clipped, ep.vo_position, 0.0,
    )
    return core.split_obs(out), clipped
