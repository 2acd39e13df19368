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
