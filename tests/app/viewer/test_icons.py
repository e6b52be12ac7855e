"""The app's side panel reads viser's icons from one open archive, the same SVG bytes
that viser's own reader returns."""

from __future__ import annotations

import zipfile

import pytest
import viser._gui_api
import viser._gui_handles
import viser._icons

import app.viewer.app  # noqa: F401  (installs the reader, as the app's start does)
from app.viewer import icons


def _viser_read(name: str) -> str:  # viser's own way: the archive opened for the one icon
    with zipfile.ZipFile(viser._icons.ICONS_DIR / "tabler-icons.zip") as z:
        return z.read(f"{name}.svg").decode("utf-8")


def test_viser_reads_its_icons_through_the_one_archive(monkeypatch: pytest.MonkeyPatch) -> None:
    for m in (viser._icons, viser._gui_api, viser._gui_handles):
        assert m.svg_from_icon is icons.svg_from_icon
    opened: list[object] = []
    real = zipfile.ZipFile

    def counting(*args: object, **kwargs: object) -> zipfile.ZipFile:
        opened.append(args[0])
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(icons, "_ARCHIVE", [])
    icons.svg_from_icon.cache_clear()
    monkeypatch.setattr(icons.zipfile, "ZipFile", counting)
    names = ["player-play", "player-pause", "download", "arrow-back-up", "trash", "plus"]
    got = {n: icons.svg_from_icon(n) for n in names}
    assert len(opened) == 1  # once for every icon
    monkeypatch.setattr(icons.zipfile, "ZipFile", real)
    for n in names:
        assert got[n] == _viser_read(n) and got[n].lstrip().startswith("<svg")
    icons.svg_from_icon.cache_clear()


def test_an_unknown_icon_is_viser_s_own_error() -> None:
    with pytest.raises(KeyError):
        icons.svg_from_icon("no-such-icon-anywhere")
