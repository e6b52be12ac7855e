"""The layering, read from the source (static, so that a lazy import, an import under
``TYPE_CHECKING`` or an ``importlib`` string counts as much as a top-level one):

- the engine ``ff3d/`` imports nothing from ``app/``, ``benchmarks/`` or ``tests/``;
- ``app/`` imports nothing from ``benchmarks/`` or ``tests/``;
- no code loads code by file path or by an ``importlib``/``__import__`` string;
- no import circle exists between the project's modules;
- the layers of ``pyproject.toml``'s import-linter contracts hold (docs/architecture.md),
  and the checker does catch an upward import (a tiny fixture package that breaks them).

A module's imports are every ``import``/``from ... import`` anywhere in its file;
``from pkg import name`` depends on ``pkg.name`` when that is a module, else on ``pkg``.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ff3d", "app", "benchmarks", "tests", "robots")
#: what each top-level package may not depend on
FORBIDDEN = {
    "ff3d": {"app", "benchmarks", "tests", "robots"},
    "app": {"benchmarks", "tests", "robots"},
}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def project_modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            if ".venv" not in p.parts:
                out[module_name(p)] = p
    return out


MODULES = project_modules()


def _resolve(module: str, level: int, current: str, is_package: bool) -> str:
    if level == 0:
        return module
    base = current.split(".")
    base = base if is_package else base[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join([*base, module] if module else base)


def _project(name: str) -> str | None:
    """The project module a dotted name refers to (its longest known prefix)."""
    parts = name.split(".")
    while parts:
        cand = ".".join(parts)
        if cand in MODULES:
            return cand
        parts.pop()
    return None


def imports_of(name: str) -> Iterator[tuple[str, int]]:
    """``(target module, line)`` of every import in module ``name``."""
    path = MODULES[name]
    tree = ast.parse(path.read_text(), str(path))
    is_package = path.name == "__init__.py"
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(node.module or "", node.level, name, is_package)
            for a in node.names:
                sub = f"{base}.{a.name}"
                yield (sub if sub in MODULES else base), node.lineno


def dynamic_loads(name: str) -> Iterator[tuple[str, int]]:
    """Calls that load code by a string or a file path."""
    path = MODULES[name]
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        called = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
        if called in ("import_module", "__import__", "spec_from_file_location", "run_path"):
            yield called, node.lineno


def project_graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for m in MODULES:
        for target, _ in imports_of(m):
            t = _project(target)
            if t is not None and t != m:
                graph[m].add(t)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle (a list of modules, first == last), or None."""
    WHITE, GREY, BLACK = 0, 1, 2
    colour = dict.fromkeys(graph, WHITE)
    stack: list[str] = []

    def visit(u: str) -> list[str] | None:
        colour[u] = GREY
        stack.append(u)
        for v in sorted(graph[u]):
            if colour[v] == GREY:
                return [*stack[stack.index(v) :], v]
            if colour[v] == WHITE:
                c = visit(v)
                if c:
                    return c
        stack.pop()
        colour[u] = BLACK
        return None

    for u in sorted(graph):
        if colour[u] == WHITE:
            c = visit(u)
            if c:
                return c
    return None


@pytest.mark.slow
def test_the_scan_sees_the_project() -> None:
    assert {
        "ff3d.planning.planner",
        "ff3d.verification.check",
        "app.main",
        "tests.test_layering",
    } <= set(MODULES)
    assert "ff3d.verification.check" in project_graph()["ff3d.pipeline.plan"]
    assert "ff3d.verification.check" not in project_graph()["ff3d.planning.planner"]


@pytest.mark.slow
@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_package_imports_only_what_it_may(package: str) -> None:
    bad = [
        f"{MODULES[m].relative_to(ROOT)}:{line} imports {target}"
        for m in MODULES
        if m.split(".")[0] == package
        for target, line in imports_of(m)
        if target.split(".")[0] in FORBIDDEN[package]
    ]
    assert not bad, "\n".join(bad)


@pytest.mark.slow
@pytest.mark.parametrize("package", ["ff3d", "app"])
def test_no_code_is_loaded_by_string_or_file_path(package: str) -> None:
    bad = [
        f"{MODULES[m].relative_to(ROOT)}:{line} calls {what}"
        for m in MODULES
        if m.split(".")[0] == package
        for what, line in dynamic_loads(m)
    ]
    assert not bad, "\n".join(bad)


@pytest.mark.slow
def test_no_import_circles() -> None:
    cycle = find_cycle(project_graph())
    assert cycle is None, "import circle: " + " -> ".join(cycle or [])


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def _lint_imports(cwd: Path, *, pythonpath: Path | None = None) -> subprocess.CompletedProcess:
    """``lint-imports`` (import-linter) run on the contracts of ``cwd/pyproject.toml``."""
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    exe = Path(sys.executable).with_name("lint-imports")
    return subprocess.run(
        [str(exe), "--no-cache"], cwd=cwd, env=env, capture_output=True, text=True, timeout=120
    )


def test_the_import_contracts_hold() -> None:
    r = _lint_imports(ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    kept = [line for line in r.stdout.splitlines() if line.endswith(" KEPT")]
    assert len(kept) >= 3, r.stdout  # the engine's layers, verify/planner, engine/app


def _toy_package(root: Path, upward: str) -> None:
    """A package ``toy`` with two layers, ``high`` above ``low``, whose ``low`` imports
    ``high`` as ``upward`` says (at the top, or lazily inside a function)."""
    (root / "toy").mkdir()
    (root / "toy" / "__init__.py").write_text("")
    (root / "toy" / "high.py").write_text("from toy import low\n")
    (root / "toy" / "low.py").write_text(upward)
    (root / "pyproject.toml").write_text(
        textwrap.dedent(
            """
            [tool.importlinter]
            root_packages = ["toy"]

            [[tool.importlinter.contracts]]
            name = "toy layers"
            type = "layers"
            layers = ["toy.high", "toy.low"]
            """
        )
    )


@pytest.mark.parametrize(
    "upward",
    ["import toy.high\n", "def later():\n    from toy.high import thing\n"],
    ids=["at the top", "inside a function"],
)
def test_an_upward_import_breaks_the_layers(tmp_path: Path, upward: str) -> None:
    _toy_package(tmp_path, upward)
    r = _lint_imports(tmp_path, pythonpath=tmp_path)
    assert r.returncode != 0, r.stdout
    assert "toy.low is not allowed to import toy.high" in r.stdout, r.stdout


@pytest.mark.slow
def test_the_toy_package_passes_without_the_upward_import(tmp_path: Path) -> None:
    _toy_package(tmp_path, "VALUE = 1\n")
    r = _lint_imports(tmp_path, pythonpath=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
