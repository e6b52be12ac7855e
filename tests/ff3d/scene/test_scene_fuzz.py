"""Property tests over scene documents and mesh files: whatever a user writes, the
engine loads it, or refuses it with an InputError (a SceneError naming the field when
the document is a mapping); never another exception.

Three kinds of document: anything JSON can hold; a valid scene with one part replaced
by anything, or deleted; a valid scene with up to three numbers replaced by extremes
(0, negatives, 1e±300, NaN, infinities, huge integers). A document that loads is also
prepared (meshes, BVHs, the path on its surface), where most numbers first matter.
Derandomized: the same examples every run (hypothesis's own database is off)."""

from __future__ import annotations

import copy
import math
from typing import Any

import pytest
import yaml
from hypothesis import event, given, settings
from hypothesis import strategies as st

from ff3d.data import scene_file
from ff3d.errors import InputError, MeshError, SceneError
from ff3d.geometry.mesh_check import check_mesh_bytes
from ff3d.planning.planner import prepare
from ff3d.scene import scene_from_dict
from tests.fuzzing import SETTINGS, SMALL_SCENE, at, json_values, paths, replace_or_delete

SMALL = SMALL_SCENE

CASE1: dict[str, Any] = yaml.safe_load(scene_file("case1_ceiling").read_text())
BASES = [SMALL, CASE1]

extremes = st.one_of(
    st.sampled_from([0, 0.0, -0.0, -1, 1e-300, 1e300, -1e300, 1e-9, 3, 1e7, 10**12,
                     math.nan, math.inf, -math.inf]),
    st.floats(-1e4, 1e4),
    st.integers(-5, 10**7),
)  # fmt: skip


def loads_or_refuses(doc: Any) -> str:
    """Load (and prepare) ``doc``; ``"ok"`` or the kind of InputError; anything else
    fails the test. A SceneError about a mapping names its field. The outcome is a
    hypothesis event (``pytest --hypothesis-show-statistics`` shows how many loaded)."""
    outcome = _outcome(doc)
    event(outcome)
    return outcome


def _outcome(doc: Any) -> str:
    try:
        prepare(scene_from_dict(doc, source="fuzz"))
    except SceneError as e:
        assert e.field or not isinstance(doc, dict), f"no field in {e!r}"
        assert e.message
        return "SceneError"
    except InputError as e:
        assert str(e)
        return type(e).__name__
    return "ok"


@SETTINGS
@given(json_values)
def test_any_json_value_loads_or_is_refused(doc: Any) -> None:
    loads_or_refuses(doc)


@pytest.mark.slow
@settings(SETTINGS, max_examples=300)
@given(st.sampled_from(BASES), st.data(), json_values, st.booleans())
def test_a_scene_with_any_part_replaced_loads_or_names_the_field(
    base: dict[str, Any], data: st.DataObject, value: Any, delete: bool
) -> None:
    doc = copy.deepcopy(base)
    replace_or_delete(doc, data.draw(st.sampled_from(paths(doc)[1:])), value, delete)
    loads_or_refuses(doc)


@pytest.mark.slow
@settings(SETTINGS, max_examples=300)
@given(st.sampled_from(BASES), st.data())
def test_a_scene_with_extreme_numbers_loads_or_names_the_field(
    base: dict[str, Any], data: st.DataObject
) -> None:
    doc = copy.deepcopy(base)
    numbers = [p for p in paths(doc)[1:] if type(at(doc, p)) in (int, float)]  # not bools
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.sampled_from(numbers))
        at(doc, path[:-1])[path[-1]] = data.draw(extremes)
    loads_or_refuses(doc)


def test_a_sliver_box_loads_or_is_refused() -> None:
    """Found by the extreme-numbers property (another seed): a box 1 nm thick, whose
    side triangles have a zero determinant (the field's triangle test divided by it)."""
    doc = copy.deepcopy(SMALL)
    doc["obstacles"][0]["box"]["size"][0] = 1e-9
    doc["path"]["waypoints"][0][0] = 1e-9
    doc["robot"]["base"]["xyz"][0] = 0
    assert _outcome(doc) in ("ok", "SceneError")  # not a ZeroDivisionError any more


@settings(SETTINGS, max_examples=200)
@given(st.sampled_from(["stl", "obj", "ply", "glb", "off"]), st.binary(max_size=600))
def test_any_bytes_as_a_mesh_file_are_read_or_refused(file_type: str, data: bytes) -> None:
    try:
        report = check_mesh_bytes(data, file_type)
    except MeshError as e:
        assert str(e)
    else:
        assert report.faces > report.degenerate_faces >= 0
