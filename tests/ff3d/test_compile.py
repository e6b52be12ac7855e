"""The kernels' cache is keyed on every source file their code comes from: a compiled
caller holds its own copy of a compiled callee in another file, so an edit of the callee
alone (same size, same modification time: what numba's own key sees) must still give the
caller the new code. Real numba, a real cache folder, a fresh process per run."""

from __future__ import annotations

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
