"""/api/v1/history: scenes across recordings for a study (aggregates, CSV), and the recording
changes a study needs: exclude it from history (PATCH), delete it with its files (DELETE).

The web process writes here as it does on upload (recording metadata; the worker's single writer
owns pipeline results): a recording the worker is writing — its job running, its stream live — is
never deleted (``repo.lock_idle_recording``).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, HTTPException, Query, Response, status
from fastapi.responses import StreamingResponse

from app.api.deps import RecordingId, SessionDep, SettingsDep, Since, Until
from app.api.history import aggregate
from app.api.routes.recordings import _get as get_or_404
from app.api.routes.recordings import _public as recording_answer
from app.api.routing import ThreadedRoute
from app.api.schemas import HistoryPublic, RecordingPatch, RecordingPublic, error_responses
from app.db import history
from app.db import repository as repo
from app.worker.retention import remove_files

router = APIRouter(prefix="/history", tags=["history"], responses=error_responses(422), route_class=ThreadedRoute)
recordings = APIRouter(
    prefix="/recordings", tags=["recordings"], responses=error_responses(422), route_class=ThreadedRoute
)

Text = Annotated[str | None, Query(max_length=200)]


async def history_filter(
    site: Text = None,
    start: Since = None,
    end: Until = None,
    emotion: Literal["positive", "neutral", "negative"] | None = None,
    method: Annotated[str | None, Query(max_length=20, description="only analyses made with this method")] = None,
    model: Annotated[str | None, Query(max_length=200, description="only analyses made with this model")] = None,
    excluded: Annotated[bool, Query(description="true: count recordings excluded from history too")] = False,
) -> history.HistoryFilter:
    return history.HistoryFilter(site, start, end, emotion, method, model, excluded)


FilterDep = Annotated[history.HistoryFilter, Depends(history_filter)]


@router.get(
    "",
    response_model=HistoryPublic,
    summary="Scenes per day and per site, each recording counted once with its latest analysis; every "
    "aggregate lists the methods and models it counts",
)
def get_history(session: SessionDep, f: FilterDep) -> Any:
    facts = history.facts(session, f)
    available = history.facts(session, f, ignore=("method", "model"))
    return aggregate(facts, available=available, excluded=history.excluded_recordings(session, f))


#: the columns of the history CSV, one row per scene
CSV_COLUMNS = (
    "recorded_at",
    "site",
    "robot",
    "recording_id",
    "recording_title",
    "excluded",
    "method",
    "model",
    "analysis_id",
    "analyses",
    "scene",
    "start_frame",
    "end_frame",
    "start_s",
    "end_s",
    "people",
    "emotion",
    "frames_positive",
    "frames_neutral",
    "frames_negative",
    "frames_no_face",
)


def _csv(rows: list[history.HistoryScene]) -> Iterator[bytes]:
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(CSV_COLUMNS)
    for h in rows:
        s, r = h.scene, h.recording
        mix = s.mix or {}
        writer.writerow(
            (
                r.created_at.isoformat() + "Z",
                r.site.name if r.site else "",
                r.robot.name if r.robot else "",
                r.id,
                r.title,
                int(r.excluded),
                h.method,
                h.model,
                "" if h.analysis_id is None else h.analysis_id,
                h.analyses,
                s.number,
                s.start_frame,
                s.end_frame,
                "" if s.start_s is None else s.start_s,
                "" if s.end_s is None else s.end_s,
                s.people,
                s.emotion or "",
                *(mix.get(k, 0) for k in ("positive", "neutral", "negative", "none")),
            )
        )
        yield out.getvalue().encode()
        out.seek(0)
        out.truncate()


@router.get(
    "/scenes.csv",
    summary="The history table: one row per scene, with the method and model it was read with (the filters "
    "of GET /history)",
    response_class=StreamingResponse,
    responses={200: {"content": {"text/csv": {}}}},
)
def history_csv(session: SessionDep, f: FilterDep) -> StreamingResponse:
    rows, _count = history.scenes(session, f, limit=1_000_000)
    headers = {"Content-Disposition": 'attachment; filename="groupmood-history.csv"'}
    return StreamingResponse(_csv(rows), media_type="text/csv", headers=headers)


@recordings.patch(
    "/{recording_id}",
    response_model=RecordingPublic,
    summary="Change a recording: excluded=true leaves it out of history and site comparisons (a test stream)",
    responses=error_responses(404, 422),
)
def patch_recording(recording_id: RecordingId, body: RecordingPatch, session: SessionDep) -> Any:
    rec = get_or_404(session, recording_id)
    if body.excluded is not None:
        rec.excluded = body.excluded
    session.commit()
    return recording_answer(session, rec)


@recordings.delete(
    "/{recording_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    summary="Delete a recording: its rows (frames, scenes, analyses, labels, jobs) and files (the uploaded "
    "video, key frames)",
    responses=error_responses(404, 409, 422),
)
def delete_recording(recording_id: RecordingId, session: SessionDep, settings: SettingsDep) -> Response:
    if not repo.lock_idle_recording(session, recording_id=recording_id):
        session.rollback()
        rec = get_or_404(session, recording_id)
        raise HTTPException(
            status.HTTP_409_CONFLICT,
            f"recording {recording_id} is {rec.status}: the worker is writing it; delete it once it has ended",
        )
    rec = repo.get_recording(session, recording_id=recording_id)
    assert rec is not None
    source = rec.source_path
    repo.delete_recording(session, recording=rec)
    session.commit()
    remove_files(settings, recording_id, source)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
