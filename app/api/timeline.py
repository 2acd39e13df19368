"""The timeline's bins: what the page draws at the zoom level it shows, summed on the server.

Bins of 16 frames or more are summed from the chunks' stored summaries (no frame is decoded); finer
bins come from the frames of the window, which is then small. The block maxima of Algorithm 1 (the
paper's Figure 2) come with the bins when the window holds no more blocks than bins.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from app.db import chunks
from app.db import repository as repo
from app.db.models import AnalysisRow, Recording
from app.pipeline.types import EMOTIONS

#: the largest window whose block maxima are computed from its frames
MAX_BLOCK_FRAMES = 100_000


def _from_summaries(session: Session, rid: int, first: int, end: int, width: int) -> Any:
    """Bins of ``width`` frames (a multiple of BIN_FRAMES) from ``first`` on, from the stored summaries."""
    g0, g1 = (first - 1) // chunks.BIN_FRAMES, (end - 1) // chunks.BIN_FRAMES
    records = np.zeros(g1 - g0 + 1, chunks.BIN_DTYPE)
    for c, blob in repo.frame_bins(session, recording_id=rid, start=first, end=end):
        first = c * chunks.BINS_PER_CHUNK
        lo, hi = max(first, g0), min(first + chunks.BINS_PER_CHUNK, g1 + 1)
        records[lo - g0 : hi - g0] = chunks.from_bytes(blob, chunks.BIN_DTYPE)[lo - first : hi - first]
    per = width // chunks.BIN_FRAMES
    where = np.arange(len(records)) // per
    return chunks.group(records, where, int(where[-1]) + 1)


def _block_maxima(packed: chunks.Packed, beta: int) -> dict[str, Any]:
    if not len(packed):
        return {"beta": beta, "frame": [], "area": []}
    numbers = packed.frames["number"].astype(np.int64)
    block = (numbers - 1) // beta
    grouped = chunks.group(chunks.frame_bins(packed), block - block[0], int(block[-1] - block[0]) + 1)
    found = grouped["biggest_frame"] > 0
    return {
        "beta": beta,
        "frame": grouped["biggest_frame"][found].tolist(),
        "area": grouped["biggest_area"][found].tolist(),
    }


def _columns(bins: Any, first: int, width: int, last: int) -> dict[str, Any]:
    starts = first + width * np.arange(len(bins))
    emotions = bins["emotions"]
    return {
        "bin_start": starts.tolist(),
        "bin_end": np.minimum(starts + width - 1, last).tolist(),
        "frame_count": bins["frames"].tolist(),
        "emotions": {name: emotions[:, k].tolist() for k, name in enumerate(chunks.EMOTION_NAMES)},
        "faces": {label: bins["labels"][:, k].tolist() for k, label in enumerate(EMOTIONS)},
        "biggest_area": bins["biggest_area"].tolist(),
        "biggest_frame": [f or None for f in bins["biggest_frame"].tolist()],
    }


def _compare(session: Session, rec: Recording, analysis_id: int, starts: list[int], ends: list[int]) -> dict[str, Any]:
    row = session.get(AnalysisRow, analysis_id)
    if row is None or row.recording_id != rec.id:
        raise LookupError(
            f"recording {rec.id} has no analysis {analysis_id} (GET /recordings/{rec.id}/analyses lists them)"
        )
    code = {name: k for k, name in enumerate(chunks.EMOTION_NAMES)}
    frames = np.array([code[e or "none"] for e in row.frame_emotions], dtype=np.int64)
    counts = np.zeros((len(starts), 4), dtype=np.int64)
    for j, (s, e) in enumerate(zip(starts, ends, strict=True)):
        counts[j] = np.bincount(frames[s - 1 : e], minlength=4)[:4]
    return {
        "id": row.id,
        "emotions": {name: counts[:, k].tolist() for k, name in enumerate(chunks.EMOTION_NAMES)},
        "scenes": [s for s in row.scenes if s["end_frame"] >= starts[0] and s["start_frame"] <= ends[-1]]
        if starts
        else [],
    }


def timeline(
    session: Session, rec: Recording, *, start: int | None, end: int | None, bins: int, compare: int | None = None
) -> dict[str, Any]:
    """Per-bin valence counts, faces by label, the biggest face, scene bands, block maxima."""
    total = repo.last_frame(session, recording_id=rec.id)
    beta = int(rec.settings.get("beta") or 10)
    start = max(1, start or 1)
    end = min(total, end or total)
    out: dict[str, Any] = {"recording": rec.id, "frames": total, "start": start, "end": end, "beta": beta}
    if total == 0 or start > end:
        empty = _columns(np.zeros(0, chunks.BIN_DTYPE), start, 1, end)
        return {**out, "bin_frames": 1, "bins": 0, **empty, "scenes": [], "blocks": None, "compare": None}
    span = end - start + 1
    width = math.ceil(span / bins)
    if width >= chunks.BIN_FRAMES:
        width = math.ceil(width / chunks.BIN_FRAMES) * chunks.BIN_FRAMES
    first = ((start - 1) // width) * width + 1  # whole bins on a grid of their width: a pan keeps their edges
    count = math.ceil((end - first + 1) / width)
    last = min(total, first + count * width - 1)
    want_blocks = math.ceil(span / beta) <= bins and span <= MAX_BLOCK_FRAMES
    b0 = ((start - 1) // beta) * beta + 1  # whole blocks, as Algorithm 1 sees them
    b1 = min(total, ((end - 1) // beta + 1) * beta)
    packed = None
    if width >= chunks.BIN_FRAMES:
        grouped = _from_summaries(session, rec.id, first, last, width)
    else:
        lo, hi = (min(first, b0), max(last, b1)) if want_blocks else (first, last)
        packed = repo.frames(session, recording_id=rec.id, start=lo, end=hi)
        inside = chunks.select(packed, first, last)
        where = ((inside.frames["number"] - first) // width).astype(np.int64)
        grouped = chunks.group(chunks.frame_bins(inside), where, count)
    columns = _columns(grouped, first, width, last)
    blocks = None
    if want_blocks:
        if packed is None:
            packed = repo.frames(session, recording_id=rec.id, start=b0, end=b1)
        blocks = _block_maxima(chunks.select(packed, b0, b1), beta)
    scenes = [
        {"number": s.number, "start_frame": s.start_frame, "end_frame": s.end_frame, "emotion": s.emotion}
        for s in repo.scenes(session, recording_id=rec.id)
        if s.end_frame >= start and s.start_frame <= end
    ]
    compared = None
    if compare is not None:
        compared = _compare(session, rec, compare, columns["bin_start"], columns["bin_end"])
    return {
        **out,
        "bin_frames": width,
        "bins": len(grouped),
        **columns,
        "scenes": scenes,
        "blocks": blocks,
        "compare": compared,
    }
