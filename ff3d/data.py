"""Where the data folders ``robots/`` and ``scenes/`` are, run from a checkout or installed.

A checkout has them beside the ``ff3d`` package; a wheel carries copies inside it
(``ff3d/_data``). ``FF3D_DATA`` (a folder holding ``robots/`` and ``scenes/``) overrides
both. Only these folders are data folders: servers resolve user-named files inside them
and refuse anything that escapes them (:func:`resolve_inside`).
"""

from __future__ import annotations

import os
from functools import cache
from pathlib import Path

from ff3d.errors import Escapes, NotFound

_PACKAGE = Path(__file__).resolve().parent


@cache
def data_root() -> Path:
    """The folder that holds ``robots/`` and ``scenes/``."""
    env = os.environ.get("FF3D_DATA")
    candidates = [Path(env)] if env else []
    candidates += [_PACKAGE.parent, _PACKAGE / "_data"]
    for c in candidates:
        if (c / "robots").is_dir() and (c / "scenes").is_dir():
            return c.resolve()
    raise FileNotFoundError(
        "ff3d data folders (robots/, scenes/) not found; looked in "
        + ", ".join(str(c) for c in candidates)
        + " (set FF3D_DATA to the folder that holds them)"
    )


def robots_dir() -> Path:
    """The ``robots/`` folder (URDFs)."""
    return data_root() / "robots"


def scenes_dir() -> Path:
    """The ``scenes/`` folder (scene files and their meshes)."""
    return data_root() / "scenes"


def resolve_inside(folder: Path, name: str | os.PathLike[str], what: str = "file") -> Path:
    """``folder / name`` resolved, refusing absolute names and ``..`` escapes.

    Raises:
        Escapes: if the name is empty, absolute or leaves ``folder``.
        NotFound: if nothing is there.
    """
    raw = str(name)
    if not raw or "\x00" in raw:
        raise Escapes(f"{what} {raw!r}: empty or invalid name")
    if Path(raw).is_absolute():
        raise Escapes(
            f"{what} {raw!r}: absolute paths are not allowed; name a file inside {folder.name}/"
        )
    root = folder.resolve()
    path = (root / raw).resolve()
    if path != root and root not in path.parents:
        raise Escapes(f"{what} {raw!r}: outside the {folder.name}/ folder")
    if not path.exists():
        raise NotFound(f"{what} {raw!r}: no such file in {folder.name}/")
    return path


def robot_urdf(name: str) -> Path:
    """The URDF of a robot folder in ``robots/`` (``denso_vs6556`` -> ``.../denso_vs6556.urdf``)."""
    folder = resolve_inside(robots_dir(), name, "robot")
    if folder.is_file():
        return folder
    urdfs = sorted(folder.glob("*.urdf"))
    if not urdfs:
        raise NotFound(f"robot {name!r}: no .urdf file in robots/{name}/")
    return urdfs[0]


def list_robots() -> list[str]:
    """Names of the robot folders that hold a URDF."""
    return sorted(p.parent.name for p in robots_dir().glob("*/*.urdf"))


SCENE_SUFFIXES = (".yaml", ".yml", ".json")


def list_scenes() -> list[str]:
    """Names (file stems) of the scene files in ``scenes/``."""
    return sorted(
        {
            p.stem
            for p in scenes_dir().iterdir()
            if p.suffix.lower() in SCENE_SUFFIXES and p.is_file()
        }
    )


def scene_file(name: str) -> Path:
    """The scene file of a scene name in ``scenes/`` (``case1_ceiling`` or ``case1_ceiling.yaml``).

    Raises:
        NotFound: for an unknown name. Escapes: for one that leaves ``scenes/``.
    """
    folder = scenes_dir()
    if Path(name).suffix.lower() in SCENE_SUFFIXES:
        return resolve_inside(folder, name, "scene")
    for suffix in SCENE_SUFFIXES:
        try:
            return resolve_inside(folder, name + suffix, "scene")
        except NotFound:
            continue
    raise NotFound(f"scene {name!r}: no such scene in scenes/ (scenes: {', '.join(list_scenes())})")
