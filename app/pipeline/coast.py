"""Answers from tracks: a live frame that cannot be read in time is answered from what the last
frame read left, each face tracked there moved on to this frame's time with its smoothed reading.

The analyzer hands out a :class:`TracksSnapshot` (copies) after each frame it reads, so frames can
be answered from it on another thread while the next read runs; nothing here touches a tracker,
a smoother or a picture.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from app.pipeline.config import PipelineConfig
from app.pipeline.fuse import fused_result, make_face
from app.pipeline.track import Coast
from app.pipeline.types import EMOTIONS, Face, FrameResult

Floats = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class TracksSnapshot:
    """The tracks seen at the last detection, when frame ``number`` (at ``time_s``) had been read;
    each with its smoothed reading (the 7 probabilities, then the reliability), None before its
    first reading."""

    number: int
    time_s: float
    tracks: tuple[tuple[Coast, Floats | None], ...] = ()


def answer_from_tracks(
    snapshot: TracksSnapshot, number: int, time_s: float | None, config: PipelineConfig, *, reliability: bool
) -> tuple[FrameResult, FrameResult]:
    """Frame ``number`` answered from ``snapshot``: its forward result (a face for each track with
    a reading) and its raw one for a later two-sided pass (every tracked face, read by nobody:
    weight 0). ``reliability``: the method computes reliabilities (the reading's last column)."""
    now = time_s if time_s is not None else snapshot.time_s
    faces, raw = [], []
    area = 0.0
    for coast, reading in snapshot.tracks:
        box = coast.at(now)
        area = max(area, box.area)
        raw.append(Face(box, (0.0,) * len(EMOTIONS), coast.id, 0.0))
        if reading is not None:
            r = float(reading[-1]) if reliability else None
            faces.append(make_face(box, reading[: len(EMOTIONS)], coast.id, r))
    stamp = _Stamp(number, time_s, None)
    return fused_result(stamp, faces, area, config), fused_result(stamp, raw, area, config, read_only=True)


@dataclass(frozen=True, slots=True)
class _Stamp:
    number: int
    time_s: float | None
    file: str | None
