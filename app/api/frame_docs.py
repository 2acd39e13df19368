"""Packed frames -> the API's JSON and the exports, written straight to text a chunk at a time.

The frame JSON is formatted here rather than built as dicts and dumped: a day-long recording has over a
million faces, and the exports must stream at a steady rate with flat memory. Floats are written with
``repr``, as ``json.dumps`` writes them, so the text parses to the same document.
"""

from __future__ import annotations

import csv
import functools
import io
import json
import math
from collections.abc import Iterable, Iterator, Sequence
from typing import Any

import numpy as np

from app.api.views import scene_shares
from app.db.chunks import (
    BOX_SCALE,
    LABEL_VALENCE,
    NO_TRACK,
    PROB_SCALE,
    SCORE_DECIMALS,
    SCORE_SCALE,
    Packed,
    scene_numbers,
)
from app.db.models import Recording, SceneRow
from app.pipeline.config import SUMMARY_KEYS
from app.pipeline.export import CSV_COLUMNS, SCHEMA, person_document, span_fields
from app.pipeline.people import Person
from app.pipeline.shares import combine
from app.pipeline.types import EMOTIONS, VALENCE_OF, VALENCES

_EMOTION = (*(str(v) for v in VALENCES),)
_LABEL_VALENCE = [str(VALENCE_OF[e]) for e in EMOTIONS]
_PROBS = ",".join(f'"{e}":%s' for e in EMOTIONS)
_FACE = '{"x":%s,"y":%s,"w":%s,"h":%s,"score":%s,"track":%s,"label":"%s","valence":"%s","probs":{' + _PROBS + "}"


@functools.cache
def _texts(scale: int, low: int, high: int) -> Any:
    """``repr(k / scale)`` for k in low..high: stored values are integers, so their JSON text is looked up
    (built once, on first use: some 0.1 s)."""
    return np.array([repr(k / scale) for k in range(low, high + 1)], dtype=object)


_BOX_LOW, _BOX_HIGH = -20_000, 100_000  # -2,000 to 10,000 px in tenths; others are written one by one


def _lookup(values: Any, scale: int, low: int, high: int) -> list[Any]:
    table = _texts(scale, low, high)
    index = values.astype(np.int64) - low
    inside = (index >= 0) & (index < len(table))
    if inside.all():
        return table[index].tolist()  # type: ignore[no-any-return]
    text = table[np.where(inside, index, 0)]
    text[~inside] = [repr(v / scale) for v in values[~inside].tolist()]
    return text.tolist()  # type: ignore[no-any-return]


def _nullable(value: float) -> str:
    return "null" if math.isnan(value) else repr(value)


def _score(value: float) -> str:
    return "null" if math.isnan(value) else repr(round(value, SCORE_DECIMALS))


def _faces(packed: Packed, *, reliability: bool) -> list[str]:
    """Each face as JSON text, in frame order."""
    f = packed.faces
    if not len(f):
        return []
    boxes = _lookup(f["box"], BOX_SCALE, _BOX_LOW, _BOX_HIGH)
    scores = _lookup(f["score"], SCORE_SCALE, 0, SCORE_SCALE)
    probs = _lookup(f["probs"], PROB_SCALE, 0, PROB_SCALE)
    tracks = ["null" if t == NO_TRACK else str(t) for t in f["track"].tolist()]
    labels = f["label"].tolist()
    out = [
        _FACE % (*b, s, t, EMOTIONS[lab], _LABEL_VALENCE[lab], *p)
        for b, s, t, lab, p in zip(boxes, scores, tracks, labels, probs, strict=True)
    ]
    if reliability:
        rel = f["reliability"].tolist()
        return [text + ',"reliability":' + _score(r) + "}" for text, r in zip(out, rel, strict=True)]
    return [text + "}" for text in out]


def _per_frame(packed: Packed, faces: list[str]) -> Iterator[tuple[int, str]]:
    starts = packed.face_start.tolist()
    for i in range(len(packed)):
        yield i, ",".join(faces[starts[i] : starts[i + 1]])


def _emotion(code: int) -> str:
    return "null" if code < 0 else f'"{_EMOTION[code]}"'


def _file(packed: Packed, i: int) -> str:
    name = packed.files[i] if packed.files else None
    return "null" if name is None else json.dumps(name)


def api_frames(packed: Packed, spans: Sequence[tuple[int, int, int]]) -> Iterator[str]:
    """Frames as the API's FramePublic JSON objects (with each face's reliability, the frame's confidence)."""
    f = packed.frames
    numbers, times, emotions = f["number"].tolist(), f["time_s"].tolist(), f["emotion"].tolist()
    areas, confidence = f["biggest_area"].tolist(), f["confidence"].tolist()
    scenes = scene_numbers(f["number"], spans).tolist()
    for i, faces in _per_frame(packed, _faces(packed, reliability=True)):
        yield (
            f'{{"number":{numbers[i]},"time_s":{_nullable(times[i])},"file":{_file(packed, i)},'
            f'"emotion":{_emotion(emotions[i])},"scene":{scenes[i]},"faces":[{faces}],'
            f'"biggest_area":{areas[i]!r},"confidence":{_score(confidence[i])}}}'
        )


def document_frames(packed: Packed, spans: Sequence[tuple[int, int, int]]) -> Iterator[str]:
    """Frames as the ``groupmood.analysis/2`` document writes them (``app.pipeline.export.frame_document``)."""
    f = packed.frames
    numbers, emotions = f["number"].tolist(), f["emotion"].tolist()
    times = ["null" if math.isnan(t) else repr(round(t, 4)) for t in f["time_s"].tolist()]
    scenes = scene_numbers(f["number"], spans).tolist()
    confidence = f["confidence"].tolist()
    for i, faces in _per_frame(packed, _faces(packed, reliability=True)):
        yield (
            f'{{"number":{numbers[i]},"time_s":{times[i]},"file":{_file(packed, i)},'
            f'"emotion":{_emotion(emotions[i])},"scene":{scenes[i]},"confidence":{_score(confidence[i])},'
            f'"faces":[{faces}]}}'
        )


def stream_document(
    head: dict[str, Any], tail: dict[str, Any], parts: Iterable[Packed], spans: Sequence[tuple[int, int, int]]
) -> Iterator[bytes]:
    """The whole document, chunk by chunk: ``head`` (schema, source, settings), frames, ``tail``."""

    def dumps(value: Any) -> str:
        return json.dumps(value, separators=(",", ":"))

    yield (dumps(head)[:-1] + ',"frames":[').encode()
    first = True
    for packed in parts:
        text = ",".join(document_frames(packed, spans))
        if text:
            yield (("" if first else ",") + text).encode()
            first = False
    yield ("]," + dumps(tail)[1:]).encode()


def csv_lines(packed: Packed, spans: Sequence[tuple[int, int, int]]) -> str:
    """One CSV line per frame, as ``app.pipeline.export.csv_row`` and ``csv.writer`` write it (no field
    needs quoting: numbers and emotion names)."""
    f = packed.frames
    counts = np.zeros((len(f), 3), dtype=np.int64)
    labels = np.zeros((len(f), len(EMOTIONS)), dtype=np.int64)
    if len(packed.faces):
        owner = np.repeat(np.arange(len(f)), f["faces"].astype(np.int64))
        np.add.at(counts, (owner, LABEL_VALENCE[packed.faces["label"]]), 1)
        np.add.at(labels, (owner, packed.faces["label"].astype(np.int64)), 1)
    times = ["" if math.isnan(t) else f"{t:.4f}" for t in f["time_s"].tolist()]
    emotions = [_CSV_EMOTION[e] for e in f["emotion"].tolist()]
    scenes = scene_numbers(f["number"], spans).tolist()
    confidence = ["" if math.isnan(c) else f"{round(c, SCORE_DECIMALS):.4f}" for c in f["confidence"].tolist()]
    rows = zip(
        f["number"].tolist(),
        times,
        scenes,
        emotions,
        f["faces"].tolist(),
        *counts.T.tolist(),
        *labels.T.tolist(),
        confidence,
        strict=True,
    )
    return "".join([_CSV_LINE % row for row in rows])


_CSV_EMOTION = {-1: "", **dict(enumerate(_EMOTION))}
#: number, time_s, scene, emotion, faces, positive, neutral, negative, the 7 labels' faces, confidence
_CSV_LINE = "%d,%s,%d,%s,%d,%d,%d,%d," + "%d," * len(EMOTIONS) + "%s\r\n"


def stream_csv(parts: Iterable[Packed], spans: Sequence[tuple[int, int, int]]) -> Iterator[bytes]:
    out = io.StringIO()
    csv.writer(out).writerow(CSV_COLUMNS)
    yield out.getvalue().encode()
    for packed in parts:
        yield csv_lines(packed, spans).encode()


def document_head(rec: Recording) -> dict[str, Any]:
    """The ``groupmood.analysis/2`` document's fields before the frames, for a stored recording."""
    return {
        "schema": SCHEMA,
        "source": {
            "path": rec.original_name or rec.title,
            "kind": "video",  # the service analyses videos and ROS bags (frames of one camera)
            "frames": rec.frames,
            "expected_frames": rec.expected_frames,
            "fps": rec.fps,
            "width": rec.width,
            "height": rec.height,
        },
        "settings": {k: rec.settings.get(k) for k in SUMMARY_KEYS},
    }


def document_tail(rec: Recording, scenes: Sequence[SceneRow], people: Sequence[Person]) -> dict[str, Any]:
    """The document's fields after the frames: scenes and video with their shares, the people."""
    return {
        "scenes": [
            {
                "number": s.number,
                "start_frame": s.start_frame,
                "end_frame": s.end_frame,
                "emotion": s.emotion,
                "key_frame": s.key_frame,
                "people": s.people,
                **span_fields(scene_shares(s), s.emotion),
            }
            for s in scenes
        ],
        "video": {"emotion": rec.emotion, **span_fields(combine(scene_shares(s) for s in scenes), rec.emotion)},
        "people": [person_document(p) for p in people],
    }
