"""The policy retrained on the coupled model (issue 11), shipped beside the -v0 one under
rover_slip_env/assets/policy_v1/: it loads without unpickling, reads the -v1 sensors (with the
six axle torques), drives its task, and its RESULTS.md states the budget its config.yml records."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")
yaml = pytest.importorskip("yaml")

import gymnasium as gym  # noqa: E402
from _helpers import policy_drive_distance  # noqa: E402

import rover_slip_env  # noqa: E402, F401

POLICY_DIR = Path(__file__).resolve().parents[1] / "rover_slip_env" / "assets" / "policy_v1"


@pytest.fixture(scope="module")
def cfg():
    if not (POLICY_DIR / "model.zip").exists():
        pytest.skip("no -v1 policy shipped under rover_slip_env/assets/policy_v1/")
    return yaml.safe_load((POLICY_DIR / "config.yml").read_text())


# its chattering gait brakes a wheel past the dig-in cap for a few steps of most episodes
# (RESULTS.md, "outside model"): flagged and warned, which is not this test's subject
@pytest.mark.filterwarnings("ignore::rover_slip_env.envs.OutsideModelWarning")
def test_v1_policy_loads_reads_the_torques_and_climbs(cfg):
    from rover_slip_env.controllers import make_controller

    assert cfg["env_id"] == "RoverSlip/SlopeClimb-v1" and cfg["env_kwargs"]["obs_mode"] == "sensors"
    assert (POLICY_DIR / "vecnormalize.npz").exists() and not (POLICY_DIR / "vecnormalize.pkl").exists()
    ctrl = make_controller(f"{cfg['algo']}:{POLICY_DIR / 'model.zip'}")
    assert ctrl.obs_rms is not None
    env = gym.make(cfg["env_id"], obs_mode=ctrl.obs_mode, action_mode=ctrl.action_mode)
    assert env.observation_space.shape == (21,)  # 15 sensors + the six axle torques
    # it drives up the slope, slowly (its gait climbs 6 m in 126-179 s: RESULTS.md)
    assert policy_drive_distance(ctrl, env, steps=60) > 0.3


def test_v1_results_state_the_recorded_budget(cfg):
    text = (POLICY_DIR / "RESULTS.md").read_text()
    steps = int(cfg["num_timesteps"])
    assert f"{steps:,}" in text  # the env-step count the run's config.yml records
