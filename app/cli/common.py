"""What every ``ff3d`` sub-command shares: the exit codes, the command table's row
(:class:`Command`), reading a scene named on the command line, and argument types."""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ff3d.data import scene_file
from ff3d.errors import SceneError

if TYPE_CHECKING:
    from ff3d.scene import Scene

EXIT_OK = 0
EXIT_IK_FAILURE = 1
EXIT_BAD_INPUT = 2

SCENE_HELP = "a scene file, or the name of one in scenes/ (see `ff3d scenes`)"


class CLIError(Exception):
    """A message for stderr and exit code 2 (a file that cannot be written, say)."""


@dataclass(frozen=True, kw_only=True)
class Command:
    """One sub-command: its name and help, the function that adds its arguments and the
    one that runs it (returning the exit code).

    ``one_shot`` commands run once and end their process (``ff3d`` tunes the garbage
    collector for them); ``kernels`` commands run the planner's compiled kernels."""

    name: str
    help: str
    arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    description: str | None = None
    one_shot: bool = False
    kernels: bool = False


def resolve_scene_path(arg: str) -> Path:
    """A scene file: ``arg`` itself if it is a file (or names one by a path), else the
    scene of that name in ``scenes/``.

    Raises:
        NotFound: an unknown scene name.
        SceneError: a path to a file that does not exist.
    """
    p = Path(arg)
    if p.is_file():
        return p
    if os.sep in arg or "/" in arg or (os.altsep and os.altsep in arg):
        raise SceneError("", "no such scene file", arg)
    return scene_file(arg)


def read_scene(arg: str) -> Scene:
    """Load and validate a scene given as a file or a name in ``scenes/``. Scans it names
    by an upload's reference (``@scans/...``, a scene exported from the app) are looked up
    in ``FF3D_SCANS`` and in the default state folder's ``scans/``."""
    from app.service.state import SCANS_FOLDER, default_state_dir
    from ff3d.data import SCAN_STORES_ENV, add_scan_store
    from ff3d.scene import load_scene

    store = default_state_dir() / SCANS_FOLDER
    if store.is_dir() and not os.environ.get(SCAN_STORES_ENV):
        add_scan_store(store)
    return load_scene(resolve_scene_path(arg))


def port_number(text: str) -> int:
    """An argparse type: a TCP port, 0..65535."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"port must be in 0..65535, got {port}")
    return port


def written(e: OSError, name: object = "") -> CLIError:
    """The message of a file that could not be written."""
    return CLIError(f"cannot write {e.filename or name}: {e.strerror or e}")


__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_IK_FAILURE",
    "EXIT_OK",
    "SCENE_HELP",
    "CLIError",
    "Command",
    "port_number",
    "read_scene",
    "resolve_scene_path",
    "written",
]
