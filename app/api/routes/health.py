"""/api/v1/health: database, queue and worker liveness."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from sqlalchemy import text

from app.api.auth import is_authenticated
from app.api.deps import QueueDep, SessionDep, SettingsDep
from app.api.routing import ThreadedRoute
from app.api.schemas import Health
from app.worker.live_client import ping

router = APIRouter(tags=["health"], route_class=ThreadedRoute)


@router.get("/health", response_model=Health)
def health(request: Request, session: SessionDep, settings: SettingsDep, queue: QueueDep) -> Any:
    detail: dict[str, str] = {}
    try:
        session.execute(text("SELECT 1"))
        database = True
    except Exception as exc:
        database, detail["database"] = False, str(exc)
    try:
        detail["queue_pending"] = str(queue.huey.pending_count())
        queue_ok = True
    except Exception as exc:
        queue_ok, detail["queue"] = False, str(exc)
    answer = ping(settings, session)
    worker = answer is not None
    if answer is not None:
        detail["worker"] = f"{answer['worker']} (job {answer['job'] or 'none'}); {answer['workers']} live"
    else:
        detail["worker"] = "no worker is listening (start `groupmood worker`, or use `groupmood serve`)"
    return Health(
        status="ok" if database and queue_ok and worker else "degraded",
        database=database,
        queue=queue_ok,
        worker=worker,
        detail=detail if is_authenticated(request) else {},  # token mode: no host, pid or error text
    )
