"""The ``rover-slip`` command line: ``validate``, ``demo``, ``eval``, ``bench``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def _validate(args: argparse.Namespace) -> int:
    from .validate import write_report

    try:
        path = write_report(args.out, data=args.data, quick=args.quick)
    except (FileNotFoundError, ValueError) as e:
        print(f"rover-slip validate: error: {e}", file=sys.stderr)
        return 2
    print(f"validation report written to {path}")
    return 0


def _limits(args: argparse.Namespace) -> int:
    from .limits import main as limits_main

    return limits_main(args.rest)


def _demo(args: argparse.Namespace) -> int:
    from .demo import run_demo

    policy = args.policy
    if policy == "shipped":
        from .demo import policy_path

        policy = policy_path()
    kw = {} if args.model is None else {"model": args.model}
    run_demo(out=args.out, seed=args.seed, progress=not args.no_progress, policy=policy, **kw)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rover-slip", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    v = sub.add_parser("validate", help="write the wheel-soil validation report (markdown + PNG)")
    v.add_argument("--out", default="report", help="output folder (default: report)")
    v.add_argument(
        "--data",
        default=None,
        help="measured single-wheel CSV (default: the K10 smooth-wheel data shipped in the package)",
    )
    v.add_argument("--quick", action="store_true", help="coarser sweeps (for tests)")
    v.set_defaults(func=_validate)
    lim = sub.add_parser(
        "limits", help="critical slope and blocking step height per soil (rover-slip limits --help)"
    )
    lim.add_argument("rest", nargs=argparse.REMAINDER)
    lim.set_defaults(func=_limits)
    sub.add_parser("bench", help="throughput benchmark (rover-slip bench --help)")
    sub.add_parser("eval", help="evaluate controllers on scenario sets (rover-slip eval --help)")
    d = sub.add_parser("demo", help="run the default blocking scenario and save a picture of it")
    d.add_argument("--out", default="demo.png", help="picture to write (default: demo.png)")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--no-progress", action="store_true", help="no progress bar")
    d.add_argument(
        "--model",
        choices=["edres", "coupled"],
        default=None,
        help="rover model (default: the env id's; the demo's id is -v0, EDRES)",
    )
    d.add_argument(
        "--policy",
        nargs="?",
        const="shipped",
        default=None,
        help="drive with an SB3 policy instead (no value: the shipped PPO slope-climbing policy; "
        "needs the train extra)",
    )
    d.set_defaults(func=_demo)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["limits"]:  # its own parser: pass every option through
        from .limits import main as limits_main

        return limits_main(argv[1:])
    if argv[:1] == ["bench"]:
        from .bench import main as bench_main

        return bench_main(argv[1:])
    if argv[:1] == ["eval"]:
        from .evaluate import main as eval_main

        return eval_main(argv[1:])
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
