"""``rover-slip bench`` (or ``python -m rover_slip_env.tools.bench``): throughput on this machine.

Measures, in one run, with warm-up and the median over repeats:

* single-env ``step()`` throughput through ``gymnasium.make`` for every env id;
* vector-env throughput (env-steps/s) for several N (default 1, 64, 1024, 4096), through
  ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")`` (one batched stepper);
* the raw batched stepper (:class:`~rover_slip_env.physics.RoverSim`) without Gymnasium;
* peak memory per sub-env (tracemalloc while building and stepping the vector env, over N,
  the terrains it shares excluded);
* start-up: a fresh interpreter's import + ``make`` + reset + first step (compiled caches warm);
* when MuJoCo is installed, Gymnasium's ``HalfCheetah-v5`` single-env throughput in the same
  run and the ratios of ours to it.

Read it as: ``steps/s`` of one env is what an SB3 ``DummyVecEnv`` of one env sees;
``env-steps/s`` of the vector env is sub-envs x steps per second; ratios > 1 beat the
reference. Actions are random (seeded) and episodes auto-reset.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
import tracemalloc
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .._cli import UserError, run, write_text_atomic

DEFAULT_ENV = "RoverSlip/FlatTraction-v0"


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


def single_env_rate(env_id: str, steps: int, repeats: int, warmup: int = 5) -> float:
    import gymnasium as gym

    import rover_slip_env  # noqa: F401

    return _gym_env_rate(gym.make(env_id), steps, repeats, warmup)


def vector_env_rate(env_id: str, n_envs: int, steps: int, repeats: int) -> float:
    import gymnasium as gym

    import rover_slip_env  # noqa: F401

    env = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    shape = env.action_space.shape
    actions = [rng.uniform(-1, 1, shape).astype(np.float32) for _ in range(8)]

    def run(n):
        for i in range(n):
            env.step(actions[i % 8])

    run(1)
    rate = n_envs * _median_rate(run, steps, repeats)
    env.close()
    return rate


def raw_stepper_rate(n_rovers: int, steps: int, repeats: int, dt: float = 0.5) -> float:
    from ..physics import RoverSim, load_rover, terrain

    rover = load_rover("iares")
    ter = terrain.flat(size=(400.0, 40.0), cell_size=0.1, origin=(-5.0, -20.0))
    sim = RoverSim([rover] * n_rovers, ter)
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


def startup_seconds(env_id: str) -> float:
    code = (
        "import time; t = time.perf_counter(); import gymnasium as gym, rover_slip_env; "
        f"e = gym.make({env_id!r}); e.reset(seed=0); e.step(e.action_space.sample()); "
        "print(time.perf_counter() - t)"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)  # warm the caches
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    return float(out.stdout.strip().splitlines()[-1])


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
) -> dict:
    from tqdm.auto import tqdm

    import rover_slip_env

    ids = list(rover_slip_env.ENV_IDS if env_ids is None else env_ids)
    jobs = len(ids) + 2 * len(vector_sizes) + 3
    bar = tqdm(total=jobs, desc="bench", disable=not progress)
    res: dict = {
        "machine": {"python": sys.version.split()[0]},
        "single_env_steps_per_s": {},
        "vector_env_steps_per_s": {},
        "raw_stepper_steps_per_s": {},
    }
    hc = halfcheetah_rate(max(1000, 10 * single_steps), repeats)
    res["halfcheetah_v5_steps_per_s"] = hc
    bar.update()
    for env_id in ids:
        res["single_env_steps_per_s"][env_id] = single_env_rate(env_id, single_steps, repeats)
        bar.update()
    for n in vector_sizes:
        steps = max(2, vector_steps if n > 64 else 10 * vector_steps)
        res["vector_env_steps_per_s"][str(n)] = vector_env_rate(DEFAULT_ENV, n, steps, repeats)
        bar.update()
        res["raw_stepper_steps_per_s"][str(n)] = raw_stepper_rate(n, steps, repeats)
        bar.update()
    res["memory"] = memory_per_env(DEFAULT_ENV, max(vector_sizes))
    bar.update()
    res["startup_s"] = startup_seconds(DEFAULT_ENV)
    bar.update()
    bar.close()
    if hc:
        res["ratios_to_halfcheetah"] = {
            "single_env_" + k: v / hc for k, v in res["single_env_steps_per_s"].items()
        } | {"vector_env_N" + k: v / hc for k, v in res["vector_env_steps_per_s"].items()}
    return res


def format_table(res: dict) -> str:
    hc = res.get("halfcheetah_v5_steps_per_s")
    lines = ["| measurement | steps/s | ratio to HalfCheetah-v5 |", "|---|---|---|"]

    def row(name, v):
        ratio = f"{v / hc:.3g}" if hc else "n/a (MuJoCo not installed)"
        lines.append(f"| {name} | {v:,.0f} | {ratio} |")

    if hc:
        lines.append(f"| HalfCheetah-v5, single env (reference) | {hc:,.0f} | 1 |")
    for k, v in res["single_env_steps_per_s"].items():
        row(f"{k}, single env (gymnasium.make)", v)
    for k, v in res["vector_env_steps_per_s"].items():
        row(f"{DEFAULT_ENV} vector env, N = {k} (env-steps/s)", v)
    for k, v in res["raw_stepper_steps_per_s"].items():
        row(f"raw RoverSim.step, N = {k} (rover-steps/s)", v)
    m = res["memory"]
    lines += [
        "",
        f"memory: {m['per_env_bytes'] / 1024:.1f} kB per sub-env at N = {m['n_envs']} "
        f"(peak {m['peak_bytes'] / 2**20:.1f} MiB, "
        f"shared terrain {m['shared_terrain_bytes'] / 2**20:.1f} MiB)",
        f"start-up (import + make + reset + first step, caches warm): {res['startup_s']:.2f} s",
    ]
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
    from ..cli import subcommand_parser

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
        )
        print(format_table(res))
        if a.json:
            write_text_atomic(Path(a.json), json.dumps(res, indent=2, allow_nan=False) + "\n")
            print(f"JSON: {a.json}")

    return run(prog, go)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main(prog="python -m rover_slip_env.tools.bench"))
