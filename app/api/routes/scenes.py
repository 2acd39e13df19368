"""/api/v1/scenes: scene emotions across recordings (an exhibit over days, a conference), each
recording with its latest analysis; excluded recordings are left out unless asked for. The
aggregates and the CSV of the same scenes: ``app/api/routes/history.py``."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query

from app.api.deps import Offset, SessionDep
from app.api.routes.history import FilterDep
from app.api.routing import ThreadedRoute, quick
from app.api.schemas import SceneHistoryItem, SceneHistoryPublic, error_responses
from app.api.views import scene_public
from app.db import history

router = APIRouter(prefix="/scenes", tags=["scenes"], responses=error_responses(422), route_class=ThreadedRoute)


@router.get("", response_model=SceneHistoryPublic)
@quick
def scene_history(
    session: SessionDep, f: FilterDep, offset: Offset = 0, limit: Annotated[int, Query(ge=1, le=5000)] = 500
) -> Any:
    rows, count = history.scenes(session, f, offset=offset, limit=limit)
    data = [
        scene_public(
            h.scene,
            h.recording,
            SceneHistoryItem,
            recording_id=h.recording.id,
            recording_title=h.recording.title,
            site=h.recording.site.name if h.recording.site else None,
            recorded_at=h.recording.created_at,
            method=h.method,
            model=h.model,
            analysis_id=h.analysis_id,
            analyses=h.analyses,
            excluded=h.recording.excluded,
        )
        for h in rows
    ]
    return SceneHistoryPublic(data=data, count=count)
