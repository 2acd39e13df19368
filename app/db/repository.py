"""Keyword-only reads and writes. The web process writes sites, recordings, jobs and staff labels;
the worker's single writer thread writes pipeline results (frames, scenes, job progress)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from datetime import datetime
from typing import Any

import numpy as np
from sqlalchemy import Row, delete, func, select, update
from sqlalchemy.orm import Session, defer

from app.db import chunks
from app.db.chunks import Packed
from app.db.models import (
    Adaptation,
    AnalysisRow,
    FrameChunk,
    Job,
    JobStatus,
    LabelRow,
    Recording,
    RecordingStatus,
    Robot,
    SceneRow,
    Site,
    utcnow,
)
from app.pipeline.labels import StaffLabel, iou
from app.pipeline.people import PeopleBuilder, Person
from app.pipeline.types import FrameResult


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


def latest_jobs(session: Session, *, recording_ids: Sequence[int]) -> dict[int, Job]:
    """The latest job of each of ``recording_ids`` (one query for a page of recordings, not one each)."""
    if not recording_ids:
        return {}
    newest = (
        select(func.max(Job.id).label("id")).where(Job.recording_id.in_(recording_ids)).group_by(Job.recording_id)
    ).subquery()
    return {job.recording_id: job for job in session.scalars(select(Job).join(newest, Job.id == newest.c.id))}


def scene_counts_of(session: Session, *, recording_ids: Sequence[int]) -> dict[int, list[Row[Any]]]:
    """The counts (``mix``, ``people``) of each of ``recording_ids``' scenes, in order: one query for
    a page of recordings, and plain rows, not scene objects (a list needs no more of them)."""
    found: dict[int, list[Row[Any]]] = {rid: [] for rid in recording_ids}
    if recording_ids:
        query = select(SceneRow.recording_id, SceneRow.mix, SceneRow.people)
        query = query.where(SceneRow.recording_id.in_(recording_ids))
        for row in session.execute(query.order_by(SceneRow.recording_id, SceneRow.number)):
            found[row.recording_id].append(row)
    return found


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


def _chunk_range(query: Any, start: int | None, end: int | None) -> Any:
    if start is not None:
        query = query.where(FrameChunk.chunk >= chunks.chunk_of(max(1, start)))
    if end is not None:
        query = query.where(FrameChunk.chunk <= chunks.chunk_of(max(1, end)))
    return query


def frames(session: Session, *, recording_id: int, start: int | None = None, end: int | None = None) -> Packed:
    """Frames start..end (inclusive, 1-based; None: open), decoded from their chunks."""
    query = select(FrameChunk.frames, FrameChunk.faces, FrameChunk.files).where(FrameChunk.recording_id == recording_id)
    rows = session.execute(_chunk_range(query, start, end).order_by(FrameChunk.chunk))
    return chunks.select(chunks.concat(chunks.unpack(*row) for row in rows), start, end)


def iter_frames(
    session: Session,
    *,
    recording_id: int,
    start: int | None = None,
    end: int | None = None,
    chunks_per_read: int = 8,
) -> Iterator[Packed]:
    """Frames start..end a few chunks at a time: memory stays flat however long the recording is."""
    after = -1 if start is None else chunks.chunk_of(max(1, start)) - 1
    while True:
        query = select(FrameChunk.chunk, FrameChunk.frames, FrameChunk.faces, FrameChunk.files).where(
            FrameChunk.recording_id == recording_id, FrameChunk.chunk > after
        )
        rows = list(session.execute(_chunk_range(query, None, end).order_by(FrameChunk.chunk).limit(chunks_per_read)))
        if not rows:
            return
        after = rows[-1][0]
        yield chunks.select(chunks.concat(chunks.unpack(*row[1:]) for row in rows), start, end)


def iter_results(session: Session, *, recording_id: int) -> Iterator[tuple[FrameResult, int]]:
    """Every stored frame as the engine's FrameResult, with its scene number, in frame order."""
    spans = scene_spans(session, recording_id=recording_id)
    for packed in iter_frames(session, recording_id=recording_id):
        scenes = chunks.scene_numbers(packed.frames["number"], spans).tolist()
        for i in range(len(packed)):
            yield chunks.frame_result(packed, i), scenes[i]


def people(session: Session, *, recording_id: int) -> list[Person]:
    """The recording's people, built from its stored frames as the engine builds them for the JSON."""
    builder = PeopleBuilder()
    for frame, scene_number in iter_results(session, recording_id=recording_id):
        builder.add(frame, scene_number)
    return builder.people()


def frame_bins(session: Session, *, recording_id: int, start: int, end: int) -> list[tuple[int, bytes]]:
    """The stored summaries (chunk, bins) of the chunks holding frames start..end."""
    query = select(FrameChunk.chunk, FrameChunk.bins).where(FrameChunk.recording_id == recording_id)
    return [(c, b) for c, b in session.execute(_chunk_range(query, start, end).order_by(FrameChunk.chunk))]


def frame_count(session: Session, *, recording_id: int) -> int:
    return session.scalar(select(func.sum(FrameChunk.frame_count)).where(FrameChunk.recording_id == recording_id)) or 0


def last_frame(session: Session, *, recording_id: int) -> int:
    return session.scalar(select(func.max(FrameChunk.last_frame)).where(FrameChunk.recording_id == recording_id)) or 0


def scene_spans(session: Session, *, recording_id: int) -> list[tuple[int, int, int]]:
    """(number, start_frame, end_frame) of each scene, in frame order: a frame's scene comes from here."""
    query = select(SceneRow.number, SceneRow.start_frame, SceneRow.end_frame).where(
        SceneRow.recording_id == recording_id
    )
    return [(n, s, e) for n, s, e in session.execute(query.order_by(SceneRow.start_frame))]


def scenes(session: Session, *, recording_id: int) -> list[SceneRow]:
    return list(
        session.scalars(select(SceneRow).where(SceneRow.recording_id == recording_id).order_by(SceneRow.number))
    )


def count_scenes(session: Session, *, recording_id: int) -> int:
    query = select(func.count()).select_from(SceneRow).where(SceneRow.recording_id == recording_id)
    return session.scalar(query) or 0


def scene(session: Session, *, recording_id: int, number: int) -> SceneRow | None:
    return session.get(SceneRow, (recording_id, number))


def analyses(session: Session, *, recording_id: int, frame_emotions: bool = True) -> list[AnalysisRow]:
    """Newest first; without ``frame_emotions`` their per-frame lists are not loaded (not touched either)."""
    query = select(AnalysisRow).where(AnalysisRow.recording_id == recording_id).order_by(AnalysisRow.id.desc())
    if not frame_emotions:
        query = query.options(defer(AnalysisRow.frame_emotions, raiseload=True))
    return list(session.scalars(query))


#: a recording the worker is writing (its job running, its stream live) is never deleted
WRITING = (RecordingStatus.RUNNING, RecordingStatus.LIVE)


def lock_idle_recording(session: Session, *, recording_id: int) -> bool:
    """Begin the deletion of a recording the worker is not writing; False when it is (or is gone).

    Call it first in the transaction: its jobs that are not running go (a queued job can no longer
    be claimed), then a guarded write takes the recording's row, so a job the worker claimed an
    instant before is seen (PostgreSQL re-reads the row; SQLite's first write waits for the lock).
    The order, jobs then recording, is the worker's own when it claims a job (no deadlock).
    """
    session.execute(delete(Job).where(Job.recording_id == recording_id, Job.status != JobStatus.RUNNING))
    locked = session.execute(
        update(Recording)
        .where(Recording.id == recording_id, Recording.status.not_in(WRITING))
        .values(status=Recording.status)
    )
    return locked.rowcount == 1  # type: ignore[attr-defined]


def delete_recording(session: Session, *, recording: Recording) -> None:
    rid = recording.id
    session.execute(delete(LabelRow).where(LabelRow.recording_id == rid))
    session.execute(delete(AnalysisRow).where(AnalysisRow.recording_id == rid))
    session.execute(delete(LabelRow).where(LabelRow.recording_id == rid))
    session.execute(delete(FrameChunk).where(FrameChunk.recording_id == rid))
    session.execute(delete(SceneRow).where(SceneRow.recording_id == rid))
    session.execute(delete(Job).where(Job.recording_id == rid))
    session.delete(recording)


# ---- staff labels (written by the web process; they belong to the recording, not to an analysis) --


def staff_label(row: LabelRow) -> StaffLabel:
    box = None
    if row.box_x is not None and row.box_y is not None and row.box_w is not None and row.box_h is not None:
        box = (row.box_x, row.box_y, row.box_w, row.box_h)
    return StaffLabel(row.kind, row.frame_start, row.frame_end, row.label, box, row.author)


def labels(session: Session, *, recording_id: int) -> list[LabelRow]:
    """In the order they were given (of two labels of one frame, the later counts)."""
    return list(session.scalars(select(LabelRow).where(LabelRow.recording_id == recording_id).order_by(LabelRow.id)))


def count_labels(session: Session, *, recording_id: int) -> int:
    query = select(func.count()).select_from(LabelRow).where(LabelRow.recording_id == recording_id)
    return session.scalar(query) or 0


def add_label(session: Session, *, recording_id: int, label: StaffLabel, same_face_iou: float) -> tuple[LabelRow, int]:
    """Store a label; one its author gave the same target before (the frame, the span, or a face
    whose box overlaps by ``same_face_iou``) is replaced. Returns the row and how many it replaced."""
    query = select(LabelRow).where(
        LabelRow.recording_id == recording_id,
        LabelRow.kind == label.kind,
        LabelRow.frame_start == label.frame_start,
        LabelRow.frame_end == label.frame_end,
        LabelRow.author == label.author,
    )
    replaced = 0
    for old in session.scalars(query):
        old_box = staff_label(old).box
        if label.box is None or (old_box is not None and iou(label.box, old_box) >= same_face_iou):
            session.delete(old)
            replaced += 1
    x, y, w, h = label.box if label.box is not None else (None, None, None, None)
    row = LabelRow(
        recording_id=recording_id,
        kind=label.kind,
        frame_start=label.frame_start,
        frame_end=label.frame_end,
        box_x=x,
        box_y=y,
        box_w=w,
        box_h=h,
        label=label.label,
        author=label.author,
    )
    session.add(row)
    session.flush()
    return row, replaced


def delete_label(session: Session, *, recording_id: int, label_id: int) -> bool:
    result = session.execute(delete(LabelRow).where(LabelRow.recording_id == recording_id, LabelRow.id == label_id))
    return bool(result.rowcount)  # type: ignore[attr-defined]


def delete_labels(session: Session, *, recording_id: int) -> int:
    result = session.execute(delete(LabelRow).where(LabelRow.recording_id == recording_id))
    return int(result.rowcount)  # type: ignore[attr-defined]


# ---- pipeline results (the worker's writer) ---------------------------------------------------


def upsert_frames(session: Session, *, recording_id: int, rows: Sequence[FrameResult | dict[str, Any]]) -> None:
    """Store frames (results, or dicts in the JSON shape); a frame already stored is replaced, never
    duplicated: each chunk row is read, merged and written back whole."""
    if not rows:
        return
    results = [r if isinstance(r, FrameResult) else chunks.result_from_document(r) for r in rows]
    packed = chunks.pack(sorted(results, key=lambda r: r.number))
    numbers = packed.frames["number"]
    for c in np.unique((numbers - 1) // chunks.FRAMES_PER_CHUNK).tolist():
        part = chunks.select(packed, c * chunks.FRAMES_PER_CHUNK + 1, (c + 1) * chunks.FRAMES_PER_CHUNK)
        row = session.get(FrameChunk, (recording_id, c))
        if row is not None:
            part = chunks.merge(chunks.unpack(row.frames, row.faces, row.files), part)
        else:
            row = FrameChunk(recording_id=recording_id, chunk=c)
            session.add(row)
        row.first_frame = int(part.frames["number"][0])
        row.last_frame = int(part.frames["number"][-1])
        row.frame_count = len(part)
        row.face_count = len(part.faces)
        row.files = list(part.files) if part.files else None
        row.bins = chunks.to_bytes(chunks.summarise(part, c))
        row.frames = chunks.to_bytes(part.frames)
        row.faces = chunks.to_bytes(part.faces)
    session.flush()


def replace_scenes(session: Session, *, recording_id: int, rows: Sequence[dict[str, Any]]) -> None:
    session.execute(delete(SceneRow).where(SceneRow.recording_id == recording_id))
    session.add_all(SceneRow(recording_id=recording_id, **r) for r in rows)


def delete_frames(session: Session, *, recording_id: int) -> None:
    session.execute(delete(FrameChunk).where(FrameChunk.recording_id == recording_id))


#: the ledgers the worker claims from and the reaper watches: analysis jobs and site adaptations
#: (the same columns: status, attempt, progress, worker, heartbeat_at, error, started_at)
Ledger = type[Job] | type[Adaptation]


def claim_job(
    session: Session, *, job_id: int, worker: str, stale_before: datetime, table: Ledger = Job
) -> Job | Adaptation | None:
    """Mark a job (of ``table``) running for this worker, if it is queued or its worker is gone. Atomic."""
    now = utcnow()
    result = session.execute(
        update(table)
        .where(
            table.id == job_id,
            (table.status == JobStatus.QUEUED)
            | (
                (table.status == JobStatus.RUNNING)
                & ((table.heartbeat_at.is_(None)) | (table.heartbeat_at < stale_before))
            ),
        )
        .values(
            status=JobStatus.RUNNING,
            attempt=table.attempt + 1,
            worker=worker,
            heartbeat_at=now,
            started_at=now,
            progress=0.0,
            error=None,
        )
    )
    if result.rowcount != 1:  # type: ignore[attr-defined]
        return None
    job: Job | Adaptation | None = session.get(table, job_id)  # type: ignore[assignment]
    if job is not None:
        session.refresh(job)
    return job


def heartbeat(
    session: Session, *, job_id: int, worker: str, progress: float | None = None, table: Ledger = Job
) -> None:
    values: dict[str, Any] = {"heartbeat_at": utcnow()}
    if progress is not None:
        values["progress"] = progress
    session.execute(update(table).where(table.id == job_id, table.worker == worker).values(**values))


def jobs_to_reap(session: Session, *, stale_before: datetime, table: Ledger = Job) -> list[Any]:
    return list(
        session.scalars(
            select(table).where(
                table.status == JobStatus.RUNNING,
                (table.heartbeat_at.is_(None)) | (table.heartbeat_at < stale_before),
            )
        )
    )


def running_jobs(session: Session, *, table: Ledger = Job) -> list[Any]:
    return list(session.scalars(select(table).where(table.status == JobStatus.RUNNING)))


def queued_jobs(session: Session, *, table: Ledger = Job) -> list[Any]:
    return list(session.scalars(select(table).where(table.status == JobStatus.QUEUED)))
