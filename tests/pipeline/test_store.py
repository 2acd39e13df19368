from __future__ import annotations

from app.pipeline.store import FrameStore
from app.pipeline.types import Face, FaceBox, FrameResult, Valence
from tests.fakes import one_hot


def frames() -> list[FrameResult]:
    happy = Face(FaceBox(10.5, 20.0, 30.2, 31.0, 0.9123), tuple(round(p, 5) for p in one_hot("happy")), 3)
    sad = Face(FaceBox(100.0, 20.0, 60.0, 61.5, 0.75), tuple(round(p, 5) for p in one_hot("sad", 0.6)), None)
    return [
        FrameResult(1, 0.0, "a.jpg", (happy, sad), Valence.POSITIVE, (0.5, 0.25, 0.25), 3690.0),
        FrameResult(2, None, None, (), None, (0.0, 0.0, 0.0), 120.0),  # a face too small to judge
        FrameResult(3, 0.0667, None, (sad,), Valence.NEGATIVE, (0.06667, 0.13333, 0.8), 3690.0),
    ]


def test_round_trip_and_sequence_behaviour() -> None:
    store = FrameStore()
    for f in frames():
        store.append(f)
    assert len(store) == 3
    assert list(store) == frames()
    assert store[-1] == frames()[-1] and store[1:] == frames()[1:]
    assert store[1].biggest_face_area == 120.0 and store[1].faces == ()


def test_reliability_and_confidence_round_trip_and_columns_line_up() -> None:
    face = Face(FaceBox(1.0, 2.0, 30.0, 32.0, 0.8), tuple(round(p, 5) for p in one_hot("happy")), 4, 0.8125)
    unrated = Face(FaceBox(50.0, 2.0, 20.0, 22.0, 0.7), tuple(round(p, 5) for p in one_hot("sad")), None, None)
    rows = [
        FrameResult(1, 0.0, None, (face, unrated), Valence.POSITIVE, (0.5, 0.25, 0.25), 960.0, 0.625),
        FrameResult(2, 0.5, None, (), None, (0.0, 0.0, 0.0), 0.0, None),
        FrameResult(3, 1.0, None, (face,), Valence.POSITIVE, (0.9, 0.05, 0.05), 960.0, 0.75),
    ]
    store = FrameStore()
    for r in rows:
        store.append(r)
    assert list(store) == rows
    cols = store.face_columns()
    assert cols.frame.tolist() == [0, 0, 2] and cols.track.tolist() == [4, -1, 4]
    assert cols.time.tolist() == [0.0, 0.0, 1.0] and cols.height.tolist() == [32.0, 22.0, 32.0]
    assert cols.reliability[0] == 0.8125 and cols.reliability[1] != cols.reliability[1]  # NaN: none
    assert cols.probs.shape == (3, 7)
    assert FrameStore().face_columns().probs.shape == (0, 7)
