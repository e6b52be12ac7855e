"""The app's scene upload (Scene folder, Open) on nasty files, in process on a real
ViserServer(port=0): the fixed ones through the upload button (the panel's message
names the field, or the line and column, and the scene on screen stays), the generated
ones (:func:`tests.fuzzing.scene_text`) through the action the button calls: opened, or
refused with an InputError that says where; never another exception."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from app.viewer import AppHandle, start_app
from ff3d.errors import InputError, SceneError
from tests.app.conftest import FIRST_PLAN_S, upload
from tests.ff3d.scene.test_scene_text_fuzz import NASTY
from tests.fuzzing import SETTINGS, SMALL_SCENE, says_where, scene_text


@pytest.fixture(scope="module")
def viewer() -> Iterator[AppHandle]:
    """One app for the module (on case 1, planned and drawn)."""
    h = start_app("case1_ceiling", port=0)
    try:
        h.app.wait_drawn(timeout=FIRST_PLAN_S)
        yield h
    finally:
        h.stop()


@pytest.mark.slow
@pytest.mark.parametrize("name", list(NASTY))
def test_a_nasty_scene_upload_is_refused_by_name(viewer: AppHandle, name: str) -> None:
    text, msg, field = NASTY[name]
    before = viewer.session.scene
    upload(viewer.app.controls.scene.open_scene, "nasty.yaml", text)
    said = viewer.app.messages.markdown.content
    assert f"'nasty.yaml': nasty.yaml: {field + ': ' if field else ''}" in said, said[:300]
    assert msg.replace("\\", "\\\\") in said or msg in said, said[:300]
    assert "internal error" not in said and len(said) < 1500
    assert viewer.session.scene is before  # nothing changed, nothing lost


def _open(viewer: AppHandle, data: bytes, name: str) -> str:
    before = viewer.session.scene
    try:
        viewer.app.actions.open_scene_file(name, data)
    except SceneError as e:
        assert says_where(e.field, e.message), repr(e)[:300]
        assert viewer.session.scene is before
        return "SceneError"
    except InputError as e:
        assert str(e) and viewer.session.scene is before
        return type(e).__name__
    assert viewer.session.scene is not before
    return "opened"


@settings(SETTINGS, max_examples=25)
@given(data=st.data())
def test_any_scene_upload_opens_or_says_where(viewer: AppHandle, data: st.DataObject) -> None:
    event(_open(viewer, scene_text(data, SMALL_SCENE), "fuzz.yaml"))


@pytest.mark.slow
@settings(SETTINGS, max_examples=150)
@given(data=st.data(), flavour=st.sampled_from(["yaml", "json"]))
def test_any_scene_upload_opens_or_says_where_many(
    viewer: AppHandle, data: st.DataObject, flavour: str
) -> None:
    event(_open(viewer, scene_text(data, SMALL_SCENE, flavour), f"fuzz.{flavour}"))
