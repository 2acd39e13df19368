"""Connections that cannot be held open: uvicorn's HTTP protocol with a deadline for a request's
line and headers (a connection that sends nothing, or never finishes its headers, is cut with 408)
and a cap on the connections one client address holds at once (past it: 503 and closed).

uvicorn itself only times out idle keep-alive connections; the request body and the websocket
have their own time-outs (app/api/upload.py, app/api/routes/stream.py)."""

from __future__ import annotations

import asyncio
import json
import logging
import time
import weakref
from collections import defaultdict
from typing import Any

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from app.settings import Settings

log = logging.getLogger("groupmood.connections")

#: one warning per client address in this many seconds (a flood is one line, not thousands)
WARN_EVERY_S = 60.0


def _response(status: str, reason: str) -> bytes:
    body = json.dumps({"detail": reason}).encode()
    head = (
        f"HTTP/1.1 {status}\r\ncontent-type: application/json\r\ncontent-length: {len(body)}\r\n"
        "connection: close\r\nx-content-type-options: nosniff\r\n\r\n"
    )
    return head.encode() + body


class ClientConnections:
    """The open transports of each client address (whichever protocol owns them now: a websocket
    upgrade hands the transport to another protocol, so transports are counted, not protocols)."""

    def __init__(self) -> None:
        self._open: dict[str, weakref.WeakSet[asyncio.Transport]] = defaultdict(weakref.WeakSet)
        self._warned: dict[str, float] = {}

    def add(self, client: str, transport: asyncio.Transport, limit: int) -> bool:
        """Count ``transport`` for ``client``; False (not counted) if the client is at ``limit``."""
        live = self._open[client]
        for closed in [t for t in live if t.is_closing()]:
            live.discard(closed)
        if len(live) >= limit:
            return False
        live.add(transport)
        return True

    def should_warn(self, client: str) -> bool:
        now = time.monotonic()
        if now - self._warned.get(client, -WARN_EVERY_S) < WARN_EVERY_S:
            return False
        self._warned[client] = now
        return True


def guarded_protocol(settings: Settings) -> type[HttpToolsProtocol]:
    """uvicorn's httptools protocol with :class:`ClientConnections` and the header deadline."""
    clients = ClientConnections()
    header_timeout = settings.header_timeout_s
    limit = settings.max_connections_per_client
    too_slow = _response(
        "408 Request Timeout",
        f"the request line and headers did not arrive within {header_timeout:g} s (GROUPMOOD_HEADER_TIMEOUT_S)",
    )
    too_many = _response(
        "503 Service Unavailable",
        f"this address already holds {limit} connections (GROUPMOOD_MAX_CONNECTIONS_PER_CLIENT); close some",
    )

    class GuardedProtocol(HttpToolsProtocol):
        _header_timer: asyncio.TimerHandle | None = None

        def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
            super().connection_made(transport)
            client = self.client[0] if self.client else "unknown"
            if not clients.add(client, transport, limit):
                if clients.should_warn(client):
                    log.warning("%s holds %s connections already; refusing more (503)", client, limit)
                transport.write(too_many)
                transport.close()
                return
            self._arm_header_timer()

        def on_message_begin(self) -> None:  # the next request on a kept-alive connection
            super().on_message_begin()
            if self._header_timer is None:
                self._arm_header_timer()

        def on_headers_complete(self) -> None:
            self._cancel_header_timer()
            super().on_headers_complete()

        def connection_lost(self, exc: Exception | None) -> None:
            self._cancel_header_timer()
            super().connection_lost(exc)

        def _arm_header_timer(self) -> None:
            self._header_timer = self.loop.call_later(header_timeout, self._headers_too_slow)

        def _cancel_header_timer(self) -> None:
            if self._header_timer is not None:
                self._header_timer.cancel()
                self._header_timer = None

        def _headers_too_slow(self) -> None:
            self._header_timer = None
            if not self.transport.is_closing():
                self.transport.write(too_slow)
                self.transport.close()

    return GuardedProtocol


def server_options(settings: Settings) -> dict[str, Any]:
    """uvicorn.Config's options for connections: the guarded protocol, forwarded headers only from
    the proxies the operator names (``trusted_proxies``), and the websocket's message size."""
    return {
        "http": guarded_protocol(settings),
        "proxy_headers": bool(settings.trusted_proxies),
        "forwarded_allow_ips": ",".join(settings.trusted_proxies) or None,
        "ws_max_size": settings.ws_max_message_bytes,
    }
