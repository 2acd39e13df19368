"""Frames packed per chunk: the storage format of analysed frames, and reads that never go row by row.

A chunk holds up to :data:`FRAMES_PER_CHUNK` consecutive frames of one recording as three numpy
structured arrays stored as bytes: one record per frame (:data:`FRAME_DTYPE`), one per face
(:data:`FACE_DTYPE`, in frame order) and one summary per :data:`BIN_FRAMES` frames
(:data:`BIN_DTYPE`: frame emotions, faces by label, the biggest face), from which the timeline's
bins at any zoom level are summed without decoding a frame.

Face values are kept as the engine's JSON rounds them (:class:`app.pipeline.store.FrameStore`:
boxes to 0.1 px, scores to 4 and probabilities to 5 decimals, of float32 readings), as integers, so
that a read gives back exactly the numbers of the ``groupmood.analysis/1`` document the engine
writes. Scene numbers are not stored per frame: they come from the scene table, the one truth.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from app.pipeline.types import EMOTIONS, VALENCE_OF, VALENCES, Face, FaceBox, FrameResult, Valence

#: Frames per stored chunk. A storage-format constant, not a setting: stored chunks depend on it.
FRAMES_PER_CHUNK = 512
#: Frames per stored summary bin (divides FRAMES_PER_CHUNK).
BIN_FRAMES = 16
BINS_PER_CHUNK = FRAMES_PER_CHUNK // BIN_FRAMES

BOX_SCALE, SCORE_SCALE, PROB_SCALE = 10, 10_000, 100_000
NO_EMOTION = -1
NO_TRACK = -1
#: Frame emotion codes: 0..2 = VALENCES, 3 = no face (the summary's fourth column).
EMOTION_NAMES: tuple[str, ...] = (*(str(v) for v in VALENCES), "none")

FRAME_DTYPE = np.dtype(
    [
        ("number", "<i4"),
        ("time_s", "<f8"),  # NaN: none
        ("emotion", "i1"),  # -1: no face
        ("faces", "<u2"),
        ("biggest_area", "<f8"),
        ("confidence", "<f4"),  # NaN: none
    ]
)
FACE_DTYPE = np.dtype(
    [
        ("box", "<i4", (4,)),  # x, y, w, h in tenths of a pixel
        ("score", "<i4"),  # x 10^4
        ("track", "<i4"),  # -1: none
        ("label", "u1"),  # index into EMOTIONS
        ("probs", "<i4", (7,)),  # x 10^5, EMOTIONS order
        ("reliability", "<f4"),  # NaN: none
    ]
)
BIN_DTYPE = np.dtype(
    [
        ("frames", "<i4"),
        ("emotions", "<i4", (4,)),  # frames per emotion code (positive, neutral, negative, none)
        ("labels", "<i4", (7,)),  # faces per label
        ("biggest_area", "<f8"),
        ("biggest_frame", "<i4"),  # 0: no face in the bin
    ]
)
#: valence index (0..2) of each label index
LABEL_VALENCE = np.array([VALENCES.index(VALENCE_OF[e]) for e in EMOTIONS], dtype=np.int64)

Array = npt.NDArray[Any]


def chunk_of(number: int) -> int:
    """The chunk index holding frame ``number`` (1-based)."""
    return (number - 1) // FRAMES_PER_CHUNK


@dataclass(frozen=True)
class Packed:
    """Decoded frames: parallel arrays, faces in frame order (``face_start[i]`` is frame i's first)."""

    frames: Array  # FRAME_DTYPE
    faces: Array  # FACE_DTYPE
    files: tuple[str | None, ...] | None  # one per frame, or None when no frame has a file

    @property
    def face_start(self) -> Array:
        return np.concatenate(([0], np.cumsum(self.frames["faces"], dtype=np.int64)))

    def __len__(self) -> int:
        return len(self.frames)


EMPTY = Packed(np.zeros(0, FRAME_DTYPE), np.zeros(0, FACE_DTYPE), None)


# ---- encoding -------------------------------------------------------------------------------


def _rint(values: Array, scale: int) -> Array:
    """Python's ``round(v, digits)`` on float32 readings, as integers: exact (v * 10^k is exact in float64)."""
    return np.rint(values.astype(np.float32).astype(np.float64) * scale).astype(np.int64)


def _box_tenths(raw: Array) -> Array:
    """FrameStore rounds boxes twice (to 4, then to 1 decimal); ties of the second need the exact float."""
    k4 = _rint(raw, 10_000)
    out: Array = np.floor_divide(k4 + 500, 1000)
    for i in np.flatnonzero(k4 % 1000 == 500):  # about one value in a thousand
        v = float(np.float32(raw.flat[i]))
        out.flat[i] = round(round(round(v, 4), 1) * BOX_SCALE)
    return out


def pack(results: Sequence[FrameResult]) -> Packed:
    """Frame results (in frame order) -> arrays, rounded as the engine's JSON rounds them."""
    frames = np.zeros(len(results), FRAME_DTYPE)
    faces = [f for r in results for f in r.faces]
    frames["number"] = [r.number for r in results]
    frames["time_s"] = [np.nan if r.time_s is None else r.time_s for r in results]
    frames["emotion"] = [NO_EMOTION if r.emotion is None else VALENCES.index(r.emotion) for r in results]
    frames["faces"] = [len(r.faces) for r in results]
    frames["biggest_area"] = [r.biggest_face_area for r in results]
    frames["confidence"] = [np.nan if r.confidence is None else r.confidence for r in results]
    packed = np.zeros(len(faces), FACE_DTYPE)
    if faces:
        boxes = np.array([(f.box.x, f.box.y, f.box.w, f.box.h) for f in faces], dtype=np.float64)
        packed["box"] = _box_tenths(boxes)
        packed["score"] = _rint(np.array([f.box.score for f in faces]), SCORE_SCALE)
        packed["probs"] = _rint(np.array([f.probs for f in faces], dtype=np.float64), PROB_SCALE)
        packed["label"] = np.argmax(packed["probs"], axis=1)
        packed["track"] = [NO_TRACK if f.track is None else f.track for f in faces]
        packed["reliability"] = [np.nan if f.reliability is None else f.reliability for f in faces]
    files = tuple(r.file for r in results)
    return Packed(frames, packed, files if any(f is not None for f in files) else None)


def merge(old: Packed, new: Packed) -> Packed:
    """Frames of ``new`` replace those of ``old`` with the same number (exactly once), in order."""
    if not len(old):
        return new
    keep = ~np.isin(old.frames["number"], new.frames["number"])
    face_keep = np.repeat(keep, old.frames["faces"].astype(np.int64))
    frames = np.concatenate([old.frames[keep], new.frames])
    faces = np.concatenate([old.faces[face_keep], new.faces])
    files_old = old.files or (None,) * len(old)
    files_new = new.files or (None,) * len(new)
    files = [f for f, k in zip(files_old, keep, strict=True) if k] + list(files_new)
    order = np.argsort(frames["number"], kind="stable")
    if np.any(order != np.arange(len(order))):
        counts = frames["faces"].astype(np.int64)
        starts = np.concatenate(([0], np.cumsum(counts)))
        spans = [np.arange(starts[i], starts[i + 1]) for i in order]
        face_order: Array = np.concatenate(spans) if len(faces) else np.zeros(0, dtype=np.int64)
        frames, faces = frames[order], faces[face_order]
        files = [files[i] for i in order]
    return Packed(frames, faces, tuple(files) if any(f is not None for f in files) else None)


def summarise(packed: Packed, chunk: int) -> Array:
    """The chunk's :data:`BIN_DTYPE` summary, one record per BIN_FRAMES frames."""
    if not len(packed):
        return np.zeros(BINS_PER_CHUNK, BIN_DTYPE)
    where = (packed.frames["number"] - 1 - chunk * FRAMES_PER_CHUNK) // BIN_FRAMES
    return group(frame_bins(packed), where.astype(np.int64), BINS_PER_CHUNK)


def frame_bins(packed: Packed) -> Array:
    """One :data:`BIN_DTYPE` record per frame (the finest zoom level)."""
    f = packed.frames
    out = np.zeros(len(f), BIN_DTYPE)
    out["frames"] = 1
    code = np.where(f["emotion"] < 0, 3, f["emotion"]).astype(np.int64)
    out["emotions"][np.arange(len(f)), code] = 1
    if len(packed.faces):
        owner = np.repeat(np.arange(len(f)), f["faces"].astype(np.int64))
        cell = owner * len(EMOTIONS) + packed.faces["label"].astype(np.int64)
        out["labels"] = np.bincount(cell, minlength=len(f) * len(EMOTIONS)).reshape(len(f), len(EMOTIONS))
    out["biggest_area"] = f["biggest_area"]
    out["biggest_frame"] = np.where(f["biggest_area"] > 0, f["number"], 0)
    return out


def _bincount(where: Array, weights: Array, size: int) -> Array:
    return np.bincount(where, weights=weights, minlength=size)[:size].round().astype(np.int64)


def group(records: Array, where: Array, size: int) -> Array:
    """Sum ``records`` into ``size`` bins by ``where`` (non-decreasing bin indices); a bin's biggest face
    is the earliest frame holding its maximum (as Algorithm 1 takes a block's maximum)."""
    out = np.zeros(size, BIN_DTYPE)
    if not len(records):
        return out
    out["frames"] = _bincount(where, records["frames"], size)
    for k in range(4):
        out["emotions"][:, k] = _bincount(where, records["emotions"][:, k], size)
    for k in range(len(EMOTIONS)):
        out["labels"][:, k] = _bincount(where, records["labels"][:, k], size)
    bins, first = np.unique(where, return_index=True)
    area = records["biggest_area"]
    out["biggest_area"][bins] = np.maximum.reduceat(area, first)
    hit = np.flatnonzero((area > 0) & (area == out["biggest_area"][where]))
    hit_bins, hit_first = np.unique(where[hit], return_index=True)
    out["biggest_frame"][hit_bins] = records["biggest_frame"][hit[hit_first]]
    return out


def to_bytes(array: Array) -> bytes:
    return array.tobytes()


def from_bytes(data: bytes | None, dtype: np.dtype[Any]) -> Array:
    return np.frombuffer(data or b"", dtype=dtype)


def unpack(frames: bytes, faces: bytes, files: Sequence[str | None] | None) -> Packed:
    return Packed(from_bytes(frames, FRAME_DTYPE), from_bytes(faces, FACE_DTYPE), tuple(files) if files else None)


def concat(parts: Iterable[Packed]) -> Packed:
    parts = [p for p in parts if len(p)]
    if not parts:
        return EMPTY
    if len(parts) == 1:
        return parts[0]
    files: list[str | None] | None = None
    if any(p.files for p in parts):
        files = [f for p in parts for f in (p.files or (None,) * len(p))]
    return Packed(
        np.concatenate([p.frames for p in parts]),
        np.concatenate([p.faces for p in parts]),
        tuple(files) if files else None,
    )


def select(packed: Packed, start: int | None, end: int | None) -> Packed:
    """The frames numbered start..end (inclusive; None: open)."""
    numbers = packed.frames["number"]
    lo = 0 if start is None else int(np.searchsorted(numbers, start, "left"))
    hi = len(numbers) if end is None else int(np.searchsorted(numbers, end, "right"))
    if lo == 0 and hi == len(numbers):
        return packed
    starts = packed.face_start
    files = packed.files[lo:hi] if packed.files else None
    return Packed(packed.frames[lo:hi], packed.faces[starts[lo] : starts[hi]], files)


# ---- conversions back to the engine's types ----------------------------------------------------


def result_from_document(row: dict[str, Any]) -> FrameResult:
    """A frame in the JSON shape (the old frame table, ``groupmood.analysis/1``) -> FrameResult."""
    from app.pipeline.export import frame_from_document

    return frame_from_document(row)


def scene_numbers(numbers: Array, spans: Sequence[tuple[int, int, int]]) -> Array:
    """Scene number of each frame number, from (number, start, end) spans sorted by start; 0: none."""
    out = np.zeros(len(numbers), dtype=np.int64)
    if not spans or not len(numbers):
        return out
    starts = np.array([s[1] for s in spans])
    ends = np.array([s[2] for s in spans])
    nums = np.array([s[0] for s in spans])
    i = np.searchsorted(starts, numbers, "right") - 1
    ok = (i >= 0) & (numbers <= ends[np.clip(i, 0, None)])
    out[ok] = nums[i[ok]]
    return out


#: decimals of a face's reliability and a frame's confidence in the JSON (the engine's export too):
#: they are kept as float32, which holds a 4-decimal figure exactly enough to round back to it
SCORE_DECIMALS = 4
_VALENCE_NAMES = (*(str(v) for v in VALENCES),)


def frame_result(packed: Packed, i: int) -> FrameResult:
    """Frame ``i`` of ``packed`` as the engine's FrameResult (to draw its faces)."""
    row = packed.frames[i]
    start = int(packed.face_start[i])
    faces = []
    for face in packed.faces[start : start + int(row["faces"])]:
        x, y, w, h = (float(v) / BOX_SCALE for v in face["box"])
        track = int(face["track"])
        reliability = float(face["reliability"])
        faces.append(
            Face(
                FaceBox(x, y, w, h, float(face["score"]) / SCORE_SCALE),
                tuple(float(p) / PROB_SCALE for p in face["probs"]),
                None if track == NO_TRACK else track,
                None if math.isnan(reliability) else round(reliability, SCORE_DECIMALS),
            )
        )
    t, code = float(row["time_s"]), int(row["emotion"])
    confidence = float(row["confidence"])
    return FrameResult(
        int(row["number"]),
        None if math.isnan(t) else t,
        packed.files[i] if packed.files else None,
        tuple(faces),
        None if code < 0 else Valence(_VALENCE_NAMES[code]),
        detected_area=float(row["biggest_area"]),
        confidence=None if math.isnan(confidence) else round(confidence, SCORE_DECIMALS),
    )
