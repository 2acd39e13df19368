"""Database rows -> API schemas (frames and exports: ``app/api/frame_docs.py``)."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any, Protocol, TypeVar

from app.api.schemas import JobPublic, RecordingPublic, ScenePublic, SharesPublic
from app.db.models import Job, Recording, SceneRow
from app.pipeline.export import span_fields
from app.pipeline.shares import Shares, combine, from_mix
from app.pipeline.types import decode_warning

S = TypeVar("S", bound=ScenePublic)


class SceneCounts(Protocol):
    """What a scene's shares are made of: a stored scene, or a row of just these columns."""

    @property
    def mix(self) -> dict[str, Any] | None: ...
    @property
    def people(self) -> int: ...


def scene_shares(row: SceneCounts) -> Shares:
    """A stored scene's shares (its label counts are kept in ``mix["labels"]``; none before they were)."""
    mix: dict[str, Any] = row.mix or {}
    labels = mix.get("labels")
    return from_mix(mix, labels if isinstance(labels, dict) else None, row.people)


def span_public(shares: Shares, emotion: str | None) -> dict[str, Any]:
    """``shares``, ``confidence`` and ``low_confidence`` of a scene or recording answer."""
    public, confidence, low = _span_public(shares, emotion)
    return {"shares": public, "confidence": confidence, "low_confidence": low}


@functools.lru_cache(maxsize=4096)
def _span_public(shares: Shares, emotion: str | None) -> tuple[SharesPublic, float | None, bool]:
    """A pure function of the counts, kept for the lists that repeat it on every read (a finished
    scene's counts never change). The model it returns is shared: it is never changed after."""
    fields = span_fields(shares, emotion)
    return SharesPublic.model_validate(fields["shares"]), fields["confidence"], fields["low_confidence"]


def recording_public(rec: Recording, job: Job | None, scenes: Sequence[SceneCounts]) -> RecordingPublic:
    """The recording with its shares: its scenes' together (None before it has scenes)."""
    span = span_public(combine(scene_shares(r) for r in scenes), rec.emotion) if scenes else {}
    progress = 1.0 if rec.status == "done" else (job.progress if job else 0.0)
    return RecordingPublic(
        id=rec.id,
        title=rec.title,
        kind=rec.kind,
        status=rec.status,
        site=rec.site.name if rec.site else None,
        robot=rec.robot.name if rec.robot else None,
        original_name=rec.original_name,
        settings=rec.settings,
        frames=rec.frames,
        fps=rec.fps,
        width=rec.width,
        height=rec.height,
        duration_s=round(rec.frames / rec.fps, 3) if rec.fps else None,
        decode_errors=rec.decode_errors,
        expected_frames=rec.expected_frames,
        decode_warning=decode_warning(rec.frames, rec.expected_frames, rec.decode_errors)
        if rec.status == "done"
        else None,
        emotion=rec.emotion,  # type: ignore[arg-type]
        error=rec.error,
        progress=progress,
        scenes=len(scenes),
        **span,
        created_at=rec.created_at,
        finished_at=rec.finished_at,
        job=JobPublic.model_validate(job) if job else None,
        version=analysis_version(rec),
        excluded=rec.excluded,
    )


def analysis_version(rec: Recording) -> str:
    """The end of the recording's latest analysis (committed with its scenes and key frames), in ms."""
    return str(round(rec.finished_at.timestamp() * 1000)) if rec.finished_at else "0"


def scene_public(row: SceneRow, rec: Recording, schema: type[S] = ScenePublic, /, **more: Any) -> S:  # type: ignore[assignment]
    """A scene as ``schema`` (ScenePublic or a subclass, whose further fields are ``more``)."""
    url = f"/api/v1/recordings/{row.recording_id}/scenes/{row.number}/keyframe.jpg?v={analysis_version(rec)}"
    return schema(
        number=row.number,
        start_frame=row.start_frame,
        end_frame=row.end_frame,
        emotion=row.emotion,  # type: ignore[arg-type]
        key_frame=row.key_frame,
        people=row.people,
        mix={k: v for k, v in (row.mix or {}).items() if isinstance(v, int)},
        **span_public(scene_shares(row), row.emotion),
        start_s=row.start_s,
        end_s=row.end_s,
        keyframe_url=url if row.keyframe_path else None,
        **more,
    )


def keyframe_jpeg(session: Any, row: SceneRow, *, blur: bool) -> bytes | None:
    """A scene's stored key frame, its faces blurred when ``blur`` (also key frames stored before
    blurring was turned on); None when it has none."""
    from pathlib import Path

    from app.api.frames import blurred_jpeg
    from app.db import repository as repo
    from app.db.chunks import frame_result

    if not row.keyframe_path or not Path(row.keyframe_path).is_file():
        return None
    data = Path(row.keyframe_path).read_bytes()
    if not blur:
        return data
    packed = repo.frames(session, recording_id=row.recording_id, start=row.key_frame, end=row.key_frame)
    boxes = [face.box for face in frame_result(packed, 0).faces] if len(packed) else []
    return blurred_jpeg(data, [{"x": b.x, "y": b.y, "w": b.w, "h": b.h, "score": b.score} for b in boxes])
