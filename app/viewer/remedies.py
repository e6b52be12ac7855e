"""The Parameters tab's "Find a safe plan": the scene on screen planned and checked
exactly, and where it collides (or breaks a joint's limit or speed, or stops short), the
remedies tried in turn (:func:`ff3d.pipeline.remedies.plan_with_remedies`, as
``ff3d plan`` and ``POST /plan`` do). The first safe one is offered as an edit of the
scene (one undo step takes it back); none is a message that says what was tried."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ff3d.scene import Scene

#: The work line while the search runs.
LABEL = "Looking for a safe plan: the remedies in turn, each planned and checked exactly"


@dataclass(frozen=True)
class Found:
    """What the search found: ``scene`` the remedy's scene to apply (None: nothing to
    apply), ``remedy`` its name, ``message`` what to tell the user, ``error`` whether
    that is a failure."""

    scene: Scene | None
    remedy: str | None
    message: str
    error: bool = False


def _changes(record: dict[str, Any]) -> str:
    changes = record.get("changes") or {}
    return ", ".join(f"{k} = {_short(v)}" for k, v in changes.items()) or "no parameter"


def _short(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_short(x) for x in v) + "]"
    return str(v)


def search(scene: Scene) -> Found:
    """The remedies on ``scene`` (blocking: seconds, one plan and check per remedy)."""
    from ff3d.pipeline.remedies import REMEDIES_KEY, plan_with_remedies

    traj = plan_with_remedies(scene)
    record = traj.extra[REMEDIES_KEY]
    if not record["needed"]:
        return Found(None, None, "The plan is safe and complete as it is: no remedy needed.")
    tried = [a["remedy"] for a in record["tried"][1:]]
    if record["chosen"] is None:
        return Found(
            None, None,
            f"No remedy gave a collision-free, complete plan (tried {len(tried)}: "
            f"{', '.join(tried) or 'none'}). Move the base, the tool or the path, or "
            "protect more links.",
            error=True,
        )  # fmt: skip
    name = str(record["chosen"])
    return Found(
        traj.scene, name,
        f"Remedy {name!r} gives a plan the exact check finds collision-free "
        f"({_changes(record)}), after {len(tried)} tried; applied (Undo takes it back).",
    )  # fmt: skip


__all__ = ["LABEL", "Found", "search"]
