"""The request-body size limit (``FF3D_API_MAX_BODY_BYTES``) as ASGI middleware: a body
over it is refused with 413 before the app parses any of it. A streamed route (an
uploaded scan, far larger) has a limit of its own: its ``Content-Length`` is checked
here, and the route counts its body as it streams it to disk.

A body declared too large is never read whole: a client that asked to be told first
(``Expect: 100-continue``, as curl does for large files) gets the 413 before it sends
any of it; any other gets it after at most :func:`drain_limit` bytes were read and
dropped, or once it paused :data:`DRAIN_IDLE_S` (it waits for the answer)."""

from __future__ import annotations

from collections.abc import Mapping

import anyio
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.service.errors import BodyTooLarge

#: How much of a refused body is read and dropped before the 413 is sent, in multiples
#: of the limit: closing a connection whose incoming data is unread makes the kernel
#: reset it, and the client may lose the answer it was sent; a body longer than this
#: gets the answer and the reset.
DRAIN_FACTOR = 4
#: The drain also stops when the client sends nothing for this long, in s: it waits for
#: the answer (a ``Content-Length`` of 2 GB over a short body got none, ever).
DRAIN_IDLE_S = 1.0


def drain_limit(limit: int, max_body_bytes: int) -> int:
    """How much of a body refused at ``limit`` bytes is read and dropped at most:
    :data:`DRAIN_FACTOR` times the smaller of it and the request-body limit (a streamed
    route's far larger limit would otherwise have gigabytes read for nothing)."""
    return DRAIN_FACTOR * min(limit, max_body_bytes)


def expects_continue(scope: Scope) -> bool:
    """Whether the client waits for ``100 Continue`` before it sends its body (the server
    sends that only once the body is read: a refusal before reading saves it the body)."""
    return any(k == b"expect" and v.lower() == b"100-continue" for k, v in scope.get("headers", ()))


class BodySizeLimit:
    """Refuse request bodies over ``max_bytes`` with 413: by ``Content-Length`` before
    parsing any of it, and by counting while reading (chunked bodies, lying headers).
    The rest of a refused body is read and dropped (up to :data:`DRAIN_FACTOR` times
    the limit, until the client pauses :data:`DRAIN_IDLE_S`) so that the client reads
    the answer."""

    def __init__(
        self,
        app: ASGIApp,
        max_bytes: int,
        streamed: Mapping[str, tuple[int, str]] | None = None,
    ):
        self.app = app
        self.max_bytes = max_bytes
        #: path -> (its own limit, the variable that sets it): passed on unread
        self.streamed = dict(streamed or {})

    async def _drain(self, receive: Receive, read: int, limit: int) -> None:
        more = True
        while more and read <= drain_limit(limit, self.max_bytes):
            with anyio.move_on_after(DRAIN_IDLE_S) as idle:
                message = await receive()
            if idle.cancelled_caught or message["type"] != "http.request":
                return
            read += len(message.get("body", b""))
            more = message.get("more_body", False)

    async def _refuse(
        self, send: Send, size: str, limit: int, var: str = "FF3D_API_MAX_BODY_BYTES"
    ) -> None:
        error = BodyTooLarge(
            ["body"],
            f"the request body is {size} bytes; this server accepts at most {limit} ({var})",
        )
        body = error.json_bytes()
        headers = [
            (b"content-type", b"application/json"),
            (b"content-length", str(len(body)).encode()),
            (b"connection", b"close"),
        ]
        await send({"type": "http.response.start", "status": error.status_code, "headers": headers})
        await send({"type": "http.response.body", "body": body})

    @staticmethod
    def _declared_too_large(scope: Scope, limit: int) -> int | None:
        for k, v in scope.get("headers", ()):
            if k == b"content-length":
                try:
                    n = int(v)
                except ValueError:
                    return None
                return n if n > limit else None
        return None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        own = self.streamed.get(scope.get("path", ""))
        if own is not None:  # the route streams and counts its body itself
            declared = self._declared_too_large(scope, own[0])
            if declared is None:
                await self.app(scope, receive, send)
            else:
                if not expects_continue(scope):
                    await self._drain(receive, 0, own[0])
                await self._refuse(send, str(declared), own[0], own[1])
            return
        declared = self._declared_too_large(scope, self.max_bytes)
        if declared is not None:
            if not expects_continue(scope):
                await self._drain(receive, 0, self.max_bytes)
            await self._refuse(send, str(declared), self.max_bytes)
            return
        chunks, size, more = [], 0, True
        while more:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                if message.get("more_body", False):
                    await self._drain(receive, size, self.max_bytes)
                await self._refuse(send, f"more than {self.max_bytes}", self.max_bytes)
                return
            chunks.append(chunk)
            more = message.get("more_body", False)
        body = b"".join(chunks)
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)
