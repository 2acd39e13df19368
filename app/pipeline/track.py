"""Face tracks: a Kalman, ByteTrack-style tracker (the default method's) and a small IoU tracker."""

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


@dataclass(frozen=True, slots=True)
class TrackerSettings:
    """How the Kalman tracker associates faces; sizes are relative to the face height."""

    #: detections at or above this score are matched first and may start tracks (ByteTrack's high set)
    high_score: float = 0.75
    #: a track not matched for longer than this (seconds) ends
    max_age_s: float = 1.5
    #: centre distance a match may have, in face heights, plus this much more per second unseen
    max_centre_dist: float = 0.9
    centre_dist_per_s: float = 1.5
    #: the two heights may differ by at most this factor
    max_scale_change: float = 1.6
    #: the centre distance allowed is never under this many pixels: the camera's own motion is in
    #: pixels, whatever the face size, so small far faces swept across need the floor
    min_gate_px: float = 0.0


@dataclass(frozen=True, slots=True)
class Coast:
    """A track as its last detection left it: enough to place its face at a later time without the
    filter (a copy: the tracker may go on meanwhile)."""

    id: int
    box: FaceBox  # the last detected box
    time_s: float  # when it was detected
    velocity: tuple[float, float, float]  # the filter's px/s of centre x, centre y and height

    def at(self, time_s: float) -> FaceBox:
        """The last detected box moved and grown at the filter's velocities to ``time_s`` (the
        filter's own position lags a detection; its velocities are what it adds)."""
        dt = time_s - self.time_s
        b = self.box
        vx, vy, vh = self.velocity
        h = max(1.0, b.h + vh * dt)
        w = b.w * h / max(b.h, 1e-6)
        cx, cy = b.x + b.w / 2 + vx * dt, b.y + b.h / 2 + vy * dt
        return FaceBox(float(cx - w / 2), float(cy - h / 2), float(w), float(h), b.score)


class _KalmanTrack:
    """Constant velocity and constant growth of (centre x, centre y, height); width from the aspect."""

    __slots__ = ("aspect", "cov", "id", "last_box", "last_time", "mean", "time")

    def __init__(self, track_id: int, box: FaceBox, time_s: float) -> None:
        self.id = track_id
        h = max(box.h, 1.0)
        self.mean = np.array([box.x + box.w / 2, box.y + box.h / 2, h, 0.0, 0.0, 0.0])
        self.cov = np.diag(np.square([0.1 * h, 0.1 * h, 0.1 * h, 2.0 * h, 2.0 * h, 0.5 * h]))
        self.aspect = box.w / h
        self.last_box = box
        self.time = self.last_time = time_s

    def predict(self, time_s: float) -> None:
        dt = max(0.0, time_s - self.time)
        if dt == 0.0:
            return
        f = np.eye(6)
        f[0, 3] = f[1, 4] = f[2, 5] = dt
        h = self.mean[2]
        # white-acceleration noise, proportional to the face size (a near face moves more pixels)
        q = np.diag(np.square([0.05 * h, 0.05 * h, 0.05 * h, 1.0 * h, 1.0 * h, 0.3 * h]) * dt)
        self.mean = f @ self.mean
        self.mean[2] = max(self.mean[2], 1.0)
        self.cov = f @ self.cov @ f.T + q
        self.time = time_s

    def update(self, box: FaceBox) -> None:
        z = np.array([box.x + box.w / 2, box.y + box.h / 2, max(box.h, 1.0)])
        r = np.diag(np.square([0.08 * z[2], 0.08 * z[2], 0.08 * z[2]]))
        s = self.cov[:3, :3] + r
        gain = self.cov[:, :3] @ np.linalg.inv(s)
        self.mean = self.mean + gain @ (z - self.mean[:3])
        self.cov = self.cov - gain @ self.cov[:3, :]
        self.aspect = 0.7 * self.aspect + 0.3 * box.w / max(box.h, 1.0)
        self.last_box = box
        self.last_time = self.time

    def box(self) -> FaceBox:
        cx, cy, h = self.mean[:3]
        w = h * self.aspect
        return FaceBox(float(cx - w / 2), float(cy - h / 2), float(w), float(h), 1.0)

    def extrapolate(self, time_s: float) -> FaceBox:
        """The last detected box moved and grown at the filter's velocities to ``time_s``."""
        return self.coast().at(time_s)

    def coast(self) -> Coast:
        vx, vy, vh = (float(v) for v in self.mean[3:6])
        return Coast(self.id, self.last_box, self.last_time, (vx, vy, vh))


class KalmanTracker:
    """A ByteTrack-style face tracker: a Kalman filter per track, two-stage association by score.

    Each track predicts where its face is now (constant velocity of centre and height, so faces
    growing as the robot approaches and sliding as it sweeps are followed); detections at or above
    ``high_score`` are matched first, the weaker ones then only to tracks still unmatched (and start
    none); the median displacement of the matched faces (the camera's own motion, as the robot
    sweeps) moves the predictions of the unmatched ones too. A match needs the centre within
    ``max_centre_dist`` face heights of the prediction (more the longer the track was unseen) and
    a plausible size change; pairs are taken best first by IoU and normalised centre distance.
    A track unseen for ``max_age_s`` seconds ends, so a person hidden for a moment keeps their id.
    """

    def __init__(self, settings: TrackerSettings | None = None, *, fps: float = 15.0) -> None:
        self.settings = settings or TrackerSettings()
        self.fps = fps
        self._tracks: list[_KalmanTrack] = []
        self._next_id = 1
        self._updated: float | None = None  # time of the last detections given

    def update(self, frame_number: int, boxes: Sequence[FaceBox], time_s: float | None = None) -> list[int | None]:
        """Track id of each box, in the order given (None: a weak detection that matched no track)."""
        now = (frame_number - 1) / self.fps if time_s is None else time_s
        self._updated = now
        cfg = self.settings
        self._tracks = [t for t in self._tracks if now - t.last_time <= cfg.max_age_s]
        for t in self._tracks:
            t.predict(now)
        ids: list[int | None] = [None] * len(boxes)
        free = set(range(len(self._tracks)))
        strong = [i for i, b in enumerate(boxes) if b.score >= cfg.high_score]
        weak = [i for i, b in enumerate(boxes) if b.score < cfg.high_score]
        for stage in (strong, weak):
            moves = []
            for ti, bi in self._associate(stage, boxes, free, now):
                track = self._tracks[ti]
                moves.append(_centre(boxes[bi]) - track.mean[:2])
                track.update(boxes[bi])
                ids[bi] = track.id
                free.discard(ti)
            if moves:  # the camera moved: the unmatched faces of the group moved with it
                shift = np.median(np.asarray(moves), axis=0)
                for ti in free:
                    self._tracks[ti].mean[:2] += shift
        for bi in strong:
            if ids[bi] is None:
                track = _KalmanTrack(self._next_id, boxes[bi], now)
                self._next_id += 1
                self._tracks.append(track)
                ids[bi] = track.id
        return ids

    def steady(self, recent_s: float = 0.5) -> bool:
        """Whether the last detections found every face tracked in the ``recent_s`` before them
        (if one was missed, the next frame had better be detected rather than coasted)."""
        last = self._updated
        return last is not None and all(t.last_time == last for t in self._tracks if last - t.last_time <= recent_s)

    def smallest_recent(self, recent_s: float = 0.5) -> float | None:
        """The smallest face height among the tracks found in the ``recent_s`` before the last
        detections (None: no such track)."""
        last = self._updated
        if last is None:
            return None
        heights = [t.last_box.h for t in self._tracks if last - t.last_time <= recent_s]
        return min(heights) if heights else None

    def expected(self, time_s: float, recent_s: float = 0.5) -> list[tuple[int, FaceBox]]:
        """Where the faces of the tracks seen in the ``recent_s`` before ``time_s`` should be then
        (each last box extrapolated): the places to look again for a face a detection missed."""
        return [(t.id, t.extrapolate(time_s)) for t in self._tracks if 0.0 <= time_s - t.last_time <= recent_s]

    def seen(self) -> list[Coast]:
        """The tracks seen in the last detections, as they were then (copies)."""
        return [t.coast() for t in self._tracks if self._updated is not None and t.last_time == self._updated]

    def coast(self, time_s: float) -> list[tuple[int, FaceBox]]:
        """Between detections: each track seen in the last detections, with its box extrapolated to
        ``time_s`` (its last detection score). Tracks unseen then are not shown (they may be gone).
        The filters are left as they are: tracking is the same as on the detected frames alone."""
        return [
            (t.id, t.extrapolate(time_s))
            for t in self._tracks
            if self._updated is not None and t.last_time == self._updated
        ]

    def _associate(
        self, candidates: list[int], boxes: Sequence[FaceBox], free: set[int], now: float
    ) -> list[tuple[int, int]]:
        cfg = self.settings
        pairs = []
        for ti in free:
            track = self._tracks[ti]
            predicted = track.box()
            unseen = now - track.last_time
            for bi in candidates:
                b = boxes[bi]
                scale = max(b.h, predicted.h) / max(min(b.h, predicted.h), 1e-6)
                if scale > cfg.max_scale_change:
                    continue
                height = max(predicted.h, b.h, 1e-6)
                dist = _centre_distance(predicted, b) / height
                gate = max(cfg.max_centre_dist + cfg.centre_dist_per_s * unseen, cfg.min_gate_px / height)
                if dist > gate:
                    continue
                pairs.append((dist - iou(predicted, b), ti, bi))
        pairs.sort()
        matched: list[tuple[int, int]] = []
        used_t: set[int] = set()
        used_b: set[int] = set()
        for _, ti, bi in pairs:
            if ti in used_t or bi in used_b:
                continue
            used_t.add(ti)
            used_b.add(bi)
            matched.append((ti, bi))
        return matched


def _centre(b: FaceBox) -> np.ndarray:
    return np.array([b.x + b.w / 2, b.y + b.h / 2])


def _centre_distance(a: FaceBox, b: FaceBox) -> float:
    return float(np.hypot(a.x + a.w / 2 - b.x - b.w / 2, a.y + a.h / 2 - b.y - b.h / 2))
