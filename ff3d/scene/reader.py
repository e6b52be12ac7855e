"""Scene text (YAML or JSON) into a document, within caps, every refusal a
:class:`~ff3d.errors.SceneError` that says where (a line and column for the syntax).

YAML is read by libyaml when PyYAML has it (about 60 times faster than the pure-Python
reader: a 10 MB string in 0.4 s, not 24 s), safe tags only. Before anything is built, a
pass over the parser's events refuses a document that nests deeper than
:data:`MAX_DEPTH` (the pure-Python reader recursed into a ``RecursionError``) or whose
aliases expand past :data:`MAX_EXPANDED_VALUES` values (a "billion laughs" document is
small as text and as built, since an alias shares its anchor's value, but any walk over
it, an error message's ``repr`` included, visits each copy). A key given twice in one
mapping is refused (YAML keeps the last one silently); a number in exponent form without
a dot or a sign (``1e-3``) is a number, as in YAML 1.2 and JSON, not the string YAML 1.1
makes of it; a value its tag's constructor refuses (``!!int 1.5``, an integer of more
than :data:`MAX_DIGITS` digits) is refused at its line and column. JSON: the same depth
cap, a key twice refused. A number too large for float64 (``1e400``, ``10**400``) is
read, and refused by the field that holds it as not finite.
"""

from __future__ import annotations

import json
import re
from typing import Any

import yaml

from ff3d.errors import SceneError, shown

#: The largest scene text read, in bytes (a scene that carries its robot's meshes inline,
#: as the app saves an uploaded robot, is up to about 90 MB of base64).
MAX_TEXT_BYTES = 128 * 2**20
#: How deeply a scene document may nest (a real one nests about 6 levels).
MAX_DEPTH = 64
#: How many values (scalars and collections) a YAML document may hold once its aliases
#: are expanded.
MAX_EXPANDED_VALUES = 1_000_000

#: The most digits an integer may have (Python converts no more from text).
MAX_DIGITS = 4300

_Parser: type[Any] = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _Loader(_Parser):  # type: ignore[misc,valid-type]
    """The safe loader: a key given twice in one mapping refused, a value its tag's
    constructor refuses refused at its mark."""

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=deep)
            try:
                dup = key in seen
            except TypeError:  # an unhashable key: the constructor below says so
                break
            if dup:
                raise yaml.constructor.ConstructorError(
                    None, None, f"the key {shown(key)} is given twice in this mapping",
                    key_node.start_mark,
                )  # fmt: skip
            seen.add(key)
        return super().construct_mapping(node, deep=deep)

    def construct_object(self, node: Any, deep: bool = False) -> Any:
        try:
            return super().construct_object(node, deep=deep)
        except (ValueError, TypeError, OverflowError) as e:  # a tag's constructor refused
            tag = str(node.tag).replace("tag:yaml.org,2002:", "!!")
            raise yaml.constructor.ConstructorError(
                None, None, f"{tag} {shown(node.value)}: {e}", node.start_mark
            ) from None

    def construct_yaml_int(self, node: Any) -> Any:
        if len(node.value) > MAX_DIGITS:  # Python's int() refuses them without a mark
            what = f"an integer of {len(node.value):,} digits; at most {MAX_DIGITS} digits are read"
            raise yaml.constructor.ConstructorError(None, None, what, node.start_mark)
        return super().construct_yaml_int(node)


_Loader.add_constructor("tag:yaml.org,2002:int", _Loader.construct_yaml_int)


# YAML 1.1 (PyYAML's) takes ``1e-3`` and ``1.0e308`` for strings (its floats need a dot
# and a signed exponent); YAML 1.2 and JSON take them for numbers, and so do we.
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _where(mark: Any) -> str:
    return f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""


def _yaml_error(e: yaml.YAMLError, source: str | None) -> SceneError:
    """A YAML error as ``not valid YAML: line L, column C: what``."""
    if isinstance(e, yaml.MarkedYAMLError):
        what = "; ".join(x for x in (e.context, e.problem) if x) or "invalid"
        mark = e.problem_mark or e.context_mark
        return SceneError("", f"not valid YAML: {_where(mark)}: {what}", source)
    return SceneError("", f"not valid YAML: {e}", source)


def _check_events(text: str, source: str | None) -> None:
    """One pass over the parser's events: the nesting depth and the values the aliases
    expand to, refused over their caps at the event that passes them."""
    sizes: dict[str, int] = {}  # anchor -> values it holds, expanded
    stack: list[list[Any]] = [[None, 0]]  # open collections: [anchor, values so far]
    loader = _Parser(text)
    try:
        while (event := loader.get_event()) is not None:
            if isinstance(event, yaml.CollectionStartEvent):
                if len(stack) > MAX_DEPTH:
                    raise SceneError(
                        "", f"{_where(event.start_mark)}: the document nests deeper than "
                        f"{MAX_DEPTH} levels", source,
                    )  # fmt: skip
                stack.append([event.anchor, 1])
            elif isinstance(event, yaml.CollectionEndEvent):
                anchor, n = stack.pop()
                if anchor is not None:
                    sizes[anchor] = n
                stack[-1][1] += n
            elif isinstance(event, (yaml.ScalarEvent, yaml.AliasEvent)):
                n = sizes.get(event.anchor or "", 1) if isinstance(event, yaml.AliasEvent) else 1
                if isinstance(event, yaml.ScalarEvent) and event.anchor is not None:
                    sizes[event.anchor] = 1
                stack[-1][1] += n
                if sum(s[1] for s in stack) > MAX_EXPANDED_VALUES:
                    raise SceneError(
                        "", f"{_where(event.start_mark)}: the aliases expand to more than "
                        f"{MAX_EXPANDED_VALUES:,} values (a \"billion laughs\" document?)",
                        source,
                    )  # fmt: skip
    finally:
        loader.dispose()


def _size_check(text: str, source: str | None) -> None:
    if len(text) > MAX_TEXT_BYTES:  # characters: at least as many bytes
        raise SceneError(
            "", f"the scene text is {len(text):,} characters; at most {MAX_TEXT_BYTES:,} are "
            "read (meshes belong in their own files)", source,
        )  # fmt: skip


def read_yaml(text: str, source: str | None = None) -> Any:
    """The document of YAML (or JSON, which YAML reads) scene text.

    Raises:
        SceneError: too large, too deep, an alias bomb, a key twice, a syntax error (by
            line and column), a number YAML cannot build.
    """
    _size_check(text, source)
    try:
        _check_events(text, source)
        return yaml.load(text, Loader=_Loader)
    except SceneError:
        raise
    except yaml.reader.ReaderError as e:  # a character YAML does not take
        line = text.count("\n", 0, e.position) + 1
        column = e.position - (text.rfind("\n", 0, e.position) + 1) + 1
        raise SceneError(
            "", f"not valid YAML: line {line}, column {column}: the character "
            f"{chr(e.character)!r} is not allowed", source,
        ) from None  # fmt: skip
    except yaml.YAMLError as e:
        raise _yaml_error(e, source) from None
    except ValueError as e:  # a value YAML's constructors refuse without a mark
        raise SceneError("", f"not valid YAML: {e}", source) from None


def json_pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """A JSON object from its pairs (``json.loads``'s ``object_pairs_hook``).

    Raises:
        ValueError: a key given twice."""
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise ValueError(f"the key {shown(k)} is given twice in one object")
        out[k] = v
    return out


def read_json(text: str, source: str | None = None) -> Any:
    """The document of JSON scene text.

    Raises:
        SceneError: too large, too deep, a key twice, an integer of too many digits, a
            syntax error; each by line and column.
    """
    _size_check(text, source)
    try:
        doc = json.loads(text, object_pairs_hook=json_pairs)
    except json.JSONDecodeError as e:
        raise SceneError(
            "", f"not valid JSON: line {e.lineno}, column {e.colno}: {e.msg}", source
        ) from None
    except RecursionError:
        doc = _NESTS
    except ValueError as e:  # a key twice; an integer of too many digits
        raise _json_refusal(text, json_value_error(e), source) from None
    if doc is _NESTS or nesting_depth(doc) > MAX_DEPTH:
        raise _json_refusal(text, f"the document nests deeper than {MAX_DEPTH} levels", source)
    return doc


def _json_refusal(text: str, what: str, source: str | None) -> SceneError:
    """The refusal ``what`` of :func:`json.loads` (which says no place) at its line and
    column; or, when the YAML reader meets another of these problems first in the same
    text, that one at its place."""
    i = json_problem_at(text, what)
    if i is not None:
        return SceneError("", f"not valid JSON: {_line_column(text, i)}{what}", source)
    try:
        read_yaml(text)
    except SceneError as e:
        if _PLACE.search(e.message) and any(y in e.message for y in (*_SAME.values(), "nests")):
            return SceneError("", e.message.replace("not valid YAML", "not valid JSON"), source)
    return SceneError("", f"not valid JSON: {what}", source)


_NESTS = object()
_PLACE = re.compile(r"line (\d+), column (\d+)")
#: What the JSON and YAML readers say of the same problem.
_SAME = {"twice": "twice", "digits": "digits"}
_TOKENS = re.compile(r'"(?:[^"\\]|\\.)*"|[\[{\]}]')


def _line_column(text: str, i: int) -> str:
    return f"line {text.count(chr(10), 0, i) + 1}, column {i - text.rfind(chr(10), 0, i)}: "


def json_problem_at(text: str, what: str, max_depth: int = MAX_DEPTH) -> int | None:
    """Where in the JSON ``text`` (a character index) the problem that
    :func:`json.loads` finds without saying where is: the bracket opening level
    ``max_depth + 1`` (``what`` says "nests deeper"), or the key given twice or the
    integer of too many digits as the YAML reader places it in the same text (JSON is
    YAML's flow style); None if not found."""
    if "nests deeper" in what:
        depth = 0
        for m in _TOKENS.finditer(text):
            depth += 1 if m.group() in "[{" else -1 if m.group() in "]}" else 0
            if depth > max_depth:
                return m.start()
        return None
    try:
        read_yaml(text)
    except SceneError as e:
        found = _PLACE.search(e.message)
        if found and any(j in what and y in e.message for j, y in _SAME.items()):
            line, column = int(found.group(1)), int(found.group(2))
            i = 0
            for _ in range(line - 1):
                i = text.index("\n", i) + 1
            return i + column - 1
    return None


def json_value_error(e: ValueError) -> str:
    """What a ValueError of :func:`json.loads` means, in our words."""
    if "integer string conversion" in str(e):
        return f"an integer of more than {MAX_DIGITS} digits"
    return str(e)


def nesting_depth(doc: Any, limit: int = MAX_DEPTH) -> int:
    """How deeply ``doc`` nests (a scalar 0, ``[]`` 1), counted up to ``limit + 1``;
    without recursion, and each shared list or mapping walked once."""
    deepest, stack, seen = 0, [(doc, 0)], set()
    while stack:
        v, d = stack.pop()
        if isinstance(v, (dict, list)):
            if id(v) in seen:
                continue
            seen.add(id(v))
            d += 1
            deepest = max(deepest, d)
            if d > limit:
                break
            stack.extend((x, d) for x in (v.values() if isinstance(v, dict) else v))
    return deepest


__all__ = [
    "MAX_DEPTH",
    "MAX_DIGITS",
    "MAX_EXPANDED_VALUES",
    "MAX_TEXT_BYTES",
    "json_pairs",
    "json_problem_at",
    "json_value_error",
    "nesting_depth",
    "read_json",
    "read_yaml",
]
