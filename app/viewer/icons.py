"""viser's icons read from its icon archive opened once.

viser reads an icon's SVG from a zip of 4,285 icons, and opens that zip again for every
icon it has not read before: 29 ms a time (its central directory parsed again), 23
icons in the side panel, 0.66 s of the app's first start. :func:`install` puts
:func:`svg_from_icon`, which keeps the archive open, in viser's place (the same bytes;
viser's own stays where its modules do not hold the function where 1.0 and 1.1 do).
"""

from __future__ import annotations

import threading
import zipfile
from functools import cache

import viser._gui_api
import viser._gui_handles
import viser._icons

_LOCK = threading.Lock()
_ARCHIVE: list[zipfile.ZipFile] = []  # opened at the first icon, for the process's life


@cache
def svg_from_icon(icon_name: str) -> str:
    """The icon's SVG, as viser's ``svg_from_icon`` reads it."""
    assert isinstance(icon_name, str)
    with _LOCK:
        if not _ARCHIVE:
            _ARCHIVE.append(zipfile.ZipFile(viser._icons.ICONS_DIR / "tabler-icons.zip"))
        with _ARCHIVE[0].open(f"{icon_name}.svg") as f:
            return f.read().decode("utf-8")


_MODULES = (viser._icons, viser._gui_api, viser._gui_handles)


def install() -> bool:
    """Use :func:`svg_from_icon` in viser; False (viser's own kept) if a module of
    viser's no longer holds the function by that name."""
    if not all(callable(getattr(m, "svg_from_icon", None)) for m in _MODULES):
        return False
    for m in _MODULES:
        m.svg_from_icon = svg_from_icon  # type: ignore[attr-defined]
    return True
