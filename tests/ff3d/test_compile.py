"""The kernels' cache is keyed on every source file their code comes from: a compiled
caller holds its own copy of a compiled callee in another file, so an edit of the callee
alone (same size, same modification time: what numba's own key sees) must still give the
caller the new code. Real numba, a real cache folder, a fresh process per run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from ff3d._compile import sources_digest

ROOT = Path(__file__).resolve().parents[2]

CALLER = """
import numba as nb
from ff3d._compile import key_on_sources
key_on_sources(__file__, "{callee}")
from callee import value

@nb.njit(cache=True)
def caller():
    return value() * 10

print(caller())
"""


def _run(folder: Path, cache: Path) -> int:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": f"{folder}{os.pathsep}{ROOT}"}
    # no bytecode of the callee: Python's own would be read again for a source of the
    # same size and time, and this is numba's key under test, not Python's
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    p = subprocess.run(
        [sys.executable, str(folder / "caller.py")],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    return int(p.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_an_edit_of_a_callee_alone_recompiles_its_caller(tmp_path: Path) -> None:
    callee = tmp_path / "callee.py"
    write = "import numba as nb\n\n@nb.njit(cache=True)\ndef value():\n    return {}\n"
    callee.write_text(write.format(1))
    (tmp_path / "caller.py").write_text(textwrap.dedent(CALLER.format(callee=callee)))
    cache = tmp_path / "cache"
    assert _run(tmp_path, cache) == 10
    assert _run(tmp_path, cache) == 10  # from the cache
    stat = callee.stat()
    callee.write_text(write.format(2))  # same size and time: numba's own key cannot see it
    os.utime(callee, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    assert callee.stat().st_size == stat.st_size
    assert _run(tmp_path, cache) == 20


def test_the_digest_follows_the_contents(tmp_path: Path) -> None:
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("x = 1\n")
    b.write_text("y = 2\n")
    first = sources_digest((a, b))
    a2 = tmp_path / "c" / "a.py"
    a2.parent.mkdir()
    a2.write_text("x = 3\n")
    assert sources_digest((a2, b)) != first
    assert sources_digest((a, b)) == first


# -- the kernels compiled ahead: every kernel keyed on every kernel source --------------

MARK = """
import json
from ff3d import _compile
before = _compile.kernels_ready()
_compile.mark_kernels_ready()
print(json.dumps([before, _compile.kernels_ready(), _compile.kernels_digest()]))
"""


def _mark(cache: Path) -> list:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(ROOT)}
    p = subprocess.run(
        [sys.executable, "-c", MARK], capture_output=True, text=True, env=env, timeout=120
    )
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_the_ready_marker_is_per_cache_folder_and_keyed_on_the_kernels(tmp_path: Path) -> None:
    before, after, digest = _mark(tmp_path / "a")
    assert (before, after) == (False, True)
    assert _mark(tmp_path / "a") == [True, True, digest]  # the same sources: still ready
    assert _mark(tmp_path / "b")[:2] == [False, True]  # another cache folder: not ready


def test_every_kernel_module_keys_its_kernels_before_defining_them() -> None:
    """Each module of KERNEL_MODULES calls key_on_sources at its top, before its first
    kernel: so that its kernels' cache is keyed on every kernel source (an edit of a
    callee in another file recompiles its callers), whatever imported it first."""
    import ast

    from ff3d._compile import KERNEL_MODULES

    for m in KERNEL_MODULES:
        path = ROOT.joinpath(*m.split(".")).with_suffix(".py")
        tree = ast.parse(path.read_text())
        calls = [
            n.lineno
            for n in tree.body
            if isinstance(n, ast.Expr)
            and isinstance(n.value, ast.Call)
            and getattr(n.value.func, "id", "") == "key_on_sources"
        ]
        kernels = [
            n.lineno
            for n in ast.walk(tree)
            if isinstance(n, ast.FunctionDef)
            and any("njit" in ast.unparse(d) for d in n.decorator_list)
        ]
        assert calls and kernels, m
        assert calls[0] < min(kernels), f"{m}: key_on_sources after its first kernel"


def test_the_kernel_modules_are_every_module_that_defines_a_kernel() -> None:
    from ff3d._compile import KERNEL_MODULES

    defining = {
        "ff3d." + str(p.relative_to(ROOT / "ff3d").with_suffix("")).replace("/", ".")
        for p in (ROOT / "ff3d").rglob("*.py")
        if "nb.njit" in p.read_text()
    }
    assert set(KERNEL_MODULES) == defining
