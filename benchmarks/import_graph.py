"""The intra-package import graph of rover_slip_env (module- and function-level imports), its
module-level cycles, and whether physics imports anything above it; as quoted in the
issue-12 note.

Run from a checkout root: ``python benchmarks/import_graph.py``."""

from __future__ import annotations

import ast
import pathlib
from collections import defaultdict

ROOT = pathlib.Path("rover_slip_env")


def _name(p: pathlib.Path) -> str:
    parts = list(p.with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def graph():
    """(every import edge, module-level import edges) between the package's modules."""
    mods = {_name(p): p for p in ROOT.rglob("*.py")}
    edges, top = defaultdict(set), defaultdict(set)
    for m, p in mods.items():
        pkg = m if p.name == "__init__.py" else m.rsplit(".", 1)[0]
        tree = ast.parse(p.read_text())
        toplevel = {id(n) for n in tree.body}
        for n in ast.walk(tree):
            if isinstance(n, ast.Import):
                targets = [a.name for a in n.names]
            elif isinstance(n, ast.ImportFrom):
                base = n.module or ""
                if n.level:
                    up = pkg.split(".")[: len(pkg.split(".")) - n.level + 1]
                    base = ".".join(up + ([n.module] if n.module else []))
                targets = [base] + [f"{base}.{a.name}" for a in n.names]
            else:
                continue
            for t in targets:
                if t in mods and t != m:
                    edges[m].add(t)
                    if id(n) in toplevel:
                        top[m].add(t)
    return mods, edges, top


def cycles(g) -> list[list[str]]:
    """Cycles of ``g`` found by depth-first search (a package importing its own submodules is
    not a cycle)."""
    out, stack, seen, on = [], [], set(), set()

    def dfs(u):
        seen.add(u)
        stack.append(u)
        on.add(u)
        for v in g.get(u, ()):
            if v.startswith(u + "."):
                continue
            if v in on:
                out.append(stack[stack.index(v) :] + [v])
            elif v not in seen:
                dfs(v)
        stack.pop()
        on.discard(u)

    for u in list(g):
        if u not in seen:
            dfs(u)
    return out


def main() -> None:
    mods, edges, top = graph()
    print(f"{len(mods)} modules, {sum(map(len, edges.values()))} intra-package import edges")
    print("module-level cycles:", cycles(top) or "none")
    phys = "rover_slip_env.physics"
    above = [(m, t) for m in edges if m.startswith(phys) for t in edges[m] if not t.startswith(phys)]
    up = sorted((m, t) for m, t in above if t != ROOT.name)
    print("physics -> above physics:", up or "none")
    layers = defaultdict(set)
    for m, ts in edges.items():
        for t in ts:
            a, b = ".".join(m.split(".")[:2]), ".".join(t.split(".")[:2])
            if a != b:
                layers[a].add(b)
    print("package-level graph (any import):")
    for a in sorted(layers):
        print(f"  {a} -> {', '.join(sorted(layers[a]))}")


if __name__ == "__main__":
    main()
