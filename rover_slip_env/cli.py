"""The ``rover-slip`` command line: one table of subcommands, each with its own parser.

``rover-slip COMMAND [options]`` runs ``COMMAND``; ``rover-slip COMMAND --help`` lists its
options with their defaults. Every subcommand follows the project's one convention
(:mod:`rover_slip_env._cli`): a user error (bad option value, unknown name, missing file) is
one line ``rover-slip COMMAND: error: ...`` naming the bad value and the allowed ones, exit
code 2; a missing optional dependency names the extra to install, also exit code 2.

The table below is all there is: a subcommand's module is imported only when it runs, and
its ``main(argv, prog)`` parses its own options with argparse.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from ._cli import EXIT_USER_ERROR

#: name -> (module, function, one-line help). The function is ``main(argv, prog) -> int``.
COMMANDS: dict[str, tuple[str, str, str]] = {
    "demo": (
        "rover_slip_env.tools.demo",
        "main",
        "drive the default blocking scenario (or a policy): progress bar, summary, picture",
    ),
    "validate": (
        "rover_slip_env.cli",
        "validate_main",
        "wheel-soil validation report: markdown + PNG plots, model vs measured K10 wheel data",
    ),
    "limits": (
        "rover_slip_env.tools.limits",
        "main",
        "critical slope and blocking step height of a rover per soil (table, optional JSON)",
    ),
    "eval": (
        "rover_slip_env.tools.evaluate",
        "main",
        "evaluate controllers and policies on scenario sets (CSV, summary, plots)",
    ),
    "bench": (
        "rover_slip_env.tools.bench",
        "main",
        "throughput benchmark: single env, vector env, raw stepper, memory, start-up",
    ),
}

#: importable module -> the extra that provides it (for the install hint)
EXTRAS = {
    "matplotlib": "plots",
    "yaml": "train",
    "stable_baselines3": "train",
    "torch": "train",
    "moviepy": "render",
    "mujoco": "bench",
}


def version() -> str:
    """The installed distribution's version (the package's ``__version__`` when not installed)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("rover-slip-env")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        from . import __version__

        return __version__


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults shown after every option's help; descriptions keep their line breaks.

    An option whose default is ``None`` says in its help what not giving it means (the
    formatter does not append a bare "(default: None)"); flags (``store_true``) are off by
    default and get no suffix either.
    """

    def _get_help_string(self, action):
        if action.default is None or isinstance(action, (argparse._StoreTrueAction, argparse._VersionAction)):
            return action.help
        return super()._get_help_string(action)


def subcommand_parser(prog: str, description: str) -> argparse.ArgumentParser:
    """The parser every subcommand starts from (same formatter everywhere)."""
    return argparse.ArgumentParser(prog=prog, description=description, formatter_class=HelpFormatter)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rover-slip",
        description="Gymnasium environments for slip-aware locomotion of planetary rovers on loose soil: "
        "command-line tools. 'rover-slip COMMAND --help' lists a command's options.",
        formatter_class=HelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {version()}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND", title="commands")
    for name, (_mod, _fn, text) in COMMANDS.items():
        # the subcommand's own parser (in its module) reads the rest, --help included
        sub.add_parser(name, help=text, add_help=False)
    return p


def _missing_extra(e: ModuleNotFoundError) -> str | None:
    top = (e.name or "").split(".")[0]
    extra = EXTRAS.get(top)
    if extra is None:
        return None
    return (
        f"this command needs {top!r}, which is not installed; "
        f"install it with: pip install 'rover-slip-env[{extra}]'"
    )


def run_command(name: str, argv: Sequence[str]) -> int:
    """Run subcommand ``name`` with its own arguments (a missing extra becomes a one-line hint)."""
    prog = f"rover-slip {name}"
    module, fn, _ = COMMANDS[name]
    try:
        func = getattr(importlib.import_module(module), fn)
        return int(func(list(argv), prog=prog) or 0)
    except ModuleNotFoundError as e:
        hint = _missing_extra(e)
        if hint is None:
            raise
        print(f"{prog}: error: {hint}", file=sys.stderr)
        return EXIT_USER_ERROR


# --- validate (its report code lives in rover_slip_env.tools.validate) -------------------------
def build_validate_parser(prog: str = "rover-slip validate") -> argparse.ArgumentParser:
    p = subcommand_parser(
        prog,
        "Write the wheel-soil validation report: closed forms against quadrature for every soil, "
        "and the model against measured single-wheel data (a soil fitted to it by least squares).",
    )
    p.add_argument("--out", default="results/validation", help="output folder (markdown + PNG)")
    p.add_argument(
        "--data",
        default=None,
        help="measured single-wheel CSV (default: the K10 smooth-wheel data shipped in the package)",
    )
    p.add_argument("--quick", action="store_true", help="coarser sweeps (seconds; for tests)")
    p.add_argument("--no-progress", action="store_true", help="no elapsed-time line while it works")
    p.add_argument(
        "--law",
        choices=("both", "bekker_janosi", "wong_reece"),
        default="both",
        help="wheel-soil law(s) fitted jointly to the data in section 4 of the report",
    )
    return p


def validate_main(argv: Sequence[str] | None = None, prog: str = "rover-slip validate") -> int:
    from ._cli import run

    p = build_validate_parser(prog)
    a = p.parse_args(argv)

    def go():
        from pathlib import Path

        from ._cli import UserError, busy
        from .tools.validate import write_report

        if a.data is not None and not Path(a.data).is_file():
            raise UserError(f"--data {a.data!r}: no such file (expected a measured single-wheel CSV)")

        with busy(f"{prog}: sweeping every soil, fitting the measured data", disable=a.no_progress):
            laws = ("bekker_janosi", "wong_reece") if a.law == "both" else (a.law,)
            path = write_report(a.out, data=a.data, quick=a.quick, laws=laws)
        print(f"validation report written to {path}")

    # the report's own input checks raise ValueError naming the file and the field
    return run(prog, go, extra=(ValueError,))


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args, rest = build_parser().parse_known_args(argv)
    return run_command(args.command, rest)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
