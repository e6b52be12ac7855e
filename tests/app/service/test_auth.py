"""Letting no one in: the bind rule, the token, the API's bearer check and the app's
authenticating proxy (HTTP and the websocket upgrade), CORS off by default. Real
servers: uvicorn and viser on loopback, a real ``ff3d serve`` on 0.0.0.0 with a token."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
import viser
import websockets.sync.client
from fastapi.testclient import TestClient
from websockets.exceptions import InvalidStatus

from app.api import ApiSettings, create_api
from app.bench.load import free_port
from app.main import main
from app.serve.servers import GuardedApp, start_guarded_app
from app.service.auth import AuthError, check_bind, is_loopback, resolve_token

TOKEN = "s3cret-token-of-24-chars"
ROOT = Path(__file__).resolve().parents[3]
VISER_PROTOCOL = f"viser-v{viser.__version__}"


def bearer(token: str = TOKEN) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


# ---------------------------------------------------------------------------------------
# the rule and the token


def test_loopback_addresses() -> None:
    for host in ("127.0.0.1", "127.8.9.1", "::1", "[::1]", "localhost", "LOCALHOST"):
        assert is_loopback(host), host
    for host in ("0.0.0.0", "", "::", "192.168.1.4", "10.0.0.1", "myhost.example"):
        assert not is_loopback(host), host


def test_a_token_comes_from_the_option_or_the_environment_and_is_checked() -> None:
    assert resolve_token(None, {}) is None
    assert resolve_token(None, {"FF3D_TOKEN": TOKEN}) == TOKEN
    assert resolve_token(TOKEN, {"FF3D_TOKEN": "other-token-0123456789"}) == TOKEN
    for bad in ("short", "a token with spaces in it", "semi;colon;0123456789"):
        with pytest.raises(AuthError, match="at least 16 characters"):
            resolve_token(bad, {})


def test_a_non_loopback_bind_needs_a_token() -> None:
    check_bind("127.0.0.1", None, "x")
    check_bind("0.0.0.0", TOKEN, "x")
    with pytest.raises(AuthError, match=r"refusing to listen on '0\.0\.0\.0' without a token"):
        check_bind("0.0.0.0", None, "x")


@pytest.mark.parametrize("command", ["api", "app", "serve"])
def test_every_server_refuses_a_non_loopback_bind_without_a_token(
    command: str,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    tmp_path: Path,
) -> None:
    monkeypatch.delenv("FF3D_TOKEN", raising=False)
    port = free_port()
    args = [command, "--host", "0.0.0.0", "--state", str(tmp_path)]
    args += ["--api-port", str(port)] if command == "serve" else ["--port", str(port)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "refusing to listen on '0.0.0.0' without a token" in err and "--token" in err
    assert not list(tmp_path.iterdir())  # refused before anything was started or written


# ---------------------------------------------------------------------------------------
# the API


@pytest.fixture(scope="module")
def api(plan_pool: Callable[[int], Any]) -> Iterator[TestClient]:
    with TestClient(create_api(ApiSettings(workers=1), token=TOKEN, pool=plan_pool(1))) as c:
        yield c


@pytest.mark.slow
def test_with_a_token_every_api_route_but_health_needs_it(api: TestClient) -> None:
    assert api.get("/health").status_code == 200
    for method, path in [("GET", "/scenes"), ("GET", "/robots"), ("GET", "/docs"),
                         ("GET", "/openapi.json"), ("POST", "/plan"), ("GET", "/jobs/x")]:  # fmt: skip
        r = api.request(method, path)
        assert r.status_code == 401, (method, path)
        assert r.headers["www-authenticate"] == "Bearer"
        (d,) = r.json()["detail"]
        assert d["type"] == "unauthorized" and d["loc"] == ["header", "authorization"]
        assert TOKEN not in r.text
        assert api.request(method, path, headers=bearer("x" * 24)).status_code == 401
    assert api.get("/scenes", headers=bearer()).status_code == 200
    r = api.post(
        "/plan",
        headers=bearer(),
        json={"scene": "case1_ceiling", "summary_only": True, "verify": False},
    )
    assert r.status_code == 200


def test_a_token_link_sets_a_cookie_that_lets_a_browser_read_but_not_write(api: TestClient) -> None:
    api.cookies.clear()
    r = api.get(f"/docs?token={TOKEN}", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/docs"
    cookie = r.headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
    assert api.get("/docs").status_code == 200  # the cookie
    assert api.get("/openapi.json").status_code == 200
    r = api.post("/plan", json={"scene": "case1_ceiling", "summary_only": True})
    assert r.status_code == 401  # changing requests need the header
    api.cookies.clear()
    assert api.get("/docs?token=wrong-token-0123456789", follow_redirects=False).status_code == 401


@pytest.mark.slow
def test_cors_is_off_by_default_and_on_for_the_origins_given() -> None:
    preflight = {"Origin": "http://elsewhere.example", "Access-Control-Request-Method": "POST"}
    off = TestClient(create_api(ApiSettings(workers=1)))
    r = off.options("/plan", headers=preflight)
    assert "access-control-allow-origin" not in r.headers
    assert (
        "access-control-allow-origin"
        not in off.get("/scenes", headers={"Origin": "http://x"}).headers
    )
    on = TestClient(
        create_api(ApiSettings(workers=1), token=TOKEN, cors_origins=["http://elsewhere.example"])
    )
    r = on.options("/plan", headers=preflight)  # a preflight carries no token
    assert r.status_code == 200
    assert r.headers["access-control-allow-origin"] == "http://elsewhere.example"
    r = on.options("/plan", headers={**preflight, "Origin": "http://evil.example"})
    assert "access-control-allow-origin" not in r.headers


# ---------------------------------------------------------------------------------------
# the app behind its proxy


@pytest.fixture(scope="module")
def guarded(tmp_path_factory: pytest.TempPathFactory) -> Iterator[GuardedApp]:
    app = start_guarded_app(
        "case1_ceiling",
        "127.0.0.1",
        free_port(),
        token=TOKEN,
        state=tmp_path_factory.mktemp("state"),
    )
    try:
        yield app
    finally:
        app.stop()


@pytest.mark.slow
def test_the_app_page_needs_the_token(guarded: GuardedApp) -> None:
    base = f"http://127.0.0.1:{guarded.port}"
    assert guarded.url == f"{base}/?token={TOKEN}"
    r = httpx.get(f"{base}/", headers={"Accept": "text/html"})
    assert r.status_code == 401 and "needs its token" in r.text and TOKEN not in r.text
    assert httpx.get(f"{base}/index.html").status_code == 401
    assert httpx.get(f"{base}/?token=not-the-token-0123456789").status_code == 401
    r = httpx.get(guarded.url)
    assert r.status_code == 303 and r.headers["location"] == "/"
    cookie = r.cookies[f"ff3d_token_{guarded.port}"]
    with httpx.Client(base_url=base, cookies={f"ff3d_token_{guarded.port}": cookie}) as browser:
        page = browser.get("/")
        assert page.status_code == 200 and "<html" in page.text.lower()
    assert httpx.get(f"{base}/", headers=bearer()).status_code == 200


def _ws(guarded: GuardedApp, headers: dict[str, str]) -> bytes:
    """Open the app's websocket with these headers; the first message viser sends."""
    with websockets.sync.client.connect(
        f"ws://127.0.0.1:{guarded.port}/", additional_headers=headers,
        subprotocols=[VISER_PROTOCOL], open_timeout=20,  # type: ignore[list-item]
    ) as ws:  # fmt: skip
        msg = ws.recv(timeout=20)
        return msg if isinstance(msg, bytes) else msg.encode()


def test_the_app_websocket_needs_the_token_and_its_own_origin(guarded: GuardedApp) -> None:
    cookie = {"Cookie": f"ff3d_token_{guarded.port}={TOKEN}"}
    own = {"Origin": f"http://127.0.0.1:{guarded.port}"}
    for headers in ({}, {"Cookie": f"ff3d_token_{guarded.port}=wrong-0123456789abcdef"},
                    {**cookie, "Origin": "http://evil.example"}):  # fmt: skip
        with pytest.raises(InvalidStatus) as e:
            _ws(guarded, headers)
        assert e.value.response.status_code == 401
    before = guarded.proxy.refused  # type: ignore[union-attr]
    assert len(_ws(guarded, {**cookie, **own})) > 0  # viser speaks: the session is open
    assert len(_ws(guarded, bearer())) > 0
    assert guarded.proxy.refused == before  # type: ignore[union-attr]


@pytest.mark.slow
def test_serve_on_every_address_with_a_token(tmp_path: Path) -> None:
    """``ff3d serve --host 0.0.0.0 --token``: a real process; the API and the app answer
    401 without the token and 200 with it."""
    api_port, app_port = free_port(), free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "app.main", "serve", "--host", "0.0.0.0", "--api-port", str(api_port),
         "--app-port", str(app_port), "--state", str(tmp_path)],
        cwd=ROOT, env={**os.environ, "FF3D_API_WORKERS": "1", "FF3D_TOKEN": TOKEN},
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        api = f"http://127.0.0.1:{api_port}"
        deadline = time.monotonic() + 120
        while True:
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()[0]
            try:
                if httpx.get(f"{api}/health", timeout=5).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.2)
        assert httpx.get(f"{api}/scenes").status_code == 401
        assert httpx.get(f"{api}/scenes", headers=bearer()).status_code == 200
        app = f"http://127.0.0.1:{app_port}/"
        assert httpx.get(app).status_code == 401
        assert httpx.get(app, headers=bearer()).status_code == 200
        proc.terminate()
        out = proc.communicate(timeout=60)[0]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert f"ff3d app: http://{socket.gethostname()}:{app_port}/?token={TOKEN}" in out
    assert "Traceback" not in out and proc.returncode == 0
