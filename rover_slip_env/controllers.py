"""Reference controllers and trained policies behind one small interface.

Every controller (a hand-written reference law or a Stable-Baselines3 policy) is driven the
same way by :mod:`rover_slip_env.tools.evaluate`::

    ctrl = make_controller("slip_control+heading")          # no env needed yet
    env = gym.make(env_id, obs_mode=ctrl.obs_mode, action_mode=ctrl.action_mode)
    ctrl.bind(env)                                          # rover geometry, dt, obs layout
    obs, info = env.reset(seed=s)
    ctrl.reset(info, obs)
    while ...: obs, *_ = env.step(ctrl.act(obs))

``make_controller(spec, env)`` does the first and third lines at once. :class:`Controller`
is the protocol: ``obs_mode`` / ``action_mode`` (what the env must be built with),
``bind(env)``, ``reset(env_info, obs)``, ``act(obs) -> np.ndarray`` (float32 action).

Specs (``--controllers`` of ``rover-slip eval``):

* ``open_loop``: constant wheel rates, ``fraction`` (default 1.0) of the rate limit, what
  the kinematic simulator does. ``obs_mode="sensors"`` (it reads nothing).
* ``slip_control``: slip-aware traction control on what a real rover measures
  (``obs_mode="sensors"``: encoders and visual odometry, indices read from the env's
  observation groups). Per side (left / right; visual odometry gives one rigid-body
  velocity, so wheels of one side cannot be told apart) the slip is estimated as
  ``s_hat = 1 - v_side / (R omega_side)`` with ``v_side = v_x -+ r track / 2``, low-pass
  filtered, and an incremental PI on the rim-speed command (clipped state: no wind-up)
  lowers the command while ``s_hat`` exceeds the target and raises it back up to
  ``fraction`` below it, never under ``min_fraction`` (a creeping minimum, above the env's
  ``immobilised_min_command`` so a stalled rover is still reported blocked). The target is
  ``target`` if given, else the slip of maximum tractive efficiency ``DP (1 - s) / F_t`` of
  the :func:`~rover_slip_env.physics.single_wheel` rig for the env's rover on the episode's
  soil at the nominal load M g / 6 (DP/W itself rises monotonically with slip in this
  Janosi-Hanamoto model: it has no peak), clipped to [0.15, 0.6]; unknown soil (soil maps):
  ``default_target`` = 0.3. **Release** (``release_s``, default 5 s; issue 11's re-tune): a
  channel that has run at ``min_fraction`` for ``release_s`` with its slip not below
  ``target - rearm_margin`` ends the limiting: every channel returns to ``fraction``
  (together: one side released alone would brake the other, a left/right differential that
  costs energy and steers) until every slip is ``rearm_margin`` (0.1) below the target (then
  the PI is armed again; the margin stops the noisy estimate re-arming it on every dip).
  Both rover models are quasi-static and rate-independent: the slip is set by the force
  balance, and lowering every rate together only stretches time (``tests/test_traction.py``),
  so a cut that has not lowered the slip will not; without the release the controller creeps
  at its floor into the time limit on climbs near the limit (issue 11's evaluation).
  ``release_s <= 0``: never release (the controller before issue 11).
* ``oracle``: the same PI per wheel on the TRUE slip (``obs_mode="state"``): privileged.
* ``heading``: heading and cross-track keeping towards the straight line from the start
  to the current waypoint (the waypoint's distance and bearing at reset fix the line; the
  position is dead-reckoned from the visual-odometry velocity and the IMU heading, so a
  sideways drift on a cross slope is seen, unlike in the wheel odometry). The desired
  heading is the path's plus a crab angle ``-atan(k_e e / v_ref)`` (Stanley term on the
  cross-track error e), clipped to a slip-limited crab limit: driving up across a slope
  raises the longitudinal slip, so the limit grows (up to ``max_crab_deg``) while the
  slip estimated from VO stays under ``slip_limit`` and shrinks above it. The yaw-rate
  command ``k_psi (psi_desired - psi)`` becomes a left/right differential of the wheel
  rates. ``k_psi`` defaults to the bound env's model: 1.0 /s on EDRES (``-v0``), 3.0 /s on
  the coupled model (``-v1``), whose skid-steered yaw response to a left/right split is ~10x
  weaker (docs/coupled-model.md, "Departures"): with 1.0 the coupled rover keeps a start
  heading error and leaves the map on 6 of 8 FlatTraction-v1 episodes (8/8 with 3.0, no
  change on ``-v0``; docs/envs.md). Alone it steers ``open_loop``; ``X+heading`` steers the
  wheel-rate command of X (``slip_control+heading``, ``oracle+heading``; it reads the true
  velocity in state mode).
* ``route_oracle``: privileged route following (``obs_mode="state"``, but it reads the true
  pose and the terrain's soil map from the env, not the observation): at reset a shortest route
  through the episode's waypoints on a ``cell`` grid (Dijkstra, ``scipy.sparse.csgraph``), off
  the nodes within ``margin`` of a soil the task avoids (Traverse: the DLR simulant; default
  margin the rover's half width + 0.3 m) and steeper than ``max_slope_deg``; then pure pursuit
  (``lookahead``) with the heading gain of ``heading``, slowing to ``cos(error)`` and turning
  in place beyond ``turn_in_place_deg``. It shows whether a waypoint task can be solved at all:
  ``routed`` says per leg whether a route with that clearance exists (the straight line is
  driven otherwise).
* ``ppo:path/to/model.zip``, ``sac:...`` (also ``a2c``, ``td3``, ``ddpg``): a saved
  SB3 model, run deterministically; ``obs_mode`` and ``action_mode`` follow from its
  observation and action spaces (a sensors size of 17 or 23 also sets
  ``env_kwargs = {"vo_goal_estimate": True}``, which the evaluation harness builds its env
  with). The model is loaded without unpickling anything; a
  ``vecnormalize.npz`` (or ``<stem>_vecnormalize.npz``, pickle-free) beside the zip is loaded
  and its observation statistics applied (VecNormalize's formula, no VecEnv needed). A
  ``vecnormalize.pkl`` (or a zip with entries only a pickle can rebuild) is refused unless
  ``trust_pickle=True`` / ``--trust-pickle``: unpickling a file runs code from it.

Parameters: ``name[key=value;key=value]``, e.g. ``open_loop[fraction=0.5]``,
``slip_control[target=0.25;min_fraction=0.3]+heading[k_e=2]``. Values are parsed as
numbers or booleans (never evaluated); unknown names or keys raise ``ValueError`` naming
them and listing the allowed ones.
"""

from __future__ import annotations

import math
import re
from functools import lru_cache
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "CONTROLLERS",
    "Controller",
    "HeadingKeeper",
    "OpenLoop",
    "OracleSlipControl",
    "SB3Policy",
    "SlipControl",
    "Steered",
    "efficiency_slip",
    "make_controller",
    "parse_spec",
    "split_specs",
]

LEFT, RIGHT = (0, 2, 4), (1, 3, 5)


@runtime_checkable
class Controller(Protocol):
    """What the evaluation harness needs of a controller."""

    name: str
    obs_mode: str  # the env is built with this obs_mode
    action_mode: str  # and this action_mode

    def bind(self, env) -> None:
        """Read what the controller needs of the env (rover, dt, observation layout)."""

    def reset(self, env_info: dict, obs) -> None:
        """Start of an episode: the info and observation returned by ``env.reset``."""

    def act(self, obs) -> np.ndarray:
        """The action (float32) for this observation."""


# --- helpers ---------------------------------------------------------------------------
def _core(env):
    u = getattr(env, "unwrapped", env)
    core = getattr(u, "core", None)
    if core is None:
        raise TypeError(f"controller: env {env!r} is not a RoverSlip env (no .unwrapped.core)")
    return core


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


@lru_cache(maxsize=256)
def _efficiency_slip(rover_name: str, R: float, b: float, mass: float, soil_name: str, g: float | None):
    from .physics import load_soil, single_wheel

    soil = load_soil(soil_name)
    g = soil.g if g is None else g
    s = np.linspace(0.01, 0.95, 189)
    # the rover model (RoverSim) runs every soil on the first-order law: its rig, whatever soil.law says
    rig = single_wheel(soil, R, b, mass * g / 6.0, s, g=g, law="bekker_janosi")
    ft = rig.torque / R
    eta = np.where(ft > 0, rig.drawbar_pull * (1.0 - s) / np.where(ft > 0, ft, 1.0), -np.inf)
    return float(s[int(np.argmax(eta))])


def efficiency_slip(rover, soil: str, g: float | None = None) -> float:
    """Slip of maximum tractive efficiency ``DP (1 - s) / F_t`` of one wheel of ``rover``
    (a :class:`~rover_slip_env.physics.Rover`) on ``soil`` (a name) at the load M g / 6
    (``g`` default: the soil's body gravity), from the single-wheel rig."""
    return _efficiency_slip(
        rover.name, rover.wheel_radius, rover.wheel_width, rover.mass, soil, None if g is None else float(g)
    )


class _Base:
    """Shared plumbing: geometry and observation index map of the bound env."""

    name = "base"
    obs_mode = "sensors"
    action_mode = "wheels"
    params: dict[str, Any] = {}

    def __init__(self, **params):
        allowed = dict(type(self).params)
        unknown = set(params) - set(allowed)
        if unknown:
            raise ValueError(
                f"controller {self.name!r}: unknown parameter(s) {sorted(unknown)}; "
                f"allowed: {sorted(allowed)}"
            )
        allowed.update(params)
        for k, v in allowed.items():
            setattr(self, k, v)
        self._bound = False

    def bind(self, env) -> None:
        core = _core(env)
        if core.obs_mode != self.obs_mode:
            raise ValueError(
                f"controller {self.name!r} needs obs_mode={self.obs_mode!r}, the env has {core.obs_mode!r}"
            )
        if core.action_mode != self.action_mode:
            raise ValueError(
                f"controller {self.name!r} needs action_mode={self.action_mode!r}, "
                f"the env has {core.action_mode!r}"
            )
        self.rover = core.rover
        self.R = float(core.R)
        self.w_max = float(core.w_max)
        self.dt = float(core.dt)
        self.track = float(core.track)
        self.hub_y = np.array([p[1] for p in core.rover.hub_xy])
        self.groups = dict(core.obs_groups)
        self.g_fixed = core.g_fixed
        self._bound = True

    def _need_bound(self):
        if not self._bound:
            raise RuntimeError(f"controller {self.name!r}: bind(env) first (or make_controller(spec, env))")

    def _get(self, obs, group):
        return np.asarray(obs[self.groups[group]], dtype=float)

    def reset(self, env_info: dict, obs) -> None:
        self._need_bound()

    def __repr__(self):
        p = ";".join(f"{k}={getattr(self, k)!r}" for k in type(self).params)
        return f"{type(self).__name__}[{p}]"


class OpenLoop(_Base):
    """Constant wheel rates: ``fraction`` of the rate limit on every wheel."""

    name = "open_loop"
    params = {"fraction": 1.0}

    def act(self, obs) -> np.ndarray:
        return np.full(6, float(np.clip(self.fraction, -1.0, 1.0)), dtype=np.float32)

    def wheel_command(self, obs) -> np.ndarray:
        return np.full(6, float(np.clip(self.fraction, -1.0, 1.0)))


class _SlipPI(_Base):
    """Incremental PI lowering a rim-speed command while the slip exceeds a target."""

    params = {
        "target": None,  # slip target; None: efficiency peak of the episode's soil
        "default_target": 0.3,  # when the soil is not a single known soil
        "fraction": 1.0,  # command fraction of the rate limit when slip is below the target
        "min_fraction": 0.25,  # creeping minimum (> immobilised_min_command = 0.1)
        "kp": 0.5,  # per unit slip error
        "ki": 1.0,  # per unit slip error per s
        "tau": 0.75,  # s, low-pass of the slip estimate
        # s at the floor with the slip still above target before the channel gives up limiting
        # (back to ``fraction``, held until the slip falls below target); <= 0: never
        "release_s": 5.0,
        "rearm_margin": 0.1,  # a released channel re-arms once its slip is this far below target
    }
    n_channels = 2

    def bind(self, env) -> None:
        if getattr(_core(env), "lean_info", False):
            raise ValueError(
                f"controller {self.name!r} reads the soil from the reset's info, which an env built "
                "with info='lean' does not give; build it with info='full'"
            )
        super().bind(env)
        if not (0.0 < self.min_fraction <= self.fraction <= 1.0):
            raise ValueError(
                f"controller {self.name!r}: need 0 < min_fraction <= fraction <= 1, "
                f"got {self.min_fraction}, {self.fraction}"
            )

    def reset(self, env_info: dict, obs) -> None:
        super().reset(env_info, obs)
        self.target_slip = self._target(env_info)
        self.u = np.full(self.n_channels, float(self.fraction))
        self.s_f = np.full(self.n_channels, np.nan)
        self.e_prev = np.zeros(self.n_channels)
        self.alpha = 1.0 - math.exp(-self.dt / self.tau) if self.tau > 0 else 1.0
        self.floor_time = np.zeros(self.n_channels)  # s at the floor with the slip above target
        self.released = np.zeros(self.n_channels, dtype=bool)
        self.history: list[np.ndarray] = []

    def _target(self, env_info):
        if self.target is not None:
            return float(self.target)
        soil = str(env_info.get("soil", ""))
        base = soil.rstrip("~")  # SoilRandomized: the perturbed soil's nominal table
        if not base or "+" in base:
            return float(self.default_target)
        try:
            s = efficiency_slip(self.rover, base, self.g_fixed if self.g_fixed is not None else None)
        except Exception:  # an unknown / path soil: the default
            return float(self.default_target)
        return float(np.clip(s, 0.15, 0.6))

    def _update(self, s_hat, valid):
        """One PI step per channel; ``valid`` False keeps a channel's command."""
        a = self.alpha
        first = np.isnan(self.s_f)
        self.s_f = np.where(valid, np.where(first, s_hat, self.s_f + a * (s_hat - self.s_f)), self.s_f)
        e = np.where(np.isnan(self.s_f), 0.0, self.s_f - self.target_slip)  # > 0: too much slip
        de = np.where(valid & ~first, e - self.e_prev, 0.0)
        du = -(self.kp * de + self.ki * self.dt * e)
        applied_floor = self.u <= self.min_fraction + 1e-9  # the last step ran at the floor
        self.u = np.clip(np.where(valid, self.u + du, self.u), self.min_fraction, self.fraction)
        self.e_prev = np.where(valid, e, self.e_prev)
        if self.release_s > 0:
            # the release: lowering the rate did not lower the slip (the quasi-static models
            # set the slip by the force balance, whatever the rate: a uniform rate cut only
            # stretches time), so stop limiting: full command until the slip is clearly below
            # target. All channels together: one side released alone would brake the other
            # (a left/right differential that costs energy and steers).
            if self.released.any() and np.any(valid) and np.all(e[valid] < -self.rearm_margin):
                self.released[:] = False  # re-armed: every slip clearly below target
            at_floor = valid & (e > -self.rearm_margin) & applied_floor
            self.floor_time = np.where(at_floor, self.floor_time + self.dt, 0.0)
            if np.any(self.floor_time >= self.release_s - 1e-9):
                self.released[:] = True
                self.floor_time[:] = 0.0
            self.u = np.where(self.released, float(self.fraction), self.u)
        self.history.append(np.concatenate([self.s_f, self.u]))


class SlipControl(_SlipPI):
    """Per-side slip regulation from encoders and visual odometry (sensors only)."""

    name = "slip_control"
    obs_mode = "sensors"

    def wheel_command(self, obs) -> np.ndarray:
        self._need_bound()
        rates = self._get(obs, "wheel_rates") * self.w_max  # rad/s, last applied
        vx, _vy, r = self._get(obs, "visual_odometry")
        s_hat = np.zeros(2)
        valid = np.zeros(2, dtype=bool)
        for j, side in enumerate((LEFT, RIGHT)):
            rim = self.R * float(np.mean(rates[list(side)]))
            v_side = vx - r * float(np.mean(self.hub_y[list(side)]))
            if rim > 0.05 * self.R * self.w_max:
                s_hat[j] = float(np.clip(1.0 - v_side / rim, -1.0, 1.0))
                valid[j] = True
        self.s_hat = s_hat
        self._update(s_hat, valid)
        out = np.empty(6)
        out[list(LEFT)] = self.u[0]
        out[list(RIGHT)] = self.u[1]
        return out

    def act(self, obs) -> np.ndarray:
        return self.wheel_command(obs).astype(np.float32)


class OracleSlipControl(_SlipPI):
    """Per-wheel slip regulation on the simulator's true slip (privileged upper bound)."""

    name = "oracle"
    obs_mode = "state"
    n_channels = 6

    def wheel_command(self, obs) -> np.ndarray:
        self._need_bound()
        s = self._get(obs, "slip")
        rates = self._get(obs, "wheel_rates")
        valid = np.abs(rates) > 0.05  # slip is meaningful only on a turning wheel
        self.s_hat = s
        self._update(s, valid)
        return self.u.copy()

    def act(self, obs) -> np.ndarray:
        return self.wheel_command(obs).astype(np.float32)


def _differential(base, yaw_rate: float, track: float, R: float, w_max: float, max_diff: float) -> np.ndarray:
    """The (6,) wheel command ``base`` in [-1, 1] with the left/right split of a skid-steered
    ``yaw_rate`` [rad/s] (no-slip kinematics, the split clipped to ``max_diff`` of the command;
    the result rescaled into [-1, 1] keeping its peak)."""
    base = np.asarray(base, dtype=float)
    mean_rate = float(np.mean(np.abs(base))) * w_max
    if mean_rate <= 0:
        return base
    diff = yaw_rate * (track / 2) / (R * mean_rate)  # relative left/right split
    diff = float(np.clip(diff, -max_diff, max_diff))
    out = base.copy()
    out[list(LEFT)] *= 1.0 - diff
    out[list(RIGHT)] *= 1.0 + diff
    peak = float(np.max(np.abs(out)))
    return out / peak * float(np.max(np.abs(base))) if peak > 1.0 else out


class HeadingKeeper(_Base):
    """Heading and cross-track keeping: a left/right differential on a wheel-rate command."""

    name = "heading"
    obs_mode = "sensors"  # or "state": it reads the velocity and heading groups of either
    params = {
        "k_psi": None,  # 1/s, yaw rate per rad of heading error (None: K_PSI of the env's model)
        "k_e": 1.5,  # 1/s, cross-track gain of the Stanley term atan(k_e e / v_ref)
        "k_i": 0.0,  # rad/(m s), optional integral of the cross-track error
        "max_crab_deg": 35.0,  # largest heading offset from the path
        "slip_limit": 0.45,  # the crab limit shrinks while the estimated slip exceeds this
        "crab_rate_deg": 3.0,  # deg per step: fastest change of the slip-limited crab
        "crab_gain": 5.0,  # per unit slip: the change is crab_rate x clip(gain (limit - slip), -1, 1)
        "tau": 1.5,  # s, low-pass of the slip estimate
        "max_diff": 0.6,  # largest left/right differential, fraction of the command
    }
    modes = ("sensors", "state")
    #: 1/s, the default yaw-rate gain by rover model (see the module docstring, ``heading``)
    K_PSI = {"edres": 1.0, "coupled": 3.0}

    def bind(self, env) -> None:
        core = _core(env)
        if core.obs_mode not in self.modes:
            raise ValueError(
                f"controller {self.name!r} supports obs_mode in {self.modes}, got {core.obs_mode!r}"
            )
        self.obs_mode = core.obs_mode
        super().bind(env)
        self.k_psi_used = float(self.k_psi) if self.k_psi is not None else self.K_PSI[core.model]

    def _velocity(self, obs):
        g = "visual_odometry" if self.obs_mode == "sensors" else "velocity"
        return self._get(obs, g)

    def _attitude(self, obs):
        if self.obs_mode == "sensors":
            imu = self._get(obs, "imu")
            return imu[0], imu[1], math.atan2(imu[2], imu[3])
        att, hd = self._get(obs, "attitude"), self._get(obs, "heading")
        return att[0], att[1], math.atan2(hd[0], hd[1])

    def _goal(self, obs):
        g = "wheel_odometry" if self.obs_mode == "sensors" else "goal"
        d, bearing = self._get(obs, g)
        return d, bearing

    def reset(self, env_info: dict, obs) -> None:
        super().reset(env_info, obs)
        _, _, yaw = self._attitude(obs)
        d, bearing = self._goal(obs)
        self.psi_path = yaw + bearing  # at reset the odometry is exact: the line start -> goal
        self.pos = np.zeros(2)  # dead-reckoned position from the start (VO + IMU)
        self.goal = d * np.array([math.cos(self.psi_path), math.sin(self.psi_path)])
        self.ie = 0.0
        self.e = 0.0
        self.crab = 0.0
        self.crab_lim = 0.0  # grows while the slip allows (see steer)
        self.s_f = None
        self.alpha = 1.0 - math.exp(-self.dt / self.tau) if self.tau > 0 else 1.0
        self.d_prev = d

    def _new_segment(self, obs, yaw):
        # a new waypoint: the line from here (the previous waypoint) to it
        d, bearing = self._goal(obs)
        self.psi_path = yaw + bearing
        self.goal = self.pos + d * np.array([math.cos(self.psi_path), math.sin(self.psi_path)])
        self.ie = 0.0

    def steer(self, obs, base: np.ndarray) -> np.ndarray:
        """Add the left/right differential to the (6,) wheel command ``base`` in [-1, 1]."""
        self._need_bound()
        roll, pitch, yaw = self._attitude(obs)
        vx, vy, _ = self._velocity(obs)
        c, s = math.cos(yaw), math.sin(yaw)
        hx, hy = vx * math.cos(pitch), vy * math.cos(roll)
        self.pos = self.pos + self.dt * np.array([c * hx - s * hy, s * hx + c * hy])
        d, _ = self._goal(obs)
        # a new waypoint: the distance to "the" waypoint jumps up by more than motion can explain
        if d > self.d_prev + 0.5 + 2.0 * self.R * self.w_max * self.dt:
            self._new_segment(obs, yaw)
        self.d_prev = d
        u = np.array([math.cos(self.psi_path), math.sin(self.psi_path)])
        # signed cross-track error from the line through the goal along psi_path, left positive
        rel = self.pos - self.goal
        e = float(u[0] * rel[1] - u[1] * rel[0])
        self.e = e
        # the crab limit: climbing across a slope raises the longitudinal slip, so the limit
        # shrinks while the slip estimated from VO and the wheel rates exceeds slip_limit
        rates = self._get(obs, "wheel_rates") * self.w_max
        rim = self.R * float(np.mean(rates))
        if rim > 0.05 * self.R * self.w_max:
            s_hat = 1.0 - vx / rim
            self.s_f = s_hat if self.s_f is None else self.s_f + self.alpha * (s_hat - self.s_f)
            step = math.radians(self.crab_rate_deg)
            grow = float(np.clip(self.crab_gain * (self.slip_limit - self.s_f), -1.0, 1.0)) * step
            self.crab_lim = float(np.clip(self.crab_lim + grow, 0.0, math.radians(self.max_crab_deg)))
        v_ref = max(abs(vx), 0.3 * self.R * self.w_max)
        if self.k_i > 0:
            cap = self.crab_lim / self.k_i
            self.ie = float(np.clip(self.ie + e * self.dt, -cap, cap))
        crab = -math.atan(self.k_e * e / v_ref) - self.k_i * self.ie
        crab = float(np.clip(crab, -self.crab_lim, self.crab_lim))
        self.crab = crab
        yaw_rate = self.k_psi_used * _wrap(self.psi_path + crab - yaw)
        return _differential(base, yaw_rate, self.track, self.R, self.w_max, self.max_diff)

    def act(self, obs) -> np.ndarray:
        return self.steer(obs, np.ones(6)).astype(np.float32)


class RouteOracle(_Base):
    """Privileged route following: a shortest route over the terrain's map around the soils
    the task avoids, followed by pure pursuit on the true pose (see the module docstring)."""

    name = "route_oracle"
    obs_mode = "state"
    params = {
        "fraction": 1.0,  # wheel-rate command, fraction of the max
        "margin": None,  # m, clearance from an avoided soil (None: the rover's half width + 0.3 m)
        "max_slope_deg": 12.0,  # deg, steeper ground is off the route
        "cell": 0.1,  # m, planning grid
        "lookahead": 0.8,  # m, pure-pursuit look-ahead along the route
        "k_psi": None,  # 1/s, yaw rate per rad (None: HeadingKeeper.K_PSI of the env's model)
        "max_diff": 0.6,  # largest left/right differential, fraction of the command
        "min_speed": 0.25,  # the command slows to cos(heading error) of fraction, not below this
        "turn_in_place_deg": 60.0,  # deg, a larger heading error turns in place (sides opposed)
    }

    def bind(self, env) -> None:
        super().bind(env)
        self._core_ref = _core(env)
        model = self._core_ref.model
        self.k_psi_used = float(self.k_psi) if self.k_psi is not None else HeadingKeeper.K_PSI[model]

    def reset(self, env_info: dict, obs) -> None:
        super().reset(env_info, obs)
        core = self._core_ref
        ep = core.episode
        terrain = core.terrains[int(core.sim.terrain_index[0])]
        avoid = set(core.task.options.get("avoid_soils", ()))
        start = core.pose_time(0)[0][:2]
        wps = ep.waypoints[0][: int(ep.n_waypoints[0])]
        margin = self.margin
        if margin is None:  # the rover's half width (outer wheel edge) + 0.3 m for tracking
            margin = float(np.max(np.abs(self.hub_y))) + 0.5 * float(self.rover.wheel_width) + 0.3
        self.margin_used = margin
        self.legs, self.routed = plan_route(
            terrain, start, wps, avoid, margin, self.max_slope_deg, self.cell
        )  # one polyline per waypoint; routed[i]: leg i has a route with that clearance
        self.leg, self.k = 0, 0  # the leg followed (the env's waypoint index), the index on it

    def act(self, obs) -> np.ndarray:
        self._need_bound()
        core = self._core_ref
        pose = core.pose_time(0)[0]
        i = min(int(core.episode.waypoint[0]), len(self.legs) - 1)
        if i != self.leg:  # a waypoint reached: follow the next leg from its start
            self.leg, self.k = i, 0
        leg = self.legs[i]
        xy = pose[:2]
        # the closest route point from the last one on (monotone), then the look-ahead point
        d = np.hypot(leg[self.k :, 0] - xy[0], leg[self.k :, 1] - xy[1])
        dk = int(np.argmin(d[: max(1, int(4 * self.lookahead / self.cell))]))
        self.k += dk
        ahead = np.flatnonzero(d[dk:] >= self.lookahead)
        target = leg[self.k + ahead[0]] if ahead.size else leg[-1]
        err = _wrap(math.atan2(target[1] - xy[1], target[0] - xy[0]) - pose[2])
        if abs(err) > math.radians(self.turn_in_place_deg):  # turn in place towards the route
            out = np.full(6, 0.5 * abs(float(self.fraction)))
            out[list(LEFT if err > 0 else RIGHT)] *= -1.0
            return out.astype(np.float32)
        yaw_rate = self.k_psi_used * err
        # slower while the heading error is large: a tighter turn, no orbit around a waypoint
        speed = max(self.min_speed, math.cos(err)) * float(np.clip(self.fraction, -1.0, 1.0))
        base = np.full(6, speed)
        return _differential(base, yaw_rate, self.track, self.R, self.w_max, self.max_diff).astype(np.float32)


def plan_route(
    terrain, start, waypoints, avoid_soils, margin, max_slope_deg, cell
) -> tuple[list[np.ndarray], list[bool]]:
    """Shortest routes (one (M, 2) m polyline per waypoint: start -> waypoint 1 -> ...) over
    ``terrain`` on a ``cell`` [m] grid (8-connected, Dijkstra: ``scipy.sparse.csgraph``), off the
    nodes within ``margin`` [m] of a soil named in ``avoid_soils`` and steeper than
    ``max_slope_deg``, and whether each leg has such a route (a leg without one is the
    straight line: the rover then tries it)."""
    from scipy import ndimage, sparse
    from scipy.sparse.csgraph import dijkstra

    x0, x1, y0, y1 = terrain.extent
    xs = np.arange(x0, x1 + 1e-9, cell)
    ys = np.arange(y0, y1 + 1e-9, cell)
    X, Y = np.meshgrid(xs, ys)
    bad_labels = [k for k, s in enumerate(terrain.soils) if s.name in set(avoid_soils)]
    free = np.ones(X.shape, dtype=bool)
    if bad_labels:
        bad = np.isin(terrain.soil_label(X, Y), bad_labels)
        free &= ndimage.distance_transform_edt(~bad) * cell > margin
    gx, gy = terrain.gradient(X, Y)
    free &= np.degrees(np.arctan(np.hypot(gx, gy))) <= max_slope_deg
    ny, nx = X.shape
    idx = np.arange(nx * ny).reshape(ny, nx)
    rows, cols, w = [], [], []
    for dj, di in ((0, 1), (1, 0), (1, 1), (1, -1)):  # each undirected edge once (dj >= 0)
        j0, j1 = 0, ny - dj
        i0, i1 = (0, nx - di) if di >= 0 else (-di, nx)
        a = idx[j0:j1, i0:i1]
        b = idx[j0 + dj : j1 + dj, i0 + di : i1 + di]
        ok = free.ravel()[a.ravel()] & free.ravel()[b.ravel()]
        rows.append(a.ravel()[ok])
        cols.append(b.ravel()[ok])
        w.append(np.full(int(ok.sum()), cell * math.hypot(di, dj)))
    n = nx * ny
    graph = sparse.coo_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    graph = graph.tocsr()

    def node(p):
        i = int(np.clip(round((p[0] - x0) / cell), 0, nx - 1))
        j = int(np.clip(round((p[1] - y0) / cell), 0, ny - 1))
        return j * nx + i

    legs, routed, here = [], [], np.asarray(start, float)
    for wp in np.asarray(waypoints, float):
        s, t = node(here), node(wp)
        _, pred = dijkstra(graph, directed=False, indices=s, return_predecessors=True)
        routed.append(bool(free.ravel()[s] and free.ravel()[t] and (t == s or pred[t] >= 0)))
        if not routed[-1]:  # no route: straight
            legs.append(np.array([here, wp]))
        else:
            path = [t]
            while path[-1] != s:
                path.append(int(pred[path[-1]]))
            pts = np.array([(xs[k % nx], ys[k // nx]) for k in reversed(path)])
            legs.append(np.vstack([here, pts[1:-1], wp]) if len(pts) > 2 else np.array([here, wp]))
        here = wp
    return legs, routed


class Steered:
    """A wheel-rate controller (open_loop, slip_control, oracle) steered by :class:`HeadingKeeper`."""

    action_mode = "wheels"

    def __init__(self, base, steer: HeadingKeeper, name: str):
        self.base, self.steer, self.name = base, steer, name
        self.obs_mode = base.obs_mode
        if self.obs_mode not in steer.modes:
            raise ValueError(f"controller {name!r}: heading cannot run on obs_mode {self.obs_mode!r}")
        self.steer.obs_mode = self.obs_mode

    def bind(self, env) -> None:
        self.base.bind(env)
        self.steer.bind(env)

    def reset(self, env_info: dict, obs) -> None:
        self.base.reset(env_info, obs)
        self.steer.reset(env_info, obs)

    def act(self, obs) -> np.ndarray:
        return self.steer.steer(obs, self.base.wheel_command(obs)).astype(np.float32)

    def __repr__(self):
        return f"Steered({self.base!r}, {self.steer!r})"


class SB3Policy:
    """A saved Stable-Baselines3 model (deterministic actions), optionally with VecNormalize stats.

    Loaded without unpickling (:func:`rover_slip_env.serialization.load_sb3`); the statistics
    come from a pickle-free ``vecnormalize.npz`` (or ``<stem>_vecnormalize.npz``) beside the
    zip. A ``vecnormalize.pkl`` or a model whose zip holds entries that can only be unpickled
    is refused unless ``trust_pickle=True`` (``--trust-pickle``): unpickling runs code."""

    ALGOS = ("ppo", "sac", "a2c", "td3", "ddpg")

    def __init__(
        self,
        algo: str,
        path: str | Path,
        vecnormalize: str | Path | None = None,
        trust_pickle: bool = False,
    ):
        import stable_baselines3 as sb3

        from .serialization import (
            find_vecnormalize,
            load_pickled_vecnormalize,
            load_sb3,
            load_vecnormalize_stats,
        )

        algo = algo.lower()
        if algo not in self.ALGOS:
            raise ValueError(f"unknown SB3 algorithm {algo!r}; allowed: {list(self.ALGOS)}")
        p = Path(path)
        if not p.exists() and p.with_suffix(".zip").exists():
            p = p.with_suffix(".zip")
        if not p.exists() or p.is_dir():
            raise FileNotFoundError(f"controller {algo}:{path}: no such model file")
        self.path = p
        self.name = f"{algo}:{path}"
        self.trust_pickle = bool(trust_pickle)
        self.model = load_sb3(
            getattr(sb3, algo.upper()),
            p,
            trust_pickle=self.trust_pickle,
            policy_kwargs=_config_policy_kwargs(p),
            device="cpu",
        )
        self.vecnormalize_path = None
        self.obs_rms = None
        if vecnormalize:
            npz, pkl = (
                (Path(vecnormalize), None)
                if str(vecnormalize).endswith(".npz")
                else (None, Path(vecnormalize))
            )
        else:
            npz, pkl = find_vecnormalize(p)
        if npz is not None:
            self.obs_rms = load_vecnormalize_stats(npz)
            self.vecnormalize_path = npz
        elif pkl is not None:
            self.obs_rms = load_pickled_vecnormalize(pkl, self.trust_pickle)
            self.vecnormalize_path = pkl
        from gymnasium import spaces

        from .envs.observations import layout

        osp, asp = self.model.observation_space, self.model.action_space
        # the sensors layouts by size: (axle torques: -v1, VO goal estimate) -> 15, 21, 17, 23
        sensors = {
            (len(layout("sensors", torques=t, vo_goal=v)),): v for t in (False, True) for v in (False, True)
        }
        #: env keywords the model's observation needs beyond obs_mode / action_mode (the
        #: evaluation harness builds its env with them)
        self.env_kwargs: dict[str, Any] = {}
        if isinstance(osp, spaces.Dict):
            self.obs_mode = "dict"
        elif osp.shape in sensors:
            self.obs_mode = "sensors"  # 15 values; 21 on -v1 (+ axle torques); +2 with the VO goal
            if sensors[osp.shape]:
                self.env_kwargs = {"vo_goal_estimate": True}
        elif osp.shape == (len(layout("state")),):
            self.obs_mode = "state"
        else:
            raise ValueError(f"controller {self.name}: observation space {osp} matches no RoverSlip obs_mode")
        if asp.shape == (6,):
            self.action_mode = "wheels"
        elif asp.shape == (2,):
            self.action_mode = "skid"
        else:
            raise ValueError(f"controller {self.name}: action space {asp} matches no RoverSlip action_mode")

    def bind(self, env) -> None:
        core = _core(env)
        if core.obs_mode != self.obs_mode or core.action_mode != self.action_mode:
            raise ValueError(
                f"controller {self.name}: needs obs_mode={self.obs_mode!r}, "
                f"action_mode={self.action_mode!r}; "
                f"the env has {core.obs_mode!r}, {core.action_mode!r}"
            )
        n_model, n_env = self.model.observation_space.shape, getattr(env, "observation_space", None)
        n_env = getattr(n_env, "shape", n_model)
        if self.obs_mode == "sensors" and n_env != n_model:
            raise ValueError(
                f"controller {self.name}: the model reads {n_model[0]} sensor values, the env gives "
                f"{n_env[0]} (the coupled model's sensors add the 6 axle torques: a policy trained on "
                "-v1 needs a -v1 env or model='coupled', one trained on -v0 an EDRES env; "
                "vo_goal_estimate=True adds 2)"
            )

    def reset(self, env_info: dict, obs) -> None:
        pass

    def act(self, obs) -> np.ndarray:
        if self.obs_rms is not None:
            obs = self.obs_rms.normalize_obs(obs)
        a, _ = self.model.predict(obs, deterministic=True)
        a = np.asarray(a, dtype=np.float32).reshape(self.model.action_space.shape)
        return np.clip(a, -1.0, 1.0)

    def __repr__(self):
        vn = str(self.vecnormalize_path) if self.vecnormalize_path else None
        return f"SB3Policy({self.name!r}, vecnormalize={vn})"


#: name -> class of the reference controllers (``heading`` also composes: ``X+heading``)
CONTROLLERS: dict[str, type] = {
    "open_loop": OpenLoop,
    "slip_control": SlipControl,
    "oracle": OracleSlipControl,
    "heading": HeadingKeeper,
    "route_oracle": RouteOracle,
}
_BASES = ("open_loop", "slip_control", "oracle")

_TOKEN = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(.*)\])?$")


def _value(s: str, where: str):
    t = s.strip()
    low = t.lower()
    if low in ("true", "false"):
        return low == "true"
    if low in ("none", "null"):
        return None
    try:
        return int(t)
    except ValueError:
        pass
    try:
        v = float(t)
    except ValueError:
        raise ValueError(f"{where}: value {s!r} is not a number or true/false/none") from None
    if not math.isfinite(v):
        raise ValueError(f"{where}: value {s!r} must be finite")
    return v


def parse_spec(spec: str) -> list[tuple[str, dict[str, Any]]]:
    """``"a[k=1]+b"`` -> ``[("a", {"k": 1}), ("b", {})]`` (SB3 specs are not parsed here)."""
    parts = []
    for tok in spec.split("+"):
        m = _TOKEN.match(tok.strip())
        if not m:
            raise ValueError(
                f"controller spec {spec!r}: cannot parse {tok!r} (expected name or name[key=value;...])"
            )
        name, body = m.group(1), m.group(2)
        params: dict[str, Any] = {}
        if body:
            for kv in body.split(";"):
                if not kv.strip():
                    continue
                if "=" not in kv:
                    raise ValueError(f"controller spec {spec!r}: parameter {kv!r} must be key=value")
                k, v = kv.split("=", 1)
                params[k.strip()] = _value(v, f"controller spec {spec!r}, parameter {k.strip()!r}")
        parts.append((name, params))
    return parts


def split_specs(text: str | list[str]) -> list[str]:
    """Split comma-separated controller specs (commas inside ``[...]`` do not split); lists
    of such strings are flattened."""
    items = [text] if isinstance(text, str) else list(text)
    out: list[str] = []
    for t in items:
        depth, cur = 0, ""
        for ch in t:
            if ch == "[":
                depth += 1
            elif ch == "]":
                depth -= 1
            if ch == "," and depth == 0:
                out.append(cur.strip())
                cur = ""
            else:
                cur += ch
        out.append(cur.strip())
    return [s for s in out if s]


def _config_policy_kwargs(model: Path) -> dict[str, Any] | None:
    """``policy_kwargs`` from the ``config.yml`` of train/train.py beside a model (names only:
    activation and optimizer classes looked up in a whitelist), for a zip whose own
    policy_kwargs are pickled. None if there is no such config."""
    cfg_path = Path(model).parent / "config.yml"
    if not cfg_path.exists():
        return None
    import yaml

    try:
        with open(cfg_path, encoding="utf-8") as fh:
            cfg = yaml.safe_load(fh) or {}
    except (yaml.YAMLError, OSError, UnicodeDecodeError):
        return None
    pk = ((cfg.get("hyperparams") or {}) if isinstance(cfg, dict) else {}).get("policy_kwargs")
    if not isinstance(pk, dict):
        return None
    import torch as th

    acts = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU", "gelu": "GELU",
            "silu": "SiLU", "selu": "SELU"}  # fmt: skip
    opts = {"adam": "Adam", "adamw": "AdamW", "rmsprop": "RMSprop", "sgd": "SGD"}
    out = dict(pk)
    if "activation_fn" in out:
        if out["activation_fn"] not in acts:
            return None
        out["activation_fn"] = getattr(th.nn, acts[out["activation_fn"]])
    if "optimizer_class" in out:
        if out["optimizer_class"] not in opts:
            return None
        out["optimizer_class"] = getattr(th.optim, opts[out["optimizer_class"]])
    return out


#: SB3 policies built in this process, by (algo, path, trust_pickle, file stamps): a worker
#: that runs many episodes of one model loads it once
_POLICY_CACHE: dict[tuple, SB3Policy] = {}


def _cached_policy(algo: str, path: str, trust_pickle: bool) -> SB3Policy:
    p = Path(path)
    try:
        stamp = (p.stat().st_mtime_ns, p.stat().st_size)
    except OSError:
        stamp = None
    key = (algo.lower(), str(path), bool(trust_pickle), stamp)
    pol = _POLICY_CACHE.get(key)
    if pol is None:
        pol = SB3Policy(algo, path, trust_pickle=trust_pickle)
        if len(_POLICY_CACHE) >= 8:
            _POLICY_CACHE.pop(next(iter(_POLICY_CACHE)))
        _POLICY_CACHE[key] = pol
    return pol


def make_controller(spec: str, env=None, trust_pickle: bool = False, cache: bool = False):
    """Build the controller named by ``spec`` (see the module docstring); bind it to ``env``
    if given. Unknown names raise ``ValueError`` listing the available ones. ``trust_pickle``
    allows pickled files of an SB3 model (runs code from them); ``cache`` reuses an SB3 model
    already loaded in this process (SB3 policies hold no per-episode state)."""
    spec = spec.strip()
    head, sep, rest = spec.partition(":")
    if sep and head.lower() in SB3Policy.ALGOS:
        ctrl: Any = (
            _cached_policy(head, rest, trust_pickle)
            if cache
            else SB3Policy(head, rest, trust_pickle=trust_pickle)
        )
    else:
        parts = parse_spec(spec)
        for name, _ in parts:
            if name not in CONTROLLERS:
                avail = ", ".join(list(CONTROLLERS) + [f"{a}:PATH.zip" for a in ("ppo", "sac")])
                raise ValueError(f"unknown controller {name!r} in {spec!r}; available: {avail}")
        names = [n for n, _ in parts]
        if len(parts) == 1:
            name, params = parts[0]
            ctrl = CONTROLLERS[name](**params)
        elif len(parts) == 2 and names[1] == "heading" and names[0] in _BASES:
            base = CONTROLLERS[names[0]](**parts[0][1])
            ctrl = Steered(base, HeadingKeeper(**parts[1][1]), spec)
        else:
            raise ValueError(
                f"controller spec {spec!r}: only X+heading composes (X in {list(_BASES)}), got {names}"
            )
        if len(parts) == 1 and names[0] == "heading":
            ctrl = Steered(OpenLoop(), ctrl, spec)
        ctrl.name = spec
    if env is not None:
        ctrl.bind(env)
    return ctrl
