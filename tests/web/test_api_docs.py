"""/docs and /redoc render with no network but this server's (robots run on closed networks), and
the big scripts go out gzip-compressed."""

from __future__ import annotations

import gzip
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.web.conftest import shot
from tests.web.test_auth import WebOnly


@pytest.fixture
def web(tmp_path: Path) -> Iterator[WebOnly]:
    w = WebOnly(tmp_path / "data", GROUPMOOD_API_TOKEN="")  # no token: open, as on 127.0.0.1
    yield w
    w.stop()


def offline(context, server_url: str) -> list[str]:  # type: ignore[no-untyped-def]
    """Every request to anywhere but the server fails, as on a robot's closed network; returns them."""
    tried: list[str] = []

    def route(r) -> None:  # type: ignore[no-untyped-def]
        url = r.request.url
        if url.startswith(server_url + "/") or url.startswith("data:"):
            r.continue_()
        else:
            tried.append(url)
            r.abort("internetdisconnected")

    context.route("**/*", route)
    return tried


def test_docs_and_redoc_render_offline(web: WebOnly, browser) -> None:  # type: ignore[no-untyped-def]
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    tried = offline(context, web.url)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(web.url + "/docs")
    page.wait_for_selector(".swagger-ui .opblock", timeout=20_000)  # the operations are listed
    assert page.locator(".swagger-ui .title").first.inner_text().startswith("groupmood")
    assert page.locator(".opblock-summary-path", has_text="/api/v1/recordings").count() > 0
    shot(page, "api-docs")
    page.goto(web.url + "/redoc")
    page.locator("h1", has_text="groupmood").first.wait_for(timeout=20_000)  # ReDoc drew the document
    assert page.locator("h2", has_text="recordings").count() > 0
    shot(page, "api-redoc")
    context.close()
    assert tried == [] and errors == []


def test_scripts_are_sent_gzipped(web: WebOnly) -> None:
    import plotly

    raw = (Path(plotly.__file__).parent / "package_data" / "plotly.min.js").read_bytes()
    for path, size in [("/vendor/plotly.min.js", len(raw)), ("/static/vendor/swagger-ui/swagger-ui-bundle.js", None)]:
        req = urllib.request.Request(web.url + path, headers={"Accept-Encoding": "gzip"})
        with urllib.request.urlopen(req, timeout=20) as r:
            assert r.headers["Content-Encoding"] == "gzip" and "Accept-Encoding" in r.headers["Vary"]
            body = gzip.decompress(r.read())
        if size is not None:
            assert body == raw
    with urllib.request.urlopen(web.url + "/vendor/plotly.min.js", timeout=20) as r:  # no gzip asked: none
        assert r.headers.get("Content-Encoding") is None and r.read() == raw
