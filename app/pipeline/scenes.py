"""Scene segmentation: the paper's Algorithm 1, offline and online.

The n frames are split into k blocks of frames (BOF) of ``beta`` frames; the last block may be
shorter and is a block like the others. In each block the biggest face area ``bf[j]`` and the
frame holding it are found. Walking the blocks in order, when ``bf[j] > bf[j+1]`` the faces got
smaller: the robot has left the group, so the scene ends at the frame holding ``bf[j]`` and the
next one starts on the frame after it.

Rules the paper leaves open, fixed here:

- **Blocks with no face** take no part in the comparison: a block is compared with the next block
  that has a face. A detector miss in the middle of an approach therefore does not cut a scene.
- **Ties**: within a block the earliest frame holding the maximum is used; between blocks the
  comparison is strict (``bf[j] == bf[j+1]`` is no cut), as in the paper.
- Scenes are contiguous, do not overlap and cover frames 1..n; a video with no face at all is one
  scene.
- **Key frame**: the frame holding the biggest face of the scene (its first frame if it has none).

Beyond the paper, ``min_drop`` asks the biggest face to shrink by that fraction before a scene is
cut (``bf[j+1] < (1 - min_drop) * bf[j]``), so that the jitter of one group's face size does not
cut it into many scenes. ``min_drop = 0`` is the paper's rule exactly. And ``stat="median"``
compares blocks by the median over their frames (those with a face) of each frame's biggest face
instead of the block's maximum: one frame's spike (a box that jumps for a frame, a weak false face
in background texture) then moves nothing. The cut falls on the frame holding the biggest face
of the two blocks compared (the paper's rule gives the earlier block's, the bigger under its
maximum).
"""

from __future__ import annotations

import statistics
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from app.pipeline.types import FrameResult


@dataclass(frozen=True, slots=True)
class Block:
    index: int  # 1-based
    start: int  # first frame number
    end: int  # last frame number
    biggest_area: float  # 0 when the block has no face (with the median statistic: the median)
    biggest_frame: int | None  # frame number holding the block's biggest face; None when no face
    peak_area: float = 0.0  # the block's biggest face (= biggest_area with the paper's maximum)


@dataclass(frozen=True, slots=True)
class SceneSpan:
    number: int
    start_frame: int
    end_frame: int


#: how a block's frames are summed up for the comparison: the paper's maximum, or their median
BLOCK_STATS = ("max", "median")


def _block(index: int, start: int, chunk: Sequence[float], stat: str) -> Block:
    """Block ``index`` of the frames ``start``.. (``chunk``: their biggest face areas)."""
    best = max(chunk)
    frame = start + list(chunk).index(best) if best > 0 else None
    value = best
    if stat == "median" and best > 0:
        value = statistics.median(a for a in chunk if a > 0)
    return Block(index, start, start + len(chunk) - 1, float(value), frame, float(best))


def biggest_face_per_block(areas: Sequence[float], beta: int, stat: str = "max") -> list[Block]:
    """``areas[i]`` is the biggest face area of frame i+1 (0 for no face); ``stat`` one of
    :data:`BLOCK_STATS` (``biggest_area`` is then that block's median)."""
    if stat not in BLOCK_STATS:
        raise ValueError(f"unknown block statistic {stat!r}; use one of {BLOCK_STATS}")
    return [
        _block(b, start + 1, areas[start : start + beta], stat)
        for b, start in enumerate(range(0, len(areas), beta), start=1)
    ]


def is_cut(previous: Block, block: Block, min_drop: float) -> bool:
    """Did the biggest face shrink from ``previous`` to ``block`` (both with faces)?"""
    return previous.biggest_area * (1.0 - min_drop) > block.biggest_area


def cut_frame(previous: Block, block: Block) -> int:
    """Where the scene ends when the faces shrank from ``previous`` to ``block``: at the biggest
    face of the two blocks (the paper: ``previous``'s, which is the bigger under its maximum; with
    the median, a group left in the middle of ``block`` has its closest face there)."""
    assert previous.biggest_frame is not None and block.biggest_frame is not None
    return block.biggest_frame if block.peak_area > previous.peak_area else previous.biggest_frame


def scene_cuts(blocks: Iterable[Block], min_drop: float = 0.0) -> list[int]:
    """Frame numbers at which a scene ends (each starts a new one on the next frame)."""
    cuts: list[int] = []
    previous: Block | None = None
    for block in blocks:
        if block.biggest_frame is None:
            continue
        if previous is not None and is_cut(previous, block, min_drop):
            end = cut_frame(previous, block)
            if not cuts or end > cuts[-1]:  # (the median's cut may fall where the last one did)
                cuts.append(end)
        previous = block
    return cuts


def spans_from_cuts(cuts: Sequence[int], n_frames: int) -> list[SceneSpan]:
    """Scenes ending at each cut, the last at the last frame. A cut on the last frame (the median's
    cut may fall on the last block's biggest face) starts no scene: there is no frame after it."""
    spans = []
    start = 1
    for number, end in enumerate([*(c for c in cuts if c < n_frames), n_frames], start=1):
        spans.append(SceneSpan(number, start, end))
        start = end + 1
    return spans


def segment_scenes(areas: Sequence[float], beta: int, min_drop: float = 0.0, stat: str = "max") -> list[SceneSpan]:
    """Offline Algorithm 1 over the biggest face area of every frame."""
    if not areas:
        return []
    return spans_from_cuts(scene_cuts(biggest_face_per_block(areas, beta, stat), min_drop), len(areas))


class OnlineSegmenter:
    """Algorithm 1 computed frame by frame, for live streams.

    Feed each frame's biggest face area to :meth:`push`; it returns the scenes closed by that
    frame (a scene closes when the block after it is complete). :meth:`finish` closes the rest.
    The spans produced are identical to :func:`segment_scenes` on the same input.
    """

    def __init__(self, beta: int, min_drop: float = 0.0, stat: str = "max") -> None:
        if stat not in BLOCK_STATS:
            raise ValueError(f"unknown block statistic {stat!r}; use one of {BLOCK_STATS}")
        self.beta = beta
        self.min_drop = min_drop
        self.stat = stat
        self.frames = 0
        self._scene_start = 1
        self._scene_number = 1
        self._block_areas: list[float] = []
        self._block_start = 1
        self._previous: Block | None = None

    @property
    def current_scene(self) -> int:
        return self._scene_number

    @property
    def current_scene_start(self) -> int:
        return self._scene_start

    def push(self, area: float) -> list[SceneSpan]:
        self.frames += 1
        self._block_areas.append(area)
        if len(self._block_areas) < self.beta:
            return []
        return self._close_block()

    def finish(self) -> list[SceneSpan]:
        closed = []
        if self.frames >= self._block_start:
            closed = self._close_block()
        if self.frames >= self._scene_start:
            closed.append(SceneSpan(self._scene_number, self._scene_start, self.frames))
            self._scene_start = self.frames + 1
            self._scene_number += 1
        return closed

    def _close_block(self) -> list[SceneSpan]:
        index = (self._block_start - 1) // self.beta + 1
        block = _block(index, self._block_start, self._block_areas, self.stat)
        self._block_start, self._block_areas = self.frames + 1, []
        closed = []
        if block.biggest_frame is not None:
            prev = self._previous
            if prev is not None and prev.biggest_frame is not None and is_cut(prev, block, self.min_drop):
                end = cut_frame(prev, block)
                if end >= self._scene_start:
                    closed.append(SceneSpan(self._scene_number, self._scene_start, end))
                    self._scene_start = end + 1
                    self._scene_number += 1
            self._previous = block
        return closed


#: A face track counts as a person in a scene when it is seen in at least this many of its frames
#: and in at least this share of the frames of the scene's longest track.
PEOPLE_MIN_FRAMES = 3
PEOPLE_MIN_SHARE = 0.2


def count_people(
    frames: Iterable[FrameResult], min_frames: int = PEOPLE_MIN_FRAMES, min_share: float = PEOPLE_MIN_SHARE
) -> int:
    """People in a scene: its distinct face tracks that last (seen in ``min_frames`` frames and in
    ``min_share`` of the longest track's): a one-off false detection, or the first glimpses of a
    far face before its track settles, are nobody. Without tracks (the paper's method), the most
    faces seen in one frame. The scene cards, the JSON and the database all count with this."""
    seen: dict[int, int] = {}
    most_faces = 0
    for f in frames:
        most_faces = max(most_faces, len(f.faces))
        for face in f.faces:
            if face.track is not None:
                seen[face.track] = seen.get(face.track, 0) + 1
    if not seen:
        return most_faces
    need = max(min_frames, min_share * max(seen.values()))
    lasting = sum(1 for n in seen.values() if n >= need)
    return lasting or min(most_faces, len(seen))
