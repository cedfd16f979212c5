"""Train a Stable-Baselines3 agent on a RoverSlip/* environment (rl-baselines3-zoo style).

    python train/train.py --algo ppo --env RoverSlip/SlopeClimb-v0
    python train/train.py --algo ppo --env RoverSlip/SlopeClimb-v0 --env-kwargs obs_mode=sensors \\
        --n-timesteps 300000 --seed 0 --log-folder logs
    python train/train.py --resume logs/ppo/RoverSlip-SlopeClimb-v0_1     # continue a run
    python train/train.py --resume --algo ppo --env RoverSlip/SlopeClimb-v0  # its latest run

Hyperparameters come from ``train/hyperparams/<algo>.yml`` (rl-baselines3-zoo's format): a
mapping keyed by env id, with a ``default`` entry for ids not listed. Each entry holds the
zoo's special keys ``n_envs``, ``n_timesteps``, ``policy``, ``normalize`` (bool or a mapping
of VecNormalize keywords), ``env_kwargs`` (mapping) and ``policy_kwargs`` (a plain YAML
mapping), plus the algorithm's constructor keywords (``learning_rate``, ``n_steps``,
``batch_size``, ``gamma``, ...). Strings are NEVER evaluated as Python: ``policy_kwargs`` must
be a mapping (``net_arch: [64, 64]``, ``activation_fn: tanh`` looked up in an explicit
whitelist), schedules are ``lin_<float>`` (linear decay to 0, the zoo's notation), numbers may
be written ``3.0e-4``, ``!!float 1e6`` or ``"1e6"``. Unknown keys and ill-typed values raise
:class:`HyperparamsError` naming them.

Every run gets a folder ``<log-folder>/<algo>/<env id with / as ->_<k>`` holding:

* ``model.zip`` (final), ``vecnormalize.pkl`` (its VecNormalize statistics) and
  ``config.yml`` (the resolved hyperparameters, env id, env kwargs, seed, versions, argv);
* ``best/best_model.zip`` + ``best/vecnormalize.pkl`` + ``best/config.yml``: the best model of
  the EvalCallback (run on a separate env seeded apart from the training env, the same
  episodes at every evaluation);
* ``evaluations.npz`` (EvalCallback), ``monitor.csv`` (training episodes; a resumed session
  writes ``resume_<step>.monitor.csv``, so no history is overwritten), ``tb/`` (TensorBoard);
* ``checkpoints/rl_model_<steps>_steps.zip`` with ``rl_model_vecnormalize_<steps>_steps.pkl``
  (and the replay buffer for off-policy algorithms): periodic, and on Ctrl-C / SIGTERM.

``--resume`` reloads the most advanced checkpoint (or final model) of a run folder with its
VecNormalize statistics and replay buffer and continues counting timesteps
(``reset_num_timesteps=False``) up to ``n_timesteps`` (``--n-timesteps`` may raise it); the
saved ``config.yml`` is authoritative for everything else. The environments restart their
episodes (reseeded with ``seed + step``); a ``lin_`` schedule is evaluated against the new
total, so raising ``--n-timesteps`` on resume raises the learning rate again (an interrupted
run resumed with its own n_timesteps keeps the schedule continuous).

``--env-kwargs`` is merged into the entry's ``env_kwargs`` (rl_zoo3's ``--env-kwargs``
replaces them). The same YAML files drive rl_zoo3 unchanged::

    python -m rl_zoo3.train --algo ppo --env RoverSlip/SlopeClimb-v0 --gym-packages rover_slip_env \
        -conf train/hyperparams/ppo.yml

RoverSlip ids are trained on their native vector env (one batched stepper for all
``n_envs`` rovers) through :class:`rover_slip_env.wrappers.sb3.GymVecToSB3`, an adapter from
gymnasium's NEXT_STEP autoreset vector API to SB3's VecEnv (same-step reset,
``terminal_observation``, ``TimeLimit.truncated``); other ids use SB3's DummyVecEnv /
SubprocVecEnv (``--vec-env``).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import math
import os
import platform
import re
import shlex
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

HERE = Path(__file__).resolve().parent
DEFAULT_HYPERPARAMS_DIR = HERE / "hyperparams"
#: algorithms this script knows; ``--algo`` offers those with a shipped YAML (ALGOS)
KNOWN_ALGOS = ("ppo", "sac", "a2c", "td3")
ALGOS = tuple(a for a in KNOWN_ALGOS if (DEFAULT_HYPERPARAMS_DIR / f"{a}.yml").exists())
CHECKPOINT_PREFIX = "rl_model"
PROG = "train/train.py"

__all__ = [
    "ACTIVATIONS",
    "ALGOS",
    "HyperparamsError",
    "build_model_kwargs",
    "latest_checkpoint",
    "load_hyperparams",
    "main",
    "parse_key_values",
    "validate_hyperparams",
]


class HyperparamsError(ValueError):
    """A hyperparameter file or override is invalid (unknown key, wrong type, code string)."""


class _NoAliasLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses anchors / aliases (``&a`` / ``*a``): an alias bomb of a
    few hundred bytes expands to gigabytes; hyperparameter files never need them."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            ev = self.peek_event()
            raise HyperparamsError(
                f"{getattr(self, 'name', '<yaml>')}: line {ev.start_mark.line + 1}: YAML aliases "
                f"(*{ev.anchor}) are not allowed in hyperparameter files; write the value out"
            )
        return super().compose_node(parent, index)


def safe_yaml_load(stream, name: str = "<yaml>"):
    """``yaml.safe_load`` without aliases; syntax errors become HyperparamsError naming ``name``."""
    loader = _NoAliasLoader(stream)
    loader.name = name
    try:
        return loader.get_single_data()
    except yaml.YAMLError as e:
        raise HyperparamsError(f"{name}: not valid YAML: {e}") from None
    finally:
        loader.dispose()


#: allowed ranges of numeric hyperparameters: key -> (low, low inclusive, high, high inclusive)
#: (the same key in policy_kwargs / normalize uses the entry prefixed ``policy_kwargs.`` /
#: ``normalize.``). Bounds are SB3's domains (learning rate > 0, ...) plus sizes that keep a run
#: inside the memory of one machine (n_steps x n_envs <= 1e7 samples, buffer_size <= 1e7).
RANGES: dict[str, tuple[float, bool, float, bool]] = {
    "n_envs": (1, True, 1024, True),
    "n_timesteps": (1, True, 1e11, True),
    "learning_rate": (0.0, False, 1.0, True),
    "gamma": (0.0, False, 1.0, True),
    "gae_lambda": (0.0, True, 1.0, True),
    "sde_sample_freq": (-1, True, 1e7, True),
    "stats_window_size": (1, True, 1e6, True),
    "n_steps": (1, True, 1e7, True),
    "batch_size": (1, True, 1e7, True),
    "n_epochs": (1, True, 1e4, True),
    "clip_range": (0.0, False, 10.0, True),
    "clip_range_vf": (0.0, False, 1e6, True),
    "target_kl": (0.0, False, 1e3, True),
    "ent_coef": (0.0, True, 1e3, True),
    "vf_coef": (0.0, True, 1e3, True),
    "max_grad_norm": (0.0, False, 1e6, True),
    "rms_prop_eps": (0.0, False, 1.0, True),
    "buffer_size": (1, True, 1e7, True),
    "learning_starts": (0, True, 1e9, True),
    "tau": (0.0, False, 1.0, True),
    "gradient_steps": (-1, True, 1e5, True),
    "noise_std": (0.0, True, 1e3, True),
    "target_update_interval": (1, True, 1e9, True),
    "policy_delay": (1, True, 1e6, True),
    "target_policy_noise": (0.0, True, 1e3, True),
    "target_noise_clip": (0.0, True, 1e3, True),
    "policy_kwargs.net_arch": (1, True, 4096, True),  # units per layer
    "policy_kwargs.log_std_init": (-20.0, True, 5.0, True),
    "policy_kwargs.n_critics": (1, True, 16, True),
    "policy_kwargs.clip_mean": (0.0, False, 1e3, True),
    "normalize.clip_obs": (0.0, False, 1e6, True),
    "normalize.clip_reward": (0.0, False, 1e9, True),
    "normalize.gamma": (0.0, False, 1.0, True),
    "normalize.epsilon": (0.0, False, 1.0, True),
}
MAX_NET_LAYERS = 16
MAX_ROLLOUT = 10_000_000  # n_steps x n_envs


def _range_text(lo, lo_in, hi, hi_in) -> str:
    return f"{'[' if lo_in else '('}{lo:g}, {hi:g}{']' if hi_in else ')'}"


def _check_range(key: str, value: float, where: str, shown: Any = None) -> None:
    r = RANGES.get(key)
    if r is None:
        return
    lo, lo_in, hi, hi_in = r
    ok = (value >= lo if lo_in else value > lo) and (value <= hi if hi_in else value < hi)
    if not ok:
        _fail(
            where, f"{shown if shown is not None else value!r} is outside the allowed range {_range_text(*r)}"
        )


# ============================================================================================
# Hyperparameter schema: every accepted key and the kind of value it takes.
# ============================================================================================
_NUM = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")
_LIN = re.compile(r"^lin_([+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?)$")

#: activation_fn names (policy_kwargs) -> torch.nn class name; nothing else is accepted.
ACTIVATIONS = {
    "tanh": "Tanh",
    "relu": "ReLU",
    "elu": "ELU",
    "leaky_relu": "LeakyReLU",
    "gelu": "GELU",
    "silu": "SiLU",
    "selu": "SELU",
}
#: optimizer_class names (policy_kwargs) -> torch.optim class name.
OPTIMIZERS = {"adam": "Adam", "adamw": "AdamW", "rmsprop": "RMSprop", "sgd": "SGD"}
#: policy names accepted per algorithm family.
POLICIES = ("MlpPolicy", "MultiInputPolicy")
NOISE_TYPES = ("normal", "ornstein-uhlenbeck")

# keys that are not constructor keywords of the algorithm (handled by this script, as in the zoo)
SPECIAL = {
    "n_envs": "int+",
    "n_timesteps": "int+",
    "policy": "policy",
    "normalize": "normalize",
    "env_kwargs": "mapping",
    "policy_kwargs": "policy_kwargs",
}
_COMMON = {
    "learning_rate": "schedule",
    "gamma": "unit",
    "use_sde": "bool",
    "sde_sample_freq": "int",
    "stats_window_size": "int+",
}
_ON_POLICY = {
    **_COMMON,
    "n_steps": "int+",
    "gae_lambda": "unit",
    "ent_coef": "float",
    "vf_coef": "float",
    "max_grad_norm": "float",
    "normalize_advantage": "bool",
}
_OFF_POLICY = {
    **_COMMON,
    "buffer_size": "int+",
    "learning_starts": "int",
    "batch_size": "int+",
    "tau": "unit",
    "train_freq": "train_freq",
    "gradient_steps": "int",
    "optimize_memory_usage": "bool",
    "n_steps": "int+",
    "noise_type": "noise_type",  # zoo keys for the action noise (TD3, SAC)
    "noise_std": "float",
}
ALGO_KEYS: dict[str, dict[str, str]] = {
    "ppo": {
        **_ON_POLICY,
        "batch_size": "int+",
        "n_epochs": "int+",
        "clip_range": "schedule",
        "clip_range_vf": "schedule?",
        "target_kl": "float?",
    },
    "a2c": {**_ON_POLICY, "rms_prop_eps": "float", "use_rms_prop": "bool"},
    "sac": {
        **_OFF_POLICY,
        "ent_coef": "ent_coef",
        "target_update_interval": "int+",
        "target_entropy": "target_entropy",
        "use_sde_at_warmup": "bool",
    },
    "td3": {
        **{k: v for k, v in _OFF_POLICY.items() if k not in ("use_sde", "sde_sample_freq")},
        "policy_delay": "int+",
        "target_policy_noise": "float",
        "target_noise_clip": "float",
    },
}
POLICY_KWARGS = {
    "net_arch": "net_arch",
    "activation_fn": "activation",
    "ortho_init": "bool",
    "log_std_init": "float",
    "full_std": "bool",
    "use_expln": "bool",
    "squash_output": "bool",
    "share_features_extractor": "bool",
    "n_critics": "int+",
    "clip_mean": "float",
    "normalize_images": "bool",
    "optimizer_class": "optimizer",
    "optimizer_kwargs": "optimizer_kwargs",
}
NORMALIZE_KEYS = {
    "norm_obs": "bool",
    "norm_reward": "bool",
    "clip_obs": "float",
    "clip_reward": "float",
    "gamma": "unit",
    "epsilon": "float",
}


def _fail(where: str, msg: str):
    raise HyperparamsError(f"{where}: {msg}")


def _is_code_like(s: str) -> bool:
    return any(c in s for c in "()[]{}") or "__" in s or "lambda" in s


def _number(v: Any, where: str) -> float:
    if isinstance(v, bool):
        _fail(where, f"expected a number, got the boolean {v!r}")
    if isinstance(v, (int, float)):
        f = float(v)
    elif isinstance(v, str) and _NUM.match(v.strip()):
        f = float(v.strip())  # a numeric literal such as "1e6" (parsed, never evaluated)
    else:
        hint = " (strings are never evaluated as Python)" if isinstance(v, str) and _is_code_like(v) else ""
        _fail(where, f"expected a number, got {v!r}{hint}")
    if not math.isfinite(f):
        _fail(where, f"must be finite, got {v!r}")
    return f


def _int(v: Any, where: str, positive: bool = False) -> int:
    f = _number(v, where)
    if f != int(f):
        _fail(where, f"expected an integer, got {v!r}")
    i = int(f)
    if positive and i <= 0:
        _fail(where, f"must be > 0, got {v!r}")
    if not positive and i < -1:
        _fail(where, f"must be >= -1, got {v!r}")
    return i


def _check_value(kind: str, v: Any, where: str) -> Any:
    """Validate one value of ``kind``; returns its canonical plain-YAML form."""
    if kind.endswith("?"):
        if v is None:
            return None
        kind = kind[:-1]
    if kind == "int":
        return _int(v, where)
    if kind == "int+":
        return _int(v, where, positive=True)
    if kind == "float":
        return _number(v, where)
    if kind == "unit":
        f = _number(v, where)
        if not 0.0 <= f <= 1.0:
            _fail(where, f"must lie in [0, 1], got {v!r}")
        return f
    if kind == "bool":
        if not isinstance(v, bool):
            _fail(where, f"expected true or false, got {v!r}")
        return v
    if kind == "schedule":
        if isinstance(v, str) and _LIN.match(v.strip()):
            return v.strip()
        if isinstance(v, str) and not _NUM.match(v.strip()):
            hint = " (strings are never evaluated as Python)" if _is_code_like(v) else ""
            _fail(where, f"expected a number or 'lin_<float>' (linear schedule), got {v!r}{hint}")
        return _number(v, where)
    if kind == "policy":
        if v not in POLICIES:
            _fail(
                where, f"expected one of {list(POLICIES)}, got {v!r} (custom policy classes are not imported)"
            )
        return v
    if kind == "noise_type":
        if v not in NOISE_TYPES:
            _fail(where, f"expected one of {list(NOISE_TYPES)}, got {v!r}")
        return v
    if kind == "train_freq":
        if isinstance(v, (list, tuple)):
            if len(v) != 2 or v[1] not in ("step", "episode"):
                _fail(where, f"expected an integer or [integer, 'step' | 'episode'], got {v!r}")
            return [_int(v[0], where, positive=True), v[1]]
        return _int(v, where, positive=True)
    if kind == "ent_coef":
        if isinstance(v, str) and (v == "auto" or re.match(r"^auto_[0-9.eE+-]+$", v)):
            if v != "auto":
                _number(v[5:], where)
            return v
        return _number(v, where)
    if kind == "target_entropy":
        if v == "auto":
            return v
        return _number(v, where)
    if kind == "mapping":
        if not isinstance(v, Mapping):
            _fail(where, f"expected a YAML mapping, got {v!r}")
        _check_plain(v, where)
        return dict(v)
    if kind == "normalize":
        if isinstance(v, bool):
            return v
        if isinstance(v, str):
            _fail(
                where,
                f"expected true/false or a YAML mapping of VecNormalize keywords, got the string {v!r} "
                "(strings are never evaluated as Python; write e.g. "
                "`normalize: {norm_obs: true, norm_reward: false}`)",
            )
        if not isinstance(v, Mapping):
            _fail(where, f"expected true/false or a mapping, got {v!r}")
        return _check_mapping(v, NORMALIZE_KEYS, where, "normalize.")
    if kind == "policy_kwargs":
        if isinstance(v, str):
            _fail(
                where,
                f"must be a YAML mapping, not the string {v!r} (strings are never evaluated as Python; "
                "write e.g. `policy_kwargs: {net_arch: [64, 64], activation_fn: tanh}`)",
            )
        if not isinstance(v, Mapping):
            _fail(where, f"expected a YAML mapping, got {v!r}")
        return _check_mapping(v, POLICY_KWARGS, where, "policy_kwargs.")
    if kind == "net_arch":
        if isinstance(v, Mapping):
            bad = set(v) - {"pi", "vf", "qf"}
            if bad:
                _fail(where, f"unknown net_arch key(s) {sorted(bad)}; allowed: ['pi', 'qf', 'vf']")
            return {
                k: [_int(x, f"{where}.{k}", positive=True) for x in _as_list(v[k], f"{where}.{k}")] for k in v
            }
        return [_int(x, where, positive=True) for x in _as_list(v, where)]
    if kind == "activation":
        name = _torch_name(v, where)
        if name not in ACTIVATIONS:
            _fail(where, f"unknown activation {v!r}; allowed: {sorted(ACTIVATIONS)}")
        return name
    if kind == "optimizer":
        name = _torch_name(v, where)
        if name not in OPTIMIZERS:
            _fail(where, f"unknown optimizer {v!r}; allowed: {sorted(OPTIMIZERS)}")
        return name
    if kind == "optimizer_kwargs":
        if not isinstance(v, Mapping):
            _fail(where, f"expected a YAML mapping, got {v!r}")
        out = {}
        for k, x in v.items():
            if isinstance(x, bool):
                out[str(k)] = x
            elif isinstance(x, (list, tuple)):
                out[str(k)] = [_number(e, f"{where}.{k}") for e in x]
            else:
                out[str(k)] = _number(x, f"{where}.{k}")
        return out
    raise AssertionError(f"unhandled kind {kind!r}")  # pragma: no cover


def _as_list(v, where):
    if not isinstance(v, (list, tuple)):
        _fail(where, f"expected a list of layer sizes, got {v!r}")
    return list(v)


def _torch_name(v, where) -> str:
    if not isinstance(v, str):
        _fail(where, f"expected a name, got {v!r}")
    s = v.strip()
    for prefix in ("torch.nn.", "nn.", "th.nn.", "torch.optim.", "th.optim.", "optim."):
        if s.startswith(prefix):
            s = s[len(prefix) :]
    s = s.lower()
    return {"leakyrelu": "leaky_relu"}.get(s, s)


def _check_plain(v: Any, where: str) -> None:
    """Only plain YAML data (no Python objects can come from safe_load anyway)."""
    if isinstance(v, Mapping):
        for k, x in v.items():
            if not isinstance(k, str):
                _fail(where, f"mapping keys must be strings, got {k!r}")
            _check_plain(x, f"{where}.{k}")
    elif isinstance(v, (list, tuple)):
        for i, x in enumerate(v):
            _check_plain(x, f"{where}[{i}]")
    elif not (v is None or isinstance(v, (str, int, float, bool))):
        _fail(where, f"unsupported value {v!r}")


def _check_mapping(m: Mapping, schema: Mapping[str, str], where: str, prefix: str = "") -> dict[str, Any]:
    unknown = sorted(set(map(str, m)) - set(schema))
    if unknown:
        _fail(where, f"unknown key(s) {unknown}; allowed: {sorted(schema)}")
    out = {k: _check_value(schema[k], m[k], f"{where}.{k}") for k in m}
    for k, v in out.items():
        _ranges_of(f"{prefix}{k}", v, f"{where}.{k}", m[k])
    return out


def _ranges_of(key: str, v: Any, where: str, shown: Any) -> None:
    """Range checks of one validated value (numbers, lin_ schedules, net_arch widths)."""
    if key == "policy_kwargs.net_arch":
        layers = {"": v} if isinstance(v, list) else v
        for sub, widths in layers.items():
            w = f"{where}.{sub}" if sub else where
            if len(widths) > MAX_NET_LAYERS:
                _fail(w, f"{len(widths)} layers is outside the allowed range [0, {MAX_NET_LAYERS}]")
            for x in widths:
                _check_range(key, x, w, x)
        return
    if isinstance(v, str) and _LIN.match(v):
        _check_range(key, float(_LIN.match(v).group(1)), where, v)
    elif isinstance(v, str) and v.startswith("auto_"):
        f = float(v[5:])
        if not f > 0:
            _fail(where, f"{v!r}: the initial value after auto_ must be > 0")
    elif isinstance(v, (int, float)) and not isinstance(v, bool):
        _check_range(key, v, where, shown)


def validate_hyperparams(algo: str, hp: Mapping[str, Any], where: str = "hyperparams") -> dict[str, Any]:
    """Check every key and value of one hyperparameter entry of ``algo``; returns it in a
    canonical plain-YAML form (numbers parsed, no objects). Raises :class:`HyperparamsError`
    naming unknown keys (and listing the allowed ones) or ill-typed values."""
    algo = algo.lower()
    if algo not in ALGO_KEYS:
        raise HyperparamsError(f"unknown algorithm {algo!r}; allowed: {list(ALGOS)}")
    if not isinstance(hp, Mapping):
        raise HyperparamsError(f"{where}: expected a mapping of hyperparameters, got {hp!r}")
    schema = {**SPECIAL, **ALGO_KEYS[algo]}
    unknown = sorted(set(map(str, hp)) - set(schema))
    if unknown:
        raise HyperparamsError(
            f"{where}: unknown hyperparameter(s) for {algo}: {unknown}; allowed: {sorted(schema)}"
        )
    out = {k: _check_value(schema[k], hp[k], f"{where}.{k}") for k in hp}
    for k, v in out.items():
        _ranges_of(k, v, f"{where}.{k}", hp[k])
    if "n_steps" in out and algo in ("ppo", "a2c"):
        n = int(out["n_steps"]) * int(out.get("n_envs", 1))
        if n > MAX_ROLLOUT:
            _fail(
                f"{where}.n_steps", f"n_steps x n_envs = {n:g} samples is outside the allowed range [1, 1e7]"
            )
    if "noise_std" in out and "noise_type" not in out:
        raise HyperparamsError(f"{where}: noise_std needs noise_type ({list(NOISE_TYPES)})")
    return out


def load_hyperparams(
    algo: str,
    env_id: str,
    path: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> tuple[dict[str, Any], str]:
    """The validated hyperparameters of ``env_id`` (or the ``default`` entry) in the zoo-format
    YAML file ``path`` (default ``train/hyperparams/<algo>.yml``), with ``overrides`` applied
    on top. Returns ``(hyperparams, entry_key)``."""
    algo = algo.lower()
    if algo not in ALGOS:
        raise HyperparamsError(f"unknown algorithm {algo!r}; allowed: {list(ALGOS)}")
    path = Path(path) if path is not None else DEFAULT_HYPERPARAMS_DIR / f"{algo}.yml"
    if not path.exists():
        raise HyperparamsError(f"hyperparameter file {path} does not exist")
    with open(path, encoding="utf-8") as fh:
        data = safe_yaml_load(fh, str(path))  # plain data only: no Python objects, no aliases
    if not isinstance(data, Mapping):
        raise HyperparamsError(f"{path}: expected a mapping of env id -> hyperparameters")
    if env_id in data:
        key = env_id
    elif "default" in data:
        key = "default"
    else:
        raise HyperparamsError(
            f"{path}: no entry for {env_id!r} and no 'default' entry; entries: {sorted(data)}"
        )
    hp = dict(data[key] or {})
    hp = validate_hyperparams(algo, hp, f"{path}[{key}]")
    if overrides:
        hp.update(validate_hyperparams(algo, overrides, "--hyperparams"))
    if "n_timesteps" not in hp:
        raise HyperparamsError(f"{path}[{key}]: n_timesteps is required (or pass --n-timesteps)")
    return hp, key


def parse_key_values(items: Sequence[str] | None, where: str) -> dict[str, Any]:
    """``["a=1", "b=[1, 2]", "c={x: 1}", "d=sensors"]`` -> dict, values parsed with
    ``yaml.safe_load`` (plain data: numbers, booleans, null, strings, lists, mappings)."""
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise HyperparamsError(f"{where}: {item!r} must be key=value")
        k, v = item.split("=", 1)
        k = k.strip()
        if not k.isidentifier():
            raise HyperparamsError(f"{where}: {k!r} is not a valid key")
        out[k] = safe_yaml_load(v, f"{where} {k}") if v.strip() else ""
        _check_plain(out[k], f"{where}.{k}")
    return out


# ============================================================================================
# From validated hyperparameters to SB3 objects
# ============================================================================================
def _schedule(v):
    """``lin_<x>`` -> SB3's LinearSchedule from x to 0 (picklable by reference: a saved model
    loads without this script); a number stays a number."""
    if isinstance(v, str):
        from stable_baselines3.common.utils import LinearSchedule

        return LinearSchedule(float(_LIN.match(v).group(1)), 0.0, 1.0)
    return float(v)


def build_model_kwargs(algo: str, hp: Mapping[str, Any], action_space=None) -> dict[str, Any]:
    """Constructor keywords of the SB3 algorithm (schedules, activation / optimizer classes,
    action noise built here, from names only)."""
    import torch as th

    kw = {k: v for k, v in hp.items() if k not in SPECIAL and k not in ("noise_type", "noise_std")}
    for key in ("learning_rate", "clip_range", "clip_range_vf"):
        if key in kw and kw[key] is not None:
            kw[key] = _schedule(kw[key])
    if isinstance(kw.get("train_freq"), list):
        kw["train_freq"] = tuple(kw["train_freq"])
    pk = dict(hp.get("policy_kwargs") or {})
    if "activation_fn" in pk:
        pk["activation_fn"] = getattr(th.nn, ACTIVATIONS[pk["activation_fn"]])
    if "optimizer_class" in pk:
        pk["optimizer_class"] = getattr(th.optim, OPTIMIZERS[pk["optimizer_class"]])
    if pk:
        kw["policy_kwargs"] = pk
    if "noise_type" in hp:
        from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

        n = int(np.prod(action_space.shape))
        std = float(hp.get("noise_std", 0.1)) * np.ones(n)
        cls = NormalActionNoise if hp["noise_type"] == "normal" else OrnsteinUhlenbeckActionNoise
        kw["action_noise"] = cls(mean=np.zeros(n), sigma=std)
    return kw


def normalize_kwargs(hp: Mapping[str, Any]) -> dict[str, Any] | None:
    """VecNormalize keywords, or None when ``normalize`` is off (the zoo passes gamma)."""
    norm = hp.get("normalize", False)
    if norm is False:
        return None
    kw = {} if norm is True else dict(norm)
    if "gamma" in hp and "gamma" not in kw:
        kw["gamma"] = hp["gamma"]
    return kw


# ============================================================================================
# gymnasium VectorEnv (NEXT_STEP autoreset) -> SB3 VecEnv
# ============================================================================================
def make_vec_env(env_id: str, n_envs: int, env_kwargs: Mapping[str, Any], vec_env: str = "auto"):
    """The training / evaluation VecEnv (:func:`rover_slip_env.wrappers.sb3.make_vec_env`)."""
    from rover_slip_env.wrappers.sb3 import make_vec_env as _make_vec_env

    return _make_vec_env(env_id, n_envs, env_kwargs, vec_env)


def __getattr__(name):  # lazy: importing this module does not import SB3
    if name == "GymVecToSB3":
        from rover_slip_env.wrappers.sb3 import GymVecToSB3

        return GymVecToSB3
    raise AttributeError(name)


# ============================================================================================
# Callbacks
# ============================================================================================
class EpisodeMetrics:
    """Per-env accumulators of the domain metrics of a training run, fed with each vector step's
    ``infos`` and ``dones`` (the env's info keys, docs/envs.md "Info"): when an env's episode
    ends, :meth:`update` returns its metrics

    ============== ====== ==========================================================
    key            unit   meaning
    ============== ====== ==========================================================
    energy_per_m   J/m    motor work of the episode / horizontal path length driven
    mean_slip      -      mean over the episode's steps of the loaded wheels' mean slip
    max_sinkage    m      largest loaded-wheel sinkage seen in the episode
    path_length    m      horizontal path length of the body reference point
    is_success     0/1    the task's success flag at the episode's end
    ============== ====== ==========================================================

    ``energy_per_m`` is NaN for an episode that did not move (no path); an env built with
    ``info="lean"`` reports ``is_success`` only. The path is summed
    from ``info["pose"]``; SB3's auto-reset hands the last step's info of an ended episode to
    this step, so the reset pose never enters the path.
    """

    def __init__(self, n_envs: int):
        self.n = int(n_envs)
        self.energy = np.zeros(self.n)
        self.path = np.zeros(self.n)
        self.slip = np.zeros(self.n)
        self.steps = np.zeros(self.n, dtype=np.int64)
        self.sink = np.zeros(self.n)
        self.last = [None] * self.n

    def update(self, infos, dones) -> list[dict[str, float]]:
        done_metrics = []
        for i, (info, done) in enumerate(zip(infos, dones, strict=True)):
            pose = np.asarray(info.get("pose", (np.nan, np.nan, 0.0)), dtype=float)
            if self.last[i] is not None:
                self.path[i] += float(np.hypot(*(pose[:2] - self.last[i][:2])))
            self.last[i] = pose
            self.energy[i] += float(info.get("energy", 0.0))
            self.slip[i] += float(info.get("mean_slip", 0.0))
            self.sink[i] = max(self.sink[i], float(info.get("max_sinkage", 0.0)))
            self.steps[i] += 1
            if done and "pose" not in info:  # an env built with info="lean": success only
                done_metrics.append({"is_success": float(bool(info.get("is_success", False)))})
            elif done:
                path = self.path[i]
                done_metrics.append(
                    {
                        "energy_per_m": self.energy[i] / path if path > 0 else float("nan"),
                        "mean_slip": self.slip[i] / self.steps[i],
                        "max_sinkage": self.sink[i],
                        "path_length": path,
                        "is_success": float(bool(info.get("is_success", False))),
                    }
                )
                self.energy[i] = self.path[i] = self.slip[i] = self.sink[i] = 0.0
                self.steps[i] = 0
                self.last[i] = None  # the next info is the first step of a new episode
        return done_metrics


def _callbacks():
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

    class SaveVecNormalize(BaseCallback):
        """On a new best model: the model, its VecNormalize statistics (npz) and config, each
        written atomically."""

        def __init__(self, folder: Path, config: Mapping[str, Any]):
            super().__init__()
            self.folder, self.config = Path(folder), config

        def _on_step(self) -> bool:
            save_state(self.model, self.folder, "best_model.zip", "vecnormalize.npz", None)
            _write_config(
                self.folder / "config.yml", {**self.config, "num_timesteps": int(self.model.num_timesteps)}
            )
            return True

    class SeededEvalCallback(EvalCallback):
        """EvalCallback that reseeds its env before every evaluation: the same episodes each
        time, so the learning curve compares like with like."""

        def __init__(self, *args, eval_seed: int, npz_path: Path | None = None, **kwargs):
            super().__init__(*args, **kwargs)
            self.eval_seed = int(eval_seed)
            # EvalCallback keeps its history only with a log_path and writes it in place: it
            # gets a scratch file, and npz_path is written here, atomically
            self.npz_path = npz_path
            if npz_path is not None:
                self.log_path = str(Path(npz_path).with_name(".evaluations.scratch.npz"))

        def _on_step(self) -> bool:
            evaluating = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
            if evaluating:
                self.eval_env.seed(self.eval_seed)
            go_on = super()._on_step()
            if evaluating and self.npz_path is not None:
                import io

                from rover_slip_env.serialization import atomic_write

                buf = io.BytesIO()
                extra = {"successes": self.evaluations_successes} if self.evaluations_successes else {}
                np.savez(
                    buf,
                    timesteps=self.evaluations_timesteps,
                    results=self.evaluations_results,
                    ep_lengths=self.evaluations_length,
                    **extra,
                )
                atomic_write(self.npz_path, buf.getvalue())
            return go_on

        def restore(self, npz: Path, upto: int) -> None:
            """Reload the history of ``npz`` (evaluations up to ``upto`` steps) after a resume."""
            if not npz.exists():
                return
            d = np.load(npz, allow_pickle=False)
            keep = d["timesteps"] <= upto
            self.evaluations_timesteps = [int(t) for t in d["timesteps"][keep]]
            self.evaluations_results = [list(r) for r in d["results"][keep]]
            self.evaluations_length = [list(r) for r in d["ep_lengths"][keep]]
            if "successes" in d.files and len(d["successes"]):
                self.evaluations_successes = [list(r) for r in d["successes"][keep]]
            if self.evaluations_results:
                self.best_mean_reward = float(max(np.mean(r) for r in self.evaluations_results))

    class WallTimeLimit(BaseCallback):
        """Stop training (cleanly: the final model is saved) after ``seconds`` of wall time."""

        def __init__(self, seconds: float):
            super().__init__()
            self.seconds = float(seconds)
            self.t0 = time.monotonic()
            self.hit = False

        def _on_training_start(self) -> None:
            self.t0 = time.monotonic()

        def _on_step(self) -> bool:
            if time.monotonic() - self.t0 >= self.seconds:
                self.hit = True
                return False
            return True

    class StopAtTotal(BaseCallback):
        """Stop when ``num_timesteps`` reaches ``total`` (SB3 itself finishes the rollout it is
        in, overshooting by up to n_steps x n_envs; the partial rollout is not trained on)."""

        def __init__(self, total: int):
            super().__init__()
            self.total = int(total)

        def _on_step(self) -> bool:
            return self.model.num_timesteps < self.total

    class TotalProgressBar(BaseCallback):
        """A tqdm bar over the run's whole n_timesteps, starting at the resumed step."""

        def __init__(self, total: int):
            super().__init__()
            self.total = int(total)
            self.bar = None

        def _on_training_start(self) -> None:
            from tqdm.auto import tqdm

            n = int(self.model.num_timesteps)
            self.bar = tqdm(total=self.total, initial=min(n, self.total), unit="step", desc=PROG)

        def _on_step(self) -> bool:
            if self.bar is not None:
                self.bar.update(max(0, min(int(self.model.num_timesteps), self.total) - self.bar.n))
            return True

        def _on_training_end(self) -> None:
            if self.bar is not None:
                self.bar.close()

    class DomainMetrics(BaseCallback):
        """TensorBoard scalars ``rover/<key>`` of :class:`EpisodeMetrics` (energy per metre,
        mean slip, max sinkage, path length, success), averaged over the episodes that ended
        since the last log dump (SB3's ``logger.record_mean``)."""

        def _on_training_start(self) -> None:
            self.acc = EpisodeMetrics(self.training_env.num_envs)

        def _on_step(self) -> bool:
            for m in self.acc.update(self.locals["infos"], self.locals["dones"]):
                for k, v in m.items():
                    if np.isfinite(v):
                        self.logger.record_mean(f"rover/{k}", v)
            return True

    return SaveVecNormalize, SeededEvalCallback, WallTimeLimit, StopAtTotal, TotalProgressBar, DomainMetrics


# ============================================================================================
# Run folders, checkpoints, config
# ============================================================================================
def env_tag(env_id: str) -> str:
    return env_id.replace("/", "-").replace(":", "-")


def new_run_dir(log_folder: Path, algo: str, env_id: str, name: str | None = None) -> Path:
    base = Path(log_folder) / algo
    base.mkdir(parents=True, exist_ok=True)
    if name:
        d = base / name
        if d.exists() and any(d.iterdir()):
            raise FileExistsError(f"run folder {d} exists and is not empty (use --resume {d} to continue it)")
        d.mkdir(parents=True, exist_ok=True)
        return d
    tag = env_tag(env_id)
    ids = [
        int(m.group(1))
        for p in base.glob(f"{tag}_*")
        if (m := re.fullmatch(re.escape(tag) + r"_(\d+)", p.name))
    ]
    k = max(ids, default=0) + 1
    while True:
        d = base / f"{tag}_{k}"
        try:
            d.mkdir(parents=True)
            return d
        except FileExistsError:
            k += 1


def latest_run_dir(log_folder: Path, algo: str, env_id: str) -> Path:
    base = Path(log_folder) / algo
    tag = env_tag(env_id)
    runs = [
        (int(m.group(1)), p)
        for p in base.glob(f"{tag}_*")
        if (m := re.fullmatch(re.escape(tag) + r"_(\d+)", p.name))
    ]
    for _k, d in sorted(runs, reverse=True):
        if (d / "config.yml").exists():
            return d
        print(f"{PROG}: --resume: skipping {d}: no config.yml there (a start that failed)", file=sys.stderr)
    raise FileNotFoundError(f"no run of {algo} on {env_id} under {base} to resume")


def checkpoint_sets(run_dir: Path) -> list[dict[str, Any]]:
    """Every saved state of a run, most advanced first: ``{"steps", "model", "vecnormalize",
    "vecnormalize_pkl", "replay_buffer", "config"}`` (paths or None), from ``checkpoints/`` and
    the final ``model.zip`` (which wins a tie)."""
    run_dir = Path(run_dir)
    cands = []
    pat = re.compile(re.escape(CHECKPOINT_PREFIX) + r"_(\d+)_steps\.zip")
    ck = run_dir / "checkpoints"

    def opt(p: Path):
        return p if p.exists() else None

    for p in ck.glob(f"{CHECKPOINT_PREFIX}_*_steps.zip"):
        m = pat.fullmatch(p.name)
        if not m:
            continue
        n = int(m.group(1))
        stem = f"{CHECKPOINT_PREFIX}_vecnormalize_{n}_steps"
        cands.append(
            (n, 0, {
                "steps": n,
                "model": p,
                "vecnormalize": opt(ck / f"{stem}.npz"),
                "vecnormalize_pkl": opt(ck / f"{stem}.pkl"),
                "replay_buffer": opt(ck / f"{CHECKPOINT_PREFIX}_replay_buffer_{n}_steps.pkl"),
                "config": opt(ck / "config.yml") or opt(run_dir / "config.yml"),
            })
        )  # fmt: skip
    final = run_dir / "model.zip"
    if final.exists():
        try:
            cfg = _read_yaml(run_dir / "config.yml") or {}
        except HyperparamsError:
            cfg = {}
        n = int(cfg.get("num_timesteps", -1)) if isinstance(cfg, Mapping) else -1
        if n >= 0:
            cands.append(
                (n, 1, {
                    "steps": n,
                    "model": final,
                    "vecnormalize": opt(run_dir / "vecnormalize.npz"),
                    "vecnormalize_pkl": opt(run_dir / "vecnormalize.pkl"),
                    "replay_buffer": opt(run_dir / "replay_buffer.pkl"),
                    "config": opt(run_dir / "config.yml"),
                })
            )  # fmt: skip
    return [c for *_k, c in sorted(cands, key=lambda c: (c[0], c[1]), reverse=True)]


def checkpoint_problem(state: Mapping[str, Any], needs_stats: bool, trust_pickle: bool = False) -> str | None:
    """Why a checkpoint set cannot be resumed from (None if complete): the zip does not open,
    the normalisation statistics or the config are missing or unreadable."""
    from rover_slip_env.serialization import load_vecnormalize_stats, zip_problem

    why = zip_problem(state["model"])
    if why is not None:
        return (
            f"{state['model'].name} is {why}"
            if why in ("missing", "empty (0 bytes)")
            else f"{state['model'].name}: {why}"
        )
    if state.get("config") is None:
        return "no config.yml"
    if needs_stats:
        if state.get("vecnormalize") is not None:
            try:
                load_vecnormalize_stats(state["vecnormalize"])
            except ValueError as e:
                return f"its VecNormalize statistics do not load ({e})"
        elif state.get("vecnormalize_pkl") is not None:
            if not trust_pickle:
                return (
                    f"its VecNormalize statistics are a pickle ({state['vecnormalize_pkl'].name}); "
                    "pass --trust-pickle to load them (runs code from the file)"
                )
            if state["vecnormalize_pkl"].stat().st_size == 0:
                return f"{state['vecnormalize_pkl'].name} is empty (0 bytes)"
        else:
            return "no VecNormalize statistics beside it"
    return None


def latest_checkpoint(
    run_dir: Path, needs_stats: bool = False, trust_pickle: bool = False, report=None
) -> dict[str, Any] | None:
    """The most advanced COMPLETE saved state of a run (see :func:`checkpoint_sets`), or None if
    there is none at all. Incomplete newer sets (a kill during a save leaves a 0-byte or
    truncated zip, missing statistics) are skipped, each reported through ``report(message)``;
    if every set is incomplete, ``FileNotFoundError`` lists them."""
    for folder in (Path(run_dir), Path(run_dir) / "checkpoints", Path(run_dir) / "best"):
        for tmp in folder.glob(".*.tmp"):  # left by a kill during an atomic write: never complete
            tmp.unlink(missing_ok=True)
    sets = checkpoint_sets(run_dir)
    if not sets:
        return None
    skipped = []
    for st in sets:
        why = checkpoint_problem(st, needs_stats, trust_pickle)
        if why is None:
            for msg in skipped:
                if report is not None:
                    report(msg)
            return st
        skipped.append(f"--resume: skipping the checkpoint at {st['steps']} steps ({st['model']}): {why}")
    raise FileNotFoundError(
        f"--resume {run_dir}: no complete checkpoint to resume from: "
        + "; ".join(s.split(": ", 1)[1] for s in skipped)
    )


def _save_model_atomic(model, path: Path) -> None:
    from rover_slip_env.serialization import atomic_path

    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        model.save(fh)


def save_state(model, folder: Path, model_name: str, stats_name: str, buffer_name: str | None) -> None:
    """Model zip, VecNormalize statistics (npz) and replay buffer of ``model`` in ``folder``,
    each written atomically; the zip last, so a complete zip comes with its statistics."""
    from rover_slip_env.serialization import atomic_path, save_vecnormalize_stats

    folder.mkdir(parents=True, exist_ok=True)
    vn = model.get_vec_normalize_env()
    if vn is not None:
        save_vecnormalize_stats(vn, folder / stats_name)
    if buffer_name is not None and getattr(model, "replay_buffer", None) is not None:
        with atomic_path(folder / buffer_name) as tmp, open(tmp, "wb") as fh:
            model.save_replay_buffer(fh)
    _save_model_atomic(model, folder / model_name)


def _read_yaml(path: Path):
    if not Path(path).exists():
        return None
    try:
        with open(path, encoding="utf-8") as fh:
            return safe_yaml_load(fh, str(path))
    except UnicodeDecodeError as e:
        raise HyperparamsError(f"{path}: not a text (YAML) file: {e}") from None


def _write_config(path: Path, cfg: Mapping[str, Any]) -> None:
    from rover_slip_env.serialization import atomic_write

    text = yaml.safe_dump(_plain(cfg), sort_keys=False, default_flow_style=None, width=100)
    atomic_write(path, text)


def _plain(x):
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    return x


def versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for mod in ("rover_slip_env", "gymnasium", "stable_baselines3", "torch", "numpy"):
        try:
            m = __import__(mod)
            out[mod] = str(getattr(m, "__version__", "unknown"))
        except ImportError:  # pragma: no cover
            out[mod] = "not installed"
    if out.get("rover_slip_env") == "unknown":
        try:
            from importlib.metadata import version

            out["rover_slip_env"] = version("rover-slip-env")
        except Exception:  # pragma: no cover
            pass
    return out


def _git_commit() -> str | None:
    try:
        r = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=HERE, capture_output=True, text=True, timeout=5, check=False
        )
        return r.stdout.strip() or None
    except Exception:  # pragma: no cover
        return None


# ============================================================================================
# main
# ============================================================================================
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="train/train.py",
        description="Train an SB3 agent on a RoverSlip env (zoo-format hyperparameters, VecNormalize, "
        "EvalCallback, checkpoints, --resume, TensorBoard).",
    )
    p.add_argument(
        "--algo", choices=ALGOS, default="ppo",
        help=f"algorithm (those with a train/hyperparams/<algo>.yml: {', '.join(ALGOS)}; default ppo)",
    )  # fmt: skip
    p.add_argument("--env", default="RoverSlip/SlopeClimb-v0", help="gymnasium id")
    p.add_argument(
        "-conf", "--conf-file", "--hyperparams-file", dest="conf_file", default=None,
        help="zoo-format YAML (default train/hyperparams/<algo>.yml)",
    )  # fmt: skip
    p.add_argument(
        "-params", "--hyperparams", dest="hyperparams", nargs="*", default=None, metavar="KEY=VALUE",
        help="override hyperparameters (values parsed as YAML, validated like the file)",
    )  # fmt: skip
    p.add_argument(
        "--env-kwargs", nargs="*", default=None, metavar="KEY=VALUE",
        help="env keywords (YAML values), e.g. obs_mode=sensors task_options='{angles_deg: [5.0]}'",
    )  # fmt: skip
    p.add_argument("-n", "--n-timesteps", type=int, default=None, help="override n_timesteps (total)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("-f", "--log-folder", default="logs")
    p.add_argument("--run-name", default=None, help="run folder name under <log-folder>/<algo>/")
    p.add_argument(
        "--resume", nargs="?", const="latest", default=None, metavar="RUN_DIR",
        help="continue a run from its newest complete checkpoint (no RUN_DIR: the latest run of "
        "--algo/--env) up to n_timesteps; incomplete newer checkpoints are skipped with a message",
    )  # fmt: skip
    from rover_slip_env.serialization import TRUST_PICKLE_HELP

    p.add_argument(
        "--trust-pickle", action="store_true",
        help=TRUST_PICKLE_HELP + " (on --resume: a replay buffer, statistics of runs from before "
        "vecnormalize.npz; without it a replay buffer is not loaded and the buffer refills)",
    )  # fmt: skip
    p.add_argument("--vec-env", choices=("auto", "native", "dummy", "subproc"), default="auto")
    p.add_argument("--eval-freq", type=int, default=20000, help="env steps between evaluations (<= 0: none)")
    p.add_argument("--eval-episodes", type=int, default=14)
    p.add_argument("--n-eval-envs", type=int, default=7)
    p.add_argument("--eval-seed", type=int, default=None, help="default: seed + 10000")
    p.add_argument("--save-freq", type=int, default=50000, help="env steps between checkpoints (<= 0: none)")
    p.add_argument("--max-minutes", type=float, default=None, help="stop (and save) after this wall time")
    p.add_argument("--device", default="cpu")
    p.add_argument("--n-threads", type=int, default=1, help="torch threads (0: torch's default)")
    p.add_argument("--progress-bar", action=argparse.BooleanOptionalAction, default=True)
    p.add_argument("--tensorboard", action=argparse.BooleanOptionalAction, default=True)
    p.add_argument("-v", "--verbose", type=int, default=1)
    return p


class _Interrupted(KeyboardInterrupt):
    pass


def main(argv: Sequence[str] | None = None, trust_pickle: bool | None = None) -> Path:
    """Train; returns the run folder. ``trust_pickle`` (default: the ``--trust-pickle`` flag)
    lets ``--resume`` unpickle a replay buffer or old statistics: that runs code from them.
    A new run whose start fails leaves no run folder behind."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    trust = bool(args.trust_pickle if trust_pickle is None else trust_pickle)

    import rover_slip_env  # noqa: F401  (registers RoverSlip/*)

    resume_dir: Path | None = None
    if args.resume is not None:
        resume_dir = (
            latest_run_dir(Path(args.log_folder), args.algo, args.env)
            if args.resume == "latest"
            else Path(args.resume)
        )
        if not resume_dir.is_dir():
            raise FileNotFoundError(f"--resume {resume_dir}: no such run folder")
        cfg = _read_yaml(resume_dir / "config.yml")
        if not cfg:
            raise FileNotFoundError(f"--resume {resume_dir}: no config.yml there")
        if not isinstance(cfg, Mapping) or any(
            k not in cfg for k in ("algo", "env_id", "hyperparams", "seed", "run")
        ):
            raise HyperparamsError(f"{resume_dir / 'config.yml'}: not a config.yml of {PROG}")
        algo, env_id = cfg["algo"], cfg["env_id"]
        hp = validate_hyperparams(algo, cfg["hyperparams"], f"{resume_dir / 'config.yml'}[hyperparams]")
        env_kwargs = dict(cfg.get("env_kwargs") or {})
        seed = int(cfg["seed"])
        run_opts = dict(cfg["run"])
        if args.n_timesteps is not None:
            hp["n_timesteps"] = _int(args.n_timesteps, "--n-timesteps", positive=True)
        run_dir = resume_dir
        history = list(cfg.get("history") or [])
        cfg_base = dict(cfg)
    else:
        algo, env_id, seed = args.algo, args.env, int(args.seed)
        overrides = parse_key_values(args.hyperparams, "--hyperparams")
        hp, key = load_hyperparams(algo, env_id, args.conf_file, overrides)
        if args.n_timesteps is not None:
            hp["n_timesteps"] = _int(args.n_timesteps, "--n-timesteps", positive=True)
        env_kwargs = dict(hp.get("env_kwargs") or {})
        env_kwargs.update(parse_key_values(args.env_kwargs, "--env-kwargs"))
        hp["env_kwargs"] = env_kwargs
        run_opts = {
            "vec_env": args.vec_env,
            "eval_freq": int(args.eval_freq),
            "eval_episodes": int(args.eval_episodes),
            "n_eval_envs": int(args.n_eval_envs),
            "eval_seed": int(args.eval_seed if args.eval_seed is not None else seed + 10000),
            "save_freq": int(args.save_freq),
            "device": args.device,
            "n_threads": int(args.n_threads),
            "tensorboard": bool(args.tensorboard),
        }
        for opt, v in (("--eval-episodes", args.eval_episodes), ("--n-eval-envs", args.n_eval_envs)):
            if v < 1:
                raise HyperparamsError(f"{opt} {v} is outside the allowed range [1, inf)")
        if args.max_minutes is not None and not args.max_minutes > 0:
            raise HyperparamsError(f"--max-minutes {args.max_minutes} is outside the allowed range (0, inf)")
        log_folder = Path(args.log_folder)
        if log_folder.exists() and not log_folder.is_dir():
            raise NotADirectoryError(f"--log-folder {log_folder} is a file; give a folder")
        run_dir = None  # created below, once the envs build
        history = []
        cfg_base = {
            "hyperparams_file": str(args.conf_file or DEFAULT_HYPERPARAMS_DIR / f"{algo}.yml"),
            "hyperparams_entry": key,
        }

    import torch as th
    from stable_baselines3 import A2C, PPO, SAC, TD3
    from stable_baselines3.common.utils import set_random_seed

    if run_opts.get("n_threads", 1) > 0:
        th.set_num_threads(int(run_opts["n_threads"]))
    algo_cls = {"ppo": PPO, "sac": SAC, "a2c": A2C, "td3": TD3}[algo]
    n_envs = int(hp.get("n_envs", 1))
    n_timesteps = int(hp["n_timesteps"])
    norm_kw = normalize_kwargs(hp)

    state = None
    if resume_dir is not None:
        state = latest_checkpoint(
            run_dir,
            needs_stats=norm_kw is not None,
            trust_pickle=trust,
            report=lambda m: print(f"{PROG}: {m}", file=sys.stderr),
        )
    done_steps = state["steps"] if state else 0
    if resume_dir is not None and state is None and args.verbose:
        print(f"--resume {run_dir}: no checkpoint yet, starting this run from step 0")

    # --- envs -------------------------------------------------------------------------------
    set_random_seed(seed)
    created = False
    try:
        # the envs are built (and their kwargs validated) before a new run folder exists
        train_env, vec_kind = _make_env_checked(env_id, n_envs, env_kwargs, run_opts["vec_env"])
        eval_env = None
        if run_opts["eval_freq"] > 0:
            eval_env, _ = _make_env_checked(env_id, run_opts["n_eval_envs"], env_kwargs, run_opts["vec_env"])
        if run_dir is None:
            run_dir = new_run_dir(Path(args.log_folder), algo, env_id, args.run_name)
            created = True
        return _train(
            args, argv, algo, env_id, seed, hp, env_kwargs, run_opts, run_dir, history, cfg_base,
            state, done_steps, norm_kw, n_envs, n_timesteps, algo_cls, train_env, eval_env, vec_kind,
            trust, created,
        )  # fmt: skip
    except BaseException:
        if created and run_dir is not None and not checkpoint_sets(run_dir):
            import shutil

            shutil.rmtree(run_dir, ignore_errors=True)  # a failed start leaves no run folder
        raise


def _make_env_checked(env_id, n, env_kwargs, vec_env):
    """make_vec_env; the env's refusal of a keyword or value (ValueError naming the field, value
    and range; TypeError for an unknown keyword) becomes a UserError naming the env."""
    from rover_slip_env._cli import UserError

    try:
        return make_vec_env(env_id, n, env_kwargs, vec_env)
    except UserError:
        raise
    except (TypeError, ValueError) as e:
        raise UserError(f"env {env_id} with env_kwargs {dict(env_kwargs)}: {e}") from None


def _train(
    args, argv, algo, env_id, seed, hp, env_kwargs, run_opts, run_dir, history, cfg_base,
    state, done_steps, norm_kw, n_envs, n_timesteps, algo_cls, train_env, eval_env, vec_kind,
    trust, created,
) -> Path:  # fmt: skip
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from rover_slip_env.serialization import apply_stats, load_sb3

    # SB3's monitor writer truncates its file: a resumed session gets its own
    mon = run_dir / ("monitor.csv" if done_steps == 0 else f"resume_{done_steps}.monitor.csv")
    train_env = VecMonitor(train_env, str(mon), info_keywords=("is_success",))
    train_env.seed(seed + done_steps)  # a resumed run draws fresh episodes
    if eval_env is not None:
        eval_env = VecMonitor(eval_env)
    if norm_kw is not None:
        if state and state["vecnormalize"] is not None:
            train_env = VecNormalize(train_env, **norm_kw)
            apply_stats(train_env, state["vecnormalize"])  # pickle-free npz
            train_env.training, train_env.norm_reward = True, norm_kw.get("norm_reward", True)
        elif state and state["vecnormalize_pkl"] is not None and trust:
            train_env = VecNormalize.load(str(state["vecnormalize_pkl"]), train_env)  # --trust-pickle
            train_env.training, train_env.norm_reward = True, norm_kw.get("norm_reward", True)
        elif state:
            raise FileNotFoundError(f"--resume: {state['model']} has no VecNormalize statistics beside it")
        else:
            train_env = VecNormalize(train_env, **norm_kw)
        if eval_env is not None:
            eval_env = VecNormalize(
                eval_env,
                training=False,
                norm_obs=norm_kw.get("norm_obs", True),
                norm_reward=False,
                clip_obs=norm_kw.get("clip_obs", 10.0),
            )

    # --- config -----------------------------------------------------------------------------
    now = _dt.datetime.now().isoformat(timespec="seconds")
    history.append({"start": now, "from_step": int(done_steps), "argv": ["train/train.py", *argv]})
    config = {
        **{k: v for k, v in cfg_base.items() if k not in ("history", "num_timesteps", "status")},
        "algo": algo,
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "seed": seed,
        "n_timesteps": n_timesteps,
        "hyperparams": hp,
        "run": {**run_opts, "vec_env_resolved": vec_kind},
        "command": shlex.join([Path(sys.executable).name, "train/train.py", *argv]),
        "argv": ["train/train.py", *argv],
        "cwd": os.getcwd(),
        "versions": versions(),
        "git_commit": _git_commit(),
        "history": history,
    }
    config.setdefault("created", now)
    _write_config(run_dir / "config.yml", {**config, "num_timesteps": int(done_steps), "status": "running"})

    # --- model ------------------------------------------------------------------------------
    tb = str(run_dir / "tb") if run_opts.get("tensorboard", True) else None
    if state:
        kw = build_model_kwargs(algo, hp, train_env.action_space)
        custom = {
            k: kw[k] for k in ("learning_rate", "clip_range", "clip_range_vf", "action_noise") if k in kw
        }
        model = load_sb3(
            algo_cls,
            state["model"],
            trust_pickle=trust,
            custom_objects=custom,
            policy_kwargs=kw.get("policy_kwargs", {}),
            env=train_env,
            device=run_opts["device"],
            tensorboard_log=tb,
        )
        if hasattr(model, "replay_buffer"):
            if state["replay_buffer"] is not None and trust:
                model.load_replay_buffer(str(state["replay_buffer"]))
            elif state["replay_buffer"] is not None:
                print(
                    f"{PROG}: --resume: the replay buffer {state['replay_buffer']} is a pickle and was not "
                    "loaded (pass --trust-pickle to load it: that runs code from the file); it refills "
                    "from the resumed policy",
                    file=sys.stderr,
                )
        if args.verbose:
            print(f"resuming {run_dir} from {state['model'].name} at {model.num_timesteps} steps")
    else:
        model = algo_cls(
            hp.get("policy", "MlpPolicy"),
            train_env,
            seed=seed,
            device=run_opts["device"],
            tensorboard_log=tb,
            verbose=args.verbose,
            **build_model_kwargs(algo, hp, train_env.action_space),
        )

    # --- callbacks --------------------------------------------------------------------------
    SaveVecNormalize, SeededEvalCallback, WallTimeLimit, StopAtTotal, TotalProgressBar, DomainMetrics = (
        _callbacks()
    )
    # on-policy algorithms collect whole rollouts (n_steps x n_envs): stop at the total instead;
    # off-policy ones already stop within train_freq steps of it (and must store the last step)
    callbacks = [StopAtTotal(n_timesteps)] if algo in ("ppo", "a2c") else []
    callbacks.append(DomainMetrics())  # rover/energy_per_m, mean_slip, ... in TensorBoard and the log
    if args.progress_bar:
        callbacks.append(TotalProgressBar(n_timesteps))
    ckpt_dir = run_dir / "checkpoints"
    if run_opts["save_freq"] > 0:
        ckpt_dir.mkdir(exist_ok=True)
        _write_config(ckpt_dir / "config.yml", config)

        class AtomicCheckpoint(CheckpointCallback):
            """SB3's CheckpointCallback schedule; every file written atomically, npz statistics."""

            def _on_step(self) -> bool:
                if self.n_calls % self.save_freq == 0:
                    _save_checkpoint(self.model, ckpt_dir)
                    if self.verbose >= 2:
                        print(f"Saving model checkpoint at {self.num_timesteps} steps")
                return True

        callbacks.append(
            AtomicCheckpoint(
                save_freq=max(run_opts["save_freq"] // n_envs, 1),
                save_path=str(ckpt_dir),
                name_prefix=CHECKPOINT_PREFIX,
                verbose=args.verbose,
            )
        )
    eval_cb = None
    if eval_env is not None:
        best = run_dir / "best"
        best.mkdir(exist_ok=True)
        eval_cb = SeededEvalCallback(
            eval_env,
            callback_on_new_best=SaveVecNormalize(best, config),
            n_eval_episodes=run_opts["eval_episodes"],
            eval_freq=max(run_opts["eval_freq"] // n_envs, 1),
            log_path=str(run_dir),
            best_model_save_path=None,  # SaveVecNormalize saves the best model, atomically
            deterministic=True,
            verbose=args.verbose,
            eval_seed=run_opts["eval_seed"],
            npz_path=run_dir / "evaluations.npz",
        )
        eval_cb.restore(run_dir / "evaluations.npz", done_steps)
        callbacks.append(eval_cb)
    wall = None
    if args.max_minutes is not None:
        wall = WallTimeLimit(60.0 * args.max_minutes)
        callbacks.append(wall)

    # --- learn ------------------------------------------------------------------------------
    remaining = n_timesteps - int(model.num_timesteps)
    status = "finished"

    def _sigterm(signum, frame):
        raise _Interrupted()

    old = signal.signal(signal.SIGTERM, _sigterm) if _is_main_thread() else None
    t0 = time.monotonic()
    try:
        if remaining > 0:
            model.learn(
                total_timesteps=remaining,
                callback=CallbackList(callbacks),
                reset_num_timesteps=state is None,
                tb_log_name=algo.upper(),
                progress_bar=False,  # TotalProgressBar: the whole run, from the resumed step
            )
        elif args.verbose:
            print(f"{run_dir}: already at {model.num_timesteps} >= n_timesteps = {n_timesteps} steps")
        if wall is not None and wall.hit:
            status = f"stopped at --max-minutes {args.max_minutes}"
    except KeyboardInterrupt:
        status = "interrupted"
        _save_checkpoint(model, ckpt_dir)
        _write_config(ckpt_dir / "config.yml", config)
        if args.verbose:
            print(f"interrupted at {model.num_timesteps} steps: checkpoint saved in {ckpt_dir}")
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)
    wall_s = time.monotonic() - t0

    # --- save -------------------------------------------------------------------------------
    if status != "interrupted":
        save_state(model, run_dir, "model.zip", "vecnormalize.npz", "replay_buffer.pkl")
    history[-1].update(
        {
            "end": _dt.datetime.now().isoformat(timespec="seconds"),
            "to_step": int(model.num_timesteps),
            "wall_s": round(wall_s, 1),
        }
    )
    final_cfg = {
        **config,
        "num_timesteps": int(model.num_timesteps),
        "status": status,
        "train_wall_s": round(sum(h.get("wall_s", 0.0) for h in history), 1),
    }
    if eval_cb is not None and eval_cb.evaluations_results:
        final_cfg["last_eval"] = {
            "timesteps": int(eval_cb.evaluations_timesteps[-1]),
            "mean_reward": float(np.mean(eval_cb.evaluations_results[-1])),
            "success_rate": float(np.mean(eval_cb.evaluations_successes[-1]))
            if eval_cb.evaluations_successes
            else None,
            "best_mean_reward": float(eval_cb.best_mean_reward),
        }
    _write_config(run_dir / "config.yml", final_cfg)
    train_env.close()
    if eval_env is not None:
        eval_env.close()
        (run_dir / ".evaluations.scratch.npz").unlink(missing_ok=True)
    if args.verbose:
        print(f"{status}: {model.num_timesteps} steps in {wall_s:.0f} s; run folder {run_dir}")
    return run_dir


def _is_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _save_checkpoint(model, ckpt_dir: Path) -> None:
    n = int(model.num_timesteps)
    save_state(
        model,
        ckpt_dir,
        f"{CHECKPOINT_PREFIX}_{n}_steps.zip",
        f"{CHECKPOINT_PREFIX}_vecnormalize_{n}_steps.npz",
        f"{CHECKPOINT_PREFIX}_replay_buffer_{n}_steps.pkl",
    )


def _cli_main(argv: Sequence[str] | None = None) -> int:
    """``main`` with the project's CLI convention: user errors one line, exit code 2; an
    interrupted run (Ctrl-C / SIGTERM, checkpoint saved) exits 130, as an interrupt does."""
    from rover_slip_env._cli import run

    def go() -> int:
        r = main(argv)
        return 130 if (_read_yaml(r / "config.yml") or {}).get("status") == "interrupted" else 0

    return run(PROG, go, extra=(HyperparamsError, FileExistsError, NotADirectoryError, gym.error.Error))


if __name__ == "__main__":
    sys.exit(_cli_main())
