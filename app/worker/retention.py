"""Retention: recordings older than ``retention_days`` are deleted, rows and files together.

The worker runs the sweep at start and every ``retention_every_s``; rows go through the writer
(the single writer), then the files: the uploaded video and the key frames. Recordings still
queued, running or live are left for a later sweep.
"""

from __future__ import annotations

import logging
import shutil
import threading
from datetime import timedelta
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db import repository as repo
from app.db.models import Recording, RecordingStatus, utcnow
from app.settings import Settings
from app.worker.runtime import WorkerContext

log = logging.getLogger("groupmood.retention")

BUSY = (RecordingStatus.QUEUED, RecordingStatus.RUNNING, RecordingStatus.LIVE)


def delete_expired(session: Session, *, retention_days: float) -> list[tuple[int, str]]:
    """Delete the rows of every recording past its retention; returns (id, video path) of each."""
    before = utcnow() - timedelta(days=retention_days)
    query = select(Recording).where(Recording.created_at < before, Recording.status.not_in(BUSY))
    gone = []
    for rec in session.scalars(query).all():
        gone.append((rec.id, rec.source_path))
        repo.delete_recording(session, recording=rec)
    return gone


def remove_files(settings: Settings, recording_id: int, source_path: str) -> None:
    """The recording's key frames, and its video when it lies in the uploads folder."""
    source = Path(source_path) if source_path else None
    if source is not None and settings.uploads_dir.resolve() in source.resolve().parents:
        source.unlink(missing_ok=True)
    shutil.rmtree(settings.keyframes_dir / str(recording_id), ignore_errors=True)


def sweep(ctx: WorkerContext) -> list[int]:
    days = ctx.settings.retention_days
    if days <= 0:
        return []
    gone = ctx.writer.call(delete_expired, retention_days=days)
    for recording_id, source_path in gone:
        remove_files(ctx.settings, recording_id, source_path)
    if gone:
        log.info("retention: deleted %s recording(s) older than %g days: %s", len(gone), days, [g[0] for g in gone])
    return [g[0] for g in gone]


def start_retention(ctx: WorkerContext) -> threading.Thread | None:
    """The periodic sweep (none when ``retention_days`` is 0: recordings are kept forever)."""
    if ctx.settings.retention_days <= 0:
        return None

    def loop() -> None:
        while True:
            try:
                sweep(ctx)
            except Exception:
                log.exception("retention sweep failed")
            if ctx.stop.wait(ctx.settings.retention_every_s):
                return

    thread = threading.Thread(target=loop, name="retention", daemon=True)
    thread.start()
    return thread
