"""/api/v1/scenes: scene emotions across recordings (an exhibit over days, a conference)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query

from app.api.deps import Offset, SessionDep, Since, Until
from app.api.schemas import SceneHistoryItem, SceneHistoryPublic, error_responses
from app.api.views import scene_public
from app.db import repository as repo

router = APIRouter(prefix="/scenes", tags=["scenes"], responses=error_responses(422))


@router.get("", response_model=SceneHistoryPublic)
def scene_history(
    session: SessionDep,
    site: str | None = None,
    start: Since = None,
    end: Until = None,
    emotion: Literal["positive", "neutral", "negative"] | None = None,
    offset: Offset = 0,
    limit: Annotated[int, Query(ge=1, le=5000)] = 500,
) -> Any:
    rows, count = repo.scene_history(
        session, site=site, start=start, end=end, emotion=emotion, offset=offset, limit=limit
    )
    data = [
        SceneHistoryItem(
            **scene_public(s, r).model_dump(),
            recording_id=r.id,
            recording_title=r.title,
            site=r.site.name if r.site else None,
            recorded_at=r.created_at,
        )
        for s, r in rows
    ]
    return SceneHistoryPublic(data=data, count=count)
