"""Page routes: each renders a template; the page's script reads the same REST API as everyone."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import FileResponse, HTMLResponse
from fastapi.templating import Jinja2Templates

from app import __version__
from app.resources import templates_dir

templates = Jinja2Templates(directory=str(templates_dir()))
router = APIRouter(include_in_schema=False)


def _page(request: Request, name: str, **context: Any) -> HTMLResponse:
    return templates.TemplateResponse(request, name, {"version": __version__, **context})


@router.get("/", response_class=HTMLResponse)
def recordings_page(request: Request) -> HTMLResponse:
    return _page(request, "recordings.html", page="recordings")


@router.get("/recordings/{recording_id}", response_class=HTMLResponse)
def timeline_page(request: Request, recording_id: int) -> HTMLResponse:
    return _page(request, "timeline.html", page="recordings", recording_id=recording_id)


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
def plotly_js() -> FileResponse:
    """plotly.js from the plotly wheel: served by the app itself, no CDN (robots run on closed networks)."""
    try:
        import plotly
    except ImportError:
        raise HTTPException(404, "plotly is not installed") from None
    path = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
    return FileResponse(path, media_type="text/javascript", headers={"Cache-Control": "max-age=86400"})
