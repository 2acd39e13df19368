"""A small IoU tracker that gives faces stable ids, and per-track smoothing of probabilities."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from app.pipeline.types import FaceBox


def iou(a: FaceBox, b: FaceBox) -> float:
    x0, y0 = max(a.x, b.x), max(a.y, b.y)
    x1, y1 = min(a.x + a.w, b.x + b.w), min(a.y + a.h, b.y + b.h)
    inter = max(0.0, x1 - x0) * max(0.0, y1 - y0)
    union = a.area + b.area - inter
    return inter / union if union > 0 else 0.0


@dataclass(slots=True)
class _Track:
    id: int
    box: FaceBox
    last_frame: int
    probs: np.ndarray | None = None


class IoUTracker:
    """Greedy IoU matching of each frame's boxes to the live tracks.

    The pair with the highest IoU is matched first; a box matching no track above
    ``min_iou`` starts a new track; a track unmatched for more than ``max_age`` frames ends.
    """

    def __init__(self, *, min_iou: float = 0.3, max_age: int = 5) -> None:
        self.min_iou = min_iou
        self.max_age = max_age
        self._tracks: list[_Track] = []
        self._next_id = 1

    def update(self, frame_number: int, boxes: Sequence[FaceBox]) -> list[int]:
        """Track id of each box, in the order given."""
        self._tracks = [t for t in self._tracks if frame_number - t.last_frame <= self.max_age]
        pairs = sorted(
            ((iou(t.box, b), ti, bi) for ti, t in enumerate(self._tracks) for bi, b in enumerate(boxes)),
            reverse=True,
        )
        ids: list[int | None] = [None] * len(boxes)
        used: set[int] = set()
        for overlap, ti, bi in pairs:
            if overlap < self.min_iou:
                break
            if ti in used or ids[bi] is not None:
                continue
            used.add(ti)
            ids[bi] = self._tracks[ti].id
            self._tracks[ti].box, self._tracks[ti].last_frame = boxes[bi], frame_number
        for bi, box in enumerate(boxes):
            if ids[bi] is None:
                track = _Track(self._next_id, box, frame_number)
                self._next_id += 1
                self._tracks.append(track)
                ids[bi] = track.id
        return [i for i in ids if i is not None]

    def _track(self, track_id: int) -> _Track:
        return next(t for t in self._tracks if t.id == track_id)

    def remember(self, track_id: int, probs: np.ndarray) -> None:
        self._track(track_id).probs = probs

    def last(self, track_id: int) -> np.ndarray | None:
        """The track's latest (smoothed) probabilities, None before its first reading."""
        return self._track(track_id).probs

    def smooth(self, track_id: int, probs: np.ndarray, alpha: float) -> np.ndarray:
        """Exponential moving average of a track's probabilities; ``alpha`` weighs the newest frame."""
        track = self._track(track_id)
        track.probs = probs if track.probs is None else alpha * probs + (1.0 - alpha) * track.probs
        return track.probs
