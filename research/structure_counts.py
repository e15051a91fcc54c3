"""Structural counts of ``src/afmscan`` (issue 29): import cycles inside packages,
function-level imports, modules over 500 lines.

Run from the repository root::

    PYTHONPATH=src python research/structure_counts.py [--list]

Cycles come from grimp (shipped with import-linter), which sees every import,
including those inside functions; an edge is counted when both modules are in the
same top-level package of ``afmscan`` (``afmscan.recon`` and ``afmscan.recon.api``
are both ``recon``). A cycle is a strongly connected component of more than one
module. A function-level import is an ``import``/``from`` statement inside a
``def`` (at any depth); "internal" ones import ``afmscan``.
"""

from __future__ import annotations

import argparse
import ast
import pathlib
import sys

import grimp

SRC = pathlib.Path(__file__).resolve().parent.parent / "src" / "afmscan"


def _package(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def cycles_by_package() -> dict[str, list[list[str]]]:
    """Strongly connected components (> 1 module) of each package's import graph."""
    graph = grimp.build_graph("afmscan", include_external_packages=False)
    edges: dict[str, set[str]] = {}
    for m in graph.modules:
        for imp in graph.find_modules_directly_imported_by(m):
            if _package(m) and _package(m) == _package(imp) and m != imp:
                edges.setdefault(m, set()).add(imp)
    # Tarjan's algorithm
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: dict[str, list[list[str]]] = {}
    counter = [0]
    sys.setrecursionlimit(10000)

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.setdefault(_package(v), []).append(sorted(comp))

    for v in sorted(graph.modules):
        if v not in index:
            visit(v)
    return out


def function_level_imports() -> list[tuple[str, int, str, bool]]:
    """(file, line, imported module, internal) for every import inside a function."""
    found = []
    for path in sorted(SRC.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        rel = str(path.relative_to(SRC.parent))

        def walk(node: ast.AST, in_func: bool) -> None:
            for child in ast.iter_child_nodes(node):
                inner = in_func or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
                if in_func and isinstance(child, ast.Import):
                    for a in child.names:
                        found.append((rel, child.lineno, a.name, a.name.startswith("afmscan")))
                elif in_func and isinstance(child, ast.ImportFrom):
                    mod = "." * child.level + (child.module or "")
                    internal = child.level > 0 or mod.startswith("afmscan")
                    found.append((rel, child.lineno, mod, internal))
                walk(child, inner)

        walk(tree, False)
    return found


def long_modules(limit: int = 500) -> list[tuple[str, int]]:
    rows = []
    for path in sorted(SRC.rglob("*.py")):
        n = len(path.read_text(encoding="utf-8").splitlines())
        if n > limit:
            rows.append((str(path.relative_to(SRC.parent)), n))
    return sorted(rows, key=lambda r: -r[1])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--list", action="store_true", help="list each import and cycle")
    a = p.parse_args(argv)
    cyc = cycles_by_package()
    n_cyc = sum(len(v) for v in cyc.values())
    print(f"import cycles inside packages: {n_cyc}")
    for pkg, comps in sorted(cyc.items()):
        for c in comps:
            print(f"  {pkg}: {' <-> '.join(m.split('.', 2)[-1] for m in c)}")
    fl = function_level_imports()
    internal = [f for f in fl if f[3]]
    print(f"function-level imports in src/: {len(fl)} ({len(internal)} of afmscan, "
          f"{len(fl) - len(internal)} external)")
    if a.list:
        for f, line, mod, inter in fl:
            print(f"  {f}:{line} {mod}{'' if inter else '  [external]'}")
    lm = long_modules()
    print(f"modules over 500 lines: {len(lm)}")
    for f, n in lm:
        print(f"  {f}: {n}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
