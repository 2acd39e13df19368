"""The engine's outputs: the ``groupmood.analysis/1`` JSON document and the per-frame CSV."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any, TextIO

from app.pipeline.types import EMOTIONS, VALENCES, Analysis, Face, FrameResult

SCHEMA = "groupmood.analysis/1"
CSV_COLUMNS = ("number", "time_s", "scene", "emotion", "faces", "positive_faces", "neutral_faces", "negative_faces")


def face_document(face: Face) -> dict[str, Any]:
    b = face.box
    return {
        "x": b.x,
        "y": b.y,
        "w": b.w,
        "h": b.h,
        "score": b.score,
        "track": face.track,
        "label": face.label,
        "valence": str(face.valence),
        "probs": dict(zip(EMOTIONS, face.probs, strict=True)),
        "reliability": None if face.reliability is None else round(face.reliability, 4),
    }


def frame_document(frame: FrameResult, scene: int) -> dict[str, Any]:
    return {
        "number": frame.number,
        "time_s": None if frame.time_s is None else round(frame.time_s, 4),
        "file": frame.file,
        "emotion": None if frame.emotion is None else str(frame.emotion),
        "scene": scene,
        "confidence": None if frame.confidence is None else round(frame.confidence, 4),
        "faces": [face_document(f) for f in frame.faces],
    }


def _head(analysis: Analysis) -> dict[str, Any]:
    s = analysis.source
    return {
        "schema": SCHEMA,
        "source": {
            "path": s.path,
            "kind": s.kind,
            "frames": s.frames,
            "expected_frames": s.expected_frames,
            "fps": s.fps,
            "width": s.width,
            "height": s.height,
        },
        "settings": dict(analysis.settings),
    }


def _tail(analysis: Analysis) -> dict[str, Any]:
    return {
        "scenes": [
            {
                "number": sc.number,
                "start_frame": sc.start_frame,
                "end_frame": sc.end_frame,
                "emotion": None if sc.emotion is None else str(sc.emotion),
                "key_frame": sc.key_frame,
                "people": sc.people,
            }
            for sc in analysis.scenes
        ],
        "video": {"emotion": None if analysis.emotion is None else str(analysis.emotion)},
    }


def analysis_document(analysis: Analysis) -> dict[str, Any]:
    scene_of = analysis.scene_of()
    frames = [frame_document(f, scene_of[f.number - 1]) for f in analysis.frames]
    return {**_head(analysis), "frames": frames, **_tail(analysis)}


def write_json(analysis: Analysis, path: Path) -> None:
    """The document, written frame by frame (a long recording is never held as one big dict)."""

    def dumps(value: Any) -> str:
        return json.dumps(value, separators=(",", ":"))

    def write(f: TextIO) -> None:
        f.write(dumps(_head(analysis))[:-1] + ',"frames":[')
        scene_of = analysis.scene_of()
        for i, frame in enumerate(analysis.frames):
            f.write(("," if i else "") + dumps(frame_document(frame, scene_of[frame.number - 1])))
        f.write("]," + dumps(_tail(analysis))[1:])

    _atomic_write(path, write)


def csv_row(frame: FrameResult, scene: int) -> list[Any]:
    counts = dict.fromkeys(VALENCES, 0)
    for face in frame.faces:
        counts[face.valence] += 1
    time_s = "" if frame.time_s is None else f"{frame.time_s:.4f}"
    emotion = "" if frame.emotion is None else str(frame.emotion)
    return [frame.number, time_s, scene, emotion, len(frame.faces), *(counts[v] for v in VALENCES)]


def write_csv_rows(analysis: Analysis, out: TextIO) -> None:
    writer = csv.writer(out)
    writer.writerow(CSV_COLUMNS)
    scene_of = analysis.scene_of()
    for frame in analysis.frames:
        writer.writerow(csv_row(frame, scene_of[frame.number - 1]))


def write_csv(analysis: Analysis, path: Path) -> None:
    _atomic_write(path, lambda f: write_csv_rows(analysis, f))


def _atomic_write(path: Path, write: Any) -> None:
    """Write a new file or replace a regular one whole (a reader never sees half of it). A target
    that exists and is not a regular file (/dev/null, a FIFO, a device, /dev/stdout) is written in
    place: a rename would put a regular file where the device was (as root: /dev/null deleted)."""
    if path.exists() and not path.is_file():
        with path.open("w", newline="", encoding="utf-8") as f:
            write(f)
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as f:
        write(f)
    tmp.replace(path)
