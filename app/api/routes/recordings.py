"""/api/v1/recordings: upload, list, read, frames, timeline, export, re-analyse (change and delete:
``app/api/routes/history.py``)."""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Request, status
from fastapi import Path as PathParam
from fastapi.responses import FileResponse, JSONResponse, Response, StreamingResponse
from pydantic import ValidationError

from app.api.deps import (
    MAX_INT,
    FrameBound,
    FrameNumber,
    Offset,
    QueueDep,
    RecordingId,
    SceneNumber,
    SessionDep,
    SettingsDep,
    Since,
    Until,
)
from app.api.edge import private_image_headers, refuse_control
from app.api.frame_docs import api_frames, document_head, document_tail, stream_csv, stream_document
from app.api.frames import face_jpeg, frame_jpeg
from app.api.routing import ThreadedRoute, quick, whole_or_streamed
from app.api.schemas import (
    AnalysesPublic,
    AnalysisPublic,
    AnalysisSettings,
    FramePublic,
    FramesPublic,
    PeoplePublic,
    PersonPublic,
    RecordingPublic,
    RecordingsPublic,
    ScenesPublic,
    TimelinePublic,
    error_responses,
)
from app.api.timeline import timeline
from app.api.upload import BAG_KINDS, receive_upload, sniff_video, store_upload
from app.api.views import keyframe_jpeg, recording_public, scene_public
from app.db import repository as repo
from app.db.adaptations import site_default_model
from app.db.chunks import Packed, frame_result
from app.db.models import Recording, RecordingStatus
from app.pipeline.export import FACES_CSV_COLUMNS, face_rows, faces_csv_name, person_document, recording_fields
from app.pipeline.models import ModelError, check_model_name

router = APIRouter(prefix="/recordings", tags=["recordings"], responses=error_responses(422), route_class=ThreadedRoute)
#: the errors of a route that reads one recording
ONE = error_responses(404, 422)
#: the multipart body of POST /recordings, as the upload parser reads it (it is not a FastAPI form)
UPLOAD_BODY = {
    "required": True,
    "content": {
        "multipart/form-data": {
            "schema": {
                "type": "object",
                "required": ["file"],
                "properties": {
                    "file": {
                        "type": "string",
                        "format": "binary",
                        "description": "the video (mp4, mov, mkv, ...) or ROS bag (.bag, .db3, .mcap)",
                    },
                    "topic": {"type": "string", "maxLength": 300, "description": "a ROS bag's image topic"},
                    "title": {"type": "string", "maxLength": 300},
                    "site": {"type": "string", "maxLength": 200},
                    "robot": {"type": "string", "maxLength": 200},
                    "beta": {"type": "integer", "minimum": 1, "maximum": 1000},
                    "detector": {"type": "string", "enum": ["yunet", "haar"]},
                    "fusion": {"type": "string", "enum": ["predominant", "area", "mean"]},
                    "method": {"type": "string", "enum": ["default", "paper"]},
                    "model": {"type": "string", "maxLength": 200},
                    "smooth_tau_s": {"type": "number", "minimum": 0, "maximum": 30},
                    "smooth_change_penalty": {"type": "number", "minimum": 0, "maximum": 100},
                    "scene_rule": {"type": "string", "enum": ["frames", "weighted"]},
                },
            }
        }
    },
}
#: a person: their face track's number
TrackNumber = Annotated[int, PathParam(ge=0, le=MAX_INT, description="the person's track (GET .../people)")]
#: longest site or robot name (the title is cut at 300 characters)
MAX_NAME_CHARS = 200


def _get(session: Any, recording_id: int) -> Recording:
    rec = repo.get_recording(session, recording_id=recording_id)
    if rec is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no recording {recording_id}")
    return rec


def _public(session: Any, rec: Recording) -> RecordingPublic:
    return recording_public(
        rec, repo.latest_job(session, recording_id=rec.id), repo.scenes(session, recording_id=rec.id)
    )


def _check_model(chosen: dict[str, Any], registry: Path) -> None:
    """A model by name only (bundled or registered), never a path into the server."""
    if "model" in chosen:
        try:
            check_model_name(chosen["model"], registry)
        except ModelError as exc:
            raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(exc)) from None


def _check_names(fields: dict[str, str], filename: str) -> None:
    for name, value in [("the file name", filename), *fields.items()]:
        reason = refuse_control(name, value)
        if reason is not None:
            raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, reason)
    for name in ("site", "robot"):
        if len(fields.get(name) or "") > MAX_NAME_CHARS:
            raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, f"{name}: at most {MAX_NAME_CHARS} characters")


def _settings(fields: dict[str, str], registry: Path) -> dict[str, Any]:
    raw = {k: v for k, v in fields.items() if k in AnalysisSettings.model_fields and v.strip() != ""}
    try:
        chosen = AnalysisSettings.model_validate(raw).model_dump(exclude_none=True)
        _check_model(chosen, registry)
        return chosen
    except ValidationError as exc:
        first = exc.errors()[0]
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT, f"{first['loc'][0] if first['loc'] else 'settings'}: {first['msg']}"
        ) from None


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=RecordingPublic,
    summary="Upload a recording or a ROS bag (multipart: file; optional site, robot, title, topic, and the "
    "engine settings of a re-analysis: beta, detector, fusion, method, model, smooth_tau_s, smooth_change_penalty)",
    openapi_extra={"requestBody": UPLOAD_BODY},
    responses=error_responses(
        400,
        408,
        413,
        415,
        422,
        reasons={
            422: "also: the file is empty; the model is not a bundled or registered name (a request names a "
            "model, never a file); a name holds a control character"
        },
    ),
)
async def upload_recording(request: Request, session: SessionDep, settings: SettingsDep, queue: QueueDep) -> Any:
    upload = await receive_upload(
        request,
        tmp_dir=settings.uploads_dir,
        limit_bytes=settings.max_upload_mb * 1024 * 1024,
        timeout_s=settings.body_timeout_s,
        total_s=settings.upload_timeout_s,
    )
    assert upload.path is not None
    try:
        kind = sniff_video(upload.head)
        if kind is None:
            raise HTTPException(
                status.HTTP_415_UNSUPPORTED_MEDIA_TYPE,
                f"{upload.filename or 'the file'} is not a video (mp4, mov, mkv, webm, avi, ...) "
                "or a ROS bag (.bag, .db3, .mcap)",
            )
        _check_names(upload.fields, upload.filename)
        engine_settings = _settings(upload.fields, settings.registry)
        if "model" not in engine_settings:  # the site's default model, if it has one
            default = site_default_model(
                session,
                site=upload.fields.get("site"),
                method=engine_settings.get("method"),
                registry=settings.registry,
            )
            if default is not None:
                engine_settings["model"] = default
        topic = upload.fields.get("topic", "").strip()
        if topic and kind not in BAG_KINDS:
            raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, "topic: only ROS bags have topics; leave it out")
        if topic:
            engine_settings["topic"] = topic
        final = store_upload(upload, settings.uploads_dir, kind)
    except BaseException:
        upload.path.unlink(missing_ok=True)
        raise
    name = Path(upload.filename).name[:300]
    try:
        rec = repo.create_recording(
            session,
            title=(upload.fields.get("title") or name or "recording")[:300],
            kind="upload",
            status=RecordingStatus.QUEUED,
            site=upload.fields.get("site"),
            robot=upload.fields.get("robot"),
            original_name=name,
            source_path=str(final),
            settings=engine_settings,
        )
        job = repo.create_job(session, recording=rec, settings=engine_settings)
        session.commit()
    except BaseException:  # no video left in uploads/ without its recording
        final.unlink(missing_ok=True)
        raise
    queue.enqueue(job.id)
    return _public(session, rec)


@router.get("", response_model=RecordingsPublic)
@quick
def list_recordings(
    session: SessionDep,
    site: str | None = None,
    status_: Annotated[str | None, Query(alias="status")] = None,
    start: Since = None,
    end: Until = None,
    offset: Offset = 0,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
) -> Any:
    rows, count = repo.list_recordings(
        session, site=site, status=status_, start=start, end=end, offset=offset, limit=limit
    )
    ids = [r.id for r in rows]
    jobs, scenes = repo.latest_jobs(session, recording_ids=ids), repo.scene_counts_of(session, recording_ids=ids)
    return RecordingsPublic(data=[recording_public(r, jobs.get(r.id), scenes[r.id]) for r in rows], count=count)


@router.get("/{recording_id}", response_model=RecordingPublic, responses=ONE)
@quick
def get_recording(recording_id: RecordingId, session: SessionDep) -> Any:
    return _public(session, _get(session, recording_id))


def _stream_frames(request: Request, recording_id: int, start: int | None, end: int | None) -> Iterator[Packed]:
    """The frames, a few chunks at a time, read in a session that lives as long as the response."""
    with request.app.state.sessions() as session:
        yield from repo.iter_frames(session, recording_id=recording_id, start=start, end=end)


def _json_frames(parts: Iterator[Packed], spans: list[tuple[int, int, int]]) -> Iterator[bytes]:
    yield b'{"data":['
    count = 0
    for packed in parts:
        if len(packed):
            yield (("," if count else "") + ",".join(api_frames(packed, spans))).encode()
            count += len(packed)
    yield f'],"count":{count}}}'.encode()


@router.get(
    "/{recording_id}/frames",
    response_model=FramesPublic,
    summary="The frames start..end with their faces (streamed; the timeline asks only for the window it shows)",
    responses=ONE,
)
@quick
def get_frames(
    recording_id: RecordingId, request: Request, session: SessionDep, start: FrameBound = None, end: FrameBound = None
) -> Any:
    _get(session, recording_id)
    spans = repo.scene_spans(session, recording_id=recording_id)
    return whole_or_streamed(_json_frames(_stream_frames(request, recording_id, start, end), spans), "application/json")


@router.get(
    "/{recording_id}/timeline",
    response_model=TimelinePublic,
    summary="Per-bin aggregates of frames start..end for a timeline of `bins` columns (the zoom level shown)",
    responses=error_responses(404, 422, reasons={422: "also: end is before start"}),
)
@quick
def get_timeline(
    recording_id: RecordingId,
    session: SessionDep,
    start: FrameBound = None,
    end: FrameBound = None,
    bins: Annotated[int, Query(ge=1, le=5000, description="at most this many bins (about one per pixel)")] = 1000,
    compare: Annotated[
        int | None, Query(ge=1, le=MAX_INT, description="an earlier analysis id: its frame emotions, binned alike")
    ] = None,
) -> Any:
    rec = _get(session, recording_id)
    if start is not None and end is not None and end < start:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, f"end ({end}) is before start ({start})")
    try:
        return JSONResponse(timeline(session, rec, start=start, end=end, bins=bins, compare=compare))
    except LookupError as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(exc)) from None


@router.get(
    "/{recording_id}/analyses",
    response_model=AnalysesPublic,
    summary="Every finished analysis of the recording, newest first (to compare settings or models)",
    responses=ONE,
)
def get_analyses(
    recording_id: RecordingId,
    session: SessionDep,
    frame_emotions: Annotated[bool, Query(description="false: leave out the per-frame lists (long recordings)")] = True,
) -> Any:
    _get(session, recording_id)
    rows = repo.analyses(session, recording_id=recording_id, frame_emotions=frame_emotions)
    if frame_emotions:
        data = [AnalysisPublic.model_validate(r) for r in rows]
    else:
        fields = ("id", "created_at", "settings", "emotion", "scenes")
        data = [AnalysisPublic(frame_emotions=[], **{k: getattr(r, k) for k in fields}) for r in rows]
    return AnalysesPublic(data=data, count=len(rows))


@router.get("/{recording_id}/scenes", response_model=ScenesPublic, responses=ONE)
@quick
def get_scenes(recording_id: RecordingId, session: SessionDep) -> Any:
    rec = _get(session, recording_id)
    rows = repo.scenes(session, recording_id=recording_id)
    return ScenesPublic(data=[scene_public(r, rec) for r in rows], count=len(rows))


def _finished(rec: Recording) -> None:
    if rec.status != RecordingStatus.DONE:
        raise HTTPException(status.HTTP_409_CONFLICT, f"recording {rec.id} is {rec.status}, not done yet")


def _attachment(rec: Recording, ext: str) -> dict[str, str]:
    return {"Content-Disposition": f'attachment; filename="recording-{rec.id}.{ext}"'}


@router.get(
    "/{recording_id}/export.json",
    summary="The analysis as the engine's groupmood.analysis/2 document (streamed)",
    response_class=StreamingResponse,
    responses=error_responses(404, 409, 422),
)
def export_json(recording_id: RecordingId, request: Request, session: SessionDep) -> StreamingResponse:
    rec = _get(session, recording_id)
    _finished(rec)
    scenes = repo.scenes(session, recording_id=rec.id)
    spans = [(s.number, s.start_frame, s.end_frame) for s in scenes]
    tail = document_tail(rec, scenes, repo.people(session, recording_id=rec.id))
    body = stream_document(document_head(rec), tail, _stream_frames(request, rec.id, None, None), spans)
    return StreamingResponse(body, media_type="application/json", headers=_attachment(rec, "json"))


@router.get(
    "/{recording_id}/export.csv",
    summary="One row per frame (streamed)",
    response_class=StreamingResponse,
    responses={200: {"content": {"text/csv": {}}}, **error_responses(404, 409, 422)},
)
def export_csv(recording_id: RecordingId, request: Request, session: SessionDep) -> StreamingResponse:
    rec = _get(session, recording_id)
    _finished(rec)
    spans = repo.scene_spans(session, recording_id=rec.id)
    body = stream_csv(_stream_frames(request, rec.id, None, None), spans)
    return StreamingResponse(body, media_type="text/csv", headers=_attachment(rec, "csv"))


@router.get(
    "/{recording_id}/people",
    response_model=PeoplePublic,
    summary="Each face track that lasts, as a person: time span, face sizes, shares, emotion, key face",
    responses=ONE,
)
@quick
def get_people(recording_id: RecordingId, session: SessionDep) -> Any:
    rec = _get(session, recording_id)
    has_video = rec.kind == "upload" and bool(rec.source_path) and Path(rec.source_path).is_file()
    data = []
    for p in repo.people(session, recording_id=rec.id):
        doc = person_document(p)
        url = f"/api/v1/recordings/{rec.id}/people/{p.track}/face.jpg" if has_video else None
        doc["key_face"] = {**doc["key_face"], "url": url}
        data.append(PersonPublic.model_validate(doc))
    return PeoplePublic(data=data, count=len(data))


@router.get(
    "/{recording_id}/people/{track}/face.jpg",
    response_class=Response,
    summary="A person's key face (their biggest), cropped from the video; blurred when the service blurs faces",
    responses={200: {"content": {"image/jpeg": {}}}, **ONE},
)
def person_face(recording_id: RecordingId, track: TrackNumber, session: SessionDep, settings: SettingsDep) -> Response:
    rec = _get(session, recording_id)
    found = [p for p in repo.people(session, recording_id=rec.id) if p.track == track]
    if not found:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"recording {rec.id} has no person {track} (GET .../people)")
    if rec.kind != "upload" or not rec.source_path or not Path(rec.source_path).is_file():
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"recording {rec.id} keeps no video to crop a face from")
    data = face_jpeg(Path(rec.source_path), found[0].key_frame, found[0].key_box, blur=settings.blur_faces)
    if data is None:
        raise HTTPException(
            status.HTTP_404_NOT_FOUND, f"frame {found[0].key_frame} could not be decoded from the video"
        )
    return Response(data, media_type="image/jpeg", headers={"Cache-Control": "max-age=3600"})


@router.get(
    "/{recording_id}/faces.csv",
    summary="One row per face per frame: frame, time, scene, person, box, label, the 7 probabilities, "
    "reliability, and the recording's title, site, robot, method and model (streamed)",
    response_class=StreamingResponse,
    responses={200: {"content": {"text/csv": {}}}, **error_responses(404, 409, 422)},
)
def export_faces_csv(recording_id: RecordingId, request: Request, session: SessionDep) -> StreamingResponse:
    rec = _get(session, recording_id)
    _finished(rec)
    fields = recording_fields(
        title=rec.title,
        method=rec.settings.get("method") or "default",
        model=rec.settings.get("model"),
        site=rec.site.name if rec.site else None,
        robot=rec.robot.name if rec.robot else None,
    )
    headers = {"Content-Disposition": f'attachment; filename="{faces_csv_name(fields)}"'}
    return StreamingResponse(_faces_csv(request, rec.id, fields), media_type="text/csv", headers=headers)


def _faces_csv(request: Request, recording_id: int, fields: dict[str, str]) -> Iterator[bytes]:
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(FACES_CSV_COLUMNS)
    with request.app.state.sessions() as session:
        pending = 0
        for row in face_rows(repo.iter_results(session, recording_id=recording_id), fields):
            writer.writerow(row)
            pending += 1
            if pending >= 2000:
                yield out.getvalue().encode()
                out.seek(0)
                out.truncate()
                pending = 0
    yield out.getvalue().encode()


@router.get(
    "/{recording_id}/scenes/{number}/keyframe.jpg",
    response_class=FileResponse,
    responses={200: {"content": {"image/jpeg": {}}}, **ONE},
)
def keyframe(recording_id: RecordingId, number: SceneNumber, session: SessionDep, settings: SettingsDep) -> Response:
    row = repo.scene(session, recording_id=recording_id, number=number)
    if row is None or not row.keyframe_path or not Path(row.keyframe_path).is_file():
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no key frame for scene {number} of recording {recording_id}")
    if settings.blur_faces:  # also key frames stored before blurring was turned on
        return Response(
            keyframe_jpeg(session, row, blur=True), media_type="image/jpeg", headers=private_image_headers()
        )
    return FileResponse(row.keyframe_path, media_type="image/jpeg", headers=private_image_headers())


@router.get(
    "/{recording_id}/frames/{number}.jpg",
    response_class=Response,
    summary="One frame as a JPEG, with its faces and emotions drawn (boxes=0 for the raw frame)",
    responses={200: {"content": {"image/jpeg": {}}}, **ONE},
)
def frame_image(
    recording_id: RecordingId, number: FrameNumber, session: SessionDep, settings: SettingsDep, boxes: bool = True
) -> Response:
    rec = _get(session, recording_id)
    if rec.kind != "upload" or not rec.source_path or not Path(rec.source_path).is_file():
        raise HTTPException(
            status.HTTP_404_NOT_FOUND, f"recording {rec.id} keeps no video (live streams keep only their key frames)"
        )
    packed = _one_frame(session, rec, number)
    scene = _scene_of(session, rec, number)
    data = frame_jpeg(
        Path(rec.source_path), number, frame_result(packed, 0), scene, boxes=boxes, blur=settings.blur_faces
    )
    if data is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"frame {number} could not be decoded from the video")
    return Response(data, media_type="image/jpeg", headers=private_image_headers())


def _one_frame(session: Any, rec: Recording, number: int) -> Packed:
    packed = repo.frames(session, recording_id=rec.id, start=number, end=number)
    if not len(packed):
        raise HTTPException(
            status.HTTP_404_NOT_FOUND, f"recording {rec.id} has no analysed frame {number} (it has {rec.frames})"
        )
    return packed


def _scene_of(session: Any, rec: Recording, number: int) -> Any:
    found = [n for n, s, e in repo.scene_spans(session, recording_id=rec.id) if s <= number <= e]
    return repo.scene(session, recording_id=rec.id, number=found[0]) if found else None


@router.get(
    "/{recording_id}/frames/{number}",
    response_model=FramePublic,
    summary="One frame with its faces (the frame inspector)",
    responses=ONE,
)
def get_frame(recording_id: RecordingId, number: FrameNumber, session: SessionDep) -> Response:
    rec = _get(session, recording_id)
    packed = _one_frame(session, rec, number)
    (body,) = api_frames(packed, repo.scene_spans(session, recording_id=rec.id))
    return Response(body, media_type="application/json")


@router.post(
    "/{recording_id}/reanalyze",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=RecordingPublic,
    responses=error_responses(404, 409, 422, reasons={422: "also: the model is not a bundled or registered name"}),
)
def reanalyze(
    recording_id: RecordingId, body: AnalysisSettings, session: SessionDep, settings: SettingsDep, queue: QueueDep
) -> Any:
    rec = _get(session, recording_id)
    if rec.kind != "upload" or not rec.source_path or not Path(rec.source_path).is_file():
        raise HTTPException(status.HTTP_409_CONFLICT, f"recording {rec.id} has no stored video to analyse again")
    if rec.status in (RecordingStatus.QUEUED, RecordingStatus.RUNNING):
        raise HTTPException(status.HTTP_409_CONFLICT, f"recording {rec.id} is already {rec.status}")
    engine_settings = body.model_dump(exclude_none=True)
    _check_model(engine_settings, settings.registry)
    if rec.settings.get("topic"):  # a bag's image topic is part of the recording, not of the method
        engine_settings["topic"] = rec.settings["topic"]
    rec.settings = engine_settings
    job = repo.create_job(session, recording=rec, settings=engine_settings)
    session.commit()
    queue.enqueue(job.id)
    return _public(session, rec)
