"""A real `groupmood serve` (web + worker) on a free loopback port, and Debian's chromium via Playwright.
On SQLite, or on PostgreSQL + Redis when GROUPMOOD_TEST_DATABASE_URL / _QUEUE_URL are set."""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.service.backends import backend  # noqa: F401  (autouse: each test's own database and queue)

ROOT = Path(__file__).resolve().parents[2]
SHOTS = ROOT / "artifacts" / "screenshots"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update"]


#: a JavaScript function expression (as opposed to a bare expression)
FUNCTION_EXPRESSION = re.compile(r"\s*(async\s+)?(function\b|\([^()]*\)\s*=>|[A-Za-z_$][\w$]*\s*=>)")


def _csp_safe_waits() -> None:
    """The pages run under a CSP without 'unsafe-eval'. Playwright's ``wait_for_function`` evals a bare
    expression in the page each time it polls, which that CSP refuses; a function expression it does not.
    So a bare expression is wrapped as ``() => (expression)``: tests keep writing expressions, the pages
    keep their policy (and a page that needed eval would still fail)."""
    from playwright.sync_api import Page

    original = Page.wait_for_function
    if getattr(original, "csp_safe", False):
        return

    def wait_for_function(self, expression: str, **kwargs):  # type: ignore[no-untyped-def]
        if not FUNCTION_EXPRESSION.match(expression):
            expression = f"() => ({expression})"
        return original(self, expression, **kwargs)

    wait_for_function.csp_safe = True  # type: ignore[attr-defined]
    Page.wait_for_function = wait_for_function  # type: ignore[method-assign]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Server:
    def __init__(self, data: Path) -> None:
        self.data = data
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.log = data.parent / f"serve-{self.port}.log"
        with self.log.open("wb") as out:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "app.cli", "serve", "--data", str(data), "--port", str(self.port)],
                cwd=ROOT,
                stdout=out,
                stderr=subprocess.STDOUT,
                env={**os.environ, "GROUPMOOD_HEARTBEAT_S": "1"},
            )
        deadline = time.monotonic() + 90
        while True:
            try:
                with urllib.request.urlopen(f"{self.url}/api/v1/health", timeout=2) as r:
                    if b'"worker":true' in r.read():
                        return
            except OSError:
                pass
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"server did not start:\n{self.log.read_text()}")
            time.sleep(0.3)

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(40)
        except subprocess.TimeoutExpired:
            self.proc.kill()


@pytest.fixture
def server(tmp_path: Path) -> Iterator[Server]:
    s = Server(tmp_path / "data")
    yield s
    s.stop()


@pytest.fixture(scope="session")
def browser():  # type: ignore[no-untyped-def]
    from playwright.sync_api import sync_playwright

    _csp_safe_waits()
    if not Path(CHROMIUM).exists():
        pytest.fail("Debian's chromium is missing: apt-get install chromium (scripts/test does this)")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


@pytest.fixture
def page(browser):  # type: ignore[no-untyped-def]
    context = browser.new_context(viewport={"width": 1366, "height": 768})
    pg = context.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.errors = errors
    yield pg
    context.close()
    assert errors == [], f"JavaScript errors on the page: {errors}"


def shot(page, name: str) -> None:  # type: ignore[no-untyped-def]
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / f"{name}.png"), full_page=True)


def wait_js(page, expression: str, timeout_s: float = 30.0) -> None:  # type: ignore[no-untyped-def]
    """Wait until ``expression`` is true in the page. Playwright's ``wait_for_function`` re-evaluates a
    string with eval() inside the page, which the dashboard's CSP (script-src 'self', no 'unsafe-eval')
    refuses; ``page.evaluate`` goes through the debugger protocol, which the CSP does not govern."""
    deadline = time.monotonic() + timeout_s
    while not page.evaluate(expression):
        if time.monotonic() > deadline:
            raise TimeoutError(f"not true within {timeout_s:g} s: {expression}")
        time.sleep(0.2)
