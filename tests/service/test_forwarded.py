"""Forwarding headers count only from the proxies the operator names: from anyone else, a made-up
X-Forwarded-For does not give a client a new address, so it cannot escape the rate limit.
A real uvicorn server (the options `serve` uses) on loopback, in this process."""

from __future__ import annotations

import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import uvicorn

from app.connections import server_options
from app.main import create_app
from app.settings import Settings
from tests.service.serve_process import free_port

TOKEN = "the-right-token-for-these-tests"


@contextmanager
def running(data_dir: Path, **settings: object) -> Iterator[str]:
    config = Settings(data_dir=data_dir, api_token=TOKEN, auth_failures_per_minute=5, **settings)  # type: ignore[arg-type]
    port = free_port()
    server = uvicorn.Server(
        uvicorn.Config(create_app(config), host="127.0.0.1", port=port, log_level="warning", **server_options(config))
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        assert thread.is_alive() and time.monotonic() < deadline, "uvicorn did not start"
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(10)


def _status(url: str, forwarded_for: str) -> int:
    request = urllib.request.Request(
        url + "/api/v1/recordings", headers={"Authorization": "Bearer wrong", "X-Forwarded-For": forwarded_for}
    )
    try:
        with urllib.request.urlopen(request, timeout=10) as r:
            return int(r.status)
    except urllib.error.HTTPError as err:
        return err.code


def test_a_made_up_forwarded_for_does_not_escape_the_rate_limit(data_dir: Path) -> None:
    with running(data_dir) as url:
        statuses = [_status(url, f"203.0.113.{i}") for i in range(12)]
    assert statuses[:5] == [401] * 5 and set(statuses[6:]) == {429}, statuses


def test_a_named_proxy_s_forwarded_for_is_the_client(data_dir: Path) -> None:
    with running(data_dir, trusted_proxies=["127.0.0.1"]) as url:
        first = [_status(url, "203.0.113.1") for _ in range(7)]
        other = _status(url, "203.0.113.2")  # another client behind the same proxy
    assert first[-1] == 429 and other == 401, (first, other)
