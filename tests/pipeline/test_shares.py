"""Shares, mixed spans, the scene rules, people and the faces CSV, on frames built by hand."""

from __future__ import annotations

import csv
import json
from dataclasses import replace
from pathlib import Path

import pytest

from app.cli.summary import print_summary
from app.pipeline.config import PipelineConfig, SceneRule
from app.pipeline.export import (
    FACES_CSV_COLUMNS,
    SCHEMA,
    DocumentError,
    analysis_document,
    faces_csv_name,
    read_document,
    recording_fields,
    write_faces_csv,
    write_json,
)
from app.pipeline.fuse import predominant
from app.pipeline.run import scene_emotion, summarise
from app.pipeline.shares import Shares, combine, frame_shares, span_confidence, wilson
from app.pipeline.types import EMOTIONS, Face, FaceBox, FrameResult, SourceInfo, Valence
from tests.fakes import one_hot

P, N, NEG = Valence.POSITIVE, Valence.NEUTRAL, Valence.NEGATIVE
LABEL = {P: "happy", N: "neutral", NEG: "sad"}


def frame(number: int, valence: Valence | None, *, track: int = 1, reliability: float = 0.9) -> FrameResult:
    """One frame holding one face of ``valence`` (None: no face), 100 px tall, on ``track``, read
    with ``reliability`` (so fuse.frame_weight is ``reliability``; its confidence the mass, 1)."""
    if valence is None:
        return FrameResult(number, number / 10, None, (), None)
    probs = tuple(float(p) for p in one_hot(LABEL[valence]))
    face = Face(FaceBox(10, 10, 100, 100, 0.9), probs, track, reliability)
    mass = (float(valence is P), float(valence is N), float(valence is NEG))
    return FrameResult(number, number / 10, None, (face,), valence, mass, None, 1.0)


def recording(valences: list[Valence | None], config: PipelineConfig | None = None, **kw: float):  # type: ignore[no-untyped-def]
    frames = [frame(i + 1, v, **kw) for i, v in enumerate(valences)]  # type: ignore[arg-type]
    info = SourceInfo("thirds.mp4", len(frames), 10.0, 320, 240)
    return summarise(info, config or PipelineConfig(), frames)


def test_wilson_counts_units_and_stays_inside_0_1() -> None:
    low, high = wilson(0.5, 100)
    assert low == pytest.approx(0.4038, abs=1e-3) and high == pytest.approx(0.5962, abs=1e-3)
    assert wilson(0.5, 0) == (0.0, 1.0)
    low, high = wilson(1.0, 3)
    assert high == 1.0 and 0.3 < low < 0.5  # three people of one mind: still wide
    assert wilson(0.52, 1)[1] - wilson(0.52, 1)[0] > 0.8  # one person is one observation, not 472 frames
    with pytest.raises(ValueError):
        wilson(1.5, 3)


def test_mixed_is_a_top_share_under_half_or_within_ten_points() -> None:
    def shares(pos: int, neu: int, neg: int) -> Shares:
        return Shares(pos + neu + neg, (pos, neu, neg), (0,) * 7)

    assert not shares(70, 20, 10).mixed
    assert shares(45, 40, 15).mixed  # under one half
    assert shares(52, 0, 48).mixed  # within 10 points
    assert not shares(56, 0, 44).mixed  # 12 points apart, above half
    assert shares(55, 0, 45).mixed  # exactly 10 points: within
    assert not Shares(5, (0, 0, 0), (0,) * 7).mixed  # no face: nothing to call mixed
    assert combine([shares(1, 0, 0), shares(0, 0, 1)]).valence == (1, 0, 1)


def test_a_recording_of_equal_thirds_is_mixed_and_shows_all_three_shares(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    analysis = recording([P] * 30 + [N] * 30 + [NEG] * 30)
    assert len(analysis.scenes) == 1
    for shares in (analysis.shares, analysis.scenes[0].shares):
        assert shares is not None and shares.valence == (30, 30, 30) and shares.mixed
        assert [round(shares.share(v), 3) for v in (P, N, NEG)] == [0.333] * 3
    doc = analysis_document(analysis)
    video = doc["video"]["shares"]
    assert video["percent"] == {"positive": 33.3, "neutral": 33.3, "negative": 33.3}
    assert video["counts"] == {"positive": 30, "neutral": 30, "negative": 30} and video["mixed"] is True
    assert video["label_counts"]["happy"] == video["label_counts"]["neutral"] == video["label_counts"]["sad"] == 30
    assert doc["scenes"][0]["shares"]["mixed"] is True
    assert video["interval"]["n"] == 1  # one person (one track): the interval counts them, not 90 frames
    print_summary(analysis)
    printed = capsys.readouterr().out
    assert "33% positive, 33% neutral, 33% negative (30/30/30 frames) mixed" in printed
    assert printed.count("mixed") >= 2  # the scene's line and the video's


def test_the_frame_rule_counts_each_frame_once_and_the_old_weighting_stays_available() -> None:
    # 10 confidently read happy frames, 12 sad ones read with little confidence
    valences = [P] * 10 + [NEG] * 12
    frames = [frame(i + 1, v, reliability=0.9 if v is P else 0.3) for i, v in enumerate(valences)]
    assert scene_emotion(frames, 1.5) is NEG  # the default: a frame majority
    weighted = scene_emotion(frames, 1.5, by_confidence=True, rule=SceneRule.WEIGHTED)
    # the answer before the frame rule, written out: each frame weighs the mean of its faces'
    # reliability times mass (the frame confidence of that time), a polar frame 1.5x
    before = predominant(
        [f.emotion for f in frames if f.emotion],
        polar_weight=1.5,
        tiebreak=[f.valence_probs for f in frames],
        weights=[sum((x.reliability or 0) * max(x.valence_probs) for x in f.faces) / len(f.faces) for f in frames],
    )
    assert weighted is before is P
    # the calibrated frame confidence the frames now carry does not move that rule
    recalibrated = [replace(f, confidence=0.01) for f in frames]
    assert scene_emotion(recalibrated, 1.5, by_confidence=True, rule=SceneRule.WEIGHTED) is P
    info = SourceInfo("x", len(frames), 10.0, 320, 240)
    assert summarise(info, PipelineConfig(), frames).emotion is NEG
    old = summarise(info, PipelineConfig(scene_rule=SceneRule.WEIGHTED), frames)
    assert old.emotion is P and old.scenes[0].emotion is P
    assert old.settings["scene_rule"] == "weighted" and PipelineConfig().summary()["scene_rule"] == "frames"
    calm = [frame(i + 1, v) for i, v in enumerate([N] * 12 + [P] * 10)]
    paper = PipelineConfig.for_method("paper", scene_rule="weighted")  # no confidences: polar 1.5x alone
    assert summarise(info, paper, calm).emotion is P  # 10 x 1.5 > 12, as the paper's method read it before
    assert summarise(info, PipelineConfig.for_method("paper"), calm).emotion is N


def test_the_span_confidence_is_the_share_of_its_emotion_through_its_calibration() -> None:
    s = Shares(10, (7, 1, 2), (0,) * 7)
    assert span_confidence(s, P, (0.0, 0.0)) == pytest.approx(0.7)
    assert span_confidence(s, P, (10.0, -5.0)) == pytest.approx(1 / (1 + 2.718281828**-2), abs=1e-6)
    assert span_confidence(Shares(3, (0, 0, 0), (0,) * 7), None, (0.0, 0.0)) is None


def test_people_and_the_faces_csv_follow_the_tracks(tmp_path: Path) -> None:
    valences = [P] * 20 + [NEG] * 20
    frames = [frame(i + 1, v, track=1 if i < 25 else 2) for i, v in enumerate(valences)]
    frames.append(frame(41, None))
    frames.append(replace(frame(42, N, track=9)))  # a track seen once is nobody
    info = SourceInfo("x", len(frames), 10.0, 320, 240)
    analysis = summarise(info, PipelineConfig(), frames)
    assert [(p.track, p.first_frame, p.last_frame) for p in analysis.people] == [(1, 1, 25), (2, 26, 40)]
    first, second = analysis.people
    assert first.shares.valence == (20, 0, 5) and first.emotion is P and not first.shares.mixed
    assert second.shares.valence == (0, 0, 15) and second.emotion is NEG
    assert (first.min_face_px, first.max_face_px) == (100, 100) and first.reliability == pytest.approx(0.9)
    fields = recording_fields(title="Morning tour", method="default", model="m+n", site="Hall 2", robot="pepper")
    name = faces_csv_name(fields)
    assert name == "faces_Hall-2_pepper_Morning-tour_default_m+n.csv"
    write_faces_csv(analysis, tmp_path / name, fields)
    with (tmp_path / name).open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == list(FACES_CSV_COLUMNS)
    assert len(rows) == sum(len(f.faces) for f in frames)
    assert {r["person"] for r in rows} == {"1", "2", "9"}
    assert rows[0]["site"] == "Hall 2" and rows[0]["recording"] == "Morning tour" and rows[0]["model"] == "m+n"
    assert rows[0]["label"] == "happy" and float(rows[0]["happy"]) == 0.9 and set(EMOTIONS) <= set(rows[0])


def test_a_schema_1_document_is_read_with_the_shares_and_people_of_schema_2(tmp_path: Path) -> None:
    analysis = recording([P] * 12 + [None] * 3 + [NEG] * 15)
    write_json(analysis, tmp_path / "new.json")
    new = json.loads((tmp_path / "new.json").read_text())
    old = json.loads(json.dumps(new))
    old["schema"] = "groupmood.analysis/1"
    del old["people"], old["settings"]["scene_rule"]
    for sc in old["scenes"]:
        del sc["shares"], sc["confidence"], sc["low_confidence"]
    old["video"] = {"emotion": old["video"]["emotion"]}
    (tmp_path / "old.json").write_text(json.dumps(old))
    upgraded = read_document(tmp_path / "old.json")
    assert upgraded["schema"] == SCHEMA and upgraded["settings"]["scene_rule"] == "weighted"
    assert upgraded["video"]["shares"] == new["video"]["shares"]
    assert [s["shares"] for s in upgraded["scenes"]] == [s["shares"] for s in new["scenes"]]
    assert upgraded["people"] == new["people"]
    assert read_document(tmp_path / "new.json") == new
    (tmp_path / "other.json").write_text('{"schema": "something/9"}')
    with pytest.raises(DocumentError, match="something/9"):
        read_document(tmp_path / "other.json")


def test_frame_shares_count_frames_by_valence_and_faces_by_label() -> None:
    frames = [frame(1, P), frame(2, None), frame(3, NEG)]
    s = frame_shares(frames, units=2)
    assert (s.frames, s.with_face, s.faces, s.units) == (3, 2, 2, 2)
    assert s.labels[EMOTIONS.index("happy")] == 1 and s.labels[EMOTIONS.index("sad")] == 1
    assert s.interval(P) == wilson(0.5, 2)
