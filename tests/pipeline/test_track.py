from __future__ import annotations

import numpy as np
import pytest

from app.pipeline.track import IoUTracker, KalmanTracker, TrackerSettings, iou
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


# --- the Kalman tracker (the default method's) ----------------------------------------------------

FPS = 15.0


def kalman() -> KalmanTracker:
    return KalmanTracker(TrackerSettings(), fps=FPS)


def run_tracker(tracker: KalmanTracker, frames: list[list[FaceBox]]) -> list[list[int | None]]:
    return [tracker.update(n, boxes, (n - 1) / FPS) for n, boxes in enumerate(frames, start=1)]


def group(
    n_frames: int, people: int, *, grow: tuple[float, float] = (22, 140), pan_px_s: float = 0.0
) -> list[list[FaceBox]]:
    """People side by side, faces growing from grow[0] to grow[1] px, the camera panning."""
    frames = []
    for i in range(n_frames):
        t = i / max(1, n_frames - 1)
        side = grow[0] + (grow[1] - grow[0]) * t
        shift = pan_px_s * i / FPS
        frames.append([FaceBox(100 + k * 1.4 * side + shift, 200 - side / 2, side, side, 0.9) for k in range(people)])
    return frames


def distinct(ids: list[list[int | None]]) -> set[int | None]:
    return {i for frame in ids for i in frame}


def test_faces_growing_as_the_robot_approaches_keep_one_track_each() -> None:
    ids = run_tracker(kalman(), group(60, 3))  # 22 -> 140 px in 4 s
    assert distinct(ids) == {1, 2, 3}
    assert all(frame == [1, 2, 3] for frame in ids)


def test_a_sweep_across_the_group_keeps_the_tracks() -> None:
    ids = run_tracker(kalman(), group(45, 3, grow=(60, 70), pan_px_s=-300.0))  # 20 px a frame
    assert distinct(ids) == {1, 2, 3}


def test_a_person_hidden_for_half_a_second_comes_back_with_the_same_id() -> None:
    frames = group(60, 2, grow=(40, 90))
    for i in range(25, 33):  # person 2 hidden for 8 frames (0.53 s)
        frames[i] = frames[i][:1]
    ids = run_tracker(kalman(), frames)
    assert distinct(ids) == {1, 2}
    assert ids[40] == [1, 2]


def test_a_track_unseen_longer_than_its_age_ends() -> None:
    tracker = kalman()
    tracker.update(1, [box(100, 100, 50)], 0.0)
    assert tracker.update(2, [box(100, 100, 50)], 1 / FPS) == [1]
    assert tracker.update(3, [box(100, 100, 50)], 3.0) == [2]  # 2.9 s later: a new person


def test_weak_detections_extend_tracks_but_start_none() -> None:
    tracker = kalman()
    weak = FaceBox(300, 100, 50, 50, 0.65)
    assert tracker.update(1, [box(100, 100, 50), weak], 0.0) == [1, None]
    assert tracker.update(2, [FaceBox(101, 100, 50, 50, 0.65)], 1 / FPS) == [1]


def test_two_people_side_by_side_do_not_swap_when_one_is_missed() -> None:
    tracker = kalman()
    a, b = box(100, 100, 60), box(180, 100, 60)
    assert tracker.update(1, [a, b], 0.0) == [1, 2]
    assert tracker.update(2, [b], 1 / FPS) == [2]
    assert tracker.update(3, [b, a], 2 / FPS) == [2, 1]


def test_one_person_moving_alone_is_not_taken_for_the_camera() -> None:
    tracker = kalman()
    still, walker = box(100, 100, 60), box(300, 100, 60)
    assert tracker.update(1, [still, walker], 0.0) == [1, 2]
    moved = FaceBox(340, 100, 60, 60, 0.9)  # 0.67 face heights in one frame: still the same person
    assert tracker.update(2, [still, moved], 1 / FPS) == [1, 2]


def test_between_detections_the_tracks_seen_last_coast_on_their_motion() -> None:
    tracker = kalman()
    for n in range(1, 11):  # two faces moving right 6 px a frame and growing 1 px a frame; one more face once
        extra = [box(500, 300, 40)] if n == 1 else []
        tracker.update(n, [box(100 + 6 * n, 100, 50 + n), box(300 + 6 * n, 100, 50 + n), *extra], (n - 1) / FPS)
    assert tracker.steady(recent_s=0.5)  # the third face was last seen 0.6 s ago
    assert not tracker.steady(recent_s=1.0)
    coasted = dict(tracker.coast(9.5 / FPS))  # half a frame after frame 10
    assert sorted(coasted) == [1, 2]
    for track, x in ((1, 100 + 6 * 10.5), (2, 300 + 6 * 10.5)):
        b = coasted[track]
        assert abs(b.x + b.w / 2 - (x + (50 + 10.5) / 2)) < 2.0 and abs(b.h - 60.5) < 1.0
    assert tracker.update(11, [box(166, 100, 61)], 10 / FPS) == [1]
    assert not tracker.steady()  # the second face was missed
