"""The engine's outputs: the ``groupmood.analysis/2`` JSON document, the per-frame CSV and the
long-format faces CSV (a row per face per frame); and the reader of the JSON document, which reads
``groupmood.analysis/1`` too (docs/reference/formats.md describes every field)."""

from __future__ import annotations

import csv
import json
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TextIO

from app.pipeline.config import PipelineConfig
from app.pipeline.people import Person, people_of
from app.pipeline.shares import (
    Shares,
    combine,
    frame_shares,
    is_low,
    shares_document,
    shares_from_document,
    span_confidence,
)
from app.pipeline.types import EMOTIONS, VALENCES, Analysis, Face, FaceBox, FrameResult, Scene, Valence

SCHEMA = "groupmood.analysis/2"
#: the schemas :func:`read_document` reads (the first is upgraded as it is read)
READ_SCHEMAS = ("groupmood.analysis/1", SCHEMA)
#: the per-frame CSV: a frame's faces per valence (the first eight columns, as in schema 1), then
#: per label, then the frame's confidence
CSV_COLUMNS = (
    "number",
    "time_s",
    "scene",
    "emotion",
    "faces",
    "positive_faces",
    "neutral_faces",
    "negative_faces",
    *(f"label_{e}" for e in EMOTIONS),
    "confidence",
)
#: what the faces CSV says about the recording, in every row (and in its file name)
RECORDING_COLUMNS = ("recording", "site", "robot", "method", "model")
#: the long-format faces CSV: a row per face per frame
FACES_CSV_COLUMNS = (
    *RECORDING_COLUMNS,
    "frame",
    "time_s",
    "scene",
    "person",
    "x",
    "y",
    "w",
    "h",
    "score",
    "label",
    "valence",
    *EMOTIONS,
    "reliability",
)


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


def scene_document(sc: Scene) -> dict[str, Any]:
    return {
        "number": sc.number,
        "start_frame": sc.start_frame,
        "end_frame": sc.end_frame,
        "emotion": None if sc.emotion is None else str(sc.emotion),
        "key_frame": sc.key_frame,
        "people": sc.people,
        "shares": None if sc.shares is None else shares_document(sc.shares),
        "confidence": None if sc.confidence is None else round(sc.confidence, 4),
        "low_confidence": is_low(sc.confidence),
    }


def person_document(p: Person) -> dict[str, Any]:
    b = p.key_box
    return {
        "track": p.track,
        "first_frame": p.first_frame,
        "last_frame": p.last_frame,
        "start_s": None if p.start_s is None else round(p.start_s, 4),
        "end_s": None if p.end_s is None else round(p.end_s, 4),
        "frames": p.shares.frames,
        "face_px": [round(p.min_face_px, 1), round(p.max_face_px, 1)],
        "emotion": None if p.emotion is None else str(p.emotion),
        "mixed": p.shares.mixed,
        "shares": shares_document(p.shares),
        "scenes": list(p.scenes),
        "key_face": {"frame": p.key_frame, "x": b.x, "y": b.y, "w": b.w, "h": b.h},
        "reliability": None if p.reliability is None else round(p.reliability, 4),
    }


def _tail(analysis: Analysis) -> dict[str, Any]:
    shares = analysis.shares or combine(s.shares for s in analysis.scenes if s.shares is not None)
    return {
        "scenes": [scene_document(sc) for sc in analysis.scenes],
        "video": {
            "emotion": None if analysis.emotion is None else str(analysis.emotion),
            "shares": shares_document(shares),
            "confidence": None if analysis.confidence is None else round(analysis.confidence, 4),
            "low_confidence": is_low(analysis.confidence),
        },
        "people": [person_document(p) for p in analysis.people],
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
    labels = dict.fromkeys(EMOTIONS, 0)
    for face in frame.faces:
        counts[face.valence] += 1
        labels[face.label] += 1
    time_s = "" if frame.time_s is None else f"{frame.time_s:.4f}"
    emotion = "" if frame.emotion is None else str(frame.emotion)
    confidence = "" if frame.confidence is None else f"{frame.confidence:.4f}"
    return [
        frame.number,
        time_s,
        scene,
        emotion,
        len(frame.faces),
        *(counts[v] for v in VALENCES),
        *(labels[e] for e in EMOTIONS),
        confidence,
    ]


def write_csv_rows(analysis: Analysis, out: TextIO) -> None:
    writer = csv.writer(out)
    writer.writerow(CSV_COLUMNS)
    scene_of = analysis.scene_of()
    for frame in analysis.frames:
        writer.writerow(csv_row(frame, scene_of[frame.number - 1]))


def write_csv(analysis: Analysis, path: Path) -> None:
    _atomic_write(path, lambda f: write_csv_rows(analysis, f))


def recording_fields(
    *, title: str, method: object, model: object, site: str | None = None, robot: str | None = None
) -> dict[str, str]:
    """The values of :data:`RECORDING_COLUMNS` (every row of the faces CSV carries them)."""
    return {
        "recording": title,
        "site": site or "",
        "robot": robot or "",
        "method": str(method or ""),
        "model": str(model or ""),
    }


def faces_csv_name(fields: Mapping[str, str]) -> str:
    """The faces CSV's file name, which says what it holds: ``faces_<site>_<robot>_<recording>_<method>_<model>.csv``
    (each part reduced to letters, digits, ``.``, ``+`` and ``-``; empty parts left out)."""
    parts = [re.sub(r"[^A-Za-z0-9.+-]+", "-", fields.get(k, "")).strip("-.")[:60] for k in RECORDING_COLUMNS]
    order = [parts[1], parts[2], parts[0], parts[3], parts[4]]  # site, robot, recording, method, model
    return "_".join(["faces", *(p for p in order if p)]) + ".csv"


def face_rows(frames: Iterable[tuple[FrameResult, int]], fields: Mapping[str, str]) -> Iterable[list[Any]]:
    """The rows of the faces CSV from (frame, its scene number): one per face per frame, in frame
    order (probabilities with 5 decimals and boxes with 1, as the database keeps them, so an export
    reads the same from both)."""
    head = [fields.get(k, "") for k in RECORDING_COLUMNS]
    for f, scene in frames:
        time_s = "" if f.time_s is None else f"{f.time_s:.4f}"
        for face in f.faces:
            b = face.box
            yield [
                *head,
                f.number,
                time_s,
                scene,
                "" if face.track is None else face.track,
                f"{b.x:.1f}",
                f"{b.y:.1f}",
                f"{b.w:.1f}",
                f"{b.h:.1f}",
                f"{b.score:.4f}",
                face.label,
                str(face.valence),
                *(f"{p:.5f}" for p in face.probs),
                "" if face.reliability is None else f"{face.reliability:.4f}",
            ]


def write_faces_csv(analysis: Analysis, path: Path, fields: Mapping[str, str]) -> None:
    """The long-format faces CSV of an analysis (``groupmood analyze --faces-csv``)."""
    scene_of = analysis.scene_of()

    def write(out: TextIO) -> None:
        writer = csv.writer(out)
        writer.writerow(FACES_CSV_COLUMNS)
        writer.writerows(face_rows(((f, scene_of[f.number - 1]) for f in analysis.frames), fields))

    _atomic_write(path, write)


# ---- reading a document back --------------------------------------------------------------------


class DocumentError(ValueError):
    """A file that is not a groupmood analysis document the reader knows."""


def frame_from_document(row: Mapping[str, Any]) -> FrameResult:
    """A frame of the document (or of the API's frames) -> FrameResult."""
    faces = tuple(
        Face(
            FaceBox(f["x"], f["y"], f["w"], f["h"], f["score"]),
            tuple(float(f["probs"][e]) for e in EMOTIONS),
            f.get("track"),
            f.get("reliability"),
        )
        for f in row.get("faces") or ()
    )
    emotion = row.get("emotion")
    return FrameResult(
        int(row["number"]),
        row.get("time_s"),
        row.get("file"),
        faces,
        Valence(emotion) if emotion else None,
        detected_area=row.get("biggest_area"),
        confidence=row.get("confidence"),
    )


def upgrade_document(doc: dict[str, Any]) -> dict[str, Any]:
    """A document of any schema in :data:`READ_SCHEMAS` as the current one: a
    ``groupmood.analysis/1`` document gains the shares of its scenes and video, computed from its
    frames, its people (from the frames' tracks), and the ``scene_rule`` it was read with (the
    weighting, the only rule of schema 1)."""
    schema = doc.get("schema")
    if schema not in READ_SCHEMAS:
        raise DocumentError(f"schema {schema!r} is not one of {', '.join(READ_SCHEMAS)}; is it a groupmood analysis?")
    if schema == SCHEMA:
        return doc
    frames = [frame_from_document(f) for f in doc.get("frames") or ()]
    by_number = {f.number: f for f in frames}
    scene_of = [0] * max(by_number, default=0)
    scenes_shares: list[Shares] = []
    for sc in doc.get("scenes") or ():
        members = [by_number[n] for n in range(sc["start_frame"], sc["end_frame"] + 1) if n in by_number]
        for f in members:
            scene_of[f.number - 1] = sc["number"]
        shares = frame_shares(members, units=int(sc.get("people") or 0))
        scenes_shares.append(shares)
        sc |= span_fields(shares, sc.get("emotion"))
    video = doc.get("video") or {}
    doc["video"] = video | span_fields(combine(scenes_shares), video.get("emotion"))
    doc["people"] = [person_document(p) for p in people_of(frames, scene_of)]
    doc["settings"] = {"scene_rule": "weighted", **(doc.get("settings") or {})}
    doc["schema"] = SCHEMA
    return doc


def span_fields(shares: Shares, emotion: str | None, calibration: tuple[float, float] | None = None) -> dict[str, Any]:
    """A span's ``shares``, ``confidence`` and ``low_confidence`` from its counts and emotion
    (``calibration``: the default method's, PipelineConfig.span_calibration)."""
    valence = Valence(emotion) if emotion else None
    confidence = span_confidence(shares, valence, calibration or PipelineConfig().span_calibration)
    return {
        "shares": shares_document(shares),
        "confidence": None if confidence is None else round(confidence, 4),
        "low_confidence": is_low(confidence),
    }


def read_document(path: Path) -> dict[str, Any]:
    """A ``groupmood.analysis/1`` or ``/2`` file, as the current schema (see :func:`upgrade_document`)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DocumentError(f"{path}: not a readable JSON document ({exc})") from None
    if not isinstance(doc, dict):
        raise DocumentError(f"{path}: a groupmood analysis is a JSON object, this is not")
    return upgrade_document(doc)


def video_shares(doc: Mapping[str, Any]) -> Shares:
    """The recording's shares of a (current) document."""
    return shares_from_document(doc["video"]["shares"])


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
