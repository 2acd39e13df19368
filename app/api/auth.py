"""Who may use the service in token mode: bearer token, signed session cookie, CSRF and rate limits.

Token mode (``Settings.token_mode``: a non-loopback bind, or an API token set) puts every route
behind ``AuthMiddleware``: REST clients and robots send ``Authorization: Bearer TOKEN`` (robots
on the websocket may use ``?token=``); browsers log in once at ``/login`` and carry an HttpOnly,
SameSite=Strict session cookie signed with a key derived from the token and a secret kept in the
data folder. A browser's state-changing request (cookie-authenticated POST/PUT/PATCH/DELETE, or a
websocket opened with the cookie) must come from this server's own Origin. Wrong credentials are
counted per client IP; past ``auth_failures_per_minute`` the client gets 429 with Retry-After.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import logging
import re
import secrets
import time
from collections import OrderedDict, deque
from dataclasses import dataclass
from typing import Literal
from urllib.parse import quote, urlsplit

from starlette.requests import HTTPConnection
from starlette.types import ASGIApp, Receive, Scope, Send

from app.settings import Settings

log = logging.getLogger("groupmood.auth")

COOKIE = "groupmood_session"
#: reachable without credentials: the login page, its style sheet and scripts, the health probe
PUBLIC_PREFIXES = ("/static/",)
PUBLIC_PATHS = {"/login", "/logout", "/api/v1/health", "/favicon.ico"}
#: answered with JSON 401, never redirected to the login page
API_PREFIXES = ("/api/", "/openapi.json", "/live/streams")
SAFE_METHODS = {"GET", "HEAD", "OPTIONS"}
#: how many client addresses the limiter remembers (the oldest are forgotten first)
LIMITER_MAX_CLIENTS = 10_000
WINDOW_S = 60.0

Method = Literal["open", "bearer", "query", "cookie"]


# ---- the session cookie ------------------------------------------------------------------------


def session_key(settings: Settings) -> bytes:
    """HMAC key of the session cookies: a random secret beside the token in the data folder, mixed
    with the token itself, so changing the token (or deleting the secret) logs every browser out."""
    path = settings.session_secret_path
    if path.exists():
        secret = path.read_bytes().strip()
    else:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        secret = secrets.token_hex(32).encode()
        path.write_bytes(secret + b"\n")
        path.chmod(0o600)
    return hmac.new(secret, b"groupmood-session|" + settings.api_token.encode(), hashlib.sha256).digest()


def _sign(key: bytes, payload: str) -> str:
    return hmac.new(key, payload.encode(), hashlib.sha256).hexdigest()


def make_cookie(key: bytes, lifetime_s: float, now: float | None = None) -> str:
    expires = int((now or time.time()) + lifetime_s)
    payload = f"v1.{expires}.{secrets.token_hex(8)}"
    return f"{payload}.{_sign(key, payload)}"


def check_cookie(key: bytes, value: str, now: float | None = None) -> Literal["ok", "expired", "forged"]:
    payload, _, signature = value.rpartition(".")
    parts = payload.split(".")
    if len(parts) != 3 or parts[0] != "v1" or not parts[1].isdigit():
        return "forged"
    if not hmac.compare_digest(_sign(key, payload), signature):
        return "forged"
    return "ok" if int(parts[1]) > (now or time.time()) else "expired"


def cookie_header(value: str, *, max_age: int, secure: bool) -> str:
    flags = f"Path=/; Max-Age={max_age}; HttpOnly; SameSite=Strict" + ("; Secure" if secure else "")
    return f"{COOKIE}={value}; {flags}"


def clear_cookie_header(*, secure: bool) -> str:
    return cookie_header("", max_age=0, secure=secure)


# ---- rate limit of failed authentications -------------------------------------------------------


class FailureLimiter:
    """Failed authentications per client IP over the last minute, in memory (per process). Used from
    the event loop only (the middleware and the async login route): no lock."""

    def __init__(self, per_minute: int, max_clients: int = LIMITER_MAX_CLIENTS) -> None:
        self.per_minute = per_minute
        self.max_clients = max_clients
        self._failures: OrderedDict[str, deque[float]] = OrderedDict()

    def _recent(self, client: str, now: float) -> deque[float]:
        times = self._failures.get(client)
        if times is None:
            return deque()
        while times and times[0] <= now - WINDOW_S:
            times.popleft()
        if not times:
            del self._failures[client]
        return times

    def retry_after(self, client: str, now: float | None = None) -> int | None:
        """Seconds until ``client`` may try again, or None when it is not limited."""
        now = time.monotonic() if now is None else now
        times = self._recent(client, now)
        if len(times) < self.per_minute:
            return None
        return max(1, int(times[-self.per_minute] + WINDOW_S - now + 0.999))

    def fail(self, client: str, now: float | None = None) -> None:
        now = time.monotonic() if now is None else now
        times = self._failures.setdefault(client, deque(maxlen=max(self.per_minute, 1)))
        times.append(now)
        self._failures.move_to_end(client)
        while len(self._failures) > self.max_clients:
            self._failures.popitem(last=False)


# ---- who is asking -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Verdict:
    """The outcome of authenticating one request: the method that passed, or why none did."""

    method: Method | None
    #: wrong credentials were offered (counts towards the rate limit)
    failed: bool = False
    #: the failed credential was a session cookie (stale after a token change, or forged)
    cookie: bool = False
    reason: str = "a valid API token is required (log in at /login, or send Authorization: Bearer TOKEN)"


def _bearer(conn: HTTPConnection) -> str | None:
    header = conn.headers.get("authorization", "")
    if header.lower().startswith("bearer "):
        return header[7:].strip()
    return conn.headers.get("x-api-token")


def token_matches(settings: Settings, supplied: str) -> bool:
    return bool(settings.api_token) and hmac.compare_digest(supplied.encode(), settings.api_token.encode())


def authenticate(conn: HTTPConnection, settings: Settings, key: bytes) -> Verdict:
    supplied = _bearer(conn)
    if supplied is None and conn.scope["type"] == "websocket":
        supplied = conn.query_params.get("token")  # robots that cannot set headers
        method: Method = "query"
    else:
        method = "bearer"
    if supplied is not None:
        if token_matches(settings, supplied):
            return Verdict(method)
        return Verdict(None, failed=True, reason="the API token is not valid")
    cookie = conn.cookies.get(COOKIE)
    if cookie:
        state = check_cookie(key, cookie)
        if state == "ok":
            return Verdict("cookie")
        if state == "expired":
            return Verdict(None, reason="the session has expired; log in again at /login")
        return Verdict(None, failed=True, cookie=True, reason="the session cookie is not valid; log in again at /login")
    return Verdict(None)


def own_origin(conn: HTTPConnection) -> str:
    scheme = {"ws": "http", "wss": "https"}.get(conn.url.scheme, conn.url.scheme)
    return f"{scheme}://{conn.headers.get('host', '')}"


def foreign_origin(conn: HTTPConnection, settings: Settings, *, required: bool) -> str | None:
    """The Origin (or Referer's origin) of a browser request when it is not this server nor an
    allowed origin; with ``required``, a request carrying neither is refused too."""
    origin = conn.headers.get("origin")
    if origin is None and conn.headers.get("referer"):
        parts = urlsplit(conn.headers["referer"])
        origin = f"{parts.scheme}://{parts.netloc}"
    if origin is None:
        return "none" if required else None
    if origin == own_origin(conn) or origin in settings.allowed_origins:
        return None
    return origin


def is_authenticated(conn: HTTPConnection) -> bool:
    """Set by AuthMiddleware: the request passed (or the server is not in token mode)."""
    return conn.scope.get("state", {}).get("auth") is not None


# ---- the middleware ------------------------------------------------------------------------------


def _is_public(path: str) -> bool:
    return path in PUBLIC_PATHS or path.startswith(PUBLIC_PREFIXES)


def _client(scope: Scope) -> str:
    client = scope.get("client")
    return str(client[0]) if client else "unknown"


class AuthMiddleware:
    """Every HTTP request and websocket passes here; see the module docstring for the rules."""

    def __init__(self, app: ASGIApp, settings: Settings, limiter: FailureLimiter) -> None:
        self.app = app
        self.settings = settings
        self.limiter = limiter
        self.key = session_key(settings) if settings.token_mode else b""

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        conn = HTTPConnection(scope)
        state = scope.setdefault("state", {})
        unsafe = scope["type"] == "http" and scope["method"] not in SAFE_METHODS
        if not self.settings.token_mode:
            state["auth"] = "open"
            # no credentials to steal, but a foreign page must not post uploads or deletes to us
            origin = foreign_origin(conn, self.settings, required=False) if unsafe else None
            if origin is not None:
                await _deny(scope, send, 403, _csrf_reason(origin, conn))
                return
            await self.app(scope, receive, send)
            return
        public = _is_public(scope["path"])
        wait = self.limiter.retry_after(_client(scope))
        if wait is not None:
            if public:
                await self.app(scope, receive, send)
                return
            reason = f"too many failed authentications from this address; try again in {wait} s"
            await _deny(scope, send, 429, reason, {"Retry-After": str(wait)})
            return
        verdict = authenticate(conn, self.settings, self.key)
        if verdict.failed and not (public and verdict.cookie):  # a stale cookie on /login is no guess
            self.limiter.fail(_client(scope))
            log.warning("failed authentication from %s on %s: %s", _client(scope), scope["path"], verdict.reason)
        if public:  # the login form checks its own Origin; logging out is harmless
            if verdict.method is not None:
                state["auth"] = verdict.method
            await self.app(scope, receive, send)
            return
        if verdict.method is None:
            headers = {"WWW-Authenticate": "Bearer"}
            if COOKIE in conn.cookies:  # stale or forged: the browser stops sending it
                headers["Set-Cookie"] = clear_cookie_header(secure=conn.url.scheme == "https")
            await _deny(scope, send, 401, verdict.reason, headers)
            return
        if verdict.method == "cookie" and (unsafe or scope["type"] == "websocket"):
            origin = foreign_origin(conn, self.settings, required=True)
            if origin is not None:
                await _deny(scope, send, 403, _csrf_reason(origin, conn))
                return
        state["auth"] = verdict.method
        await self.app(scope, receive, send)


def _csrf_reason(origin: str, conn: HTTPConnection) -> str:
    if origin == "none":
        return "a browser request that changes data must carry its Origin header; reload the page and try again"
    return (
        f"cross-site request refused: it comes from {origin}, not from {own_origin(conn)} "
        "(add that origin to GROUPMOOD_ALLOWED_ORIGINS if it is yours)"
    )


def _wants_page(scope: Scope) -> bool:
    path: str = scope["path"]
    if scope["type"] != "http" or scope["method"] != "GET" or path.startswith(API_PREFIXES):
        return False
    accept = dict(scope["headers"]).get(b"accept", b"").decode("latin-1")
    return "text/html" in accept


async def _deny(scope: Scope, send: Send, status: int, reason: str, headers: dict[str, str] | None = None) -> None:
    if scope["type"] == "websocket":  # closing before accepting: the handshake is refused
        await send({"type": "websocket.close", "code": 1008, "reason": reason[:120]})
        return
    extra = dict(headers or {})
    if status == 401 and _wants_page(scope):
        target = scope["path"] + (f"?{scope['query_string'].decode('latin-1')}" if scope["query_string"] else "")
        status, body, ctype = 303, b"", "text/plain"
        extra = {k: v for k, v in extra.items() if k == "Set-Cookie"}
        extra["Location"] = f"/login?next={quote(target, safe='')}"
    else:
        body, ctype = json.dumps({"detail": reason}).encode(), "application/json"
    raw = [(b"content-type", ctype.encode()), (b"content-length", str(len(body)).encode())]
    raw += [(k.lower().encode(), v.encode()) for k, v in extra.items()]
    await send({"type": "http.response.start", "status": status, "headers": raw})
    await send({"type": "http.response.body", "body": body})


# ---- tokens never reach the logs -----------------------------------------------------------------

_SECRET_QUERY = re.compile(r"((?:^|[?&;])(?:token|api_token|access_token)=)[^&\s\"']*", re.IGNORECASE)


class RedactTokens(logging.Filter):
    """Replaces ``token=...`` in query strings, and the token itself, in every argument of a record
    (uvicorn's access log and its websocket lines print the path with its query string)."""

    def __init__(self, token: str = "") -> None:
        super().__init__()
        self.token = token

    def redact(self, text: str) -> str:
        text = _SECRET_QUERY.sub(r"\1[redacted]", text)
        return text.replace(self.token, "[redacted]") if self.token else text

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.msg, str):
            record.msg = self.redact(record.msg)
        if isinstance(record.args, tuple):
            record.args = tuple(self.redact(a) if isinstance(a, str) else a for a in record.args)
        return True


def install_log_redaction(settings: Settings) -> None:
    """On uvicorn's loggers (the filter stays when uvicorn applies its logging config)."""
    for name in ("uvicorn.access", "uvicorn.error", "uvicorn"):
        logger = logging.getLogger(name)
        for old in [f for f in logger.filters if isinstance(f, RedactTokens)]:
            logger.removeFilter(old)
        logger.addFilter(RedactTokens(settings.api_token))


def login_target(next_url: str | None) -> str:
    """Where to go after logging in: a path on this server only (no open redirect)."""
    if not next_url or not next_url.startswith("/") or next_url.startswith("//") or "\\" in next_url:
        return "/"
    return next_url


# ---- telling the operator ----------------------------------------------------------------------


def token_file(settings: Settings) -> str:
    """Where ``Settings.ensure_token`` keeps a generated token."""
    return str(settings.data_dir / "api_token")


def token_banner(settings: Settings, *, new: bool) -> str:
    """A framed notice of token mode for the server's console, so it stands out from the log lines.

    A new token is shown once in full; afterwards ``groupmood token`` prints it again."""
    why = f"bound to {settings.host}" if settings.requires_token else "GROUPMOOD_API_TOKEN is set"
    lines = [f"Login is on ({why}): browsers log in at /login, clients send 'Authorization: Bearer TOKEN'."]
    if new:
        lines.append(f"API token: {settings.api_token}")
    where = (
        "GROUPMOOD_API_TOKEN" if settings.api_token and not new and not _from_file(settings) else token_file(settings)
    )
    lines.append(f"The token is in {where}; `groupmood token --data {settings.data_dir}` prints it again.")
    width = max(len(line) for line in lines)
    rule = "+" + "-" * (width + 2) + "+"
    return "\n".join([rule, *(f"| {line.ljust(width)} |" for line in lines), rule])


def _from_file(settings: Settings) -> bool:
    try:
        with open(token_file(settings)) as f:
            return f.read().strip() == settings.api_token
    except OSError:
        return False
