"""OpenAPI links: which later requests take an id from a response (``POST /jobs`` gives
the ``id`` that ``GET /jobs/{job_id}`` and its result take). The OpenAPI page shows them
to a client's author; a stateful tester (schemathesis) follows them to chain requests."""

from __future__ import annotations

from typing import Any


def pointer(path: str, method: str) -> str:
    """The JSON pointer of an operation in the OpenAPI document (``/`` escaped as ``~1``)."""
    return "#/paths/" + path.replace("~", "~0").replace("/", "~1") + "/" + method


def link(
    path: str,
    method: str,
    description: str,
    parameters: dict[str, str] | None = None,
    request_body: Any = None,
) -> dict[str, Any]:
    """One link to ``method path``: its parameters and body from this answer (runtime
    expressions such as ``$response.body#/scenes/0/name``, nested in the body)."""
    out: dict[str, Any] = {"operationRef": pointer(path, method), "description": description}
    if parameters:
        out["parameters"] = parameters
    if request_body is not None:
        out["requestBody"] = request_body
    return out


def id_links(param: str, targets: dict[str, tuple[str, str]]) -> dict[str, Any]:
    """Links that give a response body's ``id`` as the path parameter ``param`` of each
    target (link name -> (path, method))."""
    return {
        name: link(
            path,
            method,
            f"{method.upper()} {path} with the `id` of this answer",
            {param: "$response.body#/id"},
        )
        for name, (path, method) in targets.items()
    }


def with_links(
    responses: dict[int | str, Any], status: int, links: dict[str, Any], description: str = "OK"
) -> dict[int | str, Any]:
    """``responses`` with ``links`` on the answer of ``status`` (made if absent)."""
    out = dict(responses)
    out[status] = {"description": description, **out.get(status, {}), "links": links}
    return out


__all__ = ["id_links", "link", "pointer", "with_links"]
