# SPDX-License-Identifier: BSD-3-Clause
"""The solver's layout: every module imports, the module graph is acyclic, files stay small, no service code."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

import solver

ROOT = Path(solver.__file__).parent
FILES = sorted(ROOT.rglob("*.py"))
MAX_LINES = 600
MAX_FUNCTION_LINES = 80  # not counting the docstring
MAX_ARGUMENTS = 8
FORBIDDEN = ("fastapi", "sqlalchemy", "service", "pydantic", "starlette")


def module_name(path: Path) -> str:
    parts = ("solver", *path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in FILES}


def imported(path: Path) -> set[str]:
    """Absolute names of every module a file imports (relative imports resolved)."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in MODULES)
    return out


def graph() -> dict[str, set[str]]:
    """Edges between solver modules. Importing ``a.b.c`` imports the package ``a.b`` first, unless the importer
    is inside it (then the package is already being imported); the root package is left out."""
    edges: dict[str, set[str]] = {}
    for name, path in MODULES.items():
        targets = set()
        for target in imported(path):
            parts = target.split(".")
            targets.add(target)
            targets.update(
                p for p in (".".join(parts[:k]) for k in range(2, len(parts))) if not name.startswith(p + ".")
            )
        edges[name] = {t for t in targets if t in MODULES and t != name and t != "solver"}
    return edges


@pytest.mark.parametrize("name", sorted(MODULES))
def test_every_module_imports(name):
    importlib.import_module(name)


def test_the_module_graph_is_acyclic():
    edges = graph()
    done: set[str] = set()

    def visit(node: str, path: list[str]) -> None:
        if node in path:
            cycle = path[path.index(node) :] + [node]
            raise AssertionError("import cycle: " + " -> ".join(cycle))
        if node in done:
            return
        for target in sorted(edges[node]):
            visit(target, [*path, node])
        done.add(node)

    for name in sorted(edges):
        visit(name, [])


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_service_imports_and_small_files(path):
    assert not [m for m in imported(path) if m.split(".")[0] in FORBIDDEN]
    text = path.read_text()
    assert text.startswith("# SPDX-License-Identifier: BSD-3-Clause\n")
    assert len(text.splitlines()) <= MAX_LINES


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_long_functions_state_why(path):
    """A function over the line or argument limit has a one-line comment above it saying why."""
    lines = path.read_text().splitlines()
    for node in ast.walk(ast.parse("\n".join(lines))):
        if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        a = node.args
        n_args = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + bool(a.vararg) + bool(a.kwarg)
        n_args -= bool(a.args) and a.args[0].arg in ("self", "cls")
        body = node.body[1:] if ast.get_docstring(node) is not None and len(node.body) > 1 else node.body
        n_lines = node.end_lineno - body[0].lineno + 1
        if n_lines > MAX_FUNCTION_LINES or n_args > MAX_ARGUMENTS:
            top = min([d.lineno for d in node.decorator_list] + [node.lineno])
            assert lines[top - 2].strip().startswith("#"), (
                f"{node.name} ({n_lines} lines, {n_args} arguments) needs a one-line reason above it"
            )


def kernels(path: Path) -> dict[str, int]:
    """The numba kernels a file defines, with their first lines (numba names its cache files by them)."""
    out = {}
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.FunctionDef):
            for d in node.decorator_list:
                f = d.func if isinstance(d, ast.Call) else d
                if isinstance(f, ast.Name) and f.id == "njit":
                    out[node.name] = min([x.lineno for x in node.decorator_list] + [node.lineno])
    return out


def kernel_sources(name: str) -> set[str]:
    """The modules whose kernels the kernels of ``name`` may call, directly or through others."""
    found: set[str] = set()
    todo = [name]
    while todo:
        path = MODULES[todo.pop()]
        package = module_name(path) if path.name == "__init__.py" else module_name(path).rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.ImportFrom) or not node.level:
                continue
            anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
            target = ".".join([*anchor, *([node.module] if node.module else [])])
            names = {a.name for a in node.names}
            if target in MODULES and target not in found and names & set(kernels(MODULES[target])):
                found.add(target)
                todo.append(target)
    return found


@pytest.mark.parametrize("name", sorted(n for n, p in MODULES.items() if kernels(p)))
def test_numba_caches_are_not_stale(name):
    """numba 0.68 does not invalidate a cached kernel when a kernel it calls from another file changes."""
    path = MODULES[name]
    caches = [
        c
        for k, line in kernels(path).items()
        for c in (path.parent / "__pycache__").glob(f"{path.stem}.{k}-{line}.*.nbi")
    ]
    sources = [MODULES[m] for m in kernel_sources(name)]
    if caches and sources:
        newest = max(sources, key=lambda p: p.stat().st_mtime)
        assert min(c.stat().st_mtime for c in caches) >= newest.stat().st_mtime, (
            f"the numba cache of {name} is older than {newest.relative_to(ROOT.parent)}, whose kernels it calls: "
            "remove solver/**/__pycache__ and import solver again"
        )


@pytest.mark.parametrize("name", sorted(n for n, p in MODULES.items() if "." in n and p.name != "__init__.py"))
def test_no_package_name_hides_a_module(name):
    """``package.module`` is the module: the package binds no other object under a submodule's name."""
    package, _, attr = name.rpartition(".")
    assert getattr(importlib.import_module(package), attr) is importlib.import_module(name)


def test_public_names():
    assert sorted(solver.__all__) == sorted(set(solver.__all__))
    for name in solver.__all__:
        assert hasattr(solver, name), name
