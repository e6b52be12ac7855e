"""What the property tests share: hypothesis settings (derandomized: the same examples
every run, no example database), any JSON value, and the paths into a document that a
test replaces, deletes or makes extreme."""

from __future__ import annotations

from typing import Any

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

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
