"""Baseline table: PPO and SAC on every env id, several seeds, next to every reference controller.

One command trains each (id, algorithm, seed) with ``train/train.py`` (the shipped YAML of
``train/hyperparams/``, the stated budget in env steps), evaluates every trained model and every
reference controller with the evaluation harness's episode
(:func:`rover_slip_env.tools.evaluate.run_episode`: the same env, seeds and metrics as
``rover-slip eval``) on fixed evaluation seeds, and writes a markdown table and learning curves
into ``docs/``::

    NUMBA_NUM_THREADS=1 nice -n 10 python train/benchmark.py --steps ppo=100000,sac=30000 --seeds 0,1,2 \\
        --out results/benchmark --docs docs/baselines.md

The table gives, per id and agent: success rate, return, energy per metre (J/m) and mean slip,
each as the mean and the standard deviation over the seeds (a controller has one "seed": its
episodes' spread is shown instead), and the success and return normalised between open loop
(0) and the oracle (1): ``(x - x_open_loop) / (x_oracle - x_open_loop)`` ("oracle" =
``oracle+heading``, the slip controller on the true slip with heading keeping; n/a where the two
are equal). The learning curves are the training episodes' returns (``monitor.csv``), binned
over env steps (the running sum of episode lengths, SB3's convention), mean and spread (min-max)
over the seeds.

Runs already trained under ``--out`` (a ``model.zip`` in the run folder) are reused, so an
interrupted benchmark continues where it stopped, and ``--ids`` splits the table over
processes (each writes its own ``--out``/``--docs``; ``--merge`` joins their ``results.json``
into one table). ``--steps`` is one budget for every algorithm or one per algorithm
(``ppo=100000,sac=30000``: SAC's gradient step per env step makes its env step ~4x dearer
here). The trained models are loaded with ``trust_pickle=True``: they are this command's own output.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "train"))

#: the reference controllers evaluated beside the agents (harness controller specs)
REFERENCES = ("open_loop", "heading", "slip_control+heading", "oracle+heading", "route_oracle")
OPEN_LOOP, ORACLE = "open_loop", "oracle+heading"
METRICS = ("success", "return", "energy_per_m", "mean_slip")


def parse_budgets(text: str, algos: Sequence[str]) -> dict[str, int]:
    """``"200000"`` (every algorithm) or ``"ppo=100000,sac=30000"`` -> {algo: env steps}."""
    text = text.strip()
    try:
        if "=" not in text:
            n = int(float(text))
            out = {a: n for a in algos}
        else:
            out = {}
            for part in text.split(","):
                k, v = part.split("=")
                out[k.strip().lower()] = int(float(v))
    except (ValueError, OverflowError):
        raise ValueError(f"--steps {text!r}: expected N or algo=N,algo=N (env steps)") from None
    missing = [a for a in algos if a not in out]
    if missing:
        raise ValueError(f"--steps {text!r}: no budget for {missing}")
    bad = {a: n for a, n in out.items() if n <= 0}
    if bad:
        raise ValueError(f"--steps {text!r}: budgets must be > 0 env steps, got {bad}")
    return {a: out[a] for a in algos}


# --- pure helpers (tested) -------------------------------------------------------------------
#: the normalised score is n/a where open loop and the oracle differ by less than this fraction
#: of the larger of their magnitudes (and 1e-12): a near-zero denominator only magnifies noise
NORMALISE_MIN_GAP = 0.05


def normalised(x: float, open_loop: float, oracle: float) -> float:
    """``(x - open_loop) / (oracle - open_loop)``: 0 at open loop, 1 at the oracle (NaN where
    the two are undefined or nearly equal: :data:`NORMALISE_MIN_GAP`)."""
    d = oracle - open_loop
    if not (math.isfinite(x) and math.isfinite(d)):
        return float("nan")
    if abs(d) < max(1e-12, NORMALISE_MIN_GAP * max(abs(oracle), abs(open_loop))):
        return float("nan")
    return (x - open_loop) / d


def read_monitor(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(env steps at each episode's end, episode returns) of an SB3 ``monitor.csv`` (a ``#``
    JSON line, then ``r,l,t,...``), episodes in the order they ended. The steps are the running
    sum of the episode lengths, SB3's own convention (``results_plotter.ts2xy`` with
    ``X_TIMESTEPS``; not used here: it needs pandas): with parallel envs it counts the steps
    of the episodes ended so far, not the steps the other envs are into their episodes."""
    with open(path, newline="") as f:
        lines = [ln for ln in f if not ln.startswith("#")]
    rows = list(csv.DictReader(lines))
    r = np.array([float(x["r"]) for x in rows])
    steps = np.cumsum([int(x["l"]) for x in rows])
    return steps, r


def binned_curve(
    runs: Sequence[tuple[np.ndarray, np.ndarray]], budget: int, bins: int = 20
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Learning curves of several seeds on one grid: (bin centres [env steps], mean, min, max over
    the seeds of each seed's mean return of the episodes that ended in the bin; NaN where a seed
    has none)."""
    edges = np.linspace(0, budget, bins + 1)
    per = np.full((len(runs), bins), np.nan)
    for i, (steps, ret) in enumerate(runs):
        k = np.clip(np.searchsorted(edges, steps, side="right") - 1, 0, bins - 1)
        for b in range(bins):
            sel = ret[(k == b) & (steps <= budget)]
            if sel.size:
                per[i, b] = float(np.mean(sel))
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            mean, lo, hi = np.nanmean(per, 0), np.nanmin(per, 0), np.nanmax(per, 0)
    return (edges[:-1] + edges[1:]) / 2, mean, lo, hi


def summarise(values: Sequence[float]) -> tuple[float, float]:
    """(mean, standard deviation) of the finite values (NaN, NaN without any)."""
    v = np.array([x for x in values if math.isfinite(x)], float)
    if not v.size:
        return float("nan"), float("nan")
    return float(v.mean()), float(v.std(ddof=0))


def _fmt(m: float, s: float | None = None, digits: int = 2) -> str:
    if not math.isfinite(m):
        return "n/a"
    return f"{m:.{digits}f}" if s is None or not math.isfinite(s) else f"{m:.{digits}f} ± {s:.{digits}f}"


# --- one episode's metrics -------------------------------------------------------------------
def episode(scenario, controller: str, k: int) -> dict[str, float]:
    """The harness's episode ``k``: its success, return, energy per metre and mean slip."""
    from rover_slip_env.tools.evaluate import run_episode

    row, _ = run_episode(scenario, controller, k, trust_pickle=True)

    def f(key):
        try:
            return float(row[key])
        except (KeyError, ValueError):
            return float("nan")

    return {m: f(m) for m in METRICS}


def evaluate_agent(scenario, controller: str, episodes: int) -> dict[str, float]:
    """Means over ``episodes`` evaluation episodes of each metric."""
    eps = [episode(scenario, controller, k) for k in range(episodes)]
    return {m: summarise([e[m] for e in eps])[0] for m in METRICS} | {
        f"{m}_std": summarise([e[m] for e in eps])[1] for m in METRICS
    }


# --- the command ------------------------------------------------------------------------------
def run_folder(out: Path, algo: str, env_id: str, seed: int) -> Path:
    """Where ``train_run`` trains (id, algorithm, seed) under ``out``."""
    return out / "runs" / algo / f"{env_id.replace('/', '-')}_seed{seed}"


def train_run(out: Path, algo: str, env_id: str, seed: int, steps: int) -> Path:
    import train as trainer

    run = run_folder(out, algo, env_id, seed)
    name = run.name
    if (run / "model.zip").is_file():
        import yaml

        cfg = run / "config.yml"
        if not cfg.is_file():
            raise SystemExit(f"{run}: a model.zip without its config.yml; move the run away")
        done = yaml.safe_load(cfg.read_text()).get("n_timesteps")
        if done != steps:
            raise SystemExit(
                f"{run}: trained for {done} env steps, this benchmark's budget is {steps}; "
                "use another --out (or move the run away)"
            )
        return run
    if run.exists():  # an interrupted run: start it again
        import shutil

        shutil.rmtree(run)
    argv = [
        "--algo", algo, "--env", env_id, "-n", str(steps), "--seed", str(seed),
        "-f", str(out / "runs"), "--run-name", name, "--eval-freq", "0", "--save-freq", "0",
        "--no-progress-bar",
    ]  # fmt: skip
    return Path(trainer.main(argv))


def write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def table(results: Mapping[str, Mapping[str, Mapping[str, float]]]) -> str:
    """Markdown: one row per id and agent (``results[id][agent]`` -> metrics with ``_std``)."""
    head = (
        "| id | agent | success | return | energy per m (J/m) | mean slip "
        "| success (normalised) | return (normalised) |"
    )
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    for env_id, agents in results.items():
        ol, orc = agents.get(OPEN_LOOP, {}), agents.get(ORACLE, {})
        for agent, m in agents.items():
            ns = normalised(m["success"], ol.get("success", math.nan), orc.get("success", math.nan))
            nr = normalised(m["return"], ol.get("return", math.nan), orc.get("return", math.nan))
            lines.append(
                f"| `{env_id}` | {agent} | {_fmt(m['success'], m['success_std'])} "
                f"| {_fmt(m['return'], m['return_std'], 1)} "
                f"| {_fmt(m['energy_per_m'], m['energy_per_m_std'], 0)} "
                f"| {_fmt(m['mean_slip'], m['mean_slip_std'])} | {_fmt(ns)} | {_fmt(nr)} |"
            )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ids", default="", help="comma-separated env ids (default: every RoverSlip id)")
    ap.add_argument("--algos", default="ppo,sac")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument(
        "--steps", default="200000", help="env steps per training run: N, or per algorithm ppo=N,sac=M"
    )
    ap.add_argument("--eval-episodes", type=int, default=10)
    ap.add_argument("--eval-seed", type=int, default=90_000, help="scenario seed of the evaluation episodes")
    ap.add_argument("--out", default="results/benchmark")
    ap.add_argument("--docs", default="docs/baselines.md")
    ap.add_argument(
        "--merge", default="",
        help="comma-separated --out folders of earlier (partial) runs: join their results.json into "
        "one table and plots (no training, no evaluation)",
    )  # fmt: skip
    a = ap.parse_args(argv)
    cmd = "python train/benchmark.py " + " ".join(sys.argv[1:] if argv is None else argv)
    out, docs = Path(a.out), Path(a.docs)
    if a.merge:
        parts = [json.loads((Path(d) / "results.json").read_text()) for d in a.merge.split(",")]
        data = merge_parts(parts)
    else:
        data = run_benchmark(a, out, cmd)
    curves = {
        (env_id, algo): [read_monitor(Path(r) / "monitor.csv") for r in runs]
        for env_id, per_algo in data["runs"].items()
        for algo, runs in per_algo.items()
    }
    plots = _plot(curves, data["budgets"], docs.parent / "img")
    text = document(data, plots, cmd)
    write_atomic(docs, text)
    print(text)
    return 0


def run_benchmark(a, out: Path, cmd: str) -> dict:
    """Train and evaluate (``a``: the parsed arguments); the JSON-able results, also written to
    ``out/results.json`` after each id."""
    import rover_slip_env  # noqa: F401
    from rover_slip_env.envs import ENV_IDS
    from rover_slip_env.tools.evaluate import Scenario

    ids = a.ids.split(",") if a.ids else list(ENV_IDS)
    unknown = [i for i in ids if i not in ENV_IDS]
    if unknown:
        raise SystemExit(f"--ids: unknown env id(s) {unknown}; known: {list(ENV_IDS)}")
    algos = [x.strip().lower() for x in a.algos.split(",")]
    seeds = [int(s) for s in a.seeds.split(",")]
    try:
        budgets = parse_budgets(a.steps, algos)
    except ValueError as e:
        raise SystemExit(str(e)) from None
    t0 = time.time()
    results: dict[str, dict[str, dict[str, float]]] = {}
    runs: dict[str, dict[str, list[str]]] = {}
    train_s: dict[str, list[float]] = {algo: [] for algo in algos}

    def say(msg):
        print(f"[{time.time() - t0:6.0f} s] {msg}", flush=True)

    for env_id in ids:
        sc = Scenario(name=env_id, group=env_id, env_id=env_id, seed=a.eval_seed, env_kwargs={})
        results[env_id] = {}
        for c in REFERENCES:
            results[env_id][c] = evaluate_agent(sc, c, a.eval_episodes)
            say(f"{env_id} {c}: success {results[env_id][c]['success']:.2f}")
        runs[env_id] = {}
        for algo in algos:
            per_seed, folders = [], []
            for seed in seeds:
                t1 = time.time()
                trained = (run_folder(out, algo, env_id, seed) / "model.zip").is_file()
                run = train_run(out, algo, env_id, seed, budgets[algo])
                if not trained:
                    train_s[algo].append(time.time() - t1)
                per_seed.append(evaluate_agent(sc, f"{algo}:{run / 'model.zip'}", a.eval_episodes))
                folders.append(str(run.resolve()))  # absolute: --merge may run elsewhere
                say(f"{env_id} {algo} seed {seed}: success {per_seed[-1]['success']:.2f}")
            m = {k: summarise([p[k] for p in per_seed])[0] for k in METRICS}
            m |= {f"{k}_std": summarise([p[k] for p in per_seed])[1] for k in METRICS}
            results[env_id][f"{algo.upper()} ({len(seeds)} seeds)"] = m
            runs[env_id][algo] = folders
        data = {
            "budgets": budgets,
            "seeds": seeds,
            "eval_episodes": a.eval_episodes,
            "eval_seed": a.eval_seed,
            "wall_s": time.time() - t0,
            "train_s": train_s,
            "results": results,
            "runs": runs,
            "commands": [cmd],
        }
        # after each id, so that an interrupted benchmark's finished ids can be --merge'd
        write_atomic(out / "results.json", json.dumps(data, indent=1))
    return data


def merge_parts(parts: Sequence[Mapping]) -> dict:
    """One results dict from several partial runs' (same budgets, seeds and evaluation)."""
    keys = ("budgets", "seeds", "eval_episodes", "eval_seed")
    for p in parts[1:]:
        diff = [k for k in keys if p[k] != parts[0][k]]
        if diff:
            raise SystemExit(f"--merge: the parts differ in {diff}; they cannot share one table")
    merged = {k: parts[0][k] for k in keys}
    merged["wall_s"] = sum(p["wall_s"] for p in parts)
    merged["part_wall_s"] = [p["wall_s"] for p in parts]
    merged["train_s"] = {
        algo: [t for p in parts for t in p["train_s"].get(algo, [])] for algo in parts[0]["budgets"]
    }
    merged["results"], merged["runs"], merged["commands"] = {}, {}, []
    for p in parts:
        twice = sorted(set(p["results"]) & set(merged["results"]))
        if twice:
            raise SystemExit(f"--merge: {twice} appear in more than one part; merge each id once")
        merged["results"].update(p["results"])
        merged["runs"].update(p["runs"])
        merged["commands"] += p.get("commands", [])
    return merged


def document(data: Mapping, plots: Mapping[str, str], cmd: str) -> str:
    """The markdown page: how it was made, the table, the learning curves."""
    budgets = ", ".join(f"{algo.upper()} {n:,} env steps" for algo, n in data["budgets"].items())
    rates = []
    for algo, ts in data["train_s"].items():
        if ts:
            rates.append(f"{algo.upper()} {data['budgets'][algo] * len(ts) / sum(ts):.0f} env steps/s")
    made = "; ".join(f"`{c}`" for c in data.get("commands", [])) or f"`{cmd}`"
    return (
        "# Baselines (generated by `train/benchmark.py`)\n\n"
        f"Made by {made}"
        + (f", joined by `{cmd}`" if cmd not in data.get("commands", []) else "")
        + f". Budget per training run: {budgets} (the shipped YAML of `train/hyperparams/`), seeds "
        f"{data['seeds']}; evaluation: {data['eval_episodes']} episodes per agent on the harness's fixed "
        f"seeds (`episode_seed({data['eval_seed']}, k)`). Agents' spread: the standard deviation over "
        "the seeds of each seed's mean; controllers': over their episodes. Normalised: open loop = 0, "
        "oracle (`oracle+heading`) = 1. "
        + (
            f"Wall time of the parts' last runs {', '.join(f'{w:.0f}' for w in data['part_wall_s'])} s "
            "(a part resumed after an interruption times only the runs it trained itself)"
            if "part_wall_s" in data
            else f"Wall time {data['wall_s']:.0f} s"
        )
        + (f" (training, including start-up: {', '.join(rates)})" if rates else "")
        + ".\n\n"
        + table(data["results"])
        + "\n\n"
        + "\n".join(f"![{k}]({p})" for k, p in plots.items())
        + "\n"
    )


def _plot(curves, budgets: Mapping[str, int], folder: Path) -> dict[str, str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = {}
    for env_id in sorted({k[0] for k in curves}):
        fig, ax = plt.subplots(figsize=(6, 3.5))
        for (eid, algo), runs in curves.items():
            if eid != env_id:
                continue
            x, mean, lo, hi = binned_curve(runs, budgets[algo])
            ok = np.isfinite(mean)  # bins where no seed ended an episode are left out
            ax.plot(x[ok], mean[ok], "o-", ms=3, label=f"{algo.upper()} (mean of {len(runs)} seeds)")
            ax.fill_between(x[ok], lo[ok], hi[ok], alpha=0.25)
        ax.set_xlabel("env steps")
        ax.set_ylabel("training episode return")
        ax.set_title(env_id)
        ax.legend(fontsize=8)
        fig.tight_layout()
        name = f"baselines_{env_id.replace('/', '_')}.png"
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / f".{name}.tmp.png"
        fig.savefig(tmp, dpi=90)
        os.replace(tmp, folder / name)
        plt.close(fig)
        out[env_id] = f"img/{name}"
    return out


if __name__ == "__main__":
    raise SystemExit(main())
