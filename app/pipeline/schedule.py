"""When to detect, when to search for far faces and where, when to read a face: the engine's
scheduling policy, as pure functions of what the analyzer knows (times in seconds).

The costly steps of a frame are the detector on the whole frame, the far-face search (the frame,
or parts of it, scaled up) and the classifier on each face. None of them is needed on every frame
of a robot's video: faces move smoothly between detections (the Kalman tracks predict them), a
group's far faces stay where the tracks say, and a stable, reliable expression read a moment ago
is what the smoother would carry anyway. ``FrameAnalyzer`` (app/pipeline/analyzer.py) asks these
functions on each frame; a live stream asks :func:`frame_to_read` which frame to read next and
:func:`live_answer` how to answer each frame, in order (app/worker/live_engine.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from app.pipeline.types import FaceBox

#: a rate a second compared with a gap in seconds: the next one is due a millisecond early, so
#: 15 a second on 15 fps video is every frame despite rounding of frame times
EARLY_S = 1e-3


def due(now: float, last: float | None, per_s: float) -> bool:
    """Whether something done at most ``per_s`` times a second (0: every time), last done at
    ``last`` (None: never), is due at ``now``. A clock that went back (a new stream) makes it due."""
    if per_s <= 0 or last is None:
        return True
    gap = now - last
    return not 0 <= gap < 1.0 / per_s - EARLY_S


def detect_due(now: float, last: float | None, per_s: float, *, steady: bool) -> bool:
    """Whether the frame at ``now`` is detected (else its tracks coast to it): at most ``per_s``
    times a second, and on the next frame whenever the last detection missed a face tracked a
    moment before (``steady`` False: a lost face is looked for at once)."""
    return due(now, last, per_s) or not steady


@dataclass(frozen=True, slots=True)
class ReadPolicy:
    """How often a tracked face is read. A track is *stable* once its last ``stable_after``
    readings had one valence, each with reliability at least ``stable_reliability``; a stable
    track is read at most ``stable_per_s`` times a second, any other at most ``per_s``
    (0: every frame it is detected). ``stable_per_s`` 0: stable tracks are read as often."""

    per_s: float = 15.0
    stable_per_s: float = 0.0
    stable_after: int = 3
    stable_reliability: float = 0.8

    def rate(self, stable: bool) -> float:
        if stable and self.stable_per_s > 0:
            return min(self.stable_per_s, self.per_s) if self.per_s > 0 else self.stable_per_s
        return self.per_s


@dataclass(frozen=True, slots=True)
class Stability:
    """What the read policy keeps of a track's readings: the valence of the latest ones, how many
    in a row had it (each reliable enough), and when the track was last read."""

    valence: int = -1
    run: int = 0
    read_at: float | None = None

    def stable(self, policy: ReadPolicy) -> bool:
        return self.run >= policy.stable_after


def after_reading(state: Stability, valence: int, reliability: float, policy: ReadPolicy) -> Stability:
    """The track's state once a reading of ``valence`` (an index) with ``reliability`` came in:
    an unreliable reading or another valence starts the run again."""
    if reliability < policy.stable_reliability:
        return Stability(valence, 0, state.read_at)
    run = state.run + 1 if valence == state.valence else 1
    return Stability(valence, run, state.read_at)


def read_due(now: float, state: Stability | None, policy: ReadPolicy) -> bool:
    """Whether a face of a track with ``state`` (None: a new or untracked face) is read now."""
    if state is None:
        return True
    return due(now, state.read_at, policy.rate(state.stable(policy)))


class FarSearch(StrEnum):
    """What a frame's far-face search covers."""

    NONE = "none"  # faces near enough: no search
    REGIONS = "regions"  # only around the small faces tracked (where they will be)
    FRAME = "frame"  # the whole frame scaled up (a new group may be anywhere)


@dataclass(frozen=True, slots=True)
class FarPolicy:
    """When the far-face search runs, and on what. ``below_px``: a frame with a tracked face
    smaller than this, or with no face found this big, is searched. The whole frame is searched
    at most ``frame_per_s`` times a second (0: each time, the search of the whole frame alone);
    between, only the regions around the small tracked faces (``region_pad`` face heights on each
    side of the box where the track expects the face)."""

    below_px: float = 40.0
    frame_per_s: float = 0.0
    region_pad: float = 1.5
    #: how long the small faces a whole-frame search found are searched around after it (the
    #: tracker's recent window for its own faces)
    found_keep_s: float = 0.5


def far_search(
    now: float, last_frame_search: float | None, smallest_tracked: float | None, policy: FarPolicy
) -> FarSearch:
    """The far search due on a frame *before* the detector ran: ``smallest_tracked`` is the
    smallest face of the tracks found a moment ago (None: none). The whole frame is due at most
    ``frame_per_s`` times a second; between, a frame tracking small faces searches around them.
    Frames with no small tracked face are decided after the detector, by
    :func:`far_search_after`."""
    if smallest_tracked is None or smallest_tracked >= policy.below_px:
        return FarSearch.NONE
    if policy.frame_per_s <= 0 or due(now, last_frame_search, policy.frame_per_s):
        return FarSearch.FRAME
    return FarSearch.REGIONS


def far_search_after(
    now: float, last_frame_search: float | None, biggest_found: float | None, policy: FarPolicy
) -> bool:
    """Whether the whole frame is searched for far faces after the detector found faces of at
    most ``biggest_found`` px (None: none): nobody near, so a far group may be about; at most
    ``frame_per_s`` times a second."""
    if biggest_found is not None and biggest_found >= policy.below_px:
        return False
    return policy.frame_per_s <= 0 or due(now, last_frame_search, policy.frame_per_s)


def far_targets(
    tracked: list[FaceBox],
    found: list[FaceBox],
    now: float,
    found_at: float | None,
    policy: FarPolicy,
) -> list[FaceBox]:
    """The faces a region search looks around: where the tracks expect their faces (``tracked``),
    and the small faces the last whole-frame search found at ``found_at`` (``found``) for
    ``found_keep_s`` after it, those no tracked face covers. A far face detected weakly starts no
    track, yet it is where a far group is: without it, such a face would be looked for again only
    at the next whole-frame search."""
    targets = list(tracked)
    if found_at is None or not 0.0 <= now - found_at <= policy.found_keep_s:
        return targets
    return targets + [b for b in found if b.h < policy.below_px and not any(b.same_face(t) for t in tracked)]


@dataclass(frozen=True, slots=True)
class Region:
    """A rectangle of the frame, in its pixels (integers, inside the frame)."""

    x: int
    y: int
    w: int
    h: int

    @property
    def area(self) -> int:
        return self.w * self.h


def far_regions(
    expected: list[FaceBox], width: int, height: int, pad: float, *, below_px: float, align: int = 32
) -> list[Region]:
    """Where to search for far faces between whole-frame searches: each expected face under
    ``below_px`` grown by ``pad`` face heights on each side and clipped to the frame, overlapping ones
    merged (a group is one region), sides rounded up to ``align`` px (a few distinct input sizes for
    the detector). Regions never overlap: two that would after rounding are merged too."""
    boxes = []
    for b in expected:
        if b.h >= below_px:
            continue
        m = pad * max(b.h, 1.0)
        x0, y0 = max(0.0, b.x - m), max(0.0, b.y - m)
        x1, y1 = min(float(width), b.x + b.w + m), min(float(height), b.y + b.h + m)
        if x1 > x0 and y1 > y0:  # a face expected wholly outside the frame has nothing to search
            boxes.append([x0, y0, x1, y1])
    merged = _merge_all(boxes)
    while True:
        regions = [_aligned_region(box, width, height, align) for box in merged]
        pair = _overlapping_pair(regions)
        if pair is None:
            return regions
        i, j = pair
        one, two = merged[i], merged[j]
        merged[i] = [min(one[0], two[0]), min(one[1], two[1]), max(one[2], two[2]), max(one[3], two[3])]
        del merged[j]


def _aligned_region(box: list[float], width: int, height: int, align: int) -> Region:
    x0, y0, x1, y1 = box
    w = min(width, -(-max(1, round(x1 - x0)) // align) * align)
    h = min(height, -(-max(1, round(y1 - y0)) // align) * align)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    x = int(min(max(0, round(cx - w / 2)), width - w))
    y = int(min(max(0, round(cy - h / 2)), height - h))
    return Region(x, y, w, h)


def _overlapping_pair(regions: list[Region]) -> tuple[int, int] | None:
    for i, a in enumerate(regions):
        for j in range(i + 1, len(regions)):
            b = regions[j]
            if a.x < b.x + b.w and b.x < a.x + a.w and a.y < b.y + b.h and b.y < a.y + a.h:
                return i, j
    return None


def _merge_all(boxes: list[list[float]]) -> list[list[float]]:
    """Merge overlapping boxes until none overlap (one pass can leave two merged boxes overlapping)."""
    changed = True
    while changed:
        changed = False
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                a, b = boxes[i], boxes[j]
                if a[0] <= b[2] and b[0] <= a[2] and a[1] <= b[3] and b[1] <= a[3]:
                    boxes[i] = [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])]
                    del boxes[j]
                    changed = True
                    break
            if changed:
                break
    return boxes


class LiveAnswer(StrEnum):
    """How a live frame is answered."""

    READ = "read"  # analysed: detected (or coasted by the detect rate) and its faces read
    TRACKS = "tracks"  # answered from the tracks of the last frame read: predicted boxes, last readings


def live_answer(
    *, read: bool, reading: bool, superseded: bool, tracks: bool, waited_s: float, within_s: float
) -> LiveAnswer | None:
    """How the oldest unanswered live frame is answered now, or None: not yet (frames are answered
    in order). ``read``: its reading is done; ``reading``: it is being read; ``superseded``: it never
    will be (a newer frame is read instead, or it has no picture to read); ``tracks``: a frame has
    been read, so there are tracks to answer from; ``waited_s``: since it arrived; ``within_s``:
    the time it may wait for its reading (0: as long as its reading takes).

    A frame still to be read waits for its reading until its time is up, then is answered from the
    tracks; one that will not be read is answered from the tracks at once. Before the first reading
    there is nothing to answer from, so the first frames wait for it."""
    if read:
        return LiveAnswer.READ
    if not tracks:
        return None
    if superseded or (within_s > 0 and waited_s >= within_s):
        return LiveAnswer.TRACKS
    return None


def frame_to_read(
    first: int | None, newest: int | None, last_picked: int, *, any_read: bool, every: bool = False
) -> int | None:
    """The frame the live engine reads next, once it is free (None: wait for one), of the frames
    waiting with a picture (``first`` the oldest of those it has not taken yet, ``newest`` the
    newest): the newest, the frames before it answered from the tracks it leaves; before any frame
    was read, the first (so no frame is answered from a later frame's readings); with ``every``
    (the client waits for each reading: ``answer_within_ms`` 0), each in turn. Only a frame newer
    than the last one taken (``last_picked``) is read."""
    pick = newest if any_read and not every else first
    return pick if pick is not None and pick > last_picked else None


@dataclass(frozen=True, slots=True)
class BackPressure:
    """When the client is asked to send fewer frames: when more than ``max_share`` of the answers
    of the last ``window`` carried readings older than ``max_stale_s`` (the engine reads too few of
    the frames sent to follow the faces). It is asked for the rate the engine read at over that
    window (at most ``factor`` times the rate it sent at), never under ``min_fps``."""

    window: int = 30
    max_share: float = 0.5
    max_stale_s: float = 0.5
    factor: float = 0.7
    min_fps: float = 2.0


def suggested_fps(stale_s: list[float], sending_fps: float, read_fps: float, policy: BackPressure) -> float | None:
    """The rate to ask the client for after answers whose readings were ``stale_s`` old (the latest
    last), or None: keep on. ``sending_fps``: the rate frames came at over the window;
    ``read_fps``: the rate frames were read at."""
    recent = stale_s[-policy.window :]
    if len(recent) < policy.window or sending_fps <= 0:
        return None
    share = sum(s > policy.max_stale_s for s in recent) / len(recent)
    if share <= policy.max_share:
        return None
    return max(policy.min_fps, round(min(sending_fps * policy.factor, read_fps), 1))
