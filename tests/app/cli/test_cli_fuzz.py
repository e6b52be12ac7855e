"""``ff3d check FILE`` on nasty scene files: the installed command (a process) for a
handful of fixed ones, the command's function in process for the generated ones
(:func:`tests.fuzzing.scene_text`). Exit 2 with one ``error:`` line that names the
field, or the line and column of the YAML; never a traceback, never a hang."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from app.main import main
from ff3d.errors import InputError, SceneError
from ff3d.planning.planner import prepare
from ff3d.scene import load_scene
from tests.ff3d.scene.test_scene_text_fuzz import NASTY
from tests.fuzzing import SETTINGS, SMALL_SCENE, says_where, scene_text

#: The fixed files run through the installed command: (the message's piece, the field).
IN_A_PROCESS = [
    "1000 nested lists", "1000 nested mappings", "billion laughs", "10**400", "a key twice",
    "a tab", "binary junk", "a 10 MB name", "an integer of 5000 digits",
]  # fmt: skip


def _script() -> list[str]:
    exe = Path(sys.executable).parent / "ff3d"
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "app.main"]


@pytest.mark.slow
@pytest.mark.parametrize("name", IN_A_PROCESS)
def test_ff3d_check_refuses_a_nasty_file_by_name(name: str, tmp_path: Path) -> None:
    text, msg, field = NASTY[name]
    path = tmp_path / "nasty.yaml"
    path.write_bytes(text)
    r = subprocess.run(
        [*_script(), "check", str(path)], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 2, (r.returncode, r.stderr[-500:])
    assert "Traceback" not in r.stderr and r.stdout == ""
    (line,) = [x for x in r.stderr.splitlines() if x.startswith("error:")]
    assert line.startswith(f"error: {path}: {field + ': ' if field else ''}"), line[:300]
    assert msg in line, line[:300]


def check_in_process(
    data: bytes, tmp_path: Path, capsys: pytest.CaptureFixture[str], suffix: str = "yaml"
) -> int:
    """``ff3d check`` of the scene text ``data`` in process: its exit code, after
    checking that a refusal is one line, the engine's error (which says where:
    tests/ff3d/scene/test_scene_text_fuzz.py)."""
    path = tmp_path / f"fuzz.{suffix}"
    path.write_bytes(data)
    rc = main(["check", str(path)])
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "internal error" not in err
    assert rc in (0, 1, 2), rc
    if rc == 2:
        (line,) = err.splitlines()
        assert len(line) < 1000, line[:300]
        try:
            prepare(load_scene(path))
        except InputError as e:
            assert line == f"error: {e}"
            if isinstance(e, SceneError):  # a PlanError (no path) is about the whole scene
                assert line.startswith(f"error: {path}: ") and says_where(e.field, e.message)
        else:
            raise AssertionError(f"check refused what the engine loads: {line}")
    else:
        assert out.startswith("OK: ")
    event(str(rc))
    return rc


@pytest.mark.slow
@settings(SETTINGS, max_examples=30)
@given(data=st.data())
def test_ff3d_check_of_any_scene_text_exits_cleanly(
    data: st.DataObject, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    check_in_process(scene_text(data, SMALL_SCENE), tmp_path, capsys)


@pytest.mark.slow
@settings(SETTINGS, max_examples=200)
@given(data=st.data(), flavour=st.sampled_from(["yaml", "json"]))
def test_ff3d_check_of_any_scene_text_exits_cleanly_many(
    data: st.DataObject, flavour: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    check_in_process(scene_text(data, SMALL_SCENE, flavour), tmp_path, capsys, flavour)
