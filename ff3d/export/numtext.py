"""Numbers written as text in bulk: the ROS 2 goal's 1.8 million numbers of a long plan in
a few tens of milliseconds, where Python's ``%`` formatting takes most of a second.

A number is written positionally to a fixed number of decimals, its trailing zeros
dropped (one kept: ``0.0``, ``1.5``, ``-0.318901454``), never in exponent form (a YAML 1.1
reader such as PyYAML, the one ``ros2 action send_goal`` uses, takes ``1e-05`` for a
string). The digits are computed for every number at once with integer arithmetic into
a byte matrix whose unused places are 0 bytes; :func:`rows_text` lays such fields
between constant text, one row per sample, and drops the 0 bytes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ff3d.errors import ExportError

Bytes = NDArray[np.uint8]
_ZERO, _DOT, _MINUS = ord("0"), ord("."), ord("-")
#: The largest magnitude written (the integer arithmetic's range at 9 decimals).
MAX_ABS = 1e9


def _lut(strip: bool, keep_first: bool = False) -> Bytes:
    """(1000, 3) the three digits of 0..999; ``strip``: trailing zeros as 0 bytes (the
    first digit kept when ``keep_first``: ``000`` -> ``0``)."""
    out = np.array([list(f"{i:03d}".encode()) for i in range(1000)], dtype=np.uint8)
    if strip:
        for i, row in enumerate(out):
            text = f"{i:03d}".rstrip("0") or ("0" if keep_first else "")
            row[len(text) :] = 0
    return out


#: The three places of 0..999 as they are (rows 0..999), with their trailing zeros
#: dropped (1000..1999), and with those dropped but the first (2000..2999).
_GROUPS = np.concatenate([_lut(False), _lut(True), _lut(True, keep_first=True)])


def _groups(a: NDArray[np.uint32], n: int) -> list[NDArray[np.uint32]]:
    """``a``'s last ``3 n`` places as ``n`` numbers 0..999, most significant first (a
    division by a constant is fast; ``%`` is not)."""
    out, r = [], a
    for _ in range(n):
        q = r // np.uint32(1000)
        out.append(r - q * np.uint32(1000))
        r = q
    return out[::-1]


def _digits(a: NDArray[np.uint32], width: int) -> Bytes:
    """(..., width) the last ``width`` decimal places of ``a``, most significant first,
    leading zeros included."""
    gs = _groups(a, -(-width // 3))
    return np.concatenate([np.take(_GROUPS, g, axis=0) for g in gs], axis=-1)[..., -width:]


def _fraction(a: NDArray[np.uint32]) -> Bytes:
    """(..., 9) the nine places of ``a`` < 10**9 after a decimal point, the trailing zeros
    as 0 bytes (one kept: ``0``): each group of three from the table of its kind (as it
    is, before a nonzero group; stripped, the last nonzero one; zeros after it)."""
    g1, g2, g3 = _groups(a, 3)
    z3 = g3 == 0
    rows = (
        g1 + np.uint32(2000) * (z3 & (g2 == 0)),
        g2 + np.uint32(1000) * z3,
        g3 + np.uint32(1000),
    )
    return np.concatenate([np.take(_GROUPS, r, axis=0) for r in rows], axis=-1)


def _places(a: NDArray[np.uint32], width: int) -> NDArray[np.int8]:
    """How many of ``width`` places ``a``'s digits take (at least 1: ``0``)."""
    n = np.ones(a.shape, dtype=np.int8)
    for k in range(1, width):
        n += a >= 10**k
    return n


def _record(parts: list[Bytes], after: str) -> Bytes:
    """(..., W) the parts side by side, then ``after``, then 0 bytes to a multiple of 8
    (:func:`rows_text` moves 8 bytes at a time; the 0 bytes are dropped)."""
    shape = parts[0].shape[:-1]
    tail = np.frombuffer(after.encode(), dtype=np.uint8)
    used = sum(p.shape[-1] for p in parts) + len(tail)
    out = np.zeros((*shape, -(-used // 8) * 8), dtype=np.uint8)
    at = 0
    for p in parts:
        out[..., at : at + p.shape[-1]] = p
        at += p.shape[-1]
    out[..., at : at + len(tail)] = tail
    return out


def _integer_places(a: NDArray[np.uint32]) -> Bytes:
    width = len(str(int(a.max()))) if a.size else 1
    out = _digits(a, width)
    out[np.arange(width) < (width - _places(a, width))[..., None]] = 0
    return out


def integer_field(n: NDArray[np.integer], after: str = "") -> Bytes:
    """(..., W) the text of integers 0 <= n < 2**32 (``0``, ``200000001``), then
    ``after``; 0 bytes where a place is unused."""
    a = np.asarray(n)
    if a.size and (a.min() < 0 or a.max() >= 2**32):
        raise ValueError("integer_field writes integers 0 <= n < 2**32")
    return _record([_integer_places(a.astype(np.uint32))], after)


def decimal_field(x: NDArray[np.floating], decimals: int = 9, after: str = "") -> Bytes:
    """(..., W) the text of floats to ``decimals`` (1..9) places (rounded half to even at
    the last place), trailing zeros dropped, a minus sign where the rounded value is
    below 0, then ``after``; 0 bytes where a place is unused.

    Raises:
        ExportError: a value that is not finite or whose magnitude is ``MAX_ABS`` or more.
    """
    v = np.asarray(x, dtype=np.float64)
    if v.size and not (np.all(np.isfinite(v)) and np.abs(v).max() < MAX_ABS):
        bad = v.ravel()[np.argmax(~np.isfinite(v.ravel()) | (np.abs(v.ravel()) >= MAX_ABS))]
        raise ExportError(
            f"cannot write {float(bad)!r} as a number of the program (a value must be finite and below {MAX_ABS:g} in magnitude)"
        )
    if not 1 <= decimals <= 9:
        raise ValueError(f"decimals must be 1..9, got {decimals}")
    n = np.rint(v * 10**decimals).astype(np.int64)
    a = np.abs(n)
    whole = (a // 10**decimals).astype(np.uint32)
    frac = (a - whole.astype(np.int64) * 10**decimals).astype(np.uint32)
    places = _fraction(frac * np.uint32(10 ** (9 - decimals)))[..., :decimals]
    sign = np.where(n < 0, _MINUS, 0).astype(np.uint8)[..., None]
    dot = np.full((*v.shape, 1), _DOT, dtype=np.uint8)
    return _record([sign, _integer_places(whole), dot, places], after)


def vector_field(x: NDArray[np.floating], decimals: int = 9) -> Bytes:
    """(S, W) the text ``a, b, c]`` of each row of ``x`` (S, n) (after a ``[`` part)."""
    v = np.asarray(x, dtype=np.float64)
    f = decimal_field(v, decimals, after=", ")
    last = f[:, -1]
    comma = int(np.flatnonzero(f[0, -1] == ord(","))[0])  # the same place in every record
    last[:, comma : comma + 2] = np.frombuffer(b"]\0", dtype=np.uint8)
    return f.reshape(len(v), -1)


def rows_text(
    parts: Sequence[str | Bytes], rows: int, *, head: bytes = b"", tail: bytes = b""
) -> bytes:
    """``head``, the text of ``rows`` rows, ``tail``: each row the ``parts`` in order, a
    string (the same in every row) or an (rows, W) field of :func:`decimal_field`,
    :func:`integer_field` or :func:`vector_field`; the fields' 0 bytes dropped. Fields
    whose width is a multiple of 8 are moved 8 bytes at a time; the text is copied once."""
    cols = []
    for p in parts:
        if isinstance(p, str):
            b = p.encode()
            b += bytes(-len(b) % 8)
            cols.append(np.broadcast_to(np.frombuffer(b, dtype=np.uint64), (rows, len(b) // 8)))
        else:
            if p.ndim != 2 or p.shape[0] != rows:
                raise ValueError(f"a field of shape {p.shape} in rows of {rows}")
            if p.shape[1] % 8:
                p = np.concatenate([p, np.zeros((rows, -p.shape[1] % 8), dtype=np.uint8)], axis=1)
            cols.append(np.ascontiguousarray(p).view(np.uint64))
    table = np.concatenate(cols, axis=1).view(np.uint8).ravel()
    return b"".join([head, table[table != 0].data, tail])


__all__ = ["MAX_ABS", "decimal_field", "integer_field", "rows_text", "vector_field"]
