"""train/train.py (zoo-format hyperparameters, native vector env adapter, VecNormalize,
checkpoints, --resume) and the shipped policy under rover_slip_env/assets/policy/."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
yaml = pytest.importorskip("yaml")

import gymnasium as gym  # noqa: E402
from _helpers import policy_drive_distance  # noqa: E402

import rover_slip_env  # noqa: E402, F401

ROOT = Path(__file__).resolve().parents[1]
POLICY_DIR = ROOT / "rover_slip_env" / "assets" / "policy"
ENV_ID = "RoverSlip/SlopeClimb-v0"


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def tr():
    return _load("rover_slip_train", ROOT / "train" / "train.py")


# short episodes keep the evaluations cheap; the rest is the shipped SlopeClimb entry
SHORT = ["--env-kwargs", "max_episode_steps=40"]
QUIET = ["--no-progress-bar", "-v", "0", "--eval-episodes", "2", "--n-eval-envs", "2"]


# --- hyperparameter loader ------------------------------------------------------------------
@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_shipped_hyperparams_load(tr, algo):
    hp, key = tr.load_hyperparams(algo, ENV_ID)
    assert key == ENV_ID and hp["env_kwargs"] == {"obs_mode": "sensors"}
    assert isinstance(hp["n_timesteps"], int) and hp["n_timesteps"] > 0
    kw = tr.build_model_kwargs(algo, hp, gym.spaces.Box(-1, 1, (6,)))
    assert kw["policy_kwargs"]["net_arch"] == [64, 64]
    hp2, key2 = tr.load_hyperparams(algo, "RoverSlip/FlatTraction-v0")
    assert key2 == "default" and "n_envs" in hp2


def _write(tmp_path, entry):
    p = tmp_path / "hp.yml"
    p.write_text(yaml.safe_dump({"default": {"n_timesteps": 100, **entry}}))
    return p


def test_loader_rejects_unknown_keys(tr, tmp_path):
    with pytest.raises(tr.HyperparamsError, match=r"unknown hyperparameter\(s\) for ppo: \['learnin_rate'\]"):
        tr.load_hyperparams("ppo", ENV_ID, _write(tmp_path, {"learnin_rate": 1e-3}))
    with pytest.raises(tr.HyperparamsError, match="buffer_size"):  # a SAC key is unknown to PPO
        tr.load_hyperparams("ppo", ENV_ID, _write(tmp_path, {"buffer_size": 1000}))
    with pytest.raises(tr.HyperparamsError, match=r"policy_kwargs: unknown key\(s\) \['net_arc'\]"):
        tr.load_hyperparams("ppo", ENV_ID, _write(tmp_path, {"policy_kwargs": {"net_arc": [8]}}))
    with pytest.raises(tr.HyperparamsError, match="unknown activation 'sigmoid2'"):
        tr.load_hyperparams("ppo", ENV_ID, _write(tmp_path, {"policy_kwargs": {"activation_fn": "sigmoid2"}}))
    with pytest.raises(tr.HyperparamsError, match="expected an integer"):
        tr.load_hyperparams("ppo", ENV_ID, _write(tmp_path, {"n_steps": 12.5}))
    with pytest.raises(tr.HyperparamsError, match="--hyperparams.*unknown.*'gama'"):
        tr.load_hyperparams("ppo", ENV_ID, None, {"gama": 0.9})


def test_loader_never_evaluates_strings(tr, tmp_path):
    marker = tmp_path / "PWNED"
    code = f"__import__('pathlib').Path({str(marker)!r}).touch()"
    for entry in (
        {"learning_rate": code},
        {"n_envs": code},
        {"policy_kwargs": code},
        {"policy_kwargs": "dict(net_arch=[64, 64])"},
        {"normalize": code},
        {"policy_kwargs": {"activation_fn": code}},
        {"policy": code},
        {"clip_range": code},
    ):
        with pytest.raises(tr.HyperparamsError):
            tr.load_hyperparams("ppo", ENV_ID, _write(tmp_path, entry))
    # env kwargs and --hyperparams values are parsed as YAML: a code string stays a string
    kv = tr.parse_key_values(
        [f"obs_mode={code}", "task_options={angles_deg: [5.0]}", "x=1e-3"], "--env-kwargs"
    )
    assert kv["obs_mode"] == code and kv["task_options"] == {"angles_deg": [5.0]}
    with pytest.raises(tr.HyperparamsError):
        tr.load_hyperparams("ppo", ENV_ID, None, tr.parse_key_values([f"gamma={code}"], "--hyperparams"))
    # python-object YAML tags are refused by safe_load
    p = tmp_path / "tag.yml"
    p.write_text("default:\n  n_timesteps: !!python/object/apply:os.getcwd []\n")
    with pytest.raises(tr.HyperparamsError, match="tag.yml.*could not determine a constructor"):
        tr.load_hyperparams("ppo", ENV_ID, p)
    assert not marker.exists()
    # the plain-YAML forms are accepted and mapped through the whitelists
    hp, _ = tr.load_hyperparams(
        "ppo",
        ENV_ID,
        _write(
            tmp_path,
            {"learning_rate": "lin_3e-4", "n_envs": "4", "policy_kwargs": {"activation_fn": "nn.ReLU"}},
        ),
    )
    import torch

    kw = tr.build_model_kwargs("ppo", hp)
    assert kw["policy_kwargs"]["activation_fn"] is torch.nn.ReLU
    assert kw["learning_rate"](1.0) == pytest.approx(3e-4) and kw["learning_rate"](0.5) == pytest.approx(
        1.5e-4
    )
    assert hp["n_envs"] == 4


def test_episode_metrics_against_a_hand_count(tr):
    """Two envs; env 0 ends after 3 steps (3-4-5 path legs), env 1 never moves."""
    acc = tr.EpisodeMetrics(2)
    poses0 = [(0.0, 0.0, 0.0), (3.0, 4.0, 0.0), (3.0, 4.0, 1.0), (6.0, 8.0, 0.0)]
    out = []
    for k, p in enumerate(poses0):
        infos = [
            {
                "pose": np.array(p),
                "energy": 10.0 * (k + 1),
                "mean_slip": 0.1 * k,
                "max_sinkage": [0.01, 0.03, 0.02, 0.0][k],
                "is_success": k == 3,
            },
            {"pose": np.zeros(3), "energy": 1.0, "mean_slip": 0.5, "max_sinkage": 0.0},
        ]
        out += acc.update(infos, [k == 3, False])
    assert len(out) == 1
    m = out[0]
    assert m["path_length"] == pytest.approx(10.0)  # 5 + 0 + 5
    assert m["energy_per_m"] == pytest.approx((10 + 20 + 30 + 40) / 10.0)
    assert m["mean_slip"] == pytest.approx((0 + 0.1 + 0.2 + 0.3) / 4)
    assert m["max_sinkage"] == 0.03 and m["is_success"] == 1.0
    # after the end env 0 starts afresh: its first pose is not a path leg from the old episode
    out = acc.update([{"pose": np.array([100.0, 0, 0])}, {"pose": np.zeros(3)}], [True, True])
    assert out[0]["path_length"] == 0.0 and np.isnan(out[0]["energy_per_m"])
    assert out[1]["path_length"] == 0.0 and out[1]["mean_slip"] == pytest.approx(0.5 * 4 / 5)
    # an env built with info="lean" (is_success and termination only): success, nothing made up
    out = acc.update([{"is_success": True, "termination": "success"}, {"is_success": False}], [True, False])
    assert out == [{"is_success": 1.0}]


# --- the gymnasium -> SB3 vector adapter ------------------------------------------------------
def test_native_adapter_matches_dummy_vec_env():
    """Same-step autoreset, terminal_observation and TimeLimit.truncated as SB3's DummyVecEnv
    over seeded single envs, step for step."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rover_slip_env.wrappers.sb3 import GymVecToSB3, make_vec_env

    kw = {"obs_mode": "sensors", "max_episode_steps": 7}
    nat, kind = make_vec_env(ENV_ID, 3, kw, "native")
    assert kind == "native" and isinstance(nat, GymVecToSB3)
    dum = DummyVecEnv([lambda: gym.make(ENV_ID, **kw)] * 3)
    nat.seed(5)
    dum.seed(5)
    o1, o2 = nat.reset(), dum.reset()
    np.testing.assert_allclose(o1, o2, rtol=0, atol=1e-6)
    rng = np.random.default_rng(0)
    n_done = 0
    for _ in range(20):
        a = rng.uniform(-1, 1, (3, 6)).astype(np.float32)
        o1, r1, d1, i1 = nat.step(a)
        o2, r2, d2, i2 = dum.step(a)
        np.testing.assert_allclose(o1, o2, atol=1e-6)
        np.testing.assert_allclose(r1, r2, atol=1e-6)
        np.testing.assert_array_equal(d1, d2)
        for x, y, d in zip(i1, i2, d1, strict=True):
            assert x["is_success"] == y["is_success"]
            if d:
                n_done += 1
                np.testing.assert_allclose(x["terminal_observation"], y["terminal_observation"], atol=1e-6)
                assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
    assert n_done >= 3
    nat.close()
    dum.close()


# --- training, checkpoints, resume ------------------------------------------------------------
def _cfg(run):
    return yaml.safe_load((run / "config.yml").read_text())


def test_ppo_train_checkpoint_resume(tr, tmp_path, capsys):
    from stable_baselines3 import PPO

    common = ["--algo", "ppo", "--env", ENV_ID, "-f", str(tmp_path), *QUIET]
    hp = ["--hyperparams", "n_envs=4", "n_steps=128", "batch_size=256", "n_epochs=2"]
    run = tr.main(
        [*common, *hp, *SHORT, "-n", "1024", "--save-freq", "512", "--eval-freq", "512", "--seed", "3"]
    )
    for f in ("model.zip", "vecnormalize.npz", "config.yml", "evaluations.npz", "monitor.csv"):
        assert (run / f).exists(), f
    assert not list(run.rglob("*.pkl")) and not list(run.rglob("*.tmp"))  # pickle-free, no leftovers
    assert (run / "checkpoints" / "rl_model_512_steps.zip").exists()
    assert (run / "checkpoints" / "rl_model_vecnormalize_1024_steps.npz").exists()
    assert (run / "best" / "best_model.zip").exists() and (run / "best" / "vecnormalize.npz").exists()
    events = list((run / "tb").glob("PPO_1/events.out.tfevents.*"))
    assert events
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tags = EventAccumulator(str(events[0])).Reload().Tags()["scalars"]
    assert {"rover/energy_per_m", "rover/mean_slip", "rover/is_success"} <= set(tags), tags
    cfg = _cfg(run)
    assert cfg["algo"] == "ppo" and cfg["env_id"] == ENV_ID and cfg["seed"] == 3
    assert cfg["env_kwargs"] == {"obs_mode": "sensors", "max_episode_steps": 40}
    assert cfg["hyperparams"]["n_envs"] == 4 and cfg["num_timesteps"] == 1024 and cfg["status"] == "finished"
    assert "--save-freq" in cfg["argv"] and cfg["versions"]["stable_baselines3"]
    with np.load(run / "vecnormalize.npz", allow_pickle=False) as vn:
        assert vn["obs_rms.mean"].shape == (15,) and float(vn["obs_rms.count"]) > 1000

    # killed during later saves: the final model is gone, the 1024-step zip is 0 bytes, a
    # 1536-step zip is truncated and a 2000-step one has no statistics. --resume skips all
    # three (naming each and why) and continues from the newest complete set, 512 steps.
    ck = run / "checkpoints"
    (run / "model.zip").unlink()
    (ck / "rl_model_1024_steps.zip").write_bytes(b"")
    good = (ck / "rl_model_512_steps.zip").read_bytes()
    (ck / "rl_model_1536_steps.zip").write_bytes(good[: len(good) // 2])
    (ck / "rl_model_vecnormalize_1536_steps.npz").write_bytes(
        (ck / "rl_model_vecnormalize_512_steps.npz").read_bytes()
    )
    (ck / "rl_model_2000_steps.zip").write_bytes(good)
    capsys.readouterr()
    run2 = tr.main(["--resume", str(run), "-n", "2048", *QUIET])
    err = capsys.readouterr().err
    assert "skipping the checkpoint at 2000 steps" in err and "no VecNormalize statistics" in err
    # (half a zip: no readable central directory, or only the one of policy.pth inside it)
    assert (
        "skipping the checkpoint at 1536 steps" in err and "rl_model_1536_steps.zip: no 'data' inside" in err
    )
    assert "skipping the checkpoint at 1024 steps" in err and "empty (0 bytes)" in err
    (ck / "rl_model_1536_steps.zip").unlink()
    (ck / "rl_model_2000_steps.zip").unlink()
    assert run2 == run
    model = PPO.load(run / "model.zip")
    assert model.num_timesteps == 2048  # continued from 512, not restarted (a restart ends at 1536)
    assert (run / "checkpoints" / "rl_model_1024_steps.zip").exists()  # 512 + 512: counting continued
    assert (run / "checkpoints" / "rl_model_2048_steps.zip").exists()
    cfg = _cfg(run)
    assert cfg["num_timesteps"] == 2048 and [h["from_step"] for h in cfg["history"]] == [0, 512]
    # the saved zip does not need this script (the lin_ schedule is SB3's LinearSchedule)
    code = f"from stable_baselines3 import PPO; print(PPO.load({str(run / 'model.zip')!r}).num_timesteps)"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, check=True
    )
    assert out.stdout.strip() == "2048"
    ev = np.load(run / "evaluations.npz")
    assert list(ev["timesteps"]) == [512, 1024, 1536, 2048]  # the pre-resume history is kept
    assert (run / "resume_512.monitor.csv").exists()  # the first session's monitor.csv is not overwritten
    assert len((run / "monitor.csv").read_text().splitlines()) > 2
    # a total that is not a whole number of rollouts (512 steps): the run ends AT it (SB3 alone
    # would end at 2560), and the bar counts the whole run, from the resumed step
    capsys.readouterr()
    tr.main(["--resume", str(run), "-n", "2300", "--eval-freq", "-1", "-v", "0"])
    assert PPO.load(run / "model.zip").num_timesteps == 2300
    bar = capsys.readouterr().err.replace("\r", "\n")
    assert "2300/2300" in bar and "2560" not in bar


@pytest.mark.slow  # ~2.5 min on 2 cores; PPO's checkpoint and --resume stay in the default run
def test_sac_train_checkpoint_resume(tr, tmp_path):
    from stable_baselines3 import SAC

    hp = ["--hyperparams", "n_envs=4", "learning_starts=256", "batch_size=64", "buffer_size=4000"]
    args = ["--algo", "sac", "--env", ENV_ID, "-f", str(tmp_path), *QUIET, *hp, *SHORT]
    run = tr.main([*args, "-n", "1024", "--save-freq", "512", "--eval-freq", "-1", "--no-tensorboard"])
    ck = run / "checkpoints"
    for f in (
        "rl_model_512_steps.zip",
        "rl_model_vecnormalize_512_steps.npz",
        "rl_model_replay_buffer_512_steps.pkl",
    ):
        assert (ck / f).exists(), f
    assert (
        (run / "model.zip").exists()
        and (run / "vecnormalize.npz").exists()
        and (run / "replay_buffer.pkl").exists()
    )
    # resume from the final model (the most advanced state) up to 1536 steps; the replay
    # buffer is a pickle: loaded only with trust_pickle
    tr.main(["--resume", str(run), "-n", "1536", *QUIET], trust_pickle=True)
    model = SAC.load(run / "model.zip")
    assert model.num_timesteps == 1536
    model.load_replay_buffer(run / "replay_buffer.pkl")
    assert model.replay_buffer.size() == 1536 // 4  # the buffer came back with the checkpoint


def test_seed_makes_runs_repeatable(tr, tmp_path):
    from stable_baselines3 import PPO

    args = ["--algo", "ppo", "--env", ENV_ID, *QUIET, *SHORT, "-n", "256", "--eval-freq", "-1",
            "--save-freq", "-1", "--no-tensorboard", "--seed", "11",
            "--hyperparams", "n_envs=2", "n_steps=64", "batch_size=64", "n_epochs=1"]  # fmt: skip
    a = tr.main([*args, "-f", str(tmp_path / "a")])
    b = tr.main([*args, "-f", str(tmp_path / "b")])
    pa = PPO.load(a / "model.zip").policy.state_dict()
    pb = PPO.load(b / "model.zip").policy.state_dict()
    for k in pa:
        np.testing.assert_array_equal(pa[k].numpy(), pb[k].numpy())


def test_resume_without_run_fails_clearly(tr, tmp_path):
    with pytest.raises(FileNotFoundError, match="no run of ppo"):
        tr.main(["--resume", "--algo", "ppo", "--env", ENV_ID, "-f", str(tmp_path), *QUIET])


def test_failed_start_leaves_no_run_folder(tr, tmp_path, capsys):
    with pytest.raises(ValueError, match="dt"):
        tr.main(["--env", ENV_ID, "-f", str(tmp_path), "--env-kwargs", "dt=-1", *QUIET])
    assert not (tmp_path / "ppo").exists() or not list((tmp_path / "ppo").iterdir())
    # an empty folder left by an older version is skipped by --resume, with a message
    (tmp_path / "ppo" / "RoverSlip-SlopeClimb-v0_1").mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match="no run of ppo"):
        tr.main(["--resume", "--algo", "ppo", "--env", ENV_ID, "-f", str(tmp_path), *QUIET])
    assert "skipping" in capsys.readouterr().err


def test_algo_choices_are_the_shipped_yamls(tr):
    shipped = sorted(p.stem for p in (ROOT / "train" / "hyperparams").glob("*.yml"))
    action = next(a for a in tr.build_parser()._actions if a.dest == "algo")
    assert sorted(action.choices) == shipped


def test_cli_user_error_is_one_line_exit_2(tmp_path):
    r = subprocess.run(
        [sys.executable, str(ROOT / "train" / "train.py"), "-f", str(tmp_path), "--env-kwargs", "dt=-1"],
        capture_output=True, text=True, cwd=tmp_path, timeout=300,
        env={**os.environ, "PYTHONPATH": str(ROOT)},  # this checkout's package
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("train/train.py: error:") and "dt" in lines[0]
    assert not (tmp_path / "ppo").exists() or not list((tmp_path / "ppo").iterdir())


# --- the shipped policy ---------------------------------------------------------------------
def test_shipped_policy_loads_and_runs():
    model = POLICY_DIR / "model.zip"
    if not model.exists():
        pytest.skip("no policy shipped under rover_slip_env/assets/policy/")
    cfg = yaml.safe_load((POLICY_DIR / "config.yml").read_text())
    assert (POLICY_DIR / "vecnormalize.npz").exists() and not (POLICY_DIR / "vecnormalize.pkl").exists()
    from rover_slip_env.controllers import make_controller

    ctrl = make_controller(f"{cfg['algo']}:{model}")
    assert ctrl.obs_rms is not None  # the VecNormalize statistics beside it were found
    kw = {k: v for k, v in cfg["env_kwargs"].items() if k not in ("obs_mode", "action_mode")}
    env = gym.make(cfg["env_id"], obs_mode=ctrl.obs_mode, action_mode=ctrl.action_mode, **kw)
    assert policy_drive_distance(ctrl, env) > 0.3  # it drives up the slope


def test_demo_with_the_shipped_policy_drives_its_own_task(tmp_path):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("matplotlib")
    from rover_slip_env.tools.demo import policy_path, run_demo

    if not policy_path().is_file():
        pytest.skip("no policy shipped")
    s = run_demo(out=tmp_path / "p.png", steps=20, seed=3, progress=False, policy=policy_path())
    assert s["env_id"] == "RoverSlip/SlopeClimb-v0" and s["controller"].startswith("ppo:")
    assert s["steps"] == 20 and s["distance_m"] > 0.2  # it drives, not stalls
    assert (tmp_path / "p.png").stat().st_size > 10_000
    with pytest.raises(FileNotFoundError, match="does not exist"):
        run_demo(out=None, policy=tmp_path / "missing.zip")


@pytest.mark.slow  # ~25 s: rl_zoo3's own start-up
def test_rl_zoo3_trains_from_the_shipped_yaml_with_gym_packages(tmp_path):
    """rl_zoo3 drives the envs with the same YAML (``--gym-packages rover_slip_env``): its
    training runs, and the model it saves loads and was trained on the YAML's env_kwargs."""
    pytest.importorskip("rl_zoo3")
    from stable_baselines3 import PPO

    cmd = [
        sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", ENV_ID,
        "--gym-packages", "rover_slip_env", "-conf", str(ROOT / "train" / "hyperparams" / "ppo.yml"),
        "-n", "128", "--hyperparams", "n_envs:2", "n_steps:64", "batch_size:64", "n_epochs:1",
        "--env-kwargs", "max_episode_steps:20", "obs_mode:'sensors'", "--eval-freq", "-1",
        "-f", str(tmp_path / "logs"), "--seed", "1",
    ]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    run = tmp_path / "logs" / "ppo" / f"{ENV_ID.replace('/', '-')}_1"
    model = PPO.load(run / f"{ENV_ID.replace('/', '-')}.zip")
    assert model.num_timesteps == 128 and model.observation_space.shape == (15,)  # the sensors obs
