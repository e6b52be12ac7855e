"""The request-body size limit (``FF3D_API_MAX_BODY_BYTES``) as ASGI middleware: a body
over it is refused with 413 before the app parses any of it."""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.api.errors import BodyTooLarge


class BodySizeLimit:
    """Refuse request bodies over ``max_bytes`` with 413: by ``Content-Length`` before
    reading, and by counting while reading (chunked bodies, lying headers)."""

    def __init__(self, app: ASGIApp, max_bytes: int):
        self.app = app
        self.max_bytes = max_bytes

    async def _refuse(self, send: Send, size: str) -> None:
        error = BodyTooLarge(
            ["body"],
            f"the request body is {size} bytes; this server accepts at most "
            f"{self.max_bytes} (FF3D_API_MAX_BODY_BYTES)",
        )
        body = error.json_bytes()
        headers = [
            (b"content-type", b"application/json"),
            (b"content-length", str(len(body)).encode()),
            (b"connection", b"close"),
        ]
        await send({"type": "http.response.start", "status": error.status_code, "headers": headers})
        await send({"type": "http.response.body", "body": body})

    def _declared_too_large(self, scope: Scope) -> int | None:
        for k, v in scope.get("headers", ()):
            if k == b"content-length":
                try:
                    n = int(v)
                except ValueError:
                    return None
                return n if n > self.max_bytes else None
        return None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = self._declared_too_large(scope)
        if declared is not None:
            await self._refuse(send, str(declared))
            return
        chunks, size, more = [], 0, True
        while more:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                await self._refuse(send, f"more than {self.max_bytes}")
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
