"""Training sweeps on Ray: several ``train/train.py`` runs (seeds x a hyperparameter grid) as Ray tasks.

    python train/sweep.py --algo ppo --env RoverSlip/SlopeClimb-v0 --seeds 0..4
    python train/sweep.py --algo ppo --env RoverSlip/FlatTraction-v0 --seeds 0..2 \\
        --hyperparams-grid grid.yml --n-timesteps 100000 --log-folder logs/sweep1
    python train/sweep.py ... --address HEAD:6379          # on a running Ray cluster

Each trial is one Ray task (one CPU) that runs ``train/train.py`` as a SUBPROCESS, so every
run folder is exactly what a local ``train/train.py`` run writes (model.zip,
vecnormalize.npz, config.yml, best/, checkpoints/, evaluations.npz, monitor.csv, tb/), under
``<log-folder>/<algo>/<run name>``, run name ``<env tag>[_g<k>]_s<seed>`` (``_g<k>``: grid
point k). The subprocess's output goes to ``<log-folder>/sweep/logs/<run name>.log``.

``--seeds`` takes ``A..B`` (inclusive), ``A,B,C`` or one integer. ``--hyperparams-grid``
is a YAML mapping of hyperparameter -> list of values; the trials are its cartesian product
(in file order) times the seeds. Each point is passed as ``--hyperparams key=value`` and
validated by train.py's own loader BEFORE anything runs (unknown keys and ill-typed values
name the file); ``--hyperparams KEY=VALUE ...`` sets overrides common to every trial.
``--train-args`` passes further train.py options (``"--eval-freq 5000 --env-kwargs
max_episode_steps=100"``); those the sweep sets itself are refused there.

Why tasks running train.py and not Ray Tune: a Tune trial writes Tune's trial folders and
reports through Tune's session API, not train.py's run folders; train.py already saves
checkpoints and resumes from them, which is all a sweep needs. Resume: run the same command
again. A run folder whose config.yml says ``finished`` is skipped; one with any other status
(interrupted, a task lost with its node, a killed sweep) is continued with ``train.py --resume``;
one without config.yml (lost before training began) is started again. A task whose worker
or node dies is resubmitted by Ray (``--max-retries``) the same way. The train.py
subprocess gets SIGTERM when its Ray worker dies (Linux ``PR_SET_PDEATHSIG``), which makes
train.py save a checkpoint and stop.

At the end: ``<log-folder>/sweep/summary.md`` (a row per trial: status, steps, wall time,
last and best evaluation; then per grid point, mean and standard deviation over seeds of
the last evaluation), ``trials.csv`` (the same rows) and ``learning_curve.png`` (EvalCallback
mean return and success rate against steps: per grid point the mean over seeds, a band of
+-1 standard deviation, thin lines for each seed). Cluster: ``--log-folder`` must be a path
every node writes to and the driver reads (a shared filesystem); every node needs the same
Python, Ray and this package (``pip install -e ".[train,ray]"``). See docs/scaling-out.md.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import os
import shlex
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

HERE = Path(__file__).resolve().parent
TRAIN = HERE / "train.py"
sys.path.insert(0, str(HERE.parent))  # rover_slip_env from this checkout when run as a script

from rover_slip_env._cli import UserError, run  # noqa: E402

#: run train.py with PR_SET_PDEATHSIG = SIGTERM (it dies, checkpointing, with its Ray worker)
_LAUNCH = (
    "import ctypes, os, signal, sys\n"
    "ppid = int(sys.argv[1])\n"
    "if sys.platform.startswith('linux'):\n"
    "    ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)\n"
    "    if os.getppid() != ppid:\n"
    "        sys.exit(143)\n"
    "os.execv(sys.executable, [sys.executable, *sys.argv[2:]])\n"
)


#: train.py options the sweep sets itself (refused in --train-args)
SWEEP_SETS = ("--seed", "--run-name", "-f", "--log-folder", "--resume", "--algo", "--env", "--conf-file")
SWEEP_SETS += ("-conf", "--hyperparams-file", "-n", "--n-timesteps", "-params", "--hyperparams")


def parse_seeds(text: str) -> list[int]:
    """``"0..4"`` -> [0, 1, 2, 3, 4]; ``"1,5,9"``; ``"3"``."""
    t = text.strip()
    try:
        if ".." in t:
            a, b = t.split("..", 1)
            lo, hi = int(a), int(b)
            if hi < lo:
                raise UserError(f"--seeds {text!r}: the range is empty ({hi} < {lo})")
            return list(range(lo, hi + 1))
        seeds = [int(s) for s in t.split(",") if s.strip()]
    except ValueError:
        raise UserError(f"--seeds {text!r}: expected A..B, A,B,C or an integer") from None
    if not seeds or len(set(seeds)) != len(seeds):
        raise UserError(f"--seeds {text!r}: expected distinct integers")
    return seeds


def load_grid(path: str | Path | None) -> list[dict[str, Any]]:
    """The points of a grid file (a mapping key -> non-empty list), row-major in file order;
    ``[{}]`` without a file."""
    if path is None:
        return [{}]
    p = Path(path)
    with open(p, encoding="utf-8") as fh:
        try:
            data = yaml.safe_load(fh)
        except yaml.YAMLError as e:
            raise UserError(f"{p}: not valid YAML: {e}") from None
    if not isinstance(data, Mapping) or not data:
        raise UserError(f"{p}: expected a mapping of hyperparameter -> list of values")
    for k, v in data.items():
        if not isinstance(v, list) or not v:
            raise UserError(f"{p}: {k!r} must be a non-empty list of values, got {v!r}")
    keys = list(data)
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(data[k] for k in keys))]


def _yaml_value(v: Any) -> str:
    """A value as train.py's ``--hyperparams key=value`` parses it back (YAML)."""
    s = yaml.safe_dump(v, default_flow_style=True, width=10**6).strip()
    return s[:-4].strip() if s.endswith("\n...") else s.removesuffix("...").strip()


def _load_train():
    import importlib.util

    spec = importlib.util.spec_from_file_location("rover_slip_train", TRAIN)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def plan(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Every trial: name, seed, grid point and the train.py argv; validated (nothing runs)."""
    tr = _load_train()
    seeds = parse_seeds(args.seeds)
    grid = load_grid(args.hyperparams_grid)
    try:
        extra = shlex.split(args.train_args or "")
    except ValueError as e:
        raise UserError(f"--train-args {args.train_args!r}: {e}") from None
    for bad in SWEEP_SETS:
        if bad in extra:
            raise UserError(
                f"--train-args: {bad} is set by the sweep itself (use the sweep's own option: --seeds, "
                "--log-folder, --conf-file, --n-timesteps, --hyperparams, --hyperparams-grid)"
            )
    if args.n_timesteps is not None and args.n_timesteps < 1:
        raise UserError(f"--n-timesteps {args.n_timesteps} must be >= 1")
    fixed = {}
    for item in args.hyperparams or []:
        k, sep, v = item.partition("=")
        if not sep:
            raise UserError(f"--hyperparams: {item!r} must be key=value")
        fixed[k.strip()] = v
    tag = tr.env_tag(args.env)
    trials = []
    for gi, point in enumerate(grid):
        both = sorted(set(fixed) & set(point))
        if both:
            raise UserError(f"{args.hyperparams_grid}: {both[0]!r} is set by --hyperparams too")
        overrides = {**fixed, **{k: _yaml_value(v) for k, v in point.items()}}
        where = f"{args.hyperparams_grid} point {gi} {point}" if point else "the hyperparameters"
        try:  # train.py's own validation, before anything runs
            parsed = tr.parse_key_values([f"{k}={v}" for k, v in overrides.items()], where)
            tr.load_hyperparams(args.algo, args.env, args.conf_file, parsed)
        except tr.HyperparamsError as e:
            raise UserError(str(e)) from None
        for seed in seeds:
            name = f"{tag}{f'_g{gi}' if len(grid) > 1 else ''}_s{seed}"
            argv = ["--algo", args.algo, "--env", args.env, "--seed", str(seed), "-f", str(args.log_folder)]
            argv += ["--run-name", name, "--no-progress-bar"]
            if args.conf_file:
                argv += ["--conf-file", str(args.conf_file)]
            if args.n_timesteps is not None:
                argv += ["--n-timesteps", str(args.n_timesteps)]
            if overrides:
                argv += ["--hyperparams", *(f"{k}={v}" for k, v in overrides.items())]
            trials.append({"name": name, "seed": seed, "grid": gi, "point": point, "argv": argv + extra})
    return trials


def run_trial(trial: Mapping[str, Any], log_folder: str, algo: str) -> dict[str, Any]:
    """One trial (in a Ray worker): a fresh, resumed or skipped ``train.py`` subprocess."""
    import shutil
    import subprocess

    run_dir = Path(log_folder) / algo / trial["name"]
    cfg_path = run_dir / "config.yml"
    cfg = yaml.safe_load(cfg_path.read_text(encoding="utf-8")) if cfg_path.exists() else None
    if cfg and cfg.get("status") == "finished":
        return {"name": trial["name"], "rc": 0, "action": "skipped (finished)"}
    if cfg:
        argv, action = ["--resume", str(run_dir), "--no-progress-bar"], "resumed"
        n = (
            trial["argv"][trial["argv"].index("--n-timesteps") + 1]
            if "--n-timesteps" in trial["argv"]
            else None
        )
        if n is not None:
            argv += ["--n-timesteps", n]
    else:
        if run_dir.exists():
            shutil.rmtree(run_dir)  # lost before its config was written: nothing to keep
        argv, action = list(trial["argv"]), "trained"
    logs = Path(log_folder) / "sweep" / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    with open(logs / f"{trial['name']}.log", "a", encoding="utf-8") as log:
        log.write(f"$ train.py {shlex.join(argv)}\n")
        log.flush()
        cmd = [sys.executable, "-c", _LAUNCH, str(os.getpid()), str(TRAIN), *argv]
        rc = subprocess.call(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=str(HERE.parent))
    return {"name": trial["name"], "rc": rc, "action": action}


# --- summary and plot ---------------------------------------------------------------------
def _trial_row(trial: Mapping[str, Any], log_folder: Path, algo: str) -> dict[str, Any]:
    run_dir = log_folder / algo / trial["name"]
    cfg = {}
    if (run_dir / "config.yml").exists():
        cfg = yaml.safe_load((run_dir / "config.yml").read_text(encoding="utf-8")) or {}
    last = cfg.get("last_eval") or {}
    return {
        "run": trial["name"],
        "grid": trial["grid"],
        "point": ", ".join(f"{k}={v}" for k, v in trial["point"].items()) or "-",
        "seed": trial["seed"],
        "status": cfg.get("status", "missing"),
        "num_timesteps": cfg.get("num_timesteps", ""),
        "train_wall_s": cfg.get("train_wall_s", ""),
        "last_eval_steps": last.get("timesteps", ""),
        "last_mean_reward": last.get("mean_reward", ""),
        "last_success_rate": last.get("success_rate", ""),
        "best_mean_reward": last.get("best_mean_reward", ""),
    }


def _fmt(v: Any, f: str = ".3g") -> str:
    return format(v, f) if isinstance(v, float) else str(v)


def write_summary(trials, log_folder: Path, algo: str, env_id: str, out: Path, command: str) -> Path:
    rows = [_trial_row(t, log_folder, algo) for t in trials]
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "trials.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    lines = [f"# Sweep: {algo} on {env_id}", "", f"Command: `{command}`", "", "## Trials", ""]
    cols = list(rows[0])
    lines += ["| " + " | ".join(cols) + " |", "|---" * len(cols) + "|"]
    lines += ["| " + " | ".join(_fmt(r[c]) for c in cols) + " |" for r in rows]
    lines += ["", "## Per grid point, over seeds (last evaluation)", ""]
    lines += ["| grid | point | seeds finished | mean reward (mean +- std) | success rate (mean +- std) |"]
    lines += ["|---|---|---|---|---|"]
    for gi in sorted({r["grid"] for r in rows}):
        sub = [r for r in rows if r["grid"] == gi]
        fin = [r for r in sub if r["status"] == "finished"]

        def ms(key, rs=fin):
            v = [float(r[key]) for r in rs if r[key] not in ("", None)]
            return f"{np.mean(v):.3g} +- {np.std(v):.2g} (n={len(v)})" if v else "-"

        lines.append(
            f"| {gi} | {sub[0]['point']} | {len(fin)}/{len(sub)} | {ms('last_mean_reward')} "
            f"| {ms('last_success_rate')} |"
        )
    lines += ["", "Standard deviations are population (ddof = 0) over the seeds of a grid point."]
    p = out / "summary.md"
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p


def learning_curves(trials, log_folder: Path, algo: str) -> dict[int, dict[str, np.ndarray]]:
    """Per grid point: ``steps`` (the evaluation steps all its seeds share) and ``reward`` /
    ``success`` arrays of shape (seeds, steps) from each run's evaluations.npz."""
    out = {}
    for gi in sorted({t["grid"] for t in trials}):
        runs = []
        for t in trials:
            p = log_folder / algo / t["name"] / "evaluations.npz"
            if t["grid"] == gi and p.exists():
                d = np.load(p)
                succ = d["successes"] if "successes" in d.files and len(d["successes"]) else None
                runs.append(
                    (d["timesteps"], d["results"].mean(axis=1), None if succ is None else succ.mean(1))
                )
        if not runs:
            continue
        common = sorted(set.intersection(*(set(int(s) for s in r[0]) for r in runs)))
        if not common:
            continue

        def pick(ts, v, steps=common):
            idx = {int(s): i for i, s in enumerate(ts)}
            return np.array([v[idx[s]] for s in steps])

        rec = {"steps": np.array(common), "reward": np.stack([pick(r[0], r[1]) for r in runs])}
        if all(r[2] is not None for r in runs):
            rec["success"] = np.stack([pick(r[0], r[2]) for r in runs])
        out[gi] = rec
    return out


def plot_curves(curves, trials, out: Path, title: str) -> Path | None:
    if not curves:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    has_succ = any("success" in c for c in curves.values())
    fig, axes = plt.subplots(1, 2 if has_succ else 1, figsize=(11 if has_succ else 6, 3.8), squeeze=False)
    points = {t["grid"]: t["point"] for t in trials}
    for i, (gi, c) in enumerate(curves.items()):
        label = ", ".join(f"{k}={v}" for k, v in points[gi].items()) or "default"
        for ax, key in zip(axes[0], ("reward", "success"), strict=False):
            if key not in c:
                continue
            v = c[key]
            m, s = v.mean(axis=0), v.std(axis=0)
            for row in v:
                ax.plot(c["steps"], row, color=f"C{i}", linewidth=0.5, alpha=0.4)
            ax.plot(c["steps"], m, color=f"C{i}", linewidth=1.8, label=f"{label} (n={len(v)})")
            ax.fill_between(c["steps"], m - s, m + s, color=f"C{i}", alpha=0.2)
    axes[0][0].set_ylabel("evaluation mean return")
    if has_succ:
        axes[0][1].set_ylabel("evaluation success rate")
        axes[0][1].set_ylim(-0.05, 1.05)
    for ax in axes[0]:
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"{title}: mean over seeds, band +-1 std, thin lines per seed", fontsize=9)
    fig.tight_layout()
    p = out / "learning_curve.png"
    fig.savefig(p, dpi=90)
    plt.close(fig)
    return p


# --- command line -------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="train/sweep.py", description=__doc__.splitlines()[0])
    p.add_argument("--algo", default="ppo", help="as train.py --algo")
    p.add_argument("--env", default="RoverSlip/SlopeClimb-v0", help="gymnasium id")
    p.add_argument("--seeds", default="0..2", help="A..B (inclusive), A,B,C or one integer (default 0..2)")
    p.add_argument("--hyperparams-grid", default=None, help="YAML: hyperparameter -> list of values")
    p.add_argument(
        "--conf-file", default=None, help="train.py --conf-file (default train/hyperparams/<algo>.yml)"
    )
    p.add_argument(
        "-params", "--hyperparams", nargs="*", default=None, metavar="KEY=VALUE",
        help="hyperparameter overrides common to every trial (as train.py --hyperparams)",
    )  # fmt: skip
    p.add_argument("-n", "--n-timesteps", type=int, default=None, help="train.py --n-timesteps")
    p.add_argument("-f", "--log-folder", default="logs", help="train.py --log-folder (default logs)")
    p.add_argument(
        "--train-args", default="", help='further train.py options, one string ("--eval-freq 5000")'
    )
    p.add_argument("--out", default=None, help="summary folder (default <log-folder>/sweep)")
    p.add_argument("--address", default=None, help="a running Ray cluster; default: a local instance")
    p.add_argument("--workers", type=int, default=None, help="CPUs of the local instance (default: all)")
    p.add_argument("--cpus-per-trial", type=float, default=1.0, help="Ray CPUs per trial (default 1)")
    p.add_argument("--max-retries", type=int, default=3, help="resubmissions of a trial lost with its worker")
    p.add_argument("--no-progress", action="store_true")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    log_folder = Path(args.log_folder).resolve()
    args.log_folder = str(log_folder)  # absolute: the tasks may run in another working directory
    trials = plan(args)  # validated before Ray starts
    from tqdm.auto import tqdm

    from rover_slip_env.tools import evaluate_ray as er

    ray = er.import_ray(local=args.address is None)
    owned, reaper = er._connect(ray, args.address, args.workers or os.cpu_count() or 1)
    results = {}
    try:
        opts = {**er.task_options(args.max_retries), "num_cpus": args.cpus_per_trial}
        fn = ray.remote(run_trial).options(**opts)
        pending = {fn.remote(t, str(log_folder), args.algo): t for t in trials}
        bar = tqdm(total=len(trials), desc="sweep", unit="run", disable=args.no_progress)
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                t = pending.pop(ref)
                results[t["name"]] = ray.get(ref)
                bar.update()
                if reaper is not None:
                    reaper.update()
        bar.close()
    finally:
        if owned:
            ray.shutdown()
        if reaper is not None:
            reaper.close()
    out = Path(args.out) if args.out else log_folder / "sweep"
    cmd = "python train/sweep.py " + shlex.join(argv)
    summary = write_summary(trials, log_folder, args.algo, args.env, out, cmd)
    curve = plot_curves(
        learning_curves(trials, log_folder, args.algo), trials, out, f"{args.algo} {args.env}"
    )
    failed = [r for r in results.values() if r["rc"] != 0]
    for r in results.values():
        print(f"{r['name']}: {r['action']}, exit {r['rc']}")
    print(
        f"train/sweep.py: {len(trials)} trials, {len(failed)} failed; {summary}"
        + (f", {curve}" if curve else "")
    )
    if failed:
        print(f"see {log_folder / 'sweep' / 'logs'} for the failed runs' output", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(run("train/sweep.py", main))
