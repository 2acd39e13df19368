"""Plain-function routes (app/api/routing.py): more requests at once than the web process has
threads and database connections all get their answer, none waits for the pool's time-out; quick
reads run on the event loop when the app reads inline, everything else in a worker thread; a body
is sent whole when it is small and streamed when it is not."""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import anyio
import pytest
from fastapi import APIRouter, FastAPI, Request
from fastapi.testclient import TestClient
from sqlalchemy import create_engine
from starlette.responses import Response, StreamingResponse

from app.api.routing import ThreadedRoute, quick, whole_or_streamed
from app.db import repository as repo
from app.db.migrate import upgrade
from app.db.session import make_sessionmaker, normalise_url, session_scope
from app.main import create_app
from app.settings import Settings


def test_more_requests_than_threads_and_connections_all_answered(data_dir: Path) -> None:
    settings = Settings(data_dir=data_dir, web_threads=1, inline_reads=False)  # every read in the thread
    data_dir.mkdir(parents=True, exist_ok=True)
    # one connection, a short wait for it: a request that holds it while it waits for a thread
    # (to validate its response) would starve the one that holds the thread and waits for it
    engine = create_engine(normalise_url(settings.db_url), pool_size=1, max_overflow=0, pool_timeout=3)
    upgrade(engine)
    sessions = make_sessionmaker(engine)
    with session_scope(sessions) as session:
        rec = repo.create_recording(session, title="one", kind="upload", status="done", site="hall", settings={})
        rid = rec.id
    app = create_app(settings, sessions=sessions)
    paths = [f"/api/v1/recordings/{rid}", "/api/v1/recordings", "/api/v1/scenes", f"/api/v1/recordings/{rid}/scenes"]
    try:
        with TestClient(app) as client, ThreadPoolExecutor(12) as pool:
            answers = list(pool.map(lambda n: client.get(paths[n % len(paths)]), range(48)))
    finally:
        engine.dispose()
    assert [a.status_code for a in answers] == [200] * 48, [a.text for a in answers if a.status_code != 200][:2]
    assert {a.json()["id"] for a in answers[::4]} == {rid}


def _body(response: Response) -> bytes:
    if not isinstance(response, StreamingResponse):
        return bytes(response.body)

    async def read() -> bytes:
        return b"".join([bytes(piece) async for piece in response.body_iterator])  # type: ignore[arg-type]

    return anyio.run(read)


@pytest.mark.parametrize(("pieces", "whole"), [(3, True), (40, False)])
def test_a_body_is_whole_when_small_and_streamed_when_not(pieces: int, whole: bool) -> None:
    parts = [bytes([65 + n % 26]) * 1000 for n in range(pieces)]
    taken: list[int] = []

    def body():  # type: ignore[no-untyped-def]
        for n, part in enumerate(parts):
            taken.append(n)
            yield part

    response = whole_or_streamed(body(), "text/plain", whole_bytes=10_000)
    assert isinstance(response, StreamingResponse) is not whole
    if not whole:  # read up to just past the limit, not the whole body, before the stream starts
        assert len(taken) == 11
    assert response.media_type == "text/plain"
    assert _body(response) == b"".join(parts)


@pytest.mark.parametrize("inline", [True, False])
def test_quick_reads_run_on_the_loop_only_when_the_app_reads_inline(inline: bool) -> None:
    router = APIRouter(route_class=ThreadedRoute)

    @router.get("/quick")
    @quick
    def quick_read(n: int = 0) -> dict[str, object]:
        return {"thread": threading.current_thread().name, "n": n}

    @router.get("/own")
    @quick
    def quick_with_its_request(request: Request) -> dict[str, object]:
        return {"thread": threading.current_thread().name, "path": request.url.path}

    @router.get("/other")
    def other_read() -> dict[str, object]:
        return {"thread": threading.current_thread().name}

    app = FastAPI()
    app.include_router(router)
    app.state.inline_reads = inline
    with TestClient(app) as client:
        loop_thread = client.portal.call(lambda: threading.current_thread().name)  # type: ignore[union-attr]
        fast, other = client.get("/quick?n=3").json(), client.get("/other").json()
        own = client.get("/own").json()
        hidden = client.get("/openapi.json").json()["paths"]["/quick"]["get"]["parameters"]
    assert fast["n"] == 3 and [p["name"] for p in hidden] == ["n"]  # the request it gets is not a parameter
    assert (fast["thread"] == loop_thread) is inline
    assert own["path"] == "/own" and (own["thread"] == loop_thread) is inline  # its own request, not a second
    assert other["thread"] != loop_thread
