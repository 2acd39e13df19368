"""``create_app(settings, ...)`` -> FastAPI: every collaborator is handed in, so tests pass their own."""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

import anyio.to_thread
from fastapi import Depends, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.gzip import GZipMiddleware
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles
from sqlalchemy.orm import Session, sessionmaker
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import compile_path

from app import __version__
from app.api import docs
from app.api.auth import AuthMiddleware, FailureLimiter, install_log_redaction
from app.api.deps import require_token
from app.api.edge import SECURITY_HEADERS, EdgeMiddleware
from app.api.live_hub import LiveHub
from app.api.routes import compare, health, history, labels, models, recordings, scenes, sites, stream
from app.db.migrate import upgrade
from app.db.session import make_engine, make_sessionmaker
from app.resources import docs_site_dir, static_dir
from app.settings import Settings
from app.web.compressed import CompressedStaticFiles
from app.worker.queue import Queue, make_queue

log = logging.getLogger("groupmood.web")


def create_app(
    settings: Settings, *, sessions: sessionmaker[Session] | None = None, queue: Queue | None = None
) -> FastAPI:
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    settings.uploads_dir.mkdir(parents=True, exist_ok=True)
    engine = None  # the app's own engine, closed at shutdown (one passed in is the caller's)
    if sessions is None:
        engine = make_engine(settings.db_url)
        upgrade(engine)
        sessions = make_sessionmaker(engine)

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        # the event loop's pool for plain-function routes (app/api/routing.py), per loop
        anyio.to_thread.current_default_thread_limiter().total_tokens = settings.web_threads
        yield
        if engine is not None:
            engine.dispose()  # PostgreSQL: the pooled connections closed, not left to the GC

    app = FastAPI(
        title="groupmood",
        version=__version__,
        description="How groups felt in front of a social robot, and when: recordings, frames, scenes.",
        lifespan=lifespan,
        docs_url=None,  # /docs and /redoc from the package's own files: app/api/docs.py
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.sessions = sessions
    app.state.engine = engine
    app.state.queue = queue or make_queue(settings)
    app.state.hub = LiveHub()
    app.state.inline_reads = settings.inline_reads if settings.inline_reads is not None else _on_sqlite(sessions)
    api = [Depends(require_token)]
    app.include_router(recordings.router, prefix="/api/v1", dependencies=api)
    app.include_router(scenes.router, prefix="/api/v1", dependencies=api)
    app.include_router(labels.router, prefix="/api/v1", dependencies=api)
    app.include_router(compare.router, prefix="/api/v1", dependencies=api)
    app.include_router(history.router, prefix="/api/v1", dependencies=api)
    app.include_router(history.recordings, prefix="/api/v1", dependencies=api)
    app.include_router(sites.router, prefix="/api/v1", dependencies=api)  # sites, adaptations, face crops
    app.include_router(models.router, prefix="/api/v1", dependencies=api)
    app.include_router(health.router, prefix="/api/v1")  # public; its details only with credentials
    app.include_router(stream.router, prefix="/api/v1")  # websockets: checked by AuthMiddleware too
    app.include_router(docs.router)
    _install_auth(app, settings)
    app.add_middleware(EdgeMiddleware)  # outermost: its headers reach the auth refusals too
    _install_error_handlers(app)
    app.mount("/static", CompressedStaticFiles(directory=static_dir()), name="static")
    app.add_middleware(GZipMiddleware, minimum_size=1024, compresslevel=6)  # JSON and pages
    site = docs_site_dir()  # a fixed folder (the built docs), never a path from a request or a setting
    app.state.docs_site = site is not None
    if site is not None:
        app.mount("/docs-site", StaticFiles(directory=site, html=True), name="docs-site")
    try:
        from app.web.views import router as pages

        app.include_router(pages)
    except ImportError:  # the dashboard is optional for API-only deployments
        pass
    return app


def _on_sqlite(sessions: sessionmaker[Session]) -> bool:
    bind = sessions.kw.get("bind")
    return bind is not None and bind.dialect.name == "sqlite"


def _install_auth(app: FastAPI, settings: Settings) -> None:
    """Token mode: every route (pages, docs, REST, websockets) behind AuthMiddleware; tokens kept
    out of uvicorn's logs. See app/api/auth.py."""
    app.state.auth_limiter = FailureLimiter(settings.auth_failures_per_minute)
    app.add_middleware(AuthMiddleware, settings=settings, limiter=app.state.auth_limiter)
    install_log_redaction(settings)


#: the methods an OpenAPI path item may hold
HTTP_METHODS = {"get", "put", "post", "delete", "options", "head", "patch", "trace"}


def _allowed_methods(request: Request) -> str | None:
    """Every method the API takes at this request's path, from its OpenAPI document (for a 405's
    Allow: Starlette names only the methods of the first route it tried)."""
    found: set[str] = set()
    for path, item in request.app.openapi()["paths"].items():
        if compile_path(path)[0].match(request.url.path):
            found |= {method.upper() for method in item if method in HTTP_METHODS}
    return ", ".join(sorted(found)) or None


def _install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        headers = dict(exc.headers or {})
        allowed = _allowed_methods(request) if exc.status_code == 405 else None
        if allowed:
            headers["Allow"] = allowed
        return JSONResponse({"detail": exc.detail}, status_code=exc.status_code, headers=headers)

    @app.exception_handler(RequestValidationError)
    async def validation_error(_request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = exc.errors()
        first = errors[0] if errors else {"loc": (), "msg": "invalid request"}
        where = ".".join(str(p) for p in first.get("loc", ()) if p not in ("body", "query", "path"))
        return JSONResponse(
            {
                "detail": f"{where}: {first['msg']}" if where else first["msg"],
                "errors": [{"loc": list(e.get("loc", ())), "msg": e.get("msg")} for e in errors],
            },
            status_code=422,
        )

    @app.exception_handler(Exception)
    async def internal_error(_request: Request, exc: Exception) -> JSONResponse:
        log.exception("unhandled error")
        return JSONResponse(
            {"detail": "internal server error; see the server log"},
            status_code=500,
            headers={k.decode(): v.decode() for k, v in SECURITY_HEADERS},  # answered outside EdgeMiddleware
        )
