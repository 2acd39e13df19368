"""How every analysis of a recording agrees with its staff labels: the scores ``groupmood evaluate``
prints (app/pipeline/evaluate.py ``score``), computed from each analysis as stored, side by side."""

from __future__ import annotations

from typing import Any

from sqlalchemy.orm import Session

from app.db import repository as repo
from app.db.chunks import frame_result
from app.db.models import AnalysisRow, Recording, RecordingStatus
from app.pipeline.config import PipelineConfig
from app.pipeline.evaluate import Evaluation, score
from app.pipeline.labels import FACE_MATCH_IOU, StaffLabel, frame_valences, match_box
from app.pipeline.types import VALENCE_OF, Valence


def _valence(value: str | None) -> Valence | None:
    return None if value is None else Valence(value)


def _ratio(correct: int, total: int) -> float | None:
    return correct / total if total else None


def polar_weight(settings: dict[str, Any]) -> float:
    """The weight the analysis' method gives positive and negative against neutral (evaluate's too)."""
    method = settings.get("method") or "default"
    try:
        return PipelineConfig.for_method(method).polar_weight
    except ValueError:  # a method of an older version
        return PipelineConfig().polar_weight


def evaluation(row: AnalysisRow, truth: dict[int, Valence]) -> Evaluation:
    predicted = {i: _valence(e) for i, e in enumerate(row.frame_emotions, start=1)}
    scenes = [(s["number"], s["start_frame"], s["end_frame"], _valence(s.get("emotion"))) for s in row.scenes]
    return score(predicted, scenes, _valence(row.emotion), truth, polar_weight=polar_weight(row.settings))


def _public(row: AnalysisRow, ev: Evaluation, current: bool) -> dict[str, Any]:
    return {
        "id": row.id,
        "created_at": row.created_at,
        "settings": row.settings,
        "current": current,
        "frames_labelled": ev.frames_labelled,
        "frames_correct": ev.frames_correct,
        "accuracy": ev.accuracy,
        "confusion": ev.confusion,
        "video_predicted": ev.video_predicted,
        "video_labelled": ev.video_labelled,
        "scenes": [
            {
                "number": s.number,
                "start_frame": s.start_frame,
                "end_frame": s.end_frame,
                "predicted": s.predicted,
                "labelled": s.labelled,
                "frames_labelled": s.frames_labelled,
                "frames_correct": s.frames_correct,
                "accuracy": _ratio(s.frames_correct, s.frames_labelled),
            }
            for s in ev.scenes
        ],
    }


def face_agreement(session: Session, rec: Recording, faces: list[StaffLabel]) -> dict[str, Any] | None:
    """Face labels against the faces the current analysis found (only it keeps faces): each label is
    matched to the face its box overlaps most; the valence, and the emotion where one was given."""
    if not faces or rec.status != RecordingStatus.DONE:
        return None
    matched = valence_correct = emotions = emotion_correct = 0
    for number in sorted({f.frame_start for f in faces}):
        packed = repo.frames(session, recording_id=rec.id, start=number, end=number)
        found = frame_result(packed, 0).faces if len(packed) else ()
        boxes = [(f.box.x, f.box.y, f.box.w, f.box.h) for f in found]
        for lab in (f for f in faces if f.frame_start == number and f.box is not None):
            i = match_box(lab.box, boxes, FACE_MATCH_IOU)
            if i is None:
                continue
            matched += 1
            valence_correct += found[i].valence is lab.valence
            if lab.label in VALENCE_OF:  # an emotion, not only a valence
                emotions += 1
                emotion_correct += found[i].label == lab.label
    return {
        "labelled": len(faces),
        "matched": matched,
        "valence_correct": valence_correct,
        "valence_accuracy": _ratio(valence_correct, matched),
        "emotions_labelled": emotions,
        "emotion_correct": emotion_correct,
        "emotion_accuracy": _ratio(emotion_correct, emotions),
    }


def agreement(session: Session, rec: Recording) -> dict[str, Any]:
    staff = [repo.staff_label(r) for r in repo.labels(session, recording_id=rec.id)]
    truth = frame_valences(staff)
    rows = repo.analyses(session, recording_id=rec.id)  # newest first: the first is the one shown
    current = rows[0].id if rows and rec.status == RecordingStatus.DONE else None
    return {
        "recording": rec.id,
        "labels": len(staff),
        "frames_labelled": len(truth),
        "faces": face_agreement(session, rec, [s for s in staff if s.kind == "face"]),
        "data": [_public(r, evaluation(r, truth), r.id == current) for r in rows],
    }
