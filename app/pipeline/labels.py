"""Labels people give a recording (a frame's, a face's or a span's emotion), and their files.

A label is one of the 7 emotions or one of the 3 valences. Scored against an analysis, frame and
span labels give each frame one valence (:func:`frame_valences`); face labels name a face by its box
and are matched to the faces an analysis found by overlap (:func:`match_box`).

The file is the one ``groupmood evaluate`` reads (columns Frame, Emotion; :mod:`app.pipeline.evaluate`
reads it) with more columns that evaluate ignores: Label (the emotion given), Kind, Span, X, Y, W, H,
Author. A span label is written as one row per frame of the span; a face label with its Emotion cell
blank, so that evaluate, which scores frames, skips it. A file of only Frame and Emotion is read as
frame labels.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from app.pipeline.evaluate import LabelsError, LabelTable, column_index, parse_frame, parse_valence, read_table
from app.pipeline.types import EMOTIONS, VALENCE_OF, VALENCES, Valence

#: what a label may say: an emotion or a valence ("neutral" is both)
LABELS: tuple[str, ...] = (*EMOTIONS, *(str(v) for v in VALENCES if str(v) not in EMOTIONS))
KINDS: tuple[str, ...] = ("frame", "face", "span")
#: the columns of an exported file, evaluate's two first
COLUMNS: tuple[str, ...] = ("Frame", "Emotion", "Label", "Kind", "Span", "X", "Y", "W", "H", "Author")
#: of two labels of one frame, the later in this order wins (a frame's own label over its span's)
_RANK = {"span": 0, "frame": 1, "face": 2}
#: a face label names the analysed face whose box overlaps its own this much (intersection over
#: union); a new label of a face replaces its author's earlier one of the same face by the same rule
FACE_MATCH_IOU = 0.5

Box = tuple[int, int, int, int]


@dataclass(frozen=True, slots=True)
class StaffLabel:
    kind: str
    frame_start: int
    frame_end: int
    label: str
    box: Box | None = None
    author: str = ""

    @property
    def valence(self) -> Valence:
        return valence_of(self.label)


def valence_of(label: str) -> Valence:
    if label in VALENCE_OF:
        return VALENCE_OF[label]
    return Valence(label)


def check(label: StaffLabel, frames: int | None = None) -> str | None:
    """What is wrong with a label (one line naming the fix), or None."""
    if label.kind not in KINDS:
        return f"kind {label.kind!r}: one of {', '.join(KINDS)}"
    if label.label not in LABELS:
        return f"label {label.label!r}: one of {', '.join(LABELS)}"
    if label.frame_start < 1 or label.frame_end < label.frame_start:
        return f"frames {label.frame_start}-{label.frame_end}: 1-based, the last not before the first"
    if frames and label.frame_end > frames:
        return f"frame {label.frame_end}: the recording has {frames} frames"
    if label.kind != "span" and label.frame_end != label.frame_start:
        return f"a {label.kind} label names one frame; a span of frames is kind span"
    if (label.kind == "face") != (label.box is not None):
        return "a face label needs the face's box (x, y, w, h); frame and span labels have none"
    if label.box is not None and (label.box[2] < 1 or label.box[3] < 1 or label.box[0] < 0 or label.box[1] < 0):
        return f"box {label.box}: x and y 0 or more, w and h 1 or more pixels"
    return None


def _ordered(labels: Iterable[StaffLabel]) -> list[StaffLabel]:
    """Spans, then frames, then faces; within a kind, in the order given (the later wins)."""
    return sorted(labels, key=lambda lab: _RANK[lab.kind])


def frame_valences(labels: Iterable[StaffLabel]) -> dict[int, Valence]:
    """Frame number -> valence, from frame and span labels (face labels are about one face, not the
    frame); a frame's own label wins over a span's, a later label over an earlier one."""
    out: dict[int, Valence] = {}
    for lab in _ordered(labels):
        if lab.kind == "face":
            continue
        for n in range(lab.frame_start, lab.frame_end + 1):
            out[n] = lab.valence
    return dict(sorted(out.items()))


def iou(a: Sequence[float], b: Sequence[float]) -> float:
    """Intersection over union of two (x, y, w, h) boxes."""
    w = min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0])
    h = min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    return float(inter / (a[2] * a[3] + b[2] * b[3] - inter))


def match_box(box: Sequence[float], faces: Sequence[Sequence[float]], min_iou: float) -> int | None:
    """The index of the face box that overlaps ``box`` most, if by ``min_iou`` or more."""
    best, most = None, min_iou
    for i, face in enumerate(faces):
        overlap = iou(box, face)
        if overlap >= most:
            best, most = i, overlap
    return best


# ---- files ---------------------------------------------------------------------------------------


def rows(labels: Iterable[StaffLabel]) -> list[list[object]]:
    """The rows of a labels file (header first), sorted by frame; where a frame has two rows the
    one evaluate must take (it takes the last) comes last."""
    out: list[tuple[int, int, int, list[object]]] = []
    for i, lab in enumerate(_ordered(labels)):
        x, y, w, h = lab.box if lab.box is not None else ("", "", "", "")
        span = f"{lab.frame_start}-{lab.frame_end}" if lab.kind == "span" else ""
        emotion = "" if lab.kind == "face" else str(lab.valence)
        for n in range(lab.frame_start, lab.frame_end + 1):
            out.append((n, _RANK[lab.kind], i, [n, emotion, lab.label, lab.kind, span, x, y, w, h, lab.author]))
    return [list(COLUMNS), *(r for *_, r in sorted(out, key=lambda t: t[:3]))]


def to_csv(labels: Iterable[StaffLabel]) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows(rows(labels))
    return buffer.getvalue()


def sheet_title(video_name: str) -> str:
    """An .xlsx sheet named after the video, as evaluate looks for it (Excel: 31 characters, no []:*?/\\)."""
    stem = Path(video_name).stem if video_name else ""
    clean = "".join("_" if c in "[]:*?/\\" else c for c in stem).strip("'")[:31]
    return clean or "labels"


def to_xlsx(labels: Iterable[StaffLabel], video_name: str) -> bytes:
    from openpyxl import Workbook

    book = Workbook(write_only=True)
    sheet = book.create_sheet(sheet_title(video_name))
    for row in rows(labels):
        sheet.append(row)
    buffer = io.BytesIO()
    book.save(buffer)
    return buffer.getvalue()


def read_file(path: Path, video: Path | None = None) -> list[StaffLabel]:
    """The labels of a file: one this module wrote, or any file evaluate reads (frame labels then)."""
    table = read_table(path, video)
    fi, ei = column_index(table.header, ("frame", "emotion"), table.where)
    names = [h.strip().lower() for h in table.header]
    col = {c.lower(): (names.index(c.lower()) if c.lower() in names else None) for c in COLUMNS}
    out: list[StaffLabel] = []
    spans: dict[tuple[str, str, str], list[int]] = {}
    for i, row in enumerate(table.rows, start=2):
        where = f"{table.where} row {i}"
        number = parse_frame(table.column(row, fi), where)
        if number is None:
            continue
        cell = "" if table.column(row, ei) is None else str(table.column(row, ei))
        if cell.strip().lower() in EMOTIONS and cell.strip().lower() not in VALENCES:
            raise LabelsError(
                f"{where}: emotion {cell!r} is not positive, neutral or negative; put the emotion in a Label "
                "column and its valence (or nothing) in Emotion, the column groupmood evaluate scores"
            )
        valence = parse_valence(cell, where)
        label = _text(table, row, col["label"]).lower() or (str(valence) if valence else "")
        if not label:
            continue  # neither an emotion nor a label: not labelled
        if label not in LABELS:
            raise LabelsError(f"{where}: label {label!r} is not one of {', '.join(LABELS)}")
        if valence is not None and valence_of(label) is not valence:
            raise LabelsError(f"{where}: label {label!r} is {valence_of(label)}, but its Emotion says {valence}")
        kind = _text(table, row, col["kind"]).lower() or "frame"
        author = _text(table, row, col["author"])[:100]
        if kind == "span":
            span = _text(table, row, col["span"])
            spans.setdefault((span, label, author), []).append(number)
            continue
        box = _box(table, row, col, where) if kind == "face" else None
        out.append(StaffLabel(kind, number, number, label, box, author))
        problem = check(out[-1])
        if problem:
            raise LabelsError(f"{where}: {problem}")
    for (span, label, author), numbers in spans.items():
        start, end = _span(span, numbers, table.where)
        out.append(StaffLabel("span", start, end, label, None, author))
        problem = check(out[-1])
        if problem:
            raise LabelsError(f"{table.where} span {span or f'{start}-{end}'}: {problem}")
    return out


def _text(table: LabelTable, row: list[object], index: int | None) -> str:
    value = table.column(row, index)
    return "" if value is None else str(value).strip()


def _box(table: LabelTable, row: list[object], col: dict[str, int | None], where: str) -> Box:
    values = []
    for name in ("x", "y", "w", "h"):
        text = _text(table, row, col[name])
        try:
            values.append(round(float(text)))
        except ValueError:
            raise LabelsError(
                f"{where}: a face label needs its box in X, Y, W, H (pixels); {name.upper()} is {text!r}"
            ) from None
    return (values[0], values[1], values[2], values[3])


def _span(span: str, numbers: list[int], where: str) -> tuple[int, int]:
    """A span's first and last frame, from its Span cell ("120-240") or else from its rows."""
    if span:
        first, _, last = span.partition("-")
        try:
            return int(first), int(last)
        except ValueError:
            raise LabelsError(f"{where}: span {span!r} is not FIRST-LAST (frame numbers)") from None
    return min(numbers), max(numbers)
