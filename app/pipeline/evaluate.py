"""Compare an analysis with per-frame valence labels (the paper's Tables 5 and 6)."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

from app.pipeline.fuse import predominant
from app.pipeline.types import VALENCES, Analysis, Valence


class LabelsError(Exception):
    """A labels file the tool cannot use; the message names the file and the row."""


@dataclass(frozen=True, slots=True)
class SceneScore:
    number: int
    start_frame: int
    end_frame: int
    predicted: Valence | None
    labelled: Valence | None
    frames_labelled: int
    frames_correct: int


@dataclass(frozen=True, slots=True)
class Evaluation:
    scenes: tuple[SceneScore, ...]
    video_predicted: Valence | None
    video_labelled: Valence | None
    frames_labelled: int
    frames_correct: int
    #: confusion[true][predicted]; predicted "none" is a labelled frame with no prediction
    confusion: dict[str, dict[str, int]]

    @property
    def accuracy(self) -> float | None:
        return self.frames_correct / self.frames_labelled if self.frames_labelled else None


def _valence(value: str, where: str) -> Valence | None:
    text = value.strip().lower()
    if not text:
        return None
    try:
        return Valence(text)
    except ValueError:
        raise LabelsError(f"{where}: emotion {value!r} is not positive, neutral or negative") from None


def _rows_to_labels(rows: list[tuple[object, object]], where: str) -> dict[int, Valence]:
    labels: dict[int, Valence] = {}
    for i, (frame, emotion) in enumerate(rows, start=2):
        if frame is None or str(frame).strip() == "":
            continue
        try:
            number = int(float(str(frame)))
        except ValueError:
            raise LabelsError(f"{where} row {i}: frame {frame!r} is not a number") from None
        if number < 1:
            raise LabelsError(f"{where} row {i}: frame numbers start at 1, got {number}")
        valence = _valence("" if emotion is None else str(emotion), f"{where} row {i}")
        if valence is not None:
            labels[number] = valence
    return labels


def _header_index(header: list[str], where: str) -> tuple[int, int]:
    names = [h.strip().lower() for h in header]
    if "frame" not in names or "emotion" not in names:
        raise LabelsError(f"{where}: needs the columns Frame and Emotion, found {header}")
    return names.index("frame"), names.index("emotion")


def read_labels(path: Path, video: Path | None = None) -> dict[int, Valence]:
    """Frame number -> valence from a CSV (Frame,Emotion) or an .xlsx with one sheet per video."""
    if not path.is_file():
        raise LabelsError(f"{path}: no such file")
    if path.suffix.lower() in {".xlsx", ".xlsm"}:
        return _read_xlsx(path, video)
    with path.open(newline="", encoding="utf-8-sig") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise LabelsError(f"{path}: file is empty")
    fi, ei = _header_index(rows[0], str(path))
    return _rows_to_labels(
        [(r[fi] if len(r) > fi else None, r[ei] if len(r) > ei else None) for r in rows[1:]], str(path)
    )


def _read_xlsx(path: Path, video: Path | None) -> dict[int, Valence]:
    from openpyxl import load_workbook

    try:
        book = load_workbook(path, read_only=True, data_only=True)
    except Exception as exc:  # openpyxl raises many kinds for a bad file
        raise LabelsError(f"{path}: not a readable .xlsx file ({exc})") from None
    names = book.sheetnames
    stem = video.stem.lower() if video else None
    match = [n for n in names if stem and n.strip().lower() in {stem, video.name.lower() if video else ""}]
    if match:
        sheet = book[match[0]]
    elif len(names) == 1:
        sheet = book[names[0]]
    else:
        raise LabelsError(f"{path}: no sheet named after the video {stem!r}; sheets: {', '.join(names)}")
    rows = [list(r) for r in sheet.iter_rows(values_only=True)]
    if not rows:
        raise LabelsError(f"{path} sheet {sheet.title}: empty")
    fi, ei = _header_index([str(h or "") for h in rows[0]], f"{path} sheet {sheet.title}")
    return _rows_to_labels([(r[fi], r[ei]) for r in rows[1:]], f"{path} sheet {sheet.title}")


def evaluate(analysis: Analysis, labels: dict[int, Valence], *, polar_weight: float = 1.5) -> Evaluation:
    """Unlabelled frames are skipped; a labelled frame with no prediction counts as wrong."""
    predicted = {f.number: f.emotion for f in analysis.frames}
    keys = [str(v) for v in VALENCES]
    confusion = {t: dict.fromkeys([*keys, "none"], 0) for t in keys}
    for number, label in labels.items():
        guess = predicted.get(number)
        confusion[str(label)]["none" if guess is None else str(guess)] += 1
    scores = []
    for s in analysis.scenes:
        frames = [n for n in range(s.start_frame, s.end_frame + 1) if n in labels]
        correct = sum(1 for n in frames if predicted.get(n) == labels[n])
        truth: Valence | None = predominant([labels[n] for n in frames], polar_weight=polar_weight)
        scores.append(SceneScore(s.number, s.start_frame, s.end_frame, s.emotion, truth, len(frames), correct))
    total_correct = sum(1 for n, v in labels.items() if predicted.get(n) == v)
    return Evaluation(
        tuple(scores),
        analysis.emotion,
        predominant(list(labels.values()), polar_weight=polar_weight),
        len(labels),
        total_correct,
        confusion,
    )
