"""The one way the app's widgets and gizmos are wired to what they do.

Every control module builds its widgets and wires each one right there, as viser's
examples do (create the widget, attach its callback, return the handles), through one of
these calls of :class:`Wiring`:

- :meth:`~Wiring.on_change`: ``fn(value)`` when a user changes an input;
- :meth:`~Wiring.on_click`: ``fn(client)`` when a user clicks a button (or one of a
  button group);
- :meth:`~Wiring.on_upload`: ``fn(file)`` when a user uploads a file;
- :meth:`~Wiring.on_scene_click`: ``fn(origin, direction, client)`` for a click in the
  3D view (a ray from the camera);
- :meth:`~Wiring.on_drag`: ``fn(pose, serial)`` for each event of a gizmo drag, in order.

Each runs its action through :meth:`~Wiring.attempt`: an
:class:`~ff3d.errors.InputError` becomes a message in the panel (and a toast in the tab
that caused it), a bug a short note with its traceback in the server log
(:func:`ff3d.errors.report`); never a traceback in the page. Code that writes a widget's
value (the controls' ``sync``) does it under :meth:`~Wiring.quiet`: viser calls a
widget's callbacks for any assignment, and a quiet one is not a user's edit.

Threads: viser runs sync callbacks on its thread pool (or in the assigning thread, for a
value set from code). Gizmo events are taken in order on viser's event loop (an async
callback that only copies the pose) and applied in order on one thread: a drag is one
undo step and its last pose always wins, without blocking the event loop.
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import viser

from app.viewer import palette
from ff3d.errors import report

log = logging.getLogger(__name__)

Client = viser.ClientHandle | None
#: A gizmo's pose: (wxyz quaternion, position in m).
Pose = tuple[np.ndarray, np.ndarray]


def set_value(handle: Any, value: Any) -> None:
    """Assign a widget's value (viser's stubs declare ``value`` read-only; it is not)."""
    handle.value = value


def set_options(handle: viser.GuiDropdownHandle[str], options: tuple[str, ...]) -> None:
    """A dropdown's options, sent only when they changed."""
    if tuple(handle.options) != options:
        handle.options = options


class Messages:
    """The message line on top of the panel: what the last action did or why it could
    not."""

    def __init__(self, gui: viser.GuiApi):
        self.markdown = gui.add_markdown("Loading…")

    def notify(self, text: str, *, error: bool = False, client: Client = None) -> None:
        """Show ``text`` in the panel (and as a toast in the tab that caused it)."""
        colour = palette.hex_rgb(palette.ERROR)
        self.markdown.content = f"<span style='color:{colour}'>⚠ {text}</span>" if error else text
        if client is not None:
            with contextlib.suppress(Exception):  # the tab may have gone meanwhile
                client.add_notification(
                    "Cannot do that" if error else "ff3d", text,
                    color="red" if error else "blue", auto_close_seconds=8.0,
                )  # fmt: skip


class Wiring:
    """Attaches the controls' callbacks (see the module's docstring).

    Args:
        messages: where an action's failure is shown.
        redraw: draws the scene and syncs the widgets (called when a drag ends: the
            gizmo snaps to where the edit put the object).
    """

    def __init__(self, messages: Messages, redraw: Callable[[], None]):
        self.messages = messages
        self._redraw = redraw
        self._tls = threading.local()
        self._lock = threading.Lock()
        self._dragging: set[str] = set()
        self._drag_serial = 0
        self._in_order = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ff3d-gizmo")

    # -- running an action ---------------------------------------------------------------
    def attempt(self, what: str, client: Client, fn: Callable[[], Any]) -> Any:
        """``fn()``; a failure becomes a message (``what: why``), never a traceback."""
        try:
            return fn()
        except Exception as e:
            self.messages.notify(f"{what}: {report(e, log)}", error=True, client=client)
            return None

    @contextlib.contextmanager
    def quiet(self) -> Iterator[None]:
        """Write widget values from code without their callbacks taking it for an edit."""
        depth = getattr(self._tls, "quiet", 0)
        self._tls.quiet = depth + 1
        try:
            yield
        finally:
            self._tls.quiet = depth

    def _is_quiet(self) -> bool:
        return getattr(self._tls, "quiet", 0) > 0

    # -- widgets -------------------------------------------------------------------------
    def on_change(self, handle: Any, what: str, fn: Callable[[Any], object]) -> None:
        """``fn(value)`` when a user changes the input ``handle``."""

        def changed(event: viser.GuiEvent) -> None:
            if not self._is_quiet():
                self.attempt(what, event.client, lambda: fn(handle.value))

        handle.on_update(changed)

    def on_click(self, handle: Any, what: str, fn: Callable[[Client], object]) -> None:
        """``fn(client)`` when a user clicks the button (or a button of the group)."""

        def clicked(event: viser.GuiEvent) -> None:
            self.attempt(what, event.client, lambda: fn(event.client))

        handle.on_click(clicked)

    def on_upload(
        self,
        handle: viser.GuiUploadButtonHandle,
        what: str,
        fn: Callable[[viser.UploadedFile], object],
    ) -> None:
        """``fn(file)`` (its ``name`` and ``content``) when a user uploads a file."""

        def uploaded(event: viser.GuiEvent) -> None:
            file = handle.value
            self.attempt(f"{what} {file.name!r}", event.client, lambda: fn(file))

        handle.on_upload(uploaded)

    # -- the 3D view ---------------------------------------------------------------------
    def on_scene_click(
        self,
        scene: viser.SceneApi,
        fn: Callable[[np.ndarray, np.ndarray, Client], object],
        modifier: Any = None,
    ) -> None:
        """``fn(ray_origin, ray_direction, client)`` for a click in the 3D view (with the
        keys ``modifier`` held, e.g. ``"shift"``; None: a plain click)."""

        def clicked(event: viser.SceneClickEvent) -> None:
            if modifier is not None and event.modifier != modifier:
                return  # a plain click is not this one's
            o, d = np.asarray(event.ray_origin), np.asarray(event.ray_direction)
            self.attempt("Click in the view", event.client, lambda: fn(o, d, event.client))

        scene.on_click(modifier=modifier)(clicked)

    def on_drag(
        self,
        gizmo: viser.TransformControlsHandle,
        kind: str,
        what: str,
        fn: Callable[[Pose, int], object],
    ) -> None:
        """``fn(pose, serial)`` for every event of a drag of ``gizmo``, in order;
        ``serial`` numbers the drags (one drag is one undo step), ``kind`` is what
        :attr:`dragging` names while it lasts."""

        async def moved(event: viser.TransformControlsEvent) -> None:
            pose = (np.array(event.target.wxyz), np.array(event.target.position))
            with contextlib.suppress(RuntimeError):  # shut down: the app is stopping
                self._in_order.submit(self._drag_step, kind, what, event, pose, fn)

        gizmo.on_update(moved)

    def _drag_step(
        self,
        kind: str,
        what: str,
        event: viser.TransformControlsEvent,
        pose: Pose,
        fn: Callable[[Pose, int], object],
    ) -> None:
        with self._lock:
            if event.phase == "start":
                self._dragging.add(kind)
                self._drag_serial += 1
            serial = self._drag_serial
        self.attempt(what, event.client, lambda: fn(pose, serial))
        if event.phase == "end":
            with self._lock:
                self._dragging.discard(kind)
            self.attempt("Redraw", None, self._redraw)

    @property
    def dragging(self) -> frozenset[str]:
        """The gizmos a user is dragging now (``kind`` of :meth:`on_drag`)."""
        with self._lock:
            return frozenset(self._dragging)

    def wait_drags(self, timeout: float = 10.0) -> None:
        """Block until the gizmo events received so far are applied (tests)."""
        self._in_order.submit(lambda: None).result(timeout=timeout)

    def close(self) -> None:
        self._in_order.shutdown(wait=True, cancel_futures=True)
