"""Short holes in a track filled by the two-sided pass (app/pipeline/gaps.py)."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from app.pipeline.config import PipelineConfig
from app.pipeline.gaps import gap_fills
from app.pipeline.run import analyze
from app.pipeline.types import FaceBox, Valence
from tests.fakes import BrightnessClassifier, ScriptedDetector
from tests.pipeline.test_run import HAPPY, SAD, UNGATED, ListSource, painted, walk

TIMES = np.arange(40) / 10.0  # 10 fps


def box_rows(frames: list[int]) -> np.ndarray:
    return np.array([[10.0 * f, 5.0, 20.0 + f, 20.0 + f, 0.5 + 0.01 * f] for f in frames])


def test_a_hole_gets_the_box_and_values_interpolated_in_time() -> None:
    frames = np.array([2, 3, 7])
    values = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    fills = gap_fills(frames, box_rows([2, 3, 7]), values, TIMES, max_gap_s=0.5)
    assert fills.frame.tolist() == [4, 5, 6]
    np.testing.assert_allclose(fills.box, box_rows([4, 5, 6]))  # the boxes here move linearly
    np.testing.assert_allclose(fills.values, [[0.75, 0.25], [0.5, 0.5], [0.25, 0.75]])


def test_holes_longer_than_the_cap_and_the_ends_of_a_track_stay_empty() -> None:
    frames = np.array([5, 6, 14, 15])  # a 0.8 s hole
    values = np.ones((4, 3))
    assert gap_fills(frames, box_rows([5, 6, 14, 15]), values, TIMES, max_gap_s=0.5).frame.tolist() == []
    assert gap_fills(frames, box_rows([5, 6, 14, 15]), values, TIMES, max_gap_s=0.8).frame.tolist() == list(
        range(7, 14)
    )
    assert gap_fills(frames, box_rows([5, 6, 14, 15]), values, TIMES, max_gap_s=0.0).frame.tolist() == []


@given(st.lists(st.integers(0, 39), min_size=1, max_size=40, unique=True), st.floats(0.0, 4.0))
def test_fills_only_frames_the_track_misses_between_its_readings(seen: list[int], cap: float) -> None:
    frames = np.array(sorted(seen))
    values = np.random.default_rng(len(seen)).random((len(frames), 7))
    fills = gap_fills(frames, box_rows(frames.tolist()), values, TIMES, cap)
    filled = set(fills.frame.tolist())
    assert not filled & set(seen)
    assert all(frames[0] < f < frames[-1] for f in filled)
    for f in filled:  # inside a hole no longer than the cap
        before, after = frames[frames < f].max(), frames[frames > f].min()
        assert TIMES[after] - TIMES[before] <= cap + 1e-9
    # values stay between their neighbours' (each column), so probabilities stay probabilities
    assert ((fills.values >= values.min(axis=0) - 1e-12) & (fills.values <= values.max(axis=0) + 1e-12)).all()


def test_a_recording_gets_a_missed_face_back_with_its_track_and_emotion() -> None:
    frames, boxes = walk([(HAPPY, SAD)], 30)
    for i in (10, 11, 12):  # the detector misses the second face on frames 11-13 (0.3 s at 10 fps)
        boxes[i] = boxes[i][:1]
    for i in range(20, 29):  # and on frames 21-29 (0.9 s): longer than the cap
        boxes[i] = boxes[i][:1]
    config = PipelineConfig(fill_gaps_s=0.6, **UNGATED)
    filled = analyze(ListSource(frames), config, ScriptedDetector(boxes), BrightnessClassifier())
    holes = analyze(
        ListSource(frames), PipelineConfig(fill_gaps_s=0.0, **UNGATED), ScriptedDetector(boxes), BrightnessClassifier()
    )
    assert [len(f.faces) for f in holes.frames[10:13]] == [1, 1, 1]
    for i in (10, 11, 12):
        face = max(filled.frames[i].faces, key=lambda f: f.box.x)
        assert len(filled.frames[i].faces) == 2 and face.track == 2 and face.label == "sad"
        truth = boxes[9][1]  # frame 10's box, and the face grows 3 px a frame
        assert abs(face.box.x - truth.x) < 1 and abs(face.box.h - (truth.h + 3 * (i - 9))) < 1
        assert face.reliability is not None
    assert [len(f.faces) for f in filled.frames[20:29]] == [1] * 9  # a long hole stays a hole
    assert holes.frames[11].emotion is Valence.POSITIVE  # only the happy face was seen
    assert filled.frames[11].valence_probs[2] > holes.frames[11].valence_probs[2] + 0.2  # the sad one counts again


def test_the_paper_method_and_unsmoothed_runs_fill_nothing() -> None:
    box = FaceBox(100, 60, 60, 60, 0.9)
    frames = [painted([(box, HAPPY)], n) for n in range(1, 21)]
    boxes = [[] if n in (8, 9) else [box] for n in range(1, 21)]
    for config in (PipelineConfig.for_method("paper"), PipelineConfig(smooth_tau_s=0.0, **UNGATED)):
        analysis = analyze(ListSource(frames), config, ScriptedDetector(boxes), BrightnessClassifier())
        assert [len(analysis.frames[i].faces) for i in (7, 8)] == [0, 0]
