"""Compare an analysis with per-frame valence labels (the paper's Tables 5 and 6)."""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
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


def parse_valence(value: str, where: str) -> Valence | None:
    """A cell of the Emotion column: a valence, or None when blank."""
    text = value.strip().lower()
    if not text:
        return None
    try:
        return Valence(text)
    except ValueError:
        raise LabelsError(f"{where}: emotion {value!r} is not positive, neutral or negative") from None


def parse_frame(value: object, where: str) -> int | None:
    """A cell of the Frame column: a 1-based frame number, or None when blank."""
    if value is None or str(value).strip() == "":
        return None
    try:
        number = int(float(str(value)))
    except ValueError:
        raise LabelsError(f"{where}: frame {value!r} is not a number") from None
    if number < 1:
        raise LabelsError(f"{where}: frame numbers start at 1, got {number}")
    return number


def _rows_to_labels(rows: list[tuple[object, object]], where: str) -> dict[int, Valence]:
    labels: dict[int, Valence] = {}
    for i, (frame, emotion) in enumerate(rows, start=2):
        number = parse_frame(frame, f"{where} row {i}")
        if number is None:
            continue
        valence = parse_valence("" if emotion is None else str(emotion), f"{where} row {i}")
        if valence is not None:
            labels[number] = valence
    return labels


def column_index(header: list[str], names: tuple[str, ...], where: str) -> tuple[int, ...]:
    """Where each of ``names`` (lower case) is in ``header``; the file needs all of them."""
    found = [h.strip().lower() for h in header]
    if any(n not in found for n in names):
        wanted = " and ".join(n.capitalize() for n in names)
        raise LabelsError(f"{where}: needs the columns {wanted}, found {header}")
    return tuple(found.index(n) for n in names)


@dataclass(frozen=True, slots=True)
class LabelTable:
    """A labels file as read: its header, its rows (row i of the file is ``rows[i - 2]``) and where
    it came from (the file, and the sheet of a workbook), for messages."""

    header: list[str]
    rows: list[list[object]]
    where: str

    def column(self, row: list[object], index: int | None) -> object:
        return row[index] if index is not None and len(row) > index else None


def read_table(path: Path, video: Path | None = None) -> LabelTable:
    """The rows of a CSV, or of an .xlsx sheet (the one named after ``video``, or its only sheet)."""
    if not path.is_file():
        raise LabelsError(f"{path}: no such file")
    if path.suffix.lower() in {".xlsx", ".xlsm"}:
        return _read_xlsx(path, video)
    try:
        with path.open(newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
    except UnicodeDecodeError:
        raise LabelsError(f"{path}: not a UTF-8 text CSV (an .xlsx workbook needs its .xlsx name)") from None
    if not rows:
        raise LabelsError(f"{path}: file is empty")
    return LabelTable(rows[0], [list(r) for r in rows[1:]], str(path))


def read_labels(path: Path, video: Path | None = None) -> dict[int, Valence]:
    """Frame number -> valence from a CSV (Frame,Emotion) or an .xlsx with one sheet per video."""
    table = read_table(path, video)
    fi, ei = column_index(table.header, ("frame", "emotion"), table.where)
    return _rows_to_labels([(table.column(r, fi), table.column(r, ei)) for r in table.rows], table.where)


def _read_xlsx(path: Path, video: Path | None) -> LabelTable:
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
    return LabelTable([str(h or "") for h in rows[0]], rows[1:], f"{path} sheet {sheet.title}")


def evaluate(analysis: Analysis, labels: dict[int, Valence], *, polar_weight: float = 1.5) -> Evaluation:
    """Unlabelled frames are skipped; a labelled frame with no prediction counts as wrong."""
    return score(
        {f.number: f.emotion for f in analysis.frames},
        [(s.number, s.start_frame, s.end_frame, s.emotion) for s in analysis.scenes],
        analysis.emotion,
        labels,
        polar_weight=polar_weight,
    )


def score(
    predicted: Mapping[int, Valence | None],
    scenes: Sequence[tuple[int, int, int, Valence | None]],
    video_predicted: Valence | None,
    labels: Mapping[int, Valence],
    *,
    polar_weight: float = 1.5,
) -> Evaluation:
    """:func:`evaluate` on an analysis as stored: frame number -> valence, scenes as (number, first
    frame, last frame, emotion). The dashboard's agreement with staff labels is this."""
    keys = [str(v) for v in VALENCES]
    confusion = {t: dict.fromkeys([*keys, "none"], 0) for t in keys}
    for number, label in labels.items():
        guess = predicted.get(number)
        confusion[str(label)]["none" if guess is None else str(guess)] += 1
    scores = []
    for number, start, end, emotion in scenes:
        frames = [n for n in range(start, end + 1) if n in labels]
        correct = sum(1 for n in frames if predicted.get(n) == labels[n])
        truth: Valence | None = predominant([labels[n] for n in frames], polar_weight=polar_weight)
        scores.append(SceneScore(number, start, end, emotion, truth, len(frames), correct))
    total_correct = sum(1 for n, v in labels.items() if predicted.get(n) == v)
    return Evaluation(
        tuple(scores),
        video_predicted,
        predominant(list(labels.values()), polar_weight=polar_weight),
        len(labels),
        total_correct,
        confusion,
    )
