"""The dashboard under its Content-Security-Policy, in a real chromium: no page breaks a rule (no
inline script left), and the camera page's script, moved to static/js/camera.js, still runs."""

from __future__ import annotations

from tests.web.conftest import Server

PAGES = ["/", "/live", "/live/camera", "/history", "/recordings/1"]


def test_no_page_breaks_the_content_security_policy(server: Server, page) -> None:  # type: ignore[no-untyped-def]
    violations: list[str] = []
    page.on("console", lambda m: violations.append(m.text) if "Content Security Policy" in m.text else None)
    for path in PAGES:
        response = page.goto(server.url + path)
        assert response.status == 200 and "frame-ancestors 'none'" in response.headers["content-security-policy"]
        page.wait_for_load_state("networkidle")
    page.goto(server.url + "/live/camera")
    page.click("#start")  # headless chromium has no camera: the page's own script says so
    page.wait_for_selector("#error:not([hidden])")
    assert "No camera" in page.inner_text("#error")
    assert violations == []
