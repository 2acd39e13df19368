"""The web side of the live engine: pick a live worker from the registry and connect to its TCP
listener, authenticated with the shared secret (no model imports: safe in the web process)."""

from __future__ import annotations

import os
import socket
from multiprocessing import AuthenticationError
from multiprocessing.connection import Client, Connection
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from app.settings import Settings
from app.worker.registry import live_workers


class NoWorker(OSError):
    """No analysis worker could take the stream; the message says why and what to do."""


def key_path(settings: Settings) -> Path:
    return settings.data_dir / "live.key"


def read_key(settings: Settings) -> bytes:
    """The shared secret: GROUPMOOD_LIVE_SECRET, else the key file the first worker wrote."""
    if settings.live_secret:
        return settings.live_secret.encode()
    try:
        return key_path(settings).read_bytes()
    except FileNotFoundError:
        raise NoWorker(
            f"no live-stream secret: set GROUPMOOD_LIVE_SECRET to the same value on every web and worker "
            f"process (or share DATA_DIR, where a worker writes {key_path(settings)})"
        ) from None


def ensure_key(settings: Settings) -> bytes:
    """The worker side: the secret, creating the key file when none is set and none exists yet
    (exclusively: workers sharing DATA_DIR must agree on one key)."""
    if settings.live_secret:
        return settings.live_secret.encode()
    path = key_path(settings)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        return path.read_bytes()
    with os.fdopen(fd, "wb") as f:
        f.write(os.urandom(32))
    return path.read_bytes()


def split_address(address: str) -> tuple[str, int]:
    host, _, port = address.rpartition(":")
    return host.strip("[]"), int(port)


def no_delay(conn: Connection) -> Connection:
    """Send each message at once. A connection writes a message bigger than 16 KB (a frame's JPEG)
    as two sends, its length and then its bytes; with Nagle's algorithm on, the second waits for the
    peer to acknowledge the first, which a delayed ACK holds back up to 40 ms: every live answer
    then took 40 ms longer than its work, and a 30 fps stream never caught up."""
    with socket.socket(fileno=os.dup(conn.fileno())) as sock:  # the same socket, through its own fd
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return conn


def connect(settings: Settings, address: str) -> Connection:
    """One connection per stream, to the worker listening at ``address`` ("host:port")."""
    return no_delay(Client(split_address(address), family="AF_INET", authkey=read_key(settings)))


def addresses(settings: Settings, session: Session) -> list[str]:
    return [w.address for w in live_workers(session, fresh_s=settings.worker_stale_s)]


def open_stream(settings: Settings, sessions: sessionmaker[Session]) -> Connection:
    """Connect to the least busy live worker; a worker that does not answer is skipped."""
    with sessions() as session:
        candidates = addresses(settings, session)
    if not candidates:
        raise NoWorker("no analysis worker is running (start `groupmood worker`, or use `groupmood serve`)")
    errors = []
    for address in candidates:
        try:
            return connect(settings, address)
        except AuthenticationError:
            errors.append(f"{address}: wrong secret (GROUPMOOD_LIVE_SECRET differs)")
        except (OSError, EOFError) as exc:
            if isinstance(exc, NoWorker):
                raise
            errors.append(f"{address}: {exc}")
    raise NoWorker("no analysis worker is reachable: " + "; ".join(errors))


def ping(settings: Settings, session: Session) -> dict[str, Any] | None:
    """The first live worker's answer to a ping (with how many are live), or None when none answers."""
    candidates = addresses(settings, session)
    for address in candidates:
        try:
            conn = connect(settings, address)
        except (OSError, EOFError, AuthenticationError):
            continue
        try:
            conn.send({"type": "ping"})
            if conn.poll(2.0):
                answer: dict[str, Any] = conn.recv()
                return {**answer, "workers": len(candidates)}
        except (OSError, EOFError):
            continue
        finally:
            conn.close()
    return None
