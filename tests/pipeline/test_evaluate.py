from __future__ import annotations

from pathlib import Path

import pytest
from openpyxl import Workbook

from app.pipeline.config import PipelineConfig
from app.pipeline.evaluate import LabelsError, evaluate, read_labels
from app.pipeline.run import summarise
from app.pipeline.types import Face, FaceBox, FrameResult, SourceInfo, Valence
from tests.fakes import one_hot

P, N, NEG = Valence.POSITIVE, Valence.NEUTRAL, Valence.NEGATIVE


def test_xlsx_one_sheet_per_video(tmp_path: Path) -> None:
    book = Workbook()
    first = book.active
    first.title = "video1"
    first.append(["Frame", "Emotion"])
    first.append([1, "Positive"])
    second = book.create_sheet("video2")
    second.append(["Frame", "Emotion"])
    second.append([1, "negative"])
    second.append([2, None])
    second.append([3, "neutral"])
    path = tmp_path / "labels.xlsx"
    book.save(path)
    assert read_labels(path, Path("/robots/video2.mp4")) == {1: NEG, 3: N}
    with pytest.raises(LabelsError, match="no sheet named"):
        read_labels(path, Path("other.mp4"))


def test_csv_needs_frame_and_emotion_columns(tmp_path: Path) -> None:
    path = tmp_path / "l.csv"
    path.write_text("frame,valence\n1,positive\n")
    with pytest.raises(LabelsError, match="Frame and Emotion"):
        read_labels(path)


def frame(number: int, label: str | None) -> FrameResult:
    faces = () if label is None else (Face(FaceBox(0, 0, 10 + number, 10, 1), one_hot(label)),)
    emotion = None if label is None else faces[0].valence
    return FrameResult(number, None, None, faces, emotion)


def test_unlabelled_skipped_missing_prediction_is_wrong() -> None:
    frames = [frame(1, "happy"), frame(2, "happy"), frame(3, None), frame(4, "sad")]
    analysis = summarise(SourceInfo("x", 4, None, 10, 10), PipelineConfig(), frames)
    ev = evaluate(analysis, {1: P, 3: P, 4: N})
    assert (ev.frames_labelled, ev.frames_correct) == (3, 1)
    assert ev.confusion["positive"] == {"positive": 1, "neutral": 0, "negative": 0, "none": 1}
    assert ev.confusion["neutral"]["negative"] == 1
    assert ev.accuracy == pytest.approx(1 / 3)
