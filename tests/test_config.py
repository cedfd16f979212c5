"""EnvConfig: one configuration resolved from common.toml -> the task's TOML -> overrides.

Checks every shipped scenario set and the shipped policy's config through the keyword
overrides, the deprecated ``config=`` route (warns, same env), the precedence of the three
layers against the files read independently here, the error messages (file, field, value,
range), the plain round trip ``to_dict`` -> ``resolve`` and the one task registry.
"""

from __future__ import annotations

import json
import shutil
import warnings
from dataclasses import FrozenInstanceError
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import tomllib
import yaml

import rover_slip_env  # noqa: F401  (registers the ids)
from rover_slip_env.envs import ENV_TASKS, TASKS, EnvConfig, RoverSlipEnv, RoverSlipVectorEnv
from rover_slip_env.envs import config as config_mod
from rover_slip_env.envs.config import ConfigError, UnknownKeyError, override_keys
from rover_slip_env.physics import load_rover
from rover_slip_env.tools.evaluate import load_scenario_set, make_env

ROOT = Path(__file__).resolve().parents[1]
ENVS = ROOT / "configs" / "envs"
SETS = sorted(
    [*(ROOT / "configs" / "scenarios").glob("*.toml"), *(ROOT / "train" / "scenarios").glob("*.toml")]
)
POLICY_CONFIG = ROOT / "rover_slip_env" / "assets" / "policy" / "config.yml"


def _ours(record) -> list[str]:
    """Deprecation warnings raised by this package's config (not gymnasium's v0 notice)."""
    return [str(w.message) for w in record if "deprecated" in str(w.message) and "config=" in str(w.message)]


def _tuples(x):
    """A TOML array (nested lists) as the config stores it: nested tuples."""
    return tuple(_tuples(v) for v in x) if isinstance(x, (list, tuple)) else x


def _toml(stem: str) -> dict:
    return tomllib.loads((ENVS / f"{stem}.toml").read_text())


# --- every shipped configuration through the new path ----------------------------------------
def test_every_shipped_scenario_set_builds_through_keyword_overrides():
    assert len(SETS) >= 4, SETS
    n = 0
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        for path in SETS:
            for sc in load_scenario_set(path).scenarios:
                assert "config" not in sc.env_kwargs, (path, sc.name)  # no deprecated route shipped
                env = make_env(sc)
                cfg = env.unwrapped.config
                assert cfg.task == ENV_TASKS[sc.env_id]
                for k, v in sc.env_kwargs.items():  # every scenario keyword reached the config
                    if k == "task_options":
                        for o, x in v.items():
                            assert cfg.task_options[o] == _tuples(x), (sc.name, o)
                    elif k == "max_episode_steps":
                        assert cfg.max_episode_steps == v and env.unwrapped.core.time_limit == v
                    else:
                        assert getattr(cfg, k) == v, (sc.name, k)
                obs, _ = env.reset(seed=sc.seed)
                assert env.observation_space.contains(obs), sc.name
                env.close()
                n += 1
    assert n >= 50, n  # the shipped sets hold ~100 scenarios
    assert _ours(rec) == []


def test_shipped_policy_config_builds_through_keyword_overrides():
    cfg = yaml.safe_load(POLICY_CONFIG.read_text())
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        env = gym.make(cfg["env_id"], **cfg["env_kwargs"])
    assert _ours(rec) == []
    c = env.unwrapped.config
    assert c.obs_mode == cfg["env_kwargs"]["obs_mode"] == "sensors"
    assert c.task == ENV_TASKS[cfg["env_id"]]
    # the policy's observation size is the env's (what model.zip was trained on)
    assert env.observation_space.shape == (15,)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


# --- the deprecated route -----------------------------------------------------------------------
@pytest.mark.parametrize("env_id", ["RoverSlip/FlatTraction-v0", "RoverSlip/CrossSlope-v1"])
def test_deprecated_config_route_warns_and_gives_the_same_env(env_id):
    keys = {"goal_radius": 0.45, "vo_noise_std": 0.02, "tip_roll_deg": 30.0}
    with pytest.warns(DeprecationWarning, match=r"config= is deprecated.*keyword overrides") as rec:
        old = gym.make(env_id, obs_mode="sensors", config=keys)
    assert [w.filename for w in rec if "config=" in str(w.message)] == [__file__]  # the user's line
    new = gym.make(env_id, obs_mode="sensors", **keys)
    assert old.unwrapped.config == new.unwrapped.config
    assert old.unwrapped.config.goal_radius == 0.45
    o1, _ = old.reset(seed=7)
    o2, _ = new.reset(seed=7)
    np.testing.assert_array_equal(o1, o2)
    a = np.full(old.action_space.shape, 0.6, dtype=np.float32)
    np.testing.assert_array_equal(old.step(a)[0], new.step(a)[0])
    # an explicit keyword still beats the deprecated table (the former precedence)
    with pytest.warns(DeprecationWarning):
        both = gym.make(env_id, config={"goal_radius": 0.45}, goal_radius=0.6)
    assert both.unwrapped.config.goal_radius == 0.6


def test_vector_env_takes_the_same_overrides_and_deprecated_route():
    kw = {"dt": 0.25, "reward_weights": {"slip": 0.3}, "task_options": {"goal_distance": [7.0, 7.0]}}
    v = RoverSlipVectorEnv(2, "flat_traction", **kw)
    s = RoverSlipEnv("flat_traction", **kw)
    assert v.config == s.config
    with pytest.warns(DeprecationWarning):
        vd = RoverSlipVectorEnv(
            2, "flat_traction", config={"dt": 0.25}, **{k: kw[k] for k in kw if k != "dt"}
        )
    assert vd.config == v.config


# --- precedence common < task < user -------------------------------------------------------------
def test_override_precedence_common_then_task_then_user():
    common, flat, slope = _toml("common"), _toml("flat_traction"), _toml("slope_climb")
    # [reward] energy: common 0.25, flat_traction overrides it, slope_climb does not
    assert flat["reward"]["energy"] != common["reward"]["energy"]
    assert "energy" not in slope.get("reward", {})
    assert EnvConfig.resolve("slope_climb").reward_weights.energy == common["reward"]["energy"]
    assert EnvConfig.resolve("flat_traction").reward_weights.energy == flat["reward"]["energy"]
    user = EnvConfig.resolve("flat_traction", reward_weights={"energy": 0.125})
    assert user.reward_weights.energy == 0.125
    assert user.reward_weights.slip == flat["reward"]["slip"]  # the other weights keep theirs
    assert user.reward_weights.progress == common["reward"]["progress"]
    # [env]: dt only in common, max_episode_steps only in the task, goal_radius in both (traverse)
    trav = _toml("traverse")
    c = EnvConfig.resolve("traverse")
    assert c.dt == common["env"]["dt"] and c.max_episode_steps == trav["env"]["max_episode_steps"]
    assert c.goal_radius == trav["env"]["goal_radius"] != common["env"]["goal_radius"]
    assert EnvConfig.resolve("traverse", goal_radius=0.9, dt=0.2).goal_radius == 0.9
    # [task] merges key by key: one option overridden, the rest from the task file
    t = EnvConfig.resolve("slope_climb", task_options={"angles_deg": [4.0]}).task_options
    assert t["angles_deg"] == (4.0,)
    assert t["size"] == tuple(slope["task"]["size"]) and t["start"] == tuple(slope["task"]["start"])
    # None keeps the default, except soil (None: the terrain's soil map)
    assert EnvConfig.resolve("slope_climb", dt=None).dt == common["env"]["dt"]
    assert EnvConfig.resolve("slope_climb", soil=None).soil is None
    assert EnvConfig.resolve("slope_climb").soil == slope["env"]["soil"]
    # model: the id's, the keyword, or inside sim_options
    assert gym.make("RoverSlip/SlopeClimb-v1").unwrapped.config.model == "coupled"
    assert gym.make("RoverSlip/SlopeClimb-v1", model="edres").unwrapped.config.model == "edres"
    assert EnvConfig.resolve("slope_climb", sim_options={"model": "coupled"}).model == "coupled"
    with pytest.raises(ConfigError, match="sim_options.model"):
        EnvConfig.resolve("slope_climb", model="edres", sim_options={"model": "coupled"})


# --- errors: file, field, value, range ----------------------------------------------------------
def test_override_errors_name_the_field_value_and_range():
    with pytest.raises(ConfigError) as e:
        EnvConfig.resolve("flat_traction", dt=-1.0)
    assert all(s in str(e.value) for s in ("override", "dt = -1.0", "(0, inf) s")), e.value
    with pytest.raises(ConfigError, match=r"history = 2\.5 is not an integer"):
        EnvConfig.resolve("flat_traction", history=2.5)
    with pytest.raises(ConfigError, match=r"action_mode = 'torque'.*\['wheels', 'skid'\]"):
        EnvConfig.resolve("flat_traction", action_mode="torque")
    with pytest.raises(ConfigError, match=r"soil = \[.dry_sand.\] is a list: only a task that draws"):
        EnvConfig.resolve("flat_traction", soil=["dry_sand"])
    with pytest.raises(UnknownKeyError) as e:
        gym.make("RoverSlip/FlatTraction-v0", goal_raduis=0.4)
    assert isinstance(e.value, TypeError) and isinstance(e.value, ValueError)
    assert "['goal_raduis']" in str(e.value) and "'goal_radius'" in str(e.value)
    with pytest.raises(UnknownKeyError, match=r"task 'flat_traction': unknown option\(s\) \['angles_deg'\]"):
        EnvConfig.resolve("flat_traction", task_options={"angles_deg": [3.0]})
    with pytest.raises(ConfigError, match="unknown task 'flat'; available tasks: flat_traction"):
        EnvConfig.resolve("flat")


def test_nothing_is_half_applied():
    env = RoverSlipEnv("flat_traction", dt=0.25)
    before = env.config
    with pytest.raises(ConfigError):
        env.config.replace(goal_radius=0.5, dt=-1.0)  # one good, one bad value
    assert env.config is before and env.config.goal_radius == _toml("common")["env"]["goal_radius"]
    with pytest.raises(FrozenInstanceError):
        env.config.dt = 1.0
    with pytest.raises(TypeError):
        env.config.task_options["size"] = (1.0, 1.0)
    assert env.config.replace(goal_radius=0.5).goal_radius == 0.5 and env.config.goal_radius != 0.5


@pytest.fixture
def config_copy(tmp_path, monkeypatch):
    """A copy of configs/envs/ the loader reads instead (the file cache cleared around it)."""
    folder = tmp_path / "envs"
    shutil.copytree(ENVS, folder)
    monkeypatch.setattr(config_mod, "env_config_dir", lambda: folder)
    config_mod._read.cache_clear()
    yield folder
    config_mod._read.cache_clear()


@pytest.mark.parametrize(
    "stem, old, new, expect",
    [
        ("common", "dt = 0.5", "dt = -0.5", ["[env]", "dt = -0.5", "(0, inf) s"]),
        ("common", "dt = 0.5", "dtt = 0.5", ["[env]", "unknown key 'dtt'", "'dt'"]),
        ("common", "\n[reward]\n", "\n[rewards]\n", ["unknown table [rewards]", "env, reward, task, sim"]),
        ("common", "progress = 1.0", "progress = 'a'", ["[reward]", "progress = 'a'", "finite number"]),
        ("slope_climb", "ramp_start = 0.0", "ramp_start = 'x'", ["[task]", "ramp_start", "'x'"]),
        ("slope_climb", "\n[task]\n", "\n[task]\nbogus = 1\n", ["[task]", "unknown option(s) ['bogus']"]),
        ("slope_climb", "\n[task]\n", "\n[task\n", ["not valid TOML"]),
    ],
)
def test_file_errors_name_the_file_table_field_and_value(config_copy, stem, old, new, expect):
    f = config_copy / f"{stem}.toml"
    text = f.read_text()
    assert old in text
    f.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError) as e:
        EnvConfig.resolve("slope_climb")
    msg = str(e.value)
    assert str(f) in msg, msg
    for s in expect:
        assert s in msg, (s, msg)


def test_a_missing_default_names_the_common_file(config_copy):
    f = config_copy / "common.toml"
    f.write_text("\n".join(ln for ln in f.read_text().splitlines() if not ln.startswith("history")))
    with pytest.raises(ConfigError, match=r"common\.toml \[env\]: missing key 'history'"):
        EnvConfig.resolve("flat_traction")


# --- plain form and registry -------------------------------------------------------------------
@pytest.mark.parametrize("task", list(TASKS))
def test_to_dict_is_plain_data_that_resolves_back(task):
    cfg = EnvConfig.resolve(task)
    d = cfg.to_dict()
    assert json.loads(json.dumps(d)) == d  # plain data: a YAML/JSON file beside a model
    assert set(d) == {"task", *override_keys()}
    assert EnvConfig.resolve(**d) == cfg
    assert RoverSlipEnv(**d).config == cfg


def test_to_dict_writes_rover_and_soil_objects_as_tables_that_rebuild_them():
    rover = load_rover("exomars")
    cfg = EnvConfig.resolve("soil_randomized", rover=rover, soil=["dry_sand", "hit_lss1"])
    d = json.loads(json.dumps(cfg.to_dict()))
    assert isinstance(d["rover"], dict) and d["rover"]["mass"] == rover.mass
    back = EnvConfig.resolve(**d)
    assert back.rover == rover and back.soil == ("dry_sand", "hit_lss1")


def test_one_task_registry_gives_the_ids_and_the_files():
    files = {p.stem for p in ENVS.glob("*.toml")} - {"common"}
    assert set(TASKS) == files
    for env_id, task in ENV_TASKS.items():
        name, version = env_id.removeprefix("RoverSlip/").rsplit("-", 1)
        assert TASKS[task].__name__ == name and version in ("v0", "v1")
        assert gym.spec(env_id).max_episode_steps == _toml(task)["env"]["max_episode_steps"]
    assert len(ENV_TASKS) == 2 * len(TASKS)


def test_a_scenario_sets_any_override_and_its_own_episode_limit(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(
        '[[scenario]]\nname = "a"\nenv_id = "RoverSlip/FlatTraction-v0"\nseed = 1\n'
        "env_kwargs = { goal_radius = 0.5, max_episode_steps = 37, reward_weights = { slip = 0.0 } }\n"
    )
    (sc,) = load_scenario_set(f).scenarios
    env = make_env(sc)
    cfg = env.unwrapped.config
    assert (cfg.goal_radius, cfg.max_episode_steps, cfg.reward_weights.slip) == (0.5, 37, 0.0)
    assert env.spec.max_episode_steps == 37  # gymnasium's TimeLimit and the env's own limit agree
    f.write_text(f.read_text().replace("goal_radius = 0.5", "goal_radius = -0.5"))
    with pytest.raises(ValueError, match=r"scenario 'a'.*goal_radius = -0\.5.*\(0, inf\) m"):
        make_env(load_scenario_set(f).scenarios[0])


# --- spec.kwargs ----------------------------------------------------------------------------------
def test_spec_kwargs_hold_every_resolved_default_and_rebuild_the_same_env():
    """``gymnasium.spec(id).kwargs`` is the resolved config of the id's TOML layers (read here
    from the files, not from the registration), and a keyword given to make replaces its entry."""
    for env_id, task in ENV_TASKS.items():
        kw = gym.spec(env_id).kwargs
        model = "coupled" if env_id.endswith("-v1") else "edres"
        version = env_id.rsplit("-", 1)[1]
        assert kw["task"] == task and kw["model"] == model and kw["version"] == version
        assert EnvConfig.resolve(**kw) == EnvConfig.resolve(task, version), env_id
        common, own = _toml("common"), _toml(task)
        # a later version's layer (configs/envs/<version>/common.toml, <task>.toml) over both
        vc, vt = (ENVS / version / "common.toml"), (ENVS / version / f"{task}.toml")
        vcommon = tomllib.loads(vc.read_text()) if vc.is_file() else {}
        vown = tomllib.loads(vt.read_text()) if vt.is_file() else {}
        assert version == "v0" or vcommon, version  # v0 has no layer, every later one has
        assert "max_episode_steps" not in kw  # gymnasium's own field (TimeLimit)
        layers = (common, own, vcommon, vown)
        env_keys = {k: v for d in layers for k, v in d.get("env", {}).items()}
        for k, v in env_keys.items():
            if k == "max_episode_steps":
                assert gym.spec(env_id).max_episode_steps == v, env_id
            else:
                assert kw[k] == v, (env_id, k)
        for k, v in {k: v for d in layers for k, v in d.get("reward", {}).items()}.items():
            assert kw["reward_weights"][k] == v, (env_id, k)
    env = gym.make("RoverSlip/SlopeClimb-v0", goal_radius=0.5)
    assert env.spec.kwargs["goal_radius"] == 0.5 and env.unwrapped.config.goal_radius == 0.5
    again = gym.make(env.spec)
    assert again.unwrapped.config == env.unwrapped.config
    # the deprecated table still applies over a registered default that make passes along
    with pytest.warns(DeprecationWarning):
        old = gym.make("RoverSlip/SlopeClimb-v0", config={"goal_radius": 0.45})
    assert old.unwrapped.config.goal_radius == 0.45
