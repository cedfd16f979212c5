"""info["wheel_invalid"] on the coupled model: a braking wheel whose dig-in target is capped
(``StepInfo.dig_in_capped``, outside the braking law's fitted range) is flagged like a wheel
sunk beyond ``SINKAGE_VALIDITY`` R, and the episode warns once, naming the cap."""

import gymnasium as gym
import numpy as np
import pytest

import rover_slip_env  # noqa: F401  (registers the ids)
from rover_slip_env.envs import OutsideModelWarning
from rover_slip_env.physics.sinkage_state import DEFAULT_DIG_IN, dig_in_target
from rover_slip_env.physics.stepper import SINKAGE_VALIDITY

# front and middle wheels at full rate, rear wheels locked: the pushed rear wheels brake
# (slip about -0.38 on dry sand, IARES), below the shipped cap's |s| = 0.68 but above the
# lowered one used here (target 0.627 * 0.38^1.93 = 0.097 R > 0.02 R)
_PUSH = np.array([1, 1, 0, 1, 1, 0], dtype=np.float32)
_LOW_CAP = {"brake_cap": 0.02}


def _run(dig_in, steps=4):
    env = gym.make(
        "RoverSlip/FlatTraction-v1", soil="dry_sand", action_mode="wheels", obs_mode="state",
        sim_options={"dig_in": dig_in},
    )  # fmt: skip
    core = env.unwrapped.core
    env.reset(seed=0)
    flags = []
    for _ in range(steps):
        *_x, info = env.step(_PUSH)
        flags.append(info["wheel_invalid"])
    return core, np.array(flags), info


def test_capped_braking_dig_in_is_flagged_and_warns_once():
    params = DEFAULT_DIG_IN.__class__(**{**DEFAULT_DIG_IN.__dict__, **_LOW_CAP})
    with pytest.warns(OutsideModelWarning, match="dig-in target is capped") as rec:
        core, flags, _info = _run(_LOW_CAP)
    assert len([w for w in rec if "outside the model" in str(w.message)]) == 1
    ep = core.episode
    slip, loaded, z = ep.slip[0], ep.loaded[0], ep.sinkage[0]
    # the flag follows the dig-in law's own cap on the step's slips (independent of the plumbing)
    expected = loaded & (dig_in_target(slip, core.R, params)[1] | (z > SINKAGE_VALIDITY * core.R))
    np.testing.assert_array_equal(flags[-1], expected)
    assert flags[-1][[2, 5]].all() and not flags[-1][[0, 1, 3, 4]].any()
    assert np.all(z < SINKAGE_VALIDITY * core.R)  # flagged by the cap alone, not by depth


def test_uncapped_braking_is_not_flagged():
    core, flags, _info = _run({})  # the shipped cap (|s| = 0.68): the same braking stays inside
    slip = core.episode.slip[0]
    assert np.all(slip[[2, 5]] < -0.2)  # the rear wheels do brake
    assert not flags.any()
