"""Dependencies of the routes, as Annotated aliases."""

from __future__ import annotations

import re
from collections.abc import AsyncIterator
from datetime import UTC, datetime
from typing import Annotated, Any

from fastapi import Depends, HTTPException, Path, Query, Request, status
from pydantic import AfterValidator, BeforeValidator
from sqlalchemy.orm import Session

from app.api.auth import is_authenticated
from app.settings import Settings
from app.worker.queue import Queue


async def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


async def get_session(request: Request) -> AsyncIterator[Session]:
    with request.app.state.sessions() as session:
        yield session


async def get_queue(request: Request) -> Queue:
    queue: Queue = request.app.state.queue
    return queue


async def require_token(request: Request) -> None:
    """Defence in depth: AuthMiddleware authenticates every request (bearer token or login cookie)
    and marks it; a route reached without that mark is refused."""
    if not is_authenticated(request):
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "a valid API token is required (Authorization: Bearer …)",
            headers={"WWW-Authenticate": "Bearer"},
        )


SettingsDep = Annotated[Settings, Depends(get_settings)]
SessionDep = Annotated[Session, Depends(get_session)]
QueueDep = Annotated[Queue, Depends(get_queue)]


# -- parameters: every integer the API takes fits the database's integers (else 422, not a 500) --

#: the largest integer the API takes: PostgreSQL's INTEGER (ids, frame numbers) ends here; SQLite's at 2**63 - 1
MAX_INT = 2**31 - 1
_ISO_DATE = re.compile(
    r"^\d{4}-\d{2}-\d{2}([T ]\d{2}:\d{2}(:\d{2}(\.\d{1,6})?)?(Z|[+-]\d{2}:?\d{2})?)?$", re.IGNORECASE
)


def _iso_only(value: Any) -> Any:
    """Dates only as ISO 8601 text: pydantic would take ``0.5`` as a Unix time in 1970."""
    if isinstance(value, str) and not _ISO_DATE.match(value.strip()):
        raise ValueError("give a date or time in ISO 8601, e.g. 2026-12-13 or 2026-12-13T09:30:00+01:00")
    return value


def _as_utc(value: datetime | None) -> datetime | None:
    """Naive UTC, as the database keeps times (a time without an offset is taken as UTC)."""
    if value is None or value.tzinfo is None:
        return value
    return value.astimezone(UTC).replace(tzinfo=None)


RecordingId = Annotated[int, Path(ge=1, le=MAX_INT, description="the recording's id")]
SceneNumber = Annotated[int, Path(ge=1, le=MAX_INT, description="the scene's number, 1-based")]
FrameNumber = Annotated[int, Path(ge=1, le=MAX_INT, description="the frame's number, 1-based")]
Offset = Annotated[int, Query(ge=0, le=MAX_INT, description="rows to skip")]
FrameBound = Annotated[int | None, Query(ge=1, le=MAX_INT, description="frame number, 1-based, inclusive")]
Since = Annotated[
    datetime | None,
    BeforeValidator(_iso_only),
    AfterValidator(_as_utc),
    Query(description="from this time on (ISO 8601; UTC unless it carries an offset)"),
]
Until = Annotated[
    datetime | None,
    BeforeValidator(_iso_only),
    AfterValidator(_as_utc),
    Query(description="before this time (ISO 8601; UTC unless it carries an offset)"),
]
