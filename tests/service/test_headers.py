"""Security headers on every response (pages, API, files, errors, refusals): a Content-Security-Policy
with no inline script, no framing, nosniff, a Referrer-Policy."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.api.edge import CONTENT_SECURITY_POLICY
from app.resources import templates_dir
from tests.service.conftest import make_client

PATHS = [
    "/",
    "/live",
    "/live/camera",
    "/history",
    "/api/v1/health",
    "/api/v1/recordings",
    "/api/v1/recordings/999",  # 404
    "/api/v1/recordings/abc",  # 422
    "/api/v1/recordings?site=%00",  # refused at the edge
    "/static/js/common.js",
    "/docs",
    "/openapi.json",
]


def _secure(headers: object) -> None:
    h = dict(headers)  # type: ignore[call-overload]
    assert h["content-security-policy"] == CONTENT_SECURITY_POLICY
    assert "frame-ancestors 'none'" in h["content-security-policy"]
    assert "script-src 'self';" in h["content-security-policy"]  # no 'unsafe-inline' for scripts
    assert h["x-content-type-options"] == "nosniff"
    assert h["referrer-policy"] == "same-origin"
    assert h["x-frame-options"] == "DENY"


@pytest.mark.parametrize("path", PATHS)
def test_every_response_carries_the_security_headers(client: TestClient, path: str) -> None:
    _secure(client.get(path).headers)


def test_refusals_in_token_mode_carry_them_too(data_dir: Path) -> None:
    with make_client(data_dir, api_token="s3cret-token-for-tests") as client:
        refused = client.get("/api/v1/recordings")
        assert refused.status_code == 401
        _secure(refused.headers)
        _secure(client.get("/login").headers)


def test_no_template_has_an_inline_script() -> None:
    for template in sorted(Path(templates_dir()).glob("*.html")):
        text = template.read_text()
        assert "<script>" not in text and "<script " not in text.replace("<script src=", ""), template.name
