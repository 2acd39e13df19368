"""The database schema. Alembic migrations in ``migrations/`` are generated from this metadata."""

from __future__ import annotations

from datetime import UTC, datetime
from enum import StrEnum
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Text,
    false,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utcnow() -> datetime:
    """Naive UTC: SQLite keeps no time zone, so every timestamp in the database is UTC."""
    return datetime.now(UTC).replace(tzinfo=None)


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)
    type_annotation_map = {dict[str, Any]: JSON, list[Any]: JSON, datetime: DateTime()}


class RecordingStatus(StrEnum):
    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"
    LIVE = "live"


class JobStatus(StrEnum):
    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"


class Site(Base):
    """Where and when: "Museum - Hall 2", a conference talk."""

    __tablename__ = "site"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    #: the emotion model (a bundled or registered name) of the site's uploads and live streams that
    #: name none; null: the engine's default
    model: Mapped[str | None] = mapped_column(String(200))


class Robot(Base):
    __tablename__ = "robot"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class Recording(Base):
    __tablename__ = "recording"
    id: Mapped[int] = mapped_column(primary_key=True)
    title: Mapped[str] = mapped_column(String(300), default="")
    kind: Mapped[str] = mapped_column(String(10), default="upload")  # upload | live
    status: Mapped[str] = mapped_column(String(12), default=RecordingStatus.QUEUED, index=True)
    site_id: Mapped[int | None] = mapped_column(ForeignKey("site.id", ondelete="SET NULL"), index=True)
    robot_id: Mapped[int | None] = mapped_column(ForeignKey("robot.id", ondelete="SET NULL"))
    original_name: Mapped[str] = mapped_column(String(300), default="")
    source_path: Mapped[str] = mapped_column(Text, default="")
    settings: Mapped[dict[str, Any]] = mapped_column(default=dict)
    frames: Mapped[int] = mapped_column(Integer, default=0)
    fps: Mapped[float | None] = mapped_column(Float)
    width: Mapped[int] = mapped_column(Integer, default=0)
    height: Mapped[int] = mapped_column(Integer, default=0)
    decode_errors: Mapped[int] = mapped_column(Integer, default=0)
    #: frames the container announces; ``frames`` below it means the file was not read whole
    expected_frames: Mapped[int | None] = mapped_column(Integer)
    emotion: Mapped[str | None] = mapped_column(String(10))
    error: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(default=utcnow, index=True)
    finished_at: Mapped[datetime | None] = mapped_column()
    #: left out of history and site comparisons (a test stream, a rehearsal); still listed and viewable
    excluded: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())

    site: Mapped[Site | None] = relationship(lazy="joined")
    robot: Mapped[Robot | None] = relationship(lazy="joined")


class Job(Base):
    """The ledger: the source of truth for what the worker does (the queue only carries ids)."""

    __tablename__ = "job"
    id: Mapped[int] = mapped_column(primary_key=True)
    recording_id: Mapped[int] = mapped_column(ForeignKey("recording.id", ondelete="CASCADE"), index=True)
    status: Mapped[str] = mapped_column(String(12), default=JobStatus.QUEUED, index=True)
    attempt: Mapped[int] = mapped_column(Integer, default=0)
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    heartbeat_at: Mapped[datetime | None] = mapped_column()
    worker: Mapped[str | None] = mapped_column(String(100))
    error: Mapped[str | None] = mapped_column(Text)
    settings: Mapped[dict[str, Any]] = mapped_column(default=dict)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column()
    finished_at: Mapped[datetime | None] = mapped_column()


class Adaptation(Base):
    """A site adaptation (``groupmood adapt``, "Adapt to this site"): the parent model fitted to the
    site's labelled faces, scored by person-wise cross-validation, registered only if it wins.

    Its ledger columns (status, attempt, worker, heartbeat_at) are a job's: the worker claims,
    beats and finishes it as it does analysis jobs, and the reaper re-queues it when its worker dies.
    """

    __tablename__ = "adaptation"
    id: Mapped[int] = mapped_column(primary_key=True)
    site_id: Mapped[int] = mapped_column(ForeignKey("site.id", ondelete="CASCADE"), index=True)
    parent: Mapped[str] = mapped_column(String(200))  # the model adapted: a bundled or registered name
    status: Mapped[str] = mapped_column(String(12), default=JobStatus.QUEUED, index=True)
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    attempt: Mapped[int] = mapped_column(Integer, default=0)
    worker: Mapped[str | None] = mapped_column(String(100))
    heartbeat_at: Mapped[datetime | None] = mapped_column()
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column()
    finished_at: Mapped[datetime | None] = mapped_column()
    error: Mapped[str | None] = mapped_column(Text)
    log: Mapped[str] = mapped_column(Text, default="")  # its last lines, for the page and the API
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON)  # both scores, the gain, the decision
    model: Mapped[str | None] = mapped_column(String(200))  # the model it registered, if it won

    site: Mapped[Site] = relationship(lazy="joined")


class FrameChunk(Base):
    """Up to 512 consecutive analysed frames of a recording, packed (the format: ``app/db/chunks.py``).

    Keyed on (recording, chunk): a re-run or a re-sent frame replaces its chunk, so a frame is never
    stored twice. ``bins`` is the chunk's timeline summary (per 16 frames); it comes before the
    frame and face arrays so that reading it alone touches little of the row.
    """

    __tablename__ = "frame_chunk"
    recording_id: Mapped[int] = mapped_column(ForeignKey("recording.id", ondelete="CASCADE"), primary_key=True)
    chunk: Mapped[int] = mapped_column(Integer, primary_key=True)
    first_frame: Mapped[int] = mapped_column(Integer)
    last_frame: Mapped[int] = mapped_column(Integer)
    frame_count: Mapped[int] = mapped_column(Integer)
    face_count: Mapped[int] = mapped_column(Integer)
    files: Mapped[list[Any] | None] = mapped_column(JSON)  # one name per frame (image folders), else null
    bins: Mapped[bytes] = mapped_column(LargeBinary)
    frames: Mapped[bytes] = mapped_column(LargeBinary)
    faces: Mapped[bytes] = mapped_column(LargeBinary)


class SceneRow(Base):
    __tablename__ = "scene"
    recording_id: Mapped[int] = mapped_column(ForeignKey("recording.id", ondelete="CASCADE"), primary_key=True)
    number: Mapped[int] = mapped_column(Integer, primary_key=True)
    start_frame: Mapped[int] = mapped_column(Integer)
    end_frame: Mapped[int] = mapped_column(Integer)
    emotion: Mapped[str | None] = mapped_column(String(10), index=True)
    key_frame: Mapped[int] = mapped_column(Integer)
    keyframe_path: Mapped[str | None] = mapped_column(Text)
    people: Mapped[int] = mapped_column(Integer, default=0)
    mix: Mapped[dict[str, Any]] = mapped_column(default=dict)  # frame count per valence
    start_s: Mapped[float | None] = mapped_column(Float)
    end_s: Mapped[float | None] = mapped_column(Float)


class AnalysisRow(Base):
    """Every finished analysis of a recording, kept compact, so that two can be compared."""

    __tablename__ = "analysis"
    id: Mapped[int] = mapped_column(primary_key=True)
    recording_id: Mapped[int] = mapped_column(ForeignKey("recording.id", ondelete="CASCADE"), index=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    settings: Mapped[dict[str, Any]] = mapped_column(default=dict)
    emotion: Mapped[str | None] = mapped_column(String(10))
    frame_emotions: Mapped[list[Any]] = mapped_column(default=list)  # one valence or None per frame
    scenes: Mapped[list[Any]] = mapped_column(default=list)  # [{number, start_frame, end_frame, emotion}]


Index("ix_scene_emotion_recording", SceneRow.emotion, SceneRow.recording_id)


class LabelRow(Base):
    """An emotion a person (staff, a researcher) gave a frame, a face or a span of a recording.

    Labels belong to the recording, not to an analysis, so they survive re-analysis: a frame label
    names its frame; a face label its frame and the face's box (matched to the analysed faces by
    overlap); a scene or span label its first and last frame. ``label`` is one of the 7 emotions or
    one of the 3 valences.
    """

    __tablename__ = "label"
    id: Mapped[int] = mapped_column(primary_key=True)
    recording_id: Mapped[int] = mapped_column(ForeignKey("recording.id", ondelete="CASCADE"), index=True)
    kind: Mapped[str] = mapped_column(String(10))  # frame | face | span
    frame_start: Mapped[int] = mapped_column(Integer)
    frame_end: Mapped[int] = mapped_column(Integer)  # == frame_start for frame and face labels
    box_x: Mapped[int | None] = mapped_column(Integer)
    box_y: Mapped[int | None] = mapped_column(Integer)
    box_w: Mapped[int | None] = mapped_column(Integer)
    box_h: Mapped[int | None] = mapped_column(Integer)
    label: Mapped[str] = mapped_column(String(10))
    author: Mapped[str] = mapped_column(String(100), default="")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


Index("ix_label_recording_frame", LabelRow.recording_id, LabelRow.frame_start)


class WorkerRow(Base):
    """A running `groupmood worker`: where its live-stream listener is, and when it last beat."""

    __tablename__ = "worker"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)  # "host:pid", as in Job.worker
    address: Mapped[str] = mapped_column(String(300))  # host:port of its live listener
    streams: Mapped[int] = mapped_column(Integer, default=0)  # live streams it serves now
    job_id: Mapped[int | None] = mapped_column(Integer)  # the job it runs now
    started_at: Mapped[datetime] = mapped_column(default=utcnow)
    heartbeat_at: Mapped[datetime] = mapped_column(default=utcnow, index=True)
