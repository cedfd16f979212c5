"""One environment configuration, :class:`EnvConfig`, resolved ONCE from its layers.

    configs/envs/common.toml  ->  configs/envs/<task>.toml  ->  (the version's layer)
        ->  (a difficulty level's task options)  ->  user overrides

The first two files are the ``-v0`` ids (the released 0.1.0 behaviour); a later version's
changes are a layer, ``configs/envs/<version>/common.toml`` then ``<version>/<task>.toml``
(:func:`layer_stems`; :data:`VERSIONS`). A task file's ``[levels.<name>]`` tables are named
sets of task options that ``difficulty=<name>`` merges over its ``[task]`` table.

(HighwayEnv's ``default_config()`` plus overrides, mujoco_playground's config + overrides.)
Each file may hold these tables: ``[env]`` (the scalar fields of :class:`EnvConfig`, e.g.
``dt``), ``[reward]`` (the reward weights, one per named term), ``[task]`` (the task's own
options), ``[sim]`` (:class:`~rover_slip_env.physics.RoverSim` keywords) and, in a task's base
file, ``[levels]``. A later layer
overrides an earlier one key by key (sub-tables merge). The code holds no default of its own:
every default is in the files, and ``EnvConfig.resolve(task)`` shows them.

The user overrides are the keywords of the envs (``RoverSlipEnv(task, *, render_mode=None,
**overrides)``, ``RoverSlipVectorEnv(num_envs, task, *, render_mode=None, **overrides)``,
``gymnasium.make(id, **overrides)``): every ``[env]`` key by name, and the three tables as
``reward_weights=`` ([reward]), ``task_options=`` ([task]) and ``sim_options=`` ([sim]), each
merged key by key into the defaults. A value of ``None`` keeps the default (except for
``soil``, where ``None`` means "the terrain's soil map"). Every key and value is checked
before anything is built: an unknown key raises :class:`UnknownKeyError` (a ``TypeError``
and a ``ValueError``) naming it and listing the allowed ones; a bad value raises
:class:`ConfigError` (a ``ValueError``) naming where it came from (the file and table, or
"override"), the field, the value and the allowed range.

Deprecated: ``config={...}`` (the ``[env]`` keys as one table): it still works, warns with a
``DeprecationWarning`` and maps to the same keyword overrides (given keywords win over it,
as before). ``reset(options=...)`` is not configuration: it carries only what changes per
episode (``{"soil": name}`` pins one episode's soil).

The task registry is :data:`rover_slip_env.envs.tasks.TASKS` (task key -> class); the env
ids, the config files and the registration all derive from it (:data:`TASK_NAMES`).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, fields
from functools import cache
from typing import Any

from .._resources import config_dir, read_toml
from ..physics import Rover, Soil
from ..physics.stepper import MODELS, check_sim_options
from ..physics.terrain import Terrain
from .actions import ACTION_MODES
from .observations import OBS_MODES
from .tasks import TASKS, check_task_options

__all__ = [
    "ACTION_MODES",
    "ConfigError",
    "DEPRECATED_KEYS",
    "ENV_KEYS",
    "EnvConfig",
    "REWARD_TERMS",
    "RewardWeights",
    "TASK_FILES",
    "TASK_NAMES",
    "Table",
    "UnknownKeyError",
    "VERSION_MODELS",
    "VERSIONS",
    "env_config_dir",
    "env_fields",
    "read_env_file",
    "layer_stems",
    "load_env_config",
    "task_levels",
    "merge",
    "override_keys",
    "resolved_defaults",
]

#: The named reward terms, in the order of ``info["reward_terms"]``.
REWARD_TERMS = ("progress", "energy", "slip", "sinkage", "terminal")
#: ``action_mode`` values: six wheel rates, or (v, yaw rate) skid steering
#: the versions of the env ids (``RoverSlip/<Name>-<version>``). ``v0`` is the released 0.1.0
#: behaviour: the base files ``configs/envs/common.toml`` and ``<task>.toml``. A later version
#: adds a layer, the directory ``configs/envs/<version>/`` with a ``common.toml`` and optional
#: ``<task>.toml`` files, applied over the base files (Gymnasium's versioning: a change of
#: behaviour gets a new version, the old id keeps its defaults).
VERSIONS = ("v0", "v1")
#: task key (the stem of ``configs/envs/<key>.toml``) -> the id's name (``RoverSlip/<name>-v0``),
#: derived from the one task registry :data:`~rover_slip_env.envs.tasks.TASKS`
TASK_NAMES: dict[str, str] = {key: cls.__name__ for key, cls in TASKS.items()}
#: the task keys (kept for callers of the former constant)
TASK_FILES: tuple[str, ...] = tuple(TASKS)
#: ``penalty_basis`` values: slip and sinkage penalties per second, or per metre of wheel travel
PENALTY_BASES = ("time", "travel")
#: ``immobilised_rule`` values (docs/envs.md, "Episode end")
IMMOBILISED_RULES = ("command", "motion")
#: ``info`` values: every key (docs/envs.md, "Info"), or only ``is_success`` and ``termination``
INFO_MODES = ("full", "lean")
#: the tables a config file may hold -> the override keyword that merges into it
TABLES = {
    "env": None, "reward": "reward_weights", "task": "task_options", "sim": "sim_options", "levels": None,
}
#: deprecated keywords -> what to pass instead
DEPRECATED_KEYS = {"config": "its keys as keyword overrides (config={'goal_radius': 0.4} -> goal_radius=0.4)"}


class ConfigError(ValueError):
    """A configuration value (or file) outside what is allowed; the message names where."""


class UnknownKeyError(ConfigError, TypeError):
    """An unknown configuration key (a ``TypeError`` too, as for any unknown keyword)."""


# --- frozen tables ---------------------------------------------------------------------------
def _freeze(v: Any) -> Any:
    if isinstance(v, Mapping):
        return Table(v)
    if isinstance(v, (list, tuple)):
        return tuple(_freeze(x) for x in v)
    return v


def _thaw(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {k: _thaw(x) for k, x in v.items()}
    if isinstance(v, tuple):
        return [_thaw(x) for x in v]
    return v


class Table(Mapping):
    """An immutable (deep-frozen: sub-tables are Tables, lists tuples), picklable mapping."""

    __slots__ = ("_d",)

    def __init__(self, data: Mapping[str, Any] = ()):
        object.__setattr__(self, "_d", {k: _freeze(v) for k, v in dict(data).items()})

    def __getitem__(self, k):
        return self._d[k]

    def __iter__(self) -> Iterator[str]:
        return iter(self._d)

    def __len__(self) -> int:
        return len(self._d)

    def __setattr__(self, k, v):
        raise AttributeError("Table is immutable")

    def __hash__(self):
        return hash(tuple(self._d.items()))

    def __repr__(self):
        return f"Table({self._d!r})"

    def __reduce__(self):
        return (Table, (self.to_dict(),))

    def to_dict(self) -> dict[str, Any]:
        """A plain, mutable deep copy (dicts and lists)."""
        return _thaw(self)


# --- field specifications --------------------------------------------------------------------
@dataclass(frozen=True)
class _Spec:
    kind: str  # "float", "int", "choice", "bool", "rover", "soil", "terrain", "level"
    unit: str
    meaning: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False  # value > low (else >=)
    choices: tuple[str, ...] = ()
    optional: str = ""  # what None means ("" : None is not a value)

    def allowed(self) -> str:
        if self.kind == "choice":
            return str(list(self.choices))
        if self.kind == "bool":
            return "true or false"
        if self.kind == "level":
            return "the name of a level in [levels] of configs/envs/<task>.toml"
        if self.kind in ("float", "int"):
            lo = "-inf" if self.low is None else f"{self.low:g}"
            hi = "inf" if self.high is None else f"{self.high:g}"
            br = "(" if self.low_open or self.low is None else "["
            what = "an integer" if self.kind == "int" else "a finite number"
            rng = f"{what} in {br}{lo}, {hi}]".replace(", inf]", ", inf)")
            return rng + (f" {self.unit}" if self.unit not in ("", "-") else "")
        return {
            "rover": "a rover name (configs/rovers), a TOML path, a Rover or a rover table",
            "soil": "a soil name (configs/soils), a TOML path, a Soil or a soil table"
            " (SoilRandomized: also a list of them, the base soils)",
            "terrain": "a terrain name (terrains/), a TOML path, a Terrain, or a list of them",
        }[self.kind]


def _f(kind, unit, meaning, **kw):
    return field(metadata={"spec": _Spec(kind, unit, meaning, **kw)})


def _is_num(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def _check_value(name: str, v: Any, spec: _Spec, where: str, task: str) -> Any:
    """``v`` checked (and normalised: ints to float, tables to Rover/Soil); else ConfigError."""

    def bad(why=""):
        return ConfigError(f"{where}: {name} = {v!r} {why or 'is not allowed'}; allowed: {spec.allowed()}")

    if v is None:
        if spec.optional:
            return None
        raise bad("is missing")
    k = spec.kind
    if k in ("float", "int"):
        if k == "int":
            if isinstance(v, bool) or not isinstance(v, int):
                raise bad("is not an integer")
        elif not _is_num(v):
            raise bad("is not a finite number")
        if spec.low is not None and (v <= spec.low if spec.low_open else v < spec.low):
            raise bad("is outside the allowed range")
        if spec.high is not None and v > spec.high:
            raise bad("is outside the allowed range")
        return int(v) if k == "int" else float(v)
    if k == "choice":
        if not isinstance(v, str) or v not in spec.choices:
            raise bad()
        return v
    if k in ("rover", "soil"):
        cls = Rover if k == "rover" else Soil
        if k == "soil" and isinstance(v, (list, tuple)):
            if not hasattr(TASKS.get(task), "set_base_soils"):
                raise bad("is a list: only a task that draws its soils (SoilRandomized) takes several")
            if not v:
                raise bad("is an empty list")
            return tuple(_check_value(name, x, spec, where, task) for x in v)
        if isinstance(v, Mapping):
            try:
                return cls.from_mapping(dict(v), name=str(v.get("name", "custom")))
            except (TypeError, ValueError) as e:
                raise bad(f"is not a valid {k} table ({e})") from None
        if isinstance(v, (str, os.PathLike, cls)):
            return v
        raise bad()
    if k == "bool":
        if not isinstance(v, bool):
            raise bad("is not true or false")
        return v
    if k == "level":
        levels = task_levels(task) if task in TASKS else {}
        if not isinstance(v, str) or v not in levels:
            raise ConfigError(
                f"{where}: {name} = {v!r} is not a level of task {task!r}; allowed: {sorted(levels)}"
            )
        return v
    if k == "terrain":
        if isinstance(v, (list, tuple)) and not isinstance(v, str):
            if not v or not all(isinstance(x, (str, os.PathLike, Terrain)) for x in v):
                raise bad()
            return tuple(v)
        if isinstance(v, (str, os.PathLike, Terrain)):
            return v
        raise bad()
    raise AssertionError(k)  # pragma: no cover


@dataclass(frozen=True)
class RewardWeights:
    """The weight of each named reward term; the reward is the sum of weight x raw term.

    The raw terms and their units are in the env docstring (``docs/envs.md``, "Rewards");
    each weight's unit is the inverse of its term's, so every weighted term is dimensionless.
    """

    progress: float = field(metadata={"unit": "1/m", "meaning": "per m of progress towards the goal"})
    energy: float = field(
        metadata={"unit": "1/m", "meaning": "per m of equivalent lift E / (M g), subtracted"}
    )
    slip: float = field(
        metadata={"unit": "1/s", "meaning": "per s of mean |slip| of the loaded wheels, subtracted"}
    )
    sinkage: float = field(metadata={"unit": "1/s", "meaning": "per s of mean sinkage / R, subtracted"})
    terminal: float = field(metadata={"unit": "-", "meaning": "x (+1 success, -1 blocked/tipped/out of map)"})

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not _is_num(v):
                raise ConfigError(
                    f"reward weight {f.name!r} = {v!r} must be a finite number ({f.metadata['unit']})"
                )
            object.__setattr__(self, f.name, float(v))

    def as_dict(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in REWARD_TERMS}


@dataclass(frozen=True)
class EnvConfig:
    """The resolved configuration of one env (frozen, validated; units on every field).

    Build it with :meth:`resolve` (files, then overrides); constructing it directly needs
    every field and checks each one the same way. :meth:`to_dict` is its plain form: the
    keyword overrides that rebuild it (``RoverSlipEnv(**cfg.to_dict())``).
    """

    task: str = field(metadata={"spec": None})
    version: str = field(metadata={"spec": None})
    rover: Any = _f("rover", "", "the rover")
    soil: Any = _f("soil", "", "a soil for the whole rover", optional="the terrain's soil map")
    terrain: Any = _f("terrain", "", "the terrain(s)", optional="the task's generated terrains")
    dt: float = _f("float", "s", "env step (the stepper sub-steps inside it)", low=0.0, low_open=True)
    g: float | None = _f(
        "float", "m/s^2", "gravity", low=0.0, low_open=True, optional="each soil's body gravity"
    )
    action_mode: str = _f(
        "choice", "", "'wheels': 6 wheel rates; 'skid': (v, yaw rate)", choices=ACTION_MODES
    )
    obs_mode: str = _f("choice", "", "observation layout", choices=OBS_MODES)
    max_episode_steps: int | None = _f(
        "int", "steps", "steps before truncation", low=1, optional="no limit (bounds sized for 1e6 steps)"
    )
    immobilised_time: float = _f(
        "float", "s", "commanding motion without moving this long ends the episode", low=0.0, low_open=True
    )
    immobilised_speed_fraction: float = _f(
        "float",
        "-",
        "'not moving': mean hub speed below this fraction of the mean rim speed (immobilised_rule"
        " 'command') or of the max rim speed R w_max ('motion')",
        low=0.0,
    )
    immobilised_min_command: float = _f(
        "float",
        "-",
        "'commanding motion': mean |wheel rate| at least this fraction of the max (immobilised_rule"
        " 'command' only)",
        low=0.0,
    )
    tip_roll_deg: float = _f("float", "deg", "|roll| beyond this is a tip-over", low=0.0, low_open=True)
    tip_pitch_deg: float = _f("float", "deg", "|pitch| beyond this is a tip-over", low=0.0, low_open=True)
    goal_radius: float = _f(
        "float", "m", "a waypoint counts as reached within this distance", low=0.0, low_open=True
    )
    vo_noise_std: float = _f("float", "m/s", "visual-odometry velocity noise, absolute part", low=0.0)
    vo_noise_rel: float = _f(
        "float", "-", "visual-odometry velocity noise, part proportional to the speed", low=0.0
    )
    vo_yaw_rate_noise_std: float = _f("float", "rad/s", "visual-odometry yaw-rate noise", low=0.0)
    history: int = _f("int", "poses", "poses kept for rendering the trajectory", low=0)
    model: str = _f(
        "choice", "", "rover model: 'edres' (the -v0 ids) or 'coupled' (the -v1 ids)", choices=MODELS
    )
    penalty_basis: str = _f(
        "choice",
        "",
        "what the slip and sinkage penalties are charged per: 'time' (per s, the -v0 ids) or 'travel'"
        " (per m of wheel rim travel R mean|w| dt, the -v1 ids)",
        choices=PENALTY_BASES,
    )
    immobilised_rule: str = _f(
        "choice",
        "",
        "'command' (the -v0 ids: commanding at least immobilised_min_command and the mean hub speed below"
        " immobilised_speed_fraction of the mean rim speed) or 'motion' (the -v1 ids: the mean hub speed"
        " below immobilised_speed_fraction of the max rim speed R w_max, whatever the command)",
        choices=IMMOBILISED_RULES,
    )
    vo_goal_estimate: bool = _f(
        "bool", "", "sensors mode: add the goal estimate dead-reckoned from visual odometry and the IMU"
        " (2 values after the others)",
    )
    info: str = _f(
        "choice", "", "info dict: 'full' (every key of docs/envs.md, Info) or 'lean' (is_success and"
        " termination only: a cheaper step for training loops that read nothing else)",
        choices=INFO_MODES,
    )
    difficulty: str | None = _f(
        "level", "", "a named level of the task's [levels] table, merged over its [task] table",
        optional="the task's [task] table as it is",
    )
    reward_weights: RewardWeights = field(metadata={"spec": None})
    task_options: Table = field(metadata={"spec": None})
    sim_options: Table = field(metadata={"spec": None})

    def __post_init__(self):
        _check_task(self.task)
        _check_version(self.version)
        for name, spec in _env_specs().items():
            object.__setattr__(
                self, name, _check_value(name, getattr(self, name), spec, "EnvConfig", self.task)
            )
        rw = self.reward_weights
        if not isinstance(rw, RewardWeights):
            object.__setattr__(self, "reward_weights", _reward_weights(rw, "EnvConfig"))
        object.__setattr__(self, "task_options", _task_options(self.task, self.task_options, "EnvConfig"))
        object.__setattr__(self, "sim_options", _sim_options(self.sim_options, "EnvConfig"))
        if self.vo_goal_estimate and self.obs_mode != "sensors":
            raise ConfigError(
                f"EnvConfig: vo_goal_estimate = True needs obs_mode = 'sensors' (got {self.obs_mode!r})"
            )
        m = self.sim_options.get("model", self.model)
        if m != self.model:
            raise ConfigError(f"EnvConfig: model = {self.model!r} but sim_options.model = {m!r}")

    # --- building --------------------------------------------------------------------------
    @classmethod
    def resolve(cls, task: str = "flat_traction", version: str = "v0", **overrides: Any) -> EnvConfig:
        """common.toml -> ``<task>.toml`` -> the ``version``'s layer (``<version>/common.toml`` ->
        ``<version>/<task>.toml``, where they exist) -> the ``difficulty`` level's task options
        -> ``overrides``, checked key by key (see the module)."""
        _check_task(task)
        _check_version(version)
        given = _normalise_overrides(overrides, task, version)
        layers = [(_where(stem), _read(stem)) for stem in layer_stems(task, version)]
        env: dict[str, Any] = {}
        where_of: dict[str, str] = {}
        tables: dict[str, dict[str, Any]] = {"reward": {}, "task": {}, "sim": {}}
        for where, data in layers:
            for k, v in data.get("env", {}).items():
                env[k], where_of[k] = v, f"{where} [env]"
            for t in tables:
                tables[t] = merge(tables[t], data.get(t, {}))
        for k, v in given.items():
            if k in _env_specs():
                env[k], where_of[k] = v, "override"
        values: dict[str, Any] = {}
        for name, spec in _env_specs().items():
            if name not in env and not spec.optional:
                raise ConfigError(f"{_where('common')} [env]: missing key {name!r} ({spec.meaning})")
            values[name] = _check_value(name, env.get(name), spec, where_of.get(name, "default"), task)
        level = values["difficulty"]
        if level is not None:
            tables["task"] = merge(tables["task"], task_levels(task)[level])
            over = given.get("task_options")
            registered = resolved_defaults(task, version)["task_options"]
            if isinstance(over, Mapping) and _same(_thaw(over), registered):
                # gymnasium.make passes the id's registered task_options (spec.kwargs) along
                # with a difficulty given to it: that table is the default's, not the user's
                given.pop("task_options")
        for t, kw in (("reward", "reward_weights"), ("task", "task_options"), ("sim", "sim_options")):
            if kw in given:
                over = given[kw]
                if not isinstance(over, Mapping):
                    raise ConfigError(f"override: {kw} = {over!r} must be a table (mapping) or None")
                tables[t] = merge(tables[t], over) if t == "task" else {**tables[t], **over}
        sim = dict(tables["sim"])
        if "model" in sim:  # accepted inside sim_options too: it sets the model field
            m = sim.pop("model")
            if "model" in given and given["model"] != m:
                raise ConfigError(f"override: model = {given['model']!r} but sim_options.model = {m!r}")
            values["model"] = _check_value("model", m, _env_specs()["model"], "override: sim_options", task)
        return cls(
            task=task,
            version=version,
            **values,
            reward_weights=_reward_weights(tables["reward"], "override: reward_weights"),
            task_options=_task_options(task, tables["task"], "override: task_options"),
            sim_options=_sim_options(sim, "override: sim_options"),
        )

    def replace(self, **overrides: Any) -> EnvConfig:
        """A new config with ``overrides`` applied over this one (tables merge key by key)."""
        d = self.to_dict(plain=False)
        over = dict(overrides)
        version = over.pop("version", self.version)
        d["version"] = version
        return EnvConfig.resolve(**_apply(d, _normalise_overrides(over, self.task, version)))

    # --- reading ---------------------------------------------------------------------------
    def to_dict(self, plain: bool = True) -> dict[str, Any]:
        """The config as keyword overrides: ``EnvConfig.resolve(**cfg.to_dict()) == cfg``.

        ``plain`` (default): only TOML/YAML/JSON data (for a file written beside a model): a
        Rover or Soil object is written as its table (which resolves back to an equal
        object); a Terrain object by its name (its grid is not written: a shipped terrain
        reloads from the name, an in-memory one does not). ``plain=False`` keeps the objects.
        """
        out: dict[str, Any] = {"task": self.task, "version": self.version}
        for name in _env_specs():
            out[name] = _plain(getattr(self, name)) if plain else getattr(self, name)
        out["reward_weights"] = self.reward_weights.as_dict()
        out["task_options"] = self.task_options.to_dict()
        out["sim_options"] = self.sim_options.to_dict()
        return out


def _plain(v: Any) -> Any:
    if isinstance(v, (Rover, Soil)):
        return {k: _thaw(x) for k, x in dataclasses.asdict(v).items()}
    if isinstance(v, Terrain):
        return v.name
    if isinstance(v, os.PathLike):
        return os.fspath(v)
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    return v


def _apply(d: dict[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(d)
    for k, v in over.items():
        if k in ("reward_weights", "task_options", "sim_options"):
            if not isinstance(v, Mapping):
                raise ConfigError(f"override: {k} = {v!r} must be a table (mapping) or None")
            out[k] = merge(out[k], v)
        else:
            out[k] = v
    return out


@cache
def _env_specs() -> dict[str, _Spec]:
    return {f.name: f.metadata["spec"] for f in fields(EnvConfig) if f.metadata.get("spec") is not None}


#: the ``[env]`` keys with their unit and meaning (for the docs and error messages)
def _env_keys() -> dict[str, str]:
    out = {}
    for name, s in _env_specs().items():
        unit = f"{s.unit}, " if s.unit not in ("", "-") else ("-, " if s.unit == "-" else "")
        none = f"; None: {s.optional}" if s.optional else ""
        out[name] = f"{unit}{s.meaning}{none}"
    return out


ENV_KEYS: dict[str, str] = _env_keys()


def override_keys() -> tuple[str, ...]:
    """Every keyword override the envs accept (the ``[env]`` keys, then the three tables)."""
    return ("version", *_env_specs(), "reward_weights", "task_options", "sim_options")


def _check_task(task: Any) -> None:
    if not isinstance(task, str) or task not in TASKS:
        raise ConfigError(f"unknown task {task!r}; available tasks: {', '.join(TASKS)}")


def _check_version(version: Any) -> None:
    if not isinstance(version, str) or version not in VERSIONS:
        raise ConfigError(f"version = {version!r} is not allowed; allowed: {list(VERSIONS)}")


def _user_level() -> int:
    """The ``stacklevel`` of the first caller outside this package and gymnasium (so that a
    deprecation warning points at the user's line, where Python's filters show it)."""
    import sys

    level, f = 1, sys._getframe(1)
    while f is not None:
        mod = f.f_globals.get("__name__", "")
        if not (mod.startswith("rover_slip_env.") or mod.startswith("gymnasium")):
            return level
        f, level = f.f_back, level + 1
    return level


def _normalise_overrides(
    overrides: Mapping[str, Any], task: str | None = None, version: str = "v0"
) -> dict[str, Any]:
    """Unknown keys refused; ``None`` dropped (keep the default) except for ``soil``; the
    deprecated ``config=`` mapped (with a warning) to keyword overrides, which it does not beat,
    except a keyword equal to ``task``'s registered default: ``gymnasium.make`` passes every
    default of ``spec.kwargs`` as a keyword, which must not hide the table."""
    from .core import DEFAULT  # the "not given" sentinel of the former keyword signature

    allowed = override_keys()[1:]  # "version" is resolve's own argument
    bad = sorted(k for k in overrides if k not in allowed and k not in DEPRECATED_KEYS)
    if bad:
        raise UnknownKeyError(
            f"unknown keyword argument(s) {bad}; valid: {['task', 'render_mode', *allowed]}"
            f" (deprecated: {list(DEPRECATED_KEYS)})"
        )
    out: dict[str, Any] = {}
    old = overrides.get("config")
    registered: dict[str, Any] = {}
    if old is not None:
        warnings.warn(
            "config= is deprecated: pass " + DEPRECATED_KEYS["config"],
            DeprecationWarning,
            stacklevel=_user_level(),
        )
        if not isinstance(old, Mapping):
            raise ConfigError(f"override: config = {old!r} must be a table (mapping) or None")
        env_keys = _env_specs()
        for k, v in old.items():
            if k not in env_keys:
                raise UnknownKeyError(f"config: unknown key {k!r}; allowed: {sorted(env_keys)}")
            out[k] = v
        registered = resolved_defaults(task, version) if task in TASKS else {}
    for k, v in overrides.items():
        if k == "config" or v is DEFAULT or (v is None and k != "soil"):
            continue
        if old is not None and k in old and k in registered and _same(v, registered[k]):
            continue  # a registered default (spec.kwargs), not the user's: the table applies
        out[k] = v
    return out


def _same(a: Any, b: Any) -> bool:
    try:
        return bool(a == b)
    except (TypeError, ValueError):  # e.g. arrays compared element-wise
        return False


def _reward_weights(table: Any, where: str) -> RewardWeights:
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: reward_weights = {table!r} must be a table (mapping)")
    bad = [k for k in table if k not in REWARD_TERMS]
    if bad:
        raise UnknownKeyError(f"{where}: unknown term {bad[0]!r}; allowed: {list(REWARD_TERMS)}")
    try:
        return RewardWeights(**{k: table.get(k, 0.0) for k in REWARD_TERMS})
    except ConfigError as e:
        raise ConfigError(f"{where}: {e}") from None


def _task_options(task: str, table: Any, where: str) -> Table:
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: task_options = {table!r} must be a table (mapping)")
    opts = _thaw(table)
    allowed = (*TASKS[task].allowed_options, "progress")
    bad = sorted(set(opts) - set(allowed))
    if bad:
        raise UnknownKeyError(f"{where}: task {task!r}: unknown option(s) {bad}; allowed: {sorted(allowed)}")
    try:
        check_task_options(task, opts)
    except ValueError as e:
        raise ConfigError(f"{where}: {e}") from None
    return Table(opts)


def _sim_options(table: Any, where: str) -> Table:
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: sim_options = {table!r} must be a table (mapping)")
    opts = _thaw(table)
    try:
        check_sim_options(opts)
    except ValueError as e:
        raise ConfigError(f"{where}: {e}") from None
    return Table(opts)


# --- files -----------------------------------------------------------------------------------
def env_config_dir():
    return config_dir() / "envs"


def _where(stem: str) -> str:
    return str(env_config_dir() / f"{stem}.toml")


def merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """Deep merge of two tables (``over`` wins; sub-tables merge)."""
    out = copy.deepcopy(_thaw(base))
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(_thaw(v))
    return out


@cache
def _read(stem: str) -> Table:
    """One env-defaults file, read with the project's TOML reader and checked table by table
    (unknown tables and keys, and every value, refused with the file and the field)."""
    path = _where(stem)
    data = read_toml(path, "env config", ConfigError)
    bad = [k for k in data if k not in TABLES]
    if bad:
        raise UnknownKeyError(f"{path}: unknown table [{bad[0]}]; allowed: {', '.join(TABLES)}")
    base = stem.rsplit("/", 1)[-1]
    task = base if base in TASKS else None
    if "/" in stem and "levels" in data:
        raise ConfigError(f"{path}: [levels] belongs in the task's base file (configs/envs/{base}.toml)")
    if "/" in stem and "model" not in data.get("env", {}) and base == "common":
        raise ConfigError(f"{path} [env]: a version layer states its rover model (model = ...)")
    for k, v in data.get("env", {}).items():
        spec = _env_specs().get(k)
        if spec is None:
            raise UnknownKeyError(f"{path} [env]: unknown key {k!r}; allowed: {sorted(_env_specs())}")
        _check_value(k, v, spec, f"{path} [env]", task or "")
    reward = data.get("reward", {})
    bad = [k for k in reward if k not in REWARD_TERMS]
    if bad:
        raise UnknownKeyError(f"{path} [reward]: unknown term {bad[0]!r}; allowed: {list(REWARD_TERMS)}")
    for k, v in reward.items():
        if not _is_num(v):
            raise ConfigError(f"{path} [reward]: {k} = {v!r} must be a finite number")
    if task is not None:
        _task_options(task, data.get("task", {}), f"{path} [task]")
    elif data.get("task"):
        raise ConfigError(f"{path}: a [task] table belongs in a task's own file (configs/envs/<task>.toml)")
    _sim_options(data.get("sim", {}), f"{path} [sim]")
    levels = data.get("levels", {})
    if levels and task is None:
        raise ConfigError(f"{path}: a [levels] table belongs in a task's own file (configs/envs/<task>.toml)")
    for name, opts in levels.items():
        if not isinstance(opts, Mapping):
            raise ConfigError(f"{path} [levels]: {name} = {opts!r} must be a table of task options")
        _task_options(task, merge(data.get("task", {}), opts), f"{path} [levels.{name}]")
    return Table(data)


def read_env_file(stem: str) -> dict[str, Any]:
    """One checked file of ``configs/envs/`` (``"common"``, a task key, or a version layer's
    ``"<version>/common"`` / ``"<version>/<task>"``) as plain tables."""
    version, _, base = stem.rpartition("/")
    if version:
        _check_version(version)
    if base != "common":
        _check_task(base)
    return _read(stem).to_dict()


def env_fields() -> dict[str, Any]:
    """The ``[env]`` fields of :class:`EnvConfig` -> their spec (``unit``, ``meaning``,
    ``optional`` (what None means), ``allowed()``), in field order."""
    return dict(_env_specs())


def layer_stems(task: str, version: str = "v0") -> tuple[str, ...]:
    """The files (stems under ``configs/envs/``) that hold the defaults of ``task`` in
    ``version``, in the order they apply: ``common``, ``<task>``, then the version's layer
    ``<version>/common`` and ``<version>/<task>`` where they exist (``v0`` has none: it is
    the released 0.1.0 behaviour)."""
    _check_task(task)
    _check_version(version)
    stems = ["common", task]
    for stem in (f"{version}/common", f"{version}/{task}"):
        if (env_config_dir() / f"{stem}.toml").is_file():
            stems.append(stem)
    return tuple(stems)


def load_env_config(task: str, version: str = "v0") -> dict[str, Any]:
    """The merged default tables of ``task`` in ``version`` (a fresh plain dict: callers may
    modify it; ``levels`` are the base task file's)."""
    out: dict[str, Any] = {}
    for stem in layer_stems(task, version):
        out = merge(out, _read(stem))
    return out


def task_levels(task: str) -> dict[str, dict[str, Any]]:
    """The difficulty levels of ``task`` (``[levels]`` of ``configs/envs/<task>.toml``): level
    name -> the task options it merges over the ``[task]`` table."""
    _check_task(task)
    return _read(task).to_dict().get("levels", {})


@cache
def _resolved_defaults(task: str, version: str) -> Table:
    return Table(EnvConfig.resolve(task, version).to_dict())


def resolved_defaults(task: str, version: str = "v0") -> dict[str, Any]:
    """The resolved defaults of ``task`` in ``version`` as keyword overrides (e.g. for
    ``spec.kwargs``; a fresh plain dict)."""
    return _resolved_defaults(task, version).to_dict()


#: version of an env id -> rover model of that id (the ``model`` its layers give)
VERSION_MODELS: dict[str, str] = {v: load_env_config(TASK_FILES[0], v)["env"]["model"] for v in VERSIONS}
