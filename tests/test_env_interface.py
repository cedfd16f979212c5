"""The env interface at its edges: out-of-range actions, unknown reset options and kwargs.

Actions outside [-1, 1] are clipped and counted in ``info["action_clipped"]`` (one warning
per env); unknown ``reset(options=...)`` keys raise ValueError and unknown constructor
keywords TypeError, each listing the valid ones. Single env and vector env alike.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import rover_slip_env  # noqa: F401

ID = "RoverSlip/FlatTraction-v0"


def _run(env, action, seed=3):
    env.reset(seed=seed)
    return env.step(np.asarray(action, dtype=np.float32))


def test_out_of_range_actions_are_clipped_counted_and_warned_once():
    a_in = np.array([1.0, 1.0, -1.0, 0.5, 1.0, 0.2])
    a_out = np.array([3.0, 1.5, -7.0, 0.5, 1.0, 0.2])  # three components beyond the bounds
    ref = gym.make(ID)
    o_ref, r_ref, *_, i_ref = _run(ref, a_in)
    env = gym.make(ID)
    with pytest.warns(UserWarning, match="clipped"):
        o, r, *_, info = _run(env, a_out)
    # clipping is exactly the in-range action (same seed, same episode)
    np.testing.assert_array_equal(o, o_ref)
    assert r == r_ref
    assert info["action_clipped"] == 3 and i_ref["action_clipped"] == 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a second clipping does not warn again, but is counted
        _, _, _, _, info2 = env.step(np.full(6, -2.0, dtype=np.float32))
    assert info2["action_clipped"] == 6
    _, _, _, _, info3 = env.step(np.float32(1.0) + np.zeros(6, np.float32))
    assert info3["action_clipped"] == 0
    assert env.reset(seed=0)[1]["action_clipped"] == 0


def test_float32_round_off_at_the_bound_is_not_counted():
    env = gym.make(ID)
    _, _, _, _, info = _run(env, np.full(6, 1.0 + 1e-7))
    assert info["action_clipped"] == 0


def test_skid_mode_clips_too():
    ref = gym.make(ID, action_mode="skid")
    o_ref, *_ = _run(ref, [1.0, -1.0])
    env = gym.make(ID, action_mode="skid")
    with pytest.warns(UserWarning):
        o, *_, info = _run(env, [4.0, -2.0])
    np.testing.assert_array_equal(o, o_ref)
    assert info["action_clipped"] == 2


def test_vector_env_counts_per_row():
    venv = gym.make_vec(ID, num_envs=3, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    acts = np.array([[0.5] * 6, [2.0, 0.5, 0.5, 0.5, 0.5, -3.0], [1.0] * 6], dtype=np.float32)
    with pytest.warns(UserWarning):
        _, _, _, _, info = venv.step(acts)
    np.testing.assert_array_equal(info["action_clipped"], [0, 2, 0])


def test_unknown_reset_option_is_refused_with_the_valid_ones():
    env = gym.make(ID)
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['soill'\]; allowed: \['soil'\]"):
        env.reset(seed=0, options={"soill": "dry_sand"})
    env.reset(seed=0, options={"soil": "dry_sand"})  # the valid key still works
    venv = gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match=r"\['reset_mask', 'soil'\]"):
        venv.reset(seed=0, options={"mask": np.ones(2, bool)})


@pytest.mark.parametrize("vector", [False, True])
def test_unknown_env_kwarg_is_refused_with_the_valid_ones(vector):
    with pytest.raises(TypeError) as e:
        if vector:
            gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point", soill="dry_sand")
        else:
            gym.make(ID, soill="dry_sand")
    msg = str(e.value)
    assert "['soill']" in msg
    for k in ("'soil'", "'rover'", "'task_options'", "'sim_options'", "'config'", "'obs_mode'"):
        assert k in msg, msg


def test_lean_info_holds_the_full_infos_values_single_and_vector():
    from rover_slip_env.envs.infos import LEAN_INFO_KEYS

    a = np.full(6, 0.9, np.float32)
    full, lean = (gym.make("RoverSlip/FlatTraction-v1", **kw) for kw in ({}, {"info": "lean"}))
    for env in (full, lean):
        env.reset(seed=3)
    for _ in range(12):
        of, rf, tf, trf, i_full = full.step(a)
        ol, rl, tl, trl, i_lean = lean.step(a)
        assert tuple(i_lean) == LEAN_INFO_KEYS
        assert i_lean == {k: i_full[k] for k in LEAN_INFO_KEYS}
        np.testing.assert_array_equal(ol, of)  # the info mode changes nothing else
        assert (rl, tl, trl) == (rf, tf, trf)
    venvs = [
        gym.make_vec("RoverSlip/FlatTraction-v0", num_envs=3, vectorization_mode="vector_entry_point", **kw)
        for kw in ({}, {"info": "lean"})
    ]
    for v in venvs:
        v.reset(seed=5)
    (_, _, _, _, vf), (_, _, _, _, vl) = (v.step(np.ones((3, 6), np.float32)) for v in venvs)
    assert sorted(vl) == sorted([*LEAN_INFO_KEYS, *("_" + k for k in LEAN_INFO_KEYS)])
    for k in LEAN_INFO_KEYS:
        np.testing.assert_array_equal(vl[k], vf[k])
        assert vl[k].dtype == vf[k].dtype and vl["_" + k].all()


def test_slip_controllers_refuse_a_lean_info_env():
    from rover_slip_env.controllers import make_controller

    env = gym.make("RoverSlip/FlatTraction-v0", obs_mode="sensors", info="lean")
    with pytest.raises(ValueError, match="info='lean'"):
        make_controller("slip_control").bind(env)
    make_controller("heading").bind(env)  # reads the observation only: fine


def test_the_harness_refuses_a_lean_info_scenario():
    from rover_slip_env.tools.evaluate import Scenario, make_env

    kw = {"info": "lean"}
    sc = Scenario(name="s", group="g", env_id="RoverSlip/FlatTraction-v0", seed=0, env_kwargs=kw)
    with pytest.raises(ValueError, match=r"scenario 's'.*info = 'lean'.*full info"):
        make_env(sc)
