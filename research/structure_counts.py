"""Structural counts of ``src/afmscan`` (issue 29): import cycles inside packages,
function-level imports (and those without a one-line reason comment), modules over 500 lines.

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
import re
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


def _reason(line: str) -> bool:
    """Whether ``line`` carries a comment that says something (not only ``noqa``/``type: ignore``)."""
    if "#" not in line:
        return False
    text = line.split("#", 1)[1]
    text = re.sub(r"noqa(: ?[A-Z]+[0-9]+(, ?[A-Z]+[0-9]+)*)?|type: ?ignore(\[[^]]*\])?|--", "", text)
    return bool(re.search(r"[A-Za-z]{3}", text))


def _has_reason(lines: list[str], lineno: int) -> bool:
    """A reason comment on the import's line, or just above it (over a run of imports directly
    above, which share that comment)."""
    if _reason(lines[lineno - 1]):
        return True
    i = lineno - 2
    while i >= 0:
        text = lines[i].strip()
        if text.startswith("#"):
            return _reason(text)
        if not text.startswith(("import ", "from ")):
            return False
        if _reason(text):
            return True
        i -= 1
    return False


def imports_without_reason() -> list[tuple[str, int, str]]:
    """(file, line, module) of each function-level import with no reason comment on or above it."""
    out = []
    cache: dict[str, list[str]] = {}
    for rel, line, mod, _ in function_level_imports():
        lines = cache.setdefault(rel, (SRC.parent / rel).read_text(encoding="utf-8").splitlines())
        if not _has_reason(lines, line):
            out.append((rel, line, mod))
    return out


def long_modules(limit: int = 500) -> list[tuple[str, int]]:
    rows = []
    for path in sorted(SRC.rglob("*.py")):
        n = len(path.read_text(encoding="utf-8").splitlines())
        if n > limit:
            rows.append((str(path.relative_to(SRC.parent)), n))
    return sorted(rows, key=lambda r: -r[1])


#: the packages with a layers contract of their own in pyproject.toml (plan: its cycle is broken on
#: another branch of issue 29; viz: figures only, no imports between its modules to speak of)
CONTRACT_PACKAGES = ("_shared", "stage", "plan", "viz", "control", "sim", "recon", "io", "export", "imaging", "bench",
                     "studies", "cli")


def package_layers(package: str) -> list[list[str]]:
    """The modules of ``afmscan.<package>`` by level, top first: a module's level is one above the
    highest module of the package it imports (0 for none), so every import points down."""
    graph = grimp.build_graph("afmscan", include_external_packages=False)
    full = f"afmscan.{package}"
    mods = sorted(m for m in graph.modules if m.startswith(full + ".") and m.count(".") == 2)
    deps = {m: {d for d in graph.find_modules_directly_imported_by(m) if d in mods and d != m} for m in mods}
    level: dict[str, int] = {}

    def lvl(m: str, seen: tuple = ()) -> int:
        if m not in level:
            if m in seen:
                raise ValueError(f"import cycle through {m}")
            level[m] = 1 + max((lvl(d, seen + (m,)) for d in deps[m]), default=-1)
        return level[m]

    by: dict[int, list[str]] = {}
    for m in mods:
        by.setdefault(lvl(m), []).append(m.rsplit(".", 1)[1])
    return [sorted(by[k]) for k in sorted(by, reverse=True)]


def contracts_toml() -> str:
    """The per-package ``layers`` contracts (``containers``; siblings ``:``, so only upward imports
    are refused) for pyproject.toml."""
    out = []
    for p in CONTRACT_PACKAGES:
        layers = package_layers(p)
        out.append("[[tool.importlinter.contracts]]")
        out.append(f'name = "afmscan.{p}: its modules import only those below them (no cycle)"')
        out.append('type = "layers"')
        out.append(f'containers = ["afmscan.{p}"]')
        out.append("layers = [")
        out.extend(f'    "{" : ".join(layer)}",' for layer in layers)
        out.append("]")
        out.append("")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--list", action="store_true", help="list each import and cycle")
    p.add_argument("--contracts", action="store_true", help="print the per-package contracts (TOML)")
    a = p.parse_args(argv)
    if a.contracts:
        print(contracts_toml())
        return 0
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
    bare = imports_without_reason()
    print(f"function-level imports without a reason comment: {len(bare)}")
    for f, line, mod in bare:
        print(f"  {f}:{line} {mod}")
    lm = long_modules()
    print(f"modules over 500 lines: {len(lm)}")
    for f, n in lm:
        print(f"  {f}: {n}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
