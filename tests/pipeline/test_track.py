from __future__ import annotations

import numpy as np
import pytest

from app.pipeline.track import IoUTracker, iou
from app.pipeline.types import FaceBox


def box(x: float, y: float = 0, side: float = 10) -> FaceBox:
    return FaceBox(x, y, side, side, 1.0)


def test_iou() -> None:
    assert iou(box(0), box(0)) == 1.0
    assert iou(box(0), box(20)) == 0.0
    assert iou(box(0), box(5)) == pytest.approx(50 / 150)


def test_ids_follow_moving_faces_and_survive_a_short_miss() -> None:
    tracker = IoUTracker(min_iou=0.3, max_age=2)
    a, b = tracker.update(1, [box(0), box(100)])
    assert tracker.update(2, [box(102), box(2)]) == [b, a]  # order of detections does not matter
    assert tracker.update(3, []) == []
    assert tracker.update(4, [box(3)]) == [a]  # missed for one frame, same id
    assert tracker.update(8, [box(4)]) != [a]  # lost for longer than max_age: a new track


def test_greedy_matching_prefers_the_best_overlap() -> None:
    tracker = IoUTracker(min_iou=0.1)
    (a,) = tracker.update(1, [box(0)])
    ids = tracker.update(2, [box(6), box(1)])
    assert ids[1] == a and ids[0] != a


def test_smoothing_is_an_exponential_average() -> None:
    tracker = IoUTracker()
    (t,) = tracker.update(1, [box(0)])
    first = tracker.smooth(t, np.array([1.0, 0.0]), 0.25)
    np.testing.assert_allclose(first, [1.0, 0.0])
    second = tracker.smooth(t, np.array([0.0, 1.0]), 0.25)
    np.testing.assert_allclose(second, [0.75, 0.25])
