"""Answers from tracks: a snapshot's faces moved on to a later frame's time, with their readings."""

from __future__ import annotations

import numpy as np
import pytest

from app.pipeline.coast import TracksSnapshot, answer_from_tracks
from app.pipeline.config import PipelineConfig
from app.pipeline.track import Coast
from app.pipeline.types import EMOTIONS, FaceBox, Valence


def _reading(label: str, reliability: float) -> np.ndarray:
    probs = np.full(len(EMOTIONS), 0.02)
    probs[EMOTIONS.index(label)] = 1 - 0.02 * (len(EMOTIONS) - 1)
    return np.append(probs, reliability)


def test_each_tracked_face_moves_on_to_the_frame_s_time_with_its_reading() -> None:
    config = PipelineConfig.for_method("default")
    happy = Coast(1, FaceBox(100, 100, 40, 50, 0.9), 1.0, (10.0, -4.0, 6.0))
    unread = Coast(2, FaceBox(300, 100, 20, 25, 0.8), 1.0, (0.0, 0.0, 0.0))
    snapshot = TracksSnapshot(15, 1.0, ((happy, _reading("happy", 0.9)), (unread, None)))
    result, raw = answer_from_tracks(snapshot, 23, 1.5, config, reliability=True)
    assert result.number == raw.number == 23 and result.time_s == 1.5
    (face,) = result.faces  # the track with no reading yet is not shown
    assert face.track == 1 and face.valence is Valence.POSITIVE and face.reliability == pytest.approx(0.9)
    assert face.box.h == pytest.approx(53.0) and face.box.w == pytest.approx(40 * 53 / 50)
    cx, cy = face.box.x + face.box.w / 2, face.box.y + face.box.h / 2
    assert (cx, cy) == pytest.approx((120 + 5.0, 125 - 2.0))
    assert result.emotion is Valence.POSITIVE
    assert result.biggest_face_area == pytest.approx(face.box.area)  # every tracked face counts for the scenes
    # raw: every tracked face, read by nobody (weight 0), for the two-sided pass to fill in
    assert [f.track for f in raw.faces] == [1, 2] and all(f.reliability == 0.0 for f in raw.faces)
    assert raw.emotion is None


def test_no_tracks_answer_a_frame_with_no_faces() -> None:
    config = PipelineConfig.for_method("default")
    result, raw = answer_from_tracks(TracksSnapshot(0, 0.0), 1, 0.0, config, reliability=False)
    assert result.faces == () and raw.faces == () and result.emotion is None and result.biggest_face_area == 0
