"""``rover-slip bench`` (or ``python -m rover_slip_env.tools.bench``): throughput on this machine.

Measures, in one run, with warm-up and the median over repeats:

* single-env ``step()`` throughput through ``gymnasium.make`` for every env id;
* vector-env throughput (env-steps/s) for several N (default 1, 64, 1024, 4096), through
  ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")`` (one batched stepper);
* the vector env in a training-like steady state at the largest N up to 1024: episodes
  truncated at 50 steps, so ~N/50 rows start a new episode in every step (the figures above
  time a few steps without resets);
* the raw batched stepper (:class:`~rover_slip_env.physics.RoverSim`) without Gymnasium;
* peak memory per sub-env (tracemalloc while building and stepping the vector env, over N,
  the terrains it shares excluded), and, in a fresh interpreter, the bytes of every per-row
  buffer of the vector env at that N (arrays with one row per sub-env: episode state, rover
  state, stepper settings, observation and info buffers) and the process's resident-memory
  growth (``/proc/self/statm``: tracemalloc does not see numba's allocations) over N;
* start-up: a fresh interpreter's import + ``make`` + reset + first step (compiled caches warm),
  and the first run's numba compile time: the same in a fresh interpreter with
  ``NUMBA_CACHE_DIR`` pointed at an empty directory (cold) minus the warm time;
* the env layer's own cost per step (everything but ``RoverSim.step``, whose result is
  replayed): single env at N = 1 and the vector env at the largest N up to 1024;
* when MuJoCo is installed, Gymnasium's ``HalfCheetah-v5`` single-env throughput in the same
  run and the ratios of ours to it.

The single-env rates (and HalfCheetah's) run in a fresh interpreter with
``NUMBA_NUM_THREADS=1`` (one thread, as the targets are stated); the vector env runs with
the threads the process has, and its rate is also quoted per core (divided by the cores this
process may run on). ``--backend numpy|numba`` selects RoverSim's stepper (its ``backend``
option) for every measurement.

Read it as: ``steps/s`` of one env is what an SB3 ``DummyVecEnv`` of one env sees;
``env-steps/s`` of the vector env is sub-envs x steps per second; ratios > 1 beat the
reference. Actions are random (seeded) and episodes auto-reset.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .._cli import UserError, run, write_text_atomic

DEFAULT_ENV = "RoverSlip/FlatTraction-v0"
BACKENDS = ("numpy", "numba")


def check_backend(backend: str | None) -> None:
    """``UserError`` unless ``backend`` is None or a backend RoverSim offers."""
    if backend is None:
        return
    if backend not in BACKENDS:
        raise UserError(f"--backend {backend!r}: allowed: {', '.join(BACKENDS)}")
    from ..physics import RoverSim

    if "backend" not in inspect.signature(RoverSim.__init__).parameters:
        raise UserError(
            f"--backend {backend}: this RoverSim has no 'backend' option yet (the compiled stepper "
            "of issue 13 adds it); run without --backend (the numpy stepper)"
        )


def _env_kwargs(backend: str | None, info: str = "full") -> dict:
    kw = {} if backend is None else {"sim_options": {"backend": backend}}
    return kw if info == "full" else {**kw, "info": info}


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _median_rate(fn, count: int, repeats: int) -> float:
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn(count)
        rates.append(count / (time.perf_counter() - t))
    return statistics.median(rates)


def _gym_env_rate(env, steps: int, repeats: int, warmup: int) -> float:
    """Median steps/s of a single Gymnasium env with seeded random actions, auto-resetting."""
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(64)]

    def run(n):
        for i in range(n):
            _, _, term, trunc, _ = env.step(actions[i % 64])
            if term or trunc:
                env.reset()

    run(warmup)
    rate = _median_rate(run, steps, repeats)
    env.close()
    return rate


def single_env_rate(
    env_id: str, steps: int, repeats: int, warmup: int = 5, backend: str | None = None, info: str = "full"
) -> float:
    import gymnasium as gym

    import rover_slip_env  # noqa: F401

    return _gym_env_rate(gym.make(env_id, **_env_kwargs(backend, info)), steps, repeats, warmup)


def single_thread_rates(
    env_ids: Sequence[str],
    steps: int,
    repeats: int,
    hc_steps: int | None,
    backend: str | None = None,
    info: str = "full",
) -> dict:
    """{"single": {id: steps/s}, "halfcheetah": steps/s or None}, measured in a fresh
    interpreter with ``NUMBA_NUM_THREADS=1`` (and one BLAS / OpenMP thread)."""
    code = (
        "import json, sys; from rover_slip_env.tools import bench as b; a = json.loads(sys.argv[1]); "
        "out = {'single': {i: b.single_env_rate(i, a['steps'], a['repeats'], backend=a['backend'], "
        "info=a['info']) "
        "for i in a['ids']}, 'halfcheetah': b.halfcheetah_rate(a['hc'], a['repeats']) if a['hc'] else None}; "
        "print(json.dumps(out))"
    )
    args = {"ids": list(env_ids), "steps": steps, "repeats": repeats, "hc": hc_steps, "backend": backend}
    args["info"] = info
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    env.setdefault("PYTHONWARNINGS", "ignore")
    out = subprocess.run(
        [sys.executable, "-c", code, json.dumps(args)], check=True, capture_output=True, text=True, env=env
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _vector_rate(env_id, n_envs, steps, repeats, backend, info, episode_steps=None):
    """(env-steps/s, episode ends per timed step) of the native vector env with seeded random
    actions; ``episode_steps``: truncate episodes there and warm up past the first wave of
    truncations (else one warm-up step)."""
    import gymnasium as gym

    import rover_slip_env  # noqa: F401

    kw = _env_kwargs(backend, info)
    if episode_steps is not None:
        kw["max_episode_steps"] = episode_steps
    env = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **kw)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    shape = env.action_space.shape
    actions = [rng.uniform(-1, 1, shape).astype(np.float32) for _ in range(8)]
    ends = [0, 0]  # episode ends, steps

    def run(n):
        for i in range(n):
            _, _, term, trunc, _ = env.step(actions[i % 8])
            ends[0] += int(np.count_nonzero(term | trunc))
            ends[1] += 1

    run(1 if episode_steps is None else episode_steps + 10)
    ends[:] = [0, 0]
    rate = n_envs * _median_rate(run, steps, repeats)
    env.close()
    return rate, ends[0] / max(ends[1], 1)


def vector_env_rate(
    env_id: str, n_envs: int, steps: int, repeats: int, backend: str | None = None, info: str = "full"
) -> float:
    return _vector_rate(env_id, n_envs, steps, repeats, backend, info)[0]


def vector_autoreset_rate(
    env_id: str,
    n_envs: int,
    steps: int,
    repeats: int,
    episode_steps: int = 50,
    backend: str | None = None,
    info: str = "full",
) -> dict:
    """Env-steps/s of the vector env in a training-like steady state: episodes truncated at
    ``episode_steps`` steps, so about ``n_envs / episode_steps`` rows start a new episode in
    every step (Gymnasium's autoreset), after a warm-up past the first wave of truncations."""
    rate, ends = _vector_rate(env_id, n_envs, steps, repeats, backend, info, episode_steps)
    return {
        "n_envs": n_envs,
        "episode_steps": episode_steps,
        "env_steps_per_s": rate,
        "episode_ends_per_step": ends,
    }


def raw_stepper_rate(
    n_rovers: int, steps: int, repeats: int, dt: float = 0.5, backend: str | None = None
) -> float:
    from ..physics import RoverSim, load_rover, terrain

    rover = load_rover("iares")
    ter = terrain.flat(size=(400.0, 40.0), cell_size=0.1, origin=(-5.0, -20.0))
    sim = RoverSim([rover] * n_rovers, ter, **({} if backend is None else {"backend": backend}))
    rng = np.random.default_rng(0)
    y = np.linspace(-15, 15, n_rovers)
    state = sim.initial_state(y=y)
    rates = rng.uniform(0.2, 1.0, (n_rovers, 6)) * rover.max_wheel_rate
    box = {"s": state}

    def run(n):
        s = box["s"]
        for _ in range(n):
            s, _ = sim.step(s, rates, dt)
        box["s"] = sim.initial_state(y=y)

    run(1)
    return n_rovers * _median_rate(run, steps, repeats)


def memory_per_env(env_id: str, n_envs: int, steps: int = 3) -> dict:
    """Peak traced memory of a vector env over N (bytes), minus the terrains it shares."""
    import gymnasium as gym

    import rover_slip_env  # noqa: F401

    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    env = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, np.float32)
    for _ in range(steps):
        env.step(a)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    w = env.unwrapped.core.sim.world
    shared = w.heights.nbytes + w.labels.nbytes
    env.close()
    total = peak - base
    return {
        "n_envs": n_envs,
        "peak_bytes": total,
        "shared_terrain_bytes": shared,
        "per_env_bytes": (total - shared) / n_envs,
    }


def _rss_bytes() -> int:
    """The process's resident memory [bytes] (``/proc/self/statm``; 0 where there is none)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):  # pragma: no cover - not Linux
        return 0


def row_buffer_bytes(core) -> int:
    """Bytes of every per-row array of a core: arrays with a leading axis of ``core.n`` rows
    reachable from the core, its episode state, rover state, stepper and the compiled step's
    in-place records (each buffer once)."""
    from dataclasses import fields, is_dataclass

    n, seen, total = core.n, set(), 0

    def visit(x, depth=0):
        nonlocal total
        if isinstance(x, np.ndarray):
            base = x
            while isinstance(base.base, np.ndarray):
                base = base.base
            if x.ndim and x.shape[0] == n and id(base) not in seen:
                seen.add(id(base))
                total += base.nbytes
        elif depth < 3 and is_dataclass(x) and not isinstance(x, type):
            for f in fields(x):
                visit(getattr(x, f.name), depth + 1)
        elif depth < 2 and isinstance(x, (list, tuple)):
            for v in x:
                visit(v, depth + 1)

    # the core, its sim and the compiled step's records the envs step in place (InPlaceStepper)
    for obj in (core, core.sim, getattr(core, "_inplace", None)):
        if obj is not None:
            for v in vars(obj).values():
                visit(v)
    return total


def _rss_run(env_id: str, n_envs: int, steps: int, backend: str | None) -> dict:
    """One fresh interpreter: warm up a vector env of ``min(n_envs, PARALLEL_MIN_ROWS)`` rows
    (the compiled entry points the measured env runs, serial or threaded, loaded and the
    threading layer started: a fixed cost, not a per-row one), then the resident-memory growth
    of building, resetting and stepping ``n_envs`` rows, and their per-row buffer bytes."""
    from ..physics.kernel.step import PARALLEL_MIN_ROWS

    code = (
        "import json, sys; import numpy as np, gymnasium as gym, rover_slip_env; "
        "from rover_slip_env.tools import bench as b; a = json.loads(sys.argv[1]); "
        "e0 = gym.make_vec(a['id'], num_envs=a['warm'], vectorization_mode='vector_entry_point', **a['kw']); "
        "e0.reset(seed=0); z0 = np.zeros(e0.action_space.shape, np.float32); e0.step(z0); e0.step(z0); "
        "e0.close(); del e0; import gc; gc.collect(); "
        "r0 = b._rss_bytes(); "
        "e = gym.make_vec(a['id'], num_envs=a['n'], vectorization_mode='vector_entry_point', **a['kw']); "
        "e.reset(seed=0); z = np.zeros(e.action_space.shape, np.float32)\n"
        "for _ in range(a['steps']): e.step(z)\n"
        "c = e.unwrapped.core; w = c.sim.world; "
        "print(json.dumps({'rss_growth_bytes': b._rss_bytes() - r0, "
        "'row_buffer_bytes': b.row_buffer_bytes(c), "
        "'shared_terrain_bytes': int(w.heights.nbytes + w.labels.nbytes)}))"
    )
    warm = min(n_envs, PARALLEL_MIN_ROWS)
    args = {"id": env_id, "n": n_envs, "warm": warm, "steps": steps, "kw": _env_kwargs(backend)}
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    out = subprocess.run(
        [sys.executable, "-c", code, json.dumps(args)], check=True, capture_output=True, text=True, env=env
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def memory_rss(env_id: str, n_envs: int, steps: int = 3, backend: str | None = None) -> dict:
    """In fresh interpreters: the vector env's per-row buffer bytes and the resident-memory
    growth of building, resetting and stepping it, each over ``n_envs`` (the terrains it
    shares excluded from the growth; the compiled code and the threading layer loaded by a
    warm-up first, :func:`_rss_run`), and the marginal growth per sub-env between
    ``n_envs // 2`` and ``n_envs`` rows (what one more sub-env costs, the fixed part gone)."""
    m = _rss_run(env_id, n_envs, steps, backend)
    growth = m["rss_growth_bytes"] - m["shared_terrain_bytes"]
    out = {
        "n_envs": n_envs,
        **m,
        "row_buffer_bytes_per_env": m["row_buffer_bytes"] / n_envs,
        "rss_growth_bytes_per_env": growth / n_envs,
    }
    half = n_envs // 2
    if half >= 1 and n_envs - half >= 1:
        h = _rss_run(env_id, half, steps, backend)
        out["rss_marginal_bytes_per_env"] = (m["rss_growth_bytes"] - h["rss_growth_bytes"]) / (n_envs - half)
        out["rss_marginal_from"] = half
    return out


def _startup_code(env_id: str, backend: str | None) -> str:
    return (
        "import time; t = time.perf_counter(); import gymnasium as gym, rover_slip_env; "
        f"e = gym.make({env_id!r}, **{_env_kwargs(backend)!r}); e.reset(seed=0); "
        "e.step(e.action_space.sample()); "
        "print(time.perf_counter() - t)"
    )


def _run_timed(code: str, env: dict | None = None) -> float:
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True, env=env
    )
    return float(out.stdout.strip().splitlines()[-1])


def startup_seconds(env_id: str, backend: str | None = None) -> float:
    code = _startup_code(env_id, backend)
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)  # warm the caches
    return _run_timed(code)


def compile_seconds(env_id: str, backend: str | None = None) -> dict:
    """The first run's start-up with an empty numba cache (``NUMBA_CACHE_DIR`` a fresh temp
    directory: every compiled function compiles), the same once that cache is warm, and the
    difference (the compile time a first run pays)."""
    code = _startup_code(env_id, backend)
    with tempfile.TemporaryDirectory(prefix="rover-slip-numba-") as d:
        env = {**os.environ, "NUMBA_CACHE_DIR": d, "PYTHONWARNINGS": "ignore"}
        cold = _run_timed(code, env)
        warm = _run_timed(code, env)
    return {"cold_s": cold, "warm_s": warm, "compile_s": cold - warm}


def env_layer_seconds(env_id: str, n_envs: int, steps: int, repeats: int = 3) -> float:
    """Median seconds per step of the env layer alone: the stepper's step skipped (the
    compiled records keep one real step's results; on numpy ``RoverSim.step`` replays one
    real step's result), so the rovers stand still (no episode ends:
    ``immobilised_time`` and the step limit are lifted). ``n_envs = 0``: the single env through
    ``gymnasium.make``; else the vector env of ``n_envs``."""
    import gymnasium as gym

    import rover_slip_env  # noqa: F401

    kw = {"immobilised_time": 1e9, "max_episode_steps": 10**9}
    if n_envs:
        env = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **kw)
    else:
        env = gym.make(env_id, **kw)
    env.reset(seed=0)
    core = env.unwrapped.core
    a = np.full(env.action_space.shape, 0.5, np.float32)
    env.step(a)  # one real step: its results stay in the records / are replayed
    ip = core._records()
    if ip is not None:  # the compiled step on the core's records: skip it, they keep that step
        ip.step = lambda om, dt, active=None: None
    else:
        sim = core.sim
        result = sim.step(core.state, np.full((core.n, 6), 0.5 * core.w_max), core.dt)
        sim.step = lambda state, rates, dt: result
    times = []
    for _ in range(steps + 3):
        t = time.perf_counter()
        env.step(a)
        times.append(time.perf_counter() - t)
    env.close()
    return statistics.median(times[3:])


def halfcheetah_rate(steps: int, repeats: int) -> float | None:
    try:
        import gymnasium as gym

        env = gym.make("HalfCheetah-v5")
    except Exception:  # MuJoCo not installed
        return None
    return _gym_env_rate(env, steps, repeats, warmup=100)


def run_benchmark(
    env_ids: Sequence[str] | None = None,
    vector_sizes: Sequence[int] = (1, 64, 1024, 4096),
    single_steps: int = 200,
    vector_steps: int = 5,
    repeats: int = 3,
    progress: bool = True,
    compile_time: bool = True,
    backend: str | None = None,
    info: str = "full",
) -> dict:
    from tqdm.auto import tqdm

    import rover_slip_env

    check_backend(backend)
    ids = list(rover_slip_env.ENV_IDS if env_ids is None else env_ids)
    jobs = 2 * len(vector_sizes) + 7 + int(compile_time)
    bar = tqdm(total=jobs, desc="bench", disable=not progress)
    n_cores = cores()
    res: dict = {
        "machine": {"python": sys.version.split()[0], "cores": n_cores, "backend": backend or "default"},
        "info": info,
        "single_env_steps_per_s": {},
        "vector_env_steps_per_s": {},
        "vector_env_steps_per_s_per_core": {},
        "raw_stepper_steps_per_s": {},
    }
    one = single_thread_rates(ids, single_steps, repeats, max(1000, 10 * single_steps), backend, info)
    hc = one["halfcheetah"]
    res["halfcheetah_v5_steps_per_s"] = hc
    res["single_env_steps_per_s"] = one["single"]
    res["single_env_threads"] = 1
    bar.update(2)
    for n in vector_sizes:
        steps = max(2, vector_steps if n > 64 else 10 * vector_steps)
        rate = vector_env_rate(DEFAULT_ENV, n, steps, repeats, backend, info)
        res["vector_env_steps_per_s"][str(n)] = rate
        res["vector_env_steps_per_s_per_core"][str(n)] = rate / n_cores
        bar.update()
        res["raw_stepper_steps_per_s"][str(n)] = raw_stepper_rate(n, steps, repeats, backend=backend)
        bar.update()
    n_layer = max([n for n in vector_sizes if n <= 1024] or [min(vector_sizes)])
    res["vector_env_autoreset"] = vector_autoreset_rate(
        DEFAULT_ENV, n_layer, max(5, 4 * vector_steps), repeats, backend=backend, info=info
    )
    bar.update()
    n_big = max(vector_sizes)
    res["memory"] = memory_per_env(DEFAULT_ENV, n_big)
    res["memory_rss"] = memory_rss(DEFAULT_ENV, n_big, backend=backend)
    bar.update()
    res["env_layer_s_per_step"] = {
        "single_N1": env_layer_seconds(DEFAULT_ENV, 0, max(20, single_steps)),
        f"vector_N{n_layer}": env_layer_seconds(DEFAULT_ENV, n_layer, max(5, 2 * vector_steps)),
    }
    bar.update()
    res["startup_s"] = startup_seconds(DEFAULT_ENV, backend)
    bar.update()
    if compile_time:
        res["numba_compile"] = compile_seconds(DEFAULT_ENV, backend)
        bar.update()
    bar.close()
    if hc:
        res["ratios_to_halfcheetah"] = {
            "single_env_" + k: v / hc for k, v in res["single_env_steps_per_s"].items()
        } | {"vector_env_N" + k: v / hc for k, v in res["vector_env_steps_per_s"].items()}
        a = res["vector_env_autoreset"]
        res["ratios_to_halfcheetah"][f"vector_env_autoreset_N{a['n_envs']}"] = a["env_steps_per_s"] / hc
    return res


def format_table(res: dict) -> str:
    hc = res.get("halfcheetah_v5_steps_per_s")
    lines = ["| measurement | steps/s | ratio to HalfCheetah-v5 |", "|---|---|---|"]

    def row(name, v):
        ratio = f"{v / hc:.3g}" if hc else "n/a (MuJoCo not installed)"
        lines.append(f"| {name} | {v:,.0f} | {ratio} |")

    if hc:
        lines.append(f"| HalfCheetah-v5, single env (reference, one thread) | {hc:,.0f} | 1 |")
    lean = ", info='lean'" if res.get("info", "full") == "lean" else ""
    for k, v in res["single_env_steps_per_s"].items():
        row(f"{k}, single env (gymnasium.make, one thread{lean})", v)
    per_core = res.get("vector_env_steps_per_s_per_core", {})
    n_cores = res.get("machine", {}).get("cores", 1)
    for k, v in res["vector_env_steps_per_s"].items():
        row(f"{DEFAULT_ENV} vector env, N = {k} (env-steps/s, {n_cores} cores{lean})", v)
        if k in per_core:
            row(f"{DEFAULT_ENV} vector env, N = {k} (env-steps/s per core)", per_core[k])
    if "vector_env_autoreset" in res:
        a = res["vector_env_autoreset"]
        row(
            f"{DEFAULT_ENV} vector env, N = {a['n_envs']}, episodes of {a['episode_steps']} steps "
            f"({a['episode_ends_per_step']:.1f} resets per step; env-steps/s, {n_cores} cores{lean})",
            a["env_steps_per_s"],
        )
    for k, v in res["raw_stepper_steps_per_s"].items():
        row(f"raw RoverSim.step, N = {k} (rover-steps/s)", v)
    m = res["memory"]
    lines += [
        "",
        f"memory: {m['per_env_bytes'] / 1024:.1f} kB per sub-env at N = {m['n_envs']} "
        f"(tracemalloc peak {m['peak_bytes'] / 2**20:.1f} MiB, "
        f"shared terrain {m['shared_terrain_bytes'] / 2**20:.1f} MiB)",
    ]
    if "memory_rss" in res:
        r = res["memory_rss"]
        lines.append(
            f"memory: per-row buffers {r['row_buffer_bytes_per_env'] / 1024:.2f} kB per sub-env, "
            f"resident-memory growth {r['rss_growth_bytes_per_env'] / 1024:.2f} kB per sub-env "
            f"at N = {r['n_envs']} (/proc/self/statm, shared terrain excluded)"
        )
        if "rss_marginal_bytes_per_env" in r:
            lines.append(
                f"memory: marginal resident growth {r['rss_marginal_bytes_per_env'] / 1024:.2f} kB per "
                f"sub-env from N = {r['rss_marginal_from']} to {r['n_envs']}"
            )
    if "env_layer_s_per_step" in res:
        parts = [f"{k}: {1e6 * v:,.0f} us" for k, v in res["env_layer_s_per_step"].items()]
        lines.append("env layer per step (RoverSim.step excluded): " + ", ".join(parts))
    lines.append(f"start-up (import + make + reset + first step, caches warm): {res['startup_s']:.2f} s")
    if "numba_compile" in res:
        c = res["numba_compile"]
        lines.append(
            f"first run (empty numba cache): {c['cold_s']:.2f} s, of which compiling {c['compile_s']:.2f} s "
            f"(warm cache {c['warm_s']:.2f} s)"
        )
    return "\n".join(lines)


def _int_list(text: str, option: str) -> list[int]:
    try:
        vals = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise UserError(
            f"{option} {text!r}: expected comma-separated integers >= 1, e.g. 1,64,1024"
        ) from None
    if not vals or min(vals) < 1:
        raise UserError(f"{option} {text!r}: expected comma-separated integers >= 1, e.g. 1,64,1024")
    return vals


def _env_ids(text: str | None) -> list[str] | None:
    """The ids of ``--envs``, each checked against gymnasium's registry before anything runs."""
    if text is None:
        return None
    import gymnasium as gym

    import rover_slip_env

    ids = [t.strip() for t in text.split(",") if t.strip()]
    bad = [i for i in ids if i not in gym.registry]
    if bad or not ids:
        raise UserError(
            f"--envs {text!r}: unknown env id(s) {bad}; rover-slip-env's ids: "
            f"{', '.join(rover_slip_env.ENV_IDS)} (or any id registered in gymnasium)"
        )
    return ids


def build_parser(prog: str = "rover-slip bench") -> argparse.ArgumentParser:
    from .._cli import subcommand_parser

    p = subcommand_parser(
        prog,
        __doc__.split("\n\n")[0].replace("``", "")
        + " Warm-up, then the median of --repeats timed runs; a few minutes with the default sizes.",
    )
    p.add_argument(
        "--envs", default=None, help="comma-separated env ids for the single-env rates (default: all)"
    )
    p.add_argument(
        "--sizes", default="1,64,1024,4096", help="vector-env and raw-stepper sizes N, comma-separated"
    )
    p.add_argument("--single-steps", type=int, default=200, help="timed steps per single-env repeat")
    p.add_argument(
        "--vector-steps", type=int, default=5, help="timed steps per vector-env repeat (x10 for N <= 64)"
    )
    p.add_argument("--repeats", type=int, default=3, help="timed repeats; the median is reported")
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="numba",
        help="RoverSim's stepper for every measurement (its backend option): numba (default, the "
        "envs' default: the compiled stepper) or numpy (the reference, the speed before issue 13)",
    )
    p.add_argument(
        "--info",
        choices=("full", "lean"),
        default="full",
        help="the envs' info for the single- and vector-env rates: full (default, every key) or lean "
        "(is_success and termination only: the env option info='lean')",
    )
    p.add_argument(
        "--no-compile-time",
        action="store_true",
        help="skip the first-run numba compile time (a fresh interpreter with an empty cache)",
    )
    p.add_argument("--json", default=None, help="also write the results as JSON to this file (default: none)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: Sequence[str] | None = None, prog: str = "rover-slip bench") -> int:
    a = build_parser(prog).parse_args(argv)

    def go():
        for opt, v in (
            ("--single-steps", a.single_steps),
            ("--vector-steps", a.vector_steps),
            ("--repeats", a.repeats),
        ):
            if v < 1:
                raise UserError(f"{opt} {v}: must be an integer >= 1")
        res = run_benchmark(
            _env_ids(a.envs),
            _int_list(a.sizes, "--sizes"),
            a.single_steps,
            a.vector_steps,
            a.repeats,
            not a.no_progress,
            compile_time=not a.no_compile_time,
            backend=a.backend,
            info=a.info,
        )
        print(format_table(res))
        if a.json:
            write_text_atomic(Path(a.json), json.dumps(res, indent=2, allow_nan=False) + "\n")
            print(f"JSON: {a.json}")

    return run(prog, go)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main(prog="python -m rover_slip_env.tools.bench"))
