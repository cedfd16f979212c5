"""The ``rover-slip`` command line: ``validate``, ``demo``, ``eval``, ``bench``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def _validate(args: argparse.Namespace) -> int:
    from .validate import write_report

    path = write_report(args.out, data=args.data, quick=args.quick)
    print(f"validation report written to {path}")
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
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
