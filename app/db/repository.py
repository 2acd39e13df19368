"""Keyword-only reads and writes. The web process writes sites, recordings and jobs; the worker's
single writer thread writes pipeline results (frames, scenes, job progress)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from datetime import datetime
from typing import Any

from sqlalchemy import delete, func, select, update
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.orm import Session

from app.db.models import (
    AnalysisRow,
    FrameRow,
    Job,
    JobStatus,
    Recording,
    RecordingStatus,
    Robot,
    SceneRow,
    Site,
    utcnow,
)


def _get_or_create(session: Session, model: type[Site] | type[Robot], name: str | None) -> Any:
    if not name or not name.strip():
        return None
    name = name.strip()
    row = session.scalar(select(model).where(model.name == name))
    if row is None:
        row = model(name=name)
        session.add(row)
        session.flush()
    return row


def get_or_create_site(session: Session, *, name: str | None) -> Site | None:
    site: Site | None = _get_or_create(session, Site, name)
    return site


def get_or_create_robot(session: Session, *, name: str | None) -> Robot | None:
    robot: Robot | None = _get_or_create(session, Robot, name)
    return robot


def create_recording(
    session: Session,
    *,
    title: str,
    kind: str,
    status: str,
    site: str | None,
    robot: str | None = None,
    original_name: str = "",
    source_path: str = "",
    settings: dict[str, Any],
) -> Recording:
    rec = Recording(
        title=title,
        kind=kind,
        status=status,
        site=get_or_create_site(session, name=site),
        robot=get_or_create_robot(session, name=robot),
        original_name=original_name,
        source_path=source_path,
        settings=settings,
    )
    session.add(rec)
    session.flush()
    return rec


def create_job(session: Session, *, recording: Recording, settings: dict[str, Any]) -> Job:
    job = Job(recording_id=recording.id, settings=settings, status=JobStatus.QUEUED)
    recording.status = RecordingStatus.QUEUED
    recording.error = None
    session.add(job)
    session.flush()
    return job


def get_recording(session: Session, *, recording_id: int) -> Recording | None:
    return session.get(Recording, recording_id)


def latest_job(session: Session, *, recording_id: int) -> Job | None:
    return session.scalar(select(Job).where(Job.recording_id == recording_id).order_by(Job.id.desc()).limit(1))


def list_recordings(
    session: Session,
    *,
    site: str | None = None,
    status: str | None = None,
    start: datetime | None = None,
    end: datetime | None = None,
    offset: int = 0,
    limit: int = 50,
) -> tuple[list[Recording], int]:
    query = select(Recording)
    if site:
        query = query.join(Site, Recording.site_id == Site.id).where(Site.name == site)
    if status:
        query = query.where(Recording.status == status)
    if start:
        query = query.where(Recording.created_at >= start)
    if end:
        query = query.where(Recording.created_at < end)
    count = session.scalar(select(func.count()).select_from(query.subquery())) or 0
    rows = session.scalars(query.order_by(Recording.created_at.desc(), Recording.id.desc()).offset(offset).limit(limit))
    return list(rows.unique()), count


def list_sites(session: Session) -> list[Site]:
    return list(session.scalars(select(Site).order_by(Site.name)))


def frames(session: Session, *, recording_id: int, start: int | None = None, end: int | None = None) -> list[FrameRow]:
    query = select(FrameRow).where(FrameRow.recording_id == recording_id)
    if start is not None:
        query = query.where(FrameRow.number >= start)
    if end is not None:
        query = query.where(FrameRow.number <= end)
    return list(session.scalars(query.order_by(FrameRow.number)))


def frame_tuples(session: Session, *, recording_id: int, start: int | None = None, end: int | None = None) -> list[Any]:
    """Like :func:`frames`, as plain rows (no ORM objects): the fast path for long recordings."""
    query = select(
        FrameRow.number,
        FrameRow.time_s,
        FrameRow.file,
        FrameRow.emotion,
        FrameRow.scene,
        FrameRow.faces,
        FrameRow.biggest_area,
    ).where(FrameRow.recording_id == recording_id)
    if start is not None:
        query = query.where(FrameRow.number >= start)
    if end is not None:
        query = query.where(FrameRow.number <= end)
    return list(session.execute(query.order_by(FrameRow.number)))


def frame_count(session: Session, *, recording_id: int) -> int:
    return session.scalar(select(func.count()).where(FrameRow.recording_id == recording_id)) or 0


def scenes(session: Session, *, recording_id: int) -> list[SceneRow]:
    return list(
        session.scalars(select(SceneRow).where(SceneRow.recording_id == recording_id).order_by(SceneRow.number))
    )


def scene(session: Session, *, recording_id: int, number: int) -> SceneRow | None:
    return session.get(SceneRow, (recording_id, number))


def scene_history(
    session: Session,
    *,
    site: str | None = None,
    start: datetime | None = None,
    end: datetime | None = None,
    emotion: str | None = None,
    offset: int = 0,
    limit: int = 500,
) -> tuple[list[tuple[SceneRow, Recording]], int]:
    query = select(SceneRow, Recording).join(Recording, SceneRow.recording_id == Recording.id)
    if site:
        query = query.join(Site, Recording.site_id == Site.id).where(Site.name == site)
    if start:
        query = query.where(Recording.created_at >= start)
    if end:
        query = query.where(Recording.created_at < end)
    if emotion:
        query = query.where(SceneRow.emotion == emotion)
    count = session.scalar(select(func.count()).select_from(query.subquery())) or 0
    rows = session.execute(
        query.order_by(Recording.created_at.desc(), SceneRow.recording_id.desc(), SceneRow.number)
        .offset(offset)
        .limit(limit)
    )
    return [(s, r) for s, r in rows.unique()], count


def analyses(session: Session, *, recording_id: int) -> list[AnalysisRow]:
    query = select(AnalysisRow).where(AnalysisRow.recording_id == recording_id).order_by(AnalysisRow.id.desc())
    return list(session.scalars(query))


def delete_recording(session: Session, *, recording: Recording) -> None:
    rid = recording.id
    session.execute(delete(AnalysisRow).where(AnalysisRow.recording_id == rid))
    session.execute(delete(FrameRow).where(FrameRow.recording_id == rid))
    session.execute(delete(SceneRow).where(SceneRow.recording_id == rid))
    session.execute(delete(Job).where(Job.recording_id == rid))
    session.delete(recording)


# ---- pipeline results (the worker's writer) ---------------------------------------------------


def upsert_frames(session: Session, *, recording_id: int, rows: Sequence[dict[str, Any]]) -> None:
    """Insert or overwrite frames keyed on (recording, number): a re-run never duplicates a frame."""
    if not rows:
        return
    values = [{"recording_id": recording_id, **r} for r in rows]
    if session.bind is not None and session.bind.dialect.name == "sqlite":
        stmt = sqlite_insert(FrameRow).values(values)
        cols = {c: stmt.excluded[c] for c in ("time_s", "file", "emotion", "scene", "biggest_area", "faces")}
        session.execute(stmt.on_conflict_do_update(index_elements=["recording_id", "number"], set_=cols))
        return
    for v in values:  # portable fallback for other databases
        session.merge(FrameRow(**v))


def set_frame_scenes(session: Session, *, recording_id: int, spans: Iterable[tuple[int, int, int]]) -> None:
    for number, start, end in spans:
        session.execute(
            update(FrameRow)
            .where(FrameRow.recording_id == recording_id, FrameRow.number.between(start, end))
            .values(scene=number)
        )


def replace_scenes(session: Session, *, recording_id: int, rows: Sequence[dict[str, Any]]) -> None:
    session.execute(delete(SceneRow).where(SceneRow.recording_id == recording_id))
    session.add_all(SceneRow(recording_id=recording_id, **r) for r in rows)


def delete_frames(session: Session, *, recording_id: int, after: int = 0) -> None:
    session.execute(delete(FrameRow).where(FrameRow.recording_id == recording_id, FrameRow.number > after))


def claim_job(session: Session, *, job_id: int, worker: str, stale_before: datetime) -> Job | None:
    """Mark a job running for this worker, if it is queued or its worker is gone. Atomic."""
    now = utcnow()
    result = session.execute(
        update(Job)
        .where(
            Job.id == job_id,
            (Job.status == JobStatus.QUEUED)
            | ((Job.status == JobStatus.RUNNING) & ((Job.heartbeat_at.is_(None)) | (Job.heartbeat_at < stale_before))),
        )
        .values(
            status=JobStatus.RUNNING,
            attempt=Job.attempt + 1,
            worker=worker,
            heartbeat_at=now,
            started_at=now,
            progress=0.0,
            error=None,
        )
    )
    if result.rowcount != 1:  # type: ignore[attr-defined]
        return None
    job = session.get(Job, job_id)
    if job is not None:
        session.refresh(job)
    return job


def heartbeat(session: Session, *, job_id: int, worker: str, progress: float | None = None) -> None:
    values: dict[str, Any] = {"heartbeat_at": utcnow()}
    if progress is not None:
        values["progress"] = progress
    session.execute(update(Job).where(Job.id == job_id, Job.worker == worker).values(**values))


def jobs_to_reap(session: Session, *, stale_before: datetime) -> list[Job]:
    return list(
        session.scalars(
            select(Job).where(
                Job.status == JobStatus.RUNNING,
                (Job.heartbeat_at.is_(None)) | (Job.heartbeat_at < stale_before),
            )
        )
    )


def running_jobs(session: Session) -> list[Job]:
    return list(session.scalars(select(Job).where(Job.status == JobStatus.RUNNING)))


def queued_jobs(session: Session) -> list[Job]:
    return list(session.scalars(select(Job).where(Job.status == JobStatus.QUEUED)))
