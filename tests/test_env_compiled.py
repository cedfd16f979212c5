"""The env layer's compiled rules (issue 13): each per-row function agrees with its plain
Python form (``f.py_func``, the same definition run by the interpreter), the batched forms
agree with independent numpy formulas, the vector env's rows equal single envs seeded alike
on crater ground, and the trajectory ring buffer keeps the last ``history`` positions."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from rover_slip_env.envs import RoverSlipEnv
from rover_slip_env.envs import actions as A
from rover_slip_env.envs import observations as O
from rover_slip_env.envs import rewards as rw
from rover_slip_env.envs import tasks as T
from rover_slip_env.envs.step_kernel import body_velocity_row

TOL = 1e-12


def _close(a, b):
    np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=TOL, atol=TOL)


def test_reward_and_termination_rows_compiled_equal_plain(rng):
    for _ in range(50):
        p, e, wgt, ms, mz = rng.normal(size=5)
        wgt = abs(wgt) + 1.0
        succ, fail = bool(rng.integers(2)), bool(rng.integers(2))
        out_c, out_p = np.empty(5), np.empty(5)
        rw.reward_terms_row(p, e, wgt, ms, mz, 0.1, 0.5, succ, fail, out_c)
        rw.reward_terms_row.py_func(p, e, wgt, ms, mz, 0.1, 0.5, succ, fail, out_p)
        _close(out_c, out_p)
        w = rng.uniform(0, 3, 5)
        t_c, t_p = np.empty(5), np.empty(5)
        _close(rw.weigh_row(out_c, w, t_c), rw.weigh_row.py_func(out_p, w, t_p))
        _close(t_c, t_p)
        slip, sink, loaded = rng.normal(size=6), rng.uniform(0, 0.05, 6), rng.random(6) < 0.6
        _close(rw.loaded_means_row(slip, sink, loaded), rw.loaded_means_row.py_func(slip, sink, loaded))
        power = rng.normal(size=6) * 50
        _close(rw.motor_energy_row(power, 0.5), rw.motor_energy_row.py_func(power, 0.5))
        roll, pitch = rng.normal(size=2) * 0.5
        reach = rng.random(6) < 0.7
        tip = rw.tipped_row(roll, pitch, reach, 0.6, 0.5)
        assert tip == rw.tipped_row.py_func(roll, pitch, reach, 0.6, 0.5)
        flags = tuple(bool(x) for x in rng.random(4) < 0.3)
        steps, lim = int(rng.integers(0, 20)), int(rng.integers(0, 15))
        assert rw.termination_row(*flags, steps, lim) == rw.termination_row.py_func(*flags, steps, lim)


def test_batched_rewards_against_numpy_formulas(rng):
    n = 9
    slip, sink, loaded = rng.normal(size=(n, 6)), rng.uniform(0, 0.05, (n, 6)), rng.random((n, 6)) < 0.6
    loaded[0] = False  # no loaded wheel: means are 0
    nl = np.maximum(loaded.sum(-1), 1)
    ms, mz = rw.loaded_means(slip, sink, loaded)
    _close(ms, np.sum(np.abs(slip) * loaded, -1) / nl)
    _close(mz, np.sum(sink * loaded, -1) / nl)
    power = rng.normal(size=(n, 6))
    _close(rw.motor_energy(power, 0.25), np.abs(power).sum(-1) * 0.25)
    stall = rng.uniform(0, 3, n)
    imm = rng.random(n) < 0.5
    _close(rw.stall_time(stall, imm, 0.5), np.where(imm, stall + 0.5, 0.0))
    roll, pitch, reach = rng.normal(size=n), rng.normal(size=n), rng.random((n, 6)) < 0.6
    np.testing.assert_array_equal(
        rw.tipped(roll, pitch, reach, 0.7, 0.4), (abs(roll) > 0.7) | (abs(pitch) > 0.4) | (reach.sum(-1) < 3)
    )


def test_task_rows_compiled_equal_plain_and_geometry(rng):
    for _ in range(50):
        o, nw, wp, s0 = rng.normal(size=(4, 2)) * 3
        c = T.progress_path_row(*o, *nw, *wp, *s0)
        assert c == pytest.approx(T.progress_path_row.py_func(*o, *nw, *wp, *s0), abs=TOL)
        # path progress = advance along the unit segment direction minus the cross-track growth
        u = (wp - s0) / np.linalg.norm(wp - s0)
        def cross(a, b):
            return a[0] * b[1] - a[1] * b[0]

        e_old, e_new = abs(cross(u, o - s0)), abs(cross(u, nw - s0))
        assert c == pytest.approx(np.dot(nw - o, u) - (e_new - e_old), abs=1e-9)
        d = T.progress_distance_row(*o, *nw, *wp)
        assert d == pytest.approx(T.progress_distance_row.py_func(*o, *nw, *wp), abs=TOL)
        assert d == pytest.approx(np.linalg.norm(wp - o) - np.linalg.norm(wp - nw), abs=1e-12)
    wps = np.array([[1.0, 0.0], [2.0, 0.0]])
    for fn in (T.advance_waypoints_row, T.advance_waypoints_row.py_func):
        seg = np.zeros(2)
        assert fn(wps, 2, 0, seg, 1.1, 0.0, 0.3) == (1, False) and seg.tolist() == [1.0, 0.0]
        assert fn(wps, 2, 1, seg, 1.1, 0.0, 0.3) == (1, False)
        assert fn(wps, 2, 1, seg, 2.0, 0.2, 0.3) == (1, True)


def test_observation_row_compiled_equals_plain(rng):
    low = np.full(39, -2.0, np.float32)
    high = np.full(39, 2.0, np.float32)
    for code, d in ((0, 39), (1, 15), (2, 21), (3, 17), (4, 23)):
        for _ in range(20):
            roll, pitch, yaw = rng.normal(size=3)
            v, rel, vo = rng.normal(size=3), rng.normal(size=2) * 3, rng.normal(size=3)
            six = [rng.normal(size=6) for _ in range(6)]
            out_c, out_p = np.empty(d, np.float32), np.empty(d, np.float32)
            args = (code, roll, pitch, yaw, v, rel, six[0], six[1], six[2], six[3], six[4], vo, six[5])
            rel_vo = rng.normal(size=2) * 3  # the VO goal estimate (codes 3, 4)
            cc = O.observation_row(*args, low[:d], high[:d], out_c, rel_vo)
            cp = O.observation_row.py_func(*args, low[:d], high[:d], out_p, rel_vo)
            assert cc == cp
            np.testing.assert_allclose(out_c, out_p, rtol=1e-6, atol=1e-7)  # float32
            # independent: heading, goal distance and bearing (wrapped into [-pi, pi))
            ref = [roll, pitch, np.sin(yaw), np.cos(yaw)]
            bearing = (np.arctan2(rel[1], rel[0]) - yaw + np.pi) % (2 * np.pi) - np.pi
            k = 7 if code == 0 else 13
            ref_goal = [np.hypot(*rel), bearing]
            np.testing.assert_allclose(out_c[:4], np.clip(ref, -2, 2), rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(out_c[k : k + 2], np.clip(ref_goal, -2, 2), rtol=1e-6, atol=1e-6)
            if code >= 3:  # the VO goal estimate: the last two values
                b_vo = (np.arctan2(rel_vo[1], rel_vo[0]) - yaw + np.pi) % (2 * np.pi) - np.pi
                ref_vo = np.clip([np.hypot(*rel_vo), b_vo], -2, 2)
                np.testing.assert_allclose(out_c[d - 2 :], ref_vo, rtol=1e-6, atol=1e-6)
            # clipping: reported exactly when an unclipped value lies outside the bounds
            wide, out_w = np.full(d, 1e30, np.float32), np.empty(d, np.float32)
            assert not O.observation_row(*args, -wide, wide, out_w, rel_vo)
            assert cc == bool(np.any(np.abs(out_w) > 2.0))
            np.testing.assert_array_equal(out_c, np.clip(out_w, -2, 2))
    vo_c, vo_p = np.empty(3), np.empty(3)
    v, noise = rng.normal(size=3), rng.normal(size=3)
    O.vo_velocity_row(v, noise, 0.01, 0.05, 0.02, vo_c)
    O.vo_velocity_row.py_func(v, noise, 0.01, 0.05, 0.02, vo_p)
    _close(vo_c, vo_p)
    _close(vo_c, v + np.r_[0.01 + 0.05 * np.abs(v[:2]), 0.02] * noise)


def test_body_velocity_and_skid_rows_against_numpy(rng):
    for _ in range(20):
        tw, o, c = rng.normal(size=6), rng.normal(size=3), rng.normal(size=3)
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        out, ref = np.empty(3), np.empty(3)
        body_velocity_row(tw, o, c, q, out)
        vb = tw[:3] + np.cross(tw[3:], o - c)
        ref[:2], ref[2] = (q.T @ vb)[:2], (q.T @ tw[3:])[2]
        _close(out, ref)
        a0, a1 = rng.uniform(-1, 1, 2)
        om_c, om_p = np.empty(6), np.empty(6)
        A.skid_wheel_rates_row(a0, a1, 0.3, 2.0, 0.5, 0.1, 3.0, om_c)
        A.skid_wheel_rates_row.py_func(a0, a1, 0.3, 2.0, 0.5, 0.1, 3.0, om_p)
        _close(om_c, om_p)
        left, right = (a0 * 0.3 - a1 * 2.0 * 0.25) / 0.1, (a0 * 0.3 + a1 * 2.0 * 0.25) / 0.1
        s = min(1.0, 3.0 / max(abs(left), abs(right)))
        _close(om_c, np.array([left, right] * 3) * s)


@pytest.mark.filterwarnings("ignore:.*out of date.*:DeprecationWarning")
def test_vector_rows_equal_single_envs_on_crater_ground():
    """Each sub-env of the native vector env equals a single env seeded alike (obs, rewards,
    terminations, infos) over 20 steps on the crater_field DEM, to 1e-12 (they are equal)."""
    n, kw = 3, {"terrain": "crater_field", "task_options": {"start": [2.0, 2.0]}}
    venv = gym.make_vec("RoverSlip/FlatTraction-v0", n, vectorization_mode="vector_entry_point", **kw)
    singles = [gym.make("RoverSlip/FlatTraction-v0", **kw) for _ in range(n)]
    vo, _ = venv.reset(seed=7)
    so = [e.reset(seed=7 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_allclose(vo, np.stack(so), rtol=0, atol=TOL)
    rng = np.random.default_rng(3)
    for _ in range(20):
        a = rng.uniform(-0.2, 1.0, (n, 6)).astype(np.float32)
        vo, vr, vte, vtr, vinfo = venv.step(a)
        for i, e in enumerate(singles):
            o, r, te, tr, info = e.step(a[i])
            np.testing.assert_allclose(vo[i], o, rtol=0, atol=TOL)
            assert abs(vr[i] - r) <= TOL and vte[i] == te
            assert abs(vinfo["reward_terms"]["progress"][i] - info["reward_terms"]["progress"]) <= TOL
            np.testing.assert_allclose(vinfo["pose"][i], info["pose"], rtol=0, atol=TOL)
            if te or tr:  # the vector env resets it on its next step (NEXT_STEP autoreset)
                e.reset()
    venv.close()


def test_trajectory_ring_buffer_keeps_the_last_history_positions():
    env = RoverSlipEnv("flat_traction", history=3)
    env.reset(seed=0)
    origins = []
    core = env.core
    origins.append(core.episode.placement.origin[0].copy())
    for _ in range(4):
        env.step(np.ones(6, np.float32))
        origins.append(core.episode.placement.origin[0].copy())
    np.testing.assert_array_equal(core.trajectory(0), np.array(origins[-3:]))
    np.testing.assert_array_equal(core.render_data(0).trajectory, np.array(origins[-3:]))
    env.reset(seed=1)
    assert core.trajectory(0).shape == (1, 3)
    venv = gym.make_vec("RoverSlip/FlatTraction-v0", num_envs=2, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    assert venv.unwrapped.core.trajectory(1).shape == (0, 3)  # no render mode: none kept


def test_the_stepper_leaves_its_input_state_unchanged():
    """The core reads the pose before the step from the state it passed to RoverSim.step
    (no copy), so the stepper must return a new state rather than step in place."""
    env = RoverSlipEnv("flat_traction")
    env.reset(seed=0)
    core = env.core
    state = core.state
    before = state.pose.copy(), state.time.copy()
    new, _ = core.sim.step(state, np.full((1, 6), core.w_max), core.dt)
    np.testing.assert_array_equal(state.pose, before[0])
    np.testing.assert_array_equal(state.time, before[1])
    assert not np.array_equal(new.pose, before[0])
