"""/api/v1/recordings/{id}/labels: the emotions staff give frames, faces and spans of a recording;
their files (CSV and xlsx, as ``groupmood evaluate`` reads them); and each analysis' agreement."""

from __future__ import annotations

import asyncio
import tempfile
from pathlib import Path
from typing import Annotated, Any, Literal

from fastapi import APIRouter, HTTPException, Query, Request, Response, status
from fastapi import Path as PathParam
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, ConfigDict, Field

from app.api.agreement import agreement
from app.api.deps import MAX_INT, RecordingId, SessionDep, SettingsDep
from app.api.routing import ThreadedRoute
from app.api.schemas import UtcDatetime, error_responses
from app.db import repository as repo
from app.db.models import LabelRow, Recording
from app.pipeline import labels as staff
from app.pipeline.evaluate import LabelsError
from app.pipeline.labels import FACE_MATCH_IOU, LABELS, StaffLabel

router = APIRouter(prefix="/recordings", tags=["labels"], responses=error_responses(422), route_class=ThreadedRoute)
ONE = error_responses(404, 422)
#: the largest labels file taken (a label a frame of a long recording fits easily)
MAX_FILE_BYTES = 20 * 1024 * 1024
XLSX = "application/vnd.openxmlformats-officedocument.spreadsheetml.sheet"

LabelName = Literal[LABELS]  # type: ignore[valid-type]
LabelId = Annotated[int, PathParam(ge=1, le=MAX_INT, description="the label's id")]


class Box(BaseModel):
    """A face's box in pixels of the frame, as the frame's faces give it."""

    model_config = ConfigDict(extra="forbid")
    x: int = Field(ge=0, le=MAX_INT)
    y: int = Field(ge=0, le=MAX_INT)
    w: int = Field(ge=1, le=MAX_INT)
    h: int = Field(ge=1, le=MAX_INT)


class LabelCreate(BaseModel):
    """A frame's, a face's (with its box) or a span's (frame_start..frame_end, e.g. a scene) emotion."""

    model_config = ConfigDict(extra="forbid")
    kind: Literal["frame", "face", "span"]
    frame_start: int = Field(ge=1, le=MAX_INT, description="the frame, 1-based (a span's first)")
    frame_end: int | None = Field(None, ge=1, le=MAX_INT, description="a span's last frame (inclusive)")
    box: Box | None = Field(None, description="a face label's face")
    label: LabelName = Field(description="one of the 7 emotions or one of the 3 valences")  # type: ignore[valid-type]
    author: str = Field("", max_length=100, description="who gave it (a name or initials)")


class LabelPublic(BaseModel):
    id: int
    kind: str
    frame_start: int
    frame_end: int
    box: Box | None
    label: str
    valence: str
    author: str
    created_at: UtcDatetime


class LabelsPublic(BaseModel):
    data: list[LabelPublic]
    count: int
    frames_labelled: int = Field(description="frames with a valence from a frame or span label")
    by_label: dict[str, int]
    by_kind: dict[str, int]


class LabelCreated(LabelPublic):
    replaced: int = Field(description="labels of the same target by the same author this one replaced")


class LabelsImported(BaseModel):
    added: int
    replaced: int
    removed: int = Field(description="labels removed first (replace=true)")
    count: int = Field(description="labels of the recording now")


class SceneAgreement(BaseModel):
    number: int
    start_frame: int
    end_frame: int
    predicted: str | None
    labelled: str | None
    frames_labelled: int
    frames_correct: int
    accuracy: float | None


class AnalysisAgreement(BaseModel):
    id: int
    created_at: UtcDatetime
    settings: dict[str, Any]
    current: bool = Field(description="the analysis the recording shows now")
    frames_labelled: int
    frames_correct: int
    accuracy: float | None = Field(description="per-frame accuracy over the labelled frames")
    confusion: dict[str, dict[str, int]] = Field(description="confusion[label][predicted]; none: no face")
    video_predicted: str | None
    video_labelled: str | None
    scenes: list[SceneAgreement]


class FaceAgreement(BaseModel):
    labelled: int
    matched: int = Field(description="face labels whose box overlaps a face the current analysis found")
    valence_correct: int
    valence_accuracy: float | None
    emotions_labelled: int
    emotion_correct: int
    emotion_accuracy: float | None


class AgreementPublic(BaseModel):
    recording: int
    labels: int
    frames_labelled: int
    faces: FaceAgreement | None = Field(description="face labels against the current analysis' faces")
    data: list[AnalysisAgreement] = Field(description="every analysis, newest first")


def _recording(session: Any, recording_id: int) -> Recording:
    rec = repo.get_recording(session, recording_id=recording_id)
    if rec is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no recording {recording_id}")
    return rec


def _public(row: LabelRow) -> dict[str, Any]:
    lab = repo.staff_label(row)
    box = None if lab.box is None else dict(zip("xywh", lab.box, strict=True))
    fields = ("id", "kind", "frame_start", "frame_end", "label", "author", "created_at")
    return {**{k: getattr(row, k) for k in fields}, "box": box, "valence": str(lab.valence)}


def _add(session: Any, rec: Recording, label: StaffLabel) -> tuple[LabelRow, int]:
    problem = staff.check(label, rec.frames or None)
    if problem:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, problem)
    return repo.add_label(session, recording_id=rec.id, label=label, same_face_iou=FACE_MATCH_IOU)


@router.get("/{recording_id}/labels", response_model=LabelsPublic, summary="The recording's labels", responses=ONE)
def list_labels(recording_id: RecordingId, session: SessionDep) -> Any:
    _recording(session, recording_id)
    rows = repo.labels(session, recording_id=recording_id)
    by_label = dict.fromkeys(LABELS, 0)
    by_kind = dict.fromkeys(staff.KINDS, 0)
    for r in rows:
        by_label[r.label] = by_label.get(r.label, 0) + 1
        by_kind[r.kind] = by_kind.get(r.kind, 0) + 1
    frames = len(staff.frame_valences(repo.staff_label(r) for r in rows))
    data = [_public(r) for r in rows]
    return {"data": data, "count": len(rows), "frames_labelled": frames, "by_label": by_label, "by_kind": by_kind}


@router.post(
    "/{recording_id}/labels",
    status_code=status.HTTP_201_CREATED,
    response_model=LabelCreated,
    summary="Label a frame, a face or a span (replaces its author's earlier label of the same target)",
    responses=ONE,
)
def create_label(recording_id: RecordingId, body: LabelCreate, session: SessionDep) -> Any:
    rec = _recording(session, recording_id)
    box = None if body.box is None else (body.box.x, body.box.y, body.box.w, body.box.h)
    end = body.frame_start if body.frame_end is None else body.frame_end
    label = StaffLabel(body.kind, body.frame_start, end, body.label, box, body.author.strip())
    row, replaced = _add(session, rec, label)
    session.commit()
    return {**_public(row), "replaced": replaced}


@router.delete(
    "/{recording_id}/labels/{label_id}", status_code=status.HTTP_204_NO_CONTENT, summary="Remove a label", responses=ONE
)
def delete_label(
    recording_id: RecordingId,
    label_id: LabelId,
    session: SessionDep,
) -> Response:
    _recording(session, recording_id)
    if not repo.delete_label(session, recording_id=recording_id, label_id=label_id):
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"recording {recording_id} has no label {label_id}")
    session.commit()
    return Response(status_code=status.HTTP_204_NO_CONTENT)


def _filename(rec: Recording, ext: str) -> dict[str, str]:
    return {"Content-Disposition": f'attachment; filename="recording-{rec.id}-labels.{ext}"'}


@router.get(
    "/{recording_id}/labels.csv",
    summary="The labels as a CSV `groupmood evaluate` reads (Frame, Emotion; then Label, Kind, Span, X, Y, W, H, "
    "Author, which evaluate ignores): a row a labelled frame, a face label with its Emotion blank",
    response_class=Response,
    responses={200: {"content": {"text/csv": {}}}, **ONE},
)
def export_csv(recording_id: RecordingId, session: SessionDep) -> Response:
    rec = _recording(session, recording_id)
    text = staff.to_csv(repo.staff_label(r) for r in repo.labels(session, recording_id=rec.id))
    return Response(text, media_type="text/csv", headers=_filename(rec, "csv"))


@router.get(
    "/{recording_id}/labels.xlsx",
    summary="The labels as an .xlsx workbook, one sheet named after the video (as `groupmood evaluate` looks for it)",
    response_class=Response,
    responses={200: {"content": {XLSX: {}}}, **ONE},
)
def export_xlsx(recording_id: RecordingId, session: SessionDep) -> Response:
    rec = _recording(session, recording_id)
    data = staff.to_xlsx((repo.staff_label(r) for r in repo.labels(session, recording_id=rec.id)), rec.original_name)
    return Response(data, media_type=XLSX, headers=_filename(rec, "xlsx"))


async def _read_body(request: Request, timeout_s: float) -> bytes:
    data = bytearray()

    async def read() -> None:
        async for chunk in request.stream():
            data.extend(chunk)
            if len(data) > MAX_FILE_BYTES:
                raise HTTPException(
                    status.HTTP_413_CONTENT_TOO_LARGE, f"a labels file is at most {MAX_FILE_BYTES // 2**20} MB"
                )

    try:
        await asyncio.wait_for(read(), timeout_s)
    except TimeoutError:
        raise HTTPException(status.HTTP_408_REQUEST_TIMEOUT, "the labels file stalled before its end") from None
    return bytes(data)


def _parse(data: bytes, rec: Recording, tmp_dir: Path) -> list[StaffLabel]:
    """The file's labels, read by evaluate's reader (a CSV, or an .xlsx: a zip, PK)."""
    suffix = ".xlsx" if data[:4] == b"PK\x03\x04" else ".csv"
    tmp_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=tmp_dir, suffix=suffix, prefix="labels-") as f:
        f.write(data)
        f.flush()
        video = Path(rec.original_name) if rec.original_name else None
        try:
            return staff.read_file(Path(f.name), video)
        except LabelsError as exc:  # named by the temporary file: name it as the sender knows it
            raise LabelsError(str(exc).replace(f.name, "the labels file")) from None


@router.post(
    "/{recording_id}/labels/import",
    response_model=LabelsImported,
    summary="Add the labels of a CSV or .xlsx file (the body, as `groupmood evaluate` reads it, or as exported)",
    openapi_extra={
        "requestBody": {
            "required": True,
            "content": {
                "text/csv": {"schema": {"type": "string"}},
                XLSX: {"schema": {"type": "string", "format": "binary"}},
            },
        }
    },
    responses=error_responses(404, 408, 413, 422),
)
async def import_labels(
    recording_id: RecordingId,
    request: Request,
    session: SessionDep,
    settings: SettingsDep,
    replace: Annotated[bool, Query(description="remove the recording's labels first")] = False,
    author: Annotated[str, Query(max_length=100, description="the author of rows that name none")] = "",
) -> Any:
    rec = _recording(session, recording_id)
    data = await _read_body(request, settings.body_timeout_s)
    if not data.strip():
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT, "the labels file is empty: send the CSV or .xlsx as the body"
        )
    try:
        found = await run_in_threadpool(_parse, data, rec, settings.uploads_dir)
    except LabelsError as exc:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(exc)) from None
    removed = repo.delete_labels(session, recording_id=rec.id) if replace else 0
    replaced = 0
    for lab in found:
        if not lab.author and author.strip():
            lab = StaffLabel(lab.kind, lab.frame_start, lab.frame_end, lab.label, lab.box, author.strip())
        replaced += _add(session, rec, lab)[1]
    session.commit()
    count = repo.count_labels(session, recording_id=rec.id)
    return {"added": len(found), "replaced": replaced, "removed": removed, "count": count}


@router.get(
    "/{recording_id}/agreement",
    response_model=AgreementPublic,
    summary="How every analysis agrees with the labels: per-frame accuracy, confusion, per scene "
    "(the scores `groupmood evaluate` prints)",
    responses=ONE,
)
def get_agreement(recording_id: RecordingId, session: SessionDep) -> Any:
    return agreement(session, _recording(session, recording_id))
