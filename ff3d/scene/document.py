"""A scene document read field by field (:class:`Doc`): every value checked for its type,
range and unit as it is read, every key accounted for, and every error naming the field's
full path (``obstacles[2].box.size[1]``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ff3d.errors import SceneError, shown
from ff3d.geometry import transforms as tf
from ff3d.geometry.transforms import FloatArray
from ff3d.scene.model import (
    FORMAT,
)
from ff3d.scene.params import PARAMS, Param, to_float

#: The first scene format: the same document with unit-less key names.
FORMAT_V1 = "ff3d-scene/1"
#: ``ff3d-scene/1`` key -> its name since ``ff3d-scene/2``.
V1_RENAMED = {p.v1_key: p.key for p in PARAMS if p.v1_key} | {"spacing": "spacing_m"}
#: The longest name, file name or choice a document's string field takes (characters).
MAX_STRING = 4096


class Doc:
    """A mapping being validated, with the dotted path used in errors."""

    def __init__(self, data: Any, where: str, source: str | None):
        self.where = where
        self.source = source
        if not isinstance(data, Mapping):
            self.fail("", f"expected a mapping, got {type(data).__name__}")
        self.data: Mapping[str, Any] = data
        self.used: set[str] = set()

    def path(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def fail(self, key: str, msg: str) -> None:
        raise SceneError(self.path(key) if key else self.where, msg, self.source)

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = ...) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                self.fail(key, "required field is missing")
            return default
        return self.data[key]

    def sub(self, key: str, required: bool = False) -> Doc:
        v = self.raw(key, ... if required else {})
        if v is None:
            v = {}
        return Doc(v, self.path(key), self.source)

    def number(
        self,
        key: str,
        default: Any = ...,
        *,
        lo: float | None = None,
        hi: float | None = None,
        lo_open: bool = False,
        integer: bool = False,
    ) -> float:
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(key, f"expected a number, got {shown(v)}")
        x = to_float(v)
        if not math.isfinite(x):
            self.fail(key, f"must be finite, got {shown(v)}")
        if integer and x != int(x):
            self.fail(key, f"expected an integer, got {shown(v)}")
        if lo is not None and (x <= lo if lo_open else x < lo):
            self.fail(key, f"must be {'>' if lo_open else '>='} {lo:g}, got {x:g}")
        if hi is not None and x > hi:
            self.fail(key, f"must be <= {hi:g}, got {x:g}")
        return x

    def boolean(self, key: str, default: bool) -> bool:
        v = self.raw(key, default)
        if not isinstance(v, bool):
            self.fail(key, f"expected true or false, got {shown(v)}")
        return bool(v)

    def string(self, key: str, default: Any = ..., choices: Sequence[str] | None = None) -> str:
        v = self.raw(key, default)
        if not isinstance(v, str) or not v:
            self.fail(key, f"expected a non-empty string, got {shown(v)}")
        if len(v) > MAX_STRING:
            self.fail(key, f"at most {MAX_STRING} characters, got {len(v):,}")
        if choices is not None and v not in choices:
            self.fail(key, f"must be one of {', '.join(choices)}; got {shown(v)}")
        return str(v)

    def vector(
        self, key: str, n: int, default: Any = ..., *, positive: bool = False, unit: bool = False
    ) -> tuple[float, ...]:
        v = self.raw(key, default)
        return read_vector(v, n, self.path(key), self.source, positive=positive, unit=unit)

    def param(self, p: Param) -> Any:
        """A tunable parameter's value, checked by its row of the table."""
        return p.check(
            self.raw(p.key, ... if p.required else p.default), self.path(p.key), self.source
        )

    def params(self, rows: tuple[Param, ...]) -> dict[str, Any]:
        return {p.key: self.param(p) for p in rows}

    def done(self) -> None:
        extra = sorted(set(self.data) - self.used, key=str)
        if extra:
            key = extra[0]
            new = V1_RENAMED.get(key) if isinstance(key, str) else None
            if new in self.used:
                self.fail(
                    key,
                    f"unknown field: it is {new!r} since {FORMAT} (a file that says "
                    f"format: {FORMAT_V1} is read with the old names)",
                )
            named = key if isinstance(key, str) and key.strip() else shown(key)  # '', 1, None
            self.fail(
                named, f"unknown field (allowed here: {', '.join(sorted(self.used)) or 'none'})"
            )


def read_vector(
    v: Any, n: int, where: str, source: str | None, *, positive: bool = False, unit: bool = False
) -> tuple[float, ...]:
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise SceneError(where, f"expected a list of {n} numbers, got {shown(v)}", source)
    out = []
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(to_float(x)):
            raise SceneError(f"{where}[{i}]", f"expected a finite number, got {shown(x)}", source)
        if positive and float(x) <= 0:
            raise SceneError(f"{where}[{i}]", f"must be > 0, got {shown(x)}", source)
        out.append(float(x))
    if unit:
        norm = math.sqrt(sum(x * x for x in out))
        if norm < 1e-9:
            raise SceneError(where, "must be a non-zero direction", source)
        out = [x / norm for x in out]
    return tuple(out)


def read_pose(d: Doc, key: str) -> FloatArray:
    if not d.has(key):
        d.used.add(key)
        return np.eye(4)
    p = d.sub(key)
    xyz = p.vector("xyz", 3, (0.0, 0.0, 0.0))
    if p.has("wxyz") and p.has("rpy"):
        p.fail("rpy", "give either rpy or wxyz, not both")
    if p.has("wxyz"):
        q = p.vector("wxyz", 4)
        if abs(math.sqrt(sum(x * x for x in q)) - 1.0) > 1e-3:
            p.fail("wxyz", f"quaternion must have unit norm, got {q}")
        R = tf.matrix_from_quat(q)
    else:
        R = tf.matrix_from_rpy(p.vector("rpy", 3, (0.0, 0.0, 0.0)))
    p.done()
    return tf.make_pose(R, xyz)


__all__ = ["FORMAT_V1", "MAX_STRING", "V1_RENAMED", "Doc", "read_pose", "read_vector"]
