"""How ff3d's compiled kernels are cached: keyed on every source file their code comes
from, not only their own.

numba caches a compiled function on disk and reuses it while the file it is defined in
keeps its modification time and size. A compiled function keeps its own copy of every
compiled function it calls (numba links the callees' code into the caller's), so after
an edit of a callee in another file the caller's cache still holds the old callee: a
stale kernel that computes what the code no longer says, until someone deletes the
cache. A module registers its kernels here (:func:`key_on_sources`, before it defines
them) with the files their callees live in; their cache is then keyed on a hash of the
contents of all of those files, so that an edit of any of them recompiles the kernels
that carry a copy of it, and nothing else. A content key also does not depend on file
times, which an installer does not keep.

The cache folders themselves are numba's (``NUMBA_CACHE_DIR`` if set, else the
``__pycache__`` beside the source, else the user's cache folder).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

from numba.core import caching

#: Source file (absolute) -> the files its kernels' code comes from (itself included).
_SOURCES: dict[str, tuple[Path, ...]] = {}
_DIGESTS: dict[tuple[Path, ...], str] = {}


def key_on_sources(module_file: str, *callee_modules: str) -> None:
    """Key the caches of the kernels defined in ``module_file`` on its contents and on
    those of the modules (dotted names in ``ff3d``, or files) whose compiled functions
    they call. Call it at the top of the module, before its kernels are defined."""
    here = Path(module_file).resolve()
    files = [here]
    for m in callee_modules:
        p = (
            Path(m)
            if m.endswith(".py")
            else here.parent.joinpath(*m.split(".")[1:]).with_suffix(".py")
        )
        files.append(p.resolve())
    _SOURCES[str(here)] = tuple(files)
    if _SourcesLocator not in caching.CacheImpl._locator_classes:
        caching.CacheImpl._locator_classes.insert(0, _SourcesLocator)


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


class _SourcesLocator(caching._CacheLocator):
    """numba's own locator for the folder, with the source stamp replaced by the digest
    of the registered files."""

    def __init__(self, inner: Any, files: tuple[Path, ...]) -> None:
        self._inner = inner
        self._files = files

    def ensure_cache_path(self) -> None:
        self._inner.ensure_cache_path()

    def get_cache_path(self) -> str:
        return str(self._inner.get_cache_path())

    def get_source_stamp(self) -> str:
        return sources_digest(self._files)

    def get_disambiguator(self) -> str:
        return str(self._inner.get_disambiguator())

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> _SourcesLocator | None:
        files = _SOURCES.get(os.path.realpath(py_file))
        if files is None:
            return None
        bases: list[Any] = list(caching.CacheImpl._locator_classes)
        for base in bases:
            if base is cls:
                continue
            inner = base.from_function(py_func, py_file)
            if inner is not None:
                return cls(inner, files)
        return None


__all__ = ["key_on_sources", "sources_digest"]
