"""What the property tests share: hypothesis settings (derandomized: the same examples
every run, no example database), any JSON value, the paths into a document that a test
replaces, deletes or makes extreme, and scene *text* with something nasty in it (the
YAML or JSON a user or a client writes: wrong types, NaN, huge numbers, deep nesting,
unknown and duplicate keys, huge strings, alias bombs, tabs, binary junk)."""

from __future__ import annotations

import json
import re
from typing import Any

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

#: A small scene (a ceiling, a duct, 0.2 m of path), quick to prepare.
SMALL_SCENE: dict[str, Any] = {
    "name": "fuzz",
    "robot": {"base": {"xyz": [0.0, 0.0, 2.0]}, "home": [0.0, 0.0, 1.5708, 0.0, -1.5708, 0.0]},
    "stream": {"length_m": 0.3},
    "planner": {"speed_mps": 0.03, "dt_s": 0.1},
    "obstacles": [
        {"name": "ceiling", "box": {"size": [3.0, 3.0, 0.2]}, "pose": {"xyz": [0.3, 0.0, 3.07]},
         "work_surface": True},
        {"name": "duct", "cylinder": {"radius": 0.12, "length": 3.0},
         "pose": {"xyz": [0.3, -0.45, 2.8], "rpy": [0.0, 1.5708, 0.0]}},
        {"name": "ball", "sphere": {"radius": 0.1}, "pose": {"xyz": [0.8, 0.6, 2.5]}},
    ],
    "path": {"surface": "ceiling", "waypoints": [[0.25, -0.1, 2.97], [0.25, 0.1, 2.97]]},
}  # fmt: skip

SETTINGS = settings(
    derandomize=True, database=None, deadline=None, suppress_health_check=list(HealthCheck)
)

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**15), 10**15), st.floats(), st.text(max_size=10)
)
#: Anything a JSON document can hold (NaN and infinities included, as Python's json
#: writes them).
json_values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)


def paths(doc: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path into ``doc`` (keys and indices), the empty one first."""
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += paths(v, (*prefix, i))
    return out


def at(doc: Any, path: tuple[Any, ...]) -> Any:
    """The value at ``path`` in ``doc``."""
    for k in path:
        doc = doc[k]
    return doc


def replace_or_delete(doc: Any, path: tuple[Any, ...], value: Any, delete: bool) -> None:
    """Put ``value`` at ``path`` in ``doc`` (in place), or delete that key if ``delete``
    and it is a mapping's."""
    parent = at(doc, path[:-1])
    if delete and isinstance(parent, dict):
        del parent[path[-1]]
    else:
        parent[path[-1]] = value


# ---------------------------------------------------------------------------------------
# scene text with something nasty in it


class Raw:
    """A value written as given: its YAML text and its JSON text (None: it has none)."""

    def __init__(self, yaml_text: str, json_text: str | None = None):
        self.yaml, self.json = yaml_text, json_text


class Pairs(list):  # type: ignore[type-arg]
    """A mapping written as its ``(key, value)`` pairs, so a key can come twice."""


def _bomb(levels: int) -> Raw:
    """A list whose aliases expand to ``9**levels`` values ("billion laughs")."""
    parts = ["&l0 [x, x, x, x, x, x, x, x, x]"]
    parts += [f"&l{i} [{', '.join([f'*l{i - 1}'] * 9)}]" for i in range(1, levels)]
    return Raw(f"[{', '.join(parts)}]")


def _nested(depth: int, mapping: bool) -> Raw:
    inner = "{a: " * depth + "1" + "}" * depth if mapping else "[" * depth + "]" * depth
    text = '{"a": ' * depth + "1" + "}" * depth if mapping else inner
    return Raw(inner, text)


#: The nasty values: what YAML and JSON can say that a scene must refuse by name.
POISON: list[Raw] = [
    Raw(".nan", "NaN"), Raw(".inf", "Infinity"), Raw("-.inf", "-Infinity"),
    Raw("1e308", "1e308"), Raw("1.0e+309", "1.0e+309"), Raw("1e400", "1e400"), Raw("-1e-400", "-1e-400"),
    Raw("9" * 400, "9" * 400), Raw("-" + "9" * 400, "-" + "9" * 400), Raw("9" * 5000, "9" * 5000),
    Raw("0x1F"), Raw("0o17"), Raw("1_000"), Raw("~", "null"), Raw("''", '""'), Raw("yes"), Raw("on"),
    Raw("!!binary aGk="), Raw("2020-01-01"), Raw("!!set {a, b}"), Raw("!!python/object:os.system x"),
    Raw("!!float abc"), Raw("!!int 1.5"), Raw("*nowhere"), Raw("&a [*a]"), Raw("{? [1, 2] : 3}"),
    _nested(5, False), _nested(63, False), _nested(65, False), _nested(1000, False),
    _nested(65, True), _nested(1000, True), _bomb(3), _bomb(6), _bomb(9),
    Raw('"' + "x" * 2**20 + '"', '"' + "x" * 2**20 + '"'),
]  # fmt: skip


def emit(v: Any, flavour: str) -> str:
    """``v`` as flow-style YAML (``flavour="yaml"``) or as JSON text; a :class:`Raw` as
    its text, :class:`Pairs` with every pair (a key twice stays twice)."""
    if isinstance(v, Raw):
        text = v.yaml if flavour == "yaml" else v.json
        assert text is not None
        return text
    if isinstance(v, Pairs):
        return "{" + ", ".join(f"{emit(k, flavour)}: {emit(x, flavour)}" for k, x in v) + "}"
    if isinstance(v, dict):
        return emit(Pairs(v.items()), flavour)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(emit(x, flavour) for x in v) + "]"
    if (
        isinstance(v, float)
        and flavour == "yaml"
        and (v != v or v in (float("inf"), -float("inf")))
    ):
        return ".nan" if v != v else (".inf" if v > 0 else "-.inf")
    return json.dumps(v, ensure_ascii=False)


def _mutated_doc(data: st.DataObject, base: dict[str, Any], flavour: str) -> Any:
    """A copy of ``base`` with one nasty change: a value replaced by poison or by any
    JSON value, a key given twice, an unknown key, a part deleted."""
    import copy

    doc: Any = copy.deepcopy(base)
    path = data.draw(st.sampled_from(paths(doc)[1:]), label="path")
    how = data.draw(st.sampled_from(["poison", "value", "twice", "unknown", "delete"]), label="how")
    poison = [p for p in POISON if flavour == "yaml" or p.json is not None]
    if how == "poison":
        replace_or_delete(doc, path, data.draw(st.sampled_from(poison), label="poison"), False)
    elif how == "value":
        replace_or_delete(doc, path, data.draw(json_values, label="value"), False)
    elif how == "delete":
        replace_or_delete(doc, path, None, True)
    else:
        parent_path = path[:-1] if not isinstance(at(doc, path), dict) else path
        parent = at(doc, parent_path)
        if not isinstance(parent, dict) or not parent:
            return doc
        pairs = Pairs(parent.items())
        key = next(iter(parent)) if how == "twice" else data.draw(st.text(max_size=8), label="key")
        pairs.append((key, data.draw(st.sampled_from([*poison, 1.0, "x"]), label="with")))
        if parent_path:
            at(doc, parent_path[:-1])[parent_path[-1]] = pairs
        else:
            doc = pairs
    return doc


def _block_text_mutation(data: st.DataObject, text: str) -> str:
    """The block-style text with a tab in an indentation, a line twice, or cut short."""
    lines = text.splitlines(keepends=True)
    i = data.draw(st.integers(0, len(lines) - 1), label="line")
    how = data.draw(st.sampled_from(["tab", "twice", "cut"]), label="text")
    if how == "tab":
        lines[i] = "\t" + lines[i].lstrip(" ") if lines[i].startswith(" ") else "\t" + lines[i]
    elif how == "twice":
        lines.insert(i, lines[i])
    else:
        return text[: data.draw(st.integers(0, len(text)), label="cut")]
    return "".join(lines)


def scene_text(data: st.DataObject, base: dict[str, Any], flavour: str = "yaml") -> bytes:
    """Scene text (UTF-8 bytes) of ``base`` with something nasty in it: one change of
    :func:`_mutated_doc` written in flow style, or (YAML) the block-style text with a tab,
    a line twice or cut short; sometimes with a few bytes of binary junk inserted."""
    import yaml

    if flavour == "yaml" and data.draw(st.booleans(), label="block"):
        text = _block_text_mutation(data, yaml.safe_dump(base, sort_keys=False))
    else:
        text = emit(_mutated_doc(data, base, flavour), flavour)
    out = text.encode()
    if data.draw(st.integers(0, 9), label="junk?") == 0:
        at_ = data.draw(st.integers(0, len(out)), label="junk at")
        out = out[:at_] + data.draw(st.binary(min_size=1, max_size=8), label="junk") + out[at_:]
    return out


#: Where an error says its place: a line and a column, or a field path in the text.
WHERE = re.compile(r"line \d+, column \d+|byte \d+")
#: The refusals of a whole document, which have no one field or line.
WHOLE = ("expected a mapping, got", "the scene text is", "the file is")


def says_where(field: str, message: str) -> bool:
    """Whether an error names its field, or its line and column (YAML syntax)."""
    return bool(field) or bool(WHERE.search(message)) or message.startswith(WHOLE)
