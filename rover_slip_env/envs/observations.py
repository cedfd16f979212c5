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
    "observe",
    "sensors_observation",
    "state_observation",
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

LAYOUTS = {"state": _STATE, "sensors": _SENSORS}

_PER_WHEEL = {"wheel_rates", "slip", "lateral_slip", "sinkage", "normal_load", "wheel_torque"}


def layout(obs_mode: str, torques: bool = False) -> list[tuple[str, str, str, str, str, str]]:
    """Expanded entries (one per index) of a flat layout ('dict' uses the 'state' one).
    ``torques``: the sensors layout of the coupled model (-v1), with the wheel torques."""
    if obs_mode not in OBS_MODES:
        raise ValueError(f"obs_mode = {obs_mode!r} is not allowed; allowed: {list(OBS_MODES)}")
    out = []
    entries = LAYOUTS["state" if obs_mode == "dict" else obs_mode]
    if torques and obs_mode == "sensors":
        entries = entries + _TORQUES
    for g, q, u, lo, hi, note in entries:
        if "{w}" in q:
            out += [(g, q.format(w=w), u, lo, hi, note) for w in WHEEL_NAMES]
        else:
            out.append((g, q, u, lo, hi, note))
    return out


def groups(obs_mode: str, torques: bool = False) -> dict[str, slice]:
    """Group name -> slice of the flat vector."""
    out: dict[str, list[int]] = {}
    for i, e in enumerate(layout(obs_mode, torques)):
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

    def value(self, sym: str) -> float:
        neg = sym.startswith("-")
        s = sym[1:] if neg else sym
        v = {"pi": np.pi, "pi/2": np.pi / 2, "1": 1.0, "0": 0.0}.get(s)
        if v is None:
            v = float(getattr(self, s))
        return -v if neg else v


def bounds_arrays(obs_mode: str, b: Bounds, torques: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """float32 (low, high) of the flat layout."""
    ent = layout(obs_mode, torques)
    lo = np.array([b.value(e[3]) for e in ent], dtype=np.float32)
    hi = np.array([b.value(e[4]) for e in ent], dtype=np.float32)
    return lo, hi


def observation_table(obs_mode: str = "state", bounds: Bounds | None = None, torques: bool = False) -> str:
    """The observation layout as a markdown table (index, quantity, unit, bounds, note).

    With ``bounds`` (an env's ``core.bounds``) the symbolic bounds get their numbers. In
    ``"dict"`` mode the first column is the key of the Dict space and the index within it.
    ``torques``: the sensors layout of the coupled-model envs (-v1), with the wheel torques.
    """
    ent = layout(obs_mode, torques)
    first = "key[index]" if obs_mode == "dict" else "index"
    lines = [f"| {first} | quantity | unit | low | high | note |", "|---|---|---|---|---|---|"]
    sl = groups(obs_mode, torques)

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


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _heading(roll, pitch, yaw):
    return [roll[:, None], pitch[:, None], np.sin(yaw)[:, None], np.cos(yaw)[:, None]]


def _goal(rel, yaw):
    """Distance and bearing (relative to the heading, left positive) of the vectors ``rel``."""
    return [np.linalg.norm(rel, axis=-1)[:, None], _wrap(np.arctan2(rel[:, 1], rel[:, 0]) - yaw)[:, None]]


def state_observation(roll, pitch, yaw, v_body, rel_goal, rates, slip, lateral_slip, sinkage, loads):
    """(N, 40) float64 rows of the ``state`` layout from per-row arrays: attitude [rad], yaw
    [rad], body velocity (N, 3), goal vector (N, 2) m, normalised wheel rates, slips,
    sinkage [m] and normalised normal loads (N, 6) each."""
    parts = [*_heading(roll, pitch, yaw), v_body, *_goal(rel_goal, yaw), rates, slip, lateral_slip]
    return np.concatenate(parts + [sinkage, loads], axis=-1)


def sensors_observation(roll, pitch, yaw, rates, vo, rel_odometry, torques=None):
    """Rows of the ``sensors`` layout: IMU attitude and yaw [rad], normalised encoder rates
    (N, 6), visual-odometry velocity (N, 3), the odometry's goal vector (N, 2) m, and with
    ``torques`` (N, 6) the normalised axle torques (coupled model)."""
    parts = [*_heading(roll, pitch, yaw), rates, vo, *_goal(rel_odometry, yaw)]
    return np.concatenate(parts + ([] if torques is None else [torques]), axis=-1)


def vo_velocity(v_body, noise, std, rel, yaw_std):
    """Visual-odometry reading: ``v_body`` (N, 3) plus ``noise`` (N, 3) standard normals
    scaled by ``std + rel |v|`` [m/s] (v_x, v_y) and ``yaw_std`` [rad/s] (yaw rate)."""
    sd = np.empty_like(v_body)
    sd[:, :2] = std + rel * np.abs(v_body[:, :2])
    sd[:, 2] = yaw_std
    return v_body + sd * noise


def clip_observation(x, low, high):
    """(float32 x clipped into [low, high], (N,) bool: some value was outside)."""
    x = x.astype(np.float32)
    clipped = np.any((x < low) | (x > high), axis=-1)
    return np.clip(x, low, high), clipped


def observe(core, rows, rngs):
    """Observations of rows ``rows`` of a :class:`~.core.RoverSlipCore` (float32, fresh) in its
    ``obs_mode`` and (N,) bool: some value was clipped into the bounds. ``rngs``: one generator per
    row (the sensors mode draws its noise from them)."""
    rows = np.asarray(rows, dtype=np.int64)
    ep = core._ep
    roll, pitch = ep.placement.roll[rows], ep.placement.pitch[rows]
    pose = core.state.pose[rows]
    wp, yaw, rates = ep.current_waypoint(rows), pose[:, 2], ep.wheel_rates[rows] / core.w_max
    mg6 = core.rover.mass * core.sim.g[rows] / 6.0
    if core.obs_mode in ("state", "dict"):
        x = state_observation(
            roll,
            pitch,
            yaw,
            ep.v_body[rows],
            wp - pose[:, :2],
            rates,
            ep.slip[rows],
            ep.lateral_slip[rows],
            ep.sinkage[rows],
            ep.normal_load[rows] / mg6[:, None],
        )
    else:
        noise = np.stack([rng.standard_normal(3) for rng in rngs])
        vo = vo_velocity(ep.v_body[rows], noise, core.vo_std, core.vo_rel, core.vo_yaw_std)
        tref = core.R * core.rover.mass * core.sim.g[rows] / 6.0
        tq = ep.torque[rows] / tref[:, None] if core.torque_sensing else None
        x = sensors_observation(roll, pitch, yaw, rates, vo, wp - ep.odometry[rows], tq)
    x, clipped = clip_observation(x, core.obs_low, core.obs_high)
    if core.obs_mode == "dict":
        return {k: x[:, s].copy() for k, s in core.obs_groups.items()}, clipped
    return x, clipped
