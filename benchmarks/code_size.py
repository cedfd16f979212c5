"""Longest modules and functions of rover_slip_env in lines, as quoted in the issue-12 note
(a function counts ``end_lineno - lineno + 1``: signature and docstring included).

Run from a checkout root: ``python benchmarks/code_size.py [--top 8]``."""

from __future__ import annotations

import argparse
import ast
import pathlib


def sizes(root: pathlib.Path = pathlib.Path("rover_slip_env")):
    """(lines, path) of every module and (lines, "path:line name") of every function."""
    mods, funcs = [], []
    for p in sorted(root.rglob("*.py")):
        src = p.read_text()
        mods.append((len(src.splitlines()), str(p)))
        for n in ast.walk(ast.parse(src)):
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
                funcs.append((n.end_lineno - n.lineno + 1, f"{p}:{n.lineno} {n.name}"))
    return mods, funcs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--top", type=int, default=8, help="how many of each to list")
    args = ap.parse_args()
    mods, funcs = sizes()
    for title, rows in (("modules:", mods), ("functions:", funcs)):
        print(title)
        for n, name in sorted(rows, reverse=True)[: args.top]:
            print(f"  {n:5d} {name}")


if __name__ == "__main__":
    main()
