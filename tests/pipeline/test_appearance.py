"""Cutting a track where its person changes: the descriptor test, the sampling, and what the
two-sided pass does with the cut (a new person, smoothed on its own)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.pipeline.appearance import AppearanceLog, AppearancePolicy, cut_indices, person_cuts
from app.pipeline.classify import make_classifier
from app.pipeline.config import PipelineConfig
from app.pipeline.detect import make_detector
from app.pipeline.fuse import make_face
from app.pipeline.run import analyze, smooth_recording
from app.pipeline.store import FrameStore
from app.pipeline.types import EMOTIONS, Analysis, FaceBox, Frame, FrameResult, Image
from tests.fakes import one_hot
from tests.pipeline.test_run import ListSource

RNG = np.random.default_rng(7)
POLICY = AppearancePolicy(every_s=0.5, min_px=32.0, threshold=0.5, min_side=2)


def person(n: int, centre: np.ndarray, noise: float = 0.3) -> np.ndarray:
    """n descriptors of one person: scattered around ``centre`` by about ``noise`` each (two crops
    of one person then lie about 0.42 apart, as face-api's do on photos: docs/benchmarks/identity.md)."""
    return centre + RNG.normal(0, noise / np.sqrt(centre.size), size=(n, centre.size))


def centre(seed: int) -> np.ndarray:
    """A person's mean descriptor; people ``seed`` and ``seed + 1`` lie 0.8 apart (about the
    distance of two different people's crops)."""
    rng = np.random.default_rng(seed // 2)
    base = rng.normal(size=128)
    base /= np.linalg.norm(base)
    if seed % 2 == 0:
        return base
    other = rng.normal(size=128)
    other -= other @ base * base
    return base + 0.8 * other / np.linalg.norm(other)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(min_value=0, max_value=30), seed=st.integers(0, 1000))
def test_one_person_is_never_cut(n: int, seed: int) -> None:
    assert person_cuts(person(n, centre(seed)), 0.5) == []


@settings(max_examples=40, deadline=None)
@given(a=st.integers(2, 12), b=st.integers(2, 12), seed=st.integers(0, 500))
def test_two_people_are_cut_where_the_second_steps_in(a: int, b: int, seed: int) -> None:
    seq = np.vstack([person(a, centre(2 * seed)), person(b, centre(2 * seed + 1))])
    assert person_cuts(seq, 0.5) == [a]


def test_an_odd_crop_or_a_short_visit_is_no_new_person() -> None:
    me = centre(2)
    one_odd = np.vstack([person(5, me), person(1, centre(3)), person(5, me)])
    assert person_cuts(one_odd, 0.5, min_side=2) == []
    assert person_cuts(person(3, me), 0.5, min_side=2) == []  # too few samples to split at all
    three = np.vstack([person(4, me), person(4, centre(3)), person(4, me + 2 * (centre(3) - me))])
    assert person_cuts(three, 0.5) == [4, 8]


def test_cut_indices_map_cut_times_onto_readings() -> None:
    times = np.arange(10) / 10.0  # readings at 0.0 .. 0.9 s
    assert cut_indices(times, [0.45]) == [5]
    assert cut_indices(times, [0.0, 5.0]) == []  # before the first or after the last: no cut


class CountingDescriber:
    def __init__(self) -> None:
        self.batches: list[int] = []

    def describe(self, crops: Sequence[Image]) -> np.ndarray:
        self.batches.append(len(crops))
        return np.stack([np.full(4, float(c[0, 0, 0])) for c in crops]).astype(np.float32)


def test_the_log_samples_each_track_at_most_every_so_often_and_describes_in_batches() -> None:
    describer = CountingDescriber()
    log = AppearanceLog(POLICY, describer)
    crop = np.full((40, 40, 3), 9, np.uint8)
    for i in range(10):  # 10 frames at 10 fps, two tracks, one of them too small to describe
        log.offer(1, i / 10, 60.0, crop)
        log.offer(2, i / 10, 20.0, crop)
        log.offer(None, i / 10, 60.0, crop)
    log.flush()
    assert describer.batches == [2]  # t = 0.0 and 0.5, one batch
    assert [(t, h) for t, h, _ in log.samples[1]] == [(0.0, 60.0), (0.5, 60.0)] and 2 not in log.samples


def face_frame(number: int, label: str, reliability: float = 0.9) -> FrameResult:
    face = make_face(FaceBox(100, 100, 80, 80, 0.9), one_hot(label), 1, reliability)
    return FrameResult(number, (number - 1) / 10, None, (face,), None, (0.0, 0.0, 0.0), face.box.area)


def test_a_person_cut_gives_the_second_person_a_track_and_smoothing_of_its_own() -> None:
    # one track, 40 frames at 10 fps: a smiling person for 2 s, then another, sad, in the same place;
    # a long kernel and no expression cuts, so only the person cut can keep them apart
    config = PipelineConfig(smooth_tau_s=10.0, smooth_change_penalty=0.0)
    store = FrameStore()
    for n in range(1, 41):
        store.append(face_frame(n, "happy" if n <= 20 else "sad"))
    log = AppearanceLog(POLICY, CountingDescriber())
    first, second = centre(4), centre(5)
    for t in (0.0, 0.5, 1.0, 1.9, 2.0, 2.5, 3.0, 3.5):  # the second person from 2.0 s (frame 21)
        log.add(1, t, 80.0, (first if t < 2.0 else second).astype(np.float32))
    merged = list(smooth_recording(store, config, 10.0))
    split = list(smooth_recording(store, config, 10.0, log))
    sad = EMOTIONS.index("sad")
    assert merged[-1].faces[0].probs[sad] < 0.75  # the kernel carried the smile across
    assert split[-1].faces[0].probs[sad] > 0.85 and split[0].faces[0].probs[sad] < 0.1
    assert {f.faces[0].track for f in split[:20]} == {1}
    assert len({f.faces[0].track for f in split[20:]}) == 1 and split[-1].faces[0].track != 1
    assert log.cut_times(1) == [pytest.approx(1.95)]  # half-way between the samples at 1.9 and 2.0 s


FACES = Path(__file__).resolve().parents[1] / "data" / "faces" / "images"


def stand_in(photo: str, frames: range) -> list[Frame]:
    """Frames of a 640x480 room where ``photo`` (a real face photo) stands at one place."""
    face = cv2.imread(str(FACES / photo))
    assert face is not None, photo
    face = cv2.resize(face, (200, 200))
    out = []
    for n in frames:
        image = np.full((480, 640, 3), 90, np.uint8)
        image[140:340, 220:420] = face
        out.append(Frame(n, image, (n - 1) / 10))
    return out


def test_two_real_people_taking_one_place_become_two_people() -> None:
    # a man for 2 s, then a woman in the same place for 2 s, 10 fps: one track for the tracker
    frames = stand_in("Gray_Davis_0003.jpg", range(1, 21)) + stand_in("Amy_Gale_0001.jpg", range(21, 41))
    config = PipelineConfig()
    detector, classifier = make_detector(config), make_classifier(config.model)
    checked = analyze(ListSource(frames), config, detector, classifier)
    unchecked = analyze(ListSource(frames), replace(config, identity_every_s=0.0), detector, classifier)

    def tracks(a: Analysis, part: slice) -> set[int | None]:
        return {f.track for frame in a.frames[part] for f in frame.faces}

    assert tracks(unchecked, slice(0, 20)) == tracks(unchecked, slice(20, 40)) and len(unchecked.people) == 1
    # the cut lies half-way between two descriptor samples (0.5 s apart): within 0.25 s of the change
    first, second = tracks(checked, slice(0, 17)), tracks(checked, slice(23, 40))
    assert len(first) == len(second) == 1 and first != second
    assert len(checked.people) == 2
