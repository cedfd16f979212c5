"""Issue 18: the version layers of configs/envs/, the -v1 reward with 0.1.0's loopholes closed
(penalties per metre of wheel travel, immobilisation judged on motion), ``reward_threshold``
and the difficulty levels.

The -v0 ids are the released 0.1.0 behaviour: their defaults are checked against the two base
files read here, and the loopholes are shown still open under them; the -v1 ids (unreleased)
take the fixed reward, and the loopholes are shown closed there.
"""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import scipy.optimize
import tomllib

import rover_slip_env  # noqa: F401  (registers the ids)
from rover_slip_env.controllers import make_controller
from rover_slip_env.envs import (
    ENV_TASKS,
    ENV_VERSIONS,
    TASKS,
    EnvConfig,
    RoverSlipEnv,
    reward_threshold,
    task_levels,
)
from rover_slip_env.envs import rewards as rw
from rover_slip_env.envs.config import ConfigError, load_env_config, merge
from rover_slip_env.envs.tasks import make_task
from rover_slip_env.physics.motion import immobilised_row, mean_hub_speed, not_moving_row

ENVS = Path(__file__).resolve().parents[1] / "configs" / "envs"


def _toml(stem: str) -> dict:
    p = ENVS / f"{stem}.toml"
    return tomllib.loads(p.read_text()) if p.is_file() else {}


# --- version layers -------------------------------------------------------------------------
def test_v0_is_the_base_files_and_v1_is_its_layer_over_them():
    for env_id, task in ENV_TASKS.items():
        v = ENV_VERSIONS[env_id]
        kw = gym.spec(env_id).kwargs
        base = merge(_toml("common"), _toml(task))
        layer = merge(_toml(f"{v}/common"), _toml(f"{v}/{task}")) if v != "v0" else {}
        want = merge(base, layer)
        want["env"].pop("max_episode_steps")
        for k, val in want["env"].items():
            assert kw[k] == val, (env_id, k)
        for k, val in want["reward"].items():
            assert kw["reward_weights"][k] == val, (env_id, k)
        assert kw["version"] == v and kw["difficulty"] is None
        assert EnvConfig.resolve(**kw) == EnvConfig.resolve(task, v)
    # -v0: the 0.1.0 rules; -v1: the fixed ones
    assert gym.spec("RoverSlip/SlopeClimb-v0").kwargs["penalty_basis"] == "time"
    assert gym.spec("RoverSlip/SlopeClimb-v0").kwargs["immobilised_rule"] == "command"
    assert gym.spec("RoverSlip/SlopeClimb-v1").kwargs["penalty_basis"] == "travel"
    assert gym.spec("RoverSlip/SlopeClimb-v1").kwargs["immobilised_rule"] == "motion"
    # a keyword still overrides a version's default; an unknown version is refused
    c = EnvConfig.resolve("flat_traction", "v1", penalty_basis="time", model="edres")
    assert (c.penalty_basis, c.model, c.immobilised_rule) == ("time", "edres", "motion")
    with pytest.raises(ConfigError, match=r"version = 'v7'.*\['v0', 'v1'\]"):
        EnvConfig.resolve("flat_traction", "v7")
    with pytest.raises(ConfigError, match=r"penalty_basis = 'per_second'.*\['time', 'travel'\]"):
        EnvConfig.resolve("flat_traction", penalty_basis="per_second")


# --- the compiled rules ---------------------------------------------------------------------
def test_penalty_exposure_and_motion_rule_against_numpy(rng):
    for _ in range(30):
        om = rng.uniform(-3.5, 3.5, 6)
        for f in (rw.penalty_exposure_row, rw.penalty_exposure_row.py_func):
            assert f(0, 0.5, 0.1, om) == 0.5
            assert math.isclose(f(1, 0.5, 0.1, om), 0.1 * np.mean(np.abs(om)) * 0.5, rel_tol=1e-13)
        twist, lever = rng.normal(size=6) * 0.05, rng.normal(size=(6, 3)) * 0.4
        hub = float(mean_hub_speed(twist[None], lever[None])[0])
        for frac in (0.05, 0.5, 5.0):
            assert not_moving_row(twist, lever, 0.1, 3.5, frac) == (hub < frac * 0.35)
            # at full command the 0.1.0 rule gives the same answer
            assert immobilised_row(twist, lever, np.full(6, 3.5), 0.1, 3.5, frac, 0.1) == (hub < frac * 0.35)


# --- the loopholes: open under -v0's rules, closed under -v1's ----------------------------------
def _stand_still(env_id, n, **kw):
    env = gym.make(env_id, **kw)
    env.reset(seed=3)
    for k in range(1, n + 1):
        _, r, term, trunc, info = env.step(np.zeros(6, np.float32))
        if term or trunc:
            return k, info
    return n, info


def test_standing_still_dodges_blocked_under_v0_but_not_under_v1():
    """A rover commanding nothing never "commands motion", so the 0.1.0 rule never blocks it
    (the episode runs to its time limit at no cost); the motion rule blocks it after
    immobilised_time (5 s = 10 steps of 0.5 s) on the -v1 id and on -v0 with the rule."""
    k, info = _stand_still("RoverSlip/FlatTraction-v0", 14)
    assert k == 14 and not info["blocked"] and info["stall_time"] == 0.0
    for env_id, kw in (
        ("RoverSlip/FlatTraction-v1", {}),
        ("RoverSlip/FlatTraction-v0", {"immobilised_rule": "motion"}),
    ):
        k, info = _stand_still(env_id, 14, **kw)
        assert k == 10 and info["blocked"] and info["termination"] == "blocked", env_id
        assert info["reward_terms"]["terminal"] == -10.0


def _at_the_step(**kw):
    """ObstacleCrossing's blocking 0.06 m step: full wheel rate until the rover stalls at the
    step, then 0.09 of the max rate (under 0.1.0's immobilised_min_command)."""
    env = gym.make("RoverSlip/ObstacleCrossing-v0", **kw)
    env.reset(seed=0)
    a = np.ones(6, np.float32)
    stalled_at = None
    for k in range(1, 80):
        _, _, term, trunc, info = env.step(a)
        if stalled_at is None and info["stall_time"] > 0:
            stalled_at, a = k, np.full(6, 0.09, np.float32)
        if term or trunc:
            break
    return stalled_at, k, info


def test_a_small_command_at_a_blocking_step_dodges_blocked_under_v0_only():
    s0, k0, i0 = _at_the_step()
    assert s0 is not None and 3.4 < i0["pose"][0] < 4.0  # stalled in front of the step edge at 4 m
    assert not i0["blocked"] and k0 == 79 and i0["stall_time"] == 0.0  # 0.1.0: never blocked
    s1, k1, i1 = _at_the_step(immobilised_rule="motion")
    assert s1 == s0 and i1["blocked"] and k1 <= s1 + 10  # blocked 5 s after the stall began


def test_travel_basis_charges_slip_per_metre_of_wheel_travel_not_per_second():
    env = RoverSlipEnv("flat_traction", penalty_basis="travel")
    env0 = RoverSlipEnv("flat_traction")
    R, w_max, dt = env.core.R, env.core.w_max, env.core.dt
    for e in (env, env0):
        e.reset(seed=5)
    w = env.config.reward_weights
    for frac in (1.0, 0.5, 0.0, 0.0):
        a = np.full(6, frac, np.float32)
        _, _, _, _, info = env.step(a)
        _, _, _, _, info0 = env0.step(a)
        travel = R * frac * w_max * dt
        assert math.isclose(info["reward_terms"]["slip"], -w.slip * info["mean_slip"] * travel, abs_tol=1e-15)
        assert math.isclose(info0["reward_terms"]["slip"], -w.slip * info0["mean_slip"] * dt, abs_tol=1e-15)
        z = info["reward_terms"]["sinkage"]
        assert (z == 0.0) if frac == 0.0 else (z < 0.0)
    # standing still: -v0 still charges the last slip every second (the time penalty), -v1 not
    assert info0["reward_terms"]["sinkage"] < 0 and info["reward_terms"]["sinkage"] == 0.0


# --- reward_threshold -------------------------------------------------------------------------
def test_progress_bound_against_independent_draws(rng):
    """The bound is the largest progress without success; here the progress of the goal draws
    computed independently (start-goal distance minus r; Traverse: the legs) never exceeds it
    and the extreme draw reaches it."""
    r = 0.3
    flat = load_env_config("flat_traction")["task"]
    assert math.isclose(TASKS["flat_traction"].progress_bound(flat, r), math.hypot(10.0, 0.5) - r)
    assert math.isclose(
        TASKS["slope_climb"].progress_bound(load_env_config("slope_climb")["task"], r), 6.0 - r
    )
    cross = load_env_config("cross_slope")["task"]
    task = make_task("cross_slope", cross)
    x1 = task.terrains[0].extent[1]
    # the along-track advance to the map's far edge, beside the goal disc (path progress)
    assert math.isclose(TASKS["cross_slope"].progress_bound(cross, r), x1 - cross["start"][0])
    trav = load_env_config("traverse")
    opts, rr = trav["task"], trav["env"]["goal_radius"]
    bound = TASKS["traverse"].progress_bound(opts, rr)
    boxes = [(xa, xb, ya, yb) for (xa, xb), (ya, yb) in opts["waypoints"]]
    lo = np.array([v for b in boxes for v in (b[0], b[2])])
    hi = np.array([v for b in boxes for v in (b[1], b[3])])

    def neg_path(z):
        pts = np.vstack([opts["start"], z.reshape(-1, 2)])
        return -float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))

    found = []
    for _ in range(30):  # the longest path found by local optimisation from random draws
        z0 = rng.uniform(lo, hi)
        assert -neg_path(z0) + (len(boxes) - 2) * rr <= bound + 1e-9
        res = scipy.optimize.minimize(neg_path, z0, bounds=list(zip(lo, hi, strict=True)), method="L-BFGS-B")
        found.append(-res.fun + (len(boxes) - 2) * rr)
    assert max(found) <= bound + 1e-9 and math.isclose(max(found), bound, rel_tol=1e-9)


def _episode(env_id, ctrl_spec, seed, **kw):
    ctrl = make_controller(ctrl_spec)
    env = gym.make(env_id, obs_mode=ctrl.obs_mode, action_mode=ctrl.action_mode, **kw)
    ctrl.bind(env)
    obs, info = env.reset(seed=seed)
    ctrl.reset(info, obs)
    ret = 0.0
    while True:
        obs, r, term, trunc, info = env.step(ctrl.act(obs))
        ret += r
        if term or trunc:
            return ret, info


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_reward_threshold_separates_success_from_failure(version):
    """The heading controller's successful FlatTraction episode returns more than the id's
    reward_threshold; its blocked ObstacleCrossing episode (the 0.06 m step, difficulty
    "blocking": the -v0 default; -v1 defaults to the crossable steps) less, and on -v1 its
    crossing of the default steps more. The FlatTraction episode starts straight at the goal (a
    draw of the id's ranges)."""
    flat, obst = f"RoverSlip/FlatTraction-{version}", f"RoverSlip/ObstacleCrossing-{version}"
    assert gym.spec(flat).reward_threshold == reward_threshold("flat_traction", version)
    straight = {"start_yaw_deg": [0.0, 0.0], "goal_lateral": [0.0, 0.0]}
    ret, info = _episode(flat, "heading", seed=2, task_options=straight)
    assert info["is_success"] and ret > gym.spec(flat).reward_threshold
    ret, info = _episode(obst, "heading", seed=2, difficulty="blocking")
    assert not info["is_success"] and ret < gym.spec(obst).reward_threshold
    if version == "v1":
        ret, info = _episode(obst, "heading", seed=2)  # the -v1 default: a crossable step
        assert info["is_success"] and ret > gym.spec(obst).reward_threshold


# --- difficulty levels ------------------------------------------------------------------------
def test_difficulty_levels_merge_over_the_task_table_and_keep_the_default():
    for task in TASKS:
        base = EnvConfig.resolve(task)
        assert base.difficulty is None and base.task_options.to_dict() == load_env_config(task)["task"]
        for level, opts in task_levels(task).items():
            c = EnvConfig.resolve(task, difficulty=level)
            for k, v in opts.items():
                assert c.task_options[k] == tuple(v), (task, level, k)
            assert EnvConfig.resolve(**c.to_dict()) == c
    assert set(task_levels("slope_climb")) == {"easy", "hard"}
    assert set(task_levels("soil_randomized")) == {"train", "held_out"}
    tr, ho = (set(task_levels("soil_randomized")[k]["soils"]) for k in ("train", "held_out"))
    assert not tr & ho and tr | ho == set(load_env_config("soil_randomized")["task"]["soils"])
    # through gymnasium: the spec's (default) task_options do not hide the level; a user's do
    env = gym.make("RoverSlip/SlopeClimb-v0", difficulty="hard")
    assert env.unwrapped.config.task_options["angles_deg"] == (5.0, 6.0, 7.0)
    assert [t.name for t in env.unwrapped.core.terrains] == ["slope_5deg", "slope_6deg", "slope_7deg"]
    assert gym.make(env.spec).unwrapped.config == env.unwrapped.config
    env = gym.make("RoverSlip/SlopeClimb-v0", difficulty="hard", task_options={"angles_deg": [6.5]})
    assert env.unwrapped.config.task_options["angles_deg"] == (6.5,)
    with pytest.raises(ConfigError, match=r"difficulty = 'extreme' is not a level.*\['easy', 'hard'\]"):
        gym.make("RoverSlip/SlopeClimb-v0", difficulty="extreme")
    with pytest.raises(ConfigError, match=r"not a level of task 'flat_traction'; allowed: \[\]"):
        EnvConfig.resolve("flat_traction", difficulty="easy")


# --- the visual-odometry goal estimate (sensors mode) ------------------------------------------
def test_vo_goal_estimate_is_the_heading_controllers_dead_reckoning_and_ignores_slip():
    """``vo_goal_estimate=True`` appends the goal seen from the VO + IMU dead reckoning; it is
    what the heading controller integrates from the same observations (its own position and
    goal, to float32 rounding), and at a blocking step where the wheels spin at slip ~1 it
    stays near the truth while the wheel odometry runs away."""
    env = gym.make("RoverSlip/ObstacleCrossing-v0", obs_mode="sensors", vo_goal_estimate=True)
    core = env.unwrapped.core
    g = core.obs_groups
    assert env.observation_space.shape == (17,) and g["vo_goal"] == slice(15, 17)
    ctrl = make_controller("heading")
    ctrl.bind(env)
    obs, info = env.reset(seed=4)
    ctrl.reset(info, obs)
    np.testing.assert_allclose(obs[g["vo_goal"]], obs[g["wheel_odometry"]], rtol=0, atol=0)
    assert math.isclose(obs[15], info["distance_to_goal"], rel_tol=1e-6)
    # the controller also integrates the reset's VO reading (noise at rest) over one dt; the
    # env does not (no motion before the first step): that one term is taken out
    roll, pitch, s, c = (float(x) for x in obs[g["imu"]])
    vx, vy, _ = (float(x) for x in obs[g["visual_odometry"]])
    hx, hy = vx * math.cos(pitch), vy * math.cos(roll)
    first = core.dt * np.array([c * hx - s * hy, s * hx + c * hy])
    for _ in range(60):
        a = ctrl.act(obs)  # integrates this observation's VO reading into its position
        # the controller's dead-reckoned goal vector (start frame) against the env's estimate
        rel = ctrl.steer.goal - (ctrl.steer.pos - first)
        assert abs(obs[15] - np.hypot(*rel)) < 1e-4
        obs, _, term, trunc, info = env.step(a)
        if term or trunc:
            break
    assert info["blocked"] and info["mean_slip"] > 0.6  # spun at the 0.06 m step
    true_d, odo_d, vo_d = info["distance_to_goal"], obs[g["wheel_odometry"]][0], obs[15]
    assert odo_d < true_d - 0.5 and abs(vo_d - true_d) < 0.1, (true_d, odo_d, vo_d)
    # the coupled model's sensors: after the wheel torques
    v1 = gym.make("RoverSlip/FlatTraction-v1", obs_mode="sensors", vo_goal_estimate=True)
    assert v1.observation_space.shape == (23,) and v1.unwrapped.core.obs_groups["vo_goal"] == slice(21, 23)
    o1, i1 = v1.reset(seed=1)
    assert math.isclose(o1[21], i1["distance_to_goal"], rel_tol=1e-6) and v1.observation_space.contains(o1)
    with pytest.raises(ConfigError, match=r"vo_goal_estimate = True needs obs_mode = 'sensors'"):
        RoverSlipEnv("flat_traction", vo_goal_estimate=True)
    assert gym.spec("RoverSlip/FlatTraction-v0").kwargs["vo_goal_estimate"] is False  # 0.1.0 layout


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_the_blocking_step_is_crossed_from_an_oblique_approach(version):
    """The 0.06 m step (0.6 R) blocks IARES head-on at full rate on both models; from a 15 deg
    start heading the front wheels climb one after the other and the rover gets all six wheels
    over (docs/envs.md, "Difficulty levels": a PPO policy found this)."""

    def drive(yaw_deg):
        env = gym.make(
            f"RoverSlip/ObstacleCrossing-{version}", difficulty="blocking",
            task_options={"start_yaw_deg": [yaw_deg, yaw_deg]},
        )  # fmt: skip
        env.reset(seed=0)
        for _ in range(120):
            *_, term, trunc, info = env.step(np.ones(6, np.float32))
            if term or trunc:
                break
        hubs = env.unwrapped.core.episode.placement.hubs[0]
        return info, hubs

    info, hubs = drive(0.0)
    assert info["blocked"] and np.all(hubs[:, 0] < 4.0)  # stopped before the edge at x = 4 m
    info, hubs = drive(15.0)
    assert not info["blocked"] and np.all(hubs[:, 0] > 4.2) and np.all(hubs[:, 2] > 0.15)  # all on top
