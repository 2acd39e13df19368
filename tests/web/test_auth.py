"""Token mode, for real: `groupmood serve` with an API token, chromium logging in and out, REST with
bearer and cookie, CSRF, the rate limit, and the token kept out of the server's logs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from http.client import HTTPResponse
from pathlib import Path
from typing import Any

import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from app.pipeline.assets import DEMO_VIDEO
from tests.web.conftest import ROOT, Server, free_port, shot

TOKEN = "t0ken-" + "x" * 30


class NoRedirect(urllib.request.HTTPRedirectHandler):
    def redirect_request(self, *args: Any, **kwargs: Any) -> None:
        return None


OPENER = urllib.request.build_opener(NoRedirect)


def call(url: str, method: str = "GET", headers: dict[str, str] | None = None, body: bytes | None = None) -> Any:
    """(status, headers, body) of one request, without following redirects."""
    request = urllib.request.Request(url, data=body, method=method, headers=headers or {})
    try:
        response: HTTPResponse = OPENER.open(request, timeout=20)
    except urllib.error.HTTPError as exc:
        return exc.code, exc.headers, exc.read()
    with response:
        return response.status, response.headers, response.read()


def login_cookie(url: str) -> str:
    form = f"token={TOKEN}&next=/".encode()
    status, headers, _ = call(
        url + "/login", "POST", {"Content-Type": "application/x-www-form-urlencoded", "Origin": url}, form
    )
    assert status == 303, status
    cookie = headers["Set-Cookie"]
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
    return cookie.split(";", 1)[0]


class WebOnly(Server):
    """`groupmood serve --no-worker` in token mode: the web process alone, its output captured
    (no torch, so it starts in a second); stopped as conftest's Server is."""

    def __init__(self, data: Path, **env: str) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.log = data.parent / f"web-{self.port}.log"
        cmd = [sys.executable, "-m", "app.cli", "serve", "--no-worker", "--data", str(data), "--port", str(self.port)]
        with self.log.open("wb") as out:
            env = {**os.environ, "GROUPMOOD_API_TOKEN": TOKEN, **env}
            self.proc = subprocess.Popen(cmd, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, env=env)
        deadline = time.monotonic() + 60
        while not self._answers():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"server did not start:\n{self.log.read_text()}")
            time.sleep(0.2)

    def _answers(self) -> bool:
        try:
            return bool(call(self.url + "/api/v1/health")[0] == 200)
        except OSError:
            return False


@pytest.fixture
def web(tmp_path: Path) -> Iterator[WebOnly]:
    w = WebOnly(tmp_path / "data")
    yield w
    w.stop()


@pytest.fixture
def token_server(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Server]:
    monkeypatch.setenv("GROUPMOOD_API_TOKEN", TOKEN)
    s = Server(tmp_path / "data")
    yield s
    s.stop()


def test_every_route_wants_auth(web: WebOnly) -> None:
    for path in ["/docs", "/redoc", "/openapi.json", "/live/streams", "/api/v1/recordings", "/api/v1/scenes"]:
        status, headers, body = call(web.url + path)
        assert status == 401, path
        assert "token" in json.loads(body)["detail"]
    for path in ["/", "/history", "/live", "/recordings/1", "/docs"]:
        status, headers, _ = call(web.url + path, headers={"Accept": "text/html"})
        assert status == 303 and headers["Location"].startswith("/login?next="), path
    status, _, body = call(web.url + "/api/v1/health")  # public, but tells nothing about the host
    assert status == 200 and json.loads(body)["detail"] == {}
    bearer = {"Authorization": f"Bearer {TOKEN}"}
    assert json.loads(call(web.url + "/api/v1/health", headers=bearer)[2])["detail"] != {}
    for path in ["/docs", "/openapi.json", "/live/streams", "/api/v1/recordings"]:
        assert call(web.url + path, headers=bearer)[0] == 200, path


def test_rest_with_bearer_and_with_cookie_and_csrf(web: WebOnly) -> None:
    status, _, body = call(web.url + "/api/v1/recordings", headers={"Authorization": f"Bearer {TOKEN}"})
    assert status == 200 and json.loads(body)["count"] == 0
    cookie = {"Cookie": login_cookie(web.url)}
    assert call(web.url + "/api/v1/recordings", headers=cookie)[0] == 200
    assert call(web.url + "/", headers={**cookie, "Accept": "text/html"})[0] == 200
    forged = {"Cookie": cookie["Cookie"][:-4] + "0000"}
    status, headers, _ = call(web.url + "/api/v1/recordings", headers=forged)
    assert status == 401 and "Max-Age=0" in headers["Set-Cookie"]  # the browser drops a bad cookie

    # a browser's state-changing request with the cookie must come from this server's page
    status, _, body = call(web.url + "/api/v1/recordings/1", "DELETE", {**cookie, "Origin": "http://evil.example"})
    assert status == 403 and "evil.example" in json.loads(body)["detail"]
    referer = {**cookie, "Referer": "http://evil.example/page"}
    assert call(web.url + "/api/v1/recordings/1", "DELETE", referer)[0] == 403
    assert call(web.url + "/api/v1/recordings/1", "DELETE", cookie)[0] == 403  # no Origin at all
    status, _, body = call(web.url + "/api/v1/recordings/1", "DELETE", {**cookie, "Origin": web.url})
    assert status == 404  # passed the check; there is no recording 1
    # a bearer token is never sent by a browser on its own: no Origin check for it
    assert call(web.url + "/api/v1/recordings/1", "DELETE", {"Authorization": f"Bearer {TOKEN}"})[0] == 404

    # the websocket: the cookie from a foreign page is refused, from our own page accepted
    ws_url = web.url.replace("http", "ws") + "/api/v1/stream"
    with pytest.raises(InvalidStatus):
        connect(ws_url, additional_headers={**cookie, "Origin": "http://evil.example"}, open_timeout=10)
    with pytest.raises(InvalidStatus):
        connect(ws_url, open_timeout=10)
    with connect(ws_url, additional_headers={**cookie, "Origin": web.url}, open_timeout=10) as ws:
        ws.send("{}")
        assert "no analysis worker is running" in json.loads(ws.recv(timeout=10))["message"]

    # logging out clears the cookie
    status, headers, _ = call(web.url + "/logout", "POST", {**cookie, "Origin": web.url})
    assert status == 303 and "Max-Age=0" in headers["Set-Cookie"]


def test_failed_auth_is_rate_limited(web: WebOnly) -> None:
    wrong = {"Authorization": "Bearer wrong"}
    answers = [call(web.url + "/api/v1/recordings", headers=wrong)[0] for _ in range(12)]
    assert answers[:10] == [401] * 10 and answers[10:] == [429, 429]
    status, headers, body = call(web.url + "/api/v1/recordings", headers={"Authorization": f"Bearer {TOKEN}"})
    assert status == 429 and int(headers["Retry-After"]) > 0  # even the right token: no guessing oracle
    assert "try again in" in json.loads(body)["detail"]
    form = f"token={TOKEN}".encode()
    status, headers, body = call(
        web.url + "/login", "POST", {"Content-Type": "application/x-www-form-urlencoded"}, form
    )
    assert status == 429 and b"Too many wrong tokens" in body and headers["Retry-After"]


def test_the_token_never_reaches_the_logs(web: WebOnly) -> None:
    for path in [f"/?token={TOKEN}", f"/api/v1/recordings?token={TOKEN}&limit=5", f"/docs?api_token={TOKEN}"]:
        call(web.url + path, headers={"Authorization": f"Bearer {TOKEN}"})
    ws_url = web.url.replace("http", "ws") + f"/api/v1/stream?token={TOKEN}"
    with connect(ws_url, open_timeout=10) as ws:  # robots that cannot set headers still use ?token=
        ws.send("{}")
        ws.recv(timeout=10)
    with pytest.raises(InvalidStatus):
        connect(web.url.replace("http", "ws") + "/api/v1/stream?token=wrong-" + TOKEN, open_timeout=10)
    web.stop()
    log = web.log.read_text()
    assert "/api/v1/recordings?token=[redacted]&limit=5" in log  # the lines are there, redacted
    assert "/api/v1/stream?token=[redacted]" in log
    assert TOKEN not in log


def test_browser_login_timeline_live_logout(token_server: Server, page) -> None:  # type: ignore[no-untyped-def]
    url = token_server.url
    boundary = "gmboundary"
    body = (
        (
            f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="demo.mp4"\r\n'
            "Content-Type: video/mp4\r\n\r\n"
        ).encode()
        + DEMO_VIDEO.read_bytes()
        + f"\r\n--{boundary}--\r\n".encode()
    )
    headers = {"Authorization": f"Bearer {TOKEN}", "Content-Type": f"multipart/form-data; boundary={boundary}"}
    status, _, created = call(url + "/api/v1/recordings", "POST", headers, body)
    assert status == 201, created
    rid = json.loads(created)["id"]

    page.goto(url + f"/recordings/{rid}")
    page.wait_for_url("**/login?next=*")
    shot(page, "login")
    page.fill("#token", "not-the-token")
    page.click("#login-button")
    page.locator("#login-error").wait_for()
    assert "not right" in page.locator("#login-error").inner_text()
    shot(page, "login-wrong-token")
    page.fill("#token", TOKEN)
    page.click("#login-button")
    page.wait_for_url(f"**/recordings/{rid}")
    assert page.evaluate("localStorage.getItem('groupmood-token')") is None
    assert page.evaluate("document.cookie") == ""  # HttpOnly: scripts cannot read the session

    page.wait_for_selector(".scene-card img", timeout=180_000)
    page.locator("#scenes").scroll_into_view_if_needed()  # the key frames load lazily
    page.wait_for_function(
        "[...document.querySelectorAll('.scene-card img')].every(i => i.complete && i.naturalWidth > 0)",
        timeout=30_000,
    )
    page.locator(".scene-card").first.click()
    page.wait_for_function("document.getElementById('frame-image').naturalWidth > 0", timeout=30_000)
    shot(page, "timeline-token-mode")

    page.click("nav a[href='/live']")
    page.wait_for_url("**/live")
    page.locator("#none").wait_for()  # the stream list loaded (no stream running), no login bounce
    assert page.locator("#error").is_hidden()

    page.click("#logout")
    page.wait_for_url("**/login")
    page.goto(url + "/history")
    page.wait_for_url("**/login?next=*")
    assert call(url + "/api/v1/recordings")[0] == 401
    token_server.stop()
    assert TOKEN not in token_server.log.read_text()


# ---- the pieces, without a server ----------------------------------------------------------------


def test_session_cookie_signature_and_expiry() -> None:
    from app.api.auth import check_cookie, make_cookie

    key = b"k" * 32
    cookie = make_cookie(key, 60, now=1000.0)
    assert check_cookie(key, cookie, now=1030.0) == "ok"
    assert check_cookie(key, cookie, now=1061.0) == "expired"
    assert check_cookie(b"other" * 8, cookie, now=1030.0) == "forged"
    payload, _, sig = cookie.rpartition(".")
    later = payload.replace(payload.split(".")[1], "99999999999")
    assert check_cookie(key, f"{later}.{sig}", now=1030.0) == "forged"  # a longer life is not for free
    assert check_cookie(key, "garbage", now=1030.0) == "forged"


def test_the_limiter_counts_a_sliding_minute_per_client() -> None:
    from app.api.auth import FailureLimiter

    limiter = FailureLimiter(per_minute=3, max_clients=2)
    for t in (0.0, 10.0, 20.0):
        assert limiter.retry_after("a", now=t) is None
        limiter.fail("a", now=t)
    assert limiter.retry_after("a", now=21.0) == 39  # until the first failure is a minute old
    assert limiter.retry_after("b", now=21.0) is None  # per client
    assert limiter.retry_after("a", now=60.5) is None
    limiter.fail("b", now=61.0)
    limiter.fail("c", now=61.0)
    assert len(limiter._failures) == 2  # memory stays bounded: the oldest client is forgotten


def test_login_goes_back_to_this_server_only() -> None:
    from app.api.auth import login_target

    assert login_target("/recordings/3?x=1") == "/recordings/3?x=1"
    for evil in ["https://evil.example/", "//evil.example/", "/\\evil.example", "", None]:
        assert login_target(evil) == "/"


def test_redaction_of_log_records() -> None:
    import logging

    from app.api.auth import RedactTokens

    record = logging.LogRecord(
        "uvicorn.access",
        logging.INFO,
        __file__,
        1,
        '%s - "%s %s"',
        ("127.0.0.1", "GET", "/api/v1/stream?site=a&token=s3cret&x=1"),
        None,
    )
    RedactTokens("s3cret").filter(record)
    assert record.getMessage() == '127.0.0.1 - "GET /api/v1/stream?site=a&token=[redacted]&x=1"'
    record = logging.LogRecord("x", logging.INFO, __file__, 1, "saw s3cret in a header", None, None)
    RedactTokens("s3cret").filter(record)
    assert "s3cret" not in record.getMessage()
