"""Reference controllers and SB3 policies behind one interface (rover_slip_env.controllers)."""

import gymnasium as gym
import numpy as np
import pytest

import rover_slip_env
from rover_slip_env.controllers import (
    Controller,
    SB3Policy,
    SlipControl,
    efficiency_slip,
    make_controller,
    parse_spec,
    split_specs,
)
from rover_slip_env.physics import load_rover

SPECS = ["open_loop", "slip_control", "heading", "slip_control+heading", "oracle", "oracle+heading"]


def _env(spec, env_id="RoverSlip/FlatTraction-v0", **kw):
    ctrl = make_controller(spec)
    env = gym.make(env_id, obs_mode=ctrl.obs_mode, action_mode=ctrl.action_mode, **kw)
    ctrl.bind(env)
    return ctrl, env


@pytest.mark.parametrize("spec", SPECS)
def test_every_controller_runs_on_every_env(spec):
    # every -v0 id and a -v1 id (coupled model: the same controllers, with torque sensors)
    ids = [i for i in rover_slip_env.ENV_IDS if i.endswith("-v0")]
    for env_id in [*ids, "RoverSlip/ObstacleCrossing-v1"]:
        ctrl, env = _env(spec, env_id)
        assert isinstance(ctrl, Controller)
        obs, info = env.reset(seed=1)
        ctrl.reset(info, obs)
        for _ in range(4):
            a = ctrl.act(obs)
            assert a.shape == env.action_space.shape and a.dtype == np.float32
            assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
            obs, _, term, trunc, info = env.step(a)
            if term or trunc:
                break


def test_obs_modes_declared():
    assert make_controller("open_loop").obs_mode == "sensors"
    assert make_controller("slip_control").obs_mode == "sensors"
    assert make_controller("slip_control+heading").obs_mode == "sensors"
    assert make_controller("oracle").obs_mode == "state"
    assert make_controller("oracle+heading").obs_mode == "state"
    with pytest.raises(ValueError, match="needs obs_mode='sensors'"):
        make_controller("slip_control", gym.make("RoverSlip/FlatTraction-v0"))


def test_open_loop_fraction():
    ctrl, env = _env("open_loop[fraction=0.5]")
    obs, info = env.reset(seed=0)
    ctrl.reset(info, obs)
    assert np.all(ctrl.act(obs) == 0.5)


def test_unknown_controller_and_parameter_errors():
    with pytest.raises(ValueError, match=r"unknown controller 'nope'.*available: open_loop"):
        make_controller("nope")
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['gain'\].*allowed"):
        make_controller("slip_control[gain=2]")
    with pytest.raises(ValueError, match="is not a number"):
        make_controller("open_loop[fraction=__import__('os')]")
    with pytest.raises(ValueError, match="only X\\+heading composes"):
        make_controller("heading+slip_control")
    with pytest.raises(FileNotFoundError, match="no such model file"):
        make_controller("ppo:/nonexistent/model.zip")


def test_spec_parsing():
    assert parse_spec("slip_control[target=0.25;min_fraction=0.3]+heading[k_e=2]") == [
        ("slip_control", {"target": 0.25, "min_fraction": 0.3}),
        ("heading", {"k_e": 2}),
    ]
    assert split_specs(["open_loop,slip_control[target=0.2;kp=1]", "ppo:a.zip"]) == [
        "open_loop",
        "slip_control[target=0.2;kp=1]",
        "ppo:a.zip",
    ]


def test_efficiency_target():
    # DP/W has no peak in this model (it rises monotonically); the target is the slip of
    # maximum tractive efficiency DP (1 - s) / F_t, well inside (0, 1)
    s = efficiency_slip(load_rover("iares"), "dry_sand")
    assert 0.3 < s < 0.7
    assert efficiency_slip(load_rover("iares"), "wong_lete_sand") < s  # firmer: lower optimum


def _slip_run(spec, steps=30, **env_kw):
    ctrl, env = _env(spec, "RoverSlip/FlatTraction-v0", soil="dry_sand", **env_kw)
    core = env.unwrapped.core
    obs, info = env.reset(seed=7)
    ctrl.reset(info, obs)
    true, est, cmd = [], [], []
    for _ in range(steps):
        a = ctrl.act(obs)
        obs, _, term, trunc, info = env.step(a)
        base = getattr(ctrl, "base", ctrl)
        true.append(float(np.mean(core.episode.slip[0][core.episode.loaded[0]])))
        ok = isinstance(base, SlipControl) and np.any(np.isfinite(base.s_f))
        est.append(float(np.nanmean(base.s_f)) if ok else np.nan)
        cmd.append(a.copy())
        if term or trunc:
            break
    return ctrl, np.array(true), np.array(est), np.array(cmd)


def test_slip_estimate_from_sensors_tracks_true_slip():
    _, true, est, _ = _slip_run("slip_control")
    # VO noise (5 % of the speed + 5 mm/s) filtered: the estimate follows the true slip
    assert abs(np.mean(est[5:]) - np.mean(true[5:])) < 0.03
    assert np.all(np.abs(est[5:] - true[5:]) < 0.12)


def test_slip_control_holds_slip_in_band_on_flat_dry_sand():
    """Target 0.3, band +-0.05: the TRUE slip stays in the band, the command never drops below
    the creeping minimum. (In this quasi-static model the slip on flat dry sand, 0.32, is set
    by the force balance and lies in the band whatever the command: see the next test.)"""
    ctrl, true, _, cmd = _slip_run("slip_control[target=0.3;min_fraction=0.25]", steps=40)
    assert np.all(np.abs(true[2:] - 0.3) <= 0.05)
    assert np.all(cmd >= 0.25 - 1e-6) and np.all(cmd <= 1.0)
    # with the default target (the efficiency optimum, 0.56 > 0.32) nothing is reduced
    ctrl, true, _, cmd = _slip_run("slip_control", steps=20)
    assert 0.5 < ctrl.target_slip < 0.6
    assert np.all(true <= ctrl.target_slip + 0.05)
    assert np.all(cmd[3:] > 0.97)


def test_wheel_rate_cannot_move_the_quasi_static_slip():
    """The documented limit: a target below the natural slip drives the command to the
    creeping minimum (and not below) while the true slip does not change at all."""
    _, true_ol, _, _ = _slip_run("open_loop", steps=25)
    _, true_sc, _, cmd = _slip_run("slip_control[target=0.15;min_fraction=0.3;release_s=0]", steps=25)
    assert np.allclose(true_sc[1:], true_ol[1:], atol=1e-6)
    assert np.allclose(cmd[-5:], 0.3) and cmd.min() >= 0.3 - 1e-6


def test_release_returns_to_full_rate_when_the_cut_did_not_lower_the_slip():
    """The re-tune (issue 11): after ``release_s`` at the floor with the slip still above the
    target, the command goes back to ``fraction`` and stays there while the slip stays high;
    the true slip is the open-loop one throughout (the cut never moved it)."""
    _, true_ol, _, _ = _slip_run("open_loop", steps=40)
    ctrl, true_sc, _, cmd = _slip_run("slip_control[target=0.15;min_fraction=0.3;release_s=3]", steps=40)
    assert np.allclose(true_sc[1:], true_ol[1:], atol=1e-6)
    c = cmd.mean(axis=1)
    floor = np.flatnonzero(np.isclose(c, 0.3))
    assert floor.size, "the PI never reached its floor"
    k0 = floor[0]  # first step at the floor; the release comes release_s / dt = 6 steps later
    n = int(round(3.0 / ctrl.dt))
    assert np.allclose(c[k0 : k0 + n], 0.3)
    assert np.allclose(c[k0 + n :], 1.0) and ctrl.released.all()


def test_oracle_lowers_the_spinning_wheels():
    ctrl, env = _env("oracle[target=0.3]", "RoverSlip/ObstacleCrossing-v0")
    obs, info = env.reset(seed=0)
    ctrl.reset(info, obs)
    for _ in range(40):
        a = ctrl.act(obs)
        obs, _, term, trunc, info = env.step(a)
        if term or trunc:
            break
    assert info["blocked"]  # IARES on dry sand against 0.06 m: no controller gives traction
    assert np.all(a <= 0.25 + 1e-6)  # every wheel spins out (slip 1): all at the floor


def _cross_track(spec, steps=40):
    ctrl, env = _env(
        spec,
        "RoverSlip/CrossSlope-v0",
        soil="dry_sand",
        task_options={"angles_deg": [15.0], "start_yaw_deg": [0.0, 0.0]},
    )
    obs, info = env.reset(seed=3)
    ctrl.reset(info, obs)
    x0, y0 = info["pose"][:2]
    for _ in range(steps):
        obs, _, term, trunc, info = env.step(ctrl.act(obs))
        if term or trunc:
            break
    x, y = info["pose"][:2]
    return abs(y - y0), x - x0


def test_heading_reduces_lateral_drift_on_15deg_cross_slope():
    y_ol, x_ol = _cross_track("open_loop")
    y_hd, x_hd = _cross_track("heading")
    assert y_hd < 0.85 * y_ol  # less downhill drift in the same time
    assert y_hd / x_hd < y_ol / x_ol  # and per metre of advance
    y_sh, _ = _cross_track("slip_control+heading")
    assert y_sh < 0.85 * y_ol


def _episode(spec, env_id, start_yaw_deg, steps, seed=2):
    """(controller, last info) of one episode from a fixed start heading, at most ``steps``."""
    ctrl, env = _env(spec, env_id, task_options={"start_yaw_deg": [start_yaw_deg, start_yaw_deg]})
    obs, info = env.reset(seed=seed)
    ctrl.reset(info, obs)
    for _ in range(steps):
        obs, _, term, trunc, info = env.step(ctrl.act(obs))
        if term or trunc:
            break
    return ctrl, info


def test_heading_holds_the_line_on_flat():
    _, info = _episode("heading", "RoverSlip/FlatTraction-v0", 8.0, 120)
    assert info["is_success"]  # an 8 deg heading error corrected, goal within 0.3 m reached


def test_heading_gain_follows_the_model_and_corrects_a_start_error_on_v1():
    # the coupled rover's skid-steered yaw response is ~10x weaker than EDRES's: the -v0 gain
    # (1.0 /s) leaves a 9 deg start error uncorrected and the rover passes the goal; the
    # coupled default (3.0 /s) reaches it
    ctrl, info = _episode("heading", "RoverSlip/FlatTraction-v1", 9.0, 200)
    assert ctrl.steer.k_psi_used == 3.0 and info["is_success"]
    ctrl, info = _episode("heading[k_psi=1.0]", "RoverSlip/FlatTraction-v1", 9.0, 200)
    assert ctrl.steer.k_psi_used == 1.0 and not info["is_success"] and info["termination"] == "out_of_map"
    ctrl_v0, _ = _env("heading", "RoverSlip/FlatTraction-v0")
    assert ctrl_v0.steer.k_psi_used == 1.0  # -v0 keeps its gain (its references unchanged)


def test_sb3_policy_trained_with_the_vo_goal_estimate_gets_its_env_from_the_harness(tmp_path):
    sb3 = pytest.importorskip("stable_baselines3")
    from rover_slip_env.tools.evaluate import Scenario, run_episode

    env = gym.make("RoverSlip/FlatTraction-v1", obs_mode="sensors", vo_goal_estimate=True)
    assert env.observation_space.shape == (23,)  # 15 + 6 axle torques + the 2-value VO goal
    sb3.PPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=0, device="cpu").save(tmp_path / "m.zip")
    ctrl = make_controller(f"ppo:{tmp_path / 'm.zip'}")
    assert ctrl.obs_mode == "sensors" and ctrl.env_kwargs == {"vo_goal_estimate": True}
    sc = Scenario(name="vo", group="g", env_id="RoverSlip/FlatTraction-v1", seed=0, env_kwargs={})
    row, _ = run_episode(sc, f"ppo:{tmp_path / 'm.zip'}", 0, max_steps=3)
    assert row["steps"] == "3"
    clash = Scenario(
        name="clash", group="g", env_id="RoverSlip/FlatTraction-v1", seed=0,
        env_kwargs={"vo_goal_estimate": False},
    )  # fmt: skip
    msg = "scenario 'clash'.*vo_goal_estimate = False.*needs vo_goal_estimate = True"
    with pytest.raises(ValueError, match=msg):
        run_episode(clash, f"ppo:{tmp_path / 'm.zip'}", 0, max_steps=3)


def _banded(gap_width):
    """Flat 10 x 6 m dry sand with a DLR simulant band across x = 4..6 m, open over
    |y - 1| < gap_width / 2."""
    from rover_slip_env.physics import load_soil
    from rover_slip_env.physics.terrain import flat

    t = flat(size=(10.0, 6.0), cell_size=0.05, origin=(0.0, -3.0))
    X, Y = np.meshgrid(t.xs, t.ys)
    lab = ((X >= 4.0) & (X <= 6.0) & (np.abs(Y - 1.0) >= gap_width / 2)).astype(int)
    return t.with_soils(lab, [load_soil("dry_sand"), load_soil("dlr_mars_simulant")])


def test_plan_route_keeps_its_clearance_and_says_when_there_is_none():
    from scipy import ndimage

    from rover_slip_env.controllers import plan_route

    t = _banded(gap_width=2.4)
    wps = [(9.0, -2.0), (9.0, 2.5)]
    legs, routed = plan_route(t, (1.0, -2.0), wps, ["dlr_mars_simulant"], 0.9, 12.0, 0.1)
    assert routed == [True, True]
    bad = t.soil_labels == 1
    dist = ndimage.distance_transform_edt(~bad) * t.cell_size
    for leg in legs:
        i = np.clip(np.round((leg[:, 0] - t.origin[0]) / t.cell_size).astype(int), 0, t.shape[1] - 1)
        j = np.clip(np.round((leg[:, 1] - t.origin[1]) / t.cell_size).astype(int), 0, t.shape[0] - 1)
        assert dist[j, i].min() >= 0.9 - 0.1  # the clearance, to the planning cell
    # the first leg detours through the gap (y near 1) instead of crossing the band at y = -2
    inside = (legs[0][:, 0] > 4.0) & (legs[0][:, 0] < 6.0)
    assert inside.any() and np.all(np.abs(legs[0][inside, 1] - 1.0) < 0.4)
    assert sum(np.hypot(*np.diff(legs[0], axis=0).T)) > 8.0 + 1.0  # longer than the straight 8 m
    _, routed = plan_route(_banded(1.2), (1.0, -2.0), [(9.0, -2.0)], ["dlr_mars_simulant"], 0.9, 12.0, 0.1)
    assert routed == [False]  # a 1.2 m gap cannot keep 0.9 m on both sides


def test_traverse_v0_third_waypoint_has_no_route_and_v1_has_one():
    # the evidence behind Traverse's status (docs/envs.md, "Difficulty levels"): on mixed_soil the
    # third waypoint box lies beyond DLR gaps narrower than IARES; mixed_soil_v1 routes them all
    cases = (("RoverSlip/Traverse-v0", [True, True, False]), ("RoverSlip/Traverse-v1", [True] * 3))
    for env_id, expected in cases:
        ctrl = make_controller("route_oracle")
        env = gym.make(env_id, obs_mode="state")
        ctrl.bind(env)
        for seed in (0, 1):
            obs, info = env.reset(seed=seed)
            ctrl.reset(info, obs)
            assert ctrl.margin_used == pytest.approx(0.55 + 0.05 + 0.3)  # IARES half width + 0.3 m
            assert ctrl.routed == expected, (env_id, seed)


def test_route_oracle_solves_traverse_v1():
    from rover_slip_env.tools.evaluate import Scenario, run_episode

    sc = Scenario(name="t", group="t", env_id="RoverSlip/Traverse-v1", seed=90_000, env_kwargs={})
    row, _ = run_episode(sc, "route_oracle", 0)
    assert row["success"] == "1" and float(row["distance_m"]) > 15.0


def test_sb3_policy_with_vecnormalize(tmp_path):
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(
        DummyVecEnv([lambda: gym.make("RoverSlip/FlatTraction-v0", obs_mode="sensors", max_episode_steps=64)])
    )
    model = sb3.PPO("MlpPolicy", venv, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    path = tmp_path / "model.zip"
    model.save(path)
    from rover_slip_env.serialization import PickleRefused, save_vecnormalize_stats

    venv.save(tmp_path / "vecnormalize.pkl")
    # a pickle beside the model is refused without trust_pickle, loaded with it
    with pytest.raises(PickleRefused, match="vecnormalize.pkl"):
        make_controller(f"ppo:{path}")
    trusted = make_controller(f"ppo:{path}", trust_pickle=True)
    assert trusted.vecnormalize_path == tmp_path / "vecnormalize.pkl"
    save_vecnormalize_stats(venv, tmp_path / "vecnormalize.npz")
    ctrl = make_controller(f"ppo:{path}")
    assert isinstance(ctrl, SB3Policy)
    assert ctrl.obs_mode == "sensors" and ctrl.action_mode == "wheels"
    assert ctrl.vecnormalize_path == tmp_path / "vecnormalize.npz"
    env = gym.make("RoverSlip/FlatTraction-v0", obs_mode="sensors")
    ctrl.bind(env)
    obs, info = env.reset(seed=0)
    ctrl.reset(info, obs)
    a = ctrl.act(obs)
    expect, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    assert np.allclose(a, np.clip(expect, -1, 1))
    assert np.allclose(trusted.act(obs), a)  # npz statistics == the pickled VecNormalize's
    with pytest.raises(ValueError, match="needs obs_mode='sensors'"):
        ctrl.bind(gym.make("RoverSlip/FlatTraction-v0"))
