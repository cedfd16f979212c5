"""Traction control on the coupled model with sinkage as state (-v1; issue 11 item 4).

The dig-in trap (terrains/trap_dlr_mars_simulant.toml: a 1.5 m band of the DLR Mars simulant
across flat dry sand, the env's soil map at Earth g) embeds IARES under open loop. The issue
asked that a slip-limited controller cross it on the same seed. It cannot in this model, and
the tests below state why: the coupled model is quasi-static and rate-independent (the wheel
law depends on slip, not on speed; the dig-in relaxes over the distance the rim sweeps, not
over time), so scaling every wheel rate by the same factor only stretches time: the rover
passes through the same states at the same places. A controller that lowers all rates
together when the slip is high therefore ends embedded exactly where open loop does.
"""

import gymnasium as gym
import numpy as np
import pytest

from rover_slip_env.controllers import make_controller
from rover_slip_env.physics import RoverSim, load_rover
from rover_slip_env.physics import terrain as T

TRAP_X0, TRAP_LEN = 4.0, 1.5  # m, the band of terrains/trap_*.toml


def _run(ctrl_spec, immobilised_time=12.0, max_steps=90):
    env = gym.make(
        "RoverSlip/Traverse-v1",
        terrain="trap_dlr_mars_simulant",
        obs_mode="sensors",
        immobilised_time=immobilised_time,
        task_options={
            "start": [3.0, 0.0],
            "start_yaw_deg": [0.0, 0.0],
            "waypoints": [[[8.0, 8.0], [0.0, 0.0]]],
        },
    )
    ctrl = make_controller(ctrl_spec, env)
    obs, info = env.reset(seed=11)
    ctrl.reset(info, obs)
    core = env.unwrapped.core
    xs, sink, cmd = [], [], []
    for _ in range(max_steps):
        a = ctrl.act(obs)
        obs, _, term, trunc, info = env.step(a)
        xs.append(float(core.state.pose[0, 0]))
        sink.append(float(np.max(core.episode.sinkage[0])))
        cmd.append(float(np.mean(np.abs(a))))
        if term or trunc:
            break
    R, dt = float(core.R), float(core.dt)
    env.close()
    return np.array(xs), np.array(sink), np.array(cmd), info, R, dt


@pytest.mark.slow  # ~30 s of CPU: two -v1 episodes
@pytest.mark.filterwarnings("ignore:.*sinkage.*:RuntimeWarning")  # embedded beyond 0.8 R: flagged
def test_dig_in_trap_embeds_open_loop_and_slip_limiting_ends_at_the_same_place():
    x_ol, z_ol, _, info_ol, R, dt = _run("open_loop")
    x_sc, z_sc, cmd_sc, info_sc, _, _ = _run("slip_control[release_s=0]")  # the limiter, no release
    n10 = int(round(10.0 / dt))
    for x, info in ((x_ol, info_ol), (x_sc, info_sc)):
        # embedded: no progress over the last 10 s, stopped at the band, not across it
        assert len(x) > n10 and x[-1] - x[-1 - n10] < 0.01
        assert info["blocked"]
        assert x[-1] < TRAP_X0 + TRAP_LEN  # the body reference point is not past the band
    for z in (z_ol, z_sc):
        assert z[-1] >= 0.5 * R
    # the slip controller did act (it cut the rates to its creeping floor) ...
    assert cmd_sc[-1] < 0.5
    # ... and ended where open loop did: same states at the same places
    assert abs(x_sc[-1] - x_ol[-1]) < 0.01


def test_uniform_rate_scaling_only_stretches_time_in_the_coupled_model():
    """Coupled model with the dig-in state on the sandy-loam trap: the rover at half the
    wheel rates after 2T is where the rover at full rates is after T, in the band, with the
    same dig-in and slip (to the integration's discretisation: 1 % of the distance)."""
    rover = load_rover("iares")
    ter = T.load_terrain("trap_sandy_loam_michigan")
    sim = RoverSim([rover] * 2, ter, model="coupled")
    x0 = 3.0
    st = sim.initial_state(x=x0)
    rates = np.array([[rover.max_wheel_rate] * 6, [0.5 * rover.max_wheel_rate] * 6])
    at_T = None
    for k in range(16):
        st, info = sim.step(st, rates, 1.0)
        if k == 7:
            at_T = (st.pose[0].copy(), st.dig_in[0].copy(), info.slip[0].copy())
    assert TRAP_X0 < at_T[0][0] < TRAP_X0 + TRAP_LEN  # the full-rate rover is in the band
    assert at_T[1].max() > 0.1 * rover.wheel_radius  # ... digging in (dry sand: ~0.1 R)
    assert abs(st.pose[1, 0] - at_T[0][0]) < 0.01 * (at_T[0][0] - x0)
    np.testing.assert_allclose(st.dig_in[1], at_T[1], atol=1e-3)
    np.testing.assert_allclose(info.slip[1], at_T[2], atol=0.03)


TRAPS = ["trap_sandy_loam_michigan", "trap_sandy_loam_lll", "trap_dlr_mars_simulant"]


@pytest.mark.parametrize("name", TRAPS)
def test_trap_terrains_hold_the_band_they_describe(name):
    t = T.load_terrain(name)
    soil = [s.name for s in t.soils]
    assert soil[1] == "wong_" * (not name.startswith("trap_dlr")) + name.removeprefix("trap_")
    probes = ((TRAP_X0 - 0.1, "dry_sand"), (TRAP_X0 + 0.1, soil[1]), (TRAP_X0 + TRAP_LEN + 0.1, "dry_sand"))
    for x, want in probes:
        assert soil[int(t.soil_label(np.array([x]), np.array([0.0]))[0])] == want
