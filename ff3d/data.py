"""Where the data folders ``robots/`` and ``scenes/`` are, run from a checkout or installed.

Files are written whole or not at all (:func:`write_atomic`).

A checkout has them beside the ``ff3d`` package; a wheel carries copies inside it
(``ff3d/_data``). ``FF3D_DATA`` (a folder holding ``robots/`` and ``scenes/``) overrides
both. Only these folders are data folders: servers resolve user-named files inside them
and refuse anything that escapes them (:func:`resolve_inside`).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import secrets
import shutil
import stat
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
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


#: A robot reference that names a staged copy in the robot cache (:func:`stage_robot`):
#: ``@`` and the hex digest of its files. Only ff3d writes them; scene files never do.
STAGED = "@"


def robot_urdf(name: str) -> Path:
    """The URDF a robot reference names: a robot folder in ``robots/`` (``denso_vs6556``
    -> ``.../denso_vs6556.urdf``) or a file inside it, or a staged copy (``@<digest>``,
    :func:`stage_robot`)."""
    if name.startswith(STAGED):
        key = name[len(STAGED) :]
        if len(key) != 64 or any(c not in "0123456789abcdef" for c in key):
            raise Escapes(f"robot {name!r}: not a staged robot's reference")
        urdf = robot_cache_dir() / key / STAGED_URDF
        if not urdf.is_file():
            raise NotFound(f"robot {name!r}: no such staged robot (the cache was cleared?)")
        return urdf
    folder = resolve_inside(robots_dir(), name, "robot")
    if folder.is_file():
        return folder
    urdfs = sorted(folder.glob("*.urdf"))
    if not urdfs:
        raise NotFound(f"robot {name!r}: no .urdf file in robots/{name}/")
    return urdfs[0]


# ---------------------------------------------------------------------------------------
# a URDF's mesh files


@dataclass(frozen=True)
class MeshSearch:
    """Where the mesh URIs of one URDF may point.

    Attributes:
        urdf_dir: the URDF's folder (relative names start there).
        root: the folder every mesh file must lie in (the scene's folder for a URDF named
            by a scene file, ``robots/`` for a robot there); ``robots/`` is allowed too.
        packages: ``package://NAME/...`` -> ``FOLDER/...`` for the names given.
    """

    urdf_dir: Path
    root: Path
    packages: tuple[tuple[str, Path], ...] = ()


def _inside(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def _allowed(path: Path, search: MeshSearch) -> bool:
    return _inside(path, search.root.resolve()) or _inside(path, robots_dir())


def resolve_mesh_uri(uri: str, search: MeshSearch) -> Path:
    """The file a URDF mesh URI names.

    ``package://NAME/REST``: ``FOLDER/REST`` when ``packages`` maps NAME, else ``REST``
    looked up from the URDF's folder upwards (a ROS package keeps ``urdf/`` and
    ``meshes/`` side by side) up to ``root``, then in ``robots/NAME/`` and ``robots/``.
    ``file://PATH`` and plain names: PATH (relative to the URDF's folder unless
    absolute). The file must exist and lie inside ``root`` or ``robots/``.

    Raises:
        Escapes: an unsupported scheme, or a file outside the allowed folders.
        NotFound: nothing there (the message says where it looked).
    """
    if not uri or "\x00" in uri:
        raise Escapes(f"mesh {uri!r}: empty or invalid name")
    if uri.startswith("package://"):
        return _package_file(uri, search)
    name = uri.removeprefix("file://")
    if "://" in name:
        raise Escapes(f"mesh {uri!r}: only package://, file:// and file names are supported")
    path = (search.urdf_dir / name).resolve()
    if not _allowed(path, search):
        raise Escapes(f"mesh {uri!r}: {path} is outside the folders a robot may read")
    if not path.is_file():
        raise NotFound(f"mesh {uri!r}: no such file ({path})")
    return path


def _package_file(uri: str, search: MeshSearch) -> Path:
    package, _, rest = uri.removeprefix("package://").partition("/")
    if not package or not rest or Path(rest).is_absolute():
        raise Escapes(f"mesh {uri!r}: expected package://NAME/PATH")
    mapped = dict(search.packages)
    if package in mapped:
        folder = mapped[package].resolve()
        path = (folder / rest).resolve()
        if not _inside(path, folder):
            raise Escapes(f"mesh {uri!r}: leaves the folder of package {package!r}")
        if not path.is_file():
            raise NotFound(f"mesh {uri!r}: no {rest} in package {package!r} ({folder})")
        return path
    tried: list[Path] = []
    root = search.root.resolve()
    folder = search.urdf_dir.resolve()
    while _inside(folder, root):
        tried.append(folder)
        if folder == root:
            break
        folder = folder.parent
    tried += [robots_dir() / package, robots_dir()]
    for folder in tried:
        path = (folder / rest).resolve()
        if _allowed(path, search) and path.is_file():
            return path
    raise NotFound(
        f"mesh {uri!r}: package {package!r} not found: no {rest} in "
        + ", ".join(str(f) for f in tried[:4])
        + (" ..." if len(tried) > 4 else "")
        + " (map it with robot.packages: {"
        + package
        + ": FOLDER})"
    )


# ---------------------------------------------------------------------------------------
# the robot cache: robots that are not in robots/, staged as files ff3d wrote

#: The URDF of a staged robot, at the top of its cache folder.
STAGED_URDF = "robot.urdf"


def robot_cache_dir() -> Path:
    """Where staged robots are kept (``FF3D_CACHE``/robots, default a folder of this user's
    in the system's temporary folder)."""
    env = os.environ.get("FF3D_CACHE")
    base = Path(env) if env else Path(tempfile.gettempdir()) / f"ff3d-{os.getuid()}"
    folder = base / "robots"
    folder.mkdir(parents=True, exist_ok=True, mode=0o700)
    return folder.resolve()


def checked_relative(name: str) -> str:
    """``name`` as a clean relative POSIX name; :class:`Escapes` for an absolute one or one
    with ``..``."""
    parts = Path(name).parts
    if not name or Path(name).is_absolute() or ".." in parts or "\x00" in name or not parts:
        raise Escapes(f"file {name!r}: a relative name inside the robot is needed")
    return Path(*parts).as_posix()


def staged_key(files: Iterable[tuple[str, bytes]]) -> str:
    """The cache key of a robot's files (their names and bytes)."""
    h = hashlib.sha256()
    for name, data in sorted(files):
        h.update(name.encode())
        h.update(len(data).to_bytes(8, "little"))
        h.update(data)
    return h.hexdigest()


def stage_files(files: Mapping[str, bytes]) -> Path:
    """Write files (relative names -> bytes) into the robot cache, in a folder named by
    the digest of their content, once (atomically: a folder is complete or absent);
    that folder."""
    clean = {checked_relative(k): v for k, v in files.items()}
    cache_dir = robot_cache_dir()
    folder = cache_dir / staged_key(clean.items())
    if folder.is_dir():
        return folder
    tmp = Path(tempfile.mkdtemp(prefix=".staging-", dir=cache_dir))
    try:
        for name, data in clean.items():
            target = tmp / name
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        try:
            os.rename(tmp, folder)
        except OSError:  # another process staged the same files meanwhile
            if not folder.is_dir():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return folder


def stage_robot(urdf: bytes) -> str:
    """Stage a URDF whose mesh URIs are already resolved (absolute paths); its reference
    (``@<digest>``, which :func:`robot_urdf` resolves)."""
    return STAGED + stage_files({STAGED_URDF: urdf}).name


def staged_folder(reference: str) -> Path:
    """The cache folder of a staged robot's reference."""
    return robot_urdf(reference).parent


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


# ---------------------------------------------------------------------------------------
# uploaded scans: content-addressed files in scan stores

#: How a scene names an uploaded scan: ``@scans/<sha256 of its bytes>.<suffix>``. Only the
#: servers' upload check writes these files (once it has read the scan), in a scan store;
#: a scene file never holds one the user typed but that came from an upload.
SCAN_REF = "@scans/"
#: The scan stores this process looks in (folders, ``os.pathsep``-separated), most recent
#: first; processes started later (the API's planning workers) inherit it.
SCAN_STORES_ENV = "FF3D_SCANS"


def scan_stores() -> list[Path]:
    """The folders uploaded scans are looked up in (:data:`SCAN_STORES_ENV`)."""
    raw = os.environ.get(SCAN_STORES_ENV, "")
    return [Path(p) for p in raw.split(os.pathsep) if p.strip()]


def add_scan_store(folder: str | os.PathLike[str]) -> Path:
    """Make this process (and the processes it starts from now on) look up uploaded scans
    in ``folder`` too (first); the folder, created private to the user (0700)."""
    path = Path(folder).expanduser().resolve()
    path.mkdir(parents=True, exist_ok=True, mode=0o700)
    rest = [str(p) for p in scan_stores() if p.resolve() != path]
    os.environ[SCAN_STORES_ENV] = os.pathsep.join([str(path), *rest])
    return path


def scan_ref(digest: str, suffix: str) -> str:
    """The reference of an uploaded scan whose bytes hash to ``digest`` (SHA-256 hex)."""
    return f"{SCAN_REF}{digest}{suffix.lower()}"


def _scan_ref_name(name: str) -> str:
    """The file name inside a store of a reference (``<digest>.<suffix>``)."""
    rest = name[len(SCAN_REF) :]
    digest, dot, suffix = rest.partition(".")
    if (
        len(digest) != 64
        or any(c not in "0123456789abcdef" for c in digest)
        or not dot
        or not suffix.isalnum()
        or suffix != suffix.lower()
    ):
        raise Escapes(
            f"scan file {name!r}: not an uploaded scan's reference (@scans/<sha256>.<suffix>)"
        )
    return rest


def resolve_scan_file(folder: Path, name: str) -> Path:
    """The file a scene's ``cloud.file`` names: an uploaded scan (``@scans/...``, looked up
    in the scan stores), or a file inside the scene's ``folder`` (:func:`resolve_inside`).

    Raises:
        Escapes: a malformed reference, a name that leaves ``folder``.
        NotFound: no such file (for a reference: in none of the stores, which are named).
    """
    if not str(name).startswith(SCAN_REF):
        return resolve_inside(folder, name, "scan file")
    leaf = _scan_ref_name(str(name))
    stores = scan_stores()
    for store in stores:
        path = store / leaf
        if path.is_file():
            return path.resolve()
    where = ", ".join(str(s) for s in stores) or f"none: {SCAN_STORES_ENV} is not set"
    raise NotFound(
        f"scan file {name!r}: no such uploaded scan in this server's scan stores ({where}); "
        "upload the scan again, or name a file beside the scene"
    )


# ---------------------------------------------------------------------------------------
# files written whole


def write_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    """Put ``data`` in the file ``path`` so that it holds either all of it or what it held
    before, whatever happens meanwhile.

    The bytes go to a new temporary file in the same folder (created with the permissions
    a plain ``open`` would give, or the existing file's), are flushed and fsynced, and the
    temporary file is then renamed onto the name (``os.replace``, atomic within a file
    system); the folder is fsynced so that the rename survives a crash too. On any error
    the temporary file is removed. A symbolic link is written through (its target is
    replaced), as ``open`` would.

    Raises:
        OSError: the file cannot be written; its ``filename`` is ``path`` (not the
            temporary file's).
    """
    target = os.path.realpath(os.fspath(path))
    folder, name = os.path.split(target)
    tmp = os.path.join(folder, f".{name}.{secrets.token_hex(4)}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as e:
        raise OSError(e.errno, e.strerror, os.fspath(path)) from e
    try:
        with os.fdopen(fd, "wb") as fh:
            with contextlib.suppress(FileNotFoundError):
                os.chmod(fh.fileno(), stat.S_IMODE(os.stat(target).st_mode))
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException as e:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(e, OSError) and e.filename == tmp:
            raise OSError(e.errno, e.strerror, os.fspath(path)) from e
        raise
    with contextlib.suppress(OSError):  # a folder cannot be fsynced everywhere
        dir_fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
