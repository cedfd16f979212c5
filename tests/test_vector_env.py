"""Native vector env (one batched RoverSim with N rovers) against N seeded single envs."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from _helpers import deep_equal
from gymnasium.vector import AutoresetMode

from rover_slip_env.envs import ENV_IDS, RoverSlipVectorEnv


def test_metadata_and_spaces():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Gymnasium's own notice that a -v1 exists (the coupled model) is expected for -v0
        warnings.filterwarnings("ignore", ".*is out of date.*version `v1`", DeprecationWarning)
        envs = gym.make_vec("RoverSlip/FlatTraction-v0", num_envs=4)
    assert isinstance(envs.unwrapped, RoverSlipVectorEnv)
    assert envs.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert envs.unwrapped.core.sim.n == 4  # one stepper, four rovers
    assert envs.observation_space.shape == (4, 39) and envs.action_space.shape == (4, 6)
    assert envs.unwrapped.core.max_episode_steps == gym.spec("RoverSlip/FlatTraction-v0").max_episode_steps


@pytest.mark.parametrize(
    "env_id, kw",
    [
        ("RoverSlip/ObstacleCrossing-v0", {}),
        ("RoverSlip/SoilRandomized-v0", {"obs_mode": "sensors"}),
        ("RoverSlip/SlopeClimb-v0", {"action_mode": "skid", "obs_mode": "dict"}),
        ("RoverSlip/Traverse-v0", {}),
    ],
)
def test_vector_equals_seeded_single_envs(env_id, kw):
    """Step by step, through terminations (blocked), truncations and NEXT_STEP autoresets."""
    n = 3
    native = gym.make_vec(
        env_id, num_envs=n, vectorization_mode="vector_entry_point", max_episode_steps=9, **kw
    )
    sync = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", max_episode_steps=9, **kw)
    assert sync.metadata["autoreset_mode"] is native.metadata["autoreset_mode"]
    o1, i1 = native.reset(seed=123)
    o2, i2 = sync.reset(seed=123)
    assert deep_equal(o1, o2) and deep_equal(i1, i2)
    rng = np.random.default_rng(0)
    adim = native.single_action_space.shape[0]
    ends = 0
    for k in range(24):
        a = np.ones((n, adim)) if k < 12 else rng.uniform(-1, 1, (n, adim))
        a = a.astype(np.float32)
        r1 = native.step(a)
        r2 = sync.step(a)
        for x, y in zip(r1, r2, strict=True):
            assert deep_equal(x, y), (k, x, y)
        ends += int(np.sum(r1[2] | r1[3]))
    assert ends >= n  # every sub-env ended at least once and was autoreset
    native.close()
    sync.close()


def test_sub_envs_draw_their_own_soil_and_task():
    envs = gym.make_vec("RoverSlip/SoilRandomized-v0", num_envs=6)
    _, info = envs.reset(seed=0)
    assert len(set(info["soil"])) > 1
    envs = gym.make_vec("RoverSlip/SlopeClimb-v0", num_envs=6)
    _, info = envs.reset(seed=0)
    assert len(set(info["terrain"])) > 1
    assert len(set(envs.unwrapped.core.sim.terrain_index.tolist())) > 1


def test_reset_mask_resets_only_masked():
    envs = gym.make_vec("RoverSlip/FlatTraction-v0", num_envs=3)
    envs.reset(seed=0)
    for _ in range(3):
        obs, *_ = envs.step(np.ones((3, 6), dtype=np.float32))
    mask = np.array([True, False, False])
    obs2, info = envs.reset(options={"reset_mask": mask})
    assert np.array_equal(obs2[1:], obs[1:]) and not np.array_equal(obs2[0], obs[0])
    assert info["_pose"].tolist() == [True, False, False]


def test_nan_action_vector():
    envs = gym.make_vec("RoverSlip/FlatTraction-v0", num_envs=2)
    envs.reset(seed=0)
    a = np.ones((2, 6), dtype=np.float32)
    a[1, 3] = np.nan
    with pytest.raises(ValueError, match=r"action\[1, 3\] = nan"):
        envs.step(a)


def _random_steps(env_id, total, n=200):
    envs = gym.make_vec(env_id, num_envs=n)
    envs.action_space.seed(0)
    obs, info = envs.reset(seed=0)
    space = envs.observation_space
    steps = 0
    while steps < total:
        assert space.contains(obs), env_id
        assert np.all(np.isfinite(obs))
        obs, rew, te, tr, info = envs.step(envs.action_space.sample())
        assert np.all(np.isfinite(rew))
        if "obs_clipped" in info:
            assert not info["obs_clipped"].any(), "a bound was reached: widen it"
        steps += n
    assert space.contains(obs) and np.all(np.isfinite(obs))
    envs.close()


V0_IDS = [i for i in ENV_IDS if i.endswith("-v0")]
V1_IDS = [i for i in ENV_IDS if i.endswith("-v1")]


@pytest.mark.slow  # ~5 min on 2 cores for the six -v0 ids (the -v1 ids ~10x slower per step)
# random spinning on random soils digs a -v1 wheel past 0.8 R (the dig-in state), or brakes one
# beyond the braking dig-in's cap: the env says so (info["wheel_invalid"], a RuntimeWarning once
# per episode), which is not this test's subject
@pytest.mark.filterwarnings("ignore::rover_slip_env.envs.OutsideModelWarning")
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_10000_random_steps_obs_in_space_finite(env_id):
    """10,000 random steps per id, as 200 sub-envs x 50 steps of the batched stepper."""
    _random_steps(env_id, 10_000)


@pytest.mark.parametrize("env_id", V0_IDS)
def test_2000_random_steps_obs_in_space_finite(env_id):
    """The default run's version: 200 sub-envs x 10 steps of the batched stepper."""
    _random_steps(env_id, 2_000)


@pytest.mark.parametrize(
    "env_id",
    [
        "RoverSlip/FlatTraction-v1",
        "RoverSlip/ObstacleCrossing-v1",
        pytest.param("RoverSlip/Traverse-v1", marks=pytest.mark.slow),
    ],
)
@pytest.mark.filterwarnings("ignore::rover_slip_env.envs.OutsideModelWarning")
def test_random_steps_v1_short(env_id):
    """A short random run of the coupled model's ids in the default run (the 10,000 are slow).
    Random actions can brake a wheel past the dig-in cap (Traverse-v1: a once-per-episode
    validity warning); the subject here is the observation bounds, as in the long run."""
    _random_steps(env_id, 200)
