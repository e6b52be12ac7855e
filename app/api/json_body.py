"""JSON request bodies read strictly: a key given twice in one object, a body that nests
deeper than :data:`MAX_BODY_DEPTH`, a number of more than 4300 digits and bytes that
are not UTF-8 are each a 422 ``json_invalid`` that says what and where, as a syntax
error is (FastAPI's own reader keeps the last of two keys silently and answers the
others with a bare 400 "There was an error parsing the body").

Every router is an ``APIRouter(route_class=StrictJsonRoute)``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Coroutine
from typing import Any

from fastapi import Request, Response
from fastapi.routing import APIRoute

from ff3d.scene.reader import (
    json_pairs,
    json_problem_at,
    json_value_error,
    nesting_depth,
)

#: How deeply a request body may nest: enough for any request the schemas then judge (an
#: inline scene nests about 6 levels, and its validator refuses more than 32 by its field,
#: ``MAX_DOCUMENT_DEPTH``), well short of the ~1000 where Python's reader fails.
MAX_BODY_DEPTH = 256


def parse_json_body(body: bytes) -> Any:
    """The JSON value of a request body.

    Raises:
        json.JSONDecodeError: not UTF-8, a syntax error, a key twice, too deep, a number
            Python does not read (its ``msg`` says which, ``pos`` where when known).
    """
    try:
        text = body.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise json.JSONDecodeError(f"not UTF-8 at byte {e.start}", "", e.start) from None
    deep = f"the body nests deeper than {MAX_BODY_DEPTH} levels"
    try:
        value = json.loads(text, object_pairs_hook=json_pairs)
    except json.JSONDecodeError:
        raise
    except RecursionError:
        raise _at(text, deep) from None
    except ValueError as e:  # a key twice; an integer of over 4300 digits
        raise _at(text, json_value_error(e)) from None
    if nesting_depth(value, MAX_BODY_DEPTH) > MAX_BODY_DEPTH:
        raise _at(text, deep)
    return value


def _at(text: str, what: str) -> json.JSONDecodeError:
    """The error ``what`` at its place in the body (``pos``: a character index, which
    the answer's ``loc`` gives as ``["body", pos]``; 0 when not found)."""
    return json.JSONDecodeError(what, text, json_problem_at(text, what, MAX_BODY_DEPTH) or 0)


class StrictJsonRequest(Request):
    """A request whose :meth:`json` is :func:`parse_json_body`."""

    async def json(self) -> Any:
        if not hasattr(self, "_json"):
            self._json = parse_json_body(await self.body())
        return self._json


class StrictJsonRoute(APIRoute):
    """A route that reads its JSON body with :class:`StrictJsonRequest`."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def strict(request: Request) -> Response:
            return await handler(StrictJsonRequest(request.scope, request.receive))

        return strict


__all__ = ["MAX_BODY_DEPTH", "StrictJsonRequest", "StrictJsonRoute", "parse_json_body"]
