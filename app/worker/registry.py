"""The worker registry: each `groupmood worker` records where its live-stream listener is and
beats every HEARTBEAT_S; web processes pick a live worker for each new stream from it.

No model imports: the web process reads it too.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from datetime import timedelta

from sqlalchemy import delete, select, update
from sqlalchemy.orm import Session

from app.db.models import WorkerRow, utcnow

log = logging.getLogger("groupmood.registry")


def register(session: Session, *, name: str, address: str) -> None:
    """Insert or refresh this worker's row (a restarted process with the same name replaces it)."""
    session.execute(delete(WorkerRow).where(WorkerRow.name == name))
    session.add(WorkerRow(name=name, address=address, streams=0))


def beat(session: Session, *, name: str, address: str, streams: int, job_id: int | None) -> None:
    values = {"heartbeat_at": utcnow(), "streams": streams, "job_id": job_id}
    if session.execute(update(WorkerRow).where(WorkerRow.name == name).values(**values)).rowcount == 0:  # type: ignore[attr-defined]
        session.add(WorkerRow(name=name, address=address, **values))  # removed as stale while we paused


def unregister(session: Session, *, name: str) -> None:
    session.execute(delete(WorkerRow).where(WorkerRow.name == name))


def forget_stale(session: Session, *, older_than_s: float) -> int:
    """Drop the rows of workers that stopped beating (killed, or their machine went away)."""
    cutoff = utcnow() - timedelta(seconds=older_than_s)
    result = session.execute(delete(WorkerRow).where(WorkerRow.heartbeat_at < cutoff))
    return int(result.rowcount)  # type: ignore[attr-defined]


def live_workers(session: Session, *, fresh_s: float) -> list[WorkerRow]:
    """Workers that beat in the last ``fresh_s`` seconds, the least busy first."""
    cutoff = utcnow() - timedelta(seconds=fresh_s)
    query = (
        select(WorkerRow)
        .where(WorkerRow.heartbeat_at >= cutoff)
        .order_by(WorkerRow.streams, WorkerRow.job_id.is_not(None), WorkerRow.heartbeat_at.desc())
    )
    return list(session.scalars(query))


def start_beating(
    call: Callable[..., object],
    *,
    name: str,
    address: str,
    every_s: float,
    state: Callable[[], tuple[int, int | None]],
    stop: threading.Event,
) -> threading.Thread:
    """Beat from a thread until ``stop``; ``call`` runs a function in a transaction (the writer)."""

    def loop() -> None:
        while not stop.wait(every_s):
            streams, job_id = state()
            try:
                call(beat, name=name, address=address, streams=streams, job_id=job_id)
            except Exception:  # a missed beat is not fatal; the next one may pass
                log.exception("worker heartbeat failed")

    thread = threading.Thread(target=loop, name="registry", daemon=True)
    thread.start()
    return thread
