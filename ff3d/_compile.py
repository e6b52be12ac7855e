"""How ff3d's compiled kernels are cached: compiled once (``ff3d compile``, a step of the
install), keyed on the contents of every kernel source, loaded by every process after.

numba caches a compiled function on disk and reuses it while the file it is defined in
keeps its modification time and size. That key is too weak here: a compiled function
keeps its own copy of every compiled function it calls (numba links the callees' code
into the caller's), so after an edit of a callee in another file the caller's cache still
holds the old callee, a stale kernel that computes what the code no longer says. And an
installer does not keep file times. So every kernel of a module of
:data:`KERNEL_MODULES` is keyed on a hash of the contents of *all* of those modules (and
of any other file a module names with :func:`key_on_sources`, such as a module of
constants its kernels read): an edit of any kernel recompiles every kernel, and nothing
else does.

The cache folders themselves are numba's (``NUMBA_CACHE_DIR`` if set, else the
``__pycache__`` beside the source, else the user's cache folder). Compiling the whole set
takes about a minute of CPU; :func:`mark_kernels_ready` then leaves a marker in the cache
folder, keyed on the same sources, numba's and Python's versions and the CPU, which
:func:`kernels_ready` reads: a face that finds it loads the kernels in its own process (a
second); one that does not knows a compile is ahead (docs/method-decisions.md, "The
first run").
"""

from __future__ import annotations

import functools
import hashlib
import os
import sys
from pathlib import Path
from typing import Any

from numba.core import caching
from numba.core import config as _numba_config

#: numba's settings (set from the environment at its import: untyped attributes).
config: Any = _numba_config

#: The modules that define compiled kernels.
KERNEL_MODULES = (
    "ff3d.geometry.transforms", "ff3d.geometry.traversal", "ff3d.geometry.bvh", "ff3d.geometry.focal", "ff3d.geometry.cloud",
    "ff3d.geometry.distance", "ff3d.geometry.cloud_distance",
    "ff3d.kinematics.robot", "ff3d.kinematics.ik_common", "ff3d.kinematics.numeric_ik",
    "ff3d.kinematics.opw", "ff3d.kinematics.ik", "ff3d.coverage.spray", "ff3d.coverage.deposit",
    "ff3d.planning.stream", "ff3d.planning.field", "ff3d.planning.step", "ff3d.planning.reach",
    "ff3d.verification.clearance", "ff3d.stations.reach",
)  # fmt: skip

#: Modules without kernels whose constants kernels read (a kernel holds them compiled in).
KERNEL_CONSTANT_MODULES = ("ff3d.coverage.surface", "ff3d.verification.bodies")

#: The ``ff3d`` package's folder (dotted module names resolve from it).
_PACKAGE = Path(__file__).resolve().parent
#: Source file (absolute) -> the other files its kernels read (:func:`key_on_sources`).
_EXTRA: dict[str, tuple[Path, ...]] = {}
_DIGESTS: dict[tuple[Path, ...], str] = {}


def _module_file(dotted: str) -> Path:
    return _PACKAGE.joinpath(*dotted.split(".")[1:]).with_suffix(".py").resolve()


@functools.cache
def _kernel_files() -> dict[str, Path]:
    return {str(_module_file(m)): _module_file(m) for m in KERNEL_MODULES}


@functools.cache
def _package_sources() -> tuple[Path, ...]:
    """The kernel modules and the modules of constants they read (a fixed set: the key
    must not depend on which modules a process happens to have imported)."""
    return tuple(sorted({_module_file(m) for m in KERNEL_MODULES + KERNEL_CONSTANT_MODULES}))


def key_on_sources(module_file: str, *modules: str) -> None:
    """Key the caches of the kernels defined in ``module_file`` on the contents of every
    kernel source: the modules of :data:`KERNEL_MODULES` and of
    :data:`KERNEL_CONSTANT_MODULES` (``modules`` names the latter that it reads: they
    must be listed there), or, for a module outside ``ff3d``, ``modules`` as files or
    dotted names. Call it at the top of the module, before its kernels are defined."""
    here = str(Path(module_file).resolve())
    files = tuple(Path(m).resolve() if m.endswith(".py") else _module_file(m) for m in modules)
    inside = here in _kernel_files()
    if inside and not set(files) <= set(_package_sources()):
        raise ValueError(f"{module_file}: {modules} must be in KERNEL_CONSTANT_MODULES")
    _EXTRA[here] = () if inside else files
    _install()


def _install() -> None:
    classes: list[Any] = caching.CacheImpl._locator_classes
    if _SourcesLocator not in classes:
        classes.insert(0, _SourcesLocator)


def sources_digest(files: tuple[Path, ...]) -> str:
    """SHA-256 of the files' contents, in order (once per process and file set)."""
    digest = _DIGESTS.get(files)
    if digest is None:
        h = hashlib.sha256()
        for f in files:
            h.update(f.name.encode())
            h.update(f.read_bytes())
        digest = _DIGESTS[files] = h.hexdigest()
    return digest


def _kernel_sources() -> tuple[Path, ...]:
    """Every kernel source: the package's (:func:`_package_sources`) and the files that a
    keyed module outside the package named, in a fixed order."""
    extra = {p for files in _EXTRA.values() for p in files}
    return tuple(sorted(set(_package_sources()) | extra))


class _SourcesLocator(caching._CacheLocator):
    """numba's own locator for the folder, with the source stamp replaced by the digest
    of every kernel source."""

    def __init__(self, inner: Any) -> None:
        self._inner = inner

    def ensure_cache_path(self) -> None:
        self._inner.ensure_cache_path()

    def get_cache_path(self) -> str:
        return str(self._inner.get_cache_path())

    def get_source_stamp(self) -> str:
        return sources_digest(_kernel_sources())

    def get_disambiguator(self) -> str:
        return str(self._inner.get_disambiguator())

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> _SourcesLocator | None:
        real = os.path.realpath(py_file)
        if real not in _kernel_files() and real not in _EXTRA:
            return None
        inner = _numba_locator(py_func, py_file)
        return None if inner is None else cls(inner)


def _numba_locator(py_func: Any, py_file: str) -> Any:
    """The first of numba's own cache locators that takes ``py_file`` (None: none)."""
    classes: list[Any] = list(caching.CacheImpl._locator_classes)
    for cls in classes:
        if cls is _SourcesLocator:
            continue
        loc = cls.from_function(py_func, py_file)
        if loc is not None:
            return loc
    return None


_install()  # before any kernel module defines its kernels (each imports this module)


def _machine() -> str:
    import llvmlite.binding as ll
    import numba

    cpu = config.CPU_NAME or ll.get_host_cpu_name()
    features = config.CPU_FEATURES or ll.get_host_cpu_features().flatten()
    return f"{numba.__version__}|{sys.version}|{cpu}|{features}"


def kernels_digest() -> str:
    """What every compiled kernel depends on: the kernel sources, numba's version,
    Python's and the CPU numba compiles for."""
    h = hashlib.sha256(sources_digest(_kernel_sources()).encode())
    h.update(_machine().encode())
    return h.hexdigest()


def cache_folder() -> Path | None:
    """The folder numba caches the step loop's kernels in (None: numba has no writable
    cache folder here); the marker of :func:`kernels_ready` is kept there."""

    def probe() -> None:  # numba's locators want a function of the file
        pass

    loc = _numba_locator(probe, str(_PACKAGE / "planning" / "step.py"))
    return None if loc is None else Path(loc.get_cache_path())


def _marker() -> Path | None:
    folder = cache_folder()
    return None if folder is None else folder / f"ff3d-kernels-{kernels_digest()[:20]}.ready"


def kernels_ready() -> bool:
    """Every kernel has been compiled into numba's cache on this machine for the kernel
    sources installed now (:func:`mark_kernels_ready` said so)."""
    marker = _marker()
    return marker is not None and marker.is_file()


def mark_kernels_ready() -> None:
    """Say that the kernels are compiled and cached (after compiling all of them)."""
    marker = _marker()
    if marker is not None:
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text("compiled\n")


__all__ = [
    "KERNEL_CONSTANT_MODULES",
    "KERNEL_MODULES",
    "cache_folder",
    "kernels_digest",
    "kernels_ready",
    "key_on_sources",
    "mark_kernels_ready",
    "sources_digest",
]
