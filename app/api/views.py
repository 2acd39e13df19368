"""Database rows -> API schemas and the engine's JSON document (one source of truth for both)."""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from typing import Any

from app.api.schemas import FramePublic, JobPublic, RecordingPublic, ScenePublic
from app.db.models import FrameRow, Job, Recording, SceneRow
from app.pipeline.export import CSV_COLUMNS, SCHEMA
from app.pipeline.types import decode_warning

SETTINGS_KEYS = ("beta", "detector", "model", "fusion", "method")


def recording_public(rec: Recording, job: Job | None, scenes: int) -> RecordingPublic:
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
        scenes=scenes,
        created_at=rec.created_at,
        finished_at=rec.finished_at,
        job=JobPublic.model_validate(job) if job else None,
    )


def frame_dict(row: Any) -> dict[str, Any]:
    """A frame as FramePublic's fields. The faces were written by the engine in the contract's
    shape, so long recordings are served without validating every face again."""
    return {
        "number": row.number,
        "time_s": row.time_s,
        "file": row.file,
        "emotion": row.emotion,
        "scene": row.scene,
        "faces": row.faces,
        "biggest_area": row.biggest_area,
    }


def frame_public(row: FrameRow) -> FramePublic:
    return FramePublic.model_validate(frame_dict(row))


def scene_public(row: SceneRow) -> ScenePublic:
    url = f"/api/v1/recordings/{row.recording_id}/scenes/{row.number}/keyframe.jpg" if row.keyframe_path else None
    return ScenePublic(
        number=row.number,
        start_frame=row.start_frame,
        end_frame=row.end_frame,
        emotion=row.emotion,  # type: ignore[arg-type]
        key_frame=row.key_frame,
        people=row.people,
        mix=row.mix,
        start_s=row.start_s,
        end_s=row.end_s,
        keyframe_url=url,
    )


def analysis_document(rec: Recording, frames: Sequence[Any], scenes: Sequence[SceneRow]) -> dict[str, Any]:
    """The recording as the engine's ``groupmood.analysis/1`` document."""
    return {
        "schema": SCHEMA,
        "source": {
            "path": rec.original_name or rec.title,
            "frames": rec.frames,
            "expected_frames": rec.expected_frames,
            "fps": rec.fps,
            "width": rec.width,
            "height": rec.height,
        },
        "settings": {k: rec.settings.get(k) for k in SETTINGS_KEYS},
        "frames": [
            {
                "number": f.number,
                "time_s": None if f.time_s is None else round(f.time_s, 4),
                "file": f.file,
                "emotion": f.emotion,
                "scene": f.scene,
                "faces": f.faces,
            }
            for f in frames
        ],
        "scenes": [
            {
                "number": s.number,
                "start_frame": s.start_frame,
                "end_frame": s.end_frame,
                "emotion": s.emotion,
                "key_frame": s.key_frame,
            }
            for s in scenes
        ],
        "video": {"emotion": rec.emotion},
    }


def frames_csv(frames: Sequence[Any]) -> str:
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(CSV_COLUMNS)
    for f in frames:
        counts = {"positive": 0, "neutral": 0, "negative": 0}
        for face in f.faces:
            counts[face["valence"]] += 1
        time_s = "" if f.time_s is None else f"{f.time_s:.4f}"
        writer.writerow([f.number, time_s, f.scene, f.emotion or "", len(f.faces), *counts.values()])
    return out.getvalue()
