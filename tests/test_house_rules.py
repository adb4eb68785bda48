"""House rules of the core a newcomer can hold (issue 25 item 1 and 2): no file in mononav_core
over 420 lines, no function over 60 lines in the navigation loop (loop.py, episode/*.py), and no
import cycle among the core's modules (imports at module level; an import inside a function
runs later, when every module is loaded, so it cannot form a cycle at import time)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from core_helpers import REPO

CORE = REPO / "mononav_core"
MAX_FILE_LINES = 420
MAX_LOOP_FUNCTION_LINES = 60

# Files over the bound today: path -> who owns it and why it is over. Each is an xfail (not
# strict: it passes once split; a missing file fails); the rule holds for every other file.
KNOWN_OVER: dict[str, str] = {}


def _core_files() -> list[Path]:
    return sorted(p for p in CORE.rglob("*.py") if "__pycache__" not in p.parts)


def _lines(path: Path) -> int:
    return len(path.read_text(encoding="utf-8").splitlines())


def _rel(path: Path) -> str:
    return path.relative_to(REPO).as_posix()


def test_no_core_file_is_over_the_bound():
    over = [f"{_rel(p)}: {_lines(p)} lines" for p in _core_files()
            if _rel(p) not in KNOWN_OVER and _lines(p) > MAX_FILE_LINES]
    assert not over, f"over {MAX_FILE_LINES} lines (split along its concepts):\n" + "\n".join(over)


@pytest.mark.parametrize("rel", [pytest.param(rel, marks=pytest.mark.xfail(
    strict=False, raises=AssertionError, reason=f"{rel}: over {MAX_FILE_LINES} lines (owner {why}; issue 25 item 1)"))
    for rel, why in sorted(KNOWN_OVER.items())] or [pytest.param("-", marks=pytest.mark.skip(reason="none known"))])
def test_known_oversized_files_come_under_the_bound(rel):
    if not (REPO / rel).is_file():  # pytest.fail is not an AssertionError: it fails even under the xfail
        pytest.fail(f"{rel}: no such file; take it off KNOWN_OVER")
    assert _lines(REPO / rel) <= MAX_FILE_LINES, f"{rel}: {_lines(REPO / rel)} lines"


def _loop_files() -> list[Path]:
    return [CORE / "loop.py", *sorted((CORE / "episode").glob("*.py"))]


def test_no_function_in_the_loop_is_over_the_bound():
    files = _loop_files()
    assert len(files) > 2 and all(p.is_file() for p in files)
    long = []
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_LOOP_FUNCTION_LINES:
                    long.append(f"{_rel(path)}:{node.lineno} {node.name}: {length} lines")
    assert not long, f"over {MAX_LOOP_FUNCTION_LINES} lines:\n" + "\n".join(long)


def _module_name(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _module_level_imports(path: Path, modules: set[str]) -> set[str]:
    """Core modules ``path`` imports at module level (under if/try too, not under TYPE_CHECKING)."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()

    def absolute(node: ast.ImportFrom) -> str:
        if not node.level:
            return node.module or ""
        base = package.split(".")
        base = base[:len(base) - (node.level - 1)]
        return ".".join(base + ([node.module] if node.module else []))

    def visit(body):
        for node in body:
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                module = absolute(node)
                found.update(f"{module}.{a.name}" if f"{module}.{a.name}" in modules else module for a in node.names)
            elif isinstance(node, ast.If):
                if "TYPE_CHECKING" not in ast.unparse(node.test):
                    visit(node.body)
                visit(node.orelse)
            elif isinstance(node, ast.Try):
                visit(node.body)
                visit(node.orelse)
                visit(node.finalbody)
                for handler in node.handlers:
                    visit(handler.body)

    visit(ast.parse(path.read_text(encoding="utf-8")).body)
    closed = set()  # importing a.b.c runs a and a.b first
    for module in found:
        parts = module.split(".")
        closed.update(".".join(parts[:i]) for i in range(1, len(parts) + 1) if ".".join(parts[:i]) in modules)
    return closed - {name}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return found


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_in_the_core():
    files = {_module_name(p): p for p in _core_files()}
    modules = set(files)
    graph = {name: _module_level_imports(path, modules) for name, path in files.items()}
    assert graph["mononav_core.config"] >= {"mononav_core.config_loading", "mononav_core.config_schema"}
    cycles = _cycles(graph)
    assert not cycles, "import cycles among core modules (module-level imports):\n" + "\n".join(
        " -> ".join(c) for c in cycles)
