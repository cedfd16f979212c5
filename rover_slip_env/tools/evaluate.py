"""``rover-slip eval``: every controller on every scenario, one CSV row per episode.

::

    rover-slip eval --scenarios configs/scenarios/blocking.toml --controllers open_loop,slip_control \\
        --episodes 10 --out results/

Scenario sets (``configs/scenarios/*.toml``, or a bare name such as ``blocking`` for a shipped
set) list scenarios, each an env id, env keyword arguments and a seed, with a ``group`` key
for the summaries; ``[[grid]]`` tables expand a cartesian product of axes (see
:func:`load_scenarios` for the schema). Unknown keys raise ``ValueError`` naming the key and
the file; strings are never evaluated.

Each (scenario, controller, episode) is an independent job, run in ``--workers`` processes
(``concurrent.futures.ProcessPoolExecutor``, spawn start method). The env is built with the
obs_mode and action_mode the controller declares. **Seeds**: episode ``k`` of a scenario
with seed ``S`` resets its env with ``episode_seed(S, k) =
int(numpy.random.SeedSequence([S, k]).generate_state(1)[0])`` (a 32-bit integer), the same
for every controller (paired comparisons), so a run is reproducible from the scenario
seeds alone. ``--backend ray [--address ADDR]`` runs the jobs as Ray tasks instead, on a
local Ray instance or a running cluster (:mod:`rover_slip_env.tools.evaluate_ray`: the same rows,
the same CSV, written by the driver alone).

Outputs under ``--out``: ``episodes.csv`` (one row per episode, appended and flushed as each
episode finishes; a run started again with the same ``--out`` skips the episodes already
there, keyed by scenario, controller and episode, and refuses rows whose scenario definition
changed), ``summary.md`` (written at the end from the whole CSV), ``success.png``
(success rate against step height and slope per soil) and ``slip_traces.png`` (slip, slip
estimate and wheel command against time for the traced scenario), and ``traces/`` (the
per-step traces of episode 0 of the traced scenario, one CSV per controller).

Metrics per episode: success (the env's ``is_success``), blocked / tipped / out of map (the
env's flags), the termination reason, steps and simulated time, horizontal path length
``distance_m``, wheel work ``energy_J`` (the env's ``info["energy"]`` summed), energy per
metre ``energy_J / distance_m`` and the cost of transport ``energy_J / (M g distance_m)``,
mean slip (mean over steps of the env's mean |slip| of the loaded wheels: the TRUE slip) and
its distance-weighted mean ``mean_slip_dist``,
max slip (largest |slip| of any loaded wheel), max sinkage, ``outside_model_steps`` (steps
with a wheel outside the contact model's validity, the env's ``info["wheel_invalid"]``; the
summary's "outside model" column is the share of episodes with one: their figures are outside
the model, and the env's once-per-episode warning is not repeated on the console), lateral drift (largest
|cross-track error| from the straight line from the segment start to the current waypoint)
and drift per metre (final |cross-track error| over the advance along that line), and the
mean wheel command (mean |action|, fraction of the rate limit).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import os
import re
import shlex
import sys
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np

from .._resources import read_toml
from ..envs.config import override_keys

__all__ = [
    "COLUMNS",
    "EvalResult",
    "Scenario",
    "episode_seed",
    "evaluate",
    "load_scenarios",
    "main",
    "read_rows",
    "run_episode",
    "write_summary",
]

CSV_NAME = "episodes.csv"
#: where the episodes run: the local process pool, or Ray (rover_slip_env.tools.evaluate_ray)
BACKENDS = ("local", "ray")

#: CSV columns, in order.
COLUMNS = (
    "set",
    "scenario",
    "group",
    "env_id",
    "controller",
    "episode",
    "seed",
    "rover",
    "soil",
    "terrain",
    "params",
    "success",
    "blocked",
    "tipped",
    "out_of_map",
    "termination",
    "steps",
    "time_s",
    "distance_m",
    "energy_J",
    "energy_per_m",
    "cost_of_transport",
    "mean_slip",
    "mean_slip_dist",
    "max_slip",
    "max_sinkage_m",
    "outside_model_steps",
    "lateral_drift_m",
    "drift_per_m",
    "mean_command",
    "return",
    "scenario_hash",
)

# --- scenarios ----------------------------------------------------------------------------

#: keyword arguments of RoverSlipEnv a scenario may set (obs_mode / action_mode come from the
#: controller, render_mode is never used here)
ENV_KWARGS = (
    *(k for k in override_keys() if k not in ("obs_mode", "action_mode")),
    "config",  # deprecated (warns when the env is built): its keys are plain keywords now
)
#: derived grid axes: name -> what it sets
DERIVED_AXES = {
    "step_height_R": "task_options.step_heights = [h x wheel radius of the rover] (ObstacleCrossing)",
    "step_height_m": "task_options.step_heights = [h] (ObstacleCrossing)",
    "slope_deg": "task_options.angles_deg = [a]: one fixed angle (SlopeClimb, CrossSlope)",
    "start_yaw_deg": "task_options.start_yaw_deg = [a, a]",
}
SET_KEYS = ("description", "episodes", "trace")
SCENARIO_KEYS = ("name", "group", "env_id", "seed", "env_kwargs", "params")
GRID_KEYS = ("name", "group", "env_id", "seed", "env_kwargs", "axes", "params")
TOP_KEYS = ("set", "scenario", "grid")


@dataclass(frozen=True)
class Scenario:
    """One scenario: an env id, its keyword arguments and a seed (episode seeds derive from it)."""

    name: str
    group: str
    env_id: str
    seed: int
    env_kwargs: Mapping[str, Any]
    params: Mapping[str, Any] = field(default_factory=dict)  # axis values (plots, summaries)
    set: str = ""  # the scenario set (file stem)
    source: str = ""  # file it came from

    def key(self) -> str:
        """A short hash of the definition (env id, kwargs, seed): detects changed scenarios."""
        blob = json.dumps(
            {"env_id": self.env_id, "kwargs": self.env_kwargs, "seed": self.seed}, sort_keys=True, default=str
        )
        return hashlib.sha1(blob.encode()).hexdigest()[:10]


@dataclass(frozen=True)
class ScenarioSet:
    name: str
    path: Path
    description: str
    episodes: int | None
    trace: str | None
    scenarios: tuple[Scenario, ...]


def _err(where: str, msg: str) -> ValueError:
    return ValueError(f"{where}: {msg}")


_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")


def check_name(value: Any, what: str, where: str) -> None:
    """Refuse a name (scenario, group, soil, rover, terrain, controller) holding a control
    character (newline, tab, NUL, ...): it would end up in a CSV field and a file name."""
    if isinstance(value, str) and _CONTROL.search(value):
        bad = _CONTROL.search(value).group(0)
        raise _err(where, f"{what} = {value!r} holds the control character {bad!r}; names must be printable")


def _check_strings(x: Any, what: str, where: str) -> None:
    if isinstance(x, str):
        check_name(x, what, where)
    elif isinstance(x, Mapping):
        for k, v in x.items():
            check_name(k, f"{what} key", where)
            _check_strings(v, f"{what}.{k}", where)
    elif isinstance(x, (list, tuple)):
        for i, v in enumerate(x):
            _check_strings(v, f"{what}[{i}]", where)


def _check_keys(d: Mapping[str, Any], allowed: Sequence[str], where: str) -> None:
    if not isinstance(d, Mapping):
        raise _err(where, f"expected a table, got {type(d).__name__}")
    bad = [k for k in d if k not in allowed]
    if bad:
        raise _err(where, f"unknown key {bad[0]!r}; allowed: {', '.join(allowed)}")


def _check_env(env_id: str, where: str) -> None:
    from .. import ENV_IDS

    if env_id not in ENV_IDS:
        raise _err(where, f"env_id {env_id!r} is not a RoverSlip env; available: {', '.join(ENV_IDS)}")


def _check_kwargs(kw: Mapping[str, Any], where: str) -> dict[str, Any]:
    _check_keys(kw, ENV_KWARGS, f"{where}.env_kwargs")
    _check_strings(dict(kw), "env_kwargs", where)
    return dict(kw)


def _check_params(params: Any, where: str) -> dict[str, Any]:
    if not isinstance(params, Mapping):
        raise _err(where, f"params = {params!r} must be a table (free values copied to the CSV)")
    _check_strings(dict(params), "params", where)
    return dict(params)


def _int(v: Any, what: str, where: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise _err(where, f"{what} = {v!r} must be an integer")
    return v


def _seed(v: Any, where: str) -> int:
    """A scenario seed: an integer in [0, 2**32 - 1] (numpy's SeedSequence entropy range)."""
    v = _int(v, "seed", where)
    if not 0 <= v <= 2**32 - 1:
        raise _err(where, f"seed = {v!r} is outside the allowed range [0, 2**32 - 1]")
    return v


def _substitute(template: str, values: Mapping[str, Any], where: str) -> str:
    """``{axis}`` placeholders replaced by the axis values (numbers with ``:g``); nothing else."""

    def rep(m):
        k = m.group(1)
        if k not in values:
            raise _err(where, f"template {template!r}: no axis named {k!r}; axes: {', '.join(values)}")
        v = values[k]
        return format(v, "g") if isinstance(v, float) else str(v)

    return re.sub(r"\{([A-Za-z_][A-Za-z0-9_]*)\}", rep, template)


def _apply_axes(env_id: str, kwargs: dict[str, Any], point: Mapping[str, Any], where: str) -> dict[str, Any]:
    from ..physics import load_rover

    kw = json.loads(json.dumps(kwargs))  # deep copy of plain TOML data
    topts = dict(kw.get("task_options", {}))
    # plain env keywords first (a derived axis such as step_height_R needs the rover)
    for k, v in sorted(point.items(), key=lambda kv: kv[0] not in ENV_KWARGS):
        if k in ENV_KWARGS:
            if k == "task_options":
                raise _err(where, "task_options cannot be an axis; use a derived axis or env_kwargs")
            kw[k] = v
        elif k == "step_height_R":
            rover = load_rover(kw.get("rover", "iares"))
            topts["step_heights"] = [round(float(v) * rover.wheel_radius, 9)]
        elif k == "step_height_m":
            topts["step_heights"] = [float(v)]
        elif k == "slope_deg":
            topts["angles_deg"] = [float(v)]
        elif k == "start_yaw_deg":
            topts["start_yaw_deg"] = [float(v), float(v)]
        else:
            allowed = list(ENV_KWARGS) + list(DERIVED_AXES)
            raise _err(where, f"unknown axis {k!r}; allowed: {', '.join(allowed)}")
    if topts:
        kw["task_options"] = topts
    return kw


def resolve_set_path(spec: str | Path) -> Path:
    """A path, or the bare name of a shipped set (``blocking`` -> configs/scenarios/blocking.toml)."""
    p = Path(spec)
    if p.is_dir():
        raise FileNotFoundError(f"scenario set {str(spec)!r} is a folder; give a scenario-set .toml file")
    if p.exists():
        return p
    from .._resources import config_dir

    shipped = config_dir() / "scenarios" / f"{p.stem}.toml"
    if p.suffix in ("", ".toml") and p.parent == Path(".") and shipped.exists():
        return shipped
    avail = sorted(q.stem for q in (config_dir() / "scenarios").glob("*.toml"))
    raise FileNotFoundError(f"scenario set {str(spec)!r} not found (shipped sets: {', '.join(avail)})")


def load_scenario_set(path: str | Path) -> ScenarioSet:
    """Read and validate one scenario-set TOML file.

    Schema (every table optional but at least one scenario)::

        [set]
        description = "..."
        episodes = 3            # default episodes per scenario (--episodes overrides)
        trace = "name"          # scenario whose episode 0 is traced per step (slip plot)

        [[scenario]]            # one scenario
        name = "flat-dry"       # unique over every set of a run
        group = "flat"          # summary group (default: the name)
        env_id = "RoverSlip/FlatTraction-v0"
        seed = 1
        env_kwargs = { soil = "dry_sand", task_options = { start_yaw_deg = [0.0, 0.0] } }
        params = { note = "..." }   # free values copied to the CSV (plots, summaries)

        [[grid]]                # the cartesian product of [grid.axes]
        name = "{rover}-{soil}-h{step_height_R}R"    # {axis} placeholders, nothing else
        group = "{rover} {soil}"
        env_id = "RoverSlip/ObstacleCrossing-v0"
        seed = 100              # point k (row-major over the axes, in file order) gets seed + k
        env_kwargs = { ... }    # common to every point
        [grid.axes]             # env keyword (rover, soil, g, dt, ...) or derived axis:
        rover = ["iares", "exomars"]        # step_height_R, step_height_m, slope_deg,
        soil = ["dry_sand"]                 # start_yaw_deg (see DERIVED_AXES)
        step_height_R = [0.25, 0.5]
    """
    path = Path(path)
    where = str(path)
    data = read_toml(path, "scenario set")
    _check_keys(data, TOP_KEYS, where)
    st = data.get("set", {})
    _check_keys(st, SET_KEYS, f"{where} [set]")
    episodes = st.get("episodes")
    if episodes is not None and _int(episodes, "episodes", f"{where} [set]") < 1:
        raise _err(f"{where} [set]", f"episodes = {episodes!r} must be >= 1")
    trace = st.get("trace")
    if trace is not None and not isinstance(trace, str):
        raise _err(f"{where} [set]", f"trace = {trace!r} must be a scenario name")
    out: list[Scenario] = []
    for i, sc in enumerate(data.get("scenario", [])):
        w = f"{where} [[scenario]] #{i + 1}"
        _check_keys(sc, SCENARIO_KEYS, w)
        for req in ("name", "env_id", "seed"):
            if req not in sc:
                raise _err(w, f"missing key {req!r}")
        _check_env(sc["env_id"], w)
        params = _check_params(sc.get("params", {}), w)
        for k in ("name", "group"):
            if k in sc and not isinstance(sc[k], str):
                raise _err(w, f"{k} = {sc[k]!r} must be a string")
            check_name(sc.get(k), k, w)
        out.append(
            Scenario(
                name=str(sc["name"]),
                group=str(sc.get("group", sc["name"])),
                env_id=sc["env_id"],
                seed=_seed(sc["seed"], w),
                env_kwargs=_check_kwargs(sc.get("env_kwargs", {}), w),
                params=params,
                set=path.stem,
                source=where,
            )
        )
    for i, gr in enumerate(data.get("grid", [])):
        w = f"{where} [[grid]] #{i + 1}"
        _check_keys(gr, GRID_KEYS, w)
        for req in ("name", "env_id", "seed", "axes"):
            if req not in gr:
                raise _err(w, f"missing key {req!r}")
        _check_env(gr["env_id"], w)
        base_kw = _check_kwargs(gr.get("env_kwargs", {}), w)
        axes = gr["axes"]
        if not isinstance(axes, Mapping) or not axes:
            raise _err(w, "axes must be a non-empty table of lists")
        for k, v in axes.items():
            if k not in ENV_KWARGS and k not in DERIVED_AXES:
                allowed = list(ENV_KWARGS) + list(DERIVED_AXES)
                raise _err(f"{w}.axes", f"unknown axis {k!r}; allowed: {', '.join(allowed)}")
            if not isinstance(v, list) or not v:
                raise _err(f"{w}.axes", f"axis {k!r} must be a non-empty list")
        _check_strings(dict(axes), "axes", w)
        _check_params(gr.get("params", {}), w)
        for k in ("name", "group"):
            if k in gr and not isinstance(gr[k], str):
                raise _err(w, f"{k} = {gr[k]!r} must be a string")
            check_name(gr.get(k), k, w)
        names = list(axes)
        seed0 = _seed(gr["seed"], w)
        for k, combo in enumerate(product(*(axes[n] for n in names))):
            point = dict(zip(names, combo, strict=True))
            kw = _apply_axes(gr["env_id"], base_kw, point, w)
            out.append(
                Scenario(
                    name=_substitute(str(gr["name"]), point, w),
                    group=_substitute(str(gr.get("group", gr["name"])), point, w),
                    env_id=gr["env_id"],
                    seed=seed0 + k,
                    env_kwargs=kw,
                    params={**dict(gr.get("params", {})), **point},
                    set=path.stem,
                    source=where,
                )
            )
    if not out:
        raise _err(where, "no [[scenario]] or [[grid]] entries")
    seen: dict[str, Scenario] = {}
    for s in out:
        if s.name in seen:
            raise _err(where, f"duplicate scenario name {s.name!r}")
        seen[s.name] = s
    if trace is not None and trace not in seen:
        raise _err(f"{where} [set]", f"trace = {trace!r} names no scenario of this set")
    return ScenarioSet(path.stem, path, str(st.get("description", "")), episodes, trace, tuple(out))


def load_scenarios(paths: Iterable[str | Path]) -> list[ScenarioSet]:
    """Load several sets; scenario names must be unique over all of them."""
    sets = [load_scenario_set(resolve_set_path(p)) for p in paths]
    names: dict[str, str] = {}
    for s in sets:
        for sc in s.scenarios:
            if sc.name in names:
                raise ValueError(f"scenario {sc.name!r} is defined in both {names[sc.name]} and {sc.source}")
            names[sc.name] = sc.source
    return sets


def episode_seed(scenario_seed: int, episode: int) -> int:
    """The reset seed of episode ``episode`` of a scenario seeded ``scenario_seed``."""
    return int(np.random.SeedSequence([int(scenario_seed), int(episode)]).generate_state(1)[0])


# --- one episode ------------------------------------------------------------------------
def make_env(
    scenario: Scenario,
    obs_mode: str = "sensors",
    action_mode: str = "wheels",
    controller_kwargs: Mapping[str, Any] | None = None,
):
    """The scenario's env for a controller's ``obs_mode`` / ``action_mode`` and the env
    keywords its observation needs (``controller_kwargs``: an SB3 policy trained with
    ``vo_goal_estimate=True`` needs it); a scenario that sets one of those differently is an error."""
    import gymnasium as gym

    import rover_slip_env  # noqa: F401  (registers the ids)

    kw = dict(scenario.env_kwargs)
    for k, v in (controller_kwargs or {}).items():
        if k in kw and kw[k] != v:
            raise ValueError(
                f"scenario {scenario.name!r} ({scenario.source}): env_kwargs {k} = {kw[k]!r}, the "
                f"controller's observation needs {k} = {v!r}"
            )
        kw[k] = v
    spec: Any = scenario.env_id
    mes = kw.pop("max_episode_steps", None)
    if mes is not None:
        # gym.make's own max_episode_steps only sets the TimeLimit wrapper; through the spec it
        # sets both that and the env's limit (its truncation and observation bounds)
        spec = gym.spec(scenario.env_id)
        spec = replace(spec, max_episode_steps=mes, kwargs={**spec.kwargs, "max_episode_steps": mes})
    if kw.get("info", "full") != "full":
        raise ValueError(
            f"scenario {scenario.name!r} ({scenario.source}): env_kwargs info = {kw['info']!r}; the "
            "harness reads the full info (pose, energy, slip, sinkage): leave info out or set 'full'"
        )
    try:
        return gym.make(spec, obs_mode=obs_mode, action_mode=action_mode, **kw)
    except (TypeError, ValueError) as e:
        raise ValueError(f"scenario {scenario.name!r} ({scenario.source}): {e}") from None


def check_scenarios(sets: Sequence[ScenarioSet]) -> None:
    """Build every scenario's env once (errors name the scenario and its file)."""
    for st in sets:
        for sc in st.scenarios:
            try:
                make_env(sc).close()
            except (ValueError, TypeError, KeyError) as e:
                if str(e).startswith(f"scenario {sc.name!r}"):
                    raise
                raise ValueError(f"scenario {sc.name!r} ({sc.source}): {e}") from None


def _fmt(v: Any) -> str:
    if isinstance(v, (bool, np.bool_)):
        return str(int(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return "nan" if math.isnan(v) else format(v, ".6g")
    return str(v)


def _controller_state(ctrl) -> dict[str, float]:
    """What a reference controller exposes for traces (slip estimate, side commands)."""
    base = getattr(ctrl, "base", ctrl)
    out = {}
    s_hat = getattr(base, "s_f", None)
    if s_hat is not None and np.size(s_hat):
        out["s_hat"] = float(np.nanmean(s_hat)) if np.any(np.isfinite(s_hat)) else float("nan")
    tgt = getattr(base, "target_slip", None)
    if tgt is not None:
        out["target"] = float(tgt)
    return out


def run_episode(
    scenario: Scenario,
    controller: str,
    episode: int,
    max_steps: int | None = None,
    trace: bool = False,
    trust_pickle: bool = False,
) -> tuple[dict[str, str], list[dict[str, float]] | None]:
    """Run one episode; returns its CSV row (strings) and, with ``trace``, per-step records.
    An SB3 model is loaded once per process (and reused for its next episodes);
    ``trust_pickle`` allows its pickled files (runs code from them)."""
    from ..controllers import make_controller
    from ..envs import OutsideModelWarning

    ctrl = make_controller(controller, trust_pickle=trust_pickle, cache=True)
    env = make_env(scenario, ctrl.obs_mode, ctrl.action_mode, getattr(ctrl, "env_kwargs", None))
    try:
        with warnings.catch_warnings():
            # an episode outside the contact model is counted in its row (outside_model_steps),
            # not warned once per episode on the console
            warnings.simplefilter("ignore", OutsideModelWarning)
            return _run_episode(scenario, controller, episode, max_steps, trace, ctrl, env)
    finally:
        env.close()


def _run_episode(scenario, controller, episode, max_steps, trace, ctrl, env):
    from ..envs.rewards import end_reason

    core = env.unwrapped.core
    ctrl.bind(env)
    seed = episode_seed(scenario.seed, episode)
    obs, info = env.reset(seed=seed)
    ctrl.reset(info, obs)
    mass_g = core.rover.mass * float(info["g"])
    xy = np.asarray(info["pose"][:2], dtype=float)
    dist = energy = slip_dist = ret = 0.0
    slips, max_slip, max_sink, cmds = [], 0.0, float(info["max_sinkage"]), []
    # steps with a wheel outside the contact model (info["wheel_invalid"]), the reset's included
    outside = int(np.any(info["wheel_invalid"]))
    drift, along_final, e_final = 0.0, 0.0, 0.0
    steps, term, trunc = 0, False, False
    records: list[dict[str, float]] | None = [] if trace else None
    limit = max_steps if max_steps is not None else None
    while True:
        seg0 = core.episode.segment_start[0].copy()
        action = ctrl.act(obs)
        obs, r, term, trunc, info = env.step(action)
        steps += 1
        ret += float(r)
        new = np.asarray(info["pose"][:2], dtype=float)
        dd = float(np.linalg.norm(new - xy))
        dist += dd
        slip_dist += dd * float(info["mean_slip"])
        xy = new
        energy += float(info["energy"])
        slips.append(float(info["mean_slip"]))
        ep = core.episode  # read-only view of the per-row episode state
        loaded = ep.loaded[0]
        if loaded.any():
            max_slip = max(max_slip, float(np.max(np.abs(ep.slip[0][loaded]))))
        max_sink = max(max_sink, float(info["max_sinkage"]))
        outside += bool(np.any(info["wheel_invalid"]))
        cmds.append(float(np.mean(np.abs(action))))
        wp = ep.current_waypoint(0) if not info["is_success"] else ep.goal(0)
        d = wp - seg0
        n = float(np.linalg.norm(d))
        if n > 1e-9:
            u = d / n
            rel = xy - seg0
            e_final = float(u[0] * rel[1] - u[1] * rel[0])
            along_final = float(u @ rel)
            drift = max(drift, abs(e_final))
        if records is not None:
            rec = {
                "step": steps,
                "time_s": float(info["sim_time"]),
                "x": float(xy[0]),
                "y": float(xy[1]),
                "mean_slip": float(info["mean_slip"]),
                "max_slip": float(np.max(np.abs(ep.slip[0]))),
                "command": float(np.mean(np.abs(action))),
                "command_left": float(np.mean(np.abs(action[[0, 2, 4]])))
                if action.shape == (6,)
                else 0.0,
                "command_right": float(np.mean(np.abs(action[[1, 3, 5]])))
                if action.shape == (6,)
                else 0.0,
                "speed": float(np.hypot(*ep.v_body[0, :2])),
                "cross_track": e_final,
            }
            rec.update(_controller_state(ctrl))
            records.append(rec)
        if term or trunc or (limit is not None and steps >= limit):
            break
    reason = end_reason(info, trunc) or "max_steps"  # max_steps: this run's own step cap
    nan = float("nan")
    row = {
        "set": scenario.set,
        "scenario": scenario.name,
        "group": scenario.group,
        "env_id": scenario.env_id,
        "controller": controller,
        "episode": episode,
        "seed": seed,
        "rover": core.rover.name,
        "soil": info["soil"],
        "terrain": info["terrain"],
        "params": json.dumps(dict(scenario.params), sort_keys=True),
        "success": bool(info["is_success"]),
        "blocked": bool(info["blocked"]),
        "tipped": bool(info["tipped"]),
        "out_of_map": bool(info["out_of_map"]),
        "termination": reason,
        "steps": steps,
        "time_s": float(info["sim_time"]),
        "distance_m": dist,
        "energy_J": energy,
        "energy_per_m": energy / dist if dist > 1e-3 else nan,
        "cost_of_transport": energy / (mass_g * dist) if dist > 1e-3 else nan,
        "mean_slip": float(np.mean(slips)) if slips else nan,
        "mean_slip_dist": slip_dist / dist if dist > 1e-3 else nan,
        "max_slip": max_slip,
        "max_sinkage_m": max_sink,
        "outside_model_steps": outside,
        "lateral_drift_m": drift,
        "drift_per_m": abs(e_final) / along_final if along_final > 0.05 else nan,
        "mean_command": float(np.mean(cmds)) if cmds else nan,
        "return": ret,
        "scenario_hash": scenario.key(),
    }
    return {k: _fmt(row[k]) for k in COLUMNS}, records


def _job(args):
    scenario, controller, episode, max_steps, trace, *rest = args
    return run_episode(scenario, controller, episode, max_steps, trace, trust_pickle=bool(rest and rest[0]))


def _watch_parent(parent_pid: int, period_s: float = 0.5) -> None:
    """Worker initializer: exit when the parent process dies (killed by SIGKILL or the OOM
    killer, which leaves no chance to shut the pool down). On Linux the kernel sends SIGKILL
    (``PR_SET_PDEATHSIG``); everywhere a daemon thread polls ``os.getppid()``."""
    import threading

    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):  # pragma: no cover
            pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)

    def watch():
        import time

        while True:
            time.sleep(period_s)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


#: set to 1 (unless set) for the worker processes: numpy's BLAS and torch read them at import
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


# --- the CSV ----------------------------------------------------------------------------
_HEADER_LINE = ",".join(COLUMNS) + "\n"


def _records(text: str) -> Iterable[tuple[list[str], int]]:
    """(fields, end offset) of each CSV record of ``text``, by the csv module's own parsing
    (a quoted field may hold newlines); the offset is where the record ends in ``text``."""
    pos = [0]

    def lines():
        for ln in text.splitlines(keepends=True):
            pos[0] += len(ln)
            yield ln

    for rec in csv.reader(lines(), strict=True):
        yield rec, pos[0]


def read_rows(path: str | Path, repair: bool = True) -> list[dict[str, str]]:
    """Rows of an episodes CSV, parsed record by record with the csv module (quoted newlines
    are data). Only a genuinely truncated LAST record (no final newline, an unterminated quote
    or too few fields: what a kill during an append leaves) is dropped; with ``repair`` the
    file is then rewritten without it, atomically. A malformed record anywhere else, or a
    header that is not this version's, raises ``ValueError`` naming the file and record."""
    path = Path(path)
    if not path.exists():
        return []
    if path.is_dir():
        raise ValueError(f"{path} is a folder, not an episodes CSV")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not a text CSV file: {e}") from None
    if not text or _HEADER_LINE.startswith(text):
        # empty, or a header cut short (a kill while an older version wrote it)
        if text and repair:
            from ..serialization import atomic_write

            atomic_write(path, "")
        return []
    recs: list[tuple[list[str], int]] = []
    truncated = False
    it = _records(text)
    try:
        for rec, end in it:
            recs.append((rec, end))
    except csv.Error as e:
        # an unterminated quoted field at the end of the file is a cut-short last record;
        # a quoting error before the end is damage, never silently dropped with what follows
        if not str(e).startswith("unexpected end of data"):
            raise ValueError(
                f"{path}: record {len(recs) + 1} is malformed ({e}); move the file away or fix that record"
            ) from None
        truncated = True
    if not recs:
        raise ValueError(f"{path}: no header row")
    if tuple(recs[0][0]) != COLUMNS:
        raise ValueError(
            f"{path}: its columns are not those of this version of rover-slip eval; "
            "use another --out (or move the file away)"
        )
    keep_end = len(text)
    if truncated:
        keep_end = recs[-1][1]
    elif not text.endswith("\n") or len(recs[-1][0]) != len(COLUMNS):
        truncated = True
        keep_end = recs[-2][1] if len(recs) > 1 else recs[0][1]
        recs = recs[:-1]
    rows = []
    for i, (rec, _end) in enumerate(recs[1:], start=2):
        if len(rec) != len(COLUMNS):
            raise ValueError(
                f"{path}: record {i} has {len(rec)} fields, expected {len(COLUMNS)} "
                "(the file was edited or corrupted; move it away or fix that record)"
            )
        rows.append(dict(zip(COLUMNS, rec, strict=True)))
    if truncated and repair:
        from ..serialization import atomic_write

        atomic_write(path, text[:keep_end])
    return rows


def ensure_header(path: str | Path) -> Path:
    """Create the episodes CSV with its header, atomically, if it is missing or empty."""
    path = Path(path)
    if not path.exists() or path.stat().st_size == 0:
        from ..serialization import atomic_write

        atomic_write(path, _HEADER_LINE)
    return path


def _check_row(row: Mapping[str, str]) -> None:
    for k, v in row.items():
        if isinstance(v, str) and _CONTROL.search(v):
            raise ValueError(
                f"episode row: column {k!r} = {v!r} holds a control character; names must be printable"
            )


class EpisodeWriter:
    """Appends rows to an episodes CSV (header written atomically first); each row is
    flushed and fsync-ed before :meth:`write` returns, so a kill loses at most the row being
    written (which :func:`read_rows` then drops). Use as a context manager."""

    def __init__(self, path: str | Path):
        self.path = ensure_header(path)
        self._fh = open(self.path, "a", newline="", encoding="utf-8")
        self._w = csv.DictWriter(self._fh, fieldnames=COLUMNS, lineterminator="\n")

    def write(self, row: Mapping[str, str]) -> None:
        if set(row) != set(COLUMNS):  # e.g. a Ray worker on another version of the package
            missing, extra = sorted(set(COLUMNS) - set(row)), sorted(set(row) - set(COLUMNS))
            raise ValueError(
                f"episode row: columns missing {missing}, unknown {extra} (a worker on another version?)"
            )
        _check_row(row)
        self._w.writerow(row)
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def append_row(path: str | Path, row: Mapping[str, str]) -> None:
    """Append one row to an episodes CSV (header first if new), flushed and fsync-ed."""
    with EpisodeWriter(path) as w:
        w.write(row)


def _sanitize(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.+-]+", "_", s)[:80]


@dataclass
class EvalResult:
    csv_path: Path
    summary_path: Path | None
    n_run: int  # episodes executed by this call
    n_skipped: int  # episodes already in the CSV
    plots: list[Path]


def evaluate(
    sets: Sequence[ScenarioSet],
    controllers: Sequence[str],
    out: str | Path,
    episodes: int | None = None,
    workers: int | None = None,
    max_steps: int | None = None,
    progress: bool = True,
    plots: bool = True,
    trace: str | None = None,
    command: str | None = None,
    on_result: Callable[[dict[str, str]], None] | None = None,
    backend: str = "local",
    address: str | None = None,
    trust_pickle: bool = False,
) -> EvalResult:
    """Run every controller on every scenario of ``sets``; see the module docstring.
    ``backend``: ``"local"`` (the process pool) or ``"ray"`` (``address``: a running Ray
    cluster; None: a local Ray instance of ``workers`` CPUs). ``trust_pickle`` lets SB3
    controllers load pickled files (which runs code from them)."""
    from tqdm.auto import tqdm

    from ..controllers import make_controller

    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r} is not one of {', '.join(BACKENDS)}")
    if address is not None and backend != "ray":
        raise ValueError(f"--address {address} needs --backend ray")
    if backend == "ray":
        from .evaluate_ray import check_backend

        check_backend(address)  # a missing extra or an unreachable cluster, before anything runs
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} is a file; give a folder (created if missing)")
    # the controllers must exist (and SB3 files load) and every scenario's env must build
    # before anything runs
    for c in controllers:
        check_name(c, "controller", "--controllers")
        make_controller(c, trust_pickle=trust_pickle, cache=True)
    check_scenarios(sets)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / CSV_NAME
    jobs = []
    traced = {trace} if trace else {s.trace for s in sets if s.trace}
    for st in sets:
        n_ep = episodes if episodes is not None else (st.episodes or 5)
        for sc in st.scenarios:
            for c in controllers:
                for k in range(n_ep):
                    jobs.append((sc, c, k, max_steps, sc.name in traced and k == 0, trust_pickle))
    by_name = {sc.name: sc for st in sets for sc in st.scenarios}
    rows = read_rows(csv_path)
    done = set()
    for r in rows:
        sc = by_name.get(r["scenario"])
        if sc is not None and r["scenario_hash"] != sc.key():
            raise ValueError(
                f"{csv_path}: scenario {r['scenario']!r} was run with a different definition "
                f"(hash {r['scenario_hash']} != {sc.key()}); use another --out"
            )
        done.add((r["scenario"], r["controller"], int(r["episode"])))
    todo = [j for j in jobs if (j[0].name, j[1], j[2]) not in done]
    n_skipped = len(jobs) - len(todo)
    trace_dir = out / "traces"
    workers = default_workers() if workers is None else int(workers)
    with EpisodeWriter(csv_path) as w:

        def record(row, recs):
            if recs is not None:
                trace_dir.mkdir(exist_ok=True)
                p = trace_dir / f"{_sanitize(row['scenario'])}__{_sanitize(row['controller'])}.csv"
                keys = sorted({k for r in recs for k in r}, key=lambda k: (k not in recs[0], k))
                import io

                from ..serialization import atomic_write

                buf = io.StringIO()
                tw = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
                tw.writeheader()
                for r in recs:
                    tw.writerow({k: _fmt(r.get(k, float("nan"))) for k in keys})
                atomic_write(p, buf.getvalue())
            w.write(row)
            if on_result is not None:
                on_result(row)

        bar = tqdm(
            total=len(jobs), initial=n_skipped, desc="rover-slip eval", unit="ep", disable=not progress
        )
        try:
            if backend == "ray":
                from .evaluate_ray import run_jobs

                run_jobs(todo, record, bar, address=address, num_cpus=workers)
            elif workers <= 1 or len(todo) <= 1:
                for j in todo:
                    record(*_job(j))
                    bar.update()
            else:
                import multiprocessing as mp

                ctx = mp.get_context("spawn")
                # one BLAS thread per worker: set before the workers import numpy
                saved = {k: os.environ.get(k) for k in _THREAD_VARS}
                for k in _THREAD_VARS:
                    os.environ.setdefault(k, "1")
                try:
                    with ProcessPoolExecutor(
                        max_workers=min(workers, len(todo)),
                        mp_context=ctx,
                        initializer=_watch_parent,
                        initargs=(os.getpid(),),
                    ) as ex:
                        futs = [ex.submit(_job, j) for j in todo]
                        try:
                            for f in as_completed(futs):
                                record(*f.result())
                                bar.update()
                        except BaseException:
                            for f in futs:
                                f.cancel()
                            raise
                finally:
                    for k, v in saved.items():
                        if v is None:
                            os.environ.pop(k, None)
                        else:
                            os.environ[k] = v
        finally:
            bar.close()
    all_rows = read_rows(csv_path)
    summary = write_summary(all_rows, out / "summary.md", command=command)
    made = []
    if plots:
        made = write_plots(all_rows, out, trace_dir)
    return EvalResult(csv_path, summary, len(todo), n_skipped, made)


def default_workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))


# --- summary ----------------------------------------------------------------------------
def _f(r, k):
    try:
        return float(r[k])
    except (KeyError, ValueError):
        return float("nan")


#: per-metre aggregates (energy/m, slip/m) are undefined ("-") below this mean distance per
#: episode [m]: a rover that did not measurably move has no energy per metre
MIN_MEAN_DISTANCE = 0.01


def _share_outside(rows) -> float:
    """Share of ``rows`` with ``outside_model_steps`` > 0; NaN when a row lacks the value."""
    v = [_f(r, "outside_model_steps") for r in rows]
    if not v or not all(math.isfinite(x) for x in v):
        return float("nan")
    return sum(x > 0 for x in v) / len(v)


def _agg(rows: list[dict[str, str]]) -> dict[str, float]:
    n = len(rows)
    E = sum(_f(r, "energy_J") for r in rows)
    d = sum(_f(r, "distance_m") for r in rows)
    moved = n > 0 and d >= MIN_MEAN_DISTANCE * n
    mg_d = sum(_f(r, "energy_J") / _f(r, "cost_of_transport") for r in rows if _f(r, "cost_of_transport") > 0)
    E_cot = sum(_f(r, "energy_J") for r in rows if _f(r, "cost_of_transport") > 0)

    def mean(k):
        v = [_f(r, k) for r in rows]
        v = [x for x in v if math.isfinite(x)]
        return float(np.mean(v)) if v else float("nan")

    return {
        "n": n,
        "success": sum(r["success"] == "1" for r in rows) / n if n else float("nan"),
        "blocked": sum(r["blocked"] == "1" for r in rows) / n if n else float("nan"),
        "energy_per_m": E / d if moved else float("nan"),
        "cot": E_cot / mg_d if mg_d > 0 else float("nan"),
        "mean_slip": mean("mean_slip"),
        "mean_slip_dist": sum(
            _f(r, "mean_slip_dist") * _f(r, "distance_m")
            for r in rows
            if math.isfinite(_f(r, "mean_slip_dist"))
        )
        / d
        if moved
        else float("nan"),
        "max_sinkage_mm": 1000 * mean("max_sinkage_m"),
        # share of the episodes with a step outside the contact model (a wheel's info["wheel_invalid"])
        "outside": _share_outside(rows),
        "distance": mean("distance_m"),
        "drift": mean("lateral_drift_m"),
        "drift_per_m": mean("drift_per_m"),
        "time": mean("time_s"),
        "command": mean("mean_command"),
    }


_HEAD = (
    "| {first} | controller | episodes | success | blocked | energy/m (J/m) | CoT | mean slip | slip/m "
    "| max sinkage (mm) | outside model | distance (m) | lateral drift (m) | drift/m | time (s) "
    "| mean command |"
)


def _line(first, ctrl, a):
    def g(x, f):
        return "-" if not math.isfinite(x) else format(x, f)

    return (
        f"| {first} | {ctrl} | {a['n']} | {g(a['success'], '.0%')} | {g(a['blocked'], '.0%')} "
        f"| {g(a['energy_per_m'], '.0f')} | {g(a['cot'], '.2f')} | {g(a['mean_slip'], '.3f')} "
        f"| {g(a['mean_slip_dist'], '.3f')} "
        f"| {g(a['max_sinkage_mm'], '.1f')} | {g(a['outside'], '.0%')} | {g(a['distance'], '.2f')} "
        f"| {g(a['drift'], '.2f')} "
        f"| {g(a['drift_per_m'], '.3f')} | {g(a['time'], '.0f')} | {g(a['command'], '.2f')} |"
    )


def _ordered(values):
    seen = []
    for v in values:
        if v not in seen:
            seen.append(v)
    return seen


def summary_tables(rows: list[dict[str, str]]) -> str:
    """The markdown tables: per set and controller, per group, and paired scenario outcomes."""
    if not rows:
        return "(no episodes)\n"
    rows = sorted(rows, key=lambda r: (r["set"], r["scenario"], r["controller"], int(r["episode"])))
    ctrls = _ordered(r["controller"] for r in sorted(rows, key=lambda r: r["controller"] != "open_loop"))
    sets = _ordered(r["set"] for r in rows)
    out = ["## Per scenario set and controller", "", _HEAD.format(first="set"), "|---" * 16 + "|"]
    for s in sets:
        for c in ctrls:
            sub = [r for r in rows if r["set"] == s and r["controller"] == c]
            if sub:
                out.append(_line(s, c, _agg(sub)))
    for s in sets:
        srows = [r for r in rows if r["set"] == s]
        out += [
            "",
            f"## Set `{s}`: per group and controller",
            "",
            _HEAD.format(first="group"),
            "|---" * 16 + "|",
        ]
        for gname in _ordered(r["group"] for r in srows):
            for c in ctrls:
                sub = [r for r in srows if r["group"] == gname and r["controller"] == c]
                if sub:
                    out.append(_line(gname, c, _agg(sub)))
    # paired: per scenario, success rate of each controller against open_loop
    if "open_loop" in ctrls and len(ctrls) > 1:
        out += [
            "",
            "## Paired against open_loop (same scenarios, same episode seeds)",
            "",
            "Scenario counts compare success rates per scenario. Energy ratios are medians over "
            "paired episodes (controller / open_loop): energy per metre where both reached the goal, "
            "total energy where both were blocked (same distance).",
            "",
            "| set | controller | scenarios | more successes | fewer successes | same "
            "| E/m ratio, both succeeded (n) | energy ratio, both blocked (n) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        ep = {(r["scenario"], r["controller"], r["episode"]): r for r in rows}
        for s in sets:
            srows = [r for r in rows if r["set"] == s]
            for c in ctrls:
                if c == "open_loop":
                    continue
                better = worse = same = n = 0
                for scn in _ordered(r["scenario"] for r in srows):
                    a = [r for r in srows if r["scenario"] == scn and r["controller"] == "open_loop"]
                    b = [r for r in srows if r["scenario"] == scn and r["controller"] == c]
                    if not a or not b:
                        continue
                    n += 1
                    sa, sb = _agg(a), _agg(b)
                    if sb["success"] > sa["success"] + 1e-9:
                        better += 1
                    elif sb["success"] < sa["success"] - 1e-9:
                        worse += 1
                    else:
                        same += 1
                succ, blk = [], []
                for r in srows:
                    if r["controller"] != c:
                        continue
                    o = ep.get((r["scenario"], "open_loop", r["episode"]))
                    if o is None:
                        continue
                    if r["success"] == o["success"] == "1" and _f(o, "energy_per_m") > 0:
                        succ.append(_f(r, "energy_per_m") / _f(o, "energy_per_m"))
                    elif r["blocked"] == o["blocked"] == "1" and _f(o, "energy_J") > 0:
                        blk.append(_f(r, "energy_J") / _f(o, "energy_J"))

                def med(v):
                    return f"{np.median(v):.3f} ({len(v)})" if v else "-"

                out.append(f"| {s} | {c} | {n} | {better} | {worse} | {same} | {med(succ)} | {med(blk)} |")
        out += ["", *paired_differences(rows)]
    return "\n".join(out) + "\n"


#: paired differences: bootstrap resamples and confidence level of the CI
BOOTSTRAP_RESAMPLES, BOOTSTRAP_LEVEL = 2000, 0.95


def _mean_ci(d) -> str:
    """Mean of the paired differences ``d`` with a percentile bootstrap CI (scipy; fixed seed)."""
    d = np.asarray([x for x in d if math.isfinite(x)], dtype=float)
    if d.size == 0:
        return "-"
    if d.size < 2 or np.all(d == d[0]):
        return f"{d.mean():+.3g} (n {d.size})"
    from scipy.stats import bootstrap

    ci = bootstrap(
        (d,),
        np.mean,
        n_resamples=BOOTSTRAP_RESAMPLES,
        confidence_level=BOOTSTRAP_LEVEL,
        method="percentile",
        rng=np.random.default_rng(0),
    ).confidence_interval
    return f"{d.mean():+.3g} [{ci.low:+.3g}, {ci.high:+.3g}] (n {d.size})"


def paired_differences(rows: list[dict[str, str]]) -> list[str]:
    """Markdown lines: per set and controller, the mean paired difference (controller minus
    open_loop, same scenario and episode seed) of success, energy per metre and mean slip,
    with a 95 % percentile bootstrap CI over the pairs. Energy per metre is paired where both
    episodes moved at least :data:`MIN_MEAN_DISTANCE`."""
    ep = {(r["scenario"], r["controller"], r["episode"]): r for r in rows}
    ctrls = [c for c in _ordered(r["controller"] for r in rows) if c != "open_loop"]
    out = [
        "## Paired differences against open_loop (controller - open_loop, same episode seeds)",
        "",
        f"Mean over the paired episodes, [{BOOTSTRAP_LEVEL:.0%} percentile bootstrap CI, "
        f"{BOOTSTRAP_RESAMPLES} resamples] (n pairs). Success in fraction of episodes; energy/m "
        f"where both moved >= {MIN_MEAN_DISTANCE * 100:g} cm.",
        "",
        "| set | controller | d success | d energy/m (J/m) | d mean slip |",
        "|---|---|---|---|---|",
    ]
    for s in _ordered(r["set"] for r in rows):
        for c in ctrls:
            ds, de, dl = [], [], []
            for r in rows:
                if r["set"] != s or r["controller"] != c:
                    continue
                o = ep.get((r["scenario"], "open_loop", r["episode"]))
                if o is None:
                    continue
                ds.append((r["success"] == "1") - (o["success"] == "1"))
                if min(_f(r, "distance_m"), _f(o, "distance_m")) >= MIN_MEAN_DISTANCE:
                    de.append(_f(r, "energy_per_m") - _f(o, "energy_per_m"))
                dl.append(_f(r, "mean_slip") - _f(o, "mean_slip"))
            if ds:
                out.append(f"| {s} | {c} | {_mean_ci(ds)} | {_mean_ci(de)} | {_mean_ci(dl)} |")
    return out


def write_summary(rows: list[dict[str, str]], path: str | Path, command: str | None = None) -> Path:
    path = Path(path)
    terms: dict[str, int] = {}
    for r in rows:
        terms[r["termination"]] = terms.get(r["termination"], 0) + 1
    text = [
        "# rover-slip eval: summary",
        "",
        f"Command: `{command}`" if command else "",
        "",
        f"{len(rows)} episodes; terminations: "
        + ", ".join(f"{k} {v}" for k, v in sorted(terms.items(), key=lambda kv: -kv[1])),
        "",
        "Columns: success / blocked: fraction of episodes; energy/m: total wheel work over total "
        "distance (J/m); CoT: cost of transport E / (M g d) (-); mean slip: TRUE slip (simulator), "
        "mean over steps of the mean |slip| of the loaded wheels, averaged over episodes (a time "
        "average: a controller that creeps through a high-slip stretch weighs it more); slip/m: the "
        "same slip weighted by the distance covered in each step (over all episodes); lateral "
        "drift: largest |cross-track error| from the start-to-waypoint line; drift/m: final "
        "|cross-track error| per metre of advance along it; mean command: mean |wheel command| "
        "(fraction of the rate limit); outside model: share of episodes with a step (or the reset) "
        "in which a wheel left the contact model's validity (info['wheel_invalid']: their figures "
        "are outside the model). A '-' is undefined: e.g. energy/m and slip/m when the "
        "episodes moved less than 1 cm each on average (no energy per metre without metres).",
        "",
        summary_tables(rows),
    ]
    from ..serialization import atomic_write

    atomic_write(path, "\n".join(text))
    return path


# --- plots ------------------------------------------------------------------------------
def _savefig(fig, path: Path) -> None:
    from ..serialization import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=80, format="png")


_STYLES = ["-", "--", ":", "-.", (0, (5, 1, 1, 1)), (0, (1, 1))]
_MARKERS = ["o", "s", "^", "v", "D", "x"]


def write_plots(rows: list[dict[str, str]], out: Path, trace_dir: Path | None = None) -> list[Path]:
    """``success.png`` (success against step height and slope angle, per soil and controller)
    and ``slip_traces.png`` (from ``trace_dir``); returns the files written."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover - matplotlib is in the dev/plots extras
        return []
    made = []
    ctrls = _ordered(r["controller"] for r in sorted(rows, key=lambda r: r["controller"] != "open_loop"))
    panels = []  # (title, x-key, rows)
    for r in rows:
        r["_p"] = json.loads(r["params"]) if r.get("params") else {}
    steps = [r for r in rows if "step_height_R" in r["_p"]]
    for rover in _ordered(r["rover"] for r in steps):
        panels.append((f"step: {rover}", "step_height_R", [r for r in steps if r["rover"] == rover]))
    slopes = [r for r in rows if "slope_deg" in r["_p"]]
    for env_id in _ordered(r["env_id"] for r in slopes):
        sub = [r for r in slopes if r["env_id"] == env_id]
        for rover in _ordered(r["rover"] for r in sub):
            label = env_id.split("/")[-1].replace("-v0", "")
            panels.append((f"{label}: {rover}", "slope_deg", [r for r in sub if r["rover"] == rover]))
    if panels:
        from matplotlib.lines import Line2D

        # the panels fill the grid row by row; the legend takes a spare cell of the last row if
        # there is one, else a margin on the right (never a row of its own: no empty half)
        ncol = min(3, len(panels))
        nrow = math.ceil(len(panels) / ncol)
        spare = nrow * ncol > len(panels)
        width = 4.0 * ncol + (0.0 if spare else 2.4)
        fig, axes = plt.subplots(nrow, ncol, figsize=(width, 2.9 * nrow), squeeze=False)
        soils_all = _ordered(r["_p"].get("soil", r["soil"]) for _t, _x, sub in panels for r in sub)
        for ax, (title, xk, sub) in zip(axes.flat, panels, strict=False):
            soils = _ordered(r["_p"].get("soil", r["soil"]) for r in sub)
            xs_all = [float(r["_p"][xk]) for r in sub]
            span = (max(xs_all) - min(xs_all)) or 1.0
            for soil in soils:
                si = soils_all.index(soil)
                for ci, c in enumerate(ctrls):
                    pts: dict[float, list[float]] = {}
                    for r in sub:
                        if r["_p"].get("soil", r["soil"]) == soil and r["controller"] == c:
                            pts.setdefault(float(r["_p"][xk]), []).append(float(r["success"] == "1"))
                    if not pts:
                        continue
                    xs = sorted(pts)
                    # horizontal and vertical offsets (by controller and by soil) keep coinciding
                    # curves visible side by side instead of one hidden under another
                    dc, ds = ci - (len(ctrls) - 1) / 2, si - (len(soils_all) - 1) / 2
                    off = (dc * 0.015 + ds * 0.01) * span
                    voff = dc * 0.012 + ds * 0.03
                    ax.plot(
                        [x + off for x in xs],
                        [np.mean(pts[x]) + voff for x in xs],
                        color=f"C{si}",
                        linestyle=_STYLES[ci % len(_STYLES)],
                        marker=_MARKERS[ci % len(_MARKERS)],
                        markersize=3,
                        linewidth=1.0,
                    )
            ax.set_title(title, fontsize=9)
            ax.set_xlabel("step height (x R)" if xk == "step_height_R" else "slope (deg)", fontsize=8)
            ax.set_ylabel("success rate", fontsize=8)
            ax.set_ylim(-0.08, 1.08)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
        for ax in list(axes.flat)[len(panels) :]:
            ax.axis("off")
        handles = [Line2D([], [], color=f"C{i}", linewidth=3, label=s) for i, s in enumerate(soils_all)]
        handles += [
            Line2D(
                [],
                [],
                color="k",
                linestyle=_STYLES[ci % len(_STYLES)],
                marker=_MARKERS[ci % len(_MARKERS)],
                markersize=4,
                label=c,
            )
            for ci, c in enumerate(ctrls)
        ]
        legend = dict(handles=handles, fontsize=8, title="soil (colour) / controller", frameon=False)
        if spare:
            list(axes.flat)[len(panels)].legend(loc="center", **legend)
            fig.tight_layout()
        else:
            fig.tight_layout(rect=(0.0, 0.0, 1.0 - 2.4 / width, 1.0))
            fig.legend(loc="center right", **legend)
        p = out / "success.png"
        _savefig(fig, p)
        plt.close(fig)
        made.append(p)
    if trace_dir is not None and trace_dir.is_dir():
        files = sorted(trace_dir.glob("*.csv"))
        scens = _ordered(f.stem.split("__", 1)[0] for f in files)
        if files:
            fig, axes = plt.subplots(len(scens), 3, figsize=(13, 3.1 * len(scens)), squeeze=False)
            for row, scen in enumerate(scens):
                ax0, ax1, ax2 = axes[row]
                mine = [f for f in files if f.stem.split("__", 1)[0] == scen]
                for i, f in enumerate(mine):
                    with open(f, newline="") as fh:
                        recs = list(csv.DictReader(fh))
                    if not recs:
                        continue
                    ctrl = f.stem.split("__", 1)[1]
                    t = [float(r["time_s"]) for r in recs]
                    kw = dict(color=f"C{i}", linestyle=_STYLES[i % len(_STYLES)], linewidth=1.2, label=ctrl)
                    ax0.plot(t, [float(r["mean_slip"]) for r in recs], **kw)
                    if "s_hat" in recs[0]:
                        ax0.plot(
                            t, [float(r["s_hat"]) for r in recs], color=f"C{i}", linewidth=0.6, alpha=0.6
                        )
                    if "target" in recs[0]:
                        ax0.axhline(float(recs[0]["target"]), color=f"C{i}", linewidth=0.6, linestyle=":")
                    ax1.plot(t, [float(r["command"]) for r in recs], **kw)
                    ax2.plot([float(r["x"]) for r in recs], [float(r["y"]) for r in recs], **kw)
                ax0.set_title(f"{scen}\ntrue mean slip (thin: estimate, dotted: target)", fontsize=8)
                ax1.set_title("mean wheel command (fraction of max)", fontsize=8)
                ax2.set_title("path y against x (m)", fontsize=8)
                ax0.set_xlabel("time (s)", fontsize=8)
                ax1.set_xlabel("time (s)", fontsize=8)
                for ax in (ax0, ax1, ax2):
                    ax.grid(alpha=0.3)
                    ax.tick_params(labelsize=7)
                ax1.legend(fontsize=7)
            fig.tight_layout()
            p = out / "slip_traces.png"
            _savefig(fig, p)
            plt.close(fig)
            made.append(p)
    for r in rows:
        r.pop("_p", None)
    return made


# --- command line -----------------------------------------------------------------------
def build_parser(prog: str = "rover-slip eval") -> argparse.ArgumentParser:
    from .._cli import subcommand_parser

    p = subcommand_parser(prog, "Evaluate controllers on scenario sets (see rover_slip_env.tools.evaluate).")
    p.add_argument(
        "--scenarios",
        action="append",
        default=None,
        help="scenario-set TOML file(s) or shipped set names; repeat or comma-separate "
        "(default: every shipped set in configs/scenarios)",
    )
    p.add_argument(
        "--controllers",
        action="append",
        default=None,
        help="comma-separated controller specs: open_loop, slip_control, heading, oracle, X+heading, "
        "ppo:model.zip, sac:model.zip, name[key=value;...] (default: open_loop,slip_control)",
    )
    p.add_argument("--episodes", type=int, default=None, help="episodes per scenario (default: the set's)")
    p.add_argument("--out", default="results", help="output folder")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: min(2, cpus))")
    p.add_argument(
        "--max-steps", type=int, default=None, help="cap every episode at this many steps (default: no cap)"
    )
    p.add_argument("--trace", default=None, help="scenario whose episode 0 is traced (default: the sets')")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true", help="no PNG plots")
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local: a process pool on this machine; ray: Ray tasks (the ray extra)",
    )
    p.add_argument(
        "--address",
        default=None,
        help="with --backend ray: a running Ray cluster (HEAD:6379); default: a local Ray instance "
        "of --workers CPUs bound to 127.0.0.1",
    )

    from ..serialization import TRUST_PICKLE_HELP

    p.add_argument("--trust-pickle", action="store_true", help=TRUST_PICKLE_HELP + " (ppo:PATH models)")
    p.add_argument(
        "--model",
        choices=["edres", "coupled"],
        default=None,
        help="rover model for every scenario (env keyword 'model'; default: each env id's: -v0 EDRES, "
        "-v1 coupled). Use a separate --out folder per model",
    )
    p.add_argument(
        "--version",
        choices=["v0", "v1"],
        default=None,
        help="env id version for every scenario: RoverSlip/<Name>-vK becomes -<VERSION> (that version's "
        "model, reward and rules; --model then overrides only the model; default: each set's ids). "
        "Use a separate --out folder per version",
    )
    return p


def with_version(sets: Sequence[ScenarioSet], version: str) -> list[ScenarioSet]:
    """The scenario sets with every scenario's id moved to ``version`` (``RoverSlip/<Name>-v0``
    -> ``RoverSlip/<Name>-v1``): the scenario's own keywords stay, over that version's defaults."""
    from ..envs import ENV_IDS, VERSIONS

    if version not in VERSIONS:
        raise ValueError(f"--version {version!r} is not allowed; allowed: {list(VERSIONS)}")
    out = []
    for s in sets:
        scs = []
        for sc in s.scenarios:
            base, sep, v = sc.env_id.rpartition("-")
            new_id = f"{base}-{version}"
            if not sep or v not in VERSIONS or new_id not in ENV_IDS:
                names = sorted({i.rsplit("-", 1)[0] for i in ENV_IDS})
                raise ValueError(
                    f"{s.path}: scenario {sc.name!r}: env_id {sc.env_id!r} is not a RoverSlip/<Name>-vK id "
                    f"(allowed with --version: {names})"
                )
            scs.append(replace(sc, env_id=new_id))
        out.append(replace(s, scenarios=tuple(scs)))
    return out


def with_model(sets: Sequence[ScenarioSet], model: str) -> list[ScenarioSet]:
    """The scenario sets with the env keyword ``model`` set on every scenario."""
    out = []
    for s in sets:
        scs = tuple(replace(sc, env_kwargs={**sc.env_kwargs, "model": model}) for sc in s.scenarios)
        out.append(replace(s, scenarios=scs))
    return out


def main(argv: Sequence[str] | None = None, prog: str = "rover-slip eval") -> int:
    """The ``rover-slip eval`` command (``prog`` names it in its usage, errors and summary)."""
    from ..controllers import split_specs

    argv = list(sys.argv[1:] if argv is None else argv)
    a = build_parser(prog).parse_args(argv)
    try:
        if a.scenarios:
            paths = [s for item in a.scenarios for s in item.split(",") if s.strip()]
        else:
            from .._resources import config_dir

            paths = sorted(str(p) for p in (config_dir() / "scenarios").glob("*.toml"))
        sets = load_scenarios(paths)
        if a.version is not None:
            sets = with_version(sets, a.version)
        if a.model is not None:
            sets = with_model(sets, a.model)
        ctrls = split_specs(a.controllers) if a.controllers else ["open_loop", "slip_control"]
        if a.episodes is not None and a.episodes < 1:
            raise ValueError(f"--episodes {a.episodes} must be >= 1")
        if a.max_steps is not None and a.max_steps < 1:
            raise ValueError(f"--max-steps {a.max_steps} must be >= 1")
        cmd = f"{prog} " + " ".join(shlex.quote(x) for x in argv)
        res = evaluate(
            sets,
            ctrls,
            a.out,
            episodes=a.episodes,
            workers=a.workers,
            max_steps=a.max_steps,
            progress=not a.no_progress,
            plots=not a.no_plots,
            trace=a.trace,
            command=cmd,
            backend=a.backend,
            address=a.address,
            trust_pickle=a.trust_pickle,
        )
    except (ValueError, FileNotFoundError, IsADirectoryError, NotADirectoryError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    print(
        f"rover-slip eval: {res.n_run} episodes run, {res.n_skipped} already done; "
        f"{res.csv_path}, {res.summary_path}" + "".join(f", {p}" for p in res.plots)
    )
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main(prog="python -m rover_slip_env.tools.evaluate"))
