"""Engine results -> database rows (used by the writer thread only)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sqlalchemy.orm import Session

from app.db import repository as repo
from app.db.models import AnalysisRow, Job, JobStatus, Recording, RecordingStatus, utcnow
from app.pipeline.scenes import count_people
from app.pipeline.types import EMOTIONS, VALENCES, Analysis, FrameResult, Scene


def scene_row(scene: Scene, frames: Sequence[FrameResult], keyframe_path: str | None) -> dict[str, Any]:
    """The scene's row; ``mix`` holds its frames per valence (and ``none``) and, under ``labels``,
    its face readings per label: the counts its shares are derived from (app/pipeline/shares.py)."""
    mix: dict[str, Any] = dict.fromkeys([*(str(v) for v in VALENCES), "none"], 0)
    labels = dict.fromkeys(EMOTIONS, 0)
    for i in range(scene.start_frame - 1, scene.end_frame):
        f = frames[i]
        mix["none" if f.emotion is None else str(f.emotion)] += 1
        for face in f.faces:
            labels[face.label] += 1
    mix["labels"] = labels
    people = count_people(frames[i] for i in range(scene.start_frame - 1, scene.end_frame))
    first, last = frames[scene.start_frame - 1], frames[scene.end_frame - 1]
    return {
        "number": scene.number,
        "start_frame": scene.start_frame,
        "end_frame": scene.end_frame,
        "emotion": None if scene.emotion is None else str(scene.emotion),
        "key_frame": scene.key_frame,
        "keyframe_path": keyframe_path,
        "people": people,
        "mix": mix,
        "start_s": first.time_s,
        "end_s": last.time_s,
    }


def write_frames(
    session: Session,
    *,
    recording_id: int,
    rows: Sequence[FrameResult],
    job_id: int | None = None,
    worker: str | None = None,
    progress: float | None = None,
    frames: int | None = None,
) -> None:
    repo.upsert_frames(session, recording_id=recording_id, rows=rows)
    if job_id is not None and worker is not None:
        repo.heartbeat(session, job_id=job_id, worker=worker, progress=progress)
    if frames is not None:
        rec = session.get(Recording, recording_id)
        if rec is not None:
            rec.frames = frames


def write_analysis(
    session: Session, *, recording_id: int, analysis: Analysis, keyframes: dict[int, str], job_id: int | None
) -> None:
    """Scenes (frames take their scene numbers from them), the video emotion and the job's end, in one
    transaction."""
    repo.replace_scenes(
        session,
        recording_id=recording_id,
        rows=[scene_row(s, analysis.frames, keyframes.get(s.number)) for s in analysis.scenes],
    )
    rec = session.get(Recording, recording_id)
    assert rec is not None
    src = analysis.source
    rec.frames, rec.fps, rec.width, rec.height = src.frames, src.fps, src.width, src.height
    rec.decode_errors, rec.expected_frames = src.decode_errors, src.expected_frames
    rec.emotion = None if analysis.emotion is None else str(analysis.emotion)
    rec.settings = {**rec.settings, **analysis.settings}  # the settings actually used, defaults resolved
    rec.status, rec.error, rec.finished_at = RecordingStatus.DONE, None, utcnow()
    session.add(
        AnalysisRow(
            recording_id=recording_id,
            settings=dict(rec.settings),
            emotion=rec.emotion,
            frame_emotions=[None if f.emotion is None else str(f.emotion) for f in analysis.frames],
            scenes=[
                {
                    "number": s.number,
                    "start_frame": s.start_frame,
                    "end_frame": s.end_frame,
                    "emotion": None if s.emotion is None else str(s.emotion),
                }
                for s in analysis.scenes
            ],
        )
    )
    if job_id is not None:
        job = session.get(Job, job_id)
        assert job is not None
        job.status, job.progress, job.finished_at = JobStatus.DONE, 1.0, utcnow()


def forget_source(session: Session, *, recording_id: int) -> None:
    """The uploaded video was deleted (``delete_uploads``): the recording keeps no video."""
    rec = session.get(Recording, recording_id)
    if rec is not None:
        rec.source_path = ""


def fail(session: Session, *, recording_id: int, job_id: int | None, error: str) -> None:
    rec = session.get(Recording, recording_id)
    if rec is not None:
        rec.status, rec.error, rec.finished_at = RecordingStatus.FAILED, error, utcnow()
    if job_id is not None:
        job = session.get(Job, job_id)
        if job is not None:
            job.status, job.error, job.finished_at = JobStatus.FAILED, error, utcnow()


def requeue(session: Session, *, job_id: int) -> None:
    job = session.get(Job, job_id)
    if job is not None and job.status == JobStatus.RUNNING:
        job.status, job.worker, job.heartbeat_at = JobStatus.QUEUED, None, None
        rec = session.get(Recording, job.recording_id)
        if rec is not None:
            rec.status = RecordingStatus.QUEUED


def start(session: Session, *, job_id: int, worker: str, stale_before: Any) -> dict[str, Any] | None:
    """Claim the job; returns what the runner needs, or None when someone else has it or it is done."""
    job = repo.claim_job(session, job_id=job_id, worker=worker, stale_before=stale_before)
    if job is None:
        return None
    rec = session.get(Recording, job.recording_id)
    if rec is None:
        job.status = JobStatus.CANCELLED
        return None
    rec.status, rec.error = RecordingStatus.RUNNING, None
    repo.delete_frames(session, recording_id=rec.id)  # a fresh run; chunk upserts keep it exact anyway
    return {"recording_id": rec.id, "path": rec.source_path, "settings": dict(job.settings), "attempt": job.attempt}
