"""Gymnasium environments (issue 4): API checks, determinism, rewards, termination, errors."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from _helpers import deep_equal

import rover_slip_env
from rover_slip_env.envs import ENV_IDS, OutsideModelWarning, RoverSlipEnv, observation_table, randomize_soil
from rover_slip_env.envs.config import REWARD_TERMS, load_env_config
from rover_slip_env.envs.observations import layout
from rover_slip_env.physics import SoilError, load_soil

FORWARD = np.ones(6, dtype=np.float32)


def _run(env, actions, seed):
    out = [env.reset(seed=seed)]
    for a in actions:
        o, r, te, tr, info = env.step(a)
        out.append((o, r, te, tr, info))
        if te or tr:
            out.append(env.reset())
    return out


# --- registration -------------------------------------------------------------------------


def test_ids_registered_idempotently():
    assert rover_slip_env.ENV_IDS == ENV_IDS
    assert len(ENV_IDS) == 12  # six tasks, each as -v0 (EDRES) and -v1 (coupled model)
    rover_slip_env.envs.register_envs()  # twice: no error, no duplicate warning
    for env_id in ENV_IDS:
        spec = gym.spec(env_id)
        assert env_id.startswith("RoverSlip/") and env_id[-3:] in ("-v0", "-v1")
        assert spec.kwargs["model"] == {"-v0": "edres", "-v1": "coupled"}[env_id[-3:]]
        assert spec.max_episode_steps is not None and spec.max_episode_steps > 0
        assert spec.vector_entry_point is not None


# --- API checkers -------------------------------------------------------------------------

# the coupled-model (-v1) ids cost ~10x an EDRES step: one of them in the default run, the
# others in the slow run
V1_DEFAULT = "RoverSlip/FlatTraction-v1"
CHECK_IDS = [
    i if i.endswith("-v0") or i == V1_DEFAULT else pytest.param(i, marks=pytest.mark.slow) for i in ENV_IDS
]
V0_CHECK_SLOW_V1 = [i if i.endswith("-v0") else pytest.param(i, marks=pytest.mark.slow) for i in ENV_IDS]


@pytest.mark.parametrize("env_id", CHECK_IDS)
def test_gymnasium_check_env(env_id):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # the one warning a user's CI lets through by name: random actions can take a -v1
        # wheel outside the model (docs/reliability.md); every other warning fails the check
        warnings.simplefilter("ignore", OutsideModelWarning)
        check_env(env.unwrapped)  # render check included (env has a spec)
    env.close()


@pytest.mark.parametrize("env_id", V0_CHECK_SLOW_V1)
def test_sb3_check_env(env_id):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("ignore", OutsideModelWarning)  # as above
        check_env(env, warn=True)
    env.close()


@pytest.mark.parametrize("kw", [{"obs_mode": "sensors"}, {"obs_mode": "dict"}, {"action_mode": "skid"}])
def test_check_env_modes(kw):
    from gymnasium.utils.env_checker import check_env

    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make("RoverSlip/FlatTraction-v0", **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check(env, warn=True)


# --- random steps: obs in space, finite (single env; the 10,000-step run uses the vector env)


@pytest.mark.parametrize("env_id", CHECK_IDS)
# random actions on the coupled model can brake a wheel past the dig-in law's cap (flagged in
# info["wheel_invalid"] with a warning): this test's subject is the observation bounds
@pytest.mark.filterwarnings("ignore::rover_slip_env.envs.OutsideModelWarning")
def test_random_steps_single(env_id):
    env = gym.make(env_id, max_episode_steps=30)
    env.action_space.seed(3)
    obs, info = env.reset(seed=3)
    for _ in range(60):
        assert env.observation_space.contains(obs) and np.all(np.isfinite(obs))
        obs, r, te, tr, info = env.step(env.action_space.sample())
        assert isinstance(r, float) and np.isfinite(r)
        assert type(te) is bool and type(tr) is bool
        assert not info["obs_clipped"]
        if te or tr:
            obs, info = env.reset()


# --- determinism --------------------------------------------------------------------------


@pytest.mark.parametrize("obs_mode", ["state", "sensors"])
@pytest.mark.parametrize("env_id", ["RoverSlip/SoilRandomized-v0", "RoverSlip/ObstacleCrossing-v0"])
def test_same_seed_same_actions_identical(env_id, obs_mode):
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (40, 6)).astype(np.float32)
    actions[:25] = 1.0  # drive into the step: terminates (blocked) and resets mid-run
    a = _run(gym.make(env_id, obs_mode=obs_mode, max_episode_steps=30), actions, seed=7)
    b = _run(gym.make(env_id, obs_mode=obs_mode, max_episode_steps=30), actions, seed=7)
    assert len(a) == len(b) and len(a) > len(actions) + 1  # at least one reset inside
    for x, y in zip(a, b, strict=True):
        assert deep_equal(list(x), list(y))


def test_reset_seed_then_reset_reproducible():
    env = gym.make("RoverSlip/SoilRandomized-v0", obs_mode="sensors")
    o1, i1 = env.reset(seed=11)
    o2, i2 = env.reset()
    o3, i3 = env.reset(seed=11)
    o4, i4 = env.reset()
    assert deep_equal(o1, o3) and deep_equal(i1, i3)
    assert deep_equal(o2, o4) and deep_equal(i2, i4)
    assert not deep_equal(i1["soil"], i2["soil"]) or not deep_equal(o1, o2)


def test_observations_fresh_float32():
    env = gym.make("RoverSlip/FlatTraction-v0")
    o1, _ = env.reset(seed=0)
    o2, *_ = env.step(FORWARD)
    o3, *_ = env.step(FORWARD)
    assert o1.dtype == o2.dtype == np.float32
    assert not np.shares_memory(o2, o3)


# --- rewards, termination -----------------------------------------------------------------


@pytest.mark.parametrize("env_id", CHECK_IDS)
# random actions can brake a -v1 wheel past the dig-in cap (flagged and warned); not the subject
@pytest.mark.filterwarnings("ignore::rover_slip_env.envs.OutsideModelWarning")
def test_reward_is_sum_of_weighted_terms(env_id):
    weights = {"progress": 2.0, "energy": 0.3, "slip": 0.7, "sinkage": 0.11, "terminal": 5.0}
    env = gym.make(env_id, reward_weights=weights)
    env.action_space.seed(1)  # (it was unseeded: CI drew actions that this machine never had)
    env.reset(seed=1)
    core = env.unwrapped.core
    assert core.weights == weights
    for k in range(8):
        a = FORWARD if k < 4 else env.action_space.sample()
        _, r, te, tr, info = env.step(a)
        terms = info["reward_terms"]
        assert tuple(terms) == REWARD_TERMS
        assert r == pytest.approx(sum(terms.values()), rel=1e-12, abs=1e-15)
        assert terms["progress"] == pytest.approx(2.0 * info["progress"])
        assert terms["energy"] == pytest.approx(-0.3 * info["energy"] / (core.rover.mass * info["g"]))


def test_blocked_rover_terminates():
    env = gym.make("RoverSlip/ObstacleCrossing-v0")
    env.reset(seed=0)
    for _ in range(100):
        _, r, te, tr, info = env.step(FORWARD)
        if te or tr:
            break
    assert te and not tr
    assert info["blocked"] is True and info["is_success"] is False
    assert info["reward_terms"]["terminal"] == -env.unwrapped.core.weights["terminal"]
    assert info["pose"][0] < 4.0  # stopped before the step edge (x = 4 m)
    assert info["mean_slip"] > 0.95


def test_firm_soil_crosses_the_step():
    env = gym.make("RoverSlip/ObstacleCrossing-v0", soil="marssim_sand")
    env.reset(seed=0)
    for _ in range(200):
        _, _, te, tr, info = env.step(FORWARD)
        if te or tr:
            break
    assert info["is_success"] and not info["blocked"] and info["pose"][0] > 7.5


def test_time_limit_is_truncation_only():
    env = gym.make("RoverSlip/FlatTraction-v0", max_episode_steps=5)
    env.reset(seed=0)
    zero = np.zeros(6, dtype=np.float32)  # standing still: never blocked (no motion commanded)
    for _ in range(5):
        _, _, te, tr, info = env.step(zero)
    assert tr and not te and not info["blocked"]
    u = RoverSlipEnv("flat_traction", max_episode_steps=3)
    u.reset(seed=0)
    res = [u.step(zero) for _ in range(3)]
    assert [x[3] for x in res] == [False, False, True] and not any(x[2] for x in res)


def test_goal_reached_is_success():
    env = gym.make(
        "RoverSlip/FlatTraction-v0",
        task_options={"goal_distance": [1.0, 1.0], "goal_lateral": [0, 0], "start_yaw_deg": [0, 0]},
    )
    env.reset(seed=0)
    for _ in range(40):
        _, _, te, tr, info = env.step(FORWARD)
        if te:
            break
    assert te and info["is_success"] and info["reward_terms"]["terminal"] > 0


def test_leaving_the_map_terminates():
    env = gym.make("RoverSlip/FlatTraction-v0", task_options={"start_yaw_deg": [180, 180]})
    env.reset(seed=0)
    for _ in range(40):
        _, _, te, tr, info = env.step(FORWARD)
        if te:
            break
    assert te and info["out_of_map"] and not info["is_success"]


# --- errors -------------------------------------------------------------------------------


def test_nan_action_raises_clear_error():
    env = gym.make("RoverSlip/FlatTraction-v0")
    env.reset(seed=0)
    a = FORWARD.copy()
    a[2] = np.nan
    with pytest.raises(ValueError, match=r"action\[2\] = nan.*finite"):
        env.step(a)
    skid = gym.make("RoverSlip/FlatTraction-v0", action_mode="skid")
    skid.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        skid.step(np.array([0.5, np.inf], dtype=np.float32))


def test_unknown_soil_lists_available():
    env = gym.make("RoverSlip/SoilRandomized-v0")
    with pytest.raises(SoilError, match="available soils: .*dry_sand"):
        env.reset(seed=0, options={"soil": "moon_cheese"})
    with pytest.raises(SoilError, match="available soils"):
        gym.make("RoverSlip/FlatTraction-v0", soil="moon_cheese")


def test_bad_kwargs_raise():
    with pytest.raises(ValueError, match="obs_mode"):
        gym.make("RoverSlip/FlatTraction-v0", obs_mode="pixels")
    with pytest.raises(ValueError, match="action_mode"):
        gym.make("RoverSlip/FlatTraction-v0", action_mode="torque")
    with pytest.raises(ValueError, match="unknown term"):
        gym.make("RoverSlip/FlatTraction-v0", reward_weights={"speed": 1.0})


# --- soils and domain randomisation ------------------------------------------------------


def test_soil_pinning_and_randomisation():
    env = gym.make("RoverSlip/SoilRandomized-v0")
    _, info = env.reset(seed=0, options={"soil": "lunar_nominal"})
    assert info["soil"] == "lunar_nominal" and info["g"] == pytest.approx(1.62)
    soils = {env.reset(seed=s)[1]["soil"] for s in range(12)}
    assert len(soils) > 2 and all(s.endswith("~") for s in soils)


def test_randomize_soil_pure_and_in_range():
    cfg = load_env_config("soil_randomized")["task"]["ranges"]
    base = load_soil("dry_sand")
    a = randomize_soil(np.random.default_rng(5), base, cfg)
    b = randomize_soil(np.random.default_rng(5), base, cfg)
    assert a == b and a != base and a.body == base.body
    for _ in range(50):
        s = randomize_soil(np.random.default_rng(_), base, cfg)
        assert 0.7 * base.c <= s.c <= 1.3 * base.c
        assert abs(s.phi_deg - base.phi_deg) <= 3.0
        assert 0.5 * base.k_c <= s.k_c <= 2.0 * base.k_c
    with pytest.raises(ValueError, match="unknown parameter"):
        randomize_soil(np.random.default_rng(0), base, {"stickiness": {"mode": "scale", "low": 1, "high": 2}})


def test_custom_rover_terrain_dt_g():
    env = gym.make(
        "RoverSlip/FlatTraction-v0",
        rover="exomars",
        dt=0.25,
        g=3.711,
        terrain="step_field",
        task_options={"goal_distance": [8.0, 8.0]},
    )
    _, info = env.reset(seed=0)
    assert info["g"] == 3.711 and info["terrain"] == "step_field"
    assert env.unwrapped.core.rover.name == "exomars" and env.unwrapped.core.dt == 0.25
    env.step(FORWARD)


# --- observations -------------------------------------------------------------------------


@pytest.mark.parametrize("mode", ["state", "sensors", "dict"])
def test_observation_table_matches_space(mode):
    env = gym.make("RoverSlip/FlatTraction-v0", obs_mode=mode)
    table = observation_table(mode)
    rows = [
        ln
        for ln in table.splitlines()
        if ln.startswith("| ") and not ln.startswith("| index") and not ln.startswith("| key")
    ]
    assert len(rows) == len(layout(mode))
    space = env.observation_space
    n = sum(s.shape[0] for s in space.spaces.values()) if mode == "dict" else space.shape[0]
    assert n == len(layout(mode))
    if mode == "sensors":  # what a rover measures: no true slip, sinkage or loads
        assert "longitudinal slip" not in table and "sinkage" not in table and "normal load" not in table
    if mode != "dict":  # the env docstring carries the same table
        assert rows[-1] in RoverSlipEnv.__doc__ and rows[0] in RoverSlipEnv.__doc__


def test_sensors_odometry_drifts_with_slip():
    env = gym.make("RoverSlip/ObstacleCrossing-v0", obs_mode="sensors")
    obs, _ = env.reset(seed=0)
    for _ in range(18):
        obs, *_, info = env.step(FORWARD)
    true_d = info["distance_to_goal"]
    odo_d = float(obs[13])
    assert odo_d < true_d - 0.5  # the wheels kept turning at slip 1: odometry thinks it moved on


# --- pickling, SB3 SubprocVecEnv -------------------------------------------------------


def test_pickle_roundtrip_continues_identically():
    env = gym.make("RoverSlip/CrossSlope-v0", obs_mode="sensors")
    env.reset(seed=2)
    env.step(FORWARD)
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(3):
        a = env.step(FORWARD)
        b = clone.step(FORWARD)
        assert deep_equal(list(a), list(b))


def test_sb3_subproc_vec_env():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # "module:id" makes the spawned workers import rover_slip_env (which registers the ids)
    venv = make_vec_env(
        "rover_slip_env:RoverSlip/FlatTraction-v0",
        n_envs=2,
        seed=0,
        vec_env_cls=SubprocVecEnv,
        vec_env_kwargs={"start_method": "spawn"},
    )
    try:
        obs = venv.reset()
        assert obs.shape == (2, 39)
        for _ in range(3):
            obs, rew, done, infos = venv.step(np.ones((2, 6), dtype=np.float32))
        assert np.all(np.isfinite(obs)) and rew.shape == (2,)
    finally:
        venv.close()


# --- rendering ----------------------------------------------------------------------------


def test_render_rgb_array():
    pytest.importorskip("matplotlib")
    env = gym.make("RoverSlip/Traverse-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(FORWARD)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 10  # not blank
    again = env.render()  # rendering does not change the state: same picture
    np.testing.assert_array_equal(again, frame)
    env.close()


def test_render_human_headless_is_silent():
    pytest.importorskip("matplotlib")
    env = gym.make("RoverSlip/FlatTraction-v0", render_mode="human")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset(seed=0)
        env.step(FORWARD)
        assert env.render() is None
    env.close()


def test_record_video_with_render_extra(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(
        gym.make("RoverSlip/ObstacleCrossing-v0", render_mode="rgb_array", max_episode_steps=4),
        str(tmp_path / "videos"),
        episode_trigger=lambda e: True,
    )
    env.reset(seed=0)
    for _ in range(4):
        env.step(FORWARD)
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000


# --- demo ---------------------------------------------------------------------------------


def test_demo_runs_blocked_and_saves_figure(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from rover_slip_env.tools.demo import run_demo

    s = run_demo(tmp_path / "demo.png", progress=False)
    assert s["blocked"] and s["rover"] == "iares" and s["soil"] == "dry_sand"
    assert 1.0 < s["distance_m"] < 2.0 and s["mean_slip"] > 0.3 and s["max_sinkage_m"] > 0
    assert (tmp_path / "demo.png").stat().st_size > 10_000
    assert "blocked: yes" in capsys.readouterr().out


def test_make_max_episode_steps_overrides_the_registered_limit():
    """gymnasium.make(..., max_episode_steps=N) truncates at N, above or below the default."""
    for n in (3, 320):
        env = gym.make("RoverSlip/FlatTraction-v0", max_episode_steps=n)
        env.reset(seed=0)
        zero = np.zeros(6, dtype=np.float32)  # standing still: never blocked, never at the goal
        steps, truncated = 0, False
        while not truncated:
            _, _, terminated, truncated, _ = env.step(zero)
            assert not terminated
            steps += 1
        assert steps == n
        env.close()
