"""Page routes: each renders a template; the page's script reads the same REST API as everyone."""

from __future__ import annotations

from datetime import date, datetime, time
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Form, HTTPException, Request
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse, Response
from fastapi.templating import Jinja2Templates

from app import __version__
from app.api.auth import (
    COOKIE,
    FailureLimiter,
    check_cookie,
    clear_cookie_header,
    cookie_header,
    foreign_origin,
    login_target,
    make_cookie,
    session_key,
    token_matches,
)
from app.api.routing import ThreadedRoute, quick
from app.pipeline.config import PipelineConfig
from app.pipeline.models import available_models
from app.resources import templates_dir
from app.settings import Settings
from app.web.compressed import compressed_response
from app.web.glossary import term

templates = Jinja2Templates(directory=str(templates_dir()))
templates.env.globals["term"] = term  # {{ term("valence") }}: a word with its definition on hover
router = APIRouter(include_in_schema=False, route_class=ThreadedRoute)
#: the defaults the analysis forms show
DEFAULTS = PipelineConfig()


def _page(request: Request, name: str, status_code: int = 200, **context: Any) -> HTMLResponse:
    token_mode = request.app.state.settings.token_mode
    return templates.TemplateResponse(
        request,
        name,
        {
            "version": __version__,
            "token_mode": token_mode,
            "docs_site": getattr(request.app.state, "docs_site", False),
            **context,
        },
        status_code=status_code,
    )


# ---- log in and out (token mode; see app/api/auth.py) ------------------------------------------


def _client(request: Request) -> str:
    return request.client.host if request.client else "unknown"


@router.get("/login", response_class=HTMLResponse)
async def login_page(request: Request, next: str = "/") -> Response:
    settings: Settings = request.app.state.settings
    if not settings.token_mode:
        return RedirectResponse(login_target(next), status_code=303)
    cookie = request.cookies.get(COOKIE)
    if cookie and check_cookie(session_key(settings), cookie) == "ok":
        return RedirectResponse(login_target(next), status_code=303)
    return _page(request, "login.html", page="login", next=login_target(next), error=None)


@router.post("/login", response_class=HTMLResponse)
async def login(request: Request, token: Annotated[str, Form()] = "", next: Annotated[str, Form()] = "/") -> Response:
    """Takes the token once and answers with the session cookie; the browser never keeps the token."""
    settings: Settings = request.app.state.settings
    target = login_target(next)
    if not settings.token_mode:
        return RedirectResponse(target, status_code=303)
    if foreign_origin(request, settings, required=False) is not None:
        return _page(request, "login.html", 403, page="login", next=target, error="Log in from this server's own page.")
    limiter: FailureLimiter = request.app.state.auth_limiter
    wait = limiter.retry_after(_client(request))
    if wait is not None:
        page = _page(
            request,
            "login.html",
            429,
            page="login",
            next=target,
            error=f"Too many wrong tokens from this address. Try again in {wait} s.",
        )
        page.headers["Retry-After"] = str(wait)
        return page
    if not token_matches(settings, token.strip()):
        limiter.fail(_client(request))
        error = "That token is not right. It is in the data folder's api_token file, or GROUPMOOD_API_TOKEN."
        return _page(request, "login.html", 401, page="login", next=target, error=error)
    lifetime = int(settings.session_hours * 3600)
    response = RedirectResponse(target, status_code=303)
    secure = request.url.scheme == "https"
    response.headers.append(
        "set-cookie", cookie_header(make_cookie(session_key(settings), lifetime), max_age=lifetime, secure=secure)
    )
    return response


@router.post("/logout")
async def logout(request: Request) -> Response:
    response = RedirectResponse("/login", status_code=303)
    response.headers.append("set-cookie", clear_cookie_header(secure=request.url.scheme == "https"))
    return response


@router.get("/", response_class=HTMLResponse)
@quick
def recordings_page(request: Request) -> HTMLResponse:
    return _page(
        request,
        "recordings.html",
        page="recordings",
        models=available_models(request.app.state.settings.registry),
        defaults=DEFAULTS,
    )


@router.get("/recordings/{recording_id}", response_class=HTMLResponse)
@quick
def timeline_page(request: Request, recording_id: int) -> HTMLResponse:
    return _page(
        request,
        "timeline.html",
        page="recordings",
        recording_id=recording_id,
        models=available_models(request.app.state.settings.registry),
        defaults=DEFAULTS,
    )


@router.get("/compare", response_class=HTMLResponse)
def compare_page(request: Request) -> HTMLResponse:
    """Two analyses side by side: ?a=REC[:ANALYSIS]&b=REC[:ANALYSIS] (static/js/compare.js reads them)."""
    return _page(request, "compare.html", page="recordings")


@router.get("/sites/{site}/label", response_class=HTMLResponse)
def label_site_page(request: Request, site: str) -> HTMLResponse:
    """Label a site's faces, then adapt the reader to the site (static/js/label_site.js). An unknown
    site answers 404 with the sites there are."""
    from app.db import repository as repo

    with request.app.state.sessions() as session:
        sites = [s.name for s in repo.list_sites(session)]
    known = site in sites
    return _page(
        request,
        "label_site.html",
        200 if known else 404,
        page="recordings",
        site=site,
        known=known,
        sites=sites,
        models=available_models(request.app.state.settings.registry),
    )


@router.get("/models", response_class=HTMLResponse)
def models_page(request: Request) -> HTMLResponse:
    """The emotion models: bundled and registered, their scores, export, removal, sites' defaults
    (static/js/models.js)."""
    from app.db import repository as repo

    with request.app.state.sessions() as session:
        sites = [(s.name, getattr(s, "model", None)) for s in repo.list_sites(session)]
    return _page(
        request,
        "models.html",
        page="models",
        sites=sites,
        models=available_models(request.app.state.settings.registry),
    )


@router.get("/history", response_class=HTMLResponse)
def history_page(request: Request) -> HTMLResponse:
    return _page(request, "history.html", page="history")


@router.get("/live", response_class=HTMLResponse)
def live_page(request: Request) -> HTMLResponse:
    streams = request.app.state.hub.streams()
    return _page(request, "live.html", page="live", streams=streams)


@router.get("/live/camera", response_class=HTMLResponse)
def camera_page(request: Request) -> HTMLResponse:
    return _page(request, "camera.html", page="live")


@router.get("/live/streams")
def live_streams(request: Request) -> dict[str, Any]:
    """The streams running now (the live page's picker)."""
    return {"data": [{"recording_id": rid, **info} for rid, info in request.app.state.hub.streams().items()]}


@router.get("/vendor/plotly.min.js")
def plotly_js(request: Request) -> Response:
    """plotly.js from the plotly wheel: served by the app itself, no CDN (robots run on closed networks),
    gzipped (4.8 MB raw, 1.4 MB compressed)."""
    try:
        import plotly
    except ImportError:
        raise HTTPException(404, "plotly is not installed") from None
    path = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
    stat = path.stat()
    response = FileResponse(
        path, media_type="text/javascript", headers={"Cache-Control": "max-age=86400"}, stat_result=stat
    )
    return compressed_response(response, path, stat, request.headers)


# ---- reports (app/report/): pages that print on A4, the same document `groupmood report` writes ------


def _report(html: str, filename: str, download: bool) -> HTMLResponse:
    from app.api.edge import private_image_headers

    headers = private_image_headers()  # it shows people's faces
    if download:
        headers["Content-Disposition"] = f'attachment; filename="{filename}"'
    return HTMLResponse(html, headers=headers)


@router.get("/recordings/{recording_id}/report", response_class=HTMLResponse)
def recording_report(request: Request, recording_id: int, download: bool = False) -> HTMLResponse:
    from app.report import load
    from app.report.render import render_recording

    settings: Settings = request.app.state.settings
    with request.app.state.sessions() as session:
        try:
            facts, keyframes = load.recording(session, recording_id, blur=settings.blur_faces)
        except load.ReportError as exc:
            raise HTTPException(404, str(exc)) from None
    return _report(render_recording(facts, keyframes), f"report-recording-{recording_id}.html", download)


@router.get("/reports/site", response_class=HTMLResponse)
def site_report(
    request: Request, site: str, start: date | None = None, end: date | None = None, download: bool = False
) -> HTMLResponse:
    from app.report import load
    from app.report.render import render_site

    if start and end and end < start:
        raise HTTPException(422, f"end ({end}) is before start ({start})")
    since = datetime.combine(start, time()) if start else None
    until = datetime.combine(end, time()) if end else None
    with request.app.state.sessions() as session:
        try:
            facts = load.site(session, site, since, until)
        except load.ReportError as exc:
            raise HTTPException(404, str(exc)) from None
    return _report(render_site(facts), "report-site.html", download)
