"""Driving the app as a browser does: a gizmo drag delivered as the transform-controls
messages a browser sends, through viser's own handlers (used by the drag measurements
and by the app's tests).

The messages go through viser-internal handlers (``SceneApi._handle_transform_
controls_*``); ``viser<1.2`` is pinned in pyproject.
"""

from __future__ import annotations

import asyncio
from typing import Any

import numpy as np
import viser
from viser import _messages
from viser.infra import ClientId

#: the client id the injected gizmo messages carry (the handlers do not look it up)
CLIENT = ClientId(0)


def send_gizmo(
    server: viser.ViserServer,
    handle: viser.TransformControlsHandle,
    phase: str,
    position: Any = None,
    wxyz: Any = None,
) -> None:
    """Deliver one transform-controls message (``start``, ``update`` or ``end``) for
    ``handle`` into viser's handler on its event loop, as a browser's drag does; the
    handle's pose is updated and its callbacks dispatched by viser itself."""
    api = server.scene
    name = handle.name
    if phase == "start":
        coro = api._handle_transform_controls_drag_start(
            CLIENT, _messages.TransformControlsDragStartMessage(name=name)
        )
    elif phase == "update":
        q = np.asarray(handle.wxyz if wxyz is None else wxyz, dtype=np.float64)
        p = np.asarray(handle.position if position is None else position, dtype=np.float64)
        coro = api._handle_transform_controls_updates(
            CLIENT,
            _messages.TransformControlsUpdateMessage(
                name=name,
                wxyz=(float(q[0]), float(q[1]), float(q[2]), float(q[3])),
                position=(float(p[0]), float(p[1]), float(p[2])),
            ),
        )
    elif phase == "end":
        coro = api._handle_transform_controls_drag_end(
            CLIENT, _messages.TransformControlsDragEndMessage(name=name)
        )
    else:
        raise ValueError(f"phase must be start, update or end, not {phase!r}")
    asyncio.run_coroutine_threadsafe(coro, server.get_event_loop()).result(timeout=10)  # type: ignore[arg-type]
