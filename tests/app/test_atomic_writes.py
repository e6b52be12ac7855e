"""Every file the app, the API and the command line write is written atomically: through
:func:`ff3d.data.write_atomic` (a temporary file, fsync, rename), or into a temporary
folder renamed into place whole. Read from the source: a plain ``write_text``,
``write_bytes`` or ``open(..., "w")`` in ``app/`` is an error unless it is listed here
with the reason it is safe. (SQLite, the jobs database, is atomic by its transactions.)
And the atomic writer itself: a failure mid-write leaves the old file whole."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from ff3d import data
from ff3d.data import write_atomic

APP = Path(__file__).resolve().parents[2] / "app"

#: (file, function) -> why a plain write is safe there.
ALLOWED = {
    (
        "service/state.py",
        "lock_server_folder",
    ): "the lock file: it holds a pid, read only in a message",
    ("service/uploads.py", "extract_zip"): "inside a temporary folder renamed into place whole",
    ("service/scans.py", "__init__"): (
        "a scan streamed into a hidden temporary file, fsynced and renamed into place whole"
    ),
}


def _writes(tree: ast.AST) -> list[tuple[str, int, str]]:
    """(function, line, call) of each call that writes a file in place."""
    out = []
    for fn in ast.walk(tree):
        if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        for node in ast.walk(fn):
            if not isinstance(node, ast.Call):
                continue
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            if name in ("write_text", "write_bytes"):
                out.append((fn.name, node.lineno, name))
            elif name == "open":
                mode = node.args[1] if len(node.args) > 1 else None
                for k in node.keywords:
                    mode = k.value if k.arg == "mode" else mode
                on_os = isinstance(f, ast.Attribute) and getattr(f.value, "id", "") == "os"
                writing = isinstance(mode, ast.Constant) and any(
                    c in str(mode.value) for c in "wax+"
                )
                if on_os or writing:
                    out.append((fn.name, node.lineno, name))
    return out


def test_the_app_writes_no_file_in_place() -> None:
    found = []
    for path in sorted(APP.rglob("*.py")):
        if "bench" in path.relative_to(APP).parts:  # measurements write their own reports
            continue
        for fn, line, call in _writes(ast.parse(path.read_text())):
            key = (path.relative_to(APP).as_posix(), fn)
            if key not in ALLOWED:
                found.append(f"app/{key[0]}:{line} {fn}: {call}")
    assert not found, "write these through ff3d.data.write_atomic:\n" + "\n".join(found)


def test_a_write_that_fails_midway_leaves_the_old_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "plan.json"
    write_atomic(target, b'{"old": true}')

    def dies(fd: int) -> None:
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(data.os, "fsync", dies)
    with pytest.raises(OSError):
        write_atomic(target, b'{"new": ' + b"0" * 10**6)
    monkeypatch.undo()
    assert target.read_bytes() == b'{"old": true}'
    assert [p.name for p in tmp_path.iterdir()] == ["plan.json"]  # no temporary file left
