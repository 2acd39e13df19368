"""Two analyses side by side (of one recording, or of two): each binned on one time axis, their
shares (app/pipeline/shares.py) and their scenes, from the analyses as stored (``analysis`` rows).

Only the analysis a recording shows now keeps its faces and people (its scene rows): its shares
carry the label shares and the interval over people; an earlier analysis' have the valence shares
of its frames only."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from app.api.views import scene_shares
from app.db import repository as repo
from app.db.models import AnalysisRow, Recording, RecordingStatus, SceneRow
from app.pipeline.shares import Shares, combine, shares_document
from app.pipeline.types import EMOTIONS

#: the valences of a frame, "none" for a frame without a face, in the order of the counts
KEYS = ("positive", "neutral", "negative", "none")
_PICK = re.compile(r"^\s*(\d{1,10})\s*(?::\s*(\d{1,10})\s*)?$")


class CompareError(LookupError):
    """A side that names no recording or analysis; the message says which and where to look."""


@dataclass(frozen=True, slots=True)
class Pick:
    recording: int
    analysis: int | None  # None: the recording's latest


def parse_pick(text: str, name: str) -> Pick:
    """``REC`` or ``REC:ANALYSIS`` (ids)."""
    found = _PICK.match(text or "")
    if not found:
        raise ValueError(f"{name}: give a recording id, or RECORDING:ANALYSIS (ids), e.g. 12 or 12:40; got {text!r}")
    return Pick(int(found[1]), int(found[2]) if found[2] else None)


def _load(session: Session, pick: Pick) -> tuple[Recording, AnalysisRow, list[AnalysisRow]]:
    rec = repo.get_recording(session, recording_id=pick.recording)
    if rec is None:
        raise CompareError(f"no recording {pick.recording}")
    rows = repo.analyses(session, recording_id=rec.id, frame_emotions=False)
    if not rows:
        raise CompareError(f"recording {rec.id} has no finished analysis yet ({rec.status})")
    chosen = rows[0] if pick.analysis is None else next((r for r in rows if r.id == pick.analysis), None)
    if chosen is None:
        raise CompareError(
            f"recording {rec.id} has no analysis {pick.analysis} (GET /api/v1/recordings/{rec.id}/analyses lists them)"
        )
    full = session.get(AnalysisRow, chosen.id)
    assert full is not None
    session.refresh(full, ["frame_emotions"])
    return rec, full, rows


def _codes(row: AnalysisRow) -> np.ndarray[Any, np.dtype[np.int64]]:
    code = {k: i for i, k in enumerate(KEYS)}
    return np.array([code[e or "none"] for e in row.frame_emotions], dtype=np.int64)


def _frame_shares(codes: np.ndarray[Any, np.dtype[np.int64]]) -> Shares:
    """Shares of frames known only by their valence (no face labels, no people)."""
    counts = np.bincount(codes, minlength=len(KEYS))[: len(KEYS)] if len(codes) else np.zeros(len(KEYS), np.int64)
    return Shares(len(codes), (int(counts[0]), int(counts[1]), int(counts[2])), (0,) * len(EMOTIONS), 0)


def _scenes(
    row: AnalysisRow, codes: np.ndarray[Any, np.dtype[np.int64]], fps: float | None, stored: dict[int, SceneRow]
) -> list[dict[str, Any]]:
    out = []
    for s in row.scenes:
        kept = stored.get(s["number"])
        shares = scene_shares(kept) if kept else _frame_shares(codes[s["start_frame"] - 1 : s["end_frame"]])
        out.append(
            {
                "number": s["number"],
                "start_frame": s["start_frame"],
                "end_frame": s["end_frame"],
                "start_s": (s["start_frame"] - 1) / fps if fps else None,
                "end_s": s["end_frame"] / fps if fps else None,
                "emotion": s.get("emotion"),
                "shares": shares_document(shares),
            }
        )
    return out


def _stored_scenes(session: Session, rec: Recording, row: AnalysisRow, current: bool) -> dict[int, SceneRow]:
    """The scene rows of the analysis the recording shows now (they hold its label counts and people)."""
    if not current or rec.status != RecordingStatus.DONE:
        return {}
    kept = {s.number: s for s in repo.scenes(session, recording_id=rec.id)}
    same = len(kept) == len(row.scenes) and all(
        s["number"] in kept
        and (kept[s["number"]].start_frame, kept[s["number"]].end_frame) == (s["start_frame"], s["end_frame"])
        for s in row.scenes
    )
    return kept if same else {}


def _bins(codes: np.ndarray[Any, np.dtype[np.int64]], per_frame: float, width: float, count: int) -> dict[str, Any]:
    """Frames counted by valence in ``count`` bins of ``width`` (seconds or frames) from 0."""
    at = np.arange(len(codes)) * per_frame  # each frame's start on the axis
    where = np.minimum(np.floor(at / width + 1e-9).astype(np.int64), count - 1)  # + 1e-9: k * w / w is k
    counts = np.zeros((count, len(KEYS)), np.int64)
    np.add.at(counts, (where, codes), 1)
    return {k: counts[:, i].tolist() for i, k in enumerate(KEYS)}


def _recording(rec: Recording) -> dict[str, Any]:
    return {
        "id": rec.id,
        "title": rec.title,
        "site": rec.site.name if rec.site else None,
        "created_at": rec.created_at,
        "frames": rec.frames,
        "fps": rec.fps,
        "status": rec.status,
    }


def compare(session: Session, a: Pick, b: Pick, *, bins: int) -> dict[str, Any]:
    """Both sides on one axis: seconds when both recordings know their frame rate, else frames."""
    sides = [_load(session, p) for p in (a, b)]
    by_time = all(rec.fps for rec, _, _ in sides)
    lengths = [
        len(row.frame_emotions) / rec.fps if by_time and rec.fps else len(row.frame_emotions) for rec, row, _ in sides
    ]
    span = max(max(lengths), 1e-9)
    # a bin is at least a frame of the slower recording: no bin falls between two frames
    frame_s = max(1 / rec.fps for rec, _, _ in sides if rec.fps) if by_time else 1.0
    width = max(span / bins, frame_s)
    if not by_time:
        width = float(math.ceil(width))
    count = max(1, math.ceil(span / width))
    out: dict[str, Any] = {"axis": "s" if by_time else "frame", "bin_width": width, "bins": count, "sides": []}
    for rec, row, rows in sides:
        codes = _codes(row)
        fps = rec.fps if by_time else None
        stored = _stored_scenes(session, rec, row, row.id == rows[0].id)
        shares = combine(scene_shares(r) for r in stored.values()) if stored else _frame_shares(codes)
        per_frame = 1 / rec.fps if by_time and rec.fps else 1.0
        out["sides"].append(
            {
                "recording": _recording(rec),
                "analysis": {
                    "id": row.id,
                    "created_at": row.created_at,
                    "settings": row.settings,
                    "emotion": row.emotion,
                    "current": row.id == rows[0].id,
                },
                "analyses": [{"id": r.id, "created_at": r.created_at, "settings": r.settings} for r in rows],
                "length": len(codes) * per_frame,
                "shares": shares_document(shares),
                "scenes": _scenes(row, codes, fps, stored),
                "counts": _bins(codes, per_frame, width, count),
            }
        )
    return out
