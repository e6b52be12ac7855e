"""Property tests over scene *text*: whatever YAML or JSON a user writes (wrong types,
NaN, 1e308 and 10**400, nesting 1000 deep, unknown and duplicate keys, huge strings,
alias bombs, tabs, binary junk, a file cut short), the engine's readers
(:func:`ff3d.scene.load_scene`, :func:`ff3d.scene.io.parse_scene_text`) load and prepare
it, or refuse it with a SceneError that names the field, or the line and column of the
YAML; never another exception, never a hang. Derandomized (the same examples every run).
And the fixed nasty examples, each with its message."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from ff3d.errors import InputError, SceneError
from ff3d.planning.planner import prepare
from ff3d.scene import load_scene
from ff3d.scene.io import decoded, parse_scene_text
from ff3d.scene.reader import MAX_DEPTH, MAX_EXPANDED_VALUES, read_json, read_yaml
from tests.fuzzing import SETTINGS, SMALL_SCENE, emit, says_where, scene_text

LAUGHS = "\n".join(
    ["a0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    + [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 9)]
    + ["name: laughs", "robot: {base: {xyz: *a8}}"]
)
SMALL_YAML = emit(SMALL_SCENE, "yaml")

#: name: (the scene text, a piece of the message, the field it names or "")
NASTY: dict[str, tuple[bytes, str, str]] = {
    "1000 nested lists": (
        b"name: x\nrobot: " + b"[" * 1000 + b"]" * 1000, "line 2, column ", ""
    ),
    "1000 nested mappings": (
        b"name: x\nrobot: " + b"{a: " * 1000 + b"1" + b"}" * 1000,
        f"line 2, column 260: the document nests deeper than {MAX_DEPTH} levels", "",
    ),
    "1000 nested blocks": (
        b"name: x\n" + b"".join(b" " * i + b"a:\n" for i in range(1000)),
        f"line 66, column 65: the document nests deeper than {MAX_DEPTH} levels", "",
    ),
    "billion laughs": (
        LAUGHS.encode(),
        f"line 7, column 10: the aliases expand to more than {MAX_EXPANDED_VALUES:,} values", "",
    ),
    "10**400": (
        SMALL_YAML.replace('"speed_mps": 0.03', '"speed_mps": 1' + "0" * 400).encode(),
        "must be finite, got 1000000", "planner.speed_mps",
    ),
    "1e308 is a number": (
        SMALL_YAML.replace('"speed_mps": 0.03', '"speed_mps": 1e308').encode(),
        "must be <= 10 m/s, got 1e+308", "planner.speed_mps",
    ),
    ".nan": (
        SMALL_YAML.replace('"radius": 0.1}', '"radius": .nan}').encode(),
        "got nan", "obstacles[2].sphere.radius",
    ),
    "a key twice": (
        b"name: x\nplanner: {speed_mps: 0.1}\nplanner: {dt_s: 0.1}\n",
        "line 3, column 1: the key 'planner' is given twice in this mapping", "",
    ),
    "an unknown key": (b"name: x\nplaner: {}\n", "unknown field", "planer"),
    "a tab": (b"name: x\nplanner:\n\tspeed_mps: 0.1\n", "line 3, column 1: ", ""),
    "binary junk": (b"name: x\n\xff\xfe\x00\x01", "byte 8 (line 2, column 1)", ""),
    "a NUL": (b"name: x\x00\n", "line 1, column 8: the character '\\x00' is not allowed", ""),
    "a 10 MB name": (
        b"name: " + b"x" * 10_000_000 + b"\n", "at most 4096 characters, got 10,000,000", "name"
    ),
    "a 10 MB description": (
        b"name: x\ndescription: " + b"x" * 10_000_000 + b"\n",
        "at most 100,000 characters, got 10,000,000", "description",
    ),
    "a 10 MB key": (b"name: x\n" + b"k" * 10_000_000 + b": 1\n", "line 2, column 10000001", ""),
    "a 10 MB number": (
        b"name: x\nplanner: {speed_mps: " + b"9" * 10_000_000 + b"}\n",
        "line 2, column 22: an integer of 10,000,000 digits; at most 4300 digits", "",
    ),
    "an integer of 5000 digits": (
        b"name: x\nplanner: {speed_mps: " + b"9" * 5000 + b"}\n", "4300 digits", ""
    ),
    "a python tag": (b"name: !!python/object/apply:os.system [ls]\n", "line 1, column 7", ""),
    "a list, not a mapping": (b"- 1\n- 2\n", "expected a mapping, got list", ""),
}  # fmt: skip


def outcome(data: bytes, source: str = "fuzz.yaml") -> str:
    """Read (and prepare) the scene text ``data``; ``"ok"`` or the kind of refusal.
    Anything but an InputError fails the test; a SceneError must say where."""
    try:
        prepare(parse_scene_text(decoded(data, source), source=source))
    except SceneError as e:
        assert e.message and says_where(e.field, e.message), repr(e)[:300]
        assert len(str(e)) < 1000, f"a message of {len(str(e))} characters"
        return "SceneError"
    except InputError as e:
        assert str(e)
        return type(e).__name__
    return "ok"


@pytest.mark.slow
@pytest.mark.parametrize("name", list(NASTY))
def test_a_nasty_scene_file_is_refused_by_name(name: str, tmp_path: Path) -> None:
    text, msg, field = NASTY[name]
    path = tmp_path / "nasty.yaml"
    path.write_bytes(text)
    t = time.monotonic()
    with pytest.raises(SceneError) as e:
        load_scene(path)
    assert msg in e.value.message, e.value.message[:300]
    assert e.value.field == field
    assert e.value.source == str(path)
    assert time.monotonic() - t < 30  # a guard against a hang, not a speed check
    assert outcome(text) == "SceneError"


def test_yaml_reads_exponents_as_numbers_and_is_otherwise_safe() -> None:
    doc = read_yaml("a: 1e-3\nb: 1.0e308\nc: 1e400\nd: 1_000\ne: '1e3'\nf: e5\n")
    assert doc == {"a": 0.001, "b": 1e308, "c": float("inf"), "d": 1000, "e": "1e3", "f": "e5"}
    # shared values within the cap are read, and stay shared (never expanded)
    doc = read_yaml("a: &a [1, 2, 3]\nb: [*a, *a]\n")
    assert doc["b"][0] is doc["a"]
    # merge keys may repeat what they merge (not a key given twice)
    assert read_yaml("a: &a {x: 1}\nb: {<<: *a, x: 2}\n")["b"] == {"x": 2}


def test_json_scene_text_refuses_the_same_by_line_and_column() -> None:
    with pytest.raises(SceneError, match="line 2, column 12: the key 'b' is given twice"):
        read_json('{"a":\n  {"b": 1, "b": 2}}')
    with pytest.raises(
        SceneError, match=f"line 1, column 65: the document nests deeper than {MAX_DEPTH}"
    ):
        read_json("[" * 100 + "]" * 100)
    with pytest.raises(SceneError, match="line 1, column 65: the document nests deeper"):
        read_json("[" * 100_000 + "]" * 100_000)  # past json's own recursion limit
    with pytest.raises(SceneError, match="line 1, column 7: Expecting value"):
        read_json('{"a": }')
    with pytest.raises(SceneError, match="line 1, column 7: an integer of more than 4300 digits"):
        read_json('{"a": ' + "9" * 5000 + "}")


@settings(SETTINGS, max_examples=60)
@given(st.data())
def test_any_scene_text_loads_or_says_where(data: st.DataObject) -> None:
    event(outcome(scene_text(data, SMALL_SCENE)))


@pytest.mark.slow
@settings(SETTINGS, max_examples=400)
@given(st.data(), st.sampled_from(["yaml", "json"]))
def test_any_scene_text_loads_or_says_where_many(data: st.DataObject, flavour: str) -> None:
    event(outcome(scene_text(data, SMALL_SCENE, flavour), f"fuzz.{flavour}"))
