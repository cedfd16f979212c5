"""The ``rover-slip`` command line: one table of subcommands, each with its own parser.

``rover-slip COMMAND [options]`` runs ``COMMAND``; ``rover-slip COMMAND --help`` lists its
options with their defaults. Every subcommand follows the project's one convention
(:mod:`rover_slip_env._cli`): a user error (bad option value, unknown name, missing file) is
one line ``rover-slip COMMAND: error: ...`` naming the bad value and the allowed ones, exit
code 2; a missing optional dependency names the extra to install, also exit code 2.

:data:`COMMANDS` is all there is: a subcommand's module (under :mod:`rover_slip_env.tools`) is
imported only when it runs, and its ``main(argv, prog)`` parses the rest of the command line
with its own ``build_parser(prog)``. ``rover-slip --help`` imports none of them (nor numpy,
gymnasium or the envs).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from ._cli import HelpFormatter, run

__all__ = ["COMMANDS", "build_parser", "main", "run_command"]

#: name -> (module with ``build_parser(prog)`` and ``main(argv, prog) -> int``, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": (
        "rover_slip_env.tools.demo",
        "drive the default blocking scenario (or a policy): progress bar, summary, picture",
    ),
    "validate": (
        "rover_slip_env.tools.validate",
        "wheel-soil validation report: markdown + PNG plots, model vs measured K10 wheel data",
    ),
    "limits": (
        "rover_slip_env.tools.limits",
        "critical slope and blocking step height of a rover per soil (table, optional JSON)",
    ),
    "eval": (
        "rover_slip_env.tools.evaluate",
        "evaluate controllers and policies on scenario sets (CSV, summary, plots)",
    ),
    "bench": (
        "rover_slip_env.tools.bench",
        "throughput benchmark: single env, vector env, raw stepper, memory, start-up",
    ),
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


class _Version(argparse.Action):
    """``--version``: the version is looked up only when asked for (importlib.metadata is slow)."""

    def __init__(self, option_strings, dest, help="show the version and exit"):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"{parser.prog} {version()}")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser: ``--version`` and the subcommand name; the rest is the subcommand's."""
    p = argparse.ArgumentParser(
        prog="rover-slip",
        description="Gymnasium environments for slip-aware locomotion of planetary rovers on loose soil: "
        "command-line tools. 'rover-slip COMMAND --help' lists a command's options.",
        formatter_class=HelpFormatter,
    )
    p.add_argument("--version", action=_Version)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND", title="commands")
    for name, (_module, text) in COMMANDS.items():
        # the subcommand's own parser (in its module) reads the rest, --help included
        sub.add_parser(name, help=text, add_help=False)
    return p


def run_command(name: str, argv: Sequence[str]) -> int:
    """Run subcommand ``name`` on its own arguments.

    The module is imported here, inside :func:`rover_slip_env._cli.run`: an optional
    dependency missing at import or at run time is the one-line install hint, exit code 2.
    """
    prog = f"rover-slip {name}"
    module = COMMANDS[name][0]
    return run(prog, lambda: importlib.import_module(module).main(list(argv), prog=prog))


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # argparse reads the subcommand name; everything after it is left to the subcommand's parser
    args, rest = build_parser().parse_known_args(argv)
    return run_command(args.command, rest)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
