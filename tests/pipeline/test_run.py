"""The engine end to end on painted frames, with fake detector and classifier."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from app.pipeline.analyzer import FrameAnalyzer
from app.pipeline.config import Fusion, PipelineConfig
from app.pipeline.run import analyze, iter_results, smooth_recording
from app.pipeline.store import FrameStore
from app.pipeline.types import EMOTIONS, FaceBox, Frame, SourceInfo, Valence
from tests.fakes import BrightnessClassifier, LookingDetector, ScriptedDetector, one_hot

HAPPY, SAD, NEUTRAL = 230, 30, 128
#: painted faces are flat (no texture) and start small: the quality gate would refuse them all
UNGATED = {"min_sharpness": 0.0, "min_judge_px": 0}


def painted(boxes: list[tuple[FaceBox, int]], number: int) -> Frame:
    image = np.full((240, 320, 3), NEUTRAL, np.uint8)
    for b, grey in boxes:
        image[int(b.y) : int(b.y + b.h), int(b.x) : int(b.x + b.w)] = grey
    return Frame(number, image, (number - 1) / 10)


class ListSource:
    def __init__(self, frames: list[Frame]) -> None:
        self.frames = frames
        h, w = frames[0].image.shape[:2]
        self.info = SourceInfo("painted", len(frames), 10.0, w, h)
        self.decode_errors = 0

    def __iter__(self):  # type: ignore[no-untyped-def]
        return iter(self.frames)


def walk(groups: list[tuple[int, int]], frames_per_group: int) -> tuple[list[Frame], list[list[FaceBox]]]:
    """Groups of faces growing as the robot approaches; each group painted with its grey levels."""
    frames, boxes = [], []
    for greys in groups:
        for i in range(frames_per_group):
            side = 20 + 3 * i
            fb = [FaceBox(20 + 120 * k, 40, side, side, 0.9) for k in range(len(greys))]
            frames.append(painted(list(zip(fb, greys, strict=True)), len(frames) + 1))
            boxes.append(fb)
    return frames, boxes


def test_two_groups_make_two_scenes_with_their_emotions() -> None:
    frames, boxes = walk([(HAPPY, HAPPY), (SAD, NEUTRAL)], 30)
    config = PipelineConfig(beta=10, frame_crop_margin=0.0, **UNGATED)
    analysis = analyze(ListSource(frames), config, ScriptedDetector(boxes), BrightnessClassifier())
    assert [(s.start_frame, s.end_frame) for s in analysis.scenes] == [(1, 30), (31, 60)]
    assert [s.emotion for s in analysis.scenes] == [Valence.POSITIVE, Valence.NEGATIVE]
    assert [s.key_frame for s in analysis.scenes] == [30, 60]
    assert analysis.frames[0].emotion is Valence.POSITIVE
    assert {f.track for f in analysis.frames[5].faces} == {1, 2}  # stable ids in group 1
    assert {f.track for f in analysis.frames[35].faces} == {3, 4}  # new people, new ids
    assert analysis.source.frames == 60


def test_crops_are_classified_in_fixed_batches_across_frames() -> None:
    frames, boxes = walk([(HAPPY, SAD), (SAD,)], 12)  # 24 + 12 crops
    boxes[3] = []  # a frame with no face between frames with faces
    classifier = BrightnessClassifier(batch_size=7)
    analyzer = FrameAnalyzer(PipelineConfig(**UNGATED), ScriptedDetector(boxes), classifier)
    results = list(iter_results(frames, analyzer, batch=5))
    assert [r.number for r in results] == list(range(1, 25))
    assert classifier.batches == [7, 7, 7, 7, 6]  # 34 crops; only the last batch is short
    # the same answers as analysing the frames one at a time, as a live stream does
    live = FrameAnalyzer(PipelineConfig(**UNGATED), ScriptedDetector(boxes), BrightnessClassifier())
    assert results == [live.process([f])[0] for f in frames]
    assert results[3].faces == () and len(results[4].faces) == 2 and results[14].emotion is Valence.NEGATIVE


def test_smoothing_carries_a_track_through_a_one_frame_flicker() -> None:
    frames, boxes = walk([(HAPPY,)], 10)
    # frame 6 flickers to sad for the classifier
    b = boxes[5][0]
    frames[5] = painted([(b, SAD)], 6)
    smooth = analyze(
        ListSource(frames),
        PipelineConfig(smooth_tau_s=1.0, **UNGATED),
        ScriptedDetector(boxes),
        BrightnessClassifier(),
    )
    raw = analyze(
        ListSource(frames), PipelineConfig.for_method("paper"), ScriptedDetector(boxes), BrightnessClassifier()
    )
    assert raw.frames[5].emotion is Valence.NEGATIVE
    assert smooth.frames[5].emotion is Valence.POSITIVE


def test_a_change_of_expression_is_cut_cleanly_and_the_long_kernel_stays_on_each_side() -> None:
    box = FaceBox(100, 60, 60, 60, 0.9)
    frames = [painted([(box, HAPPY if n <= 20 else SAD)], n) for n in range(1, 41)]  # 2 s each, 10 fps
    boxes = [[box]] * 40
    happy = EMOTIONS.index("happy")

    def happiness(penalty: float) -> np.ndarray:
        config = PipelineConfig(smooth_tau_s=3.0, smooth_change_penalty=penalty, **UNGATED)
        analysis = analyze(ListSource(frames), config, ScriptedDetector(boxes), BrightnessClassifier())
        return np.array([f.faces[0].probs[happy] for f in analysis.frames])

    cut, smeared = happiness(6.0), happiness(0.0)
    assert (cut[:20] > 0.85).all() and (cut[20:] < 0.1).all()  # the fake reads its label at 0.9
    # a 3 s kernel across the change: the last happy second already half sad, the first sad one half happy
    assert (smeared[15:20] < 0.75).all() and (smeared[20:25] > 0.25).all()


def test_frames_without_faces_have_no_emotion_and_video_is_predominant() -> None:
    frames, boxes = walk([(HAPPY,)], 6)
    boxes[5] = []  # the last frame: after the track's last face (a hole inside a track is filled: test_gaps.py)
    analysis = analyze(
        ListSource(frames),
        PipelineConfig(fusion=Fusion.AREA, **UNGATED),
        ScriptedDetector(boxes),
        BrightnessClassifier(),
    )
    assert analysis.frames[5].emotion is None and analysis.frames[5].faces == ()
    assert analysis.emotion is Valence.POSITIVE


def test_faces_too_small_to_judge_borrow_their_track_reading_and_still_cut_scenes() -> None:
    frames, boxes = walk([(HAPPY,), (SAD,)], 30)  # sides grow 20 -> 107 px in each group
    config = PipelineConfig(beta=10, frame_crop_margin=0.0, min_sharpness=0.0, min_judge_px=30)
    analysis = analyze(ListSource(frames), config, ScriptedDetector(boxes), BrightnessClassifier())
    assert [(s.start_frame, s.end_frame) for s in analysis.scenes] == [(1, 30), (31, 60)]  # small faces still count
    assert analysis.frames[0].biggest_face_area == 400  # 20 px: not judged, but it borrows the later close-up
    assert analysis.frames[0].emotion is Valence.POSITIVE
    assert analysis.frames[5].faces and analysis.frames[5].emotion is Valence.POSITIVE  # 35 px: judged
    # the next group starts small again: its own track's later reading, not the last group's
    assert analysis.frames[30].emotion is Valence.NEGATIVE
    # live (forward only): a small face before its track's first reading has none
    live = FrameAnalyzer(config, ScriptedDetector(boxes), BrightnessClassifier())
    forward = [live.process([f])[0] for f in frames]
    assert forward[0].faces == () and forward[30].faces == ()
    assert forward[5].emotion is Valence.POSITIVE


def test_a_blurred_face_keeps_its_track_reading() -> None:
    frames, boxes = walk([(HAPPY,)], 8)
    textured = []
    rng = np.random.default_rng(0)
    for f, b in zip(frames, boxes, strict=True):
        img = f.image.copy()
        x, y, side = int(b[0].x), int(b[0].y), int(b[0].w)
        img[y : y + side, x : x + side] = np.clip(HAPPY + rng.normal(0, 20, (side, side, 3)), 0, 255).astype(np.uint8)
        textured.append(Frame(f.number, img, f.time_s))
    x, y, side = int(boxes[4][0].x), int(boxes[4][0].y), int(boxes[4][0].w)
    sad_blur = textured[4].image.copy()
    sad_blur[y : y + side, x : x + side] = SAD  # flat, so no sharpness at all: too blurred to judge
    textured[4] = Frame(5, sad_blur, textured[4].time_s)
    config = PipelineConfig(frame_crop_margin=0.0, min_sharpness=50.0, min_judge_px=0)
    analysis = analyze(ListSource(textured), config, ScriptedDetector(boxes), BrightnessClassifier())
    assert analysis.frames[4].emotion is Valence.POSITIVE  # not the sad flash: the track's last reading
    assert analysis.frames[4].faces[0].track == analysis.frames[3].faces[0].track


def test_a_recording_smoothed_forward_only_equals_the_live_path() -> None:
    frames, boxes = walk([(HAPPY, SAD), (NEUTRAL, HAPPY, SAD)], 20)
    frames[7] = painted([(boxes[7][0], SAD), (boxes[7][1], SAD)], 8)  # a flicker
    config = PipelineConfig(smooth_two_sided=False, **UNGATED)
    offline = analyze(ListSource(frames), config, ScriptedDetector(boxes), BrightnessClassifier())
    live = FrameAnalyzer(config, ScriptedDetector(boxes), BrightnessClassifier(), fps=10.0)
    stored = FrameStore()  # as the recording's frames are kept (rounded the same way)
    for f in frames:
        stored.append(live.process([f])[0])
    assert list(offline.frames) == list(stored)


def test_a_live_stream_keeps_what_a_recording_needs_for_its_two_sided_pass() -> None:
    frames, boxes = walk([(HAPPY, SAD), (NEUTRAL, HAPPY, SAD)], 20)
    frames[7] = painted([(boxes[7][0], SAD), (boxes[7][1], SAD)], 8)  # a flicker
    config = PipelineConfig(**UNGATED)
    recording = analyze(ListSource(frames), config, ScriptedDetector(boxes), BrightnessClassifier())
    live = FrameAnalyzer(config, ScriptedDetector(boxes), BrightnessClassifier(), fps=10.0, record_raw=True)
    forward = FrameAnalyzer(config, ScriptedDetector(boxes), BrightnessClassifier(), fps=10.0)
    for f in frames:
        assert live.process([f]) == forward.process([f])  # the answers are the forward ones
    assert live.raw_frames is not None and len(live.raw_frames) == len(frames)
    assert list(smooth_recording(live.raw_frames, config, 10.0)) == list(recording.frames)
    assert recording.frames[7].faces[0].label == "happy"  # the flicker, smoothed both ways
    unsmoothed = replace(config, smooth_tau_s=0.0)  # nothing to smooth later: nothing kept
    assert (
        FrameAnalyzer(unsmoothed, ScriptedDetector(boxes), BrightnessClassifier(), record_raw=True).raw_frames is None
    )


def test_every_face_has_a_reliability_and_every_frame_a_confidence_in_the_default_method() -> None:
    frames, boxes = walk([(HAPPY, SAD)], 12)
    analysis = analyze(ListSource(frames), PipelineConfig(**UNGATED), ScriptedDetector(boxes), BrightnessClassifier())
    for f in analysis.frames:
        assert f.confidence is not None and 0.0 <= f.confidence <= 1.0
        assert all(face.reliability is not None and 0.0 < face.reliability < 1.0 for face in f.faces)
    paper = analyze(
        ListSource(frames), PipelineConfig.for_method("paper"), ScriptedDetector(boxes), BrightnessClassifier()
    )
    assert all(f.confidence is None and all(x.reliability is None for x in f.faces) for f in paper.frames)


def test_scenes_count_people_not_track_fragments() -> None:
    frames, boxes = walk([(HAPPY, SAD, NEUTRAL), (SAD, SAD)], 30)
    for i in range(10, 14):  # person 2 of group 1 missed for 4 frames, then back
        boxes[i] = [boxes[i][0], boxes[i][2]]
    boxes[40] = [*boxes[40], FaceBox(290, 200, 20, 20, 0.9)]  # a one-frame false detection
    analysis = analyze(
        ListSource(frames), PipelineConfig(beta=10, **UNGATED), ScriptedDetector(boxes), BrightnessClassifier()
    )
    assert [s.people for s in analysis.scenes] == [3, 2]
    paper = analyze(
        ListSource(frames), PipelineConfig.for_method("paper"), ScriptedDetector(boxes), BrightnessClassifier()
    )
    assert [s.people for s in paper.scenes][:1] == [3]  # no tracks: the most faces in one frame


def test_a_folder_of_photos_is_read_photo_by_photo() -> None:
    frames, boxes = walk([(HAPPY,)], 6)
    frames[3] = painted([(boxes[3][0], SAD)], 4)  # the same place, another person, another photo
    source = ListSource(frames)
    source.info = replace(source.info, kind="photos", fps=None)
    analysis = analyze(source, PipelineConfig(**UNGATED), ScriptedDetector(boxes), BrightnessClassifier())
    assert analysis.frames[3].emotion is Valence.NEGATIVE  # not smoothed into its neighbours
    assert all(face.track is None for f in analysis.frames for face in f.faces)
    assert analysis.source.kind == "photos"
    as_frames = analyze(ListSource(frames), PipelineConfig(**UNGATED), ScriptedDetector(boxes), BrightnessClassifier())
    assert as_frames.frames[3].emotion is Valence.POSITIVE  # a video's one-frame flicker is smoothed away


def test_a_tracked_face_is_read_at_most_max_reads_per_s() -> None:
    frames, boxes = walk([(HAPPY, SAD)], 30)
    frames = [Frame(f.number, f.image, (f.number - 1) / 30) for f in frames]  # 30 fps: 1 s
    for rate, reads in ((15.0, 2 * 15), (0.0, 2 * 30), (10.0, 2 * 10)):
        classifier = BrightnessClassifier()
        config = PipelineConfig(max_reads_per_s=rate, max_detects_per_s=0.0, **UNGATED)
        analyzer = FrameAnalyzer(config, ScriptedDetector(boxes), classifier, fps=30.0)
        results = list(iter_results(frames, analyzer, batch=4))
        assert sum(classifier.batches) == reads, rate
        # every frame still shows both faces, with their track's reading
        assert all(len(r.faces) == 2 for r in results)
        assert all({f.label for f in r.faces} == {"happy", "sad"} for r in results)


def test_faces_are_detected_at_most_max_detects_per_s_and_coast_between() -> None:
    frames, boxes = walk([(HAPPY, SAD)], 30)  # faces growing 20 -> 107 px in 1 s
    frames = [Frame(f.number, f.image, (f.number - 1) / 30) for f in frames]  # 30 fps
    detector = ScriptedDetector(boxes, [f.image for f in frames])
    config = PipelineConfig(max_detects_per_s=15.0, **UNGATED)
    results = list(iter_results(frames, FrameAnalyzer(config, detector, BrightnessClassifier(), fps=30.0), batch=4))
    assert detector.calls == 15  # frames 1, 3, 5, ...
    for r, truth in zip(results, boxes, strict=True):
        assert [f.label for f in r.faces] == ["happy", "sad"]
        for face, box in zip(r.faces, truth, strict=True):  # on the frames between: predicted boxes
            off = np.hypot(
                face.box.x + face.box.w / 2 - box.x - box.w / 2, face.box.y + face.box.h / 2 - box.y - box.h / 2
            )
            assert off < 0.15 * box.h and abs(face.box.h - box.h) < 0.15 * box.h, (r.number, face.box, box)
    assert {f.track for r in results for f in r.faces} == {1, 2}
    assert [r.biggest_face_area for r in results] == sorted(r.biggest_face_area for r in results)  # still growing

    for untracked in (PipelineConfig(max_detects_per_s=0.0, **UNGATED), PipelineConfig(tracking=False, **UNGATED)):
        detector = ScriptedDetector(boxes, [f.image for f in frames])
        list(iter_results(frames, FrameAnalyzer(untracked, detector, BrightnessClassifier(), fps=30.0), batch=4))
        assert detector.calls == 30


def test_a_face_missed_by_a_detection_is_looked_for_again_on_the_next_frame() -> None:
    frames, boxes = walk([(HAPPY, SAD)], 30)
    frames = [Frame(f.number, f.image, (f.number - 1) / 30) for f in frames]
    boxes[8] = boxes[8][:1]  # frame 9, a detection frame, misses the second face
    detector = ScriptedDetector(boxes, [f.image for f in frames])
    config = PipelineConfig(max_detects_per_s=15.0, **UNGATED)
    results = list(iter_results(frames, FrameAnalyzer(config, detector, BrightnessClassifier(), fps=30.0), batch=4))
    assert detector.calls == 16  # frame 10 detected as well, finding the face again
    assert len(results[8].faces) == 1 and len(results[9].faces) == 2
    assert {f.track for f in results[9].faces} == {1, 2}


def test_a_tracked_face_a_detection_misses_is_found_by_a_second_look_where_its_track_expects_it() -> None:
    frames, boxes = walk([(HAPPY, SAD)], 20)
    truth = boxes[8][1]
    boxes[8] = boxes[8][:1]  # frame 9 misses the second face; a look around where it should be finds it
    far_off = replace(truth, x=truth.x + 2.5 * truth.h)
    for near, config, found in (
        ({8: [truth]}, PipelineConfig(**UNGATED), True),
        ({8: [far_off]}, PipelineConfig(**UNGATED), False),  # a face found too far from the track is not it
        ({8: [truth]}, PipelineConfig(track_look_px=0, **UNGATED), False),
    ):
        detector = LookingDetector(boxes, [f.image for f in frames], near)
        results = list(iter_results(frames, FrameAnalyzer(config, detector, BrightnessClassifier()), batch=4))
        assert len(results[8].faces) == (2 if found else 1)
        assert [f.label for f in results[8].faces] == (["happy", "sad"] if found else ["happy"])
        assert {f.track for r in results for f in r.faces} == {1, 2}  # one track each, missed or not
        if config.track_look_px:
            assert [i for i, _ in detector.asked] == [8]  # only where a tracked face went missing
            expected = detector.asked[0][1]
            assert np.hypot(expected.x - truth.x, expected.y - truth.y) < 0.2 * truth.h
            assert abs(expected.h - truth.h) < 0.2 * truth.h
        else:
            assert detector.asked == []


def test_a_weak_big_detection_no_track_knows_is_dropped_but_weak_far_faces_and_tracked_ones_stay() -> None:
    strong = FaceBox(20, 40, 50, 50, 0.9)
    later_weak = replace(strong, score=0.45)  # the same face, found weakly: it continues its track
    ghost = FaceBox(200, 100, 80, 80, 0.45)  # big and weak, never strong: background texture
    far = FaceBox(150, 20, 24, 24, 0.45)  # small and weak: a far face
    boxes = [[strong], [later_weak, ghost, far], [later_weak, ghost, far]]
    frames = [
        painted([(b, HAPPY if b is strong or b is later_weak else SAD) for b in fb], i + 1)
        for i, fb in enumerate(boxes)
    ]
    for limit, ghost_kept in ((40, False), (0, True)):
        config = PipelineConfig(untracked_weak_max_px=limit, **UNGATED)
        results = list(
            iter_results(frames, FrameAnalyzer(config, ScriptedDetector(boxes), BrightnessClassifier()), batch=4)
        )
        for r in results[1:]:
            kept = {(f.box.x, f.box.h, f.track is not None) for f in r.faces}
            assert (20, 50, True) in kept and (150, 24, False) in kept
            assert ((200, 80, False) in kept) is ghost_kept
            assert r.biggest_face_area == (80 * 80 if ghost_kept else 50 * 50)  # nor does it cut scenes


def test_faces_without_a_track_are_read_on_every_frame() -> None:
    frames, boxes = walk([(HAPPY,)], 20)
    frames = [Frame(f.number, f.image, (f.number - 1) / 30) for f in frames]
    classifier = BrightnessClassifier()
    config = PipelineConfig(tracking=False, smooth_tau_s=0.0, max_reads_per_s=5.0, **UNGATED)
    results = list(iter_results(frames, FrameAnalyzer(config, ScriptedDetector(boxes), classifier), batch=4))
    assert sum(classifier.batches) == 20 and all(len(r.faces) == 1 for r in results)


def test_without_smoothing_every_tracked_face_is_detected_and_read_on_every_frame() -> None:
    frames, boxes = walk([(HAPPY,)], 20)
    frames = [Frame(f.number, f.image, (f.number - 1) / 30) for f in frames]  # 30 fps
    classifier = BrightnessClassifier()
    config = PipelineConfig(smooth_tau_s=0.0, max_reads_per_s=5.0, max_detects_per_s=5.0, **UNGATED)
    results = list(iter_results(frames, FrameAnalyzer(config, ScriptedDetector(boxes), classifier), batch=4))
    # no reading to carry to the frames between: none is skipped, none left without an emotion
    assert sum(classifier.batches) == 20 and all(r.emotion is Valence.POSITIVE for r in results)


class SideClassifier(BrightnessClassifier):
    """Happy when the crop's left half is the brighter, sad otherwise: a mirror reads the other way."""

    def predict(self, crops):  # type: ignore[no-untyped-def]
        self.batches.append(len(crops))
        w = crops[0].shape[1] // 2
        return np.asarray(
            [one_hot("happy" if c[:, :w].mean() > c[:, w:].mean() else "sad") for c in crops], np.float32
        ).reshape(len(crops), len(EMOTIONS))


def test_photos_are_read_mirrored_too_and_video_frames_are_not() -> None:
    box = FaceBox(100, 60, 80, 80, 0.9)
    image = np.full((240, 320, 3), NEUTRAL, np.uint8)
    image[60:140, 100:140], image[60:140, 140:180] = HAPPY, SAD  # a face bright on its left
    frames = [Frame(1, image, 0.0)]

    def first_face(kind: str, config: PipelineConfig) -> tuple[dict[str, float], list[int]]:
        source = ListSource(frames)
        source.info = replace(source.info, kind=kind)
        classifier = SideClassifier()
        analysis = analyze(source, replace(config, crop_margin=0.0), ScriptedDetector([[box]]), classifier)
        return dict(zip(EMOTIONS, analysis.frames[0].faces[0].probs, strict=True)), classifier.batches

    probs, batches = first_face("photos", PipelineConfig(**UNGATED))
    assert probs["happy"] == pytest.approx(probs["sad"], abs=1e-4)  # the crop and its mirror, averaged
    assert batches == [1, 1]  # the mirror as a batch of its own
    alone = pytest.approx(one_hot("happy")[EMOTIONS.index("happy")], abs=1e-4)
    probs, batches = first_face("photos", PipelineConfig(photo_flip_tta=False, **UNGATED))
    assert probs["happy"] == alone and batches == [1]
    probs, batches = first_face("video", PipelineConfig(**UNGATED))
    assert probs["happy"] == alone and batches == [1]
    assert first_face("photos", PipelineConfig.for_method("paper"))[0]["happy"] == alone  # the paper reads once
