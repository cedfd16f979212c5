"""Evaluate a trained SB3 model with the project's harness, against the reference controllers.

    python train/evaluate.py logs/ppo/RoverSlip-SlopeClimb-v0_1 \\
        --scenarios train/scenarios/slope_climb_train.toml,configs/scenarios/slopes.toml \\
        --controllers open_loop,slip_control --episodes 4 --out results/ppo_slope_climb

MODEL is a ``.zip`` or a run folder of ``train/train.py`` (its ``model.zip``; ``--best``: its
``best/best_model.zip``) or of rl_zoo3 (its ``<env>.zip`` and ``<env>/vecnormalize.pkl`` are
staged as ``<out>/staged_model/``, the statistics converted to a pickle-free
``vecnormalize.npz``: a zoo run's files are pickles, so this needs ``--trust-pickle``); the
algorithm comes from the ``config.yml`` beside the model or the zoo's ``<log>/<algo>/`` folder
(``--algo`` overrides).

This only builds the command line of ``rover-slip eval`` (:func:`rover_slip_env.tools.evaluate.main`)
with the model as ``<algo>:<path>``: the same scenario files, episode seeds, metrics and
summary as the reference controllers; the ``vecnormalize.npz`` beside the model is applied by
the harness's SB3 controller. Nothing is unpickled unless ``--trust-pickle`` is given
(unpickling a file runs code from it). User errors are one line, exit code 2.

``--wait MINUTES``: if ``rover_slip_env.tools.evaluate`` cannot be imported yet (a checkout where the
harness is still being written or installed), retry every ``--poll`` seconds for up to MINUTES
instead of failing at once; 0 (the default) fails at once.
"""

from __future__ import annotations

import argparse
import importlib
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import yaml

ALGOS = ("ppo", "sac", "a2c", "td3")


def resolve_model(
    model: str | Path, best: bool = False, stage_dir: Path | None = None, trust_pickle: bool = False
) -> tuple[Path, dict]:
    """The model zip for MODEL and the config.yml beside it ({} if none).

    MODEL: a zip; a run folder of train/train.py (``model.zip``, or ``best/best_model.zip``);
    or an rl_zoo3 run folder (``<env>.zip`` with ``<env>/vecnormalize.pkl``, or
    ``best_model.zip``), whose zip and VecNormalize statistics are copied into ``stage_dir``
    as ``model.zip`` + ``vecnormalize.npz`` (the layout the harness's SB3 controller reads);
    the zoo's ``vecnormalize.pkl`` is a pickle, read only with ``trust_pickle``.
    """
    p = Path(model)
    zoo_stats = None
    if p.is_dir():
        zoo = sorted(q for q in p.glob("*.zip") if (p / q.stem / "vecnormalize.pkl").exists())
        if (p / "model.zip").exists() or (p / "best").is_dir():
            p = p / "best" / "best_model.zip" if best else p / "model.zip"
        elif zoo:
            zoo_stats = p / zoo[0].stem / "vecnormalize.pkl"
            p = p / "best_model.zip" if best else zoo[0]
        else:
            raise FileNotFoundError(f"{p}: neither a train/train.py run folder nor an rl_zoo3 one")
    elif p.suffix != ".zip" and p.with_suffix(".zip").exists():
        p = p.with_suffix(".zip")
    if not p.exists():
        raise FileNotFoundError(f"no model at {p}")
    if zoo_stats is None and p.parent.joinpath(p.stem, "vecnormalize.pkl").exists():
        zoo_stats = p.parent / p.stem / "vecnormalize.pkl"  # an rl_zoo3 <env>.zip given directly
    cfg: dict = {}
    cfg_path = p.parent / "config.yml"
    if cfg_path.exists():
        try:
            with open(cfg_path, encoding="utf-8") as fh:
                cfg = yaml.safe_load(fh) or {}
        except (yaml.YAMLError, UnicodeDecodeError) as e:
            raise ValueError(f"{cfg_path}: not a readable config.yml: {e}") from None
        if not isinstance(cfg, dict):
            raise ValueError(f"{cfg_path}: not a config.yml of train/train.py (a mapping)")
    if zoo_stats is not None and not (p.parent / "vecnormalize.npz").exists():
        if stage_dir is None:
            raise ValueError(f"{p}: rl_zoo3 layout needs a staging folder")
        from rover_slip_env.serialization import atomic_write, load_pickled_vecnormalize

        st = load_pickled_vecnormalize(zoo_stats, trust_pickle)  # refused without trust_pickle
        stage_dir.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(p, stage_dir / "model.zip")
        import io

        import numpy as np

        buf = io.BytesIO()
        np.savez(buf, **st.arrays)
        atomic_write(stage_dir / "vecnormalize.npz", buf.getvalue())
        print(f"train/evaluate.py: rl_zoo3 layout: {p} + {zoo_stats} staged in {stage_dir}")
        if p.parent.parent.name in ALGOS:
            cfg.setdefault("algo", p.parent.parent.name)  # <log>/<algo>/<env>_<k>/
        p = stage_dir / "model.zip"
    return p, cfg


def harness(wait_minutes: float = 0.0, poll_s: float = 180.0):
    """Import ``rover_slip_env.tools.evaluate``, polling for up to ``wait_minutes`` if it is missing."""
    deadline = time.monotonic() + 60.0 * wait_minutes
    while True:
        try:
            return importlib.import_module("rover_slip_env.tools.evaluate")
        except ModuleNotFoundError as e:
            if e.name not in ("rover_slip_env.tools.evaluate",) or time.monotonic() >= deadline:
                raise
            print(f"train/evaluate.py: {e.name} not there yet; retrying in {poll_s:.0f} s", file=sys.stderr)
            time.sleep(poll_s)
            importlib.invalidate_caches()


def build_argv(args: argparse.Namespace, model: Path, algo: str) -> list[str]:
    ctrls = [c for c in (args.controllers or "").split(",") if c.strip()]
    ctrls.append(f"{algo}:{model}")
    argv = ["--controllers", ",".join(ctrls), "--out", str(args.out)]
    for s in args.scenarios:
        argv += ["--scenarios", s]
    if args.episodes is not None:
        argv += ["--episodes", str(args.episodes)]
    if args.workers is not None:
        argv += ["--workers", str(args.workers)]
    if args.max_steps is not None:
        argv += ["--max-steps", str(args.max_steps)]
    if args.no_progress:
        argv.append("--no-progress")
    if args.no_plots:
        argv.append("--no-plots")
    if args.trust_pickle:
        argv.append("--trust-pickle")
    return argv


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="train/evaluate.py", description=__doc__.split("\n\n")[0])
    p.add_argument("model", help="model .zip or run folder of train/train.py")
    p.add_argument("--best", action="store_true", help="a run folder's best/best_model.zip")
    p.add_argument("--algo", choices=ALGOS, default=None, help="default: config.yml beside the model")
    p.add_argument(
        "--scenarios", action="append", default=None,
        help="scenario-set TOML file(s) or shipped set names (repeat or comma-separate; default: slopes)",
    )  # fmt: skip
    p.add_argument(
        "--controllers", default="open_loop,slip_control",
        help="reference controllers to compare with (comma-separated harness specs; '' for none)",
    )  # fmt: skip
    p.add_argument("--episodes", type=int, default=None)
    p.add_argument("--out", default="results/policy_eval")
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--max-steps", type=int, default=None)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument(
        "--wait", type=float, default=0.0, metavar="MINUTES",
        help="if the harness module rover_slip_env.tools.evaluate cannot be imported yet (a checkout where "
        "it is still being written or installed), keep retrying for up to MINUTES instead of failing at "
        "once (default 0: fail at once)",
    )  # fmt: skip
    p.add_argument(
        "--poll", type=float, default=180.0, help="seconds between retries while waiting (default 180)"
    )
    from rover_slip_env.serialization import TRUST_PICKLE_HELP

    p.add_argument("--trust-pickle", action="store_true", help=TRUST_PICKLE_HELP)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """The command; user errors are one line ``train/evaluate.py: error: ...``, exit code 2."""
    from rover_slip_env._cli import run

    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    return run("train/evaluate.py", lambda: _main(args), extra=(yaml.YAMLError,))


def _main(args: argparse.Namespace) -> int:
    from rover_slip_env._cli import UserError

    if not args.scenarios:
        args.scenarios = ["slopes"]
    model, cfg = resolve_model(args.model, args.best, Path(args.out) / "staged_model", args.trust_pickle)
    algo = args.algo or cfg.get("algo")
    if algo not in ALGOS:
        raise UserError(f"cannot tell the algorithm of {model}; pass --algo (one of {', '.join(ALGOS)})")
    stats = [model.parent / "vecnormalize.npz", model.parent / "vecnormalize.pkl"]
    if (cfg.get("hyperparams") or {}).get("normalize") and not any(p.exists() for p in stats):
        print(
            f"train/evaluate.py: warning: {model} was trained with VecNormalize "
            "but no vecnormalize.npz is beside it"
        )
    ev = harness(args.wait, args.poll)
    hargv = build_argv(args, model, algo)
    print("rover-slip eval " + " ".join(hargv))
    return int(ev.main(hargv))


if __name__ == "__main__":
    sys.exit(main())
