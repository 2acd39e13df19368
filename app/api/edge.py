"""What every request and response passes at the edge: control characters refused in the query
string (a NUL byte is a 500 on PostgreSQL and nothing a user means, on either database), and the
security headers every response carries."""

from __future__ import annotations

import json
from urllib.parse import parse_qsl

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.worker.hello import CONTROL

#: the dashboard runs only its own scripts (static/js), is framed by no page, sends no referrer
#: outside this server; styles may be inline (templates use style attributes)
CONTENT_SECURITY_POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; "
    "connect-src 'self' ws: wss:; object-src 'none'; base-uri 'self'; form-action 'self'; frame-ancestors 'none'"
)
SECURITY_HEADERS = (
    (b"content-security-policy", CONTENT_SECURITY_POLICY.encode()),
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    (b"referrer-policy", b"same-origin"),
)
#: the Cache-Control of a response that shows people (frames, key frames, the live view): a
#: browser may keep it, a shared cache (a proxy) may not
PRIVATE = "private, max-age=3600"


def private_image_headers() -> dict[str, str]:
    """Headers of every picture of people the service sends (the one place that says ``private``)."""
    return {"Cache-Control": PRIVATE}


def control_character(text: str) -> str | None:
    """The first control character in ``text``, written as an escape (``\\x00``), or None."""
    found = CONTROL.search(text)
    return None if found is None else repr(found.group())[1:-1]


def refuse_control(name: str, text: str | None) -> str | None:
    """Why ``text`` is refused (``name`` contains a control character), or None if it is clean."""
    char = control_character(text or "")
    if char is None:
        return None
    return f"{name} contains a control character ({char}); remove it"


class EdgeMiddleware:
    """Refuses a query string with control characters (422, the same on SQLite and PostgreSQL)
    and adds :data:`SECURITY_HEADERS` to every HTTP response (JSON, pages, files, errors)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                present = {k.lower() for k, _ in message.get("headers", [])}
                extra = [(k, v) for k, v in SECURITY_HEADERS if k not in present]
                message["headers"] = list(message.get("headers", [])) + extra
            await send(message)

        reason = _query_refusal(scope.get("query_string", b""))
        if reason is not None:
            body = json.dumps({"detail": reason}).encode()
            headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
            await send_with_headers({"type": "http.response.start", "status": 422, "headers": headers})
            await send({"type": "http.response.body", "body": body})
            return
        await self.app(scope, receive, send_with_headers)


def _query_refusal(query: bytes) -> str | None:
    if not query:
        return None
    for key, value in parse_qsl(query.decode("latin-1"), keep_blank_values=True, encoding="utf-8", errors="replace"):
        reason = refuse_control(f"query parameter {key!r}", key + value)
        if reason is not None:
            return reason
    return None
