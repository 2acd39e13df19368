"""The web side of the live engine's local socket (no model imports: safe in the web process)."""

from __future__ import annotations

from multiprocessing.connection import Client, Connection
from pathlib import Path
from typing import Any

from app.settings import Settings


def key_path(settings: Settings) -> Path:
    return settings.data_dir / "live.key"


def read_key(settings: Settings) -> bytes:
    return key_path(settings).read_bytes()


def connect(settings: Settings) -> Connection:
    """The web side: one connection per stream."""
    return Client(str(settings.live_socket), family="AF_UNIX", authkey=read_key(settings))


def ping(settings: Settings) -> dict[str, Any] | None:
    """The worker's answer to a ping, or None when no worker listens."""
    try:
        conn = connect(settings)
    except (OSError, EOFError):
        return None
    try:
        conn.send({"type": "ping"})
        if conn.poll(2.0):
            answer: dict[str, Any] = conn.recv()
            return answer
        return None
    except (OSError, EOFError):
        return None
    finally:
        conn.close()
