"""The env core split (issue 12): termination reasons, reward terms, the read-only episode
state, the task's episode logic and the physics-owned motion rules."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

from rover_slip_env.envs import RoverSlipEnv
from rover_slip_env.envs import rewards as rw
from rover_slip_env.envs.config import REWARD_TERMS
from rover_slip_env.envs.episode import EpisodeState
from rover_slip_env.envs.tasks import advance_waypoints, progress_distance, progress_path
from rover_slip_env.physics import RoverSim, load_rover, load_soil
from rover_slip_env.physics import terrain as T
from rover_slip_env.physics.kinematics import hub_speed
from rover_slip_env.physics.motion import (
    IMMOBILISED_MIN_COMMAND,
    IMMOBILISED_SPEED_FRACTION,
    immobilised,
    max_hub_speed,
    raw_traction,
)

IARES = load_rover("iares")
FORWARD = np.ones(6, dtype=np.float32)

# --- termination --------------------------------------------------------------------------

# (success, tipped, out, blocked, steps) -> expected reason, with a time limit of 10 steps
CASES = [
    ((0, 0, 0, 0, 3), ""),
    ((1, 0, 0, 0, 3), "success"),
    ((0, 1, 0, 0, 3), "tipped"),
    ((0, 0, 1, 0, 3), "out_of_map"),
    ((0, 0, 0, 1, 3), "blocked"),
    ((0, 0, 0, 0, 10), ""),  # truncated only: no termination reason (end_reason: time_limit)
    ((1, 1, 1, 1, 10), "success"),  # the goal reached counts whatever else the step did
    ((0, 1, 0, 1, 3), "tipped"),
    ((0, 0, 1, 1, 3), "out_of_map"),
    ((0, 0, 0, 1, 12), "blocked"),  # terminated and truncated: the termination is the reason
]


def test_termination_reason_matches_the_flags():
    flags = np.array([c[0] for c in CASES])
    success, tip, out, blk = (flags[:, k].astype(bool) for k in range(4))
    steps = flags[:, 4]
    term, trunc, code = rw.termination(success, tip, out, blk, steps, 10)
    assert [rw.REASONS[c] for c in code] == [c[1] for c in CASES]
    np.testing.assert_array_equal(term, success | tip | out | blk)
    np.testing.assert_array_equal(trunc, steps >= 10)
    ends = [rw.end_reason({"termination": rw.REASONS[c]}, t) for c, t in zip(code, trunc, strict=True)]
    assert ends[5] == "time_limit" and ends[9] == "blocked" and ends[0] == ""
    # without a step limit of the env's own nothing truncates
    _, trunc, code2 = rw.termination(success, tip, out, blk, steps, None)
    assert not trunc.any()
    np.testing.assert_array_equal(code2, code)
    assert rw.end_reason({"termination": ""}, True) == "time_limit"
    assert rw.end_reason({"termination": "blocked"}, True) == "blocked"
    assert rw.end_reason({"termination": ""}, False) == ""


def _end(env, action=FORWARD, steps=60):
    env.reset(seed=0)
    info = {}
    for _ in range(steps):
        _, _, te, tr, info = env.step(action)
        assert info["termination"] == "" or te or tr
        if te or tr:
            return te, tr, info
    raise AssertionError("episode did not end")


@pytest.mark.parametrize(
    "reason, make",
    [
        ("blocked", lambda: RoverSlipEnv("obstacle_crossing", immobilised_time=2.0)),
        ("tipped", lambda: RoverSlipEnv("cross_slope", tip_roll_deg=1.0)),
        (
            "success",
            lambda: RoverSlipEnv(
                "flat_traction",
                task_options={"goal_distance": [0.6, 0.6], "goal_lateral": [0, 0], "start_yaw_deg": [0, 0]},
            ),
        ),
        ("out_of_map", lambda: RoverSlipEnv("flat_traction", task_options={"start_yaw_deg": [180, 180]})),
        ("time_limit", lambda: RoverSlipEnv("flat_traction", max_episode_steps=3)),
    ],
)
def test_env_reports_one_termination_reason(reason, make):
    te, tr, info = _end(make())
    assert rw.end_reason(info, tr) == reason
    flag = {"success": "is_success", "tipped": "tipped", "out_of_map": "out_of_map", "blocked": "blocked"}
    if reason == "time_limit":
        assert tr and not te and info["termination"] == ""
    else:
        assert te and info[flag[reason]] and info["termination"] == reason
    assert all(not info[f] for r, f in flag.items() if r != reason)


def test_time_limits_read_alike_single_wrapped_and_vector():
    env = gym.make("RoverSlip/FlatTraction-v0", max_episode_steps=2)
    te, tr, info = _end(env, np.zeros(6, dtype=np.float32))
    assert tr and not te and info["termination"] == "" and rw.end_reason(info, tr) == "time_limit"
    envs = gym.make_vec("RoverSlip/FlatTraction-v0", num_envs=2, max_episode_steps=2)
    envs.reset(seed=0)
    for _ in range(2):
        _, _, te, tr, info = envs.step(np.zeros((2, 6), dtype=np.float32))
    assert tr.all() and not te.any() and list(info["termination"]) == ["", ""]


# --- reward terms -------------------------------------------------------------------------


def test_weighted_terms_sum_to_the_reward(rng):
    raw = {k: rng.normal(size=7) for k in REWARD_TERMS}
    weights = {k: float(w) for k, w in zip(REWARD_TERMS, rng.uniform(0, 3, len(REWARD_TERMS)), strict=True)}
    reward, terms = rw.weigh(raw, weights)
    np.testing.assert_allclose(reward, sum(weights[k] * raw[k] for k in REWARD_TERMS), rtol=1e-12)
    for k in REWARD_TERMS:
        np.testing.assert_allclose(terms[k], weights[k] * raw[k], rtol=0)


def test_reward_terms_units_and_signs():
    one = np.ones(2)
    t = rw.reward_terms(
        progress=np.array([0.2, -0.1]),
        energy=np.array([9.81, 0.0]),  # J: lifting 1 kg by 1 m
        weight=9.81 * one,
        mean_slip=np.array([0.5, 0.0]),
        mean_sinkage=np.array([0.01, 0.0]),
        radius=0.1,
        dt=0.5,
        success=np.array([True, False]),
        failure=np.array([False, True]),
    )
    np.testing.assert_allclose(t["energy"], [-1.0, 0.0])
    np.testing.assert_allclose(t["slip"], [-0.25, 0.0])
    np.testing.assert_allclose(t["sinkage"], [-0.05, 0.0])
    np.testing.assert_allclose(t["terminal"], [1.0, -1.0])
    ms, mz = rw.loaded_means(
        np.array([[0.2, -0.4, 1.0]]), np.array([[0.01, 0.03, 0.5]]), np.array([[1, 1, 0]])
    )
    np.testing.assert_allclose([ms[0], mz[0]], [0.3, 0.02])


# --- episode state ------------------------------------------------------------------------


def test_episode_state_is_read_only_and_follows_the_episode():
    env = RoverSlipEnv("flat_traction")
    env.reset(seed=1)
    ep = env.core.episode
    assert isinstance(ep, EpisodeState)
    for arr in (ep.slip, ep.stall, ep.waypoints, ep.odometry, ep.placement.origin):
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 1.0
    x0 = ep.odometry[0].copy()
    env.step(FORWARD)
    assert ep.steps[0] == 1 and not np.array_equal(ep.odometry[0], x0)  # a view, not a stale copy
    row = ep.take([0])
    row.slip[0] = 7.0  # a copy: writable, and the env is untouched
    assert env.core.episode.slip[0, 0] != 7.0
    # the state pickles with the env and continues alike
    env2 = pickle.loads(pickle.dumps(env))
    a = env.step(FORWARD)[0]
    b = env2.step(FORWARD)[0]
    np.testing.assert_array_equal(a, b)


def test_waypoint_arrays_are_sized_by_the_task():
    env = RoverSlipEnv("traverse")
    env.reset(seed=0)
    ep = env.core.episode
    assert ep.waypoints.shape == (1, 3, 2) and ep.n_waypoints[0] == 3
    np.testing.assert_array_equal(ep.goal([0])[0], ep.waypoints[0, 2])


# --- task episode logic -------------------------------------------------------------------


def test_waypoint_advance_and_success():
    wps = np.array([[[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]] * 3)
    n = np.array([3, 3, 3])
    idx = np.array([0, 1, 2])
    seg = np.zeros((3, 2))
    xy = np.array([[1.1, 0.0], [0.0, 0.0], [2.95, 0.1]])  # reaches, far away, reaches the goal
    i, s, ok = advance_waypoints(wps, n, idx, seg, xy, 0.3)
    np.testing.assert_array_equal(i, [1, 1, 2])
    np.testing.assert_array_equal(s, [[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    np.testing.assert_array_equal(ok, [False, False, True])


def test_progress_modes_against_geometry():
    seg0, wp = np.array([[0.0, 0.0]]), np.array([[10.0, 0.0]])
    old = np.array([[2.0, 0.5]])
    # straight along the path: 1 m of progress either way (distance: nearly)
    new = old + [[1.0, 0.0]]
    assert progress_path(old, new, wp, seg0)[0] == pytest.approx(1.0)
    d = np.hypot(8.0, 0.5) - np.hypot(7.0, 0.5)
    assert progress_distance(old, new, wp)[0] == pytest.approx(d)
    # 0.2 m further off the path: -0.2 m (path mode)
    assert progress_path(old, old + [[0.0, 0.2]], wp, seg0)[0] == pytest.approx(-0.2)


def test_soil_keyword_becomes_soil_randomized_base_soil():
    env = RoverSlipEnv("soil_randomized", soil="dry_sand")
    assert env.core.soil is None and [s.name for s in env.core.task.base_soils] == ["dry_sand"]
    _, info = env.reset(seed=0)
    assert info["soil"].startswith("dry_sand")
    env = RoverSlipEnv("soil_randomized", soil=["dry_sand", "hit_lss1"])
    assert [s.name for s in env.core.task.base_soils] == ["dry_sand", "hit_lss1"]
    assert RoverSlipEnv("flat_traction", soil="hit_lss1").core.soil.name == "hit_lss1"


# --- physics-owned motion rules -----------------------------------------------------------


def test_immobilised_rule_on_constructed_twists():
    lever = np.broadcast_to(np.asarray([[x, y, -0.2] for x, y in IARES.hub_xy]), (4, 6, 3))
    w = IARES.max_wheel_rate
    rates = np.full((4, 6), w)
    rates[1] = 0.5 * IMMOBILISED_MIN_COMMAND * w  # barely commanded: not "commanding motion"
    twist = np.zeros((4, 6))
    twist[2, 0] = 2 * IMMOBILISED_SPEED_FRACTION * w * IARES.wheel_radius  # moving at 10 % of the rim
    twist[3, 5] = 0.5  # rad/s yaw on the spot: G still, hubs move
    got = immobilised(twist, lever, rates, IARES.wheel_radius, w)
    np.testing.assert_array_equal(got, [True, False, False, False])


def test_stepper_turning_on_the_spot_is_not_immobilised():
    """Behaviour change (issue 12): the stepper's rule was |V_G| < 0.05 mean rim speed, which
    called a rover skid-turning on the spot immobilised; the one rule counts the hubs."""
    ter = T.flat(size=(6.0, 6.0), cell_size=0.05, origin=(-3.0, -3.0))
    sim = RoverSim(IARES, ter, soils=load_soil("marssim_sand"))
    w = IARES.max_wheel_rate
    st, info = sim.step(sim.initial_state(), np.array([[-w, w, -w, w, -w, w]]), 0.5)
    rim = w * IARES.wheel_radius
    assert np.linalg.norm(info.twist[0, :2]) < 0.05 * rim  # the old rule's "not moving"
    assert abs(info.twist[0, 5]) > 0.05 and not info.immobilised[0]


def test_env_energy_is_the_raw_traction_work():
    """EDRES: the motors' work equals sum |F_t^s R omega| dt with F_t^s = Ft + R_r sign(omega)
    (what the env computed itself before issue 12)."""
    ter = T.slope(8.0, size=(8.0, 4.0))
    sim = RoverSim(IARES, ter, soils=load_soil("dry_sand"))
    om = np.array([[1.0, 0.8, 1.0, 0.8, 0.6, -0.2]]) * IARES.max_wheel_rate
    _, info = sim.step(sim.initial_state(x=2.0), om, 0.5)
    Fts = np.where(info.loaded, raw_traction(info.Ft, info.R_r, om), 0.0)
    want = np.sum(np.abs(Fts * IARES.wheel_radius * om), -1) * 0.5
    np.testing.assert_allclose(rw.motor_energy(info.motor_power, 0.5), want, rtol=1e-12)
    assert want[0] > 0


def test_max_hub_speed_is_the_kinematic_bound():
    R, w, a = IARES.wheel_radius, IARES.max_wheel_rate, 0.01
    s = np.linspace(-1.0, 1.0, 20001)
    om = np.linspace(-w, w, 41)[:, None]
    v = np.abs(hub_speed(s[None], om, R, a))
    assert np.max(v) == pytest.approx(max_hub_speed(R, w, a), rel=1e-12)
    env = RoverSlipEnv("flat_traction")
    slide = env.core.sim.slide_speed
    assert env.core.bounds.v_max == pytest.approx(3.0 * max_hub_speed(R, w, slide), rel=1e-12)
